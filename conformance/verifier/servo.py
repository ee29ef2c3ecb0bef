"""Servo commands: what servoON and servoOFF must do, and refuse.

An OK servoOFF must show bit 0x01 = 0 once every axis is off (COMMON.SERVO.1,
STATE.SERVO), an OK servoON bit 0x01 = 1 unless an alarm came
(COMMON.SERVO.2, STATE.SERVO): each sets an :class:`~.model.Expectation`
that the state-bit family decides on a later getState. During an alarm
servoON must be refused with STATUS_ERR (COMMON.ALARM.3).
"""

from __future__ import annotations

from conformance.spec.vocabulary import OK, STATE_SERVO
from conformance.verifier.model import Model, Obs

RULES: tuple[str, ...] = (
    "COMMON.SERVO.1",
    "COMMON.SERVO.2",
    "STATE.SERVO",
    "COMMON.ALARM.3",
)


class ServoRules(Model):
    """Judge each servoON and servoOFF, or expect what it must do."""

    def _on_servo(self, obs: Obs, code: int) -> None:
        op = obs.op
        timing = self.timing
        if op == "servoON" and self._held(self._alarm, ("clear",), obs):
            self._judge_refusal(
                "COMMON.ALARM.3",
                obs,
                code,
                False,
                "servoON during an alarm",
                f"call #{self._alarm.seq} read an alarm",  # type: ignore[union-attr]
            )
            return
        if code != OK:
            return
        if op == "servoOFF":
            self._servo_off_ok = obs
            self._expect(
                obs,
                ("COMMON.SERVO.1", "STATE.SERVO"),
                STATE_SERVO,
                0,
                timing.settle_s,
                ("servo_on",),
                False,
                "bit 0x01 = 0 once every axis is off",
            )
        elif op == "servoON":
            self._servo_on_ok = obs
            self._expect(
                obs,
                ("COMMON.SERVO.2", "STATE.SERVO"),
                STATE_SERVO,
                STATE_SERVO,
                timing.settle_s,
                ("servo_off",),
                True,
                "bit 0x01 = 1 once every axis is on (no alarm came)",
            )
