"""Watch an arm in motion, and judge what it did from the samples.

Motion rules are judged from what the arm does, not from what it answers. This
module samples the arm through the instrumented client while it moves and
turns the samples into findings; cases turn findings into verdicts.

Sampling
--------
:class:`Sampler` polls ``getFeedbackPosJoint``, ``getFeedbackPosCartesian``
and ``getState`` (each optional) in a background thread, once per command
cycle or as fast as the round trips allow when they take longer. Every sample
carries the midpoint of its call on the monotonic clock and is emitted as a
:class:`~conformance.link.records.SampleRecord` on the run's recorder (so it lands
in the trace)::

    sampler = Sampler.for_session(session_)          # or Sampler(common, ...)
    with sampler:                                    # start() ... stop()
        middle.call("movePTPJointAbs", target)
        sampler.wait_rest()                          # moving bit seen 0 again
    trace = sampler.trace                            # a Trace

or in one call, for the common case of one command and its whole motion::

    reply, trace = watch_motion(session_, lambda: middle.call("stop"))

A link that breaks while sampling ends the sampling; ``trace.link_error``
says how, and :func:`require_trace` turns it into the case's ``error``.

The link
--------
:func:`measure_link` (run once at the start of a run, kept as
``session_.link``) measures the round trip of a getter and the jitter of the
sampling period; :class:`MotionTolerances` widens every timing tolerance by
them, by the command cycle and by ``--timeout-scale``.

Estimators and checks
---------------------
Speeds and accelerations come from least-squares fits over windows of
samples (:func:`windowed_fits`), never from differencing two samples:
:func:`peak_speed_joint`, :func:`peak_speed_cartesian`,
:func:`peak_accel_joint`, :func:`peak_accel_cartesian` give an
:class:`Estimate` (peak per channel and its uncertainty from the fits'
residuals and the link). The checks return a :class:`Finding` (``ok``,
``what``, ``expected``, ``actual``) that :func:`judge_finding` hands to the
case's judge: :func:`reached_joint`, :func:`reached_pose`,
:func:`synchronised`, :func:`straight_line`, :func:`on_arc`,
:func:`speed_within`, :func:`accel_within`, :func:`cruise_not_before`,
:func:`moving_bit_over_motion`, :func:`visits_in_order`,
:func:`stayed_in_box`. :func:`fastest_ptp_duration_s` is the duration a
synchronised trapezoid at the limits would take (reported, never judged).
"""

from __future__ import annotations

import math
import statistics
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from conformance.link.client import ArmClient, Reply
from conformance.link.records import Recorder, SampleRecord
from conformance.spec.tolerances import (
    CARTESIAN_REACHED_M,
    CARTESIAN_REACHED_RAD,
    DEPARTURE_THRESHOLD_RAD,
    FIT_MIN_SAMPLES,
    FIT_UNCERTAINTY_SIGMAS,
    FIT_WINDOW_CYCLES,
    FIT_WINDOW_MIN_S,
    LINK_PROBE_CALLS,
    LINK_PROBE_SAMPLES,
    PATH_DEVIATION_M,
    PATH_DEVIATION_RAD,
    POSE_REACHED_RAD,
    PROGRESS_TOLERANCE,
    REST_CONFIRM_SAMPLES,
    SYNC_MIN_DISPLACEMENT_RAD,
    TIMELY_FACTOR,
    TIMELY_FLOOR_S,
    Timing,
)
from conformance.spec.vocabulary import BROKEN_LINK, OK, STATE_MOVING
from conformance.suite.checks import CaseError, Judge, describe_reply

# -- samples ------------------------------------------------------------------


@dataclass(frozen=True)
class JointSample:
    t: float  # monotonic midpoint of the call (s)
    q: tuple[float, ...]
    half_s: float = 0.0  # half the call's duration: how far off t may be


@dataclass(frozen=True)
class PoseSample:
    t: float
    pose: np.ndarray  # 3x4: rotation and translation (m), robot frame
    elbow: float
    struct_flag: int
    half_s: float = 0.0  # half the call's duration: how far off t may be

    @property
    def position(self) -> np.ndarray:
        return self.pose[:, 3]

    @property
    def rotation(self) -> np.ndarray:
        return self.pose[:, :3]


@dataclass(frozen=True)
class StateSample:
    t: float
    bits: int


@dataclass
class Trace:
    """What a :class:`Sampler` saw, in time order per kind."""

    joints: list[JointSample] = field(default_factory=list)
    poses: list[PoseSample] = field(default_factory=list)
    states: list[StateSample] = field(default_factory=list)
    t_start: float = 0.0
    t_end: float = 0.0
    link_error: str | None = None

    def timely(self) -> Trace:
        """The trace without the samples whose call took far longer than its
        peers: a stalled call's midpoint is no good time for a rate fit (on a
        loaded host one such sample makes a fitted acceleration several times
        too high). Positions are judged from every sample; rates from these.
        """

        def keep(samples: list) -> list:
            if len(samples) < FIT_MIN_SAMPLES:
                return samples
            typical = float(np.median([s.half_s for s in samples]))
            bound = max(TIMELY_FACTOR * typical, TIMELY_FLOOR_S)
            return [s for s in samples if s.half_s <= bound]

        return Trace(
            joints=keep(self.joints),
            poses=keep(self.poses),
            states=self.states,
            t_start=self.t_start,
            t_end=self.t_end,
            link_error=self.link_error,
        )

    def joint_array(self, axes: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Times (n,) and joint values (n, axes)."""
        t = np.array([s.t for s in self.joints], dtype=float)
        q = np.array([s.q[:axes] for s in self.joints], dtype=float)
        return t, q.reshape(len(t), -1)

    def position_array(self) -> tuple[np.ndarray, np.ndarray]:
        t = np.array([s.t for s in self.poses], dtype=float)
        p = np.array([s.position for s in self.poses], dtype=float)
        return t, p.reshape(len(t), 3)

    def states_between(self, t0: float, t1: float) -> list[StateSample]:
        return [s for s in self.states if t0 <= s.t <= t1]


def pose_matrix(car_pos) -> np.ndarray:
    """A 3x4 numpy pose from an HgMatrix (nested lists)."""
    return np.array([[float(x) for x in row] for row in car_pos], dtype=float)


# -- the link -------------------------------------------------------------------


@dataclass(frozen=True)
class LinkStats:
    """Round trips and sampling jitter measured at the start of a run."""

    rtt_median_s: float
    rtt_p95_s: float
    sample_period_s: float  # median period the sampler achieved
    sample_jitter_s: float  # p95 of |period - median period|

    @property
    def time_uncertainty_s(self) -> float:
        """How far a sample's timestamp may be from the instant it shows."""
        return self.rtt_p95_s / 2.0 + self.sample_jitter_s

    def describe(self) -> str:
        return (
            f"round trip median {self.rtt_median_s * 1e3:.3f} ms, p95 "
            f"{self.rtt_p95_s * 1e3:.3f} ms; sampling period "
            f"{self.sample_period_s * 1e3:.3f} ms, jitter "
            f"{self.sample_jitter_s * 1e3:.3f} ms"
        )


# Before a run has measured its link: no widening beyond the command cycle.
NO_LINK = LinkStats(0.0, 0.0, 0.0, 0.0)


def _percentile(values: Sequence[float], q: float) -> float:
    return float(np.percentile(np.asarray(values, dtype=float), q)) if values else 0.0


def measure_link(
    common: ArmClient,
    middle: ArmClient | None,
    timing: Timing,
    calls: int = LINK_PROBE_CALLS,
    samples: int = LINK_PROBE_SAMPLES,
) -> LinkStats:
    """Round trip of ``getState`` and the jitter of a sampler at rest.

    Raises :class:`CaseError` (rule ``"run"``) if the link breaks.
    """
    rtts: list[float] = []
    for _ in range(calls):
        reply = common.call("getState")
        if reply.reply_class in BROKEN_LINK:
            raise CaseError("run", f"getState: {describe_reply(reply)}")
        rtts.append(reply.record.duration_s)
    sampler = Sampler(common, middle, common.recorder, timing)
    sampler.start()
    deadline = time.monotonic() + timing.settle_s
    while len(sampler.trace.joints) < samples and time.monotonic() < deadline:
        time.sleep(timing.poll_interval_s)
    trace = sampler.stop()
    times = [s.t for s in trace.joints]
    periods = [b - a for a, b in zip(times, times[1:], strict=False)]
    median = statistics.median(periods) if periods else 0.0
    jitter = _percentile([abs(p - median) for p in periods], 95)
    return LinkStats(
        rtt_median_s=statistics.median(rtts) if rtts else 0.0,
        rtt_p95_s=_percentile(rtts, 95),
        sample_period_s=median,
        sample_jitter_s=jitter,
    )


@dataclass(frozen=True)
class MotionTolerances:
    """Every tolerance a motion check uses, for one run.

    ``time_s``: how far in time a sample may be from what it shows (one
    command cycle of feedback staleness plus the link's uncertainty), scaled
    by ``--timeout-scale``. Distances: ``noise`` (the profile's feedback
    noise) widens each.
    """

    timing: Timing
    link: LinkStats = NO_LINK
    noise: float = 0.0

    @property
    def time_s(self) -> float:
        return (self.timing.cmd_cycle_s + self.link.time_uncertainty_s) * max(
            1.0, self.timing.scale
        )

    @property
    def reached_rad(self) -> float:
        return POSE_REACHED_RAD + self.noise

    @property
    def reached_m(self) -> float:
        return CARTESIAN_REACHED_M + self.noise

    @property
    def reached_rot_rad(self) -> float:
        return CARTESIAN_REACHED_RAD + self.noise

    @property
    def path_m(self) -> float:
        return PATH_DEVIATION_M + self.noise

    @property
    def path_rad(self) -> float:
        return PATH_DEVIATION_RAD + self.noise

    @property
    def departure(self) -> float:
        return DEPARTURE_THRESHOLD_RAD + 10.0 * self.noise

    @property
    def fit_window_s(self) -> float:
        """The span of one fit window: several cycles and several samples."""
        by_samples = FIT_MIN_SAMPLES * max(
            self.link.sample_period_s, self.timing.poll_interval_s
        )
        return max(
            FIT_WINDOW_CYCLES * self.timing.cmd_cycle_s, by_samples, FIT_WINDOW_MIN_S
        )

    def rate_relative_uncertainty(self, window_s: float) -> float:
        """Relative error a fitted rate may carry from the timestamps' jitter
        at both ends of a window (a steady delay biases no rate; the fits'
        residuals carry the rest)."""
        return (
            2.0
            * self.link.time_uncertainty_s
            * max(1.0, self.timing.scale)
            / (window_s)
        )

    @property
    def state_lag_s(self) -> float:
        return self.timing.state_lag_s + self.time_s

    @classmethod
    def for_session(cls, session_) -> MotionTolerances:
        return cls(
            timing=session_.timing,
            link=getattr(session_, "link", None) or NO_LINK,
            noise=float(session_.profile.feedback_noise),
        )


# -- the sampler ----------------------------------------------------------------


class Sampler:
    """Polls the arm in a thread between :meth:`start` and :meth:`stop`.

    ``joints``, ``cartesian``, ``state`` choose what is polled (Cartesian
    needs the Middle client). A getter that answers anything but OK gives no
    sample; a broken link ends the sampling and is kept in
    ``trace.link_error``.
    """

    def __init__(
        self,
        common: ArmClient,
        middle: ArmClient | None,
        recorder: Recorder | None,
        timing: Timing,
        *,
        joints: bool = True,
        cartesian: bool = True,
        state: bool = True,
    ) -> None:
        self.common = common
        self.middle = middle
        self.recorder = recorder
        self.timing = timing
        self.kinds = tuple(
            kind
            for kind, on in (
                ("joint", joints),
                ("cartesian", cartesian and middle is not None),
                ("state", state),
            )
            if on
        )
        self.trace = Trace()
        self._thread: threading.Thread | None = None
        self._halt = threading.Event()
        self._lock = threading.Lock()

    @classmethod
    def for_session(cls, session_, **kinds: bool) -> Sampler:
        return cls(
            session_.common,
            session_.middle,
            session_.recorder,
            session_.timing,
            **kinds,
        )

    # -- life ------------------------------------------------------------------
    def start(self) -> Sampler:
        if self._thread is not None:
            raise RuntimeError("the sampler is already running")
        self.trace = Trace(t_start=time.monotonic())
        self._halt.clear()
        case_id = self.recorder.case_id if self.recorder is not None else None
        self._thread = threading.Thread(
            target=self._run, args=(case_id,), name="jara-sampler", daemon=True
        )
        self._thread.start()
        return self

    def stop(self) -> Trace:
        if self._thread is not None:
            self._halt.set()
            self._thread.join(timeout=self.timing.settle_s)
            self._thread = None
        self.trace.t_end = time.monotonic()
        return self.trace

    def __enter__(self) -> Sampler:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    # -- waiting ---------------------------------------------------------------
    def _latest_state(self) -> StateSample | None:
        with self._lock:
            return self.trace.states[-1] if self.trace.states else None

    def wait_rest(
        self, timeout_s: float | None = None, since: float | None = None
    ) -> bool:
        """Block until the moving bit reads 0 in samples taken after ``since``
        (default: now) and the joints stay put; False on timeout.

        Does not rely on the bit alone: when the bit never showed motion, the
        joints must also have kept still for a few samples.
        """
        since = time.monotonic() if since is None else since
        limit = time.monotonic() + (timeout_s or self.timing.settle_s)
        while time.monotonic() < limit and self.running:
            if self._at_rest_since(since):
                return True
            time.sleep(self.timing.poll_interval_s)
        return self._at_rest_since(since)

    def _at_rest_since(self, since: float) -> bool:
        with self._lock:
            states = [s for s in self.trace.states if s.t >= since]
            joints = [s for s in self.trace.joints if s.t >= since]
        if "state" in self.kinds:
            if len(states) < REST_CONFIRM_SAMPLES:
                return False
            if any(s.bits & STATE_MOVING for s in states[-REST_CONFIRM_SAMPLES:]):
                return False
        if "joint" in self.kinds:
            if len(joints) < REST_CONFIRM_SAMPLES:
                return False
            last = joints[-REST_CONFIRM_SAMPLES:]
            ref = np.asarray(last[-1].q)
            spread = max(float(np.max(np.abs(np.asarray(s.q) - ref))) for s in last)
            if spread > DEPARTURE_THRESHOLD_RAD:
                return False
        return True

    def wait_for(self, predicate: Callable[[Trace], bool], timeout_s: float) -> bool:
        """Block until ``predicate(trace)`` holds; False on timeout."""
        limit = time.monotonic() + timeout_s
        while time.monotonic() < limit and self.running:
            with self._lock:
                if predicate(self.trace):
                    return True
            time.sleep(self.timing.poll_interval_s)
        with self._lock:
            return predicate(self.trace)

    # -- the thread ------------------------------------------------------------
    def _run(self, case_id: str | None) -> None:
        try:
            self._loop(case_id)
        except Exception as exc:  # noqa: BLE001 - never die silently
            self.trace.link_error = f"sampler error: {type(exc).__name__}: {exc}"

    def _loop(self, case_id: str | None) -> None:
        period = self.timing.poll_interval_s
        next_t = time.monotonic()
        while not self._halt.is_set():
            for kind in self.kinds:
                if not self._poll(kind, case_id):
                    return
            next_t += period
            delay = next_t - time.monotonic()
            if delay > 0:
                self._halt.wait(delay)
            else:
                next_t = time.monotonic()  # round trips set the pace

    def _poll(self, kind: str, case_id: str | None) -> bool:
        if kind == "joint":
            reply = self.common.call("getFeedbackPosJoint")
        elif kind == "cartesian":
            assert self.middle is not None
            reply = self.middle.call("getFeedbackPosCartesian")
        else:
            reply = self.common.call("getState")
        if reply.reply_class in BROKEN_LINK:
            self.trace.link_error = f"{reply.record.op}: {describe_reply(reply)}"
            return False
        if reply.code != OK or len(reply.outs) != 1:
            return True
        rec = reply.record
        t = (rec.t_start + rec.t_end) / 2.0
        value = reply.outs[0]
        try:
            sample, jsonable = _sample(kind, t, value, (rec.t_end - rec.t_start) / 2)
        except (TypeError, ValueError):
            return True  # a malformed value: the getter cases judge it
        with self._lock:
            if kind == "joint":
                self.trace.joints.append(sample)
            elif kind == "cartesian":
                self.trace.poses.append(sample)
            else:
                self.trace.states.append(sample)
        if self.recorder is not None:
            self.recorder.emit(
                SampleRecord(
                    t=t,
                    wall=rec.wall_start + (t - rec.t_start),
                    kind=kind,
                    value=jsonable,
                    case_id=case_id,
                )
            )
        return True


def _sample(kind: str, t: float, value, half_s: float = 0.0):
    if kind == "joint":
        q = tuple(float(x) for x in value)
        return JointSample(t, q, half_s), list(q)
    if kind == "cartesian":
        pose = pose_matrix(value.carPos)
        if pose.shape != (3, 4):
            raise ValueError("not a 3x4 matrix")
        sample = PoseSample(t, pose, float(value.elbow), int(value.structFlag), half_s)
        return sample, pose.tolist() + [[sample.elbow, sample.struct_flag]]
    bits = int(value)
    return StateSample(t, bits), bits


def watch_motion(
    session_,
    command: Callable[[], Reply],
    *,
    joints: bool = True,
    cartesian: bool = True,
    state: bool = True,
    timeout_s: float | None = None,
) -> tuple[Reply, Trace]:
    """Sample the arm around ``command()`` until it is at rest again.

    Sampling starts a few samples before the command (so the trace holds the
    start) and ends once the arm rests, plus a tail of the state lag (so the
    trace also shows the bit after the end). A refused command is sampled
    only for the state lag, enough to show that nothing moved.
    """
    sampler = Sampler.for_session(
        session_, joints=joints, cartesian=cartesian, state=state
    )
    timing: Timing = session_.timing
    with sampler:
        sampler.wait_for(
            lambda tr: len(tr.joints) + len(tr.states) >= REST_CONFIRM_SAMPLES,
            timing.settle_s,
        )
        reply = command()
        sent = reply.record.t_end
        if reply.code == OK:
            sampler.wait_rest(timeout_s, since=sent + timing.state_lag_s)
        tail_end = time.monotonic() + timing.state_lag_s
        sampler.wait_for(lambda tr: time.monotonic() >= tail_end, timing.settle_s)
    return reply, sampler.trace


def require_trace(judge: Judge, rule_id: str, trace: Trace, kind: str = "joint"):
    """Stop the case as an ``error`` if the link broke or nothing was sampled."""
    if trace.link_error:
        judge.error(rule_id, f"sampling the motion: {trace.link_error}")
    count = {"joint": trace.joints, "cartesian": trace.poses, "state": trace.states}
    if len(count[kind]) < 2:
        judge.error(
            rule_id,
            f"the arm gave fewer than two {kind} samples during the motion "
            "(its feedback getter did not answer OK)",
        )


# -- findings -------------------------------------------------------------------


@dataclass(frozen=True)
class Finding:
    ok: bool
    what: str
    expected: str
    actual: str
    value: float = 0.0  # the measured figure, for notes and benchmarks


def judge_finding(judge: Judge, rule_id: str, finding: Finding) -> None:
    judge.check(rule_id, finding.ok, finding.what, finding.expected, finding.actual)


def _fmt(values) -> str:
    return "[" + ", ".join(f"{float(v):.4g}" for v in values) + "]"


# -- motion window ----------------------------------------------------------------


@dataclass(frozen=True)
class MotionWindow:
    """When the joints first left their start and last arrived at their end."""

    departed: float | None  # None: never left the start
    arrived: float | None  # None: still moving at the last sample
    start: np.ndarray
    end: np.ndarray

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
    departed = float(t[np.argmax(away)]) if away.any() else None
    off_end = np.max(np.abs(q - end), axis=1) > threshold
    if not off_end.any():
        arrived = float(t[0]) if departed is None else departed
    else:
        last_off = int(np.nonzero(off_end)[0][-1])
        arrived = float(t[last_off + 1]) if last_off + 1 < len(t) else None
    return MotionWindow(departed, arrived, start, end)


# -- reached --------------------------------------------------------------------


def reached_joint(
    trace: Trace, target: Sequence[float], tolerance: float, what: str
) -> Finding:
    """The last joint sample equals ``target`` (arm axes) within tolerance."""
    if not trace.joints:
        return Finding(False, what, f"at {_fmt(target)}", "no joint sample")
    final = np.asarray(trace.joints[-1].q[: len(target)])
    err = float(np.max(np.abs(final - np.asarray(target)))) if len(target) else 0.0
    return Finding(
        err <= tolerance,
        what,
        f"final joints {_fmt(target)} within {tolerance:.3g}",
        f"{_fmt(final)} (off by {err:.3g})",
        err,
    )


def rotation_angle(r_a: np.ndarray, r_b: np.ndarray) -> float:
    """The angle (rad) of the rotation taking ``r_a`` to ``r_b``."""
    c = (float(np.trace(r_a.T @ r_b)) - 1.0) / 2.0
    return math.acos(max(-1.0, min(1.0, c)))


def yaw_of(rot: np.ndarray) -> float:
    return math.atan2(float(rot[1, 0]), float(rot[0, 0]))


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


# What of a pose a Cartesian target controls (spec 3.2), by axis count.
TASKS = ("full", "position", "xy", "scara", "position_approach")


def pose_error(
    actual: np.ndarray, target: np.ndarray, task: str
) -> tuple[float, float]:
    """Position error (m) and rotation error (rad) in what ``task`` controls."""
    if task not in TASKS:
        raise ValueError(f"task must be one of {', '.join(TASKS)}, not {task!r}")
    dp = actual[:, 3] - target[:, 3]
    if task == "xy":
        return float(np.linalg.norm(dp[:2])), 0.0
    pos = float(np.linalg.norm(dp))
    if task == "position":
        return pos, 0.0
    if task == "scara":
        return pos, abs(_wrap(yaw_of(actual[:, :3]) - yaw_of(target[:, :3])))
    if task == "position_approach":
        c = float(np.dot(actual[:, 2], target[:, 2]))
        return pos, math.acos(max(-1.0, min(1.0, c)))
    return pos, rotation_angle(actual[:, :3], target[:, :3])


def reached_pose(
    final: np.ndarray,
    target: np.ndarray,
    tol_m: float,
    tol_rad: float,
    what: str,
    task: str = "full",
) -> Finding:
    """A Cartesian pose (3x4) equals the target in what ``task`` controls."""
    pos, rot = pose_error(final, target, task)
    return Finding(
        pos <= tol_m and rot <= tol_rad,
        what,
        f"the target pose ({task}) within {tol_m:.3g} m and {tol_rad:.3g} rad",
        f"off by {pos:.3g} m and {rot:.3g} rad; position {_fmt(final[:, 3])}, "
        f"target {_fmt(target[:, 3])}",
        pos,
    )


# -- synchronised PTP -------------------------------------------------------------


def synchronised(
    trace: Trace,
    start: Sequence[float],
    target: Sequence[float],
    tol: MotionTolerances,
    what: str,
) -> Finding:
    """Every axis's normalised progress agrees in every sample (synchronised PTP).

    Axes that move less than a small displacement are left out: their
    progress is mostly noise. The tolerance widens by how far progress can
    run during one sample's time uncertainty.
    """
    start_a = np.asarray(start, dtype=float)
    delta = np.asarray(target, dtype=float) - start_a
    moving = np.nonzero(np.abs(delta) >= SYNC_MIN_DISPLACEMENT_RAD)[0]
    if len(moving) < 2:
        return Finding(True, what, "axes move together", "fewer than two axes moved")
    t, q = trace.joint_array(len(delta))
    window = motion_window(trace, len(delta), tol.departure)
    if len(t) < 2 or not window.moved:
        return Finding(
            False, what, "joint samples of a motion", "the joints never moved"
        )
    progress = (q[:, moving] - start_a[moving]) / delta[moving]
    duration = max(window.duration_s, tol.time_s)
    # A trapezoid's progress rate peaks below 2 / duration.
    allowed = (
        PROGRESS_TOLERANCE
        + 2.0 * tol.time_s / duration
        + tol.noise / float(np.min(np.abs(delta[moving])))
    )
    spread = np.max(progress, axis=1) - np.min(progress, axis=1)
    worst = int(np.argmax(spread))
    return Finding(
        float(spread[worst]) <= allowed,
        what,
        f"every moving axis at the same fraction of its way (within {allowed:.3g})",
        f"at t+{t[worst] - t[0]:.3f} s axes {[int(i) + 1 for i in moving]} at "
        f"{_fmt(progress[worst])} of their way",
        float(spread[worst]),
    )


# -- straight line ----------------------------------------------------------------


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    length2 = float(np.dot(ab, ab))
    s = 0.0 if length2 == 0 else max(0.0, min(1.0, float(np.dot(p - a, ab)) / length2))
    return float(np.linalg.norm(p - (a + s * ab)))


def straight_line(
    trace: Trace,
    start: np.ndarray,
    target: np.ndarray,
    tol: MotionTolerances,
    what: str,
    orientation: bool = True,
) -> Finding:
    """Every pose sample lies on the segment start-target (MID.LIN.2) and, with
    ``orientation``, the orientation moves monotonically toward the target
    with a progress that agrees with the position's (MID.LIN.1)."""
    if len(trace.poses) < 2:
        return Finding(False, what, "pose samples during the motion", "none")
    a, b = start[:, 3], target[:, 3]
    dists = [_segment_distance(s.position, a, b) for s in trace.poses]
    worst = int(np.argmax(dists))
    if dists[worst] > tol.path_m:
        return Finding(
            False,
            what,
            f"every sample within {tol.path_m:.3g} m of the segment "
            f"{_fmt(a)} -> {_fmt(b)}",
            f"{dists[worst]:.3g} m off at {_fmt(trace.poses[worst].position)}",
            dists[worst],
        )
    if not orientation:
        return Finding(
            True, what, "on the segment", f"largest deviation {dists[worst]:.3g} m"
        )
    total_rot = rotation_angle(start[:, :3], target[:, :3])
    length = float(np.linalg.norm(b - a))
    if total_rot <= tol.path_rad:
        bad = [
            rotation_angle(s.rotation, start[:, :3]) for s in trace.poses
        ]  # a pure translation keeps the orientation
        ok = max(bad) <= tol.path_rad + tol.reached_rot_rad
        return Finding(
            ok,
            what,
            f"the orientation kept within {tol.path_rad:.3g} rad",
            f"largest turn {max(bad):.3g} rad; largest deviation {dists[worst]:.3g} m",
            dists[worst],
        )
    remaining = np.array(
        [rotation_angle(s.rotation, target[:, :3]) for s in trace.poses]
    )
    rises = np.diff(remaining)
    if len(rises) and float(np.max(rises)) > tol.path_rad:
        i = int(np.argmax(rises))
        return Finding(
            False,
            what,
            "the remaining rotation to the target never grows",
            f"it grew by {rises[i]:.3g} rad at sample {i + 1}",
            float(rises[i]),
        )
    if length <= tol.path_m:
        return Finding(True, what, "orientation monotonic", "a pure rotation")
    rot_progress = 1.0 - remaining / total_rot
    pos_progress = np.array(
        [float(np.dot(s.position - a, b - a)) / length**2 for s in trace.poses]
    )
    # Progress runs at most 2 / duration; a sample's time uncertainty and the
    # two getters' separate instants are already one sample.
    lag = np.abs(rot_progress - pos_progress)
    allowed = PROGRESS_TOLERANCE + tol.path_rad / total_rot + tol.path_m / length
    i = int(np.argmax(lag))
    return Finding(
        float(lag[i]) <= allowed,
        what,
        f"orientation progress agrees with position progress within {allowed:.3g}",
        f"at sample {i + 1}: orientation {rot_progress[i]:.3g}, position "
        f"{pos_progress[i]:.3g} of the way; largest deviation {dists[worst]:.3g} m",
        float(lag[i]),
    )


# -- arc ------------------------------------------------------------------------


@dataclass(frozen=True)
class Circle:
    centre: np.ndarray
    radius: float
    normal: np.ndarray  # oriented so that start -> via -> target runs positive
    u: np.ndarray  # from the centre toward the start
    w: np.ndarray  # normal x u

    def angle(self, p: np.ndarray) -> float:
        """Angle of p about the centre from the start, in [0, 2 pi)."""
        d = p - self.centre
        return math.atan2(float(np.dot(d, self.w)), float(np.dot(d, self.u))) % (
            2.0 * math.pi
        )

    def distance(self, p: np.ndarray) -> float:
        d = p - self.centre
        out = float(np.dot(d, self.normal))
        inplane = d - out * self.normal
        return math.hypot(float(np.linalg.norm(inplane)) - self.radius, out)


def circle_through(p0: np.ndarray, p1: np.ndarray, p2: np.ndarray) -> Circle | None:
    """The circle through three points, None when they lie on one line."""
    a, b = p1 - p0, p2 - p0
    n = np.cross(a, b)
    n2 = float(np.dot(n, n))
    if n2 <= 1e-18 * max(1e-30, float(np.dot(a, a)) * float(np.dot(b, b))):
        return None
    centre = p0 + (
        float(np.dot(a, a)) * np.cross(b, n) + float(np.dot(b, b)) * np.cross(n, a)
    ) / (2.0 * n2)
    normal = n / math.sqrt(n2)
    u = (p0 - centre) / float(np.linalg.norm(p0 - centre))
    return Circle(
        centre, float(np.linalg.norm(p0 - centre)), normal, u, np.cross(normal, u)
    )


def on_arc(
    trace: Trace,
    start: np.ndarray,
    via: np.ndarray,
    target: np.ndarray,
    tol: MotionTolerances,
    what: str,
    plane_only: bool = False,
) -> Finding:
    """The positions lie on the arc start -> via -> target: near the circle,
    passing the via point, and running the right way (MID.CIRC.1).

    ``plane_only``: judge the XY projection (a 2-axis XY arm, MID.AXES.2).
    """

    def proj(p: np.ndarray) -> np.ndarray:
        return np.array([p[0], p[1], 0.0]) if plane_only else np.asarray(p, float)

    start, via, target = start[:, 3], via[:, 3], target[:, 3]
    circle = circle_through(proj(start), proj(via), proj(target))
    if circle is None:
        return Finding(False, what, "three points not on one line", "collinear points")
    pts = [proj(s.position) for s in trace.poses]
    if len(pts) < 2:
        return Finding(False, what, "pose samples during the motion", "none")
    dists = [circle.distance(p) for p in pts]
    worst = int(np.argmax(dists))
    if dists[worst] > tol.path_m:
        return Finding(
            False,
            what,
            f"every sample within {tol.path_m:.3g} m of the circle through start, "
            f"via and target (radius {circle.radius:.3g} m)",
            f"{dists[worst]:.3g} m off at {_fmt(pts[worst])}",
            dists[worst],
        )
    # Passing the via point: the nearest sample, allowing half the largest
    # step between samples.
    steps = [float(np.linalg.norm(b - a)) for a, b in zip(pts, pts[1:], strict=False)]
    via_p = proj(via)
    nearest = min(float(np.linalg.norm(p - via_p)) for p in pts)
    allowed_via = tol.path_m + max(steps, default=0.0) / 2.0
    if nearest > allowed_via:
        return Finding(
            False,
            what,
            f"passes the via point {_fmt(via_p)} within {allowed_via:.3g} m",
            f"nearest sample {nearest:.3g} m away",
            nearest,
        )
    # Direction: the angle from the start grows from 0 to the target's.
    phi_t = circle.angle(proj(target))
    slack = tol.path_m / circle.radius
    angles = [circle.angle(p) for p in pts]
    # Samples just before the start may read a hair below 0 (near 2 pi).
    angles = [
        a - 2.0 * math.pi if a > phi_t + (2.0 * math.pi - phi_t) / 2 else a
        for a in angles
    ]
    back = [b - a for a, b in zip(angles, angles[1:], strict=False)]
    worst_back = min(back, default=0.0)
    beyond = max(angles) - phi_t
    ok = worst_back >= -slack and min(angles) >= -slack and beyond <= slack
    return Finding(
        ok,
        what,
        "the arc runs from the start through the via point to the target, "
        "never backwards",
        f"angles from {min(angles):.3g} to {max(angles):.3g} rad (target "
        f"{phi_t:.3g}), largest step back {-worst_back:.3g} rad; largest "
        f"deviation {dists[worst]:.3g} m, via missed by {nearest:.3g} m",
        dists[worst],
    )


# -- speeds and accelerations ----------------------------------------------------


@dataclass(frozen=True)
class Fit:
    t_mid: float
    rate: np.ndarray  # first derivative per channel
    rate_se: np.ndarray  # its standard error
    curvature: np.ndarray  # second derivative per channel (quadratic fit)
    curvature_se: np.ndarray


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
    return Fit(mid, coef[1], rate_se, curv, curv_se)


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


def _rotvec(rot: np.ndarray) -> np.ndarray:
    angle = rotation_angle(np.eye(3), rot)
    if angle < 1e-12:
        return np.zeros(3)
    axis = np.array(
        [rot[2, 1] - rot[1, 2], rot[0, 2] - rot[2, 0], rot[1, 0] - rot[0, 1]]
    )
    norm = float(np.linalg.norm(axis))
    if norm < 1e-12:  # angle near pi: take the axis from the diagonal
        axis = np.sqrt(np.maximum(0.0, (np.diag(rot) + 1.0) / 2.0))
        norm = float(np.linalg.norm(axis))
    return axis / norm * angle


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
                vecs = np.array([_rotvec(ref.T @ trace.poses[i].rotation) for i in sel])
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


def speed_within(
    estimate: Estimate,
    limits: Sequence[float],
    margin: float,
    what: str,
    unit: str,
) -> Finding:
    """Each channel's peak ≤ limit × (1 + margin) + its uncertainty."""
    lim = np.asarray(limits, dtype=float)
    if estimate.windows == 0:
        return Finding(
            False, what, "enough samples for a fit", "the motion was too short to fit"
        )
    allowed = lim * (1.0 + margin) + estimate.uncertainty
    over = estimate.peak - allowed
    i = int(np.argmax(over))
    return Finding(
        bool(np.all(over <= 0)),
        what,
        f"peak ≤ {_fmt(lim)} {unit} × {1 + margin:.3g} + uncertainty",
        f"peaks {estimate.describe(unit)} (channel {i + 1} allowed {allowed[i]:.4g})",
        float(np.max(estimate.peak / np.maximum(lim, 1e-300))),
    )


accel_within = speed_within  # the same comparison, for accelerations


def cruise_not_before(
    trace: Trace,
    axes: int,
    accel_time_s: float,
    tol: MotionTolerances,
    what: str,
    reach_fraction: float = 0.95,
) -> Finding:
    """The motion takes at least ``accel_time_s`` from its departure to reach
    ``reach_fraction`` of its peak speed (the acceleration time is honoured;
    meaningful for a motion that cruises)."""
    window = tol.fit_window_s
    t, q = trace.timely().joint_array(axes)
    fits = windowed_fits(t, q, window)
    moved = motion_window(trace, axes, tol.departure)
    if not fits or moved.departed is None:
        return Finding(False, what, "a sampled motion", "no motion to fit")
    speeds = np.array([float(np.max(np.abs(f.rate))) for f in fits])
    peak = float(np.max(speeds))
    first = next(
        f.t_mid for f, s in zip(fits, speeds, strict=True) if s >= reach_fraction * peak
    )
    # A fit's middle lags the speed it shows by up to half a window.
    took = first + window / 2.0 - moved.departed
    needed = reach_fraction * accel_time_s - 2.0 * tol.time_s - window / 2.0
    return Finding(
        took >= needed,
        what,
        f"{reach_fraction:.0%} of the peak speed no sooner than "
        f"{accel_time_s:.3g} s × {reach_fraction:.2g} after departure (less "
        f"{2.0 * tol.time_s + window / 2.0:.3g} s of measurement)",
        f"reached after {took:.3g} s (peak {peak:.4g})",
        took,
    )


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


# -- state over a motion ---------------------------------------------------------


def moving_bit_over_motion(
    trace: Trace, axes: int, tol: MotionTolerances, what: str, last: bool = True
) -> Finding:
    """Bit 0x02 reads 1 in every state sample while the joints move and, when
    this is the ``last`` motion of the queue, 0 once they rest (after the
    state lag)."""
    window = motion_window(trace, axes, tol.departure)
    if not window.moved:
        return Finding(False, what, "a motion to watch", "the joints never moved")
    lag = tol.state_lag_s
    t_end = window.arrived if window.arrived is not None else trace.t_end
    during = trace.states_between(window.departed + lag, t_end - tol.time_s)
    clear = [s for s in during if not s.bits & STATE_MOVING]
    if clear:
        return Finding(
            False,
            what,
            "bit 0x02 = 1 from the start of the motion to its end",
            f"0x{clear[0].bits:08x} at {clear[0].t - window.departed:.3f} s into a "
            f"{window.duration_s:.3f} s motion",
        )
    if last and window.arrived is not None:
        after = trace.states_between(window.arrived + lag, trace.t_end)
        still = [s for s in after if s.bits & STATE_MOVING]
        if still:
            return Finding(
                False,
                what,
                f"bit 0x02 = 0 within {lag:.3f} s of the arm coming to rest",
                f"0x{still[-1].bits:08x} {still[-1].t - window.arrived:.3f} s after",
            )
    return Finding(
        True,
        what,
        "bit 0x02 follows the motion",
        f"{len(during)} samples set during a {window.duration_s:.3f} s motion",
    )


def visits_in_order(
    trace: Trace, targets: Sequence[Sequence[float]], tolerance: float, what: str
) -> Finding:
    """The joints reach each target in turn (queued motions ran in order,
    each to its end before the next)."""
    if not targets:
        return Finding(True, what, "no targets", "none")
    t, q = trace.joint_array(len(targets[0]))
    index = 0
    reached_at: list[float] = []
    for k, target in enumerate(targets):
        err = np.max(np.abs(q[index:] - np.asarray(target)), axis=1)
        hits = np.nonzero(err <= tolerance)[0]
        if len(hits) == 0:
            closest = float(np.min(err)) if len(err) else math.inf
            return Finding(
                False,
                what,
                f"the targets reached in the order given, each within {tolerance:.3g}",
                f"target {k + 1} {_fmt(target)} never reached after target {k} "
                f"(closest {closest:.3g})",
                float(k),
            )
        index += int(hits[0])
        reached_at.append(float(t[index]) - float(t[0]))
    return Finding(
        True,
        what,
        "the targets reached in order",
        "reached at " + ", ".join(f"{x:.3f}" for x in reached_at) + " s",
    )


def stayed_in_box(
    trace: Trace, box: Sequence[tuple[float, float]], tol_m: float, what: str
) -> Finding:
    """Every position sample lies inside the box [(lo, hi)] x, y, z."""
    if not trace.poses:
        return Finding(False, what, "pose samples", "none")
    worst, where = 0.0, None
    for s in trace.poses:
        for i, (lo, hi) in enumerate(box):
            out = max(lo - float(s.position[i]), float(s.position[i]) - hi)
            if out > worst:
                worst, where = out, s.position
    return Finding(
        worst <= tol_m,
        what,
        f"the control point inside {[tuple(round(v, 4) for v in b) for b in box]} "
        f"within {tol_m:.3g} m",
        "inside" if where is None else f"{worst:.3g} m outside at {_fmt(where)}",
        worst,
    )
