"""From how a case ended to its verdict on each rule it names, and what blocked it.

A case ends in one of these ways, each giving every rule of the case a
verdict:

- it ran to its end: the Judge's outcomes (a rule it never judged is a
  harness error);
- a check stopped it (:class:`CaseStop`): that rule gets the check's
  verdict, the others ``error`` with it or ``skipped`` ("not reached"); a
  :class:`Blocked` stop (a broken reply of an operation the rule is not
  about) leaves them ``error``, ``blocked_by`` that reply;
- it was left out (``pytest.skip``): ``not_applicable`` when the reason
  starts with :data:`NOT_APPLICABLE_PREFIX`, else ``skipped``;
- the arm could not be given what the case needs (:class:`SetupBroken`, or
  an ``ArmStateError`` from a reset inside the case): ``error``, each rule
  ``blocked_by`` the :class:`Blocker`;
- anything else: a harness ``error`` naming the exception.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import pytest
from hypothesis.errors import FlakyFailure

from conformance.spec.verdicts import Verdict
from conformance.suite.arm_state import ArmStateError
from conformance.suite.checks import Blocked, CaseStop
from conformance.suite.preconditions import Blocker

NOT_APPLICABLE_PREFIX = "not_applicable: "


class SetupBroken(Exception):
    """The arm could not be prepared for a case: an error of that case,
    blocked by ``blocker`` when one operation's reply is to blame."""

    def __init__(self, message: str, blocker: Blocker | None = None) -> None:
        super().__init__(message)
        self.blocker = blocker


@dataclass
class CaseVerdicts:
    """Each rule's verdict and message, and the blocker of those left in
    ``error`` because something they rest on could not be had."""

    outcomes: dict[str, tuple[Verdict, str]]
    blocked_by: dict[str, Blocker] = field(default_factory=dict)


def judged(rules, outcomes: dict[str, tuple[Verdict, str]]) -> CaseVerdicts:
    """A case that ran to its end: a rule it never judged is a harness error."""
    outcomes = dict(outcomes)
    for rule_id in rules:
        if rule_id not in outcomes:
            outcomes[rule_id] = (
                Verdict.ERROR,
                "harness error: the case ended without judging this rule",
            )
    return CaseVerdicts(outcomes)


def blocked(rules, blocker: Blocker, prefix: str = "") -> CaseVerdicts:
    """Every rule ``error``, blocked by ``blocker``."""
    message = prefix + blocker.message
    return CaseVerdicts(
        {r: (Verdict.ERROR, message) for r in rules}, {r: blocker for r in rules}
    )


# Hypothesis's note repeats every fixture argument; the draws are what matter.
_FAILING_CALL = re.compile(r"(Falsifying example|Failing test case): .*?\n\)\n?", re.S)


def hypothesis_notes(exc: BaseException) -> str:
    notes = "\n".join(getattr(exc, "__notes__", []) or [])
    return _FAILING_CALL.sub("", notes).strip()


# Said of a failure Hypothesis could not reproduce when it replayed the example.
NOT_REPRODUCED_NOTE = (
    "(Hypothesis replayed this example and the failure did not recur: a live "
    "arm need not repeat itself, and what was observed stands)"
)


def from_exception(rules, outcomes, excinfo, phase: str) -> CaseVerdicts:
    """The verdicts of a case that ended with ``excinfo`` in ``phase``, the
    outcomes it had judged before (``outcomes``) kept where they stand."""
    return _from(rules, outcomes, excinfo.value, phase)


def _observed(exc: FlakyFailure) -> BaseException:
    """What a FlakyFailure's first run raised: its first stop of a check,
    else its first exception."""
    leaves = list(_leaves(exc))
    stops = [e for e in leaves if isinstance(e, CaseStop)]
    return (stops or leaves or [exc])[0]


def _leaves(group: BaseException):
    """The exceptions of an exception group, nested groups flattened (by
    their ``exceptions``: Python 3.10 has no built-in BaseExceptionGroup)."""
    for inner in getattr(group, "exceptions", ()):
        if getattr(inner, "exceptions", None):
            yield from _leaves(inner)
        else:
            yield inner


def _from(rules, outcomes, exc: BaseException, phase: str) -> CaseVerdicts:
    if isinstance(exc, FlakyFailure):
        # An example failed, and passed when replayed: the verdict is the
        # first run's (its stop, with the note), never a harness error whose
        # text repeats every fixture of the case.
        observed = _observed(exc)
        if observed is not exc:
            result = _from(rules, outcomes, observed, phase)
            result.outcomes = {
                r: (v, f"{m}\n{NOT_REPRODUCED_NOTE}")
                if v in (Verdict.FAIL, Verdict.ERROR) and outcomes.get(r) != (v, m)
                else (v, m)
                for r, (v, m) in result.outcomes.items()
            }
            return result
    notes = hypothesis_notes(exc)
    if isinstance(exc, CaseStop):
        return _stopped(rules, outcomes, exc, notes)
    if isinstance(exc, pytest.skip.Exception):
        reason = str(exc.msg if hasattr(exc, "msg") else exc)
        if reason.startswith(NOT_APPLICABLE_PREFIX):
            text = reason[len(NOT_APPLICABLE_PREFIX) :]
            return CaseVerdicts({r: (Verdict.NOT_APPLICABLE, text) for r in rules})
        return CaseVerdicts({r: (Verdict.SKIPPED, reason) for r in rules})
    if isinstance(exc, (SetupBroken, ArmStateError)) and exc.blocker is not None:
        # The known state the case needs (again, for a Hypothesis example, or
        # after a step of its own) could not be had: a failure it found before
        # stands; a pass does not (the search was not finished): blocked.
        kept = {r: o for r, o in outcomes.items() if o[0] != Verdict.PASS}
        result = blocked([r for r in rules if r not in kept], exc.blocker)
        result.outcomes.update(kept)
        if notes:
            result.outcomes = {
                r: (v, f"{m}\n{notes}") if r in result.blocked_by else (v, m)
                for r, (v, m) in result.outcomes.items()
            }
        return result
    if isinstance(exc, SetupBroken):
        return CaseVerdicts({r: (Verdict.ERROR, str(exc)) for r in rules})
    text = f"harness error in {phase}: {type(exc).__name__}: {exc}"
    if notes:
        text += f"\n{notes}"
    return CaseVerdicts({r: (Verdict.ERROR, text) for r in rules})


def _stopped(rules, outcomes, exc: CaseStop, notes: str) -> CaseVerdicts:
    message = exc.message + (f"\n{notes}" if notes else "")
    outcomes = dict(outcomes)
    blocker = exc.blocker if isinstance(exc, Blocked) else None
    if exc.verdict == Verdict.FAIL:
        # A pass recorded before the failure may be only a step on the way
        # to that rule's real check: it is not a verdict of this case.
        outcomes = {r: o for r, o in outcomes.items() if o[0] != Verdict.PASS}
    outcomes[exc.rule_id] = (exc.verdict, message)
    blocked_by = {exc.rule_id: blocker} if blocker is not None else {}
    for rule_id in rules:
        if rule_id in outcomes:
            continue
        if exc.verdict == Verdict.ERROR:
            outcomes[rule_id] = (Verdict.ERROR, message)
            if blocker is not None:
                blocked_by[rule_id] = blocker
        else:
            outcomes[rule_id] = (
                Verdict.SKIPPED,
                f"not reached: the case stopped at {exc.rule_id}",
            )
    return CaseVerdicts(outcomes, blocked_by)
