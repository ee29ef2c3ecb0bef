"""Small pieces several case files share: reading values, sending motions.

Judgement stays in the cases and in ``conformance.suite.checks``; these only spare
each case the same few lines of IDL plumbing.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

from conformance.link.client import ArmClient, Reply
from conformance.spec.tolerances import unmoved_rad
from conformance.spec.vocabulary import (
    BROKEN_LINK,
    CARTESIAN_MOTION_OPERATIONS,
    MOTION_OPERATIONS,
    NOT_IMPLEMENTED,
    OK,
    STATE_MOVING,
)
from conformance.suite.arm_state import ArmState, ArmStateError
from conformance.suite.checks import Blocked, CaseError, Judge, describe_reply
from conformance.suite.link_timing import MotionTolerances
from conformance.suite.preconditions import (
    MOTION_OVER_UNWATCHED,
    SPEED_CARTESIAN,
    Blocker,
)

# The range each axis's invalid values are drawn around when the arm's joint
# soft limits cannot be read (rad): a refusal that needs only the axis count
# (COMMON.LIMIT.3, MID.HOME.2) is still judged.
STAND_IN_LIMIT_RAD = (-1.0, 1.0)


def limits(limit_seq) -> list[tuple[float, float]]:
    return [(float(v.lower), float(v.upper)) for v in limit_seq]


def limit_seq(jara, values) -> list:
    return [jara.LimitValue(upper=float(hi), lower=float(lo)) for lo, hi in values]


def read(judge: Judge, rule_id: str, client: ArmClient, op: str, *args):
    """A getter's value (a tuple for several out-parameters).

    The case stops if the getter does not answer OK.
    """
    reply = client.call(op, *args)
    judge.expect_code(rule_id, reply, OK, op)
    return reply.outs[0] if len(reply.outs) == 1 else reply.outs


def known_accel_time(judge: Judge, rule_id: str, middle: ArmClient, kind: str) -> float:
    """Set the acceleration time of ``kind`` ("Joint" or "Cartesian") motions
    to the arm's minimum, and return it (s). setAccelTime* has no getter: a
    case that bounds a motion by its acceleration sets the time it bounds it
    by. A refusal leaves the case without that time: the rule is blocked by
    the setter, whose own rule (MID.ACCEL.2) judges it."""
    minimum = float(read(judge, rule_id, middle, f"getMinAccelTime{kind}"))
    op = f"setAccelTime{kind}"
    reply = middle.call(op, minimum)
    judge.usable(rule_id, reply, op)
    if reply.code != OK:
        judge.blocked(
            rule_id,
            op,
            describe_reply(reply),
            detail=f"{op}({minimum}), the minimum, for a known acceleration time",
        )
    return minimum


def state_of(judge: Judge, rule_id: str, common: ArmClient) -> int:
    return int(read(judge, rule_id, common, "getState"))


def joints_of(judge: Judge, rule_id: str, common: ArmClient) -> list[float]:
    return [float(x) for x in read(judge, rule_id, common, "getFeedbackPosJoint")]


def max_abs_diff(a, b) -> float:
    return max(
        (abs(float(x) - float(y)) for x, y in zip(a, b, strict=False)), default=0.0
    )


def watch_state(
    common: ArmClient,
    rule_id: str,
    predicate,
    timeout_s: float,
    poll_s: float,
    judge: Judge | None = None,
) -> tuple[int | None, list[int]]:
    """Poll getState until ``predicate(state)`` or the timeout.

    Returns the state that satisfied it (None if none did) and every state
    seen. A broken link stops the case as an error. With ``judge``, a
    getState that does not answer OK stops the case at once, judged for
    ``rule_id`` (a failure where getState is the rule's subject, else the
    rule blocked by it) instead of being waited out.
    """
    seen: list[int] = []
    limit = time.monotonic() + timeout_s
    while True:
        reply = common.call("getState")
        if reply.reply_class in BROKEN_LINK:
            raise CaseError(rule_id, f"getState: {describe_reply(reply)}")
        if judge is not None and reply.code != OK:
            judge.expect_code(rule_id, reply, OK, "getState")
        if reply.code == OK:
            state = int(reply.value)
            seen.append(state)
            if predicate(state):
                return state, seen
        if time.monotonic() > limit:
            return None, seen
        time.sleep(poll_s)


def bits_within_lag(
    judge: Judge,
    rule_id: str,
    common: ArmClient,
    arm: ArmState,
    predicate,
    what,
    expected,
) -> int:
    """The first state that satisfies ``predicate`` within the state lag the
    spec allows a bit to follow its event (getState polled); else the case
    stops with a failure of ``rule_id`` (``what``, ``expected``)."""
    seen: list[int] = []
    limit = time.monotonic() + arm.timing.state_lag_s
    while True:
        state = state_of(judge, rule_id, common)
        seen.append(state)
        if predicate(state):
            return state
        if time.monotonic() > limit:
            judge.fail(rule_id, what, expected, f"states {[hex(s) for s in seen[-3:]]}")
        time.sleep(arm.timing.poll_interval_s)


def wait_rest(common: ArmClient, rule_id: str, arm: ArmState) -> int | None:
    """The state once the arm is at rest after the motion the case just
    commanded (the moving bit clear and the joints still:
    :meth:`ArmState.wait_at_rest`), or None if it never came to rest within
    the settle time."""
    try:
        return arm.wait_at_rest(commanded=True)
    except ArmStateError as exc:
        if exc.link_broken:
            raise CaseError(rule_id, str(exc)) from exc
        return None


@dataclass(frozen=True)
class MotionKit:
    """The motion commands a case can send now (``operations``), the
    Cartesian pose their arguments need, and what keeps the Cartesian ones
    out (``blocker``: the Cartesian speed ratio could not be set, or the
    Cartesian feedback could not be read), or None."""

    operations: tuple[str, ...]
    pose: object | None
    blocker: Blocker | None


def motion_kit(arm: ArmState, middle: ArmClient) -> MotionKit:
    """Every motion command, or the joint-space ones only where a Cartesian
    motion cannot be sent (a case that needs no Cartesian speed asks for it
    here, so that a broken setSpeedCartesian costs it the Cartesian motions
    only: it judges the rest, then stops with :func:`blocked_rest`)."""
    blocker = arm.establish(frozenset({SPEED_CARTESIAN})).get(SPEED_CARTESIAN)
    pose = None
    if blocker is None:
        reply = middle.call("getFeedbackPosCartesian")
        if reply.reply_class in BROKEN_LINK:
            raise ArmStateError(describe_reply(reply), link_broken=True)
        if reply.code == OK and len(reply.outs) == 1:
            pose = reply.outs[0]
        elif reply.code != NOT_IMPLEMENTED:
            blocker = Blocker("", "getFeedbackPosCartesian", describe_reply(reply))
        # NOT_IMPLEMENTED: a joint-only arm; its Cartesian motions are not
        # sent, and nothing is left unjudged by that.
    operations = tuple(
        op
        for op in MOTION_OPERATIONS
        if pose is not None or op not in CARTESIAN_MOTION_OPERATIONS
    )
    return MotionKit(operations, pose, blocker)


def blocked_rest(rule_id: str, kit: MotionKit) -> None:
    """At the end of a case that judged what ``kit`` let it send: the
    Cartesian motions it could not send leave the rule blocked (error), not
    passed."""
    if kit.blocker is not None:
        raise Blocked(rule_id, kit.blocker)


def motion_args(op: str, jara, joints: list[float], pose, axis_num: int):
    """Arguments for a motion command that, if it ran, stays near the pose."""
    if op == "movePTPJointAbs":
        return (list(joints[:axis_num]),)
    if op == "movePTPJointRel":
        return ([0.0] * axis_num,)
    if op in ("movePTPCartesianAbs", "moveLinearCartesianAbs"):
        return (pose,)
    if op in ("movePTPCartesianRel", "moveLinearCartesianRel"):
        return (zero_delta(jara),)
    if op == "moveCircularCartesianAbs":
        return (pose, pose)
    if op == "moveCircularCartesianRel":
        return (zero_delta(jara), zero_delta(jara))
    if op == "moveGripper":
        return (50,)
    return ()


def still_cartesian_args(arm: ArmState, middle, jara, op: str, session_):
    """Arguments for the Cartesian motion ``op`` that move no arm, or the
    blocker that leaves none: ``(args, None)`` or ``((), blocker)``.

    Where the arm stands (a zero delta, or the pose read) once the Cartesian
    speed ratio is set: the suite's guard sends no Cartesian motion before.
    Else a NaN target, which every arm refuses, where invalid motions are
    allowed (a case marked ``invalid_motion``, ``where_needed=True`` where it
    must also run without them).
    """
    # Set here, not by the reset: only an OK lets the guard send a Cartesian
    # motion (an optional setter's NOT_IMPLEMENTED satisfies the reset).
    speed = middle.call("setSpeedCartesian", arm.speed_ratio_percent)
    if speed.reply_class in BROKEN_LINK:
        raise ArmStateError(describe_reply(speed), link_broken=True)
    blocker = None
    if speed.code != OK:
        blocker = Blocker(SPEED_CARTESIAN, "setSpeedCartesian", describe_reply(speed))
    if blocker is None:
        if op.endswith("Rel"):
            return motion_args(op, jara, [], None, arm.axis_num), None
        reply = middle.call("getFeedbackPosCartesian")
        if reply.reply_class in BROKEN_LINK:
            raise ArmStateError(describe_reply(reply), link_broken=True)
        if reply.code == OK and len(reply.outs) == 1:
            return motion_args(op, jara, [], reply.outs[0], arm.axis_num), None
        blocker = Blocker("", "getFeedbackPosCartesian", describe_reply(reply))
    if session_.invalid_motions_allowed:
        nan = jara.CarPosWithElbow(
            carPos=[[math.nan] * 4 for _ in range(3)], elbow=0.0, structFlag=0
        )
        return (nan, nan) if op.startswith("moveCircular") else (nan,), None
    return (), blocker


def zero_delta(jara):
    identity = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]]
    return jara.CarPosWithElbow(carPos=identity, elbow=0.0, structFlag=0)


def is_finite_seq(values) -> bool:
    return all(isinstance(v, float) and math.isfinite(v) for v in values)


def send(client: ArmClient, op: str, *args) -> Reply:
    return client.call(op, *args)


def start_motion(arm: ArmState, common, middle, judge: Judge, rule_id: str, session_):
    """Send a PTP joint step inside the envelope and wait until it is seen
    running (:func:`see_motion`; else :func:`motion_unseen` stops the case).
    Returns the target."""
    envelope = session_.profile.envelope
    target = arm.step_target(envelope.max_step_rad, envelope_box=envelope.joint_box)
    start = joints_of(judge, rule_id, common)
    judge.expect_code(
        rule_id, middle.call("movePTPJointAbs", target), OK, "movePTPJointAbs"
    )
    if not see_motion(judge, rule_id, common, arm, start, target, session_):
        motion_unseen(judge, rule_id, common, arm, target, session_)
    return target


def see_motion(
    judge: Judge, rule_id: str, common, arm: ArmState, start, target, session_
) -> bool:
    """Whether the motion just accepted from ``start`` to ``target`` is seen
    running within the state lag, by either instrument: bit 0x02 set, or the
    joints away from the start and short of the target (so a case that needs
    a running motion does not rest on the bit alone; the bit's timing is
    STATE.MOVING's). A getFeedbackPosJoint that does not answer OK stops the
    case, judged for ``rule_id``; a getState that does not, does not."""
    noise = session_.profile.feedback_noise
    moved = unmoved_rad(noise)
    reached = MotionTolerances.for_session(session_).reached_rad
    axes = arm.axis_num
    limit = time.monotonic() + arm.timing.state_lag_s
    while True:
        # A getState that does not answer leaves the joints to tell.
        if _moving_bit(rule_id, common):
            return True
        here = joints_of(judge, rule_id, common)[:axes]
        if (
            max_abs_diff(here, start[:axes]) > moved
            and max_abs_diff(here, target) > reached
        ):
            return True
        if time.monotonic() > limit:
            return False
        time.sleep(arm.timing.poll_interval_s)


def _moving_bit(rule_id: str, common) -> bool | None:
    """Bit 0x02 as getState reads it, None where getState does not answer OK
    (a broken link stops the case as an error)."""
    state = common.call("getState")
    if state.reply_class in BROKEN_LINK:
        raise CaseError(rule_id, f"getState: {describe_reply(state)}")
    return bool(int(state.value) & STATE_MOVING) if state.code == OK else None


def still_running(
    judge: Judge, rule_id: str, common, arm: ArmState, target, session_
) -> bool:
    """Whether the motion to ``target`` still runs: by bit 0x02 where getState
    answers, else by the joints short of the target."""
    bit = _moving_bit(rule_id, common)
    if bit is not None:
        return bit
    here = joints_of(judge, rule_id, common)[: arm.axis_num]
    return (
        max_abs_diff(here, target) > MotionTolerances.for_session(session_).reached_rad
    )


def motion_unseen(
    judge: Judge, rule_id: str, common, arm: ArmState, target, session_
) -> None:
    """Stop a case that needed the accepted motion to ``target`` seen running
    (bit 0x02 within the state lag) and did not see it: blocked by the motion
    where the arm was at its target already (over before it could be
    watched), else by the bit (STATE.MOVING's rule judges it)."""
    here = joints_of(judge, rule_id, common)[: arm.axis_num]
    lag = f"the state lag ({arm.timing.state_lag_s:.3f} s)"
    if max_abs_diff(here, target) <= MotionTolerances.for_session(session_).reached_rad:
        judge.blocked(
            rule_id,
            "movePTPJointAbs",
            MOTION_OVER_UNWATCHED,
            detail=f"the arm was at its target before {lag} had passed",
        )
    judge.blocked(
        rule_id,
        "getState",
        "bit 0x02 never set while an accepted motion ran",
        detail=f"not within {lag}; the arm was short of its target",
    )
