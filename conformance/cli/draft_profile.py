"""``jara-conform draft-profile SOURCE [-o FILE]``: a vendor profile drafted
from what an arm answered in one run, for the vendor to review.

SOURCE is a run's report directory, its ``report.json`` or its
``trace.mcap``. The draft (the TOML format of :mod:`conformance.spec.profile`)
extends the built-in nearest to what the arm left ``NOT_IMPLEMENTED`` and
adds:

- ``optional_operations``: every operation that answered ``NOT_IMPLEMENTED``
  (-6) to each of its calls in the run (from the trace; without one, those a
  case's verdict rested on, from the Judge's basis notes in report.json); an
  operation that answered it only sometimes is named in a comment, not made
  optional (RET.3: always or never);
- ``cmd_cycle_unit``, with ManipInfo's ``cmdCycle`` in its comment;
- ``queue_depth``, when the queue case saw the queue fill;
- ``[envelope] joint_box``: the joint soft limits the arm reported at the
  start of the run, for the vendor to narrow.

Every line says in a comment where it came from, and the header says that it
is a draft. It is never applied on its own: a run reads a profile only from
``--profile FILE``. Nothing is called and nothing moves: the draft is made
from the files alone. Without ``-o`` it is printed; ``-o`` never overwrites a
file. Bad input is one line and exit 2.
"""

from __future__ import annotations

import math
import re
import tempfile
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from conformance import __version__
from conformance.report import REPORT_JSON, TRACE_MCAP
from conformance.report.json_report import (
    VERIFIER_KIND,
    ReportError,
    load_report,
    write_text_atomic,
)
from conformance.report.mcap_trace import TraceError, read_trace
from conformance.spec.ladder import Basis, StopBasis
from conformance.spec.profile import (
    BUILTIN_PROFILES,
    DEFAULT_CMD_CYCLE_UNIT,
    ProfileError,
    load_profile,
)
from conformance.spec.vocabulary import (
    ALL_OPERATIONS,
    GRIPPER_OPERATIONS,
    NOT_IMPLEMENTED,
    OK,
)
from conformance.suite import console

EXIT_OK = 0
EXIT_USAGE = 2
COMMAND = "jara-conform draft-profile"
# The known-state baseline's calls carry this case id (suite/plugin.py).
RUN_START_CASE = "run:start"
SOFT_LIMIT_GETTER = "getSoftLimitJoint"
# The queue case's note (conformance/cases/test_s1_2_state_bits.py).
QUEUE_NOTE = re.compile(r"^MID\.MOVE\.3: the queue took (\d+) motions$")
# The built-ins a draft may extend by what the arm left NOT_IMPLEMENTED;
# servo-level is chosen by the target (no Middle object, data ports judged).
MOTION_LEVEL_PROFILES = tuple(p for p in BUILTIN_PROFILES if p != "servo-level")
SERVO_LEVEL = "servo-level"
_NAME_CHARS = re.compile(r"[^a-z0-9]+")


class DraftError(Exception):
    """An input the draft cannot be made from (one line for the user)."""


@dataclass
class Evidence:
    """What one run shows of the arm, and where each piece came from."""

    report_path: Path
    report: dict
    trace_path: Path | None = None
    # op -> (NOT_IMPLEMENTED replies, replies with a code)
    replies: dict[str, tuple[int, int]] = field(default_factory=dict)
    # op -> the cases whose verdict rested on its NOT_IMPLEMENTED reply
    rested_on: dict[str, list[str]] = field(default_factory=dict)
    soft_limits: list[tuple[float, float]] | None = None
    soft_limits_from: str = ""
    queue_took: int | None = None
    queue_case: str = ""

    @property
    def manip_info(self) -> dict:
        return (self.report.get("target") or {}).get("manip_info") or {}

    def always_not_implemented(self) -> list[str]:
        """The operations that answered NOT_IMPLEMENTED to every call."""
        if self.trace_path is not None:
            ops = [op for op, (ni, n) in self.replies.items() if n and ni == n]
        else:
            ops = list(self.rested_on)
        return [op for op in ALL_OPERATIONS if op in ops]

    def sometimes_not_implemented(self) -> list[str]:
        return [
            op
            for op in ALL_OPERATIONS
            if op in self.replies and 0 < self.replies[op][0] < self.replies[op][1]
        ]


# -- reading the run --------------------------------------------------------------


def _locate(source: Path) -> tuple[Path, Path | None]:
    """(report.json, trace.mcap or None) of a directory, a report or a trace."""
    if source.is_dir():
        report, trace = source / REPORT_JSON, source / TRACE_MCAP
    elif source.is_file() and source.suffix == ".mcap":
        report, trace = source.parent / REPORT_JSON, source
    elif source.is_file():
        report, trace = source, source.parent / TRACE_MCAP
    else:
        raise DraftError(f"{source}: no such file or directory")
    if not report.is_file() and source.suffix != ".mcap":
        raise DraftError(f"{source}: no {REPORT_JSON} there (give a run's report)")
    return report, trace if trace.is_file() else None


def read_evidence(source: str | Path) -> Evidence:
    report_path, trace_path = _locate(Path(source))
    trace = None
    if trace_path is not None:
        try:
            trace = read_trace(trace_path)
        except TraceError as exc:
            raise DraftError(f"{trace_path}: {exc}") from None
    if report_path.is_file():
        try:
            report = load_report(report_path)
        except ReportError as exc:
            raise DraftError(str(exc)) from None
    elif trace is not None and trace.report is not None:
        report, report_path = trace.report, trace_path
    else:
        raise DraftError(
            f"{source}: the trace holds no report (the run did not end) and no "
            f"{REPORT_JSON} is beside it"
        )
    if report.get("kind") == VERIFIER_KIND:
        raise DraftError(
            f"{report_path} is a protocol verifier's report: it judged traffic, "
            "not an arm the suite tested (give a report of jara-conform run)"
        )
    if not isinstance(report.get("rules"), list):
        raise DraftError(f"{report_path} has no list of rules: not a run's report")
    evidence = Evidence(report_path, report, trace_path if trace else None)
    _from_report(evidence)
    if trace is not None:
        _from_trace(evidence, trace.calls)
    return evidence


def _from_report(evidence: Evidence) -> None:
    for rule in evidence.report["rules"]:
        for case in rule.get("cases") or []:
            for note in case.get("notes") or []:
                basis = StopBasis.parse(note)
                if basis is not None and basis.operation is not None:
                    if basis.kind in (Basis.NOT_IMPLEMENTED, Basis.OPTIONAL):
                        cases = evidence.rested_on.setdefault(basis.operation, [])
                        if case["id"] not in cases:
                            cases.append(case["id"])
                match = QUEUE_NOTE.match(note)
                if match and evidence.queue_took is None:
                    evidence.queue_took = int(match[1])
                    evidence.queue_case = case["id"]


def _from_trace(evidence: Evidence, calls: list[dict]) -> None:
    counts: Counter[str] = Counter()
    not_implemented: Counter[str] = Counter()
    limits: list[tuple[float, float]] | None = None
    for call in calls:
        op, code = call.get("op"), call.get("code")
        if op not in ALL_OPERATIONS or code is None:
            continue
        counts[op] += 1
        not_implemented[op] += code == NOT_IMPLEMENTED
        if op == SOFT_LIMIT_GETTER and code == OK and limits is None:
            limits = _ranges(call.get("outs"))
            if limits is not None:
                at_start = call.get("case_id") == RUN_START_CASE
                evidence.soft_limits_from = (
                    "at the start of the run"
                    if at_start
                    else f"first in case {call.get('case_id')}"
                )
    evidence.replies = {op: (not_implemented[op], counts[op]) for op in counts}
    evidence.soft_limits = limits


def _ranges(outs) -> list[tuple[float, float]] | None:
    """getSoftLimitJoint's ranges as the trace holds them, if well-formed."""
    if not isinstance(outs, list) or len(outs) != 1 or not isinstance(outs[0], list):
        return None
    out = []
    for item in outs[0]:
        if not isinstance(item, dict):
            return None
        lower, upper = item.get("lower"), item.get("upper")
        if not all(
            isinstance(v, (int, float)) and not isinstance(v, bool)
            for v in (lower, upper)
        ):
            return None
        out.append((float(lower), float(upper)))
    return out or None


# -- the draft ----------------------------------------------------------------------


def _base(evidence: Evidence, missing: list[str]) -> tuple[str, str]:
    """The built-in to extend, and why."""
    target = evidence.report.get("target") or {}
    ports_judged = any(
        rule["id"].startswith("PORT.")
        and rule["verdict"] in ("pass", "warning", "fail")
        for rule in evidence.report["rules"]
    )
    if not target.get("middle") and ports_judged:
        return SERVO_LEVEL, "the run had no Middle object and judged the data ports"
    best, covered = "full", 0
    for name in MOTION_LEVEL_PROFILES:
        overlap = len(load_profile(name).optional_operations & set(missing))
        if overlap > covered:
            best, covered = name, overlap
    if best == "full":
        return (
            best,
            "the arm left none of a built-in's optional operations NOT_IMPLEMENTED",
        )
    optional = sorted(load_profile(best).optional_operations)
    seen = [op for op in optional if op in missing]
    rest = [op for op in optional if op not in missing]
    why = f"it makes optional what the arm answered NOT_IMPLEMENTED: {', '.join(seen)}"
    if rest:
        why += f" (and {len(rest)} more, not seen NOT_IMPLEMENTED in the run)"
    return best, why


def _quote(text: str) -> str:
    """A TOML basic string."""
    escaped = text.replace("\\", "\\\\").replace('"', '\\"')
    return (
        '"'
        + "".join(c if c.isprintable() else f"\\u{ord(c):04x}" for c in escaped)
        + '"'
    )


def _comment(text: str) -> str:
    """One comment's text: on one line and printable (TOML allows no control
    character in a comment), whatever the arm's strings hold."""
    words = " ".join(str(text).split())
    return "".join(c if c.isprintable() else "?" for c in words)


def _number(x: float) -> str:
    return repr(float(x))


def draft(evidence: Evidence) -> str:
    """The draft's text (loads with load_profile; every value commented)."""
    report = evidence.report
    info = evidence.manip_info
    missing = evidence.always_not_implemented()
    base_name, why = _base(evidence, missing)
    base = load_profile(base_name)
    extra = [op for op in missing if op not in base.optional_operations]
    maker = _comment(
        f"{info.get('manufactur', '') or '?'} {info.get('type', '') or '?'}"
    )
    profile = (report.get("profile") or {}).get("name", "?")
    source = "trace.mcap" if evidence.trace_path else "report.json notes"
    lines = [
        "# DRAFT vendor profile: review every line before you use it.",
        f"# Drafted by {COMMAND} (jara-conformance {__version__}) from",
        f"# {_comment(evidence.report_path)}:",
        f"# the run of {_comment(report.get('started', '?'))},",
        f"# seed {report.get('seed')}, level {report.get('level')}, "
        f"profile {_comment(profile)};",
        f"# the arm: {maker}.",
        "# It says what the arm answered in that run, not what its maker intends:",
        "# keep only what your arm is meant to do. No run reads it unless given",
        "# --profile THIS_FILE. Format: conformance/spec/profile.py; a full example:",
        "# conformance/spec/profiles/example.toml.",
    ]
    ladder = report.get("ladder") or {}
    nearest = ladder.get("nearest")
    if nearest:
        state = "holds" if nearest.get("holds") else "lacks least"
        lines.append(
            f"# The run's certification ladder: nearest rung {nearest.get('profile')} "
            f"at {nearest.get('level')} ({state})."
        )
    lines.append("")
    name = _NAME_CHARS.sub("-", str(info.get("type") or "arm").lower()).strip("-")
    lines.append(
        f"name = {_quote((name or 'arm') + '-draft')}  # from ManipInfo.type; rename it"
    )
    lines.append(f"extends = {_quote(base_name)}  # {_comment(why)}")
    lines.append("")
    if extra:
        lines.append(
            f"# Answered NOT_IMPLEMENTED (-6) every time in the run ({source}), beyond"
        )
        lines.append(
            f"# what {base_name} makes optional; their rules are then not_applicable."
        )
        lines.append("optional_operations = [  # each: what the arm answered")
        for op in extra:
            lines.append(f"  {_quote(op)},  # {_why_optional(evidence, op)}")
        lines.append("]")
    else:
        lines.append(
            f"# optional_operations: none beyond {base_name}'s (no other operation "
            f"answered NOT_IMPLEMENTED every time; {source})"
        )
    for op in evidence.sometimes_not_implemented():
        ni, n = evidence.replies[op]
        lines.append(
            f"# not made optional: {op} answered NOT_IMPLEMENTED {ni} of {n} times "
            "(RET.3: always or never)"
        )
    if not info.get("isGripper", True):
        gripper = ", ".join(sorted(GRIPPER_OPERATIONS))
        lines.append(
            f"# isGripper is false: {gripper} may answer NOT_IMPLEMENTED "
            "under any profile"
        )
    lines.append("")
    cycle = info.get("cmdCycle")
    if isinstance(cycle, int) and not isinstance(cycle, bool):
        note = (
            f"ManipInfo.cmdCycle was {cycle}: {cycle} {DEFAULT_CMD_CYCLE_UNIT} "
            "by the spec's Ruling"
        )
        if cycle >= 1000:
            note += '; a cycle that long may be in us: then write "us"'
        else:
            note += '; "us" or "s" if your arm means another unit'
    else:
        note = "ManipInfo.cmdCycle was not read: the spec's Ruling"
    lines.append(f"cmd_cycle_unit = {_quote(DEFAULT_CMD_CYCLE_UNIT)}  # {note}")
    if evidence.queue_took is not None and evidence.queue_took >= 1:
        lines.append(
            f"queue_depth = {evidence.queue_took}  # case "
            f"{_comment(evidence.queue_case)}: the queue took {evidence.queue_took} "
            "motions, then FULL_MOTION_QUEUE_ERR (one already running may count: "
            "check the maker's figure)"
        )
    else:
        lines.append("# queue_depth: not seen (the queue case did not fill the queue)")
    lines.append("")
    lines += _envelope(evidence)
    return "\n".join(lines) + "\n"


def _why_optional(evidence: Evidence, op: str) -> str:
    if op in evidence.replies:
        n = evidence.replies[op][1]
        return f"{n} call{'s' if n != 1 else ''}, each NOT_IMPLEMENTED"
    cases = evidence.rested_on.get(op, [])
    return _comment(
        "the verdict of " + ", ".join(cases) + " rested on its NOT_IMPLEMENTED"
    )


def _envelope(evidence: Evidence) -> list[str]:
    limits = evidence.soft_limits
    if evidence.trace_path is None:
        return [
            "# [envelope] joint_box: no trace.mcap beside the report: the soft "
            "limits are unknown"
        ]
    if not limits:
        return [
            "# [envelope] joint_box: getSoftLimitJoint never answered OK in the run"
        ]
    usable = all(
        math.isfinite(lo) and math.isfinite(hi) and lo <= hi for lo, hi in limits
    )
    if not usable:
        shown = ", ".join(f"[{lo}, {hi}]" for lo, hi in limits)
        return [
            "# [envelope] joint_box: the soft limits read were not finite "
            f"ranges: {_comment(shown)}"
        ]
    lines = [
        "[envelope]  # where the suite may move the arm",
        "# The arm's joint soft limits as getSoftLimitJoint answered "
        f"{evidence.soft_limits_from}",
        "# (rad, or m for a linear axis). The suite never leaves them anyway:",
        "# narrow each range to where your arm may move safely during a run.",
        "joint_box = [  # [lower, upper] per arm axis: the soft limits read",
    ]
    for i, (lo, hi) in enumerate(limits, start=1):
        lines.append(f"  [{_number(lo)}, {_number(hi)}],  # J{i}")
    lines.append("]")
    return lines


# -- the command ----------------------------------------------------------------------


def draft_profile_command(source: str, out: str | None) -> int:
    """0 when the draft was written (or printed), 2 for bad input."""
    try:
        evidence = read_evidence(source)
        text = draft(evidence)
        _check_loads(text)
    except DraftError as exc:
        console.line(f"{COMMAND}: {exc}", err=True)
        return EXIT_USAGE
    if out is None:
        print(text, end="")
        return EXIT_OK
    path = Path(out)
    try:
        if path.exists():
            raise DraftError(f"{path} exists: give another -o, or move it away first")
        if not path.parent.is_dir():
            raise DraftError(f"{path.parent}: no such directory")
        write_text_atomic(path, text)
    except DraftError as exc:
        console.line(f"{COMMAND}: {exc}", err=True)
        return EXIT_USAGE
    except OSError as exc:
        console.line(f"{COMMAND}: cannot write {path}: {exc.strerror or exc}", err=True)
        return EXIT_USAGE
    console.line(
        f"wrote {path}: a DRAFT to review; a run uses it only with --profile {path}"
    )
    return EXIT_OK


def _check_loads(text: str) -> None:
    """The draft must load as a profile (a bug of this module if not)."""
    with tempfile.TemporaryDirectory() as folder:
        probe = Path(folder) / "draft.toml"
        probe.write_text(text, encoding="utf-8")
        try:
            load_profile(str(probe))
        except ProfileError as exc:
            raise DraftError(f"the draft does not load as a profile: {exc}") from None
