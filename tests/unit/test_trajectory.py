"""Property tests of the reference arm's trajectories (pure, fast)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reference_impl import trajectory as tj

FAST = settings(max_examples=60, deadline=None, derandomize=True)
GRID_POINTS = 2001
# Finite differences on a dense grid see the law exactly up to rounding.
RATE_SLACK = 1e-6

speeds = st.floats(0.05, 5.0)
accel_times = st.floats(0.01, 1.0)
distances = st.floats(1e-4, 5.0)
ratios = st.floats(0.01, 1.0)


def _grid(duration_s: float) -> np.ndarray:
    return np.linspace(0.0, duration_s, GRID_POINTS)


def _rates(values: np.ndarray, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    dt = times[1] - times[0]
    vel = np.diff(values, axis=0) / dt
    acc = np.diff(vel, axis=0) / dt
    return vel, acc


@FAST
@given(d=distances, v_max=speeds, accel_time=accel_times)
def test_rest_to_rest_law_is_the_analytic_minimum(d, v_max, accel_time):
    law = tj.min_time_law(0.0, d, v_max, v_max / accel_time)
    expected = tj.trapezoid_duration_s(d, v_max, accel_time)
    assert law.duration_s == pytest.approx(expected, rel=1e-9)
    assert law.at(0.0) == (0.0, 0.0)
    assert law.at(law.duration_s) == (d, 0.0)  # exact
    t = _grid(law.duration_s)
    s = np.array([law.at(x)[0] for x in t])
    vel, acc = _rates(s, t)
    assert np.all(np.diff(s) >= -1e-15)
    assert np.max(vel) <= v_max * (1 + RATE_SLACK)
    # Second differences straddle phase switches: allow one grid step's blur.
    assert np.max(np.abs(acc)) <= (v_max / accel_time) * (1 + 1e-3)
    # The law's own speed agrees with the positions it gives.
    sdot = np.array([law.at(x)[1] for x in t])
    assert np.max(sdot) <= v_max * (1 + 1e-12)


@FAST
@given(d=distances, v_max=speeds, accel_time=accel_times, frac=st.floats(0, 1))
def test_time_at_inverts_the_law(d, v_max, accel_time, frac):
    law = tj.min_time_law(0.0, d, v_max, v_max / accel_time)
    t = frac * law.duration_s
    s = law.at(t)[0]
    back = law.time_at(s)
    assert back is not None
    assert law.at(back)[0] == pytest.approx(s, abs=1e-9 * max(d, 1.0))


axes = st.integers(1, 7)


@st.composite
def ptp_cases(draw):
    n = draw(axes)
    q0 = np.array(draw(st.lists(st.floats(-3, 3), min_size=n, max_size=n)))
    dq = np.array(draw(st.lists(st.floats(-3, 3), min_size=n, max_size=n)))
    # At least one axis moves noticeably.
    k = draw(st.integers(0, n - 1))
    dq[k] = math.copysign(max(abs(dq[k]), 0.01), dq[k] if dq[k] else 1.0)
    vmax = np.array(draw(st.lists(speeds, min_size=n, max_size=n)))
    return q0, q0 + dq, vmax, draw(ratios), draw(accel_times)


@FAST
@given(case=ptp_cases())
def test_ptp_is_synchronised_minimal_and_within_limits(case):
    q0, q1, vmax, ratio, accel_time = case
    path = tj.JointPath(q0, q1)
    sdot, sddot = tj.ptp_limits(path, vmax, ratio, accel_time)
    motion = tj.Motion(path, sdot, sddot)
    law = motion.law()
    dq = np.abs(q1 - q0)
    moving = dq > 1e-12
    per_axis = [
        tj.trapezoid_duration_s(d, ratio * v, accel_time)
        for d, v in zip(dq[moving], vmax[moving], strict=True)
    ]
    assert law.duration_s == pytest.approx(max(per_axis), rel=1e-9)
    t = _grid(law.duration_s)
    q = np.array([path.q(law.at(x)[0]) for x in t])
    np.testing.assert_array_equal(path.q(law.at(law.duration_s)[0]), q1)
    np.testing.assert_array_equal(q[0], q0)
    vel, acc = _rates(q, t)
    assert np.all(np.max(np.abs(vel), axis=0) <= ratio * vmax * (1 + RATE_SLACK))
    assert np.all(
        np.max(np.abs(acc), axis=0) <= ratio * vmax / accel_time * (1 + 1e-3) + 1e-9
    )
    progress = (q[:, moving] - q0[moving]) / (q1[moving] - q0[moving])
    # Progress of a tiny move is only as exact as the positions it divides:
    # a few ulps of the position over the axis's travel.
    scale = np.maximum(np.abs(q0[moving]), np.abs(q1[moving]))
    ulps = 8 * np.finfo(float).eps * scale / dq[moving]
    assert np.max(np.ptp(progress, axis=1)) < 1e-9 + 2 * np.max(ulps)


@FAST
@given(
    d=distances,
    v_max=speeds,
    accel_time=accel_times,
    pause_frac=st.floats(0, 1),
    resume_early=st.booleans(),
)
def test_pause_then_resume_reaches_the_original_target(
    d, v_max, accel_time, pause_frac, resume_early
):
    accel = v_max / accel_time
    law = tj.min_time_law(0.0, d, v_max, accel)
    t_pause = pause_frac * law.duration_s
    halt = tj.stop_law(law, t_pause)
    assert halt.s_end <= d
    assert halt.at(halt.duration_s)[1] == 0.0
    if resume_early and halt.duration_s > 0:
        s, v = halt.at(0.5 * halt.duration_s)  # resumed while still braking
    else:
        s, v = halt.s_end, 0.0
    resumed = tj.min_time_law(s, d, v_max, accel, v0=v)
    assert resumed.at(resumed.duration_s) == (d, 0.0)
    t = _grid(resumed.duration_s)
    sv = np.array([resumed.at(x) for x in t])
    assert np.max(sv[:, 1]) <= v_max * (1 + 1e-12)
    if resumed.duration_s > 0:
        _, acc = _rates(sv[:, 0], t)
        assert np.max(np.abs(acc)) <= accel * (1 + 1e-3) + 1e-9
    assert resumed.at(0.0)[0] == pytest.approx(s)


@FAST
@given(d=distances, v_max=speeds, accel_time=accel_times, frac=st.floats(0, 1))
def test_stop_ends_at_rest_with_the_same_deceleration(d, v_max, accel_time, frac):
    accel = v_max / accel_time
    law = tj.min_time_law(0.0, d, v_max, accel)
    t_stop = frac * law.duration_s
    s0, v0 = law.at(t_stop)
    stop = tj.stop_law(law, t_stop)
    assert stop.at(0.0)[0] == pytest.approx(s0)
    s_end, v_end = stop.at(stop.duration_s + 1.0)
    assert v_end == 0.0
    assert s0 <= s_end <= d
    assert stop.duration_s == pytest.approx(v0 / accel, rel=1e-6, abs=1e-9)


def _random_rotation(vec: list[float]) -> np.ndarray:
    return tj.so3_exp(np.array(vec))


rotvecs = st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3)
points = st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3)


@FAST
@given(p0=points, p1=points, r0=rotvecs, r1=rotvecs, s=st.floats(0, 1))
def test_line_stays_on_the_segment_and_turns_monotonically(p0, p1, r0, r1, s):
    a = tj.pose(_random_rotation(r0), np.array(p0))
    b = tj.pose(_random_rotation(r1), np.array(p1))
    line = tj.LineGeometry(a, b)
    np.testing.assert_array_equal(line.pose_at(0.0), a)
    np.testing.assert_array_equal(line.pose_at(1.0), b)
    p = line.pose_at(s)
    expected = np.array(p0) + s * (np.array(p1) - np.array(p0))
    np.testing.assert_allclose(p[:3, 3], expected, atol=1e-12)
    # Orientation: the angle still to turn shrinks in step with the position.
    remaining = np.linalg.norm(tj.so3_log(p[:3, :3].T @ b[:3, :3]))
    assert remaining == pytest.approx((1 - s) * line.angle_rad, abs=1e-6)


@st.composite
def arcs(draw):
    center = np.array(draw(points))
    radius = draw(st.floats(0.05, 1.0))
    normal = np.array(draw(st.lists(st.floats(-1, 1), min_size=3, max_size=3)))
    if np.linalg.norm(normal) < 0.1:
        normal = np.array([0.0, 0.0, 1.0])
    normal /= np.linalg.norm(normal)
    e1 = np.cross(normal, [1.0, 0.0, 0.0])
    if np.linalg.norm(e1) < 0.1:
        e1 = np.cross(normal, [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(normal, e1)
    a_via = draw(st.floats(0.1, 3.0))
    a_end = draw(st.floats(a_via + 0.1, 6.1))

    def at(angle: float) -> np.ndarray:
        return center + radius * (math.cos(angle) * e1 + math.sin(angle) * e2)

    return center, radius, at(0.0), at(a_via), at(a_end), a_via / a_end


@FAST
@given(arc=arcs(), r0=rotvecs, r1=rotvecs)
def test_arc_lies_on_the_circle_and_passes_the_via_point(arc, r0, r1):
    center, radius, p0, pv, p1, via_frac = arc
    start = tj.pose(_random_rotation(r0), p0)
    target = tj.pose(_random_rotation(r1), p1)
    geom = tj.ArcGeometry(start, pv, target)
    assert geom.radius_m == pytest.approx(radius, rel=1e-6)
    np.testing.assert_allclose(geom.center, center, atol=1e-6)
    assert geom.via_s == pytest.approx(via_frac, rel=1e-6)
    np.testing.assert_allclose(geom.pose_at(geom.via_s)[:3, 3], pv, atol=1e-6)
    np.testing.assert_array_equal(geom.pose_at(1.0), target)
    for s in np.linspace(0, 1, 50):
        dist = np.linalg.norm(geom.pose_at(float(s))[:3, 3] - center)
        assert dist == pytest.approx(radius, rel=1e-6)


def test_degenerate_arcs_are_refused():
    start = tj.pose(np.eye(3), np.zeros(3))
    with pytest.raises(tj.PlanningError, match="one line"):
        tj.ArcGeometry(start, np.array([0.1, 0, 0]), tj.pose(np.eye(3), [0.2, 0, 0]))
    with pytest.raises(tj.PlanningError, match="coincide"):
        tj.ArcGeometry(start, np.zeros(3), tj.pose(np.eye(3), [0.2, 0.1, 0]))


# A planar two-link arm (unit links) gives the Cartesian sampler a real IK.
def _fk2(q: np.ndarray) -> np.ndarray:
    x = math.cos(q[0]) + math.cos(q[0] + q[1])
    y = math.sin(q[0]) + math.sin(q[0] + q[1])
    return np.array([x, y, 0.0])


def _ik2(p: np.ndarray) -> np.ndarray | None:
    r2 = p[0] ** 2 + p[1] ** 2
    c2 = (r2 - 2.0) / 2.0
    if abs(c2) > 1.0:
        return None
    q2 = math.acos(c2)  # elbow one way only: a continuous branch
    q1 = math.atan2(p[1], p[0]) - math.atan2(math.sin(q2), 1.0 + math.cos(q2))
    return np.array([q1, q2])


@FAST
@given(
    a=st.tuples(st.floats(0.6, 1.6), st.floats(-0.8, 0.8)),
    b=st.tuples(st.floats(0.6, 1.6), st.floats(-0.8, 0.8)),
)
def test_sampled_line_follows_the_segment_closely(a, b):
    start = tj.pose(np.eye(3), np.array([a[0], a[1], 0.0]))
    target = tj.pose(np.eye(3), np.array([b[0], b[1], 0.0]))
    line = tj.LineGeometry(start, target)

    def solve(s, seed):
        return _ik2(line.pose_at(s)[:3, 3])

    def deviation(s, q):
        return float(np.linalg.norm(_fk2(q) - line.pose_at(s)[:3, 3])), 0.0

    q0 = _ik2(start[:3, 3])
    path = tj.sample_path(solve, deviation, q0, tj.initial_grid_size(line))
    for s in np.linspace(0, 1, 400):
        err = np.linalg.norm(_fk2(path.q(float(s))) - line.pose_at(float(s))[:3, 3])
        # Linear joint interpolation bulges at most at midpoints (checked there).
        assert err <= 2 * tj.PATH_TOLERANCE_M
    np.testing.assert_allclose(_fk2(path.q(1.0)), target[:3, 3], atol=1e-12)


def test_sampler_refuses_an_unreachable_path():
    start = tj.pose(np.eye(3), np.array([1.5, 0.0, 0.0]))
    target = tj.pose(np.eye(3), np.array([3.0, 0.0, 0.0]))  # beyond reach 2
    line = tj.LineGeometry(start, target)
    with pytest.raises(tj.PlanningError, match="unreachable"):
        tj.sample_path(
            lambda s, seed: _ik2(line.pose_at(s)[:3, 3]),
            lambda s, q: (0.0, 0.0),
            _ik2(start[:3, 3]),
            10,
        )


@FAST
@given(q0=st.floats(-1, 0.4), q1=st.floats(0.6, 2.0))
def test_first_exit_stops_just_inside_the_limit(q0, q1):
    limit = 0.5
    path = tj.JointPath(np.array([q0]), np.array([q1]))
    s = tj.first_exit(path, lambda q: q[0] <= limit)
    assert s is not None
    assert path.q(s)[0] <= limit
    assert limit - path.q(s)[0] < 1e-9
    # A path that starts outside is not stopped for being there.
    back = tj.JointPath(np.array([q1]), np.array([q0]))
    assert tj.first_exit(back, lambda q: q[0] <= limit) is None


def test_zero_length_motion_takes_no_time():
    q = np.array([0.1, 0.2])
    path = tj.JointPath(q, q.copy())
    sdot, sddot = tj.ptp_limits(path, [1.0, 1.0], 0.5, 0.1)
    law = tj.Motion(path, sdot, sddot).law()
    assert law.duration_s == 0.0
    np.testing.assert_array_equal(path.q(law.at(0.0)[0]), q)


def test_so3_log_and_exp_are_inverse_up_to_pi():
    for vec in ([0.0, 0.0, 0.0], [0.3, -0.2, 0.1], [0.0, math.pi - 1e-9, 0.0]):
        v = np.array(vec)
        np.testing.assert_allclose(tj.so3_log(tj.so3_exp(v)), v, atol=1e-6)


def _first_exit_point_by_point(path: tj.Path, inside) -> float | None:
    """first_exit as it was before the batch scan: one call per grid point."""
    grid = tj.scan_grid(path)
    was_inside = inside(path.q(float(grid[0])))
    s_in = float(grid[0])
    for s in grid[1:]:
        now_inside = inside(path.q(float(s)))
        if was_inside and not now_inside:
            lo, hi = s_in, float(s)
            for _ in range(tj.LIMIT_BISECT_STEPS):
                mid = 0.5 * (lo + hi)
                if inside(path.q(mid)):
                    lo = mid
                else:
                    hi = mid
            return lo
        was_inside = now_inside
        if now_inside:
            s_in = float(s)
    return None


joint_vectors = st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3)


@FAST
@given(
    q0=joint_vectors, q1=joint_vectors, limit=st.floats(-1.0, 1.0), k=st.integers(3, 40)
)
def test_the_batch_scan_answers_as_the_point_by_point_scan(q0, q1, limit, k):
    """q_many gives q's values, bit for bit, and first_exit with the grid
    judged at once stops where the scan one point at a time stops."""
    line = tj.JointPath(np.array(q0), np.array(q1))
    s_grid = np.union1d([0.0, 1.0], np.sort(np.random.default_rng(k).random(k)))
    q_grid = np.cumsum(np.random.default_rng(k + 1).normal(0, 0.3, (len(s_grid), 3)), 0)
    sampled = tj.SampledPath(s_grid, q_grid + np.array(q0))

    def inside(q: np.ndarray) -> bool:
        return bool(q[1] <= limit and q[2] >= -limit - 1.0)

    for path in (line, sampled):
        grid = tj.scan_grid(path)
        many = path.q_many(grid)
        assert np.array_equal(many, np.array([path.q(float(s)) for s in grid]))
        flags = (many[:, 1] <= limit) & (many[:, 2] >= -limit - 1.0)
        assert tj.first_exit(
            path, inside, grid=grid, inside_grid=flags
        ) == _first_exit_point_by_point(path, inside)
        assert tj.first_exit(path, inside) == _first_exit_point_by_point(path, inside)
