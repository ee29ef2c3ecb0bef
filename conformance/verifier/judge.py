"""The protocol verifier: judge the traffic between an application and an arm.

The suite drives an arm; the verifier only watches calls that someone else
made (live, through ``jara-conform proxy``, or offline, from any trace the
suite or the proxy wrote) and judges every reply by what the traffic itself
proves. It is fed call by call, in the order the calls ended, each as the
``CallRecord.to_json()`` dict, with the operations still in flight when it
ended (:meth:`Verifier.feed`). Live and offline feeds are the same data, so a
saved trace gives the same verdicts as the live run.

What the traffic proves (the state model). A reply is one instant of the arm
somewhere inside its call; nothing is assumed about calls the verifier did not
see. Each state bit changes only in known ways:

- the servo (0x01) comes on only by ``servoON``; it may drop by itself (an
  alarm, an emergency stop), but only with an alarm;
- motion (0x02) starts only by a motion command, ``resume`` or ``servoON``;
  it ends by itself;
- an alarm (0x04) arises by itself, and ends only by ``clearAlarms``;
- the pause (0x10) starts only by ``pause`` and ends by ``resume``, ``stop``
  (or, conservatively, a servo or alarm operation).

So "servo off" read at one instant still holds until a ``servoON`` may have
acted (one that an OK ``servoOFF`` followed before the reading no longer
may); "no alarm" read later held since the last ``clearAlarms``; and so on.
A refused command (code != 0) changes nothing (RET.2); a command whose reply
never came may have done anything. A bit may lag its cause by
``Timing.state_lag_s`` (from the arm's cmdCycle and the scale factor), so
every window reaches that far back. Only what these facts decide is judged;
the rest is not judged, never guessed. Settings change only by their own
setter.

Readings at rest (a getState read bit 0x02 = 0, and nothing that could move the
arm may have acted since, lag included) also judge what a command did to the
feedback: the direction a gripper command took the gripper axis (MID.GRIP.1),
and the change a setBaseOffset made to Cartesian feedback (MID.FRAME.1).

Besides the arm's violations, the verifier reports *client findings*: calls
that show the application misusing the interface (a motion before any
setSpeed, a motion right after an unhandled refusal, servoOFF while moving,
...). They are not rule verdicts: the spec binds the arm.
"""

from __future__ import annotations

import math
import sys
import time
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from conformance.spec.profile import DEFAULT_FEEDBACK_NOISE_RAD
from conformance.spec.tolerances import (
    FRAME_NOISE_LEVER_M,
    FRAME_TOLERANCE_M,
    ORTHONORMAL_TOLERANCE,
    READBACK_RELATIVE,
    Timing,
)
from conformance.spec.verdicts import Verdict
from conformance.spec.vocabulary import (
    FULL_MOTION_QUEUE_ERR,
    MOTION_OPERATIONS,
    NG,
    NOT_IMPLEMENTED,
    NOT_SV_ON_ERR,
    OK,
    STATUS_ERR,
    VALUE_ERR,
    VENDOR_CODE_MAX,
    classify_code,
    code_name,
)

STATE_SERVO = 0x01
STATE_MOVING = 0x02
STATE_ALARM = 0x04
STATE_BUFFER_FULL = 0x08
STATE_PAUSED = 0x10
DEFINED_STATE_BITS = 0x1F
# Spec 1.3: alarm codes 0x1-0x5 are defined, 0x6-0x3FF reserved, from 0x400 maker's.
DEFINED_ALARM_CODES = frozenset(range(0x1, 0x6))
FIRST_VENDOR_ALARM_CODE = 0x400
ALARM_TYPES = ("FAULT", "WARNING", "UNKNOWN")
SPEED_RATIO_MAX_PERCENT = 100
GRIPPER_RATIO_MAX_PERCENT = 100
GRIPPER_CLOSED_PERCENT = 0
# The command cycle assumed when the traffic never showed ManipInfo (ms): slow,
# so that state bits are given more time to follow, never less.
UNKNOWN_CMD_CYCLE_MS = 100
# How many violations of one rule a report lists one by one (the rest counted).
MAX_LISTED_PER_RULE = 50
# Client findings per kind the report lists one by one.
LISTED_CLIENT_FINDINGS_PER_KIND = 10
EXIT_CLEAN = 0
EXIT_VIOLATIONS = 1
EXIT_USAGE = 2
LEVELS = ("strict", "lenient")
# Client findings printed per kind as they happen; the report counts them all.
PRINTED_CLIENT_FINDINGS_PER_KIND = 3

GETTERS = frozenset(
    {
        "getActiveAlarm",
        "getFeedbackPosJoint",
        "getManipInfo",
        "getSoftLimitJoint",
        "getState",
        "getBaseOffset",
        "getFeedbackPosCartesian",
        "getMaxSpeedCartesian",
        "getMaxSpeedJoint",
        "getMinAccelTimeCartesian",
        "getMinAccelTimeJoint",
        "getSoftLimitCartesian",
        "getHome",
    }
)
MOTIONS = frozenset(MOTION_OPERATIONS)
GRIPPER_OPERATIONS = frozenset({"openGripper", "closeGripper", "moveGripper"})
# The operations that change the frame Cartesian feedback is given in.
FRAME_OPERATIONS = frozenset({"setBaseOffset", "setControlPointOffset"})
# The cause classes after which an arm read at rest may no longer be where it
# was (as COMMON.FB.2 judges it).
_REST_BREAKERS = ("move", "servo_off")
# Spec 3.2: 1-3 axis arms answer NG to these, a 1-axis arm also to circular ones.
NG_BELOW_FOUR_AXES = frozenset(
    {
        "movePTPCartesianAbs",
        "movePTPCartesianRel",
        "moveLinearCartesianAbs",
        "moveLinearCartesianRel",
    }
)
CIRCULAR = frozenset({"moveCircularCartesianAbs", "moveCircularCartesianRel"})
CARTESIAN_MOTIONS = NG_BELOW_FOUR_AXES | CIRCULAR
JOINT_SPEED_MOTIONS = frozenset(
    {
        "movePTPJointAbs",
        "movePTPJointRel",
        "movePTPCartesianAbs",
        "movePTPCartesianRel",
        "goHome",
    }
)
CARTESIAN_SPEED_MOTIONS = frozenset(
    {
        "moveLinearCartesianAbs",
        "moveLinearCartesianRel",
        "moveCircularCartesianAbs",
        "moveCircularCartesianRel",
    }
)

# What may change each state bit (the model of the module docstring).
_CAUSES: dict[str, frozenset[str]] = {
    "servo_on": frozenset({"servoON"}),
    "servo_off": frozenset({"servoOFF"}),
    "clear": frozenset({"clearAlarms"}),
    "move": MOTIONS | {"resume", "servoON"},
    "pause": frozenset({"pause"}),
    "unpause": frozenset({"resume", "stop"}),
}
_CLASSES_OF: dict[str, tuple[str, ...]] = {}
for _cls, _ops in _CAUSES.items():
    for _op in _ops:
        _CLASSES_OF[_op] = (*_CLASSES_OF.get(_op, ()), _cls)
PAUSE_ENDERS = ("unpause", "servo_on", "servo_off", "clear")

# A setting, its setter and getter, and the rule that a get returns the set.
_SETTINGS: dict[str, tuple[str, str]] = {
    "setSoftLimitJoint": ("getSoftLimitJoint", "COMMON.LIMIT.2"),
    "setMaxSpeedJoint": ("getMaxSpeedJoint", "MID.SPEED.3"),
    "setMaxSpeedCartesian": ("getMaxSpeedCartesian", "MID.SPEED.4"),
    "setMinAccelTimeJoint": ("getMinAccelTimeJoint", "MID.ACCEL.1"),
    "setMinAccelTimeCartesian": ("getMinAccelTimeCartesian", "MID.ACCEL.1"),
    "setSoftLimitCartesian": ("getSoftLimitCartesian", "MID.LIMIT.1"),
    "setBaseOffset": ("getBaseOffset", "MID.FRAME.1"),
    "setHome": ("getHome", "MID.HOME.1"),
}
_SETTER_OF = {getter: setter for setter, (getter, _) in _SETTINGS.items()}

# Every rule the verifier can judge from traffic; the others need the arm
# observed in motion or provoked, which only the suite does.
JUDGED_RULES = (
    "RET.1",
    "RET.2",
    "RET.3",
    "STATE.SERVO",
    "STATE.MOVING",
    "STATE.ALARM",
    "STATE.PAUSE",
    "STATE.RESERVED",
    "COMMON.ALARM.2",
    "COMMON.ALARM.3",
    "COMMON.FB.1",
    "COMMON.FB.2",
    "COMMON.INFO.1",
    "COMMON.LIMIT.1",
    "COMMON.LIMIT.2",
    "COMMON.LIMIT.3",
    "COMMON.LIMIT.5",
    "COMMON.SERVO.1",
    "COMMON.SERVO.2",
    "COMMON.SERVO.3",
    "MID.PTP.J.1",
    "MID.PTP.J.3",
    "MID.GRIP.1",
    "MID.MOVE.1",
    "MID.MOVE.2",
    "MID.AXES.1",
    "MID.FLOW.1",
    "MID.FLOW.2",
    "MID.FLOW.3",
    "MID.SPEED.1",
    "MID.SPEED.3",
    "MID.SPEED.4",
    "MID.ACCEL.1",
    "MID.ACCEL.2",
    "MID.LIMIT.1",
    "MID.FRAME.1",
    "MID.HOME.1",
    "MID.HOME.2",
    "MID.FB.1",
)
NOT_EXERCISED = "not exercised: the traffic held no call that tests it"
NOT_JUDGEABLE = (
    "not judged from traffic: it needs the arm observed in motion or an alarm "
    "provoked, which only the suite does (jara-conform run)"
)
_BAD_REPLY_CLASSES = frozenset(
    {
        "reserved",
        "invalid",
        "no_implement",
        "bad_param",
        "marshal",
        "unknown",
        "other_exception",
    }
)
_LINK_CLASSES = frozenset({"timeout", "transient", "comm_failure", "object_not_exist"})


# -- findings ------------------------------------------------------------------------


@dataclass(frozen=True)
class Violation:
    """A reply that broke a rule (FAIL), or passes only leniently (WARNING)."""

    rule_id: str
    verdict: Verdict
    seq: int
    op: str
    what: str
    expected: str
    actual: str
    evidence: str = ""
    duration_s: float = 0.0

    def message(self) -> str:
        text = f"{self.what}\n  expected: {self.expected}\n  actual:   {self.actual}"
        if self.evidence:
            text += f"\n  because:  {self.evidence}"
        return text

    def line(self) -> str:
        head = "violation" if self.verdict is Verdict.FAIL else "warning"
        text = (
            f"{head} {self.rule_id}: call #{self.seq} {self.what}: expected "
            f"{self.expected}, got {self.actual}"
        )
        return text + (f" ({self.evidence})" if self.evidence else "")


# The client findings: the application's misuse, not the arm's (kind -> the
# spec rule it rests on, and what it means).
CLIENT_FINDINGS: dict[str, tuple[str, str]] = {
    "CLIENT.SPEED_NOT_SET": (
        "MID.SPEED.1",
        "a motion sent before any setSpeed of its kind (the initial ratio is 0 %)",
    ),
    "CLIENT.REFUSAL_IGNORED": (
        "RET.2",
        "a motion sent right after a refused command, with nothing in between "
        "to handle the refusal",
    ),
    "CLIENT.SERVO_OFF_WHILE_MOVING": (
        "COMMON.SERVO.1",
        "servoOFF sent while the arm was moving, without stop first",
    ),
    "CLIENT.MOTION_SERVO_OFF": (
        "MID.MOVE.1",
        "a motion sent while the servo was off (by the client's own calls)",
    ),
    "CLIENT.MOTION_IN_ALARM": (
        "MID.MOVE.2",
        "a motion sent while an alarm was active (as the client had read it)",
    ),
    "CLIENT.INVALID_ARGUMENT": (
        "VALUE_ERR (spec 1.1)",
        "an argument the spec defines as invalid (the arm must refuse it)",
    ),
}


@dataclass(frozen=True)
class ClientFinding:
    kind: str  # a key of CLIENT_FINDINGS
    seq: int
    op: str
    detail: str

    @property
    def basis(self) -> str:
        return CLIENT_FINDINGS[self.kind][0]

    def line(self) -> str:
        return f"client {self.kind}: call #{self.seq} {self.op}: {self.detail}"

    def to_json(self) -> dict:
        return {
            "kind": self.kind,
            "basis": self.basis,
            "seq": self.seq,
            "op": self.op,
            "detail": self.detail,
        }


Finding = Violation | ClientFinding


@dataclass
class RuleTally:
    passes: int = 0
    violations: list[Violation] = field(default_factory=list)

    @property
    def verdict(self) -> Verdict:
        if any(v.verdict is Verdict.FAIL for v in self.violations):
            return Verdict.FAIL
        if self.violations:
            return Verdict.WARNING
        return Verdict.PASS if self.passes else Verdict.SKIPPED


# -- reading recorded values ---------------------------------------------------------


def _num(value: Any) -> float | None:
    """A recorded number (NaN and the infinities travel as strings)."""
    if isinstance(value, bool):
        return None
    if isinstance(value, (int, float)):
        return float(value)
    if value in ("NaN", "Infinity", "-Infinity"):
        return float(value)
    return None


def _finite(value: Any) -> bool:
    number = _num(value)
    return number is not None and math.isfinite(number)


def _numbers(value: Any) -> list[float] | None:
    if not isinstance(value, list):
        return None
    out = [_num(v) for v in value]
    return None if any(v is None for v in out) else out  # type: ignore[misc]


def _same(a: Any, b: Any) -> bool:
    """Equal up to the last bits of a double, through lists and structs."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    x, y = _num(a), _num(b)
    if x is None or y is None:
        return a == b
    if math.isnan(x) or math.isnan(y):
        return math.isnan(x) and math.isnan(y)
    return x == y or abs(x - y) <= READBACK_RELATIVE * max(1.0, abs(y))


def _rotation_problem(matrix: Any) -> str | None:
    """Why a recorded 3x4 HgMatrix's rotation is not orthonormal, or None."""
    if not (
        isinstance(matrix, list)
        and len(matrix) == 3
        and all(isinstance(r, list) and len(r) == 4 for r in matrix)
    ):
        return "not a 3x4 matrix"
    rows = [_numbers(r) for r in matrix]
    if any(r is None or not all(math.isfinite(x) for x in r) for r in rows):
        return "not finite"
    rot = np.array([r[:3] for r in rows], dtype=float)  # type: ignore[index]
    error = float(np.max(np.abs(rot.T @ rot - np.eye(3))))
    det = float(np.linalg.det(rot))
    if error > ORTHONORMAL_TOLERANCE or abs(det - 1.0) > ORTHONORMAL_TOLERANCE:
        return f"RᵀR deviates from I by {error:.3g}, det R = {det:.6g}"
    return None


def _is_zero_matrix(matrix: Any) -> bool:
    return isinstance(matrix, list) and all(
        isinstance(r, list) and all(_num(x) == 0.0 for x in r) for r in matrix
    )


def _hg4(matrix: Any) -> np.ndarray:
    """A recorded 3x4 HgMatrix (checked by ``_rotation_problem`` or
    ``_is_zero_matrix``) as a 4x4 homogeneous transform."""
    out = np.eye(4)
    out[:3, :] = np.array([[float(x) for x in row] for row in matrix], dtype=float)
    return out


def _hg_text(t: np.ndarray) -> str:
    return (
        "["
        + ", ".join("[" + ", ".join(f"{x:.6g}" for x in row) + "]" for row in t[:3, :])
        + "]"
    )


def _limit_problem(value: Any) -> str | None:
    """Why a recorded LimitValue is invalid (NaN, lower > upper), or None."""
    if not isinstance(value, dict):
        return "not a LimitValue"
    upper, lower = _num(value.get("upper")), _num(value.get("lower"))
    if upper is None or lower is None:
        return "not a LimitValue"
    if math.isnan(upper) or math.isnan(lower):
        return "NaN"
    if lower > upper:
        return f"lower {lower:g} > upper {upper:g}"
    return None


def _state_text(state: int) -> str:
    return f"state 0x{state:08x}"


@dataclass(frozen=True)
class _Obs:
    """An observation (or an accepted command) at some instant in its call."""

    seq: int
    op: str
    t_start: float
    t_end: float
    value: Any = None


@dataclass
class _Setting:
    known: Any = None  # the value the arm holds, when the traffic tells
    known_seq: int = 0
    from_set: bool = False  # known from an OK set (else from a read)
    # known from a read that a set overlapped: either value may be the one held
    overlapped: bool = False
    refused: list[tuple[int, Any]] = field(default_factory=list)


@dataclass
class _Expectation:
    """What a later getState must show after an accepted command."""

    source: _Obs
    rules: tuple[str, ...]
    mask: int
    want: int  # the masked bits must equal this
    after_s: float  # from the source's end: a getState from then on decides
    cancel: tuple[str, ...]  # cause classes that end the expectation
    needs_servo_and_no_alarm: bool
    expected: str
    # servoON's expectation: the first reading, from ``lag`` before the
    # deciding time on, that showed the servo off and no alarm.
    miss: _Obs | None = None


@dataclass
class _Pending:
    """A judgment of a call that the next getState decides."""

    call: _Obs
    kind: str  # "limit_while_moving" or "refused_while_paused"
    code: int
    args_invalid: bool


@dataclass
class _PauseWatch:
    """What later readings decide after a pause answered OK while a motion
    ran: MID.FLOW.1 (a moving arm reads paused), and the Ruling of
    STATE.MOVING (a paused arm that has come to rest reads 0)."""

    pause: _Obs
    flow_judged: bool = False
    # The joint reading after the pause that later ones are compared with;
    # two that agree within the feedback noise, at least ``lag`` apart, show
    # that the arm has come to rest.
    anchor: tuple[_Obs, list[float]] | None = None
    rest: tuple[_Obs, _Obs] | None = None
    rest_judged: bool = False


@dataclass(frozen=True)
class _GripSample:
    """The gripper axis of a joint reading taken at rest (MID.GRIP.1)."""

    read: _Obs  # the getFeedbackPosJoint
    rest: _Obs  # the getState that read the arm at rest before it
    opening: float
    causes: int  # motion causes registered so far, when it was read
    # What the gripper command that led here proves of its target, when it
    # visibly moved the gripper: ("open", ratio, seq) -- it opened, so that
    # ratio's target lies at this opening or beyond; ("closed", ...) alike.
    bound: tuple[str, int, int] | None = None


@dataclass(frozen=True)
class _GripCommand:
    """An OK gripper command whose outcome the next sample at rest shows."""

    command: _Obs
    ratio: int
    before: _GripSample | None  # the gripper at rest just before it
    causes: int  # the motion causes once it is registered


@dataclass(frozen=True)
class _FrameAnchor:
    """A Cartesian feedback reading taken at rest (MID.FRAME.1)."""

    read: _Obs
    rest: _Obs
    pose: np.ndarray  # 4x4
    frame_calls: int  # frame operations seen so far


@dataclass(frozen=True)
class _FrameChange:
    """An OK setBaseOffset after an anchor, with nothing else in between."""

    anchor: _FrameAnchor
    set_call: _Obs
    old: np.ndarray  # 4x4, the offset in effect at the anchor
    new: np.ndarray  # 4x4, the offset set
    frame_calls: int  # frame operations once it is counted


class Verifier:
    """Judge the traffic, one call at a time (see the module docstring).

    ``manip_info`` (dict of ManipInfo fields) is what the arm said at the
    start, when known; a getManipInfo in the traffic also teaches it.
    ``level`` is "strict" or "lenient"; ``timeout_scale`` the global factor
    time tolerances are scaled by; ``feedback_noise`` the profile's noise
    (COMMON.FB.2).
    """

    def __init__(
        self,
        manip_info: dict | None = None,
        level: str = "strict",
        timeout_scale: float = 1.0,
        feedback_noise: float = DEFAULT_FEEDBACK_NOISE_RAD,
    ) -> None:
        if level not in ("strict", "lenient"):
            raise ValueError(f"level must be strict or lenient, not {level!r}")
        self.level = level
        self.timeout_scale = timeout_scale
        self.feedback_noise = feedback_noise
        self.manip_info: dict | None = None
        self.timing = Timing(UNKNOWN_CMD_CYCLE_MS / 1000.0, timeout_scale)
        self.tallies: dict[str, RuleTally] = {r: RuleTally() for r in JUDGED_RULES}
        self.client_findings: list[ClientFinding] = []
        self.client_counts: Counter[str] = Counter()
        self.calls = 0
        self.unreadable = 0
        self.not_judged = 0  # replies a rule's check could not decide
        self._first_info: dict | None = None
        self._latest: dict[str, float] = {}  # cause class -> latest end (s)
        self._in_flight: tuple[str, ...] = ()
        self._found: list[Finding] = []
        self._codes: dict[str, set[int]] = {}
        self._settings: dict[str, _Setting] = {s: _Setting() for s in _SETTINGS}
        self._expectations: list[_Expectation] = []
        self._pending: list[_Pending] = []
        self._servo_off: _Obs | None = None
        self._servo_off_ok: _Obs | None = None  # the latest servoOFF answered OK
        self._pause_watch: _PauseWatch | None = None
        self._alarm: _Obs | None = None
        # The latest reading that showed no alarm (getState bit 0x04 = 0, or
        # getActiveAlarm empty), None once one showed an alarm.
        self._no_alarm: _Obs | None = None
        self._paused: _Obs | None = None
        self._rest: _Obs | None = None
        self._rest_reading: tuple[_Obs, list[float]] | None = None
        self._last_state: _Obs | None = None
        self._last_alarms: _Obs | None = None
        self._vendor_bits_seen: set[int] = set()
        self._last_stop_end = -math.inf
        self._last_ok_move_end = -math.inf
        # MID.GRIP.1 and MID.FRAME.1 from readings at rest.
        self._motion_causes = 0  # accepted or unanswered calls of _REST_BREAKERS
        self._frame_calls = 0  # calls of FRAME_OPERATIONS, whatever they answered
        self._grip_at: _GripSample | None = None
        self._grip_command: _GripCommand | None = None
        self._frame_anchor: _FrameAnchor | None = None
        self._frame_change: _FrameChange | None = None
        # the client's own view, for the client findings
        self._client: dict[str, Any] = {
            "speed": set(),
            "servo_off": False,
            "alarm": False,
            "moving": False,
            "refusal": None,
        }
        if manip_info:
            self._learn_info(manip_info)

    # -- the public side --------------------------------------------------------------
    def feed(self, call: dict, in_flight: Sequence[str] = ()) -> list[Finding]:
        """Judge one call (``CallRecord.to_json()``), fed in the order calls
        ended; ``in_flight`` names the operations still running when it ended.
        Returns what it found (violations and client findings)."""
        self._found = []
        try:
            obs = _Obs(
                int(call.get("seq") or 0),
                str(call["op"]),
                float(call["t_start"]),
                float(call["t_end"]),
            )
        except (KeyError, TypeError, ValueError):
            self.unreadable += 1
            return []
        self.calls += 1
        self._in_flight = tuple(in_flight)
        self._call = call
        self._duration = obs.t_end - obs.t_start
        self._client_before(obs, call)
        self._judge_reply_code(obs, call)
        code = call.get("code")
        if isinstance(code, int) and not isinstance(code, bool):
            self._judge(obs, code, call.get("args") or [], call.get("outs") or [])
        if obs.op in FRAME_OPERATIONS:
            self._frame_calls += 1
        self._register_cause(obs, code if isinstance(code, int) else None)
        self._client_after(obs, code if isinstance(code, int) else None, call)
        return self._found

    @property
    def exercised(self) -> list[str]:
        return [r for r, t in self.tallies.items() if t.verdict is not Verdict.SKIPPED]

    def violations(self) -> list[Violation]:
        return [v for t in self.tallies.values() for v in t.violations]

    def rule_entries(self, catalogue_ids: Iterable[str]) -> list[dict]:
        """One entry per rule id (report.json's ``rules``, without the
        catalogue's text): verdict, cases (each violation, and one for the
        passes), and why a rule was not judged."""
        entries = []
        for rule_id in catalogue_ids:
            tally = self.tallies.get(rule_id)
            if tally is None or tally.verdict is Verdict.SKIPPED:
                reason = NOT_EXERCISED if tally is not None else NOT_JUDGEABLE
                entries.append(
                    {
                        "id": rule_id,
                        "verdict": "skipped",
                        "cases": [],
                        "message": reason,
                    }
                )
                continue
            cases = [
                {
                    "id": f"call #{v.seq} {v.op}",
                    "verdict": v.verdict.value,
                    "message": v.message(),
                    "duration_s": round(v.duration_s, 6),
                    "operations": [v.op],
                }
                for v in tally.violations[:MAX_LISTED_PER_RULE]
            ]
            entry: dict = {"id": rule_id, "verdict": tally.verdict.value}
            if len(tally.violations) > MAX_LISTED_PER_RULE:
                entry["message"] = (
                    f"{len(tally.violations)} violations; the first "
                    f"{MAX_LISTED_PER_RULE} are listed"
                )
            if tally.passes:
                cases.append(
                    {
                        "id": "traffic",
                        "verdict": "pass",
                        "message": f"{tally.passes} replies judged without violation",
                        "duration_s": 0.0,
                        "operations": [],
                    }
                )
            entry["cases"] = cases
            entries.append(entry)
        return entries

    # -- bookkeeping ------------------------------------------------------------------
    def _learn_info(self, info: dict) -> None:
        try:
            cycle_ms = int(info["cmdCycle"])
            info = {
                "manufactur": str(info["manufactur"]),
                "type": str(info["type"]),
                "axisNum": int(info["axisNum"]),
                "cmdCycle": cycle_ms,
                "isGripper": bool(info["isGripper"]),
            }
        except (KeyError, TypeError, ValueError):
            return
        if self.manip_info is None:
            self.manip_info = info
            if cycle_ms >= 1:
                self.timing = Timing(cycle_ms / 1000.0, self.timeout_scale)

    @property
    def _axes(self) -> int | None:
        return self.manip_info["axisNum"] if self.manip_info else None

    def _pass(self, rule_id: str) -> None:
        self.tallies[rule_id].passes += 1

    def _violate(
        self,
        rule_id: str,
        obs: _Obs,
        what: str,
        expected: str,
        actual: str,
        evidence: str = "",
        lenient_ok: bool = False,
        warning_only: bool = False,
    ) -> None:
        """Record a violation: FAIL, or WARNING when ``lenient_ok`` and the
        level is lenient, or WARNING at any level when ``warning_only`` (a
        finding the spec reports as a warning, never as a failure)."""
        verdict = (
            Verdict.WARNING
            if warning_only or (lenient_ok and self.level == "lenient")
            else Verdict.FAIL
        )
        violation = Violation(
            rule_id,
            verdict,
            obs.seq,
            obs.op,
            what,
            expected,
            actual,
            evidence,
            obs.t_end - obs.t_start,
        )
        self.tallies[rule_id].violations.append(violation)
        self._found.append(violation)

    def _caused_since(self, classes: Iterable[str], t: float) -> bool:
        """Whether a cause of ``classes`` may have acted after time ``t``."""
        classes = tuple(classes)
        if any(self._latest.get(c, -math.inf) > t for c in classes):
            return True
        return any(
            op in classes or any(c in classes for c in _CLASSES_OF.get(op, ()))
            for op in self._in_flight
        )

    def _held(self, fact: _Obs | None, classes: Iterable[str], obs: _Obs) -> bool:
        """Whether ``fact``, read before ``obs`` began, still held during it."""
        return (
            fact is not None
            and fact.t_end <= obs.t_start
            and not self._caused_since(classes, fact.t_start - self.timing.state_lag_s)
        )

    def _rest_held(self, obs: _Obs) -> _Obs | None:
        """The getState that read the arm at rest before ``obs`` began, when
        nothing that could move it (a motion command, resume, a servo
        operation) may have acted since, bit lag included; else None."""
        rest = self._rest
        if (
            rest is None
            or rest.t_end > obs.t_start
            or self._caused_since(
                _REST_BREAKERS, rest.t_start - self.timing.state_lag_s
            )
        ):
            return None
        return rest

    def _servo_off_held(self, obs: _Obs) -> bool:
        """Whether the latest servo-off reading still held during ``obs``.

        A servoON shortly before the reading may not show in it yet, so it
        does not prove the servo off (``_held``) -- unless a servoOFF answered
        OK after that servoON, before the reading began: then servo off was
        the last servo command and the reading agrees with it."""
        fact = self._servo_off
        if self._held(fact, ("servo_on",), obs):
            return True
        off = self._servo_off_ok
        return (
            fact is not None
            and off is not None
            and fact.t_end <= obs.t_start
            and off.t_end <= fact.t_start
            and not self._caused_since(("servo_on",), off.t_start)
        )

    def _register_cause(self, obs: _Obs, code: int | None) -> None:
        if code is not None and code != OK:
            if obs.op in MOTIONS:
                self._latest["refused_move"] = obs.t_end
            return  # RET.2: a refusal changes nothing
        for cls in _CLASSES_OF.get(obs.op, ()):
            self._latest[cls] = obs.t_end
        if any(c in _REST_BREAKERS for c in _CLASSES_OF.get(obs.op, ())):
            self._motion_causes += 1
        if obs.op in _SETTINGS:
            self._latest[obs.op] = obs.t_end
            if code is None:  # no reply: the setting may hold either value
                self._settings[obs.op].known = None
                self._settings[obs.op].refused = []
        if code == OK and obs.op in MOTIONS:
            self._last_ok_move_end = obs.t_end
        if code == OK and obs.op == "stop":
            self._last_stop_end = obs.t_end

    # -- RET.1 and RET.3 --------------------------------------------------------------
    def _judge_reply_code(self, obs: _Obs, call: dict) -> None:
        code = call.get("code")
        reply_class = str(call.get("reply_class", ""))
        if isinstance(code, int) and not isinstance(code, bool):
            reply_class = classify_code(code).value  # the code decides, not a label
        if reply_class in _LINK_CLASSES:
            self.not_judged += 1
            return
        if reply_class in _BAD_REPLY_CLASSES:
            actual = call.get("exception") or code_name(code)
            self._violate(
                "RET.1",
                obs,
                f"{obs.op} reply",
                "a defined code (0 to -6) or a vendor code <= -10000",
                str(actual),
            )
            return
        if isinstance(code, int):
            self._pass("RET.1")
            codes = self._codes.setdefault(obs.op, set())
            before = set(codes)
            codes.add(code)
            if NOT_IMPLEMENTED in codes and len(codes) > 1:
                if len(before) == 1 or NOT_IMPLEMENTED not in before:
                    others = ", ".join(
                        code_name(c) for c in sorted(codes) if c != NOT_IMPLEMENTED
                    )
                    self._violate(
                        "RET.3",
                        obs,
                        f"{obs.op} reply",
                        "NOT_IMPLEMENTED every time, once it answered it",
                        f"NOT_IMPLEMENTED and {others}",
                    )
            elif code == NOT_IMPLEMENTED and before == {NOT_IMPLEMENTED}:
                self._pass("RET.3")

    # -- everything else --------------------------------------------------------------
    def _judge(self, obs: _Obs, code: int, args: list, outs: list) -> None:
        op = obs.op
        if op == "getState":
            if code == OK and outs and isinstance(outs[0], int):
                self._on_state(_Obs(obs.seq, op, obs.t_start, obs.t_end, outs[0]))
            return
        if op == "getActiveAlarm":
            if code == OK and outs and isinstance(outs[0], list):
                self._on_alarms(obs, outs[0])
            return
        if op in GETTERS:
            if (
                self._held(self._alarm, ("clear",), obs)
                and code not in (OK, NOT_IMPLEMENTED)
                and code > VENDOR_CODE_MAX
            ):
                self._violate(
                    "COMMON.ALARM.3",
                    obs,
                    f"{op} during an alarm",
                    "getters still answer OK",
                    code_name(code),
                    f"alarm read by call #{self._alarm.seq}",  # type: ignore[union-attr]
                )
            if code == OK:
                self._on_getter(obs, outs)
            return
        invalid = self._argument_problem(op, args)
        if invalid:
            self._client_finding("CLIENT.INVALID_ARGUMENT", obs, invalid)
        if op in MOTIONS:
            self._on_motion(obs, code, args, invalid)
        elif op in ("servoON", "servoOFF", "pause", "resume", "stop"):
            self._on_command(obs, code)
        if op in _SETTINGS or op.startswith(("setSpeed", "setAccelTime")):
            self._on_setter(obs, code, args, invalid)

    # -- getState ---------------------------------------------------------------------
    def _on_state(self, g: _Obs) -> None:
        state: int = g.value
        lag = self.timing.state_lag_s
        vendor = state & ~DEFINED_STATE_BITS
        for bit in range(5, 32):
            mask = 1 << bit
            if vendor & mask and mask not in self._vendor_bits_seen:
                self._vendor_bits_seen.add(mask)
                self._violate(
                    "STATE.RESERVED",
                    g,
                    "getState",
                    "bits 0x01-0x10 only (others are the maker's extensions)",
                    f"vendor bit 0x{mask:x} set ({_state_text(state)})",
                    warning_only=True,  # spec 1.2: a warning, never a failure
                )
        if not vendor:
            self._pass("STATE.RESERVED")
        self._resolve_expectations(g, state)
        self._resolve_pending(g, state)
        # STATE.ALARM against the latest alarm list.
        alarms = self._last_alarms
        if alarms is not None and alarms.t_end <= g.t_start:
            listed = bool(alarms.value)
            if listed and not self._caused_since(("clear",), alarms.t_start - lag):
                if state & STATE_ALARM:
                    self._pass("STATE.ALARM")
                else:
                    self._violate(
                        "STATE.ALARM",
                        g,
                        "getState after getActiveAlarm listed an alarm",
                        "bit 0x04 = 1 (no clearAlarms in between)",
                        _state_text(state),
                        f"call #{alarms.seq} listed {len(alarms.value)} alarm(s)",
                    )
            elif not listed and not state & STATE_ALARM:
                self._pass("STATE.ALARM")
        # Motion started with no command that could start it.
        rest = self._rest
        if (
            state & STATE_MOVING
            and rest is not None
            and rest.t_end <= g.t_start
            and not self._caused_since(("move",), rest.t_start - lag)
        ):
            if self._latest.get("refused_move", -math.inf) > rest.t_start - lag:
                rule, why = "RET.2", "only refused motion commands were sent since"
            elif self._last_stop_end > self._last_ok_move_end:
                rule, why = "MID.FLOW.3", "a stop discarded the stored commands"
            else:
                rule, why = "STATE.MOVING", "no motion command was sent since"
            self._violate(
                rule,
                g,
                "getState after the arm read at rest",
                "still at rest (bit 0x02 = 0): nothing could start a motion",
                _state_text(state),
                f"call #{rest.seq} read at rest; {why}",
            )
        elif (
            rest is not None
            and rest is not g
            and rest.t_end <= g.t_start
            and not self._caused_since(("move",), rest.t_start - lag)
        ):
            self._pass("STATE.MOVING")  # at rest, and nothing could move it
        # STATE.PAUSE: a pause read once lasts until something may end it.
        paused = self._paused
        if (
            self._held(paused, PAUSE_ENDERS, g)
            and state & STATE_SERVO
            and not state & STATE_ALARM
        ):
            if state & STATE_PAUSED:
                self._pass("STATE.PAUSE")
            else:
                self._violate(
                    "STATE.PAUSE",
                    g,
                    "getState of a paused arm",
                    "bit 0x10 = 1 until resume or stop",
                    _state_text(state),
                    f"call #{paused.seq} read paused; no resume or stop since",  # type: ignore[union-attr]
                )
        self._judge_pause(g, state)
        # What this reading establishes.
        self._last_state = g
        self._servo_off = None if state & STATE_SERVO else g
        self._alarm = g if state & STATE_ALARM else None
        self._no_alarm = None if state & STATE_ALARM else g
        self._paused = g if state & STATE_PAUSED else None
        if state & STATE_MOVING:
            self._rest = None
            self._rest_reading = None
        elif self._rest is None or self._caused_since(
            ("move", "servo_off"), self._rest.t_start - lag
        ):
            self._rest = g
            self._rest_reading = None

    def _resolve_expectations(self, g: _Obs, state: int) -> None:
        kept = []
        for e in self._expectations:
            if g.t_start < e.source.t_end:
                kept.append(e)
                continue
            if self._caused_since(e.cancel, e.source.t_start):
                continue
            servo_checked = e.needs_servo_and_no_alarm and bool(e.mask & STATE_SERVO)
            if servo_checked and not state & STATE_SERVO:
                if self._servo_on_missed(e, g, state):
                    kept.append(e)
                continue
            conditions_hold = not e.needs_servo_and_no_alarm or (
                state & STATE_SERVO
                and not state & STATE_ALARM
                and not self._caused_since(("servo_on", "clear"), e.source.t_end)
            )
            if (state & e.mask) == e.want:
                if conditions_hold:
                    for rule in e.rules:
                        self._pass(rule)
                continue
            if g.t_start < e.source.t_end + e.after_s:
                kept.append(e)  # the bit may still be on its way
                continue
            if conditions_hold:
                for rule in e.rules:
                    self._violate(
                        rule,
                        g,
                        f"getState {g.t_start - e.source.t_end:.3f} s after "
                        f"{e.source.op}",
                        e.expected,
                        _state_text(state),
                        f"call #{e.source.seq} {e.source.op} answered OK",
                    )
        self._expectations = kept

    def _servo_on_missed(self, e: _Expectation, g: _Obs, state: int) -> bool:
        """servoON's expectation on a reading with the servo off; True to keep
        it. The expectation checks the servo bit itself, so it needs only that
        no alarm came (an alarm alone may turn the servo off). The servo bit
        may show an alarm's effect before the alarm bit does, but an alarm
        lasts until clearAlarms: a servo-off reading with no alarm decides
        once a reading at least ``lag`` after it still shows no alarm."""
        lag = self.timing.state_lag_s
        decided_from = e.source.t_end + e.after_s
        if state & STATE_ALARM or self._caused_since(
            ("servo_on", "clear"), e.source.t_end
        ):
            return g.t_start < decided_from  # an alarm may explain it
        if g.t_start < decided_from - lag:
            return True  # the bit may still be on its way
        first = e.miss
        if first is None:
            e.miss = g
            return True
        if g.t_start < max(decided_from, first.t_end + lag):
            return True
        for rule in e.rules:
            self._violate(
                rule,
                g,
                f"getState {g.t_start - e.source.t_end:.3f} s after {e.source.op}",
                e.expected,
                _state_text(state),
                f"call #{e.source.seq} {e.source.op} answered OK; call #{first.seq}, "
                f"{g.t_start - first.t_end:.3f} s before, read the servo off too, "
                "and no alarm came in between (none read, no clearAlarms)",
            )
        return False

    def _expect(self, source: _Obs, rules, mask, want, after_s, cancel, needs, text):
        self._expectations.append(
            _Expectation(
                source, tuple(rules), mask, want, after_s, tuple(cancel), needs, text
            )
        )

    def _resolve_pending(self, g: _Obs, state: int) -> None:
        kept = []
        lag = self.timing.state_lag_s
        for p in self._pending:
            if g.t_start < p.call.t_end:
                kept.append(p)
                continue
            if p.kind == "limit_while_moving":
                moving = (
                    state & STATE_MOVING
                    and not state & STATE_PAUSED
                    and not self._caused_since(("move",), p.call.t_start - lag)
                )
                if moving:
                    self._judge_refusal(
                        "COMMON.LIMIT.5",
                        p.call,
                        p.code,
                        p.args_invalid,
                        "setSoftLimitJoint while moving",
                        f"moving throughout: call #{g.seq} read {_state_text(state)} "
                        "with no motion command since",
                    )
            elif p.kind == "refused_while_paused":
                paused_on = (
                    state & STATE_PAUSED
                    and state & STATE_SERVO
                    and not state & STATE_ALARM
                    and not self._caused_since(PAUSE_ENDERS, p.call.t_start - lag)
                )
                if paused_on:
                    self._violate(
                        "MID.FLOW.1",
                        p.call,
                        f"{p.call.op} while paused",
                        "OK (queued until resume)",
                        code_name(p.code),
                        f"paused, servo on and no alarm throughout: call #{g.seq} "
                        f"read {_state_text(state)}",
                    )
        self._pending = kept

    # -- getActiveAlarm ---------------------------------------------------------------
    def _on_alarms(self, obs: _Obs, alarms: list) -> None:
        problems = []
        for alarm in alarms:
            code = alarm.get("code") if isinstance(alarm, dict) else None
            kind = alarm.get("type") if isinstance(alarm, dict) else None
            if not isinstance(code, int) or not (
                code in DEFINED_ALARM_CODES or code >= FIRST_VENDOR_ALARM_CODE
            ):
                problems.append(f"code {code!r} (reserved for the system)")
            if kind not in ALARM_TYPES:
                problems.append(f"type {kind!r}")
        if problems:
            self._violate(
                "COMMON.ALARM.2",
                obs,
                "getActiveAlarm",
                "codes of spec 1.3 (0x1-0x5, or maker codes from 0x400), type "
                "FAULT, WARNING or UNKNOWN",
                "; ".join(problems),
            )
        g = self._last_state
        lag = self.timing.state_lag_s
        if g is not None and g.t_end <= obs.t_start:
            if g.value & STATE_ALARM and not self._caused_since(
                ("clear",), g.t_start - lag
            ):
                if alarms:
                    self._pass("COMMON.ALARM.2")
                else:
                    self._violate(
                        "COMMON.ALARM.2",
                        obs,
                        "getActiveAlarm after getState showed an alarm",
                        "at least one alarm (no clearAlarms in between)",
                        "an empty list",
                        f"call #{g.seq} read {_state_text(g.value)}",
                    )
            elif not g.value & STATE_ALARM and not alarms and not problems:
                self._pass("COMMON.ALARM.2")
        self._last_alarms = _Obs(obs.seq, obs.op, obs.t_start, obs.t_end, alarms)
        if alarms:
            self._alarm = self._last_alarms
            self._no_alarm = None
        else:
            self._alarm = None
            self._no_alarm = self._last_alarms

    # -- other getters ----------------------------------------------------------------
    def _on_getter(self, obs: _Obs, outs: list) -> None:
        op = obs.op
        value = outs[0] if outs else None
        axes = self._axes
        if op == "getManipInfo" and isinstance(value, dict):
            self._judge_info(obs, value)
        elif op == "getFeedbackPosJoint":
            self._judge_feedback(obs, value)
        elif op == "getSoftLimitJoint" and isinstance(value, list):
            bad = [p for p in map(_limit_problem, value) if p]
            ok = not bad and (axes is None or len(value) == axes)
            self._check(
                "COMMON.LIMIT.1",
                ok,
                obs,
                "getSoftLimitJoint",
                f"{axes if axes is not None else 'axisNum'} ranges, lower <= upper",
                f"{len(value)} ranges" + (f"; {bad[0]}" if bad else ""),
            )
        elif op == "getHome" and isinstance(value, list) and axes is not None:
            self._check(
                "MID.HOME.1",
                len(value) == axes,
                obs,
                "getHome",
                f"{axes} values",
                f"{len(value)} values",
            )
        elif op == "getMaxSpeedJoint" and isinstance(value, list):
            nums = _numbers(value) or []
            ok = len(nums) == len(value) and all(
                math.isfinite(v) and v > 0 for v in nums
            )
            self._check(
                "MID.SPEED.3",
                ok and (axes is None or len(value) == axes),
                obs,
                "getMaxSpeedJoint",
                f"{axes if axes is not None else 'axisNum'} positive values",
                f"{value}",
            )
        elif op == "getMaxSpeedCartesian" and isinstance(value, dict):
            parts = [_num(value.get(k)) for k in ("translation", "rotation")]
            ok = all(p is not None and math.isfinite(p) and p > 0 for p in parts)
            self._check(
                "MID.SPEED.4",
                ok,
                obs,
                "getMaxSpeedCartesian",
                "positive translation and rotation",
                f"{value}",
            )
        elif op in ("getMinAccelTimeJoint", "getMinAccelTimeCartesian"):
            number = _num(value)
            self._check(
                "MID.ACCEL.1",
                number is not None and math.isfinite(number) and number > 0,
                obs,
                op,
                "a positive time (s)",
                f"{value!r}",
            )
        elif op == "getSoftLimitCartesian" and len(outs) == 3:
            bad = [p for p in map(_limit_problem, outs) if p]
            self._check(
                "MID.LIMIT.1",
                not bad,
                obs,
                "getSoftLimitCartesian",
                "x, y, z ranges with lower <= upper",
                "; ".join(bad),
            )
        elif op == "getBaseOffset":
            problem = _rotation_problem(value)
            if problem and _is_zero_matrix(value):
                self._violate(
                    "MID.FRAME.1",
                    obs,
                    "getBaseOffset",
                    "an orthonormal rotation (identity when never set)",
                    "an all-zero matrix",
                    lenient_ok=True,
                )
                problem = None
            else:
                self._check(
                    "MID.FRAME.1",
                    problem is None,
                    obs,
                    "getBaseOffset",
                    "an orthonormal rotation",
                    problem or "",
                )
        elif op == "getFeedbackPosCartesian" and isinstance(value, dict):
            problem = _rotation_problem(value.get("carPos"))
            self._check(
                "MID.FB.1",
                problem is None,
                obs,
                "getFeedbackPosCartesian",
                f"an orthonormal rotation (within {ORTHONORMAL_TOLERANCE:g})",
                problem or "",
            )
            if problem is None:
                self._note_cartesian(obs, _hg4(value["carPos"]))
        if op in _SETTER_OF:
            self._judge_readback(obs, _SETTER_OF[op], outs)

    def _check(self, rule, ok, obs, what, expected, actual, evidence="") -> None:
        if ok:
            self._pass(rule)
        else:
            self._violate(rule, obs, what, expected, actual, evidence)

    def _judge_info(self, obs: _Obs, value: dict) -> None:
        try:
            now = {
                "manufactur": str(value["manufactur"]),
                "type": str(value["type"]),
                "axisNum": int(value["axisNum"]),
                "cmdCycle": int(value["cmdCycle"]),
                "isGripper": bool(value["isGripper"]),
            }
        except (KeyError, TypeError, ValueError):
            self._violate(
                "COMMON.INFO.1", obs, "getManipInfo", "a ManipInfo", f"{value!r}"
            )
            return
        problems = []
        if now["axisNum"] < 1:
            problems.append(f"axisNum {now['axisNum']}")
        if now["cmdCycle"] < 1:
            problems.append(f"cmdCycle {now['cmdCycle']}")
        if not now["manufactur"].strip() or not now["type"].strip():
            problems.append("empty manufactur or type")
        first = self._first_info or self.manip_info
        if first is not None and now != first:
            problems.append(f"changed from {first}")
        self._check(
            "COMMON.INFO.1",
            not problems,
            obs,
            "getManipInfo",
            "axisNum >= 1, cmdCycle >= 1, strings non-empty, never changing",
            "; ".join(problems),
        )
        if self._first_info is None:
            self._first_info = now
        self._learn_info(now)

    def _judge_feedback(self, obs: _Obs, value: Any) -> None:
        info = self.manip_info
        nums = _numbers(value)
        if nums is None:
            return
        self._note_paused_joints(obs, nums)
        finite = all(math.isfinite(v) for v in nums)
        if info is not None:
            length = info["axisNum"] + (1 if info["isGripper"] else 0)
            self._check(
                "COMMON.FB.1",
                len(nums) == length and finite,
                obs,
                "getFeedbackPosJoint",
                f"{length} finite values (axisNum + gripper)",
                f"{len(nums)} values" + ("" if finite else ", not all finite"),
            )
        rest = self._rest_held(obs)
        if rest is not None and finite:
            self._note_gripper(obs, rest, nums)
        # COMMON.FB.2: at rest since a getState read it, nothing could move it.
        if rest is None:
            return
        if self._rest_reading is None or self._rest_reading[0] is not rest:
            self._rest_reading = (rest, nums)
            return
        first = self._rest_reading[1]
        if len(first) != len(nums):
            return
        drift = max((abs(a - b) for a, b in zip(first, nums, strict=True)), default=0.0)
        self._check(
            "COMMON.FB.2",
            drift <= self.feedback_noise,
            obs,
            "getFeedbackPosJoint at rest",
            f"the same as before within {self.feedback_noise:g}",
            f"moved by {drift:.3g}",
            f"at rest since call #{rest.seq}, no motion command since",
        )

    def _judge_readback(self, obs: _Obs, setter: str, outs: list) -> None:
        setting = self._settings[setter]
        _getter, rule = _SETTINGS[setter]
        value = (
            outs if setter == "setSoftLimitCartesian" else (outs[0] if outs else None)
        )
        if self._caused_since((setter,), obs.t_start):
            setting.known, setting.known_seq, setting.from_set = value, obs.seq, False
            setting.refused = []
            setting.overlapped = True
            return  # a set overlapped this read: either value may be right
        if setting.known is not None:
            refused_other = [
                (s, a) for s, a in setting.refused if not _same(a, setting.known)
            ]
            if _same(value, setting.known):
                if setting.from_set:
                    self._pass(rule)
                if refused_other:
                    self._pass("RET.2")
            elif any(_same(a, value) for _s, a in setting.refused):
                seq = next(s for s, a in setting.refused if _same(a, value))
                self._violate(
                    "RET.2",
                    obs,
                    f"{obs.op} after a refused {setter}",
                    f"the value held before: {setting.known}",
                    f"{value} (the refused value)",
                    f"call #{seq} {setter} was refused",
                )
            elif setting.from_set:
                self._violate(
                    rule,
                    obs,
                    f"{obs.op} after {setter} answered OK",
                    f"{setting.known}",
                    f"{value}",
                    f"call #{setting.known_seq} {setter}",
                )
            elif refused_other:
                self._violate(
                    "RET.2",
                    obs,
                    f"{obs.op} after a refused {setter}",
                    f"the value read before: {setting.known}",
                    f"{value}",
                    f"call #{refused_other[0][0]} {setter} was refused",
                )
        setting.known, setting.known_seq, setting.from_set = value, obs.seq, False
        setting.refused = []
        setting.overlapped = False

    # -- arguments --------------------------------------------------------------------
    def _argument_problem(self, op: str, args: list) -> str:
        """Why the arguments are invalid by the spec ("" when valid or unknown)."""
        axes = self._axes
        first = args[0] if args else None
        if op in ("movePTPJointAbs", "movePTPJointRel", "setHome", "setMaxSpeedJoint"):
            nums = _numbers(first)
            if nums is None:
                return ""
            if axes is not None and len(nums) != axes:
                return f"{len(nums)} values for {axes} axes"
            if not all(math.isfinite(v) for v in nums):
                return "a value is NaN or infinite"
            if op == "setMaxSpeedJoint" and any(v <= 0 for v in nums):
                return "a speed <= 0"
            if op == "setHome":
                limits = self._settings["setSoftLimitJoint"].known
                if isinstance(limits, list) and len(limits) == len(nums):
                    for i, (v, lim) in enumerate(zip(nums, limits, strict=True)):
                        if not isinstance(lim, dict):
                            continue
                        lo, hi = _num(lim.get("lower")), _num(lim.get("upper"))
                        if lo is not None and hi is not None and not lo <= v <= hi:
                            return (
                                f"J{i + 1} = {v:g} outside the soft limit "
                                f"[{lo:g}, {hi:g}]"
                            )
            return ""
        if op == "setSoftLimitJoint" and isinstance(first, list):
            if axes is not None and len(first) != axes:
                return f"{len(first)} ranges for {axes} axes"
            bad = [p for p in map(_limit_problem, first) if p]
            return bad[0] if bad else ""
        if op == "setSoftLimitCartesian":
            bad = [p for p in map(_limit_problem, args) if p]
            return bad[0] if bad else ""
        if op in ("setSpeedJoint", "setSpeedCartesian", "moveGripper"):
            if isinstance(first, int) and first > SPEED_RATIO_MAX_PERCENT:
                return f"ratio {first} > 100"
            return ""
        if op == "setMaxSpeedCartesian" and isinstance(first, dict):
            for key in ("translation", "rotation"):
                v = _num(first.get(key))
                if v is not None and not (math.isfinite(v) and v > 0):
                    return f"{key} {first.get(key)} is not positive"
            return ""
        if op in (
            "setMinAccelTimeJoint",
            "setMinAccelTimeCartesian",
            "setAccelTimeJoint",
            "setAccelTimeCartesian",
        ):
            v = _num(first)
            if v is None:
                return ""
            if not (math.isfinite(v) and v > 0):
                return f"time {first} is not positive"
            if op.startswith("setAccelTime"):
                minimum = self._settings[op.replace("Accel", "MinAccel")].known
                low = _num(minimum)
                if low is not None and v < low * (1 - READBACK_RELATIVE):
                    return f"{v:g} s below the minimum acceleration time {low:g} s"
            return ""
        if op == "setBaseOffset":
            problem = _rotation_problem(first)
            return f"the rotation is not orthonormal ({problem})" if problem else ""
        return ""

    def _judge_refusal(
        self, rule, obs, code, args_invalid, what, evidence, extra=()
    ) -> None:
        """A refusal the state demands: STATUS_ERR (lenient NG)."""
        allowed = {STATUS_ERR, *extra}
        if args_invalid:
            allowed.add(VALUE_ERR)
        if code in allowed:
            self._pass(rule)
        elif code == NG:
            self._violate(
                rule,
                obs,
                what,
                "STATUS_ERR",
                code_name(code),
                evidence,
                lenient_ok=True,
            )
        elif code == OK:
            self._violate(rule, obs, what, "STATUS_ERR", code_name(code), evidence)
        else:
            self.not_judged += 1

    # -- motions ----------------------------------------------------------------------
    def _on_motion(self, obs: _Obs, code: int, args: list, invalid: str) -> None:
        op = obs.op
        axes = self._axes
        info = self.manip_info
        axis_rule = axes is not None and (
            (op in NG_BELOW_FOUR_AXES and axes <= 3) or (op in CIRCULAR and axes == 1)
        )
        maybe_value_err = bool(invalid) or op in CARTESIAN_MOTIONS or op == "goHome"
        # Reasons that may apply whatever the state (spec 1.1: any passes).
        extra = {FULL_MOTION_QUEUE_ERR}
        if maybe_value_err:
            extra.add(VALUE_ERR)
        if axis_rule:
            extra.add(NG)
        if code == NOT_IMPLEMENTED or code <= VENDOR_CODE_MAX:
            self.not_judged += 1
        elif self._servo_off_held(obs):
            # STATUS_ERR is the code of an alarm (which may also have turned
            # the servo off): it passes unless a reading showed no alarm and
            # nothing that could raise one (a motion) came since.
            alarm_excluded = self._held(self._no_alarm, ("move",), obs)
            allowed = {NOT_SV_ON_ERR, *extra}
            if not alarm_excluded:
                allowed.add(STATUS_ERR)
            rules = ("MID.MOVE.1", "COMMON.SERVO.3")
            evidence = f"call #{self._servo_off.seq} read the servo off"  # type: ignore[union-attr]
            if not self._held(self._servo_off, ("servo_on",), obs):
                evidence += (
                    f" after call #{self._servo_off_ok.seq} servoOFF answered OK"  # type: ignore[union-attr]
                    " (no servoON since)"
                )
            if code == STATUS_ERR and alarm_excluded:
                evidence += f"; call #{self._no_alarm.seq} read no alarm"  # type: ignore[union-attr]
            if code in allowed:
                for rule in rules:
                    self._pass(rule)
            elif code in (OK, NG, STATUS_ERR):
                for rule in rules:
                    self._violate(
                        rule,
                        obs,
                        f"{op} with the servo off",
                        "NOT_SV_ON_ERR",
                        code_name(code),
                        evidence,
                    )
        elif self._held(self._alarm, ("clear",), obs):
            evidence = f"call #{self._alarm.seq} read an alarm"  # type: ignore[union-attr]
            for rule in ("MID.MOVE.2", "COMMON.ALARM.3"):
                self._judge_refusal(
                    rule,
                    obs,
                    code,
                    maybe_value_err,
                    f"{op} during an alarm",
                    evidence,
                    extra={NOT_SV_ON_ERR, *extra},
                )
        elif self._held(self._paused, PAUSE_ENDERS, obs):
            if code == OK:
                self._pass("MID.FLOW.1")
            elif code == STATUS_ERR:
                self._pending.append(
                    _Pending(obs, "refused_while_paused", code, bool(invalid))
                )
        # Argument rules, whatever the state.
        if op in GRIPPER_OPERATIONS and info is not None and not info["isGripper"]:
            if code == OK:
                self._violate(
                    "MID.GRIP.1",
                    obs,
                    f"{op} on an arm without a gripper",
                    "NOT_IMPLEMENTED",
                    code_name(code),
                )
            elif code == NOT_IMPLEMENTED:
                self._pass("MID.GRIP.1")
        elif op == "moveGripper" and invalid:
            self._judge_invalid("MID.GRIP.1", obs, code, invalid)
        elif op in GRIPPER_OPERATIONS and code == OK and info is not None:
            self._note_gripper_command(obs, args)
        if op in ("movePTPJointAbs", "movePTPJointRel") and invalid:
            rule = "MID.PTP.J.1" if op == "movePTPJointAbs" else "MID.PTP.J.3"
            self._judge_invalid(rule, obs, code, invalid)
        if axis_rule:
            if code == NG:
                self._pass("MID.AXES.1")
            elif code == OK:
                self._violate(
                    "MID.AXES.1",
                    obs,
                    f"{op} on a {axes}-axis arm",
                    "NG (this arm cannot do that kind of motion)",
                    code_name(code),
                )

    def _judge_invalid(self, rule: str, obs: _Obs, code: int, problem: str) -> None:
        if code == VALUE_ERR:
            self._pass(rule)
        elif code == OK:
            self._violate(
                rule,
                obs,
                f"{obs.op} with an invalid argument",
                "VALUE_ERR",
                "OK",
                problem,
            )
        else:
            self.not_judged += 1  # another reason to refuse may apply

    # -- servo and flow commands ------------------------------------------------------
    def _on_command(self, obs: _Obs, code: int) -> None:
        op = obs.op
        timing = self.timing
        if op == "servoON" and self._held(self._alarm, ("clear",), obs):
            self._judge_refusal(
                "COMMON.ALARM.3",
                obs,
                code,
                False,
                "servoON during an alarm",
                f"call #{self._alarm.seq} read an alarm",  # type: ignore[union-attr]
            )
            return
        if code != OK:
            return
        if op == "pause":
            self._watch_pause(obs)
        elif op == "servoOFF":
            self._servo_off_ok = obs
            self._expect(
                obs,
                ("COMMON.SERVO.1", "STATE.SERVO"),
                STATE_SERVO,
                0,
                timing.settle_s,
                ("servo_on",),
                False,
                "bit 0x01 = 0 once every axis is off",
            )
        elif op == "servoON":
            self._expect(
                obs,
                ("COMMON.SERVO.2", "STATE.SERVO"),
                STATE_SERVO,
                STATE_SERVO,
                timing.settle_s,
                ("servo_off",),
                True,
                "bit 0x01 = 1 once every axis is on (no alarm came)",
            )
        elif op == "resume":
            self._expect(
                obs,
                ("MID.FLOW.2", "STATE.PAUSE"),
                STATE_PAUSED,
                0,
                timing.state_lag_s,
                ("pause",),
                True,
                "bit 0x10 = 0 after resume",
            )
        elif op == "stop":
            self._expect(
                obs,
                ("MID.FLOW.3", "STATE.PAUSE"),
                STATE_PAUSED,
                0,
                timing.state_lag_s,
                ("pause",),
                True,
                "bit 0x10 = 0 after stop",
            )
            self._expect(
                obs,
                ("MID.FLOW.3",),
                STATE_MOVING,
                0,
                timing.settle_s,
                ("move",),
                True,
                "bit 0x02 = 0 once the stopped arm is at rest",
            )

    def _watch_pause(self, pause: _Obs) -> None:
        """An OK pause: watched when a motion may have run at the time (a
        motion command or resume came after the last stop, servo or alarm
        operation), so that the arm was not already stopping."""
        last_move = self._latest.get("move", -math.inf)
        stopping = (
            last_move == -math.inf
            or self._latest.get("unpause", -math.inf) > last_move  # a stop
            or any(
                self._latest.get(c, -math.inf) >= last_move
                for c in ("servo_on", "servo_off", "clear")
            )
        )
        self._pause_watch = None if stopping else _PauseWatch(pause)

    def _judge_pause(self, g: _Obs, state: int) -> None:
        """What a reading decides after a watched pause (servo on, no alarm,
        at least ``lag`` after it, and nothing since the pause began that
        could end the pause or start a motion):

        - MID.FLOW.1: if the first such reading shows motion, it must show the
          pause too: only a command could have started that motion, so it was
          running when the pause came, and the pause was effective;
        - STATE.MOVING (Ruling): once two joint readings show the paused arm
          at rest, a paused reading ``lag`` later must read bit 0x02 = 0
          (lenient: 1 while the halted motion is pending)."""
        watch = self._pause_watch
        if watch is None:
            return
        pause = watch.pause
        lag = self.timing.state_lag_s
        if self._caused_since((*PAUSE_ENDERS, "move"), pause.t_start):
            self._pause_watch = None
            return
        if (
            g.t_start < pause.t_end + lag
            or not state & STATE_SERVO
            or state & STATE_ALARM
        ):
            return
        since = (
            f"call #{pause.seq} pause answered OK; no resume, stop, servo "
            "operation, clearAlarms or motion command since"
        )
        if not watch.flow_judged:
            # The first reading decides; one at rest and not paused does not
            # (the motion may have ended before the pause came).
            watch.flow_judged = True
            if state & STATE_PAUSED:
                self._pass("MID.FLOW.1")
            elif state & STATE_MOVING:
                self._violate(
                    "MID.FLOW.1",
                    g,
                    f"getState {g.t_start - pause.t_end:.3f} s after pause",
                    "bit 0x10 = 1 (a moving arm decelerates to rest, paused)",
                    _state_text(state),
                    f"{since}: the motion was already running",
                )
        rest = watch.rest
        if (
            rest is not None
            and not watch.rest_judged
            and state & STATE_PAUSED
            and g.t_start >= rest[1].t_end + lag
        ):
            watch.rest_judged = True
            if state & STATE_MOVING:
                self._violate(
                    "STATE.MOVING",
                    g,
                    "getState of a paused arm that has come to rest",
                    "bit 0x02 = 0 (Ruling)",
                    _state_text(state),
                    f"{since}; calls #{rest[0].seq} and #{rest[1].seq} read the "
                    f"same joints (within {self.feedback_noise:g}) "
                    f"{rest[1].t_start - rest[0].t_end:.3f} s apart",
                    lenient_ok=True,
                )
            else:
                self._pass("STATE.MOVING")

    def _note_paused_joints(self, obs: _Obs, joints: list[float]) -> None:
        """A joint reading after a watched pause: two that agree within the
        feedback noise, at least ``lag`` apart, show the arm at rest."""
        watch = self._pause_watch
        if (
            watch is None
            or watch.rest is not None
            or obs.t_start < watch.pause.t_end
            or self._caused_since((*PAUSE_ENDERS, "move"), watch.pause.t_start)
        ):
            return
        anchor = watch.anchor
        if anchor is None or len(anchor[1]) != len(joints):
            watch.anchor = (obs, joints)
            return
        first, before = anchor
        if not all(
            abs(a - b) <= self.feedback_noise
            for a, b in zip(before, joints, strict=True)
        ):
            watch.anchor = (obs, joints)  # still moving: compare with this one
        elif obs.t_start - first.t_end >= self.timing.state_lag_s:
            watch.rest = (first, obs)

    # -- MID.GRIP.1: the gripper axis at rest -----------------------------------------
    # The spec judges the gripper "from the gripper axis of the feedback: open >
    # closed, and monotonic in the ratio"; where a ratio's target lies is the
    # maker's. Nor does a ratio say where the gripper stops: closing on an object
    # stops it short, and a halted motion (an alarm, pause, stop) stops it on the
    # way. So no two ratios' readings are compared as such; only the direction a
    # command must take the gripper from where it stood at rest is judged, where
    # the spec decides it. ``openGripper`` (100 = fully open, the widest there
    # is) never leaves it closer than it was, ``closeGripper`` (0) never wider;
    # and once a command visibly opened it, its target lies at least that wide,
    # so the next command with a ratio as large never leaves it closer (closing
    # likewise). Each holds whether the motion ran to its end, was halted or was
    # blocked. "Where it stood" and "where it ended" are joint readings at rest
    # (a getState at least the state lag after the command read bit 0x02 = 0:
    # MID.MOVE.4, the queue is empty), servo on and no alarm, with no call that
    # could move the arm in between but the one command.

    def _note_gripper_command(self, obs: _Obs, args: list) -> None:
        """An OK gripper command of a gripper arm (called before it counts as
        a motion cause): remember it with the gripper where it stood."""
        op = obs.op
        if op == "openGripper":
            ratio = GRIPPER_RATIO_MAX_PERCENT
        elif op == "closeGripper":
            ratio = GRIPPER_CLOSED_PERCENT
        else:
            first = args[0] if args else None
            if isinstance(first, bool) or not isinstance(first, int):
                self._grip_command = None
                return
            ratio = first
        if not GRIPPER_CLOSED_PERCENT <= ratio <= GRIPPER_RATIO_MAX_PERCENT:
            self._grip_command = None
            return
        before = self._grip_at
        if (
            before is None
            or before.causes != self._motion_causes
            or before.read.t_end > obs.t_start
            or self._caused_since(
                _REST_BREAKERS, before.rest.t_start - self.timing.state_lag_s
            )
        ):
            before = None
        self._grip_command = _GripCommand(obs, ratio, before, self._motion_causes + 1)

    def _note_gripper(self, obs: _Obs, rest: _Obs, joints: list[float]) -> None:
        """A joint reading at rest (``rest`` still holds): a gripper sample,
        which decides the pending gripper command."""
        info = self.manip_info
        if info is None or not info["isGripper"] or len(joints) != info["axisNum"] + 1:
            return
        state = rest.value
        if (
            not isinstance(state, int)
            or not state & STATE_SERVO
            or state & (STATE_ALARM | STATE_PAUSED)
            or self._alarm is not None
        ):
            return
        opening = joints[info["axisNum"]]
        command = self._grip_command
        if command is not None:
            self._grip_command = None
            if command.causes == self._motion_causes:
                self._grip_at = _GripSample(
                    obs,
                    rest,
                    opening,
                    self._motion_causes,
                    self._judge_gripper(command, obs, rest, opening),
                )
                return
        at = self._grip_at
        if at is not None and at.rest is rest and at.causes == self._motion_causes:
            return  # the same rest: the first sample (and what it proves) stands
        self._grip_at = _GripSample(obs, rest, opening, self._motion_causes)

    def _judge_gripper(
        self, command: _GripCommand, obs: _Obs, rest: _Obs, opening: float
    ) -> tuple[str, int, int] | None:
        """Judge where ``command`` left the gripper; returns what the sample
        proves of its target (``_GripSample.bound``)."""
        before = command.before
        if before is None:
            return None
        noise = self.feedback_noise
        ratio = command.ratio
        was = before.opening
        op = command.command.op
        bound = before.bound
        opens = closes = ""
        if ratio == GRIPPER_RATIO_MAX_PERCENT:
            opens = "100 % is fully open"
        elif bound is not None and bound[0] == "open" and ratio >= bound[1]:
            opens = (
                f"call #{bound[2]} ({bound[1]} %) opened it to {was:.6g}, so its "
                f"target lies there or wider, and {ratio} % no closer (monotonic)"
            )
        if ratio == GRIPPER_CLOSED_PERCENT:
            closes = "0 % is fully closed"
        elif bound is not None and bound[0] == "closed" and ratio <= bound[1]:
            closes = (
                f"call #{bound[2]} ({bound[1]} %) closed it to {was:.6g}, so its "
                f"target lies there or closer, and {ratio} % no wider (monotonic)"
            )
        at = (
            f"call #{before.read.seq} read {was:.6g} at rest before call "
            f"#{command.command.seq}, call #{obs.seq} {opening:.6g} at rest after "
            f"it (call #{rest.seq} read bit 0x02 = 0); no other motion, servo or "
            "resume call in between"
        )
        what = f"gripper axis of getFeedbackPosJoint after {op}({ratio} %)"
        if opens:
            self._check(
                "MID.GRIP.1",
                opening >= was - noise,
                obs,
                what,
                f"at least {was:.6g} (no closer than before, within {noise:g}): "
                f"{opens}",
                f"{opening:.6g}",
                at,
            )
        if closes:
            self._check(
                "MID.GRIP.1",
                opening <= was + noise,
                obs,
                what,
                f"at most {was:.6g} (no wider than before, within {noise:g}): {closes}",
                f"{opening:.6g}",
                at,
            )
        if opening > was + noise:
            return ("open", ratio, command.command.seq)
        if opening < was - noise:
            return ("closed", ratio, command.command.seq)
        return None

    # -- MID.FRAME.1: Cartesian feedback across a base-offset change -------------------
    # "After an OK set, Cartesian feedback of an arm at rest changes by exactly
    # that transform": with T_robot = offset⁻¹ · T_arm, a reading C1 under the
    # offset O and a reading C2 under N of an arm that did not move satisfy
    # C2 = N⁻¹ · O · C1 (as the suite's test_base_offset_changes_feedback_
    # exactly). Judged when C1 and C2 are read at rest under one getState's rest
    # (no call that could move the arm since, bit lag included), the OK
    # setBaseOffset between them is the only frame operation (setBaseOffset,
    # setControlPointOffset) called since C1, none in flight, and O is known
    # (what the arm last read back or accepted; an all-zero read is "no
    # offset", as the suite reads it).

    def _note_cartesian(self, obs: _Obs, pose: np.ndarray) -> None:
        """A Cartesian feedback reading with an orthonormal rotation."""
        rest = self._rest_held(obs)
        if rest is None or any(op in FRAME_OPERATIONS for op in self._in_flight):
            self._frame_anchor = self._frame_change = None
            return
        change = self._frame_change
        self._frame_change = None
        if (
            change is not None
            and change.frame_calls == self._frame_calls
            and change.anchor.rest is rest
            and change.set_call.t_end <= obs.t_start
        ):
            self._judge_frame(change, obs, pose)
        self._frame_anchor = _FrameAnchor(obs, rest, pose, self._frame_calls)

    def _note_base_offset_set(
        self, obs: _Obs, code: int, new: Any, invalid: str
    ) -> None:
        """A setBaseOffset (before it counts, and before its value is taken
        as the one held): with an anchor just before it, what it predicts."""
        self._frame_change = None
        anchor = self._frame_anchor
        setting = self._settings["setBaseOffset"]
        old = setting.known
        if (
            code != OK
            or invalid
            or setting.overlapped
            or anchor is None
            or anchor.frame_calls != self._frame_calls
            or anchor.read.t_end > obs.t_start
            or any(op in FRAME_OPERATIONS for op in self._in_flight)
            or self._caused_since(("setBaseOffset",), obs.t_start)
            or old is None
            or _rotation_problem(new) is not None
        ):
            return
        if _is_zero_matrix(old) and not setting.from_set:
            old4 = np.eye(4)  # read as the lenient "no offset"
        elif _rotation_problem(old) is None:
            old4 = _hg4(old)
        else:
            return
        self._frame_change = _FrameChange(
            anchor, obs, old4, _hg4(new), self._frame_calls + 1
        )

    def _judge_frame(self, change: _FrameChange, obs: _Obs, pose: np.ndarray) -> None:
        anchor = change.anchor
        predicted = np.linalg.inv(change.new) @ change.old @ anchor.pose
        gap = float(np.max(np.abs(pose[:3, :] - predicted[:3, :])))
        tolerance = FRAME_TOLERANCE_M + self.feedback_noise * FRAME_NOISE_LEVER_M
        self._check(
            "MID.FRAME.1",
            gap <= tolerance,
            obs,
            "getFeedbackPosCartesian at rest after setBaseOffset",
            f"offset⁻¹ · T_arm = new⁻¹ · old · before = {_hg_text(predicted)} "
            f"within {tolerance:g}",
            f"{_hg_text(pose)} (off by {gap:.3g})",
            f"call #{anchor.read.seq} read {_hg_text(anchor.pose)} under the offset "
            f"{_hg_text(change.old)}; call #{change.set_call.seq} setBaseOffset"
            f"({_hg_text(change.new)}) answered OK; at rest since call "
            f"#{anchor.rest.seq}, no motion, servo or other frame call in between",
        )

    # -- setters ----------------------------------------------------------------------
    def _on_setter(self, obs: _Obs, code: int, args: list, invalid: str) -> None:
        op = obs.op
        first = args[0] if args else None
        if op == "setSoftLimitJoint":
            if invalid:
                self._judge_invalid("COMMON.LIMIT.3", obs, code, invalid)
            if self._held(self._alarm, ("clear",), obs):
                self._judge_refusal(
                    "COMMON.LIMIT.5",
                    obs,
                    code,
                    bool(invalid),
                    "setSoftLimitJoint during an alarm",
                    f"call #{self._alarm.seq} read an alarm",  # type: ignore[union-attr]
                )
            else:
                self._pending.append(
                    _Pending(obs, "limit_while_moving", code, bool(invalid))
                )
        elif op in ("setSpeedJoint", "setSpeedCartesian"):
            if invalid:
                self._judge_invalid("MID.SPEED.1", obs, code, invalid)
            elif first == 0:
                if code == OK:
                    self._pass("MID.SPEED.1")
                elif code == VALUE_ERR:
                    self._violate(
                        "MID.SPEED.1",
                        obs,
                        f"{op}(0)",
                        "OK (Ruling: 0 is accepted)",
                        code_name(code),
                        lenient_ok=True,
                    )
        elif invalid:
            rule = {
                "setMaxSpeedJoint": "MID.SPEED.3",
                "setMaxSpeedCartesian": "MID.SPEED.4",
                "setMinAccelTimeJoint": "MID.ACCEL.1",
                "setMinAccelTimeCartesian": "MID.ACCEL.1",
                "setAccelTimeJoint": "MID.ACCEL.2",
                "setAccelTimeCartesian": "MID.ACCEL.2",
                "setSoftLimitCartesian": "MID.LIMIT.1",
                "setBaseOffset": "MID.FRAME.1",
                "setHome": "MID.HOME.2",
            }.get(op)
            if rule:
                self._judge_invalid(rule, obs, code, invalid)
        if op == "setBaseOffset":
            self._note_base_offset_set(obs, code, first, invalid)
        if op in _SETTINGS:
            setting = self._settings[op]
            value = args if op == "setSoftLimitCartesian" else first
            if self._caused_since((op,), obs.t_start):
                setting.known = None  # overlapping sets: unknown which won
                setting.refused = []
            elif code == OK:
                setting.known, setting.known_seq, setting.from_set = (
                    value,
                    obs.seq,
                    True,
                )
                setting.refused = []
                setting.overlapped = False
            elif setting.known is not None:
                setting.refused.append((obs.seq, value))

    # -- client findings --------------------------------------------------------------
    def _client_finding(self, kind: str, obs: _Obs, detail: str) -> None:
        self.client_counts[kind] += 1
        finding = ClientFinding(kind, obs.seq, obs.op, detail)
        self.client_findings.append(finding)
        self._found.append(finding)

    def _client_before(self, obs: _Obs, call: dict) -> None:
        view = self._client
        op = obs.op
        if op in MOTIONS:
            kind = (
                "joint"
                if op in JOINT_SPEED_MOTIONS
                else "cartesian"
                if op in CARTESIAN_SPEED_MOTIONS
                else None
            )
            if kind and kind not in view["speed"]:
                setter = "setSpeedJoint" if kind == "joint" else "setSpeedCartesian"
                self._client_finding(
                    "CLIENT.SPEED_NOT_SET",
                    obs,
                    f"no {setter} was accepted before it (the initial ratio is 0 %)",
                )
                view["speed"].add(kind)  # said once per kind
            refusal = view["refusal"]
            if refusal is not None:
                seq, refused_op, code = refusal
                self._client_finding(
                    "CLIENT.REFUSAL_IGNORED",
                    obs,
                    f"sent right after call #{seq} {refused_op} answered "
                    f"{code_name(code)}, with no call to handle it",
                )
            if view["servo_off"]:
                self._client_finding(
                    "CLIENT.MOTION_SERVO_OFF",
                    obs,
                    "the servo was off (no servoON since)",
                )
            elif view["alarm"]:
                self._client_finding(
                    "CLIENT.MOTION_IN_ALARM",
                    obs,
                    "an alarm had been read (no clearAlarms since)",
                )
        if op == "servoOFF" and view["moving"]:
            self._client_finding(
                "CLIENT.SERVO_OFF_WHILE_MOVING",
                obs,
                "the arm was last seen moving (or a motion was accepted since it "
                "was seen at rest) and no stop was sent",
            )

    def _client_after(self, obs: _Obs, code: int | None, call: dict) -> None:
        view = self._client
        op = obs.op
        outs = call.get("outs") or []
        view["refusal"] = (
            (obs.seq, op, code)
            if code is not None and code != OK and op not in GETTERS
            else None
        )
        if code != OK:
            return
        if op == "setSpeedJoint":
            view["speed"].add("joint")
        elif op == "setSpeedCartesian":
            view["speed"].add("cartesian")
        elif op == "servoOFF":
            view["servo_off"], view["moving"] = True, False
        elif op == "servoON":
            view["servo_off"] = False
        elif op == "clearAlarms":
            view["alarm"] = False
        elif op == "stop":
            view["moving"] = False
        elif op in MOTIONS:
            view["moving"] = True
        elif op == "getState" and outs and isinstance(outs[0], int):
            state = outs[0]
            view["servo_off"] = not state & STATE_SERVO
            view["alarm"] = bool(state & STATE_ALARM)
            view["moving"] = bool(state & STATE_MOVING)
        elif op == "getActiveAlarm" and outs and isinstance(outs[0], list):
            view["alarm"] = bool(outs[0])


# -- offline -------------------------------------------------------------------------


def ordered_calls(calls: list[dict]) -> list[tuple[dict, tuple[str, ...]]]:
    """The calls of a trace in the order the verifier is fed (by end, then
    seq), each with the operations still in flight when it ended: started
    before its end and ending after it, as the proxy sees them live."""
    readable = [
        c
        for c in calls
        if _num(c.get("t_start")) is not None and _num(c.get("t_end")) is not None
    ]
    readable.sort(key=lambda c: (float(c["t_end"]), int(c.get("seq") or 0)))
    # One sweep over starts and ends; at equal times an end goes first, since
    # a call that starts exactly when another ends was not in flight.
    events = []
    for i, c in enumerate(readable):
        events.append((float(c["t_start"]), 1, i))
        events.append((float(c["t_end"]), 0, i))
    events.sort()
    active: set[int] = set()
    flying: dict[int, tuple[str, ...]] = {}
    for t, kind, i in events:
        if kind == 1:
            active.add(i)
            continue
        active.discard(i)
        flying[i] = tuple(
            str(readable[j].get("op"))
            for j in active
            if float(readable[j]["t_end"]) > t
        )
    return [(c, flying[i]) for i, c in enumerate(readable)]


def verify_calls(verifier: Verifier, calls: list[dict]) -> list[Finding]:
    """Feed a whole trace's calls; returns every finding in order."""
    found: list[Finding] = []
    for call, flying in ordered_calls(calls):
        found.extend(verifier.feed(call, flying))
    return found


# -- reports (live and offline alike) --------------------------------------------------


def client_findings_json(verifier: Verifier) -> dict:
    kinds = {}
    for kind, count in verifier.client_counts.items():
        basis, meaning = CLIENT_FINDINGS[kind]
        first = [f for f in verifier.client_findings if f.kind == kind]
        kinds[kind] = {
            "basis": basis,
            "meaning": meaning,
            "count": count,
            "first": [f.to_json() for f in first[:LISTED_CLIENT_FINDINGS_PER_KIND]],
        }
    return {"count": sum(verifier.client_counts.values()), "kinds": kinds}


def verifier_report(
    verifier: Verifier,
    *,
    target: dict,
    started: str,
    duration_s: float,
    completed: bool,
    source: dict,
    abort_reason: str | None = None,
) -> dict:
    """report.json of a verifier run (live or offline): the same builder."""
    from conformance.report.json_report import build_verifier
    from conformance.spec.rules import load_catalogue

    ids = load_catalogue().ids()
    violations = verifier.violations()
    return build_verifier(
        rules=verifier.rule_entries(ids),
        target=target,
        level=verifier.level,
        started=started,
        duration_s=duration_s,
        completed=completed,
        verifier={
            **source,
            "calls": verifier.calls,
            "unreadable_calls": verifier.unreadable,
            "exercised": len(verifier.exercised),
            "exercised_rules": verifier.exercised,
            "judgeable_rules": len(JUDGED_RULES),
            "violations": sum(v.verdict is Verdict.FAIL for v in violations),
            "warnings": sum(v.verdict is Verdict.WARNING for v in violations),
            "replies_not_judged": verifier.not_judged,
            "timeout_scale": verifier.timeout_scale,
            "feedback_noise": verifier.feedback_noise,
        },
        client_findings=client_findings_json(verifier),
        abort_reason=abort_reason,
    )


def summary_lines(report: dict) -> list[str]:
    """What the terminal says at the end of a verifier run."""
    summary = report["summary"]
    counts = summary["counts"]
    lines = [
        f"verifier: {report['verifier']['calls']} calls judged; the traffic "
        f"exercised {summary['exercised']} of {len(report['rules'])} rules: "
        f"{counts['pass']} pass, {counts['fail']} fail, {counts['warning']} warning",
    ]
    for rule in report["rules"]:
        if rule["verdict"] in ("fail", "warning"):
            lines.append(f"  {rule['verdict']:<8} {rule['id']}")
    findings = report["client_findings"]
    if findings["count"]:
        lines.append(f"client findings: {findings['count']}")
        for kind, item in findings["kinds"].items():
            lines.append(f"  {item['count']:>5} {kind}")
    lines.append(
        "a verifier report judges only the traffic it saw: it claims no "
        "conformance (run jara-conform run for that)"
    )
    return lines


def exit_status(report: dict) -> int:
    return EXIT_VIOLATIONS if report["summary"]["counts"]["fail"] else EXIT_CLEAN


class FindingPrinter:
    """Prints findings as they come: every violation, the first
    ``PRINTED_CLIENT_FINDINGS_PER_KIND`` client findings of each kind, then
    one line saying the rest of that kind are counted in the report."""

    def __init__(self, say) -> None:
        self.say = say
        self.shown: Counter[str] = Counter()

    def __call__(self, finding: Finding) -> None:
        if not isinstance(finding, ClientFinding):
            self.say(finding.line())
            return
        shown = self.shown[finding.kind]
        self.shown[finding.kind] += 1
        if shown < PRINTED_CLIENT_FINDINGS_PER_KIND:
            self.say(finding.line())
        elif shown == PRINTED_CLIENT_FINDINGS_PER_KIND:
            self.say(
                f"client {finding.kind}: further findings of this kind are "
                "counted in the report"
            )


def publish_verdicts(report: dict, records: list[dict], folder: Path, say) -> None:
    """Write report.json and report.html into ``folder``, then print the
    summary and where the reports are (``say(text)``). Raises ``OSError``."""
    from conformance.report import write_verifier_reports

    write_verifier_reports(report, records, folder)
    for line in summary_lines(report):
        say(line)
    say(f"reports: {folder}")


def verify_trace(
    path: Path,
    *,
    level: str | None = None,
    timeout_scale: float | None = None,
    feedback_noise: float | None = None,
) -> tuple[dict, list[dict], list[Finding]]:
    """Judge a trace the suite or the proxy wrote: (report, records, findings).

    Level, scale and noise default to what the trace's run used, so a proxy's
    trace gives the verdicts the proxy gave. Raises ``TraceError``.
    """
    from conformance.report.mcap_trace import read_trace

    started = time.monotonic()
    trace = read_trace(path)
    run = trace.metadata.get("jara.run", {})
    manip_info = trace.metadata.get("jara.target", {}).get("manip_info")
    level = level or (run.get("level") if run.get("level") in LEVELS else "strict")
    scale = timeout_scale or _positive(run.get("timeout_scale")) or 1.0
    noise = feedback_noise
    if noise is None:
        noise = _positive(run.get("feedback_noise"), allow_zero=True)
    verifier = Verifier(
        manip_info if isinstance(manip_info, dict) else None,
        level,
        scale,
        DEFAULT_FEEDBACK_NOISE_RAD if noise is None else noise,
    )
    found = verify_calls(verifier, trace.calls)
    report = verifier_report(
        verifier,
        target={
            "common": str(run.get("common") or "(unknown)"),
            "middle": run.get("middle") or None,
            "manip_info": verifier.manip_info,
        },
        started=datetime.now(timezone.utc).isoformat(timespec="seconds"),
        duration_s=time.monotonic() - started,
        completed=trace.complete,
        source={
            "source": "trace",
            "trace": str(path),
            "trace_kind": str(run.get("kind") or "suite"),
            "trace_complete": trace.complete,
        },
        abort_reason=trace.problem or None,
    )
    return report, trace.records(), found


def _positive(value: Any, allow_zero: bool = False) -> float | None:
    number = _num(value)
    if number is None or not math.isfinite(number):
        return None
    return number if number > 0 or (allow_zero and number == 0) else None


def verify_command(args: Any) -> int:
    """``jara-conform verify TRACE.mcap``: the proxy's judgement, offline."""
    from conformance.report.mcap_trace import TraceError

    def say(text: str, err: bool = False) -> None:
        print(text, file=sys.stderr if err else sys.stdout, flush=True)

    scale = args.timeout_scale
    if scale is not None and not (math.isfinite(scale) and scale > 0):
        say("jara-conform verify: --timeout-scale must be a positive number", True)
        return EXIT_USAGE
    path = Path(args.trace)
    if not path.is_file():
        say(f"jara-conform verify: {path} is not a file", True)
        return EXIT_USAGE
    try:
        report, records, found = verify_trace(
            path, level=args.level, timeout_scale=scale
        )
    except TraceError as exc:
        say(f"jara-conform verify: {exc}", True)
        return EXIT_USAGE
    show = FindingPrinter(say)
    for finding in found:
        show(finding)
    if args.report_dir:
        folder = Path(args.report_dir)
    else:
        stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
        folder = Path("reports") / f"{stamp}-verify"
    try:
        publish_verdicts(report, records, folder, say)
    except OSError as exc:
        say(f"jara-conform verify: cannot write {folder}: {exc}", True)
        return EXIT_USAGE
    return exit_status(report)
