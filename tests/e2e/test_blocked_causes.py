"""A half-finished arm on a real run: what blocked the rules is said once.

The bundled reference as ``clear_alarms_ignored`` (clearAlarms answers OK but
the alarm stays): COMMON.ALARM.1 provokes an alarm that never clears, so every
later case that needs no alarm is blocked by that one cause, while a case
that needs nothing of it (RET.1's codes) is still judged. One short run is
shared by the module.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest
from test_suite_run import jara_conform

# COMMON.ALARM.1 runs first (its case leaves the alarm); then one rule whose
# cases need no alarm and one whose cases need the servo on and the start pose.
RULES = "COMMON.ALARM.1,RET.1,MID.PTP.J.1"
CAUSE = "clearAlarms answered OK (0), yet alarms persist (0x00000005)"


@pytest.fixture(scope="module")
def stuck_alarm_run(tmp_path_factory) -> tuple[subprocess.CompletedProcess, Path]:
    folder = tmp_path_factory.mktemp("stuck-alarm")
    done = jara_conform(
        "run",
        "--reference-fault",
        "clear_alarms_ignored",
        "--rules",
        RULES,
        "--quick",
        "--seed",
        "7",
        "--report-dir",
        str(folder),
    )
    assert (folder / "report.json").exists(), done.stderr[-2000:]
    return done, folder


def _rule(report: dict, rule_id: str) -> dict:
    (rule,) = [r for r in report["rules"] if r["id"] == rule_id]
    return rule


def test_the_blocked_rule_is_error_naming_its_cause(stuck_alarm_run) -> None:
    done, folder = stuck_alarm_run
    assert done.returncode == 1, done.stdout + done.stderr
    report = json.loads((folder / "report.json").read_text())
    assert _rule(report, "COMMON.ALARM.1")["verdict"] == "fail"
    blocked = _rule(report, "MID.PTP.J.1")
    assert blocked["verdict"] == "error"
    assert blocked["blocked_by"]["cause"] == CAUSE
    assert blocked["blocked_by"]["precondition"] == "no_alarm"
    assert blocked["blocked_by"]["operation"] == "clearAlarms"
    case = blocked["cases"][0]
    assert case["blocked_by"] == blocked["blocked_by"]
    assert case["message"].startswith("blocked: the alarms could not be cleared:")
    # Not blocked: the codes of every operation are still judged.
    assert _rule(report, "RET.1")["verdict"] in ("pass", "fail")
    assert "blocked_by" not in _rule(report, "RET.1")
    (cause,) = report["causes"]
    assert cause["cause"] == CAUSE and "MID.PTP.J.1" in cause["rules"]
    assert cause["preconditions"] == ["no_alarm"]


def test_the_terminal_and_the_page_list_the_cause_once(stuck_alarm_run) -> None:
    done, folder = stuck_alarm_run
    out = done.stdout
    assert "blocked: 1 rule could not be judged, by one cause (fix these first):" in out
    assert f"  1 rule blocked by: {CAUSE}" in out
    assert out.index("blocked: 1 rule") < out.index("failures (and how to rerun")
    # The blocked rule's message is not repeated among the failures.
    failures = out[out.index("failures (and how to rerun") :]
    assert "MID.PTP.J.1 in" not in failures
    assert "(1 blocked rule: see 'blocked' above)" in failures
    page = (folder / "report.html").read_text()
    assert 'id="causes-table"' in page and CAUSE in page
