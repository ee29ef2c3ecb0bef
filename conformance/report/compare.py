"""``jara-conform compare A B``: which rules changed verdict from run A to B.

A and B are report directories or report.json files (or finished traces,
which carry their report); two fleet reports are compared by
:mod:`conformance.fleet.compare`, and ``jara-conform compare`` chooses
between the two (:mod:`conformance.cli.compare`). A change is
*worse* when a rule moved to a more
serious verdict (pass or not judged -> warning -> fail or error), or when B
did not complete where A did, or B is not conformant where A was; then the
exit status is 1. A rule that lost its judgement (pass -> skipped) is shown
as less covered but is not worse. 0 when nothing got worse, 2 bad input.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from conformance.report import REPORT_JSON, TRACE_MCAP
from conformance.report.json_report import ReportError, load_report
from conformance.report.mcap_trace import TraceError, read_trace
from conformance.suite import console

EXIT_WORSE = 1
EXIT_USAGE = 2
# How serious a verdict is for a comparison: higher is worse.
SEVERITY = {
    "pass": 0,
    "not_applicable": 0,
    "skipped": 0,
    "warning": 1,
    "error": 2,
    "fail": 2,
}
JUDGED = ("pass", "warning", "fail", "error")


@dataclass
class Change:
    rule_id: str
    before: str | None  # None: the rule is not in that report
    after: str | None
    kind: str  # "worse", "better", "less covered", "more covered", "changed"


def _load(source: str | Path) -> dict:
    path = Path(source)
    if path.is_dir():
        if (path / REPORT_JSON).is_file():
            return load_report(path / REPORT_JSON)
        if not (path / TRACE_MCAP).is_file():
            raise ReportError(f"{path} holds neither {REPORT_JSON} nor {TRACE_MCAP}")
        path = path / TRACE_MCAP
    if path.suffix == ".mcap" and path.is_file():
        try:
            trace = read_trace(path)
        except TraceError as exc:
            raise ReportError(str(exc)) from exc
        if trace.report is None:
            raise ReportError(
                f"{path} holds no report (its run did not finish): rebuild one "
                "with 'jara-conform report' first"
            )
        return trace.report
    return load_report(path)


def change_kind(before: str | None, after: str | None) -> str:
    """How a verdict's change from ``before`` to ``after`` counts."""
    if before is None or after is None:
        return "changed"
    a, b = SEVERITY.get(before, 0), SEVERITY.get(after, 0)
    if b > a:
        return "worse"
    if b < a:
        return "better"
    if before in JUDGED and after not in JUDGED:
        return "less covered"
    if after in JUDGED and before not in JUDGED:
        return "more covered"
    return "changed"


def compare(a: dict, b: dict) -> tuple[list[Change], list[str]]:
    """The rule changes, and the run-level changes that make B worse."""
    before = {r["id"]: r["verdict"] for r in a["rules"]}
    after = {r["id"]: r["verdict"] for r in b["rules"]}
    changes = []
    for rule_id in list(before) + [r for r in after if r not in before]:
        old, new = before.get(rule_id), after.get(rule_id)
        if old != new:
            changes.append(Change(rule_id, old, new, change_kind(old, new)))
    run_worse = []
    sa, sb = a["summary"], b["summary"]
    if sa.get("completed") and not sb.get("completed"):
        run_worse.append("B did not complete; A did")
    if sa.get("conformant") and not sb.get("conformant"):
        run_worse.append("B is not conformant; A was")
    return changes, run_worse


def change_line(change: Change) -> str:
    """One changed rule as the compare commands print it."""
    kind = change.kind.upper() if change.kind == "worse" else change.kind
    return (
        f"  {kind:<13}{change.rule_id:<18} {change.before or '(absent)'} -> "
        f"{change.after or '(absent)'}"
    )


def compare_runs_command(a_source: str, b_source: str) -> int:
    """Print which rules changed verdict from run A to run B; 1 when B is worse."""
    try:
        a, b = _load(a_source), _load(b_source)
    except ReportError as exc:
        console.line(f"jara-conform compare: {exc}", err=True)
        return EXIT_USAGE
    changes, run_worse = compare(a, b)
    console.line(f"A: {a_source} ({a['started']}, seed {a['seed']}, {a['level']})")
    console.line(f"B: {b_source} ({b['started']}, seed {b['seed']}, {b['level']})")
    if not changes:
        console.line("no rule changed verdict")
    for change in changes:
        console.line(change_line(change))
    for reason in run_worse:
        console.line(f"  {reason}")
    worse = run_worse or any(c.kind == "worse" for c in changes)
    console.line("B is worse than A" if worse else "B is not worse than A")
    return EXIT_WORSE if worse else 0
