"""What the IDL listing itself says, read from its text: constants, enums, operations.

The three IDL files of ``jara_idl`` are the spec's own listing. Their constants
(the return codes, the state bits), their enums (the alarm types) and their
operations (name, interface, parameter directions) are read here, once per
process, from the text, so that nobody types them again and nothing has to
compile the stubs to know them. :mod:`conformance.spec.vocabulary` gives them
their names for the rest of the suite.
"""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass

import jara_idl

_CONST = re.compile(r"\bconst\s+\w+\s+(\w+)\s*=\s*(-?(?:0x[0-9A-Fa-f]+|\d+))\s*;")
_ENUM = re.compile(r"\benum\s+(\w+)\s*\{([^}]*)\}")
_INTERFACE = re.compile(r"\binterface\s+(\w+)\s*\{(.*?)\}\s*;", re.S)
_OPERATION = re.compile(r"\bRETURN_ID\s+(\w+)\s*\(([^)]*)\)\s*;", re.S)
_LINE_COMMENT = re.compile(r"//[^\n]*")
_BLOCK_COMMENT = re.compile(r"/\*.*?\*/", re.S)
# The interface names of the listing, by the suite's short name for them.
INTERFACE_NAMES = {
    "common": "ManipulatorCommonInterface_Common",
    "middle": "ManipulatorCommonInterface_Middle",
}


@dataclass(frozen=True)
class Operation:
    name: str
    interface: str  # "common" or "middle"
    directions: tuple[str, ...]  # "in" / "out" / "inout", one per parameter

    @property
    def reads_only(self) -> bool:
        """True for a getter: every parameter is an out-parameter."""
        return bool(self.directions) and set(self.directions) == {"out"}


@dataclass(frozen=True)
class Listing:
    constants: dict[str, int]
    constant_comments: dict[str, str]  # a constant's trailing // comment
    enums: dict[str, tuple[str, ...]]
    operations: tuple[Operation, ...]  # in the listing's order

    def operations_of(self, interface: str) -> tuple[str, ...]:
        return tuple(op.name for op in self.operations if op.interface == interface)


def _text(name: str) -> str:
    return (jara_idl.IDL_DIR / name).read_text("utf-8")


def _parse(texts: list[str]) -> Listing:
    constants: dict[str, int] = {}
    comments: dict[str, str] = {}
    enums: dict[str, tuple[str, ...]] = {}
    operations: list[Operation] = []
    by_name = {name: short for short, name in INTERFACE_NAMES.items()}
    for raw in texts:
        for line in raw.splitlines():
            found = _CONST.search(line)
            if found:
                name, value = found.group(1), found.group(2)
                constants[name] = int(value, 0)
                comment = line.partition("//")[2].strip()
                if comment:
                    comments[name] = comment
        text = _BLOCK_COMMENT.sub("", _LINE_COMMENT.sub("", raw))
        for found in _ENUM.finditer(text):
            members = [m.strip() for m in found.group(2).split(",") if m.strip()]
            enums[found.group(1)] = tuple(members)
        for found in _INTERFACE.finditer(text):
            interface = by_name.get(found.group(1))
            if interface is None:
                continue
            for op in _OPERATION.finditer(found.group(2)):
                params = [p.split() for p in op.group(2).split(",") if p.strip()]
                operations.append(
                    Operation(op.group(1), interface, tuple(p[0] for p in params))
                )
    return Listing(constants, comments, enums, tuple(operations))


@functools.cache
def listing() -> Listing:
    """The listing of the three packaged IDL files (read once per process)."""
    return _parse([_text(name) for name in jara_idl.IDL_FILES])
