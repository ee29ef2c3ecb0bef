"""The spec's vocabulary, defined once: return codes, replies, state bits,
alarms, operation groups.

Every other module of the suite and the verifier imports these names from
here and defines none of them again. Where the IDL listing holds a fact (the
return codes, the four state bits it declares, the alarm types, which
operation belongs to which interface, which operations only read), it is read
from the listing (:mod:`conformance.spec.idl_listing`); where the spec's text
holds it (the pause bit, the code ranges, the motion groups of table 3.1 in
``rules.toml``), it is written here once, with the section it comes from.
"""

from __future__ import annotations

from enum import Enum

import jara_idl

from conformance.spec import rules
from conformance.spec.idl_listing import listing

_LISTING = listing()

# -- return codes (spec 1.1; the IDL's ``const long``) ------------------------
RETURN_CODE_NAMES: tuple[str, ...] = (
    "OK",
    "NG",
    "STATUS_ERR",
    "VALUE_ERR",
    "NOT_SV_ON_ERR",
    "FULL_MOTION_QUEUE_ERR",
    "NOT_IMPLEMENTED",
)
RETURN_CODES: dict[str, int] = {n: _LISTING.constants[n] for n in RETURN_CODE_NAMES}
CODE_NAMES: dict[int, str] = {code: name for name, code in RETURN_CODES.items()}
OK: int = RETURN_CODES["OK"]
NG: int = RETURN_CODES["NG"]
STATUS_ERR: int = RETURN_CODES["STATUS_ERR"]
VALUE_ERR: int = RETURN_CODES["VALUE_ERR"]
NOT_SV_ON_ERR: int = RETURN_CODES["NOT_SV_ON_ERR"]
FULL_MOTION_QUEUE_ERR: int = RETURN_CODES["FULL_MOTION_QUEUE_ERR"]
NOT_IMPLEMENTED: int = RETURN_CODES["NOT_IMPLEMENTED"]
# Spec 1.1: -7 to -9999 are reserved for the system, -10000 and below are the
# maker's own.
DEFINED_CODE_MIN: int = min(RETURN_CODES.values())
RESERVED_CODE_MIN = -9999
VENDOR_CODE_MAX = -10000


def code_name(code: int | None) -> str:
    """``NAME (code)`` for a defined code; otherwise which range it lies in."""
    if code is None:
        return "no code"
    name = CODE_NAMES.get(code)
    if name:
        return f"{name} ({code})"
    if code <= VENDOR_CODE_MAX:
        return f"vendor code {code}"
    if RESERVED_CODE_MIN <= code < DEFINED_CODE_MIN:
        return f"reserved code {code}"
    return f"undefined code {code}"


class ReplyClass(str, Enum):
    """What came back from a call: a kind of code, or a kind of failure."""

    OK = "ok"
    DEFINED = "defined"  # a defined non-zero code, -1 to -6
    RESERVED = "reserved"  # -7 to -9999: reserved for the system
    VENDOR = "vendor"  # <= -10000: maker-specific
    INVALID = "invalid"  # > 0, or a reply that is not a RETURN_ID
    NO_IMPLEMENT = "no_implement"
    BAD_PARAM = "bad_param"
    MARSHAL = "marshal"
    UNKNOWN = "unknown"
    TRANSIENT = "transient"
    COMM_FAILURE = "comm_failure"
    OBJECT_NOT_EXIST = "object_not_exist"
    TIMEOUT = "timeout"
    OTHER_EXCEPTION = "other_exception"

    def __str__(self) -> str:
        return self.value

    @property
    def is_code(self) -> bool:
        """True when the arm answered with a RETURN_ID code."""
        return self in _CODE_CLASSES


_CODE_CLASSES = frozenset(
    {
        ReplyClass.OK,
        ReplyClass.DEFINED,
        ReplyClass.RESERVED,
        ReplyClass.VENDOR,
        ReplyClass.INVALID,
    }
)
# Replies that say the target or the link broke, not the implementation.
BROKEN_LINK: frozenset[ReplyClass] = frozenset(
    {
        ReplyClass.TIMEOUT,
        ReplyClass.TRANSIENT,
        ReplyClass.COMM_FAILURE,
        ReplyClass.OBJECT_NOT_EXIST,
    }
)

# Replies that break RET.1 wherever they occur: neither a code of spec 1.1 nor
# a vendor code, nor a broken link (which is an error, not the arm's fault).
NONCONFORMING_REPLIES: frozenset[ReplyClass] = frozenset(
    {
        ReplyClass.RESERVED,
        ReplyClass.INVALID,
        ReplyClass.NO_IMPLEMENT,
        ReplyClass.BAD_PARAM,
        ReplyClass.MARSHAL,
        ReplyClass.UNKNOWN,
        ReplyClass.OTHER_EXCEPTION,
    }
)


def classify_code(code: int) -> ReplyClass:
    if code == OK:
        return ReplyClass.OK
    if code > OK:
        return ReplyClass.INVALID
    if code >= DEFINED_CODE_MIN:
        return ReplyClass.DEFINED
    if code > VENDOR_CODE_MAX:
        return ReplyClass.RESERVED
    return ReplyClass.VENDOR


# -- state bits (spec 1.2; the IDL's CONST_BINARY_* constants) ----------------
STATE_SERVO: int = _LISTING.constants["CONST_BINARY_00000001"]  # isServoOn
STATE_MOVING: int = _LISTING.constants["CONST_BINARY_00000010"]  # isMoving
STATE_ALARM: int = _LISTING.constants["CONST_BINARY_00000100"]  # isAlarmed
STATE_BUFFER_FULL: int = _LISTING.constants["CONST_BINARY_00001000"]  # isBufferFull
# Spec 1.2 adds the pause bit, which the IDL listing does not declare.
STATE_PAUSED = 0x10
# Each bit by the name a /jara/state message gives its flag.
STATE_BITS: dict[str, int] = {
    "servo_on": STATE_SERVO,
    "moving": STATE_MOVING,
    "alarm": STATE_ALARM,
    "buffer_full": STATE_BUFFER_FULL,
    "paused": STATE_PAUSED,
}
DEFINED_STATE_BITS: int = STATE_SERVO | STATE_MOVING | STATE_ALARM
DEFINED_STATE_BITS |= STATE_BUFFER_FULL | STATE_PAUSED

# -- alarms (spec 1.3; the IDL's enum AlarmType) ------------------------------
ALARM_TYPES: tuple[str, ...] = _LISTING.enums["AlarmType"]
# The alarm codes of spec 1.3; 0x6-0x3FF are reserved, from 0x400 the maker's.
ALARM_EMERGENCY_STOP = 0x1
ALARM_OVERLOAD = 0x2
ALARM_OVERSPEED = 0x3
ALARM_JOINT_SOFT_LIMIT = 0x4
ALARM_CARTESIAN_SOFT_LIMIT = 0x5
DEFINED_ALARM_CODES = frozenset(
    {
        ALARM_EMERGENCY_STOP,
        ALARM_OVERLOAD,
        ALARM_OVERSPEED,
        ALARM_JOINT_SOFT_LIMIT,
        ALARM_CARTESIAN_SOFT_LIMIT,
    }
)
FIRST_VENDOR_ALARM_CODE = 0x400

# -- ratios (spec 3: speed and gripper ratios are percentages) ----------------
RATIO_MAX_PERCENT = 100
GRIPPER_CLOSED_PERCENT = 0

# -- operation groups ---------------------------------------------------------
# Which interface declares each operation, from the listing (IDL order).
_GROUPS = rules.operation_groups()
COMMON_OPERATIONS: tuple[str, ...] = _GROUPS["common"]
MIDDLE_OPERATIONS: tuple[str, ...] = _GROUPS["middle"]
ALL_OPERATIONS: tuple[str, ...] = _GROUPS["all"]
# The getters: operations whose every parameter is an out-parameter.
GETTERS: tuple[str, ...] = tuple(op.name for op in _LISTING.operations if op.reads_only)
# Table 3.1, "every motion command" (rules.toml's groups).
MOTION_OPERATIONS: tuple[str, ...] = _GROUPS["motion"]
CARTESIAN_MOTION_OPERATIONS: tuple[str, ...] = _GROUPS["cartesian_motion"]
JOINT_MOTION_OPERATIONS: tuple[str, ...] = ("movePTPJointAbs", "movePTPJointRel")
CIRCULAR_MOTION_OPERATIONS: tuple[str, ...] = (
    "moveCircularCartesianAbs",
    "moveCircularCartesianRel",
)
# Spec 3.2: an arm of one to three axes answers NG to these (a one-axis arm
# also to the circular ones).
NG_BELOW_FOUR_AXES: tuple[str, ...] = tuple(
    op for op in CARTESIAN_MOTION_OPERATIONS if op not in CIRCULAR_MOTION_OPERATIONS
)
# Spec 3.4: PTP motions and goHome run at the joint speed ratio, line and arc
# motions at the Cartesian one.
JOINT_SPEED_MOTIONS: tuple[str, ...] = (
    *JOINT_MOTION_OPERATIONS,
    "movePTPCartesianAbs",
    "movePTPCartesianRel",
    "goHome",
)
CARTESIAN_SPEED_MOTIONS: tuple[str, ...] = (
    "moveLinearCartesianAbs",
    "moveLinearCartesianRel",
    *CIRCULAR_MOTION_OPERATIONS,
)
# Spec 5: what the built-in profiles no-gripper and joint-only make optional
# (shared with the reference arm, so they live in jara_idl).
GRIPPER_OPERATIONS: tuple[str, ...] = tuple(
    op for op in MOTION_OPERATIONS if op in jara_idl.GRIPPER_OPERATIONS
)
CARTESIAN_AND_FRAME_OPERATIONS: frozenset[str] = jara_idl.CARTESIAN_AND_FRAME_OPERATIONS
# The operations that change the frame Cartesian feedback is given in.
FRAME_OPERATIONS: tuple[str, ...] = ("setBaseOffset", "setControlPointOffset")
# Spec 3.4: the speed ratios (percent) of joint and Cartesian motions.
SPEED_RATIO_SETTERS: tuple[str, ...] = ("setSpeedJoint", "setSpeedCartesian")
# The flow commands of spec 3.3 that act on the current motion.
FLOW_OPERATIONS: tuple[str, ...] = ("stop", "pause", "resume")
