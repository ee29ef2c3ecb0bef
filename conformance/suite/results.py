"""Turn the cases' results into one verdict per rule of the catalogue.

Every rule of the spec gets exactly one verdict: the worst of its cases; or
``skipped`` when it was deselected or no case exists for it yet; or
``not_applicable`` when the target lacks what the rule is about (no Middle
object given); or ``error`` when its cases could not run because the run was
aborted.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from conformance.spec.rules import base_rule_id
from conformance.spec.verdicts import Summary, Verdict, summarise, worst
from conformance.suite.session import Session

NO_CASE_YET = "no case yet"
DESELECTED = "deselected"


@dataclass
class CaseVerdict:
    case_id: str
    verdict: Verdict
    message: str
    duration_s: float
    operations: list[str]
    notes: list[str] = field(default_factory=list)  # what the case reported


@dataclass
class RuleResult:
    rule_id: str
    verdict: Verdict
    cases: list[CaseVerdict] = field(default_factory=list)
    reason: str = ""


def rule_results(session: Session) -> list[RuleResult]:
    by_rule: dict[str, list[CaseVerdict]] = {}
    for result in session.results:
        for rule_id, (verdict, message) in result.outcomes.items():
            base = base_rule_id(rule_id)
            by_rule.setdefault(base, []).append(
                CaseVerdict(
                    result.case_id,
                    verdict,
                    message,
                    round(result.duration_s, 4),
                    list(result.operations),
                    [n for n in result.notes if n.startswith(f"{rule_id}:")],
                )
            )
    has_middle = session.options.middle_ref is not None
    table: list[RuleResult] = []
    for rule in session.catalogue.rules:
        cases = by_rule.get(rule.id, [])
        if rule.id not in session.selected_rules:
            table.append(RuleResult(rule.id, Verdict.SKIPPED, cases, DESELECTED))
        elif rule.id not in session.rules_with_cases:
            table.append(RuleResult(rule.id, Verdict.SKIPPED, cases, NO_CASE_YET))
        elif not has_middle and "middle" in rule.needs and not cases:
            table.append(
                RuleResult(
                    rule.id,
                    Verdict.NOT_APPLICABLE,
                    cases,
                    "no Middle object was given (--middle): "
                    "only the Common interface is tested",
                )
            )
        elif not cases:
            reason = session.abort_reason or "its cases did not run"
            verdict = Verdict.SKIPPED if session.completed else Verdict.ERROR
            table.append(RuleResult(rule.id, verdict, cases, reason))
        else:
            table.append(RuleResult(rule.id, worst(c.verdict for c in cases), cases))
    return table


def summary_of(session: Session, table: list[RuleResult]) -> Summary:
    return summarise(
        {r.rule_id: r.verdict for r in table},
        completed=session.completed,
        level=session.options.level,
        narrowed=session.options.narrowed,
        quick=session.options.quick,
        rules_without_case=[r.rule_id for r in table if r.reason == NO_CASE_YET],
    )
