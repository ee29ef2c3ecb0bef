"""Known deviations for CI gating: ``jara-conform run --expect FILE``.

The file maps rule ids to the verdict a team expects of its arm, each with a
reason (TOML, or JSON with the same shape)::

    ["MID.FLOW.3"]
    verdict = "fail"
    reason = "pause latches the bit at rest; fixed in firmware 2.4 (ticket 118)"

Against a run's verdicts each entry is one of:

``expected``         the rule got the expected verdict: it does not fail the run
``unexpected_pass``  the rule did better than expected: the run fails, so that
                     the file is updated
``unexpected``       the rule did worse, or failed otherwise: the run fails
``stale``            the rule id is unknown, or the rule was not judged this
                     run for another reason than the selection (no case, not
                     applicable): reported, the file should drop it
``not_checked``      the rule was deselected (``--rules``): said, not judged

A rule that fails or errs with no entry fails the run as it would without
the file. The exit status is :func:`exit_status`.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path

from conformance.spec.verdicts import ORDER, Summary, Verdict

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

# The verdicts a known deviation can expect: anything else is no deviation.
EXPECTABLE = (Verdict.FAIL, Verdict.ERROR, Verdict.WARNING)
BAD = (Verdict.FAIL, Verdict.ERROR)
DESELECTED = "deselected"  # the reason results.py gives a deselected rule
_KEYS = {"verdict", "reason"}
_RANK = {v: i for i, v in enumerate(ORDER)}  # lower is worse

EXPECTED = "expected"
UNEXPECTED_PASS = "unexpected_pass"
UNEXPECTED = "unexpected"
STALE = "stale"
NOT_CHECKED = "not_checked"


class ExpectationsError(ValueError):
    """The expectations file cannot be used (one clear line)."""


@dataclass(frozen=True)
class Expectation:
    rule_id: str
    verdict: Verdict
    reason: str


@dataclass
class EntryOutcome:
    rule_id: str
    expected: str
    actual: str | None  # None for an unknown rule id
    reason: str
    status: str
    note: str = ""


@dataclass
class ExpectationResult:
    """What the file said against what the run found."""

    file: str
    entries: list[EntryOutcome] = field(default_factory=list)
    # Rules that failed or erred with no entry in the file.
    unlisted_failures: list[str] = field(default_factory=list)

    @property
    def gate_passed(self) -> bool:
        """No surprise: every failure expected, no expected failure gone."""
        bad = {UNEXPECTED, UNEXPECTED_PASS}
        return not self.unlisted_failures and not any(
            e.status in bad for e in self.entries
        )

    def by_status(self, status: str) -> list[EntryOutcome]:
        return [e for e in self.entries if e.status == status]

    def for_rule(self, rule_id: str) -> EntryOutcome | None:
        for entry in self.entries:
            if entry.rule_id == rule_id:
                return entry
        return None

    def to_json(self) -> dict:
        return {
            "file": self.file,
            "gate_passed": self.gate_passed,
            "entries": [asdict(e) for e in self.entries],
            "unlisted_failures": list(self.unlisted_failures),
        }

    @classmethod
    def from_json(cls, data: Mapping) -> ExpectationResult:
        return cls(
            file=str(data.get("file", "")),
            entries=[EntryOutcome(**e) for e in data.get("entries", [])],
            unlisted_failures=list(data.get("unlisted_failures", [])),
        )


def load_expectations(path: str | Path) -> list[Expectation]:
    """Read and check the file; :class:`ExpectationsError` says what is wrong."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ExpectationsError(
            f"--expect {path}: cannot read it ({exc.strerror})"
        ) from exc
    try:
        data = json.loads(text) if path.suffix == ".json" else tomllib.loads(text)
    except (ValueError, tomllib.TOMLDecodeError) as exc:
        kind = "JSON" if path.suffix == ".json" else "TOML"
        raise ExpectationsError(f"--expect {path}: not valid {kind}: {exc}") from exc
    if not isinstance(data, dict):
        raise ExpectationsError(f"--expect {path}: expected a table of rule ids")
    out: list[Expectation] = []
    allowed = ", ".join(v.value for v in EXPECTABLE)
    for rule_id, entry in data.items():
        where = f"--expect {path}: entry {rule_id!r}"
        if not isinstance(entry, dict):
            raise ExpectationsError(
                f'{where}: give a table with verdict and reason (["{rule_id}"])'
            )
        stray = sorted(set(entry) - _KEYS)
        if stray:
            raise ExpectationsError(f"{where}: unknown keys {', '.join(stray)}")
        verdict = entry.get("verdict")
        if verdict not in {v.value for v in EXPECTABLE}:
            raise ExpectationsError(
                f"{where}: verdict must be one of {allowed}, not {verdict!r}"
            )
        reason = entry.get("reason")
        if not isinstance(reason, str) or not reason.strip():
            raise ExpectationsError(f"{where}: every entry needs a reason")
        out.append(Expectation(str(rule_id), Verdict(verdict), reason.strip()))
    return out


def evaluate(
    expectations: list[Expectation],
    rules: Mapping[str, tuple[str, str]],
    file: str,
) -> ExpectationResult:
    """Judge the file against ``rules``: rule id -> (verdict, reason)."""
    result = ExpectationResult(file=file)
    listed = set()
    for exp in expectations:
        listed.add(exp.rule_id)
        if exp.rule_id not in rules:
            result.entries.append(
                EntryOutcome(
                    exp.rule_id,
                    exp.verdict.value,
                    None,
                    exp.reason,
                    STALE,
                    "no rule of the spec has this id",
                )
            )
            continue
        verdict_text, why = rules[exp.rule_id]
        actual = Verdict(verdict_text)
        status, note = _status(exp.verdict, actual, why)
        result.entries.append(
            EntryOutcome(
                exp.rule_id, exp.verdict.value, actual.value, exp.reason, status, note
            )
        )
    result.unlisted_failures = [
        rule_id
        for rule_id, (verdict, _) in rules.items()
        if Verdict(verdict) in BAD and rule_id not in listed
    ]
    return result


def _status(expected: Verdict, actual: Verdict, why: str) -> tuple[str, str]:
    if actual is Verdict.SKIPPED and why == DESELECTED:
        return NOT_CHECKED, "the rule was not selected in this run"
    if actual in (Verdict.SKIPPED, Verdict.NOT_APPLICABLE):
        return STALE, f"the rule was not judged ({actual.value}: {why or 'no reason'})"
    if actual is expected:
        return EXPECTED, ""
    if _RANK[actual] > _RANK[expected] and actual not in BAD:
        return UNEXPECTED_PASS, (
            f"expected {expected.value}, got {actual.value}: update the file"
        )
    return UNEXPECTED, f"expected {expected.value}, got {actual.value}"


def exit_status(summary: Summary, result: ExpectationResult | None) -> int:
    """The contract's exit status, with the known deviations taken out.

    2 the run did not complete; else 0 when every failure was expected and no
    expectation was beaten, 1 otherwise. Without a file: 0 conformant, 1 not.
    """
    if not summary.completed:
        return 2
    if result is None:
        return 0 if summary.conformant else 1
    return 0 if result.gate_passed else 1


def terminal_lines(result: ExpectationResult) -> list[str]:
    """What the terminal says of the file at the end of the run."""
    lines = ["", f"expectations ({result.file}):"]
    labels = {
        EXPECTED: "expected",
        UNEXPECTED_PASS: "UNEXPECTED PASS",
        UNEXPECTED: "UNEXPECTED",
        STALE: "stale",
        NOT_CHECKED: "not checked",
    }
    for entry in result.entries:
        actual = entry.actual or "unknown rule"
        text = (
            f"  {labels[entry.status]:<16}{entry.rule_id:<18} expected "
            f"{entry.expected}, got {actual} ({entry.reason})"
        )
        if entry.note and entry.status != EXPECTED:
            text += f": {entry.note}"
        lines.append(text)
    for rule_id in result.unlisted_failures:
        lines.append(f"  {'UNEXPECTED':<16}{rule_id:<18} failed with no entry")
    verdict = "passed" if result.gate_passed else "FAILED"
    lines.append(f"expectations gate: {verdict}")
    return lines
