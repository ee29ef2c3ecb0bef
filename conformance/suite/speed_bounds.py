"""Lower bounds on a motion's peak speed and acceleration, from pairs of samples.

The estimators (:mod:`conformance.suite.estimators`) say how fast the arm
most likely went, from fits over windows of samples, with an allowance for
what the fit cannot explain. A motion that jumps between two samples (a stub
that writes the target into its position) leaves nothing for a window to fit:
the residuals are as large as the step, the allowance swallows the peak, and
the estimate proves nothing either way. A bound proves, whatever the shape:

- **Speed.** An axis that moved ``|Δq|`` between two instants ``Δt`` apart
  went at least ``|Δq| / Δt`` at some moment in between (the mean value
  theorem). Each sample shows the arm at an instant within
  ``sample_time_bound_s`` of its stamp, and up to ``staleness_s`` older; each
  value is within the profile's feedback noise of the truth. So for samples
  i < j: ``v_peak ≥ (|q_j − q_i| − 2 noise) / (t_j − t_i + b_i + b_j + stale)``.
- **Acceleration.** The arm stood still until the motion command's call
  began (the case brought it to rest first), so its speed was 0 there; it
  reached the mean speed of the pair (i, j) at some instant no later than
  ``t_j + b_j``. So ``a_peak ≥ v_ij / (t_j + b_j − t_command)``.

Pairs are taken at least one fit window apart (:attr:`MotionTolerances.
fit_window_s`), so that the noise weighs on a bound as little as on a fit.
No allowance is needed on a bound: a conformant arm can never exceed one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from conformance.suite.link_timing import MotionTolerances
from conformance.suite.motion_checks import Finding, _fmt
from conformance.suite.sampling import Trace


@dataclass(frozen=True)
class Bound:
    """What the arm reached at least, per channel, and between which samples."""

    least: np.ndarray  # per channel (rad/s, m/s, or per s for accelerations)
    between: tuple[tuple[float, float], ...]  # per channel: the pair's stamps
    pairs: int  # how many pairs of samples were compared

    def describe(self, unit: str) -> str:
        return ", ".join(
            f"≥ {v:.4g} {unit} (samples at {a:.3f}–{b:.3f} s)"
            for v, (a, b) in zip(self.least, self.between, strict=True)
        )


def _pairs(t: np.ndarray, span_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Each sample i with the first sample j at least ``span_s`` after it."""
    j = np.searchsorted(t, t + span_s, side="left")
    keep = j < len(t)
    return np.nonzero(keep)[0], j[keep]


def _nothing(axes: int) -> Bound:
    return Bound(np.zeros(axes), ((0.0, 0.0),) * axes, 0)


def _bounds(trace: Trace, tol: MotionTolerances) -> np.ndarray:
    return np.array([tol.sample_time_bound_s(s.half_s) for s in trace.joints], float)


def speed_bound_joint(trace: Trace, axes: int, tol: MotionTolerances) -> Bound:
    """The least peak |speed| per arm axis the joint samples prove (rad/s)."""
    t, q = trace.joint_array(axes)
    i, j = _pairs(t, tol.fit_window_s)
    if len(i) == 0:
        return _nothing(axes)
    b = _bounds(trace, tol)
    span = (t[j] - t[i] + b[i] + b[j] + tol.staleness_s)[:, None]
    moved = np.maximum(np.abs(q[j] - q[i]) - 2.0 * tol.noise, 0.0)
    speeds = moved / span
    best = np.argmax(speeds, axis=0)
    cols = np.arange(speeds.shape[1])
    between = tuple((float(t[i[k]]), float(t[j[k]])) for k in best)
    return Bound(speeds[best, cols], between, len(i))


def accel_bound_joint(
    trace: Trace, axes: int, tol: MotionTolerances, commanded_s: float
) -> Bound:
    """The least peak |acceleration| per arm axis the joint samples prove
    (rad/s²), for an arm at rest until ``commanded_s`` (the monotonic start
    of the motion command's call). No pair is compared unless the samples
    before the command show the arm still (within the departure threshold):
    a speed of 0 there is what the bound rests on."""
    t, q = trace.joint_array(axes)
    b = _bounds(trace, tol)
    before = t + b < commanded_s
    if not before.any() or np.max(np.abs(q[before] - q[0])) > tol.departure:
        return _nothing(axes)
    i, j = _pairs(t, tol.fit_window_s)
    since = t[j] + b[j] - commanded_s
    i, j, since = i[since > 0], j[since > 0], since[since > 0]
    if len(i) == 0:
        return _nothing(axes)
    span = (t[j] - t[i] + b[i] + b[j] + tol.staleness_s)[:, None]
    moved = np.maximum(np.abs(q[j] - q[i]) - 2.0 * tol.noise, 0.0)
    # The mean speed of the pair was reached at some instant after the
    # command (before it the arm stood still) and no later than sample j.
    accels = moved / span / since[:, None]
    best = np.argmax(accels, axis=0)
    cols = np.arange(accels.shape[1])
    between = tuple((float(t[i[k]]), float(t[j[k]])) for k in best)
    return Bound(accels[best, cols], between, len(i))


def bound_within(bound: Bound, limits, margin: float, what: str, unit: str) -> Finding:
    """No channel proved faster than its limit × (1 + margin). A bound needs
    no allowance (it is never above the truth); one with no pair of samples
    to compare proves nothing, and the estimate's check decides alone."""
    lim = np.asarray(limits, dtype=float) * (1.0 + margin)
    if bound.pairs == 0:
        return Finding(True, what, f"≤ {_fmt(lim)} {unit}", "no pair of samples")
    over = bound.least - lim
    return Finding(
        bool(np.all(over <= 0)),
        what,
        f"no axis proved faster than {_fmt(lim)} {unit} (the limit × "
        f"{1 + margin:.3g}) by two samples a fit window apart",
        f"at least {bound.describe(unit)}",
        float(np.max(bound.least / np.maximum(np.asarray(limits, float), 1e-300))),
    )
