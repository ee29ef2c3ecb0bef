"""Estimate from the samples when a motion ran and how fast it went.

:func:`motion_window` finds when the joints left their start and arrived at
their end. Speeds and accelerations come from least-squares fits over windows
of samples (:func:`windowed_fits`), never from differencing two samples:
:func:`peak_speed_joint`, :func:`peak_speed_cartesian`,
:func:`peak_accel_joint`, :func:`peak_accel_cartesian` give an
:class:`Estimate` (peak per channel and its uncertainty from the fits'
residuals and the link). :func:`speed_reached` finds when a share of the
peak speed was first reached, and bounds what that time can be for an arm
that honours its acceleration time (:meth:`SpeedReached.least_conformant_s`).
:func:`fastest_ptp_duration_s` is the duration a
synchronised trapezoid at the limits would take (reported, never judged).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from conformance.spec.tolerances import FIT_MIN_SAMPLES, FIT_UNCERTAINTY_SIGMAS
from conformance.suite.geometry import rotation_vector
from conformance.suite.link_timing import MotionTolerances
from conformance.suite.sampling import Trace

# -- motion window ----------------------------------------------------------------


@dataclass(frozen=True)
class MotionWindow:
    """When the joints first left their start and last arrived at their end."""

    departed: float | None  # None: never left the start
    arrived: float | None  # None: still moving at the last sample
    start: np.ndarray
    end: np.ndarray
    # The last sample still within the threshold before ``departed``: the
    # crossing happened between the two.
    still_until: float | None = None

    @property
    def moved(self) -> bool:
        return self.departed is not None

    @property
    def duration_s(self) -> float:
        if self.departed is None or self.arrived is None:
            return 0.0
        return self.arrived - self.departed


def motion_window(trace: Trace, axes: int | None, threshold: float) -> MotionWindow:
    t, q = trace.joint_array(axes)
    if len(t) == 0:
        empty = np.zeros(0)
        return MotionWindow(None, None, empty, empty)
    start, end = q[0], q[-1]
    away = np.max(np.abs(q - start), axis=1) > threshold
    first_away = int(np.argmax(away))
    departed = float(t[first_away]) if away.any() else None
    # q[0] is the start itself, so a departure is never the first sample.
    still_until = float(t[first_away - 1]) if departed is not None else None
    off_end = np.max(np.abs(q - end), axis=1) > threshold
    if not off_end.any():
        arrived = float(t[0]) if departed is None else departed
    else:
        last_off = int(np.nonzero(off_end)[0][-1])
        arrived = float(t[last_off + 1]) if last_off + 1 < len(t) else None
    return MotionWindow(departed, arrived, start, end, still_until)


# -- speeds and accelerations ----------------------------------------------------


@dataclass(frozen=True)
class Fit:
    t_mid: float
    rate: np.ndarray  # first derivative per channel
    rate_se: np.ndarray  # its standard error
    curvature: np.ndarray  # second derivative per channel (quadratic fit)
    curvature_se: np.ndarray
    half_span_s: float = 0.0  # from t_mid to the window's first or last sample


def windowed_fits(
    t: np.ndarray, x: np.ndarray, window_s: float, quadratic: bool = False
) -> list[Fit]:
    """Least-squares fits of ``x`` (n, channels) over windows of ``window_s``.

    Windows step by a quarter of their span. Each fit is linear (rate) or
    quadratic (rate at the middle and second derivative), with standard
    errors from its residuals.
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float).reshape(len(t), -1)
    fits: list[Fit] = []
    if len(t) < FIT_MIN_SAMPLES:
        return fits
    order = 3 if quadratic else 2
    step = window_s / 4.0
    t0 = float(t[0])
    while t0 + window_s <= float(t[-1]) + 1e-12:
        sel = (t >= t0) & (t <= t0 + window_s)
        if int(sel.sum()) >= max(FIT_MIN_SAMPLES, order + 2):
            fits.append(_fit(t[sel], x[sel], quadratic))
        t0 += step
    return fits


def _fit(t: np.ndarray, x: np.ndarray, quadratic: bool) -> Fit:
    mid = float((t[0] + t[-1]) / 2.0)
    dt = t - mid
    cols = [np.ones_like(dt), dt] + ([dt**2] if quadratic else [])
    design = np.stack(cols, axis=1)
    coef, _res, _rank, _sv = np.linalg.lstsq(design, x, rcond=None)
    resid = x - design @ coef
    dof = max(1, len(t) - design.shape[1])
    sigma2 = np.sum(resid**2, axis=0) / dof
    cov = np.linalg.pinv(design.T @ design)
    rate_se = np.sqrt(sigma2 * cov[1, 1])
    if quadratic:
        curv, curv_se = 2.0 * coef[2], 2.0 * np.sqrt(sigma2 * cov[2, 2])
    else:
        curv = curv_se = np.zeros(x.shape[1])
    return Fit(mid, coef[1], rate_se, curv, curv_se, float(t[-1] - mid))


@dataclass(frozen=True)
class Estimate:
    """A peak per channel (absolute value), when, and its uncertainty."""

    peak: np.ndarray
    uncertainty: np.ndarray
    at: np.ndarray  # time of the peak per channel (monotonic s)
    windows: int

    def describe(self, unit: str) -> str:
        return ", ".join(
            f"{p:.4g} ± {u:.2g} {unit}"
            for p, u in zip(self.peak, self.uncertainty, strict=True)
        )


def _peak(fits: list[Fit], values, ses, extra: np.ndarray) -> Estimate:
    if not fits:
        n = len(extra)
        return Estimate(np.zeros(n), np.full(n, math.inf), np.zeros(n), 0)
    vals = np.abs(np.array(values))
    err = np.array(ses)
    idx = np.argmax(vals, axis=0)
    cols = np.arange(vals.shape[1])
    peak = vals[idx, cols]
    unc = FIT_UNCERTAINTY_SIGMAS * err[idx, cols] + extra * np.maximum(peak, 1e-300)
    unc = np.where(np.isfinite(unc), unc, math.inf)
    at = np.array([fits[i].t_mid for i in idx])
    return Estimate(peak, unc, at, len(fits))


def peak_speed_joint(
    trace: Trace, axes: int, tol: MotionTolerances, window_s: float | None = None
) -> Estimate:
    """Peak |speed| per arm axis (rad/s or m/s) from windowed linear fits."""
    trace = trace.timely()
    window = window_s or tol.fit_window_s
    t, q = trace.joint_array(axes)
    fits = windowed_fits(t, q, window)
    rel = np.full(axes, tol.rate_relative_uncertainty(window))
    return _peak(fits, [f.rate for f in fits], [f.rate_se for f in fits], rel)


def _cartesian_fits(
    trace: Trace, window: float, quadratic: bool
) -> tuple[list[Fit], list[Fit]]:
    t, p = trace.position_array()
    pos_fits = windowed_fits(t, p, window, quadratic)
    rot_fits: list[Fit] = []
    if len(t) >= FIT_MIN_SAMPLES:
        # Rotation vectors relative to each window's middle pose, so the
        # logarithm stays far from its branch cut.
        step = window / 4.0
        t0 = float(t[0])
        order = 3 if quadratic else 2
        while t0 + window <= float(t[-1]) + 1e-12:
            sel = np.nonzero((t >= t0) & (t <= t0 + window))[0]
            if len(sel) >= max(FIT_MIN_SAMPLES, order + 2):
                ref = trace.poses[int(sel[len(sel) // 2])].rotation
                vecs = np.array(
                    [rotation_vector(ref.T @ trace.poses[i].rotation) for i in sel]
                )
                rot_fits.append(_fit(t[sel], vecs, quadratic))
            t0 += step
    return pos_fits, rot_fits


def peak_speed_cartesian(
    trace: Trace, tol: MotionTolerances, window_s: float | None = None
) -> Estimate:
    """Peak tool speed: channel 0 translation (m/s), 1 rotation (rad/s)."""
    trace = trace.timely()
    window = window_s or tol.fit_window_s
    pos_fits, rot_fits = _cartesian_fits(trace, window, quadratic=False)
    rel = tol.rate_relative_uncertainty(window)
    trans = _norm_peak(pos_fits, False)
    rot = _norm_peak(rot_fits, False)
    return _combine(trans, rot, rel)


def _norm_peak(fits: list[Fit], curvature: bool) -> tuple[float, float, float, int]:
    best = (0.0, math.inf, 0.0, 0)
    for f in fits:
        vec, se = (f.curvature, f.curvature_se) if curvature else (f.rate, f.rate_se)
        value = float(np.linalg.norm(vec))
        if value >= best[0]:
            best = (value, float(np.linalg.norm(se)), f.t_mid, len(fits))
    return best


def _combine(trans, rot, rel: float) -> Estimate:
    peak = np.array([trans[0], rot[0]])
    unc = FIT_UNCERTAINTY_SIGMAS * np.array([trans[1], rot[1]]) + rel * peak
    return Estimate(peak, unc, np.array([trans[2], rot[2]]), min(trans[3], rot[3]))


def peak_accel_joint(
    trace: Trace, axes: int, tol: MotionTolerances, window_s: float | None = None
) -> Estimate:
    """Peak |acceleration| per arm axis from windowed quadratic fits."""
    trace = trace.timely()
    window = window_s or 2.0 * tol.fit_window_s
    t, q = trace.joint_array(axes)
    fits = windowed_fits(t, q, window, quadratic=True)
    rel = np.full(axes, tol.rate_relative_uncertainty(window))
    return _peak(fits, [f.curvature for f in fits], [f.curvature_se for f in fits], rel)


def peak_accel_cartesian(
    trace: Trace, tol: MotionTolerances, window_s: float | None = None
) -> Estimate:
    """Peak tool acceleration: 0 translation (m/s²), 1 rotation (rad/s²)."""
    trace = trace.timely()
    window = window_s or 2.0 * tol.fit_window_s
    pos_fits, rot_fits = _cartesian_fits(trace, window, quadratic=True)
    rel = tol.rate_relative_uncertainty(window)
    return _combine(_norm_peak(pos_fits, True), _norm_peak(rot_fits, True), rel)


# -- when a share of the peak speed was reached --------------------------------


@dataclass(frozen=True)
class SpeedReached:
    """When a joint motion first showed ``fraction`` of its peak speed, after
    its departure, and the bounds that measurement carries.

    Speeds are those of :func:`windowed_fits` (the largest |rate| of any axis
    in a window); ``err`` of a fit is its rate's uncertainty, as for
    :func:`peak_speed_joint` (``FIT_UNCERTAINTY_SIGMAS`` standard errors plus
    the timestamps' jitter over the window). Times are sample timestamps
    (monotonic s); ``time_s`` is how far one may be from the instant it shows.
    """

    fraction: float
    departed: float  # first sample farther than the threshold from the start
    still_until: float  # the sample before it, still within the threshold
    reached: float  # last sample of the first window showing fraction × peak
    peak: float  # fitted peak speed (rad/s or m/s)
    peak_high: float  # the largest true peak the fits allow: max(speed + err)
    reached_speed_low: float  # the least true speed in that window: speed - err
    threshold: float  # departure threshold plus twice the feedback noise
    time_s: float
    departure_time_s: float  # the same for ``still_until`` (its own call's half)
    window_s: float  # the fits' span

    @property
    def took_s(self) -> float:
        """From departure to the end of the first window at the share."""
        return self.reached - self.departed

    def least_conformant_s(self, accel_time_s: float) -> float:
        """The shortest :attr:`took_s` an arm that honours ``accel_time_s``
        can show: its speed rises by at most a = peak / ``accel_time_s`` per
        second from rest. Derived term by term from the estimator:

        - A linear least-squares fit's rate is a weighted mean of the speed
          over its samples, the weights non-negative (for any spacing of the
          samples). So the speed was at least ``reached_speed_low`` at some
          instant t' no later than ``reached`` + ``time_s``; and the true
          peak is at most ``peak_high``, so a ≤ ``peak_high`` / accel time.
        - Departure is the first sample past ``threshold``; the crossing
          t_d came after ``still_until`` − ``departure_time_s``, so the
          sampling actually achieved there costs ``departed`` −
          ``still_until``.
        - At the crossing the arm had moved ``threshold`` from rest, so its
          speed was at most √(2 a threshold): the detector's own lag, which
          grows with the acceleration time (√(2 threshold T / peak)).

        Hence t' − t_d ≥ (``reached_speed_low`` − √(2 a threshold)) / a,
        and ``took_s`` ≥ that − (``departed`` − ``still_until``) −
        ``departure_time_s`` − ``time_s``. Nothing else is allowed: the
        window's span and the fits' uncertainty enter only through these
        bounds.
        """
        a = self.peak_high / accel_time_s
        if not (math.isfinite(a) and a > 0.0):
            return -math.inf  # no bound on the speed: nothing can be judged
        from_detection = (
            self.reached_speed_low - math.sqrt(2.0 * a * self.threshold)
        ) / a
        gap_s = self.departed - self.still_until
        return from_detection - gap_s - self.departure_time_s - self.time_s

    def allowance_s(self, accel_time_s: float) -> float:
        """How much less than ``fraction`` × ``accel_time_s`` the measurement
        allows (see :meth:`least_conformant_s`)."""
        return self.fraction * accel_time_s - self.least_conformant_s(accel_time_s)


def reach_window_s(
    tol: MotionTolerances, fraction: float, accel_time_s: float
) -> float:
    """The fit window that measures the time to ``fraction`` of the peak speed
    of a motion accelerating over ``accel_time_s`` most finely.

    A window of span w costs two ways (see
    :meth:`SpeedReached.least_conformant_s`): its last sample lies about
    w/2 past the instant its mean speed shows, and windows step by w/4, so
    :attr:`SpeedReached.took_s` runs up to 3w/4 long; and the timestamps'
    jitter u at both ends of a window gives each rate a relative error 2u/w
    (:meth:`MotionTolerances.rate_relative_uncertainty`), which at the share
    and at the peak widens the bound by about 2 × fraction × (2u/w) × T.
    Their sum 3w/4 + 4 fraction u T / w is least at w = √(16/3 fraction u
    T); never narrower than the run's fit window.
    """
    jitter_s = tol.rate_relative_uncertainty(1.0) / 2.0  # u (s)
    best = math.sqrt(16.0 / 3.0 * fraction * jitter_s * max(accel_time_s, 0.0))
    return max(tol.fit_window_s, best)


def speed_reached(
    trace: Trace,
    axes: int,
    tol: MotionTolerances,
    fraction: float,
    accel_time_s: float,
) -> SpeedReached | None:
    """When the joints first showed ``fraction`` of their peak speed, fitted
    over :func:`reach_window_s` for the ``accel_time_s`` being judged (None:
    no motion, or too few samples to fit)."""
    window = reach_window_s(tol, fraction, accel_time_s)
    t, q = trace.timely().joint_array(axes)
    fits = windowed_fits(t, q, window)
    moved = motion_window(trace, axes, tol.departure)
    if not fits or moved.departed is None or moved.still_until is None:
        return None
    still = next(j for j in trace.joints if j.t == moved.still_until)
    speed = np.abs(np.array([f.rate for f in fits]))  # (windows, axes)
    se = np.array([f.rate_se for f in fits])
    err = FIT_UNCERTAINTY_SIGMAS * se + tol.rate_relative_uncertainty(window) * speed
    err = np.where(np.isfinite(err), err, math.inf)
    fastest = np.max(speed, axis=1)
    axis = np.argmax(speed, axis=1)
    peak = float(np.max(fastest))
    k = int(np.argmax(fastest >= fraction * peak))
    return SpeedReached(
        fraction=fraction,
        departed=moved.departed,
        still_until=moved.still_until,
        reached=fits[k].t_mid + fits[k].half_span_s,
        peak=peak,
        peak_high=float(np.max(speed + err)),
        reached_speed_low=float(fastest[k] - err[k, axis[k]]),
        threshold=tol.departure + 2.0 * tol.noise,
        time_s=tol.time_s,
        departure_time_s=max(tol.time_s, still.half_s + tol.timing.cmd_cycle_s),
        window_s=window,
    )


# -- the fastest motion the limits allow -------------------------------------


def fastest_ptp_duration_s(
    delta: Sequence[float], max_speed: Sequence[float], accel_time_s: float
) -> float:
    """Duration of the slowest axis's trapezoid at ``max_speed`` reached in
    ``accel_time_s`` (the fastest a synchronised PTP within the limits can be)."""
    worst = 0.0
    for d, v in zip(delta, max_speed, strict=True):
        d, v = abs(float(d)), float(v)
        if d == 0.0 or v <= 0.0:
            continue
        a = v / accel_time_s if accel_time_s > 0 else math.inf
        if d >= v * v / a:
            worst = max(worst, d / v + v / a)
        else:
            worst = max(worst, 2.0 * math.sqrt(d / a))
    return worst
