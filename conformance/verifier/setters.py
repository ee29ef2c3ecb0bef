"""Setters: the code each set must answer, before its value is noted.

setSoftLimitJoint: VALUE_ERR for invalid ranges (COMMON.LIMIT.3), STATUS_ERR
during an alarm or while the arm moves (COMMON.LIMIT.5: "while moving" waits
for the next getState). setSpeed*: VALUE_ERR above 100 %, OK for 0 (MID.SPEED.1,
Ruling; lenient VALUE_ERR). The other setters: VALUE_ERR for an invalid
argument, by the rule of each setting. Then a setBaseOffset goes to the frame
family, and every set of a setting to the read-back (:mod:`.readback`).
"""

from __future__ import annotations

from conformance.spec.vocabulary import OK, SPEED_RATIO_SETTERS, VALUE_ERR, code_name
from conformance.verifier.model import SETTINGS, Model, Obs, Pending

# The rule an invalid argument of each other setter is judged by.
_INVALID_RULES: dict[str, str] = {
    "setMaxSpeedJoint": "MID.SPEED.3",
    "setMaxSpeedCartesian": "MID.SPEED.4",
    "setMinAccelTimeJoint": "MID.ACCEL.1",
    "setMinAccelTimeCartesian": "MID.ACCEL.1",
    "setAccelTimeJoint": "MID.ACCEL.2",
    "setAccelTimeCartesian": "MID.ACCEL.2",
    "setSoftLimitCartesian": "MID.LIMIT.1",
    "setBaseOffset": "MID.FRAME.1",
    "setHome": "MID.HOME.2",
}
RULES: tuple[str, ...] = (
    "COMMON.LIMIT.3",
    "COMMON.LIMIT.5",
    "MID.SPEED.1",
    *dict.fromkeys(_INVALID_RULES.values()),
)


class SetterRules(Model):
    """Judge the reply to each setter."""

    def _on_setter(self, obs: Obs, code: int, args: list, invalid: str) -> None:
        op = obs.op
        first = args[0] if args else None
        if op == "setSoftLimitJoint":
            if invalid:
                self._judge_invalid("COMMON.LIMIT.3", obs, code, invalid)
            if self._held(self._alarm, ("clear",), obs):
                self._judge_refusal(
                    "COMMON.LIMIT.5",
                    obs,
                    code,
                    bool(invalid),
                    "setSoftLimitJoint during an alarm",
                    f"call #{self._alarm.seq} read an alarm",  # type: ignore[union-attr]
                )
            else:
                self._pending.append(
                    Pending(obs, "limit_while_moving", code, bool(invalid))
                )
        elif op in SPEED_RATIO_SETTERS:
            if invalid:
                self._judge_invalid("MID.SPEED.1", obs, code, invalid)
            elif first == 0:
                if code == OK:
                    self._pass("MID.SPEED.1")
                elif code == VALUE_ERR:
                    self._violate(
                        "MID.SPEED.1",
                        obs,
                        f"{op}(0)",
                        "OK (Ruling: 0 is accepted)",
                        code_name(code),
                        lenient_ok=True,
                    )
        elif invalid:
            rule = _INVALID_RULES.get(op)
            if rule:
                self._judge_invalid(rule, obs, code, invalid)
        if op == "setBaseOffset":
            self._note_base_offset_set(obs, code, first, invalid)
        if op in SETTINGS:
            self._note_set(obs, code, args)
