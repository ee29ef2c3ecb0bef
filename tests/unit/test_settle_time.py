"""The settle time covers the motions the suite commands on a slow arm."""

from __future__ import annotations

import pytest

from conformance.spec.tolerances import (
    SETTLE_MOTION_FACTOR,
    SETTLE_MOTION_LIMIT_S,
    Timing,
    motion_time_s,
)


def test_a_motion_takes_its_slowest_axis_at_the_ratio_plus_its_ramps() -> None:
    # 0.4 rad at 20 % of 0.25 rad/s (the slowest axis), ramps of 1.5 s
    assert motion_time_s(0.4, [2.0, 0.25, 1.0], 20, 1.5) == pytest.approx(8.0 + 3.0)


def test_the_settle_time_follows_a_slow_arm_and_never_drops_below_the_floor() -> None:
    """Benign findings F10, F11: an arm slowed to a quarter of a rad/s outlasted
    the fixed 10 s, and its motions were judged (or blocked) mid-way."""
    slow = Timing(cmd_cycle_s=0.005, motion_s=11.0)
    assert slow.settle_s == pytest.approx(SETTLE_MOTION_FACTOR * 11.0)
    assert Timing(cmd_cycle_s=0.005, motion_s=1.0).settle_s == SETTLE_MOTION_LIMIT_S
    assert Timing(cmd_cycle_s=0.005, scale=2.0, motion_s=11.0).settle_s == (
        pytest.approx(2.0 * SETTLE_MOTION_FACTOR * 11.0)
    )
