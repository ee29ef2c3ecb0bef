"""The certification ladder: what one run's evidence gives under every built-in
profile and level, and what each of those rungs still lacks.

A vendor with a half-finished arm runs the suite once and learns the nearest
claim it can make (say ``no-gripper`` at strict) and, for every other rung,
the rules that still stand in the way. The ladder never guesses: a rung's
verdict of a rule differs from the run's only where the evidence shows why.

- **Profiles.** A profile makes operations optional (their ``NOT_IMPLEMENTED``
  reply is then ``not_applicable``) and may leave rules out (``servo-level``
  has no Middle object, so the rules that need one do not apply). A case's
  ``fail`` becomes ``not_applicable`` under another profile only when the
  Judge said it rests on nothing but an operation's ``NOT_IMPLEMENTED`` reply
  (:attr:`Basis.NOT_IMPLEMENTED`) and that profile makes the operation
  optional; a case's ``not_applicable`` that rested on such a reply of an
  operation the run's profile made optional (:attr:`Basis.OPTIONAL`) becomes
  a ``fail`` where the operation is required (spec section 5). Either way the
  case stopped there, as it would have under the other profile. A rule a
  profile does not apply is ``not_applicable`` under it, whatever the run
  found.
- **Levels.** A warning of a lenient run is a ``fail`` at strict (it passed
  only leniently). A ``fail`` of a strict run that the Judge marked as the
  strict reading of a Ruling whose lenient alternative held
  (:attr:`Basis.LENIENT`) is a warning at lenient, but *unconfirmed*: the case
  stopped there at strict, so the rest of it was never judged; such a rule
  is listed as lacking until a lenient run confirms it. Only strict certifies
  (spec section 5): a lenient rung *holds* when the run would be conformant
  at lenient with nothing else missing, and never certifies.
- **What else a certificate needs** (a complete run, every rule selected,
  not ``--quick``, every opt-in given) is the same for every rung, said by
  :func:`conformance.spec.verdicts.summarise` for each.

- **Blocked cases.** A case left in ``error`` because an operation's
  ``NOT_IMPLEMENTED`` reply blocked a precondition it needs
  (:attr:`CaseEvidence.blocked_by`) would run under a profile that allows
  the reply, to an end no one saw: there it is not judged, as a case left out
  for an opt-in (``blocked``; a run with that profile judges it).

What the evidence does not say is taken as it ran (a case that chose what to
send by the profile, as the stateful machine does): a rung may lack more
than a run under that profile would find, never less.

The Judge (``conformance/suite/checks.py``) writes a stop's basis as one
note of its case (:meth:`StopBasis.note`), which report.json keeps with the
case's other notes; :meth:`StopBasis.of_case` reads it back.
"""

from __future__ import annotations

import re
from collections.abc import Collection, Iterable, Sequence
from dataclasses import dataclass, field
from enum import Enum

from conformance.spec.profile import BUILTIN_PROFILES, Profile, load_profile
from conformance.spec.verdicts import (
    LEVELS,
    STANDS_OVER_LEFT_OUT,
    Verdict,
    opt_in_line,
    summarise,
    worst,
)

# -- what a case's stop rests on (written by the Judge) ------------------------


class Basis(str, Enum):
    """What the verdict a case stopped with rests on, when the ladder may
    move it (see the module docstring)."""

    # A fail on nothing but the operation's NOT_IMPLEMENTED reply (required here).
    NOT_IMPLEMENTED = "not_implemented"
    # A not_applicable on the operation's NOT_IMPLEMENTED reply (optional here).
    OPTIONAL = "optional"
    # A fail of a Ruling's strict reading whose lenient alternative held.
    LENIENT = "lenient"
    # A warning of a lenient run: only a Ruling's lenient alternative held
    # (not a stop: the case went on).
    LENIENT_ONLY = "lenient_only"

    @property
    def is_stop(self) -> bool:
        """Whether it explains the verdict a case stopped with (the Judge
        keeps only its last stop's basis)."""
        return self is not Basis.LENIENT_ONLY


# The verdict each basis explains: a note whose case gave another is stale.
_VERDICT_OF = {
    Basis.NOT_IMPLEMENTED: Verdict.FAIL,
    Basis.OPTIONAL: Verdict.NOT_APPLICABLE,
    Basis.LENIENT: Verdict.FAIL,
    Basis.LENIENT_ONLY: Verdict.WARNING,
}
_NOTE_TEXT = {
    Basis.NOT_IMPLEMENTED: "basis: the fail rests on the NOT_IMPLEMENTED reply "
    "of {op} alone",
    Basis.OPTIONAL: "basis: not_applicable rests on the NOT_IMPLEMENTED reply "
    "of {op}, optional here",
    Basis.LENIENT: "basis: the fail is a Ruling's strict reading; its lenient "
    "alternative held",
    Basis.LENIENT_ONLY: "basis: the warning passes only leniently (a fail at strict)",
}
_NOTE_PATTERN = {
    kind: re.compile(
        r"(?P<rule>[A-Z][A-Za-z0-9_.]*): "
        + re.escape(text).replace(re.escape("{op}"), r"(?P<op>[A-Za-z_]\w*)")
        + r"$"
    )
    for kind, text in _NOTE_TEXT.items()
}


@dataclass(frozen=True)
class StopBasis:
    """What the verdict a case stopped with for ``rule_id`` rests on."""

    rule_id: str
    kind: Basis
    operation: str | None = None  # for NOT_IMPLEMENTED and OPTIONAL

    def __post_init__(self) -> None:
        needs_op = self.kind in (Basis.NOT_IMPLEMENTED, Basis.OPTIONAL)
        if needs_op != (self.operation is not None):
            raise ValueError(f"a {self.kind.value} basis names an operation iff needed")

    @property
    def verdict(self) -> Verdict:
        """The verdict this basis explains."""
        return _VERDICT_OF[self.kind]

    def note(self) -> str:
        """The case note that carries it (report.json keeps it)."""
        return f"{self.rule_id}: " + _NOTE_TEXT[self.kind].format(op=self.operation)

    @staticmethod
    def parse(note: str) -> StopBasis | None:
        """The basis a note carries, or None for any other note."""
        for kind, pattern in _NOTE_PATTERN.items():
            match = pattern.match(note)
            if match:
                op = match.groupdict().get("op")
                return StopBasis(match["rule"], kind, op)
        return None

    @staticmethod
    def of_case(notes: Iterable[str], verdict: Verdict) -> StopBasis | None:
        """The basis of the verdict a case gave a rule, from the case's
        notes of that rule. The Judge keeps only its last stop's basis, and
        one that explains another verdict is stale (the case stopped later,
        elsewhere, for another reason): it is none."""
        for note in notes:
            basis = StopBasis.parse(note)
            if basis is not None and basis.verdict is verdict:
                return basis
        return None


# -- the evidence of one run ---------------------------------------------------


@dataclass(frozen=True)
class CaseEvidence:
    """What one case gave one rule."""

    case_id: str
    verdict: Verdict
    basis: StopBasis | None = None
    # The opt-in it was left out for (then its verdict is skipped), or None.
    left_out_for: str | None = None
    # The operation whose NOT_IMPLEMENTED reply kept the case from being
    # judged (its verdict is then error: a precondition it needs was unmet).
    blocked_by: str | None = None


@dataclass(frozen=True)
class RuleEvidence:
    """A rule's verdict in the run, and whether its cases decided it.

    ``from_cases`` is false when the verdict was given without them
    (deselected, no case yet, no Middle object, not reached): it then stands
    under every rung, but for a profile that does not apply the rule.
    """

    rule_id: str
    verdict: Verdict
    needs: tuple[str, ...] = ()  # the catalogue's needs ("middle", ...)
    cases: tuple[CaseEvidence, ...] = ()
    from_cases: bool = True
    no_case_yet: bool = False  # the suite has no case for it (skipped)


# -- the ladder ----------------------------------------------------------------

# What a rung may lack, in the order they are listed when equally long.
FAIL_LACK = "fail"
ERROR_LACK = "error"
NO_CASE_LACK = "no case"
UNCONFIRMED_LACK = "unconfirmed"  # passes leniently where its strict case stopped
# Not judged: a NOT_IMPLEMENTED reply the rung's profile allows blocked its case.
BLOCKED_LACK = "blocked"
LACK_ORDER = (FAIL_LACK, ERROR_LACK, NO_CASE_LACK, UNCONFIRMED_LACK, BLOCKED_LACK)
# A rule skipped for want of an opt-in lacks "needs OPTION".
NEEDS_PREFIX = "needs "


@dataclass(frozen=True)
class Lack:
    what: str  # one of LACK_ORDER, or "needs --operator", ...
    rules: tuple[str, ...]

    def to_json(self) -> dict:
        return {"what": self.what, "rules": list(self.rules)}


@dataclass(frozen=True)
class Rung:
    """One built-in profile at one level, as this run's evidence has it."""

    profile: str
    level: str
    certifiable: bool  # only ever at strict
    conformant: bool
    holds: bool  # strict: certifiable; lenient: conformant, nothing else missing
    lacks: tuple[Lack, ...]  # shortest first
    # The verdicts its cases' bases change from the run's.
    changed: dict[str, Verdict] = field(default_factory=dict)
    # The rules it does not apply (not_applicable under it), that the run
    # gave another verdict.
    not_applied: tuple[str, ...] = ()
    not_certifiable_because: tuple[str, ...] = ()

    @property
    def lacking(self) -> int:
        return sum(len(lack.rules) for lack in self.lacks)

    def to_json(self) -> dict:
        return {
            "profile": self.profile,
            "level": self.level,
            "holds": self.holds,
            "certifiable": self.certifiable,
            "conformant": self.conformant,
            "lacks": [lack.to_json() for lack in self.lacks],
            "changed": {rule: v.value for rule, v in self.changed.items()},
            "not_applied": list(self.not_applied),
            "not_certifiable_because": list(self.not_certifiable_because),
        }


@dataclass(frozen=True)
class Ladder:
    profile: str  # the run's own profile and level
    level: str
    rungs: tuple[Rung, ...]  # built-in profiles in order, strict then lenient

    @property
    def nearest(self) -> Rung:
        """The most demanding rung that holds (strict before lenient, then
        the built-ins in order); where none holds, the one lacking least."""
        holding = [r for r in self.rungs if r.holds]
        if holding:
            return min(holding, key=self._rank)
        return min(self.rungs, key=lambda r: (r.lacking, self._rank(r)))

    def by_distance(self) -> list[Rung]:
        """Every rung, those lacking least first."""
        return sorted(self.rungs, key=lambda r: (not r.holds, r.lacking, self._rank(r)))

    def _rank(self, rung: Rung) -> tuple[int, int]:
        return (LEVELS.index(rung.level), BUILTIN_PROFILES.index(rung.profile))

    def to_json(self) -> dict:
        nearest = self.nearest
        return {
            "from": {"profile": self.profile, "level": self.level},
            "nearest": {
                "profile": nearest.profile,
                "level": nearest.level,
                "holds": nearest.holds,
            },
            "rungs": [rung.to_json() for rung in self.rungs],
        }


def build_ladder(
    rules: Sequence[RuleEvidence],
    *,
    profile: str,
    level: str,
    always_optional: Collection[str] = (),
    completed: bool,
    narrowed: bool,
    quick: bool,
    profiles: Sequence[Profile] | None = None,
) -> Ladder:
    """The ladder of a run made at ``level`` with ``profile`` (its name).

    ``always_optional``: the operations every profile leaves optional for
    this arm (the gripper operations of an arm without a gripper).
    ``profiles``: the rungs' profiles, the built-ins by default.
    """
    if level not in LEVELS:
        raise ValueError(f"level must be one of {', '.join(LEVELS)}, not {level!r}")
    chosen = (
        list(profiles)
        if profiles is not None
        else [load_profile(name) for name in BUILTIN_PROFILES]
    )
    rungs = []
    for rung_level in LEVELS:
        for rung_profile in chosen:
            optional = frozenset(rung_profile.optional_operations) | frozenset(
                always_optional
            )
            rungs.append(
                _rung(
                    rules,
                    rung_profile,
                    optional,
                    rung_level,
                    completed=completed,
                    narrowed=narrowed,
                    quick=quick,
                )
            )
    return Ladder(profile, level, tuple(rungs))


def _case_verdict(
    case: CaseEvidence, optional: frozenset[str], level: str
) -> tuple[Verdict, bool]:
    """The case's verdict under the rung, and whether it is unconfirmed."""
    verdict, basis = case.verdict, case.basis
    if case.left_out_for is not None:
        return verdict, False
    if basis is not None and basis.verdict is verdict:
        if basis.kind is Basis.NOT_IMPLEMENTED and basis.operation in optional:
            return Verdict.NOT_APPLICABLE, False
        if basis.kind is Basis.OPTIONAL and basis.operation not in optional:
            return Verdict.FAIL, False
        if basis.kind is Basis.LENIENT and level == "lenient":
            return Verdict.WARNING, True
        if basis.kind is Basis.LENIENT_ONLY and level == "strict":
            return Verdict.FAIL, False
    return verdict, False


def applies(profile: Profile, needs: Collection[str]) -> bool:
    """Whether a rule that needs ``needs`` applies under ``profile``."""
    return profile.has_middle or "middle" not in needs


@dataclass(frozen=True)
class _Judged:
    """A rule's verdict under a rung, and what it still waits for."""

    verdict: Verdict
    needs: tuple[str, ...] = ()  # the opt-ins whose cases were left out
    unconfirmed: bool = False  # a warning only where its strict case stopped
    blocked: bool = False  # a case blocked by a reply the profile allows


def _rule_verdict(
    rule: RuleEvidence, profile: Profile, optional: frozenset[str], level: str
) -> _Judged:
    if not applies(profile, rule.needs):
        return _Judged(Verdict.NOT_APPLICABLE)
    if not rule.from_cases:
        return _Judged(rule.verdict)
    judged: list[Verdict] = []
    unconfirmed = False
    left_out: list[str] = []
    blocked = False
    for case in rule.cases:
        if case.left_out_for is not None:
            left_out.append(case.left_out_for)
            continue
        if case.verdict is Verdict.ERROR and case.blocked_by in optional:
            # The rung's profile lets the precondition be had: the case would
            # run, to an end no one saw. Like a case left out, it is not judged.
            blocked = True
            continue
        verdict, unsure = _case_verdict(case, optional, level)
        judged.append(verdict)
        unconfirmed = unconfirmed or unsure
    found = worst(judged)
    if (left_out or blocked) and found not in STANDS_OVER_LEFT_OUT:
        return _Judged(Verdict.SKIPPED, tuple(dict.fromkeys(left_out)), False, blocked)
    return _Judged(found, (), unconfirmed and found is Verdict.WARNING)


def _rung(
    rules: Sequence[RuleEvidence],
    profile: Profile,
    optional: frozenset[str],
    level: str,
    *,
    completed: bool,
    narrowed: bool,
    quick: bool,
) -> Rung:
    verdicts: dict[str, Verdict] = {}
    groups: dict[str, list[str]] = {}
    changed: dict[str, Verdict] = {}
    not_applied = []
    caseless = []
    for rule in rules:
        judged = _rule_verdict(rule, profile, optional, level)
        verdict = judged.verdict
        verdicts[rule.rule_id] = verdict
        if verdict is rule.verdict:
            pass
        elif not applies(profile, rule.needs):
            not_applied.append(rule.rule_id)
        else:
            changed[rule.rule_id] = verdict
        if rule.no_case_yet:
            caseless.append(rule.rule_id)
        kinds = [NEEDS_PREFIX + option for option in judged.needs]
        if verdict is Verdict.FAIL:
            kinds.append(FAIL_LACK)
        elif verdict is Verdict.ERROR:
            kinds.append(ERROR_LACK)
        elif verdict is Verdict.SKIPPED and rule.no_case_yet:
            kinds.append(NO_CASE_LACK)
        if judged.unconfirmed:
            kinds.append(UNCONFIRMED_LACK)
        if judged.blocked:
            kinds.append(BLOCKED_LACK)
        for kind in kinds:
            groups.setdefault(kind, []).append(rule.rule_id)
    summary = summarise(
        verdicts,
        completed=completed,
        level=level,
        narrowed=narrowed,
        quick=quick,
        rules_without_case=caseless,
    )
    reasons = list(summary.not_certifiable_because)
    # In the options' order by name, as the run's summary says them.
    waiting = {
        kind[len(NEEDS_PREFIX) :]: len(ids)
        for kind, ids in sorted(groups.items())
        if kind.startswith(NEEDS_PREFIX)
    }
    need = opt_in_line(waiting)
    if need is not None:
        reasons.append(need)
    lacks = tuple(
        Lack(kind, tuple(ids))
        for kind, ids in sorted(
            groups.items(), key=lambda kv: (len(kv[1]), _order(kv[0]))
        )
    )
    unconfirmed = UNCONFIRMED_LACK in groups
    if unconfirmed:
        n = len(groups[UNCONFIRMED_LACK])
        reasons.append(
            f"{n} rule{'s pass' if n != 1 else ' passes'} leniently only where "
            "its strict case stopped; the rest of that case was not judged "
            "(a run at --level lenient judges it)."
        )
    blocked = BLOCKED_LACK in groups
    if blocked:
        n = len(groups[BLOCKED_LACK])
        reasons.append(
            f"{n} rule{'s were' if n != 1 else ' was'} not judged: a NOT_IMPLEMENTED "
            f"reply that {profile.name} allows blocked {'their' if n != 1 else 'its'} "
            f"case (a run with --profile {profile.name} judges "
            f"{'them' if n != 1 else 'it'})."
        )
    unjudged = bool(waiting) or unconfirmed or blocked
    certifiable = summary.certifiable and not unjudged
    # Everything a certificate needs but the level (only strict certifies).
    otherwise = (
        summarise(
            verdicts,
            completed=completed,
            level="strict",
            narrowed=narrowed,
            quick=quick,
            rules_without_case=caseless,
        ).certifiable
        and not unjudged
    )
    return Rung(
        profile=profile.name,
        level=level,
        certifiable=certifiable,
        conformant=summary.conformant and not unconfirmed and not blocked,
        holds=otherwise,
        lacks=lacks,
        changed=changed,
        not_applied=tuple(not_applied),
        not_certifiable_because=tuple(reasons),
    )


def _order(kind: str) -> int:
    return LACK_ORDER.index(kind) if kind in LACK_ORDER else len(LACK_ORDER)
