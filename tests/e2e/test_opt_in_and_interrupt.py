"""Opt-in cases and Ctrl-C (issue 17, items 3 and 8), as a user meets them.

Item 3: against an arm given by address, a case left out for want of an
opt-in (``--allow-invalid-motions``, ``--operator``) is ``skipped`` naming the
option, its rule is ``skipped`` even where its other cases passed, and the run
says in one line why it cannot certify; the bundled reference gets every such
case (the run presses its simulated emergency stop itself).

Item 8: Ctrl-C on a run of the bundled reference (SIGINT to the whole
process group, as a terminal sends it) reaches the suite first: the arm's
settings are put back while the reference still answers, the rules never
reached are ``skipped`` ("not reached: interrupted"), and the run exits 2
within the README's 2 s; the reference is stopped by the run, not killed by
the signal.

Every process a test starts is stopped by that test, by its pid.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest
from conftest import REPO_ROOT, TIMEOUT_SCALE

from conformance.report.mcap_trace import read_trace

RUN_TIMEOUT_S = 240 * TIMEOUT_SCALE
# README, "Safety on a real arm": Ctrl-C ... the run exits 2 within 2 s.
INTERRUPT_EXIT_S = 2.0 * TIMEOUT_SCALE
# The rules whose only evidence of a kind is a case that needs an opt-in:
# invalid motion arguments (the cases marked invalid_motion) ...
INVALID_MOTION_RULES = ("RET.3", "COMMON.SERVO.1", "MID.PTP.J.2", "MID.GRIP.1")
# ... and an emergency stop held pressed (a person, or the reference's own).
OPERATOR_RULES = ("COMMON.ALARM.1",)
# Judged in full without any opt-in: the run judged something.
PLAIN_RULE = "COMMON.INFO.1"
CASE_LINE = re.compile(r"^(pass|fail|error|warning|not_applicable|skipped)\s")


def jara_conform(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "conformance.cli", *args],
        capture_output=True,
        text=True,
        timeout=RUN_TIMEOUT_S,
        cwd=REPO_ROOT,
        stdin=subprocess.DEVNULL,
    )


def rules_of(folder: Path) -> dict[str, dict]:
    report = json.loads((folder / "report.json").read_text(encoding="utf-8"))
    return {rule["id"]: rule for rule in report["rules"]}


def summary_of(folder: Path) -> dict:
    return json.loads((folder / "report.json").read_text(encoding="utf-8"))["summary"]


# -- item 3 ------------------------------------------------------------------


def test_cases_left_out_for_an_opt_in_skip_their_rules_and_the_certificate(
    serve, tmp_path
):
    arm = serve()
    rules = ",".join(INVALID_MOTION_RULES + OPERATOR_RULES + (PLAIN_RULE,))
    done = jara_conform(
        "run",
        "--target-file",
        str(arm.out_file),
        "--yes",
        "--quick",
        "--seed",
        "3",
        "--rules",
        rules,
        "--timeout-scale",
        str(TIMEOUT_SCALE),
        "--report-dir",
        str(tmp_path),
    )
    # Nothing failed: conformant, but not certifiable (see below).
    assert done.returncode == 0, done.stdout + done.stderr
    found = rules_of(tmp_path)
    assert found[PLAIN_RULE]["verdict"] == "pass", found[PLAIN_RULE]
    needing = {r: "--allow-invalid-motions" for r in INVALID_MOTION_RULES}
    needing.update({r: "--operator" for r in OPERATOR_RULES})
    for rule_id, option in needing.items():
        rule = found[rule_id]
        assert rule["verdict"] == "skipped", rule
        assert rule["message"].startswith(f"needs {option}: "), rule
        left_out = [c for c in rule["cases"] if c["verdict"] == "skipped"]
        assert left_out, rule
        assert all(c["message"].startswith(f"needs {option}: ") for c in left_out)
    # Its other case passed, yet the rule is not: the left-out case was its
    # only evidence of invalid arguments.
    servo = found["COMMON.SERVO.1"]
    assert {c["verdict"] for c in servo["cases"]} == {"pass", "skipped"}, servo
    alarm = found["COMMON.ALARM.1"]
    assert {c["verdict"] for c in alarm["cases"]} == {"pass", "skipped"}, alarm
    summary = summary_of(tmp_path)
    assert summary["conformant"] is True and summary["certifiable"] is False
    need = "4 rules need --allow-invalid-motions, 1 needs --operator"
    assert any(need in reason for reason in summary["not_certifiable_because"])
    lines = [line for line in done.stdout.splitlines() if need in line]
    assert len(lines) == 1, done.stdout


def test_the_bundled_reference_gets_every_opt_in_case(tmp_path):
    done = jara_conform(
        "run",
        "--quick",
        "--seed",
        "3",
        "--rules",
        ",".join(INVALID_MOTION_RULES + OPERATOR_RULES),
        "--report-dir",
        str(tmp_path),
    )
    assert done.returncode == 0, done.stdout + done.stderr
    found = rules_of(tmp_path)
    for rule_id in INVALID_MOTION_RULES + OPERATOR_RULES:
        rule = found[rule_id]
        assert rule["verdict"] == "pass", rule
        assert all(c["verdict"] == "pass" for c in rule["cases"]), rule
    held = next(
        c for c in found["COMMON.ALARM.1"]["cases"] if "persisting_alarm" in c["id"]
    )
    assert held["verdict"] == "pass", held
    # Nobody was asked: the run pressed the reference's stop itself.
    assert "OPERATOR" not in done.stdout
    assert "needs --" not in done.stdout
    calls = read_trace(tmp_path / "trace.mcap").calls
    held_case = "s2_common::persisting_alarm_stays_until_released"
    during = [c for c in calls if c.get("case_id") == held_case]
    assert any(c["op"] == "clearAlarms" and c.get("code") == -2 for c in during), (
        "clearAlarms was never refused while the stop was held"
    )


# -- item 8 ------------------------------------------------------------------


def _reference_child(suite: psutil.Process, deadline: float) -> psutil.Process:
    """The bundled reference the suite started (python -m reference_impl)."""
    while True:
        for child in suite.children():
            try:
                if "reference_impl" in child.cmdline():
                    return child
            except psutil.NoSuchProcess:
                continue
        if time.monotonic() > deadline:
            pytest.fail("the suite started no reference_impl process")
        time.sleep(0.05)


@pytest.mark.timing
def test_ctrl_c_on_a_run_of_the_bundled_reference(tmp_path):
    folder = tmp_path / "report"
    out_path = tmp_path / "out"
    with out_path.open("wb") as out:
        # A process group of its own, as a shell gives a foreground job.
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "conformance.cli",
                "run",
                "--seed",
                "1",
                "--quick",
                "--rules",
                "MID.*",
                "--timeout-scale",
                str(TIMEOUT_SCALE),
                "--report-dir",
                str(folder),
            ],
            stdout=out,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            cwd=REPO_ROOT,
            start_new_session=True,
        )
    reference: psutil.Process | None = None
    try:
        deadline = time.monotonic() + RUN_TIMEOUT_S

        def output() -> str:
            return out_path.read_text(encoding="utf-8", errors="replace")

        while not any(CASE_LINE.match(line) for line in output().splitlines()):
            if proc.poll() is not None:
                pytest.fail(f"the run ended before its first case:\n{output()}")
            if time.monotonic() > deadline:
                pytest.fail(f"no case line in time:\n{output()}")
            time.sleep(0.05)
        reference = _reference_child(psutil.Process(proc.pid), deadline)
        os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C on a terminal does
        signalled = time.monotonic()
        code = proc.wait(timeout=RUN_TIMEOUT_S)
        took = time.monotonic() - signalled
        # The suite stopped the reference (and waited for it) before it exited.
        assert not psutil.pid_exists(reference.pid), "the reference outlived the run"
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        if reference is not None and psutil.pid_exists(reference.pid):
            reference.kill()
    text = output()
    assert code == 2, text
    assert took < INTERRUPT_EXIT_S, f"exit {took:.2f} s after Ctrl-C\n{text}"
    assert "Traceback" not in text
    assert "could not put the arm's settings back" not in text, text
    found = rules_of(folder)
    selected = {r: v for r, v in found.items() if r.startswith("MID.")}
    reached = {r: v for r, v in selected.items() if v["cases"]}
    not_reached = {r: v for r, v in selected.items() if not v["cases"]}
    assert any(v["verdict"] == "pass" for v in reached.values()), reached
    assert not_reached, "the run was over before the signal"
    for rule_id, rule in selected.items():
        assert rule["verdict"] != "error", (rule_id, rule)
    for rule_id, rule in not_reached.items():
        assert rule["verdict"] == "skipped", (rule_id, rule)
        assert rule["message"] == "not reached: interrupted", (rule_id, rule)
    assert summary_of(folder)["completed"] is False
    # The reference still answered when the suite put the settings back.
    calls = read_trace(folder / "trace.mcap").calls
    back = [c for c in calls if c.get("case_id") == "run:interrupted"]
    assert back and all(c.get("code") == 0 for c in back), back
    assert (folder / "report.html").is_file()
