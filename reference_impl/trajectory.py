"""Trajectories of the reference arm: geometric paths P(s) and time laws s(t).

A motion is a path over s in [0, 1] (joint values of every axis, gripper
included) and a time law s(t) that is the fastest the limits allow: a
trapezoid, or a triangle for short moves, with the acceleration limit derived
from the effective acceleration time. Pause and stop are deceleration laws with
the same acceleration limit; resume is a new law from the halted s to 1.
Everything here is pure: no threads, no clocks, no kinematics library (the
Cartesian sampler takes the IK and FK it needs as callables).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

# Coarsest spacing of the initial IK grid along a Cartesian path; the grid is
# refined wherever joint interpolation strays from the path.
PATH_GRID_STEP_M = 0.005
PATH_GRID_STEP_RAD = 0.02
# Largest deviation of the joint-interpolated path from the Cartesian path.
PATH_TOLERANCE_M = 1e-4
PATH_TOLERANCE_RAD = 1e-4
# A jump larger than this between neighbouring IK samples means a posture
# change or a singularity, never a continuous path.
PATH_MAX_JOINT_STEP_RAD = 0.05
PATH_MAX_REFINE_DEPTH = 14
# Points closer than this (or a triangle thinner than this) make no circle.
ARC_DEGENERATE_M = 1e-6
# Density of the scan for the first soft-limit crossing along a path.
LIMIT_SCAN_SAMPLES = 400
LIMIT_BISECT_STEPS = 50
# A stop that ends this close to the law's end (relative) ends exactly there,
# so no sliver of motion is left to resume.
S_SNAP = 1e-12


class PlanningError(ValueError):
    """The requested path cannot be built (degenerate arc, unreachable point)."""


# --------------------------------------------------------------------------
# Rotations
# --------------------------------------------------------------------------


def so3_log(rot: np.ndarray) -> np.ndarray:
    """The rotation vector (axis * angle, angle in [0, pi]) of a rotation matrix."""
    cos_angle = max(-1.0, min(1.0, (float(np.trace(rot)) - 1.0) / 2.0))
    angle = math.acos(cos_angle)
    if angle < 1e-12:
        return np.zeros(3)
    if math.pi - angle < 1e-6:
        # Near pi the antisymmetric part vanishes: take the axis from R + I.
        sym = (rot + np.eye(3)) / 2.0
        col = int(np.argmax(np.linalg.norm(sym, axis=0)))
        axis = sym[:, col] / np.linalg.norm(sym[:, col])
        return axis * angle
    vee = np.array(
        [rot[2, 1] - rot[1, 2], rot[0, 2] - rot[2, 0], rot[1, 0] - rot[0, 1]]
    )
    return vee * (angle / (2.0 * math.sin(angle)))


def so3_exp(vec: np.ndarray) -> np.ndarray:
    """The rotation matrix of a rotation vector (Rodrigues)."""
    angle = float(np.linalg.norm(vec))
    if angle < 1e-12:
        return np.eye(3)
    k = np.asarray(vec, dtype=float) / angle
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * kx + (1.0 - math.cos(angle)) * (kx @ kx)


def pose(rot: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """A 4x4 homogeneous transform from a rotation and a position."""
    out = np.eye(4)
    out[:3, :3] = rot
    out[:3, 3] = pos
    return out


# --------------------------------------------------------------------------
# Time laws
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class Phase:
    """Constant acceleration from (s, v) at relative time t0 for duration_s."""

    t0: float
    s: float
    v: float
    a: float
    duration_s: float


@dataclass(frozen=True)
class TimeLaw:
    """s(t) for t in [0, duration_s] (relative time); at rest after the end."""

    phases: tuple[Phase, ...]
    s_start: float
    s_end: float
    duration_s: float
    accel: float  # the acceleration limit (1/s^2) the law was built with

    def at(self, t: float) -> tuple[float, float]:
        """(s, ds/dt) at relative time t; exact endpoints outside [0, duration]."""
        if t <= 0.0 or not self.phases:
            if not self.phases:
                return self.s_end, 0.0
            first = self.phases[0]
            return first.s, first.v
        if t >= self.duration_s:
            return self.s_end, 0.0
        for ph in reversed(self.phases):
            if t >= ph.t0:
                tau = t - ph.t0
                s = ph.s + ph.v * tau + 0.5 * ph.a * tau * tau
                v = ph.v + ph.a * tau
                return min(s, self.s_end), max(v, 0.0)
        return self.s_start, self.phases[0].v  # unreachable: t > 0 = phases[0].t0

    def time_at(self, s_target: float) -> float | None:
        """The first relative time at which s reaches s_target (None if never)."""
        if s_target <= self.s_start:
            return 0.0
        if s_target > self.s_end:
            return None
        for ph in self.phases:
            s_after = ph.s + ph.v * ph.duration_s + 0.5 * ph.a * ph.duration_s**2
            if s_target <= s_after or ph is self.phases[-1]:
                delta = s_target - ph.s
                root = math.sqrt(max(ph.v * ph.v + 2.0 * ph.a * delta, 0.0))
                denom = ph.v + root
                tau = 2.0 * delta / denom if denom > 0.0 else 0.0
                return ph.t0 + min(max(tau, 0.0), ph.duration_s)
        return self.duration_s


def _law(phases: list[Phase], s_start: float, s_end: float, accel: float) -> TimeLaw:
    kept = tuple(p for p in phases if p.duration_s > 0.0)
    duration = sum(p.duration_s for p in kept)
    return TimeLaw(kept, s_start, s_end, duration, accel)


def min_time_law(
    s0: float, s1: float, v_max: float, accel: float, v0: float = 0.0
) -> TimeLaw:
    """The fastest law from s0 at speed v0 to rest at s1 (s1 >= s0).

    Trapezoid when the distance allows reaching v_max, triangle otherwise; the
    acceleration never exceeds `accel` (except by rounding when v0 already
    needs all of [s0, s1] to stop, where it is raised just enough to land on s1).
    """
    if v_max <= 0.0 or accel <= 0.0:
        raise ValueError("speed and acceleration limits must be positive")
    d = max(s1 - s0, 0.0)
    v0 = min(max(v0, 0.0), v_max)
    if d <= 0.0 and v0 == 0.0:
        return _law([], s0, s0, accel)
    d_stop = v0 * v0 / (2.0 * accel)
    if d <= d_stop:
        a_stop = v0 * v0 / (2.0 * d) if d > 0.0 else accel
        return _law([Phase(0.0, s0, v0, -a_stop, v0 / a_stop)], s0, s1, accel)
    v_peak = math.sqrt(accel * d + 0.5 * v0 * v0)
    if v_peak <= v_max:
        t_up = (v_peak - v0) / accel
        s_mid = s0 + (v_peak * v_peak - v0 * v0) / (2.0 * accel)
        phases = [
            Phase(0.0, s0, v0, accel, t_up),
            Phase(t_up, s_mid, v_peak, -accel, v_peak / accel),
        ]
        return _law(phases, s0, s1, accel)
    t_up = (v_max - v0) / accel
    d_up = (v_max * v_max - v0 * v0) / (2.0 * accel)
    d_down = v_max * v_max / (2.0 * accel)
    t_cruise = (d - d_up - d_down) / v_max
    phases = [
        Phase(0.0, s0, v0, accel, t_up),
        Phase(t_up, s0 + d_up, v_max, 0.0, t_cruise),
        Phase(t_up + t_cruise, s1 - d_down, v_max, -accel, v_max / accel),
    ]
    return _law(phases, s0, s1, accel)


def trapezoid_duration_s(distance: float, v_max: float, accel_time_s: float) -> float:
    """Analytic minimum rest-to-rest time over `distance` (acceleration v_max/T)."""
    accel = v_max / accel_time_s
    if distance >= v_max * accel_time_s:
        return distance / v_max + accel_time_s
    return 2.0 * math.sqrt(distance / accel)


def stop_law(law: TimeLaw, t: float) -> TimeLaw:
    """Decelerate from the state of `law` at relative time t to rest.

    Uses the law's own acceleration limit and never passes the law's end.
    """
    s, v = law.at(t)
    if v <= 0.0:
        return _law([], s, s, law.accel)
    a = law.accel
    s_end = s + v * v / (2.0 * a)
    if s_end > law.s_end - S_SNAP * max(1.0, abs(law.s_end)):
        s_end = law.s_end
        a = v * v / (2.0 * (s_end - s)) if s_end > s else a
    return _law([Phase(0.0, s, v, -a, v / a)], s, s_end, law.accel)


# --------------------------------------------------------------------------
# Paths
# --------------------------------------------------------------------------


class Path:
    """A geometric path in joint space: q(s) for s in [0, 1]."""

    def q(self, s: float) -> np.ndarray:
        raise NotImplementedError

    def dq_ds(self, s: float) -> np.ndarray:
        raise NotImplementedError

    def q_many(self, s: np.ndarray) -> np.ndarray:
        """q(s) of each s (len(s) x axes): the same values as :meth:`q`."""
        return np.array([self.q(float(v)) for v in s])

    def breakpoints(self) -> np.ndarray:
        """Values of s where the path's slope may change (0 and 1 included)."""
        return np.array([0.0, 1.0])

    def max_slope(self) -> np.ndarray:
        """max over s of |dq_i/ds|, per axis."""
        raise NotImplementedError


@dataclass(frozen=True)
class JointPath(Path):
    """Straight line in joint space: every axis starts and ends together."""

    q0: np.ndarray
    q1: np.ndarray

    def q(self, s: float) -> np.ndarray:
        if s >= 1.0:
            return self.q1.copy()
        if s <= 0.0:
            return self.q0.copy()
        return self.q0 + s * (self.q1 - self.q0)

    def q_many(self, s: np.ndarray) -> np.ndarray:
        # The same operations as q(), element by element: the same values.
        s = np.asarray(s, dtype=float)
        out = self.q0 + s[:, None] * (self.q1 - self.q0)
        out[s >= 1.0] = self.q1
        out[s <= 0.0] = self.q0
        return out

    def dq_ds(self, s: float) -> np.ndarray:
        return self.q1 - self.q0

    def max_slope(self) -> np.ndarray:
        return np.abs(self.q1 - self.q0)


@dataclass(frozen=True)
class SampledPath(Path):
    """Joint values sampled along s; linear interpolation between samples."""

    s_grid: np.ndarray  # strictly increasing, from 0 to 1
    q_grid: np.ndarray  # len(s_grid) x axes

    def q(self, s: float) -> np.ndarray:
        if s >= 1.0:
            return self.q_grid[-1].copy()
        if s <= 0.0:
            return self.q_grid[0].copy()
        k = int(np.searchsorted(self.s_grid, s, side="right")) - 1
        k = min(max(k, 0), len(self.s_grid) - 2)
        frac = (s - self.s_grid[k]) / (self.s_grid[k + 1] - self.s_grid[k])
        return self.q_grid[k] + frac * (self.q_grid[k + 1] - self.q_grid[k])

    def q_many(self, s: np.ndarray) -> np.ndarray:
        # The same operations as q(), element by element: the same values.
        s = np.asarray(s, dtype=float)
        grid, q = self.s_grid, self.q_grid
        k = np.clip(np.searchsorted(grid, s, side="right") - 1, 0, len(grid) - 2)
        frac = (s - grid[k]) / (grid[k + 1] - grid[k])
        out = q[k] + frac[:, None] * (q[k + 1] - q[k])
        out[s >= 1.0] = q[-1]
        out[s <= 0.0] = q[0]
        return out

    def dq_ds(self, s: float) -> np.ndarray:
        k = int(np.searchsorted(self.s_grid, s, side="right")) - 1
        k = min(max(k, 0), len(self.s_grid) - 2)
        ds = self.s_grid[k + 1] - self.s_grid[k]
        return (self.q_grid[k + 1] - self.q_grid[k]) / ds

    def breakpoints(self) -> np.ndarray:
        return self.s_grid

    def max_slope(self) -> np.ndarray:
        slopes = np.diff(self.q_grid, axis=0) / np.diff(self.s_grid)[:, None]
        return np.max(np.abs(slopes), axis=0)


# --------------------------------------------------------------------------
# Cartesian geometry (control point poses along s)
# --------------------------------------------------------------------------


class Geometry:
    """A Cartesian path: the 4x4 pose at s, its length (m) and turn (rad)."""

    length_m: float
    angle_rad: float

    def pose_at(self, s: float) -> np.ndarray:
        raise NotImplementedError


@dataclass
class LineGeometry(Geometry):
    """Position lerp and orientation slerp with the same s."""

    start: np.ndarray
    target: np.ndarray
    length_m: float = field(init=False)
    angle_rad: float = field(init=False)
    _rotvec: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._rotvec = so3_log(self.start[:3, :3].T @ self.target[:3, :3])
        self.length_m = float(np.linalg.norm(self.target[:3, 3] - self.start[:3, 3]))
        self.angle_rad = float(np.linalg.norm(self._rotvec))

    def pose_at(self, s: float) -> np.ndarray:
        if s >= 1.0:
            return self.target.copy()
        if s <= 0.0:
            return self.start.copy()
        p0, p1 = self.start[:3, 3], self.target[:3, 3]
        rot = self.start[:3, :3] @ so3_exp(s * self._rotvec)
        return pose(rot, p0 + s * (p1 - p0))


@dataclass
class ArcGeometry(Geometry):
    """The arc of the circle through start, via and target, passing via.

    Orientation: slerp from the start's to the target's (the via's rotation
    does not shape the path). Raises PlanningError for collinear or
    coincident points.
    """

    start: np.ndarray
    via_pos: np.ndarray
    target: np.ndarray
    length_m: float = field(init=False)
    angle_rad: float = field(init=False)
    center: np.ndarray = field(init=False)
    radius_m: float = field(init=False)
    sweep_rad: float = field(init=False)
    via_s: float = field(init=False)

    def __post_init__(self) -> None:
        p0 = self.start[:3, 3]
        pv = np.asarray(self.via_pos, dtype=float)
        p1 = self.target[:3, 3]
        u, w = pv - p0, p1 - p0
        if (
            min(np.linalg.norm(u), np.linalg.norm(w), np.linalg.norm(p1 - pv))
            < ARC_DEGENERATE_M
        ):
            raise PlanningError("two of the arc's three points coincide")
        n = np.cross(u, w)
        n_norm = float(np.linalg.norm(n))
        # |u x w| / |w| is the via's distance from the chord start-target.
        if n_norm / float(np.linalg.norm(w)) < ARC_DEGENERATE_M:
            raise PlanningError("the arc's three points lie on one line")
        offset = (np.dot(u, u) * np.cross(w, n) + np.dot(w, w) * np.cross(n, u)) / (
            2.0 * n_norm * n_norm
        )
        self.center = p0 + offset
        self.radius_m = float(np.linalg.norm(offset))
        self._e1 = (p0 - self.center) / self.radius_m
        self._e2 = np.cross(n / n_norm, self._e1)
        # Start -> via -> target is counter-clockwise about n by construction.
        self.sweep_rad = self._angle_of(p1)
        self.via_s = self._angle_of(pv) / self.sweep_rad
        self._rotvec = so3_log(self.start[:3, :3].T @ self.target[:3, :3])
        self.length_m = self.radius_m * self.sweep_rad
        self.angle_rad = float(np.linalg.norm(self._rotvec))

    def _angle_of(self, p: np.ndarray) -> float:
        d = p - self.center
        ang = math.atan2(float(np.dot(d, self._e2)), float(np.dot(d, self._e1)))
        return ang if ang > 0.0 else ang + 2.0 * math.pi

    def position_at(self, s: float) -> np.ndarray:
        ang = s * self.sweep_rad
        return self.center + self.radius_m * (
            math.cos(ang) * self._e1 + math.sin(ang) * self._e2
        )

    def pose_at(self, s: float) -> np.ndarray:
        if s >= 1.0:
            return self.target.copy()
        if s <= 0.0:
            return self.start.copy()
        rot = self.start[:3, :3] @ so3_exp(s * self._rotvec)
        return pose(rot, self.position_at(s))


# --------------------------------------------------------------------------
# Sampling a Cartesian path into joint space
# --------------------------------------------------------------------------

Solver = Callable[[float, np.ndarray], "np.ndarray | None"]
Deviation = Callable[[float, np.ndarray], tuple[float, float]]


def sample_path(
    solve: Solver,
    deviation: Deviation,
    q_start: np.ndarray,
    n_initial: int,
) -> SampledPath:
    """Joint samples of a Cartesian path, fine enough to follow it closely.

    `solve(s, seed)` gives the joint values at s (None when unreachable),
    `deviation(s, q)` the (position m, rotation rad) error of joint values q
    against the path at s. Between neighbouring samples, linear joint
    interpolation stays within PATH_TOLERANCE_* of the path (checked at the
    midpoint; refined there otherwise). Raises PlanningError when a point is
    unreachable or the joint path is not continuous (posture change).
    """
    n_initial = max(int(n_initial), 2)
    s_vals: list[float] = [0.0]
    q_vals: list[np.ndarray] = [np.asarray(q_start, dtype=float)]
    targets = [k / n_initial for k in range(1, n_initial + 1)]
    for s_next in targets:
        _extend(solve, deviation, s_vals, q_vals, s_next, 0)
    return SampledPath(np.array(s_vals), np.array(q_vals))


def _extend(
    solve: Solver,
    deviation: Deviation,
    s_vals: list[float],
    q_vals: list[np.ndarray],
    s_next: float,
    depth: int,
) -> None:
    s_prev, q_prev = s_vals[-1], q_vals[-1]
    q_next = solve(s_next, q_prev)
    if q_next is None:
        raise PlanningError(f"the path is unreachable at s = {s_next:.4f}")
    q_next = np.asarray(q_next, dtype=float)
    s_mid = 0.5 * (s_prev + s_next)
    jump = float(np.max(np.abs(q_next - q_prev)))
    pos_err, rot_err = deviation(s_mid, 0.5 * (q_prev + q_next))
    fine = (
        jump <= PATH_MAX_JOINT_STEP_RAD
        and pos_err <= PATH_TOLERANCE_M
        and rot_err <= PATH_TOLERANCE_RAD
    )
    if fine:
        s_vals.append(s_next)
        q_vals.append(q_next)
        return
    if depth >= PATH_MAX_REFINE_DEPTH:
        raise PlanningError(
            f"the joint path is not continuous near s = {s_next:.4f} "
            "(posture change or singularity)"
        )
    _extend(solve, deviation, s_vals, q_vals, s_mid, depth + 1)
    _extend(solve, deviation, s_vals, q_vals, s_next, depth + 1)


def initial_grid_size(geometry: Geometry) -> int:
    """Number of initial IK samples for a Cartesian path."""
    return max(
        4,
        math.ceil(geometry.length_m / PATH_GRID_STEP_M),
        math.ceil(geometry.angle_rad / PATH_GRID_STEP_RAD),
    )


# --------------------------------------------------------------------------
# Speed limits and soft-limit crossings
# --------------------------------------------------------------------------


def path_speed_limit(
    path: Path,
    joint_speed_max: Sequence[float],
    geometry: Geometry | None = None,
    translation_max_m_s: float = math.inf,
    rotation_max_rad_s: float = math.inf,
) -> float:
    """Largest ds/dt that keeps every axis (and the tool) within its speed."""
    limit = math.inf
    for slope, vmax in zip(path.max_slope(), joint_speed_max, strict=True):
        if slope > 1e-12:
            limit = min(limit, float(vmax) / float(slope))
    if geometry is not None:
        if geometry.length_m > 1e-12:
            limit = min(limit, translation_max_m_s / geometry.length_m)
        if geometry.angle_rad > 1e-12:
            limit = min(limit, rotation_max_rad_s / geometry.angle_rad)
    return limit


def scan_grid(path: Path, n_scan: int = LIMIT_SCAN_SAMPLES) -> np.ndarray:
    """The s at which :func:`first_exit` looks: the path's breakpoints plus
    n_scan uniform points."""
    return np.union1d(path.breakpoints(), np.linspace(0.0, 1.0, n_scan + 1))


def first_exit(
    path: Path,
    inside: Callable[[np.ndarray], bool],
    n_scan: int = LIMIT_SCAN_SAMPLES,
    *,
    grid: np.ndarray | None = None,
    inside_grid: np.ndarray | None = None,
) -> float | None:
    """The last s inside before the path first leaves the set `inside`.

    None when it never leaves. Only a transition from inside to outside counts
    (a path that starts outside is not stopped for being there). The scan grid
    is :func:`scan_grid`'s; the crossing is then bisected, so the returned s
    is inside and within rounding of the boundary. A caller that can judge
    the whole grid at once passes ``grid`` and ``inside_grid`` (``inside`` of
    each grid point, the same answers): a motion command's planning is then
    one batch, not hundreds of calls.
    """
    if grid is None:
        grid = scan_grid(path, n_scan)
    if inside_grid is None:
        inside_grid = np.array([bool(inside(path.q(float(s)))) for s in grid])
    leaves = np.flatnonzero(inside_grid[:-1] & ~inside_grid[1:])
    if not leaves.size:
        return None
    k = int(leaves[0]) + 1
    lo, hi = float(grid[k - 1]), float(grid[k])
    for _ in range(LIMIT_BISECT_STEPS):
        mid = 0.5 * (lo + hi)
        if inside(path.q(mid)):
            lo = mid
        else:
            hi = mid
    return lo


@dataclass(frozen=True)
class Motion:
    """A fully planned motion: path, speed/acceleration limits on s, halt point.

    `halt_s` < 1 means the path leaves a soft limit: the motion stops there at
    once and raises the alarm (`halt_alarm_code`, `halt_description`).
    """

    path: Path
    sdot_max: float
    sddot_max: float
    kind: str = "ptp_joint"
    halt_s: float = 1.0
    halt_alarm_code: int = 0
    halt_description: str = ""

    def law(self, s0: float = 0.0, v0: float = 0.0) -> TimeLaw:
        """The fastest law from s0 (at speed v0) to the end of the path."""
        if not math.isfinite(self.sdot_max):
            return _law([], 1.0, 1.0, math.inf)  # a path of zero length
        return min_time_law(s0, 1.0, self.sdot_max, self.sddot_max, v0)

    def end_q(self) -> np.ndarray:
        return self.path.q(self.halt_s)


def ptp_limits(
    path: Path, speed_max: Sequence[float], ratio: float, accel_time_s: float
) -> tuple[float, float]:
    """(ds/dt max, d2s/dt2 max) of a synchronised PTP joint motion.

    ds/dt = min_i(ratio * vmax_i / |dq_i|), d2s/dt2 = that / accel_time, so no
    axis accelerates faster than ratio * vmax_i / accel_time.
    """
    scaled = [ratio * float(v) for v in speed_max]
    sdot = path_speed_limit(path, scaled)
    return sdot, sdot / accel_time_s  # both infinite when nothing moves
