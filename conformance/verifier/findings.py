"""What the verifier reports: violations of the arm, findings of the client.

A :class:`Violation` is a reply that broke a rule (or passes only leniently);
a :class:`ClientFinding` is a call that shows the application misusing the
interface, which is no rule verdict (the spec binds the arm). Each rule's
:class:`RuleTally` adds up its passes and violations into its verdict.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from conformance.spec.verdicts import Verdict


@dataclass(frozen=True)
class Violation:
    """A reply that broke a rule (FAIL), or passes only leniently (WARNING)."""

    rule_id: str
    verdict: Verdict
    seq: int
    op: str
    what: str
    expected: str
    actual: str
    evidence: str = ""
    duration_s: float = 0.0
    # The rules whose own breach would explain this reply as well: when the
    # traffic shows one of them broken by other evidence, this violation
    # proves nothing of its rule and is set aside (:func:`settle`).
    rests_on: tuple[str, ...] = ()

    def message(self) -> str:
        text = f"{self.what}\n  expected: {self.expected}\n  actual:   {self.actual}"
        if self.evidence:
            text += f"\n  because:  {self.evidence}"
        return text

    def line(self) -> str:
        head = "violation" if self.verdict is Verdict.FAIL else "warning"
        text = (
            f"{head} {self.rule_id}: call #{self.seq} {self.what}: expected "
            f"{self.expected}, got {self.actual}"
        )
        return text + (f" ({self.evidence})" if self.evidence else "")


# The client findings: the application's misuse, not the arm's (kind -> the
# spec rule it rests on, and what it means).
CLIENT_FINDINGS: dict[str, tuple[str, str]] = {
    "CLIENT.SPEED_NOT_SET": (
        "MID.SPEED.1",
        "a motion sent before any setSpeed of its kind (the initial ratio is 0 %)",
    ),
    "CLIENT.REFUSAL_IGNORED": (
        "RET.2",
        "a motion sent right after a refused command, with nothing in between "
        "to handle the refusal",
    ),
    "CLIENT.SERVO_OFF_WHILE_MOVING": (
        "COMMON.SERVO.1",
        "servoOFF sent while the arm was moving, without stop first",
    ),
    "CLIENT.MOTION_SERVO_OFF": (
        "MID.MOVE.1",
        "a motion sent while the servo was off (by the client's own calls)",
    ),
    "CLIENT.MOTION_IN_ALARM": (
        "MID.MOVE.2",
        "a motion sent while an alarm was active (as the client had read it)",
    ),
    "CLIENT.INVALID_ARGUMENT": (
        "VALUE_ERR (spec 1.1)",
        "an argument the spec defines as invalid (the arm must refuse it)",
    ),
}


@dataclass(frozen=True)
class ClientFinding:
    kind: str  # a key of CLIENT_FINDINGS
    seq: int
    op: str
    detail: str

    @property
    def basis(self) -> str:
        return CLIENT_FINDINGS[self.kind][0]

    def line(self) -> str:
        return f"client {self.kind}: call #{self.seq} {self.op}: {self.detail}"

    def to_json(self) -> dict:
        return {
            "kind": self.kind,
            "basis": self.basis,
            "seq": self.seq,
            "op": self.op,
            "detail": self.detail,
        }


Finding = Violation | ClientFinding


@dataclass
class RuleTally:
    """A rule's passes and violations; ``set_aside`` the violations
    :func:`settle` found resting on a rule the traffic showed broken, each
    with the violation that showed it."""

    passes: int = 0
    violations: list[Violation] = field(default_factory=list)
    set_aside: list[tuple[Violation, Violation]] = field(default_factory=list)

    @property
    def counted(self) -> list[Violation]:
        aside = {id(v) for v, _ in self.set_aside}
        return [v for v in self.violations if id(v) not in aside]

    @property
    def verdict(self) -> Verdict:
        counted = self.counted
        if any(v.verdict is Verdict.FAIL for v in counted):
            return Verdict.FAIL
        if counted:
            return Verdict.WARNING
        return Verdict.PASS if self.passes else Verdict.SKIPPED


def settle(tallies: dict[str, RuleTally]) -> None:
    """Set aside every violation whose evidence rests on a rule that the
    traffic showed broken by a violation of its own, one that does not in
    turn rest on the first rule (two rules that only accuse each other, as
    servoON's reply and the servo bit do when the bit never follows, both
    stand: the traffic cannot tell which one broke)."""
    for rule_id, tally in tallies.items():
        tally.set_aside = []
        for v in tally.violations:
            for other in v.rests_on:
                shown = next(
                    (
                        w
                        for w in tallies[other].violations
                        if w.verdict is Verdict.FAIL and rule_id not in w.rests_on
                    )
                    if other in tallies
                    else (),
                    None,
                )
                if shown is not None:
                    tally.set_aside.append((v, shown))
                    break
