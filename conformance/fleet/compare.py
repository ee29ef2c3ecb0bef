"""Comparing two fleet reports: which target regressed on which rule.

A target's rules are compared as two runs' are (:mod:`conformance.report.compare`);
a target also got worse when its outcome did, or when B lacks it.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from conformance.fleet.report import FLEET_JSON, SCHEMA, fleet_name
from conformance.report.compare import (
    EXIT_USAGE,
    EXIT_WORSE,
    Change,
    change_kind,
    change_line,
)
from conformance.report.json_report import ReportError
from conformance.suite import console


def is_fleet_report(source: str | Path) -> bool:
    """Whether ``source`` is a fleet report (its folder or its fleet.json)."""
    path = Path(source)
    if path.is_dir():
        return (path / FLEET_JSON).is_file()
    if path.name == FLEET_JSON:
        return True
    if path.suffix == ".json" and path.is_file():
        try:
            return json.loads(path.read_text(encoding="utf-8")).get("schema") == SCHEMA
        except (OSError, ValueError, AttributeError):
            return False
    return False


def load_fleet_report(source: str | Path) -> dict[str, Any]:
    path = Path(source)
    if path.is_dir():
        path = path / FLEET_JSON
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ReportError(f"{path}: cannot read it ({exc.strerror})") from None
    except ValueError as exc:
        raise ReportError(f"{path}: not valid JSON: {exc}") from None
    if not isinstance(data, dict) or data.get("schema") != SCHEMA:
        raise ReportError(f"{path}: not a fleet report (schema {SCHEMA})")
    return data


def compare_fleets(a: dict[str, Any], b: dict[str, Any]) -> list[dict[str, Any]]:
    """Per target of A or B: its rule changes and what got worse.

    Each entry: ``target``, ``changes`` (``conformance.report.compare.Change``
    list), ``run_worse`` (reasons), ``worse`` (bool), ``note`` (absent from A
    or B).
    """
    before = {t["name"]: t for t in a["targets"]}
    after = {t["name"]: t for t in b["targets"]}
    out = []
    for name in list(before) + [n for n in after if n not in before]:
        old, new = before.get(name), after.get(name)
        if old is None or new is None:
            gone = new is None
            out.append(
                {
                    "target": name,
                    "changes": [],
                    "run_worse": ["B has no such target"] if gone else [],
                    "worse": gone,
                    "note": "only in A" if gone else "only in B",
                }
            )
            continue
        changes = []
        rules = list(old["verdicts"]) + [
            r for r in new["verdicts"] if r not in old["verdicts"]
        ]
        for rule_id in rules:
            v_old, v_new = old["verdicts"].get(rule_id), new["verdicts"].get(rule_id)
            if v_old != v_new:
                changes.append(Change(rule_id, v_old, v_new, change_kind(v_old, v_new)))
        run_worse = []
        if new["exit_status"] > old["exit_status"]:
            run_worse.append(f"{old['outcome']} in A, {new['outcome']} in B")
        out.append(
            {
                "target": name,
                "changes": changes,
                "run_worse": run_worse,
                "worse": bool(run_worse) or any(c.kind == "worse" for c in changes),
                "note": "",
            }
        )
    return out


def compare_fleet_command(a_source: str, b_source: str) -> int:
    """Print which target regressed on which rule; 1 when any did."""
    try:
        a, b = load_fleet_report(a_source), load_fleet_report(b_source)
    except ReportError as exc:
        console.line(f"jara-conform compare: {exc}", err=True)
        return EXIT_USAGE
    console.line(f"A: {a_source} (fleet {fleet_name(a)}, {a['started']})")
    console.line(f"B: {b_source} (fleet {fleet_name(b)}, {b['started']})")
    entries = compare_fleets(a, b)
    for entry in entries:
        if not (entry["changes"] or entry["run_worse"] or entry["note"]):
            continue
        mark = "WORSE" if entry["worse"] else "changed"
        note = f" ({entry['note']})" if entry["note"] else ""
        console.line(f"{mark:<8} {entry['target']}{note}")
        for change in entry["changes"]:
            console.line(change_line(change))
        for reason in entry["run_worse"]:
            console.line(f"  {reason}")
    regressed = [e["target"] for e in entries if e["worse"]]
    if not any(e["changes"] or e["run_worse"] or e["note"] for e in entries):
        console.line("no target changed")
    console.line(
        f"B is worse than A for {', '.join(regressed)}"
        if regressed
        else "B is not worse than A"
    )
    return EXIT_WORSE if regressed else 0
