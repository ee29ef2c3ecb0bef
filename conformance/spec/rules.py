"""The rule catalogue: every rule id of the spec, with its sentence and scope.

The data lives in ``rules.toml`` beside this module (packaged with it); this
module reads it once, checks it, and answers questions about it: which rules a
glob selects, which rules concern an operation, which spec id a finer project
id (``MID.SPEED.2.joint``) belongs to.
"""

from __future__ import annotations

import fnmatch
import functools
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from importlib import resources
from typing import Any

from conformance.spec.idl_listing import listing

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

ORIGINS = ("original", "ruling")
NEEDS = ("middle", "gripper", "data_ports", "operator_or_alarm")
_FIELDS = (
    "id",
    "section",
    "title",
    "sentence",
    "operations",
    "origin",
    "lenient",
    "needs",
)
# Fields a rule may leave out (``subject`` defaults to ``operations``).
_OPTIONAL_FIELDS = ("subject",)


class CatalogueError(ValueError):
    """The packaged rules.toml is malformed (a bug of the suite, not the user's)."""


@dataclass(frozen=True)
class Rule:
    """One rule of the spec.

    ``operations`` are IDL operation names (groups already expanded);
    ``origin`` is "original" or "ruling"; ``lenient`` lists the lenient
    alternatives the spec names; ``needs`` what the target must have for the
    rule to apply in full ("middle", "gripper", "data_ports",
    "operator_or_alarm").

    ``subject`` are the operations whose replies the rule is about: a reply of
    one of them that is no code at all (a CORBA exception, a reserved code)
    may fail the rule. Every other operation of ``operations`` is a means of
    the rule's evidence (a getState that reads the bits of a servoOFF rule):
    such a reply blocks the rule instead (``error``, ``blocked_by``). An empty
    subject makes every operation a means (RET.2, RET.3, the data-port rules).
    """

    id: str
    section: str
    title: str
    sentence: str
    operations: tuple[str, ...]
    origin: str
    lenient: tuple[str, ...]
    needs: tuple[str, ...]
    subject: tuple[str, ...] = ()

    @property
    def is_ruling(self) -> bool:
        return self.origin == "ruling"


class Catalogue:
    """The rules in spec order, with look-ups by id, glob and operation."""

    def __init__(self, rules: Iterable[Rule]) -> None:
        self.rules: tuple[Rule, ...] = tuple(rules)
        self._by_id = {rule.id: rule for rule in self.rules}
        if len(self._by_id) != len(self.rules):
            raise CatalogueError("the catalogue holds a rule id twice")

    def get(self, rule_id: str) -> Rule:
        try:
            return self._by_id[rule_id]
        except KeyError:
            raise KeyError(
                f"unknown rule id {rule_id!r}: the spec's ids look like "
                f"'MID.FLOW.3' (see 'jara-conform list')"
            ) from None

    def __contains__(self, rule_id: object) -> bool:
        return rule_id in self._by_id

    def __iter__(self):
        return iter(self.rules)

    def __len__(self) -> int:
        return len(self.rules)

    def ids(self) -> list[str]:
        return [rule.id for rule in self.rules]

    def select(
        self, include: Sequence[str] = (), exclude: Sequence[str] = ()
    ) -> list[Rule]:
        """The rules whose id matches an include glob and no exclude glob.

        An empty ``include`` selects every rule. Globs are fnmatch patterns on
        ids, case-sensitive as the ids are. An include glob that matches no
        rule is a mistake of the user (a typo would silently test nothing), so
        it raises ValueError naming the glob.
        """
        include = [glob.strip() for glob in include if glob.strip()]
        exclude = [glob.strip() for glob in exclude if glob.strip()]
        ids = self.ids()
        for glob in include:
            if not fnmatch.filter(ids, glob):
                raise ValueError(
                    f"--rules {glob!r} matches no rule id "
                    f"(ids look like 'MID.FLOW.3'; globs like 'MID.FLOW.*')"
                )
        chosen = []
        for rule in self.rules:
            if include and not any(_match(rule.id, g) for g in include):
                continue
            if any(_match(rule.id, g) for g in exclude):
                continue
            chosen.append(rule)
        return chosen

    def rules_for_operation(self, op: str) -> list[Rule]:
        if op not in operation_groups()["all"]:
            raise KeyError(f"{op!r} is not an operation of the JARA_ARM interfaces")
        return [rule for rule in self.rules if op in rule.operations]


def _match(rule_id: str, glob: str) -> bool:
    return fnmatch.fnmatchcase(rule_id, glob)


def _expand(ops: Iterable[str], groups: dict[str, tuple[str, ...]]) -> tuple[str, ...]:
    out: list[str] = []
    for name in ops:
        members = groups[name[1:]] if name.startswith("@") else (name,)
        out.extend(m for m in members if m not in out)
    return tuple(out)


def _parse(data: dict[str, Any]) -> tuple[Catalogue, dict[str, tuple[str, ...]]]:
    raw_groups = data.get("groups", {})
    # Which interface declares each operation is the IDL listing's to say.
    idl = listing()
    groups = {name: idl.operations_of(name) for name in ("common", "middle")}
    for name, ops in raw_groups.items():
        if name in groups:
            raise CatalogueError(f"group {name!r} is the IDL's; rules.toml repeats it")
        groups[name] = tuple(ops)
    groups["all"] = groups["common"] + groups["middle"]
    known = set(groups["all"])
    for name, ops in groups.items():
        stray = sorted(set(ops) - known)
        if stray:
            raise CatalogueError(f"group {name!r} names unknown operations {stray}")
    rules = []
    for entry in data.get("rule", []):
        missing = [f for f in _FIELDS if f not in entry]
        extra = sorted(set(entry) - set(_FIELDS) - set(_OPTIONAL_FIELDS))
        if missing or extra:
            raise CatalogueError(
                f"rule {entry.get('id', '?')}: missing {missing}, unknown {extra}"
            )
        operations = _expand(entry["operations"], groups)
        for name in (*entry["operations"], *entry.get("subject", ())):
            if name.startswith("@") and name[1:] not in groups:
                raise CatalogueError(f"rule {entry['id']}: unknown group {name}")
            if not name.startswith("@") and name not in known:
                raise CatalogueError(f"rule {entry['id']}: unknown operation {name}")
        subject = _expand(entry.get("subject", entry["operations"]), groups)
        beyond = sorted(set(subject) - set(operations))
        if beyond:
            raise CatalogueError(
                f"rule {entry['id']}: subject names operations it does not "
                f"concern: {beyond}"
            )
        if entry["origin"] not in ORIGINS:
            raise CatalogueError(f"rule {entry['id']}: origin {entry['origin']!r}")
        stray_needs = sorted(set(entry["needs"]) - set(NEEDS))
        if stray_needs:
            raise CatalogueError(f"rule {entry['id']}: unknown needs {stray_needs}")
        rules.append(
            Rule(
                id=entry["id"],
                section=entry["section"],
                title=entry["title"],
                sentence=entry["sentence"],
                operations=operations,
                origin=entry["origin"],
                lenient=tuple(entry["lenient"]),
                needs=tuple(entry["needs"]),
                subject=subject,
            )
        )
    return Catalogue(rules), groups


@functools.cache
def _loaded() -> tuple[Catalogue, dict[str, tuple[str, ...]]]:
    text = resources.files("conformance.spec").joinpath("rules.toml").read_text("utf-8")
    return _parse(tomllib.loads(text))


def load_catalogue() -> Catalogue:
    """The packaged catalogue (read once per process)."""
    return _loaded()[0]


def operation_groups() -> dict[str, tuple[str, ...]]:
    """The operation groups: ``common`` and ``middle`` (from the IDL listing),
    ``all``, and the groups of rules.toml. Named for the rest of the suite by
    :mod:`conformance.spec.vocabulary`."""
    return _loaded()[1]


def interface_of(op: str) -> str:
    """The interface ("common" or "middle") that declares ``op``."""
    groups = operation_groups()
    if op in groups["common"]:
        return "common"
    if op in groups["middle"]:
        return "middle"
    raise KeyError(f"{op!r} is not an operation of the JARA_ARM interfaces")


def base_rule_id(case_rule_id: str) -> str:
    """The spec id a project id belongs to: itself, or the id it refines.

    Project ids may refine a spec id as ``ID.suffix`` (``MID.SPEED.2.joint``
    belongs to ``MID.SPEED.2``). The longest spec id that is the project id or
    a dotted prefix of it wins, so ``MID.PTP.J.1`` is never read as a
    refinement of some shorter id.
    """
    catalogue = load_catalogue()
    if case_rule_id in catalogue:
        return case_rule_id
    parts = case_rule_id.split(".")
    for end in range(len(parts) - 1, 0, -1):
        candidate = ".".join(parts[:end])
        if candidate in catalogue:
            return candidate
    raise KeyError(
        f"{case_rule_id!r} is neither a rule id of the spec nor a refinement "
        f"'ID.suffix' of one"
    )
