"""Cartesian motions to taught targets, for the cases of spec 3.1 and 3.2.

A Cartesian target is *taught*: the arm is sent by a small joint step inside
the envelope, its Cartesian feedback there is read, and it comes back; the
pose read is then a target the arm can reach by construction, whatever its
kinematics. Here: teaching (with a cache for the run), building the IDL
values, the relative delta of the spec's Ruling, sending an arc through taught
points and judging it, and the reasons a Cartesian rule is ``not_applicable``
(an arm of too few axes, a taught pose refused as unreachable).
"""

from __future__ import annotations

import numpy as np

from conformance.cases._helpers import read
from conformance.cases._motion import start_joints, step, task_of, tolerances
from conformance.spec.vocabulary import (
    CIRCULAR_MOTION_OPERATIONS,
    NG_BELOW_FOUR_AXES,
    OK,
    VALUE_ERR,
)
from conformance.suite.arm_state import ArmStateError
from conformance.suite.motion_checks import judge_finding, on_arc, reached_pose
from conformance.suite.sampling import pose_matrix, require_trace, watch_motion


def car_pos(jara, pose: np.ndarray, elbow: float = 0.0, flag: int = 0):
    return jara.CarPosWithElbow(
        carPos=[[float(x) for x in row] for row in pose],
        elbow=float(elbow),
        structFlag=int(flag),
    )


def current_pose(judge, rule, middle):
    value = read(judge, rule, middle, "getFeedbackPosCartesian")
    return pose_matrix(value.carPos), float(value.elbow), int(value.structFlag)


# Poses taught in this run: (recorder id, joints) -> (pose at the start when
# taught, the taught pose). Reused only while the pose at the start reads the
# same, i.e. while no frame setting has changed.
_TAUGHT: dict[tuple, tuple] = {}


def teach(arm, judge, rule, middle, joints: list[float]):
    """The Cartesian feedback (pose, elbow, flag) at ``joints``; the arm goes
    there by PTP joint and comes back to the start."""
    here = current_pose(judge, rule, middle)
    key = (id(arm), tuple(round(float(j), 9) for j in joints))
    known = _TAUGHT.get(key)
    if known is not None and _same_pose(known[0], here):
        return known[1]
    try:
        arm.go_to(joints)
        taught = current_pose(judge, rule, middle)
        arm.go_to(start_joints(arm))
    except ArmStateError as exc:
        judge.error(rule, f"teaching a Cartesian target by a joint step: {exc}")
    _TAUGHT[key] = (here, taught)
    return taught


def _same_pose(a, b) -> bool:
    return (
        bool(np.allclose(a[0], b[0], rtol=0.0, atol=1e-9))
        and abs(a[1] - b[1]) <= 1e-9
        and a[2] == b[2]
    )


def axis_sets(axis_num: int) -> list[list[int] | None]:
    """Which axes a taught step moves: all first; then, for arms whose pose
    ties position and orientation to the base axis (a 5-axis arm's approach
    lies in its arm plane), all but the base axis."""
    sets: list[list[int] | None] = [None]
    if axis_num >= 4:
        sets.append(list(range(1, axis_num)))
    return sets


def refused_as_unreachable(reply) -> bool:
    return reply.code == VALUE_ERR


def cartesian_or_na(judge, rule, axis_num: int, ops=NG_BELOW_FOUR_AXES[:1]):
    if axis_num <= 3 and ops[0] in NG_BELOW_FOUR_AXES:
        judge.not_applicable(
            rule,
            f"a {axis_num}-axis arm does no linear or PTP Cartesian motion "
            "(it answers NG, MID.AXES.1)",
        )
    if axis_num == 1 and ops[0] in CIRCULAR_MOTION_OPERATIONS:
        judge.not_applicable(
            rule, "a 1-axis arm does no circular motion (it answers NG, MID.AXES.1)"
        )


def unreachable_na(judge, rule, op: str, reply) -> None:
    judge.not_applicable(
        rule,
        f"{op} to a pose the arm itself reached by a small joint step was "
        f"refused with {reply.comment or 'VALUE_ERR'!r}: the suite cannot tell "
        "an unreachable pose from a refusal without the arm's model; not a "
        "failure",
    )


def relative_delta(start: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The spec's Ruling: translation added, R_target = R_delta · R_current."""
    r_delta = target[:, :3] @ start[:, :3].T
    return np.hstack([r_delta, (target[:, 3] - start[:, 3]).reshape(3, 1)])


def other_composition(start: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Where the delta ``relative_delta(start, target)`` ends under the lenient
    alternative of the Ruling: translation added, R_target = R_current · R_delta."""
    delta = relative_delta(start, target)
    return np.hstack([start[:, :3] @ delta[:, :3], target[:, 3].reshape(3, 1)])


def judge_relative(judge, rule, start, target, findings) -> None:
    """Judge a relative Cartesian motion by ``findings(target) -> [Finding]``:
    at the Ruling's target, else (the lenient alternative: it passes only at
    --level lenient) at the other composition's; the report names the
    convention observed (MID.PTP.C.2, .LIN.3, .CIRC.3)."""
    strict = findings(target)
    for finding in strict:
        if finding.unjudged:
            judge.error(rule, f"{finding.what}: {finding.unjudged}")
    failed = [f for f in strict if not f.ok]
    if not failed:
        for finding in strict:
            judge_finding(judge, rule, finding)
        judge.passed(rule, "convention observed: R_delta · R_current")
        return
    other = findings(other_composition(start, target))
    first = failed[0]
    judge.lenient(
        rule,
        False,
        all(f.ok and not f.unjudged for f in other),
        first.what,
        first.expected + " (R_target = R_delta · R_current)",
        first.actual,
        "the arm composed R_current · R_delta",
    )
    judge.passed(rule, "convention observed: R_current · R_delta")


# -- arcs -------------------------------------------------------------------------


def arc_teach(arm, judge, rule, middle, session_, axes):
    """A via point and a target taught by two different joint steps."""
    moving = list(range(arm.axis_num)) if axes is None else axes
    via = teach(arm, judge, rule, middle, step(arm, session_, axes=moving))
    target = teach(
        arm, judge, rule, middle, step(arm, session_, axes=moving[:1], factor=2.0)
    )
    return via, target


def send_arc(arm, judge, jara, middle, session_, rule, op: str, shape=None):
    """Send an arc through taught points; ``shape(pose) -> pose`` may change
    what is sent (MID.AXES.2/3: parts the arm must ignore)."""
    cartesian_or_na(judge, rule, arm.axis_num, ops=CIRCULAR_MOTION_OPERATIONS)
    start, _e, _f = current_pose(judge, rule, middle)
    shape = shape or (lambda p: p)
    for axes in axis_sets(arm.axis_num):
        via, target = arc_teach(arm, judge, rule, middle, session_, axes)
        if op.endswith("Abs"):
            args = (shape(via[0]), shape(target[0]))
        else:
            args = (
                relative_delta(start, shape(via[0])),
                relative_delta(start, shape(target[0])),
            )
        reply, trace = watch_motion(
            session_,
            lambda args=args, via=via, target=target: middle.call(
                op,
                car_pos(jara, args[0], via[1], via[2]),
                car_pos(jara, args[1], target[1], target[2]),
            ),
        )
        if not refused_as_unreachable(reply):
            return start, via[0], target[0], reply, trace
    unreachable_na(judge, rule, op, reply)
    raise AssertionError("unreachable")


def judge_arc(judge, rule, arm, session_, start, via, target, reply, trace, plane):
    judge.expect_code(rule, reply, OK, reply.record.op)
    require_trace(judge, rule, trace, "cartesian")
    for finding in arc_findings(arm, session_, start, via, target, trace, plane):
        judge_finding(judge, rule, finding)


def arc_findings(arm, session_, start, via, target, trace, plane=None) -> list:
    """The arc's path through start, via and target, and its final pose
    (``plane``: judged in the robot's XY plane only; default, for a 2-axis
    arm)."""
    tol = tolerances(session_)
    plane = arm.axis_num == 2 if plane is None else plane
    task = (
        "xy" if plane else ("position" if arm.axis_num <= 3 else task_of(arm.axis_num))
    )
    return [
        on_arc(trace, start, via, target, tol, "positions", plane_only=plane),
        reached_pose(
            trace.poses[-1].pose,
            target,
            tol.reached_m,
            tol.reached_rot_rad,
            "final pose",
            task,
        ),
    ]
