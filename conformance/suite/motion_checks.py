"""Judge a motion from its samples: each check returns a :class:`Finding`.

Motion rules are judged from what the arm does, not from what it answers: a
check turns a :class:`~conformance.suite.sampling.Trace` (with the run's
:class:`~conformance.suite.link_timing.MotionTolerances`) into a
:class:`Finding` (``ok``, ``what``, ``expected``, ``actual``) that
:func:`judge_finding` hands to the case's judge; cases turn findings into
verdicts. The checks: :func:`reached_joint`, :func:`reached_pose`,
:func:`synchronised`, :func:`straight_line`, :func:`on_arc`,
:func:`speed_within`, :func:`accel_within`, :func:`cruise_not_before`,
:func:`moving_bit_over_motion`, :func:`visits_in_order`,
:func:`stayed_in_box`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from conformance.spec.tolerances import PROGRESS_TOLERANCE, SYNC_MIN_DISPLACEMENT_RAD
from conformance.spec.vocabulary import STATE_MOVING
from conformance.suite.checks import Judge
from conformance.suite.estimators import (
    Estimate,
    arrival_lag_s,
    motion_window,
    speed_reached,
)
from conformance.suite.geometry import (
    circle_through,
    pose_error,
    rotation_angle,
    segment_distance,
)
from conformance.suite.link_timing import MotionTolerances
from conformance.suite.sampling import Trace

# -- findings -------------------------------------------------------------------


@dataclass(frozen=True)
class Finding:
    ok: bool
    what: str
    expected: str
    actual: str
    value: float = 0.0  # the measured figure, for notes and benchmarks
    # Why the samples cannot decide (the case is an error, not a verdict).
    unjudged: str = ""


def judge_finding(
    judge: Judge, rule_id: str, finding: Finding, go_on: bool = False
) -> None:
    """Judge ``rule_id`` by ``finding``; with ``go_on`` a failure does not stop
    the case (the same samples still judge its other rules)."""
    if finding.unjudged:
        judge.error(rule_id, f"{finding.what}: {finding.unjudged}")
    check = judge.check_on if go_on else judge.check
    check(rule_id, finding.ok, finding.what, finding.expected, finding.actual)


def _fmt(values) -> str:
    return "[" + ", ".join(f"{float(v):.4g}" for v in values) + "]"


# -- reached --------------------------------------------------------------------


def reached_joint(
    trace: Trace, target: Sequence[float], tolerance: float, what: str
) -> Finding:
    """The last joint sample equals ``target`` (arm axes) within tolerance."""
    if not trace.joints:
        return Finding(False, what, f"at {_fmt(target)}", "no joint sample")
    final = np.asarray(trace.joints[-1].q[: len(target)])
    err = float(np.max(np.abs(final - np.asarray(target)))) if len(target) else 0.0
    return Finding(
        err <= tolerance,
        what,
        f"final joints {_fmt(target)} within {tolerance:.3g}",
        f"{_fmt(final)} (off by {err:.3g})",
        err,
    )


def reached_pose(
    final: np.ndarray,
    target: np.ndarray,
    tol_m: float,
    tol_rad: float,
    what: str,
    task: str = "full",
) -> Finding:
    """A Cartesian pose (3x4) equals the target in what ``task`` controls."""
    pos, rot = pose_error(final, target, task)
    return Finding(
        pos <= tol_m and rot <= tol_rad,
        what,
        f"the target pose ({task}) within {tol_m:.3g} m and {tol_rad:.3g} rad",
        f"off by {pos:.3g} m and {rot:.3g} rad; position {_fmt(final[:, 3])}, "
        f"target {_fmt(target[:, 3])}",
        pos,
    )


# -- synchronised PTP -------------------------------------------------------------


def synchronised(
    trace: Trace,
    start: Sequence[float],
    target: Sequence[float],
    tol: MotionTolerances,
    what: str,
) -> Finding:
    """Every axis's normalised progress agrees in every sample (synchronised PTP).

    Axes that move less than a small displacement are left out: their
    progress is mostly noise. The allowance beyond PROGRESS_TOLERANCE is what
    the measurement explains: the axes of one sample come from one call, so
    the link's timing moves them together; an arm may read its axes up to a
    command cycle apart (:attr:`MotionTolerances.staleness_s`), over which a
    trapezoid's progress runs at most 2 / duration; and the feedback noise
    over the shortest moving axis's travel.
    """
    start_a = np.asarray(start, dtype=float)
    delta = np.asarray(target, dtype=float) - start_a
    moving = np.nonzero(np.abs(delta) >= SYNC_MIN_DISPLACEMENT_RAD)[0]
    if len(moving) < 2:
        return Finding(True, what, "axes move together", "fewer than two axes moved")
    t, q = trace.joint_array(len(delta))
    window = motion_window(trace, len(delta), tol.departure)
    if len(t) < 2 or not window.moved:
        return Finding(
            False, what, "joint samples of a motion", "the joints never moved"
        )
    progress = (q[:, moving] - start_a[moving]) / delta[moving]
    duration = max(window.duration_s, tol.time_s)
    allowed = (
        PROGRESS_TOLERANCE
        + 2.0 * tol.staleness_s / duration
        + tol.noise / float(np.min(np.abs(delta[moving])))
    )
    spread = np.max(progress, axis=1) - np.min(progress, axis=1)
    worst = int(np.argmax(spread))
    return Finding(
        float(spread[worst]) <= allowed,
        what,
        f"every moving axis at the same fraction of its way (within {allowed:.3g})",
        f"at t+{t[worst] - t[0]:.3f} s axes {[int(i) + 1 for i in moving]} at "
        f"{_fmt(progress[worst])} of their way",
        float(spread[worst]),
    )


# -- straight line ----------------------------------------------------------------


def straight_line(
    trace: Trace,
    start: np.ndarray,
    target: np.ndarray,
    tol: MotionTolerances,
    what: str,
    orientation: bool = True,
) -> Finding:
    """Every pose sample lies on the segment start-target (MID.LIN.2) and, with
    ``orientation``, the orientation moves monotonically toward the target
    with a progress that agrees with the position's (MID.LIN.1)."""
    if len(trace.poses) < 2:
        return Finding(False, what, "pose samples during the motion", "none")
    a, b = start[:, 3], target[:, 3]
    dists = [segment_distance(s.position, a, b) for s in trace.poses]
    worst = int(np.argmax(dists))
    if dists[worst] > tol.path_m:
        return Finding(
            False,
            what,
            f"every sample within {tol.path_m:.3g} m of the segment "
            f"{_fmt(a)} -> {_fmt(b)}",
            f"{dists[worst]:.3g} m off at {_fmt(trace.poses[worst].position)}",
            dists[worst],
        )
    if not orientation:
        return Finding(
            True, what, "on the segment", f"largest deviation {dists[worst]:.3g} m"
        )
    total_rot = rotation_angle(start[:, :3], target[:, :3])
    length = float(np.linalg.norm(b - a))
    if total_rot <= tol.path_rad:
        bad = [
            rotation_angle(s.rotation, start[:, :3]) for s in trace.poses
        ]  # a pure translation keeps the orientation
        ok = max(bad) <= tol.path_rad + tol.reached_rot_rad
        return Finding(
            ok,
            what,
            f"the orientation kept within {tol.path_rad:.3g} rad",
            f"largest turn {max(bad):.3g} rad; largest deviation {dists[worst]:.3g} m",
            dists[worst],
        )
    remaining = np.array(
        [rotation_angle(s.rotation, target[:, :3]) for s in trace.poses]
    )
    rises = np.diff(remaining)
    if len(rises) and float(np.max(rises)) > tol.path_rad:
        i = int(np.argmax(rises))
        return Finding(
            False,
            what,
            "the remaining rotation to the target never grows",
            f"it grew by {rises[i]:.3g} rad at sample {i + 1}",
            float(rises[i]),
        )
    if length <= tol.path_m:
        return Finding(True, what, "orientation monotonic", "a pure rotation")
    rot_progress = 1.0 - remaining / total_rot
    pos_progress = np.array(
        [float(np.dot(s.position - a, b - a)) / length**2 for s in trace.poses]
    )
    # Progress runs at most 2 / duration; a sample's time uncertainty and the
    # two getters' separate instants are already one sample.
    lag = np.abs(rot_progress - pos_progress)
    allowed = PROGRESS_TOLERANCE + tol.path_rad / total_rot + tol.path_m / length
    i = int(np.argmax(lag))
    return Finding(
        float(lag[i]) <= allowed,
        what,
        f"orientation progress agrees with position progress within {allowed:.3g}",
        f"at sample {i + 1}: orientation {rot_progress[i]:.3g}, position "
        f"{pos_progress[i]:.3g} of the way; largest deviation {dists[worst]:.3g} m",
        float(lag[i]),
    )


# -- arc ------------------------------------------------------------------------


def on_arc(
    trace: Trace,
    start: np.ndarray,
    via: np.ndarray,
    target: np.ndarray,
    tol: MotionTolerances,
    what: str,
    plane_only: bool = False,
) -> Finding:
    """The positions lie on the arc start -> via -> target: near the circle,
    passing the via point, and running the right way (MID.CIRC.1).

    ``plane_only``: judge the XY projection (a 2-axis XY arm, MID.AXES.2).
    """

    def proj(p: np.ndarray) -> np.ndarray:
        return np.array([p[0], p[1], 0.0]) if plane_only else np.asarray(p, float)

    start, via, target = start[:, 3], via[:, 3], target[:, 3]
    circle = circle_through(proj(start), proj(via), proj(target))
    if circle is None:
        return Finding(False, what, "three points not on one line", "collinear points")
    pts = [proj(s.position) for s in trace.poses]
    if len(pts) < 2:
        return Finding(False, what, "pose samples during the motion", "none")
    dists = [circle.distance(p) for p in pts]
    worst = int(np.argmax(dists))
    if dists[worst] > tol.path_m:
        return Finding(
            False,
            what,
            f"every sample within {tol.path_m:.3g} m of the circle through start, "
            f"via and target (radius {circle.radius:.3g} m)",
            f"{dists[worst]:.3g} m off at {_fmt(pts[worst])}",
            dists[worst],
        )
    # Passing the via point: the nearest sample, allowing what the sampling
    # achieved leaves unseen. Between two samples a chord s apart the arm ran
    # an arc of angle θ = 2 asin(s / 2R); the via point on it is at most
    # 2R sin(θ / 4) from the nearer sample (its middle), which is more than
    # s / 2 on a curved arc.
    steps = [float(np.linalg.norm(b - a)) for a, b in zip(pts, pts[1:], strict=False)]
    via_p = proj(via)
    nearest = min(float(np.linalg.norm(p - via_p)) for p in pts)
    step = max(steps, default=0.0)
    theta = 2.0 * math.asin(min(1.0, step / (2.0 * circle.radius)))
    allowed_via = tol.path_m + 2.0 * circle.radius * math.sin(theta / 4.0)
    if nearest > allowed_via:
        return Finding(
            False,
            what,
            f"passes the via point {_fmt(via_p)} within {allowed_via:.3g} m",
            f"nearest sample {nearest:.3g} m away",
            nearest,
        )
    # Direction: the angle from the start grows from 0 to the target's.
    phi_t = circle.angle(proj(target))
    slack = tol.path_m / circle.radius
    angles = [circle.angle(p) for p in pts]
    # Samples just before the start may read a hair below 0 (near 2 pi).
    angles = [
        a - 2.0 * math.pi if a > phi_t + (2.0 * math.pi - phi_t) / 2 else a
        for a in angles
    ]
    back = [b - a for a, b in zip(angles, angles[1:], strict=False)]
    worst_back = min(back, default=0.0)
    beyond = max(angles) - phi_t
    ok = worst_back >= -slack and min(angles) >= -slack and beyond <= slack
    return Finding(
        ok,
        what,
        "the arc runs from the start through the via point to the target, "
        "never backwards",
        f"angles from {min(angles):.3g} to {max(angles):.3g} rad (target "
        f"{phi_t:.3g}), largest step back {-worst_back:.3g} rad; largest "
        f"deviation {dists[worst]:.3g} m, via missed by {nearest:.3g} m",
        dists[worst],
    )


# -- speeds and accelerations within their limits -----------------------------


def speed_within(
    estimate: Estimate,
    limits: Sequence[float],
    margin: float,
    what: str,
    unit: str,
) -> Finding:
    """Each channel's peak ≤ limit × (1 + margin) + its uncertainty."""
    lim = np.asarray(limits, dtype=float)
    if estimate.windows == 0:
        return Finding(
            False,
            what,
            "enough samples for a fit",
            "the motion was too short to fit",
            unjudged="the motion was too short for a fit window of samples: the "
            "estimate shows nothing either way; not judged",
        )
    allowed = lim * (1.0 + margin) + estimate.uncertainty
    over = estimate.peak - allowed
    i = int(np.argmax(over))
    return Finding(
        bool(np.all(over <= 0)),
        what,
        f"peak ≤ {_fmt(lim)} {unit} × {1 + margin:.3g} + uncertainty",
        f"peaks {estimate.describe(unit)} (channel {i + 1} allowed {allowed[i]:.4g})",
        float(np.max(estimate.peak / np.maximum(lim, 1e-300))),
    )


accel_within = speed_within  # the same comparison, for accelerations


def cruise_not_before(
    trace: Trace,
    axes: int,
    accel_time_s: float,
    tol: MotionTolerances,
    what: str,
    reach_fraction: float = 0.95,
) -> Finding:
    """The motion takes at least ``accel_time_s`` from its departure to reach
    ``reach_fraction`` of its peak speed (the acceleration time is honoured;
    meaningful for a motion that cruises). What the measurement allows is
    derived beside the estimator: :meth:`SpeedReached.least_conformant_s`."""
    reached = speed_reached(trace, axes, tol, reach_fraction, accel_time_s)
    if reached is None:
        return Finding(False, what, "a sampled motion", "no motion to fit")
    needed = reached.least_conformant_s(accel_time_s)
    took = reached.took_s
    return Finding(
        took >= needed,
        what,
        f"{reach_fraction:.0%} of the peak speed no sooner than "
        f"{accel_time_s:.3g} s × {reach_fraction:.2g} after departure (less "
        f"{reached.allowance_s(accel_time_s):.3g} s of measurement: the "
        "departure threshold's lag, the sampling at departure, the fits' speed "
        "uncertainty and the timestamps')",
        f"reached after {took:.3g} s (peak {reached.peak:.4g})",
        took,
    )


# -- state over a motion ---------------------------------------------------------


def moving_bit_over_motion(
    trace: Trace, axes: int, tol: MotionTolerances, what: str, last: bool = True
) -> Finding:
    """Bit 0x02 reads 1 in every state sample while the joints move and, when
    this is the ``last`` motion of the queue, 0 once they rest (after the
    state lag)."""
    window = motion_window(trace, axes, tol.departure)
    if not window.moved:
        return Finding(False, what, "a motion to watch", "the joints never moved")
    lag = tol.state_lag_s
    t_end = window.arrived if window.arrived is not None else trace.t_end
    during = trace.states_between(window.departed + lag, t_end - tol.time_s)
    # A clear reading counts only if it was taken before the motion can have
    # ended, whatever the calls' own durations: the getState call over before
    # the joint reading ahead of the one that showed the arrival began (the
    # arm arrived between the two).
    ahead = [j for j in trace.joints if j.t < t_end]
    earliest_end = ahead[-1].t - ahead[-1].half_s if ahead else t_end
    clear = [
        s
        for s in during
        if not s.bits & STATE_MOVING and s.t + s.half_s < earliest_end - tol.time_s
    ]
    if clear:
        return Finding(
            False,
            what,
            "bit 0x02 = 1 from the start of the motion to its end",
            f"0x{clear[0].bits:08x} at {clear[0].t - window.departed:.3f} s into a "
            f"{window.duration_s:.3f} s motion",
        )
    if last and window.arrived is not None:
        # ``arrived`` is when the joints came within the departure threshold
        # of their end; the arm covers that last stretch after it.
        settle_s = arrival_lag_s(trace, axes, tol)
        after = trace.states_between(window.arrived + lag + settle_s, trace.t_end)
        still = [s for s in after if s.bits & STATE_MOVING]
        if still:
            return Finding(
                False,
                what,
                f"bit 0x02 = 0 within {lag:.3f} s of the arm coming to rest "
                f"(seen {settle_s:.3f} s after the joints came within "
                f"{tol.departure:.2g} of their end)",
                f"0x{still[-1].bits:08x} {still[-1].t - window.arrived:.3f} s after",
            )
    return Finding(
        True,
        what,
        "bit 0x02 follows the motion",
        f"{len(during)} samples set during a {window.duration_s:.3f} s motion",
    )


def visits_in_order(
    trace: Trace, targets: Sequence[Sequence[float]], tolerance: float, what: str
) -> Finding:
    """The joints reach each target in turn (queued motions ran in order,
    each to its end before the next)."""
    if not targets:
        return Finding(True, what, "no targets", "none")
    t, q = trace.joint_array(len(targets[0]))
    index = 0
    reached_at: list[float] = []
    for k, target in enumerate(targets):
        err = np.max(np.abs(q[index:] - np.asarray(target)), axis=1)
        hits = np.nonzero(err <= tolerance)[0]
        if len(hits) == 0:
            closest = float(np.min(err)) if len(err) else math.inf
            return Finding(
                False,
                what,
                f"the targets reached in the order given, each within {tolerance:.3g}",
                f"target {k + 1} {_fmt(target)} never reached after target {k} "
                f"(closest {closest:.3g})",
                float(k),
                _hiding_gap(t, q, tolerance),
            )
        index += int(hits[0])
        reached_at.append(float(t[index]) - float(t[0]))
    return Finding(
        True,
        what,
        "the targets reached in order",
        "reached at " + ", ".join(f"{x:.3f}" for x in reached_at) + " s",
    )


# A pause in the sampling this many times its median period, across which the
# joints moved more than the tolerance, may hide a visit (a stalled host).
SAMPLING_GAP_FACTOR = 4.0


def _hiding_gap(t, q, tolerance: float) -> str:
    """Why targets not all seen reached in order may still have been (else
    ""): a gap in the sampling across which the joints moved. A visit may
    have fallen in it, and a later pass through that target (the way back
    crosses it) then looks like the visit. The case is an error, never a
    pass: a stall proves nothing either way."""
    if len(t) < 3:
        return ""
    period = float(np.median(np.diff(t)))
    for j in range(len(t) - 1):
        gap = float(t[j + 1] - t[j])
        moved = float(np.max(np.abs(q[j + 1] - q[j])))
        if gap > SAMPLING_GAP_FACTOR * period and moved > tolerance:
            return (
                f"no joint sample for {gap:.3f} s (the sampling's median period "
                f"{period:.4f} s) while the joints moved {moved:.3g}: a visit "
                "may have fallen in that gap (the host stalled the sampling); "
                "not judged"
            )
    return ""


def stayed_in_box(
    trace: Trace, box: Sequence[tuple[float, float]], tol_m: float, what: str
) -> Finding:
    """Every position sample lies inside the box [(lo, hi)] x, y, z."""
    if not trace.poses:
        return Finding(False, what, "pose samples", "none")
    worst, where = 0.0, None
    for s in trace.poses:
        for i, (lo, hi) in enumerate(box):
            out = max(lo - float(s.position[i]), float(s.position[i]) - hi)
            if out > worst:
                worst, where = out, s.position
    return Finding(
        worst <= tol_m,
        what,
        f"the control point inside {[tuple(round(v, 4) for v in b) for b in box]} "
        f"within {tol_m:.3g} m",
        "inside" if where is None else f"{worst:.3g} m outside at {_fmt(where)}",
        worst,
    )
