"""``jara-conform fleet`` end to end: a fleet of bundled references, faulty
variants and an arm given by address, run on two xdist workers, gives each
target the verdicts it gets when run alone; two targets of one arm never run
at once; the fleet reports hold every target.

Kept small for CI (``--quick``, a few rules per target, one seed).
"""

from __future__ import annotations

import json
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from conftest import REPO_ROOT, TIMEOUT_SCALE

from conformance.fleet.config import load_fleet

# A fleet of five small jobs on two workers, and each job again alone.
FLEET_TIMEOUT_S = 240.0 * TIMEOUT_SCALE
RUN_TIMEOUT_S = 120.0 * TIMEOUT_SCALE
FAULT_RULE = "MID.SPEED.1"  # what reserved_return_code breaks


def _jara(*args: str, timeout_s: float) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "conformance.cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout_s,
        cwd=REPO_ROOT,
        stdin=subprocess.DEVNULL,
    )


def _verdicts(report_json: Path) -> dict[str, str]:
    report = json.loads(report_json.read_text())
    return {rule["id"]: rule["verdict"] for rule in report["rules"]}


def _fleet_file(folder: Path, common: str, middle: str) -> Path:
    path = folder / "fleet.toml"
    path.write_text(
        f"""
[fleet]
name = "e2e"
seed = 7
quick = true
rules = "COMMON.INFO.1,COMMON.SERVO.2"

[[target]]
name = "six"
reference_model = "six_axis"

[[target]]
name = "reserved-code"
reference_fault = "reserved_return_code"
rules = "{FAULT_RULE}"

[[target]]
name = "served-a"
common = "{common}"
middle = "{middle}"
yes = true
rules = "COMMON.LIMIT.1,COMMON.INFO.1"

[[target]]
name = "served-b"
common = "{common}"
middle = "{middle}"
yes = true

[[target]]
name = "nowhere"
common = "corbaloc::127.0.0.1:1/JARA_ARM_Common"
yes = true
"""
    )
    return path


def test_fleet_on_two_workers_matches_each_target_alone(tmp_path: Path, serve) -> None:
    arm = serve("--model", "six_axis")
    fleet_path = _fleet_file(tmp_path, arm.common_url, arm.middle_url)
    out = tmp_path / "fleet-report"
    done = _jara(
        "fleet",
        str(fleet_path),
        "-n",
        "2",
        "--report-dir",
        str(out),
        timeout_s=FLEET_TIMEOUT_S,
    )
    summary = json.loads((out / "fleet.json").read_text())
    by_name = {t["name"]: t for t in summary["targets"]}
    assert list(by_name) == ["six", "reserved-code", "served-a", "served-b", "nowhere"]
    assert {t["worker"] for t in summary["targets"]} <= {"gw0", "gw1"}

    # Each target alone, with the very arguments the fleet gave its job.
    fleet = load_fleet(fleet_path)
    for target in fleet.targets:
        solo_dir = tmp_path / "solo" / target.name
        solo = _jara(*target.run_args(solo_dir), timeout_s=RUN_TIMEOUT_S)
        entry = by_name[target.name]
        assert entry["exit_status"] == solo.returncode, (target.name, solo.stdout)
        fleet_report = out / "targets" / target.name / "report.json"
        solo_report = solo_dir / "report" / "report.json"
        assert _verdicts(fleet_report) == _verdicts(solo_report), target.name
        assert entry["verdicts"] == _verdicts(solo_report)

    # The faulty arm is caught; the unreachable one did not complete; the
    # fleet's status is the worst target's.
    assert by_name["reserved-code"]["verdicts"][FAULT_RULE] == "fail"
    assert by_name["nowhere"]["exit_status"] == 2
    assert "cannot be reached" in by_name["nowhere"]["reason"]
    assert done.returncode == summary["exit_status"] == 2, done.stderr
    assert "nowhere: not completed" in done.stdout

    # One arm, two targets: the same worker, one after the other.
    a, b = by_name["served-a"], by_name["served-b"]
    assert a["worker"] == b["worker"]
    (a0, a1), (b0, b1) = a["run_window"], b["run_window"]
    assert a1 <= b0 or b1 <= a0, (a["run_window"], b["run_window"])

    # The matrix links every judged cell to that rule in that target's report.
    html = (out / "fleet.html").read_text()
    assert f'href="targets/reserved-code/report.html#rule-{FAULT_RULE}"' in html
    assert "<script src" not in html and "<link " not in html  # self-contained
    # The combined JUnit holds every target's suites.
    root = ET.parse(out / "junit.xml").getroot()
    names = {suite.get("name").split(":")[0] for suite in root.iter("testsuite")}
    assert names == set(by_name)
    failed = [
        case.get("classname")
        for case in root.iter("testcase")
        if case.find("failure") is not None
    ]
    assert f"reserved-code.{FAULT_RULE}" in failed

    # A fleet report compared with itself: nothing regressed.
    same = _jara("compare", str(out), str(out / "fleet.json"), timeout_s=60)
    assert same.returncode == 0, same.stdout + same.stderr
    assert "B is not worse than A" in same.stdout


def test_fleet_through_an_execnet_gateway_spec(tmp_path: Path) -> None:
    """--tx goes to xdist as given (here a local popen gateway naming its
    Python, as a remote ssh=host//python=... would)."""
    path = tmp_path / "fleet.toml"
    path.write_text(
        '[[target]]\nname = "nowhere"\n'
        'common = "corbaloc::127.0.0.1:1/JARA_ARM_Common"\nyes = true\n'
    )
    out = tmp_path / "out"
    done = _jara(
        "fleet",
        str(path),
        "--tx",
        f"popen//python={sys.executable}",
        "--report-dir",
        str(out),
        timeout_s=RUN_TIMEOUT_S,
    )
    assert done.returncode == 2, done.stdout + done.stderr
    summary = json.loads((out / "fleet.json").read_text())
    assert summary["workers"] == [f"popen//python={sys.executable}"]
    assert summary["targets"][0]["worker"] == "gw0"
    assert (out / "targets" / "nowhere" / "run.log").is_file()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["-n", "2", "--tx", "popen"], "not both"),
        (["-n", "-1"], "argument -n: '-1' is not a whole number from 0 to 256"),
    ],
)
def test_fleet_bad_usage_is_one_line(tmp_path: Path, args, message) -> None:
    path = tmp_path / "fleet.toml"
    path.write_text('[[target]]\nname = "a"\n')
    done = _jara("fleet", str(path), *args, timeout_s=60)
    assert done.returncode == 2
    assert message in done.stderr
    assert "Traceback" not in done.stderr
