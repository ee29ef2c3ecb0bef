"""Estimate from the samples when a motion ran and how fast it went.

:func:`motion_window` finds when the joints left their start and arrived at
their end. Speeds and accelerations come from least-squares fits over windows
of samples (:func:`windowed_fits`), never from differencing two samples:
:func:`peak_speed_joint`, :func:`peak_speed_cartesian`,
:func:`peak_accel_joint`, :func:`peak_accel_cartesian` give an
:class:`Estimate` (peak per channel and its uncertainty). Each fit carries
its own allowance, derived in one place (:class:`Fit`): its residuals'
standard errors, and the worst case its samples' timestamps allow, from each
call's own duration, the arm's cycle of staleness and the fit's weights over
the samples actually taken. :func:`speed_reached` finds when a share of the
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
    # The last sample still beyond the threshold from the end, before
    # ``arrived``: the arrival happened between the two.
    arrived_after: float | None = None

    @property
    def moved(self) -> bool:
        return self.departed is not None

    @property
    def duration_s(self) -> float:
        if self.departed is None or self.arrived is None:
            return 0.0
        return self.arrived - self.departed

    @property
    def duration_bounds_s(self) -> tuple[float, float]:
        """The least and the most the motion can have lasted, given the
        sampling achieved at its two ends: the departure lies between
        ``still_until`` and ``departed``, the arrival between
        ``arrived_after`` and ``arrived`` (a host that stalls the sampler for
        a while at either end widens them by the gap it left)."""
        if self.departed is None or self.arrived is None:
            return 0.0, 0.0
        first = self.departed if self.still_until is None else self.still_until
        last = self.arrived if self.arrived_after is None else self.arrived_after
        return max(0.0, last - self.departed), self.arrived - first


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
    arrived_after = None
    if not off_end.any():
        arrived = float(t[0]) if departed is None else departed
    else:
        last_off = int(np.nonzero(off_end)[0][-1])
        arrived = float(t[last_off + 1]) if last_off + 1 < len(t) else None
        arrived_after = float(t[last_off])
    return MotionWindow(departed, arrived, start, end, still_until, arrived_after)


# -- speeds and accelerations ----------------------------------------------------


@dataclass(frozen=True)
class Fit:
    """One least-squares fit over a window, and what its figures may be off by.

    Two kinds of error, each bounded where it arises:

    - ``rate_se`` / ``curvature_se``: standard errors from the fit's
      residuals (feedback noise, and the random part of the timestamps'
      error, which shows in the residuals).
    - ``rate_timing`` / ``curvature_timing``: the worst case the timestamps
      allow, in two parts. (1) The call: a sample stamped t (its call's
      midpoint) shows the arm at an instant within ``time_bound_s`` of t
      (:meth:`MotionTolerances.sample_time_bound_s`, half the call's own
      duration). Shifting sample i by δ_i moves its value by ẋ(t_i) δ_i, and
      a fitted coefficient is a fixed linear combination h·x of the samples
      (the rows of the design's pseudo-inverse, for the spacing actually
      achieved), so that error is at most Σ |h_i| |ẋ(t_i)| bound_i. ẋ comes
      from the fit itself (its rate, plus its curvature times the distance
      from the middle). (2) The arm's staleness: its feedback may be up to
      ``drift_s`` (one command cycle, :meth:`MotionTolerances.staleness_s`)
      old. A staleness common to the window biases nothing; one that drifts
      across the window (a sampler beating against the arm's cycle) by up
      to ``drift_s`` is a ramp δ = k dt with k ≤ drift_s / span, which
      scales the rate by k and adds 2 k a to the curvature. A drift that
      wraps within the window is a step, which the residuals show.

    ``rate_err`` and ``curvature_err`` are the allowance of each:
    FIT_UNCERTAINTY_SIGMAS standard errors plus the timing bound.
    """

    t_mid: float
    rate: np.ndarray  # first derivative per channel
    rate_se: np.ndarray  # its standard error
    curvature: np.ndarray  # second derivative per channel (quadratic fit)
    curvature_se: np.ndarray
    half_span_s: float = 0.0  # from t_mid to the window's first or last sample
    rate_timing: np.ndarray | None = None  # worst-case error from the stamps
    curvature_timing: np.ndarray | None = None

    @property
    def rate_err(self) -> np.ndarray:
        timing = 0.0 if self.rate_timing is None else self.rate_timing
        err = FIT_UNCERTAINTY_SIGMAS * self.rate_se + timing
        return np.where(np.isfinite(err), err, math.inf)

    @property
    def curvature_err(self) -> np.ndarray:
        timing = 0.0 if self.curvature_timing is None else self.curvature_timing
        err = FIT_UNCERTAINTY_SIGMAS * self.curvature_se + timing
        return np.where(np.isfinite(err), err, math.inf)


def windowed_fits(
    t: np.ndarray,
    x: np.ndarray,
    window_s: float,
    quadratic: bool = False,
    time_bound_s: np.ndarray | None = None,
    drift_s: float = 0.0,
) -> list[Fit]:
    """Least-squares fits of ``x`` (n, channels) over windows of ``window_s``.

    Windows step by a quarter of their span. Each fit is linear (rate) or
    quadratic (rate at the middle and second derivative), with standard
    errors from its residuals and, given each sample's ``time_bound_s``
    (n,) and the staleness ``drift_s``, the worst-case error its timestamps
    allow (see :class:`Fit`).
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float).reshape(len(t), -1)
    bound = (
        np.zeros(len(t)) if time_bound_s is None else np.asarray(time_bound_s, float)
    )
    fits: list[Fit] = []
    if len(t) < FIT_MIN_SAMPLES:
        return fits
    order = 3 if quadratic else 2
    step = window_s / 4.0
    t0 = float(t[0])
    while t0 + window_s <= float(t[-1]) + 1e-12:
        sel = (t >= t0) & (t <= t0 + window_s)
        if int(sel.sum()) >= max(FIT_MIN_SAMPLES, order + 2):
            fits.append(_fit(t[sel], x[sel], quadratic, bound[sel], drift_s))
        t0 += step
    return fits


def _fit(
    t: np.ndarray,
    x: np.ndarray,
    quadratic: bool,
    bound: np.ndarray | None = None,
    drift_s: float = 0.0,
) -> Fit:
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
    # The weights of each coefficient on the samples: coef = weights @ x.
    weights = cov @ design.T
    if quadratic:
        curv, curv_se = 2.0 * coef[2], 2.0 * np.sqrt(sigma2 * cov[2, 2])
        speed = np.abs(coef[1][None, :] + curv[None, :] * dt[:, None])
    else:
        curv = curv_se = np.zeros(x.shape[1])
        speed = np.repeat(np.abs(coef[1])[None, :], len(t), axis=0)
    b = np.zeros(len(t)) if bound is None else np.asarray(bound, dtype=float)
    shift = speed * b[:, None]  # (n, channels): how far a stamp's error moves x
    k = drift_s / max(float(t[-1] - t[0]), 1e-12)  # the staleness's drift rate
    rate_timing = np.abs(weights[1]) @ shift + k * np.max(speed, axis=0)
    curv_timing = (
        2.0 * np.abs(weights[2]) @ shift + 2.0 * k * np.abs(curv)
        if quadratic
        else np.zeros(x.shape[1])
    )
    return Fit(
        mid,
        coef[1],
        rate_se,
        curv,
        curv_se,
        float(t[-1] - mid),
        rate_timing,
        curv_timing,
    )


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


def _peak(fits: list[Fit], curvature: bool, channels: int) -> Estimate:
    """The largest |rate| (or |curvature|) per channel over the fits, with
    that fit's allowance (:attr:`Fit.rate_err` / :attr:`Fit.curvature_err`)."""
    if not fits:
        return Estimate(
            np.zeros(channels), np.full(channels, math.inf), np.zeros(channels), 0
        )
    vals = np.abs(np.array([f.curvature if curvature else f.rate for f in fits]))
    err = np.array([f.curvature_err if curvature else f.rate_err for f in fits])
    idx = np.argmax(vals, axis=0)
    cols = np.arange(vals.shape[1])
    at = np.array([fits[i].t_mid for i in idx])
    return Estimate(vals[idx, cols], err[idx, cols], at, len(fits))


def _time_bounds(samples, tol: MotionTolerances) -> np.ndarray:
    """Each sample's timestamp bound (s): see :class:`Fit`."""
    return np.array([tol.sample_time_bound_s(s.half_s) for s in samples], float)


def fit_window_s(trace: Trace, tol: MotionTolerances) -> float:
    """The span of one fit window over ``trace``: the run's
    (:attr:`MotionTolerances.fit_window_s`, from the sampling measured at the
    start of the run), or FIT_MIN_SAMPLES periods of the sampling this trace
    achieved, where that was slower. A loaded host samples a case more slowly
    than it sampled the link at the start: windows of the run's span then
    held too few samples to fit, and an estimate that rests on the fits saw
    nothing (a drawn arm's arrival lag came out 0, and its correct moving bit
    was failed)."""
    return max(tol.fit_window_s, FIT_MIN_SAMPLES * trace.sample_period_s())


def peak_speed_joint(
    trace: Trace, axes: int, tol: MotionTolerances, window_s: float | None = None
) -> Estimate:
    """Peak |speed| per arm axis (rad/s or m/s) from windowed linear fits."""
    window = window_s or fit_window_s(trace, tol)
    trace = trace.timely()
    t, q = trace.joint_array(axes)
    bounds = _time_bounds(trace.joints, tol)
    fits = windowed_fits(t, q, window, False, bounds, tol.staleness_s)
    return _peak(fits, False, axes)


def _cartesian_fits(
    trace: Trace, window: float, quadratic: bool, tol: MotionTolerances
) -> tuple[list[Fit], list[Fit]]:
    t, p = trace.position_array()
    bounds = _time_bounds(trace.poses, tol)
    pos_fits = windowed_fits(t, p, window, quadratic, bounds, tol.staleness_s)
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
                rot_fits.append(
                    _fit(t[sel], vecs, quadratic, bounds[sel], tol.staleness_s)
                )
            t0 += step
    return pos_fits, rot_fits


def peak_speed_cartesian(
    trace: Trace, tol: MotionTolerances, window_s: float | None = None
) -> Estimate:
    """Peak tool speed: channel 0 translation (m/s), 1 rotation (rad/s)."""
    window = window_s or fit_window_s(trace, tol)
    trace = trace.timely()
    pos_fits, rot_fits = _cartesian_fits(trace, window, False, tol)
    return _combine(_norm_peak(pos_fits, False), _norm_peak(rot_fits, False))


def _norm_peak(fits: list[Fit], curvature: bool) -> tuple[float, float, float, int]:
    """The largest norm of the fits' rate (or curvature) vectors: (value, its
    allowance, when, windows). The allowance of a norm is at most the norm of
    the channels' allowances."""
    best = (0.0, math.inf, 0.0, 0)
    for f in fits:
        vec, err = (f.curvature, f.curvature_err) if curvature else (f.rate, f.rate_err)
        value = float(np.linalg.norm(vec))
        if value >= best[0]:
            best = (value, float(np.linalg.norm(err)), f.t_mid, len(fits))
    return best


def _combine(trans, rot) -> Estimate:
    peak = np.array([trans[0], rot[0]])
    unc = np.array([trans[1], rot[1]])
    return Estimate(peak, unc, np.array([trans[2], rot[2]]), min(trans[3], rot[3]))


def peak_accel_joint(
    trace: Trace, axes: int, tol: MotionTolerances, window_s: float | None = None
) -> Estimate:
    """Peak |acceleration| per arm axis from windowed quadratic fits."""
    window = window_s or 2.0 * fit_window_s(trace, tol)
    trace = trace.timely()
    t, q = trace.joint_array(axes)
    bounds = _time_bounds(trace.joints, tol)
    fits = windowed_fits(t, q, window, True, bounds, tol.staleness_s)
    return _peak(fits, True, axes)


def peak_accel_cartesian(
    trace: Trace, tol: MotionTolerances, window_s: float | None = None
) -> Estimate:
    """Peak tool acceleration: 0 translation (m/s²), 1 rotation (rad/s²)."""
    window = window_s or 2.0 * fit_window_s(trace, tol)
    trace = trace.timely()
    pos_fits, rot_fits = _cartesian_fits(trace, window, True, tol)
    return _combine(_norm_peak(pos_fits, True), _norm_peak(rot_fits, True))


# -- how long after its arrival an arm may still be moving -----------------------


def arrival_lag_s(trace: Trace, axes: int, tol: MotionTolerances) -> float:
    """How long the joints may still have been moving after
    :attr:`MotionWindow.arrived`, the first sample within the departure
    threshold of their end: the detector's own lag at arrival.

    Decelerating at a to rest, an axis is ½ a τ² from its end τ before it
    stops, so it covers the last ``tol.departure`` in √(2 threshold / a). The
    axis that decides the arrival is the one farthest from its end, the one
    decelerating hardest for a synchronised motion, so a is a lower bound of
    that axis's deceleration, the larger of two:

    - the largest per-axis peak acceleration the fits allow at least (peak
      less its allowance, :func:`peak_accel_joint`);
    - the largest per-axis peak speed the fits allow at least, over the
      longest the motion can have lasted (:attr:`MotionWindow.duration_bounds_s`):
      its deceleration, from that speed to rest, took no longer than the
      whole motion.

    Where neither can be told (too few samples to fit, or a motion lost in
    the noise), the whole motion's duration: at a constant deceleration the
    last stretch takes no longer than the deceleration, which takes no longer
    than the motion. A measurement that cannot tell the deceleration never
    allows nothing: an arm slow to stop then has its correct bit failed.
    """
    window = motion_window(trace, axes, tol.departure)
    longest_s = window.duration_bounds_s[1]
    bounds = [0.0]
    accel = peak_accel_joint(trace, axes, tol)
    if accel.windows:
        bounds.append(float(np.max(accel.peak - accel.uncertainty)))
    speed = peak_speed_joint(trace, axes, tol)
    if speed.windows and longest_s > 0.0:
        bounds.append(float(np.max(speed.peak - speed.uncertainty)) / longest_s)
    a = max(b for b in bounds if math.isfinite(b))
    if a <= 0.0:
        return longest_s
    return min(longest_s, math.sqrt(2.0 * (tol.departure + 2.0 * tol.noise) / a))


# -- when a share of the peak speed was reached --------------------------------


@dataclass(frozen=True)
class SpeedReached:
    """When a joint motion first showed ``fraction`` of its peak speed, after
    its departure, and the bounds that measurement carries.

    Speeds are those of :func:`windowed_fits` (the largest |rate| of any axis
    in a window); ``err`` of a fit is its :attr:`Fit.rate_err`, as for
    :func:`peak_speed_joint` (``FIT_UNCERTAINTY_SIGMAS`` standard errors plus
    the worst case the samples' timestamps allow). Times are sample timestamps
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
    tol: MotionTolerances,
    fraction: float,
    accel_time_s: float,
    floor_s: float | None = None,
) -> float:
    """The fit window that measures the time to ``fraction`` of the peak speed
    of a motion accelerating over ``accel_time_s`` most finely.

    A window of span w costs two ways (see
    :meth:`SpeedReached.least_conformant_s`): its last sample lies about
    w/2 past the instant its mean speed shows, and windows step by w/4, so
    :attr:`SpeedReached.took_s` runs up to 3w/4 long; and a typical call's
    timestamp bound u (:meth:`MotionTolerances.sample_time_bound_s`) and the
    feedback's staleness c (:attr:`MotionTolerances.staleness_s`) give each
    rate a relative error up to 3u/w + c/w (evenly spaced samples;
    :class:`Fit`), which at the share and at the peak widens the bound by
    about 2 × fraction × (3u + c)/w × T. Their sum 3w/4 + 2 fraction (3u +
    c) T / w is least at w = √(8 fraction (u + c/3) T); never narrower than
    ``floor_s``, by default the run's fit window (:func:`fit_window_s` of the
    trace where there is one).
    """
    u_s = tol.sample_time_bound_s(tol.link.rtt_median_s / 2.0)
    best = math.sqrt(
        8.0 * fraction * (u_s + tol.staleness_s / 3.0) * max(accel_time_s, 0.0)
    )
    return max(tol.fit_window_s if floor_s is None else floor_s, best)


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
    window = reach_window_s(tol, fraction, accel_time_s, fit_window_s(trace, tol))
    timely = trace.timely()
    t, q = timely.joint_array(axes)
    bounds = _time_bounds(timely.joints, tol)
    fits = windowed_fits(t, q, window, False, bounds, tol.staleness_s)
    moved = motion_window(trace, axes, tol.departure)
    if not fits or moved.departed is None or moved.still_until is None:
        return None
    still = next(j for j in trace.joints if j.t == moved.still_until)
    speed = np.abs(np.array([f.rate for f in fits]))  # (windows, axes)
    err = np.array([f.rate_err for f in fits])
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
