"""``jara-conform report DIR_OR_TRACE``: rebuild report.html and junit.xml.

From a report directory (``report.json`` and ``trace.mcap``) or a trace
alone. A finished trace carries its report.json; the trace of a run that was
killed carries the verdicts of the cases that ended, from which a report of
an aborted run is made (``completed`` false, every rule not reached an
``error``), so even a dead run leaves a readable report.
"""

from __future__ import annotations

from pathlib import Path

from conformance import __version__
from conformance.report import JUNIT_XML, REPORT_HTML, REPORT_JSON, TRACE_MCAP
from conformance.report.json_report import SCHEMA, ReportError, load_report, write_json
from conformance.report.junit import write_junit
from conformance.report.mcap_trace import Trace, TraceError, read_trace
from conformance.report.rerun import RULE_PLACEHOLDER
from conformance.spec.rules import base_rule_id, load_catalogue
from conformance.spec.verdicts import Verdict, summarise, worst
from conformance.suite import console

EXIT_USAGE = 2
NOT_REACHED = "not reached: the run ended before a case judged this rule"


def _locate(source: Path) -> tuple[Path | None, Path | None]:
    """(report.json, trace.mcap) for a directory or a trace file; None if absent."""
    if source.is_dir():
        json_path, trace_path = source / REPORT_JSON, source / TRACE_MCAP
    elif source.is_file():
        trace_path = source if source.suffix == ".mcap" else None
        json_path = source if source.suffix == ".json" else source.parent / REPORT_JSON
        if trace_path is None:
            trace_path = source.parent / TRACE_MCAP
    else:
        raise ReportError(f"{source}: no such file or directory")
    return (
        json_path if json_path.is_file() else None,
        trace_path if trace_path.is_file() else None,
    )


def report_from_trace(trace: Trace) -> dict:
    """A report.json of an aborted run, from what its trace holds."""
    meta = trace.metadata.get("jara.run")
    if not meta:
        raise ReportError("the trace holds no run metadata (jara.run)")
    catalogue = load_catalogue()
    outcomes: dict[str, list[dict]] = {}
    for case in trace.cases:
        for rule_id, outcome in case.get("outcomes", {}).items():
            try:
                base = base_rule_id(rule_id)
            except KeyError:
                continue
            outcomes.setdefault(base, []).append(
                {
                    "id": case["case_id"],
                    "verdict": outcome["verdict"],
                    "message": outcome.get("message", ""),
                    "duration_s": case.get("duration_s", 0.0),
                    "operations": case.get("operations", []),
                }
            )
    selected = set(meta.get("selected_rules") or catalogue.ids())
    template = meta.get("rerun_template", "")
    rules = []
    for rule in catalogue.rules:
        cases = outcomes.get(rule.id, [])
        entry = {
            "id": rule.id,
            "title": rule.title,
            "section": rule.section,
            "origin": rule.origin,
            "sentence": rule.sentence,
            "operations": list(rule.operations),
            "cases": cases,
        }
        if rule.id not in selected:
            entry["verdict"], entry["message"] = "skipped", "deselected"
        elif cases:
            entry["verdict"] = worst(c["verdict"] for c in cases).value
            if template:
                entry["rerun"] = template.replace(RULE_PLACEHOLDER, rule.id)
        else:
            entry["verdict"], entry["message"] = "error", NOT_REACHED
        rules.append(entry)
    summary = summarise(
        {r["id"]: Verdict(r["verdict"]) for r in rules},
        completed=False,
        level=meta.get("level", "strict"),
        narrowed=bool(meta.get("rules") or meta.get("exclude_rules")),
        quick=bool(meta.get("quick")),
        rules_without_case=[],
    )
    target = trace.metadata.get("jara.target", {})
    failing = [
        r["id"] for r in rules if r["verdict"] in ("fail", "error") and r["cases"]
    ]
    extra = {}
    if template and failing:
        extra["rerun_failures"] = template.replace(RULE_PLACEHOLDER, ",".join(failing))
    return {
        "schema": SCHEMA,
        "suite": {"name": "jara-conformance", "version": meta.get("suite_version")},
        "target": {
            "common": meta.get("common"),
            "middle": meta.get("middle") or None,
            "manip_info": target.get("manip_info"),
        },
        "level": meta.get("level", "strict"),
        "profile": {"name": meta.get("profile"), "optional": meta.get("optional", [])},
        "seed": meta.get("seed"),
        "started": meta.get("started", ""),
        "duration_s": _duration(trace),
        "summary": summary.to_json(),
        "selection": {
            "rules": meta.get("rules", []),
            "exclude_rules": meta.get("exclude_rules", []),
            "quick": bool(meta.get("quick")),
        },
        "abort_reason": "the run ended before it finished (its trace has no "
        "summary); this report was rebuilt from the trace by jara-conform "
        f"report {__version__}",
        "rerun_template": template,
        "rules": rules,
        **extra,
    }


def _duration(trace: Trace) -> float:
    times = [c["t_start"] for c in trace.calls] + [c["t_end"] for c in trace.calls]
    return round(max(times) - min(times), 3) if times else 0.0


def rebuild(source: str | Path, out: str | Path | None = None) -> list[Path]:
    """Write junit.xml and report.html (and report.json when it was missing)."""
    # lazy: the HTML writer's plots import matplotlib; `report --help` needs none
    from conformance.report.html import write_html

    source = Path(source)
    json_path, trace_path = _locate(source)
    trace = read_trace(trace_path) if trace_path else None
    folder = Path(out) if out else (source if source.is_dir() else source.parent)
    folder.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    if json_path is not None:
        report = load_report(json_path)
    elif trace is not None and trace.report is not None:
        report = trace.report
    elif trace is not None:
        report = report_from_trace(trace)
        written.append(write_json(report, folder / REPORT_JSON))
    else:
        raise ReportError(f"{source}: neither a report.json nor a trace.mcap is there")
    records = trace.records() if trace is not None else []
    if trace is None:
        note = "no trace.mcap: calls and plots are not shown"
    elif trace.problem:
        note = trace.problem
    else:
        note = ""
    written.append(write_junit(report, folder / JUNIT_XML))
    written.append(write_html(report, records, folder / REPORT_HTML, note))
    return written


def rebuild_command(source: str, out: str | None) -> int:
    try:
        paths = rebuild(source, out)
    except (ReportError, TraceError) as exc:
        console.line(f"jara-conform report: {exc}", err=True)
        return EXIT_USAGE
    except OSError as exc:
        console.line(f"jara-conform report: {exc}", err=True)
        return EXIT_USAGE
    for path in paths:
        console.line(f"wrote {path}")
    return 0
