"""The reference arm's motion engine: queue, servo, alarms and settings.

State is a function of a monotonic clock. Every motion is fully planned when
it is accepted and given an absolute start time (now, or the end of the
motion before it), so a getter evaluates the plan at the instant of its call
and a late servo cycle never changes where the arm is. The servo thread runs
every ``cmd_cycle_s`` against absolute deadlines: it retires finished motions,
raises the alarms whose instant has come and records its cycle times. Every
public method first brings the bookkeeping up to the same instant, so the
thread and the callers always agree.

Locks: ``_lock`` guards the state and is held only briefly. Motion commands
and setters also hold ``_cmd_lock``, which serialises planning; planning (IK
along lines and arcs) runs outside ``_lock`` against a snapshot, so getters
and pause/stop/servo never wait for it. A plan whose starting point was
invalidated meanwhile (stop, servo off, an alarm) is planned again.

Decisions where the spec leaves room:
- bit 0x02 stays 1 while a stop or a pause decelerates (the arm is moving);
- a soft-limit alarm also lifts a pause (like a stop, it discards the queue);
- soft limits, base offset and control-point offset are refused with
  STATUS_ERR while any motion is stored (moving, or paused with motions
  pending), since those were planned against the old values; soft limits
  also while an alarm is active (COMMON.LIMIT.5); speed ratios,
  maximum speeds, acceleration times and home apply to motions accepted after
  the change and are accepted at any time;
- the gripper moves at its rated speed (no speed ratio applies to it);
- a pause during a stop's deceleration is effective (0x10) and leaves nothing
  to resume.

Benign options (``ArmOptions``), choices a real arm makes that the spec allows,
all off by default: encoder noise on the joint feedback (seeded, bounded
peak-to-peak, so two readings at rest differ by at most the figure; the
Cartesian feedback is the forward kinematics of the noisy joints), a delay
before every motion command is acknowledged, and state bits that show the arm
as it was some servo cycles ago (sampled once a cycle, so the bits lag by
between ``state_lag_cycles`` and one cycle more).

Servo following (``follow_state``/``follow_to``/``raise_alarm``, used by the
servo level): the caller moves the arm one step per cycle from a cycle hook;
an epoch, bumped by servo on/off, alarms and clearAlarms, lets it drop a step
decided before such a change. Bit 0x02 reads 1 while the last step moved.
"""

from __future__ import annotations

import collections
import logging
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np

from reference_impl import trajectory as tj
from reference_impl.kinematics import BRANCH_MODELS, Kinematics
from reference_impl.models import ArmModel

OK = 0
NG = -1
STATUS_ERR = -2
VALUE_ERR = -3
NOT_SV_ON_ERR = -4
FULL_MOTION_QUEUE_ERR = -5
NOT_IMPLEMENTED = -6

ALARM_EMERGENCY_STOP = 0x1
ALARM_OVERSPEED = 0x3
ALARM_JOINT_SOFT_LIMIT = 0x4
ALARM_CARTESIAN_SOFT_LIMIT = 0x5

BIT_SERVO = 0x01
BIT_MOVING = 0x02
BIT_ALARM = 0x04
BIT_QUEUE_FULL = 0x08
BIT_PAUSED = 0x10

CMD_CYCLE_MIN_S = 0.001
CMD_CYCLE_MAX_S = 0.010
CYCLE_HISTORY_LEN = 20000
SEGMENT_HISTORY_LEN = 1000
# Targets may sit on a limit up to rounding of the client's arithmetic.
LIMIT_SLACK = 1e-9
MAX_RATIO_PERCENT = 100
# Rated figures compare with a relative slack, so reading one back and
# setting it again is always accepted.
RATED_SLACK = 1e-12

CANNOT_DO = "this arm cannot do that kind of motion"


class Reply(NamedTuple):
    code: int
    comment: str


class AlarmInfo(NamedTuple):
    code: int
    severity: str  # "FAULT" | "WARNING" | "UNKNOWN"
    description: str


_OK = Reply(OK, "")


@dataclass(frozen=True)
class _Segment:
    """A motion with its time law, scheduled at absolute time t0.

    ``kind`` is "run" (heading for the motion's end), "pause" (decelerating
    for a pause: the motion continues on resume) or "stop" (decelerating for a
    stop: the motion is abandoned). ``halts``: the law crosses the motion's
    soft-limit halt point, where the segment ends and raises the alarm.
    """

    motion: tj.Motion
    law: tj.TimeLaw
    t0: float
    kind: str
    t_end: float
    s_final: float
    halts: bool

    def s_v(self, t: float) -> tuple[float, float]:
        if t >= self.t_end:
            return self.s_final, 0.0
        s, v = self.law.at(t - self.t0)
        return (min(s, self.s_final), v) if self.halts else (s, v)

    def q_at(self, t: float) -> np.ndarray:
        return self.motion.path.q(self.s_v(t)[0])

    def qdot_at(self, t: float) -> np.ndarray:
        s, v = self.s_v(t)
        return self.motion.path.dq_ds(s) * v

    def final_q(self) -> np.ndarray:
        return self.motion.path.q(self.s_final)

    def cut(self, t: float) -> _Segment:
        """This segment frozen at time t (for the timeline history)."""
        s = self.s_v(t)[0]
        return replace(self, t_end=max(t, self.t0), s_final=s, halts=False)


def _segment(motion: tj.Motion, law: tj.TimeLaw, t0: float, kind: str) -> _Segment:
    halt = motion.halt_s
    if halt < 1.0 and halt <= law.s_end:
        t_cross = law.time_at(halt)
        duration = law.duration_s if t_cross is None else t_cross
        return _Segment(motion, law, t0, kind, t0 + duration, halt, True)
    return _Segment(motion, law, t0, kind, t0 + law.duration_s, law.s_end, False)


@dataclass(frozen=True)
class _Snapshot:
    """What planning needs, read under the lock at one instant."""

    generation: int
    start_q: np.ndarray  # full vector (arm then gripper) where the motion starts
    ratio_joint: float  # 0..1
    ratio_cartesian: float
    speed_joint: tuple[float, ...]
    speed_cartesian: tuple[float, float]
    accel_time_joint_s: float
    accel_time_cartesian_s: float
    soft_joint: tuple[tuple[float, float], ...]
    soft_cartesian: tuple[tuple[float, float], ...]
    base: np.ndarray
    base_inv: np.ndarray
    cp: np.ndarray
    cp_inv: np.ndarray


@dataclass(frozen=True)
class ArmOptions:
    """The benign options of the simulated arm (all off by default).

    ``feedback_noise_rad``: peak-to-peak encoder noise on every axis of the
    joint feedback (rad or m): each reading adds an independent uniform draw
    in [-f/2, f/2]. ``ack_latency_s``: how long a motion command takes to be
    acknowledged (queued). ``state_lag_cycles``: how many servo cycles the
    state bits lag behind the arm. ``seed``: the noise's random seed.
    """

    feedback_noise_rad: float = 0.0
    ack_latency_s: float = 0.0
    state_lag_cycles: int = 0
    seed: int = 0

    def __post_init__(self) -> None:
        if not (
            math.isfinite(self.feedback_noise_rad) and self.feedback_noise_rad >= 0
        ):
            raise ValueError("feedback_noise_rad must be finite and >= 0")
        if not (math.isfinite(self.ack_latency_s) and self.ack_latency_s >= 0):
            raise ValueError("ack_latency_s must be finite and >= 0")
        if self.state_lag_cycles < 0:
            raise ValueError("state_lag_cycles must be >= 0")


# The lagged state bits keep this many changes (far more than a lag of a few
# cycles ever looks back over).
STATE_HISTORY_LEN = 256


class FollowState(NamedTuple):
    """The arm as servo following sees it (``Engine.follow_state``)."""

    q: list[float]  # arm axes then gripper
    servo_on: bool
    alarmed: bool
    epoch: int
    soft_joint: tuple[tuple[float, float], ...]  # (lower, upper) per arm axis
    max_speed: tuple[float, ...]  # rated, per axis and gripper (rad/s | m/s)


class Engine:
    """The simulated arm. Thread-safe; no method waits for a motion."""

    def __init__(
        self,
        model: ArmModel,
        kinematics: Kinematics,
        cmd_cycle_s: float = 0.002,
        queue_depth: int = 8,
        options: ArmOptions | None = None,
    ) -> None:
        if not CMD_CYCLE_MIN_S - 1e-12 <= cmd_cycle_s <= CMD_CYCLE_MAX_S + 1e-12:
            raise ValueError(
                f"cmd_cycle_s must lie in [{CMD_CYCLE_MIN_S}, {CMD_CYCLE_MAX_S}] s"
            )
        if queue_depth < 1:
            raise ValueError("queue_depth must be at least 1")
        self.model = model
        self.kin = kinematics
        self.cmd_cycle_s = float(cmd_cycle_s)
        self.queue_depth = int(queue_depth)
        self.options = ArmOptions() if options is None else options
        self._noise_rng = np.random.default_rng(self.options.seed)
        self._state_lag_s = self.options.state_lag_cycles * self.cmd_cycle_s
        # (time, bits) at each change of the state bits, for the lagged bits.
        self._bit_changes: collections.deque[tuple[float, int]] = collections.deque(
            maxlen=STATE_HISTORY_LEN
        )
        self._n = model.axis_num
        # Only models with posture branches honour a structFlag (kinematics).
        self._has_flags = model.task in BRANCH_MODELS
        grip = model.gripper
        self._grip_speed = () if grip is None else (grip.max_speed_m_s,)
        self._lock = threading.Lock()
        self._cmd_lock = threading.Lock()
        self._stop_event = threading.Event()
        self._thread: threading.Thread | None = None
        self._cycle_starts: collections.deque[float] = collections.deque(
            maxlen=CYCLE_HISTORY_LEN
        )
        # --- settings
        self._ratio_joint_pct = 0
        self._ratio_cartesian_pct = 0
        self._speed_joint = tuple(float(v) for v in model.max_speed)
        self._speed_cartesian = tuple(float(v) for v in model.max_speed_cartesian)
        self._min_accel_joint_s = float(model.min_accel_time_s)
        self._accel_joint_s = float(model.min_accel_time_s)
        self._min_accel_cartesian_s = float(model.min_accel_time_cartesian_s)
        self._accel_cartesian_s = float(model.min_accel_time_cartesian_s)
        self._soft_joint = tuple(
            (float(lo), float(up))
            for lo, up in zip(model.lower, model.upper, strict=True)
        )
        self._soft_cartesian = tuple(
            (float(lo), float(up)) for lo, up in model.cartesian_box
        )
        self._base = np.eye(4)
        self._base_inv = np.eye(4)
        self._cp = np.eye(4)
        self._cp_inv = np.eye(4)
        self._home = tuple(float(v) for v in model.home)
        # --- state
        self._servo = False
        self._estop_pressed = False
        self._alarms: list[AlarmInfo] = []
        grip_q = [] if grip is None else [grip.open_m]
        self._rest_q = np.array(list(self._home) + grip_q, dtype=float)
        self._active: list[_Segment] = []  # back to back; [0] runs now
        self._waiting: list[tj.Motion] = []  # accepted while paused
        self._halted: tuple[tj.Motion, float] | None = None  # paused at rest
        self._paused = False
        self._generation = 0  # bumped whenever the queue's end moves
        self._history: collections.deque[_Segment] = collections.deque(
            maxlen=SEGMENT_HISTORY_LEN
        )
        # --- servo following (reference_impl/servo_level.py)
        self._epoch = 0  # bumped by servo on/off, alarms and clearAlarms
        self._follow_moving = False  # the last followed step moved the arm
        self._cycle_hooks: list[Callable[[float], None]] = []

    # ------------------------------------------------------------------
    # Servo thread
    # ------------------------------------------------------------------

    def start(self) -> None:
        """Start the servo thread (idempotent)."""
        if self._thread is not None:
            return
        self._stop_event.clear()
        self._thread = threading.Thread(
            target=self._servo_loop, name="jara-servo", daemon=True
        )
        self._thread.start()

    def shutdown(self) -> None:
        """Stop any motion at once, then stop and join the servo thread."""
        with self._lock:
            self._freeze(time.monotonic())
        self._stop_event.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None

    def _servo_loop(self) -> None:
        deadline = time.monotonic()
        while not self._stop_event.is_set():
            start = time.monotonic()
            with self._lock:
                self._cycle_starts.append(start)
                self._advance(start)
                if self._state_lag_s:
                    # Stamped under the lock: the notes stay in time order.
                    self._record_bits(time.monotonic())
            for hook in list(self._cycle_hooks):
                try:
                    hook(start)
                except Exception:  # a broken hook must not stop the servo
                    logging.getLogger(__name__).exception("servo cycle hook failed")
            deadline += self.cmd_cycle_s
            now = time.monotonic()
            if deadline <= now:
                # Late: skip the missed cycles rather than run them in a burst.
                missed = math.floor((now - deadline) / self.cmd_cycle_s) + 1
                deadline += missed * self.cmd_cycle_s
            self._stop_event.wait(deadline - now)

    # ------------------------------------------------------------------
    # Bookkeeping (all under _lock)
    # ------------------------------------------------------------------

    def _advance(self, now: float) -> None:
        """Retire the segments that ended by `now`, raising their alarms."""
        while self._active and self._active[0].t_end <= now:
            seg = self._active.pop(0)
            self._history.append(seg)
            self._rest_q = seg.final_q()
            if seg.halts:
                self._raise_alarm(
                    AlarmInfo(
                        seg.motion.halt_alarm_code,
                        "WARNING",
                        seg.motion.halt_description,
                    )
                )
                self._discard_queue()
            elif seg.kind == "pause" and seg.s_final < seg.motion.halt_s:
                self._halted = (seg.motion, seg.s_final)

    def _discard_queue(self) -> None:
        self._active.clear()
        self._waiting.clear()
        self._halted = None
        self._paused = False
        self._generation += 1

    def _freeze(self, now: float) -> None:
        """Stop at once where the arm is now, discarding every motion."""
        self._advance(now)
        if self._active:
            seg = self._active[0]
            if seg.t0 <= now:
                self._rest_q = seg.q_at(now)
                self._history.append(seg.cut(now))
        self._discard_queue()

    def _raise_alarm(self, alarm: AlarmInfo) -> None:
        self._epoch += 1
        self._follow_moving = False
        if all(a.code != alarm.code for a in self._alarms):
            self._alarms.append(alarm)

    def _q_now(self, now: float) -> np.ndarray:
        if self._active and self._active[0].t0 <= now:
            return self._active[0].q_at(now)
        return self._rest_q.copy()

    def _stored_count(self) -> int:
        return len(self._active) + len(self._waiting) + (self._halted is not None)

    def _queue_end_q(self) -> np.ndarray:
        """Where the last stored motion ends (a paused one: its original end)."""
        if self._waiting:
            return self._waiting[-1].end_q()
        if self._active:
            last = self._active[-1]
            return last.motion.end_q() if last.kind == "pause" else last.final_q()
        if self._halted is not None:
            return self._halted[0].end_q()
        return self._rest_q.copy()

    def _now(self) -> float:
        now = time.monotonic()
        self._advance(now)
        return now

    # ------------------------------------------------------------------
    # Frames
    # ------------------------------------------------------------------

    def _cp_pose(self, q_arm: np.ndarray, snap: _Snapshot | None = None) -> np.ndarray:
        """Control-point pose in the robot frame for arm joints q."""
        base_inv = self._base_inv if snap is None else snap.base_inv
        cp = self._cp if snap is None else snap.cp
        return base_inv @ self.kin.fk(q_arm) @ cp

    def _flange_target(self, target_robot: np.ndarray, snap: _Snapshot) -> np.ndarray:
        """Flange pose in the arm frame that puts the control point at target."""
        return snap.base @ target_robot @ snap.cp_inv

    # ------------------------------------------------------------------
    # Emergency stop and Common
    # ------------------------------------------------------------------

    def press_emergency_stop(self) -> None:
        """Simulated button: alarm 0x1, servo off, motion stops at once."""
        with self._lock:
            self._freeze(time.monotonic())
            self._servo = False
            self._estop_pressed = True
            self._raise_alarm(
                AlarmInfo(
                    ALARM_EMERGENCY_STOP,
                    "WARNING",
                    "emergency-stop button pressed; release it, clear the "
                    "alarm and switch the servo on again",
                )
            )

    def release_emergency_stop(self) -> None:
        """Release the button: the cause is gone, clear_alarms then clears it."""
        with self._lock:
            self._estop_pressed = False

    def clear_alarms(self) -> Reply:
        with self._lock:
            self._now()
            if self._estop_pressed:
                # The cause persists: refused, and (RET.2) nothing is cleared.
                return Reply(STATUS_ERR, "the emergency-stop button is still pressed")
            self._alarms = []
            self._epoch += 1
            return _OK

    def active_alarms(self) -> list[AlarmInfo]:
        with self._lock:
            self._now()
            return list(self._alarms)

    def feedback_joint(self) -> list[float]:
        with self._lock:
            return self._measured(self._q_now(self._now())).tolist()

    def _measured(self, q: np.ndarray) -> np.ndarray:
        """What the encoders read of joints ``q``: ``q`` plus the noise."""
        noise = self.options.feedback_noise_rad
        if not noise:
            return q
        return q + self._noise_rng.uniform(-noise / 2.0, noise / 2.0, size=q.shape)

    def state_bits(self) -> int:
        with self._lock:
            now = self._now()
            if not self._state_lag_s:
                return self._bits_now()
            self._record_bits(now)
            return self._bits_at(now - self._state_lag_s)

    def _record_bits(self, now: float) -> None:
        """Note the bits of ``now`` if they changed since the last note."""
        bits = self._bits_now()
        if not self._bit_changes or self._bit_changes[-1][1] != bits:
            self._bit_changes.append((now, bits))

    def _bits_at(self, t: float) -> int:
        """The bits as noted at the last change at or before ``t`` (the
        oldest note if none is that old)."""
        shown = self._bit_changes[0][1]
        for when, bits in self._bit_changes:
            if when > t:
                break
            shown = bits
        return shown

    def _bits_now(self) -> int:
        """The state bits of this instant (under the lock, after _now)."""
        bits = 0
        if self._servo:
            bits |= BIT_SERVO
        if self._active or self._follow_moving:
            bits |= BIT_MOVING
        if self._alarms:
            bits |= BIT_ALARM
        if self._stored_count() >= self.queue_depth:
            bits |= BIT_QUEUE_FULL
        if self._paused:
            bits |= BIT_PAUSED
        return bits

    def servo_on(self) -> Reply:
        with self._lock:
            self._now()
            if self._alarms:
                return Reply(STATUS_ERR, "an alarm is active; clear it first")
            self._servo = True
            self._epoch += 1
            return _OK

    def servo_off(self) -> Reply:
        with self._lock:
            if self._servo:
                self._freeze(time.monotonic())
                self._servo = False
            self._epoch += 1
            self._follow_moving = False
            return _OK

    def soft_limit_joint(self) -> list[tuple[float, float]]:
        with self._lock:
            return list(self._soft_joint)

    def set_soft_limit_joint(self, limits: list[tuple[float, float]]) -> Reply:
        with self._cmd_lock, self._lock:
            self._now()
            refused = self._refuse_while_busy("joint soft limits", True)
            if refused:
                return refused
            if len(limits) != self._n:
                return Reply(VALUE_ERR, f"expected {self._n} ranges, got {len(limits)}")
            parsed = _parse_ranges(
                [f"J{i + 1}" for i in range(self._n)],
                limits,
                zip(self.model.lower, self.model.upper, strict=True),
                "",
                "the hard limits",
            )
            if isinstance(parsed, Reply):
                return parsed
            self._soft_joint = parsed
            return _OK

    def manip_info(self) -> tuple[str, str, int, int, bool]:
        cycle_ms = max(1, round(self.cmd_cycle_s * 1000.0))
        return (
            self.model.manufacturer,
            self.model.type_name,
            self._n,
            cycle_ms,
            self.model.gripper is not None,
        )

    def _refuse_while_busy(self, what: str, alarm_too: bool) -> Reply | None:
        if alarm_too and self._alarms:
            return Reply(STATUS_ERR, f"{what} cannot change while an alarm is active")
        if self._stored_count() or self._follow_moving:
            return Reply(
                STATUS_ERR, f"{what} cannot change while motions are stored or running"
            )
        return None

    # ------------------------------------------------------------------
    # Motions: the common path
    # ------------------------------------------------------------------

    def _precheck(self) -> Reply | None:
        if not self._servo:
            return Reply(NOT_SV_ON_ERR, "the servo is off")
        if self._alarms:
            return Reply(STATUS_ERR, "an alarm is active; clear it first")
        if self._stored_count() >= self.queue_depth:
            return Reply(
                FULL_MOTION_QUEUE_ERR,
                f"the motion queue is full ({self.queue_depth} motions)",
            )
        return None

    def _snapshot(self) -> _Snapshot:
        return _Snapshot(
            generation=self._generation,
            start_q=self._queue_end_q(),
            ratio_joint=self._ratio_joint_pct / 100.0,
            ratio_cartesian=self._ratio_cartesian_pct / 100.0,
            speed_joint=self._speed_joint,
            speed_cartesian=self._speed_cartesian,  # type: ignore[arg-type]
            accel_time_joint_s=max(self._accel_joint_s, self._min_accel_joint_s),
            accel_time_cartesian_s=max(
                self._accel_cartesian_s, self._min_accel_cartesian_s
            ),
            soft_joint=self._soft_joint,
            soft_cartesian=self._soft_cartesian,
            base=self._base.copy(),
            base_inv=self._base_inv.copy(),
            cp=self._cp.copy(),
            cp_inv=self._cp_inv.copy(),
        )

    def _command(self, plan: Callable[[_Snapshot], tj.Motion | Reply]) -> Reply:
        """Check state, plan outside the state lock, then queue the motion."""
        if self.options.ack_latency_s:
            time.sleep(self.options.ack_latency_s)
        with self._cmd_lock:
            while True:
                with self._lock:
                    self._now()
                    refused = self._precheck()
                    if refused:
                        return refused
                    snap = self._snapshot()
                result = plan(snap)
                if isinstance(result, Reply):
                    return result
                with self._lock:
                    now = self._now()
                    if self._generation != snap.generation:
                        continue  # the starting point moved meanwhile: plan again
                    refused = self._precheck()
                    if refused:
                        return refused
                    self._enqueue(result, now)
                    return _OK

    def _enqueue(self, motion: tj.Motion, now: float) -> None:
        if self._paused:
            self._waiting.append(motion)
            return
        t0 = self._active[-1].t_end if self._active else now
        self._active.append(_segment(motion, motion.law(), t0, "run"))

    # ------------------------------------------------------------------
    # Limits along paths
    # ------------------------------------------------------------------

    def _joint_violation(
        self, q: np.ndarray, snap: _Snapshot, slack: float = LIMIT_SLACK
    ) -> str | None:
        for i, (lo, up) in enumerate(snap.soft_joint):
            if q[i] < lo - slack:
                return f"J{i + 1} below its soft limit {lo}"
            if q[i] > up + slack:
                return f"J{i + 1} above its soft limit {up}"
        return None

    def _joints_inside(self, qs: np.ndarray, snap: _Snapshot) -> np.ndarray:
        """Per row of arm joints: inside the joint soft limits, no slack (the
        answer of ``_joint_violation(q, snap, 0.0) is None``)."""
        lo, up = np.asarray(snap.soft_joint, dtype=float).T
        return ~np.any((qs < lo) | (qs > up), axis=1)

    def _box_inside(self, qs: np.ndarray, snap: _Snapshot) -> np.ndarray:
        """Per row of arm joints: the control point inside the Cartesian soft
        limits, no slack (the answer of ``_box_violation`` of its position)."""
        if not len(qs):
            return np.zeros(0, dtype=bool)
        base_inv, cp = snap.base_inv, snap.cp
        positions = np.array(
            [(base_inv @ pose @ cp)[:3, 3] for pose in self.kin.fk_many(qs)]
        )
        lo, up = np.asarray(snap.soft_cartesian, dtype=float).T
        return ~np.any((positions < lo) | (positions > up), axis=1)

    def _box_violation(
        self, position: np.ndarray, snap: _Snapshot, slack: float = LIMIT_SLACK
    ) -> str | None:
        for axis, p, (lo, up) in zip("xyz", position, snap.soft_cartesian, strict=True):
            if p < lo - slack:
                return f"control point {axis} below the Cartesian soft limit {lo} m"
            if p > up + slack:
                return f"control point {axis} above the Cartesian soft limit {up} m"
        return None

    def _with_halt(
        self, path: tj.Path, sdot: float, sddot: float, kind: str, snap: _Snapshot
    ) -> tj.Motion:
        """The motion, halted at its first joint or Cartesian soft-limit exit."""
        n = self._n

        # Strict (no slack): the arm halts on the inside of the limit.
        def joint_ok(q: np.ndarray) -> bool:
            return self._joint_violation(q, snap, 0.0) is None

        def box_ok(q: np.ndarray) -> bool:
            position = self._cp_pose(q[:n], snap)[:3, 3]
            return self._box_violation(position, snap, 0.0) is None

        # The scan judges the whole grid at once (a command's reply waits for
        # it), with the same answers as joint_ok and box_ok point by point.
        grid = tj.scan_grid(path)
        qs = path.q_many(grid)[:, :n]
        exits = []
        s_joint = tj.first_exit(
            path, joint_ok, grid=grid, inside_grid=self._joints_inside(qs, snap)
        )
        if s_joint is not None:
            exits.append((s_joint, ALARM_JOINT_SOFT_LIMIT, "joint"))
        if kind != "gripper":
            s_box = tj.first_exit(
                path, box_ok, grid=grid, inside_grid=self._box_inside(qs, snap)
            )
            if s_box is not None:
                exits.append((s_box, ALARM_CARTESIAN_SOFT_LIMIT, "box"))
        motion = tj.Motion(path, sdot, sddot, kind)
        if not exits:
            return motion
        s_halt, code, which = min(exits)
        beyond = path.q(min(1.0, s_halt + 1e-6))
        if which == "joint":
            what = self._joint_violation(beyond, snap, 0.0) or "joint soft limit"
        else:
            what = (
                self._box_violation(self._cp_pose(beyond[:n], snap)[:3, 3], snap, 0.0)
                or "Cartesian soft limit"
            )
        return replace(
            motion,
            halt_s=s_halt,
            halt_alarm_code=code,
            halt_description=f"soft limit exceeded: {what}; the motion stopped there",
        )

    def _check_joint_target(self, q_arm: np.ndarray, snap: _Snapshot) -> Reply | None:
        what = self._joint_violation(q_arm, snap)
        if what:
            return Reply(VALUE_ERR, f"the joint target puts {what}")
        return None

    def _ptp_motion(self, target_arm: np.ndarray, snap: _Snapshot) -> tj.Motion:
        q0 = snap.start_q
        q1 = np.concatenate([np.asarray(target_arm, dtype=float), q0[self._n :]])
        path = tj.JointPath(q0, q1)
        speeds = tuple(snap.speed_joint) + self._grip_speed
        sdot, sddot = tj.ptp_limits(
            path, speeds, snap.ratio_joint, snap.accel_time_joint_s
        )
        return self._with_halt(path, sdot, sddot, "ptp_joint", snap)

    # ------------------------------------------------------------------
    # Motions
    # ------------------------------------------------------------------

    def move_ptp_joint(self, q: Sequence[float], relative: bool) -> Reply:
        q_in = np.asarray([float(v) for v in q], dtype=float)

        def plan(snap: _Snapshot) -> tj.Motion | Reply:
            if len(q_in) != self._n:
                return Reply(VALUE_ERR, f"expected {self._n} joint values")
            if snap.ratio_joint <= 0.0:
                return Reply(
                    STATUS_ERR, "the joint speed ratio is 0 %; set a speed ratio first"
                )
            target = snap.start_q[: self._n] + q_in if relative else q_in
            refused = self._check_joint_target(target, snap)
            if refused:
                return refused
            return self._ptp_motion(target, snap)

        return self._command(plan)

    def go_home(self) -> Reply:
        with self._lock:
            home = list(self._home)
        return self.move_ptp_joint(home, relative=False)

    def _target_pose(
        self, pose: np.ndarray, relative: bool, snap: _Snapshot
    ) -> np.ndarray:
        """Absolute control-point target in the robot frame (MID.PTP.C.2)."""
        pose = np.asarray(pose, dtype=float)
        if not relative:
            return pose
        end = self._cp_pose(snap.start_q[: self._n], snap)
        return tj.pose(pose[:3, :3] @ end[:3, :3], end[:3, 3] + pose[:3, 3])

    def _solve_target(
        self,
        target: np.ndarray,
        seed: np.ndarray,
        struct_flag: int | None,
        elbow: float | None,
        snap: _Snapshot,
        what: str,
    ) -> np.ndarray | Reply:
        """IK of a control-point target, checked against both soft limits."""
        q = self.kin.ik(self._flange_target(target, snap), seed, struct_flag, elbow)
        if q is None:
            return Reply(
                VALUE_ERR,
                f"the {what} is unreachable (or the requested posture is impossible)",
            )
        q = np.asarray(q, dtype=float)
        what_joint = self._joint_violation(q, snap)
        if what_joint:
            return Reply(VALUE_ERR, f"the {what} needs {what_joint}")
        reached = self._cp_pose(q, snap)
        what_box = self._box_violation(reached[:3, 3], snap)
        if what_box:
            return Reply(VALUE_ERR, f"the {what} puts the {what_box}")
        return q

    def _flag_differs(self, q: np.ndarray, flag: int) -> bool:
        return self._has_flags and int(self.kin.struct_flag(q)) != flag

    def _elbow_arg(self, elbow: float) -> float | None:
        return float(elbow) if self.model.task == "full_elbow" else None

    def move_ptp_cartesian(
        self, pose: np.ndarray, elbow: float, struct_flag: int, relative: bool
    ) -> Reply:
        if self._n <= 3:
            return Reply(NG, CANNOT_DO)

        def plan(snap: _Snapshot) -> tj.Motion | Reply:
            if snap.ratio_joint <= 0.0:
                return Reply(
                    STATUS_ERR, "the joint speed ratio is 0 %; set a speed ratio first"
                )
            target = self._target_pose(pose, relative, snap)
            q = self._solve_target(
                target,
                snap.start_q[: self._n],
                int(struct_flag),
                self._elbow_arg(elbow),
                snap,
                "target",
            )
            if isinstance(q, Reply):
                return q
            return self._ptp_motion(q, snap)

        return self._command(plan)

    def move_linear(
        self, pose: np.ndarray, elbow: float, struct_flag: int, relative: bool
    ) -> Reply:
        if self._n <= 3:
            return Reply(NG, CANNOT_DO)

        def plan(snap: _Snapshot) -> tj.Motion | Reply:
            if snap.ratio_cartesian <= 0.0:
                return Reply(
                    STATUS_ERR,
                    "the Cartesian speed ratio is 0 %; set a speed ratio first",
                )
            target = self._target_pose(pose, relative, snap)
            q0 = snap.start_q[: self._n]
            flag = int(struct_flag)
            if self._flag_differs(q0, flag):
                return Reply(
                    VALUE_ERR,
                    "a linear motion cannot change the posture (structFlag "
                    f"{self.kin.struct_flag(q0)} now, {flag} requested)",
                )
            q1 = self._solve_target(
                target, q0, flag, self._elbow_arg(elbow), snap, "target"
            )
            if isinstance(q1, Reply):
                return q1
            geometry = tj.LineGeometry(self._cp_pose(q0, snap), self._cp_pose(q1, snap))
            elbows = self._elbow_law(q0, [(1.0, q1)])
            return self._cartesian_motion(geometry, flag, elbows, snap, "linear")

        return self._command(plan)

    def move_circular(
        self,
        via: np.ndarray,
        via_elbow: float,
        via_flag: int,
        target: np.ndarray,
        elbow: float,
        struct_flag: int,
        relative: bool,
    ) -> Reply:
        if self._n <= 1:
            return Reply(NG, CANNOT_DO)

        def plan(snap: _Snapshot) -> tj.Motion | Reply:
            if snap.ratio_cartesian <= 0.0:
                return Reply(
                    STATUS_ERR,
                    "the Cartesian speed ratio is 0 %; set a speed ratio first",
                )
            q0 = snap.start_q[: self._n]
            flag = int(struct_flag)
            now_flag = self.kin.struct_flag(q0)
            if self._has_flags and (int(via_flag) != flag or now_flag != flag):
                return Reply(
                    VALUE_ERR,
                    "an arc cannot change the posture (structFlag "
                    f"{now_flag} now, {int(via_flag)} at the via point, {flag} at "
                    "the target)",
                )
            via_t = self._target_pose(via, relative, snap)
            end_t = self._target_pose(target, relative, snap)
            q_via = self._solve_target(
                via_t, q0, flag, self._elbow_arg(via_elbow), snap, "via point"
            )
            if isinstance(q_via, Reply):
                return q_via
            q1 = self._solve_target(
                end_t, q_via, flag, self._elbow_arg(elbow), snap, "target"
            )
            if isinstance(q1, Reply):
                return q1
            try:
                geometry = tj.ArcGeometry(
                    self._cp_pose(q0, snap),
                    self._cp_pose(q_via, snap)[:3, 3],
                    self._cp_pose(q1, snap),
                )
            except tj.PlanningError as exc:
                return Reply(VALUE_ERR, str(exc))
            elbows = self._elbow_law(q0, [(geometry.via_s, q_via), (1.0, q1)])
            return self._cartesian_motion(geometry, flag, elbows, snap, "circular")

        return self._command(plan)

    def _elbow_law(
        self, q0: np.ndarray, points: list[tuple[float, np.ndarray]]
    ) -> Callable[[float], float | None]:
        """Elbow angle along s: piecewise linear through the given postures."""
        if self.model.task != "full_elbow":
            return lambda s: None
        knots_s = [0.0] + [s for s, _ in points]
        knots_e = [float(self.kin.elbow(q0))] + [
            float(self.kin.elbow(q)) for _, q in points
        ]
        return lambda s: float(np.interp(s, knots_s, knots_e))

    def _cartesian_motion(
        self,
        geometry: tj.Geometry,
        flag: int,
        elbow_at: Callable[[float], float | None],
        snap: _Snapshot,
        kind: str,
    ) -> tj.Motion | Reply:
        n = self._n

        def solve(s: float, seed: np.ndarray) -> np.ndarray | None:
            target = self._flange_target(geometry.pose_at(s), snap)
            q = self.kin.ik(target, seed, flag, elbow_at(s))
            if q is None or self._flag_differs(q, flag):
                return None
            return np.asarray(q, dtype=float)

        def deviation(s: float, q: np.ndarray) -> tuple[float, float]:
            wanted = self._flange_target(geometry.pose_at(s), snap)
            return self.kin.task_error(self.kin.fk(q), wanted)

        try:
            sampled = tj.sample_path(
                solve, deviation, snap.start_q[:n], tj.initial_grid_size(geometry)
            )
        except tj.PlanningError as exc:
            return Reply(VALUE_ERR, f"no continuous path: {exc}")
        grip = np.repeat(snap.start_q[n:][None, :], len(sampled.s_grid), axis=0)
        path = tj.SampledPath(sampled.s_grid, np.hstack([sampled.q_grid, grip]))
        speeds = tuple(snap.speed_joint) + self._grip_speed
        trans, rot = snap.speed_cartesian
        sdot = tj.path_speed_limit(
            path,
            speeds,
            geometry,
            snap.ratio_cartesian * trans,
            snap.ratio_cartesian * rot,
        )
        sddot = sdot / snap.accel_time_cartesian_s
        return self._with_halt(path, sdot, sddot, kind, snap)

    def move_gripper(self, ratio_percent: int) -> Reply:
        grip = self.model.gripper
        if grip is None:
            return Reply(NOT_IMPLEMENTED, "this arm has no gripper")
        ratio = int(ratio_percent)

        def plan(snap: _Snapshot) -> tj.Motion | Reply:
            if not 0 <= ratio <= MAX_RATIO_PERCENT:
                return Reply(VALUE_ERR, f"angleRatio must lie in 0..100, got {ratio}")
            q0 = snap.start_q
            q1 = q0.copy()
            q1[self._n] = grip.closed_m + ratio / 100.0 * (grip.open_m - grip.closed_m)
            path = tj.JointPath(q0, q1)
            speeds = tuple(snap.speed_joint) + self._grip_speed
            sdot, sddot = tj.ptp_limits(path, speeds, 1.0, grip.min_accel_time_s)
            return tj.Motion(path, sdot, sddot, "gripper")

        return self._command(plan)

    # ------------------------------------------------------------------
    # Flow control
    # ------------------------------------------------------------------

    def pause(self) -> Reply:
        with self._lock:
            now = self._now()
            if not self._servo or self._alarms or self._paused or not self._active:
                return Reply(OK, "ignored: nothing to pause")
            cur = self._active[0]
            self._paused = True
            if cur.kind == "stop":
                return _OK  # already coming to rest, with nothing left to resume
            law = tj.stop_law(cur.law, now - cur.t0)
            self._history.append(cur.cut(now))
            self._waiting = [seg.motion for seg in self._active[1:]]
            self._active = [_segment(cur.motion, law, now, "pause")]
            self._advance(now)  # a pause at the very end of a motion ends at once
            return _OK

    def resume(self) -> Reply:
        with self._lock:
            now = self._now()
            if not self._paused:
                return Reply(OK, "ignored: not paused")
            self._paused = False
            if self._active and self._active[0].kind == "pause":
                cur = self._active[0]
                s, v = cur.s_v(now)
                self._history.append(cur.cut(now))
                self._active = [_segment(cur.motion, cur.motion.law(s, v), now, "run")]
            elif self._halted is not None:
                motion, s = self._halted
                self._halted = None
                self._active = [_segment(motion, motion.law(s), now, "run")]
            t0 = self._active[-1].t_end if self._active else now
            for motion in self._waiting:
                seg = _segment(motion, motion.law(), t0, "run")
                self._active.append(seg)
                t0 = seg.t_end
            self._waiting = []
            self._advance(now)
            return _OK

    def stop(self) -> Reply:
        with self._lock:
            now = self._now()
            if not self._servo or self._alarms:
                return Reply(OK, "ignored: the servo is off or an alarm is active")
            self._paused = False
            self._waiting = []
            self._halted = None
            if self._active:
                cur = self._active[0]
                if cur.kind == "run":
                    law = tj.stop_law(cur.law, now - cur.t0)
                    self._history.append(cur.cut(now))
                    self._active = [_segment(cur.motion, law, now, "stop")]
                else:
                    self._active = [replace(cur, kind="stop")]
            self._generation += 1
            self._advance(now)
            return _OK

    # ------------------------------------------------------------------
    # Settings and getters
    # ------------------------------------------------------------------

    def _set_ratio(self, ratio_percent: int, attr: str) -> Reply:
        ratio = int(ratio_percent)
        if not 0 <= ratio <= MAX_RATIO_PERCENT:
            return Reply(VALUE_ERR, f"spdRatio must lie in 0..100 %, got {ratio}")
        with self._cmd_lock, self._lock:
            setattr(self, attr, ratio)
        return _OK

    def set_speed_joint(self, ratio_percent: int) -> Reply:
        return self._set_ratio(ratio_percent, "_ratio_joint_pct")

    def set_speed_cartesian(self, ratio_percent: int) -> Reply:
        return self._set_ratio(ratio_percent, "_ratio_cartesian_pct")

    def max_speed_joint(self) -> list[float]:
        with self._lock:
            return list(self._speed_joint)

    def set_max_speed_joint(self, speeds: Sequence[float]) -> Reply:
        values = [float(v) for v in speeds]
        if len(values) != self._n:
            return Reply(VALUE_ERR, f"expected {self._n} speeds, got {len(values)}")
        for i, (v, rated) in enumerate(zip(values, self.model.max_speed, strict=True)):
            if not (math.isfinite(v) and v > 0.0):
                return Reply(VALUE_ERR, f"J{i + 1}: the speed must be positive")
            if v > rated * (1.0 + RATED_SLACK):
                return Reply(
                    VALUE_ERR, f"J{i + 1}: {v} exceeds the rated speed {rated}"
                )
        with self._cmd_lock, self._lock:
            self._speed_joint = tuple(values)
        return _OK

    def max_speed_cartesian(self) -> tuple[float, float]:
        with self._lock:
            return self._speed_cartesian  # type: ignore[return-value]

    def set_max_speed_cartesian(
        self, translation_m_s: float, rotation_rad_s: float
    ) -> Reply:
        rated_t, rated_r = self.model.max_speed_cartesian
        pairs = (
            ("translation", float(translation_m_s), rated_t),
            ("rotation", float(rotation_rad_s), rated_r),
        )
        for name, v, rated in pairs:
            if not (math.isfinite(v) and v > 0.0):
                return Reply(VALUE_ERR, f"the {name} speed must be positive")
            if v > rated * (1.0 + RATED_SLACK):
                return Reply(
                    VALUE_ERR, f"the {name} speed {v} exceeds the rated {rated}"
                )
        with self._cmd_lock, self._lock:
            self._speed_cartesian = (pairs[0][1], pairs[1][1])
        return _OK

    def min_accel_time_joint(self) -> float:
        with self._lock:
            return self._min_accel_joint_s

    def min_accel_time_cartesian(self) -> float:
        with self._lock:
            return self._min_accel_cartesian_s

    def _set_min_accel(self, t_s: float, rated: float, attr: str) -> Reply:
        t = float(t_s)
        if not (math.isfinite(t) and t > 0.0):
            return Reply(VALUE_ERR, "the acceleration time must be positive")
        if t < rated * (1.0 - RATED_SLACK):
            return Reply(
                VALUE_ERR,
                f"{t} s is below the arm's minimum acceleration time {rated} s",
            )
        with self._cmd_lock, self._lock:
            setattr(self, attr, t)
        return _OK

    def set_min_accel_time_joint(self, t_s: float) -> Reply:
        return self._set_min_accel(
            t_s, self.model.min_accel_time_s, "_min_accel_joint_s"
        )

    def set_min_accel_time_cartesian(self, t_s: float) -> Reply:
        return self._set_min_accel(
            t_s, self.model.min_accel_time_cartesian_s, "_min_accel_cartesian_s"
        )

    def _set_accel(self, t_s: float, min_attr: str, attr: str) -> Reply:
        t = float(t_s)
        with self._cmd_lock, self._lock:
            minimum = getattr(self, min_attr)
            if not (math.isfinite(t) and t > 0.0):
                return Reply(VALUE_ERR, "the acceleration time must be positive")
            if t < minimum:
                return Reply(
                    VALUE_ERR,
                    f"{t} s is below the minimum acceleration time {minimum} s",
                )
            setattr(self, attr, t)
        return _OK

    def set_accel_time_joint(self, t_s: float) -> Reply:
        return self._set_accel(t_s, "_min_accel_joint_s", "_accel_joint_s")

    def set_accel_time_cartesian(self, t_s: float) -> Reply:
        return self._set_accel(t_s, "_min_accel_cartesian_s", "_accel_cartesian_s")

    def soft_limit_cartesian(
        self,
    ) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float]]:
        with self._lock:
            return self._soft_cartesian  # type: ignore[return-value]

    def set_soft_limit_cartesian(
        self, x: tuple[float, float], y: tuple[float, float], z: tuple[float, float]
    ) -> Reply:
        with self._cmd_lock, self._lock:
            self._now()
            refused = self._refuse_while_busy("Cartesian soft limits", True)
            if refused:
                return refused
            parsed = _parse_ranges(
                "xyz",
                (x, y, z),
                self.model.cartesian_box,
                " m",
                "the arm's workspace box",
            )
            if isinstance(parsed, Reply):
                return parsed
            self._soft_cartesian = parsed
            return _OK

    def base_offset(self) -> np.ndarray:
        with self._lock:
            return self._base.copy()

    def set_base_offset(self, offset: np.ndarray) -> Reply:
        offset = np.asarray(offset, dtype=float)
        with self._cmd_lock, self._lock:
            self._now()
            refused = self._refuse_while_busy("the base offset", False)
            if refused:
                return refused
            self._base = offset.copy()
            self._base_inv = np.linalg.inv(offset)
            return _OK

    def set_control_point_offset(self, offset: np.ndarray) -> Reply:
        offset = np.asarray(offset, dtype=float)
        with self._cmd_lock, self._lock:
            self._now()
            refused = self._refuse_while_busy("the control-point offset", False)
            if refused:
                return refused
            self._cp = offset.copy()
            self._cp_inv = np.linalg.inv(offset)
            return _OK

    def home(self) -> list[float]:
        with self._lock:
            return list(self._home)

    def set_home(self, q: Sequence[float]) -> Reply:
        values = np.asarray([float(v) for v in q], dtype=float)
        with self._cmd_lock, self._lock:
            if len(values) != self._n:
                return Reply(VALUE_ERR, f"expected {self._n} joint values")
            for i, (lo, up) in enumerate(self._soft_joint):
                if not lo - LIMIT_SLACK <= values[i] <= up + LIMIT_SLACK:
                    return Reply(
                        VALUE_ERR,
                        f"J{i + 1} = {values[i]} lies outside its soft limits "
                        f"[{lo}, {up}]",
                    )
            self._home = tuple(values.tolist())
            return _OK

    def feedback_cartesian(self) -> tuple[np.ndarray, float, int]:
        with self._lock:
            q = self._measured(self._q_now(self._now()))[: self._n]
            pose = self._cp_pose(q)
        elbow = float(self.kin.elbow(q)) if self.model.task == "full_elbow" else 0.0
        return pose, elbow, int(self.kin.struct_flag(q))

    # ------------------------------------------------------------------
    # Servo following: the servo level (reference_impl/servo_level.py) moves
    # the arm itself, one step per cycle, instead of planning motions.
    # ------------------------------------------------------------------

    def add_cycle_hook(self, hook: Callable[[float], None]) -> None:
        """Call ``hook(cycle_start)`` in the servo thread every cycle, after
        the bookkeeping and outside the lock (it may call any method)."""
        self._cycle_hooks.append(hook)

    def follow_state(self) -> FollowState:
        """What following needs, read at one instant."""
        with self._lock:
            now = self._now()
            return FollowState(
                q=self._q_now(now).tolist(),
                servo_on=self._servo,
                alarmed=bool(self._alarms),
                epoch=self._epoch,
                soft_joint=self._soft_joint,
                max_speed=tuple(self.model.max_speed) + self._grip_speed,
            )

    def follow_to(self, q: Sequence[float], epoch: int) -> bool:
        """Put the arm at ``q`` (arm then gripper) if nothing changed since
        ``epoch`` was read (servo, alarms) and no planned motion is stored;
        returns whether it moved there."""
        values = np.asarray([float(v) for v in q], dtype=float)
        with self._lock:
            self._now()
            if (
                epoch != self._epoch
                or not self._servo
                or self._alarms
                or self._stored_count()
                or values.shape != self._rest_q.shape
            ):
                self._follow_moving = False
                return False
            self._follow_moving = bool(np.any(values != self._rest_q))
            self._rest_q = values
            return True

    def raise_alarm(self, code: int, description: str, epoch: int) -> bool:
        """Raise a WARNING alarm found while following from the state of
        ``epoch``; False (nothing raised) if the state changed since."""
        with self._lock:
            self._now()
            if epoch != self._epoch:
                return False
            self._raise_alarm(AlarmInfo(int(code), "WARNING", description))
            return True

    # ------------------------------------------------------------------
    # Measurement only (benchmarks)
    # ------------------------------------------------------------------

    def servo_cycle_starts(self) -> list[float]:
        """Measurement only: monotonic start times of the last servo cycles."""
        with self._lock:
            return list(self._cycle_starts)

    def planned_joint_at(self, t_monotonic: float) -> list[float]:
        """Measurement only: the plan evaluated at t, from the segment timeline.

        Looks the instant up in the recorded timeline (running, queued and
        recent past segments) without advancing the bookkeeping, so it does
        not share the getters' path.
        """
        with self._lock:
            timeline = list(self._history) + list(self._active)
            for seg in reversed(timeline):
                if seg.t0 <= t_monotonic:
                    return seg.q_at(t_monotonic).tolist()
            return self._rest_q.tolist()

    def planned_rest_time(self) -> float:
        """Measurement only: the monotonic time at which every scheduled segment
        has ended (now when at rest; a paused arm's pending motions do not
        count, as they wait for resume)."""
        with self._lock:
            now = self._now()
            return max(now, self._active[-1].t_end) if self._active else now

    def planned_velocity_at(self, t_monotonic: float) -> list[float]:
        """Measurement only: the plan's joint velocities at t (0 at rest)."""
        with self._lock:
            timeline = list(self._history) + list(self._active)
            for seg in reversed(timeline):
                if seg.t0 <= t_monotonic:
                    return seg.qdot_at(t_monotonic).tolist()
            return [0.0] * len(self._rest_q)


def _parse_ranges(names, ranges, bounds, unit: str, bound_name: str):
    """Soft-limit ranges as (lower, upper) floats, or the VALUE_ERR that says
    which one is not finite, inverted, or outside its bound."""
    parsed = []
    for name, (lo, up), (hard_lo, hard_up) in zip(names, ranges, bounds, strict=True):
        lo, up = float(lo), float(up)
        if not (math.isfinite(lo) and math.isfinite(up)):
            return Reply(VALUE_ERR, f"{name}: limits must be finite")
        if lo > up:
            return Reply(VALUE_ERR, f"{name}: lower {lo} > upper {up}")
        if lo < hard_lo or up > hard_up:
            return Reply(
                VALUE_ERR,
                f"{name}: [{lo}, {up}]{unit} leaves {bound_name} "
                f"[{hard_lo}, {hard_up}]{unit}",
            )
        parsed.append((lo, up))
    return tuple(parsed)
