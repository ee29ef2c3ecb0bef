"""How the causes of blocked rules read, for the terminal and report.html.

A rule is ``error`` and ``blocked_by`` a cause when something it rests on
could not be had (conformance/suite/preconditions.py): one broken operation
blocks many rules. The reports list the causes first, each once with the
rules it blocked, as the first things to fix; a blocked case's own message is
then not repeated among the failures.
"""

from __future__ import annotations

from conformance.suite.preconditions import PRECONDITIONS
from conformance.suite.results import Cause, RuleResult, causes_of

# A cause's line names this many of the rules it blocked, then "+N".
RULES_SHOWN = 6


def cause_lines(table: list[RuleResult]) -> list[str]:
    """The terminal's block of causes (empty when nothing was blocked)."""
    causes = causes_of(table)
    if not causes:
        return []
    blocked = sum(len(c.rules) for c in causes)
    head = (
        f"blocked: {blocked} rule{'s' if blocked != 1 else ''} could not be "
        f"judged, {_by(len(causes))} (fix these first):"
    )
    lines = [head]
    for cause in causes:
        n = len(cause.rules)
        lines.append(f"  {n} rule{'s' if n != 1 else ''} blocked by: {cause.cause}")
        if cause.preconditions:
            lines.append(f"    so: {'; '.join(unmet(cause))}")
        lines.append(f"    rules: {shown_rules(cause.rules)}")
    return lines


def _by(n: int) -> str:
    return "by one cause" if n == 1 else f"by {n} causes"


def unmet(cause: Cause) -> list[str]:
    """What the cause left unestablished, in words."""
    return [PRECONDITIONS.get(p, p) for p in cause.preconditions]


def shown_rules(rule_ids: list[str]) -> str:
    shown = ", ".join(rule_ids[:RULES_SHOWN])
    more = len(rule_ids) - RULES_SHOWN
    return f"{shown} +{more}" if more > 0 else shown


def only_blocked(result: RuleResult) -> bool:
    """Whether every failing case of a rule was blocked (its cause is listed
    in the block of causes; its cases' messages need not be repeated)."""
    failing = [c for c in result.cases if c.verdict.value in ("fail", "error")]
    return bool(failing) and all(c.blocked_by is not None for c in failing)
