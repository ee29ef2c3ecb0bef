"""State bits (spec 1.2): what each getState must read, given the traffic.

A getState is judged against what came before it: the alarm list read last
(STATE.ALARM), a rest nothing could have ended (STATE.MOVING; RET.2 when only
refused motions came since, MID.FLOW.3 when a stop discarded the rest), a
pause nothing could have ended (STATE.PAUSE), the bits the spec reserves
(STATE.RESERVED, a warning only). It also decides what earlier calls left
open: the expectations an accepted command set (:class:`Expectation`: the
servo bit after servoON/servoOFF, the pause bit after resume/stop, ...) and
the judgments that waited for it (:class:`Pending`: a refusal while moving
or paused). Then it records what it establishes: servo off, an alarm, a
pause, a rest.
"""

from __future__ import annotations

import math

from conformance.spec.vocabulary import (
    DEFINED_STATE_BITS,
    STATE_ALARM,
    STATE_MOVING,
    STATE_PAUSED,
    STATE_SERVO,
    code_name,
)
from conformance.verifier.model import PAUSE_ENDERS, Expectation, Model, Obs
from conformance.verifier.values import state_text

RULES: tuple[str, ...] = (
    "STATE.MOVING",
    "STATE.ALARM",
    "STATE.PAUSE",
    "STATE.RESERVED",
    "RET.2",
    "MID.FLOW.3",
    # decided here for the commands that set them (servo, flow, setters, motion)
    "STATE.SERVO",
    "COMMON.SERVO.1",
    "COMMON.SERVO.2",
    "MID.FLOW.1",
    "MID.FLOW.2",
    "COMMON.LIMIT.5",
)
# The first bit a maker may use for its own (spec 1.2: 0x20 and up).
_FIRST_VENDOR_BIT = DEFINED_STATE_BITS.bit_length()


class StateBitRules(Model):
    """Judge each getState; resolve what waited for one."""

    def _on_state(self, g: Obs) -> None:
        state: int = g.value
        lag = self.timing.state_lag_s
        vendor = state & ~DEFINED_STATE_BITS
        for bit in range(_FIRST_VENDOR_BIT, 32):
            mask = 1 << bit
            if vendor & mask and mask not in self._vendor_bits_seen:
                self._vendor_bits_seen.add(mask)
                self._violate(
                    "STATE.RESERVED",
                    g,
                    "getState",
                    "bits 0x01-0x10 only (others are the maker's extensions)",
                    f"vendor bit 0x{mask:x} set ({state_text(state)})",
                    warning_only=True,  # spec 1.2: a warning, never a failure
                )
        if not vendor:
            self._pass("STATE.RESERVED")
        self._resolve_expectations(g, state)
        self._resolve_pending(g, state)
        # STATE.ALARM against the latest alarm list.
        alarms = self._last_alarms
        if alarms is not None and alarms.t_end <= g.t_start:
            listed = bool(alarms.value)
            if listed and not self._caused_since(("clear",), alarms.t_start - lag):
                if state & STATE_ALARM:
                    self._pass("STATE.ALARM")
                else:
                    self._violate(
                        "STATE.ALARM",
                        g,
                        "getState after getActiveAlarm listed an alarm",
                        "bit 0x04 = 1 (no clearAlarms in between)",
                        state_text(state),
                        f"call #{alarms.seq} listed {len(alarms.value)} alarm(s)",
                    )
            elif not listed and not state & STATE_ALARM:
                self._pass("STATE.ALARM")
        # Motion started with no command that could start it.
        rest = self._rest
        if (
            state & STATE_MOVING
            and rest is not None
            and rest.t_end <= g.t_start
            and not self._caused_since(("move",), rest.t_start - lag)
        ):
            if self._latest.get("refused_move", -math.inf) > rest.t_start - lag:
                rule, why = "RET.2", "only refused motion commands were sent since"
            elif self._last_stop_end > self._last_ok_move_end:
                rule, why = "MID.FLOW.3", "a stop discarded the stored commands"
            else:
                rule, why = "STATE.MOVING", "no motion command was sent since"
            self._violate(
                rule,
                g,
                "getState after the arm read at rest",
                "still at rest (bit 0x02 = 0): nothing could start a motion",
                state_text(state),
                f"call #{rest.seq} read at rest; {why}",
            )
        elif (
            rest is not None
            and rest is not g
            and rest.t_end <= g.t_start
            and not self._caused_since(("move",), rest.t_start - lag)
        ):
            self._pass("STATE.MOVING")  # at rest, and nothing could move it
        # STATE.PAUSE: a pause read once lasts until something may end it.
        paused = self._paused
        if (
            self._held(paused, PAUSE_ENDERS, g)
            and state & STATE_SERVO
            and not state & STATE_ALARM
        ):
            if state & STATE_PAUSED:
                self._pass("STATE.PAUSE")
            else:
                self._violate(
                    "STATE.PAUSE",
                    g,
                    "getState of a paused arm",
                    "bit 0x10 = 1 until resume or stop",
                    state_text(state),
                    f"call #{paused.seq} read paused; no resume or stop since",  # type: ignore[union-attr]
                )
        self._judge_pause(g, state)
        self._judge_motion_after_stop(g, state)
        # What this reading establishes.
        self._last_state = g
        self._servo_off = None if state & STATE_SERVO else g
        self._alarm = g if state & STATE_ALARM else None
        if state & STATE_ALARM:
            self._alarm_seen = g
        self._no_alarm = None if state & STATE_ALARM else g
        self._paused = g if state & STATE_PAUSED else None
        if state & STATE_MOVING:
            self._rest = None
            self._rest_reading = None
        elif self._rest is None or self._caused_since(
            ("move", "servo_off"), self._rest.t_start - lag
        ):
            self._rest = g
            self._rest_reading = None

    def _resolve_expectations(self, g: Obs, state: int) -> None:
        kept = []
        for e in self._expectations:
            if g.t_start < e.source.t_end:
                kept.append(e)
                continue
            if self._caused_since(e.cancel, e.source.t_start):
                continue
            servo_checked = e.needs_servo_and_no_alarm and bool(e.mask & STATE_SERVO)
            if servo_checked and not state & STATE_SERVO:
                if self._servo_on_missed(e, g, state):
                    kept.append(e)
                continue
            conditions_hold = not e.needs_servo_and_no_alarm or (
                state & STATE_SERVO
                and not state & STATE_ALARM
                and not self._caused_since(("servo_on", "clear"), e.source.t_end)
            )
            if (state & e.mask) == e.want:
                if conditions_hold:
                    for rule in e.rules:
                        self._pass(rule)
                continue
            if g.t_start < e.source.t_end + e.after_s:
                kept.append(e)  # the bit may still be on its way
                continue
            if conditions_hold:
                # An expectation of several rules is the command's and the
                # bit's: either one broken explains the reading.
                for rule in e.rules:
                    self._violate(
                        rule,
                        g,
                        f"getState {g.t_start - e.source.t_end:.3f} s after "
                        f"{e.source.op}",
                        e.expected,
                        state_text(state),
                        f"call #{e.source.seq} {e.source.op} answered OK",
                        rests_on=tuple(r for r in e.rules if r != rule),
                    )
        self._expectations = kept

    def _servo_on_missed(self, e: Expectation, g: Obs, state: int) -> bool:
        """servoON's expectation on a reading with the servo off; True to keep
        it. The expectation checks the servo bit itself, so it needs only that
        no alarm came (an alarm alone may turn the servo off). The servo bit
        may show an alarm's effect before the alarm bit does, but an alarm
        lasts until clearAlarms: a servo-off reading with no alarm decides
        once a reading at least ``lag`` after it still shows no alarm."""
        lag = self.timing.state_lag_s
        decided_from = e.source.t_end + e.after_s
        if state & STATE_ALARM or self._caused_since(
            ("servo_on", "clear"), e.source.t_end
        ):
            return g.t_start < decided_from  # an alarm may explain it
        if g.t_start < decided_from - lag:
            return True  # the bit may still be on its way
        first = e.miss
        if first is None:
            e.miss = g
            return True
        if g.t_start < max(decided_from, first.t_end + lag):
            return True
        for rule in e.rules:
            self._violate(
                rule,
                g,
                f"getState {g.t_start - e.source.t_end:.3f} s after {e.source.op}",
                e.expected,
                state_text(state),
                f"call #{e.source.seq} {e.source.op} answered OK; call #{first.seq}, "
                f"{g.t_start - first.t_end:.3f} s before, read the servo off too, "
                "and no alarm came in between (none read, no clearAlarms)",
            )
        return False

    def _resolve_pending(self, g: Obs, state: int) -> None:
        kept = []
        lag = self.timing.state_lag_s
        for p in self._pending:
            if g.t_start < p.call.t_end:
                kept.append(p)
                continue
            if p.kind == "limit_while_moving":
                moving = (
                    state & STATE_MOVING
                    and not state & STATE_PAUSED
                    and not self._caused_since(("move",), p.call.t_start - lag)
                )
                if moving:
                    self._judge_refusal(
                        "COMMON.LIMIT.5",
                        p.call,
                        p.code,
                        p.args_invalid,
                        "setSoftLimitJoint while moving",
                        f"moving throughout: call #{g.seq} read {state_text(state)} "
                        "with no motion command since",
                    )
            elif p.kind == "refused_while_paused":
                paused_on = (
                    state & STATE_PAUSED
                    and state & STATE_SERVO
                    and not state & STATE_ALARM
                    and not self._caused_since(PAUSE_ENDERS, p.call.t_start - lag)
                )
                if paused_on:
                    self._violate(
                        "MID.FLOW.1",
                        p.call,
                        f"{p.call.op} while paused",
                        "OK (queued until resume)",
                        code_name(p.code),
                        f"paused, servo on and no alarm throughout: call #{g.seq} "
                        f"read {state_text(state)}",
                    )
        self._pending = kept
