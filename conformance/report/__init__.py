"""The report writers: one module per format, all fed from the same results.

Writers never call the arm: they read the session (options, ManipInfo, the
recorded calls) and the per-rule results. The plugin calls, in this order:

- :func:`open_trace` when the run starts (``trace.mcap`` grows as it goes),
  :func:`trace_target` once ManipInfo is known, :func:`trace_case` when each
  case ends;
- :func:`judge_expectations` and :func:`write_all` at the end.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from conformance import __version__
from conformance.report.json_report import RULE_PLACEHOLDER, build, write_json
from conformance.spec.verdicts import Summary
from conformance.suite.results import RuleResult
from conformance.suite.session import CaseResult, Session

REPORT_JSON = "report.json"
JUNIT_XML = "junit.xml"
REPORT_HTML = "report.html"
TRACE_MCAP = "trace.mcap"


def run_metadata(run: Session) -> dict:
    """What the trace says of the run before any case ran."""
    from conformance.report.terminal import rerun_command

    options = run.options
    profile = options.profile
    return {
        "suite_version": __version__,
        "started": run.started_wall,
        "common": options.common_ref,
        "middle": options.middle_ref or "",
        "level": options.level,
        "profile": profile.name if profile else "full",
        "optional": sorted(profile.optional_operations) if profile else [],
        "seed": options.seed,
        "quick": options.quick,
        "rules": list(options.include),
        "exclude_rules": list(options.exclude),
        "timeout_scale": options.timeout_scale,
        "selected_rules": sorted(run.selected_rules),
        "rerun_template": rerun_command(run, RULE_PLACEHOLDER),
    }


def open_trace(run: Session) -> None:
    """Start ``trace.mcap`` in the report directory and record into it."""
    from conformance.report.mcap_trace import TraceWriter

    folder = run.options.report_dir
    if folder is None or run.trace is not None:
        return
    try:
        writer = TraceWriter(folder / TRACE_MCAP, run_metadata(run))
    except OSError as exc:
        print(
            f"jara-conformance: cannot write {folder / TRACE_MCAP}: {exc.strerror}",
            file=sys.stderr,
        )
        return
    run.trace = writer
    run.recorder.subscribe(writer)


def trace_target(run: Session) -> None:
    if run.trace is not None and run.manip_info is not None:
        run.trace.add_metadata("jara.target", {"manip_info": run.manip_info})


def trace_case(run: Session, result: CaseResult) -> None:
    if run.trace is None:
        return
    run.trace.add_case(
        {
            "case_id": result.case_id,
            "nodeid": result.nodeid,
            "duration_s": result.duration_s,
            "operations": list(result.operations),
            "outcomes": {
                rule: {"verdict": verdict.value, "message": message}
                for rule, (verdict, message) in result.outcomes.items()
            },
        },
        time.time(),
    )


def judge_expectations(run: Session, table: list[RuleResult]) -> None:
    """Set ``run.expectation_result`` when the run was given ``--expect``."""
    from conformance.report.expectations import evaluate

    if run.expectations is None:
        return
    rules = {r.rule_id: (r.verdict.value, r.reason) for r in table}
    run.expectation_result = evaluate(
        run.expectations, rules, str(run.options.expect_file)
    )


def write_all(run: Session, table: list[RuleResult], summary: Summary) -> list[Path]:
    """Write every report of the run into its report directory.

    report.json first (it is what the others are built from), then the
    trace is closed with it attached, then junit.xml, report.html and, with
    ``--package``, the certification package. A writer that breaks is said
    on stderr and the others are still written.
    """
    folder = run.options.report_dir
    assert folder is not None
    folder.mkdir(parents=True, exist_ok=True)
    report = build(run, table, summary)
    paths = [write_json(report, folder / REPORT_JSON)]
    records = [record.to_json() for record in run.recorder.records]
    if run.trace is not None:
        run.trace.close(report)
    for name, write in (
        (JUNIT_XML, lambda path: _junit(report, path)),
        (REPORT_HTML, lambda path: _html(report, records, path)),
    ):
        try:
            paths.append(write(folder / name))
        except Exception as exc:  # noqa: BLE001 - one broken writer, not all
            print(
                f"jara-conformance: could not write {name}: "
                f"{type(exc).__name__}: {exc}",
                file=sys.stderr,
            )
    if run.trace is not None:
        paths.append(run.trace.path)
    if run.options.package:
        from conformance.report.package import write_package

        paths.append(write_package(folder, report))
    return paths


def _junit(report: dict, path: Path) -> Path:
    from conformance.report.junit import write_junit

    return write_junit(report, path)


def _html(report: dict, records: list[dict], path: Path) -> Path:
    from conformance.report.html import write_html

    return write_html(report, records, path)


def write_verifier_reports(
    report: dict, records: list[dict], folder: Path
) -> list[Path]:
    """report.json and report.html of the protocol verifier (``report`` from
    ``json_report.build_verifier``); a broken HTML writer is said on stderr."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = [write_json(report, folder / REPORT_JSON)]
    try:
        paths.append(_html(report, records, folder / REPORT_HTML))
    except Exception as exc:  # noqa: BLE001 - report.json is written already
        print(
            f"jara-conformance: could not write {REPORT_HTML}: "
            f"{type(exc).__name__}: {exc}",
            file=sys.stderr,
        )
    return paths
