"""The protocol verifier end to end: ``jara-conform proxy`` between the suite
and an arm (the reference, then a faulty one), and ``jara-conform verify`` on
the traces it and the suite wrote. Every process is started here and stopped
here by its pid."""

from __future__ import annotations

import contextlib
import ctypes
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import psutil
import pytest
from conftest import REPO_ROOT, TIMEOUT_SCALE, connect

from conformance.report.mcap_trace import read_trace

RUN_TIMEOUT_S = 240 * TIMEOUT_SCALE
START_TIMEOUT_S = 60 * TIMEOUT_SCALE
STOP_TIMEOUT_S = 60 * TIMEOUT_SCALE
# A handful of rules of several kinds (servo, settings read back, arguments),
# so that one suite run through the proxy takes seconds.
RULES = "COMMON.SERVO.*,STATE.SERVO,MID.MOVE.1,COMMON.LIMIT.2,COMMON.LIMIT.3"
# How long the judge may take to judge what it was fed, or to end (s).
JUDGE_WAIT_S = 30 * TIMEOUT_SCALE
POLL_S = 0.02
PR_SET_CHILD_SUBREAPER = 36  # prctl(2), Linux
INVALID_SPEED_RATIO = 150  # percent: the judge prints CLIENT.INVALID_ARGUMENT
JUDGE_GONE = "the judge process is gone"


def _cli(*args: str, timeout_s: float = RUN_TIMEOUT_S) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "conformance.cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout_s,
        cwd=REPO_ROOT,
        stdin=subprocess.DEVNULL,
    )


class Proxy:
    """One ``jara-conform proxy`` process in front of an arm."""

    def __init__(self, folder: Path, common: str, middle: str) -> None:
        self.out = folder / "proxy.refs"
        self.report_dir = folder / "proxy"
        self.log = folder / "proxy.stdout"
        self.err_log = folder / "proxy.stderr"
        with self.log.open("wb") as stream, self.err_log.open("wb") as e:
            self.proc = subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "conformance.cli",
                    "proxy",
                    "--common",
                    common,
                    "--middle",
                    middle,
                    "--out",
                    str(self.out),
                    "--report-dir",
                    str(self.report_dir),
                ],
                stdout=stream,
                stderr=e,
                cwd=REPO_ROOT,
            )
        deadline = time.monotonic() + START_TIMEOUT_S
        while not self.out.exists():
            if self.proc.poll() is not None or time.monotonic() > deadline:
                self.stop()
                pytest.fail(f"the proxy did not start: {self.log.read_text()}")
            time.sleep(0.05)

    def stop(self) -> int | None:
        if self.proc.poll() is None:
            os.kill(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                os.kill(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
                return None
        return self.proc.returncode

    def report(self) -> dict:
        return json.loads((self.report_dir / "report.json").read_text())


@pytest.fixture
def proxy_factory(tmp_path):
    started: list[Proxy] = []

    def start(arm) -> Proxy:
        proxy = Proxy(tmp_path, arm.common_url, arm.middle_url)
        started.append(proxy)
        return proxy

    yield start
    for proxy in started:
        proxy.stop()


def _suite(target_file: Path, report_dir: Path, rules: str = RULES):
    return _cli(
        "run",
        "--target-file",
        str(target_file),
        "--yes",
        "--allow-invalid-motions",
        "--rules",
        rules,
        "--seed",
        "1",
        "--report-dir",
        str(report_dir),
    )


def _verdicts(report: dict) -> dict[str, str]:
    return {rule["id"]: rule["verdict"] for rule in report["rules"]}


def test_suite_through_the_proxy_passes_and_the_proxy_finds_nothing(
    serve, proxy_factory, tmp_path
):
    arm = serve()
    proxy = proxy_factory(arm)
    lines = proxy.out.read_text().splitlines()
    assert [line.split(": ")[0] for line in lines] == ["common", "middle"]
    suite = _suite(proxy.out, tmp_path / "suite")
    assert suite.returncode == 0, suite.stdout + suite.stderr
    assert proxy.stop() == 0
    report = proxy.report()
    assert report["kind"] == "verifier"
    assert report["summary"]["conformant"] is False  # a verifier claims nothing
    assert report["summary"]["certifiable"] is False
    verdicts = _verdicts(report)
    assert "fail" not in verdicts.values(), proxy.log.read_text()
    for rule in ("COMMON.SERVO.1", "MID.MOVE.1", "COMMON.LIMIT.2", "RET.1"):
        assert verdicts[rule] == "pass", rule
    assert report["summary"]["exercised"] == sum(
        v != "skipped" for v in verdicts.values()
    )
    assert (proxy.report_dir / "report.html").read_text().count("no conformance")
    # verify on the proxy's trace gives the same verdicts
    again = _cli(
        "verify",
        str(proxy.report_dir / "trace.mcap"),
        "--report-dir",
        str(tmp_path / "verify"),
    )
    assert again.returncode == 0, again.stdout + again.stderr
    offline = json.loads((tmp_path / "verify" / "report.json").read_text())
    assert _verdicts(offline) == verdicts
    # and on the suite's own trace: the same arm, no violation either
    own = _cli(
        "verify",
        str(tmp_path / "suite" / "trace.mcap"),
        "--report-dir",
        str(tmp_path / "verify-suite"),
    )
    assert own.returncode == 0, own.stdout + own.stderr


@pytest.mark.parametrize(
    ("fault", "rule"),
    [
        ("soft_limit_read_back_stale", "COMMON.LIMIT.2"),  # a setting read back
        ("pause_ignored", "MID.FLOW.1"),  # a state bit after a command
    ],
)
def test_proxy_names_the_rule_the_suite_fails(
    serve, proxy_factory, tmp_path, fault, rule
):
    arm = serve("--fault", fault)
    proxy = proxy_factory(arm)
    suite = _suite(proxy.out, tmp_path / "suite", rules=rule)
    assert suite.returncode == 1, suite.stdout + suite.stderr
    suite_report = json.loads((tmp_path / "suite" / "report.json").read_text())
    assert _verdicts(suite_report)[rule] == "fail"
    assert proxy.stop() == 1
    assert _verdicts(proxy.report())[rule] == "fail"
    printed = proxy.log.read_text()
    assert f"violation {rule}:" in printed


def test_verify_refuses_what_is_not_a_trace(tmp_path):
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file")
    done = _cli("verify", str(junk), "--report-dir", str(tmp_path / "r"))
    assert done.returncode == 2
    assert "Traceback" not in done.stderr
    assert done.stderr.strip().startswith("jara-conform verify:")


def test_proxy_to_nothing_exits_2_with_one_line(tmp_path):
    done = _cli(
        "proxy",
        "--common",
        "corbaloc::127.0.0.1:1/JARA_ARM_Common",
        "--report-dir",
        str(tmp_path / "r"),
        timeout_s=START_TIMEOUT_S,
    )
    assert done.returncode == 2
    assert "Traceback" not in done.stderr
    assert done.stderr.strip().startswith("jara-conform proxy:")


# -- the proxy or its judge killed ---------------------------------------------------


def _wait_for(predicate: Callable[[], bool], timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            pytest.fail(f"{what} (waited {timeout_s} s)")
        time.sleep(POLL_S)


def _judge_of(proxy: Proxy) -> psutil.Process:
    """The proxy's judge: its only child (started before the refs are written)."""
    children = psutil.Process(proxy.proc.pid).children()
    assert len(children) == 1, children
    assert "conformance.traffic.judge_process" in children[0].cmdline()
    return children[0]


def _ended(process: psutil.Process) -> bool:
    try:
        return process.status() == psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return True


def _through(client_orb: Any, proxy: Proxy) -> tuple[Any, Any]:
    refs = dict(line.split(": ", 1) for line in proxy.out.read_text().splitlines())
    return connect(client_orb, refs["common"], refs["middle"])


@contextlib.contextmanager
def _adopting_orphans() -> Iterator[bool]:
    """This process as the subreaper of its descendants (Linux), so that the
    judge of a killed proxy becomes its child and can be waited for by pid;
    yields False where that is not possible."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        adopting = libc.prctl(PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0) == 0
    except (OSError, AttributeError):
        adopting = False
    try:
        yield adopting
    finally:
        if adopting:
            libc.prctl(PR_SET_CHILD_SUBREAPER, 0, 0, 0, 0)


def _reap(pid: int, timeout_s: float) -> int | None:
    """The exit status of our child ``pid`` once it ends; None at the deadline."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            return os.waitstatus_to_exitcode(status)
        time.sleep(POLL_S)
    return None


def test_a_killed_proxy_leaves_the_judge_to_write_the_report(
    serve, proxy_factory, client_orb
):
    arm = serve()
    proxy = proxy_factory(arm)
    judge = _judge_of(proxy)
    common, middle = _through(client_orb, proxy)
    assert common.getManipInfo()[0].id == 0
    assert common.getState()[0].id == 0
    assert middle.setSpeedJoint(INVALID_SPEED_RATIO).id != 0
    # the judge has judged all three once it printed the third one's finding
    _wait_for(
        lambda: "client CLIENT.INVALID_ARGUMENT: call #3" in proxy.log.read_text(),
        JUDGE_WAIT_S,
        "the judge did not judge the calls",
    )
    status: int | None = None
    with _adopting_orphans() as adopting:
        try:
            os.kill(proxy.proc.pid, signal.SIGKILL)
            proxy.proc.wait(STOP_TIMEOUT_S)
            if adopting:  # the judge is our child now: its own exit status
                status = _reap(judge.pid, JUDGE_WAIT_S)
                assert status is not None, "the judge outlived its proxy"
            else:
                _wait_for(lambda: _ended(judge), JUDGE_WAIT_S, "the judge lives on")
        finally:
            if not _ended(judge):
                judge.kill()
                if adopting:
                    _reap(judge.pid, STOP_TIMEOUT_S)
    assert status in (None, 0)  # no rule was violated
    report = proxy.report()
    assert report["summary"]["completed"] is False
    assert "killed" in report["abort_reason"]
    assert report["verifier"]["calls"] == 3
    trace = read_trace(proxy.report_dir / "trace.mcap")
    assert trace.complete, trace.problem
    assert [c["op"] for c in trace.calls] == [
        "getManipInfo",
        "getState",
        "setSpeedJoint",
    ]
    assert (proxy.report_dir / "report.html").is_file()
    assert "verifier: 3 calls judged" in proxy.log.read_text()


def _traced_calls(path: Path) -> int:
    try:
        return len(read_trace(path).calls)
    except Exception:  # noqa: BLE001 - not written yet
        return 0


def test_a_killed_judge_is_said_once_and_calls_still_go_through(
    serve, proxy_factory, client_orb
):
    arm = serve()
    proxy = proxy_factory(arm)
    judge = _judge_of(proxy)
    common, middle = _through(client_orb, proxy)
    assert middle.setSpeedJoint(INVALID_SPEED_RATIO).id != 0
    trace = proxy.report_dir / "trace.mcap"
    _wait_for(
        lambda: _traced_calls(trace) == 1, JUDGE_WAIT_S, "the call was not traced"
    )
    judge.kill()  # the proxy's child: the proxy reaps it when it stops
    _wait_for(lambda: _ended(judge), JUDGE_WAIT_S, "the judge lived on")

    def call_then_look() -> bool:
        ret, _ = common.getState()
        assert ret.id == 0
        return JUDGE_GONE in proxy.err_log.read_text()

    _wait_for(call_then_look, JUDGE_WAIT_S, "the proxy did not say the judge died")
    for _ in range(20):
        assert common.getState()[0].id == 0
        assert middle.setSpeedJoint(50).id == 0
    assert proxy.proc.poll() is None
    assert proxy.stop() == 2
    errors = proxy.err_log.read_text()
    assert errors.count(JUDGE_GONE) == 1, errors
    assert "Traceback" not in errors
    # the proxy judged what the judge had traced, and says the rest was not
    assert "the judge process was killed before the end" in errors
    report = proxy.report()
    assert report["summary"]["completed"] is False
    assert "was killed" in report["abort_reason"]
    assert report["verifier"]["calls"] == 1
    assert report["client_findings"]["kinds"]["CLIENT.INVALID_ARGUMENT"]["count"] == 1
    assert "verifier: 1 calls judged" in proxy.log.read_text()
