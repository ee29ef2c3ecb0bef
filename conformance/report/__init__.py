"""The report writers: one module per format, all fed from the same results.

Writers never call the arm: they read the session (options, ManipInfo, the
recorded calls) and the per-rule results.
"""

from __future__ import annotations

from pathlib import Path

from conformance.report.json_report import write_json
from conformance.results import RuleResult
from conformance.session import Session
from conformance.verdicts import Summary


def write_all(run: Session, table: list[RuleResult], summary: Summary) -> list[Path]:
    """Write every report of the run into its report directory."""
    folder = run.options.report_dir
    assert folder is not None
    folder.mkdir(parents=True, exist_ok=True)
    return [write_json(run, table, summary, folder / "report.json")]
