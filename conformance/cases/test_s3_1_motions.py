"""Spec 3.1: motions (MID.PTP.*, MID.LIN.*, MID.CIRC.*, MID.HOME.3, MID.GRIP.1,
MID.MOVE.*), and MID.FB.1 of 3.4.

Every motion is judged from samples of the arm while it moves
(``conformance.suite.sampling``, checked by ``conformance.suite.motion_checks``),
never from its replies alone. Cartesian targets are *taught*
(``conformance.cases._cartesian``): the arm is sent by a small joint step
inside the envelope, its Cartesian feedback there is read, and it comes back;
the pose read is then a target the arm can reach by construction, whatever
its kinematics (with ``--urdf`` too: no guessed pose is ever sent). Motions
are small (a few hundredths of a radian or metre) so the whole section takes
seconds.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from conformance.cases._alarm import need_alarm, no_alarm
from conformance.cases._cartesian import (
    arc_findings,
    axis_sets,
    car_pos,
    cartesian_or_na,
    current_pose,
    judge_arc,
    judge_relative,
    refused_as_unreachable,
    relative_delta,
    send_arc,
    teach,
    unreachable_na,
)
from conformance.cases._helpers import (
    blocked_rest,
    joints_of,
    max_abs_diff,
    motion_args,
    motion_kit,
    read,
    still_cartesian_args,
    wait_rest,
    watch_state,
)
from conformance.cases._motion import (
    judge_arrival,
    start_joints,
    step,
    task_of,
    tolerances,
)
from conformance.link.urdf_model import UrdfError, UrdfModel
from conformance.spec.profile import DEFAULT_FEEDBACK_NOISE_RAD
from conformance.spec.tolerances import ORTHONORMAL_TOLERANCE, unmoved_rad
from conformance.spec.verdicts import Verdict
from conformance.spec.vocabulary import (
    CIRCULAR_MOTION_OPERATIONS,
    FULL_MOTION_QUEUE_ERR,
    GRIPPER_OPERATIONS,
    NG,
    NG_BELOW_FOUR_AXES,
    NOT_IMPLEMENTED,
    NOT_SV_ON_ERR,
    OK,
    RETURN_CODES,
    STATE_SERVO,
    STATUS_ERR,
    VALUE_ERR,
    VENDOR_CODE_MAX,
)
from conformance.suite.alarm_provoking import AlarmAttempt
from conformance.suite.arm_state import ArmStateError
from conformance.suite.checks import Blocked, describe_reply
from conformance.suite.estimators import fastest_ptp_duration_s, motion_window
from conformance.suite.geometry import rotation_angle
from conformance.suite.motion_checks import (
    judge_finding,
    moving_bit_over_motion,
    reached_joint,
    reached_pose,
    stayed_in_box,
    straight_line,
    synchronised,
    visits_in_order,
)
from conformance.suite.preconditions import AT_REST, AXES, JOINT_MOTION, SETTINGS
from conformance.suite.sampling import require_trace, watch_motion

# The linear cases' step, in _motion.MOTION_STEP_RAD (bounded by the envelope's step).
LINE_STEP_FACTOR = 4.0
# MID.MOVE.8 sends a motion that would last at least this long (s) and stops
# it once the reply is in; the reply must come back within this fraction of
# the motion's duration.
LONG_MOTION_S = 1.0
ACK_FRACTION_OF_MOTION = 0.25
# Gripper ratios (percent) whose feedback must rise with the ratio.
GRIPPER_RATIOS = (0, 35, 70, 100)
GRIPPER_RATIOS_QUICK = (0, 100)
# The fraction of the way along a line at which the Cartesian box is cut.
BOX_CUT_FRACTION = 0.5


# -- MID.PTP.J ------------------------------------------------------------------


@pytest.mark.needs(*JOINT_MOTION)
@pytest.mark.rules("MID.PTP.J.1", "MID.PTP.J.2", "MID.MOVE.4")
def test_ptp_joint_abs(arm, common, middle, judge, session_):
    tol = tolerances(session_)
    start = start_joints(arm)
    target = step(arm, session_)
    reply, trace = watch_motion(
        session_, lambda: middle.call("movePTPJointAbs", target)
    )
    judge.expect_code("MID.PTP.J.1", reply, OK, f"movePTPJointAbs({target})")
    require_trace(judge, "MID.PTP.J.1", trace)
    # Where it ends first: an arm that misses its target fails MID.PTP.J.2,
    # not only the synchronisation judged against that target.
    judge_finding(
        judge,
        "MID.PTP.J.2",
        reached_joint(trace, target, tol.reached_rad, "final joint feedback"),
    )
    judge_finding(
        judge,
        "MID.PTP.J.1",
        synchronised(trace, start, target, tol, "joint samples of the PTP motion"),
    )
    judge_finding(
        judge,
        "MID.MOVE.4",
        moving_bit(trace, arm, tol, "getState sampled over the motion"),
    )
    _note_duration(judge, "MID.PTP.J.1", arm, trace, tol, start, target, session_)


@pytest.mark.needs(*JOINT_MOTION)
@pytest.mark.rules("MID.PTP.J.2")
@pytest.mark.invalid_motion("joint targets of the wrong length, NaN and inf")
def test_invalid_joint_target_is_refused(arm, common, middle, judge, session_):
    """Length != axisNum, NaN or inf: VALUE_ERR, and nothing moves."""
    rule = "MID.PTP.J.2"
    start = start_joints(arm)
    bad = {
        "one value short": start[:-1],
        "one value too many": start + [start[-1]],
        "NaN on the last axis": start[:-1] + [float("nan")],
        "inf on the first axis": [float("inf")] + start[1:],
    }
    before = joints_of(judge, rule, common)
    for what, target in bad.items():
        reply = middle.call("movePTPJointAbs", target)
        judge.expect_code(rule, reply, VALUE_ERR, f"movePTPJointAbs ({what})")
    time.sleep(arm.timing.state_lag_s)
    after = joints_of(judge, rule, common)
    judge.check(
        rule,
        max_abs_diff(before, after) <= max(session_.profile.feedback_noise, 1e-6),
        "getFeedbackPosJoint after the refused targets",
        "no motion",
        f"moved by {max_abs_diff(before, after):.3g}",
    )


def moving_bit(trace, arm, tol, what):
    return moving_bit_over_motion(trace, arm.axis_num, tol, what)


def _note_duration(judge, rule, arm, trace, tol, start, target, session_) -> None:
    speeds = arm.baseline.max_speed_joint
    accel = arm.baseline.min_accel_time_joint
    window = motion_window(trace, arm.axis_num, tol.departure)
    if speeds is None or accel is None:
        judge.passed(rule, f"took {window.duration_s:.3f} s")
        return
    ratio = session_.profile.envelope.speed_ratio_cap_percent / 100.0
    delta = [b - a for a, b in zip(start, target, strict=True)]
    fastest = fastest_ptp_duration_s(
        delta, [ratio * v for v in speeds[: arm.axis_num]], accel
    )
    judge.passed(
        rule,
        f"took {window.duration_s:.3f} s; the fastest profile at {ratio:.0%} of "
        f"the maximum speeds with the minimum acceleration time: {fastest:.3f} s "
        "(reported, not judged)",
    )


@pytest.mark.needs(*JOINT_MOTION)
@pytest.mark.rules("MID.PTP.J.3", "MID.MOVE.7", "MID.MOVE.5")
def test_ptp_joint_rel_after_a_queued_motion(arm, common, middle, judge, session_):
    """Rel queued behind Abs: relative to where Abs ends, not where the arm is."""
    tol = tolerances(session_)
    start = start_joints(arm)
    first = step(arm, session_, factor=0.5)
    back = [a - b for a, b in zip(start, first, strict=True)]  # first + back = start
    delta = [0.5 * d for d in back]
    final = [a + d for a, d in zip(first, delta, strict=True)]

    def send():
        r1 = middle.call("movePTPJointAbs", first)
        if r1.code != OK:
            return r1
        r2 = middle.call("movePTPJointRel", delta)
        if r2.code == FULL_MOTION_QUEUE_ERR:
            # A queue of depth 1 (the spec leaves the depth to the arm): send
            # the relative motion once the first has ended.
            arm.wait_at_rest(commanded=True)
            r2 = middle.call("movePTPJointRel", delta)
        return r2

    reply, trace = watch_motion(session_, send)
    judge.expect_code("MID.PTP.J.3", reply, OK, "movePTPJointAbs then movePTPJointRel")
    require_trace(judge, "MID.PTP.J.3", trace)
    # Where the Rel ends judges both: an arrival blocked for one (the Abs
    # before it missed its target) leaves the other unjudged with it.
    judge_arrival(
        judge,
        "MID.PTP.J.3",
        arm,
        reached_joint(trace, final, tol.reached_rad, "final joint feedback"),
        go_on=True,  # the same end judges MID.MOVE.7
    )
    judge_arrival(
        judge,
        "MID.MOVE.7",
        arm,
        reached_joint(
            trace,
            final,
            tol.reached_rad,
            "final joints after movePTPJointRel queued behind movePTPJointAbs "
            "(target = where the first ends + the argument)",
        ),
    )
    # Judged last: a Rel done wrong also breaks the order of visits, and the
    # rules about where it ends must be the ones that say so.
    judge_arrival(
        judge,
        "MID.MOVE.5",
        arm,
        visits_in_order(trace, [first, final], tol.reached_rad, "joint samples"),
        watched=(trace, [start, first, final], tol.reached_rad),
    )


@pytest.mark.needs(*JOINT_MOTION)
@pytest.mark.rules("MID.MOVE.5")
def test_queued_motions_run_in_order(arm, common, middle, judge, session_):
    tol = tolerances(session_)
    start = start_joints(arm)
    a = step(arm, session_, factor=0.5)
    b = step(arm, session_, factor=1.0)
    targets = [a, b, start] if not session_.options.quick else [b, start]

    def send():
        reply = None
        for t in targets:
            reply = middle.call("movePTPJointAbs", t)
            if reply.code != OK:
                return reply
        return reply

    reply, trace = watch_motion(session_, send)
    if reply.code == FULL_MOTION_QUEUE_ERR:
        judge.not_applicable(
            "MID.MOVE.5",
            "the arm queues no motion behind the running one "
            "(FULL_MOTION_QUEUE_ERR for the second): nothing to run in order",
        )
    judge.expect_code("MID.MOVE.5", reply, OK, "queued movePTPJointAbs commands")
    require_trace(judge, "MID.MOVE.5", trace)
    judge_arrival(
        judge,
        "MID.MOVE.5",
        arm,
        visits_in_order(trace, targets, tol.reached_rad, "joint samples"),
        watched=(trace, [start, *targets], tol.reached_rad),
    )


# -- MID.PTP.C ------------------------------------------------------------------


# Each Cartesian motion operation and the rules of its row (spec 3.1).
_CARTESIAN_ROWS = (
    ("movePTPCartesianAbs", "MID.PTP.C.1"),
    ("movePTPCartesianRel", "MID.PTP.C.2"),
    ("moveLinearCartesianAbs", "MID.LIN.1"),
    ("moveLinearCartesianAbs", "MID.LIN.2"),
    ("moveLinearCartesianRel", "MID.LIN.3"),
    ("moveCircularCartesianAbs", "MID.CIRC.1"),
    ("moveCircularCartesianAbs", "MID.CIRC.2"),
    ("moveCircularCartesianRel", "MID.CIRC.2"),
    ("moveCircularCartesianRel", "MID.CIRC.3"),
)


@pytest.mark.needs(AT_REST, AXES)
@pytest.mark.invalid_motion(
    "a NaN Cartesian target with the servo off, where it has no other",
    where_needed=True,
)
@pytest.mark.parametrize(
    ("op", "rule"),
    [
        pytest.param(op, rule, marks=pytest.mark.rules(rule), id=f"{rule}-{op}")
        for op, rule in _CARTESIAN_ROWS
    ],
)
def test_cartesian_motion_is_provided(
    arm, common, middle, judge, jara, session_, op, rule
):
    """The operation is there at all: asked with the servo off, with
    arguments that move no arm (still_cartesian_args). Where the motion
    itself cannot be judged (no Cartesian speed ratio can be set, and spec
    3.4 has a client set one before it moves), a required operation that is
    not provided still fails its row."""
    cartesian_or_na(judge, rule, arm.axis_num, ops=(op,))
    args, blocker = still_cartesian_args(arm, middle, jara, op, session_)
    if blocker is not None:
        raise Blocked(rule, blocker)
    off = common.call("servoOFF")
    if off.code != OK:
        judge.blocked(rule, "servoOFF", describe_reply(off))
    reply = middle.call(op, *args)
    # Any answer but NOT_IMPLEMENTED says it is provided; whether it was the
    # right one (NOT_SV_ON_ERR, MID.MOVE.1; VALUE_ERR) is other rules'.
    provided = set(RETURN_CODES.values()) - {NOT_IMPLEMENTED}
    if reply.code is not None and reply.code <= VENDOR_CODE_MAX:
        provided.add(reply.code)
    judge.expect_code(
        rule,
        reply,
        provided,
        f"{op} with the servo off, moving nothing",
        expected="any code but NOT_IMPLEMENTED (-6): the operation is provided",
    )


def _taught_target(arm, judge, rule, middle, session_, axes):
    return teach(arm, judge, rule, middle, step(arm, session_, axes=axes))


@pytest.mark.rules("MID.PTP.C.1")
def test_ptp_cartesian_abs(arm, common, middle, judge, jara, session_):
    rule = "MID.PTP.C.1"
    n = arm.axis_num
    cartesian_or_na(judge, rule, n)
    tol = tolerances(session_)
    start_j = start_joints(arm)
    for axes in axis_sets(n):
        target_j = step(arm, session_, axes=axes)
        pose, elbow, flag = teach(arm, judge, rule, middle, target_j)
        reply, trace = watch_motion(
            session_,
            lambda pose=pose, elbow=elbow, flag=flag: middle.call(
                "movePTPCartesianAbs", car_pos(jara, pose, elbow, flag)
            ),
        )
        if not refused_as_unreachable(reply):
            break
    else:
        unreachable_na(judge, rule, "movePTPCartesianAbs", reply)
    judge.expect_code(rule, reply, OK, "movePTPCartesianAbs(a taught pose)")
    require_trace(judge, rule, trace)
    require_trace(judge, rule, trace, "cartesian")
    final_j = list(trace.joints[-1].q[:n])
    judge_finding(
        judge,
        rule,
        synchronised(trace, start_j, final_j, tol, "joint samples (axes together)"),
    )
    judge_finding(
        judge,
        rule,
        reached_pose(
            trace.poses[-1].pose,
            pose,
            tol.reached_m,
            tol.reached_rot_rad,
            "final Cartesian feedback",
            task_of(n),
        ),
    )


@pytest.mark.rules("MID.PTP.C.2")
def test_ptp_cartesian_rel(arm, common, middle, judge, jara, session_):
    rule = "MID.PTP.C.2"
    n = arm.axis_num
    cartesian_or_na(judge, rule, n)
    tol = tolerances(session_)
    start_pose, elbow0, flag0 = current_pose(judge, rule, middle)
    for axes in axis_sets(n):
        pose, elbow, flag = _taught_target(arm, judge, rule, middle, session_, axes)
        delta = relative_delta(start_pose, pose)
        reply, trace = watch_motion(
            session_,
            lambda delta=delta, elbow=elbow, flag=flag: middle.call(
                "movePTPCartesianRel", car_pos(jara, delta, elbow, flag)
            ),
        )
        if not refused_as_unreachable(reply):
            break
    else:
        unreachable_na(judge, rule, "movePTPCartesianRel", reply)
    judge.expect_code(rule, reply, OK, "movePTPCartesianRel")
    require_trace(judge, rule, trace, "cartesian")
    final = trace.poses[-1].pose
    strict = reached_pose(
        final, pose, tol.reached_m, tol.reached_rot_rad, "final pose", task_of(n)
    )
    other = np.hstack(
        [start_pose[:, :3] @ delta[:, :3], pose[:, 3].reshape(3, 1)]
    )  # R_current · R_delta
    lenient = reached_pose(
        final, other, tol.reached_m, tol.reached_rot_rad, "final pose", task_of(n)
    )
    judge.lenient(
        rule,
        strict.ok,
        lenient.ok,
        "final Cartesian feedback after movePTPCartesianRel",
        "R_target = R_delta · R_current, translation added in the robot frame",
        strict.actual,
        "the arm composed R_current · R_delta",
    )
    judge.passed(
        rule,
        "convention observed: "
        + ("R_delta · R_current" if strict.ok else "R_current · R_delta"),
    )


# -- MID.LIN ----------------------------------------------------------------------


def _linear(arm, judge, jara, middle, session_, rule, op: str):
    n = arm.axis_num
    cartesian_or_na(judge, rule, n)
    start_pose, _e, _f = current_pose(judge, rule, middle)
    for axes in axis_sets(n):
        # A longer line than the other cases use: between poses a few joint
        # hundredths apart, a joint-interpolated path is straight to within
        # the tolerance, and a linear move done as PTP would pass unseen.
        target_j = step(arm, session_, axes=axes, factor=LINE_STEP_FACTOR)
        pose, elbow, flag = teach(arm, judge, rule, middle, target_j)
        arg = pose if op.endswith("Abs") else relative_delta(start_pose, pose)
        reply, trace = watch_motion(
            session_,
            lambda arg=arg, elbow=elbow, flag=flag: middle.call(
                op, car_pos(jara, arg, elbow, flag)
            ),
        )
        if not refused_as_unreachable(reply):
            return start_pose, pose, reply, trace
    unreachable_na(judge, rule, op, reply)
    raise AssertionError("unreachable")  # not_applicable raised above


@pytest.mark.rules("MID.LIN.1", "MID.LIN.2")
def test_linear_abs(arm, common, middle, judge, jara, session_):
    tol = tolerances(session_)
    n = arm.axis_num
    if n <= 3:  # both rules are out of reach, for the same reason
        judge.record(
            "MID.LIN.1",
            Verdict.NOT_APPLICABLE,
            f"a {n}-axis arm does no linear motion (it answers NG, MID.AXES.1)",
        )
    start, target, reply, trace = _linear(
        arm, judge, jara, middle, session_, "MID.LIN.2", "moveLinearCartesianAbs"
    )
    judge.expect_code("MID.LIN.2", reply, OK, "moveLinearCartesianAbs")
    require_trace(judge, "MID.LIN.2", trace, "cartesian")
    # A crooked path is LIN.2's; the orientation along it is still LIN.1's to
    # judge, so the case goes on.
    judge_finding(
        judge,
        "MID.LIN.2",
        straight_line(trace, start, target, tol, "positions", orientation=False),
        go_on=True,
    )
    # Orientation is judged where the arm controls all of it (6, 7 axes).
    judge_finding(
        judge,
        "MID.LIN.1",
        straight_line(
            trace,
            start,
            target,
            tol,
            "orientation along the line",
            orientation=task_of(n) == "full",
        ),
    )
    judge_finding(
        judge,
        "MID.LIN.1",
        reached_pose(
            trace.poses[-1].pose,
            target,
            tol.reached_m,
            tol.reached_rot_rad,
            "final pose",
            task_of(n),
        ),
    )


@pytest.mark.rules("MID.LIN.3")
def test_linear_rel(arm, common, middle, judge, jara, session_):
    tol = tolerances(session_)
    n = arm.axis_num
    start, target, reply, trace = _linear(
        arm, judge, jara, middle, session_, "MID.LIN.3", "moveLinearCartesianRel"
    )
    judge.expect_code("MID.LIN.3", reply, OK, "moveLinearCartesianRel")
    require_trace(judge, "MID.LIN.3", trace, "cartesian")

    def findings(goal):
        return [
            straight_line(
                trace, start, goal, tol, "poses", orientation=task_of(n) == "full"
            ),
            reached_pose(
                trace.poses[-1].pose,
                goal,
                tol.reached_m,
                tol.reached_rot_rad,
                "final pose (the pose at the start + the argument)",
                task_of(n),
            ),
        ]

    judge_relative(judge, "MID.LIN.3", start, target, findings)


# -- MID.CIRC ---------------------------------------------------------------------


@pytest.mark.rules("MID.CIRC.1")
def test_circular_abs(arm, common, middle, judge, jara, session_):
    got = send_arc(
        arm, judge, jara, middle, session_, "MID.CIRC.1", "moveCircularCartesianAbs"
    )
    judge_arc(judge, "MID.CIRC.1", arm, session_, *got, plane=arm.axis_num == 2)


@pytest.mark.rules("MID.CIRC.3")
def test_circular_rel(arm, common, middle, judge, jara, session_):
    rule = "MID.CIRC.3"
    start, via, target, reply, trace = send_arc(
        arm, judge, jara, middle, session_, rule, "moveCircularCartesianRel"
    )
    judge.expect_code(rule, reply, OK, reply.record.op)
    require_trace(judge, rule, trace, "cartesian")
    judge_relative(
        judge,
        rule,
        start,
        target,
        lambda goal: arc_findings(arm, session_, start, via, goal, trace),
    )


@pytest.mark.rules("MID.CIRC.2")
def test_collinear_arc_is_refused(arm, common, middle, judge, jara, session_):
    """Three points on one line, refused with VALUE_ERR and nothing moves.

    The relative form is collinear by construction (via d/2 and target d
    from where the arm is). The absolute one is built on the Cartesian
    feedback, which is only as exact as its noise: judged where the profile
    declares no more than the spec's default noise (a noisier reading puts
    the three points only nearly on a line, which the arm may rightly run).
    """
    rule = "MID.CIRC.2"
    cartesian_or_na(judge, rule, arm.axis_num, ops=CIRCULAR_MOTION_OPERATIONS)
    start, elbow, flag = current_pose(judge, rule, middle)
    target, t_elbow, t_flag = teach(arm, judge, rule, middle, step(arm, session_))
    delta = np.asarray(target[:3, 3] - start[:3, 3], dtype=float)
    via_rel = np.hstack([np.eye(3), (delta / 2.0).reshape(3, 1)])
    target_rel = np.hstack([np.eye(3), delta.reshape(3, 1)])
    _refused_arc(
        judge,
        rule,
        common,
        middle,
        arm,
        session_,
        "moveCircularCartesianRel",
        car_pos(jara, via_rel, elbow, flag),
        car_pos(jara, target_rel, t_elbow, t_flag),
    )
    if session_.profile.feedback_noise > DEFAULT_FEEDBACK_NOISE_RAD:
        judge.passed(
            rule,
            "the absolute form was not judged: the feedback's declared noise "
            f"({session_.profile.feedback_noise:g}) keeps a line built on it from "
            "being exact",
        )
        return
    start, elbow, flag = current_pose(judge, rule, middle)
    via = start.copy()
    via[:, 3] = (start[:, 3] + target[:, 3]) / 2.0  # on the line start-target
    _refused_arc(
        judge,
        rule,
        common,
        middle,
        arm,
        session_,
        "moveCircularCartesianAbs",
        car_pos(jara, via, elbow, flag),
        car_pos(jara, target, t_elbow, t_flag),
    )


def _refused_arc(judge, rule, common, middle, arm, session_, op, via, target) -> None:
    before = joints_of(judge, rule, common)
    reply = middle.call(op, via, target)
    judge.expect_code(rule, reply, VALUE_ERR, f"{op}(collinear)")
    time.sleep(arm.timing.state_lag_s)
    after = joints_of(judge, rule, common)
    judge.check(
        rule,
        max_abs_diff(before, after) <= tolerances(session_).reached_rad,
        f"getFeedbackPosJoint after the refused {op}",
        "no motion",
        f"moved by {max_abs_diff(before, after):.3g}",
    )


# -- MID.HOME.3 ---------------------------------------------------------------------


@pytest.mark.needs(*JOINT_MOTION)
@pytest.mark.rules("MID.HOME.3")
def test_go_home(arm, common, middle, judge, session_):
    """Home set to a pose inside the envelope, so goHome never leaves it."""
    rule = "MID.HOME.3"
    tol = tolerances(session_)
    home = step(arm, session_)
    judge.expect_code(rule, middle.call("setHome", home), OK, "setHome(near)")
    home = [float(x) for x in read(judge, rule, middle, "getHome")]
    start = start_joints(arm)
    if max_abs_diff(home, start) > session_.profile.envelope.max_step_rad:
        judge.not_applicable(rule, f"the home read back {home} is outside the envelope")
    reply, trace = watch_motion(session_, lambda: middle.call("goHome"))
    judge.expect_code(rule, reply, OK, "goHome")
    require_trace(judge, rule, trace)
    judge_finding(judge, rule, synchronised(trace, start, home, tol, "PTP to home"))
    judge_finding(judge, rule, reached_joint(trace, home, tol.reached_rad, "final"))


# -- MID.GRIP.1 ---------------------------------------------------------------------


@pytest.mark.needs(*JOINT_MOTION)
@pytest.mark.rules("MID.GRIP.1")
def test_gripper(arm, common, middle, judge, session_, manip_info):
    rule = "MID.GRIP.1"
    n = manip_info["axisNum"]
    if not manip_info["isGripper"]:
        # Ruling: NOT_IMPLEMENTED (not applicable then, spec section 5).
        for op in GRIPPER_OPERATIONS:
            args = (50,) if op == "moveGripper" else ()
            judge.expect_code(rule, middle.call(op, *args), NOT_IMPLEMENTED, op)
        return
    ratios = GRIPPER_RATIOS_QUICK if session_.options.quick else GRIPPER_RATIOS
    seen: list[float] = []
    for ratio in ratios:
        op, args = "moveGripper", (ratio,)
        if ratio == 0:
            op, args = "closeGripper", ()
        elif ratio == 100:
            op, args = "openGripper", ()
        judge.expect_code(rule, middle.call(op, *args), OK, f"{op}{args}")
        if wait_rest(common, rule, arm) is None:
            judge.fail(rule, f"{op}", "the gripper comes to rest", "still moving")
        seen.append(joints_of(judge, rule, common)[n])
    rising = all(b > a for a, b in zip(seen, seen[1:], strict=False))
    judge.check(
        rule,
        rising,
        "gripper axis of the feedback after " + ", ".join(f"{r} %" for r in ratios),
        "rising with the ratio (0 closed < ... < 100 open)",
        ", ".join(f"{x:.4g}" for x in seen),
    )


@pytest.mark.needs(*JOINT_MOTION)
@pytest.mark.rules("MID.GRIP.1")
@pytest.mark.invalid_motion("a gripper ratio past 100 %")
def test_gripper_ratio_above_100_is_refused(arm, middle, judge, manip_info):
    rule = "MID.GRIP.1"
    if not manip_info["isGripper"]:
        judge.not_applicable(rule, "the arm has no gripper (isGripper false)")
    judge.expect_code(
        rule, middle.call("moveGripper", 101), VALUE_ERR, "moveGripper(101)"
    )


# -- MID.MOVE --------------------------------------------------------------------------


@pytest.mark.needs(*JOINT_MOTION)
@pytest.mark.rules("MID.MOVE.1")
def test_every_motion_refused_with_servo_off(
    arm, common, middle, judge, jara, manip_info, session_
):
    rule = "MID.MOVE.1"
    n = manip_info["axisNum"]
    joints = joints_of(judge, rule, common)
    kit = motion_kit(arm, middle)
    pose = kit.pose
    judge.expect_code(rule, common.call("servoOFF"), OK, "servoOFF")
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
            and n <= 3
            or op in CIRCULAR_MOTION_OPERATIONS
            and n == 1
        ):
            allowed.add(NG)  # spec 3.2: the arm cannot do it at all
        if op in GRIPPER_OPERATIONS and not manip_info["isGripper"]:
            allowed.add(NOT_IMPLEMENTED)
        reply = middle.call(op, *motion_args(op, jara, joints, pose, n))
        judge.expect_code(rule, reply, allowed, f"{op} with the servo off")
    judge.expect_code(rule, common.call("servoON"), OK, "servoON")
    time.sleep(arm.timing.state_lag_s)  # a queued motion would show by now
    after = joints_of(judge, rule, common)
    judge.check(
        rule,
        max_abs_diff(after, joints) <= unmoved_rad(session_.profile.feedback_noise),
        "getFeedbackPosJoint after the refused motions and servoON",
        "nothing moved",
        f"moved by {max_abs_diff(after, joints):.3g}",
    )
    blocked_rest(rule, kit)


@pytest.mark.needs(*JOINT_MOTION)
@pytest.mark.rules("MID.MOVE.2")
def test_motion_refused_during_alarm(arm, common, middle, judge, session_):
    rule = "MID.MOVE.2"
    try:
        need_alarm(arm, judge, rule, session_)
    except ArmStateError as exc:
        if exc.blocker is not None or exc.link_broken:
            raise  # blocked by what it named (or the target is gone)
        no_alarm(
            judge,
            rule,
            AlarmAttempt("impossible", str(exc)),
            arm.emergency_stop is not None,
        )
    before = joints_of(judge, rule, common)
    state = common.call("getState")
    servo_on = state.code == OK and bool(int(state.value) & STATE_SERVO)
    target = step(arm, session_, start=before[: arm.axis_num])
    reply = middle.call("movePTPJointAbs", target)
    # An alarm that also switched the servo off (or that getState cannot say
    # did not) may answer for that instead.
    allowed = (STATUS_ERR,) if servo_on else (STATUS_ERR, NOT_SV_ON_ERR)
    judge.expect_code(rule, reply, allowed, "movePTPJointAbs with an alarm active")
    time.sleep(arm.timing.state_lag_s)
    after = joints_of(judge, rule, common)
    judge.check(
        rule,
        max_abs_diff(after, before) <= unmoved_rad(session_.profile.feedback_noise),
        "getFeedbackPosJoint after the refused motion",
        "nothing moved",
        f"moved by {max_abs_diff(after, before):.3g}",
    )
    # The alarm still active, by its list (the bit is STATE.ALARM's to judge).
    alarms = read(judge, rule, common, "getActiveAlarm")
    judge.check(
        rule,
        len(alarms) >= 1,
        "getActiveAlarm after the refused motion",
        "the alarm still listed",
        "an empty list: cleared by itself",
    )


@pytest.mark.rules("MID.MOVE.6")
def test_cartesian_soft_limit_never_left(arm, common, middle, judge, jara, session_):
    """The box is cut halfway along a taught joint step; the step then runs
    into it: refused up front (VALUE_ERR), or stopped with alarm 0x5 inside."""
    rule = "MID.MOVE.6"
    tol = tolerances(session_)
    start, _e, _f = current_pose(judge, rule, middle)
    target_j = step(arm, session_)
    target, _e2, _f2 = teach(arm, judge, rule, middle, target_j)
    box_now = read(judge, rule, middle, "getSoftLimitCartesian")
    box = [(float(v.lower), float(v.upper)) for v in box_now]
    move = target[:, 3] - start[:, 3]
    axis = int(np.argmax(np.abs(move)))
    if abs(move[axis]) <= 10 * tol.path_m:
        judge.not_applicable(rule, "a joint step inside the envelope barely moves")
    cut = float(start[axis, 3] + BOX_CUT_FRACTION * move[axis])
    lo, hi = box[axis]
    box[axis] = (lo, cut) if move[axis] > 0 else (cut, hi)
    reply = middle.call(
        "setSoftLimitCartesian",
        *(jara.LimitValue(upper=up, lower=low) for low, up in box),
    )
    judge.expect_code(rule, reply, OK, f"setSoftLimitCartesian({box})")
    sent, trace = watch_motion(
        session_, lambda: middle.call("movePTPJointAbs", target_j)
    )
    judge.expect_code(rule, sent, (OK, VALUE_ERR), "movePTPJointAbs out of the box")
    judge_finding(
        judge,
        rule,
        stayed_in_box(trace, box, tol.path_m, "Cartesian feedback during the motion"),
    )
    if sent.code == OK:
        alarms = read(judge, rule, common, "getActiveAlarm")
        codes = [int(a.code) for a in alarms]
        judge.check(
            rule,
            0x5 in codes,
            "getActiveAlarm after the motion ran into the box",
            "alarm 0x00000005 (Cartesian soft limit)",
            f"codes {[hex(c) for c in codes]}",
        )


@pytest.mark.needs(*JOINT_MOTION)
@pytest.mark.rules("MID.MOVE.8")
def test_motion_reply_does_not_wait(arm, common, middle, judge, session_):
    """The reply to a motion of a second or more comes long before its end and
    no later than a short one's; the long one is stopped once answered."""
    rule = "MID.MOVE.8"
    speeds = arm.baseline.max_speed_joint
    if speeds is None:
        judge.not_applicable(rule, "getMaxSpeedJoint gave no speeds to time by")
    target = step(arm, session_)
    start = start_joints(arm)
    delta = [abs(b - a) for a, b in zip(start, target, strict=True)]
    # The lowest ratio that still keeps the motion a second or more.
    by_axis = [d / (LONG_MOTION_S * v) for d, v in zip(delta, speeds, strict=False)]
    ratio = max(
        1,
        min(session_.profile.envelope.speed_ratio_cap_percent, int(100 * max(by_axis))),
    )
    judge.expect_code(rule, middle.call("setSpeedJoint", ratio), OK, "setSpeedJoint")
    duration = max(d / (ratio / 100 * v) for d, v in zip(delta, speeds, strict=False))
    if duration < LONG_MOTION_S:
        judge.not_applicable(
            rule, f"no motion inside the envelope lasts {LONG_MOTION_S} s"
        )
    short = middle.call("movePTPJointAbs", step(arm, session_, factor=0.1))
    judge.expect_code(rule, short, OK, "a short movePTPJointAbs")
    arm.wait_at_rest(commanded=True)
    arm.go_to(start)
    long = middle.call("movePTPJointAbs", target)
    middle.call("stop")
    judge.expect_code(rule, long, OK, "a long movePTPJointAbs")
    t_long, t_short = long.record.duration_s, short.record.duration_s
    limit = ACK_FRACTION_OF_MOTION * duration
    judge.check(
        rule,
        t_long <= limit,
        f"reply time of a movePTPJointAbs of about {duration:.2f} s",
        f"≤ {limit:.3f} s",
        f"{t_long:.4f} s",
    )
    judge.check(
        rule,
        t_long <= max(2.0 * t_short, t_short + tolerances(session_).state_lag_s),
        "reply time of the long motion against the short one",
        f"no longer than the short one's {t_short:.4f} s (twice it, or plus the "
        "state lag)",
        f"{t_long:.4f} s",
    )


# -- MID.FB.1 --------------------------------------------------------------------------


@pytest.mark.needs(AXES, AT_REST, SETTINGS)
@pytest.mark.rules("MID.FB.1")
def test_cartesian_feedback_is_sound(arm, common, middle, judge, session_):
    rule = "MID.FB.1"
    pose, _elbow, _flag = current_pose(judge, rule, middle)
    joints = joints_of(judge, rule, common)
    rot = pose[:, :3]
    ortho = float(np.max(np.abs(rot.T @ rot - np.eye(3))))
    det = float(np.linalg.det(rot))
    judge.check(
        rule,
        bool(np.all(np.isfinite(pose)))
        and ortho <= ORTHONORMAL_TOLERANCE
        and abs(det - 1.0) <= ORTHONORMAL_TOLERANCE,
        "rotation part of getFeedbackPosCartesian at rest",
        f"orthonormal within {ORTHONORMAL_TOLERANCE:g} (RᵀR = I, det R = 1)",
        f"|RᵀR - I| = {ortho:.3g}, det R = {det:.9g}",
    )
    urdf = session_.options.urdf
    if urdf is None:
        judge.passed(rule, "no --urdf: forward kinematics not compared")
        return
    try:
        model = UrdfModel(urdf, arm.axis_num)
    except UrdfError as exc:
        judge.error(rule, str(exc))
    tol = tolerances(session_)
    offset = arm.baseline.base_offset
    base = np.eye(4)
    if offset is not None:
        base[:3, :] = np.asarray(offset, dtype=float)
    fk = np.vstack([model.fk(joints[: arm.axis_num]), [0, 0, 0, 1]])
    expected = (np.linalg.inv(base) @ fk)[:3, :]
    pos = float(np.linalg.norm(expected[:, 3] - pose[:, 3]))
    ang = rotation_angle(expected[:, :3], rot)
    judge.check(
        rule,
        pos <= tol.reached_m and ang <= tol.reached_rot_rad,
        f"getFeedbackPosCartesian against the FK of {urdf.name} "
        f"(control point {model.control_point}) at the joint feedback",
        f"within {tol.reached_m:.3g} m and {tol.reached_rot_rad:.3g} rad",
        f"off by {pos:.3g} m and {ang:.3g} rad",
    )
