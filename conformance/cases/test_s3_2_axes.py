"""Spec 3.2: what Cartesian motions mean for arms of 1 to 7 axes (MID.AXES.*).

Each case reads ``axisNum`` and judges the rule where it applies; on other
arms it is ``not_applicable``, naming the axis count. Targets are taught by
joint steps (see ``_cartesian``), then changed in the parts the arm must
ignore.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from conformance.cases._cartesian import (
    axis_sets,
    car_pos,
    current_pose,
    judge_arc,
    refused_as_unreachable,
    send_arc,
    teach,
    unreachable_na,
)
from conformance.cases._helpers import joints_of, read, zero_delta
from conformance.cases._motion import step, task_of, tolerances
from conformance.spec.vocabulary import (
    CIRCULAR_MOTION_OPERATIONS,
    NG,
    NG_BELOW_FOUR_AXES,
)
from conformance.suite.motion_checks import judge_finding, reached_pose
from conformance.suite.preconditions import ALL, AXES
from conformance.suite.sampling import require_trace, watch_motion

# Each case needs the axes first: it is not applicable to other axis counts
# (see _only), and needs everything only then.
pytestmark = pytest.mark.needs(AXES)

# Parts of a target an arm must ignore are changed by these amounts.
IGNORED_Z_OFFSET_M = 0.05
IGNORED_TURN_RAD = 0.3
ELBOW_CHANGE_RAD = 0.2


def _rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _only(arm, judge, rule: str, n: int, wanted, what: str) -> None:
    """Not applicable to an arm of another axis count; else the arm is
    brought to the whole known state (the module needs only the axes until
    then, so that a broken setter never blocks a rule that does not apply)."""
    if n not in wanted:
        judge.not_applicable(rule, f"the rule is for {what}; this arm has {n} axes")
    arm.require(ALL)


@pytest.mark.rules("MID.AXES.1")
def test_few_axes_answer_ng(arm, common, middle, judge, jara, session_):
    rule = "MID.AXES.1"
    n = arm.axis_num
    _only(arm, judge, rule, n, (1, 2, 3), "arms of 1 to 3 axes")
    pose, elbow, flag = current_pose(judge, rule, middle)
    before = joints_of(judge, rule, common)
    here = car_pos(jara, pose, elbow, flag)
    ops = list(NG_BELOW_FOUR_AXES) + (
        list(CIRCULAR_MOTION_OPERATIONS) if n == 1 else []
    )
    for op in ops:
        # Where the motion would end if it ran: here (a zero delta when relative).
        arg = zero_delta(jara) if op.endswith("Rel") else here
        args = (arg, arg) if op in CIRCULAR_MOTION_OPERATIONS else (arg,)
        judge.expect_code(rule, middle.call(op, *args), NG, f"{op} on {n} axes")
    after = joints_of(judge, rule, common)
    judge.check(
        rule,
        max(abs(a - b) for a, b in zip(before, after, strict=False))
        <= tolerances(session_).reached_rad,
        "getFeedbackPosJoint after the NG answers",
        "nothing ran",
        f"joints {after} (were {before})",
    )


def _shifted_z_and_turned(pose: np.ndarray) -> np.ndarray:
    out = pose.copy()
    out[2, 3] += IGNORED_Z_OFFSET_M
    out[:, :3] = _rot_x(IGNORED_TURN_RAD) @ pose[:, :3]
    return out


@pytest.mark.rules("MID.AXES.2")
def test_two_axis_arc_in_the_xy_plane(arm, common, middle, judge, jara, session_):
    rule = "MID.AXES.2"
    _only(arm, judge, rule, arm.axis_num, (2,), "orthogonal XY arms (2 axes)")
    start_z = current_pose(judge, rule, middle)[0][2, 3]
    got = send_arc(
        arm,
        judge,
        jara,
        middle,
        session_,
        rule,
        "moveCircularCartesianAbs",
        shape=_shifted_z_and_turned,
    )
    judge_arc(judge, rule, arm, session_, *got, plane=True)
    trace = got[-1]
    drift = max(abs(s.position[2] - start_z) for s in trace.poses)
    judge.check(
        rule,
        drift <= tolerances(session_).path_m,
        "the Z of the Cartesian feedback along the arc (Z and rotation sent "
        f"changed by {IGNORED_Z_OFFSET_M} m and {IGNORED_TURN_RAD} rad)",
        "unchanged: an XY arm ignores them",
        f"moved by {drift:.3g} m",
    )


@pytest.mark.rules("MID.AXES.3")
def test_three_axis_arc_ignores_rotation(arm, common, middle, judge, jara, session_):
    rule = "MID.AXES.3"
    _only(arm, judge, rule, arm.axis_num, (3,), "arms of 3 axes")

    def turned(pose: np.ndarray) -> np.ndarray:
        out = pose.copy()
        out[:, :3] = _rot_x(IGNORED_TURN_RAD) @ pose[:, :3]
        return out

    got = send_arc(
        arm, judge, jara, middle, session_, rule, "moveCircularCartesianAbs", turned
    )
    judge_arc(judge, rule, arm, session_, *got, plane=False)


def _ptp_to(arm, judge, jara, middle, session_, rule, change, elbow_of=None):
    """PTP Cartesian to a taught pose changed by ``change(pose)``; returns the
    pose taught, the elbow sent and the trace."""
    for axes in axis_sets(arm.axis_num):
        pose, elbow, flag = teach(arm, judge, rule, middle, step(arm, session_, axes))
        sent_elbow = elbow if elbow_of is None else elbow_of(elbow)
        sent = change(pose)
        reply, trace = watch_motion(
            session_,
            lambda sent=sent, e=sent_elbow, f=flag: middle.call(
                "movePTPCartesianAbs", car_pos(jara, sent, e, f)
            ),
        )
        if not refused_as_unreachable(reply):
            judge.expect_code(rule, reply, 0, "movePTPCartesianAbs")
            require_trace(judge, rule, trace, "cartesian")
            return pose, sent_elbow, trace
    unreachable_na(judge, rule, "movePTPCartesianAbs", reply)
    raise AssertionError("unreachable")


@pytest.mark.rules("MID.AXES.4")
def test_scara_uses_only_the_yaw(arm, common, middle, judge, jara, session_):
    rule = "MID.AXES.4"
    _only(arm, judge, rule, arm.axis_num, (4,), "SCARA arms (4 axes)")

    _ignored_turn_reached(
        arm,
        judge,
        jara,
        middle,
        session_,
        rule,
        lambda r: r @ _rot_x(IGNORED_TURN_RAD),
        f"final pose after a target tilted by {IGNORED_TURN_RAD} rad "
        "about X (position and yaw judged)",
        "scara",
    )


@pytest.mark.rules("MID.AXES.5")
def test_five_axis_position_and_approach(arm, common, middle, judge, jara, session_):
    rule = "MID.AXES.5"
    _only(arm, judge, rule, arm.axis_num, (5,), "arms of 5 axes")

    _ignored_turn_reached(
        arm,
        judge,
        jara,
        middle,
        session_,
        rule,
        lambda r: r @ _rot_z(IGNORED_TURN_RAD),  # the same approach (Z)
        f"final pose after a target rolled by {IGNORED_TURN_RAD} rad about "
        "the tool axis (position and approach judged)",
        "position_approach",
    )


def _ignored_turn_reached(
    arm, judge, jara, middle, session_, rule, turn, what: str, task: str
) -> None:
    """Send a PTP target whose rotation is turned where the arm ignores it, and
    judge the final pose on the components the arm controls (``task``)."""

    def turned(pose: np.ndarray) -> np.ndarray:
        out = pose.copy()
        out[:, :3] = turn(pose[:, :3])
        return out

    pose, _e, trace = _ptp_to(arm, judge, jara, middle, session_, rule, turned)
    tol = tolerances(session_)
    judge_finding(
        judge,
        rule,
        reached_pose(
            trace.poses[-1].pose, pose, tol.reached_m, tol.reached_rot_rad, what, task
        ),
    )


@pytest.mark.rules("MID.AXES.6")
def test_elbow_ignored_up_to_six_axes(arm, common, middle, judge, jara, session_):
    rule = "MID.AXES.6"
    n = arm.axis_num
    _only(
        arm,
        judge,
        rule,
        n,
        (4, 5, 6),
        "arms of 4 to 6 axes (judged on Cartesian PTP, which 1 to 3 axis arms "
        "do not do)",
    )
    pose, sent, trace = _ptp_to(
        arm,
        judge,
        jara,
        middle,
        session_,
        rule,
        lambda p: p,
        elbow_of=lambda e: e + ELBOW_CHANGE_RAD,
    )
    tol = tolerances(session_)
    judge_finding(
        judge,
        rule,
        reached_pose(
            trace.poses[-1].pose,
            pose,
            tol.reached_m,
            tol.reached_rot_rad,
            f"final pose with elbow {sent:.3g} sent (ignored on {n} axes)",
            task_of(n),
        ),
    )


@pytest.mark.rules("MID.AXES.7")
def test_seven_axis_elbow_selects_the_swivel(
    arm, common, middle, judge, jara, session_
):
    rule = "MID.AXES.7"
    _only(arm, judge, rule, arm.axis_num, (7,), "redundant arms (7 axes)")
    pose, sent, trace = _ptp_to(
        arm,
        judge,
        jara,
        middle,
        session_,
        rule,
        lambda p: p,
        elbow_of=lambda e: e + ELBOW_CHANGE_RAD,
    )
    tol = tolerances(session_)
    judge_finding(
        judge,
        rule,
        reached_pose(
            trace.poses[-1].pose,
            pose,
            tol.reached_m,
            tol.reached_rot_rad,
            "final pose",
            "full",
        ),
    )
    final = read(judge, rule, middle, "getFeedbackPosCartesian")
    judge.check(
        rule,
        abs(float(final.elbow) - sent) <= tol.reached_rot_rad,
        "elbow of the Cartesian feedback at the end",
        f"the elbow sent, {sent:.4g} rad",
        f"{float(final.elbow):.4g} rad",
    )
