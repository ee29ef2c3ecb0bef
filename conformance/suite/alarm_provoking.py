"""Driving the arm into an alarm, for the cases that need one: a Cartesian
soft-limit alarm, provoked by an arc or by a joint move whose path leaves a
small box (:meth:`AlarmProvoker.provoke`). :meth:`ArmState.provoke_alarm
<conformance.suite.arm_state.ArmState.provoke_alarm>` is its way in; what
worked once on an arm is what it tries again.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from conformance.link.client import Reply
from conformance.spec.tolerances import (
    ALARM_ARC_RADIUS_M,
    ALARM_BOX_MARGIN_M,
    ALARM_JOINT_STEP_RAD,
)
from conformance.spec.vocabulary import OK, STATE_ALARM, STATE_MOVING
from conformance.suite.arm_errors import ArmStateError
from conformance.suite.checks import describe_reply
from conformance.suite.preconditions import SPEED_CARTESIAN

if TYPE_CHECKING:
    from conformance.suite.arm_state import ArmState


@dataclass
class AlarmAttempt:
    """What happened when the suite tried to provoke an alarm."""

    outcome: str  # "alarm", "refused", "no_alarm", "impossible"
    detail: str
    reply: Reply | None = None
    alarms: list = field(default_factory=list)


class AlarmProvoker:
    """Provokes alarms on one arm; finds once per run how it can be done."""

    def __init__(self, arm: ArmState) -> None:
        self.arm = arm
        # How this arm lets the suite provoke an alarm: "arc", "ptp" (then
        # _axis), or the attempt that showed that nothing does.
        self._way: str | AlarmAttempt | None = None
        self._axis: tuple | None = None

    def provoke(self) -> AlarmAttempt:
        """Drive the arm into a Cartesian soft-limit alarm, if it allows it.

        Two ways, the first that the arm takes: an arc whose three points lie
        inside a small box but whose crest does not (see :meth:`_alarm_arc`),
        then a joint move whose Cartesian path bulges out of the box around
        its end points (:meth:`_alarm_ptp`). The arm must stop with alarm
        0x00000005 or refuse the motion (MID.MOVE.6); only a stop gives the
        alarm a case needs. The arc needs the Cartesian speed ratio set: where
        setSpeedCartesian cannot set it, only the joint move is tried.
        """
        m = self.arm.middle
        if m is None:
            return AlarmAttempt(
                "impossible", "a Common-only target: no Middle object to move"
            )
        cartesian = self.arm.establish(frozenset({SPEED_CARTESIAN}))
        attempt = AlarmAttempt(
            "impossible",
            cartesian[SPEED_CARTESIAN].message if cartesian else "no arc tried",
        )
        # What worked once works again: the search is made once per run.
        if self._way != "ptp" and not cartesian:
            attempt = self._alarm_arc()
            if attempt.outcome in ("alarm", "no_alarm") or self._way == "arc":
                self._way = "arc"
                return attempt
            self.arm.restore_settings()
        if isinstance(self._way, AlarmAttempt):
            return self._way  # nothing works on this arm: said once
        fallback = self._alarm_ptp()
        if fallback.outcome == "impossible":
            fallback.detail = f"{attempt.detail}; {fallback.detail}"
            self._way = fallback
        else:
            self._way = "ptp"
        return fallback

    def _position(self) -> tuple[list[float], object] | None:
        reply = self.arm._get(self.arm.middle, "getFeedbackPosCartesian")
        if reply.code != OK:
            return None
        pose = reply.outs[0]
        return [float(pose.carPos[i][3]) for i in range(3)], pose

    def _set_box(self, points: list[list[float]]) -> Reply:
        box = [
            (
                min(p[i] for p in points) - ALARM_BOX_MARGIN_M,
                max(p[i] for p in points) + ALARM_BOX_MARGIN_M,
            )
            for i in range(3)
        ]
        return self.arm._get(
            self.arm.middle,
            "setSoftLimitCartesian",
            *(self.arm.jara.LimitValue(upper=hi, lower=lo) for lo, hi in box),
        )

    def _await_alarm(self, move: Reply, what: str) -> AlarmAttempt:
        # Until the arm is at rest (stopped at the box, or at the end of a
        # motion that never left it), by the bit and the joints both.
        try:
            state: int | None = self.arm.wait_at_rest(commanded=True)
        except ArmStateError as exc:
            if exc.link_broken:
                raise
            state = None
        alarms = self.arm._active_alarms()
        if state is not None and state & STATE_ALARM or alarms:
            return AlarmAttempt("alarm", f"{what} left the Cartesian box", move, alarms)
        return AlarmAttempt(
            "no_alarm",
            f"{what} that leaves the Cartesian soft-limit box ran without an alarm",
            move,
        )

    def _alarm_arc(self) -> AlarmAttempt:
        """An arc in the robot's XY plane from the current pose.

        Start at -60 deg on a circle, via +60 deg, target +120 deg: the crest
        (+90 deg) is past the three points by radius * (1 - sin 60 deg).
        """
        found = self._position()
        if found is None:
            return AlarmAttempt("impossible", "no Cartesian feedback")
        p0, pose = found
        start = [[float(x) for x in row] for row in pose.carPos]
        radius = ALARM_ARC_RADIUS_M
        centre = [
            p0[0] - radius * math.cos(math.radians(-60)),
            p0[1] - radius * math.sin(math.radians(-60)),
            p0[2],
        ]

        def point(deg: float) -> list[float]:
            return [
                centre[0] + radius * math.cos(math.radians(deg)),
                centre[1] + radius * math.sin(math.radians(deg)),
                centre[2],
            ]

        via, target = point(60), point(120)

        def with_position(p: list[float]):
            mat = [row[:3] + [p[i]] for i, row in enumerate(start)]
            return self.arm.jara.CarPosWithElbow(
                carPos=mat, elbow=float(pose.elbow), structFlag=int(pose.structFlag)
            )

        box = self._set_box([p0, via, target])
        if box.code != OK:
            return AlarmAttempt(
                "refused", f"setSoftLimitCartesian answered {describe_reply(box)}"
            )
        move = self.arm._get(
            self.arm.middle,
            "moveCircularCartesianAbs",
            with_position(via),
            with_position(target),
        )
        if move.code != OK:
            return AlarmAttempt(
                "refused",
                f"moveCircularCartesianAbs answered {describe_reply(move)}",
                move,
            )
        return self._await_alarm(move, "an arc")

    def _alarm_ptp(self) -> AlarmAttempt:
        """A joint move whose Cartesian path leaves the box of its end points.

        For each axis in turn, the arm is moved to ``start - d`` and sampled on
        its way to ``start + d``; the first axis whose path bulges out of the
        end points' box by more than the margins is used: the box is set around
        the end points and the same move is sent again.
        """
        assert self.arm.baseline is not None
        start = list(self.arm.baseline.start_joint[: self.arm.axis_num])
        box = self.arm.joint_box()
        if self._axis is not None:
            return self._alarm_ptp_known(*self._axis)
        for axis in range(self.arm.axis_num):
            lo, hi = box[axis]
            d = min(
                ALARM_JOINT_STEP_RAD,
                0.45 * (start[axis] - lo),
                0.45 * (hi - start[axis]),
            )
            if d <= 0:
                continue
            q_a, q_b = list(start), list(start)
            q_a[axis] -= d
            q_b[axis] += d
            self.arm.go_to(q_a)
            found_a = self._position()
            if found_a is None:
                return AlarmAttempt("impossible", "no Cartesian feedback")
            self.arm._must(self.arm.middle, "movePTPJointAbs", q_b)
            path = []
            limit = time.monotonic() + self.arm.timing.settle_s
            while time.monotonic() < limit:
                here = self._position()
                if here is not None:
                    path.append(here[0])
                if not self.arm.state() & STATE_MOVING:
                    break
                time.sleep(self.arm.timing.poll_interval_s)
            found_b = self._position()
            if found_b is None or not path:
                continue
            ends = [found_a[0], found_b[0]]
            bulge = max(
                max(
                    min(p[i] for p in ends) - q[i],
                    q[i] - max(p[i] for p in ends),
                )
                for q in path
                for i in range(3)
            )
            if bulge < 3 * ALARM_BOX_MARGIN_M:
                continue
            self._axis = (axis, q_a, q_b, ends)
            return self._alarm_ptp_known(*self._axis)
        return AlarmAttempt(
            "impossible",
            "no joint move of the arm bulges out of the box of its end points "
            "(its Cartesian paths are straight)",
        )

    def _alarm_ptp_known(self, axis: int, q_a, q_b, ends) -> AlarmAttempt:
        """The joint move found by :meth:`_alarm_ptp`, into its small box."""
        self.arm.go_to(q_a)
        reply = self._set_box(ends)
        if reply.code != OK:
            return AlarmAttempt(
                "refused", f"setSoftLimitCartesian answered {describe_reply(reply)}"
            )
        move = self.arm._get(self.arm.middle, "movePTPJointAbs", q_b)
        if move.code != OK:
            return AlarmAttempt(
                "refused", f"movePTPJointAbs answered {describe_reply(move)}", move
            )
        return self._await_alarm(move, f"a joint move of J{axis + 1}")
