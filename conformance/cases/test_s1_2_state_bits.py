"""Spec 1.2: state bits (STATE.*), checked against what the other operations show.

STATE.SERVO and STATE.ALARM are also judged with the Common cases (servo and
alarm); here are the bits that need motion (moving, buffer full, paused) and
the vendor bits.
"""

from __future__ import annotations

import time

import pytest

from conformance.cases._helpers import (
    bits_within_lag,
    joints_of,
    max_abs_diff,
    motion_unseen,
    see_motion,
    state_of,
    wait_rest,
    watch_state,
)
from conformance.link.records import CallRecord
from conformance.spec.tolerances import POSE_REACHED_RAD
from conformance.spec.verdicts import Verdict
from conformance.spec.vocabulary import (
    DEFINED_STATE_BITS,
    FULL_MOTION_QUEUE_ERR,
    OK,
    STATE_BUFFER_FULL,
    STATE_MOVING,
    STATE_PAUSED,
)
from conformance.suite.link_timing import MotionTolerances
from conformance.suite.preconditions import JOINT_MOTION, MOTION_OVER_UNWATCHED

# Every case here moves the arm in joint space only.
pytestmark = pytest.mark.needs(*JOINT_MOTION)

# How many small motions the suite queues before it calls a queue unbounded.
QUEUE_PROBE_LIMIT = 64


def _target(arm, session_, fraction: float = 1.0):
    return arm.step_target(
        session_.profile.envelope.max_step_rad * fraction,
        envelope_box=session_.profile.envelope.joint_box,
    )


def _see_moving(common, rule, arm, judge):
    state, _ = watch_state(
        common,
        rule,
        lambda s: bool(s & STATE_MOVING),
        arm.timing.state_lag_s,
        arm.timing.poll_interval_s,
        judge=judge,
    )
    return state


@pytest.mark.rules("STATE.MOVING", "MID.MOVE.4")
def test_moving_bit_follows_the_motion(arm, common, middle, judge, session_):
    target = _target(arm, session_)
    judge.expect_code(
        "STATE.MOVING",
        middle.call("movePTPJointAbs", target),
        OK,
        f"movePTPJointAbs({target})",
    )
    state = _see_moving(common, "STATE.MOVING", arm, judge)
    if state is None:
        here = joints_of(judge, "STATE.MOVING", common)[: arm.axis_num]
        if (
            max_abs_diff(here, target)
            <= MotionTolerances.for_session(session_).reached_rad
        ):
            # Over within the state lag: no motion left to show in the bit
            # (a motion that fast is its speed rules' to judge).
            judge.blocked(
                "STATE.MOVING",
                "movePTPJointAbs",
                MOTION_OVER_UNWATCHED,
                detail="the arm was at its target before the state lag "
                f"({arm.timing.state_lag_s:.3f} s) had passed",
            )
    judge.check(
        "STATE.MOVING",
        state is not None,
        "getState right after a motion was accepted",
        f"bit 0x02 = 1 within {arm.timing.state_lag_s:.3f} s",
        "never set",
    )
    rest = wait_rest(common, "MID.MOVE.4", arm)
    judge.check(
        "MID.MOVE.4",
        rest is not None,
        "getState after the motion",
        "bit 0x02 = 0 once the arm is at rest",
        "still set",
    )
    # Cleared once the arm is still: where it then rests, on its target or
    # not (an arm that stops short fails MID.PTP.J.2, not this).
    here = joints_of(judge, "MID.MOVE.4", common)[: arm.axis_num]
    arm.wait_at_rest()
    final = joints_of(judge, "MID.MOVE.4", common)[: arm.axis_num]
    judge.check(
        "MID.MOVE.4",
        max_abs_diff(here, final) <= POSE_REACHED_RAD,
        "getFeedbackPosJoint when bit 0x02 cleared",
        f"where the arm then rests, {final}, within {POSE_REACHED_RAD:g}",
        f"at {here}: the arm moved on by {max_abs_diff(here, final):.3g}",
    )
    judge.passed("STATE.MOVING")


@pytest.mark.rules("STATE.MOVING")
def test_paused_at_rest_reads_not_moving(arm, common, middle, judge, session_):
    target = _target(arm, session_)
    start = joints_of(judge, "STATE.MOVING", common)
    judge.expect_code(
        "STATE.MOVING", middle.call("movePTPJointAbs", target), OK, "movePTPJointAbs"
    )
    if not see_motion(judge, "STATE.MOVING", common, arm, start, target, session_):
        motion_unseen(judge, "STATE.MOVING", common, arm, target, session_)
    judge.expect_code("STATE.MOVING", middle.call("pause"), OK, "pause while moving")
    # Wait until the arm has come to rest (the feedback stops changing).
    last = joints_of(judge, "STATE.MOVING", common)
    limit = time.monotonic() + arm.timing.settle_s
    while time.monotonic() < limit:
        time.sleep(arm.timing.state_lag_s)
        now = joints_of(judge, "STATE.MOVING", common)
        if max_abs_diff(now, last) <= session_.profile.feedback_noise:
            break
        last = now
    time.sleep(arm.timing.state_lag_s)
    state = state_of(judge, "STATE.MOVING", common)
    judge.lenient(
        "STATE.MOVING",
        not state & STATE_MOVING,
        bool(state & STATE_MOVING),
        "getState of a paused arm that has come to rest",
        "bit 0x02 = 0",
        f"state 0x{state:08x}",
        "bit 0x02 = 1 while the halted motion is pending",
    )
    middle.call("stop")


def _pause_took_effect(judge, rule, common, arm, session_, target) -> None:
    """The bit reads 1 only from an effective pause: once the arm is at rest,
    stop the case, blocked by pause, if the motion ran on to its target (the
    pause's own rule, MID.FLOW.1, judges that)."""
    wait_rest(common, rule, arm)
    here = joints_of(judge, rule, common)[: arm.axis_num]
    reached = MotionTolerances.for_session(session_).reached_rad
    if max_abs_diff(here, target) <= reached:
        judge.blocked(
            rule,
            "pause",
            "OK (0), yet the motion it should have halted ran on to its target",
        )


def _stop_kept_the_pause(judge, rule, common, middle, arm, session_) -> None:
    """The bit still reads paused after stop: so may the arm, if the stop
    kept the pause and its halted motion (MID.FLOW.3's to judge). A resume
    tells: the arm moves on only if they remained; then the case is blocked
    by stop, else the bit is wrong."""
    before = joints_of(judge, rule, common)
    middle.call("resume")
    time.sleep(arm.timing.state_lag_s)
    after = joints_of(judge, rule, common)
    if max_abs_diff(after, before) > MotionTolerances.for_session(session_).departure:
        judge.blocked(
            rule,
            "stop",
            "OK (0), yet the pause and its halted motion remained (a resume "
            "moved the arm on)",
        )


@pytest.mark.rules("STATE.PAUSE")
def test_pause_bit(arm, common, middle, judge, session_):
    rule = "STATE.PAUSE"
    target = _target(arm, session_)
    start = joints_of(judge, rule, common)
    judge.expect_code(
        rule, middle.call("movePTPJointAbs", target), OK, "movePTPJointAbs"
    )
    if not see_motion(judge, rule, common, arm, start, target, session_):
        motion_unseen(judge, rule, common, arm, target, session_)
    judge.expect_code(rule, middle.call("pause"), OK, "pause while moving")
    state, seen = watch_state(
        common,
        rule,
        lambda s: bool(s & STATE_PAUSED),
        arm.timing.state_lag_s,
        arm.timing.poll_interval_s,
        judge=judge,
    )
    if state is None:
        _pause_took_effect(judge, rule, common, arm, session_, target)
    judge.check(
        rule,
        state is not None,
        "getState after pause while moving",
        "bit 0x10 = 1",
        f"states {[hex(s) for s in seen[-3:]]}",
    )
    judge.expect_code(rule, middle.call("resume"), OK, "resume")
    state, seen = watch_state(
        common,
        rule,
        lambda s: not s & STATE_PAUSED,
        arm.timing.state_lag_s,
        arm.timing.poll_interval_s,
        judge=judge,
    )
    judge.check(
        rule,
        state is not None,
        "getState after resume",
        "bit 0x10 = 0",
        f"states {[hex(s) for s in seen[-3:]]}",
    )
    if _see_moving(common, rule, arm, judge) is not None:
        judge.expect_code(rule, middle.call("pause"), OK, "pause again")
        watch_state(
            common,
            rule,
            lambda s: bool(s & STATE_PAUSED),
            arm.timing.state_lag_s,
            arm.timing.poll_interval_s,
            judge=judge,
        )
        judge.expect_code(rule, middle.call("stop"), (OK,), "stop while paused")
        state, seen = watch_state(
            common,
            rule,
            lambda s: not s & STATE_PAUSED,
            arm.timing.state_lag_s,
            arm.timing.poll_interval_s,
            judge=judge,
        )
        if state is None:
            _stop_kept_the_pause(judge, rule, common, middle, arm, session_)
        judge.check(
            rule,
            state is not None,
            "getState after stop while paused",
            "bit 0x10 = 0",
            f"states {[hex(s) for s in seen[-3:]]}",
        )
    wait_rest(common, rule, arm)
    state = state_of(judge, rule, common)
    judge.check(
        rule,
        not state & STATE_PAUSED,
        "getState at rest, not paused",
        "bit 0x10 = 0",
        f"state 0x{state:08x}",
    )


@pytest.mark.rules("STATE.BUFFER", "MID.MOVE.3")
def test_buffer_full_bit(arm, common, middle, judge, session_):
    """Queue small motions until the arm refuses one for a full queue."""
    start = arm.baseline.start_joint[: arm.axis_num]
    near = _target(arm, session_, fraction=0.25)
    depth = session_.profile.queue_depth
    limit = depth + 1 if depth else QUEUE_PROBE_LIMIT
    refused = None
    state = state_of(judge, "STATE.BUFFER", common)
    judge.check(
        "STATE.BUFFER",
        not state & STATE_BUFFER_FULL,
        "getState at rest with nothing queued",
        "bit 0x08 = 0",
        f"state 0x{state:08x}",
    )
    for i in range(limit):
        reply = middle.call("movePTPJointAbs", near if i % 2 == 0 else start)
        if reply.code == FULL_MOTION_QUEUE_ERR:
            refused = i
            break
        judge.expect_code("MID.MOVE.3", reply, (OK,), f"motion {i + 1} into the queue")
    if refused is None:
        middle.call("stop")
        judge.not_applicable(
            "MID.MOVE.3",
            f"{limit} small queued motions never filled the queue",
        )
    bits_within_lag(
        judge,
        "STATE.BUFFER",
        common,
        arm,
        lambda s: bool(s & STATE_BUFFER_FULL),
        f"getState within the state lag after motion {refused + 1} was refused "
        "for a full queue",
        "bit 0x08 = 1",
    )
    judge.passed("MID.MOVE.3", f"the queue took {refused} motions")
    judge.expect_code("STATE.BUFFER", middle.call("stop"), OK, "stop")
    state, seen = watch_state(
        common,
        "STATE.BUFFER",
        lambda s: not s & STATE_BUFFER_FULL,
        arm.timing.state_lag_s,
        arm.timing.poll_interval_s,
        judge=judge,
    )
    if state is None:
        # The bit says the queue is still full: so may the queue itself, if
        # the stop kept it (MID.FLOW.3's to judge), and then the bit is true.
        probe = middle.call("movePTPJointAbs", start)
        if probe.code == FULL_MOTION_QUEUE_ERR:
            # It did: the bit is judged as the kept queue runs out instead
            # (each a small motion), for at rest nothing is left in it.
            arm.wait_at_rest(timeout_s=(refused + 1) * arm.timing.settle_s)
            state = state_of(judge, "STATE.BUFFER", common)
            judge.check(
                "STATE.BUFFER",
                not state & STATE_BUFFER_FULL,
                "getState once the queue that stop kept has run out",
                "bit 0x08 = 0",
                f"state 0x{state:08x}",
            )
            return
    judge.check(
        "STATE.BUFFER",
        state is not None,
        "getState after stop",
        "bit 0x08 = 0 (the queue was discarded)",
        f"states {[hex(s) for s in seen[-3:]]}",
    )


@pytest.mark.rules("STATE.RESERVED")
def test_vendor_bits_are_warnings(arm, common, middle, judge, session_):
    """Any bit above 0x10 the arm sets is a vendor extension: a warning."""
    target = _target(arm, session_)
    state_of(judge, "STATE.RESERVED", common)
    common.call("servoOFF")
    state_of(judge, "STATE.RESERVED", common)
    common.call("servoON")
    if middle.call("movePTPJointAbs", target).code == OK:
        _see_moving(common, "STATE.RESERVED", arm, judge)
        wait_rest(common, "STATE.RESERVED", arm)
    seen = 0
    for record in session_.recorder.records:
        if (
            isinstance(record, CallRecord)
            and record.op == "getState"
            and record.code == OK
            and record.outs
            and isinstance(record.outs[0], int)
        ):
            seen |= record.outs[0] & ~DEFINED_STATE_BITS
    if seen:
        bits = [hex(1 << b) for b in range(32) if seen >> b & 1]
        judge.record(
            "STATE.RESERVED",
            Verdict.WARNING,
            f"STATE.RESERVED: the arm sets vendor bits {', '.join(bits)} "
            "(allowed as extensions; a reader of the spec cannot know them)",
        )
    else:
        judge.passed("STATE.RESERVED", "no vendor bit seen in any getState")
