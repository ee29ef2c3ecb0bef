"""What a person and a CI log read of ``jara-conform run`` (issue 17, items 6, 7, 9).

- A run that cannot start (unreachable, wrong interface, no terminal without
  ``--yes``, "no" at the prompt) prints one line, and where its report is.
- The printed rerun commands keep every option that made the run, name the
  target by the run's ``target.txt``, and rerun the failure as printed.
- The terminal: seed, level, profile and target at the start and the end;
  "case n of N" on a terminal, plain lines in a pipe; colour unless NO_COLOR;
  the rule table by section in spec order; not_applicable reasons; no silent
  stretch while the cases run.

Every run is a ``python -m conformance.cli run`` process; arms are ``serve``
processes (faulty variants with ``--fault``) stopped by pid at the end.
"""

from __future__ import annotations

import json
import os
import pty
import re
import select
import shlex
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import REPO_ROOT, TIMEOUT_SCALE

RUN_TIMEOUT_S = 240 * TIMEOUT_SCALE
ESCAPE = "\033"
# The promise: never more than this without a line while the cases run.
SILENCE_S = 2.0 * TIMEOUT_SCALE


def cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "conformance.cli", *args]


def jara_conform(*args: str, stdin_text: str | None = None, env=None):
    return subprocess.run(
        cli(*args),
        capture_output=True,
        text=True,
        timeout=RUN_TIMEOUT_S,
        cwd=REPO_ROOT,
        input=stdin_text,
        stdin=None if stdin_text is not None else subprocess.DEVNULL,
        env=env,
    )


def report_of(folder: Path) -> dict:
    return json.loads((folder / "report.json").read_text(encoding="utf-8"))


def verdicts(report: dict) -> dict[str, str]:
    return {rule["id"]: rule["verdict"] for rule in report["rules"]}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class PtyRun:
    """``jara-conform`` with a pseudo-terminal as stdin (and, with
    ``tty_stdout``, as stdout and stderr too); what it writes is collected."""

    def __init__(self, args, folder: Path, tty_stdout: bool, env=None) -> None:
        self.master, slave = pty.openpty()
        self.out_path = folder / "pty.out"
        self.err_path = folder / "pty.err"
        self._out = self.out_path.open("wb")
        self._err = self.err_path.open("wb")
        self.proc = subprocess.Popen(
            cli(*args),
            stdin=slave,
            stdout=slave if tty_stdout else self._out,
            stderr=slave if tty_stdout else self._err,
            cwd=REPO_ROOT,
            env=env,
            close_fds=True,
        )
        os.close(slave)
        self.seen = b""

    def read_until(self, text: bytes | None, timeout_s: float) -> bytes:
        """What the terminal showed, until ``text`` appears (or the end)."""
        deadline = time.monotonic() + timeout_s
        while text is None or text not in self.seen + self._file_output():
            left = deadline - time.monotonic()
            if left <= 0:
                pytest.fail(f"no {text!r} in time: {self.seen[-2000:]!r}")
            ready, _, _ = select.select([self.master], [], [], min(left, 0.2))
            if ready:
                try:
                    chunk = os.read(self.master, 65536)
                except OSError:  # the other side closed: the run is over
                    chunk = b""
                if not chunk:
                    break
                self.seen += chunk
            elif self.proc.poll() is not None and text is not None:
                if text not in self.seen + self._file_output():
                    pytest.fail(f"the run ended before {text!r}: {self.seen!r}")
        return self.seen

    def _file_output(self) -> bytes:
        self._out.flush()
        return self.out_path.read_bytes()

    def type(self, text: str) -> None:
        os.write(self.master, text.encode())

    def wait(self) -> int:
        self.read_until(None, RUN_TIMEOUT_S)
        code = self.proc.wait(RUN_TIMEOUT_S)
        self._out.close()
        self._err.close()
        return code

    def stop(self) -> None:
        if self.proc.poll() is None:
            os.kill(self.proc.pid, signal.SIGKILL)
            self.proc.wait()
        self._out.close()
        self._err.close()
        os.close(self.master)


@pytest.fixture
def pty_run():
    started: list[PtyRun] = []

    def start(args, folder: Path, tty_stdout: bool, env=None) -> PtyRun:
        run = PtyRun(args, folder, tty_stdout, env)
        started.append(run)
        return run

    yield start
    for run in started:
        run.stop()


@pytest.fixture(scope="module")
def arm(serve_module):
    """The reference arm, served on loopback for the module's runs."""
    return serve_module()


# -- item 6: a run that cannot start prints one line --------------------------


def assert_could_not_start(done, folder: Path) -> str:
    """Exit 2, the reason in one line on stderr, only the report's place on
    stdout; the report says every rule is error, the reason once."""
    assert done.returncode == 2, done.stdout + done.stderr
    assert "Traceback" not in done.stdout + done.stderr
    errors = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(errors) == 1, done.stderr
    assert errors[0].startswith("jara-conform run: "), errors[0]
    shown = [line for line in done.stdout.splitlines() if line.strip()]
    assert shown == [f"report: {folder} (every rule error: the run did not start)"]
    report = report_of(folder)
    assert report["summary"]["completed"] is False
    # (a target without a Middle object has its Middle rules not_applicable)
    assert "error" in set(verdicts(report).values()) <= {"error", "not_applicable"}
    assert report["abort_reason"] and report["abort_reason"] in errors[0]
    assert "rerun_failures" not in report
    return errors[0]


def test_unreachable_target_prints_one_line(tmp_path):
    ref = f"corbaloc::127.0.0.1:{_free_port()}/JARA_ARM_Common"
    folder = tmp_path / "report"
    done = jara_conform("run", "--common", ref, "--yes", "--report-dir", str(folder))
    line = assert_could_not_start(done, folder)
    assert "cannot be reached" in line, line


def test_wrong_interface_prints_one_line(arm, tmp_path):
    folder = tmp_path / "report"
    done = jara_conform(
        "run", "--common", arm.middle_url, "--yes", "--report-dir", str(folder)
    )
    line = assert_could_not_start(done, folder)
    assert "Middle" in line, line


def test_no_terminal_without_yes_prints_one_line_and_calls_nothing(arm, tmp_path):
    folder = tmp_path / "report"
    # stdin a pipe that would even say yes: not a terminal, so never asked.
    done = jara_conform(
        "run",
        "--target-file",
        str(arm.out_file),
        "--report-dir",
        str(folder),
        stdin_text="yes\n",
    )
    line = assert_could_not_start(done, folder)
    assert "--yes" in line and "no terminal" in line, line
    assert report_of(folder)["target"]["manip_info"] is None  # nothing was called


def test_no_at_the_prompt_prints_one_line(arm, tmp_path, pty_run):
    """stdin a terminal: the suite asks; "no" ends the run with one line."""
    folder = tmp_path / "report"
    run = pty_run(
        ["run", "--target-file", str(arm.out_file), "--report-dir", str(folder)],
        tmp_path,
        tty_stdout=False,
    )
    run.read_until(b"Type 'yes' and Enter", RUN_TIMEOUT_S)
    run.type("no\n")
    code = run.wait()
    out = run.out_path.read_text(encoding="utf-8")
    err = run.err_path.read_text(encoding="utf-8")
    after_prompt = out.split("Type 'yes' and Enter to go on")[1].splitlines()[1:]
    done = subprocess.CompletedProcess([], code, "\n".join(after_prompt), err)
    line = assert_could_not_start(done, folder)
    assert "not confirmed" in line, line


# -- item 7: rerun commands that work -------------------------------------------


def _rerun_lines(stdout: str) -> tuple[dict[str, str], list[str]]:
    """{rule id: its rerun command} and the "rerun all failures" commands."""
    each: dict[str, str] = {}
    rule = None
    for line in stdout.splitlines():
        found = re.match(r"  (\S+) in .+:$", line)
        if found:
            rule = found.group(1)
        elif line.startswith("    rerun: "):
            each[rule] = line.removeprefix("    rerun: ")
    every = [
        line.removeprefix("rerun all failures: ")
        for line in stdout.splitlines()
        if line.startswith("rerun all failures: ")
    ]
    return each, every


def _as_printed(command: str, folder: Path):
    """Run a printed command as a person would paste it (its own report dir)."""
    words = shlex.split(command)
    assert words[:2] == ["jara-conform", "run"], words
    done = subprocess.run(
        cli(*words[1:], "--report-dir", str(folder)),
        capture_output=True,
        text=True,
        timeout=RUN_TIMEOUT_S,
        cwd=REPO_ROOT,
        stdin=subprocess.DEVNULL,
    )
    return done, report_of(folder)


def test_rerun_keeps_the_options_and_reproduces_the_failure(serve, tmp_path):
    faulty = serve("--fault", "wrong_length_accepted")  # fails MID.PTP.J.2
    first = tmp_path / "first"
    done = jara_conform(
        "run",
        "--target-file",
        str(faulty.out_file),
        "--rules",
        "MID.PTP.J.2",
        "--quick",
        "--yes",
        "--allow-invalid-motions",
        "--seed",
        "5",
        "--timeout-scale",
        str(TIMEOUT_SCALE * 1.5),
        "--report-dir",
        str(first),
    )
    assert done.returncode == 1, done.stdout + done.stderr
    assert verdicts(report_of(first))["MID.PTP.J.2"] == "fail"
    target = first / "target.txt"
    assert target.read_text(encoding="utf-8").splitlines() == [
        f"common: {faulty.common_url}",
        f"middle: {faulty.middle_url}",
    ]
    each, every = _rerun_lines(done.stdout)
    command = each["MID.PTP.J.2"]
    words = shlex.split(command)
    assert words[2:4] == ["--target-file", str(target)]
    for option in ("--yes", "--allow-invalid-motions", "--quick"):
        assert option in words, command
    assert words[words.index("--seed") + 1] == "5"
    assert float(words[words.index("--timeout-scale") + 1]) == TIMEOUT_SCALE * 1.5
    assert faulty.common_url not in done.stdout.split("failures (and how")[1]
    assert every == [command]  # one failure: the command for all is the same
    report = report_of(first)
    assert report["rerun_failures"] == command
    assert next(r for r in report["rules"] if r["id"] == "MID.PTP.J.2")["rerun"] == (
        command
    )
    assert report["rerun_template"] == command.replace("MID.PTP.J.2", "RULE_ID")

    again, again_report = _as_printed(command, tmp_path / "again")
    assert again.returncode == 1, again.stdout + again.stderr
    assert verdicts(again_report)["MID.PTP.J.2"] == "fail"
    assert again_report["seed"] == 5
    assert again_report["selection"]["rules"] == ["MID.PTP.J.2"]


def test_one_command_reruns_every_failure(serve, tmp_path):
    faulty = serve("--fault", "reserved_return_code")  # RET.1 and MID.SPEED.1
    first = tmp_path / "first"
    done = jara_conform(
        "run",
        "--target-file",
        str(faulty.out_file),
        "--rules",
        "RET.1,MID.SPEED.1",
        "--quick",
        "--yes",
        "--seed",
        "9",
        "--timeout-scale",
        str(TIMEOUT_SCALE),
        "--report-dir",
        str(first),
    )
    assert done.returncode == 1, done.stdout + done.stderr
    failed = {r for r, v in verdicts(report_of(first)).items() if v == "fail"}
    assert failed == {"RET.1", "MID.SPEED.1"}
    each, every = _rerun_lines(done.stdout)
    assert set(each) == failed
    assert all("--rules " + rule in each[rule] for rule in failed)
    assert len(every) == 1  # printed once, at the end
    printed = done.stdout.splitlines()
    last_rerun = max(i for i, line in enumerate(printed) if "    rerun: " in line)
    assert printed.index("rerun all failures: " + every[0]) > last_rerun
    assert report_of(first)["rerun_failures"] == every[0]
    again, again_report = _as_printed(every[0], tmp_path / "again")
    assert again.returncode == 1, again.stdout + again.stderr
    assert {r for r, v in verdicts(again_report).items() if v == "fail"} == failed


# -- item 9: the terminal -----------------------------------------------------

NARROW = ("--rules", "COMMON.INFO.1,MID.AXES.1", "--quick", "--seed", "11")


def _reference_run_args(folder: Path) -> list[str]:
    return [
        "run",
        *NARROW,
        "--timeout-scale",
        str(TIMEOUT_SCALE),
        "--report-dir",
        str(folder),
    ]


def test_a_terminal_gets_a_counter_and_colour_and_no_color_none(tmp_path, pty_run):
    for no_color in (False, True):
        folder = tmp_path / f"no_color_{no_color}"
        folder.mkdir()
        env = dict(os.environ)
        env.pop("NO_COLOR", None)
        if no_color:
            env["NO_COLOR"] = "1"
        run = pty_run(_reference_run_args(folder), folder, tty_stdout=True, env=env)
        code = run.wait()
        shown = run.seen.decode("utf-8", errors="replace")
        assert code == 0, shown
        assert re.search(r"case 1 of \d+: \S+ \[", shown), shown
        if no_color:
            assert ESCAPE not in shown, shown
        else:
            assert f"{ESCAPE}[32mpass" in shown, shown


def test_a_pipe_gets_plain_lines_in_spec_order_with_reasons(tmp_path):
    folder = tmp_path / "report"
    start = time.monotonic()
    proc = subprocess.Popen(
        cli(*_reference_run_args(folder)),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        stdin=subprocess.DEVNULL,
        cwd=REPO_ROOT,
    )
    lines: list[tuple[float, str]] = []
    try:
        for raw in iter(proc.stdout.readline, b""):
            lines.append((time.monotonic() - start, raw.decode("utf-8")))
        code = proc.wait(RUN_TIMEOUT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    text = "".join(line for _, line in lines)
    assert code == 0, text
    assert ESCAPE not in text and "\r" not in text
    header = "run: seed 11, level strict, profile full, quick, rules "
    assert sum(line.startswith(header) for _, line in lines) == 2, text
    target = [line for _, line in lines if line.startswith("target: ")]
    assert len(target) == 2 and "the bundled reference arm (six_axis)" in target[0]
    assert re.search(r"^pass +1/\d+ +s2_common::", text, re.M), text
    # The table: sections in spec order, each rule under its own.
    two = text.index("\n  2 Common interface\n")
    axes = text.index("\n  3.2 Axis-count rules for Cartesian motions\n")
    info = text.index("COMMON.INFO.1 ")
    assert two < info < axes, text
    assert re.search(
        r"not_applicable +MID\.AXES\.1 +the rule is for arms of 1 to 3 axes", text
    ), text
    # No silent stretch from the header to the report writing.
    times = [t for t, line in lines]
    first = next(i for i, (_, line) in enumerate(lines) if line.startswith(header))
    last = next(i for i, (_, line) in enumerate(lines) if line.startswith("writing "))
    gaps = [
        b - a
        for a, b in zip(times[first:last], times[first + 1 : last + 1], strict=True)
    ]
    assert max(gaps) <= SILENCE_S, gaps
