"""MID.GRIP.1: the gripper, from its axis in joint feedback read at rest.

The spec judges the gripper "from the gripper axis of the feedback: open >
closed, and monotonic in the ratio"; where a ratio's target lies is the
maker's. Nor does a ratio say where the gripper stops: closing on an object
stops it short, and a halted motion (an alarm, pause, stop) stops it on the
way. So no two ratios' readings are compared as such; only the direction a
command must take the gripper from where it stood at rest is judged, where
the spec decides it. ``openGripper`` (100 = fully open, the widest there is)
never leaves it closer than it was, ``closeGripper`` (0) never wider; and
once a command visibly opened it, its target lies at least that wide, so the
next command with a ratio as large never leaves it closer (closing likewise).
Each holds whether the motion ran to its end, was halted or was blocked.
"Where it stood" and "where it ended" are joint readings at rest (a getState
at least the state lag after the command read bit 0x02 = 0: MID.MOVE.4, the
queue is empty), servo on and no alarm, with no call that could move the arm
in between but the one command.

(That an arm without a gripper answers NOT_IMPLEMENTED, and VALUE_ERR for a
ratio above 100 %, the motion family judges.)
"""

from __future__ import annotations

from dataclasses import dataclass

from conformance.spec.vocabulary import (
    GRIPPER_CLOSED_PERCENT,
    RATIO_MAX_PERCENT,
    STATE_ALARM,
    STATE_PAUSED,
    STATE_SERVO,
)
from conformance.verifier.model import REST_BREAKERS, Model, Obs

RULES: tuple[str, ...] = ("MID.GRIP.1",)


@dataclass(frozen=True)
class GripSample:
    """The gripper axis of a joint reading taken at rest (MID.GRIP.1)."""

    read: Obs  # the getFeedbackPosJoint
    rest: Obs  # the getState that read the arm at rest before it
    opening: float
    causes: int  # motion causes registered so far, when it was read
    # What the gripper command that led here proves of its target, when it
    # visibly moved the gripper: ("open", ratio, seq) -- it opened, so that
    # ratio's target lies at this opening or beyond; ("closed", ...) alike.
    bound: tuple[str, int, int] | None = None


@dataclass(frozen=True)
class GripCommand:
    """An OK gripper command whose outcome the next sample at rest shows."""

    command: Obs
    ratio: int
    before: GripSample | None  # the gripper at rest just before it
    causes: int  # the motion causes once it is registered


class GripperRules(Model):
    """Judge where each OK gripper command left the gripper, at rest."""

    def _note_gripper_command(self, obs: Obs, args: list) -> None:
        """An OK gripper command of a gripper arm (called before it counts as
        a motion cause): remember it with the gripper where it stood."""
        op = obs.op
        if op == "openGripper":
            ratio = RATIO_MAX_PERCENT
        elif op == "closeGripper":
            ratio = GRIPPER_CLOSED_PERCENT
        else:
            first = args[0] if args else None
            if isinstance(first, bool) or not isinstance(first, int):
                self._grip_command = None
                return
            ratio = first
        if not GRIPPER_CLOSED_PERCENT <= ratio <= RATIO_MAX_PERCENT:
            self._grip_command = None
            return
        before = self._grip_at
        if (
            before is None
            or before.causes != self._motion_causes
            or before.read.t_end > obs.t_start
            or self._caused_since(
                REST_BREAKERS, before.rest.t_start - self.timing.state_lag_s
            )
        ):
            before = None
        self._grip_command = GripCommand(obs, ratio, before, self._motion_causes + 1)

    def _note_gripper(self, obs: Obs, rest: Obs, joints: list[float]) -> None:
        """A joint reading at rest (``rest`` still holds): a gripper sample,
        which decides the pending gripper command."""
        info = self.manip_info
        if info is None or not info["isGripper"] or len(joints) != info["axisNum"] + 1:
            return
        state = rest.value
        if (
            not isinstance(state, int)
            or not state & STATE_SERVO
            or state & (STATE_ALARM | STATE_PAUSED)
            or self._alarm is not None
        ):
            return
        opening = joints[info["axisNum"]]
        command = self._grip_command
        if command is not None:
            self._grip_command = None
            if command.causes == self._motion_causes:
                self._grip_at = GripSample(
                    obs,
                    rest,
                    opening,
                    self._motion_causes,
                    self._judge_gripper(command, obs, rest, opening),
                )
                return
        at = self._grip_at
        if at is not None and at.rest is rest and at.causes == self._motion_causes:
            return  # the same rest: the first sample (and what it proves) stands
        self._grip_at = GripSample(obs, rest, opening, self._motion_causes)

    def _judge_gripper(
        self, command: GripCommand, obs: Obs, rest: Obs, opening: float
    ) -> tuple[str, int, int] | None:
        """Judge where ``command`` left the gripper; returns what the sample
        proves of its target (``GripSample.bound``)."""
        before = command.before
        if before is None:
            return None
        noise = self.feedback_noise
        ratio = command.ratio
        was = before.opening
        op = command.command.op
        bound = before.bound
        opens = closes = ""
        if ratio == RATIO_MAX_PERCENT:
            opens = "100 % is fully open"
        elif bound is not None and bound[0] == "open" and ratio >= bound[1]:
            opens = (
                f"call #{bound[2]} ({bound[1]} %) opened it to {was:.6g}, so its "
                f"target lies there or wider, and {ratio} % no closer (monotonic)"
            )
        if ratio == GRIPPER_CLOSED_PERCENT:
            closes = "0 % is fully closed"
        elif bound is not None and bound[0] == "closed" and ratio <= bound[1]:
            closes = (
                f"call #{bound[2]} ({bound[1]} %) closed it to {was:.6g}, so its "
                f"target lies there or closer, and {ratio} % no wider (monotonic)"
            )
        at = (
            f"call #{before.read.seq} read {was:.6g} at rest before call "
            f"#{command.command.seq}, call #{obs.seq} {opening:.6g} at rest after "
            f"it (call #{rest.seq} read bit 0x02 = 0); no other motion, servo or "
            "resume call in between"
        )
        what = f"gripper axis of getFeedbackPosJoint after {op}({ratio} %)"
        if opens:
            self._check(
                "MID.GRIP.1",
                opening >= was - noise,
                obs,
                what,
                f"at least {was:.6g} (no closer than before, within {noise:g}): "
                f"{opens}",
                f"{opening:.6g}",
                at,
            )
        if closes:
            self._check(
                "MID.GRIP.1",
                opening <= was + noise,
                obs,
                what,
                f"at most {was:.6g} (no wider than before, within {noise:g}): {closes}",
                f"{opening:.6g}",
                at,
            )
        if opening > was + noise:
            return ("open", ratio, command.command.seq)
        if opening < was - noise:
            return ("closed", ratio, command.command.seq)
        return None
