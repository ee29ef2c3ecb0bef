"""Motion commands: the code each must answer in the state the traffic shows.

With the servo off, NOT_SV_ON_ERR (MID.MOVE.1, COMMON.SERVO.3; STATUS_ERR
passes while an alarm may be active); during an alarm, STATUS_ERR (MID.MOVE.2,
COMMON.ALARM.3); while paused, OK, queued until resume (MID.FLOW.1: a
STATUS_ERR waits for the next getState to show the pause still held). Then,
whatever the state: NOT_IMPLEMENTED for a gripper command of an arm without
a gripper, VALUE_ERR for an invalid target (MID.GRIP.1, MID.PTP.J.1,
MID.PTP.J.3), NG for a motion the axis count rules out (MID.AXES.1). An OK
gripper command goes to the gripper family.
"""

from __future__ import annotations

from conformance.spec.vocabulary import (
    CARTESIAN_MOTION_OPERATIONS,
    CIRCULAR_MOTION_OPERATIONS,
    FULL_MOTION_QUEUE_ERR,
    GRIPPER_OPERATIONS,
    JOINT_MOTION_OPERATIONS,
    NG,
    NG_BELOW_FOUR_AXES,
    NOT_IMPLEMENTED,
    NOT_SV_ON_ERR,
    OK,
    STATUS_ERR,
    VALUE_ERR,
    VENDOR_CODE_MAX,
    code_name,
)
from conformance.verifier.model import PAUSE_ENDERS, Model, Obs, Pending
from conformance.verifier.values import as_numbers

RULES: tuple[str, ...] = (
    "MID.MOVE.1",
    "COMMON.SERVO.3",
    "MID.MOVE.2",
    "COMMON.ALARM.3",
    "MID.FLOW.1",
    "MID.GRIP.1",
    "MID.PTP.J.1",
    "MID.PTP.J.3",
    "MID.AXES.1",
)


class MotionRules(Model):
    """Judge the reply to each motion command."""

    def _on_motion(self, obs: Obs, code: int, args: list, invalid: str) -> None:
        op = obs.op
        axes = self._axes
        info = self.manip_info
        axis_rule = axes is not None and (
            (op in NG_BELOW_FOUR_AXES and axes <= 3)
            or (op in CIRCULAR_MOTION_OPERATIONS and axes == 1)
        )
        maybe_value_err = (
            bool(invalid) or op in CARTESIAN_MOTION_OPERATIONS or op == "goHome"
        )
        # Reasons that may apply whatever the state (spec 1.1: any passes).
        extra = {FULL_MOTION_QUEUE_ERR}
        if maybe_value_err:
            extra.add(VALUE_ERR)
        if axis_rule:
            extra.add(NG)
        if code == OK:
            target = as_numbers(args[0]) if op == "movePTPJointAbs" and args else None
            self._last_motion = (obs, None if invalid else target)
        if code == NOT_IMPLEMENTED or code <= VENDOR_CODE_MAX:
            self.not_judged += 1
        elif self._servo_off_held(obs):
            # STATUS_ERR is the code of an alarm (which may also have turned
            # the servo off): it passes unless a reading showed no alarm and
            # nothing that could raise one (a motion) came since.
            alarm_excluded = self._held(self._no_alarm, ("move",), obs)
            allowed = {NOT_SV_ON_ERR, *extra}
            if not alarm_excluded:
                allowed.add(STATUS_ERR)
            rules = ("MID.MOVE.1", "COMMON.SERVO.3")
            evidence = f"call #{self._servo_off.seq} read the servo off"  # type: ignore[union-attr]
            if not self._held(self._servo_off, ("servo_on",), obs):
                evidence += (
                    f" after call #{self._servo_off_ok.seq} servoOFF answered OK"  # type: ignore[union-attr]
                    " (no servoON since)"
                )
            if code == STATUS_ERR and alarm_excluded:
                evidence += f"; call #{self._no_alarm.seq} read no alarm"  # type: ignore[union-attr]
            if code in allowed:
                for rule in rules:
                    self._pass(rule)
            elif code in (OK, NG, STATUS_ERR):
                for rule in rules:
                    self._violate(
                        rule,
                        obs,
                        f"{op} with the servo off",
                        "NOT_SV_ON_ERR",
                        code_name(code),
                        evidence,
                    )
        elif self._held(self._alarm, ("clear",), obs):
            evidence = f"call #{self._alarm.seq} read an alarm"  # type: ignore[union-attr]
            for rule in ("MID.MOVE.2", "COMMON.ALARM.3"):
                self._judge_refusal(
                    rule,
                    obs,
                    code,
                    maybe_value_err,
                    f"{op} during an alarm",
                    evidence,
                    extra={NOT_SV_ON_ERR, *extra},
                )
        elif self._held(self._paused, PAUSE_ENDERS, obs):
            if code == OK:
                self._pass("MID.FLOW.1")
            elif code == STATUS_ERR:
                self._pending.append(
                    Pending(obs, "refused_while_paused", code, bool(invalid))
                )
        # Argument rules, whatever the state.
        if op in GRIPPER_OPERATIONS and info is not None and not info["isGripper"]:
            if code == OK:
                self._violate(
                    "MID.GRIP.1",
                    obs,
                    f"{op} on an arm without a gripper",
                    "NOT_IMPLEMENTED",
                    code_name(code),
                )
            elif code == NOT_IMPLEMENTED:
                self._pass("MID.GRIP.1")
        elif op == "moveGripper" and invalid:
            self._judge_invalid("MID.GRIP.1", obs, code, invalid)
        elif op in GRIPPER_OPERATIONS and code == OK and info is not None:
            self._note_gripper_command(obs, args)
        if op in JOINT_MOTION_OPERATIONS and invalid:
            rule = "MID.PTP.J.1" if op == "movePTPJointAbs" else "MID.PTP.J.3"
            self._judge_invalid(rule, obs, code, invalid)
        if axis_rule:
            if code == NG:
                self._pass("MID.AXES.1")
            elif code == OK:
                self._violate(
                    "MID.AXES.1",
                    obs,
                    f"{op} on a {axes}-axis arm",
                    "NG (this arm cannot do that kind of motion)",
                    code_name(code),
                )
