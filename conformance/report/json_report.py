"""``report.json``, schema ``jara-conformance/report/1`` (design/contract.md)."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

from conformance import __version__
from conformance.results import RuleResult
from conformance.session import Session
from conformance.verdicts import Summary

SCHEMA = "jara-conformance/report/1"


def build(run: Session, table: list[RuleResult], summary: Summary) -> dict:
    options = run.options
    profile = options.profile
    rules = []
    for result in table:
        rule = run.catalogue.get(result.rule_id)
        entry: dict = {
            "id": result.rule_id,
            "verdict": result.verdict.value,
            "title": rule.title,
            "section": rule.section,
            "origin": rule.origin,
            "cases": [
                {
                    "id": case.case_id,
                    "verdict": case.verdict.value,
                    "message": case.message,
                    "duration_s": case.duration_s,
                    "operations": case.operations,
                }
                for case in result.cases
            ],
        }
        if result.reason:
            entry["message"] = result.reason
        rules.append(entry)
    return {
        "schema": SCHEMA,
        "suite": {"name": "jara-conformance", "version": __version__},
        "target": {
            "common": options.common_ref,
            "middle": options.middle_ref,
            "manip_info": run.manip_info,
        },
        "level": options.level,
        "profile": {
            "name": profile.name if profile else "full",
            "optional": sorted(profile.optional_operations) if profile else [],
        },
        "seed": options.seed,
        "started": run.started_wall,
        "duration_s": round(run.elapsed_s(), 3),
        "summary": {
            "completed": summary.completed,
            "conformant": summary.conformant,
            "certifiable": summary.certifiable,
            "counts": summary.counts,
            "not_certifiable_because": summary.not_certifiable_because,
        },
        "selection": {
            "rules": list(options.include),
            "exclude_rules": list(options.exclude),
            "quick": options.quick,
        },
        "abort_reason": run.abort_reason,
        "rules": rules,
    }


def write_json(
    run: Session, table: list[RuleResult], summary: Summary, path: Path
) -> Path:
    """Write atomically: a reader never sees half a report."""
    data = build(run, table, summary)
    fd, tmp = tempfile.mkstemp(prefix=".report-", dir=path.parent)
    with os.fdopen(fd, "w", encoding="utf-8") as out:
        json.dump(data, out, indent=2, ensure_ascii=False)
        out.write("\n")
    os.replace(tmp, path)
    return path
