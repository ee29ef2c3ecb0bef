"""Verdict values, their order, and what a run's verdicts add up to.

Exactly as the user-facing contract (shared/design/contract.md) says: a rule's
verdict is the worst of its cases in the order fail, error, warning, pass,
not_applicable, skipped; a run is conformant when it completed and no rule is
fail or error, and some rule was judged (pass, warning or fail: a run in
which every rule is skipped or not_applicable proved nothing); certifiable
when, besides, it ran at the strict level on every rule, not ``--quick``, and
no rule was skipped for lack of a case.
"""

from __future__ import annotations

from collections.abc import Collection, Iterable, Mapping
from dataclasses import dataclass, field
from enum import Enum

# The two levels a run is judged at: strict certifies; lenient also passes what
# a rule's "lenient" entries allow.
LEVELS = ("strict", "lenient")


class Verdict(str, Enum):
    PASS = "pass"
    FAIL = "fail"
    WARNING = "warning"
    NOT_APPLICABLE = "not_applicable"
    ERROR = "error"
    SKIPPED = "skipped"

    def __str__(self) -> str:
        return self.value


# Worst first: the contract's order.
ORDER: tuple[Verdict, ...] = (
    Verdict.FAIL,
    Verdict.ERROR,
    Verdict.WARNING,
    Verdict.PASS,
    Verdict.NOT_APPLICABLE,
    Verdict.SKIPPED,
)
_RANK = {verdict: rank for rank, verdict in enumerate(ORDER)}
# The verdicts that judge a rule: a run without one of them is never conformant.
_JUDGING = (Verdict.PASS, Verdict.WARNING, Verdict.FAIL)
# What a rule whose case was left out for want of an opt-in can still be: the
# findings nothing left out can better, and "does not apply to this arm"
# (conformance/suite/results.py); otherwise it is skipped.
STANDS_OVER_LEFT_OUT = (Verdict.FAIL, Verdict.ERROR, Verdict.NOT_APPLICABLE)


def worst(verdicts: Iterable[Verdict | str]) -> Verdict:
    """The worst of ``verdicts``; SKIPPED when there are none."""
    found = [Verdict(v) for v in verdicts]
    if not found:
        return Verdict.SKIPPED
    return min(found, key=_RANK.__getitem__)


@dataclass
class Summary:
    completed: bool
    conformant: bool
    certifiable: bool
    counts: dict[str, int]  # one key per verdict value, zeros included
    not_certifiable_because: list[str] = field(default_factory=list)

    def to_json(self) -> dict:
        return {
            "completed": self.completed,
            "conformant": self.conformant,
            "certifiable": self.certifiable,
            "counts": dict(self.counts),
            "not_certifiable_because": list(self.not_certifiable_because),
        }


def _ids(ids: Iterable[str]) -> str:
    return ", ".join(ids)


def _rules(n: int) -> str:
    return "1 rule" if n == 1 else f"{n} rules"


def summarise(
    rule_verdicts: Mapping[str, Verdict | str],
    *,
    completed: bool,
    level: str,
    narrowed: bool,
    quick: bool,
    rules_without_case: Collection[str],
) -> Summary:
    """Add up the verdict of every rule into the report's summary.

    ``narrowed`` is true when ``--rules`` or ``--exclude-rules`` was given;
    ``rules_without_case`` names the rules no case checks (those whose verdict
    is skipped count against certification).
    """
    if level not in LEVELS:
        raise ValueError(f"level must be one of {', '.join(LEVELS)}, not {level!r}")
    verdicts = {rule_id: Verdict(v) for rule_id, v in rule_verdicts.items()}
    counts = {verdict.value: 0 for verdict in ORDER}
    for verdict in verdicts.values():
        counts[verdict.value] += 1
    broken = [r for r, v in verdicts.items() if v in (Verdict.FAIL, Verdict.ERROR)]
    judged_any = any(v in _JUDGING for v in verdicts.values())
    conformant = completed and not broken and judged_any
    caseless = sorted(
        r
        for r in rules_without_case
        if verdicts.get(r, Verdict.SKIPPED) is Verdict.SKIPPED
    )

    reasons: list[str] = []
    if not completed:
        reasons.append("The run did not complete: it was aborted before the end.")
    if broken:
        failed = [r for r in broken if verdicts[r] is Verdict.FAIL]
        errored = [r for r in broken if verdicts[r] is Verdict.ERROR]
        if failed:
            reasons.append(f"{_rules(len(failed))} failed: {_ids(failed)}.")
        if errored:
            reasons.append(
                f"{_rules(len(errored))} could not be judged (error): {_ids(errored)}."
            )
    if completed and not broken and not judged_any:
        reasons.append(
            "No rule was judged: none passed or failed (every rule is skipped or "
            "not_applicable), so the run proves nothing."
        )
    if level != "strict":
        reasons.append(
            "The run was made at the lenient level; only a strict run certifies."
        )
    if narrowed:
        reasons.append(
            "Rules were selected with --rules/--exclude-rules; a certifiable run "
            "judges every rule."
        )
    if quick:
        reasons.append("The run was --quick; a certifiable run is a full one.")
    if caseless:
        reasons.append(
            f"{_rules(len(caseless))} {'has' if len(caseless) == 1 else 'have'} "
            f"no case in this suite, so skipped: {_ids(caseless)}."
        )
    certifiable = conformant and not reasons
    return Summary(
        completed=completed,
        conformant=conformant,
        certifiable=certifiable,
        counts=counts,
        not_certifiable_because=reasons,
    )


def opt_in_line(waiting: Mapping[str, int]) -> str | None:
    """One line: "4 rules need --allow-invalid-motions, 1 needs --operator"
    (and what that means), from how many rules wait for each opt-in (in the
    order given); None when none waits."""
    parts = []
    for option, n in waiting.items():
        if n:
            noun = ("rule " if n == 1 else "rules ") if not parts else ""
            parts.append(f"{n} {noun}{'needs' if n == 1 else 'need'} {option}")
    if not parts:
        return None
    return ", ".join(parts) + " (their cases were left out: skipped, not judged)."


def exit_code(summary: Summary) -> int:
    """0 conformant, 1 completed but not conformant, 2 not completed."""
    if not summary.completed:
        return 2
    return 0 if summary.conformant else 1
