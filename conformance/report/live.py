"""The report writers at work during a run: the pytest plugin of the report layer.

It answers the suite's hooks (:mod:`conformance.suite.hooks`) and keeps its
own state, a :class:`LiveReports` in the pytest config's stash, never in the
run's session:

- ``pytest_jara_run_configured``: load the ``--expect`` file (bad input stops the run
  before anything is called);
- ``pytest_jara_run_started``: open ``trace.mcap`` in the report directory (it grows
  as the run goes); ``pytest_jara_target_known``: note ManipInfo in it;
- ``pytest_jara_case_finished``: print the case's line and add it to the trace;
- ``pytest_jara_run_finished``: judge the known deviations, write every report, print
  the summary.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from conformance import __version__
from conformance.link.records import CallRecord
from conformance.report import JUNIT_XML, REPORT_HTML, REPORT_JSON, TRACE_MCAP, terminal
from conformance.report.expectations import (
    Expectation,
    ExpectationResult,
    ExpectationsError,
    evaluate,
    load_expectations,
    terminal_lines,
)
from conformance.report.figure_worker import FigureJob, FigureWorker
from conformance.report.html import NOT_PASSED, FigureBudget, write_html
from conformance.report.json_report import build, write_json
from conformance.report.mcap_trace import TraceWriter
from conformance.report.panels import SETTINGS_OPERATIONS
from conformance.report.rerun import RULE_PLACEHOLDER, rerun_command
from conformance.spec.verdicts import Summary, worst
from conformance.suite import console
from conformance.suite.results import RuleResult
from conformance.suite.session import CaseResult, Session


@dataclass
class LiveReports:
    """What the writers hold while a run goes: the loaded ``--expect`` entries,
    what they came to, the trace writer, and the paths written at the end."""

    expectations: list[Expectation] | None = None
    expectation_result: ExpectationResult | None = None
    trace: TraceWriter | None = None
    paths: list[Path] = field(default_factory=list)
    # The target is ready (the header was printed); case nodeid -> (n, N).
    ready: bool = False
    numbers: dict[str, tuple[int, int]] = field(default_factory=dict)
    # What could not be written, and why (``jara-conform run`` exits 2 with it).
    write_errors: list[str] = field(default_factory=list)
    # The figures of report.html, drawn while the run goes (None: no report
    # directory), which cases get one, and the settings calls seen so far
    # (the context a figure needs) up to record number ``scanned``.
    figures: FigureWorker | None = None
    budget: FigureBudget = field(default_factory=FigureBudget)
    settings: list[dict] = field(default_factory=list)
    scanned: int = 0


LIVE_KEY = pytest.StashKey[LiveReports]()


def live_reports(config: pytest.Config) -> LiveReports | None:
    """The writers' state of the run of ``config`` (None before it began)."""
    return config.stash.get(LIVE_KEY, None)


def pytest_jara_run_configured(config: pytest.Config, run: Session) -> None:
    live = LiveReports()
    config.stash[LIVE_KEY] = live
    if run.options.expect_file is not None:
        try:
            live.expectations = load_expectations(run.options.expect_file)
        except ExpectationsError as exc:
            raise pytest.UsageError(str(exc)) from exc


def pytest_jara_run_started(config: pytest.Config, run: Session) -> None:
    """Start ``trace.mcap`` in the report directory and record into it."""
    live = config.stash[LIVE_KEY]
    terminal.activity("connecting to the target")
    folder = run.options.report_dir
    if folder is None or live.trace is not None:
        return
    try:
        writer = TraceWriter(folder / TRACE_MCAP, run_metadata(run))
    except OSError as exc:
        print(
            f"jara-conformance: cannot write {folder / TRACE_MCAP}: {exc.strerror}",
            file=sys.stderr,
        )
        return
    live.trace = writer
    run.recorder.subscribe(writer.queue)
    live.figures = FigureWorker()


def pytest_jara_target_known(config: pytest.Config, run: Session) -> None:
    terminal.activity_done()
    trace = config.stash[LIVE_KEY].trace
    if trace is not None and run.manip_info is not None:
        trace.add_metadata("jara.target", {"manip_info": run.manip_info})


def pytest_jara_target_ready(config: pytest.Config, run: Session) -> None:
    """Print the seed, level, profile and target as the run goes on."""
    config.stash[LIVE_KEY].ready = True
    terminal.run_header(run)
    terminal.activity("collecting the cases")


def pytest_collection(session: pytest.Session) -> None:
    live = live_reports(session.config)
    if live is not None and not live.ready:
        terminal.activity_done()  # the run could not start: nothing runs now


def pytest_jara_case_started(
    config: pytest.Config,
    run: Session,
    case_id: str,
    nodeid: str,
    rule_ids: tuple[str, ...],
    number: int,
    total: int,
) -> None:
    config.stash[LIVE_KEY].numbers[nodeid] = (number, total)
    terminal.case_started(case_id, rule_ids, number, total)


def pytest_jara_case_finished(
    config: pytest.Config, run: Session, result: CaseResult
) -> None:
    number, total = config.stash[LIVE_KEY].numbers.get(result.nodeid, (0, 0))
    terminal.case_line(result, number, total)
    live = config.stash[LIVE_KEY]
    if live.trace is not None:
        live.trace.add_case(case_entry(result), time.time())
    if live.figures is not None:
        _draw_while_running(live, run, result)


def _draw_while_running(live: LiveReports, run: Session, result: CaseResult) -> None:
    """Hand the case to the figure worker if report.html will show it."""
    records = run.recorder.records
    new, live.scanned = records[live.scanned :], len(records)
    context = None
    for record in new:
        if context is None and record.case_id == result.case_id:
            context = list(live.settings)
        if (
            isinstance(record, CallRecord)
            and record.code == 0
            and record.op in SETTINGS_OPERATIONS
        ):
            live.settings.append(record.to_json())
    if not result.outcomes:
        return
    verdict = worst(v for v, _msg in result.outcomes.values()).value
    if not live.budget.wants(verdict, result.operations, live.figures.empty):
        return
    own = run.recorder.of_case(result.case_id)
    if not own:
        return
    unpassed = tuple(
        rule for rule, (v, _msg) in result.outcomes.items() if v.value in NOT_PASSED
    )
    live.figures.submit(
        FigureJob(
            result.case_id,
            own,
            live.settings if context is None else context,
            run.manip_info,
            unpassed,
        )
    )


def pytest_jara_run_finished(
    config: pytest.Config, run: Session, table: list[RuleResult], summary: Summary
) -> None:
    live = config.stash[LIVE_KEY]
    if live.expectations is not None:
        rules = {r.rule_id: (r.verdict.value, r.reason) for r in table}
        live.expectation_result = evaluate(
            live.expectations, rules, str(run.options.expect_file)
        )
    if run.options.report_dir:
        if not terminal.could_not_start(run):
            terminal.line(f"writing the reports to {run.options.report_dir}")
        try:
            live.paths = write_all(run, table, summary, live)
        except OSError as exc:  # live.paths holds what was written before it
            path = exc.filename2 or exc.filename  # a rename names its target 2nd
            where = f" ({path})" if path else ""
            live.write_errors.append(f"{exc.strerror or exc}{where}")
    terminal.summary(run, table, summary, live.paths)
    if live.expectation_result is not None:
        for text in terminal_lines(live.expectation_result):
            console.line(text)


def run_metadata(run: Session) -> dict:
    """What the trace says of the run before any case ran."""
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


def case_entry(result: CaseResult) -> dict:
    """A case as the trace's /jara/case channel holds it."""
    return {
        "case_id": result.case_id,
        "nodeid": result.nodeid,
        "duration_s": result.duration_s,
        "operations": list(result.operations),
        "outcomes": {
            rule: {"verdict": verdict.value, "message": message}
            for rule, (verdict, message) in result.outcomes.items()
        },
    }


def write_all(
    run: Session, table: list[RuleResult], summary: Summary, live: LiveReports
) -> list[Path]:
    """Write every report of the run into its report directory.

    report.json first (it is what the others are built from), then the
    trace is closed with it attached, then junit.xml, report.html and, with
    ``--package``, the certification package. A writer that breaks is said
    on stderr and the others are still written.
    """
    folder = run.options.report_dir
    assert folder is not None
    folder.mkdir(parents=True, exist_ok=True)
    shown = not terminal.could_not_start(run)
    if shown:
        terminal.activity(f"writing {REPORT_JSON} and {TRACE_MCAP}")
    report = build(run, table, summary, live.expectation_result)
    paths = live.paths = [write_json(report, folder / REPORT_JSON)]
    records = [record.to_json() for record in run.recorder.records]
    if live.trace is not None:
        live.trace.close(report)
    drawn = None
    if live.figures is not None:
        # Interrupted: no plots at all (the run must end at once).
        drawn = live.figures.finish() if not run.interrupted else None
        live.figures.stop()
    for name, write in (
        (JUNIT_XML, lambda path: _junit(report, path)),
        # Interrupted: at once, without the plots (matplotlib takes seconds).
        (
            REPORT_HTML,
            lambda path: _html(report, records, path, not run.interrupted, drawn),
        ),
    ):
        if shown:
            terminal.activity(f"writing {name}")
        try:
            paths.append(write(folder / name))
        except Exception as exc:  # noqa: BLE001 - one broken writer, not all
            live.write_errors.append(f"{name}: {type(exc).__name__}: {exc}")
    if live.trace is not None:
        paths.append(live.trace.path)
    if run.options.package:
        # lazy: only --package runs need the archive writer
        from conformance.report.package import write_package

        if shown:
            terminal.activity("writing the certification package")
        paths.append(write_package(folder, report))
    return paths


def _junit(report: dict, path: Path) -> Path:
    # lazy: this plugin loads in every pytest run; the writer only at a run's end
    from conformance.report.junit import write_junit

    return write_junit(report, path)


def _html(
    report: dict, records: list[dict], path: Path, plots: bool, drawn: dict | None
) -> Path:
    note = "" if plots else "no plots: the run was interrupted"
    return write_html(report, records, path, note, plots, drawn)


def pytest_unconfigure(config: pytest.Config) -> None:
    """The figure worker never outlives the run (a run that could not start,
    an internal error)."""
    live = live_reports(config)
    if live is not None and live.figures is not None:
        live.figures.stop()
