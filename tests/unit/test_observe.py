"""Watching a motion (conformance.suite.sampling, link_timing, geometry,
estimators, motion_checks): the sampler over a stand-in arm, and every check
on synthetic traces whose truth is known (a trapezoid, a line, an arc)."""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np
import pytest

from conformance.link.records import Recorder, SampleRecord
from conformance.spec.tolerances import Timing
from conformance.spec.vocabulary import STATE_MOVING, ReplyClass
from conformance.suite.estimators import (
    SpeedReached,
    fastest_ptp_duration_s,
    motion_window,
    peak_accel_joint,
    peak_speed_joint,
    reach_window_s,
    speed_reached,
)
from conformance.suite.geometry import circle_through, pose_error
from conformance.suite.link_timing import LinkStats, MotionTolerances
from conformance.suite.motion_checks import (
    accel_within,
    cruise_not_before,
    moving_bit_over_motion,
    on_arc,
    reached_joint,
    speed_within,
    stayed_in_box,
    straight_line,
    synchronised,
    visits_in_order,
)
from conformance.suite.sampling import (
    JointSample,
    PoseSample,
    Sampler,
    StateSample,
    Trace,
)

CYCLE_S = 0.002
TIMING = Timing(cmd_cycle_s=CYCLE_S)
LINK = LinkStats(
    rtt_median_s=2e-4, rtt_p95_s=4e-4, sample_period_s=CYCLE_S, sample_jitter_s=1e-4
)
TOL = MotionTolerances(TIMING, LINK, noise=1e-6)
V_MAX = 0.5  # rad/s
ACCEL_TIME_S = 0.1


def trapezoid(
    distance: float,
    t: np.ndarray,
    v: float = V_MAX,
    accel_time_s: float = ACCEL_TIME_S,
) -> np.ndarray:
    """Position along a trapezoid of ``distance`` at ``v`` reached in
    ``accel_time_s``, started at t = 0."""
    a = v / accel_time_s
    t_acc = accel_time_s
    d_acc = 0.5 * a * t_acc**2
    t_cruise = (distance - 2 * d_acc) / v
    total = 2 * t_acc + t_cruise
    out = np.empty_like(t)
    for i, x in enumerate(t):
        if x <= 0:
            out[i] = 0.0
        elif x < t_acc:
            out[i] = 0.5 * a * x * x
        elif x < t_acc + t_cruise:
            out[i] = d_acc + v * (x - t_acc)
        elif x < total:
            r = total - x
            out[i] = distance - 0.5 * a * r * r
        else:
            out[i] = distance
    return out


def times(duration_s: float, jitter_s: float = 0.0, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.arange(-0.02, duration_s + 0.15, CYCLE_S)
    return t + rng.uniform(-jitter_s, jitter_s, len(t))


def joint_trace(t: np.ndarray, q: np.ndarray, states=None) -> Trace:
    trace = Trace(t_start=float(t[0]), t_end=float(t[-1]))
    trace.joints = [
        JointSample(float(x), tuple(row)) for x, row in zip(t, q, strict=True)
    ]
    if states is not None:
        trace.states = [
            StateSample(float(x), int(b)) for x, b in zip(t, states, strict=True)
        ]
    return trace


def pose_trace(t: np.ndarray, positions: np.ndarray, rotations=None) -> Trace:
    trace = Trace(t_start=float(t[0]), t_end=float(t[-1]))
    for i, (x, p) in enumerate(zip(t, positions, strict=True)):
        rot = np.eye(3) if rotations is None else rotations[i]
        pose = np.hstack([rot, np.asarray(p, float).reshape(3, 1)])
        trace.poses.append(PoseSample(float(x), pose, 0.0, 0))
    return trace


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


# -- PTP: reached, synchronised, speed, acceleration ------------------------------


def ptp(distances=(0.15, 0.3), jitter_s=1e-4, lag_axis_s=0.0):
    total = ACCEL_TIME_S * 2 + (max(distances) - V_MAX * ACCEL_TIME_S) / V_MAX
    t = times(total, jitter_s)
    # Synchronised: every axis follows the slowest one's law, scaled.
    law = trapezoid(max(distances), t) / max(distances)
    cols = [law * d for d in distances]
    if lag_axis_s:
        cols[0] = (
            trapezoid(max(distances), t - lag_axis_s) / max(distances) * (distances[0])
        )
    return t, np.stack(cols, axis=1)


def test_reached_and_synchronised_on_a_synchronised_ptp():
    t, q = ptp()
    trace = joint_trace(t, q)
    assert reached_joint(trace, [0.15, 0.3], TOL.reached_rad, "ptp").ok
    assert not reached_joint(trace, [0.15, 0.31], TOL.reached_rad, "ptp").ok
    assert synchronised(trace, [0, 0], [0.15, 0.3], TOL, "ptp").ok


def test_an_axis_that_starts_late_is_not_synchronised():
    t, q = ptp(lag_axis_s=0.05)
    finding = synchronised(joint_trace(t, q), [0, 0], [0.15, 0.3], TOL, "ptp")
    assert not finding.ok
    assert "of their way" in finding.actual


def test_synchronised_needs_a_motion():
    t = times(0.2)
    trace = joint_trace(t, np.zeros((len(t), 2)))
    assert not synchronised(trace, [0, 0], [0.15, 0.3], TOL, "ptp").ok


def test_peak_speed_by_fits_matches_the_cruise_speed():
    t, q = ptp(distances=(0.3,))
    est = peak_speed_joint(joint_trace(t, q), 1, TOL)
    assert est.windows > 5
    assert abs(est.peak[0] - V_MAX) <= 0.01 * V_MAX
    # The fits' own error and the feedback's staleness drifting by a cycle
    # across the window (estimators.Fit).
    staleness = TOL.staleness_s / TOL.fit_window_s
    assert est.uncertainty[0] < (0.02 + staleness) * V_MAX
    assert speed_within(est, [V_MAX], 0.05, "speed", "rad/s").ok
    assert not speed_within(est, [0.8 * V_MAX], 0.05, "speed", "rad/s").ok


def test_peak_acceleration_and_cruise_time():
    t, q = ptp(distances=(0.3,))
    trace = joint_trace(t, q)
    est = peak_accel_joint(trace, 1, TOL)
    limit = V_MAX / ACCEL_TIME_S
    assert abs(est.peak[0] - limit) <= 0.1 * limit
    assert accel_within(est, [limit], 0.05, "accel", "rad/s2").ok
    assert not accel_within(est, [0.5 * limit], 0.05, "accel", "rad/s2").ok
    assert cruise_not_before(trace, 1, ACCEL_TIME_S, TOL, "accel").ok
    # An arm that reached cruise in a third of the time breaks it.
    assert not cruise_not_before(trace, 1, 3 * ACCEL_TIME_S, TOL, "accel").ok


def test_noise_widens_the_speed_uncertainty():
    t, q = ptp(distances=(0.3,))
    noisy = q + np.random.default_rng(3).normal(0, 1e-4, q.shape)
    clean = peak_speed_joint(joint_trace(t, q), 1, TOL)
    rough = peak_speed_joint(joint_trace(t, noisy), 1, TOL)
    assert rough.uncertainty[0] > clean.uncertainty[0]


def test_fastest_ptp_duration():
    # Cruising: d / v + accel time; triangular: 2 sqrt(d / a).
    assert fastest_ptp_duration_s([0.3], [0.5], 0.1) == pytest.approx(0.7)
    assert fastest_ptp_duration_s([0.01], [0.5], 0.1) == pytest.approx(
        2 * math.sqrt(0.01 / 5.0)
    )
    assert fastest_ptp_duration_s([0.0, 0.3], [0.5, 1.0], 0.1) == pytest.approx(0.4)


# -- time to cruise: the allowance follows the estimator ---------------------------

# Acceleration times a conformant arm may be set to (s), and cruise speeds
# (rad/s): a heavy arm's slow ramp is the hard case for the departure
# detector, whose lag grows as √(threshold × accel time / speed).
CRUISE_ACCEL_TIMES_S = (0.05, 0.2, 2.0, 11.0)
CRUISE_SPEEDS_RAD_S = (V_MAX, 0.03)
# The motions cruise for this share of their acceleration time.
CRUISE_SHARE = 0.5
# A conformant ramp passes by at least this (s): a few samples, not luck.
CRUISE_MIN_MARGIN_S = 3 * CYCLE_S


def cruising_trace(accel_time_s: float, v: float, reach_in_s: float) -> Trace:
    """One axis on a trapezoid at ``v`` that reaches it in ``reach_in_s`` and
    cruises for CRUISE_SHARE × ``accel_time_s``, sampled every cycle with
    jitter."""
    distance = v * (reach_in_s + CRUISE_SHARE * accel_time_s)
    t = times(2 * reach_in_s + CRUISE_SHARE * accel_time_s, jitter_s=1e-4)
    q = trapezoid(distance, t, v, accel_time_s=reach_in_s)
    return joint_trace(t, q[:, None])


@pytest.mark.parametrize("accel_time_s", CRUISE_ACCEL_TIMES_S)
@pytest.mark.parametrize("v", CRUISE_SPEEDS_RAD_S)
def test_an_exact_ramp_reaches_cruise_in_time_with_margin(accel_time_s, v):
    """The old fixed allowance (two time uncertainties and half a window,
    14 ms here) accused the exact ramps of 11 s at 0.5 rad/s and of 2 s and
    11 s at 0.03 rad/s: the departure detector alone lags them by 30, 52
    and 121 ms."""
    trace = cruising_trace(accel_time_s, v, accel_time_s)
    finding = cruise_not_before(trace, 1, accel_time_s, TOL, "ramp")
    assert finding.ok, f"{finding.expected}; {finding.actual}"
    reached = speed_reached(trace, 1, TOL, 0.95, accel_time_s)
    margin = reached.took_s - reached.least_conformant_s(accel_time_s)
    assert margin >= CRUISE_MIN_MARGIN_S
    lag_s = math.sqrt(2 * TOL.departure * accel_time_s / v)
    assert reached.allowance_s(accel_time_s) >= lag_s


@pytest.mark.parametrize("accel_time_s", CRUISE_ACCEL_TIMES_S[1:])
@pytest.mark.parametrize("v", CRUISE_SPEEDS_RAD_S)
def test_a_ramp_shorter_than_the_accel_time_is_caught(accel_time_s, v):
    """No allowance wider than the estimator explains: the ramp in half the
    time (the accel_time_ignored fault) is caught at every acceleration
    time the window resolves, and one in 0.8 of it from 2 s on."""
    for share in (0.5, 0.8) if accel_time_s >= 2.0 else (0.5,):
        trace = cruising_trace(accel_time_s, v, share * accel_time_s)
        assert not cruise_not_before(trace, 1, accel_time_s, TOL, "ramp").ok, share


def test_the_reach_window_balances_its_span_against_the_jitter():
    u = TOL.sample_time_bound_s(LINK.rtt_median_s / 2)
    c = TOL.staleness_s
    assert reach_window_s(TOL, 0.95, 0.05) == TOL.fit_window_s
    wide = reach_window_s(TOL, 0.95, 11.0)
    assert wide == pytest.approx(math.sqrt(8 * 0.95 * (u + c / 3) * 11.0))
    # At that span the two costs of the window are equal (the sum's minimum).
    assert 3 * wide / 4 == pytest.approx(2 * 0.95 * (3 * u + c) * 11.0 / wide)


def test_least_conformant_time_term_by_term():
    reached = SpeedReached(
        fraction=0.95,
        departed=1.004,
        still_until=1.002,
        reached=5.0,
        peak=0.1,
        peak_high=0.102,
        reached_speed_low=0.093,
        threshold=2e-5,
        time_s=0.003,
        departure_time_s=0.004,
        window_s=0.1,
    )
    a = 0.102 / 4.0
    expected = (0.093 - math.sqrt(2 * a * 2e-5)) / a - 0.002 - 0.004 - 0.003
    assert reached.least_conformant_s(4.0) == pytest.approx(expected)
    assert reached.allowance_s(4.0) == pytest.approx(0.95 * 4.0 - expected)
    assert reached.took_s == pytest.approx(3.996)
    # No bound on the peak speed: nothing can be judged, nothing is accused.
    unbounded = dataclasses.replace(reached, peak_high=math.inf)
    assert unbounded.least_conformant_s(4.0) == -math.inf


# -- state bits and order ---------------------------------------------------------


def test_moving_bit_over_a_motion():
    t, q = ptp()
    window = motion_window(joint_trace(t, q), 2, TOL.departure)
    moving = [(window.departed - 0.004 <= x <= window.arrived) for x in t]
    good = [0x03 if m else 0x01 for m in moving]
    assert moving_bit_over_motion(joint_trace(t, q, good), 2, TOL, "bit").ok
    mid = len(t) // 2
    dropped = [0x01 if i == mid else b for i, b in enumerate(good)]
    assert not moving_bit_over_motion(joint_trace(t, q, dropped), 2, TOL, "b").ok
    stuck = [0x03 if x >= window.departed - 0.004 else 0x01 for x in t]
    finding = moving_bit_over_motion(joint_trace(t, q, stuck), 2, TOL, "bit")
    assert not finding.ok and "0x02 = 0" in finding.expected


def test_visits_in_order():
    t = times(0.6)
    law = np.clip(t / 0.3, 0, 1)
    back = np.clip((t - 0.3) / 0.3, 0, 1)
    q = (0.2 * law - 0.3 * back).reshape(-1, 1)
    trace = joint_trace(t, q)
    assert visits_in_order(trace, [[0.2], [-0.1]], 1e-3, "order").ok
    assert not visits_in_order(trace, [[-0.1], [0.2]], 1e-3, "order").ok


def test_a_visit_hidden_by_a_sampling_stall_is_not_judged():
    """The host stalled the sampler for 80 ms as the arm turned at the first
    target: no sample within tolerance of it, yet it was visited. That is no
    evidence of a wrong order; an arm that stops short is still a failure."""
    t = times(0.6)
    law = np.clip(t / 0.3, 0, 1)
    back = np.clip((t - 0.3) / 0.3, 0, 1)
    q = (0.2 * law - 0.3 * back).reshape(-1, 1)
    keep = (t < 0.26) | (t > 0.34)
    stalled = joint_trace(t[keep], q[keep])
    finding = visits_in_order(stalled, [[0.2], [-0.1]], 1e-3, "order")
    assert not finding.ok and "stalled" in finding.unjudged
    short = joint_trace(t, np.minimum(q, 0.15))
    finding = visits_in_order(short, [[0.2], [-0.1]], 1e-3, "order")
    assert not finding.ok and not finding.unjudged
    # The way out to 0.2 passes 0.1 in a stall; the way back passes 0.1 again
    # and looks like its visit, so 0.2 seems never reached after it.
    out = np.clip(t / 0.3, 0, 1) * 0.2 - np.clip((t - 0.3) / 0.3, 0, 1) * 0.2
    hidden = (t < 0.1) | (t > 0.2)
    trace = joint_trace(t[hidden], out[hidden].reshape(-1, 1))
    finding = visits_in_order(trace, [[0.1], [0.2], [0.0]], 1e-3, "order")
    assert not finding.ok and "stalled" in finding.unjudged


# -- line and arc ------------------------------------------------------------------


def test_straight_line_with_orientation():
    t = times(0.4)
    s = np.clip(t / 0.4, 0, 1)
    a, b = np.array([0.5, 0.0, 0.5]), np.array([0.5, 0.1, 0.45])
    positions = a + s[:, None] * (b - a)
    rotations = [rot_z(0.3 * x) for x in s]
    trace = pose_trace(t, positions, rotations)
    start = np.hstack([np.eye(3), a.reshape(3, 1)])
    target = np.hstack([rot_z(0.3), b.reshape(3, 1)])
    assert straight_line(trace, start, target, TOL, "line").ok
    bowed = positions + np.sin(np.pi * s)[:, None] * np.array([0.0, 0.0, 0.005])
    assert not straight_line(
        pose_trace(t, bowed, rotations), start, target, TOL, "line"
    ).ok
    # Orientation done at the start, position at the end: progress disagrees.
    early = [rot_z(0.3 * min(1.0, 3 * x)) for x in s]
    finding = straight_line(pose_trace(t, positions, early), start, target, TOL, "l")
    assert not finding.ok and "progress" in finding.expected


def arc_points(phi_end: float, via_phi: float, n_t: np.ndarray, reverse=False):
    centre, r = np.array([0.4, 0.0, 0.3]), 0.05
    sign = -1.0 if reverse else 1.0

    def at(phi):
        return centre + r * np.array([math.cos(phi), math.sin(phi), 0.0])

    positions = np.array([at(sign * phi_end * x) for x in n_t])
    return at(0.0), at(via_phi), at(phi_end), positions


def test_arc_through_the_via_point():
    t = times(0.4)
    s = np.clip(t / 0.4, 0, 1)
    p0, via, pt, positions = arc_points(2.0, 1.0, s)
    poses = [np.hstack([np.eye(3), p.reshape(3, 1)]) for p in (p0, via, pt)]
    trace = pose_trace(t, positions)
    assert on_arc(trace, *poses, TOL, "arc").ok
    # The long way round: away from the via point, the other direction.
    _, _, _, reverse = arc_points(2 * math.pi - 2.0, 1.0, s, reverse=True)
    assert not on_arc(pose_trace(t, reverse, None), *poses, TOL, "arc").ok
    # A straight chord misses the circle.
    chord = p0 + s[:, None] * (pt - p0)
    assert not on_arc(pose_trace(t, chord), *poses, TOL, "arc").ok


def test_circle_through_collinear_points_is_none():
    a = np.zeros(3)
    assert circle_through(a, a + 1, a + 2) is None
    c = circle_through(np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), -np.ones(3))
    assert c is not None


def test_pose_error_by_task():
    a = np.hstack([rot_z(0.5), np.array([[0.1], [0.2], [0.3]])])
    b = np.hstack([np.eye(3), np.array([[0.1], [0.2], [0.5]])])
    assert pose_error(a, b, "xy") == (pytest.approx(0.0), 0.0)
    assert pose_error(a, b, "position")[1] == 0.0
    assert pose_error(a, b, "scara")[1] == pytest.approx(0.5)
    assert pose_error(a, b, "position_approach")[1] == pytest.approx(0.0)
    assert pose_error(a, b, "full")[1] == pytest.approx(0.5)
    with pytest.raises(ValueError):
        pose_error(a, b, "banana")


def test_stayed_in_box():
    t = times(0.1)
    positions = np.array([[0.1 * x, 0.0, 0.0] for x in np.clip(t / 0.1, 0, 1)])
    trace = pose_trace(t, positions)
    box = [(-0.01, 0.2), (-0.1, 0.1), (-0.1, 0.1)]
    assert stayed_in_box(trace, box, 1e-3, "box").ok
    assert not stayed_in_box(trace, [(-0.01, 0.05)] + box[1:], 1e-3, "box").ok


# -- the sampler -------------------------------------------------------------------


@dataclass
class _Record:
    op: str
    t_start: float
    t_end: float
    wall_start: float


@dataclass
class _Reply:
    code: int | None
    outs: tuple
    reply_class: ReplyClass
    record: _Record
    comment: str = ""
    exception: str | None = None

    @property
    def is_exception(self) -> bool:
        return self.exception is not None


class FakeArm:
    """A stand-in client: a joint ramp of 1 rad/s; moving for 0.05 s from the
    first call (not from its creation: a sampler thread that starts late on a
    loaded host must still see the motion)."""

    def __init__(self, recorder: Recorder, broken_after: int | None = None):
        self.recorder = recorder
        self.t0: float | None = None
        self.calls = 0
        self.broken_after = broken_after

    def call(self, op: str, *args):
        self.calls += 1
        t0 = time.monotonic()
        if self.t0 is None:
            self.t0 = t0
        elapsed = min(t0 - self.t0, 0.05)
        rec = _Record(op, t0, time.monotonic(), time.time())
        if self.broken_after is not None and self.calls > self.broken_after:
            return _Reply(None, (), ReplyClass.COMM_FAILURE, rec, exception="COMM")
        if op == "getFeedbackPosJoint":
            return _Reply(0, ([elapsed, 0.0],), ReplyClass.OK, rec)
        if op == "getState":
            bits = 0x03 if t0 - self.t0 < 0.05 else 0x01
            return _Reply(0, (bits,), ReplyClass.OK, rec)
        raise AssertionError(op)


def test_sampler_samples_records_and_waits_for_rest():
    recorder = Recorder()
    arm = FakeArm(recorder)
    sampler = Sampler(arm, None, recorder, TIMING)
    assert sampler.kinds == ("joint", "state")  # no Middle: no Cartesian
    with sampler:
        assert sampler.wait_rest(timeout_s=2.0)
    trace = sampler.trace
    assert len(trace.joints) >= 5 and len(trace.states) >= 5
    stamps = [s.t for s in trace.joints]
    assert stamps == sorted(stamps)
    samples = [r for r in recorder.records if isinstance(r, SampleRecord)]
    assert {r.kind for r in samples} == {"joint", "state"}
    assert len(samples) == len(trace.joints) + len(trace.states)
    assert not trace.states[-1].bits & STATE_MOVING
    assert trace.link_error is None


def test_sampler_keeps_a_broken_link():
    recorder = Recorder()
    sampler = Sampler(FakeArm(recorder, broken_after=4), None, recorder, TIMING)
    with sampler:
        sampler.wait_for(lambda tr: tr.link_error is not None, 2.0)
    assert "getFeedbackPosJoint" in (sampler.trace.link_error or "") or (
        "getState" in (sampler.trace.link_error or "")
    )
    assert not sampler.running


class _NoStateArm(FakeArm):
    """getState raises (CORBA.UNKNOWN); the joints ramp as FakeArm's."""

    def call(self, op: str, *args):
        if op == "getState":
            t0 = time.monotonic()
            rec = _Record(op, t0, t0, time.time())
            return _Reply(None, (), ReplyClass.UNKNOWN, rec, exception="UNKNOWN")
        return super().call(op, *args)


def test_sampler_judges_rest_from_the_joints_when_get_state_gives_nothing():
    recorder = Recorder()
    sampler = Sampler(_NoStateArm(recorder), None, recorder, TIMING)
    with sampler:
        start = time.monotonic()
        assert sampler.wait_rest(timeout_s=2.0)
        waited = time.monotonic() - start
    trace = sampler.trace
    assert not trace.states and sampler.unanswered["state"] >= 3
    # Still over the window: not before the ramp ended plus that window.
    still = [s for s in trace.joints if s.q[0] >= 0.05 - 1e-9]
    assert still and still[-1].t - still[0].t >= TIMING.still_window_s * 0.9
    assert waited < 2.0


class _NoMovingBitJunctionArm(FakeArm):
    """getState answers OK but never sets the moving bit; the joints ramp to
    JUNCTION_RAD, stand there for JUNCTION_S (two queued motions meeting at
    zero speed, shorter than the still window), then ramp on to END_RAD."""

    def call(self, op: str, *args):
        if op != "getFeedbackPosJoint":
            if op == "getState":
                t0 = time.monotonic()
                self.t0 = t0 if self.t0 is None else self.t0
                rec = _Record(op, t0, t0, time.time())
                return _Reply(0, (0x01,), ReplyClass.OK, rec)
            return super().call(op, *args)
        t0 = time.monotonic()
        self.t0 = t0 if self.t0 is None else self.t0
        t = t0 - self.t0
        ramp_s = 0.02
        if t < ramp_s:
            q = JUNCTION_RAD * t / ramp_s
        elif t < ramp_s + JUNCTION_S:
            q = JUNCTION_RAD
        else:
            q = min(END_RAD, JUNCTION_RAD + (t - ramp_s - JUNCTION_S) / ramp_s * 0.03)
        rec = _Record(op, t0, time.monotonic(), time.time())
        return _Reply(0, ([q, 0.0],), ReplyClass.OK, rec)


JUNCTION_RAD = 0.02
END_RAD = 0.05
JUNCTION_S = 0.4 * TIMING.still_window_s


def test_sampler_does_not_rely_on_a_moving_bit_never_seen_set():
    """A junction of queued motions is not rest: three fast readings there
    agree, but the joints did not keep still over the window (a suite that
    took the bit's 0 for rest stopped there, and judged the queued motion
    never run)."""
    recorder = Recorder()
    sampler = Sampler(_NoMovingBitJunctionArm(recorder), None, recorder, TIMING)
    with sampler:
        assert sampler.wait_rest(timeout_s=2.0)
    assert not sampler.moving_bit_seen
    assert sampler.trace.joints[-1].q[0] == pytest.approx(END_RAD)
