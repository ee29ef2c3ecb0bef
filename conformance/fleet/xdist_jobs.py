"""pytest plugin: each fleet target is one test item, scheduled by pytest-xdist.

``jara-conform fleet`` runs pytest with this plugin, the fleet's plan (the
checked targets, as JSON) in ``--jara-fleet-plan`` and ``--dist loadgroup``.
Every worker, local or behind an execnet gateway, builds the same items from
the plan: one :class:`TargetJob` per target, whose node id is the target's
name (no file path, so hosts with the suite installed in different places
still agree on the collection, as xdist requires). Each item carries an
``xdist_group`` mark naming its arm, so the targets of one arm go to one
worker, which runs them one after the other: one arm is never driven by two
workers at once. On the worker's host a lock file per arm also keeps two
fleets run at once from sharing an arm.

A job runs ``python -m conformance.cli run ...`` (the worker's own Python, so
on a remote host the suite installed there) in a temporary directory, then
sends its result back in the test report's ``user_properties``: the exit
status, timings, and the report directory packed as a base64 tar.gz. The
controller (``conformance/fleet/runner.py``) unpacks it; nothing needs a file
system shared between hosts.
"""

from __future__ import annotations

import base64
import contextlib
import fcntl
import hashlib
import io
import json
import os
import shlex
import signal
import socket
import subprocess
import sys
import tarfile
import tempfile
import time
from collections.abc import Iterator
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import pytest

from conformance.fleet.config import Fleet, Target

RESULT_PROPERTY = "jara_fleet_job"
RUN_LOG = "run.log"
# After SIGTERM a run stops its reference arm and writes its report.
JOB_STOP_GRACE_S = 20.0
LOCK_POLL_S = 0.2
# How many last lines of the run's output say why it did not complete.
REASON_LINES = 3
EXIT_NOT_COMPLETED = 2


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("jara-fleet", "jara-conformance fleet runs")
    group.addoption(
        "--jara-fleet-plan",
        dest="jara_fleet_plan",
        default=None,
        metavar="JSON",
        help="the fleet's checked targets (set by jara-conform fleet)",
    )


class JobNotConformant(Exception):
    """The target's run did not end conformant: the item fails with one line."""


class TargetJob(pytest.Item):
    """One target's whole ``jara-conform run``, as one test item."""

    def __init__(self, *, target: Target, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.target = target

    def runtest(self) -> None:
        worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
        result = run_job(self.target, worker)
        self.user_properties.append((RESULT_PROPERTY, json.dumps(result)))
        if result["exit_status"] != 0:
            raise JobNotConformant(outcome_line(result))

    def repr_failure(self, excinfo: pytest.ExceptionInfo[BaseException], style=None):
        if isinstance(excinfo.value, JobNotConformant):
            return str(excinfo.value)
        return super().repr_failure(excinfo)

    def reportinfo(self) -> tuple[str, int | None, str]:
        return "fleet", None, f"target {self.target.name}"


@pytest.hookimpl(tryfirst=True)  # before xdist suffixes node ids with the group
def pytest_collection_modifyitems(
    session: pytest.Session, config: pytest.Config, items: list[pytest.Item]
) -> None:
    plan = config.getoption("jara_fleet_plan")
    if not plan:
        return
    fleet = Fleet.from_json(json.loads(plan))
    jobs: list[pytest.Item] = []
    for target in fleet.targets:
        job = TargetJob.from_parent(
            session, name=target.name, nodeid=target.name, target=target
        )
        job.add_marker(pytest.mark.xdist_group(name=target.arm))
        jobs.append(job)
    items[:] = jobs


def outcome_line(result: dict[str, Any]) -> str:
    """One line: how the target's run ended."""
    status = result["exit_status"]
    meaning = {0: "conformant", 1: "not conformant"}.get(status, "not completed")
    text = f"{result['target']}: {meaning} (exit {status}, {result['duration_s']:.1f} s"
    text += f", {result['worker']} on {result['host']})"
    if result.get("reason"):
        text += f": {result['reason']}"
    return text


def run_job(target: Target, worker: str) -> dict[str, Any]:
    """Run the target's suite in a fresh directory and return its result."""
    started = time.time()
    job_dir = Path(tempfile.mkdtemp(prefix=f"jara-fleet-{target.name}-"))
    result: dict[str, Any] = {
        "target": target.name,
        "worker": worker,
        "host": socket.gethostname(),
        "started": datetime.fromtimestamp(started, timezone.utc).isoformat(),
        "t0": started,
        "reason": "",
    }
    try:
        target.write_inputs(job_dir)
        args = target.run_args(job_dir)
        result["command"] = "jara-conform " + shlex.join(args).replace(
            str(job_dir), "JOB_DIR"
        )
        deadline = started + target.job_timeout_s
        try:
            with _arm_lock(target, deadline):
                result["t_run"] = time.time()
                status, reason = _run(args, job_dir, deadline)
        except TimeoutError as exc:
            status, reason = EXIT_NOT_COMPLETED, str(exc)
        result["exit_status"] = status
        result["reason"] = reason
        result["t1"] = time.time()
        result["duration_s"] = result["t1"] - started
        result["archive"] = _pack(job_dir)
    finally:
        _remove(job_dir)
    return result


def _run(args: list[str], job_dir: Path, deadline: float) -> tuple[int, str]:
    """Run ``jara-conform`` with ``args``; its exit status and, when it did not
    end with a verdict, why."""
    log_path = job_dir / RUN_LOG
    cmd = [sys.executable, "-m", "conformance.cli", *args]
    with log_path.open("wb") as log:
        try:
            # Its own session, so that a stop reaches its reference arm too.
            process = subprocess.Popen(
                cmd,
                stdout=log,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                start_new_session=True,
            )
        except OSError as exc:
            return EXIT_NOT_COMPLETED, f"cannot start {cmd[0]}: {exc.strerror}"
        try:
            status = process.wait(max(0.0, deadline - time.time()))
        except subprocess.TimeoutExpired:
            _stop(process)
            return (
                EXIT_NOT_COMPLETED,
                "the job ran past its job_timeout_s and was stopped",
            )
        finally:
            if process.poll() is None:  # interrupted: never leave it running
                _stop(process)
    if status in (0, 1):
        return status, ""
    if status != EXIT_NOT_COMPLETED:
        return EXIT_NOT_COMPLETED, f"jara-conform run ended with status {status}"
    return status, _why_not_completed(job_dir)


def _why_not_completed(job_dir: Path) -> str:
    """The run's own reason: its report's abort_reason, else its last error
    line, else the end of its output."""
    try:
        report = json.loads((job_dir / "report" / "report.json").read_text("utf-8"))
        if report.get("abort_reason"):
            return str(report["abort_reason"])
    except (OSError, ValueError, AttributeError):
        pass
    text = (job_dir / RUN_LOG).read_text(encoding="utf-8", errors="replace")
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    errors = [line for line in lines if line.startswith("jara-conform")]
    if errors:
        return errors[-1]
    return " / ".join(lines[-REASON_LINES:]) or "no output"


def _stop(process: subprocess.Popen) -> None:
    """SIGTERM to the run's process group (its leader is the pid we started),
    then SIGKILL if it does not end in time."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(process.pid, signal.SIGTERM)
    try:
        process.wait(JOB_STOP_GRACE_S)
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGKILL)
        process.wait()


@contextlib.contextmanager
def _arm_lock(target: Target, deadline: float) -> Iterator[None]:
    """Hold this host's lock on the target's arm (none for a bundled
    reference: each target starts its own)."""
    if target.bundled:
        yield
        return
    folder = Path(tempfile.gettempdir()) / "jara-fleet-locks"
    folder.mkdir(exist_ok=True)
    digest = hashlib.sha1(target.arm.encode()).hexdigest()[:16]
    with (folder / f"{digest}.lock").open("a") as handle:
        while True:
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.time() > deadline:
                    raise TimeoutError(
                        f"the arm {target.arm} stayed busy with another fleet run "
                        "past job_timeout_s"
                    ) from None
                time.sleep(LOCK_POLL_S)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def _pack(job_dir: Path) -> str:
    """The run's report directory and its log, as base64 of a tar.gz."""
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode="w:gz") as tar:
        report = job_dir / "report"
        if report.is_dir():
            for path in sorted(report.iterdir()):
                tar.add(path, arcname=path.name)
        tar.add(job_dir / RUN_LOG, arcname=RUN_LOG)
    return base64.b64encode(buffer.getvalue()).decode("ascii")


def unpack(archive: str, folder: Path) -> None:
    """Write a job's files into ``folder`` (the controller's side)."""
    folder.mkdir(parents=True, exist_ok=True)
    data = base64.b64decode(archive)
    with tarfile.open(fileobj=io.BytesIO(data), mode="r:gz") as tar:
        if hasattr(tarfile, "data_filter"):  # Python 3.10.12+, 3.11.4+
            tar.extractall(folder, filter="data")
        else:  # pragma: no cover - older patch releases
            tar.extractall(folder)  # noqa: S202 - our own worker's archive


def _remove(folder: Path) -> None:
    import shutil

    shutil.rmtree(folder, ignore_errors=True)
