"""Whether joint readings show an arm at rest: the one test the suite's waits
share where the moving bit does not decide.

:meth:`ArmState.wait_at_rest <conformance.suite.arm_state.ArmState.wait_at_rest>`
(the known-state reset) and :meth:`Sampler.wait_rest
<conformance.suite.sampling.Sampler.wait_rest>` (the cases' sampled motions)
both call :func:`kept_still` with the run's ``Timing.still_window_s`` and the
profile's ``still_rad``. A window in time, not a count of samples: a
decelerating arm's last few fast readings agree to within the noise.

A window this short is no proof of rest on its own where the arm may still be
decelerating slowly: over a 1 s deceleration an arm creeps 1 mrad after 20 ms
of readings that kept within 0.4 mrad. Where that can be so (a paused arm,
whose moving bit may read 1 at rest), the caller decides from the joints
alone only once the arm has had the time a conforming arm takes to come to
rest (``Sampler.wait_rest``'s ``still_by``).
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import islice

from conformance.spec.tolerances import REST_CONFIRM_SAMPLES

Reading = tuple[float, Sequence[float]]  # (monotonic time in s, joint values)


def spread(readings: Sequence[Sequence[float]]) -> float:
    """The largest difference of any axis between any two readings."""
    return max(max(column) - min(column) for column in zip(*readings, strict=False))


def window_start(readings: Sequence[Reading], window_s: float) -> int | None:
    """The index of the reading a still window of ``window_s`` reaching back
    from the newest one starts at: the last reading at or before the window's
    start, and at least REST_CONFIRM_SAMPLES readings back (where one reading
    takes longer than the window, a slow link or a 1 ms cycle, the readings
    span more than the window). None where they do not reach back that far."""
    if len(readings) < REST_CONFIRM_SAMPLES:
        return None
    start_t = readings[-1][0] - window_s
    for k in range(len(readings) - 1, -1, -1):
        if readings[k][0] <= start_t:
            return min(k, len(readings) - REST_CONFIRM_SAMPLES)
    return None


def kept_still(readings: Sequence[Reading], window_s: float, still_rad: float) -> bool:
    """Whether the readings (oldest first) kept within ``still_rad`` of each
    other, every axis, over the last ``window_s`` (:func:`window_start`)."""
    start = window_start(readings, window_s)
    if start is None:
        return False
    return spread([q for _t, q in islice(readings, start, None)]) <= still_rad
