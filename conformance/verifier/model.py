"""The verifier's model of the arm: what the traffic proves of its state.

A reply is one instant of the arm somewhere inside its call; nothing is
assumed about calls the verifier did not see. Each state bit changes only in
known ways:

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

This module holds that model: the observations (:class:`Obs`), the causes
each operation is (:data:`CAUSES`), the settings and their getters
(:data:`SETTINGS`), what a later reading must show (:class:`Expectation`,
:class:`Pending`), and :class:`Model`, the state every rule family reads and
the helpers they record verdicts with. The families are mixins of it.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from conformance.spec.profile import DEFAULT_FEEDBACK_NOISE_RAD
from conformance.spec.tolerances import Timing
from conformance.spec.verdicts import LEVELS, Verdict
from conformance.spec.vocabulary import (
    MOTION_OPERATIONS,
    NG,
    OK,
    STATUS_ERR,
    VALUE_ERR,
    code_name,
)
from conformance.verifier.findings import ClientFinding, Finding, RuleTally, Violation

if TYPE_CHECKING:  # the state the families keep, for its annotations only
    from conformance.verifier.flow import PauseWatch
    from conformance.verifier.frames import FrameAnchor, FrameChange
    from conformance.verifier.gripper import GripCommand, GripSample

# The command cycle assumed when the traffic never showed ManipInfo (ms): slow,
# so that state bits are given more time to follow, never less.
UNKNOWN_CMD_CYCLE_MS = 100
MOTIONS = frozenset(MOTION_OPERATIONS)
# The cause classes after which an arm read at rest may no longer be where it
# was (as COMMON.FB.2 judges it).
REST_BREAKERS = ("move", "servo_off")

# What may change each state bit (the model of the module docstring).
CAUSES: dict[str, frozenset[str]] = {
    "servo_on": frozenset({"servoON"}),
    "servo_off": frozenset({"servoOFF"}),
    "clear": frozenset({"clearAlarms"}),
    "move": MOTIONS | {"resume", "servoON"},
    "pause": frozenset({"pause"}),
    "unpause": frozenset({"resume", "stop"}),
}
CLASSES_OF: dict[str, tuple[str, ...]] = {}
for _cls, _ops in CAUSES.items():
    for _op in _ops:
        CLASSES_OF[_op] = (*CLASSES_OF.get(_op, ()), _cls)
PAUSE_ENDERS = ("unpause", "servo_on", "servo_off", "clear")

# A setting, its setter and getter, and the rule that a get returns the set.
SETTINGS: dict[str, tuple[str, str]] = {
    "setSoftLimitJoint": ("getSoftLimitJoint", "COMMON.LIMIT.2"),
    "setMaxSpeedJoint": ("getMaxSpeedJoint", "MID.SPEED.3"),
    "setMaxSpeedCartesian": ("getMaxSpeedCartesian", "MID.SPEED.4"),
    "setMinAccelTimeJoint": ("getMinAccelTimeJoint", "MID.ACCEL.1"),
    "setMinAccelTimeCartesian": ("getMinAccelTimeCartesian", "MID.ACCEL.1"),
    "setSoftLimitCartesian": ("getSoftLimitCartesian", "MID.LIMIT.1"),
    "setBaseOffset": ("getBaseOffset", "MID.FRAME.1"),
    "setHome": ("getHome", "MID.HOME.1"),
}
SETTER_OF = {getter: setter for setter, (getter, _) in SETTINGS.items()}


@dataclass(frozen=True)
class Obs:
    """An observation (or an accepted command) at some instant in its call."""

    seq: int
    op: str
    t_start: float
    t_end: float
    value: Any = None


@dataclass
class Setting:
    known: Any = None  # the value the arm holds, when the traffic tells
    known_seq: int = 0
    from_set: bool = False  # known from an OK set (else from a read)
    # known from a read that a set overlapped: either value may be the one held
    overlapped: bool = False
    refused: list[tuple[int, Any]] = field(default_factory=list)


@dataclass
class Expectation:
    """What a later getState must show after an accepted command."""

    source: Obs
    rules: tuple[str, ...]
    mask: int
    want: int  # the masked bits must equal this
    after_s: float  # from the source's end: a getState from then on decides
    cancel: tuple[str, ...]  # cause classes that end the expectation
    needs_servo_and_no_alarm: bool
    expected: str
    # servoON's expectation: the first reading, from ``lag`` before the
    # deciding time on, that showed the servo off and no alarm.
    miss: Obs | None = None


@dataclass
class Pending:
    """A judgment of a call that the next getState decides."""

    call: Obs
    kind: str  # "limit_while_moving" or "refused_while_paused"
    code: int
    args_invalid: bool


class Model:
    """The state the traffic has shown so far, and how verdicts are recorded.

    ``manip_info`` (dict of ManipInfo fields) is what the arm said at the
    start, when known; a getManipInfo in the traffic also teaches it.
    ``level`` is "strict" or "lenient"; ``timeout_scale`` the global factor
    time tolerances are scaled by; ``feedback_noise`` the profile's noise
    (COMMON.FB.2). ``judged_rules`` (set by the class that composes the
    families) are the rules tallied.
    """

    judged_rules: tuple[str, ...] = ()

    def __init__(
        self,
        manip_info: dict | None = None,
        level: str = "strict",
        timeout_scale: float = 1.0,
        feedback_noise: float = DEFAULT_FEEDBACK_NOISE_RAD,
    ) -> None:
        if level not in LEVELS:
            raise ValueError(f"level must be strict or lenient, not {level!r}")
        self.level = level
        self.timeout_scale = timeout_scale
        self.feedback_noise = feedback_noise
        self.manip_info: dict | None = None
        self.timing = Timing(UNKNOWN_CMD_CYCLE_MS / 1000.0, timeout_scale)
        self.tallies: dict[str, RuleTally] = {r: RuleTally() for r in self.judged_rules}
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
        self._settings: dict[str, Setting] = {s: Setting() for s in SETTINGS}
        self._expectations: list[Expectation] = []
        self._pending: list[Pending] = []
        self._servo_off: Obs | None = None
        self._servo_off_ok: Obs | None = None  # the latest servoOFF answered OK
        self._servo_on_ok: Obs | None = None  # the latest servoON answered OK
        self._alarm_seen: Obs | None = None  # the latest reading of an alarm
        self._pause_watch: PauseWatch | None = None
        self._alarm: Obs | None = None
        # The getters seen answering OK with no alarm held, and the non-OK
        # answers during an alarm of the others, judged (COMMON.ALARM.3) once
        # such a getter answers OK without one: one that never does is
        # broken alarm or not, which is no evidence of this rule.
        self._ok_without_alarm: set[str] = set()
        self._failed_in_alarm: dict[str, list[tuple]] = {}
        # The latest reading that showed no alarm (getState bit 0x04 = 0, or
        # getActiveAlarm empty), None once one showed an alarm.
        self._no_alarm: Obs | None = None
        self._paused: Obs | None = None
        self._rest: Obs | None = None
        self._rest_reading: tuple[Obs, list[float]] | None = None
        # The latest motion command answered OK, and its joint target when it
        # gives one (movePTPJointAbs): what a still arm may still be doing.
        self._last_motion: tuple[Obs, list[float] | None] | None = None
        self._moving_bit_shown_for = 0  # the motion whose hidden run was told
        self._last_state: Obs | None = None
        self._last_alarms: Obs | None = None
        self._vendor_bits_seen: set[int] = set()
        self._last_stop_end = -math.inf
        self._last_ok_move_end = -math.inf
        # After an OK stop: a reading of the arm at rest, then an OK resume
        # (MID.FLOW.3: a motion after both was stored before the stop).
        self._rest_after_stop: Obs | None = None
        self._resume_after_rest: Obs | None = None
        # MID.GRIP.1 and MID.FRAME.1 from readings at rest.
        self._motion_causes = 0  # accepted or unanswered calls of REST_BREAKERS
        self._frame_calls = 0  # calls of FRAME_OPERATIONS, whatever they answered
        self._grip_at: GripSample | None = None
        self._grip_command: GripCommand | None = None
        self._frame_anchor: FrameAnchor | None = None
        self._frame_change: FrameChange | None = None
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
        obs: Obs,
        what: str,
        expected: str,
        actual: str,
        evidence: str = "",
        lenient_ok: bool = False,
        warning_only: bool = False,
        rests_on: tuple[str, ...] = (),
    ) -> None:
        """Record a violation: FAIL, or WARNING when ``lenient_ok`` and the
        level is lenient, or WARNING at any level when ``warning_only`` (a
        finding the spec reports as a warning, never as a failure).
        ``rests_on``: the rules whose breach would explain the reply as well
        (:func:`~.findings.settle`)."""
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
            rests_on,
        )
        self.tallies[rule_id].violations.append(violation)
        self._found.append(violation)

    def _check(self, rule, ok, obs, what, expected, actual, evidence="") -> None:
        if ok:
            self._pass(rule)
        else:
            self._violate(rule, obs, what, expected, actual, evidence)

    def _caused_since(self, classes: Iterable[str], t: float) -> bool:
        """Whether a cause of ``classes`` may have acted after time ``t``."""
        classes = tuple(classes)
        if any(self._latest.get(c, -math.inf) > t for c in classes):
            return True
        return any(
            op in classes or any(c in classes for c in CLASSES_OF.get(op, ()))
            for op in self._in_flight
        )

    def _held(self, fact: Obs | None, classes: Iterable[str], obs: Obs) -> bool:
        """Whether ``fact``, read before ``obs`` began, still held during it."""
        return (
            fact is not None
            and fact.t_end <= obs.t_start
            and not self._caused_since(classes, fact.t_start - self.timing.state_lag_s)
        )

    def _rest_held(self, obs: Obs) -> Obs | None:
        """The getState that read the arm at rest before ``obs`` began, when
        nothing that could move it (a motion command, resume, a servo
        operation) may have acted since, bit lag included; else None."""
        rest = self._rest
        if (
            rest is None
            or rest.t_end > obs.t_start
            or self._caused_since(REST_BREAKERS, rest.t_start - self.timing.state_lag_s)
        ):
            return None
        return rest

    def _servo_off_held(self, obs: Obs) -> bool:
        """Whether the latest servo-off reading still held during ``obs``.

        A servoON shortly before the reading may not show in it yet, so it
        does not prove the servo off (``_held``) -- unless a servoOFF answered
        OK after that servoON, before the reading began: then servo off was
        the last servo command and the reading agrees with it.

        A reading never outweighs the arm's own replies: when the last servo
        command answered OK was servoON and no alarm was read since, a reading
        of the servo off contradicts the arm itself (STATE.SERVO judges that
        bit), so it proves nothing about the servo here."""
        fact = self._servo_off
        if self._replies_say_servo_on(obs):
            return False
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

    def _replies_say_servo_on(self, obs: Obs) -> bool:
        """The last servo command the arm answered OK before ``obs`` was
        servoON, and no reading showed an alarm (which may turn it off) since."""
        on, off = self._servo_on_ok, self._servo_off_ok
        if on is None or on.t_end > obs.t_start:
            return False
        if off is not None and off.t_start >= on.t_start:
            return False
        alarm = self._alarm_seen
        return alarm is None or alarm.t_start < on.t_start

    def _register_cause(self, obs: Obs, code: int | None) -> None:
        if code is not None and code != OK:
            if obs.op in MOTIONS:
                self._latest["refused_move"] = obs.t_end
            return  # RET.2: a refusal changes nothing
        for cls in CLASSES_OF.get(obs.op, ()):
            self._latest[cls] = obs.t_end
        if any(c in REST_BREAKERS for c in CLASSES_OF.get(obs.op, ())):
            self._motion_causes += 1
        if obs.op in SETTINGS:
            self._latest[obs.op] = obs.t_end
            if code is None:  # no reply: the setting may hold either value
                self._settings[obs.op].known = None
                self._settings[obs.op].refused = []
        if code == OK and obs.op in MOTIONS:
            self._last_ok_move_end = obs.t_end
        if code == OK and obs.op == "stop":
            self._last_stop_end = obs.t_end

    def _expect(self, source: Obs, rules, mask, want, after_s, cancel, needs, text):
        self._expectations.append(
            Expectation(
                source, tuple(rules), mask, want, after_s, tuple(cancel), needs, text
            )
        )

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
