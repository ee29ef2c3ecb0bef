"""The bundled reference started before the run's imports (issue 18): the run
takes it over, or stops it by its pid when the options are refused; its log
ends in the report folder and nothing is left in the temporary folder."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from conftest import REPO_ROOT, TIMEOUT_SCALE

from conformance.suite import reference_process
from conformance.suite.reference_process import spawn_reference, start_reference

RUN_TIMEOUT_S = 120.0 * TIMEOUT_SCALE


def processes_naming(text: str) -> list[int]:
    """The pids whose command line contains ``text``."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ")
        except OSError:
            continue
        if text.encode() in cmdline:
            found.append(int(entry.name))
    return found


def run(tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    temp = tmp_path / "tmp"
    temp.mkdir(exist_ok=True)
    return subprocess.run(
        [sys.executable, "-m", "conformance.cli", "run", *args],
        capture_output=True,
        text=True,
        timeout=RUN_TIMEOUT_S,
        cwd=REPO_ROOT,
        stdin=subprocess.DEVNULL,
        env={**os.environ, "TMPDIR": str(temp)},
    )


def test_a_run_takes_over_the_early_reference_and_keeps_its_log(tmp_path):
    report = tmp_path / "report"
    done = run(tmp_path, "--rules", "COMMON.INFO.1", "--report-dir", str(report))
    assert done.returncode == 0, done.stdout + done.stderr
    log = (report / "reference-arm.log").read_text()
    assert "common: corbaloc::127.0.0.1:" in log
    assert list((tmp_path / "tmp").iterdir()) == []
    assert processes_naming(str(tmp_path / "tmp")) == []


def test_refused_options_stop_the_early_reference(tmp_path):
    report = tmp_path / "report"
    done = run(tmp_path, "--rules", "NOPE.1", "--report-dir", str(report))
    assert done.returncode == 2, done.stdout + done.stderr
    assert "matches no rule id" in done.stderr
    assert "Traceback" not in done.stderr
    assert list((tmp_path / "tmp").iterdir()) == []
    assert processes_naming(str(tmp_path / "tmp")) == []
    assert not report.exists()


def test_a_log_that_cannot_be_moved_is_copied_at_the_end(tmp_path, monkeypatch):
    """The report folder on another file system: the log stays where the
    process writes it and is copied there once the process has ended."""
    monkeypatch.setenv("TMPDIR", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    monkeypatch.setattr(reference_process.tempfile, "tempdir", None)

    def cross_device(src, dst):
        raise OSError(18, "Invalid cross-device link")

    monkeypatch.setattr(reference_process.os, "replace", cross_device)
    spawned = spawn_reference("two_axis")
    try:
        arm = start_reference("two_axis", tmp_path / "report", spawned=spawned)
    except BaseException:
        spawned.stop()
        raise
    assert arm.log_copy == tmp_path / "report" / "reference-arm.log"
    arm.stop()
    assert (
        "common: corbaloc::" in (tmp_path / "report" / "reference-arm.log").read_text()
    )
    assert spawned.process.returncode is not None
    assert list((tmp_path / "tmp").iterdir()) == []


def test_an_early_reference_that_dies_is_said_once(tmp_path):
    report = tmp_path / "report"
    done = run(tmp_path, "--reference-model", "no_such", "--report-dir", str(report))
    assert done.returncode == 2, done.stdout + done.stderr
    assert "the reference arm exited" in done.stderr
    assert "no_such" in done.stderr
    assert "Traceback" not in done.stderr
    assert (report / "reference-arm.log").is_file()
    assert list((tmp_path / "tmp").iterdir()) == []
