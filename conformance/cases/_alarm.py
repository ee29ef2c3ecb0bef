"""Bringing the arm into an alarm, for the cases of several sections whose
rules need one (COMMON.ALARM.*, MID.MOVE.2, ...).

The alarm itself is provoked by ``conformance.suite.arm_state``; this decides
whether the suite provokes it or a person is asked to, and stops the case as
``not_applicable`` when neither can.
"""

from __future__ import annotations

from conformance.suite import console


def need_alarm(arm, judge, rule_id: str, session_) -> None:
    """Bring the arm into an alarm, or stop the case as not applicable, saying why.

    The suite provokes a Cartesian soft-limit alarm itself; where the profile
    says a person must act, or the arm allows no such alarm, the operator is
    asked to press the emergency stop (only with --operator).
    """
    operator = session_.options.operator
    if session_.profile.needs_operator(rule_id):
        if not operator:
            judge.not_applicable(
                rule_id, "the profile says an operator must act: run with --operator"
            )
        attempt = arm.operator_alarm(console.ask)
    else:
        attempt = arm.provoke_alarm()
        if attempt.outcome != "alarm" and operator:
            attempt = arm.operator_alarm(console.ask)
    if attempt.outcome != "alarm":
        judge.not_applicable(
            rule_id,
            f"no alarm could be brought about ({attempt.outcome}: {attempt.detail})"
            + ("" if operator else "; with --operator a person may press an e-stop"),
        )
