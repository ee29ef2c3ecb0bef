"""Sample the arm while it moves: what was seen, in time order.

Motion rules are judged from what the arm does, not from what it answers.
:class:`Sampler` polls ``getFeedbackPosJoint``, ``getFeedbackPosCartesian``
and ``getState`` (each optional) through the instrumented client in a
background thread, once per command cycle or as fast as the round trips allow
when they take longer. Every sample carries the midpoint of its call on the
monotonic clock and is emitted as a
:class:`~conformance.link.records.SampleRecord` on the run's recorder (so it
lands in the trace)::

    sampler = Sampler.for_session(session_)          # or Sampler(common, ...)
    with sampler:                                    # start() ... stop()
        middle.call("movePTPJointAbs", target)
        sampler.wait_rest()                          # moving bit seen 0 again
    trace = sampler.trace                            # a Trace

or in one call, for the common case of one command and its whole motion::

    reply, trace = watch_motion(session_, lambda: middle.call("stop"))

A link that breaks while sampling ends the sampling; ``trace.link_error``
says how, and :func:`require_trace` turns it into the case's ``error``.
What the samples show is estimated in :mod:`conformance.suite.estimators` and
judged in :mod:`conformance.suite.motion_checks`.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from conformance.link.client import ArmClient, Reply
from conformance.link.records import Recorder, SampleRecord
from conformance.spec.tolerances import (
    FIT_MIN_SAMPLES,
    REST_CONFIRM_SAMPLES,
    TIMELY_FACTOR,
    TIMELY_FLOOR_S,
    Timing,
    still_rad,
)
from conformance.spec.vocabulary import BROKEN_LINK, OK, STATE_MOVING
from conformance.suite.checks import Judge, describe_reply
from conformance.suite.rest import kept_still, spread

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
    half_s: float = 0.0  # half the call's duration: how far off t may be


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

    def sample_period_s(self) -> float:
        """The median period of the joint samples (of the poses where there
        are none): the sampling this trace achieved, 0 with fewer than two."""
        samples = self.joints if len(self.joints) >= 2 else self.poses
        if len(samples) < 2:
            return 0.0
        return float(np.median(np.diff([s.t for s in samples])))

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
        feedback_noise: float = 0.0,
    ) -> None:
        self.common = common
        # How far joint readings of an arm at rest may spread (rad or m): the
        # profile's feedback noise, as the known-state reset judges rest.
        self.still_rad = still_rad(feedback_noise)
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
        # Replies per kind that gave no sample (not OK, or malformed).
        self.unanswered: dict[str, int] = {}
        # Whether a state sample has shown the moving bit set: until one has,
        # the bit is not relied on for rest (two queued motions meet at zero
        # speed, and a few fast readings there agree to within the noise).
        self.moving_bit_seen = False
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
            feedback_noise=float(session_.profile.feedback_noise),
            **kinds,
        )

    # -- life ------------------------------------------------------------------
    def start(self) -> Sampler:
        if self._thread is not None:
            raise RuntimeError("the sampler is already running")
        self.trace = Trace(t_start=time.monotonic())
        self.moving_bit_seen = False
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
        self,
        timeout_s: float | None = None,
        since: float | None = None,
        still_by: float | None = None,
    ) -> bool:
        """Block until the moving bit reads 0 in samples taken after ``since``
        (default: now) and the joints stay put; False on timeout.

        Does not rely on the bit alone: the joints must also have kept still
        for a few samples. Where the bit has not been seen set in this trace
        (:attr:`moving_bit_seen`) or getState gives no sample at all (it
        raises, or answers NG), the joints alone decide, still over
        ``Timing.still_window_s`` (:func:`conformance.suite.rest.kept_still`).

        ``still_by``: where the bit is not the case's to rely on when it reads
        1 (a paused arm, whose moving bit a Ruling lets read 1 while the
        halted motion is pending), the time by which a conforming arm has
        come to rest whatever its bit says. The bit, shown working, still
        decides when it reads 0; the joints alone decide only in samples from
        ``still_by`` on, never sooner (see :mod:`conformance.suite.rest`: a
        slow deceleration's last creep keeps within the noise over a short
        window). The timeout counts from ``still_by`` where that is later.
        """
        now = time.monotonic()
        since = now if since is None else since
        limit = max(now, still_by or now) + (timeout_s or self.timing.settle_s)
        while time.monotonic() < limit and self.running:
            if self._rested(since, still_by):
                return True
            time.sleep(self.timing.poll_interval_s)
        return self._rested(since, still_by)

    def _rested(self, since: float, still_by: float | None) -> bool:
        if still_by is None:
            return self._at_rest_since(since)
        if self._bit_decides() and self._at_rest_since(since):
            return True
        return time.monotonic() >= still_by and self._at_rest_since(
            max(since, still_by), bit=False
        )

    def _bit_decides(self) -> bool:
        """Whether the moving bit can decide rest in this trace."""
        return (
            "state" in self.kinds
            and self.moving_bit_seen
            and not self._state_unanswered()
        )

    def _at_rest_since(self, since: float, bit: bool = True) -> bool:
        with self._lock:
            states = [s for s in self.trace.states if s.t >= since]
            joints = [(s.t, s.q) for s in self.trace.joints if s.t >= since]
        bit_missing = "state" in self.kinds and not (bit and self._bit_decides())
        if "state" in self.kinds and not bit_missing:
            if len(states) < REST_CONFIRM_SAMPLES:
                return False
            if any(s.bits & STATE_MOVING for s in states[-REST_CONFIRM_SAMPLES:]):
                return False
        if "joint" in self.kinds:
            if bit_missing:
                # No moving bit to confirm with: the joints must keep still
                # over the window the bit's absence calls for.
                return kept_still(joints, self.timing.still_window_s, self.still_rad)
            if len(joints) < REST_CONFIRM_SAMPLES:
                return False
            return spread([q for _t, q in joints[-REST_CONFIRM_SAMPLES:]]) <= (
                self.still_rad
            )
        return True

    def _state_unanswered(self) -> bool:
        """getState has given no sample, and failed as often as a rest
        confirmation would need: the moving bit cannot be had (the getter's
        own rules judge why), so rest is judged from the joints alone."""
        return (
            not self.trace.states
            and self.unanswered.get("state", 0) >= REST_CONFIRM_SAMPLES
        )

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
            self.unanswered[kind] = self.unanswered.get(kind, 0) + 1
            return True
        rec = reply.record
        t = (rec.t_start + rec.t_end) / 2.0
        value = reply.outs[0]
        try:
            sample, jsonable = _sample(kind, t, value, (rec.t_end - rec.t_start) / 2)
        except (TypeError, ValueError):
            # a malformed value: the getter cases judge it
            self.unanswered[kind] = self.unanswered.get(kind, 0) + 1
            return True
        with self._lock:
            if kind == "joint":
                self.trace.joints.append(sample)
            elif kind == "cartesian":
                self.trace.poses.append(sample)
            else:
                self.trace.states.append(sample)
                self.moving_bit_seen = self.moving_bit_seen or bool(
                    sample.bits & STATE_MOVING
                )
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
    return StateSample(t, bits, half_s), bits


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
    start) and ends once the arm rests, plus a tail: where the moving bit is
    sampled, the rest was confirmed with it clear, and the tail is as many
    state samples again (the bit stays clear); else the state lag. A refused
    command is sampled for the state lag, enough to show that nothing moved.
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
        rested = reply.code == OK and sampler.wait_rest(
            timeout_s, since=sent + timing.state_lag_s
        )
        tail_end = time.monotonic() + timing.state_lag_s
        if rested and "state" in sampler.kinds:
            seen = len(sampler.trace.states)
            sampler.wait_for(
                lambda tr: (
                    len(tr.states) >= seen + REST_CONFIRM_SAMPLES
                    or time.monotonic() >= tail_end
                ),
                timing.settle_s,
            )
        else:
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
