"""The servo-level reference arm: it follows streamed joint positions.

A servo-level component (spec section 4) offers the Common interface and two
data ports of ``JARA_ARM::TimedJointPos``: commands in, feedback out, both at
the command cycle. :class:`ServoLevel` drives the engine's state through its
following API (``follow_state``, ``follow_to``, ``raise_alarm``) from a hook
that runs in the servo thread every cycle:

1. take the newest command that arrived since the last cycle (older ones of
   the same cycle are superseded: only the newest position matters);
2. with the servo on and no alarm, check it: a command outside the joint
   soft limits raises alarm 0x4 and is not followed (PORT.CMD.2); a command
   farther from where the arm stands than :data:`OVERSPEED_CYCLES` cycles of
   motion at an axis's maximum speed raises alarm 0x3 and is not followed
   (PORT.CMD.3); anything else becomes the target. With the servo off or an
   alarm active, commands are dropped (PORT.CMD.4), and so is a target set
   before the servo or alarm state changed;
3. step toward the target, each axis by at most its maximum speed times the
   time since the last cycle, so nearer targets are followed at that speed
   (limited), never faster;
4. publish the position reached, stamped with the cycle's start time on the
   wall clock, to the feedback port (PORT.FB.1).

Commands of the wrong length or with non-finite values are not followed. The
gripper axis is kept inside its range (closed to open). The rated figures of
the model are the maximum speeds (a servo-level arm has no setMaxSpeedJoint).
A subclass changes one of :meth:`ServoLevel.feedback`,
:meth:`ServoLevel.overspeed`, :meth:`ServoLevel.outside_limits` or
:meth:`ServoLevel.step_limit` (``reference_impl/servo_faults.py``).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

from reference_impl import rtc
from reference_impl.data_ports import DataInPort, DataOutPort
from reference_impl.engine import (
    ALARM_JOINT_SOFT_LIMIT,
    ALARM_OVERSPEED,
    LIMIT_SLACK,
    Engine,
    FollowState,
)

COMMAND_PORT_NAME = "jointPosCommand"
FEEDBACK_PORT_NAME = "jointPosFeedback"
COMMON_PORT_NAME = "manipCommon"
SERVO_COMPONENT_TYPE_NAME = "JaraReferenceServoArm"
DEFAULT_SERVO_INSTANCE_NAME = f"{SERVO_COMPONENT_TYPE_NAME}0"
TIMED_JOINT_POS_REPO_ID = "IDL:JARA_ARM/TimedJointPos:1.0"
# A commanded step farther than this many cycles of motion at an axis's
# maximum speed is an overspeed; two, because a sender's jitter may bunch two
# steps of a fast ramp into one cycle.
OVERSPEED_CYCLES = 2.0
# The step of one cycle never spans more time than this many cycles, so a
# servo thread that was held up does not make up the motion in one jump.
MAX_STEP_CYCLES = 2.0
NS_PER_S = 1_000_000_000

log = logging.getLogger(__name__)


class ServoLevel:
    """Follows the command port, publishes the feedback port (see the module)."""

    def __init__(self, engine: Engine, jara: Any, time_type: Any) -> None:
        self.engine = engine
        self.jara = jara
        self.time_type = time_type  # RTC::Time
        self.cycle_s = engine.cmd_cycle_s
        grip = engine.model.gripper
        self._grip_range = None if grip is None else (grip.closed_m, grip.open_m)
        self._n = engine.model.axis_num
        self._lock = threading.Lock()
        self._pending: tuple[tuple[float, ...], int] | None = None
        self._target: tuple[list[float], int] | None = None
        self._last_cycle: float | None = None
        self._cycles = 0
        # The wall clock at the monotonic clock's origin of this run: stamps
        # follow the servo's own clock and never jump with the wall clock.
        self._wall_at_mono0 = time.time() - time.monotonic()
        self.command_port: DataInPort | None = None
        self.feedback_port: DataOutPort | None = None

    # -- the ports ------------------------------------------------------------
    def make_ports(self, poa: Any) -> tuple[DataInPort, DataOutPort]:
        """Create the two data ports (objects in ``poa``) and start following."""
        tc = self.jara._tc_TimedJointPos
        self.command_port = DataInPort(
            COMMAND_PORT_NAME, tc, TIMED_JOINT_POS_REPO_ID, poa, self.receive
        )
        self.feedback_port = DataOutPort(
            FEEDBACK_PORT_NAME, tc, TIMED_JOINT_POS_REPO_ID, poa
        )
        self.engine.add_cycle_hook(self.cycle)
        return self.command_port, self.feedback_port

    def receive(self, value: Any) -> None:
        """A command arrived: keep it, with the state it arrived in."""
        epoch = self.engine.follow_state().epoch
        try:
            pos = tuple(float(v) for v in value.pos)
        except (TypeError, ValueError):
            return
        with self._lock:
            self._pending = (pos, epoch)

    # -- what a variant may change ----------------------------------------------
    def outside_limits(self, cmd: Sequence[float], st: FollowState) -> str | None:
        """Why ``cmd`` leaves the joint soft limits, or None."""
        for i, (lo, up) in enumerate(st.soft_joint):
            if not lo - LIMIT_SLACK <= cmd[i] <= up + LIMIT_SLACK:
                return (
                    f"J{i + 1} commanded to {cmd[i]:.6g}, outside its soft limits "
                    f"[{lo:.6g}, {up:.6g}]"
                )
        return None

    def overspeed(self, cmd: Sequence[float], st: FollowState) -> str | None:
        """Why reaching ``cmd`` needs more than the maximum speed, or None."""
        for i, (c, q, v) in enumerate(zip(cmd, st.q, st.max_speed, strict=True)):
            if abs(c - q) > v * self.cycle_s * OVERSPEED_CYCLES:
                return (
                    f"axis {i + 1} commanded {abs(c - q):.4g} away in one cycle of "
                    f"{self.cycle_s * 1000:g} ms: more than its maximum speed "
                    f"{v:g} allows"
                )
        return None

    def step_limit(self, st: FollowState, dt_s: float) -> list[float]:
        """The most each axis may move in this cycle."""
        return [v * dt_s for v in st.max_speed]

    def feedback(
        self, now: float, q: list[float]
    ) -> tuple[int, int, list[float]] | None:
        """The (sec, nsec, positions) published for this cycle, None for none."""
        sec, nsec = self.stamp(now)
        return sec, nsec, q

    # -- every cycle ------------------------------------------------------------
    def stamp(self, now: float) -> tuple[int, int]:
        """RTC::Time of the monotonic instant ``now``."""
        ns = round((self._wall_at_mono0 + now) * NS_PER_S)
        return ns // NS_PER_S, ns % NS_PER_S

    def cycle(self, now: float) -> None:
        st = self.engine.follow_state()
        with self._lock:
            pending, self._pending = self._pending, None
        if pending is not None and pending[1] == st.epoch:
            self._accept(list(pending[0]), st)
        dt = self.cycle_s if self._last_cycle is None else now - self._last_cycle
        self._last_cycle = now
        q = self._step(st, min(max(dt, 0.0), self.cycle_s * MAX_STEP_CYCLES))
        self._cycles += 1
        published = self.feedback(now, q)
        if published is not None and self.feedback_port is not None:
            sec, nsec, pos = published
            value = self.jara.TimedJointPos(
                self.time_type(int(sec), int(nsec)), [float(v) for v in pos]
            )
            self.feedback_port.write(value)

    def _accept(self, cmd: list[float], st: FollowState) -> None:
        if not st.servo_on or st.alarmed:
            return  # PORT.CMD.4: not followed
        if len(cmd) != len(st.q) or not all(math.isfinite(c) for c in cmd):
            log.info(
                "a command of %d values (%d expected) was dropped", len(cmd), len(st.q)
            )
            return
        if self._grip_range is not None:
            lo, up = self._grip_range
            cmd[self._n] = min(max(cmd[self._n], lo), up)
        for code, why in (
            (ALARM_JOINT_SOFT_LIMIT, self.outside_limits(cmd, st)),
            (ALARM_OVERSPEED, self.overspeed(cmd, st)),
        ):
            if why is not None:
                self._target = None
                self.engine.raise_alarm(code, f"command not followed: {why}", st.epoch)
                return
        self._target = (cmd, st.epoch)

    def _step(self, st: FollowState, dt_s: float) -> list[float]:
        target = self._target
        if target is None or target[1] != st.epoch:
            self._target = None
            self.engine.follow_to(st.q, st.epoch)  # at rest: bit 0x02 clears
            return list(st.q)
        limits = self.step_limit(st, dt_s)
        q = [
            q0 + max(-lim, min(lim, goal - q0))
            for q0, goal, lim in zip(st.q, target[0], limits, strict=True)
        ]
        if self.engine.follow_to(q, st.epoch):
            return q
        self._target = None  # the state changed since it was read
        return self.engine.follow_state().q


def servo_component(
    orb: Any,
    poa: Any,
    common_ref: Any,
    servo: ServoLevel,
    instance_name: str = DEFAULT_SERVO_INSTANCE_NAME,
    common_port_name: str = COMMON_PORT_NAME,
    key_format: str = "both",
    on_exit: Callable[[], None] | None = None,
) -> rtc.RTObjectServant:
    """The servo level as an RT component: a service port providing the
    Common object, the command in-port and the feedback out-port (not yet
    activated)."""
    component = rtc.RTObjectServant(
        rtc.ComponentProfileData(
            instance_name=instance_name,
            type_name=SERVO_COMPONENT_TYPE_NAME,
            description="JARA_ARM reference arm, servo level (simulated)",
            vendor="jara-conformance",
            category="Manipulator",
        ),
        rate_hz=1.0 / servo.cycle_s,
        on_exit=on_exit,
    )
    provided = [rtc.ProvidedInterface("common", rtc.COMMON_TYPE_NAME, common_ref)]
    component.add_port(rtc.CorbaPort(common_port_name, provided, orb, key_format))
    command, feedback = servo.make_ports(poa)
    component.add_port(command)
    component.add_port(feedback)
    return component
