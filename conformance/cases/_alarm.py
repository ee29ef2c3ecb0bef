"""Bringing the arm into an alarm, for the cases of several sections whose
rules need one (COMMON.ALARM.*, MID.MOVE.2, ...).

The alarm itself is provoked by ``conformance.suite.arm_state``; this decides
whether the suite provokes it or the emergency stop is pressed, and stops the
case as ``skipped`` ("needs --operator") when the profile says a person must
act, or the suite cannot bring an alarm about, and the run has no operator;
with one, a stop that brings no alarm blocks the case (``error``).
"""

from __future__ import annotations

from conformance.suite.results import OPERATOR, OptInMissing


def need_alarm(arm, judge, rule_id: str, session_) -> None:
    """Bring the arm into an alarm, or stop the case, saying why.

    The suite provokes a Cartesian soft-limit alarm itself; where the profile
    says a person must act, or the arm allows no such alarm, the emergency
    stop is pressed instead (``arm.emergency_stop``: the person at the arm
    with --operator, or the bundled reference's simulated stop).
    """
    operator = arm.emergency_stop is not None
    if session_.profile.needs_operator(rule_id):
        if not operator:
            raise OptInMissing(
                rule_id,
                OPERATOR,
                "the profile says a person must press the emergency stop for it",
            )
        attempt = arm.press_emergency_stop()
    else:
        attempt = arm.provoke_alarm()
        if attempt.outcome != "alarm" and operator:
            attempt = arm.press_emergency_stop()
    if attempt.outcome != "alarm":
        no_alarm(judge, rule_id, attempt, operator)


def no_alarm(judge, rule_id: str, attempt, operator: bool) -> None:
    """Stop a case whose alarm could not be brought about. The rule applies
    all the same: without an operator the case is left out for want of one
    (``skipped``, ``needs --operator``: a person may press the emergency
    stop); with one, it is blocked by what the attempt met."""
    what = f"no alarm could be brought about ({attempt.outcome}: {attempt.detail})"
    if not operator:
        raise OptInMissing(
            rule_id, OPERATOR, f"{what}; a person may press the emergency stop"
        )
    judge.blocked(rule_id, "", what)
