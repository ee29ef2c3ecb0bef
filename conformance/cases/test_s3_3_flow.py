"""Spec 3.3: flow control (MID.FLOW.1 pause, MID.FLOW.2 resume, MID.FLOW.3 stop).

Judged from what the arm does: a sampler (``conformance.suite.sampling``) polls
the joints and the state bits while the suite pauses, resumes and stops motions,
and the cases check where the arm came to rest, what ran afterwards, and
which bits it showed. Every motion is a joint step inside the profile's
envelope at the speed-ratio cap the reset set.

A pause or stop must bring the arm to rest within a bounded distance: at most
what the capped speed covers while the command is answered and the state lag
passes, plus a deceleration at the acceleration the arm was set to
(``setAccelTimeJoint`` to its minimum acceleration time, so the case knows
it; that is also the value the case leaves behind). The bound is generous on
purpose (``STOP_ACCEL_FACTOR``): the spec says "decelerates to rest", not how.

"Ignored" (a pause at rest, with the servo off, during an alarm or when
already paused; a resume when not paused; a stop with the servo off or during
an alarm) means OK or STATUS_ERR and no change of state: the other bits read
the same before and after, and nothing moves.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np
import pytest

from conformance.cases._helpers import (
    bits_within_lag,
    joints_of,
    known_accel_time,
    max_abs_diff,
    read,
    state_of,
)
from conformance.cases._motion import judge_arrival
from conformance.link.client import Reply
from conformance.spec.tolerances import still_rad, unmoved_rad
from conformance.spec.verdicts import Verdict
from conformance.spec.vocabulary import (
    FULL_MOTION_QUEUE_ERR,
    OK,
    STATE_MOVING,
    STATE_PAUSED,
    STATE_SERVO,
    STATUS_ERR,
)
from conformance.suite.alarm_provoking import AlarmAttempt
from conformance.suite.arm_state import ArmStateError
from conformance.suite.checks import Blocked, describe_reply
from conformance.suite.link_timing import MotionTolerances
from conformance.suite.motion_checks import (
    judge_finding,
    reached_joint,
    visits_in_order,
)
from conformance.suite.preconditions import (
    AT_REST,
    JOINT_MOTION,
    MOTION_OVER_UNWATCHED,
    NO_ALARM,
    SERVO_ON,
    Blocker,
)
from conformance.suite.results import OPERATOR, needs_option
from conformance.suite.sampling import Sampler, Trace, require_trace

IGNORED = (OK, STATUS_ERR)
# A pause or stop is commanded once the arm has covered this fraction of its
# step, well before the end, so there is a motion left to halt.
HALT_AT_FRACTION = 0.2
# The deceleration may take this many acceleration times (the ideal trapezoid
# takes one, covering half the distance the factor allows).
STOP_ACCEL_FACTOR = 2.0
# How long the suite watches that nothing moves, in state lags.
HOLD_LAGS = 4
# A step relative to where a stop left the arm goes this fraction of the way
# back to the start: inside the envelope, whatever the stop point.
RELATIVE_BACK_FRACTION = 0.5
# Under --quick every step is this fraction of the envelope's largest step.
QUICK_STEP_FRACTION = 0.5


def _full_only(session_, covered_by: str) -> None:
    """Leave a case out of a --quick run; another case judges its rules."""
    if session_.options.quick:
        pytest.skip(f"left out by --quick ({covered_by} judges the same rules)")


def _tol(session_) -> MotionTolerances:
    return MotionTolerances.for_session(session_)


def _target(arm, session_, start=None, full_step: bool = False) -> list[float]:
    envelope = session_.profile.envelope
    step = envelope.max_step_rad
    if session_.options.quick and not full_step:
        step *= QUICK_STEP_FRACTION
    return arm.step_target(step, envelope_box=envelope.joint_box, start=start)


def _cap_speeds(judge, rule: str, middle, arm) -> np.ndarray:
    """Each axis's speed at the ratio the reset set (rad/s or m/s)."""
    vmax = [float(v) for v in read(judge, rule, middle, "getMaxSpeedJoint")]
    return np.asarray(vmax) * arm.speed_ratio_percent / 100.0


def _departed(trace: Trace, start, distance: float, axes: int) -> bool:
    if not trace.joints:
        return False
    q = np.asarray(trace.joints[-1].q[:axes])
    return float(np.max(np.abs(q - np.asarray(start)))) >= distance


class Halt(NamedTuple):
    """A motion halted part-way (:func:`_start_and_halt`)."""

    target: list[float]  # the halted motion's
    reply: Reply  # of the halting command
    queued: int  # motions queued behind it
    accel_s: float  # the joint acceleration time set (s)


def _start_and_halt(
    judge, rule: str, sampler: Sampler, middle, arm, session_, op: str, queue=()
):
    """Move to a far target (and queue ``queue``), then ``op`` part-way, with
    the joint acceleration time set to the minimum (the deceleration the case
    then bounds: :func:`_react_s`, :func:`_rest`).

    Returns a :class:`Halt`; of ``queue``, the motions queued stop at the
    first the arm's full queue refuses (:func:`_queue`). The sampler runs
    throughout.
    """
    accel_s = known_accel_time(judge, rule, middle, "Joint")
    start = arm.baseline.start_joint[: arm.axis_num]
    # The whole step even under --quick: the halt must reach the arm well short
    # of its target. Half a step left 0.12-0.16 rad at the halt, which a
    # conformant arm covers while a loaded host delays the halting call, and
    # the arm was then accused of reaching a target it was never stopped short
    # of (MID.FLOW.1/3 "came within 0 of it").
    target = _target(arm, session_, full_step=True)
    move = middle.call("movePTPJointAbs", target)
    judge.expect_code(rule, move, OK, f"movePTPJointAbs({target})")
    slow = move.record.duration_s > arm.timing.state_lag_s
    if slow:  # a sample taken after the command came back
        sampler.wait_for(
            lambda tr: bool(tr.joints) and tr.joints[-1].t > move.record.t_end,
            arm.timing.state_lag_s,
        )
    if slow and reached_joint(sampler.trace, target, _tol(session_).reached_rad, "").ok:
        # Nothing left to halt: the command came back once its motion was
        # over (MID.MOVE.8's to judge).
        raise Blocked(
            rule,
            Blocker(
                "",
                "movePTPJointAbs",
                "OK (0), only once its motion had ended",
                f"after {move.record.duration_s:.3f} s, for a {op} part-way",
            ),
        )
    queued = 0
    for extra in queue:
        if not _queue(judge, rule, middle, extra, "a queued movePTPJointAbs"):
            break
        queued += 1
    step = max_abs_diff(target, start)
    moved = sampler.wait_for(
        lambda tr: _departed(tr, start, HALT_AT_FRACTION * step, arm.axis_num),
        arm.timing.settle_s,
    )
    if not moved:
        # No motion to halt part-way: the flow rule cannot be judged here (the
        # motion's own rules judge the motion).
        raise Blocked(
            rule,
            Blocker(
                "",
                "movePTPJointAbs",
                MOTION_OVER_UNWATCHED,
                f"never seen {HALT_AT_FRACTION:.0%} of its step along, for a "
                f"{op} part-way",
            ),
        )
    return Halt(target, middle.call(op), queued, accel_s)


def _react_s(reply, tol) -> float:
    """How long after ``reply``'s command was sent the arm may keep going
    before it decelerates: the call, the state lag and the time tolerance."""
    return reply.record.duration_s + tol.state_lag_s + tol.time_s


def _paused_rest_by(halt: Halt, session_) -> float:
    """When a paused arm has come to rest by, whatever its moving bit says:
    the pause's reaction and STOP_ACCEL_FACTOR decelerations at the
    acceleration time set (the bound :func:`_check_halt_distance` judges the
    distance by). Its joints alone are never judged at rest sooner: a paused
    arm at 1 s of deceleration crept 1 mrad after its joints had kept still
    over the short window (conformance.suite.rest)."""
    reply = halt.reply
    return (
        reply.record.t_start
        + _react_s(reply, _tol(session_))
        + STOP_ACCEL_FACTOR * halt.accel_s
    )


def _paused_rest(judge, rule: str, sampler: Sampler, arm, halt: Halt, session_):
    """Where the arm paused by ``halt`` came to rest (:func:`_paused_rest_by`)."""
    still_by = _paused_rest_by(halt, session_)
    return _rest(judge, rule, sampler, arm, halt.reply, still_by=still_by)


def _rest(
    judge, rule: str, sampler: Sampler, arm, after: Reply, still_by: float | None = None
) -> np.ndarray:
    """Where the arm came to rest after the command ``after`` answered.

    Only readings sent the arm's lag after that reply count
    (:attr:`Timing.arm_lag_s`): before, the bits and the joints may not show
    the command yet (an arm whose bits lag 4 cycles of 8 ms read "not
    moving" for 40 ms after a resume, and was taken at rest before it moved).

    ``still_by``: for a paused arm (:func:`_paused_rest_by`), whose moving
    bit may read 1 while the halted motion is pending (a Ruling's lenient
    alternative, STATE.MOVING's to judge): where it does, the joints alone
    decide, in readings from ``still_by`` on (:meth:`Sampler.wait_rest`)."""
    since = after.record.t_end + arm.timing.arm_lag_s
    if not sampler.wait_rest(arm.timing.settle_s, since=since, still_by=still_by):
        judge.fail(
            rule,
            "the arm after the command",
            f"at rest within {arm.timing.settle_s:.1f} s",
            "still moving",
        )
    return np.asarray(sampler.trace.joints[-1].q[: arm.axis_num])


def _check_halt_distance(
    judge, rule: str, trace: Trace, reply, cap: np.ndarray, accel_s: float, tol, arm
) -> np.ndarray:
    """After ``reply``'s command the arm never went farther than the bound.

    Judged on every sample after the command was sent (not only where the
    arm rested: an arm that ran on and came back would pass that).
    """
    require_trace(judge, rule, trace)
    sent = reply.record.t_start
    before = [s for s in trace.joints if s.t <= sent] or trace.joints[:1]
    q0 = np.asarray(before[-1].q[: arm.axis_num])
    after = np.asarray([s.q[: arm.axis_num] for s in trace.joints if s.t >= sent])
    rest = np.asarray(trace.joints[-1].q[: arm.axis_num])
    react_s = _react_s(reply, tol)
    bound = cap * (react_s + STOP_ACCEL_FACTOR * accel_s) + tol.reached_rad
    travel = np.max(np.abs(after - q0), axis=0) if len(after) else np.abs(rest - q0)
    over = travel - bound
    worst = int(np.argmax(over))
    judge.check(
        rule,
        bool(np.all(over <= 0)),
        f"how far the arm went after {reply.record.op} was sent",
        f"at most capped speed × ({react_s:.3f} s to react + "
        f"{STOP_ACCEL_FACTOR:g} × {accel_s:.3g} s to decelerate) per axis",
        f"J{worst + 1} went {travel[worst]:.4g}, bound {bound[worst]:.4g}",
    )
    return rest


def _halted_in_time(judge, rule: str, trace: Trace, reply, target, tol, arm, cap):
    """Stop the case as an error unless the samples show the arm still short
    of ``target`` when ``reply``'s command reached it: from the last sample
    before the command was sent, the remaining way at the capped speeds
    takes at least ``remaining / cap``; if that ends before the command's
    reply (a host that stalled the sampler or the call), the arm may have
    arrived before it was halted, which is no failure of the arm."""
    since = reply.record.t_start
    before = [s for s in trace.joints if s.t <= since]
    if before:
        last = before[-1]
        remaining = np.abs(np.asarray(target) - np.asarray(last.q[: arm.axis_num]))
        speeds = np.maximum(np.asarray(cap, dtype=float), 1e-12)
        arrive_s = float(np.max(remaining / speeds))
        if last.t + arrive_s <= reply.record.t_end + tol.time_s:
            judge.error(
                rule,
                f"{reply.record.op} was sent {since - last.t:.3f} s after the last "
                f"sample, which showed the arm {arrive_s:.3f} s from its target at "
                "the capped speeds: it may have arrived before the command reached "
                "it (the host stalled the sampling or the call)",
            )


def _never_reached(judge, rule: str, trace: Trace, reply, target, tol, arm, cap):
    """No sample after ``reply``'s command was sent came within the reach
    tolerance of ``target``; judged only where the arm was halted in time
    (:func:`_halted_in_time`)."""
    _halted_in_time(judge, rule, trace, reply, target, tol, arm, cap)
    since = reply.record.t_start
    gaps = [
        max_abs_diff(s.q[: arm.axis_num], target) for s in trace.joints if s.t >= since
    ]
    judge.check(
        rule,
        bool(gaps) and min(gaps) > tol.reached_rad,
        "the joints after the motion was halted",
        f"never at the halted motion's target {target}",
        f"came within {min(gaps, default=0.0):.3g} of it",
    )


def _bits_after_stop(judge, rule: str, common, arm, session_, what: str) -> None:
    """Bits 0x02 and 0x10 read 0 within the state lag after a stop (MID.FLOW.3).

    Bit 0x02 still set while the joints rest is the bit's defect, not the
    stop's (STATE.MOVING judges the bit): the rule is blocked by it. The stop
    itself shows in the joints, which the cases judge."""
    bits_within_lag(
        judge,
        rule,
        common,
        arm,
        lambda s: not s & STATE_PAUSED,
        what,
        "bit 0x10 = 0",
    )
    limit = time.monotonic() + arm.timing.state_lag_s
    while True:
        state = state_of(judge, rule, common)
        if not state & STATE_MOVING:
            return
        if time.monotonic() > limit:
            break
        time.sleep(arm.timing.poll_interval_s)
    readings = [joints_of(judge, rule, common)]
    until = time.monotonic() + arm.timing.state_lag_s
    while time.monotonic() < until:
        time.sleep(arm.timing.poll_interval_s)
        readings.append(joints_of(judge, rule, common))
    spread = max(max_abs_diff(readings[0], q) for q in readings)
    if spread <= still_rad(session_.profile.feedback_noise):
        judge.blocked(
            rule,
            "getState",
            "bit 0x02 set while the joints rest",
            detail=f"{what}, past the state lag: STATE.MOVING's to judge",
        )
    judge.fail(
        rule,
        what,
        "bits 0x02 and 0x10 = 0",
        f"0x{state:08x}, the joints still moving (by {spread:.3g})",
    )


def _hold_still(judge, rule: str, common, arm, session_, what: str) -> None:
    """Nothing moves and bit 0x02 stays 0 for HOLD_LAGS state lags."""
    noise = max(session_.profile.feedback_noise, _tol(session_).departure)
    first = joints_of(judge, rule, common)
    limit = time.monotonic() + HOLD_LAGS * arm.timing.state_lag_s
    while time.monotonic() < limit:
        time.sleep(arm.timing.poll_interval_s)
        now = joints_of(judge, rule, common)
        judge.check(
            rule,
            max_abs_diff(now, first) <= noise,
            what,
            "the arm stays where it is",
            f"it moved by {max_abs_diff(now, first):.3g}",
        )


def _pause_bit_unchanged(judge, rule: str, state: int, before: int, what: str):
    """An ignored pause: every bit as before; latching 0x10 passes leniently."""
    others = STATE_PAUSED
    judge.check(
        rule,
        state & ~others == before & ~others,
        what,
        f"the state unchanged: 0x{before:08x}",
        f"0x{state:08x}",
    )
    judge.lenient(
        rule,
        not state & STATE_PAUSED,
        True,
        what,
        "bit 0x10 = 0 (the pause was ignored)",
        f"state 0x{state:08x}",
        "latching bit 0x10 at rest",
    )


# -- MID.FLOW.1: pause --------------------------------------------------------------


@pytest.mark.needs(*JOINT_MOTION)
@pytest.mark.rules("MID.FLOW.1")
def test_pause_decelerates_to_rest_and_sets_bit(arm, common, middle, judge, session_):
    rule = "MID.FLOW.1"
    tol = _tol(session_)
    cap = _cap_speeds(judge, rule, middle, arm)
    with Sampler.for_session(session_, cartesian=False) as sampler:
        halt = _start_and_halt(judge, rule, sampler, middle, arm, session_, "pause")
        target, reply = halt.target, halt.reply
        judge.expect_code(rule, reply, OK, "pause while moving")
        _paused_rest(judge, rule, sampler, arm, halt, session_)
    _check_halt_distance(judge, rule, sampler.trace, reply, cap, halt.accel_s, tol, arm)
    _never_reached(judge, rule, sampler.trace, reply, target, tol, arm, cap)
    bits_within_lag(
        judge,
        rule,
        common,
        arm,
        lambda s: bool(s & STATE_PAUSED),
        "getState of the paused arm at rest",
        "bit 0x10 = 1",
    )
    _hold_still(judge, rule, common, arm, session_, "the paused arm")


def _queue(judge, rule: str, middle, joints, what: str) -> bool:
    """Queue a motion behind the one the arm holds (running or halted);
    False when the arm's queue had no room for it.

    FULL_MOTION_QUEUE_ERR is the spec's answer when no motion fits: an arm
    whose queue holds only the motion it runs (a depth of 1 that counts the
    running motion) has no room for a second one. The case then judges
    everything that needs no second motion (the halt, the bits, where the arm
    rests, what runs next) and says in a note what it left unjudged
    (MID.MOVE.3 and STATE.BUFFER judge the full queue itself); any other
    refusal fails the rule.
    """
    reply = middle.call("movePTPJointAbs", list(joints))
    if reply.code == FULL_MOTION_QUEUE_ERR:
        judge.notes.append(
            f"{rule}: {what}: the arm's motion queue is full with the motion it "
            f"holds ({describe_reply(reply)}); judged without a queued motion"
        )
        return False
    judge.expect_code(rule, reply, OK, what)
    return True


@pytest.mark.needs(*JOINT_MOTION)
@pytest.mark.rules("MID.FLOW.1", "MID.FLOW.2")
def test_motion_accepted_while_paused_waits_for_resume(
    arm, common, middle, judge, session_
):
    rule = "MID.FLOW.1"
    tol = _tol(session_)
    cap = _cap_speeds(judge, rule, middle, arm)
    start = arm.baseline.start_joint[: arm.axis_num]
    with Sampler.for_session(session_, cartesian=False) as sampler:
        halt = _start_and_halt(judge, rule, sampler, middle, arm, session_, "pause")
        target, reply = halt.target, halt.reply
        judge.expect_code(rule, reply, OK, "pause while moving")
        _paused_rest(judge, rule, sampler, arm, halt, session_)
        what = "movePTPJointAbs while paused (accepted and queued)"
        queued = _queue(judge, rule, middle, start, what)
        _hold_still(judge, rule, common, arm, session_, "the paused arm after a move")
        state = state_of(judge, rule, common)
        judge.check(
            rule,
            bool(state & STATE_PAUSED),
            "getState after a motion was sent while paused",
            "bit 0x10 = 1 (still paused)",
            f"0x{state:08x}",
        )
        resumed = middle.call("resume")
        judge.expect_code("MID.FLOW.2", resumed, OK, "resume")
        _rest(judge, "MID.FLOW.2", sampler, arm, resumed)
    trace = sampler.trace
    after = Trace(joints=[s for s in trace.joints if s.t >= resumed.record.t_start])
    # Queued motions follow each other without a pause: the arm is at rest on
    # the first target for an instant only, so a sample may miss it by what
    # the capped speed covers in one sampling period.
    period_s = max(arm.timing.poll_interval_s, tol.link.sample_period_s) + tol.time_s
    visit_tol = tol.reached_rad + float(np.max(cap)) * period_s
    judge_arrival(
        judge,
        "MID.FLOW.2",
        arm,
        visits_in_order(
            after,
            [target, start] if queued else [target],
            visit_tol,
            "joints after resume: the halted motion's target"
            + (", then the queued one" if queued else ""),
        ),
    )
    bits_within_lag(
        judge,
        "MID.FLOW.2",
        common,
        arm,
        lambda s: not s & (STATE_PAUSED | STATE_MOVING),
        "getState after resume, once the queue has run",
        "bits 0x10 and 0x02 = 0",
    )


@pytest.mark.needs(AT_REST, NO_ALARM, SERVO_ON)
@pytest.mark.rules("MID.FLOW.1")
def test_pause_at_rest_is_ignored(arm, common, middle, judge, session_):
    rule = "MID.FLOW.1"
    before = state_of(judge, rule, common)
    judge.expect_code(rule, middle.call("pause"), IGNORED, "pause at rest")
    time.sleep(arm.timing.state_lag_s)
    state = state_of(judge, rule, common)
    _pause_bit_unchanged(judge, rule, state, before, "getState after pause at rest")
    _hold_still(judge, rule, common, arm, session_, "the arm after pause at rest")


@pytest.mark.needs(AT_REST, NO_ALARM)
@pytest.mark.rules("MID.FLOW.1", "MID.FLOW.3")
def test_pause_and_stop_with_servo_off_are_ignored(
    arm, common, middle, judge, session_
):
    judge.expect_code("MID.FLOW.1", common.call("servoOFF"), OK, "servoOFF")
    bits_within_lag(
        judge,
        "MID.FLOW.1",
        common,
        arm,
        lambda s: not s & STATE_SERVO,
        "getState after servoOFF",
        "bit 0x01 = 0",
    )
    before = state_of(judge, "MID.FLOW.1", common)
    judge.expect_code(
        "MID.FLOW.1", middle.call("pause"), IGNORED, "pause with the servo off"
    )
    time.sleep(arm.timing.state_lag_s)
    state = state_of(judge, "MID.FLOW.1", common)
    _pause_bit_unchanged(
        judge, "MID.FLOW.1", state, before, "getState after pause with the servo off"
    )
    before = state
    judge.expect_code(
        "MID.FLOW.3", middle.call("stop"), IGNORED, "stop with the servo off"
    )
    time.sleep(arm.timing.state_lag_s)
    state = state_of(judge, "MID.FLOW.3", common)
    judge.check(
        "MID.FLOW.3",
        state == before,
        "getState after stop with the servo off",
        f"unchanged: 0x{before:08x}",
        f"0x{state:08x}",
    )


@pytest.mark.needs(*JOINT_MOTION)
@pytest.mark.rules("MID.FLOW.1", "MID.FLOW.2")
def test_pause_when_paused_is_ignored(arm, common, middle, judge, session_):
    _full_only(session_, "pause_decelerates_to_rest_and_sets_bit")
    rule = "MID.FLOW.1"
    tol = _tol(session_)
    with Sampler.for_session(session_, cartesian=False) as sampler:
        halt = _start_and_halt(judge, rule, sampler, middle, arm, session_, "pause")
        target, reply = halt.target, halt.reply
        judge.expect_code(rule, reply, OK, "pause while moving")
        _paused_rest(judge, rule, sampler, arm, halt, session_)
        judge.expect_code(rule, middle.call("pause"), IGNORED, "pause when paused")
        _hold_still(judge, rule, common, arm, session_, "the arm paused twice")
        state = state_of(judge, rule, common)
        judge.check(
            rule,
            bool(state & STATE_PAUSED),
            "getState after a second pause",
            "bit 0x10 = 1 (still paused)",
            f"0x{state:08x}",
        )
        # One resume lifts the pause: a second pause does not stack.
        resumed = middle.call("resume")
        judge.expect_code("MID.FLOW.2", resumed, OK, "resume after two pauses")
        _rest(judge, "MID.FLOW.2", sampler, arm, resumed)
    judge_arrival(
        judge,
        "MID.FLOW.2",
        arm,
        reached_joint(
            sampler.trace, target, tol.reached_rad, "joints after one resume"
        ),
    )


@pytest.mark.needs(*JOINT_MOTION)
@pytest.mark.rules("MID.FLOW.1", "MID.FLOW.2", "MID.FLOW.3")
def test_flow_commands_ignored_during_alarm(arm, common, middle, judge, session_):
    try:
        attempt = arm.provoke_alarm()
    except ArmStateError as exc:  # e.g. the arm refuses the suite's small box
        attempt = AlarmAttempt("impossible", str(exc))
    operator = arm.emergency_stop is not None
    if attempt.outcome != "alarm" and operator:
        attempt = arm.press_emergency_stop()
    if attempt.outcome != "alarm":
        # The flow rules' other cases judge the rest of them. This part is
        # left out for want of an operator, or (with one) not judged: the
        # policy of need_alarm, for three rules.
        what = f"no alarm could be brought about ({attempt.outcome}: {attempt.detail})"
        for rule in ("MID.FLOW.1", "MID.FLOW.2", "MID.FLOW.3"):
            if operator:
                judge.record(rule, Verdict.ERROR, f"{rule}: {what}")
            else:
                judge.record(
                    rule,
                    Verdict.SKIPPED,
                    needs_option(
                        OPERATOR, f"{what}; a person may press the emergency stop"
                    ),
                )
        return
    joints = joints_of(judge, "MID.FLOW.1", common)
    for rule, op in (
        ("MID.FLOW.1", "pause"),
        ("MID.FLOW.2", "resume"),
        ("MID.FLOW.3", "stop"),
    ):
        before = state_of(judge, rule, common)
        judge.expect_code(rule, middle.call(op), IGNORED, f"{op} during an alarm")
        time.sleep(arm.timing.state_lag_s)
        state = state_of(judge, rule, common)
        if op == "pause":
            _pause_bit_unchanged(judge, rule, state, before, "getState after pause")
        else:
            judge.check(
                rule,
                state == before,
                f"getState after {op} during an alarm",
                f"unchanged: 0x{before:08x}",
                f"0x{state:08x}",
            )
        # The alarm still active, by its list (the bit is STATE.ALARM's).
        alarms = read(judge, rule, common, "getActiveAlarm")
        judge.check(
            rule,
            len(alarms) >= 1,
            f"getActiveAlarm after {op}",
            "the alarm still listed (the command was ignored)",
            "an empty list",
        )
    after = joints_of(judge, "MID.FLOW.3", common)
    judge.check(
        "MID.FLOW.3",
        max_abs_diff(after, joints) <= unmoved_rad(session_.profile.feedback_noise),
        "getFeedbackPosJoint after pause, resume and stop during the alarm",
        "nothing moved",
        f"moved by {max_abs_diff(after, joints):.3g}",
    )


# -- MID.FLOW.2: resume --------------------------------------------------------------


@pytest.mark.needs(*JOINT_MOTION)
@pytest.mark.rules("MID.FLOW.2")
def test_resume_continues_to_the_original_target(arm, common, middle, judge, session_):
    _full_only(session_, "motion_accepted_while_paused_waits_for_resume")
    rule = "MID.FLOW.2"
    tol = _tol(session_)
    cap = _cap_speeds(judge, rule, middle, arm)
    with Sampler.for_session(session_, cartesian=False) as sampler:
        halt = _start_and_halt(judge, rule, sampler, middle, arm, session_, "pause")
        target, reply = halt.target, halt.reply
        judge.expect_code(rule, reply, OK, "pause while moving")
        halted = _paused_rest(judge, rule, sampler, arm, halt, session_)
        # "Short of the target" below needs a pause that reached the arm
        # before it arrived (a stalled host once sent it 0.009 rad short).
        _halted_in_time(judge, rule, sampler.trace, reply, target, tol, arm, cap)
        resumed = middle.call("resume")
        judge.expect_code(rule, resumed, OK, "resume")
        bits_within_lag(
            judge,
            rule,
            common,
            arm,
            lambda s: not s & STATE_PAUSED,
            "getState after resume",
            "bit 0x10 = 0",
        )
        _rest(judge, rule, sampler, arm, resumed)
    if max_abs_diff(halted, target) <= tol.reached_rad:
        # Nothing was left to resume: the pause's own rule (MID.FLOW.1)
        # judges a pause that let the motion run on.
        judge.blocked(
            rule,
            "pause",
            "OK (0), yet the motion it should have halted ran on to its target "
            f"{halted.tolist()}",
        )
    judge_arrival(
        judge,
        rule,
        arm,
        reached_joint(
            sampler.trace,
            target,
            tol.reached_rad,
            "joints after resume: the halted motion's original target",
        ),
    )


@pytest.mark.needs(AT_REST, NO_ALARM)
@pytest.mark.rules("MID.FLOW.2")
def test_resume_when_not_paused_is_ignored(arm, common, middle, judge, session_):
    """A resume at rest needs nothing but rest: it is judged first, on an arm
    that cannot move too; the motion that the second resume meets needs the
    joint motion's preconditions from there on."""
    _full_only(session_, "flow_commands_ignored_during_alarm")
    rule = "MID.FLOW.2"
    tol = _tol(session_)
    before = state_of(judge, rule, common)
    judge.expect_code(rule, middle.call("resume"), IGNORED, "resume at rest")
    time.sleep(arm.timing.state_lag_s)
    state = state_of(judge, rule, common)
    judge.check(
        rule,
        state == before,
        "getState after resume at rest, not paused",
        f"unchanged: 0x{before:08x}",
        f"0x{state:08x}",
    )
    _hold_still(judge, rule, common, arm, session_, "the arm after resume at rest")
    arm.require(JOINT_MOTION)
    with Sampler.for_session(session_, cartesian=False) as sampler:
        halt = _start_and_halt(judge, rule, sampler, middle, arm, session_, "resume")
        target, reply = halt.target, halt.reply
        judge.expect_code(rule, reply, IGNORED, "resume while moving, not paused")
        _rest(judge, rule, sampler, arm, reply)
    judge.check(
        rule,
        not any(s.bits & STATE_PAUSED for s in sampler.trace.states),
        "getState during the motion",
        "bit 0x10 never set",
        "set",
    )
    judge_arrival(
        judge,
        rule,
        arm,
        reached_joint(
            sampler.trace, target, tol.reached_rad, "joints after an ignored resume"
        ),
    )


# -- MID.FLOW.3: stop ----------------------------------------------------------------


@pytest.mark.needs(*JOINT_MOTION)
@pytest.mark.rules("MID.FLOW.3")
def test_stop_discards_the_queue_and_the_next_motion_starts_there(
    arm, common, middle, judge, session_
):
    rule = "MID.FLOW.3"
    tol = _tol(session_)
    cap = _cap_speeds(judge, rule, middle, arm)
    start = arm.baseline.start_joint[: arm.axis_num]
    with Sampler.for_session(session_, cartesian=False) as sampler:
        halt = _start_and_halt(
            judge, rule, sampler, middle, arm, session_, "stop", queue=[start, start]
        )
        target, reply, queued = halt.target, halt.reply, halt.queued
        judge.expect_code(rule, reply, OK, f"stop while moving, {queued} queued")
        _rest(judge, rule, sampler, arm, reply)
    stopped = _check_halt_distance(
        judge, rule, sampler.trace, reply, cap, halt.accel_s, tol, arm
    )
    _never_reached(judge, rule, sampler.trace, reply, target, tol, arm, cap)
    # The two queued motions lead back to the start: an arm that ran them
    # after the stop rests there, its net travel from the stop point small.
    judge.check(
        rule,
        max_abs_diff(stopped, start) > tol.reached_rad,
        "where the stopped arm rested",
        f"away from the start {list(start)}: the queued motions back to it "
        "were discarded",
        f"at {stopped.tolist()}",
    )
    _bits_after_stop(judge, rule, common, arm, session_, "getState after stop, at rest")
    _hold_still(judge, rule, common, arm, session_, "the arm after stop (queue gone)")
    delta = [
        (s - q) * RELATIVE_BACK_FRACTION
        for s, q in zip(start, stopped.tolist(), strict=True)
    ]
    expected = [q + d for q, d in zip(stopped.tolist(), delta, strict=True)]
    with Sampler.for_session(session_, cartesian=False) as sampler:
        moved = middle.call("movePTPJointRel", delta)
        judge.expect_code(rule, moved, OK, f"movePTPJointRel({delta}) after stop")
        _rest(judge, rule, sampler, arm, moved)
    finding = reached_joint(
        sampler.trace,
        expected,
        tol.reached_rad,
        "a relative motion after stop: from where the arm stopped",
    )
    # The stop's defect shows as a start from a discarded motion's end (the
    # halted target, or the queued start); an end that is neither is the
    # relative motion's own (MID.PTP.J.3's to judge), no evidence here.
    discarded = [target, start]
    from_discarded = [
        reached_joint(
            sampler.trace,
            [r + d for r, d in zip(ref, delta, strict=True)],
            tol.reached_rad,
            "",
        ).ok
        for ref in discarded
    ]
    if not finding.ok and not finding.unjudged and not any(from_discarded):
        judge.blocked(
            rule,
            "movePTPJointRel",
            "OK (0), and it ended neither from where the arm stopped nor from "
            "a discarded motion's end",
            detail=finding.actual,
        )
    judge_finding(judge, rule, finding)


@pytest.mark.needs(*JOINT_MOTION)
@pytest.mark.rules("MID.FLOW.3")
def test_stop_while_paused_discards_and_lifts_the_pause(
    arm, common, middle, judge, session_
):
    _full_only(session_, "stop_discards_the_queue_and_the_next_motion_starts_there")
    rule = "MID.FLOW.3"
    tol = _tol(session_)
    start = arm.baseline.start_joint[: arm.axis_num]
    with Sampler.for_session(session_, cartesian=False) as sampler:
        halt = _start_and_halt(
            judge, rule, sampler, middle, arm, session_, "pause", queue=[start]
        )
        target, reply = halt.target, halt.reply
        judge.expect_code(rule, reply, OK, "pause while moving")
        halted = _paused_rest(judge, rule, sampler, arm, halt, session_)
    judge.expect_code(rule, middle.call("stop"), OK, "stop while paused")
    _bits_after_stop(
        judge, rule, common, arm, session_, "getState after stop while paused"
    )
    judge.expect_code(rule, middle.call("resume"), IGNORED, "resume after stop")
    _hold_still(judge, rule, common, arm, session_, "the arm after stop and resume")
    here = joints_of(judge, rule, common)[: arm.axis_num]
    judge.check(
        rule,
        max_abs_diff(here, halted.tolist()) <= tol.reached_rad,
        "the arm after stop while paused",
        "where the pause left it (nothing resumed, nothing queued ran)",
        f"at {here}, paused at {halted.tolist()}",
    )
    with Sampler.for_session(session_, cartesian=False) as sampler:
        moved = middle.call("movePTPJointAbs", target)
        judge.expect_code(rule, moved, OK, "movePTPJointAbs after stop")
        _rest(judge, rule, sampler, arm, moved)
    judge_arrival(
        judge,
        rule,
        arm,
        reached_joint(
            sampler.trace, target, tol.reached_rad, "a new motion after stop"
        ),
    )
