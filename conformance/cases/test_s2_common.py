"""Spec section 2: the Common interface (COMMON.*).

Every one of the 9 Common operations is called here. Rules that need an
alarm provoke one with a small Cartesian soft-limit box (see
``ArmState.provoke_alarm``); rules that need motion use small joint steps
inside the profile's envelope.
"""

from __future__ import annotations

import math
import time

import pytest
from hypothesis import given
from hypothesis import strategies as st

from conformance.cases._alarm import need_alarm
from conformance.cases._helpers import (
    STAND_IN_LIMIT_RAD,
    bits_within_lag,
    blocked_rest,
    joints_of,
    limit_seq,
    limits,
    max_abs_diff,
    motion_args,
    motion_kit,
    read,
    start_motion,
    state_of,
    still_running,
    wait_rest,
    watch_state,
)
from conformance.spec import strategies as gen
from conformance.spec.tolerances import unmoved_rad
from conformance.spec.verdicts import Verdict
from conformance.spec.vocabulary import (
    ALARM_CARTESIAN_SOFT_LIMIT,
    ALARM_EMERGENCY_STOP,
    ALARM_JOINT_SOFT_LIMIT,
    CIRCULAR_MOTION_OPERATIONS,
    DEFINED_ALARM_CODES,
    FIRST_VENDOR_ALARM_CODE,
    GRIPPER_OPERATIONS,
    NG,
    NG_BELOW_FOUR_AXES,
    NOT_IMPLEMENTED,
    NOT_SV_ON_ERR,
    OK,
    STATE_ALARM,
    STATE_MOVING,
    STATE_SERVO,
    STATUS_ERR,
    VALUE_ERR,
)
from conformance.suite.preconditions import (
    AT_REST,
    AXES,
    JOINT_MOTION,
    NO_ALARM,
    SERVO_ON,
    SETTINGS_IN_LIMITS,
    SETTINGS_ONLY,
)
from conformance.suite.results import OPERATOR, OptInMissing
from conformance.suite.sampling import require_trace, watch_motion

LIMIT_ROUNDTRIP_TOLERANCE = 1e-9  # a LimitSeq read back is the one set


# -- COMMON.INFO ---------------------------------------------------------------


@pytest.mark.rules("COMMON.INFO.1")
def test_manip_info_is_sound_and_constant(common, judge, session_):
    first = read(judge, "COMMON.INFO.1", common, "getManipInfo")
    fields = (
        first.manufactur,
        first.type,
        first.axisNum,
        first.cmdCycle,
        first.isGripper,
    )
    judge.check(
        "COMMON.INFO.1",
        int(first.axisNum) >= 1,
        "getManipInfo",
        "axisNum >= 1 (arm axes, gripper excluded)",
        f"axisNum {first.axisNum}",
    )
    judge.check(
        "COMMON.INFO.1",
        int(first.cmdCycle) >= 1,
        "getManipInfo",
        "cmdCycle >= 1 (ms)",
        f"cmdCycle {first.cmdCycle}",
    )
    judge.check(
        "COMMON.INFO.1",
        bool(str(first.manufactur).strip()) and bool(str(first.type).strip()),
        "getManipInfo",
        "manufactur and type non-empty",
        f"manufactur {first.manufactur!r}, type {first.type!r}",
    )
    start = session_.manip_info
    now = {
        "manufactur": str(first.manufactur),
        "type": str(first.type),
        "axisNum": int(first.axisNum),
        "cmdCycle": int(first.cmdCycle),
        "isGripper": bool(first.isGripper),
    }
    judge.check(
        "COMMON.INFO.1",
        now == start,
        "getManipInfo now and at the start of the run",
        f"unchanged: {start}",
        f"{now}",
    )
    for _ in range(3):
        again = read(judge, "COMMON.INFO.1", common, "getManipInfo")
        same = (
            again.manufactur,
            again.type,
            again.axisNum,
            again.cmdCycle,
            again.isGripper,
        )
        judge.check(
            "COMMON.INFO.1",
            same == fields,
            "getManipInfo read again",
            f"unchanged: {fields}",
            f"{same}",
        )


# -- COMMON.FB -----------------------------------------------------------------


@pytest.mark.needs(AXES)
@pytest.mark.rules("COMMON.FB.1")
def test_feedback_has_one_finite_value_per_axis(arm, common, judge, manip_info):
    values = joints_of(judge, "COMMON.FB.1", common)
    expected = manip_info["axisNum"] + (1 if manip_info["isGripper"] else 0)
    judge.check(
        "COMMON.FB.1",
        len(values) == expected,
        "getFeedbackPosJoint",
        f"{expected} values (axisNum {manip_info['axisNum']}"
        + (" + the gripper axis)" if manip_info["isGripper"] else ", no gripper)"),
        f"{len(values)} values",
    )
    bad = [i + 1 for i, v in enumerate(values) if not math.isfinite(v)]
    judge.check(
        "COMMON.FB.1",
        not bad,
        "getFeedbackPosJoint",
        "finite values",
        f"non-finite at axes {bad}: {values}",
    )


@pytest.mark.needs(AT_REST)
@pytest.mark.rules("COMMON.FB.2")
def test_feedback_at_rest_is_steady(arm, common, judge, session_):
    noise = session_.profile.feedback_noise
    # The reset found the arm at rest (by the joints where getState does not
    # answer); the bit agrees where it can be read.
    reply = common.call("getState")
    if reply.code == OK:
        state = int(reply.value)
        judge.check(
            "COMMON.FB.2",
            not state & STATE_MOVING,
            "getState after the reset",
            "the arm at rest (bit 0x02 = 0)",
            f"state 0x{state:08x}",
        )
    reads = [joints_of(judge, "COMMON.FB.2", common) for _ in range(10)]
    spread = max(max_abs_diff(reads[0], r) for r in reads[1:])
    judge.check(
        "COMMON.FB.2",
        spread <= noise,
        "10 reads of getFeedbackPosJoint at rest",
        f"agree within the noise {noise:g} (rad or m)",
        f"they differ by up to {spread:.3g}",
    )


@pytest.mark.needs(*JOINT_MOTION)
@pytest.mark.rules("COMMON.FB.3")
def test_feedback_stays_inside_soft_limits(arm, common, middle, judge, session_):
    box = limits(read(judge, "COMMON.FB.3", common, "getSoftLimitJoint"))
    tolerance = max(session_.profile.feedback_noise, 1e-6)
    target = arm.step_target(
        session_.profile.envelope.max_step_rad,
        envelope_box=session_.profile.envelope.joint_box,
    )
    # Sampled until the arm rests, by the bit and the joints.
    reply, trace = watch_motion(
        session_, lambda: middle.call("movePTPJointAbs", target), cartesian=False
    )
    judge.expect_code("COMMON.FB.3", reply, OK, "movePTPJointAbs inside the limits")
    require_trace(judge, "COMMON.FB.3", trace)
    samples = [list(s.q) for s in trace.joints]
    for sample in samples:
        outside = [
            (i + 1, v)
            for i, (v, (lo, hi)) in enumerate(zip(sample, box, strict=False))
            if v < lo - tolerance or v > hi + tolerance
        ]
        judge.check(
            "COMMON.FB.3",
            not outside,
            f"getFeedbackPosJoint during a motion to {target}",
            f"inside the joint soft limits {box}",
            f"axis, value outside: {outside}",
        )


# -- COMMON.LIMIT --------------------------------------------------------------


@pytest.mark.needs(AXES)
@pytest.mark.rules("COMMON.LIMIT.1")
def test_soft_limits_one_range_per_axis(arm, common, judge, manip_info):
    values = limits(read(judge, "COMMON.LIMIT.1", common, "getSoftLimitJoint"))
    judge.check(
        "COMMON.LIMIT.1",
        len(values) == manip_info["axisNum"],
        "getSoftLimitJoint",
        f"{manip_info['axisNum']} ranges, one per arm axis (gripper excluded)",
        f"{len(values)} ranges",
    )
    bad = [(i + 1, lo, hi) for i, (lo, hi) in enumerate(values) if not lo <= hi]
    judge.check(
        "COMMON.LIMIT.1",
        not bad,
        "getSoftLimitJoint",
        "lower <= upper on every axis",
        f"axis, lower, upper: {bad}",
    )


def _valid_limits(arm):
    """Sub-ranges of the limits read at the start that keep the arm inside."""
    base = arm.baseline
    return gen.valid_limit_seq(
        base.soft_limit_joint, containing=base.start_joint[: arm.axis_num]
    )


@pytest.mark.needs(*SETTINGS_IN_LIMITS)
@pytest.mark.rules("COMMON.LIMIT.2")
@given(data=st.data())
def test_set_soft_limits_read_back(arm, common, judge, jara, data):
    arm.reset()
    wanted = data.draw(_valid_limits(arm), label="LimitSeq")
    reply = common.call("setSoftLimitJoint", limit_seq(jara, wanted))
    judge.expect_code("COMMON.LIMIT.2", reply, OK, f"setSoftLimitJoint({wanted})")
    got = limits(read(judge, "COMMON.LIMIT.2", common, "getSoftLimitJoint"))
    judge.check(
        "COMMON.LIMIT.2",
        len(got) == len(wanted)
        and max_abs_diff(sum(got, ()), sum(wanted, ())) <= LIMIT_ROUNDTRIP_TOLERANCE,
        "getSoftLimitJoint after an OK setSoftLimitJoint",
        f"the set value {wanted}",
        f"{got}",
    )


@pytest.mark.needs(*SETTINGS_ONLY, AXES)
@pytest.mark.rules("COMMON.LIMIT.3", "RET.2")
@given(data=st.data())
def test_invalid_soft_limits_are_refused(arm, common, judge, jara, data):
    """The refusal needs only the axis count: where the arm's limits cannot be
    read, the invalid ranges are drawn around STAND_IN_LIMIT_RAD (invalid
    whatever the arm's limits are), and what a refusal kept (RET.2) is
    blocked by the getter instead of judged."""
    arm.reset()
    known = arm.baseline.soft_limit_joint or [STAND_IN_LIMIT_RAD] * arm.axis_num
    before_reply = common.call("getSoftLimitJoint")
    bad = data.draw(gen.invalid_limit_seq(known), label="bad")
    reply = common.call("setSoftLimitJoint", limit_seq(jara, bad.value))
    judge.expect_code(
        "COMMON.LIMIT.3", reply, VALUE_ERR, f"setSoftLimitJoint with {bad.reason}"
    )
    judge.passed("COMMON.LIMIT.3")
    before = limits(judge.value("RET.2", before_reply, "getSoftLimitJoint"))
    after = limits(read(judge, "RET.2", common, "getSoftLimitJoint"))
    judge.check(
        "RET.2",
        after == before,
        f"getSoftLimitJoint after a refused setSoftLimitJoint ({bad.reason})",
        f"the old limits {before}",
        f"{after}",
    )


@pytest.mark.needs(*JOINT_MOTION)
@pytest.mark.rules("COMMON.LIMIT.4")
def test_motion_never_leaves_the_soft_limits(
    arm, common, middle, judge, jara, session_
):
    """Narrow one axis's limits, then command past them (inside the envelope)."""
    rule = "COMMON.LIMIT.4"
    step = session_.profile.envelope.max_step_rad
    far = arm.step_target(
        step, axes=[0], envelope_box=session_.profile.envelope.joint_box
    )
    start = arm.baseline.start_joint[: arm.axis_num]
    box = list(arm.baseline.soft_limit_joint)
    # Limits half-way to the far target: the target lies beyond them.
    edge = start[0] + (far[0] - start[0]) / 2
    lo, hi = box[0]
    box[0] = (lo, edge) if far[0] > start[0] else (edge, hi)
    reply = common.call("setSoftLimitJoint", limit_seq(jara, box))
    judge.expect_code(rule, reply, OK, f"setSoftLimitJoint({box})")
    # Where the arm stands now (the start pose, within what the reset calls
    # reached): a refused motion must leave it there.
    before = joints_of(judge, rule, common)[: arm.axis_num]
    move = middle.call("movePTPJointAbs", far)
    if move.code == VALUE_ERR:
        moved = joints_of(judge, rule, common)[: arm.axis_num]
        judge.check(
            rule,
            max_abs_diff(moved, before) <= unmoved_rad(session_.profile.feedback_noise),
            f"movePTPJointAbs({far}) refused with VALUE_ERR",
            "nothing moved",
            f"joints {moved}, before the command {before}",
        )
        return
    judge.expect_code(
        rule, move, (OK, VALUE_ERR), f"movePTPJointAbs({far}) past {box[0]}"
    )
    worst_excess = 0.0
    limit = time.monotonic() + arm.timing.settle_s
    while time.monotonic() < limit:
        q = joints_of(judge, rule, common)
        excess = max(box[0][0] - q[0], q[0] - box[0][1], 0.0)
        worst_excess = max(worst_excess, excess)
        if not state_of(judge, rule, common) & STATE_MOVING:
            break
        time.sleep(arm.timing.poll_interval_s)
    tolerance = max(session_.profile.feedback_noise, 1e-4)
    judge.check(
        rule,
        worst_excess <= tolerance,
        f"J1 during movePTPJointAbs({far}) with J1 limited to {box[0]}",
        f"J1 never past the limit by more than {tolerance:g}",
        f"J1 went {worst_excess:.4g} past it",
    )
    alarms = read(judge, rule, common, "getActiveAlarm")
    codes = [int(a.code) for a in alarms]
    judge.check(
        rule,
        ALARM_JOINT_SOFT_LIMIT in codes,
        "getActiveAlarm after an accepted motion past the joint soft limit",
        "alarm 0x00000004 (the arm stopped at the limit)",
        f"alarms {[hex(c) for c in codes]}",
    )


@pytest.mark.needs(*JOINT_MOTION)
@pytest.mark.rules("COMMON.LIMIT.5")
def test_soft_limits_refused_while_moving(arm, common, middle, judge, jara, session_):
    rule = "COMMON.LIMIT.5"
    before = limits(read(judge, rule, common, "getSoftLimitJoint"))
    target = start_motion(arm, common, middle, judge, rule, session_)
    reply = common.call("setSoftLimitJoint", limit_seq(jara, before))
    still = still_running(judge, rule, common, arm, target, session_)
    if reply.code == OK and not still:
        judge.not_applicable(rule, "the motion ended while the call was made")
    judge.lenient(
        rule,
        reply.code == STATUS_ERR,
        reply.code == NG,
        "setSoftLimitJoint while moving (bit 0x02 = 1)",
        "STATUS_ERR (-2)",
        f"code {reply.code} {reply.comment!r}",
        "NG for a refusal while moving",
    )
    wait_rest(common, rule, arm)
    after = limits(read(judge, rule, common, "getSoftLimitJoint"))
    judge.check(
        rule,
        after == before,
        "getSoftLimitJoint after the refusal",
        f"the old limits {before}",
        f"{after}",
    )


@pytest.mark.needs(*JOINT_MOTION)
# Before every other case that provokes an alarm: an arm whose clearAlarms
# clears nothing fails COMMON.ALARM.1 here, where it is judged, before the
# alarm a case left behind blocks the known-state reset of the rest.
@pytest.mark.rules("COMMON.ALARM.1", "STATE.ALARM")
def test_clear_alarms_clears(arm, common, judge, session_):
    judge.expect_code(
        "COMMON.ALARM.1", common.call("clearAlarms"), OK, "clearAlarms with no alarm"
    )
    need_alarm(arm, judge, "COMMON.ALARM.1", session_)
    if arm.stop_pressed:
        # The alarm is the emergency stop's: its cause passes on release.
        arm.release_emergency_stop()
        cleared = _clear_once_released(arm, common)
        what = "clearAlarms once the emergency stop is released"
    else:
        cleared = common.call("clearAlarms")
        what = "clearAlarms after a soft-limit alarm (its cause has passed)"
    judge.expect_code("COMMON.ALARM.1", cleared, OK, what)
    alarms = read(judge, "COMMON.ALARM.1", common, "getActiveAlarm")
    judge.check(
        "COMMON.ALARM.1",
        len(alarms) == 0,
        "getActiveAlarm after clearAlarms",
        "an empty list",
        f"{len(alarms)} alarms",
    )
    bits_within_lag(
        judge,
        "STATE.ALARM",
        common,
        arm,
        lambda s: not s & STATE_ALARM,
        "getState after clearAlarms, within the state lag",
        "bit 0x04 = 0",
    )


@pytest.mark.needs(*JOINT_MOTION)
@pytest.mark.rules("COMMON.LIMIT.5")
def test_soft_limits_refused_during_alarm(arm, common, judge, jara, session_):
    rule = "COMMON.LIMIT.5"
    before = limits(read(judge, rule, common, "getSoftLimitJoint"))
    need_alarm(arm, judge, rule, session_)
    narrower = [(lo + (hi - lo) * 0.01, hi - (hi - lo) * 0.01) for lo, hi in before]
    reply = common.call("setSoftLimitJoint", limit_seq(jara, narrower))
    judge.lenient(
        rule,
        reply.code == STATUS_ERR,
        reply.code == NG,
        "setSoftLimitJoint while an alarm is active",
        "STATUS_ERR (-2)",
        f"code {reply.code} {reply.comment!r}",
        "NG for a refusal during an alarm",
    )
    after = limits(read(judge, rule, common, "getSoftLimitJoint"))
    judge.check(
        rule,
        after == before,
        "getSoftLimitJoint after the refusal",
        f"the old limits {before}",
        f"{after}",
    )


# -- COMMON.SERVO --------------------------------------------------------------


@pytest.mark.needs(AT_REST, NO_ALARM)
@pytest.mark.rules("COMMON.SERVO.2", "STATE.SERVO")
def test_servo_on_sets_bit_and_is_idempotent(arm, common, judge):
    judge.expect_code("COMMON.SERVO.2", common.call("servoOFF"), OK, "servoOFF")
    # Let the off show first (within the state lag), so that the servo bit
    # judged below is the servoON's and not a lagging one from before.
    watch_state(
        common,
        "STATE.SERVO",
        lambda s: not s & STATE_SERVO,
        arm.timing.state_lag_s,
        arm.timing.poll_interval_s,
        judge=judge,
    )
    judge.expect_code("COMMON.SERVO.2", common.call("servoON"), OK, "servoON")
    state, seen = watch_state(
        common,
        "STATE.SERVO",
        lambda s: bool(s & STATE_SERVO),
        arm.timing.settle_s,
        arm.timing.poll_interval_s,
        judge=judge,
    )
    judge.check(
        "COMMON.SERVO.2",
        state is not None,
        "getState after servoON",
        "bit 0x01 = 1",
        f"states seen {[hex(s) for s in seen[-3:]]}",
    )
    judge.expect_code(
        "COMMON.SERVO.2", common.call("servoON"), OK, "servoON on a servo that is on"
    )
    bits_within_lag(
        judge,
        "STATE.SERVO",
        common,
        arm,
        lambda s: bool(s & STATE_SERVO),
        "getState after a second servoON, within the state lag",
        "bit 0x01 = 1",
    )


@pytest.mark.needs(AT_REST, NO_ALARM, SERVO_ON)
@pytest.mark.rules("COMMON.SERVO.1", "STATE.SERVO")
def test_servo_off_clears_bit(arm, common, judge):
    judge.expect_code("COMMON.SERVO.1", common.call("servoOFF"), OK, "servoOFF")
    state, seen = watch_state(
        common,
        "COMMON.SERVO.1",
        lambda s: not s & STATE_SERVO,
        arm.timing.settle_s,
        arm.timing.poll_interval_s,
        judge=judge,
    )
    judge.check(
        "COMMON.SERVO.1",
        state is not None,
        "getState after servoOFF",
        "bit 0x01 = 0",
        f"states seen {[hex(s) for s in seen[-3:]]}",
    )
    later = state_of(judge, "STATE.SERVO", common)
    judge.check(
        "STATE.SERVO",
        not later & STATE_SERVO,
        "getState again with the servo off",
        "bit 0x01 = 0",
        f"state 0x{later:08x}",
    )


@pytest.mark.needs(*JOINT_MOTION)
@pytest.mark.rules("COMMON.SERVO.1")
@pytest.mark.invalid_motion("servoOFF while the arm moves")
def test_servo_off_stops_motion(arm, common, middle, judge, session_):
    rule = "COMMON.SERVO.1"
    target = start_motion(arm, common, middle, judge, rule, session_)
    judge.expect_code(rule, common.call("servoOFF"), OK, "servoOFF while moving")
    stopped = wait_rest(common, rule, arm)
    judge.check(
        rule,
        stopped is not None,
        "getState after servoOFF while moving",
        "bit 0x02 = 0 (motion stopped)",
        "still moving",
    )
    at_stop = joints_of(judge, rule, common)
    time.sleep(arm.timing.state_lag_s)
    later = joints_of(judge, rule, common)
    judge.check(
        rule,
        max_abs_diff(at_stop, later) <= max(session_.profile.feedback_noise, 1e-6),
        "getFeedbackPosJoint after the servo went off",
        "the arm stays where it stopped",
        f"moved by {max_abs_diff(at_stop, later):.3g} after stopping",
    )
    judge.check(
        rule,
        max_abs_diff(later[: arm.axis_num], target) > 1e-6,
        "where the arm stopped",
        "short of the target (the motion was stopped)",
        "it reached the target anyway",
    )


@pytest.mark.needs(*JOINT_MOTION)
@pytest.mark.rules("COMMON.SERVO.3")
def test_motions_refused_with_servo_off(
    arm, common, middle, judge, jara, session_, manip_info
):
    rule = "COMMON.SERVO.3"
    axis_num = manip_info["axisNum"]
    joints = joints_of(judge, rule, common)
    kit = motion_kit(arm, middle)
    pose = kit.pose
    judge.expect_code(rule, common.call("servoOFF"), OK, "servoOFF")
    # Wait for the bit (no judge: where getState gives no state, the settle
    # time is waited out; the replies below are the rule's evidence).
    watch_state(
        common,
        rule,
        lambda s: not s & STATE_SERVO,
        arm.timing.settle_s,
        arm.timing.poll_interval_s,
    )
    for op in kit.operations:
        allowed = {NOT_SV_ON_ERR}
        if (
            op in NG_BELOW_FOUR_AXES
            and axis_num <= 3
            or op in CIRCULAR_MOTION_OPERATIONS
            and axis_num == 1
        ):
            allowed.add(NG)  # spec 3.2: this arm cannot do that kind of motion
        if op in GRIPPER_OPERATIONS and not manip_info["isGripper"]:
            allowed.add(NOT_IMPLEMENTED)
        reply = middle.call(op, *motion_args(op, jara, joints, pose, axis_num))
        judge.expect_code(rule, reply, allowed, f"{op} with the servo off")
    after = joints_of(judge, rule, common)
    judge.check(
        rule,
        max_abs_diff(after, joints) <= unmoved_rad(session_.profile.feedback_noise),
        "getFeedbackPosJoint after the refused motions",
        "nothing moved",
        f"moved by {max_abs_diff(after, joints):.3g}",
    )
    blocked_rest(rule, kit)


# -- COMMON.ALARM --------------------------------------------------------------


def _check_alarm_list(judge, rule_id: str, jara, alarms) -> None:
    for alarm in alarms:
        code = int(alarm.code)
        judge.check(
            rule_id,
            code in DEFINED_ALARM_CODES or code >= FIRST_VENDOR_ALARM_CODE,
            "getActiveAlarm",
            "codes of spec 1.3 (0x1-0x5, or maker codes from 0x400)",
            f"code 0x{code:08x}, reserved for the system",
        )
        judge.check(
            rule_id,
            alarm.type in (jara.FAULT, jara.WARNING, jara.UNKNOWN),
            "getActiveAlarm",
            "type FAULT, WARNING or UNKNOWN",
            f"type {alarm.type!r}",
        )


@pytest.mark.needs(AT_REST, NO_ALARM)
@pytest.mark.rules("COMMON.ALARM.2", "STATE.ALARM")
def test_no_alarm_empty_list_bit_clear(arm, common, judge):
    alarms = read(judge, "COMMON.ALARM.2", common, "getActiveAlarm")
    state = state_of(judge, "STATE.ALARM", common)
    judge.check(
        "COMMON.ALARM.2",
        len(alarms) == 0,
        "getActiveAlarm after clearAlarms",
        "an empty list",
        f"{len(alarms)} alarms: {list(alarms)}",
    )
    judge.check(
        "STATE.ALARM",
        not state & STATE_ALARM,
        "getState with no alarm",
        "bit 0x04 = 0",
        f"state 0x{state:08x}",
    )


@pytest.mark.needs(*JOINT_MOTION)
@pytest.mark.rules("COMMON.ALARM.2", "STATE.ALARM")
def test_alarm_listed_and_bit_set(arm, common, judge, jara, session_):
    need_alarm(arm, judge, "COMMON.ALARM.2", session_)
    alarms = read(judge, "COMMON.ALARM.2", common, "getActiveAlarm")
    state = state_of(judge, "STATE.ALARM", common)
    judge.check(
        "COMMON.ALARM.2",
        len(alarms) >= 1,
        "getActiveAlarm with an alarm brought about",
        "at least one alarm",
        "an empty list",
    )
    _check_alarm_list(judge, "COMMON.ALARM.2", jara, alarms)
    codes = [int(a.code) for a in alarms]
    # The alarm the suite brought about: the emergency stop's where it was
    # pressed, else the Cartesian soft limit's.
    code, how = (
        (ALARM_EMERGENCY_STOP, "the emergency stop was pressed")
        if arm.stop_pressed
        else (ALARM_CARTESIAN_SOFT_LIMIT, "the arm stopped at its Cartesian soft limit")
    )
    judge.check(
        "COMMON.ALARM.2",
        code in codes,
        f"getActiveAlarm after {how}",
        f"alarm 0x{code:08x} listed",
        f"codes {[hex(c) for c in codes]}",
    )
    if not state & STATE_ALARM:
        # The list is right (the suite raised that alarm); it must also agree
        # with the bit, which both rules say: each fails, the bit first.
        judge.record(
            "COMMON.ALARM.2",
            Verdict.FAIL,
            f"COMMON.ALARM.2: getActiveAlarm listed {len(alarms)} alarm(s) while "
            f"getState read 0x{state:08x}: the list is empty exactly when bit "
            "0x04 is 0",
        )
    judge.check(
        "STATE.ALARM",
        bool(state & STATE_ALARM),
        "getState with an alarm listed",
        "bit 0x04 = 1",
        f"state 0x{state:08x}",
    )


def _clear_once_released(arm, common):
    """clearAlarms after the person said the stop is released.

    The controller sees the release when it next reads the stop, within the
    settle time: until then the cause persists and clearAlarms may answer
    STATUS_ERR, which changes nothing (RET.2), so it is asked again each poll
    interval. The first other answer, or the last STATUS_ERR, is judged.
    """
    limit = time.monotonic() + arm.timing.settle_s
    while True:
        reply = common.call("clearAlarms")
        if reply.code != STATUS_ERR or time.monotonic() > limit:
            return reply
        time.sleep(arm.timing.poll_interval_s)


@pytest.mark.needs(*JOINT_MOTION)
@pytest.mark.rules("COMMON.ALARM.1", "STATE.ALARM")
def test_persisting_alarm_stays_until_released(arm, common, judge, session_):
    """A cause that persists (an e-stop held pressed) keeps its alarm.

    The stop is pressed by the person at the arm (--operator) or, against the
    bundled reference, by the run itself (its simulated stop); without either
    the case is left out, and COMMON.ALARM.1 with it (skipped, "needs
    --operator")."""
    rule = "COMMON.ALARM.1"
    if arm.emergency_stop is None:
        raise OptInMissing(
            rule, OPERATOR, "a person must hold the arm's emergency stop pressed"
        )
    attempt = arm.press_emergency_stop()
    if attempt.outcome != "alarm":
        judge.not_applicable(rule, f"no alarm: {attempt.detail}")
    reply = common.call("clearAlarms")
    judge.expect_code(rule, reply, (OK, STATUS_ERR), "clearAlarms with the stop held")
    alarms = read(judge, rule, common, "getActiveAlarm")
    state = state_of(judge, "STATE.ALARM", common)
    judge.check(
        rule,
        len(alarms) >= 1,
        "getActiveAlarm while the stop is held",
        "the alarm stays (its cause persists)",
        "an empty list",
    )
    judge.check(
        "STATE.ALARM",
        bool(state & STATE_ALARM),
        "getState while the stop is held",
        "bit 0x04 = 1",
        f"state 0x{state:08x}",
    )
    arm.release_emergency_stop()
    judge.expect_code(
        rule,
        _clear_once_released(arm, common),
        OK,
        "clearAlarms once the stop is released",
    )
    alarms = read(judge, rule, common, "getActiveAlarm")
    judge.check(
        rule,
        len(alarms) == 0,
        "getActiveAlarm after release and clearAlarms",
        "an empty list",
        f"{len(alarms)} alarms",
    )


# The Common getters COMMON.ALARM.3 asks during an alarm.
_GETTERS_DURING_ALARM = (
    "getState",
    "getActiveAlarm",
    "getFeedbackPosJoint",
    "getManipInfo",
    "getSoftLimitJoint",
)


@pytest.mark.needs(*JOINT_MOTION)
@pytest.mark.rules("COMMON.ALARM.3")
def test_alarm_refuses_motion_and_servo_on(
    arm, common, middle, judge, jara, session_, manip_info
):
    rule = "COMMON.ALARM.3"
    # The getters must go on answering during an alarm: those that answer OK
    # without one (a getter that never does is its own rule's to judge).
    getters = [
        (client, op)
        for client, op in (
            *((common, op) for op in _GETTERS_DURING_ALARM),
            (middle, "getFeedbackPosCartesian"),
        )
        if client.call(op).code == OK
    ]
    need_alarm(arm, judge, rule, session_)
    axis_num = manip_info["axisNum"]
    joints = joints_of(judge, rule, common)
    target = arm.step_target(
        session_.profile.envelope.max_step_rad / 2,
        envelope_box=session_.profile.envelope.joint_box,
        start=joints[:axis_num],
    )
    reply = middle.call("movePTPJointAbs", target)
    judge.lenient(
        rule,
        reply.code == STATUS_ERR,
        reply.code == NG,
        "movePTPJointAbs with an alarm active",
        "STATUS_ERR (-2)",
        f"code {reply.code} {reply.comment!r}",
        "NG during an alarm",
    )
    reply = common.call("servoON")
    judge.lenient(
        rule,
        reply.code == STATUS_ERR,
        reply.code == NG,
        "servoON with an alarm active",
        "STATUS_ERR (-2)",
        f"code {reply.code} {reply.comment!r}",
        "NG during an alarm",
    )
    time.sleep(arm.timing.state_lag_s)
    after = joints_of(judge, rule, common)
    judge.check(
        rule,
        max_abs_diff(after, joints) <= unmoved_rad(session_.profile.feedback_noise),
        "getFeedbackPosJoint after the refused motion",
        "nothing moved",
        f"moved by {max_abs_diff(after, joints):.3g}",
    )
    for client, op in getters:
        judge.expect_code(rule, client.call(op), OK, f"{op} during an alarm")
    judge.expect_code(
        rule,
        common.call("clearAlarms"),
        (OK, STATUS_ERR),
        "clearAlarms during an alarm",
    )
