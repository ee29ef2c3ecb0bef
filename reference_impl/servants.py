"""The two CORBA servants of the reference arm: check arguments, ask the engine.

Each operation turns CORBA values into plain Python, checks the *shape* of its
arguments (lengths, finiteness, orthonormal rotations, ratio and sign ranges,
the magnitudes a computation with them could overflow or underflow on),
then calls the engine, which judges everything that depends on state or
settings. An operation never raises: a refusal of an argument becomes a
``RETURN_ID`` with the code and a comment saying what was wrong, and any
unexpected exception becomes ``NG`` ("internal error: ...") with well-formed
out-parameters, logged to stderr. Whatever a client sends, the servant answers.
"""

from __future__ import annotations

import functools
import logging
import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import jara_idl
import numpy as np

if TYPE_CHECKING:
    from reference_impl.engine import Engine

JARA_ARM, JARA_ARM__POA = jara_idl.load()

log = logging.getLogger(__name__)

# A rotation part counts as orthonormal when RᵀR = I and det R = 1 within this.
ORTHONORMAL_TOLERANCE = 1e-6
MAX_RATIO_PERCENT = 100
# No translation of a frame or a Cartesian target lies farther than this on
# any axis (m): far beyond any workspace, and far below where products of
# such values overflow. Refused before anything is computed with it.
MAX_TRANSLATION_M = 1e6
# Positive settings a motion divides by or scales with: a maximum speed below
# this (rad/s or m/s, the axis's unit) or an acceleration time above this (s)
# would plan a motion whose limits underflow to zero. Both are refused.
MIN_MAX_SPEED_RAD_OR_M_PER_S = 1e-6
MAX_ACCEL_TIME_S = 1e6

_SEVERITY = {
    "FAULT": JARA_ARM.FAULT,
    "WARNING": JARA_ARM.WARNING,
    "UNKNOWN": JARA_ARM.UNKNOWN,
}


class _Refused(Exception):
    """An argument is not acceptable: answer with ``code`` and ``comment``."""

    def __init__(self, code: int, comment: str) -> None:
        super().__init__(comment)
        self.code = code
        self.comment = comment


def _value_error(comment: str) -> _Refused:
    return _Refused(JARA_ARM.VALUE_ERR, comment)


def _identity_hg() -> list[list[float]]:
    return [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]]


def _operation(
    defaults: Callable[[], tuple[Any, ...]] | None = None,
) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Wrap an operation so that it always answers.

    ``defaults`` gives well-formed out-parameters for a reply that carries no
    real data (a refusal or an internal error); None for operations without
    out-parameters, whose reply is the bare ``RETURN_ID``.
    """

    def wrap(method: Callable[..., Any]) -> Callable[..., Any]:
        def _reply(ret: Any) -> Any:
            return ret if defaults is None else (ret, *defaults())

        @functools.wraps(method)
        def answer(self: Any, *args: Any) -> Any:
            try:
                return method(self, *args)
            except _Refused as refusal:
                comment = _text(refusal.comment)
                return _reply(JARA_ARM.RETURN_ID(refusal.code, comment))
            except Exception as exc:  # the servant must answer, whatever happens
                log.exception("internal error in %s", method.__name__)
                comment = _text(f"internal error: {type(exc).__name__}: {exc}")
                return _reply(JARA_ARM.RETURN_ID(JARA_ARM.NG, comment))

        return answer

    return wrap


# IDL strings travel in ISO-8859-1 unless both sides negotiate otherwise, so a
# character outside it would turn a reply into DATA_CONVERSION: spell the
# usual symbols out and escape the rest.
_LATIN1_SPELLING = str.maketrans(
    {"≤": "<=", "≥": ">=", "≠": "!=", "ᵀ": "^T", "−": "-", "…": "...", "→": "->"}
)


def _text(value: Any) -> str:
    """Any text as an IDL string every client can receive."""
    spelled = str(value).translate(_LATIN1_SPELLING)
    return spelled.encode("latin-1", "backslashreplace").decode("latin-1")


def _ret(reply: Any) -> Any:
    """An engine ``Reply`` (code, comment) as a ``RETURN_ID``."""
    return JARA_ARM.RETURN_ID(int(reply.code), _text(reply.comment))


def _ok(comment: str = "") -> Any:
    return JARA_ARM.RETURN_ID(JARA_ARM.OK, comment)


def _finite(value: Any, what: str) -> float:
    number = float(value)
    if not math.isfinite(number):
        raise _value_error(f"{what} is {number!r}; it must be a finite number")
    return number


def _sequence(values: Sequence[Any], count: int, what: str, unit: str) -> list[float]:
    """A sequence of ``count`` finite doubles, one per arm axis (J1, J2, ...)."""
    # The length is checked first, so that an absurdly long sequence is
    # refused at once instead of being walked through.
    if len(values) != count:
        raise _value_error(
            f"{what} has {len(values)} values; this arm has {count} axes "
            f"(one {unit} value per axis)"
        )
    return [_finite(v, f"{what}[J{i + 1}]") for i, v in enumerate(values)]


def _limit(limit: Any, what: str) -> tuple[float, float]:
    lower = _finite(limit.lower, f"{what}.lower")
    upper = _finite(limit.upper, f"{what}.upper")
    if lower > upper:
        raise _value_error(f"{what}: lower {lower!r} is above upper {upper!r}")
    return lower, upper


def _positive(value: Any, what: str, unit: str) -> float:
    number = _finite(value, what)
    if number <= 0.0:
        raise _value_error(f"{what} is {number!r} {unit}; it must be > 0")
    return number


def _max_speed(value: Any, what: str, unit: str) -> float:
    number = _positive(value, what, unit)
    if number < MIN_MAX_SPEED_RAD_OR_M_PER_S:
        raise _value_error(
            f"{what} is {number!r} {unit}; a maximum speed must be at least "
            f"{MIN_MAX_SPEED_RAD_OR_M_PER_S:g} {unit}"
        )
    return number


def _accel_time(value: Any, what: str) -> float:
    number = _positive(value, what, "s")
    if number > MAX_ACCEL_TIME_S:
        raise _value_error(
            f"{what} is {number!r} s; an acceleration time must be at most "
            f"{MAX_ACCEL_TIME_S:g} s"
        )
    return number


def _ratio(value: Any, what: str) -> int:
    ratio = int(value)
    if ratio > MAX_RATIO_PERCENT:
        raise _value_error(
            f"{what} is {ratio} %; it must be between 0 and {MAX_RATIO_PERCENT}"
        )
    return ratio


def _hg_matrix(matrix: Any, what: str) -> np.ndarray:
    """A 3x4 HgMatrix as a 4x4 transform, its rotation checked orthonormal."""
    if len(matrix) != 3 or any(len(row) != 4 for row in matrix):
        raise _value_error(f"{what} must be 3 rows of 4 values")
    rows = [
        [_finite(v, f"{what}[{r}][{c}]") for c, v in enumerate(row)]
        for r, row in enumerate(matrix)
    ]
    # An orthonormal rotation has no entry beyond 1 in magnitude: a larger one
    # is refused before RᵀR or det R are formed (they would overflow).
    for r, row in enumerate(rows):
        for c, v in enumerate(row[:3]):
            if abs(v) > 1.0 + ORTHONORMAL_TOLERANCE:
                raise _value_error(
                    f"{what}: the rotation part is not orthonormal ({what}[{r}][{c}] "
                    f"= {v!r}; no entry of a rotation exceeds 1 in magnitude)"
                )
        if abs(row[3]) > MAX_TRANSLATION_M:
            raise _value_error(
                f"{what}[{r}][3] = {row[3]!r} m; a translation must lie within "
                f"±{MAX_TRANSLATION_M:g} m"
            )
    transform = np.eye(4)
    transform[:3, :] = rows
    rotation = transform[:3, :3]
    gram_error = float(np.max(np.abs(rotation.T @ rotation - np.eye(3))))
    det = float(np.linalg.det(rotation))
    if gram_error > ORTHONORMAL_TOLERANCE or abs(det - 1.0) > ORTHONORMAL_TOLERANCE:
        raise _value_error(
            f"{what}: the rotation part is not orthonormal "
            f"(max |R^T R - I| = {gram_error:.3g}, det R = {det:.9g}; "
            f"both must hold within {ORTHONORMAL_TOLERANCE:g})"
        )
    return transform


def _car_pos(point: Any, what: str) -> tuple[np.ndarray, float, int]:
    pose = _hg_matrix(point.carPos, f"{what}.carPos")
    elbow = _finite(point.elbow, f"{what}.elbow")
    return pose, elbow, int(point.structFlag)


def _hg_out(transform: np.ndarray) -> list[list[float]]:
    """A 4x4 transform as the nested lists of an HgMatrix (plain floats)."""
    return [[float(v) for v in row] for row in np.asarray(transform)[:3, :4]]


def _limit_out(pair: Sequence[float]) -> Any:
    lower, upper = pair
    return JARA_ARM.LimitValue(upper=float(upper), lower=float(lower))


def _no_limit() -> Any:
    return JARA_ARM.LimitValue(upper=0.0, lower=0.0)


class _ArmShape:
    """What the servants need to know of the arm to check argument shapes."""

    def __init__(self, engine: Engine) -> None:
        _, _, axis_num, _, is_gripper = engine.manip_info()
        self.axis_num = int(axis_num)
        self.is_gripper = bool(is_gripper)


class CommonServant(JARA_ARM__POA.ManipulatorCommonInterface_Common):
    """``JARA_ARM::ManipulatorCommonInterface_Common`` over an engine."""

    def __init__(self, engine: Engine) -> None:
        self._engine = engine
        self._shape = _ArmShape(engine)

    @_operation()
    def clearAlarms(self) -> Any:
        return _ret(self._engine.clear_alarms())

    @_operation(lambda: ([],))
    def getActiveAlarm(self) -> Any:
        alarms = [
            JARA_ARM.Alarm(
                int(alarm.code),
                _SEVERITY.get(alarm.severity, JARA_ARM.UNKNOWN),
                _text(alarm.description),
            )
            for alarm in self._engine.active_alarms()
        ]
        return _ok(), alarms

    @_operation(lambda: ([],))
    def getFeedbackPosJoint(self) -> Any:
        return _ok(), [float(v) for v in self._engine.feedback_joint()]

    @_operation(lambda: (JARA_ARM.ManipInfo("", "", 0, 0, False),))
    def getManipInfo(self) -> Any:
        manufacturer, kind, axis_num, cmd_cycle_ms, is_gripper = (
            self._engine.manip_info()
        )
        info = JARA_ARM.ManipInfo(
            _text(manufacturer),
            _text(kind),
            int(axis_num),
            int(cmd_cycle_ms),
            bool(is_gripper),
        )
        return _ok(), info

    @_operation(lambda: ([],))
    def getSoftLimitJoint(self) -> Any:
        return _ok(), [_limit_out(pair) for pair in self._engine.soft_limit_joint()]

    @_operation(lambda: (0,))
    def getState(self) -> Any:
        return _ok(), int(self._engine.state_bits())

    @_operation()
    def servoOFF(self) -> Any:
        return _ret(self._engine.servo_off())

    @_operation()
    def servoON(self) -> Any:
        return _ret(self._engine.servo_on())

    @_operation()
    def setSoftLimitJoint(self, softLimit: Sequence[Any]) -> Any:
        count = self._shape.axis_num
        if len(softLimit) != count:
            raise _value_error(
                f"softLimit has {len(softLimit)} ranges; this arm has {count} axes "
                "(one range per axis)"
            )
        limits = [
            _limit(lim, f"softLimit[J{i + 1}]") for i, lim in enumerate(softLimit)
        ]
        return _ret(self._engine.set_soft_limit_joint(limits))


class MiddleServant(JARA_ARM__POA.ManipulatorCommonInterface_Middle):
    """``JARA_ARM::ManipulatorCommonInterface_Middle`` over an engine."""

    def __init__(self, engine: Engine) -> None:
        self._engine = engine
        self._shape = _ArmShape(engine)

    # --- gripper

    def _gripper(self, ratio_percent: Any, what: str) -> Any:
        # Without a gripper every gripper operation answers NOT_IMPLEMENTED,
        # whatever its argument (RET.3, and the Ruling of MID.GRIP.1).
        if not self._shape.is_gripper:
            return JARA_ARM.RETURN_ID(
                JARA_ARM.NOT_IMPLEMENTED, "this arm has no gripper"
            )
        return _ret(self._engine.move_gripper(_ratio(ratio_percent, what)))

    @_operation()
    def closeGripper(self) -> Any:
        return self._gripper(0, "closeGripper")

    @_operation()
    def openGripper(self) -> Any:
        return self._gripper(MAX_RATIO_PERCENT, "openGripper")

    @_operation()
    def moveGripper(self, angleRatio: int) -> Any:
        return self._gripper(angleRatio, "angleRatio")

    # --- getters

    @_operation(lambda: (_identity_hg(),))
    def getBaseOffset(self) -> Any:
        return _ok(), _hg_out(self._engine.base_offset())

    @_operation(lambda: (JARA_ARM.CarPosWithElbow(_identity_hg(), 0.0, 0),))
    def getFeedbackPosCartesian(self) -> Any:
        pose, elbow, struct_flag = self._engine.feedback_cartesian()
        point = JARA_ARM.CarPosWithElbow(_hg_out(pose), float(elbow), int(struct_flag))
        return _ok(), point

    @_operation(lambda: (JARA_ARM.CartesianSpeed(0.0, 0.0),))
    def getMaxSpeedCartesian(self) -> Any:
        translation, rotation = self._engine.max_speed_cartesian()
        return _ok(), JARA_ARM.CartesianSpeed(float(translation), float(rotation))

    @_operation(lambda: ([],))
    def getMaxSpeedJoint(self) -> Any:
        return _ok(), [float(v) for v in self._engine.max_speed_joint()]

    @_operation(lambda: (0.0,))
    def getMinAccelTimeCartesian(self) -> Any:
        return _ok(), float(self._engine.min_accel_time_cartesian())

    @_operation(lambda: (0.0,))
    def getMinAccelTimeJoint(self) -> Any:
        return _ok(), float(self._engine.min_accel_time_joint())

    @_operation(lambda: (_no_limit(), _no_limit(), _no_limit()))
    def getSoftLimitCartesian(self) -> Any:
        x, y, z = self._engine.soft_limit_cartesian()
        return _ok(), _limit_out(x), _limit_out(y), _limit_out(z)

    @_operation(lambda: ([],))
    def getHome(self) -> Any:
        return _ok(), [float(v) for v in self._engine.home()]

    # --- motions

    def _joints(self, values: Sequence[Any], what: str) -> list[float]:
        return _sequence(values, self._shape.axis_num, what, "rad or m")

    @_operation()
    def movePTPJointAbs(self, jointPoints: Sequence[float]) -> Any:
        q = self._joints(jointPoints, "jointPoints")
        return _ret(self._engine.move_ptp_joint(q, relative=False))

    @_operation()
    def movePTPJointRel(self, jointPoints: Sequence[float]) -> Any:
        q = self._joints(jointPoints, "jointPoints")
        return _ret(self._engine.move_ptp_joint(q, relative=True))

    @_operation()
    def movePTPCartesianAbs(self, carPoint: Any) -> Any:
        pose, elbow, flag = _car_pos(carPoint, "carPoint")
        return _ret(self._engine.move_ptp_cartesian(pose, elbow, flag, relative=False))

    @_operation()
    def movePTPCartesianRel(self, carPoint: Any) -> Any:
        pose, elbow, flag = _car_pos(carPoint, "carPoint")
        return _ret(self._engine.move_ptp_cartesian(pose, elbow, flag, relative=True))

    @_operation()
    def moveLinearCartesianAbs(self, carPoint: Any) -> Any:
        pose, elbow, flag = _car_pos(carPoint, "carPoint")
        return _ret(self._engine.move_linear(pose, elbow, flag, relative=False))

    @_operation()
    def moveLinearCartesianRel(self, carPoint: Any) -> Any:
        pose, elbow, flag = _car_pos(carPoint, "carPoint")
        return _ret(self._engine.move_linear(pose, elbow, flag, relative=True))

    def _circular(self, via_point: Any, target_point: Any, relative: bool) -> Any:
        via, via_elbow, via_flag = _car_pos(via_point, "carPointR")
        target, elbow, flag = _car_pos(target_point, "carPointT")
        reply = self._engine.move_circular(
            via, via_elbow, via_flag, target, elbow, flag, relative=relative
        )
        return _ret(reply)

    @_operation()
    def moveCircularCartesianAbs(self, carPointR: Any, carPointT: Any) -> Any:
        return self._circular(carPointR, carPointT, relative=False)

    @_operation()
    def moveCircularCartesianRel(self, carPointR: Any, carPointT: Any) -> Any:
        return self._circular(carPointR, carPointT, relative=True)

    @_operation()
    def goHome(self) -> Any:
        return _ret(self._engine.go_home())

    # --- flow control

    @_operation()
    def pause(self) -> Any:
        return _ret(self._engine.pause())

    @_operation()
    def resume(self) -> Any:
        return _ret(self._engine.resume())

    @_operation()
    def stop(self) -> Any:
        return _ret(self._engine.stop())

    # --- settings

    @_operation()
    def setAccelTimeCartesian(self, aclTime: float) -> Any:
        t_s = _accel_time(aclTime, "aclTime")
        return _ret(self._engine.set_accel_time_cartesian(t_s))

    @_operation()
    def setAccelTimeJoint(self, aclTime: float) -> Any:
        t_s = _accel_time(aclTime, "aclTime")
        return _ret(self._engine.set_accel_time_joint(t_s))

    @_operation()
    def setMinAccelTimeCartesian(self, aclTime: float) -> Any:
        t_s = _accel_time(aclTime, "aclTime")
        return _ret(self._engine.set_min_accel_time_cartesian(t_s))

    @_operation()
    def setMinAccelTimeJoint(self, aclTime: float) -> Any:
        t_s = _accel_time(aclTime, "aclTime")
        return _ret(self._engine.set_min_accel_time_joint(t_s))

    @_operation()
    def setBaseOffset(self, offset: Any) -> Any:
        return _ret(self._engine.set_base_offset(_hg_matrix(offset, "offset")))

    @_operation()
    def setControlPointOffset(self, offset: Any) -> Any:
        transform = _hg_matrix(offset, "offset")
        return _ret(self._engine.set_control_point_offset(transform))

    @_operation()
    def setMaxSpeedCartesian(self, speed: Any) -> Any:
        translation = _max_speed(speed.translation, "speed.translation", "m/s")
        rotation = _max_speed(speed.rotation, "speed.rotation", "rad/s")
        return _ret(self._engine.set_max_speed_cartesian(translation, rotation))

    @_operation()
    def setMaxSpeedJoint(self, speed: Sequence[float]) -> Any:
        speeds = _sequence(speed, self._shape.axis_num, "speed", "rad/s or m/s")
        for i, value in enumerate(speeds):
            _max_speed(value, f"speed[J{i + 1}]", "rad/s or m/s")
        return _ret(self._engine.set_max_speed_joint(speeds))

    @_operation()
    def setSoftLimitCartesian(self, xLimit: Any, yLimit: Any, zLimit: Any) -> Any:
        x = _limit(xLimit, "xLimit")
        y = _limit(yLimit, "yLimit")
        z = _limit(zLimit, "zLimit")
        return _ret(self._engine.set_soft_limit_cartesian(x, y, z))

    @_operation()
    def setSpeedCartesian(self, spdRatio: int) -> Any:
        return _ret(self._engine.set_speed_cartesian(_ratio(spdRatio, "spdRatio")))

    @_operation()
    def setSpeedJoint(self, spdRatio: int) -> Any:
        return _ret(self._engine.set_speed_joint(_ratio(spdRatio, "spdRatio")))

    @_operation()
    def setHome(self, jointPoint: Sequence[float]) -> Any:
        q = self._joints(jointPoint, "jointPoint")
        return _ret(self._engine.set_home(q))
