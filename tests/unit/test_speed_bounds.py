"""The lower bounds on peak speed and acceleration: never above the truth, and
far above any limit for a motion that jumps between two samples.

Traces are sampled as a run samples them: the arm publishes its position once
per command cycle (so a sample is up to a cycle old), the sampler polls off
that cycle, and each stamp is its call's midpoint, the arm having answered
somewhere within the call.
"""

from __future__ import annotations

import numpy as np
import pytest

from conformance.spec.tolerances import Timing
from conformance.suite.link_timing import LinkStats, MotionTolerances
from conformance.suite.sampling import JointSample, Trace
from conformance.suite.speed_bounds import (
    Bound,
    accel_bound_joint,
    bound_within,
    speed_bound_joint,
)

HALF_CALL_S = 3e-4
PERIOD_OVER_CYCLE = 1.07
COMMAND_AT_S = 0.05  # the motion command's call starts here (s)
SPEED_RAD_S = 0.4
NOISE_RAD = 1e-4


def _tolerances(cycle_s: float, noise: float) -> MotionTolerances:
    link = LinkStats(
        rtt_median_s=2 * HALF_CALL_S,
        rtt_p95_s=2 * HALF_CALL_S,
        sample_period_s=cycle_s * PERIOD_OVER_CYCLE,
        sample_jitter_s=HALF_CALL_S,
    )
    return MotionTolerances(Timing(cmd_cycle_s=cycle_s), link, noise=noise)


def _trapezoid(t: np.ndarray, ramp_s: float, cruise_s: float) -> np.ndarray:
    a = SPEED_RAD_S / ramp_s
    u = np.clip(t - COMMAND_AT_S, 0.0, None)
    up = np.minimum(u, ramp_s)
    cruise = np.clip(u - ramp_s, 0.0, cruise_s)
    down = np.clip(u - ramp_s - cruise_s, 0.0, ramp_s)
    return (
        0.5 * a * up**2 + SPEED_RAD_S * cruise + SPEED_RAD_S * down - 0.5 * a * down**2
    )


def _sampled(position, cycle_s: float, duration_s: float, noise: float, seed: int):
    """A trace of ``position(t)`` as the arm publishes it (per cycle) and the
    sampler reads it (off the cycle, mid-call stamps, with noise)."""
    rng = np.random.default_rng(seed)
    period = cycle_s * PERIOD_OVER_CYCLE
    stamps = np.arange(0.0, duration_s, period)
    answered = stamps + rng.uniform(-HALF_CALL_S, HALF_CALL_S, len(stamps))
    published = np.floor(answered / cycle_s) * cycle_s
    values = position(published) + rng.uniform(-noise, noise, len(stamps))
    return Trace(
        joints=[
            JointSample(float(t), (float(v),), HALF_CALL_S)
            for t, v in zip(stamps, values, strict=True)
        ]
    )


@pytest.mark.parametrize("cycle_s", [0.001, 0.004, 0.01])
@pytest.mark.parametrize("ramp_s", [0.05, 0.5, 2.0])
@pytest.mark.parametrize("noise", [0.0, NOISE_RAD])
def test_a_conformant_trapezoid_is_never_bounded_above_its_peaks(
    cycle_s, ramp_s, noise
) -> None:
    tol = _tolerances(cycle_s, noise)
    for seed in range(5):
        trace = _sampled(
            lambda t: _trapezoid(t, ramp_s, ramp_s / 2),
            cycle_s,
            COMMAND_AT_S + 3 * ramp_s + 0.2,
            noise,
            seed,
        )
        speed = speed_bound_joint(trace, 1, tol)
        accel = accel_bound_joint(trace, 1, tol, COMMAND_AT_S)
        assert speed.pairs > 0 and accel.pairs > 0
        assert speed.least[0] <= SPEED_RAD_S
        assert accel.least[0] <= SPEED_RAD_S / ramp_s
        # and the bounds are not vacuous: a good share of the truth
        assert speed.least[0] > 0.5 * SPEED_RAD_S
        assert accel.least[0] > 0.05 * SPEED_RAD_S / ramp_s


@pytest.mark.parametrize("cycle_s", [0.001, 0.01])
def test_a_motion_that_jumps_between_two_samples_is_bounded_far_above(
    cycle_s,
) -> None:
    """A stub that writes the target into its position: the step of 0.3 rad
    shows between two samples, so the arm went faster than 0.3 rad per fit
    window, far above a limit of 0.4 rad/s."""
    tol = _tolerances(cycle_s, NOISE_RAD)
    step = 0.3
    trace = _sampled(
        lambda t: np.where(t >= COMMAND_AT_S, step, 0.0),
        cycle_s,
        COMMAND_AT_S + 0.3,
        NOISE_RAD,
        seed=1,
    )
    speed = speed_bound_joint(trace, 1, tol)
    accel = accel_bound_joint(trace, 1, tol, COMMAND_AT_S)
    window = tol.fit_window_s
    assert speed.least[0] > 0.5 * step / window > 2 * SPEED_RAD_S
    assert accel.least[0] > 0.5 * step / window**2
    low, high = speed.between[0]
    assert low < COMMAND_AT_S + cycle_s and high > COMMAND_AT_S


def test_no_acceleration_is_proved_of_an_arm_not_still_before_the_command() -> None:
    """The bound rests on a speed of 0 when the command was sent."""
    cycle_s = 0.002
    tol = _tolerances(cycle_s, 0.0)
    trace = _sampled(
        lambda t: SPEED_RAD_S * t, cycle_s, COMMAND_AT_S + 0.2, 0.0, seed=2
    )
    assert accel_bound_joint(trace, 1, tol, COMMAND_AT_S).pairs == 0
    assert speed_bound_joint(trace, 1, tol).least[0] <= SPEED_RAD_S


def test_too_short_a_trace_proves_nothing() -> None:
    tol = _tolerances(0.002, 0.0)
    trace = Trace(joints=[JointSample(0.0, (0.0,), HALF_CALL_S)])
    assert speed_bound_joint(trace, 1, tol).pairs == 0
    assert accel_bound_joint(trace, 1, tol, COMMAND_AT_S).pairs == 0


def test_a_bound_fails_only_above_the_limit_and_its_margin() -> None:
    bound = Bound(np.array([1.0, 0.2]), ((0.0, 0.1), (0.0, 0.1)), 4)
    assert not bound_within(bound, [0.5, 0.5], 0.05, "w", "rad/s").ok
    assert bound_within(bound, [1.0, 0.5], 0.05, "w", "rad/s").ok
    nothing = Bound(np.zeros(2), ((0.0, 0.0),) * 2, 0)
    assert bound_within(nothing, [0.0, 0.0], 0.05, "w", "rad/s").ok
