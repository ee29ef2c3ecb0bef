"""``report.json``, schema ``jara-conformance/report/1`` (design/contract.md)."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

from conformance import __version__
from conformance.report.expectations import ExpectationResult
from conformance.report.rerun import (
    RULE_PLACEHOLDER,
    rerun_all_command,
    rerun_command,
)
from conformance.spec.rules import load_catalogue
from conformance.spec.verdicts import ORDER, Summary, Verdict
from conformance.suite.results import RuleResult, causes_of, ladder_of
from conformance.suite.session import Session

SCHEMA = "jara-conformance/report/1"
REPORT_FILE_MODE = 0o644
# The verdicts a rerun is printed for (one per rule, and one for them all).
FAILURES = (Verdict.FAIL, Verdict.ERROR)


def build(
    run: Session,
    table: list[RuleResult],
    summary: Summary,
    expectations: ExpectationResult | None = None,
) -> dict:
    """report.json of a run: read from the session and the per-rule results
    (and, with ``--expect``, what the known deviations came to)."""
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
            "sentence": rule.sentence,
            "operations": list(rule.operations),
            "cases": [
                {
                    "id": case.case_id,
                    "verdict": case.verdict.value,
                    "message": case.message,
                    "duration_s": case.duration_s,
                    "operations": case.operations,
                    **({"notes": case.notes} if case.notes else {}),
                    **({"phases_s": case.phases_s} if case.phases_s else {}),
                    **(
                        {"blocked_by": case.blocked_by.to_json()}
                        if case.blocked_by
                        else {}
                    ),
                }
                for case in result.cases
            ],
        }
        if result.reason:
            entry["message"] = result.reason
        if result.blocked_by is not None:
            entry["blocked_by"] = result.blocked_by.to_json()
        if result.cases:
            entry["rerun"] = rerun_command(run, result.rule_id)
        rules.append(entry)
    data = {
        "schema": SCHEMA,
        "suite": {"name": "jara-conformance", "version": __version__},
        "target": {
            "common": options.common_ref,
            "middle": options.middle_ref,
            # No target option was given: the suite started its own reference arm.
            "bundled_reference": options.bundled_reference,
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
        "rerun_template": rerun_command(run, RULE_PLACEHOLDER),
        "rules": rules,
        "causes": [cause.to_json() for cause in causes_of(table)],
    }
    failing = [r.rule_id for r in table if r.verdict in FAILURES and r.cases]
    if failing:
        data["rerun_failures"] = rerun_all_command(run, failing)
    if expectations is not None:
        data["expectations"] = expectations.to_json()
    # Addition to the contract: the certification ladder (README).
    data["ladder"] = ladder_of(run, table).to_json()
    return data


def write_json(data: dict, path: Path) -> Path:
    """Write atomically: a reader never sees half a report."""
    write_text_atomic(path, json.dumps(data, indent=2, ensure_ascii=False) + "\n")
    return path


def write_text_atomic(path: Path, text: str) -> None:
    """The file appears whole or not at all, readable by all like any report."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}-", dir=path.parent)
    with os.fdopen(fd, "w", encoding="utf-8") as out:
        out.write(text)
    os.chmod(tmp, REPORT_FILE_MODE)
    os.replace(tmp, path)


def load_report(path: Path) -> dict:
    """A report.json, checked to be one (ReportError says why not)."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise ReportError(f"cannot read {path}: {exc.strerror}") from exc
    except ValueError as exc:
        raise ReportError(f"{path} is not JSON: {exc}") from exc
    if not isinstance(data, dict) or data.get("schema") != SCHEMA:
        raise ReportError(f"{path} is not a report of schema {SCHEMA}")
    return data


class ReportError(Exception):
    """A report file that cannot be used (one clear line)."""


# -- the protocol verifier's report (conformance/verifier/) ---------------------
VERIFIER_KIND = "verifier"
VERIFIER_DISCLAIMER = (
    "This is a protocol verifier report: it judges only the traffic it saw "
    "between an application and the arm, and never claims conformance or "
    "certifiability (jara-conform run does)."
)


def build_verifier(
    *,
    rules: list[dict],
    target: dict,
    level: str,
    started: str,
    duration_s: float,
    completed: bool,
    verifier: dict,
    client_findings: dict,
    abort_reason: str | None = None,
) -> dict:
    """A report of the same schema for what the verifier judged.

    ``rules``: one entry per catalogue rule (id, verdict, cases, message) as
    ``Verifier.rule_entries`` gives them; the catalogue's text is added here.
    ``summary.conformant`` and ``certifiable`` are always false; ``kind`` is
    "verifier" and ``verifier`` says how many rules the traffic exercised.
    """

    catalogue = load_catalogue()
    counts = {verdict.value: 0 for verdict in ORDER}
    entries = []
    for entry in rules:
        rule = catalogue.get(entry["id"])
        counts[entry["verdict"]] += 1
        entries.append(
            {
                "title": rule.title,
                "section": rule.section,
                "origin": rule.origin,
                "sentence": rule.sentence,
                "operations": list(rule.operations),
                **entry,
            }
        )
    exercised = verifier.get("exercised", 0)
    return {
        "schema": SCHEMA,
        "kind": VERIFIER_KIND,
        "suite": {"name": "jara-conformance", "version": __version__},
        "target": target,
        "level": level,
        "profile": {"name": "none (traffic verifier)", "optional": []},
        "seed": 0,
        "started": started,
        "duration_s": round(duration_s, 3),
        "summary": {
            "completed": completed,
            "conformant": False,
            "certifiable": False,
            "claims_conformance": False,
            "counts": counts,
            "exercised": exercised,
            "not_certifiable_because": [
                VERIFIER_DISCLAIMER,
                f"The traffic exercised {exercised} of {len(entries)} rules.",
            ],
        },
        "abort_reason": abort_reason,
        "verifier": verifier,
        "client_findings": client_findings,
        "rules": entries,
    }
