"""``jara-conform fleet FLEET.toml``: run every target's suite on xdist workers.

The controller: check the fleet file, run pytest in this process with the
job plugin (``conformance/fleet/xdist_jobs.py``) on ``-n N`` local worker
processes or on the execnet gateways given with ``--tx``, unpack each job's
report directory into ``<report dir>/targets/<name>/`` as results arrive,
then write the fleet reports. The exit status is the worst target's: 0 every
target conformant, 1 some target not conformant, 2 some target's run (or the
fleet itself) could not be made.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import pytest

from conformance.fleet.config import Fleet
from conformance.fleet.xdist_jobs import (
    EXIT_NOT_COMPLETED,
    RESULT_PROPERTY,
    outcome_line,
    unpack,
)

EXIT_USAGE = 2
TARGETS_DIR = "targets"
PYTEST_LOG = "pytest.log"
_LONGREPR_LINES = 3  # of a worker crash or a harness error, in the reason


@dataclass
class FleetRun:
    """What came back from the workers."""

    fleet: Fleet
    report_dir: Path
    workers: list[str]
    started: str
    duration_s: float = 0.0
    results: dict[str, dict[str, Any]] = field(default_factory=dict)
    pytest_status: int = 0


class _Collector:
    """The controller's plugin: takes each job's result as it arrives."""

    def __init__(self, run: FleetRun, say: Callable[[str], None]) -> None:
        self.run = run
        self.say = say

    @pytest.hookimpl
    def pytest_runtest_logreport(self, report: pytest.TestReport) -> None:
        name = report.nodeid.split("@", 1)[0]  # xdist adds "@group"
        if name not in {t.name for t in self.run.fleet.targets}:
            return
        if name in self.run.results:  # the teardown report repeats the result
            return
        for key, value in report.user_properties:
            if key == RESULT_PROPERTY:
                self._take(name, json.loads(value))
                return
        if report.failed:
            # No result: the worker crashed, or the job itself broke.
            text = str(report.longrepr or "no report").strip().splitlines()
            reason = " / ".join(line.strip() for line in text[-_LONGREPR_LINES:])
            self._take(
                name,
                {
                    "target": name,
                    "exit_status": EXIT_NOT_COMPLETED,
                    "reason": f"the job broke: {reason}",
                    "worker": _worker_id(report),
                    "host": "?",
                    "duration_s": report.duration,
                },
            )

    def _take(self, name: str, result: dict[str, Any]) -> None:
        folder = self.run.report_dir / TARGETS_DIR / name
        if folder.exists():
            shutil.rmtree(folder)
        archive = result.pop("archive", None)
        if archive:
            unpack(archive, folder)
        self.run.results[name] = result
        self.say(outcome_line(result))


def _worker_id(report: pytest.TestReport) -> str:
    """The xdist worker a report came from ("gw0"), where xdist says it."""
    gateway = getattr(getattr(report, "node", None), "gateway", None)
    return str(getattr(gateway, "id", "?"))


def pytest_args(fleet: Fleet, numprocesses: int, tx: list[str]) -> list[str]:
    """The pytest command line of a fleet run (workers get it too)."""
    args = [
        "-p",
        "no:cacheprovider",
        "-c",
        os.devnull,
        # The plugin is imported before pytest could rewrite its asserts.
        "-W",
        "ignore::pytest.PytestAssertRewriteWarning",
        "-p",
        "conformance.fleet.xdist_jobs",
        "--jara-fleet-plan",
        json.dumps(fleet.to_json()),
    ]
    if os.environ.get("PYTEST_DISABLE_PLUGIN_AUTOLOAD"):
        args += ["-p", "xdist.plugin"]
    if tx:
        args += [item for spec in tx for item in ("--tx", spec)]
    elif numprocesses > 0:
        args += ["-n", str(numprocesses)]
    if tx or numprocesses > 0:
        # Targets of one arm share an xdist_group: one worker, one at a time.
        args += ["--dist", "loadgroup"]
    # A package with no test files: the items come from the plan alone.
    args += ["--pyargs", "conformance.fleet"]
    return args


def default_workers(fleet: Fleet) -> int:
    """One local worker per target, at most one per CPU."""
    return max(1, min(len(fleet.targets), os.cpu_count() or 1))


def run_fleet(
    fleet: Fleet,
    report_dir: Path,
    numprocesses: int,
    tx: list[str] | None = None,
    say: Callable[[str], None] = print,
) -> FleetRun:
    """Run every target's job; the results, each job's files unpacked."""
    tx = list(tx or [])
    report_dir.mkdir(parents=True, exist_ok=True)
    workers = tx or (["popen"] * numprocesses if numprocesses else ["in-process"])
    run = FleetRun(
        fleet=fleet,
        report_dir=report_dir,
        workers=workers,
        started=datetime.now(timezone.utc).isoformat(timespec="seconds"),
    )
    t0 = time.monotonic()
    # pytest's own terminal output (xdist needs its terminal reporter) goes
    # to a log beside the reports; the person sees one line per target.
    with (report_dir / PYTEST_LOG).open("w", encoding="utf-8") as log:
        with contextlib.redirect_stdout(log):
            status = pytest.main(
                pytest_args(fleet, numprocesses, tx), plugins=[_Collector(run, say)]
            )
    run.duration_s = time.monotonic() - t0
    run.pytest_status = int(status)
    for target in fleet.targets:
        if target.name not in run.results:
            run.results[target.name] = {
                "target": target.name,
                "exit_status": EXIT_NOT_COMPLETED,
                "reason": f"not run (the fleet's pytest ended with status "
                f"{int(status)})",
                "worker": "",
                "host": "",
                "duration_s": 0.0,
            }
    return run


def worst_status(run: FleetRun) -> int:
    return max((r["exit_status"] for r in run.results.values()), default=EXIT_USAGE)
