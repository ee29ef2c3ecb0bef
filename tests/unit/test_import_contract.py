"""The import contract of ``conformance/``: each layer imports only the layers
before it (shared/design/architecture.md, and each subpackage's docstring).

    spec ◀ link ◀ openrtm ◀─┬─ suite ◀── cases
                            └─ verifier
    {suite, verifier} ◀ report ◀ {fleet, traffic} ◀ cli

suite and verifier never import each other; nothing imports the reference
arm; a case file never imports another case file (shared case helpers live in
``cases/_*.py``); a function-level import of a ``conformance`` module is a
deliberate lazy load and says why in a ``# lazy:`` comment on its line or the
line above. An AST walk over the package; every breach is named.
"""

from __future__ import annotations

import ast
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

PACKAGE_DIR = Path(__file__).resolve().parents[2] / "conformance"
BELOW_SUITE = {"spec", "link", "openrtm"}
# What each layer may import (besides itself and the package root's version).
ALLOWED: dict[str, set[str]] = {
    "spec": set(),
    "link": {"spec"},
    "openrtm": {"spec", "link"},
    "suite": BELOW_SUITE,
    "cases": BELOW_SUITE | {"suite"},
    "verifier": BELOW_SUITE,
    "report": BELOW_SUITE | {"suite", "verifier"},
    "fleet": BELOW_SUITE | {"suite", "verifier", "report"},
    "traffic": BELOW_SUITE | {"verifier", "report"},
    "cli": BELOW_SUITE | {"suite", "cases", "verifier", "report", "fleet", "traffic"},
}
LAZY_MARK = "# lazy:"


@dataclass(frozen=True)
class Import:
    path: Path
    line: int
    target: str  # the dotted module imported (or a name of a package)
    function_level: bool
    lazy_comment: bool


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE_DIR.parent).with_suffix("").parts
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _layer(module: str) -> str | None:
    """The subpackage a module of ``conformance`` belongs to (None: the root)."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


def _imports(path: Path) -> list[Import]:
    source = path.read_text("utf-8")
    lines = source.splitlines()
    tree = ast.parse(source)
    module = _module_name(path)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    nested: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            for inner in ast.walk(node):
                if isinstance(inner, (ast.Import, ast.ImportFrom)):
                    nested.add(id(inner))
    found: list[Import] = []
    for node in ast.walk(tree):
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                stem = ".".join(base + ([node.module] if node.module else []))
            else:
                stem = node.module or ""
            targets = [stem]
            if stem == "conformance" or stem.count(".") == 1:
                # ``from conformance import report`` names a subpackage.
                targets = [f"{stem}.{alias.name}" for alias in node.names]
        else:
            continue
        text = lines[node.lineno - 1]
        above = lines[node.lineno - 2].strip() if node.lineno > 1 else ""
        lazy = LAZY_MARK in text or above.startswith(LAZY_MARK)
        for target in targets:
            found.append(Import(path, node.lineno, target, id(node) in nested, lazy))
    return found


def _all_imports() -> list[Import]:
    return [i for p in sorted(PACKAGE_DIR.rglob("*.py")) for i in _imports(p)]


def _where(imp: Import) -> str:
    return f"{imp.path.relative_to(PACKAGE_DIR.parent)}:{imp.line} imports {imp.target}"


def _is_package_member(target: str) -> bool:
    return target == "conformance" or target.startswith("conformance.")


def _imported_layer(target: str) -> str | None:
    parts = target.split(".")
    if len(parts) < 2 or not (PACKAGE_DIR / parts[1]).is_dir():
        return None  # the root module, or a name imported from it (__version__)
    return parts[1]


def test_every_module_belongs_to_a_layer() -> None:
    strays = []
    for path in sorted(PACKAGE_DIR.rglob("*.py")):
        layer = _layer(_module_name(path))
        if layer is not None and layer not in ALLOWED:
            strays.append(str(path.relative_to(PACKAGE_DIR.parent)))
    assert not strays, f"modules outside the layers of the contract: {strays}"


def test_layers_import_only_the_layers_before_them() -> None:
    breaches = []
    for imp in _all_imports():
        own = _layer(_module_name(imp.path))
        if own is None or not _is_package_member(imp.target):
            continue
        other = _imported_layer(imp.target)
        if other is None or other == own:
            continue
        if other not in ALLOWED[own]:
            breaches.append(f"{_where(imp)}: {own} may not import {other}")
    assert not breaches, "imports against the layers:\n" + "\n".join(breaches)


def test_nothing_imports_the_reference_arm() -> None:
    breaches = [
        _where(imp)
        for imp in _all_imports()
        if imp.target == "reference_impl" or imp.target.startswith("reference_impl.")
    ]
    assert not breaches, "the suite reaches the reference through CORBA only:\n" + (
        "\n".join(breaches)
    )


def test_case_files_never_import_each_other() -> None:
    breaches = []
    for imp in _all_imports():
        if not imp.target.startswith("conformance.cases."):
            continue
        leaf = imp.target.split(".")[2]
        if not leaf.startswith("_"):
            breaches.append(
                f"{_where(imp)}: shared case helpers belong in cases/_*.py modules"
            )
    assert not breaches, "\n".join(breaches)


def test_function_level_imports_say_why_they_are_lazy() -> None:
    unmarked = [
        _where(imp)
        for imp in _all_imports()
        if imp.function_level
        and _is_package_member(imp.target)
        and not imp.lazy_comment
    ]
    assert not unmarked, (
        f"function-level imports of conformance modules without a "
        f"'{LAZY_MARK} why' comment (move them to the top, or say why):\n"
        + "\n".join(unmarked)
    )


@pytest.mark.parametrize(
    ("source", "expected"),
    [
        ("from conformance.report import x\n", "conformance.report.x"),
        ("from conformance import report\n", "conformance.report"),
        ("import conformance.suite.plugin\n", "conformance.suite.plugin"),
    ],
)
def test_the_walk_reads_each_form_of_import(
    tmp_path: Path, source: str, expected: str, monkeypatch
) -> None:
    """The walk itself: each form of import is seen (else the contract is empty)."""
    fake_root = tmp_path / "conformance"
    (fake_root / "spec").mkdir(parents=True)
    module = fake_root / "spec" / "m.py"
    module.write_text(source)
    monkeypatch.setattr(sys.modules[__name__], "PACKAGE_DIR", fake_root)
    (imp,) = _imports(module)
    assert imp.target == expected
    assert not imp.function_level


def test_a_breach_is_caught_and_named(tmp_path: Path, monkeypatch) -> None:
    fake_root = tmp_path / "conformance"
    for layer in ("spec", "report"):
        (fake_root / layer).mkdir(parents=True)
    (fake_root / "spec" / "m.py").write_text(
        "def f():\n    from conformance.report import w\n"
    )
    monkeypatch.setattr(sys.modules[__name__], "PACKAGE_DIR", fake_root)
    with pytest.raises(AssertionError, match=r"spec/m.py:2 .* spec may not import"):
        test_layers_import_only_the_layers_before_them()
    with pytest.raises(AssertionError, match="lazy"):
        test_function_level_imports_say_why_they_are_lazy()


def _module_level_names(path: Path) -> dict[str, int]:
    """The names a module binds at its top level (assignments, defs, classes)."""
    names: dict[str, int] = {}
    for node in ast.parse(path.read_text("utf-8")).body:
        targets: list[ast.expr] = []
        if isinstance(node, ast.Assign):
            targets = node.targets
        elif isinstance(node, ast.AnnAssign):
            targets = [node.target]
        elif isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            names[node.name] = node.lineno
        for target in targets:
            if isinstance(target, ast.Name):
                names[target.id] = node.lineno
    return names


VOCABULARY_HOMES = ("spec/vocabulary.py", "spec/tolerances.py")


def test_the_spec_vocabulary_is_defined_once() -> None:
    """No module binds again a name that spec/vocabulary.py or
    spec/tolerances.py defines (a state bit, a return code, an operation
    group, a tolerance): it imports it."""
    homes = {PACKAGE_DIR / home for home in VOCABULARY_HOMES}
    owned: dict[str, Path] = {}
    for home in homes:
        for name in _module_level_names(home):
            if not name.startswith("_"):
                owned[name] = home
    again = []
    for path in sorted(PACKAGE_DIR.rglob("*.py")):
        if path in homes:
            continue
        for name, line in _module_level_names(path).items():
            if name in owned:
                home = owned[name].relative_to(PACKAGE_DIR.parent)
                again.append(
                    f"{path.relative_to(PACKAGE_DIR.parent)}:{line} defines {name}, "
                    f"which {home} defines"
                )
    assert not again, "vocabulary defined again:\n" + "\n".join(again)
