"""The protocol verifier end to end: ``jara-conform proxy`` between the suite
and an arm (the reference, then a faulty one), and ``jara-conform verify`` on
the traces it and the suite wrote. Every process is started here and stopped
here by its pid."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import REPO_ROOT, TIMEOUT_SCALE

RUN_TIMEOUT_S = 240 * TIMEOUT_SCALE
START_TIMEOUT_S = 60 * TIMEOUT_SCALE
STOP_TIMEOUT_S = 60 * TIMEOUT_SCALE
# A handful of rules of several kinds (servo, settings read back, arguments),
# so that one suite run through the proxy takes seconds.
RULES = "COMMON.SERVO.*,STATE.SERVO,MID.MOVE.1,COMMON.LIMIT.2,COMMON.LIMIT.3"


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
        with self.log.open("wb") as stream, (folder / "proxy.stderr").open("wb") as e:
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


def test_proxy_names_the_rule_the_suite_fails(serve, proxy_factory, tmp_path):
    arm = serve("--fault", "soft_limit_read_back_stale")
    proxy = proxy_factory(arm)
    suite = _suite(proxy.out, tmp_path / "suite", rules="COMMON.LIMIT.2")
    assert suite.returncode == 1, suite.stdout + suite.stderr
    suite_report = json.loads((tmp_path / "suite" / "report.json").read_text())
    assert _verdicts(suite_report)["COMMON.LIMIT.2"] == "fail"
    assert proxy.stop() == 1
    assert _verdicts(proxy.report())["COMMON.LIMIT.2"] == "fail"
    printed = proxy.log.read_text()
    assert "violation COMMON.LIMIT.2:" in printed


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
