"""The fleet reports: ``fleet.json``, ``fleet.html`` and a combined ``junit.xml``.

Built after a fleet run from what the jobs sent back and the report
directories unpacked into ``targets/<name>/``:

- ``fleet.json`` (schema ``jara-conformance/fleet/1``): the fleet, each
  target's outcome, exit status, where and how long it ran, its summary and
  its verdict per rule, and the fleet's exit status (the worst target's);
- ``fleet.html``: one self-contained page, a table of the targets and a
  matrix of rules by targets whose every cell links to that rule in that
  target's ``report.html``;
- ``junit.xml``: every target's JUnit results in one file, each suite and
  class name prefixed with the target's name; a target with no report is
  one testcase in ``<error>`` with the reason.

:func:`compare_fleets` says which target regressed on which rule between two
fleet reports (``jara-conform compare`` calls it).
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from importlib import resources
from pathlib import Path
from typing import Any

import jinja2

from conformance import __version__
from conformance.fleet.runner import TARGETS_DIR, FleetRun, worst_status
from conformance.report.json_report import write_text_atomic
from conformance.spec.rules import load_catalogue

SCHEMA = "jara-conformance/fleet/1"
FLEET_JSON = "fleet.json"
FLEET_HTML = "fleet.html"
FLEET_JUNIT = "junit.xml"
OUTCOMES = {0: "conformant", 1: "not conformant", 2: "not completed"}
CELL_LABELS = {
    "pass": "pass",
    "fail": "FAIL",
    "error": "ERROR",
    "warning": "warn",
    "not_applicable": "n/a",
    "skipped": "–",
}


def _target_files(folder: Path, name: str) -> dict[str, str | None]:
    """Paths (relative to the fleet report) of what the target's job left."""
    base = folder / TARGETS_DIR / name
    files = {}
    for key, file in (
        ("report", "report.json"),
        ("html", "report.html"),
        ("junit", "junit.xml"),
        ("trace", "trace.mcap"),
        ("log", "run.log"),
    ):
        files[key] = f"{TARGETS_DIR}/{name}/{file}" if (base / file).is_file() else None
    return files


def _read_report(folder: Path, relative: str | None) -> dict | None:
    if relative is None:
        return None
    try:
        return json.loads((folder / relative).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def build_summary(run: FleetRun) -> dict[str, Any]:
    """The ``fleet.json`` document of a finished fleet run."""

    folder = run.report_dir
    rule_ids = load_catalogue().ids()
    targets = []
    for target in run.fleet.targets:
        result = run.results[target.name]
        files = _target_files(folder, target.name)
        report = _read_report(folder, files["report"])
        verdicts = {r["id"]: r["verdict"] for r in report["rules"]} if report else {}
        rule_ids += [r for r in verdicts if r not in rule_ids]
        status = result["exit_status"]
        targets.append(
            {
                "name": target.name,
                "target": target.describe(),
                "arm": target.arm,
                "reference_model": target.reference_model,
                "reference_fault": target.reference_fault,
                "common": report["target"]["common"] if report else target.common,
                "middle": report["target"]["middle"] if report else target.middle,
                "manip_info": (report or {}).get("target", {}).get("manip_info"),
                "level": target.level,
                "profile": report["profile"]["name"]
                if report
                else (target.profile or "full"),
                "seed": report["seed"] if report else target.seed,
                "exit_status": status,
                "outcome": OUTCOMES.get(status, "not completed"),
                "reason": result.get("reason", ""),
                "summary": report["summary"] if report else None,
                "verdicts": verdicts,
                "files": files,
                "worker": result.get("worker", ""),
                "host": result.get("host", ""),
                "started": result.get("started"),
                "duration_s": round(float(result.get("duration_s", 0.0)), 3),
                "run_window": [result.get("t_run"), result.get("t1")],
                "command": result.get("command", ""),
            }
        )
    counts = {outcome: 0 for outcome in OUTCOMES.values()}
    for entry in targets:
        counts[entry["outcome"]] += 1
    return {
        "schema": SCHEMA,
        "suite": {"name": "jara-conformance", "version": __version__},
        "fleet": {"name": run.fleet.name, "source": run.fleet.source},
        "started": run.started,
        "duration_s": round(run.duration_s, 3),
        "workers": run.workers,
        "exit_status": worst_status(run),
        "counts": counts,
        "rules": rule_ids,
        "targets": targets,
    }


def write_fleet_reports(run: FleetRun) -> list[Path]:
    """Write fleet.json, fleet.html and junit.xml into the run's folder."""
    summary = build_summary(run)
    folder = run.report_dir
    paths = [folder / FLEET_JSON, folder / FLEET_HTML, folder / FLEET_JUNIT]
    write_text_atomic(paths[0], json.dumps(summary, indent=2) + "\n")
    write_text_atomic(paths[1], render_html(summary))
    write_text_atomic(paths[2], combined_junit(summary, folder))
    return paths


# -- fleet.html ----------------------------------------------------------------


def render_html(summary: dict[str, Any]) -> str:
    templates = resources.files("conformance.fleet").joinpath("templates")
    env = jinja2.Environment(
        loader=jinja2.FunctionLoader(
            lambda name: templates.joinpath(name).read_text("utf-8")
        ),
        autoescape=True,
    )
    rows = []
    for rule_id in summary["rules"]:
        cells = []
        for target in summary["targets"]:
            verdict = target["verdicts"].get(rule_id)
            link = None
            if verdict is not None and target["files"]["html"]:
                link = f"{target['files']['html']}#rule-{rule_id}"
            elif verdict is not None:
                link = target["files"]["report"]
            cells.append({"verdict": verdict, "link": link})
        judged = {c["verdict"] for c in cells if c["verdict"] is not None}
        rows.append({"id": rule_id, "cells": cells, "differ": len(judged) > 1})
    return env.get_template("fleet.html.j2").render(
        summary=summary, rows=rows, labels=CELL_LABELS, outcomes=OUTCOMES
    )


# -- junit.xml -----------------------------------------------------------------


def combined_junit(summary: dict[str, Any], folder: Path) -> str:
    root = ET.Element(
        "testsuites", {"name": f"jara-conformance fleet {fleet_name(summary)}"}
    )
    totals = dict.fromkeys(("tests", "failures", "errors", "skipped"), 0)
    time_s = 0.0
    for target in summary["targets"]:
        for suite in _target_suites(target, folder):
            for key in totals:
                totals[key] += int(suite.get(key, "0"))
            time_s += float(suite.get("time", "0"))
            root.append(suite)
    for key, value in totals.items():
        root.set(key, str(value))
    root.set("time", f"{time_s:.3f}")
    ET.indent(root)
    return ET.tostring(root, encoding="unicode", xml_declaration=True) + "\n"


def fleet_name(summary: dict[str, Any]) -> str:
    return summary["fleet"]["name"]


def _target_suites(target: dict[str, Any], folder: Path) -> list[ET.Element]:
    name = target["name"]
    relative = target["files"]["junit"]
    if relative is not None:
        try:
            tree = ET.parse(folder / relative)
        except (OSError, ET.ParseError):
            tree = None
        if tree is not None:
            suites = list(tree.getroot().iter("testsuite"))
            for suite in suites:
                suite.set("name", f"{name}: {suite.get('name', '')}")
                for case in suite.iter("testcase"):
                    case.set("classname", f"{name}.{case.get('classname', '')}")
            if suites:
                return suites
    # No JUnit from the run: it did not complete; say why in one error.
    suite = ET.Element(
        "testsuite",
        {"name": f"{name}: run", "tests": "1", "failures": "0", "errors": "1"},
    )
    suite.set("skipped", "0")
    suite.set("time", f"{target['duration_s']:.3f}")
    case = ET.SubElement(
        suite, "testcase", {"classname": f"{name}.run", "name": "jara-conform run"}
    )
    reason = target["reason"] or f"{target['outcome']} (exit {target['exit_status']})"
    error = ET.SubElement(case, "error", {"message": reason[:200]})
    error.text = reason
    return [suite]
