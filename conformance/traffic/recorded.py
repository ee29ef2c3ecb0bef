"""``jara-conform verify TRACE.mcap``: the proxy's judgement, offline.

:func:`verify_trace` reads a trace the suite or the proxy wrote and feeds its
calls to a :class:`~conformance.verifier.Verifier` in the order the proxy
would have (:func:`~conformance.verifier.verify_calls`), with the level,
timeout scale and feedback noise the trace's run used; :func:`verify_command`
is the command: it prints the findings, writes report.json and report.html
and exits with the verifier's status. The proxy also judges its own trace
this way when its judge process was lost.
"""

from __future__ import annotations

import math
import sys
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from conformance.report.mcap_trace import TraceError, read_trace
from conformance.report.verifier_report import (
    FindingPrinter,
    exit_status,
    publish_verdicts,
    verifier_report,
)
from conformance.spec.profile import DEFAULT_FEEDBACK_NOISE_RAD
from conformance.spec.verdicts import LEVELS
from conformance.verifier import Finding, Verifier, verify_calls
from conformance.verifier.values import as_number

EXIT_USAGE = 2


def verify_trace(
    path: Path,
    *,
    level: str | None = None,
    timeout_scale: float | None = None,
    feedback_noise: float | None = None,
) -> tuple[dict, list[dict], list[Finding]]:
    """Judge a trace the suite or the proxy wrote: (report, records, findings).

    Level, scale and noise default to what the trace's run used, so a proxy's
    trace gives the verdicts the proxy gave. Raises ``TraceError``.
    """
    started = time.monotonic()
    trace = read_trace(path)
    run = trace.metadata.get("jara.run", {})
    manip_info = trace.metadata.get("jara.target", {}).get("manip_info")
    level = level or (run.get("level") if run.get("level") in LEVELS else "strict")
    scale = timeout_scale or _positive(run.get("timeout_scale")) or 1.0
    noise = feedback_noise
    if noise is None:
        noise = _positive(run.get("feedback_noise"), allow_zero=True)
    verifier = Verifier(
        manip_info if isinstance(manip_info, dict) else None,
        level,
        scale,
        DEFAULT_FEEDBACK_NOISE_RAD if noise is None else noise,
    )
    found = verify_calls(verifier, trace.calls)
    report = verifier_report(
        verifier,
        target={
            "common": str(run.get("common") or "(unknown)"),
            "middle": run.get("middle") or None,
            "manip_info": verifier.manip_info,
        },
        started=datetime.now(timezone.utc).isoformat(timespec="seconds"),
        duration_s=time.monotonic() - started,
        completed=trace.complete,
        source={
            "source": "trace",
            "trace": str(path),
            "trace_kind": str(run.get("kind") or "suite"),
            "trace_complete": trace.complete,
        },
        abort_reason=trace.problem or None,
    )
    return report, trace.records(), found


def _positive(value: Any, allow_zero: bool = False) -> float | None:
    number = as_number(value)
    if number is None or not math.isfinite(number):
        return None
    return number if number > 0 or (allow_zero and number == 0) else None


def verify_command(args: Any) -> int:
    """``jara-conform verify TRACE.mcap``: the proxy's judgement, offline."""

    def say(text: str, err: bool = False) -> None:
        print(text, file=sys.stderr if err else sys.stdout, flush=True)

    scale = args.timeout_scale
    if scale is not None and not (math.isfinite(scale) and scale > 0):
        say("jara-conform verify: --timeout-scale must be a positive number", True)
        return EXIT_USAGE
    path = Path(args.trace)
    if not path.is_file():
        say(f"jara-conform verify: {path} is not a file", True)
        return EXIT_USAGE
    try:
        report, records, found = verify_trace(
            path, level=args.level, timeout_scale=scale
        )
    except TraceError as exc:
        say(f"jara-conform verify: {exc}", True)
        return EXIT_USAGE
    show = FindingPrinter(say)
    for finding in found:
        show(finding)
    if args.report_dir:
        folder = Path(args.report_dir)
    else:
        stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
        folder = Path("reports") / f"{stamp}-verify"
    try:
        publish_verdicts(report, records, folder, say)
    except OSError as exc:
        say(f"jara-conform verify: cannot write {folder}: {exc}", True)
        return EXIT_USAGE
    return exit_status(report)
