"""The protocol verifier's reports: report.json, report.html and the terminal.

Live (the proxy's judge process) and offline (``jara-conform verify``) alike:
:func:`verifier_report` builds report.json from a :class:`Verifier` (with
``json_report.build_verifier``), :func:`publish_verdicts` writes it and
report.html (:func:`write_verifier_reports`) and prints the summary
(:func:`summary_lines`); :class:`FindingPrinter` prints each finding as it
comes; :func:`exit_status` is the verifier's exit status.
"""

from __future__ import annotations

import sys
from collections import Counter
from pathlib import Path

from conformance.report import REPORT_HTML, REPORT_JSON
from conformance.report.json_report import build_verifier, write_json
from conformance.spec.rules import load_catalogue
from conformance.spec.verdicts import Verdict
from conformance.verifier import (
    CLIENT_FINDINGS,
    JUDGED_RULES,
    ClientFinding,
    Finding,
    Verifier,
)

# Client findings per kind the report lists one by one.
LISTED_CLIENT_FINDINGS_PER_KIND = 10
# Client findings printed per kind as they happen; the report counts them all.
PRINTED_CLIENT_FINDINGS_PER_KIND = 3
EXIT_CLEAN = 0
EXIT_VIOLATIONS = 1


def client_findings_json(verifier: Verifier) -> dict:
    kinds = {}
    for kind, count in verifier.client_counts.items():
        basis, meaning = CLIENT_FINDINGS[kind]
        first = [f for f in verifier.client_findings if f.kind == kind]
        kinds[kind] = {
            "basis": basis,
            "meaning": meaning,
            "count": count,
            "first": [f.to_json() for f in first[:LISTED_CLIENT_FINDINGS_PER_KIND]],
        }
    return {"count": sum(verifier.client_counts.values()), "kinds": kinds}


def verifier_report(
    verifier: Verifier,
    *,
    target: dict,
    started: str,
    duration_s: float,
    completed: bool,
    source: dict,
    abort_reason: str | None = None,
) -> dict:
    """report.json of a verifier run (live or offline): the same builder."""
    ids = load_catalogue().ids()
    violations = verifier.violations()
    return build_verifier(
        rules=verifier.rule_entries(ids),
        target=target,
        level=verifier.level,
        started=started,
        duration_s=duration_s,
        completed=completed,
        verifier={
            **source,
            "calls": verifier.calls,
            "unreadable_calls": verifier.unreadable,
            "exercised": len(verifier.exercised),
            "exercised_rules": verifier.exercised,
            "judgeable_rules": len(JUDGED_RULES),
            "violations": sum(v.verdict is Verdict.FAIL for v in violations),
            "warnings": sum(v.verdict is Verdict.WARNING for v in violations),
            "replies_not_judged": verifier.not_judged,
            "timeout_scale": verifier.timeout_scale,
            "feedback_noise": verifier.feedback_noise,
        },
        client_findings=client_findings_json(verifier),
        abort_reason=abort_reason,
    )


def summary_lines(report: dict) -> list[str]:
    """What the terminal says at the end of a verifier run."""
    summary = report["summary"]
    counts = summary["counts"]
    lines = [
        f"verifier: {report['verifier']['calls']} calls judged; the traffic "
        f"exercised {summary['exercised']} of {len(report['rules'])} rules: "
        f"{counts['pass']} pass, {counts['fail']} fail, {counts['warning']} warning",
    ]
    for rule in report["rules"]:
        if rule["verdict"] in ("fail", "warning"):
            lines.append(f"  {rule['verdict']:<8} {rule['id']}")
    findings = report["client_findings"]
    if findings["count"]:
        lines.append(f"client findings: {findings['count']}")
        for kind, item in findings["kinds"].items():
            lines.append(f"  {item['count']:>5} {kind}")
    lines.append(
        "a verifier report judges only the traffic it saw: it claims no "
        "conformance (run jara-conform run for that)"
    )
    return lines


def exit_status(report: dict) -> int:
    return EXIT_VIOLATIONS if report["summary"]["counts"]["fail"] else EXIT_CLEAN


class FindingPrinter:
    """Prints findings as they come: every violation, the first
    ``PRINTED_CLIENT_FINDINGS_PER_KIND`` client findings of each kind, then
    one line saying the rest of that kind are counted in the report."""

    def __init__(self, say) -> None:
        self.say = say
        self.shown: Counter[str] = Counter()

    def __call__(self, finding: Finding) -> None:
        if not isinstance(finding, ClientFinding):
            self.say(finding.line())
            return
        shown = self.shown[finding.kind]
        self.shown[finding.kind] += 1
        if shown < PRINTED_CLIENT_FINDINGS_PER_KIND:
            self.say(finding.line())
        elif shown == PRINTED_CLIENT_FINDINGS_PER_KIND:
            self.say(
                f"client {finding.kind}: further findings of this kind are "
                "counted in the report"
            )


def publish_verdicts(report: dict, records: list[dict], folder: Path, say) -> None:
    """Write report.json and report.html into ``folder``, then print the
    summary and where the reports are (``say(text)``). Raises ``OSError``."""
    write_verifier_reports(report, records, folder)
    for line in summary_lines(report):
        say(line)
    say(f"reports: {folder}")


def write_verifier_reports(
    report: dict, records: list[dict], folder: Path
) -> list[Path]:
    """report.json and report.html of the protocol verifier (``report`` from
    ``json_report.build_verifier``); a broken HTML writer is said on stderr."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = [write_json(report, folder / REPORT_JSON)]
    try:
        # The proxy's judge imports this module before it answers ready.
        # lazy: jinja2 (the HTML templates) only once a report is written
        from conformance.report.html import write_html

        paths.append(write_html(report, records, folder / REPORT_HTML))
    except Exception as exc:  # noqa: BLE001 - report.json is written already
        print(
            f"jara-conformance: could not write {REPORT_HTML}: "
            f"{type(exc).__name__}: {exc}",
            file=sys.stderr,
        )
    return paths
