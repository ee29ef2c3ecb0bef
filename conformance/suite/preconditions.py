"""What a case needs of the arm before it starts, and what blocked it.

Each case declares, with ``@pytest.mark.needs(...)`` (or a module's
``pytestmark``), the parts of the known state it rests on, in the small
vocabulary of :data:`PRECONDITIONS`; a case that declares nothing needs them
all. The known-state reset (``conformance/suite/arm_state.py``) establishes
exactly those, and carries on past what it cannot establish, noting a
:class:`Blocker` for each: the precondition, the operation that could not
establish it and its reply. A case whose precondition is unmet is ``error``,
``blocked_by`` that blocker, and is not run; every other case runs as usual.
The blocking reply is still judged by its own rule (RET.1 judges every reply
of a case, its reset's included).

A precondition that rests on another one the reset could not establish (the
start pose on the servo) is blocked by the same blocker, named once: the
report groups the errors by cause (:meth:`Blocker.cause`), and one broken
operation is one cause however many rules it blocks.
"""

from __future__ import annotations

from dataclasses import dataclass

AXES = "axes"
JOINT_LIMITS = "joint_limits"
AT_REST = "at_rest"
NO_ALARM = "no_alarm"
SERVO_ON = "servo_on"
SPEED_JOINT = "speed_joint"
SPEED_CARTESIAN = "speed_cartesian"
SETTINGS = "settings"
START_POSE = "start_pose"

# Each precondition, in the order the reset establishes them, and what it
# means when it cannot be established (for messages and the case authors'
# README, conformance/cases/README.md).
PRECONDITIONS: dict[str, str] = {
    AXES: "the arm's axis count is unknown",
    JOINT_LIMITS: "the joint soft limits are unknown",
    AT_REST: "the arm could not be brought to rest",
    NO_ALARM: "the alarms could not be cleared",
    SERVO_ON: "the servo could not be switched on",
    SPEED_JOINT: "the joint speed ratio could not be set",
    SPEED_CARTESIAN: "the Cartesian speed ratio could not be set",
    SETTINGS: "the settings read at the start could not be put back",
    START_POSE: "the arm could not be brought to its start pose",
}
ALL: frozenset[str] = frozenset(PRECONDITIONS)

# What each precondition rests on: when one of these is unmet the reset does
# not try it, and it is blocked by the same cause.
RESTS_ON: dict[str, tuple[str, ...]] = {
    # An arm refuses servoON and setting changes during an alarm (spec
    # COMMON.ALARM.3, COMMON.LIMIT.5).
    SERVO_ON: (NO_ALARM,),
    SETTINGS: (NO_ALARM,),
    START_POSE: (
        AXES,
        JOINT_LIMITS,
        AT_REST,
        NO_ALARM,
        SERVO_ON,
        SPEED_JOINT,
        SETTINGS,
    ),
}

# A case that moves the arm only in joint space (PTP joint motions, goHome,
# the gripper) needs all but the Cartesian speed ratio.
JOINT_MOTION: frozenset[str] = ALL - {SPEED_CARTESIAN}
# A case that moves nothing and reads or sets what the arm holds: the arm at
# rest with its start settings and no alarm, its servo as the reset left it.
SETTINGS_ONLY: frozenset[str] = frozenset({AT_REST, NO_ALARM, SETTINGS})
# The same, for a case that draws its values inside the joint soft limits
# read at the start (or the axis count).
SETTINGS_IN_LIMITS: frozenset[str] = SETTINGS_ONLY | {AXES, JOINT_LIMITS}


# What a motion command's blocker says when the motion it started was over
# before a case could watch it (an arm whose motions complete at once): one
# cause, however each case noticed it (the blocker's detail says how).
MOTION_OVER_UNWATCHED = "OK (0), and the motion was over before it could be watched"

# The reply of a call that outlived its deadline (or was not made again after
# one did): whatever the ORB said, the cause is the same.
NEVER_ANSWERED = "never answered"


class UnknownPrecondition(ValueError):
    """A ``needs`` marker names something the vocabulary lacks."""


def needs_of(names) -> frozenset[str]:
    """The preconditions a ``needs`` marker names, checked against the
    vocabulary (a typo must not silently need nothing)."""
    wanted = frozenset(names)
    stray = sorted(wanted - ALL)
    if stray:
        raise UnknownPrecondition(
            f"unknown precondition(s) {', '.join(stray)}; "
            f"known: {', '.join(PRECONDITIONS)}"
        )
    return wanted


@dataclass(frozen=True)
class Blocker:
    """What kept a case from being judged: an unmet precondition (or a thing
    the case itself needed of the arm), the operation that failed it and that
    operation's reply."""

    precondition: str  # a key of PRECONDITIONS, or "" (a case's own need)
    operation: str  # the IDL operation, or "" when no single call is to blame
    reply: str  # what it answered ("NG", "CORBA exception BAD_PARAM (...)")
    # What this case saw of it, said after the cause but not part of it: two
    # cases that met the same defect differently share one cause.
    detail: str = ""

    @property
    def cause(self) -> str:
        """The one phrase errors are grouped by: the operation and its reply
        (one broken operation blocks many preconditions, one cause)."""
        if not self.operation:
            return self.reply
        if self.reply == NEVER_ANSWERED:
            return f"{self.operation} {NEVER_ANSWERED}"
        verb = "raised" if self.reply.startswith("CORBA exception") else "answered"
        return f"{self.operation} {verb} {self.reply}"

    @property
    def message(self) -> str:
        """``blocked: the servo could not be switched on: servoON answered NG``."""
        unmet = PRECONDITIONS.get(self.precondition, self.precondition)
        said = f"blocked: {unmet}: {self.cause}" if unmet else f"blocked: {self.cause}"
        return f"{said} ({self.detail})" if self.detail else said

    def to_json(self) -> dict[str, str]:
        return {
            "precondition": self.precondition,
            "operation": self.operation,
            "reply": self.reply,
            "cause": self.cause,
            "detail": self.detail,
        }
