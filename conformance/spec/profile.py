"""What a vendor declares about an arm: optional operations, envelope, operators.

A profile is a built-in name (``full``, ``no-gripper``, ``joint-only``,
``servo-level``) or a TOML file. A file names a built-in it extends and adds
to it; every key is optional except that the file must be a table::

    name = "acme-a6"                  # default: the file's stem
    extends = "no-gripper"            # a built-in; default "full"
    optional_operations = ["goHome"]  # added to the built-in's optional ones
    operator_rules = ["COMMON.ALARM.1"]  # rule-id globs that need an operator
    queue_depth = 16                  # the motion queue's depth, if known
    feedback_noise = 1e-5             # rad or m (COMMON.FB.2); default 1e-6
    cmd_cycle_unit = "ms"             # unit of ManipInfo.cmdCycle: ms, us or s
    interfaces = ["common", "middle"] # ["common"] for a servo-level component
    data_ports = false                # whether the section-4 data ports exist

    [envelope]                        # where the suite may move the arm
    joint_box = [[-0.5, 0.5], [-0.3, 0.3]]  # [lower, upper] per arm axis
    workspace_box = [[0.2, 0.6], [-0.3, 0.3], [0.1, 0.5]]  # x, y, z (m)
    speed_ratio_cap_percent = 20      # never set a speed ratio above this
    max_step_rad = 0.2                # largest step from the start pose

Without ``joint_box`` the suite stays inside the arm's own joint soft limits
as it reads them at the start; without ``workspace_box`` no Cartesian bound
is known. ``conformance/spec/profiles/example.toml`` is a complete example.
"""

from __future__ import annotations

import fnmatch
import math
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import jara_idl

from conformance.spec.rules import load_catalogue
from conformance.spec.vocabulary import ALL_OPERATIONS

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

# Conservative for an arm the suite knows nothing about.
DEFAULT_SPEED_RATIO_CAP_PERCENT = 20
DEFAULT_MAX_STEP_RAD = 0.2
DEFAULT_FEEDBACK_NOISE_RAD = 1e-6  # rad or m; the spec's default (COMMON.FB.2)
CMD_CYCLE_UNITS_S = {"ms": 1e-3, "us": 1e-6, "s": 1.0}
DEFAULT_CMD_CYCLE_UNIT = "ms"  # the spec's Ruling on ManipInfo.cmdCycle
INTERFACES = ("common", "middle")


@dataclass(frozen=True)
class Envelope:
    """Where the suite may take the arm.

    ``joint_box``: (lower, upper) per arm axis the suite may command inside;
    None means the arm's soft limits as read at the start. ``workspace_box``:
    x, y, z ranges in m in the robot frame; None means no bound is known.
    ``speed_ratio_cap_percent``: the suite never sets a higher speed ratio.
    ``max_step_rad``: the largest joint step (rad or m) a generated motion
    may take from the start pose.
    """

    joint_box: tuple[tuple[float, float], ...] | None = None
    workspace_box: (
        tuple[tuple[float, float], tuple[float, float], tuple[float, float]] | None
    ) = None
    speed_ratio_cap_percent: int = DEFAULT_SPEED_RATIO_CAP_PERCENT
    max_step_rad: float = DEFAULT_MAX_STEP_RAD


@dataclass(frozen=True)
class Profile:
    name: str
    optional_operations: frozenset[str] = frozenset()
    operator_rules: tuple[str, ...] = ()
    envelope: Envelope = field(default_factory=Envelope)
    queue_depth: int | None = None
    feedback_noise: float = DEFAULT_FEEDBACK_NOISE_RAD
    cmd_cycle_unit_s: float = CMD_CYCLE_UNITS_S[DEFAULT_CMD_CYCLE_UNIT]
    interfaces: frozenset[str] = frozenset(INTERFACES)
    data_ports: bool = False
    source: str = "built-in"

    def is_optional(self, op: str) -> bool:
        return op in self.optional_operations

    def needs_operator(self, rule_id: str) -> bool:
        return any(fnmatch.fnmatchcase(rule_id, glob) for glob in self.operator_rules)

    @property
    def has_middle(self) -> bool:
        return "middle" in self.interfaces

    def to_json(self) -> dict:
        """The report's ``profile`` entry: the name and what it made optional."""
        return {
            "name": self.name,
            "optional": sorted(self.optional_operations),
            "source": self.source,
        }


class ProfileError(ValueError):
    """A profile that cannot be used, with a one-line message for the user."""


_GRIPPER = jara_idl.GRIPPER_OPERATIONS
_CARTESIAN_AND_FRAME = jara_idl.CARTESIAN_AND_FRAME_OPERATIONS

_BUILTINS: dict[str, Profile] = {
    "full": Profile(name="full"),
    "no-gripper": Profile(name="no-gripper", optional_operations=_GRIPPER),
    "joint-only": Profile(name="joint-only", optional_operations=_CARTESIAN_AND_FRAME),
    "servo-level": Profile(
        name="servo-level", interfaces=frozenset({"common"}), data_ports=True
    ),
}
BUILTIN_PROFILES: tuple[str, ...] = tuple(_BUILTINS)

_TOP_KEYS = {
    "name": str,
    "extends": str,
    "optional_operations": list,
    "operator_rules": list,
    "queue_depth": int,
    "feedback_noise": float,
    "cmd_cycle_unit": str,
    "interfaces": list,
    "data_ports": bool,
    "envelope": dict,
}
_ENVELOPE_KEYS = {
    "joint_box": list,
    "workspace_box": list,
    "speed_ratio_cap_percent": int,
    "max_step_rad": float,
}
_TYPE_NAMES = {
    str: "a string",
    list: "a list",
    int: "an integer",
    float: "a number",
    bool: "true or false",
    dict: "a table",
}


def load_profile(name_or_path: str | None) -> Profile:
    """The profile named (a built-in) or read from a TOML file; None is "full"."""
    if name_or_path is None:
        return _BUILTINS["full"]
    if name_or_path in _BUILTINS:
        return _BUILTINS[name_or_path]
    path = Path(name_or_path)
    if not path.exists():
        raise ProfileError(
            f"profile {name_or_path!r} is neither a built-in "
            f"({', '.join(BUILTIN_PROFILES)}) nor an existing file"
        )
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ProfileError(f"profile file {path} cannot be read: {exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        # The message carries "(at line N, column M)".
        raise ProfileError(f"profile file {path} is not valid TOML: {exc}") from None
    return _from_table(data, path)


def _where(path: Path, key: str) -> str:
    return f"profile file {path}: {key}"


def _check_type(path: Path, key: str, value: Any, expected: type) -> None:
    ok = isinstance(value, expected)
    if expected is int or expected is float:
        ok = isinstance(value, (int, float) if expected is float else int)
        ok = ok and not isinstance(value, bool)
    if not ok:
        raise ProfileError(
            f"{_where(path, key)} must be {_TYPE_NAMES[expected]}, "
            f"not {type(value).__name__} {value!r}"
        )


def _check_keys(path: Path, table: dict, allowed: dict, prefix: str = "") -> None:
    for key, value in table.items():
        if key not in allowed:
            raise ProfileError(
                f"profile file {path}: unknown key '{prefix}{key}' "
                f"(known: {', '.join(allowed)})"
            )
        _check_type(path, prefix + key, value, allowed[key])


def _strings(path: Path, key: str, values: list) -> list[str]:
    for value in values:
        if not isinstance(value, str):
            raise ProfileError(f"{_where(path, key)} must list strings, not {value!r}")
    return values


def _ranges(path: Path, key: str, values: list) -> tuple[tuple[float, float], ...]:
    out = []
    for i, pair in enumerate(values):
        numeric = isinstance(pair, list) and len(pair) == 2
        numeric = numeric and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in pair
        )
        if not numeric:
            raise ProfileError(
                f"{_where(path, key)}[{i}] must be [lower, upper], not {pair!r}"
            )
        lower, upper = float(pair[0]), float(pair[1])
        if not (math.isfinite(lower) and math.isfinite(upper)) or lower > upper:
            raise ProfileError(
                f"{_where(path, key)}[{i}] must hold finite lower <= upper, "
                f"not {pair!r}"
            )
        out.append((lower, upper))
    return tuple(out)


def _envelope(path: Path, table: dict, base: Envelope) -> Envelope:
    _check_keys(path, table, _ENVELOPE_KEYS, prefix="envelope.")
    env = base
    if "joint_box" in table:
        box = _ranges(path, "envelope.joint_box", table["joint_box"])
        if not box:
            raise ProfileError(f"{_where(path, 'envelope.joint_box')} is empty")
        env = replace(env, joint_box=box)
    if "workspace_box" in table:
        box = _ranges(path, "envelope.workspace_box", table["workspace_box"])
        if len(box) != 3:
            raise ProfileError(
                f"{_where(path, 'envelope.workspace_box')} must give three "
                f"ranges (x, y, z), not {len(box)}"
            )
        env = replace(env, workspace_box=(box[0], box[1], box[2]))
    if "speed_ratio_cap_percent" in table:
        cap = table["speed_ratio_cap_percent"]
        if not 1 <= cap <= 100:
            raise ProfileError(
                f"{_where(path, 'envelope.speed_ratio_cap_percent')} must be "
                f"1 to 100, not {cap}"
            )
        env = replace(env, speed_ratio_cap_percent=cap)
    if "max_step_rad" in table:
        step = float(table["max_step_rad"])
        if not (math.isfinite(step) and step > 0):
            raise ProfileError(
                f"{_where(path, 'envelope.max_step_rad')} must be positive, not {step}"
            )
        env = replace(env, max_step_rad=step)
    return env


def _from_table(data: dict, path: Path) -> Profile:
    _check_keys(path, data, _TOP_KEYS)
    extends = data.get("extends", "full")
    if extends not in _BUILTINS:
        raise ProfileError(
            f"{_where(path, 'extends')} must name a built-in profile "
            f"({', '.join(BUILTIN_PROFILES)}), not {extends!r}"
        )
    base = _BUILTINS[extends]
    name = data.get("name", path.stem).strip()
    if not name:
        raise ProfileError(f"{_where(path, 'name')} is empty")

    optional = _strings(
        path, "optional_operations", data.get("optional_operations", [])
    )
    unknown = [op for op in optional if op not in ALL_OPERATIONS]
    if unknown:
        raise ProfileError(
            f"{_where(path, 'optional_operations')} names unknown operation(s) "
            f"{', '.join(unknown)} (operations are IDL names such as 'goHome')"
        )

    operator_rules = _strings(path, "operator_rules", data.get("operator_rules", []))
    ids = load_catalogue().ids()
    for glob in operator_rules:
        if not fnmatch.filter(ids, glob):
            raise ProfileError(
                f"{_where(path, 'operator_rules')} glob {glob!r} matches no rule id"
            )

    interfaces = base.interfaces
    if "interfaces" in data:
        chosen = _strings(path, "interfaces", data["interfaces"])
        if "common" not in chosen or not set(chosen) <= set(INTERFACES):
            raise ProfileError(
                f'{_where(path, "interfaces")} must be ["common"] or '
                f'["common", "middle"], not {chosen!r}'
            )
        interfaces = frozenset(chosen)

    queue_depth = data.get("queue_depth", base.queue_depth)
    if queue_depth is not None and queue_depth < 1:
        raise ProfileError(f"{_where(path, 'queue_depth')} must be >= 1")

    noise = float(data.get("feedback_noise", base.feedback_noise))
    if not (math.isfinite(noise) and noise >= 0):
        raise ProfileError(f"{_where(path, 'feedback_noise')} must be >= 0")

    unit_s = base.cmd_cycle_unit_s
    if "cmd_cycle_unit" in data:
        unit = data["cmd_cycle_unit"]
        if unit not in CMD_CYCLE_UNITS_S:
            raise ProfileError(
                f"{_where(path, 'cmd_cycle_unit')} must be one of "
                f"{', '.join(CMD_CYCLE_UNITS_S)}, not {unit!r}"
            )
        unit_s = CMD_CYCLE_UNITS_S[unit]

    envelope = _envelope(path, data.get("envelope", {}), base.envelope)
    return Profile(
        name=name,
        optional_operations=base.optional_operations | frozenset(optional),
        operator_rules=base.operator_rules + tuple(operator_rules),
        envelope=envelope,
        queue_depth=queue_depth,
        feedback_noise=noise,
        cmd_cycle_unit_s=unit_s,
        interfaces=interfaces,
        data_ports=data.get("data_ports", base.data_ports),
        source=str(path),
    )


# The bundled reference is simulated and may use its full range (issue 4):
# the suite moves it faster than an unknown arm, which keeps a run short.
BUNDLED_REFERENCE_SPEED_RATIO_CAP_PERCENT = 50


def for_bundled_reference(profile: Profile) -> Profile:
    """The default profile with the envelope the bundled reference allows."""
    envelope = replace(
        profile.envelope,
        speed_ratio_cap_percent=max(
            profile.envelope.speed_ratio_cap_percent,
            BUNDLED_REFERENCE_SPEED_RATIO_CAP_PERCENT,
        ),
    )
    return replace(profile, envelope=envelope)
