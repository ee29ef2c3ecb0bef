"""The estimators' allowances against exact trapezoids sampled as a run samples.

An arm with a command cycle publishes its position once per cycle (feedback
up to a cycle old); the sampler polls at about that cycle but not on it (its
period beats against the arm's), and each call's stamp is its midpoint, the
arm having answered at some instant within the call. Every allowance must
then let an exact trapezoid at the limits pass, with margin, across
acceleration times of 0.05-11 s and cycles of 1-10 ms; a profile faster than
the limits must fail.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from conformance.spec.tolerances import Timing
from conformance.suite.estimators import (
    arrival_lag_s,
    motion_window,
    peak_accel_joint,
    peak_speed_joint,
    speed_reached,
)
from conformance.suite.link_timing import LinkStats, MotionTolerances
from conformance.suite.motion_checks import (
    accel_within,
    cruise_not_before,
    moving_bit_over_motion,
    on_arc,
    speed_within,
)
from conformance.suite.sampling import (
    JointSample,
    PoseSample,
    Sampler,
    StateSample,
    Trace,
)

# Half a call's duration: between these (s), drawn per call.
HALF_CALL_S = (1e-4, 4e-4)
# The sampler's period against the arm's cycle: off it, so it beats.
PERIOD_OVER_CYCLE = 1.07
# The spec's speed margin (MID.SPEED.2) and the time-to-cruise share.
SPEED_MARGIN = 0.05
REACH_FRACTION = 0.95
# The motions cruise for this share of their acceleration time.
CRUISE_SHARE = 0.6
ACCEL_TIMES_S = (0.05, 0.2, 2.0, 11.0)
CYCLES_S = (0.001, 0.002, 0.01)
SPEED_RAD_S = 0.4


def tolerances(cycle_s: float) -> MotionTolerances:
    half = sum(HALF_CALL_S) / 2
    link = LinkStats(
        rtt_median_s=2 * half,
        rtt_p95_s=2 * HALF_CALL_S[1],
        sample_period_s=cycle_s * PERIOD_OVER_CYCLE,
        sample_jitter_s=HALF_CALL_S[1],
    )
    return MotionTolerances(Timing(cmd_cycle_s=cycle_s), link, noise=0.0)


def trapezoid_at(t: np.ndarray, v: float, ramp_s: float, cruise_s: float) -> np.ndarray:
    """Position of a rest-to-rest trapezoid (ramps of ``ramp_s`` to ``v``)."""
    a = v / ramp_s
    d_ramp = 0.5 * a * ramp_s**2
    total = 2 * ramp_s + cruise_s
    distance = 2 * d_ramp + v * cruise_s
    r = np.clip(total - t, 0.0, None)
    return np.where(
        t <= 0,
        0.0,
        np.where(
            t < ramp_s,
            0.5 * a * t**2,
            np.where(
                t < ramp_s + cruise_s,
                d_ramp + v * (t - ramp_s),
                np.where(t < total, distance - 0.5 * a * r**2, distance),
            ),
        ),
    )


def sampled(
    cycle_s: float, v: float, ramp_s: float, cruise_s: float, seed: int = 7
) -> Trace:
    """The trapezoid as the suite would see it of an arm with ``cycle_s``."""
    rng = np.random.default_rng(seed)
    period = cycle_s * PERIOD_OVER_CYCLE
    end = 2 * ramp_s + cruise_s + 0.2
    mids = np.arange(-0.05, end, period)
    half = rng.uniform(*HALF_CALL_S, len(mids))
    answered = mids + rng.uniform(-1.0, 1.0, len(mids)) * half
    phase = 0.3 * cycle_s
    published = np.floor((answered - phase) / cycle_s) * cycle_s + phase
    q = trapezoid_at(published, v, ramp_s, cruise_s)
    trace = Trace(t_start=float(mids[0]), t_end=float(mids[-1]))
    trace.joints = [
        JointSample(float(t), (float(x),), float(h))
        for t, x, h in zip(mids, q, half, strict=True)
    ]
    return trace


def accel_window_s(tol: MotionTolerances, accel_time_s: float) -> float:
    """As the MID.ACCEL.3 case fits (half the acceleration phase)."""
    return max(2.0 * tol.fit_window_s, 0.5 * accel_time_s)


def accel_margin(cycle_s: float, accel_time_s: float) -> float:
    """As the MID.ACCEL.3 case allows: one cycle of the ramp rounded down."""
    return cycle_s / max(accel_time_s - cycle_s, cycle_s)


CONFIGS = [(t, c) for t in ACCEL_TIMES_S for c in CYCLES_S]


@pytest.mark.parametrize(("accel_time_s", "cycle_s"), CONFIGS)
def test_an_exact_trapezoid_passes_every_allowance(accel_time_s, cycle_s):
    tol = tolerances(cycle_s)
    trace = sampled(cycle_s, SPEED_RAD_S, accel_time_s, CRUISE_SHARE * accel_time_s)
    speed = peak_speed_joint(trace, 1, tol)
    assert speed_within(speed, [SPEED_RAD_S], SPEED_MARGIN, "speed", "rad/s").ok
    accel = peak_accel_joint(trace, 1, tol, accel_window_s(tol, accel_time_s))
    limit = SPEED_RAD_S / accel_time_s
    margin = accel_margin(cycle_s, accel_time_s)
    finding = accel_within(accel, [limit], margin, "accel", "rad/s²")
    assert finding.ok, finding.actual
    cruise = cruise_not_before(trace, 1, accel_time_s, tol, "cruise")
    assert cruise.ok, (cruise.expected, cruise.actual)
    # With margin: a tenth of the acceleration time, or more than the window.
    reached = speed_reached(trace, 1, tol, REACH_FRACTION, accel_time_s)
    spare = reached.took_s - reached.least_conformant_s(accel_time_s)
    assert spare >= min(0.1 * accel_time_s, reached.window_s)


@pytest.mark.parametrize(("accel_time_s", "cycle_s"), CONFIGS)
def test_a_faster_speed_fails(accel_time_s, cycle_s):
    """1.5 times the maximum speed (the faults run at 2 times) fails, on a
    cruise that outlasts a few fit windows (the suite's steps do)."""
    tol = tolerances(cycle_s)
    v = 1.5 * SPEED_RAD_S
    cruise_s = max(CRUISE_SHARE * accel_time_s, 3 * tol.fit_window_s)
    trace = sampled(cycle_s, v, accel_time_s, cruise_s)
    speed = peak_speed_joint(trace, 1, tol)
    assert not speed_within(speed, [SPEED_RAD_S], SPEED_MARGIN, "s", "rad/s").ok


# A harder acceleration is seen where the acceleration phase spans enough
# fit windows; shorter ones are the time to cruise's to judge.
FAST_CONFIGS = [(t, c) for t, c in CONFIGS if t >= 20 * 10 * c]


@pytest.mark.parametrize(("accel_time_s", "cycle_s"), FAST_CONFIGS)
def test_a_ramp_in_half_the_time_fails(accel_time_s, cycle_s):
    """The accel_time_ignored fault: the ramp in half the time set (twice the
    acceleration) fails both the peak acceleration and the time to cruise."""
    tol = tolerances(cycle_s)
    ramp_s = 0.5 * accel_time_s
    trace = sampled(cycle_s, SPEED_RAD_S, ramp_s, 2.0 * accel_time_s)
    accel = peak_accel_joint(trace, 1, tol, accel_window_s(tol, ramp_s))
    limit = SPEED_RAD_S / accel_time_s
    margin = accel_margin(cycle_s, accel_time_s)
    assert not accel_within(accel, [limit], margin, "accel", "rad/s²").ok
    assert not cruise_not_before(trace, 1, accel_time_s, tol, "cruise").ok


def test_the_timing_bound_follows_the_calls_and_the_cycle():
    """Slower calls and a longer cycle widen the speed's allowance; the bound
    is the estimator's, not a constant."""
    fast = tolerances(0.002)
    trace = sampled(0.002, SPEED_RAD_S, 0.2, 0.2)
    base = peak_speed_joint(trace, 1, fast).uncertainty[0]
    slow_calls = Trace(
        joints=[JointSample(s.t, s.q, 10 * s.half_s) for s in trace.joints]
    )
    assert peak_speed_joint(slow_calls, 1, fast).uncertainty[0] > base
    stale = MotionTolerances(Timing(cmd_cycle_s=0.004), fast.link, noise=0.0)
    window = fast.fit_window_s
    assert peak_speed_joint(trace, 1, stale, window).uncertainty[0] > base
    # Staleness drifting by one cycle over the window, at the cruise speed.
    assert base >= SPEED_RAD_S * fast.staleness_s / window * 0.9
    assert math.isfinite(base)


def test_duration_bounds_follow_a_sampling_gap_at_departure():
    """A sampler stalled as the motion departs hides its start: the duration
    seen is short, and its bounds say by how much it may be."""
    cycle_s = 0.002
    tol = tolerances(cycle_s)
    trace = sampled(cycle_s, SPEED_RAD_S, 0.1, 0.1)
    whole = motion_window(trace, 1, tol.departure)
    gap = Trace(joints=[s for s in trace.joints if not 0.0 < s.t < 0.15])
    window = motion_window(gap, 1, tol.departure)
    lo, hi = window.duration_bounds_s
    assert window.duration_s < whole.duration_s - 0.1
    assert lo <= whole.duration_s <= hi
    assert hi - lo == pytest.approx(0.15, abs=2 * cycle_s * PERIOD_OVER_CYCLE)


def test_the_arrival_lag_follows_the_deceleration_and_the_threshold():
    """The joints come within the departure threshold of their end before
    they stop; how long before is the detector's lag at arrival, and a noisy
    arm's threshold makes it long (issue 19's benign finding F3)."""
    cycle_s = 0.003
    noise = 6.5e-5
    tol = MotionTolerances(Timing(cmd_cycle_s=cycle_s), tolerances(cycle_s).link, noise)
    ramp_s, v = 0.37, 0.25
    trace = sampled(cycle_s, v, ramp_s, 0.3)
    rng = np.random.default_rng(5)
    trace.joints = [
        JointSample(s.t, (s.q[0] + rng.uniform(-noise / 2, noise / 2),), s.half_s)
        for s in trace.joints
    ]
    lag = arrival_lag_s(trace, 1, tol)
    true = math.sqrt(2 * (tol.departure + 2 * noise) / (v / ramp_s))
    assert true <= lag <= 1.5 * true
    window = motion_window(trace, 1, tol.departure)
    assert window.arrived + lag >= 2 * ramp_s + 0.3  # the true rest
    # A moving bit that clears at the true rest plus the arm's lag passes.
    end_s = 2 * ramp_s + 0.3 + tol.timing.arm_lag_s
    trace.states = [
        StateSample(s.t, 0x3 if 0.0 < s.t < end_s else 0x1) for s in trace.joints
    ]
    assert moving_bit_over_motion(trace, 1, tol, "bit").ok


def slowly_sampled(period_s: float, v: float, ramp_s: float, noise: float) -> Trace:
    """A slow, noisy two-axis trapezoid sampled every ``period_s`` (a loaded
    host), its bit set until the true rest plus one cycle."""
    rng = np.random.default_rng(11)
    total = 2 * ramp_s
    mids = np.arange(-0.05, total + 0.4, period_s)
    q = trapezoid_at(mids, v, ramp_s, 0.0)
    trace = Trace(t_start=float(mids[0]), t_end=float(mids[-1]))
    trace.joints = [
        JointSample(
            float(t), tuple(float(x + rng.uniform(-noise, noise) / 2) for _ in "ab")
        )
        for t, x in zip(mids, q, strict=True)
    ]
    trace.states = [
        StateSample(float(t), 0x3 if 0.0 < t < total + 0.002 else 0x1) for t in mids
    ]
    return trace


def test_a_case_sampled_slower_than_the_run_measured_still_fits_its_deceleration():
    """Drawn arm 177 (issue 19): a 1.34 s deceleration to rest at 0.042 rad/s²,
    sampled every 13 ms by a loaded host where the run's start had measured 5
    ms. Windows of the run's span held fewer samples than a fit needs, the
    arrival lag came out 0, and the moving bit, clear 0.12 s after the joints
    came within the threshold of their end, was failed. The windows follow
    the sampling the trace achieved, and the bit passes."""
    noise = 2.55e-5
    link = LinkStats(0.001, 0.002, sample_period_s=0.005, sample_jitter_s=0.002)
    tol = MotionTolerances(Timing(cmd_cycle_s=0.002), link, noise)
    ramp_s, v = 1.34, 0.056
    trace = slowly_sampled(0.013, v, ramp_s, noise)
    true_lag = math.sqrt(2 * (tol.departure + 2 * noise) / (v / ramp_s))
    lag = arrival_lag_s(trace, 2, tol)
    assert true_lag <= lag <= 2.5 * true_lag
    assert moving_bit_over_motion(trace, 2, tol, "bit").ok


def test_an_arrival_lag_the_fits_cannot_tell_is_the_whole_motion():
    """Too few samples to fit anything: the arm may have taken its whole
    deceleration over the last stretch, never no time at all."""
    tol = tolerances(0.002)
    trace = sampled(0.002, 0.2, 0.1, 0.0)
    trace.joints = trace.joints[::40]  # a few samples only
    window = motion_window(trace, 1, tol.departure)
    assert peak_accel_joint(trace, 1, tol).windows == 0
    assert arrival_lag_s(trace, 1, tol) == window.duration_bounds_s[1] > 0.0


def test_the_sampler_judges_rest_within_the_feedback_noise():
    """Readings of a noisy arm at rest spread by its noise: still for the
    sampler, as for the known-state reset (issue 19's benign finding F4)."""
    noise = 6.5e-5
    timing = Timing(cmd_cycle_s=0.003)
    rng = np.random.default_rng(2)
    joints = [
        JointSample(0.01 * i, (0.3 + rng.uniform(-noise / 2, noise / 2),))
        for i in range(10)
    ]
    for level, expected in ((noise, True), (0.0, False)):
        sampler = Sampler(None, None, None, timing, state=False, feedback_noise=level)
        sampler.trace.joints = joints
        assert sampler._at_rest_since(0.0) is expected


def test_a_sparsely_sampled_arc_passes_its_via_point():
    """A stalled host leaves few samples on an arc; the via point midway
    between two is farther from either than half their chord (the arc
    bulges), which the allowance follows."""
    centre, r = np.array([0.4, 0.0, 0.3]), 0.05

    def at(phi: float) -> np.ndarray:
        return centre + r * np.array([math.cos(phi), math.sin(phi), 0.0])

    angles = [0.0, 0.2, 1.8, 2.0]  # the via at 1.0, midway between two samples
    trace = Trace()
    for i, phi in enumerate(angles):
        pose = np.hstack([np.eye(3), at(phi).reshape(3, 1)])
        trace.poses.append(PoseSample(0.1 * i, pose, 0.0, 0))
    poses = [np.hstack([np.eye(3), at(p).reshape(3, 1)]) for p in (0.0, 1.0, 2.0)]
    tol = tolerances(0.002)
    assert on_arc(trace, *poses, tol, "arc").ok
    # Half the largest chord would not have allowed it.
    chord = float(np.linalg.norm(at(1.8) - at(0.2)))
    assert float(np.linalg.norm(at(1.0) - at(0.2))) > tol.path_m + chord / 2
