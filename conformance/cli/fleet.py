"""``jara-conform fleet FLEET.toml``: run many targets' suites at once, write
the fleet's reports, exit with the worst target's status."""

from __future__ import annotations

import argparse
import sys
from datetime import datetime, timezone
from pathlib import Path

from conformance.fleet.config import FleetError, check_reference_names, load_fleet
from conformance.fleet.report import write_fleet_reports
from conformance.fleet.runner import (
    EXIT_USAGE,
    default_workers,
    run_fleet,
    worst_status,
)
from conformance.suite import console


def _default_report_dir() -> Path:
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    return Path("reports") / f"fleet-{stamp}"


def fleet_command(args: argparse.Namespace) -> int:
    try:
        fleet = load_fleet(args.fleet_file)
        check_reference_names(fleet)
    except FleetError as exc:
        console.line(f"jara-conform fleet: {exc}", err=True)
        return EXIT_USAGE
    if args.numprocesses is not None and args.tx:
        console.line(
            "jara-conform fleet: give -n N (local workers) or --tx SPEC, not both "
            "(--tx 2*popen adds two local workers to remote ones)",
            err=True,
        )
        return EXIT_USAGE
    if args.numprocesses is not None and args.numprocesses < 0:
        console.line("jara-conform fleet: -n must be 0 or more", err=True)
        return EXIT_USAGE
    for target in fleet.targets:
        if not target.bundled and not target.yes:
            console.line(
                f"jara-conform fleet: warning: target {target.name!r} is an arm "
                "given by address and has no 'yes = true': its run cannot ask "
                "before the first motion (a fleet job has no terminal)",
                err=True,
            )
    report_dir = Path(args.report_dir) if args.report_dir else _default_report_dir()
    numprocesses = (
        args.numprocesses if args.numprocesses is not None else default_workers(fleet)
    )
    where = (
        f"{len(args.tx)} execnet gateway(s)"
        if args.tx
        else f"{numprocesses} local worker(s)"
        if numprocesses
        else "this process"
    )
    console.line(f"fleet {fleet.name}: {len(fleet.targets)} target(s) on {where}")
    stdout = sys.stdout
    run = run_fleet(
        fleet,
        report_dir,
        numprocesses,
        args.tx,
        say=lambda text: print(text, file=stdout, flush=True),
    )
    paths = write_fleet_reports(run)
    status = worst_status(run)
    for path in paths:
        console.line(f"report: {path}")
    meaning = {0: "every target conformant", 1: "some target not conformant"}
    console.line(
        f"fleet {fleet.name}: {meaning.get(status, 'some target not completed')} "
        f"(exit {status}, {run.duration_s:.1f} s)"
    )
    return status
