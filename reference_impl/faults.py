"""The catalogue of faulty and benign variants of the reference arm.

Each variant changes one behaviour of the reference the way a real
implementation might get it wrong (a *fault*, which names the spec rules it
breaks) or choose differently where the spec allows it (a *benign* variant,
which breaks none and must pass at strict). A variant is a subclass of the
engine or of a servant that overrides one method, or a serve option (command
cycle, queue depth). ``jara-conform serve --fault NAME`` serves one;
``--list-faults`` lists them. The quality tests (``tests/quality/``) prove the
suite catches every fault with the right rule and passes every benign variant.
The multi-defect variants (*composites*, ``reference_impl/composite_faults.py``)
join the catalogue ``FAULTS`` when it is first used (``_catalogue``).
"""

from __future__ import annotations

import functools
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import jara_idl
import numpy as np

from reference_impl import engine as eng
from reference_impl.engine import Engine, Reply
from reference_impl.servants import JARA_ARM, CommonServant, MiddleServant

# A call that "never answers" waits this long (s): far past any client
# deadline, yet it ends when the arm shuts down, so the process exits cleanly.
NEVER_ANSWER_S = 3600.0
# A slow acknowledgement, as real controllers give (MID.MOVE.8 allows tens of
# milliseconds).
SLOW_ACK_S = 0.04
# How long after the event a late state bit follows it (s): far beyond the
# suite's STATE_LAG_CYCLES at any cycle the reference serves.
LATE_BIT_S = 0.3
# How far a faulty PTP misses its target (rad), far beyond the suite's
# POSE_REACHED_RAD.
MISSED_TARGET_RAD = 0.02
# The reserved return code the faulty arm answers with (spec 1.1: -7..-9999).
RESERVED_CODE = -7
# A reserved alarm code (spec 1.3: 0x6..0x3FF).
RESERVED_ALARM_CODE = 0x6
# How much a faulty Cartesian feedback scales its rotation part: far beyond the
# spec's orthonormality tolerance of 1e-6.
SKEW = 1e-3
# The posture bits of structFlag (six_axis, seven_axis: see kinematics.py).
FLAG_BITS = 0x7
# A vendor state bit (spec 1.2: above 0x10 is the maker's).
VENDOR_STATE_BIT = 0x100
# Shift_JIS for "normal end" and "soft limit exceeded", as a Japanese
# controller writes them; the servants send text as Latin-1, so the client
# receives the bytes as Latin-1 characters (mojibake, C1 controls included).
SJIS_OK = "正常終了".encode("shift_jis").decode("latin-1")
SJIS_ALARM = "ソフトリミット超過".encode("shift_jis").decode("latin-1")


@dataclass(frozen=True)
class Fault:
    """One variant of the reference arm.

    ``rules``: the spec rule ids a fault breaks (empty for a benign variant).
    ``checks``: the rules the suite runs against it (default: ``rules``).
    ``profile``: the suite profile to run it with (None: the default one).
    ``lenient_warning``: it only breaks a strict Ruling, so ``--level
    lenient`` gives ``warning`` instead of ``fail``.
    ``answers``: False when a call never answers (the suite gives ``error``).
    ``full_depth``: the suite catches it only without ``--quick`` (the case
    that sees it is left out of quick runs).
    ``composite``: a multi-defect arm (``reference_impl/composite_faults.py``),
    judged as a whole: every rule of ``rules`` must be ``fail`` (``error``
    when ``answers`` is False), and no rule outside ``rules`` and
    ``may_block`` may be ``fail`` or ``error``.
    ``may_block``: for a composite, the rules whose evidence rests on what it
    breaks (a state bit that cannot be read, a motion that cannot be started),
    which a correct suite may leave ``error`` (blocked) rather than judge;
    every other rule it does not break must pass, be not applicable or
    skipped.
    """

    name: str
    rules: tuple[str, ...]
    what: str
    benign: bool = False
    profile: str | None = None
    lenient_warning: bool = False
    answers: bool = True
    full_depth: bool = False
    checks: tuple[str, ...] = ()
    composite: bool = False
    may_block: tuple[str, ...] = ()
    engine: type[Engine] = Engine
    common: type[CommonServant] = CommonServant
    middle: type[MiddleServant] = MiddleServant
    serve: dict[str, Any] = field(default_factory=dict)

    @property
    def checked_rules(self) -> tuple[str, ...]:
        return self.checks or self.rules


# ---------------------------------------------------------------------------
# Helpers the variants share
# ---------------------------------------------------------------------------


class _ReleasableEngine(Engine):
    """An engine whose shutdown also releases calls held back on purpose."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.released = threading.Event()

    def shutdown(self) -> None:
        self.released.set()
        super().shutdown()

    def hold(self, seconds: float) -> None:
        """Wait ``seconds`` or until the arm shuts down."""
        self.released.wait(seconds)


def _with_comment(reply: Any, comment: str) -> Any:
    """A servant's reply with every RETURN_ID comment replaced."""
    if isinstance(reply, tuple):
        return (_with_comment(reply[0], comment), *reply[1:])
    return JARA_ARM.RETURN_ID(reply.id, comment)


def _rewrite_comments(base: type, comment: str) -> type:
    """A subclass of servant class ``base`` whose every reply carries
    ``comment``."""

    def wrap(name: str) -> Any:
        method = getattr(base, name)

        def answer(self: Any, *args: Any) -> Any:
            return _with_comment(method(self, *args), comment)

        answer.__name__ = name
        return answer

    operations = {
        name: wrap(name)
        for name in dir(base)
        if not name.startswith("_") and callable(getattr(base, name))
    }
    return type(f"Sjis{base.__name__}", (base,), operations)


# ---------------------------------------------------------------------------
# CORBA-level faults: exceptions, wrong shapes, replies that never come
# ---------------------------------------------------------------------------


class _NeverAnswersCommon(CommonServant):
    def getActiveAlarm(self) -> Any:
        self._engine.hold(NEVER_ANSWER_S)  # type: ignore[attr-defined]
        return super().getActiveAlarm()


class _HomeNeverAnswersMiddle(MiddleServant):
    def getHome(self) -> Any:
        self._engine.hold(NEVER_ANSWER_S)  # type: ignore[attr-defined]
        return super().getHome()


class _WrongShapeInfoCommon(CommonServant):
    def getManipInfo(self) -> Any:
        # The RETURN_ID alone, without the ManipInfo (as _WrongShapeMiddle).
        return super().getManipInfo()[0]


class _WrongShapeMiddle(MiddleServant):
    def getHome(self) -> Any:
        # The RETURN_ID alone, without the out-parameter: the servant-side ORB
        # cannot marshal it and the client gets a system exception.
        return super().getHome()[0]


class _NoImplementMiddle(MiddleServant):
    def getMinAccelTimeCartesian(self) -> Any:
        from omniORB import CORBA

        raise CORBA.NO_IMPLEMENT(0, CORBA.COMPLETED_NO)


class _UnknownMiddle(MiddleServant):
    def setMaxSpeedCartesian(self, speed: Any) -> Any:
        # A bug that escapes the servant: omniORBpy answers CORBA.UNKNOWN.
        raise ZeroDivisionError("division by zero in the speed converter")


class _ReservedCodeMiddle(MiddleServant):
    def setSpeedJoint(self, spdRatio: int) -> Any:
        reply = super().setSpeedJoint(spdRatio)
        if reply.id == JARA_ARM.VALUE_ERR:
            return JARA_ARM.RETURN_ID(RESERVED_CODE, "ratio out of range")
        return reply


class _BlockingEngine(Engine):
    def move_ptp_joint(self, q: Sequence[float], relative: bool) -> Reply:
        reply = super().move_ptp_joint(q, relative)
        if reply.code == eng.OK and not relative:
            while self.state_bits() & eng.BIT_MOVING:
                time.sleep(self.cmd_cycle_s)
        return reply


# ---------------------------------------------------------------------------
# Return codes and refusals
# ---------------------------------------------------------------------------


class _ServoOffStatusErrEngine(Engine):
    def _precheck(self) -> Reply | None:
        if not self._servo:
            return Reply(eng.STATUS_ERR, "not ready")
        return super()._precheck()


class _MovesWithServoOffEngine(Engine):
    def _precheck(self) -> Reply | None:
        servo, self._servo = self._servo, True
        try:
            return super()._precheck()
        finally:
            self._servo = servo


class _MovesDuringAlarmEngine(Engine):
    def _precheck(self) -> Reply | None:
        alarms, self._alarms = self._alarms, []
        try:
            return super()._precheck()
        finally:
            self._alarms = alarms


class _ServoOnAlarmNgEngine(Engine):
    def servo_on(self) -> Reply:
        reply = super().servo_on()
        return Reply(eng.NG, reply.comment) if reply.code == eng.STATUS_ERR else reply


class _FullQueueStatusErrEngine(Engine):
    def _precheck(self) -> Reply | None:
        reply = super()._precheck()
        if reply is not None and reply.code == eng.FULL_MOTION_QUEUE_ERR:
            return Reply(eng.STATUS_ERR, reply.comment)
        return reply


class _RefusedLimitsKeptEngine(Engine):
    def set_soft_limit_joint(self, limits: list[tuple[float, float]]) -> Reply:
        reply = super().set_soft_limit_joint(limits)
        if reply.code == eng.VALUE_ERR and len(limits) == self._n:
            with self._lock:
                self._soft_joint = tuple((float(lo), float(up)) for lo, up in limits)
        return reply


class _RefusedLimitsKeptCommon(CommonServant):
    def setSoftLimitJoint(self, softLimit: Sequence[Any]) -> Any:
        # Checks only the length; the engine refuses lower > upper but keeps it.
        if len(softLimit) != self._shape.axis_num:
            return super().setSoftLimitJoint(softLimit)
        limits = [(float(v.lower), float(v.upper)) for v in softLimit]
        reply = self._engine.set_soft_limit_joint(limits)
        return JARA_ARM.RETURN_ID(int(reply.code), reply.comment)


class _LimitsWhileMovingEngine(Engine):
    def _refuse_while_busy(self, what: str, alarm_too: bool) -> Reply | None:
        return None


class _LimitsNgWhileMovingEngine(Engine):
    def set_soft_limit_joint(self, limits: list[tuple[float, float]]) -> Reply:
        reply = super().set_soft_limit_joint(limits)
        return Reply(eng.NG, reply.comment) if reply.code == eng.STATUS_ERR else reply


class _ZeroRatioRefusedEngine(Engine):
    def _set_ratio(self, ratio_percent: int, attr: str) -> Reply:
        if int(ratio_percent) == 0:
            return Reply(eng.VALUE_ERR, "a speed ratio of 0 % is not accepted")
        return super()._set_ratio(ratio_percent, attr)


class _HomeOutsideLimitsAcceptedEngine(Engine):
    def set_home(self, q: Sequence[float]) -> Reply:
        with self._lock:
            self._home = tuple(float(v) for v in q)
        return eng._OK


# ---------------------------------------------------------------------------
# State bits
# ---------------------------------------------------------------------------


def _masked_state(bit: int) -> type[Engine]:
    """An engine whose getState never shows ``bit``."""

    class Masked(Engine):
        def state_bits(self) -> int:
            return super().state_bits() & ~bit

    return Masked


class _LateMovingBitEngine(Engine):
    def state_bits(self) -> int:
        bits = super().state_bits()
        with self._lock:
            ended = self._history[-1].t_end if self._history else -LATE_BIT_S
        if time.monotonic() - ended < LATE_BIT_S:
            bits |= eng.BIT_MOVING
        return bits


class _PauseBitStuckEngine(Engine):
    def resume(self) -> Reply:
        reply = super().resume()
        self.stuck_pause = True
        return reply

    def stop(self) -> Reply:
        self.stuck_pause = False
        return super().stop()

    def state_bits(self) -> int:
        bits = super().state_bits()
        return bits | eng.BIT_PAUSED if getattr(self, "stuck_pause", False) else bits


class _PausedReadsMovingEngine(Engine):
    def state_bits(self) -> int:
        bits = super().state_bits()
        with self._lock:
            if self._paused and self._stored_count():
                bits |= eng.BIT_MOVING
        return bits


class _VendorBitEngine(Engine):
    def state_bits(self) -> int:
        return super().state_bits() | VENDOR_STATE_BIT


# ---------------------------------------------------------------------------
# Servo and alarms
# ---------------------------------------------------------------------------


class _ServoOffKeepsMovingEngine(Engine):
    def servo_off(self) -> Reply:
        with self._lock:
            self._servo = False
        return eng._OK


class _ClearAlarmsIgnoredEngine(Engine):
    def clear_alarms(self) -> Reply:
        return eng._OK


class _ReservedAlarmCodeEngine(Engine):
    def _raise_alarm(self, alarm: eng.AlarmInfo) -> None:
        super()._raise_alarm(alarm._replace(code=RESERVED_ALARM_CODE))


class _SjisAlarmEngine(Engine):
    def active_alarms(self) -> list[eng.AlarmInfo]:
        return [a._replace(description=SJIS_ALARM) for a in super().active_alarms()]


# ---------------------------------------------------------------------------
# Feedback and information
# ---------------------------------------------------------------------------


class _FeedbackWithoutGripperCommon(CommonServant):
    def getFeedbackPosJoint(self) -> Any:
        ret, values = super().getFeedbackPosJoint()
        return ret, values[: self._shape.axis_num]


class _FeedbackExtraAxisCommon(CommonServant):
    def getFeedbackPosJoint(self) -> Any:
        ret, values = super().getFeedbackPosJoint()
        return ret, [*values, 0.0]


class _ManipInfoChangesEngine(Engine):
    def manip_info(self) -> tuple[str, str, int, int, bool]:
        self.info_reads = getattr(self, "info_reads", 0) + 1
        maker, kind, axes, cycle, gripper = super().manip_info()
        return maker, f"{kind} #{self.info_reads}", axes, cycle, gripper


class _SkewedCartesianEngine(Engine):
    def feedback_cartesian(self) -> tuple[np.ndarray, float, int]:
        pose, elbow, flag = super().feedback_cartesian()
        pose = pose.copy()
        pose[:3, :3] *= 1.0 + SKEW
        return pose, elbow, flag


# ---------------------------------------------------------------------------
# Motions
# ---------------------------------------------------------------------------


class _RelativeAsAbsoluteMiddle(MiddleServant):
    def movePTPJointRel(self, jointPoints: Sequence[float]) -> Any:
        return self.movePTPJointAbs(jointPoints)


class _RelativeToFeedbackMiddle(MiddleServant):
    def movePTPJointRel(self, jointPoints: Sequence[float]) -> Any:
        # Relative to where the arm is now, not to where the queue ends.
        n = self._shape.axis_num
        now = self._engine.feedback_joint()[:n]
        if len(jointPoints) != n:
            return super().movePTPJointRel(jointPoints)
        return self.movePTPJointAbs(
            [a + float(d) for a, d in zip(now, jointPoints, strict=True)]
        )


class _WrongLengthAcceptedMiddle(MiddleServant):
    def movePTPJointAbs(self, jointPoints: Sequence[float]) -> Any:
        # A short target is padded with where the arm stands, a long one cut.
        n = self._shape.axis_num
        now = self._engine.feedback_joint()[:n]
        padded = [float(v) for v in jointPoints[:n]] + now[len(jointPoints) :]
        return super().movePTPJointAbs(padded)


class _MissesTargetEngine(Engine):
    def move_ptp_joint(self, q: Sequence[float], relative: bool) -> Reply:
        q = [float(v) for v in q]
        if q and not relative:
            up = self._soft_joint[0][1]
            q[0] += (
                MISSED_TARGET_RAD
                if q[0] + MISSED_TARGET_RAD <= up
                else -MISSED_TARGET_RAD
            )
        return super().move_ptp_joint(q, relative)


class _LinearAsPtpEngine(Engine):
    def move_linear(
        self, pose: np.ndarray, elbow: float, struct_flag: int, relative: bool
    ) -> Reply:
        return self.move_ptp_cartesian(pose, elbow, struct_flag, relative)


class _ArcMissesViaEngine(Engine):
    def move_circular(
        self, via, via_elbow, via_flag, target, elbow, struct_flag, relative
    ):  # type: ignore[no-untyped-def]
        return self.move_linear(target, elbow, struct_flag, relative)


class _CollinearArcAcceptedEngine(Engine):
    def move_circular(
        self, via, via_elbow, via_flag, target, elbow, struct_flag, relative
    ):  # type: ignore[no-untyped-def]
        reply = super().move_circular(
            via, via_elbow, via_flag, target, elbow, struct_flag, relative
        )
        if reply.code == eng.VALUE_ERR and "one line" in reply.comment:
            return self.move_linear(target, elbow, struct_flag, relative)
        return reply


class _GoHomeDefaultEngine(Engine):
    def go_home(self) -> Reply:
        return self.move_ptp_joint(list(self.model.home), relative=False)


class _GripperInvertedMiddle(MiddleServant):
    def _gripper(self, ratio_percent: Any, what: str) -> Any:
        ratio = int(ratio_percent)
        return super()._gripper(100 - ratio if 0 <= ratio <= 100 else ratio, what)


class _RotationComposedAfterEngine(Engine):
    def _target_pose(self, pose: np.ndarray, relative: bool, snap: Any) -> np.ndarray:
        if not relative:
            return super()._target_pose(pose, relative, snap)
        pose = np.asarray(pose, dtype=float)
        end = self._cp_pose(snap.start_q[: self._n], snap)
        out = np.eye(4)
        out[:3, :3] = end[:3, :3] @ pose[:3, :3]  # R_current . R_delta
        out[:3, 3] = end[:3, 3] + pose[:3, 3]
        return out


# ---------------------------------------------------------------------------
# Flow control
# ---------------------------------------------------------------------------


class _PauseIgnoredEngine(Engine):
    def pause(self) -> Reply:
        return eng._OK


class _ResumeDropsMotionEngine(Engine):
    def resume(self) -> Reply:
        with self._lock:
            now = self._now()
            if self._paused:
                self._freeze(now)  # the halted motion and the queue are lost
        return eng._OK


class _StopKeepsQueueEngine(Engine):
    def stop(self) -> Reply:
        with self._lock:
            self._now()
            pending = [seg.motion.end_q() for seg in self._active[1:]]
            pending += [motion.end_q() for motion in self._waiting]
        reply = super().stop()
        with self._lock:
            now = self._now()
            for end_q in pending:  # the stored commands still run after the stop
                motion = self._ptp_motion(end_q[: self._n], self._snapshot())
                self._enqueue(motion, now)
        return reply


class _StopFinishesMotionEngine(Engine):
    def stop(self) -> Reply:
        with self._lock:
            self._now()
            if self._active and self._active[0].kind == "run" and not self._paused:
                # The queue is dropped, but the current motion runs to its end.
                self._active = self._active[:1]
                self._generation += 1
                return eng._OK
        return super().stop()


class _FlowStatusErrEngine(Engine):
    """Benign: an ignored pause, resume or stop answers STATUS_ERR."""

    def _ignored(self, reply: Reply) -> Reply:
        if reply.comment.startswith("ignored"):
            return Reply(eng.STATUS_ERR, reply.comment)
        return reply

    def pause(self) -> Reply:
        return self._ignored(super().pause())

    def resume(self) -> Reply:
        return self._ignored(super().resume())

    def stop(self) -> Reply:
        return self._ignored(super().stop())


# ---------------------------------------------------------------------------
# Settings
# ---------------------------------------------------------------------------


class _SpeedRatioIgnoredEngine(Engine):
    def _set_ratio(self, ratio_percent: int, attr: str) -> Reply:
        reply = super()._set_ratio(ratio_percent, attr)
        if reply.code == eng.OK and int(ratio_percent) > 0:
            setattr(self, attr, eng.MAX_RATIO_PERCENT)
        return reply


class _AccelTimeIgnoredEngine(Engine):
    def _set_accel(self, t_s: float, min_attr: str, attr: str) -> Reply:
        reply = super()._set_accel(t_s, min_attr, attr)
        with self._lock:
            setattr(self, attr, getattr(self, min_attr))
        return reply


class _MaxSpeedStaleMiddle(MiddleServant):
    def getMaxSpeedJoint(self) -> Any:
        return super().getMaxSpeedJoint()[0], list(self._engine.model.max_speed)


class _MaxSpeedNotEnforcedEngine(Engine):
    def _snapshot(self) -> Any:
        snap = super()._snapshot()
        return replace(snap, speed_joint=tuple(self.model.max_speed))


class _SoftLimitStaleCommon(CommonServant):
    def getSoftLimitJoint(self) -> Any:
        model = self._engine.model
        ret = super().getSoftLimitJoint()[0]
        return ret, [
            JARA_ARM.LimitValue(upper=float(up), lower=float(lo))
            for lo, up in zip(model.lower, model.upper, strict=True)
        ]


class _SoftLimitNotEnforcedEngine(Engine):
    def _snapshot(self) -> Any:
        snap = super()._snapshot()
        hard = tuple(zip(self.model.lower, self.model.upper, strict=True))
        return replace(snap, soft_joint=hard)


class _BoxNotEnforcedEngine(Engine):
    def _snapshot(self) -> Any:
        snap = super()._snapshot()
        return replace(snap, soft_cartesian=tuple(self.model.cartesian_box))


class _BaseOffsetIgnoredEngine(Engine):
    def set_base_offset(self, offset: np.ndarray) -> Reply:
        reply = super().set_base_offset(offset)
        with self._lock:
            self.stored_base = self._base  # read back, never applied
            self._base, self._base_inv = np.eye(4), np.eye(4)
        return reply

    def base_offset(self) -> np.ndarray:
        return getattr(self, "stored_base", np.eye(4)).copy()


class _ControlPointIgnoredEngine(Engine):
    def set_control_point_offset(self, offset: np.ndarray) -> Reply:
        return eng._OK


class _ZeroBaseOffsetMiddle(MiddleServant):
    def __init__(self, engine: Engine) -> None:
        super().__init__(engine)
        self.offset_set = False

    def getBaseOffset(self) -> Any:
        ret, matrix = super().getBaseOffset()
        if self.offset_set:
            return ret, matrix
        return ret, [[0.0] * 4 for _ in range(3)]  # "no offset", as zeros

    def setBaseOffset(self, offset: Any) -> Any:
        reply = super().setBaseOffset(offset)
        self.offset_set = self.offset_set or reply.id == JARA_ARM.OK
        return reply


# ---------------------------------------------------------------------------
# Benign variants
# ---------------------------------------------------------------------------


class _RefuseLimitPathsEngine(Engine):
    """Refuse up front any motion whose path would cross a soft limit."""

    def _with_halt(self, path, sdot, sddot, kind, snap):  # type: ignore[no-untyped-def]
        motion = super()._with_halt(path, sdot, sddot, kind, snap)
        if motion.halt_s < 1.0:
            return Reply(eng.VALUE_ERR, f"refused: {motion.halt_description}")
        return motion


class _StopAtJointLimitEngine(Engine):
    """Accept joint targets outside the soft limits and stop at the limit."""

    def _check_joint_target(self, q_arm: np.ndarray, snap: Any) -> Reply | None:
        return None


class _SlowAckEngine(Engine):
    def _command(self, plan: Any) -> Reply:
        time.sleep(SLOW_ACK_S)
        return super()._command(plan)


class _FlagEncodingMiddle(MiddleServant):
    """structFlag with every posture bit inverted (a bijection on 0..7)."""

    def getFeedbackPosCartesian(self) -> Any:
        ret, point = super().getFeedbackPosCartesian()
        point.structFlag = int(point.structFlag) ^ FLAG_BITS
        return ret, point

    def _flip(self, point: Any) -> Any:
        return JARA_ARM.CarPosWithElbow(
            point.carPos, point.elbow, int(point.structFlag) ^ FLAG_BITS
        )

    def movePTPCartesianAbs(self, carPoint: Any) -> Any:
        return super().movePTPCartesianAbs(self._flip(carPoint))

    def movePTPCartesianRel(self, carPoint: Any) -> Any:
        return super().movePTPCartesianRel(self._flip(carPoint))

    def moveLinearCartesianAbs(self, carPoint: Any) -> Any:
        return super().moveLinearCartesianAbs(self._flip(carPoint))

    def moveLinearCartesianRel(self, carPoint: Any) -> Any:
        return super().moveLinearCartesianRel(self._flip(carPoint))

    def moveCircularCartesianAbs(self, carPointR: Any, carPointT: Any) -> Any:
        return super().moveCircularCartesianAbs(
            self._flip(carPointR), self._flip(carPointT)
        )

    def moveCircularCartesianRel(self, carPointR: Any, carPointT: Any) -> Any:
        return super().moveCircularCartesianRel(
            self._flip(carPointR), self._flip(carPointT)
        )


def _not_implemented(base: type, operations: frozenset[str]) -> type:
    """A subclass of servant class ``base`` that answers NOT_IMPLEMENTED from
    ``operations`` (getters with their well-formed out-parameters)."""

    def wrap(name: str) -> Any:
        method = getattr(base, name)

        def answer(self: Any, *args: Any) -> Any:
            refusal = JARA_ARM.RETURN_ID(JARA_ARM.NOT_IMPLEMENTED, "not provided")
            if name.startswith("get"):
                return (refusal, *method(self)[1:])
            return refusal

        answer.__name__ = name
        return answer

    names = {name: wrap(name) for name in operations if hasattr(base, name)}
    return type(f"Optional{base.__name__}", (base,), names)


GRIPPER_OPERATIONS = jara_idl.GRIPPER_OPERATIONS
CARTESIAN_AND_FRAME_OPERATIONS = jara_idl.CARTESIAN_AND_FRAME_OPERATIONS

SINGLE_FAULTS: tuple[Fault, ...] = (
    # -- return codes and CORBA exceptions
    Fault(
        "never_answers",
        ("COMMON.ALARM.2",),
        "getActiveAlarm never answers (it sleeps far past any deadline); every "
        "other operation answers",
        answers=False,
        engine=_ReleasableEngine,
        common=_NeverAnswersCommon,
    ),
    Fault(
        "home_never_answers",
        ("MID.HOME.1",),
        "getHome never answers (it sleeps far past any deadline), though the "
        "run reads it at its start for the baseline; every other operation "
        "answers",
        answers=False,
        engine=_ReleasableEngine,
        middle=_HomeNeverAnswersMiddle,
    ),
    Fault(
        "malformed_manip_info",
        # Not COMMON.ALARM.3: a getter that answers no better without an
        # alarm is no evidence about alarms (its own rules name it).
        ("RET.1", "COMMON.INFO.1"),
        "getManipInfo returns the RETURN_ID without its ManipInfo, so the ORB "
        "answers with a system exception (BAD_PARAM); the suite must take the "
        "axis count from elsewhere and go on",
        common=_WrongShapeInfoCommon,
    ),
    Fault(
        "wrong_reply_shape",
        ("RET.1", "MID.HOME.1"),
        "getHome returns the RETURN_ID without its out-parameter, so the ORB "
        "answers with a system exception (BAD_PARAM)",
        middle=_WrongShapeMiddle,
    ),
    Fault(
        "no_implement_exception",
        # MID.ACCEL.1 too: the profile full requires the getter, which never
        # gives the minimum (MID.ACCEL.2 and .3 are blocked by it instead).
        ("RET.1", "MID.ACCEL.1"),
        "getMinAccelTimeCartesian raises CORBA.NO_IMPLEMENT instead of "
        "answering NOT_IMPLEMENTED (-6)",
        middle=_NoImplementMiddle,
    ),
    Fault(
        "unknown_exception",
        ("RET.1", "MID.SPEED.4"),
        "setMaxSpeedCartesian lets a Python exception escape: the client gets "
        "CORBA.UNKNOWN",
        middle=_UnknownMiddle,
    ),
    Fault(
        "reserved_return_code",
        ("RET.1", "MID.SPEED.1"),
        f"setSpeedJoint answers the reserved code {RESERVED_CODE} where it "
        "should answer VALUE_ERR",
        middle=_ReservedCodeMiddle,
    ),
    Fault(
        "servo_off_status_err",
        ("MID.MOVE.1", "COMMON.SERVO.3"),
        "motion commands with the servo off answer STATUS_ERR instead of NOT_SV_ON_ERR",
        engine=_ServoOffStatusErrEngine,
    ),
    Fault(
        "full_queue_status_err",
        ("MID.MOVE.3",),
        "a motion command to a full queue answers STATUS_ERR instead of "
        "FULL_MOTION_QUEUE_ERR",
        engine=_FullQueueStatusErrEngine,
    ),
    Fault(
        "refused_limits_kept",
        ("COMMON.LIMIT.3", "RET.2"),
        "setSoftLimitJoint with lower > upper answers VALUE_ERR but stores the "
        "limits anyway",
        engine=_RefusedLimitsKeptEngine,
        common=_RefusedLimitsKeptCommon,
    ),
    Fault(
        "home_outside_limits_accepted",
        ("MID.HOME.2",),
        "setHome accepts a home outside the joint soft limits (and NaN)",
        engine=_HomeOutsideLimitsAcceptedEngine,
    ),
    # -- state bits
    Fault(
        "servo_bit_missing",
        ("STATE.SERVO", "COMMON.SERVO.2"),
        "getState never sets bit 0x01 (servo on)",
        engine=_masked_state(eng.BIT_SERVO),
    ),
    Fault(
        "moving_bit_late",
        ("STATE.MOVING", "MID.MOVE.4"),
        f"bit 0x02 (moving) clears {LATE_BIT_S:g} s after the arm has come to rest",
        engine=_LateMovingBitEngine,
    ),
    Fault(
        "alarm_bit_missing",
        ("STATE.ALARM", "COMMON.ALARM.2"),
        "getState never sets bit 0x04 (alarm), though alarms are listed",
        engine=_masked_state(eng.BIT_ALARM),
    ),
    Fault(
        "buffer_bit_missing",
        ("STATE.BUFFER", "MID.MOVE.3"),
        "getState never sets bit 0x08 (queue full), though the queue refuses",
        engine=_masked_state(eng.BIT_QUEUE_FULL),
    ),
    Fault(
        "pause_bit_missing",
        ("STATE.PAUSE", "MID.FLOW.1"),
        "getState never sets bit 0x10 (paused)",
        engine=_masked_state(eng.BIT_PAUSED),
    ),
    Fault(
        "pause_bit_stuck",
        ("STATE.PAUSE", "MID.FLOW.2"),
        "bit 0x10 (paused) stays set after resume, until the next stop",
        engine=_PauseBitStuckEngine,
    ),
    Fault(
        "paused_reads_moving",
        ("STATE.MOVING",),
        "a paused arm at rest with its motion pending reads bit 0x02 (moving) "
        "1: the lenient alternative of the Ruling",
        lenient_warning=True,
        engine=_PausedReadsMovingEngine,
    ),
    # -- servo and alarms
    Fault(
        "moves_with_servo_off",
        ("MID.MOVE.1", "COMMON.SERVO.3"),
        "motion commands with the servo off are accepted and run",
        engine=_MovesWithServoOffEngine,
    ),
    Fault(
        "servo_off_keeps_moving",
        ("COMMON.SERVO.1",),
        "servoOFF clears bit 0x01 but the motion in progress runs on",
        engine=_ServoOffKeepsMovingEngine,
    ),
    Fault(
        "moves_during_alarm",
        ("MID.MOVE.2", "COMMON.ALARM.3"),
        "motion commands during an alarm are accepted and run",
        engine=_MovesDuringAlarmEngine,
    ),
    Fault(
        "servo_on_alarm_ng",
        ("COMMON.ALARM.3",),
        "servoON during an alarm answers NG instead of STATUS_ERR: the lenient "
        "alternative of the Ruling",
        lenient_warning=True,
        engine=_ServoOnAlarmNgEngine,
    ),
    Fault(
        "clear_alarms_ignored",
        ("COMMON.ALARM.1",),
        "clearAlarms answers OK but the alarms stay",
        engine=_ClearAlarmsIgnoredEngine,
    ),
    Fault(
        "reserved_alarm_code",
        # MID.MOVE.6 and MID.LIMIT.1 name the code of the Cartesian box's
        # alarm (0x00000005): an arm that stops there with 0x6 breaks them too.
        ("COMMON.ALARM.2", "MID.MOVE.6", "MID.LIMIT.1"),
        f"soft-limit alarms carry the reserved code 0x{RESERVED_ALARM_CODE:08x}",
        engine=_ReservedAlarmCodeEngine,
    ),
    # -- feedback and information
    Fault(
        "feedback_without_gripper",
        ("COMMON.FB.1",),
        "getFeedbackPosJoint leaves out the gripper axis",
        common=_FeedbackWithoutGripperCommon,
    ),
    Fault(
        "feedback_extra_axis",
        ("COMMON.FB.1",),
        "getFeedbackPosJoint has one value more than the axes",
        common=_FeedbackExtraAxisCommon,
    ),
    Fault(
        "manip_info_changes",
        ("COMMON.INFO.1",),
        "getManipInfo's type string changes from call to call",
        engine=_ManipInfoChangesEngine,
    ),
    Fault(
        "cartesian_feedback_skewed",
        ("MID.FB.1",),
        f"getFeedbackPosCartesian scales its rotation by 1 + {SKEW:g} (not "
        "orthonormal)",
        engine=_SkewedCartesianEngine,
    ),
    # -- soft limits
    Fault(
        "soft_limit_read_back_stale",
        ("COMMON.LIMIT.2",),
        "getSoftLimitJoint always returns the model's limits, whatever was set",
        common=_SoftLimitStaleCommon,
    ),
    Fault(
        "soft_limit_not_enforced",
        ("COMMON.LIMIT.4",),
        "setSoftLimitJoint answers OK and reads back, but motions use the hard limits",
        engine=_SoftLimitNotEnforcedEngine,
    ),
    Fault(
        "limits_set_while_moving",
        ("COMMON.LIMIT.5",),
        "soft limits (and offsets) are accepted while the arm moves or an "
        "alarm is active",
        engine=_LimitsWhileMovingEngine,
    ),
    Fault(
        "limits_ng_while_moving",
        ("COMMON.LIMIT.5",),
        "setSoftLimitJoint while moving answers NG instead of STATUS_ERR: the "
        "lenient alternative of the Ruling",
        lenient_warning=True,
        engine=_LimitsNgWhileMovingEngine,
    ),
    Fault(
        "box_not_enforced",
        # MID.LIMIT.1: the box applies to joint motions too ("Cartesian and
        # joint soft limits apply together").
        ("MID.MOVE.6", "MID.LIMIT.1"),
        "the Cartesian soft-limit box reads back but is never enforced",
        engine=_BoxNotEnforcedEngine,
    ),
    # -- motions
    Fault(
        "blocking_motion",
        ("MID.MOVE.8",),
        "movePTPJointAbs returns only when the motion has ended",
        engine=_BlockingEngine,
    ),
    Fault(
        "relative_as_absolute",
        ("MID.PTP.J.3", "MID.MOVE.7"),
        "movePTPJointRel moves to the argument as an absolute target",
        middle=_RelativeAsAbsoluteMiddle,
    ),
    Fault(
        "relative_to_feedback",
        ("MID.MOVE.7", "MID.PTP.J.3"),
        "movePTPJointRel is relative to where the arm is now, not to where "
        "the previous motion ends",
        middle=_RelativeToFeedbackMiddle,
    ),
    Fault(
        "wrong_length_accepted",
        ("MID.PTP.J.2",),
        "movePTPJointAbs accepts a target of the wrong length (pads a short one "
        "with the current position, cuts a long one)",
        middle=_WrongLengthAcceptedMiddle,
    ),
    Fault(
        "ptp_misses_target",
        # goHome is the same absolute joint motion, to home (MID.HOME.3).
        ("MID.PTP.J.2", "MID.HOME.3"),
        f"movePTPJointAbs (and so goHome) stops {MISSED_TARGET_RAD:g} rad short "
        "of J1's target",
        engine=_MissesTargetEngine,
    ),
    Fault(
        "linear_as_ptp",
        # Joint-interpolated at the joint speed: the tool's speed and
        # acceleration are not held to the Cartesian ones (MID.SPEED.2,
        # MID.ACCEL.3 for line motions, spec 3.4).
        ("MID.LIN.1", "MID.LIN.2", "MID.LIN.3", "MID.SPEED.2", "MID.ACCEL.3"),
        "moveLinearCartesianAbs/Rel run joint-interpolated (PTP), not straight",
        engine=_LinearAsPtpEngine,
    ),
    Fault(
        "arc_misses_via",
        # Every arc runs as a line: the relative one too (MID.CIRC.3), and a
        # collinear one is run instead of refused (MID.CIRC.2).
        ("MID.CIRC.1", "MID.CIRC.2", "MID.CIRC.3"),
        "moveCircularCartesianAbs/Rel go straight to the target, missing the via point",
        engine=_ArcMissesViaEngine,
    ),
    Fault(
        "collinear_arc_accepted",
        ("MID.CIRC.2",),
        "an arc through three collinear points is run as a line instead of "
        "refused with VALUE_ERR",
        engine=_CollinearArcAcceptedEngine,
    ),
    Fault(
        "rotation_composed_after",
        # Every relative Cartesian target: the lines' and arcs' too.
        ("MID.PTP.C.2", "MID.LIN.3", "MID.CIRC.3"),
        "relative Cartesian targets compose R_current . R_delta: the lenient "
        "alternative of the Ruling",
        lenient_warning=True,
        engine=_RotationComposedAfterEngine,
    ),
    Fault(
        "go_home_ignores_set_home",
        ("MID.HOME.3",),
        "goHome goes to the model's default home, not the one setHome set",
        engine=_GoHomeDefaultEngine,
    ),
    Fault(
        "gripper_inverted",
        ("MID.GRIP.1",),
        "moveGripper's ratio is inverted (0 opens, 100 closes)",
        middle=_GripperInvertedMiddle,
    ),
    # -- flow control
    Fault(
        "pause_ignored",
        ("MID.FLOW.1",),
        "pause answers OK and does nothing",
        engine=_PauseIgnoredEngine,
    ),
    Fault(
        "resume_drops_motion",
        ("MID.FLOW.2",),
        "resume lifts the pause but drops the halted motion and the queue",
        engine=_ResumeDropsMotionEngine,
    ),
    Fault(
        "stop_keeps_queue",
        ("MID.FLOW.3",),
        "stop decelerates the current motion, but the stored commands still "
        "run afterwards",
        engine=_StopKeepsQueueEngine,
    ),
    Fault(
        "stop_finishes_motion",
        ("MID.FLOW.3",),
        "stop discards the queue but lets the current motion run to its end",
        engine=_StopFinishesMotionEngine,
    ),
    # -- settings
    Fault(
        "speed_ratio_ignored",
        # MID.ACCEL.3 bounds acceleration by (maximum speed × ratio) / time:
        # at 100 % it accelerates harder than the ratio set allows.
        ("MID.SPEED.2", "MID.ACCEL.3"),
        "setSpeedJoint/Cartesian answer OK, but motions run at 100 %",
        engine=_SpeedRatioIgnoredEngine,
    ),
    Fault(
        "zero_ratio_refused",
        ("MID.SPEED.1",),
        "a speed ratio of 0 is refused with VALUE_ERR: the lenient alternative "
        "of the Ruling",
        lenient_warning=True,
        engine=_ZeroRatioRefusedEngine,
    ),
    Fault(
        "accel_time_ignored",
        ("MID.ACCEL.3",),
        "setAccelTimeJoint/Cartesian answer OK, but motions accelerate in the "
        "minimum time",
        engine=_AccelTimeIgnoredEngine,
    ),
    Fault(
        "max_speed_read_back_stale",
        ("MID.SPEED.3",),
        "getMaxSpeedJoint always returns the rated speeds, whatever was set",
        middle=_MaxSpeedStaleMiddle,
    ),
    Fault(
        "max_speed_not_enforced",
        ("MID.SPEED.3",),
        "setMaxSpeedJoint answers OK and reads back, but motions use the rated speeds",
        full_depth=True,
        engine=_MaxSpeedNotEnforcedEngine,
    ),
    Fault(
        "base_offset_ignored",
        ("MID.FRAME.1",),
        "setBaseOffset answers OK and reads back, but feedback and targets ignore it",
        engine=_BaseOffsetIgnoredEngine,
    ),
    Fault(
        "base_offset_zero_default",
        ("MID.FRAME.1",),
        "getBaseOffset reads an all-zero matrix before any set: the lenient "
        "alternative of the Ruling",
        lenient_warning=True,
        middle=_ZeroBaseOffsetMiddle,
    ),
    Fault(
        "control_point_offset_ignored",
        ("MID.FRAME.2",),
        "setControlPointOffset answers OK and changes nothing",
        engine=_ControlPointIgnoredEngine,
    ),
    # -- benign variants: choices the spec leaves to the implementation
    Fault(
        "refuse_limit_paths",
        (),
        "a motion whose path would cross a joint or Cartesian soft limit is "
        "refused up front with VALUE_ERR (no stop with an alarm)",
        benign=True,
        checks=("COMMON.LIMIT.4", "COMMON.FB.3", "MID.MOVE.6", "MID.LIMIT.1"),
        engine=_RefuseLimitPathsEngine,
    ),
    Fault(
        "stop_at_joint_limit",
        (),
        "a joint target outside the soft limits is accepted; the arm stops at "
        "the limit with alarm 0x00000004",
        benign=True,
        checks=("COMMON.LIMIT.4", "COMMON.FB.3"),
        engine=_StopAtJointLimitEngine,
    ),
    Fault(
        "queue_depth_1",
        (),
        "a motion queue of depth 1",
        benign=True,
        checks=("MID.MOVE.3", "STATE.BUFFER", "MID.MOVE.5", "MID.MOVE.7"),
        serve={"queue_depth": 1},
    ),
    Fault(
        "struct_flag_encoding",
        (),
        f"structFlag with the posture bits inverted (flag ^ 0x{FLAG_BITS:x})",
        benign=True,
        checks=("MID.PTP.C.*", "MID.LIN.*", "MID.CIRC.*", "MID.FB.1"),
        middle=_FlagEncodingMiddle,
    ),
    Fault(
        "slow_acknowledgements",
        (),
        f"every motion command takes {SLOW_ACK_S * 1000:g} ms to answer",
        benign=True,
        checks=("MID.MOVE.8", "MID.MOVE.4", "STATE.MOVING", "MID.PTP.J.*"),
        engine=_SlowAckEngine,
    ),
    Fault(
        "cmd_cycle_8ms",
        (),
        "a command cycle of 8 ms",
        benign=True,
        checks=("STATE.*", "MID.MOVE.4", "MID.FLOW.*", "MID.PTP.J.*", "MID.ACCEL.3"),
        serve={"cmd_cycle_ms": 8.0},
    ),
    Fault(
        "flow_ignored_status_err",
        (),
        "a pause at rest, a resume when not paused and a stop with the servo "
        "off answer STATUS_ERR (ignored)",
        benign=True,
        checks=("MID.FLOW.*",),
        engine=_FlowStatusErrEngine,
    ),
    Fault(
        "joint_only_not_implemented",
        (),
        "every Cartesian motion and frame operation answers NOT_IMPLEMENTED "
        "(profile joint-only)",
        benign=True,
        profile="joint-only",
        checks=("RET.*", "MID.PTP.*", "MID.LIN.*", "MID.CIRC.*", "MID.FRAME.*"),
        middle=_not_implemented(MiddleServant, CARTESIAN_AND_FRAME_OPERATIONS),
    ),
    Fault(
        "gripper_not_implemented",
        (),
        "the gripper operations answer NOT_IMPLEMENTED (profile no-gripper)",
        benign=True,
        profile="no-gripper",
        checks=("RET.*", "MID.GRIP.1"),
        middle=_not_implemented(MiddleServant, GRIPPER_OPERATIONS),
    ),
    Fault(
        "vendor_state_bits",
        (),
        f"getState also sets the vendor bit 0x{VENDOR_STATE_BIT:x} (a warning)",
        benign=True,
        checks=("STATE.*",),
        engine=_VendorBitEngine,
    ),
    Fault(
        "sjis_comments",
        (),
        "every reply's comment and alarm description is Shift_JIS text sent "
        "as Latin-1 bytes (mojibake with C1 control characters)",
        benign=True,
        checks=("RET.*", "COMMON.ALARM.*", "MID.MOVE.1"),
        engine=_SjisAlarmEngine,
        common=_rewrite_comments(CommonServant, SJIS_OK),
        middle=_rewrite_comments(MiddleServant, SJIS_OK),
    ),
)


@functools.cache
def _catalogue() -> tuple[Fault, ...]:
    """The single variants, then the multi-defect ones. Those are imported on
    first use, not at the top: ``composite_faults`` builds on this module's
    classes, and so it may be imported first too."""
    from reference_impl.composite_faults import COMPOSITE_FAULTS

    return SINGLE_FAULTS + COMPOSITE_FAULTS


@functools.cache
def _by_name() -> dict[str, Fault]:
    return {fault.name: fault for fault in _catalogue()}


def __getattr__(name: str) -> Any:
    """``FAULTS``: the whole catalogue (``_catalogue``)."""
    if name == "FAULTS":
        return _catalogue()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def fault_names() -> tuple[str, ...]:
    return tuple(_by_name())


def get_fault(name: str) -> Fault:
    """The variant called ``name``; KeyError with the known names otherwise."""
    try:
        return _by_name()[name]
    except KeyError:
        raise KeyError(
            f"unknown fault {name!r}; see --list-faults for the "
            f"{len(_catalogue())} variants"
        ) from None


def list_faults() -> str:
    """One line per variant: name, kind, the rules it breaks, what it does."""
    lines = []
    for fault in _catalogue():
        kind = "benign" if fault.benign else "fault"
        breaks = ",".join(fault.rules) if fault.rules else "none"
        lines.append(f"{fault.name}\t{kind}\tbreaks: {breaks}\t{fault.what}")
    return "".join(line + "\n" for line in lines)
