"""Alarms (spec 1.3): what getActiveAlarm lists, and getters during an alarm.

COMMON.ALARM.2: every alarm listed has a code of spec 1.3 (0x1-0x5, or a
maker's from 0x400) and a type of the IDL's AlarmType, and the list agrees
with the alarm bit a getState read before it (no clearAlarms in between).
COMMON.ALARM.3: during an alarm the getters that answer OK without one still
answer OK (the motion and servo families judge the commands an alarm
refuses).
"""

from __future__ import annotations

from conformance.spec.vocabulary import (
    ALARM_TYPES,
    DEFINED_ALARM_CODES,
    FIRST_VENDOR_ALARM_CODE,
    NOT_IMPLEMENTED,
    OK,
    STATE_ALARM,
    VENDOR_CODE_MAX,
    code_name,
)
from conformance.verifier.model import Model, Obs
from conformance.verifier.values import state_text

RULES: tuple[str, ...] = ("COMMON.ALARM.2", "COMMON.ALARM.3")
_TYPES_TEXT = ", ".join(ALARM_TYPES[:-1]) + f" or {ALARM_TYPES[-1]}"


class AlarmRules(Model):
    """Judge each getActiveAlarm, and each other getter while an alarm holds."""

    def _on_alarms(self, obs: Obs, alarms: list) -> None:
        problems = []
        for alarm in alarms:
            code = alarm.get("code") if isinstance(alarm, dict) else None
            kind = alarm.get("type") if isinstance(alarm, dict) else None
            if not isinstance(code, int) or not (
                code in DEFINED_ALARM_CODES or code >= FIRST_VENDOR_ALARM_CODE
            ):
                problems.append(f"code {code!r} (reserved for the system)")
            if kind not in ALARM_TYPES:
                problems.append(f"type {kind!r}")
        if problems:
            self._violate(
                "COMMON.ALARM.2",
                obs,
                "getActiveAlarm",
                "codes of spec 1.3 (0x1-0x5, or maker codes from 0x400), type "
                + _TYPES_TEXT,
                "; ".join(problems),
            )
        g = self._last_state
        lag = self.timing.state_lag_s
        if g is not None and g.t_end <= obs.t_start:
            if g.value & STATE_ALARM and not self._caused_since(
                ("clear",), g.t_start - lag
            ):
                if alarms:
                    self._pass("COMMON.ALARM.2")
                else:
                    self._violate(
                        "COMMON.ALARM.2",
                        obs,
                        "getActiveAlarm after getState showed an alarm",
                        "at least one alarm (no clearAlarms in between)",
                        "an empty list",
                        f"call #{g.seq} read {state_text(g.value)}",
                    )
            elif not g.value & STATE_ALARM and not alarms and not problems:
                self._pass("COMMON.ALARM.2")
        self._last_alarms = Obs(obs.seq, obs.op, obs.t_start, obs.t_end, alarms)
        if alarms:
            self._alarm = self._last_alarms
            self._alarm_seen = self._last_alarms
            self._no_alarm = None
        else:
            self._alarm = None
            self._no_alarm = self._last_alarms

    def _judge_getter_in_alarm(self, obs: Obs, code: int) -> None:
        """A getter (but getState and getActiveAlarm), judged for
        COMMON.ALARM.3 where an alarm held, as the suite judges it: a getter
        that answers OK without an alarm must go on doing so during one. A
        non-OK answer of a getter not yet seen answering OK without an alarm
        waits until it is (a getter that never does is no evidence here)."""
        op = obs.op
        in_alarm = self._held(self._alarm, ("clear",), obs)
        if code == OK:
            if not in_alarm and op not in self._ok_without_alarm:
                self._ok_without_alarm.add(op)
                for args in self._failed_in_alarm.pop(op, ()):
                    self._violate(*args)
            return
        if in_alarm and code != NOT_IMPLEMENTED and code > VENDOR_CODE_MAX:
            args = (
                "COMMON.ALARM.3",
                obs,
                f"{op} during an alarm",
                "getters still answer OK (as this one does without an alarm)",
                code_name(code),
                f"alarm read by call #{self._alarm.seq}",  # type: ignore[union-attr]
            )
            if op in self._ok_without_alarm:
                self._violate(*args)
            else:
                self._failed_in_alarm.setdefault(op, []).append(args)
