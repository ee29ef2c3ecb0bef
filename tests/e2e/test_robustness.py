"""The suite facing arms that hang, die, lie or are real (issue 7).

Every test runs ``jara-conform run`` as a process against a real ``serve``
process on loopback (faulty variants with ``--fault``), and stops what it
started by pid. Time limits derive from the suite's own call deadline and the
global scale factor, never from bare sleeps.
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
from typing import Any

import pytest
from conftest import REPO_ROOT, TIMEOUT_SCALE

from conformance.link.client import CALLS_PAST_DEADLINE, NOT_CALLED_PREFIX, deadline_s
from conformance.report.mcap_trace import read_trace

# A run of a few rules with --quick: seconds; this bounds a hung one.
RUN_TIMEOUT_S = 180.0 * TIMEOUT_SCALE
# The suite's deadline on one call, at the scale the tests run with.
CALL_DEADLINE_S = deadline_s(TIMEOUT_SCALE)
# How soon after a death or a signal the run must have ended: a probe or two
# at the call deadline, the reports, and the interpreter's exit.
END_WITHIN_S = 4 * CALL_DEADLINE_S + 10.0 * TIMEOUT_SCALE
# What a run of a handful of rules does besides waiting on deadlines (s).
RUN_WORK_S = 30.0 * TIMEOUT_SCALE
REPORT_FILES = ("report.json", "junit.xml", "report.html", "trace.mcap")
STATE_MOVING = 0x02


def suite_command(refs: Path, report_dir: Path, *args: str) -> list[str]:
    return [
        sys.executable,
        "-m",
        "conformance.cli",
        "run",
        "--target-file",
        str(refs),
        "--seed",
        "1",
        "--timeout-scale",
        str(TIMEOUT_SCALE),
        "--report-dir",
        str(report_dir),
        *args,
    ]


def run_suite(refs: Path, report_dir: Path, *args: str):
    done = subprocess.run(
        suite_command(refs, report_dir, *args),
        capture_output=True,
        text=True,
        timeout=RUN_TIMEOUT_S,
        cwd=REPO_ROOT,
        stdin=subprocess.DEVNULL,
    )
    report_file = report_dir / "report.json"
    assert report_file.exists(), done.stdout[-2000:] + done.stderr[-2000:]
    return done, json.loads(report_file.read_text(encoding="utf-8"))


def cases_of(report: dict[str, Any], rule_id: str) -> list[dict]:
    return next(r["cases"] for r in report["rules"] if r["id"] == rule_id)


def verdicts(report: dict[str, Any]) -> dict[str, str]:
    return {rule["id"]: rule["verdict"] for rule in report["rules"]}


class SuiteProcess:
    """A ``jara-conform run`` process whose output is read line by line."""

    def __init__(self, command: list[str], out: Path) -> None:
        self.out_path = out
        self._out = out.open("wb")
        self.proc = subprocess.Popen(
            command,
            stdout=self._out,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            cwd=REPO_ROOT,
        )

    def output(self) -> str:
        return self.out_path.read_text(encoding="utf-8", errors="replace")

    def wait_for_line(self, start: str, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while not any(line.startswith(start) for line in self.output().splitlines()):
            if self.proc.poll() is not None:
                pytest.fail(f"the run ended before {start!r}:\n{self.output()}")
            if time.monotonic() > deadline:
                pytest.fail(f"no line {start!r} in time:\n{self.output()}")
            time.sleep(0.05)

    def wait(self, timeout_s: float) -> int:
        try:
            return self.proc.wait(timeout=timeout_s)
        finally:
            self._out.close()

    def stop(self) -> None:
        if self.proc.poll() is None:
            os.kill(self.proc.pid, signal.SIGKILL)
            self.proc.wait()
        self._out.close()


@pytest.fixture
def suite_process():
    started: list[SuiteProcess] = []

    def start(command: list[str], out: Path) -> SuiteProcess:
        process = SuiteProcess(command, out)
        started.append(process)
        return process

    yield start
    for process in started:
        process.stop()


def assert_reports_complete(folder: Path) -> None:
    for name in REPORT_FILES:
        assert (folder / name).is_file(), f"{name} missing in {folder}"
    json.loads((folder / "report.json").read_text(encoding="utf-8"))
    assert read_trace(folder / "trace.mcap").calls


# -- a call that never answers, a target that dies ------------------------------


def _sent_and_not_sent(folder: Path, op: str) -> tuple[list[dict], list[dict]]:
    """The calls of ``op`` in the run's trace: those made, those not made
    because ``op`` hung before (issue 16, item 3)."""
    calls = [c for c in read_trace(folder / "trace.mcap").calls if c["op"] == op]
    not_sent = [
        c for c in calls if (c["exception"] or "").startswith(NOT_CALLED_PREFIX)
    ]
    return [c for c in calls if c not in not_sent], not_sent


def run_fault(serve, report_dir: Path, fault: str, rules: str):
    """A quick run of ``rules`` against the variant ``fault``, which must
    complete and find the arm not conformant (exit 1)."""
    arm = serve("--fault", fault)
    done, report = run_suite(
        arm.out_file, report_dir, "--rules", rules, "--quick", "--yes"
    )
    assert done.returncode == 1, done.stdout + done.stderr
    assert report["summary"]["completed"] is True, done.stdout
    return done, report


def test_a_call_that_never_answers_is_an_error_and_the_run_goes_on(serve, tmp_path):
    start = time.monotonic()
    # Every case of these rules resets the arm, and the reset reads
    # getActiveAlarm: a deadline per case before issue 16 item 3.
    rules = "COMMON.ALARM.*,STATE.ALARM,COMMON.INFO.1,COMMON.SERVO.*"
    done, report = run_fault(serve, tmp_path, "never_answers", rules)
    alarm_cases = cases_of(report, "COMMON.ALARM.2")
    assert any(c["verdict"] == "error" for c in alarm_cases), alarm_cases
    for case in alarm_cases:
        if case["verdict"] == "error":
            assert "TIMEOUT" in case["message"] or "timed out" in case["message"]
            # The case ends within its few calls' deadlines, not at the
            # servant's hour-long sleep.
            assert case["duration_s"] < 4 * CALL_DEADLINE_S + 5.0, case
    # The hanging getter is met once: made at most CALLS_PAST_DEADLINE
    # times in the whole run, then answered at once without being sent.
    sent, not_sent = _sent_and_not_sent(tmp_path, "getActiveAlarm")
    assert len(sent) <= CALLS_PAST_DEADLINE, [c["case_id"] for c in sent]
    assert not_sent and all(c["duration_s"] == 0.0 for c in not_sent)
    assert "getActiveAlarm never answered" in not_sent[0]["exception"]
    # Before, every case's reset waited a deadline on it; now at most the
    # cases that made those calls last that long, the others end at once.
    errors = {
        c["id"]: c
        for r in report["rules"]
        for c in r["cases"]
        if c["verdict"] == "error"
    }
    slow = [i for i, c in errors.items() if c["duration_s"] >= CALL_DEADLINE_S]
    assert len(errors) > CALLS_PAST_DEADLINE and len(slow) <= CALLS_PAST_DEADLINE
    # Rules whose cases never call the hanging getter are still judged.
    found = verdicts(report)
    assert found["COMMON.INFO.1"] == "pass", done.stdout
    assert found["COMMON.SERVO.3"] == "pass", done.stdout
    assert time.monotonic() - start < RUN_TIMEOUT_S
    assert "Traceback" not in done.stdout + done.stderr


def test_a_getter_of_the_baseline_that_never_answers_costs_seconds(serve, tmp_path):
    """getHome hanging aborted the run (exit 2) when the baseline was read;
    now it is read at most CALLS_PAST_DEADLINE times and the run goes on."""
    done, report = run_fault(
        serve, tmp_path, "home_never_answers", "MID.HOME.*,COMMON.INFO.1"
    )
    found = verdicts(report)
    assert found["MID.HOME.1"] == "error" and found["COMMON.INFO.1"] == "pass"
    sent, not_sent = _sent_and_not_sent(tmp_path, "getHome")
    assert len(sent) <= CALLS_PAST_DEADLINE and not_sent, sent
    assert report["duration_s"] < CALLS_PAST_DEADLINE * CALL_DEADLINE_S + RUN_WORK_S


def test_a_malformed_manip_info_fails_ret1_and_the_run_goes_on(serve, tmp_path):
    """getManipInfo's reply without its ManipInfo aborted the run (exit 2);
    now RET.1 and COMMON.INFO.1 judge it, the axes are taken from the
    feedback, and the cases that need them run."""
    rules = "RET.1,COMMON.INFO.1,COMMON.FB.1,COMMON.LIMIT.1"
    done, report = run_fault(serve, tmp_path, "malformed_manip_info", rules)
    found = verdicts(report)
    assert found["RET.1"] == "fail" and found["COMMON.INFO.1"] == "fail", found
    # One value per axis (and the gripper's): judged with the axes inferred.
    assert found["COMMON.FB.1"] == "pass" and found["COMMON.LIMIT.1"] == "pass"
    assert report["target"]["manip_info"] is None
    assert "taken from getFeedbackPosJoint's length" in done.stderr
    assert "Traceback" not in done.stdout + done.stderr


def test_a_fault_of_the_suite_putting_the_arm_back_still_writes_the_reports(
    serve, tmp_path
):
    """A bug in the suite's own clean-up (here ArmState.finish raising) once
    ended the run with pytest's INTERNALERROR and no report: the verdicts are
    all in by then, so the reports are written and the fault is said."""
    arm = serve()
    inject = (
        "import sys\n"
        "from conformance.suite.arm_state import ArmState\n"
        "def finish(self):\n"
        "    raise TypeError('injected fault of the suite')\n"
        "ArmState.finish = finish\n"
        "from conformance.cli import main\n"
        "sys.exit(main(sys.argv[1:]))\n"
    )
    command = suite_command(arm.out_file, tmp_path, "--rules", "COMMON.INFO.1", "--yes")
    done = subprocess.run(
        [sys.executable, "-c", inject, *command[3:]],
        capture_output=True,
        text=True,
        timeout=RUN_TIMEOUT_S,
        cwd=REPO_ROOT,
        stdin=subprocess.DEVNULL,
    )
    assert_reports_complete(tmp_path)
    report = json.loads((tmp_path / "report.json").read_text(encoding="utf-8"))
    assert verdicts(report)["COMMON.INFO.1"] == "pass", done.stdout
    assert "internal error while putting the arm back" in done.stderr
    assert "injected fault of the suite" in done.stderr
    assert "INTERNALERROR" not in done.stdout + done.stderr


def test_a_target_killed_mid_run_stops_the_run_with_full_reports(
    serve, suite_process, tmp_path
):
    arm = serve()
    folder = tmp_path / "report"
    run = suite_process(
        suite_command(arm.out_file, folder, "--yes", "--quick"), tmp_path / "out"
    )
    run.wait_for_line("pass ", RUN_TIMEOUT_S)  # a case has been judged
    os.kill(arm.pid, signal.SIGKILL)
    killed_at = time.monotonic()
    code = run.wait(timeout_s=END_WITHIN_S + RUN_TIMEOUT_S)
    ended_after_s = time.monotonic() - killed_at
    assert code == 2, run.output()
    assert ended_after_s < END_WITHIN_S, f"{ended_after_s:.1f} s after the death"
    assert_reports_complete(folder)
    report = json.loads((folder / "report.json").read_text(encoding="utf-8"))
    assert report["summary"]["completed"] is False
    not_run = [
        c
        for rule in report["rules"]
        for c in rule["cases"]
        if c["message"].startswith("not run:")
    ]
    assert not_run and all(c["verdict"] == "error" for c in not_run)
    assert "Traceback" not in run.output()


# -- replies of the wrong shape, a motion call that blocks ---------------------------


def test_a_reply_of_the_wrong_shape_fails_ret1_naming_the_exception(serve, tmp_path):
    arm = serve("--fault", "wrong_reply_shape")
    done, report = run_suite(
        arm.out_file, tmp_path, "--rules", "RET.1,MID.HOME.1", "--quick", "--yes"
    )
    assert done.returncode == 1, done.stdout + done.stderr
    failing = [c for c in cases_of(report, "RET.1") if c["verdict"] == "fail"]
    assert failing, cases_of(report, "RET.1")
    assert any(
        name in c["message"] for c in failing for name in ("BAD_PARAM", "MARSHAL")
    ), failing
    assert any("getHome" in c["message"] for c in failing), failing


def test_a_motion_call_that_blocks_fails_with_its_latency(serve, tmp_path):
    arm = serve("--fault", "blocking_motion")
    done, report = run_suite(
        arm.out_file,
        tmp_path,
        "--rules",
        "MID.MOVE.8",
        "--yes",
        # The blocking call lasts as long as the motion: give it room.
        "--timeout-scale",
        str(3 * TIMEOUT_SCALE),
    )
    assert done.returncode == 1, done.stdout + done.stderr
    case = cases_of(report, "MID.MOVE.8")[0]
    assert case["verdict"] == "fail", case
    # The measured acknowledgement latency is in the message.
    assert "reply time" in case["message"], case
    assert re.search(r"\d+\.\d{4} s", case["message"]), case


def test_shift_jis_comments_never_break_the_suite_or_the_report(serve, tmp_path):
    arm = serve("--fault", "sjis_comments")
    done, report = run_suite(
        arm.out_file,
        tmp_path,
        "--rules",
        "COMMON.*,RET.*",
        "--quick",
        "--yes",
        "--allow-invalid-motions",
    )
    assert "Traceback" not in done.stdout + done.stderr
    assert report["summary"]["completed"] is True
    assert done.returncode == 0, done.stdout + done.stderr
    assert_reports_complete(tmp_path)
    (tmp_path / "report.html").read_text(encoding="utf-8")
    (tmp_path / "junit.xml").read_text(encoding="utf-8")


# -- safety on a real arm ------------------------------------------------------------


def test_without_a_terminal_or_yes_a_real_arm_is_not_moved(serve, tmp_path):
    arm = serve()
    done, report = run_suite(arm.out_file, tmp_path, "--rules", "MID.PTP.J.*")
    assert done.returncode == 2, done.stdout + done.stderr
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "--yes" in lines[0], done.stderr
    assert report["summary"]["completed"] is False
    moved = [
        c["op"]
        for c in read_trace(tmp_path / "trace.mcap").calls
        if c["op"].startswith("move") or c["op"] == "goHome"
    ]
    assert moved == []


def test_invalid_motion_cases_need_the_opt_in_against_a_real_arm(serve, tmp_path):
    arm = serve()
    rules = "RET.3,COMMON.SERVO.1"
    # COMMON.INFO.1 needs no opt-in: the run judges something (issue 17).
    done, report = run_suite(
        arm.out_file, tmp_path / "a", "--rules", f"{rules},COMMON.INFO.1", "--yes"
    )
    assert done.returncode == 0, done.stdout + done.stderr
    servo_off_moving = next(
        c for c in cases_of(report, "COMMON.SERVO.1") if "stops_motion" in c["id"]
    )
    # Issue 17: left out for want of the opt-in is skipped, naming it, and
    # the rule with it (it was its only evidence of that kind).
    assert servo_off_moving["verdict"] == "skipped"
    assert servo_off_moving["message"].startswith("needs --allow-invalid-motions:")
    assert cases_of(report, "RET.3")[0]["verdict"] == "skipped"
    assert verdicts(report)["RET.3"] == "skipped"
    assert verdicts(report)["COMMON.SERVO.1"] == "skipped"
    done, report = run_suite(
        arm.out_file,
        tmp_path / "b",
        "--rules",
        rules,
        "--yes",
        "--allow-invalid-motions",
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert verdicts(report)["RET.3"] == "pass"
    assert all(c["verdict"] == "pass" for c in cases_of(report, "COMMON.SERVO.1"))


def test_dry_run_lists_motions_and_the_envelope_and_moves_nothing(tmp_path):
    profile = tmp_path / "bench.toml"
    profile.write_text(
        "[envelope]\njoint_box = [[-0.1, 0.1]]\nspeed_ratio_cap_percent = 5\n",
        encoding="utf-8",
    )
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "conformance.cli",
            "run",
            "--dry-run",
            "--common",
            "corbaloc::127.0.0.1:1/JARA_ARM_Common",  # nothing listens there
            "--profile",
            str(profile),
        ],
        capture_output=True,
        text=True,
        timeout=RUN_TIMEOUT_S,
        cwd=REPO_ROOT,
        stdin=subprocess.DEVNULL,
    )
    assert done.returncode == 0, done.stderr
    out = done.stdout
    assert "nothing moves" in out
    assert (
        "s1_2_state_bits::moving_bit_follows_the_motion (fixed): movePTPJointAbs" in out
    )
    assert "speed ratio cap: 5 %" in out
    assert "[-0.1, 0.1]" in out
    assert "needs --allow-invalid-motions" in out


@pytest.mark.timing
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["TERM", "INT"])
def test_a_signal_stops_the_arm_and_leaves_a_partial_report(
    serve, suite_process, client_orb, tmp_path, signum
):
    arm = serve()
    folder = tmp_path / "report"
    run = suite_process(
        suite_command(arm.out_file, folder, "--yes", "--rules", "MID.*"),
        tmp_path / "out",
    )
    run.wait_for_line("pass ", RUN_TIMEOUT_S)
    os.kill(run.proc.pid, signum)
    signalled_at = time.monotonic()
    code = run.wait(timeout_s=END_WITHIN_S + RUN_TIMEOUT_S)
    assert time.monotonic() - signalled_at < END_WITHIN_S
    assert code == 2, run.output()
    assert "Traceback" not in run.output()
    assert_reports_complete(folder)
    report = json.loads((folder / "report.json").read_text(encoding="utf-8"))
    assert report["summary"]["completed"] is False
    calls = read_trace(folder / "trace.mcap").calls
    last_stop = max(i for i, c in enumerate(calls) if c["op"] == "stop")
    after = [c["op"] for c in calls[last_stop + 1 :]]
    # Nothing moves the arm after the stop: settings only, no motion back.
    assert not [op for op in after if op.startswith("move") or op == "goHome"], after
    assert any(c.get("case_id") == "run:interrupted" for c in calls)
    # And the arm is not left moving (its own getState, from this test).
    deadline = time.monotonic() + END_WITHIN_S
    while True:
        ret, state = arm.common.getState()
        if not state & STATE_MOVING:
            break
        assert time.monotonic() < deadline, f"still moving: 0x{state:08x}"
        time.sleep(0.02)
