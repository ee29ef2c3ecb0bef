"""Flow commands (spec 3.3): pause, resume and stop, and the pause watch.

An OK resume must clear the pause bit (MID.FLOW.2, STATE.PAUSE), an OK stop
too and bring the arm to rest (MID.FLOW.3): each sets an
:class:`~.model.Expectation` that the state-bit family decides. An OK pause
while a motion may have run is watched (:class:`PauseWatch`): the first
reading that shows motion must show the pause (MID.FLOW.1), and once two
joint readings show the paused arm at rest, a later paused reading must read
bit 0x02 = 0 (STATE.MOVING, Ruling; lenient: 1 while the halted motion is
pending).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from conformance.spec.vocabulary import (
    OK,
    STATE_ALARM,
    STATE_MOVING,
    STATE_PAUSED,
    STATE_SERVO,
)
from conformance.verifier.model import PAUSE_ENDERS, Model, Obs
from conformance.verifier.values import state_text

RULES: tuple[str, ...] = (
    "MID.FLOW.1",
    "MID.FLOW.2",
    "MID.FLOW.3",
    "STATE.PAUSE",
    "STATE.MOVING",
)


@dataclass
class PauseWatch:
    """What later readings decide after a pause answered OK while a motion
    ran: MID.FLOW.1 (a moving arm reads paused), and the Ruling of
    STATE.MOVING (a paused arm that has come to rest reads 0)."""

    pause: Obs
    flow_judged: bool = False
    # The joint reading after the pause that later ones are compared with;
    # two that agree within the feedback noise, at least ``lag`` apart, show
    # that the arm has come to rest.
    anchor: tuple[Obs, list[float]] | None = None
    rest: tuple[Obs, Obs] | None = None
    rest_judged: bool = False


class FlowRules(Model):
    """Judge pause, resume and stop, and watch a pause."""

    def _on_flow(self, obs: Obs, code: int) -> None:
        if code != OK:
            return
        op = obs.op
        timing = self.timing
        if op == "pause":
            self._watch_pause(obs)
        elif op == "resume":
            if self._rest_after_stop is not None:
                self._resume_after_rest = obs
            self._expect(
                obs,
                ("MID.FLOW.2", "STATE.PAUSE"),
                STATE_PAUSED,
                0,
                timing.state_lag_s,
                ("pause",),
                True,
                "bit 0x10 = 0 after resume",
            )
        elif op == "stop":
            self._expect(
                obs,
                ("MID.FLOW.3", "STATE.PAUSE"),
                STATE_PAUSED,
                0,
                timing.state_lag_s,
                ("pause",),
                True,
                "bit 0x10 = 0 after stop",
            )
            self._expect(
                obs,
                ("MID.FLOW.3",),
                STATE_MOVING,
                0,
                timing.settle_s,
                ("move",),
                True,
                "bit 0x02 = 0 once the stopped arm is at rest",
            )

    def _judge_motion_after_stop(self, g: Obs, state: int) -> None:
        """stop discards every stored command (MID.FLOW.3), and a resume then
        has nothing to continue: once a reading after the stop showed the arm
        at rest, a later reading of motion after an OK resume, with no
        motion command or servoON since the stop, shows a command the stop
        kept. It rests on the moving bit (STATE.MOVING) being true."""
        lag = self.timing.state_lag_s
        stop_end = self._last_stop_end
        if (
            stop_end <= self._last_ok_move_end
            or self._latest.get("servo_on", -math.inf) > stop_end - lag
        ):
            self._rest_after_stop = self._resume_after_rest = None
            return
        if not state & STATE_MOVING:
            if self._rest_after_stop is None and g.t_start >= stop_end + lag:
                self._rest_after_stop = g
            return
        resume = self._resume_after_rest
        rest = self._rest_after_stop
        if resume is None or rest is None or g.t_start < resume.t_end:
            return
        self._rest_after_stop = self._resume_after_rest = None
        self._violate(
            "MID.FLOW.3",
            g,
            f"getState {g.t_start - resume.t_end:.3f} s after resume",
            "at rest: stop discarded every stored motion, so resume has none "
            "to continue",
            state_text(state),
            f"call #{rest.seq} read the stopped arm at rest, then call "
            f"#{resume.seq} resume answered OK; no motion command or servoON "
            "since the stop",
            rests_on=("STATE.MOVING",),
        )

    def _watch_pause(self, pause: Obs) -> None:
        """An OK pause: watched when a motion may have run at the time (a
        motion command or resume came after the last stop, servo or alarm
        operation), so that the arm was not already stopping."""
        last_move = self._latest.get("move", -math.inf)
        stopping = (
            last_move == -math.inf
            or self._latest.get("unpause", -math.inf) > last_move  # a stop
            or any(
                self._latest.get(c, -math.inf) >= last_move
                for c in ("servo_on", "servo_off", "clear")
            )
        )
        self._pause_watch = None if stopping else PauseWatch(pause)

    def _judge_pause(self, g: Obs, state: int) -> None:
        """What a reading decides after a watched pause (servo on, no alarm,
        at least ``lag`` after it, and nothing since the pause began that
        could end the pause or start a motion):

        - MID.FLOW.1: if the first such reading shows motion, it must show the
          pause too: only a command could have started that motion, so it was
          running when the pause came, and the pause was effective;
        - STATE.MOVING (Ruling): once two joint readings show the paused arm
          at rest, a paused reading ``lag`` later must read bit 0x02 = 0
          (lenient: 1 while the halted motion is pending)."""
        watch = self._pause_watch
        if watch is None:
            return
        pause = watch.pause
        lag = self.timing.state_lag_s
        if self._caused_since((*PAUSE_ENDERS, "move"), pause.t_start):
            self._pause_watch = None
            return
        if (
            g.t_start < pause.t_end + lag
            or not state & STATE_SERVO
            or state & STATE_ALARM
        ):
            return
        since = (
            f"call #{pause.seq} pause answered OK; no resume, stop, servo "
            "operation, clearAlarms or motion command since"
        )
        if not watch.flow_judged:
            # The first reading decides; one at rest and not paused does not
            # (the motion may have ended before the pause came).
            watch.flow_judged = True
            if state & STATE_PAUSED:
                self._pass("MID.FLOW.1")
            elif state & STATE_MOVING:
                self._violate(
                    "MID.FLOW.1",
                    g,
                    f"getState {g.t_start - pause.t_end:.3f} s after pause",
                    "bit 0x10 = 1 (a moving arm decelerates to rest, paused)",
                    state_text(state),
                    f"{since}: the motion was already running",
                )
        rest = watch.rest
        if (
            rest is not None
            and not watch.rest_judged
            and state & STATE_PAUSED
            and g.t_start >= rest[1].t_end + lag
        ):
            watch.rest_judged = True
            if state & STATE_MOVING:
                self._violate(
                    "STATE.MOVING",
                    g,
                    "getState of a paused arm that has come to rest",
                    "bit 0x02 = 0 (Ruling)",
                    state_text(state),
                    f"{since}; calls #{rest[0].seq} and #{rest[1].seq} read the "
                    f"same joints (within {self.feedback_noise:g}) "
                    f"{rest[1].t_start - rest[0].t_end:.3f} s apart",
                    lenient_ok=True,
                )
            else:
                self._pass("STATE.MOVING")

    def _note_paused_joints(self, obs: Obs, joints: list[float]) -> None:
        """A joint reading after a watched pause: two that agree within the
        feedback noise, at least ``lag`` apart, show the arm at rest."""
        watch = self._pause_watch
        if (
            watch is None
            or watch.rest is not None
            or obs.t_start < watch.pause.t_end
            or self._caused_since((*PAUSE_ENDERS, "move"), watch.pause.t_start)
        ):
            return
        anchor = watch.anchor
        if anchor is None or len(anchor[1]) != len(joints):
            watch.anchor = (obs, joints)
            return
        first, before = anchor
        if not all(
            abs(a - b) <= self.feedback_noise
            for a, b in zip(before, joints, strict=True)
        ):
            watch.anchor = (obs, joints)  # still moving: compare with this one
        elif obs.t_start - first.t_end >= self.timing.state_lag_s:
            watch.rest = (first, obs)
