"""Faulty variants of the servo-level reference arm (spec section 4).

Each variant overrides one method of :class:`~reference_impl.servo_level.
ServoLevel` the way a real servo-level component might get it wrong, and
names the PORT rule it breaks. ``jara-conform serve --servo --fault NAME``
serves one, ``--servo --list-faults`` lists them; the end-to-end tests
(``tests/e2e/test_servo_level.py``) prove the suite fails each on its rule.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from reference_impl.engine import FollowState
from reference_impl.servo_level import ServoLevel

# Every how many cycles the slow variant publishes.
SLOW_FEEDBACK_EVERY_CYCLES = 2
# Every how many samples the variant with bad stamps steps its stamp back.
BACKWARDS_EVERY_SAMPLES = 10
# How far it steps back, in command cycles.
BACKWARDS_CYCLES = 3
# What the extra axis reads (rad).
EXTRA_AXIS_VALUE = 0.0


class _SlowFeedback(ServoLevel):
    def feedback(
        self, now: float, q: list[float]
    ) -> tuple[int, int, list[float]] | None:
        if self._cycles % SLOW_FEEDBACK_EVERY_CYCLES:
            return None
        return super().feedback(now, q)


class _ExtraAxis(ServoLevel):
    def feedback(
        self, now: float, q: list[float]
    ) -> tuple[int, int, list[float]] | None:
        sec, nsec = self.stamp(now)
        return sec, nsec, [*q, EXTRA_AXIS_VALUE]


class _BackwardsStamps(ServoLevel):
    def feedback(
        self, now: float, q: list[float]
    ) -> tuple[int, int, list[float]] | None:
        if self._cycles % BACKWARDS_EVERY_SAMPLES == 0:
            now -= BACKWARDS_CYCLES * self.cycle_s
        return super().feedback(now, q)


class _OverspeedFollowed(ServoLevel):
    def overspeed(self, cmd: Sequence[float], st: FollowState) -> str | None:
        return None

    def step_limit(self, st: FollowState, dt_s: float) -> list[float]:
        return [float("inf")] * len(st.q)  # jumps to every command at once


class _SoftLimitsIgnored(ServoLevel):
    def outside_limits(self, cmd: Sequence[float], st: FollowState) -> str | None:
        return None


@dataclass(frozen=True)
class ServoFault:
    name: str
    rules: tuple[str, ...]
    what: str
    servo: type[ServoLevel]


SERVO_FAULTS: tuple[ServoFault, ...] = (
    ServoFault(
        "servo-slow-feedback",
        ("PORT.FB.1",),
        f"publishes feedback every {SLOW_FEEDBACK_EVERY_CYCLES} cycles, not every one",
        _SlowFeedback,
    ),
    ServoFault(
        "servo-extra-axis",
        ("PORT.FB.1",),
        "publishes one value more than axisNum (+1 with a gripper)",
        _ExtraAxis,
    ),
    ServoFault(
        "servo-backwards-stamps",
        ("PORT.FB.1",),
        f"every {BACKWARDS_EVERY_SAMPLES}th sample is stamped "
        f"{BACKWARDS_CYCLES} cycles in the past",
        _BackwardsStamps,
    ),
    ServoFault(
        "servo-overspeed-followed",
        ("PORT.CMD.3",),
        "jumps to every command at once, whatever speed that needs, with no alarm",
        _OverspeedFollowed,
    ),
    ServoFault(
        "servo-soft-limits-ignored",
        ("PORT.CMD.2",),
        "follows commands outside the joint soft limits, with no alarm",
        _SoftLimitsIgnored,
    ),
)


def servo_fault_names() -> tuple[str, ...]:
    return tuple(f.name for f in SERVO_FAULTS)


def get_servo_fault(name: str) -> ServoFault:
    for fault in SERVO_FAULTS:
        if fault.name == name:
            return fault
    raise KeyError(
        f"unknown servo-level variant {name!r}; the variants are: "
        f"{', '.join(servo_fault_names())}"
    )


def list_servo_faults() -> str:
    """One line per variant: name, the rules it breaks, what it does."""
    return "".join(f"{f.name}\t{','.join(f.rules)}\t{f.what}\n" for f in SERVO_FAULTS)
