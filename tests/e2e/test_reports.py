"""The reports of a real run, read the way their readers read them.

One short run against the bundled reference (``--quick``, a few rules with
motions, ``--package``, ``--expect``) writes every report; each is then read
by its own reader: report.json against its JSON schema, junit.xml by
junitparser, report.html by headless Chromium (skipped with its reason where
Debian's chromium is absent), trace.mcap by the mcap reader. A second run is
killed mid-way: its trace must still read, and ``jara-conform report`` must
make a report of it.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from importlib import resources
from pathlib import Path

import jsonschema
import psutil
import pytest
from conftest import REPO_ROOT, TIMEOUT_SCALE
from junitparser import Failure, JUnitXml, Skipped

from conformance.report.mcap_trace import (
    CALL_TOPIC,
    CASE_TOPIC,
    SCHEMAS,
    read_trace,
)
from conformance.spec.rules import load_catalogue

RUN_TIMEOUT_S = 240 * TIMEOUT_SCALE
BROWSER_TIMEOUT_S = 60 * TIMEOUT_SCALE
KILL_AFTER_CASES = 3  # the killed run dies once this many cases are traced
KILL_WAIT_S = 120 * TIMEOUT_SCALE
POLL_S = 0.2
STOP_TIMEOUT_S = 10 * TIMEOUT_SCALE
RULES = "RET.3,STATE.MOVING,MID.PTP.J.1,MID.LIN.1"
EXPECT = """\
["STATE.MOVING"]
verdict = "fail"
reason = "made up for the test: the reference passes it"

["NO.SUCH.RULE"]
verdict = "fail"
reason = "an entry for a rule that does not exist"
"""
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
)
MIN_SCREENSHOT_COLOURS = 16  # a blank or broken page has a handful


def jara_conform(*args: str, timeout_s: float = RUN_TIMEOUT_S):
    return subprocess.run(
        [sys.executable, "-m", "conformance.cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout_s,
        cwd=REPO_ROOT,
        stdin=subprocess.DEVNULL,
    )


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> tuple[subprocess.CompletedProcess, Path]:
    folder = tmp_path_factory.mktemp("reports")
    expect = folder.parent / "expect.toml"
    expect.write_text(EXPECT, encoding="utf-8")
    done = jara_conform(
        "run",
        "--seed",
        "3",
        "--quick",
        "--rules",
        RULES,
        "--report-dir",
        str(folder),
        "--package",
        "--expect",
        str(expect),
    )
    return done, folder


def test_an_unexpected_pass_fails_the_run_and_stale_entries_are_said(run_dir):
    done, folder = run_dir
    assert done.returncode == 1, done.stdout + done.stderr
    assert "UNEXPECTED PASS" in done.stdout and "STATE.MOVING" in done.stdout
    assert re.search(r"stale\s+NO\.SUCH\.RULE", done.stdout)
    assert "expectations gate: FAILED" in done.stdout
    for name in ("report.json", "junit.xml", "report.html", "trace.mcap"):
        assert (folder / name).is_file(), name


def test_report_json_follows_its_schema(run_dir):
    _, folder = run_dir
    report = json.loads((folder / "report.json").read_text())
    schema = json.loads(
        resources.files("conformance.report")
        .joinpath("report.schema.json")
        .read_text("utf-8")
    )
    jsonschema.validate(report, schema)
    ids = [rule["id"] for rule in report["rules"]]
    assert ids == load_catalogue().ids()
    assert report["summary"]["certifiable"] is False  # --rules and --quick
    statuses = {e["rule_id"]: e["status"] for e in report["expectations"]["entries"]}
    assert statuses == {"STATE.MOVING": "unexpected_pass", "NO.SUCH.RULE": "stale"}


def test_junit_has_one_testcase_per_case_and_rule(run_dir):
    _, folder = run_dir
    report = json.loads((folder / "report.json").read_text())
    xml = JUnitXml.fromfile(str(folder / "junit.xml"))
    testcases = [case for suite in xml for case in suite]
    assert len(testcases) == sum(
        1 if r["verdict"] == "skipped" else max(1, len(r["cases"]))
        for r in report["rules"]
    )
    by_rule: dict[str, list] = {}
    for case in testcases:
        by_rule.setdefault(case.classname, []).append(case)
    # Deselected rules are shown skipped, never passed.
    deselected = [r["id"] for r in report["rules"] if r["verdict"] == "skipped"]
    assert deselected
    for rule_id in deselected:
        assert all(isinstance(c.result[0], Skipped) for c in by_rule[rule_id])
    moving = by_rule["STATE.MOVING"]
    assert any(
        isinstance(r, Failure) and r.type == "unexpected_pass"
        for c in moving
        for r in c.result
    )


def test_trace_reads_back_with_the_mcap_reader(run_dir):
    from mcap.reader import make_reader

    _, folder = run_dir
    with open(folder / "trace.mcap", "rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        topics = {channel.topic for channel in summary.channels.values()}
        assert set(SCHEMAS) <= topics
        schemas = {s.encoding for s in summary.schemas.values()}
        assert schemas == {"jsonschema"}
        calls = [
            json.loads(message.data)
            for _schema, channel, message in reader.iter_messages(topics=[CALL_TOPIC])
            if channel.topic == CALL_TOPIC
        ]
        cases = list(reader.iter_messages(topics=[CASE_TOPIC]))
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    assert calls and {"op", "args", "code", "t_start", "t_end"} <= set(calls[0])
    assert all(c["t_end"] >= c["t_start"] for c in calls)
    assert cases
    assert {"jara.run", "jara.target", "jara.summary"} <= set(metadata)
    assert json.loads(metadata["jara.run"]["seed"]) == 3
    trace = read_trace(folder / "trace.mcap")
    assert trace.complete and trace.report is not None
    assert any(s["kind"] == "joint" for s in trace.samples)


def test_rebuilt_reports_and_the_package(run_dir, tmp_path):
    _, folder = run_dir
    done = jara_conform("report", str(folder), "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "report.html").stat().st_size > 10_000
    original = JUnitXml.fromfile(str(folder / "junit.xml"))
    rebuilt = JUnitXml.fromfile(str(tmp_path / "junit.xml"))
    assert (rebuilt.tests, rebuilt.failures, rebuilt.skipped) == (
        original.tests,
        original.failures,
        original.skipped,
    )
    done = jara_conform("verify-package", str(folder / "certification-package.tar.gz"))
    assert done.returncode == 0, done.stdout + done.stderr
    assert "intact" in done.stdout
    same = folder / "report.json"
    done = jara_conform("compare", str(folder), str(same))
    assert done.returncode == 0 and "no rule changed verdict" in done.stdout


def _chromium() -> str:
    path = shutil.which("chromium") or shutil.which("chromium-browser")
    if path is None:
        pytest.skip(
            "Debian's chromium is not installed (apt-get install chromium; "
            ".ci/run installs it)"
        )
    return path


def test_html_in_a_real_browser(run_dir, tmp_path):
    from PIL import Image

    _, folder = run_dir
    browser = _chromium()
    page = (folder / "report.html").resolve().as_uri()
    common = [browser, *CHROMIUM_FLAGS, "--window-size=1400,2000"]
    dom = subprocess.run(
        [*common, f"--user-data-dir={tmp_path / 'profile-dom'}", "--dump-dom", page],
        capture_output=True,
        text=True,
        timeout=BROWSER_TIMEOUT_S,
    )
    assert dom.returncode == 0, dom.stderr[-2000:]
    html = dom.stdout
    rows = re.findall(r'<tr class="rule" data-verdict="(\w+)"', html)
    assert len(rows) == len(load_catalogue())
    assert 'id="coverage-matrix"' in html and 'id="verdict-badge"' in html
    assert "Not certifiable, because" in html
    assert "<svg" in html  # at least one plot
    shot = tmp_path / "report.png"
    done = subprocess.run(
        [*common, f"--user-data-dir={tmp_path / 'profile-shot'}",
         f"--screenshot={shot}", page],
        capture_output=True,
        text=True,
        timeout=BROWSER_TIMEOUT_S,
    )  # fmt: skip
    assert done.returncode == 0 and shot.is_file(), done.stderr[-2000:]
    with Image.open(shot) as image:
        assert image.size == (1400, 2000)
        colours = image.convert("RGB").getcolors(maxcolors=1 << 20) or []
    assert len(colours) >= MIN_SCREENSHOT_COLOURS


def _stop(pid: int) -> None:
    try:
        proc = psutil.Process(pid)
        proc.terminate()
        proc.wait(STOP_TIMEOUT_S)
    except psutil.NoSuchProcess:
        return
    except psutil.TimeoutExpired:
        proc.kill()


def test_a_killed_run_leaves_a_readable_trace_and_a_report(tmp_path):
    folder = tmp_path / "killed"
    proc = subprocess.Popen(
        [sys.executable, "-m", "conformance.cli", "run", "--seed", "5", "--quick",
         "--report-dir", str(folder)],
        cwd=REPO_ROOT,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )  # fmt: skip
    children: list[int] = []
    try:
        deadline = time.monotonic() + KILL_WAIT_S
        trace_path = folder / "trace.mcap"
        while time.monotonic() < deadline:
            assert proc.poll() is None, "the run ended before it could be killed"
            if trace_path.is_file() and trace_path.stat().st_size:
                if len(read_trace(trace_path).cases) >= KILL_AFTER_CASES:
                    break
            time.sleep(POLL_S)
        else:
            pytest.fail(f"no {KILL_AFTER_CASES} cases traced in {KILL_WAIT_S} s")
        children = [c.pid for c in psutil.Process(proc.pid).children(recursive=True)]
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(STOP_TIMEOUT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(STOP_TIMEOUT_S)
        for pid in children:  # the reference arm the killed run had started
            _stop(pid)
    assert not (folder / "report.json").exists()
    trace = read_trace(folder / "trace.mcap")
    assert not trace.complete and trace.problem
    assert len(trace.cases) >= KILL_AFTER_CASES and trace.calls
    done = jara_conform("report", str(folder))
    assert done.returncode == 0, done.stderr
    report = json.loads((folder / "report.json").read_text())
    assert report["summary"]["completed"] is False
    assert report["summary"]["conformant"] is False
    assert "did not finish" in (folder / "report.html").read_text()
