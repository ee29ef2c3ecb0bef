"""Multi-defect variants of the reference arm (issue 16 item 7).

A single fault of ``reference_impl/faults.py`` changes one behaviour and the
suite must catch it with one of its rules. A *composite* is an arm the way
real implementations come: a stub generated from the IDL and half filled in,
a component started without its hardware, a getter that raises or hangs,
several unrelated bugs at once. Its defects reach far beyond their own rules,
so it declares two sets (``Fault.rules`` and ``Fault.may_block``) and is
judged as a whole (``Fault.composite``): every rule of ``rules`` must be
``fail`` (``error`` for a call that never answers), a rule of ``may_block``
may be left ``error`` (blocked), and every other rule must ``pass``, be
``not_applicable`` or ``skipped``. ``benchmarks/kill_rate.py`` judges them so.

The two sets are declared by the spec (``shared/spec/interface.md``), never by
what the suite reports, on these principles:

- An operation that answers with a CORBA exception breaks ``RET.1``. Under the
  full profile every operation is required (spec section 5): one that says it
  is not provided (``CORBA.NO_IMPLEMENT``) breaks the rules of its own row of
  the spec's tables, as ``NOT_IMPLEMENTED`` would.
- A required operation that does not do what its row says (a getter without
  its value, a setter that refuses a valid setting, a refusal with the wrong
  code) breaks the rules of its row: a getter's defect is judged by the rules
  of the getter's row, once.
- A rule of *another* operation whose evidence rests on what is broken (a
  state bit that cannot be read, a motion that cannot be started or that never
  lasts long enough to be watched, a setting that cannot be read back) cannot
  be judged on that arm: it goes to ``may_block``. Only what truly cannot be
  judged goes there: a return code that can be read is judged. A motion is
  commanded only after its speed ratio was set (spec 3.4: the initial ratio
  is 0 %, so a client sets one before moving): where the setter fails, the
  rules of those motions are blocked too.
- Rules that need an alarm are ``not_applicable`` on an arm where the suite
  can bring none about (without ``--operator``, the suite raises a Cartesian
  soft-limit alarm through the Cartesian operations and soft-limit box).

The classes of the single faults are reused by composition (multiple
inheritance of engines and servants that override different methods). This
module is imported by ``reference_impl.faults``, which assembles the
catalogue ``FAULTS``: import the catalogue from there.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import jara_idl
from omniORB import CORBA

from reference_impl import engine as eng
from reference_impl import trajectory as tj
from reference_impl.engine import Engine, Reply
from reference_impl.faults import (
    NEVER_ANSWER_S,
    Fault,
    _GoHomeDefaultEngine,
    _ManipInfoChangesEngine,
    _masked_state,
    _MovesWithServoOffEngine,
    _ReleasableEngine,
    _ReservedCodeMiddle,
    _WrongShapeInfoCommon,
)
from reference_impl.servants import JARA_ARM, CommonServant, MiddleServant


def _operations(servant: type) -> frozenset[str]:
    """The IDL operations a servant class answers (its public methods)."""
    return frozenset(
        name
        for name in dir(servant)
        if not name.startswith("_") and callable(getattr(servant, name))
    )


COMMON_OPERATIONS = _operations(CommonServant)
MIDDLE_OPERATIONS = _operations(MiddleServant)


def _override(
    base: type, operations: frozenset[str], answer_with: Callable[..., Any], tag: str
) -> type:
    """A subclass of servant class ``base`` whose ``operations`` all answer
    ``answer_with(self, name, method, *args)`` (``method``: the base's)."""
    unknown = operations - _operations(base)
    if unknown:
        raise ValueError(f"{base.__name__} has no operation {sorted(unknown)}")

    def wrap(name: str) -> Any:
        method = getattr(base, name)

        def answer(self: Any, *args: Any) -> Any:
            return answer_with(self, name, method, *args)

        answer.__name__ = name
        return answer

    methods = {name: wrap(name) for name in sorted(operations)}
    return type(f"{tag}{base.__name__}", (base,), methods)


def _no_implement(base: type, operations: frozenset[str]) -> type:
    """``operations`` raise ``CORBA.NO_IMPLEMENT``, as the example servant
    ``omniidl -bpython -Wbexample`` generates does for every operation."""

    def answer_with(self: Any, name: str, method: Any, *args: Any) -> Any:
        raise CORBA.NO_IMPLEMENT(0, CORBA.COMPLETED_NO)

    return _override(base, operations, answer_with, "Stub")


def _answering(base: type, operations: frozenset[str], code: int, comment: str) -> type:
    """``operations`` answer ``code`` (getters with their well-formed
    out-parameters, those of the base's answer)."""

    def answer_with(self: Any, name: str, method: Any, *args: Any) -> Any:
        refusal = JARA_ARM.RETURN_ID(code, comment)
        if name.startswith("get"):
            return (refusal, *method(self)[1:])
        return refusal

    return _override(base, operations, answer_with, "Refusing")


# ---------------------------------------------------------------------------
# (a) stub_heavy: the IDL's example servant, half filled in
# ---------------------------------------------------------------------------

# What the stub filled in of the operations the joint-only profile makes
# optional (the Cartesian speed ratio, whose reply is malformed, and the
# Cartesian acceleration times); the rest of them, and pause and resume, are
# left as generated.
STUB_FILLED_IN_OPERATIONS = frozenset(
    {
        "setSpeedCartesian",
        "setMinAccelTimeCartesian",
        "getMinAccelTimeCartesian",
        "setAccelTimeCartesian",
    }
)
STUB_NO_IMPLEMENT_OPERATIONS = (
    jara_idl.CARTESIAN_AND_FRAME_OPERATIONS - STUB_FILLED_IN_OPERATIONS
) | {"pause", "resume"}


class _MalformedSpeedCartesianMiddle(MiddleServant):
    def setSpeedCartesian(self, spdRatio: int) -> Any:
        # The code alone where the RETURN_ID belongs: the servant-side ORB
        # cannot marshal it and the client gets CORBA.BAD_PARAM.
        return super().setSpeedCartesian(spdRatio).id


class _InstantMotionEngine(Engine):
    """Every accepted motion is over the moment it is queued: the feedback
    jumps to its end (a stub that writes the target into its position), so
    nothing ever reads as moving and the queue never fills."""

    def _enqueue(self, motion: tj.Motion, now: float) -> None:
        super()._enqueue(replace(motion, sdot_max=math.inf, sddot_max=math.inf), now)


class _StubHeavyEngine(
    _InstantMotionEngine, _MovesWithServoOffEngine, _masked_state(eng.BIT_SERVO)
):
    """Instant motions, accepted with the servo off; bit 0x01 never set."""


# ---------------------------------------------------------------------------
# (b) no_hardware: the component runs, its controller is not connected
# ---------------------------------------------------------------------------

# What answers without the hardware: the component's own configuration and
# state word, its (empty) alarm list, and switching off what is off.
NO_HARDWARE_ANSWERING = frozenset(
    {"getManipInfo", "getState", "getActiveAlarm", "clearAlarms", "servoOFF"}
)
NO_HARDWARE_COMMENT = "controller not connected"

# ---------------------------------------------------------------------------
# (c) get_state_unknown, (d) stop ignored, (f) a getter that hangs
# ---------------------------------------------------------------------------


class _GetStateUnknownCommon(CommonServant):
    def getState(self) -> Any:
        # A bug that escapes the servant: omniORBpy answers CORBA.UNKNOWN.
        raise KeyError("state word 0x1F not mapped")


class _StopIgnoredEngine(Engine):
    def stop(self) -> Reply:
        return eng._OK  # answers OK; the motion, the queue and a pause go on


class _SoftLimitsNeverAnswerCommon(CommonServant):
    def getSoftLimitJoint(self) -> Any:
        self._engine.hold(NEVER_ANSWER_S)  # type: ignore[attr-defined]
        return super().getSoftLimitJoint()


# ---------------------------------------------------------------------------
# (h) three unrelated single faults at once
# ---------------------------------------------------------------------------


class _InfoAndHomeEngine(_ManipInfoChangesEngine, _GoHomeDefaultEngine):
    """manip_info_changes and go_home_ignores_set_home in one engine."""


# Every rule that judges what a motion did while it ran, or a bit that only a
# running or paused motion shows: nothing to judge on an arm whose motions are
# over when they are queued, or that starts none.
_RUNNING_MOTION_RULES = (
    "STATE.MOVING",
    "STATE.PAUSE",
    "COMMON.SERVO.1",
    "COMMON.LIMIT.5",
    "MID.PTP.J.1",
    "MID.MOVE.4",
    "MID.MOVE.5",
    "MID.MOVE.8",
    "MID.FLOW.3",
)

# The rules of the Cartesian motion commands' own rows, and section 3.2's
# for a six-axis arm.
_CARTESIAN_ROW_RULES = (
    "MID.PTP.C.1",
    "MID.PTP.C.2",
    "MID.LIN.1",
    "MID.LIN.2",
    "MID.LIN.3",
    "MID.CIRC.1",
    "MID.CIRC.2",
    "MID.CIRC.3",
)
_CARTESIAN_MOTION_RULES = (*_CARTESIAN_ROW_RULES, "MID.AXES.6")

COMPOSITE_FAULTS: tuple[Fault, ...] = (
    Fault(
        "stub_heavy",
        (
            # exceptions instead of replies
            "RET.1",
            # bit 0x01 never set, though servoON answers OK
            "STATE.SERVO",
            "COMMON.SERVO.2",
            # motions accepted with the servo off
            "COMMON.SERVO.3",
            "MID.MOVE.1",
            # required operations raising NO_IMPLEMENT: their own rows
            "MID.FB.1",
            "MID.FRAME.1",
            "MID.FRAME.2",
            "MID.LIMIT.1",
            "MID.SPEED.4",
            "MID.FLOW.1",
            "MID.FLOW.2",
            # the Cartesian motions raise NO_IMPLEMENT: their rows (asked with
            # the servo off, moving nothing: no speed ratio needed)
            *_CARTESIAN_ROW_RULES,
            # setSpeedCartesian's reply cannot be marshalled
            "MID.SPEED.1",
            # instant motions: unbounded speed and acceleration, at any ratio
            "MID.SPEED.2",
            "MID.SPEED.3",
            "MID.ACCEL.3",
        ),
        "the IDL's example servant half filled in: "
        f"{len(STUB_NO_IMPLEMENT_OPERATIONS)} Middle operations (the Cartesian "
        "motions and feedback, frames, "
        "Cartesian limits and maximum speed, pause, resume) raise "
        "CORBA.NO_IMPLEMENT; setSpeedCartesian's reply is malformed "
        "(BAD_PARAM); bit 0x01 is never set; motions are accepted with the "
        "servo off and are over the moment they are queued (so bit 0x02 is "
        "never seen set and the queue never fills)",
        composite=True,
        # No motion lasts long enough to be watched. No Cartesian motion may be
        # commanded to move: a client must set the Cartesian speed ratio first
        # (the initial one is 0 %, spec 3.4), and setSpeedCartesian never
        # answers; so what the motions do (MID.AXES.6) is not judged, only that
        # they are missing. MID.MOVE.6: neither can the box be read or set;
        # RET.2: nor can what a refused setSoftLimitCartesian kept be read.
        may_block=(*_RUNNING_MOTION_RULES, "MID.AXES.6", "MID.MOVE.6", "RET.2"),
        engine=_StubHeavyEngine,
        middle=_no_implement(
            _MalformedSpeedCartesianMiddle, STUB_NO_IMPLEMENT_OPERATIONS
        ),
    ),
    Fault(
        "no_hardware",
        (
            # servoON answers NG: the servo never comes on
            "COMMON.SERVO.2",
            # getters answer NG without their values: their own rows
            "COMMON.FB.1",
            "COMMON.FB.2",
            "COMMON.LIMIT.1",
            "MID.FB.1",
            "MID.HOME.1",
            # setters answer NG, to valid and to invalid values (VALUE_ERR due)
            "COMMON.LIMIT.3",
            "MID.SPEED.1",
            "MID.SPEED.3",
            "MID.SPEED.4",
            "MID.ACCEL.1",
            "MID.ACCEL.2",
            "MID.LIMIT.1",
            "MID.FRAME.1",
            "MID.FRAME.2",
            "MID.HOME.2",
            # an ignored pause or resume must answer OK or STATUS_ERR
            "MID.FLOW.1",
            "MID.FLOW.2",
        ),
        "a component started without its controller: every operation but "
        f"{', '.join(sorted(NO_HARDWARE_ANSWERING))} answers NG "
        f"({NO_HARDWARE_COMMENT!r}): servoON, getFeedbackPosJoint, every "
        "getter, setter and motion of the Middle interface",
        composite=True,
        # Nothing can move: servoON never succeeds, so every rule about what
        # a motion does (and the servo-on half of STATE.SERVO) cannot be
        # judged; MID.FLOW.3 names no code for an ignored stop. No motion
        # command may be sent at all, not even with the servo off (MID.MOVE.1,
        # COMMON.SERVO.3): setSpeedJoint and setSpeedCartesian answer NG, and a
        # client sets a speed ratio before it commands a motion (spec 3.4).
        # Neither are the rules that compare two readings the arm never gives:
        # COMMON.LIMIT.2 (no setSoftLimitJoint answers OK, so none is read
        # back) and COMMON.FB.3 (neither feedback nor limits can be read).
        may_block=(
            *_RUNNING_MOTION_RULES,
            "COMMON.LIMIT.2",
            "COMMON.FB.3",
            "MID.MOVE.1",
            "COMMON.SERVO.3",
            "STATE.SERVO",
            "STATE.BUFFER",
            "COMMON.LIMIT.4",
            "MID.PTP.J.2",
            "MID.PTP.J.3",
            *_CARTESIAN_MOTION_RULES,
            "MID.HOME.3",
            "MID.GRIP.1",
            "MID.MOVE.3",
            "MID.MOVE.6",
            "MID.MOVE.7",
            "MID.SPEED.2",
            "MID.ACCEL.3",
            # The suite provokes an alarm by a motion past a soft limit (or an
            # emergency stop it cannot ask for): none can start here, so the
            # alarm rules have nothing to observe. STATE.RESERVED watches the
            # bits of a motion too.
            "STATE.ALARM",
            "STATE.RESERVED",
            "COMMON.ALARM.1",
            "COMMON.ALARM.2",
            "COMMON.ALARM.3",
            "MID.MOVE.2",
            # what a refusal kept cannot be read back (RET.2); RET.3 probes
            # the motions with the servo off and on, from the feedback pose.
            "RET.2",
            "RET.3",
        ),
        common=_answering(
            CommonServant,
            COMMON_OPERATIONS - NO_HARDWARE_ANSWERING,
            JARA_ARM.NG,
            NO_HARDWARE_COMMENT,
        ),
        middle=_answering(
            MiddleServant, MIDDLE_OPERATIONS, JARA_ARM.NG, NO_HARDWARE_COMMENT
        ),
    ),
    Fault(
        "get_state_unknown",
        (
            "RET.1",
            # getState's own rules: no bit is ever delivered
            "STATE.SERVO",
            "STATE.MOVING",
            "STATE.ALARM",
            "STATE.BUFFER",
            "STATE.PAUSE",
            # Not COMMON.ALARM.3: getState answers no better without an alarm.
        ),
        "getState lets a Python exception escape: the client gets "
        "CORBA.UNKNOWN; every other operation answers",
        composite=True,
        # The rules of other operations that a bit decides (return codes and
        # feedback are judged without it); STATE.RESERVED never fails.
        may_block=(
            "STATE.RESERVED",
            "COMMON.SERVO.1",
            "COMMON.SERVO.2",
            "COMMON.ALARM.1",
            "COMMON.ALARM.2",
            "MID.MOVE.3",
            "MID.MOVE.4",
            "MID.FLOW.1",
            "MID.FLOW.2",
            "MID.FLOW.3",
        ),
        common=_GetStateUnknownCommon,
    ),
    Fault(
        "stop_ignored_composite",
        ("MID.FLOW.3",),
        "stop answers OK and does nothing: the motion runs to its end, the "
        "queue runs on, a pause stays (its bit truly reads 1: the arm is still "
        "paused)",
        composite=True,
        # "Bit 0x10 = 1 until resume or stop": no stop takes effect, so the
        # bit after one cannot be judged (its resume half is).
        may_block=("STATE.PAUSE",),
        engine=_StopIgnoredEngine,
    ),
    Fault(
        "moving_bit_never_set",
        ("STATE.MOVING", "MID.MOVE.4"),
        "getState never sets bit 0x02 (moving); motions run as the "
        "reference's, so their rules are judged on the feedback",
        composite=True,
        engine=_masked_state(eng.BIT_MOVING),
    ),
    Fault(
        "soft_limits_never_answer",
        # getSoftLimitJoint's own rules (not COMMON.ALARM.3: it is no more
        # silent during an alarm than without one)
        ("COMMON.LIMIT.1", "COMMON.LIMIT.2"),
        "getSoftLimitJoint never answers (it sleeps far past any deadline); "
        "setSoftLimitJoint and every other operation answer",
        composite=True,
        answers=False,
        may_block=(
            # "... and keeps the old limits": only a read-back shows what was
            # kept.
            "COMMON.LIMIT.3",
            "COMMON.LIMIT.5",
            # With the joint soft limits unknown (and no joint_box in the
            # profile) the suite moves nothing, for it stays inside the arm's
            # own limits, and draws no value inside them (preconditions
            # joint_limits, start_pose): every case that moves the arm or
            # draws a joint value; RET.1 for the call that never answered.
            "COMMON.ALARM.1",
            "COMMON.ALARM.2",
            "COMMON.ALARM.3",
            "COMMON.FB.3",
            "COMMON.LIMIT.4",
            "COMMON.SERVO.1",
            "COMMON.SERVO.3",
            "MID.ACCEL.2",
            "MID.ACCEL.3",
            "MID.AXES.6",
            "MID.CIRC.1",
            "MID.CIRC.2",
            "MID.CIRC.3",
            "MID.FLOW.1",
            "MID.FLOW.2",
            "MID.FLOW.3",
            "MID.FRAME.1",
            "MID.FRAME.2",
            "MID.GRIP.1",
            "MID.HOME.1",
            "MID.HOME.3",
            "MID.LIMIT.1",
            "MID.LIN.1",
            "MID.LIN.2",
            "MID.LIN.3",
            "MID.MOVE.1",
            "MID.MOVE.2",
            "MID.MOVE.3",
            "MID.MOVE.4",
            "MID.MOVE.5",
            "MID.MOVE.6",
            "MID.MOVE.7",
            "MID.MOVE.8",
            "MID.PTP.C.1",
            "MID.PTP.C.2",
            "MID.PTP.J.1",
            "MID.PTP.J.2",
            "MID.PTP.J.3",
            "MID.SPEED.2",
            "MID.SPEED.3",
            "MID.SPEED.4",
            "RET.1",
            "RET.2",
            "RET.3",
            "STATE.ALARM",
            "STATE.BUFFER",
            "STATE.MOVING",
            "STATE.PAUSE",
            "STATE.RESERVED",
            "STATE.SERVO",
        ),
        engine=_ReleasableEngine,
        common=_SoftLimitsNeverAnswerCommon,
    ),
    Fault(
        "manip_info_unmarshallable",
        ("RET.1", "COMMON.INFO.1"),
        "the arm of malformed_manip_info judged as a whole: getManipInfo "
        "returns the RETURN_ID without its ManipInfo (BAD_PARAM), so axisNum "
        "and isGripper are never known",
        composite=True,
        # The rules stated in terms of axisNum and isGripper.
        may_block=("COMMON.FB.1", "COMMON.LIMIT.1", "MID.GRIP.1"),
        common=_WrongShapeInfoCommon,
    ),
    Fault(
        "three_unrelated_faults",
        ("RET.1", "MID.SPEED.1", "COMMON.INFO.1", "MID.HOME.3"),
        "reserved_return_code, manip_info_changes and go_home_ignores_set_home at once",
        composite=True,
        engine=_InfoAndHomeEngine,
        middle=_ReservedCodeMiddle,
    ),
)
