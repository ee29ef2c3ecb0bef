"""Every reference model passes every rule that applies to it (spec 3).

The default tier's run of six_axis is tests/e2e/test_suite_run.py's whole
run (and the quality tier's quick run of the reference); here, under
``@pytest.mark.slow``, the quick suite against six_axis, and every other model
(and six_axis without its gripper, and with its own URDF given) the whole
strict suite. Each run is one ``jara-conform run``
subprocess, which starts and stops its own reference arm.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import REPO_ROOT, TIMEOUT_SCALE

RUN_TIMEOUT_S = 300 * TIMEOUT_SCALE
MODELS_DIR = REPO_ROOT / "reference_impl" / "models"
# Verdicts a rule that applies may not get (skipped: a rule with no case).
BAD = ("fail", "error", "skipped")
# Section 4 (data ports) needs a servo-level target: not judged here.
JUDGED_SECTIONS = ("1.1", "1.2", "2", "3.1", "3.2", "3.3", "3.4")
SLOW_MODELS = (
    "one_axis",
    "two_axis",
    "three_axis",
    "scara4",
    "five_axis",
    "seven_axis",
)
# Rules each axis count cannot be driven into, by their axis-count reason.
AXES_RULE_FOR = {
    1: "MID.AXES.1",
    2: "MID.AXES.2",
    3: "MID.AXES.3",
    4: "MID.AXES.4",
    5: "MID.AXES.5",
    7: "MID.AXES.7",
}
AXIS_COUNT = {
    "one_axis": 1,
    "two_axis": 2,
    "three_axis": 3,
    "scara4": 4,
    "five_axis": 5,
    "six_axis": 6,
    "seven_axis": 7,
}


def run_suite(folder: Path, *args: str) -> tuple[subprocess.CompletedProcess, dict]:
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "conformance.cli",
            "run",
            "--yes",
            "--allow-invalid-motions",
            "--seed",
            "3",
            "--report-dir",
            str(folder),
            *args,
        ],
        capture_output=True,
        text=True,
        timeout=RUN_TIMEOUT_S,
        cwd=REPO_ROOT,
        stdin=subprocess.DEVNULL,
    )
    return done, json.loads((folder / "report.json").read_text())


def judged_rules(report: dict) -> dict[str, dict]:
    return {
        rule["id"]: rule
        for rule in report["rules"]
        if rule.get("section") in JUDGED_SECTIONS
    }


def assert_passes_what_applies(done, report, axis_num: int) -> None:
    rules = judged_rules(report)
    bad = {
        rid: [c["message"] for c in rule["cases"]][:1]
        for rid, rule in rules.items()
        if rule["verdict"] in BAD
    }
    assert not bad, f"{bad}\n{done.stdout[-3000:]}"
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-2000:]
    # The axis rule of this arm's own axis count is judged, not waved through.
    own = AXES_RULE_FOR.get(axis_num)
    if own is not None:
        assert rules[own]["verdict"] == "pass", rules[own]
    if axis_num <= 6:
        assert rules["MID.AXES.7"]["verdict"] == "not_applicable"


@pytest.mark.slow
def test_quick_suite_passes_on_six_axis(tmp_path):
    done, report = run_suite(tmp_path, "--quick")
    assert_passes_what_applies(done, report, 6)
    rules = judged_rules(report)
    # Section 3 has a verdict for every rule, and the six-axis arm is driven
    # into every motion rule.
    for rid in ("MID.PTP.J.1", "MID.LIN.2", "MID.CIRC.1", "MID.AXES.6", "MID.FB.1"):
        assert rules[rid]["verdict"] == "pass", rules[rid]


@pytest.mark.slow
@pytest.mark.parametrize("model", SLOW_MODELS)
def test_full_suite_passes_on_every_model(tmp_path, model):
    done, report = run_suite(tmp_path, "--reference-model", model)
    assert_passes_what_applies(done, report, AXIS_COUNT[model])


@pytest.mark.slow
def test_full_suite_passes_on_six_axis_with_its_urdf(tmp_path):
    urdf = MODELS_DIR / "six_axis.urdf"
    done, report = run_suite(tmp_path, "--urdf", str(urdf))
    assert_passes_what_applies(done, report, 6)
    fb = judged_rules(report)["MID.FB.1"]
    assert fb["verdict"] == "pass", fb


@pytest.mark.slow
def test_urdf_of_another_arm_fails_fb1(tmp_path):
    """The FK comparison can fail: six_axis judged with seven_axis's model
    (which has more joints than the arm has axes, so the first six are used)."""
    urdf = MODELS_DIR / "seven_axis.urdf"
    done, report = run_suite(tmp_path, "--urdf", str(urdf), "--rules", "MID.FB.1")
    fb = judged_rules(report)["MID.FB.1"]
    assert fb["verdict"] == "fail", fb
    assert done.returncode == 1


@pytest.mark.slow
def test_full_suite_passes_on_six_axis_without_gripper(tmp_path, serve):
    """The gripper rule is not applicable (NOT_IMPLEMENTED, isGripper false)."""
    arm = serve("--no-gripper")
    done, report = run_suite(
        tmp_path, "--common", arm.common_url, "--middle", arm.middle_url
    )
    assert_passes_what_applies(done, report, 6)
    grip = judged_rules(report)["MID.GRIP.1"]
    assert grip["verdict"] == "not_applicable", grip
