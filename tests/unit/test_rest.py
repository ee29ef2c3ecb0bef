"""The joints-only rest test (conformance.suite.rest) and the sampler's rest of
a paused arm, on the deceleration that made the suite accuse a conformant arm
(issue 19's drawn arm 17: MID.FLOW.1 "moved by 0.00106" after a pause)."""

from __future__ import annotations

import time
from collections import deque

import numpy as np

from conformance.spec.tolerances import Timing, still_rad
from conformance.spec.vocabulary import STATE_MOVING, STATE_SERVO
from conformance.suite.rest import kept_still, spread, window_start
from conformance.suite.sampling import JointSample, Sampler, StateSample

# Drawn arm 17: a 2 ms cycle, 9.55e-5 rad of noise, its slowest axis paused
# at 0.0645 rad/s and decelerating over the 1 s acceleration time.
CYCLE_S = 0.002
NOISE_RAD = 9.55e-5
SPEED_RAD_S = 0.0645
DECEL_S = 1.0
PERIOD_S = 0.005  # the sampler's period over the link


def paused_at(t_s: np.ndarray) -> np.ndarray:
    """The axis's position t_s after the pause reached it (rad)."""
    a = SPEED_RAD_S / DECEL_S
    t = np.clip(t_s, 0.0, DECEL_S)
    return SPEED_RAD_S * t - a * t**2 / 2.0


def readings(t0: float, until_s: float, seed: int = 3) -> list[tuple[float, tuple]]:
    rng = np.random.default_rng(seed)
    ts = np.arange(0.0, until_s, PERIOD_S)
    noise = rng.uniform(-NOISE_RAD / 2, NOISE_RAD / 2, len(ts))
    qs = paused_at(ts) + noise
    return [(t0 + t, (float(q),)) for t, q in zip(ts, qs, strict=True)]


def test_spread_and_window_start():
    assert spread([(0.0, 1.0), (0.5, 0.9), (0.2, 1.2)]) == 0.5
    rs = [(0.01 * i, (0.0,)) for i in range(10)]
    assert window_start(rs, 0.035) == 5  # the last reading at or before 0.055
    assert window_start(rs, 0.2) is None  # the readings do not reach back
    assert window_start(rs, 0.0) == 7  # REST_CONFIRM_SAMPLES readings at least
    assert window_start(rs[:2], 0.0) is None
    # The known-state reset keeps its readings in a deque.
    assert kept_still(deque(rs), 0.035, 0.0)
    assert not kept_still(deque(rs[:-1] + [(0.1, (1e-3,))]), 0.035, 1e-4)


def test_a_short_still_window_is_no_proof_of_rest_in_a_slow_deceleration():
    """Over the run's still window (10 cycles) the readings 0.25 s before the
    arm stops keep within still_rad, with 2 mrad still to go: the case must
    not take that for rest (it is why a paused arm waits for still_by)."""
    window_s = Timing(cmd_cycle_s=CYCLE_S).still_window_s
    rs = readings(0.0, DECEL_S - 0.25)
    assert kept_still(rs, window_s, still_rad(NOISE_RAD))
    left = float(paused_at(np.array([DECEL_S]))[0] - rs[-1][1][0])
    assert left > 1.5e-3
    # Over the whole deceleration it is no rest, at any point of it.
    for until in (0.3, 0.6, 0.9, 0.99):
        assert not kept_still(readings(0.0, until), DECEL_S, still_rad(NOISE_RAD))


def sampler_over(rs, bits) -> Sampler:
    sampler = Sampler(
        None, None, None, Timing(cmd_cycle_s=CYCLE_S), feedback_noise=NOISE_RAD
    )
    sampler.trace.joints = [JointSample(t, q) for t, q in rs]
    sampler.trace.states = [StateSample(t, bits(t)) for t, _q in rs]
    sampler.moving_bit_seen = any(s.bits & STATE_MOVING for s in sampler.trace.states)
    return sampler


def test_a_paused_arm_with_its_bit_set_is_at_rest_only_from_still_by():
    """The lenient paused arm keeps bit 0x02 at 1: its joints decide, and only
    in readings from still_by on."""
    moving = STATE_SERVO | STATE_MOVING
    now = time.monotonic()
    # 0.75 s into the deceleration, still_by (2 s after the pause) to come.
    t0 = now - 0.75
    sampler = sampler_over(readings(t0, 0.75), lambda t: moving)
    assert kept_still(
        [(s.t, s.q) for s in sampler.trace.joints],
        sampler.timing.still_window_s,
        sampler.still_rad,
    )
    assert not sampler._rested(t0, still_by=t0 + 2 * DECEL_S)
    # 2.1 s after the pause: at rest since 1 s, still_by passed.
    t0 = now - 2.1
    sampler = sampler_over(readings(t0, 2.1), lambda t: moving)
    assert sampler._rested(t0, still_by=t0 + 2 * DECEL_S)
    # The same readings end 0.05 s before still_by: not yet.
    t0 = now - 1.95
    sampler = sampler_over(readings(t0, 1.95), lambda t: moving)
    assert not sampler._rested(t0, still_by=t0 + 2 * DECEL_S)


def test_a_paused_arm_whose_bit_clears_is_at_rest_by_the_bit():
    """Bit 0x02, seen set, clears when the arm stops: the bit decides, before
    still_by, and not while it still reads 1."""
    t0 = time.monotonic() - 1.2

    def bits(t: float) -> int:
        return STATE_SERVO | (STATE_MOVING if t < t0 + DECEL_S else 0)

    sampler = sampler_over(readings(t0, 1.2), bits)
    assert sampler._rested(t0, still_by=t0 + 2 * DECEL_S)
    sampler = sampler_over(readings(t0, 0.9), bits)
    assert not sampler._rested(t0, still_by=t0 + 2 * DECEL_S)
