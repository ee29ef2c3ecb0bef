"""The shared "expected / actual" checkers every case calls.

A case names the rules it checks (``@pytest.mark.rules(...)``) and judges them
through the ``judge`` fixture, an instance of :class:`Judge`. Each check either
passes (the rule gets a ``pass`` from this case) or stops the case with a
message built here, so that every failure in every report reads alike::

    COMMON.SERVO.1: servoOFF, then getState
      expected: bit 0x01 = 0
      actual:   state 0x00000003

Stopping at the first failure keeps a case's story short; the rules the case
had not reached are reported as not judged by it, never as passed.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

from conformance.spec.ladder import Basis, StopBasis
from conformance.spec.verdicts import Verdict, worst
from conformance.spec.vocabulary import (
    BROKEN_LINK,
    GETTERS,
    NONCONFORMING_REPLIES,
    NOT_IMPLEMENTED,
    OK,
    ReplyClass,
    code_name,
)
from conformance.suite.preconditions import Blocker


def describe_reply(reply) -> str:
    """One phrase for what an operation answered, for the "actual" line."""
    if reply.is_exception:
        text = f"CORBA exception {reply.reply_class.value.upper()}"
        if reply.exception:
            text += f" ({reply.exception})"
        return text
    text = code_name(reply.code)
    if reply.comment:
        text += f' "{reply.comment}"'
    return text


class CaseStop(Exception):
    """Raised by a check to stop the case; carries the verdict it gives."""

    def __init__(self, rule_id: str, verdict: Verdict, message: str) -> None:
        super().__init__(message)
        self.rule_id = rule_id
        self.verdict = verdict
        self.message = message


class CheckFailed(CaseStop, AssertionError):
    """A failed check. An AssertionError, so Hypothesis shrinks on it."""

    def __init__(self, rule_id: str, message: str) -> None:
        super().__init__(rule_id, Verdict.FAIL, message)


class CaseError(CaseStop):
    """The target or the link broke during the case (timeout, dead target)."""

    def __init__(self, rule_id: str, message: str) -> None:
        super().__init__(rule_id, Verdict.ERROR, message)


class Blocked(CaseStop):
    """The case met a broken reply of an operation the rule is not about (a
    getter it reads its evidence with raises, say): no evidence either way,
    so the rule is ``error``, blocked by that reply; the reply itself is
    RET.1's to judge."""

    def __init__(self, rule_id: str, blocker: Blocker) -> None:
        super().__init__(rule_id, Verdict.ERROR, blocker.message)
        self.blocker = blocker


class NotApplicable(CaseStop):
    """The rule does not apply to this arm (optional, or cannot be driven)."""

    def __init__(self, rule_id: str, message: str) -> None:
        super().__init__(rule_id, Verdict.NOT_APPLICABLE, message)


@dataclass
class RuleOutcome:
    """What one case said of one rule."""

    verdict: Verdict
    message: str = ""


@dataclass
class Judge:
    """Collects the verdicts one case gives to the rules it names.

    ``level`` is "strict" or "lenient"; ``optional_operations`` the operations
    the profile (or an arm without a gripper) makes optional.

    Where a stop's verdict rests on something another profile or level
    judges otherwise (a NOT_IMPLEMENTED reply, a Ruling's lenient
    alternative), the Judge says so in a note of the case
    (:class:`~conformance.spec.ladder.StopBasis`): the certification ladder
    reads it. It keeps the basis of its last stop only (a Hypothesis case
    stops once per example it tries; the last is the verdict).
    """

    rule_ids: tuple[str, ...]
    level: str = "strict"
    optional_operations: frozenset[str] = frozenset()
    # The operations each rule is about (its subject in rules.toml); a rule
    # missing here is about every operation. A non-conforming reply of any
    # other operation, or a getter of one that does not answer OK, blocks the
    # rule instead of failing it (see usable, expect_code).
    rule_operations: dict[str, frozenset[str]] = field(default_factory=dict)
    outcomes: dict[str, RuleOutcome] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    # Values a Hypothesis case reads once and draws around in every example
    # (see once): a strategy whose bounds follow a noisy live reading changes
    # between replays, which Hypothesis refuses (FlakyStrategyDefinition).
    memo: dict[str, Any] = field(default_factory=dict)

    def once(self, key: str, read: Callable[[], Any]) -> Any:
        """``read()`` the first time this case asks for ``key``; the same value
        in every later example of it."""
        if key not in self.memo:
            self.memo[key] = read()
        return self.memo[key]

    # -- bookkeeping -------------------------------------------------------
    def _own(self, rule_id: str) -> str:
        if rule_id not in self.rule_ids:
            raise ValueError(
                f"case judges {rule_id}, which its rules marker does not name"
            )
        return rule_id

    def _pass(self, rule_id: str) -> None:
        current = self.outcomes.get(rule_id)
        if current is None or current.verdict == Verdict.NOT_APPLICABLE:
            self.outcomes[rule_id] = RuleOutcome(Verdict.PASS)

    def passed(self, rule_id: str, note: str = "") -> None:
        """Record a pass for a rule whose check the case made by itself."""
        self._pass(self._own(rule_id))
        if note:
            self.notes.append(f"{rule_id}: {note}")

    def record(self, rule_id: str, verdict: Verdict, message: str) -> None:
        """Record a verdict without stopping the case (e.g. a warning)."""
        self._own(rule_id)
        current = self.outcomes.get(rule_id)
        if current is None:
            self.outcomes[rule_id] = RuleOutcome(verdict, message)
        else:
            merged = worst([current.verdict, verdict])
            if merged != current.verdict:
                self.outcomes[rule_id] = RuleOutcome(merged, message)

    # -- stopping ----------------------------------------------------------
    def _stopping(self, basis: StopBasis | None = None) -> None:
        """A stop is raised: its basis (if any) replaces the last stop's."""
        self.notes = [n for n in self.notes if not _is_stop_basis(StopBasis.parse(n))]
        if basis is not None:
            self.notes.append(basis.note())

    def fail(self, rule_id: str, what: str, expected: str, actual: str) -> None:
        self._fail(rule_id, what, expected, actual)

    def _fail(
        self,
        rule_id: str,
        what: str,
        expected: str,
        actual: str,
        basis: StopBasis | None = None,
    ) -> None:
        self._own(rule_id)
        self._stopping(basis)
        raise CheckFailed(rule_id, format_failure(rule_id, what, expected, actual))

    def not_applicable(self, rule_id: str, reason: str) -> None:
        self._own(rule_id)
        self._stopping()
        raise NotApplicable(rule_id, reason)

    def blocked(
        self, rule_id: str, operation: str, reply: str, detail: str = ""
    ) -> None:
        """Stop the case: ``operation``'s reply (``reply``, as said; what the
        case saw of it in ``detail``) left the rule without evidence, and that
        operation's own rule judges it."""
        self._own(rule_id)
        self._stopping()
        raise Blocked(rule_id, Blocker("", operation, reply, detail))

    def error(self, rule_id: str, message: str) -> None:
        self._own(rule_id)
        self._stopping()
        raise CaseError(rule_id, message)

    # -- checks ------------------------------------------------------------
    def check(
        self, rule_id: str, condition: bool, what: str, expected: str, actual: str
    ) -> None:
        """Pass the rule if ``condition`` holds, else stop the case with a failure."""
        if condition:
            self._pass(self._own(rule_id))
        else:
            self.fail(rule_id, what, expected, actual)

    def check_on(
        self, rule_id: str, condition: bool, what: str, expected: str, actual: str
    ) -> bool:
        """As :meth:`check`, but a failure does not stop the case: the same
        evidence still judges the case's other rules. Returns ``condition``."""
        if condition:
            self._pass(self._own(rule_id))
        else:
            self.record(
                rule_id, Verdict.FAIL, format_failure(rule_id, what, expected, actual)
            )
        return condition

    def lenient(
        self,
        rule_id: str,
        strict_ok: bool,
        lenient_ok: bool,
        what: str,
        expected: str,
        actual: str,
        alternative: str,
    ) -> None:
        """A Ruling with a lenient alternative (spec section 5).

        Strict reading holds: pass. Only the alternative holds: a warning at
        the lenient level, a failure at the strict one. Neither: a failure.
        """
        if strict_ok:
            self._pass(self._own(rule_id))
        elif lenient_ok and self.level == "lenient":
            self.record(
                rule_id,
                Verdict.WARNING,
                format_failure(rule_id, what, expected, actual)
                + f"\n  passes leniently: {alternative}",
            )
            note = StopBasis(rule_id, Basis.LENIENT_ONLY).note()
            if note not in self.notes:
                self.notes.append(note)
        elif lenient_ok:
            self._fail(
                rule_id,
                what,
                expected,
                actual + f" (passes only at --level lenient: {alternative})",
                StopBasis(rule_id, Basis.LENIENT),
            )
        else:
            self.fail(rule_id, what, expected, actual)

    def usable(self, rule_id: str, reply, op: str | None = None) -> None:
        """Stop the case unless the reply can be judged at all.

        A broken link is an ``error`` of the case; ``NOT_IMPLEMENTED`` from an
        operation the profile makes optional makes the rule not applicable; a
        ``CORBA.NO_IMPLEMENT`` exception (or another non-conforming reply) of
        an operation the rule is about is a failure of the rule (RET.1 says
        so), of any other operation it blocks the rule (:class:`Blocked`).
        """
        self._own(rule_id)
        op = op or reply.record.op
        if reply.reply_class in BROKEN_LINK:
            self._stopping()
            raise CaseError(
                rule_id,
                f"{op}: {describe_reply(reply)}: the target did not answer "
                "(error of the case, not of the implementation)",
            )
        about = self.rule_operations.get(rule_id)
        if reply.reply_class in NONCONFORMING_REPLIES and (
            about is not None and reply.record.op not in about
        ):
            self._stopping()
            raise Blocked(rule_id, Blocker("", reply.record.op, describe_reply(reply)))
        if reply.reply_class == ReplyClass.NO_IMPLEMENT:
            self.fail(
                rule_id,
                op,
                "a RETURN_ID (NOT_IMPLEMENTED (-6) is the interface's own way "
                "to say an operation is not provided)",
                "CORBA exception NO_IMPLEMENT, which is not conformant (RET.1)",
            )
        if reply.code == NOT_IMPLEMENTED and op in self.optional_operations:
            self._stopping(StopBasis(rule_id, Basis.OPTIONAL, op))
            raise NotApplicable(
                rule_id, f"{op} answered NOT_IMPLEMENTED and is optional here"
            )

    def expect_code(
        self,
        rule_id: str,
        reply,
        allowed: int | Iterable[int],
        what: str | None = None,
        expected: str | None = None,
    ) -> None:
        """The reply's code is one of ``allowed`` (several reasons may apply;
        ``expected`` says them in words where naming each would not)."""
        allowed_set = {allowed} if isinstance(allowed, int) else set(allowed)
        op = reply.record.op
        self.usable(rule_id, reply, op)
        if reply.code in allowed_set:
            self._pass(rule_id)
            return
        about = self.rule_operations.get(rule_id)
        if (
            about is not None
            and op not in about
            and op in GETTERS
            and reply.code != NOT_IMPLEMENTED
        ):
            # A getter the rule only reads its evidence with (RET.2 and RET.3
            # read every one, STATE.RESERVED getState): one that does not
            # answer OK is its own rule's failure (MID.HOME.1 for getHome) and
            # no evidence either way here. NOT_IMPLEMENTED of a required one
            # fails below, on that basis (the ladder reads it).
            self._stopping()
            raise Blocked(rule_id, Blocker("", op, describe_reply(reply)))
        expected = expected or " or ".join(
            code_name(c) for c in sorted(allowed_set, reverse=True)
        )
        actual = describe_reply(reply)
        basis = None
        if reply.code == NOT_IMPLEMENTED:
            actual += f": {op} is required by this profile"
            basis = StopBasis(rule_id, Basis.NOT_IMPLEMENTED, op)
        self._fail(rule_id, what or op, expected, actual, basis)

    def value(self, rule_id: str, reply, what: str | None = None):
        """The single out-value of a getter that must answer OK."""
        self.expect_code(rule_id, reply, OK, what)
        return reply.value


def _is_stop_basis(basis: StopBasis | None) -> bool:
    return basis is not None and basis.kind.is_stop


def format_failure(rule_id: str, what: str, expected: str, actual: str) -> str:
    return f"{rule_id}: {what}\n  expected: {expected}\n  actual:   {actual}"
