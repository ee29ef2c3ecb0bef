"""Small joint motions inside the envelope, for the motion cases of spec 3.1
and 3.2: how far a case's step goes, where it starts, the run's motion
tolerances, and what of a pose an arm of N axes controls.

Sampling the motion and judging it are ``conformance.suite``'s; these only
spare each case the same few lines.
"""

from __future__ import annotations

import numpy as np

from conformance.suite.link_timing import MotionTolerances
from conformance.suite.motion_checks import judge_finding
from conformance.suite.preconditions import MOTION_OVER_UNWATCHED

# Joint step (rad or m) of a case's motion: small, so a motion takes tenths
# of a second at the speed cap, and far above every tolerance.
MOTION_STEP_RAD = 0.05

# What of a Cartesian pose an arm of N axes controls (spec 3.2).
TASK_BY_AXES = {4: "scara", 5: "position_approach"}


def task_of(axis_num: int) -> str:
    if axis_num <= 3:
        return "position" if axis_num == 3 else "xy"
    return TASK_BY_AXES.get(axis_num, "full")


def tolerances(session_) -> MotionTolerances:
    return MotionTolerances.for_session(session_)


def step(arm, session_, axes=None, factor: float = 1.0, start=None) -> list[float]:
    size = min(MOTION_STEP_RAD, session_.profile.envelope.max_step_rad) * factor
    return arm.step_target(
        size, axes=axes, envelope_box=session_.profile.envelope.joint_box, start=start
    )


def start_joints(arm) -> list[float]:
    """Where the case's motion starts: the start pose, as the arm reached it."""
    return arm.start_here()


def judge_arrival(
    judge, rule: str, arm, finding, go_on: bool = False, watched=None
) -> None:
    """Judge ``rule`` by an arrival at movePTPJointAbs targets (``finding``).

    Where the arm is not where the suite sent it, the rule's evidence may
    rest on movePTPJointAbs itself stopping away from its targets, which
    MID.PTP.J.2 judges: the arm is sent to its start pose to tell, and if it
    misses that too the rule is blocked by it, not failed. With ``watched``
    (the trace, the start and the targets of queued motions, and how near a
    sample must be to count as at one of them), a target missed where no
    joint sample lay between them is blocked too: the motions were over
    before they could be watched (their speed rules judge an arm that fast).
    """
    if not finding.ok and watched is not None:
        # Before a gap in the sampling is blamed: a motion never seen on its
        # way is over too fast for any sampling.
        trace, points, near_rad = watched
        if not _seen_between(trace, points, near_rad):
            judge.blocked(
                rule,
                "movePTPJointAbs",
                MOTION_OVER_UNWATCHED,
                detail="no joint sample between the start and the queued targets",
            )
    if not finding.ok and not finding.unjudged:
        blocker = arm.joint_target_missed()
        if blocker is not None:
            judge.blocked(
                rule,
                blocker.operation,
                blocker.reply,
                detail=f"{blocker.detail}; here: {finding.actual}",
            )
    judge_finding(judge, rule, finding, go_on=go_on)


def _seen_between(trace, points, reached_rad: float) -> bool:
    """Whether a joint sample of ``trace`` lies farther than ``reached_rad``
    from each of ``points`` (the arm seen on its way between them)."""
    if not trace.joints:
        return False
    n = len(points[0])
    ends = np.asarray(points, dtype=float)
    for sample in trace.joints:
        q = np.asarray(sample.q[:n], dtype=float)
        if float(np.min(np.max(np.abs(ends - q), axis=1))) > reached_rad:
            return True
    return False
