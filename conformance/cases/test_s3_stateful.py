"""Spec 3.3 with 1.2 and 3.1: a stateful model of servo, alarm, pause, queue and motion.

A ``hypothesis.stateful`` machine draws sequences of commands (servo on and
off, pause, resume, stop, every kind of move the arm offers, setters with
valid and invalid values, an alarm and its clearing) and after every step
checks the reply's code and the next ``getState`` against a model.

The model is nondeterministic on purpose. Time passes between any two calls,
so a motion the suite queued may still run or may have ended; a pause sent
as a motion ends may halt it or find the arm at rest. The model therefore
keeps every :class:`Possible` state the arm may be in, moves each through a
command (a command may branch), lets time pass (:meth:`Model.advance`), and
keeps only those the arm's reply and bits agree with. When none agrees, the
arm did something no reading of the spec allows. A state reached only
through a lenient alternative of a Ruling carries that alternative, so the
case can warn (lenient) or fail (strict) when nothing else explains the arm.

The model is pure: ``tests/unit/test_stateful_model.py`` checks it without
an arm.

Safety: joint targets are a few points inside the envelope (the start and
steps from it); a relative joint step goes part of the way from a known
queue end toward one of them, so every target lies inside their convex hull.
Cartesian moves go to the start pose or take a few millimetres along z, a
bounded number of times. Speed ratios stay at or below the profile's cap.
The arm is reset before each run of the machine and stopped after it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable
from dataclasses import dataclass, replace

import pytest
from hypothesis import Phase, settings
from hypothesis import strategies as st
from hypothesis.stateful import (
    RuleBasedStateMachine,
    precondition,
    rule,
    run_state_machine_as_test,
)

from conformance.cases._helpers import max_abs_diff, zero_delta
from conformance.link.client import Reply
from conformance.link.envelope import EnvelopeRefusal
from conformance.spec import strategies as gen
from conformance.spec.verdicts import Verdict
from conformance.spec.vocabulary import (
    BROKEN_LINK,
    CIRCULAR_MOTION_OPERATIONS,
    COMMON_OPERATIONS,
    FULL_MOTION_QUEUE_ERR,
    GRIPPER_OPERATIONS,
    NG,
    NG_BELOW_FOUR_AXES,
    NONCONFORMING_REPLIES,
    NOT_IMPLEMENTED,
    NOT_SV_ON_ERR,
    OK,
    STATE_ALARM,
    STATE_BUFFER_FULL,
    STATE_MOVING,
    STATE_PAUSED,
    STATE_SERVO,
    STATUS_ERR,
    VALUE_ERR,
    code_name,
)
from conformance.suite.alarm_provoking import AlarmAttempt
from conformance.suite.arm_state import ArmStateError
from conformance.suite.checks import CaseError, describe_reply
from conformance.suite.preconditions import JOINT_MOTION, SPEED_CARTESIAN

# -- the model ------------------------------------------------------------------

# At most this many motions stored at once: the machine draws no further move
# (a queue at least this deep is what every arm the suite knows offers, and
# small queues keep the model's branching small).
MAX_STORED = 3


@dataclass(frozen=True)
class Possible:
    """One state the arm may be in.

    ``stored``: motions accepted and not yet ended (running, halted by a
    pause, or queued). ``coasting``: the arm may still be decelerating (after
    a stop or a pause), so bit 0x02 may read either way. ``lenient``: the
    (rule, alternative) pairs of Rulings this state relies on.
    """

    servo: bool = True
    alarm: bool = False
    paused: bool = False
    stored: int = 0
    coasting: bool = False
    lenient: tuple[tuple[str, str], ...] = ()

    @property
    def running(self) -> bool:
        return self.stored > 0 and not self.paused and self.servo and not self.alarm

    @property
    def occupied(self) -> int:
        """Queue slots in use: the stored motions, or the deceleration of a
        stop, which a queue of depth 1 may hold until the arm is still (bit
        0x08 = 1 then, and a move refused with FULL_MOTION_QUEUE_ERR)."""
        return self.stored if self.stored else int(self.coasting)

    @property
    def busy(self) -> bool:
        """Something is stored or moving (a setter may be refused for it)."""
        return self.stored > 0 or self.coasting or self.paused or self.alarm

    def relying(self, rule_id: str, alternative: str) -> Possible:
        if (rule_id, alternative) in self.lenient:
            return self
        return replace(self, lenient=self.lenient + ((rule_id, alternative),))


# Lenient alternatives the model knows (spec Rulings).
LATCHED_PAUSE = ("MID.FLOW.1", "latching bit 0x10 at rest")
PAUSED_MOVING_BIT = ("STATE.MOVING", "bit 0x02 = 1 while the halted motion is pending")
NG_IN_ALARM = ("COMMON.ALARM.3", "NG during an alarm")


@dataclass(frozen=True)
class Command:
    """What the machine sent, as the model needs to know it.

    ``kind``: move, pause, resume, stop, servo_on, servo_off, clear_alarms,
    setter (``valid`` says whether its argument is). ``cannot``: codes with
    which this arm may refuse this move whatever the state (NG for a kind of
    motion its axis count excludes, NOT_IMPLEMENTED for an optional one).
    """

    kind: str
    valid: bool = True
    cannot: frozenset[int] = frozenset()


@dataclass(frozen=True)
class Outcome:
    """A code the arm may answer, and the state it leaves."""

    code: int
    state: Possible
    note: tuple[str, str] | None = None


KINDS = (
    "move",
    "pause",
    "resume",
    "stop",
    "servo_on",
    "servo_off",
    "clear_alarms",
    "setter",
)


def outcomes(p: Possible, cmd: Command, queue_depth: int | None) -> list[Outcome]:
    """Every code the arm may answer ``cmd`` with in state ``p``, and after it."""
    same = [Outcome(OK, p), Outcome(STATUS_ERR, p)]  # "ignored"
    if cmd.kind == "move":
        refusals = set()
        if not p.servo:
            refusals.add(NOT_SV_ON_ERR)
        if p.alarm:
            refusals.add(STATUS_ERR)
        if refusals:
            # Several reasons to refuse: any of their codes passes (spec 1.1).
            out = [Outcome(c, p) for c in sorted(refusals | cmd.cannot)]
            if p.alarm and NG not in cmd.cannot:
                out.append(Outcome(NG, p, NG_IN_ALARM))
            return out
        out = [Outcome(c, p) for c in sorted(cmd.cannot)]
        if NG in cmd.cannot:
            return out  # spec 3.2: this arm cannot do that kind of motion
        out.append(Outcome(OK, replace(p, stored=p.stored + 1)))
        if p.occupied >= 1 and (queue_depth is None or p.occupied >= queue_depth):
            out.append(Outcome(FULL_MOTION_QUEUE_ERR, p))
        return out
    if cmd.kind == "pause":
        latched = [
            Outcome(c, replace(p, paused=True), LATCHED_PAUSE) for c in (OK, STATUS_ERR)
        ]
        if p.paused:
            return same
        if not p.servo or p.alarm:
            return same + latched
        if p.stored > 0:
            return [Outcome(OK, replace(p, paused=True, coasting=True))]
        if p.coasting:  # a stop still decelerating: a pause may catch it
            return same + [Outcome(OK, replace(p, paused=True))]
        return same + latched
    if cmd.kind == "resume":
        if p.paused and p.servo and not p.alarm:
            return [Outcome(OK, replace(p, paused=False))]
        if p.paused:
            return [Outcome(OK, replace(p, paused=False)), Outcome(STATUS_ERR, p)]
        return same
    if cmd.kind == "stop":
        if not p.servo or p.alarm:
            return same
        moving = p.running or p.coasting
        return [
            Outcome(OK, replace(p, stored=0, paused=False, coasting=moving)),
        ]
    if cmd.kind == "servo_off":
        moving = p.running or p.coasting
        return [Outcome(OK, replace(p, servo=False, stored=0, coasting=moving))]
    if cmd.kind == "servo_on":
        if p.alarm:
            return [Outcome(STATUS_ERR, p), Outcome(NG, p, NG_IN_ALARM)]
        return [Outcome(OK, replace(p, servo=True))]
    if cmd.kind == "clear_alarms":
        return [Outcome(OK, replace(p, alarm=False))]
    if cmd.kind == "setter":
        code = OK if cmd.valid else VALUE_ERR
        out = [Outcome(code, p)]
        if p.busy:
            out.append(Outcome(STATUS_ERR, p))
        return out
    raise ValueError(f"unknown command kind {cmd.kind!r}; known: {', '.join(KINDS)}")


def advance(states: Iterable[Possible]) -> frozenset[Possible]:
    """Every state each may reach as time passes (closed: advancing twice adds
    nothing). A running queue drains; a deceleration ends; a paused motion
    may end in its deceleration (a pause near its end), the queue waits."""
    out: set[Possible] = set()
    for p in states:
        stops = (p.coasting, False) if p.coasting else (False,)
        if p.running:
            for k in range(p.stored + 1):
                out.update(replace(p, stored=k, coasting=c) for c in stops)
        elif p.paused and p.coasting and p.stored > 0:
            # Halting at the very end of its motion: that one motion is over,
            # and the arm is at rest.
            out.update({p, replace(p, coasting=False)})
            out.add(replace(p, stored=p.stored - 1, coasting=False))
        else:
            out.update(replace(p, coasting=c) for c in stops)
    return frozenset(out)


def explains(p: Possible, bits: int) -> Possible | None:
    """``p`` (perhaps relying on a lenient alternative) if it explains the bits."""
    if bool(bits & STATE_SERVO) != p.servo:
        return None
    if bool(bits & STATE_ALARM) != p.alarm:
        return None
    if bool(bits & STATE_PAUSED) != p.paused:
        return None
    if p.occupied == 0 and bits & STATE_BUFFER_FULL:
        return None
    moving = bool(bits & STATE_MOVING)
    if p.running:
        return p if moving else None
    if p.coasting:
        return p
    if p.paused and p.stored > 0:
        return p.relying(*PAUSED_MOVING_BIT) if moving else p
    return None if moving else p


def at_rest(states: Iterable[Possible]) -> frozenset[Possible]:
    """What remains once the arm is seen still (bit 0x02 = 0, joints steady)."""
    return frozenset(replace(p, coasting=False) for p in states if not p.running)


def alarm_raised(states: Iterable[Possible]) -> frozenset[Possible]:
    """An alarm stopped the arm; it may also have switched the servo off."""
    out = set()
    for p in states:
        base = replace(p, alarm=True, stored=0, paused=False, coasting=False)
        out.update({base, replace(base, servo=False)})
    return frozenset(out)


class Model:
    """The set of states the arm may be in; every step narrows or branches it."""

    def __init__(self, queue_depth: int | None = None) -> None:
        self.queue_depth = queue_depth
        self.states: frozenset[Possible] = frozenset({Possible()})

    def reply(self, cmd: Command, code: int) -> tuple[bool, list[int]]:
        """Take the reply to ``cmd``; returns (explained, the codes allowed)."""
        allowed: set[int] = set()
        after: set[Possible] = set()
        for p in advance(self.states):
            for o in outcomes(p, cmd, self.queue_depth):
                allowed.add(o.code)
                if o.code == code:
                    after.add(o.state.relying(*o.note) if o.note else o.state)
        if not after:
            return False, sorted(allowed, reverse=True)
        self.states = frozenset(after)
        return True, sorted(allowed, reverse=True)

    def observe(self, bits: int) -> bool:
        """Take a getState reading; False when no state explains it."""
        kept = {q for q in (explains(p, bits) for p in advance(self.states)) if q}
        if not kept:
            return False
        self.states = frozenset(kept)
        return True

    def still(self) -> bool:
        """Take "the arm is at rest"; False when no state allows it."""
        kept = at_rest(advance(self.states))
        if not kept:
            return False
        self.states = kept
        return True

    def alarm(self) -> None:
        self.states = alarm_raised(advance(self.states))

    def lenient_only(self) -> tuple[tuple[str, str], ...]:
        """The alternatives relied on, when no state does without one."""
        if any(not p.lenient for p in self.states):
            return ()
        return min((p.lenient for p in self.states), key=len)

    def certainly(self, predicate) -> bool:
        return all(predicate(p) for p in advance(self.states))

    def describe(self) -> str:
        def one(p: Possible) -> str:
            flags = [
                "servo on" if p.servo else "servo off",
                *(["alarm"] if p.alarm else []),
                *(["paused"] if p.paused else []),
                f"{p.stored} stored",
                *(["decelerating"] if p.coasting else []),
            ]
            return "(" + ", ".join(flags) + ")"

        return " or ".join(sorted(one(p) for p in self.states))


# -- the machine against an arm ----------------------------------------------------

MACHINE_RULES = (
    "MID.FLOW.1",
    "MID.FLOW.2",
    "MID.FLOW.3",
    "MID.MOVE.1",
    "MID.MOVE.2",
    "STATE.PAUSE",
    "STATE.MOVING",
    "STATE.SERVO",
    "STATE.ALARM",
    "COMMON.ALARM.3",
    "RET.2",
)
# Steps per run of the machine and runs, full and under --quick.
STEPS_FULL = 25
STEPS_QUICK = 10
RUNS_FULL = 4
RUNS_QUICK = 1
# Joint points the machine moves between: the start and steps of these
# fractions of the envelope's largest step.
POINT_FRACTIONS = (0.5, 1.0)
# A relative joint step goes this fraction of the way toward a point.
REL_FRACTION = 0.5
# Cartesian relative steps (m along z) and how many a run may take.
CART_REL_STEP_M = 0.003
CART_REL_BUDGET = 8
# Valid speed ratios drawn: from this fraction of the cap up to the cap
# (slower would make the settle steps long).
RATIO_MIN_FRACTION = 0.5
ACCEL_MAX_FACTOR = 2.0

# Gripper ratios the machine commands (percent; 0 closed, 100 open).
GRIPPER_RATIOS = (0, 50, 100)
CARTESIAN_MOVES = (
    "movePTPCartesianAbs",
    "moveLinearCartesianAbs",
    "movePTPCartesianRel",
    "moveLinearCartesianRel",
)


@dataclass
class _Context:
    arm: object
    common: object
    middle: object
    judge: object
    jara: object
    session_: object
    manip_info: dict


def _cannot(op: str, manip_info: dict, optional: frozenset[str]) -> frozenset[int]:
    axis_num = manip_info["axisNum"]
    codes = set()
    if (
        op in NG_BELOW_FOUR_AXES
        and axis_num <= 3
        or op in CIRCULAR_MOTION_OPERATIONS
        and axis_num == 1
    ):
        codes.add(NG)  # spec 3.2
    if op in optional or op in GRIPPER_OPERATIONS and not manip_info["isGripper"]:
        codes.add(NOT_IMPLEMENTED)
    return frozenset(codes)


def _rule_of(model: Model, cmd: Command) -> str:
    """The rule a wrong reply to ``cmd`` breaks, in the states it met."""
    states = advance(model.states)
    if cmd.kind == "pause":
        return "MID.FLOW.1"
    if cmd.kind == "resume":
        return "MID.FLOW.2"
    if cmd.kind == "stop":
        return "MID.FLOW.3"
    if cmd.kind in ("servo_on", "servo_off"):
        if cmd.kind == "servo_on" and all(p.alarm for p in states):
            return "COMMON.ALARM.3"
        return "STATE.SERVO"
    if cmd.kind == "move":
        if all(not p.servo for p in states):
            return "MID.MOVE.1"
        if all(p.alarm for p in states):
            return "MID.MOVE.2"
        return "MID.FLOW.1" if any(p.paused for p in states) else "STATE.MOVING"
    if cmd.kind == "setter":
        return "RET.2"
    return "STATE.MOVING"


def _bits_rule(model: Model, bits: int) -> str:
    """The state rule a reading of ``bits`` judges (or breaks)."""
    states = advance(model.states)
    if all(bool(bits & STATE_SERVO) != p.servo for p in states):
        return "STATE.SERVO"
    if all(bool(bits & STATE_ALARM) != p.alarm for p in states):
        # The alarm the suite raised and cleared itself (getActiveAlarm
        # agrees, COMMON.ALARM.2): the bit is STATE.ALARM's alone.
        return "STATE.ALARM"
    if any(p.paused for p in states) or bits & STATE_PAUSED:
        return "STATE.PAUSE"
    return "STATE.MOVING"


def _machine(ctx: _Context) -> type[RuleBasedStateMachine]:
    arm, common, middle, judge, jara = (
        ctx.arm,
        ctx.common,
        ctx.middle,
        ctx.judge,
        ctx.jara,
    )
    session_, info = ctx.session_, ctx.manip_info
    envelope = session_.profile.envelope
    optional = session_.optional_operations()
    timing = arm.timing
    n = arm.axis_num
    start = list(arm.baseline.start_joint[:n])
    points = [start] + [
        arm.step_target(envelope.max_step_rad * f, envelope_box=envelope.joint_box)
        for f in POINT_FRACTIONS
    ]
    home = arm.baseline.home
    box = arm.joint_box(envelope.joint_box)
    home_safe = (
        home is not None
        and max_abs_diff(home, start) <= envelope.max_step_rad
        and all(lo <= h <= hi for h, (lo, hi) in zip(home, box, strict=False))
    )
    cap = envelope.speed_ratio_cap_percent
    min_accel = arm.baseline.min_accel_time_joint
    # Cartesian moves need their speed ratio set (the envelope refuses them
    # at an unknown speed): where setSpeedCartesian cannot set it, the
    # machine drives the arm in joint space only (its rules are the states').
    cartesian_blocked = arm.establish(frozenset({SPEED_CARTESIAN}))
    if cartesian_blocked:
        judge.notes.append(
            f"{MACHINE_RULES[0]}: no Cartesian moves: "
            f"{cartesian_blocked[SPEED_CARTESIAN].message}"
        )
    cartesian_ok = not cartesian_blocked and not any(
        op in optional for op in CARTESIAN_MOVES
    )
    move_kinds = (
        ["joint_abs", "joint_rel"]
        + (["home"] if home_safe else [])
        + (["cart_abs", "cart_rel"] if cartesian_ok else [])
        + (["gripper"] if info["isGripper"] else [])
    )
    valid_setters = (
        ["setSpeedJoint"]
        + ([] if cartesian_blocked else ["setSpeedCartesian"])
        + (["setAccelTimeJoint"] if min_accel else [])
    )
    invalid_setters = ["setSpeedJoint", "setHome", "setMaxSpeedJoint"] + (
        ["setAccelTimeJoint"] if min_accel else []
    )

    def check_reply(model: Model, cmd: Command, reply, what: str) -> None:
        rule_id = _rule_of(model, cmd)
        if cmd.kind == "setter" and reply.reply_class in NONCONFORMING_REPLIES:
            # No code of spec 1.1 (a reserved code, an exception): RET.1
            # judges the reply itself; a setter changes no state of the model,
            # and whether the refused value was kept is RET.2's check after.
            return
        judge.usable(rule_id, reply)
        before = model.describe()
        explained, allowed = model.reply(cmd, reply.code)
        judge.check(
            rule_id,
            explained,
            f"{what}, in state {before}",
            " or ".join(code_name(c) for c in allowed),
            describe_reply(reply),
        )

    def read_state() -> int:
        reply = common.call("getState")
        if reply.reply_class in BROKEN_LINK:
            raise CaseError("STATE.MOVING", f"getState: {describe_reply(reply)}")
        judge.expect_code("STATE.MOVING", reply, OK, "getState")
        return int(reply.value)

    class FlowMachine(RuleBasedStateMachine):
        def __init__(self) -> None:
            super().__init__()
            arm.reset()
            self.model = Model(session_.profile.queue_depth)
            self.queue_end: list[float] | None = list(start)
            self.cart_rel_left = CART_REL_BUDGET
            self.cart_sign = 1.0
            self.alarm_tried = False
            self.box_narrowed = False
            pose = middle.call("getFeedbackPosCartesian")
            self.start_pose = pose.value if pose.code == OK else None
            self.reported: set[tuple[str, str]] = set()

        # -- after every step ----------------------------------------------------
        def settle_bits(self, what: str) -> None:
            # A bit may lag its event by the arm's lag; the model is judged
            # by states, not by time, and later steps read the bits again.
            time.sleep(timing.arm_lag_s)
            bits = read_state()
            rule_id = _bits_rule(self.model, bits)
            before = self.model.describe()
            alarms = {p.alarm for p in advance(self.model.states)}
            if alarms == {bool(bits & STATE_ALARM)}:
                judge.passed("STATE.ALARM")  # the one alarm state it can be in
            judge.check(
                rule_id,
                self.model.observe(bits),
                f"getState after {what}, in state {before}",
                "bits that one of those states shows",
                f"0x{bits:08x}",
            )
            for note in self.model.lenient_only():
                if note not in self.reported:
                    self.reported.add(note)
                    judge.lenient(
                        note[0],
                        False,
                        True,
                        f"the arm after {what}",
                        "the strict reading",
                        "only the lenient alternative explains it",
                        note[1],
                    )

        def send(self, cmd: Command, op: str, *args) -> Reply | None:
            client = common if op in COMMON_OPERATIONS else middle
            try:
                reply = client.call(op, *args)
            except EnvelopeRefusal:
                # The safety guard could not prove this command stays inside
                # the envelope, and did not send it: the machine draws on.
                return None
            check_reply(self.model, cmd, reply, f"{op}{tuple(args) if args else '()'}")
            self.settle_bits(op)
            return reply

        def idle(self) -> bool:
            return self.model.certainly(
                lambda p: (
                    p.servo
                    and not p.alarm
                    and not p.paused
                    and p.stored == 0
                    and not p.coasting
                )
            )

        def room(self) -> bool:
            return self.model.certainly(lambda p: p.stored < MAX_STORED)

        # -- motions ---------------------------------------------------------------
        def move(self, op: str, *args) -> bool:
            """Send a motion; True when the arm accepted it."""
            cmd = Command("move", cannot=_cannot(op, info, optional))
            reply = self.send(cmd, op, *args)
            return reply is not None and reply.code == OK

        def move_joint_abs(self, i: int) -> None:
            if self.move("movePTPJointAbs", points[i]):
                self.queue_end = list(points[i])

        def move_joint_rel(self, i: int) -> None:
            end = self.queue_end
            delta = [
                (p - q) * REL_FRACTION for p, q in zip(points[i], end, strict=True)
            ]
            if self.move("movePTPJointRel", delta):
                self.queue_end = [q + d for q, d in zip(end, delta, strict=True)]

        def go_home(self) -> None:
            if self.move("goHome"):
                self.queue_end = list(home)

        def move_cartesian_abs(self, op: str) -> None:
            if self.move(op, self.start_pose):
                self.queue_end = None  # the arm's IK picks the joints

        def move_cartesian_rel(self, op: str) -> None:
            delta = zero_delta(jara)
            delta.carPos[2][3] = self.cart_sign * CART_REL_STEP_M
            if self.move(op, delta):
                self.cart_rel_left -= 1
                self.cart_sign = -self.cart_sign
                self.queue_end = None

        def move_gripper(self, ratio: int) -> None:
            self.move("moveGripper", ratio)

        # -- flow control ------------------------------------------------------------
        def pause(self) -> None:
            self.send(Command("pause"), "pause")

        def resume(self) -> None:
            self.send(Command("resume"), "resume")

        def stop(self) -> None:
            reply = self.send(Command("stop"), "stop")
            if reply is not None and reply.code == OK:
                self.queue_end = None

        @rule()
        def settle(self) -> None:
            """Wait until the arm is still, then tell the model so."""
            limit = time.monotonic() + timing.settle_s
            while read_state() & STATE_MOVING and time.monotonic() < limit:
                if self.model.certainly(lambda p: p.paused):
                    break  # a paused arm may show 0x02 leniently
                time.sleep(timing.poll_interval_s)
            last = arm.joints()
            while time.monotonic() < limit:
                time.sleep(timing.arm_lag_s)
                now = arm.joints()
                if max_abs_diff(now, last) <= session_.profile.feedback_noise:
                    break
                last = now
            before = self.model.describe()
            judge.check(
                "STATE.MOVING",
                self.model.still(),
                f"the arm still (joints steady), in state {before}",
                "a state in which nothing is left to run, or paused",
                "every such state has a motion running (bit 0x02 should read 1)",
            )
            self.settle_bits("the arm came to rest")
            if self.model.certainly(lambda p: p.stored == 0 and not p.paused):
                self.queue_end = arm.joints()[:n]

        # -- servo and alarm -----------------------------------------------------------
        def servo_off(self) -> None:
            self.send(Command("servo_off"), "servoOFF")
            self.queue_end = None

        def servo_on(self) -> None:
            self.send(Command("servo_on"), "servoON")

        def alarm(self) -> None:
            self.alarm_tried = True
            try:
                attempt = arm.provoke_alarm()
            except ArmStateError as exc:  # the arm refused the suite's small box
                attempt = AlarmAttempt("impossible", str(exc))
            self.box_narrowed = True
            self.queue_end = None
            if attempt.outcome == "alarm":
                self.model.alarm()
                self.settle_bits("an alarm was raised")
            else:
                self.restore_box()
                self.settle_bits("an arc that raised no alarm")

        def restore_box(self) -> None:
            base = arm.baseline.soft_limit_cartesian
            if self.box_narrowed and base is not None:
                reply = middle.call(
                    "setSoftLimitCartesian",
                    *(jara.LimitValue(upper=hi, lower=lo) for lo, hi in base),
                )
                self.box_narrowed = reply.code != OK

        def clear_alarms(self) -> None:
            self.send(Command("clear_alarms"), "clearAlarms")
            if self.model.certainly(lambda p: not p.alarm):
                self.restore_box()

        # -- setters ----------------------------------------------------------
        def set_valid(self, op: str, data) -> None:
            if op == "setAccelTimeJoint":
                value = data.draw(
                    gen.valid_time_s(min_accel, min_accel * ACCEL_MAX_FACTOR)
                )
            else:
                low = max(1, math.ceil(cap * RATIO_MIN_FRACTION))
                value = data.draw(st.integers(low, cap))
            self.send(Command("setter", valid=True), op, value)

        def set_invalid(self, op: str, data) -> None:
            if op == "setSpeedJoint":
                value = data.draw(gen.invalid_ratio()).value
            elif op == "setAccelTimeJoint":
                value = data.draw(gen.time_below_minimum_s(min_accel)).value
            elif op == "setHome":
                value = data.draw(gen.invalid_joint_pos(box)).value
            else:
                value = data.draw(
                    gen.invalid_positive_seq(arm.baseline.max_speed_joint)
                ).value
            getter = {"setHome": "getHome", "setMaxSpeedJoint": "getMaxSpeedJoint"}
            old = middle.call(getter[op]) if op in getter else None
            self.send(Command("setter", valid=False), op, value)
            if old is not None and old.code == OK:
                new = middle.call(getter[op])
                judge.check(
                    "RET.2",
                    new.code == OK and list(new.value) == list(old.value),
                    f"{getter[op]} after a refused {op}",
                    f"the old value {list(old.value)}",
                    f"{list(new.value) if new.code == OK else describe_reply(new)}",
                )

        # -- the rules Hypothesis draws: few, so that swarm testing (a random
        # subset of rules per run) still leaves each run a mix ---------------
        @precondition(lambda self: self.room())
        @rule(kind=st.sampled_from(move_kinds), i=st.integers(0, len(points) - 1))
        def a_move(self, kind: str, i: int) -> None:
            if kind == "joint_rel" and self.queue_end is None:
                kind = "joint_abs"
            if kind == "cart_rel" and self.cart_rel_left <= 0:
                kind = "cart_abs"
            if kind.startswith("cart") and self.start_pose is None:
                kind = "joint_abs"
            if kind == "joint_abs":
                self.move_joint_abs(i)
            elif kind == "joint_rel":
                self.move_joint_rel(i)
            elif kind == "home":
                self.go_home()
            elif kind == "cart_abs":
                self.move_cartesian_abs(CARTESIAN_MOVES[i % 2])
            elif kind == "cart_rel":
                self.move_cartesian_rel(CARTESIAN_MOVES[2 + i % 2])
            else:
                self.move_gripper(GRIPPER_RATIOS[i % len(GRIPPER_RATIOS)])

        @rule(op=st.sampled_from(("pause", "resume", "stop")))
        def a_flow(self, op: str) -> None:
            getattr(self, op)()

        @rule(on=st.booleans())
        def a_servo(self, on: bool) -> None:
            if on or not self.idle():
                self.servo_on()
            else:
                self.servo_off()

        @rule(provoke=st.booleans())
        def an_alarm(self, provoke: bool) -> None:
            if provoke and not self.alarm_tried:
                self.settle()
                if self.idle():
                    self.alarm()
                    return
            self.clear_alarms()

        @rule(valid=st.booleans(), data=st.data())
        def a_setter(self, valid: bool, data) -> None:
            if valid:
                self.set_valid(data.draw(st.sampled_from(valid_setters)), data)
            else:
                self.set_invalid(data.draw(st.sampled_from(invalid_setters)), data)

        def teardown(self) -> None:
            middle.call("stop")
            common.call("clearAlarms")
            self.restore_box()
            if min_accel:
                middle.call("setAccelTimeJoint", min_accel)

    return FlowMachine


@pytest.mark.needs(*JOINT_MOTION)
@pytest.mark.rules(*MACHINE_RULES)
def test_flow_state_machine(arm, common, middle, judge, jara, session_, manip_info):
    """Random command sequences; every reply and state checked against the model."""
    quick = session_.options.quick
    ctx = _Context(arm, common, middle, judge, jara, session_, manip_info)
    # No shrinking: each replay costs real motions, and the failing run's
    # steps are reported whole.
    run_state_machine_as_test(
        _machine(ctx),
        settings=settings(
            max_examples=RUNS_QUICK if quick else RUNS_FULL,
            stateful_step_count=STEPS_QUICK if quick else STEPS_FULL,
            deadline=None,
            phases=(Phase.explicit, Phase.reuse, Phase.generate),
        ),
    )
    for rule_id in MACHINE_RULES:
        if rule_id not in judge.outcomes:
            judge.record(
                rule_id,
                Verdict.NOT_APPLICABLE,
                f"{rule_id}: the machine's draws never reached a step it judges",
            )
