"""Bring the arm to a known state before each case, and put back what it changed.

At the start of a run the suite reads the arm's settings (its *baseline*): the
joint soft limits and the position it stands at, and with a Middle object the
home, the Cartesian box, the maximum speeds and acceleration times and the base
offset. Before every case (and every Hypothesis example) :meth:`ArmState.reset`
establishes what the case needs of the arm (its preconditions, see
conformance/suite/preconditions.py), in this order: stops any motion, clears
alarms, switches the servo on, sets the speed ratios, restores every baseline
setting that differs, and brings the arm back to where it started. It carries
on past what it cannot establish and notes the :class:`Blocker`; a case whose
precondition is unmet is an ``error`` of that case, blocked by it (it would
otherwise judge an arm in an unknown state), and every other case runs. A
baseline value the arm would not give at the start is not restored; the
joint soft limits and the start pose are preconditions of their own, which
such a reading leaves unmet for the run. An operation that never
answers costs the reset only what its own call costs (the client stops calling
it, see conformance/link/client.py) and stops it only where the reset cannot do
without it: an optional getter of the baseline is then left unread, and
``stop``, ``clearAlarms`` and ``getActiveAlarm`` are judged by the state bits
the arm shows instead.

It also provokes an alarm the way any Middle arm allows (spec COMMON.ALARM.*;
how: conformance/suite/alarm_provoking.py) and, where the run has someone to,
presses the emergency stop (conformance/suite/emergency_stop.py). Rest from
the joints alone is conformance/suite/rest.py's test; the errors it raises are
conformance/suite/arm_errors.py's.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from conformance.link.client import ArmClient, Reply
from conformance.spec.tolerances import (
    POSE_REACHED_RAD,
    REST_CONFIRM_SAMPLES,
    REST_SAMPLES_WITH_BIT,
    Timing,
    still_rad,
)
from conformance.spec.vocabulary import (
    BROKEN_LINK,
    NOT_IMPLEMENTED,
    OK,
    STATE_ALARM,
    STATE_BUFFER_FULL,
    STATE_MOVING,
    STATE_PAUSED,
    STATUS_ERR,
    ReplyClass,
)
from conformance.suite.alarm_provoking import AlarmAttempt, AlarmProvoker
from conformance.suite.arm_errors import ArmStateError, blocker_of
from conformance.suite.axes_guess import AxesGuess
from conformance.suite.cartesian_fit import BoxFit
from conformance.suite.checks import describe_reply
from conformance.suite.emergency_stop import EmergencyStop
from conformance.suite.preconditions import (
    ALL,
    AT_REST,
    AXES,
    JOINT_LIMITS,
    NO_ALARM,
    PRECONDITIONS,
    RESTS_ON,
    SERVO_ON,
    SETTINGS,
    SPEED_CARTESIAN,
    SPEED_JOINT,
    START_POSE,
    Blocker,
)
from conformance.suite.rest import kept_still
from conformance.suite.rest import spread as _spread


def _held(state: int) -> str:
    """What keeps motions stored at rest, as the state bits show it ("" when
    nothing does; 0, getState unread, shows nothing)."""
    if state & STATE_PAUSED:
        return "the arm stays paused (bit 0x10)"
    if state & STATE_BUFFER_FULL:
        return "its motion queue stays full (bit 0x08)"
    return ""


def _single_int(reply: Reply) -> int | None:
    """getState's bits, or None when it did not answer them."""
    if reply.code != OK or len(reply.outs) != 1:
        return None
    try:
        return int(reply.outs[0])
    except (TypeError, ValueError):
        return None


def _joint_values(reply: Reply) -> list[float] | None:
    """The joint readings (gripper included), or None when not to be had."""
    if reply.code != OK or len(reply.outs) != 1:
        return None
    try:
        values = [float(x) for x in reply.outs[0]]
    except (TypeError, ValueError):
        return None
    return values if values and all(math.isfinite(x) for x in values) else None


def _as_precondition(name: str, exc: ArmStateError) -> Blocker:
    """The blocker of precondition ``name`` that ``exc`` makes."""
    if exc.blocker is None:
        return Blocker(name, "", str(exc))
    if exc.blocker.precondition:
        return exc.blocker  # already a precondition's (the start's readings)
    return Blocker(name, exc.blocker.operation, exc.blocker.reply, exc.blocker.detail)


@dataclass
class Baseline:
    # Empty where the arm would not give them at the start (then the
    # ArmState's limits_blocker / start_blocker say why).
    soft_limit_joint: list[tuple[float, float]]  # (lower, upper)
    start_joint: list[float]
    home: list[float] | None = None
    soft_limit_cartesian: list[tuple[float, float]] | None = None
    max_speed_joint: list[float] | None = None
    max_speed_cartesian: tuple[float, float] | None = None
    min_accel_time_joint: float | None = None
    min_accel_time_cartesian: float | None = None
    base_offset: list[list[float]] | None = None


def limits_of(limit_seq) -> list[tuple[float, float]]:
    return [(float(v.lower), float(v.upper)) for v in limit_seq]


def _same(a, b, tol: float = 1e-9) -> bool:
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(
            _same(x, y, tol) for x, y in zip(a, b, strict=True)
        )
    return abs(float(a) - float(b)) <= tol


# The setters of the settings the baseline holds (restore_settings puts
# each back).
BASELINE_SETTERS = frozenset(
    {
        "setSoftLimitJoint",
        "setSoftLimitCartesian",
        "setHome",
        "setMaxSpeedJoint",
        "setMaxSpeedCartesian",
        "setMinAccelTimeJoint",
        "setMinAccelTimeCartesian",
        "setBaseOffset",
    }
)


class ArmState:
    def __init__(
        self,
        jara,
        common: ArmClient,
        middle: ArmClient | None,
        axis_num: int,
        timing: Timing,
        speed_ratio_percent: int,
        optional_operations: frozenset[str] = frozenset(),
        feedback_noise: float = 0.0,
    ) -> None:
        self.jara = jara
        # NOT_IMPLEMENTED from these is the arm's right (its profile says so):
        # the reset does without them.
        self.optional_operations = optional_operations
        self.common = common
        self.middle = middle
        self.axis_num = axis_num
        self.timing = timing
        self.speed_ratio_percent = speed_ratio_percent
        # How far joint readings may spread while the arm is at rest.
        self.still_rad = still_rad(feedback_noise)
        # Whether getState has shown the moving bit set in this run: until it
        # has, rest is judged by the joints alone (see wait_at_rest).
        self.moving_bit_seen = False
        self.baseline: Baseline | None = None
        # Keeps step_target's paths inside the Cartesian soft-limit box, where
        # the arm's URDF is given (set at the opening; None: steps as sized).
        self.box_fit: BoxFit | None = None
        # The baseline settings' setters called (by anyone: a case, the
        # machine) since each was last put back: those are set back whatever
        # their getter reads, which may be the very thing that is broken
        # (a stale read-back, COMMON.LIMIT.2).
        self._touched: set[str] = set()
        # How many baseline setters were called in the run (any reply), and
        # that count when the settings last all read back as at the start
        # with nothing set (then, until another setter is called, there is
        # nothing to read back: issue 18, a reset per Hypothesis example).
        self._setter_calls = 0
        self._settings_clean_at = -1
        common.recorder.subscribe(self._note_setter)
        # Where getManipInfo could not be read: the axes taken from elsewhere
        # (then axis_num is theirs), or why the cases that need them are blocked.
        self.axes_guess: AxesGuess | None = None
        self.axes_blocker: Blocker | None = None
        # Why the joint soft limits or the start pose are unknown for the run
        # (the getter's reply at the start), or None.
        self.limits_blocker: Blocker | None = None
        self.start_blocker: Blocker | None = None
        # What the case under way needs (reset() establishes these), and what
        # the last reset could not establish.
        self.needs: frozenset[str] = ALL
        self.unmet: dict[str, Blocker] = {}
        # What the last reset established, and how many records the run held
        # just after it: while no call was made since (a case's teardown
        # reset, then the next case's; a case's setup, then its first
        # Hypothesis example's), those preconditions still hold.
        self._established: frozenset[str] = frozenset()
        self._established_at: int | None = None
        # Who can press the emergency stop in this run (None: nobody, so the
        # cases that need it are left out for want of --operator).
        self.emergency_stop: EmergencyStop | None = None
        # True while the emergency stop is held pressed for a case.
        self.stop_pressed = False
        # How this arm lets the suite provoke an alarm, found once per run.
        self._alarm_provoker = AlarmProvoker(self)
        # The last go_to's target and where the arm came to rest for it: an
        # arm that stops short of a joint target (MID.PTP.J.2 judges that)
        # stays there when sent the same target again, and waiting for it to
        # depart would cost the settle time at every reset.
        self._went_to: tuple[list[float], list[float]] | None = None

    # -- reading ------------------------------------------------------------
    def _get(self, client: ArmClient, op: str, *args) -> Reply:
        reply = client.call(op, *args)
        if reply.reply_class in BROKEN_LINK:
            raise ArmStateError(
                f"{op}: {describe_reply(reply)}",
                blocker_of("", reply),
                link_broken=reply.reply_class != ReplyClass.TIMEOUT,
            )
        return reply

    def _tolerant(self, client: ArmClient, op: str, *args) -> Reply:
        """A call the suite can do without, or whose effect it then reads
        from the state bits: one that outlives its deadline (or hung before)
        is no reason to stop; the state the arm shows decides (and a target
        that is gone fails the getState that follows)."""
        reply = client.call(op, *args)
        if reply.reply_class in BROKEN_LINK and reply.reply_class != ReplyClass.TIMEOUT:
            raise ArmStateError(
                f"{op}: {describe_reply(reply)}",
                blocker_of("", reply),
                link_broken=True,
            )
        return reply

    def _value(self, client: ArmClient, op: str):
        reply = self._get(client, op)
        if reply.code != OK:
            raise ArmStateError(
                f"{op} answered {describe_reply(reply)}", blocker_of("", reply)
            )
        return reply.outs[0] if len(reply.outs) == 1 else reply.outs

    def _active_alarms(self) -> list:
        """The alarms getActiveAlarm lists; none when it does not answer in
        time (the state bit then decides, as in the reset: its own cases
        judge getActiveAlarm)."""
        reply = self._tolerant(self.common, "getActiveAlarm")
        if reply.reply_class == ReplyClass.TIMEOUT:
            return []
        if reply.code != OK:
            raise ArmStateError(
                f"getActiveAlarm answered {describe_reply(reply)}",
                blocker_of("", reply),
            )
        return list(reply.outs[0]) if reply.outs else []

    def read_baseline(self) -> Baseline:
        """The arm's settings at the start. A getter that does not answer OK
        leaves its value unknown: the joint soft limits and the start pose
        then block the cases that need them (limits_blocker, start_blocker);
        a broken link still ends the run (ArmStateError)."""
        c, m = self.common, self.middle
        limits = self._tolerant(c, "getSoftLimitJoint")
        feedback = self._tolerant(c, "getFeedbackPosJoint")
        base = Baseline(
            soft_limit_joint=self._converted(
                limits, JOINT_LIMITS, "limits_blocker", limits_of
            )
            or [],
            start_joint=self._converted(
                feedback,
                START_POSE,
                "start_blocker",
                lambda v: [float(x) for x in v],
            )
            or [],
        )
        if m is not None:
            base.home = self._optional(m, "getHome", lambda v: [float(x) for x in v])
            base.soft_limit_cartesian = self._optional(
                m,
                "getSoftLimitCartesian",
                lambda v: [(float(x.lower), float(x.upper)) for x in v],
            )
            base.max_speed_joint = self._optional(
                m, "getMaxSpeedJoint", lambda v: [float(x) for x in v]
            )
            base.max_speed_cartesian = self._optional(
                m,
                "getMaxSpeedCartesian",
                lambda v: (float(v.translation), float(v.rotation)),
            )
            base.min_accel_time_joint = self._optional(m, "getMinAccelTimeJoint", float)
            base.min_accel_time_cartesian = self._optional(
                m, "getMinAccelTimeCartesian", float
            )
            base.base_offset = self._optional(
                m, "getBaseOffset", lambda v: [[float(x) for x in row] for row in v]
            )
        self.baseline = base
        return base

    def _optional(self, client: ArmClient, op: str, convert):
        """A getter's value, or None when the arm does not answer it with OK
        (nor at all: a getter that outlives its deadline is left unread, and
        the setting it reads is then not restored)."""
        reply = self._tolerant(client, op)
        if reply.code != OK:
            return None
        value = reply.outs[0] if len(reply.outs) == 1 else reply.outs
        try:
            return convert(value)
        except (AttributeError, TypeError, ValueError, LookupError):
            return None  # a malformed value (RET.1 judges the reply)

    def _converted(self, reply: Reply, precondition: str, attribute: str, convert):
        """A required getter's value, or None with the blocker it makes set on
        ``attribute`` (not OK, or a value that is not what the IDL says)."""
        if reply.code == OK:
            value = reply.outs[0] if len(reply.outs) == 1 else reply.outs
            try:
                return convert(value)
            except (AttributeError, TypeError, ValueError, LookupError) as exc:
                blocker = Blocker(
                    precondition, reply.record.op, f"a malformed value ({exc})"
                )
        else:
            blocker = blocker_of(precondition, reply)
        setattr(self, attribute, blocker)
        return None

    def state(self) -> int:
        return int(self._value(self.common, "getState"))

    def joints(self) -> list[float]:
        return [float(x) for x in self._value(self.common, "getFeedbackPosJoint")]

    # -- waiting ------------------------------------------------------------
    def wait_at_rest(
        self,
        timeout_s: float | None = None,
        target: list[float] | None = None,
        commanded: bool = False,
    ) -> int:
        """Wait until the arm is at rest, by two instruments: the moving bit
        clear (where getState answers OK) and the joint feedback, gripper
        included, still (where it answers OK). With ``target``, also at it,
        unless the joints left where they stood and stopped elsewhere.

        Until the bit has been seen set in the run, it is not relied on: the
        joints must keep still over :attr:`Timing.still_window_s`. After a
        motion was just ``commanded``, no reading sent within the state lag
        of the command's reply says rest: the bit may not show the motion
        yet, and a long acceleration moves the joints less than the noise at
        first (seen: a clear bit and two still readings 4 ms into a motion,
        whose arm lags 3 cycles). The bit's own rules (STATE.MOVING,
        MID.MOVE.4) judge the bit. Returns the last state read (0 where
        getState does not answer)."""
        wait_s = timeout_s or self.timing.settle_s
        t0 = time.monotonic()
        limit = t0 + wait_s
        readings: deque[tuple[float, list[float]]] = deque()
        first: list[float] | None = None
        departed = False
        while True:
            sent = time.monotonic()
            reply = self._tolerant(self.common, "getState")
            state = _single_int(reply)
            feedback = self._tolerant(self.common, "getFeedbackPosJoint")
            q = _joint_values(feedback)
            now = time.monotonic()
            if state is None and q is None:
                raise ArmStateError(
                    "neither getState nor getFeedbackPosJoint answers",
                    blocker_of("", reply),
                )
            moving = state is not None and bool(state & STATE_MOVING)
            self.moving_bit_seen = self.moving_bit_seen or moving
            if q is not None:
                first = first or q
                departed = departed or _spread([first, q]) > self.still_rad
                readings.append((now, q))
            shows_command = not commanded or sent - t0 >= self.timing.state_lag_s
            if (
                not moving
                and shows_command
                and self._still(readings)
                and (
                    target is None
                    or q is None
                    or departed
                    or _spread([q[: len(target)], list(target)]) <= POSE_REACHED_RAD
                )
            ):
                return state or 0
            if now > limit:
                if not moving and self._still(readings):
                    return state or 0  # where it stopped: the cases judge it
                raise ArmStateError(
                    f"the arm is still moving after {wait_s:.1f} s "
                    f"({'the moving bit is set' if moving else 'its joints move'})",
                    Blocker("", "getState", f"moving for more than {wait_s:.1f} s"),
                )
            if self.moving_bit_seen and not moving and len(readings) == 1:
                continue  # the bit, shown working, says rest: confirm it at once
            time.sleep(self.timing.poll_interval_s)

    def _still(self, readings: deque[tuple[float, list[float]]]) -> bool:
        """Whether the joint readings show an arm at rest (see wait_at_rest);
        True where there are none to go by (the bit decides)."""
        if not readings:
            return True
        if self.moving_bit_seen:
            last = [q for _t, q in list(readings)[-REST_SAMPLES_WITH_BIT:]]
            return (
                len(last) == REST_SAMPLES_WITH_BIT and _spread(last) <= self.still_rad
            )
        # Still over the window (conformance.suite.rest); readings older than
        # the one it starts at are dropped.
        window_s = self.timing.still_window_s
        newest = readings[-1][0]
        while (
            len(readings) > REST_CONFIRM_SAMPLES and readings[1][0] <= newest - window_s
        ):
            readings.popleft()
        return kept_still(readings, window_s, self.still_rad)

    def wait_for(self, predicate, timeout_s: float) -> int | None:
        """Poll getState until ``predicate(state)``; None if it never held."""
        limit = time.monotonic() + timeout_s
        while True:
            state = self.state()
            if predicate(state):
                return state
            if time.monotonic() > limit:
                return None
            time.sleep(self.timing.poll_interval_s)

    # -- bringing back --------------------------------------------------------
    def _must(self, client: ArmClient, op: str, *args) -> None:
        reply = self._get(client, op, *args)
        if reply.code == NOT_IMPLEMENTED and op in self.optional_operations:
            return
        if reply.code != OK:
            raise ArmStateError(
                f"{op} answered {describe_reply(reply)}", blocker_of("", reply)
            )

    def _note_setter(self, record) -> None:
        """A subscriber of the recorder (on every call's path: one look-up).
        A setter that refused with a code changed nothing (RET.2 judges
        that), and putting its value back would be a set of its own: one
        taken is OK, or no reply at all (it may have been done)."""
        op = getattr(record, "op", None)
        if op in BASELINE_SETTERS:
            self._setter_calls += 1
            if getattr(record, "code", None) in (OK, None):
                self._touched.add(op)

    def _restore(self, client: ArmClient, getter: str, setter: str, want, *args):
        """Set a baseline value back if the arm now reports another one, or
        if its setter was called since it was last put back."""
        if want is None:
            return
        if setter not in self._touched:
            reply = self._get(client, getter)
            if reply.code == OK:
                now = reply.outs[0] if len(reply.outs) == 1 else reply.outs
                if _same(self._plain(getter, now), want):
                    return
        self._must(client, setter, *args)
        self._touched.discard(setter)

    def _plain(self, getter: str, value):
        if getter == "getSoftLimitJoint":
            return limits_of(value)
        if getter == "getSoftLimitCartesian":
            return [(float(x.lower), float(x.upper)) for x in value]
        if getter == "getMaxSpeedCartesian":
            return (float(value.translation), float(value.rotation))
        if getter == "getBaseOffset":
            return [[float(x) for x in row] for row in value]
        if isinstance(value, (list, tuple)):
            return [float(x) for x in value]
        return float(value)

    def limit_seq(self, limits: list[tuple[float, float]]):
        return [self.jara.LimitValue(upper=hi, lower=lo) for lo, hi in limits]

    def reset(self, needs: frozenset[str] | None = None) -> None:
        """Bring the arm to the known state the case needs (``needs``, else
        :attr:`needs`); ArmStateError, carrying the first unmet precondition's
        blocker, when it cannot. What it could not establish is in
        :attr:`unmet` either way."""
        assert self.baseline is not None, "read_baseline() first"
        wanted = self.needs if needs is None else needs
        if self._established_at == self._records_seen() and wanted <= self._established:
            # Nothing was sent to the arm (nor read) since it was established.
            self.unmet = {}
            return
        self._established_at = None
        self.unmet = self.establish(wanted)
        for name in PRECONDITIONS:
            if name in wanted and name in self.unmet:
                blocker = self.unmet[name]
                raise ArmStateError(blocker.message, blocker)
        self._established = frozenset(wanted)
        self._established_at = self._records_seen()

    def _records_seen(self) -> int:
        """How many calls and samples the arm's clients have recorded."""
        seen = len(self.common.recorder.records)
        if self.middle is not None and self.middle.recorder is not self.common.recorder:
            seen += len(self.middle.recorder.records)
        return seen

    def require(self, needs: frozenset[str]) -> None:
        """From here on the case needs ``needs`` as well: established now
        (ArmStateError, with its blocker, when it cannot be), and by every
        later reset of the case."""
        self.needs = self.needs | needs
        self.reset()

    def establish(self, needs: frozenset[str]) -> dict[str, Blocker]:
        """Establish ``needs`` and what they rest on, in the vocabulary's
        order, carrying on past what fails; the unmet ones and why. A
        precondition whose ground is unmet is not tried: the same blocker
        blocks it. A broken link ends the reset (ArmStateError)."""
        wanted = set(needs)
        for name in reversed(PRECONDITIONS):
            if name in wanted:
                wanted.update(RESTS_ON.get(name, ()))
        steps = {
            AXES: self._establish_axes,
            JOINT_LIMITS: self._establish_limits,
            AT_REST: self._establish_rest,
            NO_ALARM: self._establish_no_alarm,
            SERVO_ON: lambda: self._must(self.common, "servoON"),
            SPEED_JOINT: lambda: self._speed("setSpeedJoint"),
            SPEED_CARTESIAN: lambda: self._speed("setSpeedCartesian"),
            SETTINGS: self.restore_settings,
            START_POSE: self._establish_start_pose,
        }
        unmet: dict[str, Blocker] = {}
        for name in PRECONDITIONS:
            if name not in wanted:
                continue
            ground = [unmet[g] for g in RESTS_ON.get(name, ()) if g in unmet]
            if ground:
                unmet[name] = ground[0]
                continue
            try:
                steps[name]()
            except ArmStateError as exc:
                if exc.link_broken:
                    raise  # the target is gone: nothing else can be established
                unmet[name] = _as_precondition(name, exc)
        return unmet

    def _establish_axes(self) -> None:
        if not self.axis_num:
            # Neither getManipInfo nor anything else gave the axis count: no
            # case can be given a pose or a target.
            blocker = self.axes_blocker or Blocker(
                AXES, "getManipInfo", "no axis count"
            )
            raise ArmStateError(blocker.message, blocker)

    def _establish_limits(self) -> None:
        if self.limits_blocker is not None:
            raise ArmStateError(self.limits_blocker.message, self.limits_blocker)

    def _establish_rest(self) -> None:
        if self.middle is None:
            return
        stop = self._tolerant(self.middle, "stop")
        try:
            state = self.wait_at_rest()
        except ArmStateError as exc:
            blocker = exc.blocker
            if (
                blocker is not None
                and blocker.operation == "getState"
                and (blocker.reply.startswith("moving"))
            ):
                # The arm did not come to rest after it: stop is to blame.
                exc.blocker = Blocker(
                    "",
                    "stop",
                    f"{describe_reply(stop)}, yet the arm kept {blocker.reply}",
                )
            raise
        if _held(state) and self._still_held():
            # stop neither lifted the pause nor discarded the queue (MID.FLOW.3
            # judges that): resume lets the stored motions run out, the
            # suite's own small ones, and the arm comes to rest with none.
            self._tolerant(self.middle, "resume")
            self.wait_at_rest(commanded=True)
            held = self._still_held()
            if held:
                raise ArmStateError(
                    f"{held} after stop and resume",
                    Blocker("", "stop", f"{describe_reply(stop)}, yet {held}"),
                )

    def _still_held(self) -> str:
        """What keeps motions stored once the state lag has passed (""
        when nothing does): bits 0x10 and 0x08 may follow a stop or a resume
        that late (an arm whose bits lag 2 cycles of 9 ms still read paused
        just after an OK stop)."""
        limit = time.monotonic() + self.timing.state_lag_s
        while True:
            state = _single_int(self._tolerant(self.common, "getState"))
            held = _held(state or 0)
            if not held or time.monotonic() > limit:
                return held
            time.sleep(self.timing.poll_interval_s)

    def _establish_no_alarm(self) -> None:
        clear = self._tolerant(self.common, "clearAlarms")
        # Judge "cleared" by what the arm shows, for as long as its bits may
        # lag the clearing (the state lag: an arm whose bits lag 4 cycles of
        # 8 ms showed bit 0x04 10 ms after an OK clearAlarms that had emptied
        # its list); a getActiveAlarm that does not answer is for the alarm
        # cases to judge, not a reason to stop here.
        limit = time.monotonic() + self.timing.state_lag_s
        while True:
            alarms = self._tolerant(self.common, "getActiveAlarm")
            listed = list(alarms.outs[0]) if alarms.code == OK and alarms.outs else []
            reply = self._tolerant(self.common, "getState")
            state = _single_int(reply)
            if state is None and alarms.code != OK:
                # Neither instrument answers: whether an alarm is active is
                # unknown.
                raise ArmStateError(
                    f"getState: {describe_reply(reply)}", blocker_of("", reply)
                )
            if not (listed or (state or 0) & STATE_ALARM):
                return
            if time.monotonic() > limit:
                break
            time.sleep(self.timing.poll_interval_s)
        codes = ", ".join(f"0x{a.code:08x}" for a in listed)
        names = ", ".join(f"0x{a.code:08x} {a.description!r}" for a in listed)
        raise ArmStateError(
            f"alarms persist after clearAlarms: {names or 'state bit 0x04 set'}",
            Blocker(
                "",
                "clearAlarms",
                f"{describe_reply(clear)}, yet alarms persist "
                f"({codes or 'state bit 0x04 set'})",
            ),
        )

    def _speed(self, setter: str) -> None:
        if self.middle is not None:
            self._must(self.middle, setter, self.speed_ratio_percent)

    def _establish_start_pose(self) -> None:
        if self.start_blocker is not None:
            raise ArmStateError(self.start_blocker.message, self.start_blocker)
        if self.middle is not None:
            assert self.baseline is not None
            self.go_to(self.baseline.start_joint)

    def restore_settings(self) -> None:
        """Put back every baseline setting that differs; moves nothing (also
        the way out of an interrupted run, which must not move the arm). Every
        setting is tried; ArmStateError for the first that could not be put
        back (the others still were). Where no setter was called since every
        setting last read back as at the start, none is read again: a
        setting changes by its setter (any setter's call, refused or not,
        has them all read again)."""
        base = self.baseline
        assert base is not None, "read_baseline() first"
        calls_before = self._setter_calls
        if self._settings_clean_at == calls_before:
            return
        failed: list[ArmStateError] = []
        for restore in self._restorers(base):
            try:
                restore()
            except ArmStateError as exc:
                if exc.link_broken:
                    raise
                failed.append(exc)
        if failed:
            raise failed[0]
        if self._setter_calls == calls_before:
            self._settings_clean_at = calls_before

    def _restorers(self, base: Baseline) -> list[Callable[[], None]]:
        """One call per baseline setting that puts it back if it differs."""
        c, m = self.common, self.middle
        steps: list[Callable[[], None]] = []
        if base.soft_limit_joint:
            steps.append(
                lambda: self._restore(
                    c,
                    "getSoftLimitJoint",
                    "setSoftLimitJoint",
                    base.soft_limit_joint,
                    self.limit_seq(base.soft_limit_joint),
                )
            )
        if m is None:
            return steps
        if base.soft_limit_cartesian is not None:
            box = base.soft_limit_cartesian
            steps.append(
                lambda: self._restore(
                    m,
                    "getSoftLimitCartesian",
                    "setSoftLimitCartesian",
                    box,
                    *(self.jara.LimitValue(upper=hi, lower=lo) for lo, hi in box),
                )
            )
        steps.append(
            lambda: self._restore(m, "getHome", "setHome", base.home, base.home)
        )
        steps.append(
            lambda: self._restore(
                m,
                "getMaxSpeedJoint",
                "setMaxSpeedJoint",
                base.max_speed_joint,
                base.max_speed_joint,
            )
        )
        if base.max_speed_cartesian is not None:
            speed = base.max_speed_cartesian
            steps.append(
                lambda: self._restore(
                    m,
                    "getMaxSpeedCartesian",
                    "setMaxSpeedCartesian",
                    speed,
                    self.jara.CartesianSpeed(*speed),
                )
            )
        steps.append(
            lambda: self._restore(
                m,
                "getMinAccelTimeJoint",
                "setMinAccelTimeJoint",
                base.min_accel_time_joint,
                base.min_accel_time_joint,
            )
        )
        steps.append(
            lambda: self._restore(
                m,
                "getMinAccelTimeCartesian",
                "setMinAccelTimeCartesian",
                base.min_accel_time_cartesian,
                base.min_accel_time_cartesian,
            )
        )
        steps.append(self._restore_base_offset)
        return steps

    def _restore_base_offset(self) -> None:
        base, m = self.baseline, self.middle
        assert base is not None and m is not None
        offset = base.base_offset
        if offset is not None and not any(x for row in offset for x in row):
            # An all-zero offset read at the start means "no offset" (MID.FRAME.1,
            # lenient); it is not a transform an arm must accept back.
            offset = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]]
            if "setBaseOffset" not in self._touched and self._plain(
                "getBaseOffset", self._value(m, "getBaseOffset")
            ) in (base.base_offset, offset):
                return
        self._restore(m, "getBaseOffset", "setBaseOffset", offset, offset)

    def go_to(self, joints: list[float]) -> None:
        """Move (PTP joint) to ``joints`` unless already there, and wait; the
        arm axes only: a gripper value in ``joints`` (the start pose's) is
        neither sent nor waited for."""
        assert self.middle is not None
        axes = list(joints[: self.axis_num])
        now = self.joints()[: self.axis_num]
        if _spread([now, axes]) <= POSE_REACHED_RAD:
            return
        if self._went_to is not None and self._went_to[0] == axes:
            if _spread([now, self._went_to[1]]) <= self.still_rad:
                return  # where this target took the arm last time
        self._went_to = None
        self._must(self.middle, "movePTPJointAbs", axes)
        self.wait_at_rest(target=axes, commanded=True)
        self._went_to = (axes, self.joints()[: self.axis_num])

    def start_here(self) -> list[float]:
        """Where the arm stands at its start pose: the baseline's, or where
        the arm came to rest when sent there (an arm that stops short of its
        joint targets); the cases judge a motion from where it starts."""
        assert self.baseline is not None
        start = list(self.baseline.start_joint[: self.axis_num])
        if self._went_to is not None and self._went_to[0] == start:
            return list(self._went_to[1])
        return start

    def joint_target_missed(self) -> Blocker | None:
        """Whether movePTPJointAbs stops away from its target on this arm
        (MID.PTP.J.2 judges that): the blocker of every other rule whose
        evidence is an arrival at such a target, or None. Found by sending
        the arm to its start pose, unless the last such move already tells;
        ArmStateError where the arm cannot be sent there."""
        assert self.baseline is not None
        went = self._went_to
        if went is None or _spread([self.joints()[: self.axis_num], went[1]]) > (
            self.still_rad
        ):
            self.go_to(self.baseline.start_joint)
            went = self._went_to
        if went is None:
            return None  # already at the start pose: no move needed, none missed
        off = _spread([went[0], went[1]])
        if off <= POSE_REACHED_RAD:
            return None
        return Blocker(
            "",
            "movePTPJointAbs",
            "OK (0), yet the arm came to rest away from its target",
            detail=f"{off:.3g} rad off when sent to the start pose",
        )

    def finish(self) -> list[Blocker]:
        """At the end of a run: at rest, baseline settings back, at the start
        pose, as far as the arm allows; what could not be put back (said
        once by the caller). A broken link: ArmStateError."""
        if self.baseline is None:
            return []
        unmet = self.establish(ALL)
        return list(dict.fromkeys(unmet.values()))

    # -- provoking an alarm ---------------------------------------------------
    def press_emergency_stop(self) -> AlarmAttempt:
        """Have the emergency stop pressed (:attr:`emergency_stop`), and wait
        for its alarm. The stop stays pressed until
        :meth:`release_emergency_stop`."""
        stop = self.emergency_stop
        if stop is None:
            return AlarmAttempt(
                "impossible", "nobody can press the emergency stop (--operator)"
            )
        self._established_at = None  # the stop changes the arm, without a call
        if not stop.press():
            return AlarmAttempt("impossible", f"{stop.who} could not press the stop")
        self.stop_pressed = True
        self.wait_for(lambda s: bool(s & STATE_ALARM), self.timing.settle_s)
        alarms = self._active_alarms()
        if alarms or self.state() & STATE_ALARM:
            return AlarmAttempt(
                "alarm", f"{stop.who} pressed the emergency stop", alarms=alarms
            )
        return AlarmAttempt("no_alarm", "the emergency stop raised no alarm")

    def release_emergency_stop(self, settle: bool = False) -> None:
        """Release the emergency stop pressed before (nothing if none is).

        With ``settle``, wait (up to the settle time) until the arm has seen
        the release, that is until clearAlarms no longer answers STATUS_ERR
        (the cause persists), so that the next reset finds the cause gone.
        """
        if not self.stop_pressed or self.emergency_stop is None:
            return
        self._established_at = None
        self.emergency_stop.release()
        self.stop_pressed = False
        if not settle:
            return
        limit = time.monotonic() + self.timing.settle_s
        while self._get(self.common, "clearAlarms").code == STATUS_ERR:
            if time.monotonic() > limit:
                return  # the reset that follows says what persists
            time.sleep(self.timing.poll_interval_s)

    def provoke_alarm(self) -> AlarmAttempt:
        """Drive the arm into a Cartesian soft-limit alarm, if it allows it
        (:class:`~conformance.suite.alarm_provoking.AlarmProvoker`: what
        worked once on this arm is tried first again)."""
        return self._alarm_provoker.provoke()

    # -- where the suite may go ------------------------------------------------
    def joint_box(self, envelope_box=None) -> list[tuple[float, float]]:
        """The joint soft limits read at the start, narrowed by the envelope."""
        assert self.baseline is not None
        box = list(self.baseline.soft_limit_joint)
        if envelope_box is not None:
            box = [
                (max(lo, elo), min(hi, ehi))
                for (lo, hi), (elo, ehi) in zip(box, envelope_box, strict=False)
            ]
        return box

    def step_target(
        self,
        step: float,
        axes: list[int] | None = None,
        envelope_box=None,
        start: list[float] | None = None,
    ) -> list[float]:
        """A joint target ``step`` away from ``start`` on each of ``axes``.

        Each axis goes toward the side with more room inside the box, and no
        further than the room there is (less a margin of a tenth of it);
        where the arm's URDF is given, shortened until its path keeps inside
        the Cartesian soft-limit box (:attr:`box_fit`).
        """
        assert self.baseline is not None
        start = list(start or self.baseline.start_joint[: self.axis_num])
        box = self.joint_box(envelope_box)
        axes = list(range(self.axis_num)) if axes is None else axes
        target = list(start)
        for i in axes:
            lo, hi = box[i]
            up, down = hi - start[i], start[i] - lo
            room = max(up, down)
            delta = min(step, 0.9 * room)
            target[i] = start[i] + (delta if up >= down else -delta)
        if self.box_fit is not None:
            return self.box_fit.fit(start, target)
        return target
