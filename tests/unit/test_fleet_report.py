"""The fleet reports from a made-up fleet run (no arm, no worker): the JSON
summary, the HTML matrix, the combined JUnit, and comparing two fleets."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

from conformance.cli.compare import compare_command
from conformance.fleet.compare import compare_fleets, is_fleet_report, load_fleet_report
from conformance.fleet.config import Fleet, Target
from conformance.fleet.report import SCHEMA, write_fleet_reports
from conformance.fleet.runner import FleetRun, worst_status

JUNIT = """<?xml version='1.0' encoding='utf-8'?>
<testsuites name="jara-conformance" tests="2" failures="1" errors="0" skipped="0">
  <testsuite name="3.3 Flow" tests="2" failures="1" errors="0" skipped="0" time="1.5">
    <testcase classname="MID.FLOW.3" name="s3::stop" time="1.0" />
    <testcase classname="MID.SPEED.1" name="s3::speed" time="0.5">
      <failure message="code -7">code -7</failure>
    </testcase>
  </testsuite>
</testsuites>
"""


def _report(verdicts: dict[str, str], conformant: bool) -> dict:
    return {
        "schema": "jara-conformance/report/1",
        "target": {"common": "corbaloc::h:1/C", "middle": None, "manip_info": None},
        "profile": {"name": "full", "optional": []},
        "seed": 1,
        "summary": {"completed": True, "conformant": conformant, "counts": {}},
        "rules": [{"id": r, "verdict": v} for r, v in verdicts.items()],
    }


def _run(folder: Path, speed_verdict: str) -> FleetRun:
    good, bad, dead = (
        Target(name="good", arm="reference:good", reference_model="six_axis"),
        Target(
            name="bad",
            arm="reference:bad",
            reference_model="six_axis",
            reference_fault="reserved_return_code",
        ),
        Target(name="dead", arm="iiop:h:1", common="corbaloc::h:1/C", yes=True),
    )
    fleet = Fleet("line", "fleet.toml", (good, bad, dead))
    run = FleetRun(fleet, folder, ["popen", "popen"], "2026-01-01T00:00:00+00:00")
    for name, verdicts, status in (
        ("good", {"MID.FLOW.3": "pass", "MID.SPEED.1": "pass"}, 0),
        ("bad", {"MID.FLOW.3": "pass", "MID.SPEED.1": speed_verdict}, 1),
    ):
        base = folder / "targets" / name
        base.mkdir(parents=True)
        conformant = status == 0
        (base / "report.json").write_text(json.dumps(_report(verdicts, conformant)))
        (base / "report.html").write_text("<html></html>")
        (base / "junit.xml").write_text(JUNIT)
        run.results[name] = {"target": name, "exit_status": status, "worker": "gw0"}
    run.results["dead"] = {
        "target": "dead",
        "exit_status": 2,
        "reason": "cannot be reached",
        "worker": "gw1",
        "duration_s": 1.0,
    }
    return run


def test_reports_hold_every_target_and_the_worst_status(tmp_path: Path) -> None:
    run = _run(tmp_path, "fail")
    write_fleet_reports(run)
    summary = load_fleet_report(tmp_path)
    assert summary["schema"] == SCHEMA
    assert summary["exit_status"] == worst_status(run) == 2
    assert summary["counts"] == {
        "conformant": 1,
        "not conformant": 1,
        "not completed": 1,
    }
    dead = summary["targets"][2]
    assert dead["files"]["report"] is None and dead["reason"] == "cannot be reached"
    assert summary["rules"][0] == "RET.1"  # catalogue order, every rule

    html = (tmp_path / "fleet.html").read_text()
    assert 'href="targets/bad/report.html#rule-MID.SPEED.1"' in html
    assert 'class="rule differ" data-rule="MID.SPEED.1"' in html
    assert 'class="rule" data-rule="MID.FLOW.3"' in html
    assert "cannot be reached" in html

    root = ET.parse(tmp_path / "junit.xml").getroot()
    suites = [s.get("name") for s in root.iter("testsuite")]
    assert suites == ["good: 3.3 Flow", "bad: 3.3 Flow", "dead: run"]
    assert root.get("tests") == "5" and root.get("errors") == "1"
    assert root.get("failures") == "2"
    classes = [c.get("classname") for c in root.iter("testcase")]
    assert "bad.MID.SPEED.1" in classes and "dead.run" in classes


def test_compare_names_the_target_and_rule_that_regressed(
    tmp_path: Path, capsys
) -> None:
    write_fleet_reports(_run(tmp_path / "a", "pass"))
    write_fleet_reports(_run(tmp_path / "b", "fail"))
    a, b = load_fleet_report(tmp_path / "a"), load_fleet_report(tmp_path / "b")
    entries = {e["target"]: e for e in compare_fleets(a, b)}
    assert not entries["good"]["worse"] and not entries["dead"]["worse"]
    (change,) = entries["bad"]["changes"]
    assert (change.rule_id, change.before, change.after, change.kind) == (
        "MID.SPEED.1",
        "pass",
        "fail",
        "worse",
    )
    assert is_fleet_report(tmp_path / "a" / "fleet.json")
    assert compare_command(str(tmp_path / "a"), str(tmp_path / "b")) == 1
    out = capsys.readouterr().out
    assert "WORSE    bad" in out and "MID.SPEED.1" in out
    assert compare_command(str(tmp_path / "b"), str(tmp_path / "a")) == 0


def test_compare_refuses_a_fleet_against_a_run(tmp_path: Path, capsys) -> None:
    write_fleet_reports(_run(tmp_path / "a", "pass"))
    run_report = tmp_path / "a" / "targets" / "good"
    assert compare_command(str(tmp_path / "a"), str(run_report)) == 2
    assert "not one of each" in capsys.readouterr().err
