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


def test_the_settle_time_covers_a_slow_cartesian_arm() -> None:
    """Drawn arm 54: fast joints but 0.08 m/s of Cartesian speed; its linear
    motion took 10 s and the watch, sized by its joints, ended short of it."""
    from types import SimpleNamespace

    from conformance.link.envelope import MAX_CARTESIAN_PATH_M
    from conformance.spec.profile import Envelope
    from conformance.suite.opening import timing_for_motions

    envelope = Envelope(
        joint_box=None, workspace_box=None, speed_ratio_cap_percent=20, max_step_rad=0.2
    )
    run = SimpleNamespace(
        profile=SimpleNamespace(envelope=envelope), timing=Timing(cmd_cycle_s=0.005)
    )
    base = SimpleNamespace(
        max_speed_joint=[1.49, 1.36, 1.25, 2.79, 3.56],
        max_speed_cartesian=(0.08, 0.77),
        min_accel_time_joint=1.165,
        min_accel_time_cartesian=0.454,
    )
    timing = timing_for_motions(run, base)
    line_s = MAX_CARTESIAN_PATH_M / (0.08 * 0.2) + 2 * 1.165
    assert timing.motion_s == pytest.approx(line_s)
    assert timing.settle_s > 10.2  # the linear motion the arm took
    joints_only = SimpleNamespace(**{**vars(base), "max_speed_cartesian": None})
    assert timing_for_motions(run, joints_only).settle_s == SETTLE_MOTION_LIMIT_S
