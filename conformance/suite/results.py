"""Turn the cases' results into one verdict per rule of the catalogue.

Every rule of the spec gets exactly one verdict: the worst of its cases; or
``skipped`` when it was deselected, no case exists for it yet, or the run was
interrupted before any of its cases ("not reached: interrupted"); or
``not_applicable`` when the target lacks what the rule is about (no Middle
object given); or ``error`` when its cases could not run because the run was
aborted.

Opt-in cases. A case that the run left out because an option was not given
(``--allow-invalid-motions`` for the cases marked ``invalid_motion``,
``--operator`` for those that need an emergency stop pressed) is ``skipped``
with a message that starts ``needs OPTION:`` (:func:`needs_option`). Such a case
is the rule's only evidence of its kind (no other case sends invalid
arguments, or holds a stop pressed), and it could only have made the rule
worse. So a rule with such a case is:

- ``fail`` or ``error`` when its other cases found that (nothing left out can
  make it better);
- ``not_applicable`` when its other cases found that the rule does not apply
  to this arm (the case left out would have found the same: no gripper, an
  optional operation);
- otherwise ``skipped``, its reason the left-out case's ``needs OPTION: ...``,
  even when its other cases passed. The run is then not certifiable, and the
  summary says in one line how many rules need which option.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from conformance.spec.ladder import (
    CaseEvidence,
    Ladder,
    RuleEvidence,
    StopBasis,
    build_ladder,
)
from conformance.spec.rules import base_rule_id
from conformance.spec.verdicts import (
    STANDS_OVER_LEFT_OUT,
    Summary,
    Verdict,
    opt_in_line,
    summarise,
    worst,
)
from conformance.spec.vocabulary import NOT_IMPLEMENTED, code_name
from conformance.suite.checks import CaseStop
from conformance.suite.preconditions import Blocker
from conformance.suite.session import Session

NO_CASE_YET = "no case yet"
DESELECTED = "deselected"
NOT_REACHED_INTERRUPTED = "not reached: interrupted"
INTERRUPTED_DURING_CASE = (
    "not judged: the run was interrupted during this case (the arm was stopped)"
)

# The options a case may need that a run can leave out (see the docstring).
ALLOW_INVALID_MOTIONS = "--allow-invalid-motions"
OPERATOR = "--operator"
OPT_IN_OPTIONS = (ALLOW_INVALID_MOTIONS, OPERATOR)


def needs_option(option: str, why: str) -> str:
    """The message of a case left out for want of ``option``."""
    if option not in OPT_IN_OPTIONS:
        raise ValueError(f"{option!r} is not an opt-in option ({OPT_IN_OPTIONS})")
    return f"needs {option}: {why}"


def option_needed(verdict: Verdict, message: str) -> str | None:
    """The option a case was left out for want of, or None."""
    if verdict is not Verdict.SKIPPED:
        return None
    for option in OPT_IN_OPTIONS:
        if message.startswith(f"needs {option}: "):
            return option
    return None


class OptInMissing(CaseStop):
    """Raised by a case that cannot go on without an option the run lacks:
    the case is ``skipped``, saying which option it needs and why."""

    def __init__(self, rule_id: str, option: str, why: str) -> None:
        super().__init__(rule_id, Verdict.SKIPPED, needs_option(option, why))


@dataclass
class CaseVerdict:
    case_id: str
    verdict: Verdict
    message: str
    duration_s: float
    operations: list[str]
    notes: list[str] = field(default_factory=list)  # what the case reported
    phases_s: dict[str, float] = field(default_factory=dict)  # see CaseResult
    blocked_by: Blocker | None = None  # why it is error (see CaseResult)

    @property
    def basis(self) -> StopBasis | None:
        """What the Judge said its verdict rests on (its notes are this
        rule's), for the certification ladder."""
        return StopBasis.of_case(self.notes, self.verdict)


@dataclass
class RuleResult:
    rule_id: str
    verdict: Verdict
    cases: list[CaseVerdict] = field(default_factory=list)
    reason: str = ""
    # The options whose absence left out a case this rule needed (then the
    # verdict is skipped, see the module docstring).
    needs: tuple[str, ...] = ()

    @property
    def blocked_by(self) -> Blocker | None:
        """What kept an ``error`` rule from being judged: the blocker of its
        first blocked case (None when the rule is not error, or its error is
        the harness's own)."""
        if self.verdict is not Verdict.ERROR:
            return None
        for case in self.cases:
            if case.verdict is Verdict.ERROR and case.blocked_by is not None:
                return case.blocked_by
        return None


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
                    {k: round(v, 4) for k, v in result.phases_s.items()},
                    result.blocked_by.get(rule_id),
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
        elif not cases and session.interrupted:
            # The person stopped the run: no verdict on the arm, and no error.
            table.append(
                RuleResult(rule.id, Verdict.SKIPPED, cases, NOT_REACHED_INTERRUPTED)
            )
        elif not cases:
            reason = session.abort_reason or "its cases did not run"
            verdict = Verdict.SKIPPED if session.completed else Verdict.ERROR
            table.append(RuleResult(rule.id, verdict, cases, reason))
        else:
            table.append(_judged(rule.id, cases))
    return table


def _judged(rule_id: str, cases: list[CaseVerdict]) -> RuleResult:
    """The worst of the rule's cases, capped at skipped by a case left out for
    want of an opt-in (the module docstring says when)."""
    left_out = [c for c in cases if option_needed(c.verdict, c.message)]
    judged = worst(c.verdict for c in cases if c not in left_out)
    if not left_out or judged in STANDS_OVER_LEFT_OUT:
        return RuleResult(rule_id, worst(c.verdict for c in cases), cases)
    needs = tuple(
        dict.fromkeys(option_needed(c.verdict, c.message) or "" for c in left_out)
    )
    first = left_out[0]
    reason = first.message.splitlines()[0] + f" (case {first.case_id} was left out"
    if judged is not Verdict.SKIPPED:
        reason += f"; the rule's other cases gave {judged.value}"
    reason += ")"
    return RuleResult(rule_id, Verdict.SKIPPED, cases, reason, needs)


@dataclass
class Cause:
    """One thing that kept rules from being judged (a broken operation and
    its reply), with every rule and case it blocked: the first thing to fix."""

    cause: str  # Blocker.cause: "setSpeedCartesian raised CORBA exception ..."
    operation: str
    reply: str
    preconditions: list[str] = field(default_factory=list)  # unmet through it
    rules: list[str] = field(default_factory=list)  # error, blocked by it
    cases: list[str] = field(default_factory=list)

    def to_json(self) -> dict:
        return {
            "cause": self.cause,
            "operation": self.operation,
            "reply": self.reply,
            "preconditions": self.preconditions,
            "rules": self.rules,
            "cases": self.cases,
        }


def causes_of(table: list[RuleResult]) -> list[Cause]:
    """The causes of the rules left in error by a blocker, the one that
    blocks most rules first (ties: in the catalogue's order)."""
    causes: dict[str, Cause] = {}
    for result in table:
        blocker = result.blocked_by
        if blocker is not None:
            cause = causes.setdefault(
                blocker.cause, Cause(blocker.cause, blocker.operation, blocker.reply)
            )
            cause.rules.append(result.rule_id)
        for case in result.cases:
            if case.blocked_by is None:
                continue
            cause = causes.setdefault(
                case.blocked_by.cause,
                Cause(
                    case.blocked_by.cause,
                    case.blocked_by.operation,
                    case.blocked_by.reply,
                ),
            )
            if case.case_id not in cause.cases:
                cause.cases.append(case.case_id)
            what = case.blocked_by.precondition
            if what and what not in cause.preconditions:
                cause.preconditions.append(what)
    ordered = sorted(causes.values(), key=lambda c: -len(c.rules))
    return [c for c in ordered if c.rules]


def _need_line(table: list[RuleResult]) -> str | None:
    """One line: "4 rules need --allow-invalid-motions, 1 needs --operator"
    (and what that means), or None when no rule waits for an opt-in."""
    waiting = {
        option: sum(option in r.needs for r in table) for option in OPT_IN_OPTIONS
    }
    return opt_in_line(waiting)


def summary_of(session: Session, table: list[RuleResult]) -> Summary:
    summary = summarise(
        {r.rule_id: r.verdict for r in table},
        completed=session.completed,
        level=session.options.level,
        narrowed=session.options.narrowed,
        quick=session.options.quick,
        rules_without_case=[r.rule_id for r in table if r.reason == NO_CASE_YET],
    )
    # A rule skipped for want of an opt-in is not judged: no certificate.
    need = _need_line(table)
    if need is not None:
        summary.not_certifiable_because.append(need)
        summary.certifiable = False
    return summary


def ladder_of(session: Session, table: list[RuleResult]) -> Ladder:
    """What this run's evidence gives under every built-in profile and level
    (conformance/spec/ladder.py)."""
    profile = session.profile
    blocked = {
        (result.case_id, base_rule_id(rule_id)): op
        for result in session.results
        for rule_id, blocker in result.blocked_by.items()
        if (op := _not_implemented(blocker)) is not None
    }
    evidence = [
        RuleEvidence(
            result.rule_id,
            result.verdict,
            session.catalogue.get(result.rule_id).needs,
            tuple(
                CaseEvidence(
                    case.case_id,
                    case.verdict,
                    case.basis,
                    option_needed(case.verdict, case.message),
                    blocked.get((case.case_id, result.rule_id)),
                )
                for case in result.cases
            ),
            # A reason without an opt-in to wait for: not the cases' verdict.
            from_cases=not result.reason or bool(result.needs),
            no_case_yet=result.reason == NO_CASE_YET,
        )
        for result in table
    ]
    return build_ladder(
        evidence,
        profile=profile.name,
        level=session.options.level,
        always_optional=session.optional_operations() - profile.optional_operations,
        completed=session.completed,
        narrowed=session.options.narrowed,
        quick=session.options.quick,
    )


def _not_implemented(blocker: Blocker) -> str | None:
    """The operation whose NOT_IMPLEMENTED reply a blocker names, or None."""
    if blocker.operation and blocker.reply.startswith(code_name(NOT_IMPLEMENTED)):
        return blocker.operation
    return None
