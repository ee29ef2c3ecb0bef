"""The FLEET.toml format: the targets of a fleet run, checked up front.

A fleet file has an optional ``[fleet]`` table (a name and the defaults every
target inherits) and one ``[[target]]`` table per arm run::

    [fleet]
    name = "A6 product line"        # default: the file's stem
    level = "strict"                # strict | lenient
    profile = "full"                # a built-in profile or a TOML file
    seed = 1234                     # repeat the generated cases exactly
    quick = false                   # fewer examples (not certifiable)
    rules = ["MID.*"]               # or "MID.*,COMMON.*"; default: all
    exclude_rules = []
    timeout_scale = 1.0
    yes = false                     # see below
    allow_invalid_motions = false
    expect = "known.toml"           # known deviations (--expect)
    job_timeout_s = 3600            # a job still running then is stopped
    reference_model = "six_axis"    # for targets that name no address

    [[target]]
    name = "a6-fw-2.1"              # unique; names the report directory
    reference_model = "six_axis"    # the bundled reference arm ...
    reference_fault = "blocking_motion"  # ... optionally a faulty variant

    [[target]]
    name = "bench-arm"
    common = "corbaloc::10.0.0.7:2809/JARA_ARM_Common"  # an arm by address
    middle = "corbaloc::10.0.0.7:2809/JARA_ARM_Middle"  # (or target_file,
    yes = true                                          #  or naming + rtc)
    arm = "bench-1"                 # optional: its identity (see below)

Every ``[fleet]`` key except ``name`` may be set per target, which wins.
Relative paths (``profile``, ``expect``, ``target_file``, ``file:`` references)
are relative to the fleet file. Their contents are read here and travel with
the plan, so a remote worker needs none of these files.

``yes``: the fleet's jobs run without a terminal, so a run against an arm that
is not the bundled reference cannot ask before its first motion; ``yes = true``
is the fleet author's statement that the arms it names may move.

``arm``: targets with the same identity are the same physical arm and are
never run at once. By default it is the server endpoint (``host:port``) of
the Common reference, or the naming service and component path; each bundled
reference target is its own arm.
"""

from __future__ import annotations

import re
import subprocess
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from jara_idl.ior import iiop_address

from conformance.link.target import TargetError, read_reference, read_target_file
from conformance.report.expectations import ExpectationsError, load_expectations
from conformance.spec.profile import BUILTIN_PROFILES, ProfileError, load_profile
from conformance.spec.rules import load_catalogue
from conformance.spec.verdicts import LEVELS

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

DEFAULT_REFERENCE_MODEL = "six_axis"
# A job (one target's whole run) still running after this is stopped: far
# beyond a full strict run of the reference (minutes), yet it bounds a fleet.
DEFAULT_JOB_TIMEOUT_S = 3600.0
# Listing the reference's models or faults takes well under a second.
LIST_TIMEOUT_S = 60.0
# Target names become directory names and JUnit suite names.
_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")
_SETTINGS: dict[str, type | tuple[type, ...]] = {
    "level": str,
    "profile": str,
    "seed": int,
    "quick": bool,
    "rules": (str, list),
    "exclude_rules": (str, list),
    "timeout_scale": (int, float),
    "yes": bool,
    "allow_invalid_motions": bool,
    "expect": str,
    "job_timeout_s": (int, float),
    "reference_model": str,
}
_TARGET_ONLY: dict[str, type | tuple[type, ...]] = {
    "name": str,
    "reference_fault": str,
    "common": str,
    "middle": str,
    "target_file": str,
    "naming": str,
    "rtc": str,
    "arm": str,
}
_FLEET_KEYS = {"name": str, **_SETTINGS}
_TARGET_KEYS = {**_TARGET_ONLY, **_SETTINGS}


class FleetError(ValueError):
    """The fleet file is wrong: one line that says where and what."""


@dataclass(frozen=True)
class Target:
    """One arm run: what ``jara-conform run`` is told, and the arm's identity.

    ``profile`` is a built-in name, or a file name whose text is
    ``profile_text``; likewise ``expect`` and ``expect_text``.
    """

    name: str
    arm: str
    reference_model: str | None = None
    reference_fault: str | None = None
    common: str | None = None
    middle: str | None = None
    naming: str | None = None
    rtc: str | None = None
    level: str = "strict"
    profile: str | None = None
    profile_text: str | None = None
    expect: str | None = None
    expect_text: str | None = None
    seed: int | None = None
    quick: bool = False
    rules: tuple[str, ...] = ()
    exclude_rules: tuple[str, ...] = ()
    timeout_scale: float = 1.0
    yes: bool = False
    allow_invalid_motions: bool = False
    job_timeout_s: float = DEFAULT_JOB_TIMEOUT_S

    @property
    def bundled(self) -> bool:
        return self.reference_model is not None

    def describe(self) -> str:
        """What the target is, in a few words, for the terminal and the matrix."""
        if self.bundled:
            fault = (
                f" with fault {self.reference_fault}" if self.reference_fault else ""
            )
            return f"bundled reference {self.reference_model}{fault}"
        if self.naming:
            return f"RT component {self.rtc} at {self.naming}"
        return f"{self.common}" + (" (Common only)" if not self.middle else "")

    def run_args(self, job_dir: Path) -> list[str]:
        """The ``jara-conform run`` arguments, its report directory in
        ``job_dir`` (:meth:`write_inputs` puts the profile and expect files
        there first)."""
        args = ["run", "--report-dir", str(job_dir / "report"), "--level", self.level]
        if self.bundled:
            args += ["--reference-model", str(self.reference_model)]
            if self.reference_fault:
                args += ["--reference-fault", self.reference_fault]
        elif self.naming:
            args += ["--naming", str(self.naming), "--rtc", str(self.rtc)]
        else:
            args += ["--common", str(self.common)]
            if self.middle:
                args += ["--middle", self.middle]
        if self.profile:
            args += ["--profile", str(self._input(job_dir, "profile"))]
        if self.expect:
            args += ["--expect", str(self._input(job_dir, "expect"))]
        if self.seed is not None:
            args += ["--seed", str(self.seed)]
        if self.quick:
            args.append("--quick")
        if self.rules:
            args += ["--rules", ",".join(self.rules)]
        if self.exclude_rules:
            args += ["--exclude-rules", ",".join(self.exclude_rules)]
        if self.timeout_scale != 1.0:
            args += ["--timeout-scale", repr(float(self.timeout_scale))]
        if self.yes:
            args.append("--yes")
        if self.allow_invalid_motions:
            args.append("--allow-invalid-motions")
        return args

    def _input(self, job_dir: Path, what: str) -> Path | str:
        name = getattr(self, what)
        if getattr(self, f"{what}_text") is None:
            return name  # a built-in profile
        return job_dir / "inputs" / what / name

    def write_inputs(self, job_dir: Path) -> None:
        """Write the profile and expectation files the run is given."""
        for what in ("profile", "expect"):
            text = getattr(self, f"{what}_text")
            if text is not None:
                path = Path(self._input(job_dir, what))
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_text(text, encoding="utf-8")

    def to_json(self) -> dict[str, Any]:
        data = asdict(self)
        data["rules"], data["exclude_rules"] = (
            list(self.rules),
            list(self.exclude_rules),
        )
        return data

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> Target:
        data = dict(data)
        data["rules"] = tuple(data.get("rules", ()))
        data["exclude_rules"] = tuple(data.get("exclude_rules", ()))
        return cls(**data)


@dataclass(frozen=True)
class Fleet:
    name: str
    source: str
    targets: tuple[Target, ...]

    def to_json(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "source": self.source,
            "targets": [t.to_json() for t in self.targets],
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> Fleet:
        targets = tuple(Target.from_json(t) for t in data["targets"])
        return cls(data["name"], data["source"], targets)

    def get(self, name: str) -> Target:
        for target in self.targets:
            if target.name == name:
                return target
        raise KeyError(name)


def load_fleet(path: str | Path) -> Fleet:
    """Read and check a fleet file; :class:`FleetError` says what is wrong."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        reason = getattr(exc, "strerror", None) or str(exc)
        raise FleetError(f"{path}: cannot read it ({reason})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise FleetError(f"{path}: not valid TOML: {exc}") from None
    return parse_fleet(data, path)


def parse_fleet(data: dict[str, Any], path: Path) -> Fleet:
    """Check the table read from ``path`` (relative paths are taken from
    ``path``'s folder) and build the fleet."""
    stray = sorted(set(data) - {"fleet", "target"})
    if stray:
        raise FleetError(
            f"{path}: unknown table or key {stray[0]!r} (a fleet file has "
            "[fleet] and [[target]] tables)"
        )
    fleet_table = data.get("fleet", {})
    if not isinstance(fleet_table, dict):
        raise FleetError(f"{path}: 'fleet' must be a table ([fleet])")
    _check_keys(path, "[fleet]", fleet_table, _FLEET_KEYS)
    raw_targets = data.get("target")
    if raw_targets is None or raw_targets == []:
        raise FleetError(f"{path}: no [[target]] table: a fleet needs one target")
    if not isinstance(raw_targets, list) or not all(
        isinstance(t, dict) for t in raw_targets
    ):
        raise FleetError(f"{path}: 'target' must be tables ([[target]])")
    defaults = {k: v for k, v in fleet_table.items() if k != "name"}
    targets: list[Target] = []
    names: set[str] = set()
    for index, raw in enumerate(raw_targets, start=1):
        where = f"{path}: target {index}"
        _check_keys(path, f"target {index}", raw, _TARGET_KEYS)
        name = raw.get("name")
        if name is None:
            raise FleetError(f"{where}: needs a name")
        if not _NAME_RE.match(name):
            raise FleetError(
                f"{where}: name {name!r} must be 1-64 letters, digits, '.', '_' "
                "or '-', starting with a letter or digit"
            )
        if name in names:
            raise FleetError(f"{where}: a second target named {name!r}")
        given = [k for k in ("common", "target_file", "naming") if k in raw]
        if given and "reference_model" in raw:
            raise FleetError(
                f"{where}: give reference_model (the bundled arm) or "
                f"{given[0]} (an arm by address), not both"
            )
        names.add(name)
        targets.append(_target(path, f"{path}: target {name!r}", {**defaults, **raw}))
    fleet_name = fleet_table.get("name", path.stem)
    return Fleet(name=fleet_name, source=str(path), targets=tuple(targets))


def _check_keys(
    path: Path, where: str, table: dict, allowed: dict[str, type | tuple[type, ...]]
) -> None:
    for key, value in table.items():
        if key not in allowed:
            raise FleetError(
                f"{path}: {where}: unknown key {key!r} (known: "
                f"{', '.join(sorted(allowed))})"
            )
        expected = allowed[key]
        # bool is an int in Python; a seed or a scale is never true/false.
        if isinstance(value, bool) and expected is not bool:
            ok = False
        else:
            ok = isinstance(value, expected)
        if not ok:
            kinds = expected if isinstance(expected, tuple) else (expected,)
            names = " or ".join(_TYPE_NAMES[k] for k in kinds)
            raise FleetError(f"{path}: {where}: {key!r} must be {names}, not {value!r}")


_TYPE_NAMES = {
    str: "a string",
    int: "an integer",
    float: "a number",
    bool: "true or false",
    list: "a list of strings",
}


def _globs(where: str, key: str, value: str | list) -> tuple[str, ...]:
    items = value.split(",") if isinstance(value, str) else value
    if not all(isinstance(item, str) for item in items):
        raise FleetError(f"{where}: {key!r} must be rule-id globs (strings)")
    return tuple(item.strip() for item in items if item.strip())


def _target(path: Path, where: str, raw: dict[str, Any]) -> Target:

    base = path.parent
    address_keys = [k for k in ("common", "target_file", "naming") if k in raw]
    if len(address_keys) > 1:
        raise FleetError(
            f"{where}: give one address: common, target_file or naming "
            f"(it has {' and '.join(address_keys)})"
        )
    if "middle" in raw and "common" not in raw:
        raise FleetError(f"{where}: 'middle' needs 'common'")
    if ("rtc" in raw) != ("naming" in raw):
        raise FleetError(f"{where}: 'naming' and 'rtc' go together")
    fields: dict[str, Any] = {"name": raw["name"]}
    if address_keys:
        if "reference_fault" in raw:
            raise FleetError(
                f"{where}: 'reference_fault' is for a bundled reference arm, "
                f"not an arm given by {address_keys[0]}"
            )
        fields.update(_address(base, where, raw))
    else:
        fields["reference_model"] = raw.get("reference_model", DEFAULT_REFERENCE_MODEL)
        fields["reference_fault"] = raw.get("reference_fault")
        fields["arm"] = f"reference:{raw['name']}"
    if "arm" in raw:
        fields["arm"] = raw["arm"]
    level = raw.get("level", "strict")
    if level not in LEVELS:
        raise FleetError(f"{where}: level must be strict or lenient, not {level!r}")
    fields["level"] = level
    if "profile" in raw:
        fields.update(_profile(base, where, raw["profile"]))
    if "expect" in raw:
        fields.update(_expect(base, where, raw["expect"]))
    rules = _globs(where, "rules", raw.get("rules", ()))
    exclude = _globs(where, "exclude_rules", raw.get("exclude_rules", ()))
    try:
        load_catalogue().select(rules, exclude)
    except ValueError as exc:
        raise FleetError(f"{where}: {str(exc).replace('--rules ', 'rules ')}") from None
    fields["rules"], fields["exclude_rules"] = rules, exclude
    for key in ("timeout_scale", "job_timeout_s"):
        if key in raw:
            if raw[key] <= 0:
                raise FleetError(f"{where}: {key} must be a positive number")
            fields[key] = float(raw[key])
    for key in ("seed", "quick", "yes", "allow_invalid_motions"):
        if key in raw:
            fields[key] = raw[key]
    if fields.get("seed") is not None and fields["seed"] < 0:
        raise FleetError(f"{where}: seed must not be negative")
    return Target(**fields)


def _address(base: Path, where: str, raw: dict[str, Any]) -> dict[str, Any]:

    if "naming" in raw:
        return {
            "naming": raw["naming"],
            "rtc": raw["rtc"],
            "arm": f"naming:{raw['naming']}/{raw['rtc'].strip('/')}",
        }
    try:
        if "target_file" in raw:
            common, middle = read_target_file(str(_relative(base, raw["target_file"])))
        else:
            common = read_reference(_relative_file_ref(base, raw["common"]))
            middle = (
                read_reference(_relative_file_ref(base, raw["middle"]))
                if "middle" in raw
                else None
            )
    except TargetError as exc:
        raise FleetError(f"{where}: {exc.message}") from None
    return {"common": common, "middle": middle, "arm": arm_of_reference(common)}


def _relative(base: Path, name: str) -> Path:
    path = Path(name).expanduser()
    return path if path.is_absolute() else base / path


def _relative_file_ref(base: Path, ref: str) -> str:
    text = ref.strip()
    if text.lower().startswith("file:") and not text[5:].startswith("//"):
        return f"file:{_relative(base, text[5:])}"
    return text


def _profile(base: Path, where: str, value: str) -> dict[str, Any]:

    if value in BUILTIN_PROFILES:
        return {"profile": value}
    path = _relative(base, value)
    try:
        load_profile(str(path))
    except ProfileError as exc:
        raise FleetError(f"{where}: {exc}") from None
    return {"profile": path.name, "profile_text": path.read_text(encoding="utf-8")}


def _expect(base: Path, where: str, value: str) -> dict[str, Any]:

    path = _relative(base, value)
    try:
        load_expectations(path)
    except ExpectationsError as exc:
        raise FleetError(f"{where}: {exc}") from None
    return {"expect": path.name, "expect_text": path.read_text(encoding="utf-8")}


# -- the identity of an arm given by address -----------------------------------

_CORBALOC_ADDR = re.compile(
    r"^(?:iiop:|:)?(?:\d+\.\d+@)?(?P<host>\[[^\]]+\]|[^:/]+)(?::(?P<port>\d+))?$",
    re.IGNORECASE,
)
_IIOP_DEFAULT_PORT = 2809  # the corbaloc default (CORBA 3, 13.6.10.3)


def arm_of_reference(ref: str) -> str:
    """The server endpoint a reference leads to: two references with the same
    endpoint are objects of one server, and so (here) of one arm.

    ``corbaloc::host:port/key`` gives ``host:port``; an ``IOR:`` its first
    IIOP profile's host and port; ``corbaname:`` the naming service and the
    name. Anything not understood is its own identity (the whole reference).
    """
    text = ref.strip()
    lowered = text.lower()
    if lowered.startswith("corbaloc:"):
        addresses = text[len("corbaloc:") :].split("/", 1)[0]
        endpoint = _endpoint(addresses.split(",")[0])
        return f"iiop:{endpoint}" if endpoint else text
    if lowered.startswith("corbaname:"):
        rest = text[len("corbaname:") :]
        addresses, _, name = rest.partition("#")
        endpoint = _endpoint(addresses.split("/", 1)[0].split(",")[0])
        return f"corbaname:{endpoint or addresses}#{name}"
    if lowered.startswith("ior:"):
        endpoint = ior_endpoint(text)
        return f"iiop:{endpoint}" if endpoint else text
    return text


def _endpoint(address: str) -> str | None:
    match = _CORBALOC_ADDR.match(address.strip())
    if not match:
        return None
    port = int(match.group("port") or _IIOP_DEFAULT_PORT)
    return f"{match.group('host').lower()}:{port}"


def ior_endpoint(ior: str) -> str | None:
    """``host:port`` of the first IIOP profile of a stringified IOR, or None."""
    address = iiop_address(ior)
    return None if address is None else f"{address[0].lower()}:{address[1]}"


# -- names only the bundled reference knows -----------------------------------


def check_reference_names(fleet: Fleet, python: str = sys.executable) -> None:
    """Check the bundled models and faults the fleet names, by asking the
    reference arm's program (the suite never imports it)."""
    wanted = {
        "model": {t.reference_model for t in fleet.targets if t.reference_model},
        "fault": {t.reference_fault for t in fleet.targets if t.reference_fault},
    }
    for kind, names in wanted.items():
        if not names:
            continue
        known = _listed(python, f"--list-{kind}s")
        for target in fleet.targets:
            name = getattr(target, f"reference_{kind}")
            if name and name not in known:
                raise FleetError(
                    f"{fleet.source}: target {target.name!r}: unknown reference "
                    f"{kind} {name!r} (known: {', '.join(sorted(known))})"
                )


def _listed(python: str, option: str) -> set[str]:
    cmd = [python, "-m", "reference_impl", option]
    try:
        done = subprocess.run(
            cmd,
            capture_output=True,
            text=True,
            timeout=LIST_TIMEOUT_S,
            stdin=subprocess.DEVNULL,
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise FleetError(
            f"cannot ask the reference arm ({' '.join(cmd)}): {exc}"
        ) from None
    if done.returncode != 0:
        last = (done.stderr.strip().splitlines() or ["no output"])[-1]
        raise FleetError(f"the reference arm cannot list {option[7:]}: {last}")
    return {line.split("\t", 1)[0] for line in done.stdout.splitlines() if line}
