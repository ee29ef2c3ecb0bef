"""What the protocol verifier's proxy adds to a call: direct against proxied.

    python benchmarks/proxy_latency.py [--json] [--calls N] [--ops OP,...]

Starts the reference arm (``jara-conform serve``) and a proxy in front of it
(``jara-conform proxy``), both child processes on loopback ports the OS
chooses, then calls each operation from this process alternately in blocks of
``BLOCK`` calls on the arm directly and through the proxy, so both see the
same noise. Reports, per operation, the median round trip direct and proxied,
the median added latency (proxied - direct) and its ratio to the direct round
trip, against the target ratio ``TARGET_ADDED_RATIO``. The proxy records and
judges every call as it would for an application (its report is thrown away).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

DEFAULT_CALLS = 2000
# Calls back to back saturate the proxy's judging thread (it spends more
# Python time per call than a loopback round trip takes); an application polls
# at its own period, so the paced figure calls once per this interval (s).
PACED_INTERVAL_S = 0.001
DEFAULT_OPS = ("getState", "getFeedbackPosJoint")
BLOCK = 100  # calls per path before switching, to share the noise
TARGET_ADDED_RATIO = 2.0  # the target: added <= 2x the direct round trip
START_TIMEOUT_S = 60.0
STOP_TIMEOUT_S = 30.0
DEADLINE_S = 5.0


def _start(argv: list[str], out: Path, log: Path) -> subprocess.Popen:
    with open(log, "wb") as stream:
        process = subprocess.Popen(argv, stdout=stream, stderr=subprocess.STDOUT)
    limit = time.monotonic() + START_TIMEOUT_S
    while not out.exists():
        if process.poll() is not None or time.monotonic() > limit:
            _stop(process)
            raise SystemExit(f"{argv[2:4]} did not start: {log.read_text()[-2000:]}")
        time.sleep(0.05)
    return process


def _stop(process: subprocess.Popen) -> None:
    if process.poll() is None:
        os.kill(process.pid, signal.SIGTERM)
        try:
            process.wait(STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            os.kill(process.pid, signal.SIGKILL)
            process.wait()


def _refs(path: Path) -> tuple[str, str]:
    lines = dict(line.split(": ", 1) for line in path.read_text().splitlines())
    return lines["common"], lines["middle"]


def _round_trips(obj, op: str, count: int, interval_s: float = 0.0) -> list[float]:
    method = getattr(obj, op)
    times = []
    for _ in range(count):
        t0 = time.perf_counter()
        method()
        t1 = time.perf_counter()
        times.append(t1 - t0)
        if interval_s:
            time.sleep(max(0.0, interval_s - (t1 - t0)))
    return times


def measure(calls: int, ops: tuple[str, ...]) -> dict:
    from conformance.target import open_target

    python = sys.executable
    with tempfile.TemporaryDirectory(prefix="proxy-latency-") as tmp:
        folder = Path(tmp)
        arm = _start(
            [python, "-m", "reference_impl", "--out", str(folder / "arm.txt")],
            folder / "arm.txt",
            folder / "arm.log",
        )
        proxy = None
        try:
            common, middle = _refs(folder / "arm.txt")
            proxy = _start(
                [
                    python,
                    "-m",
                    "conformance.cli",
                    "proxy",
                    "--common",
                    common,
                    "--middle",
                    middle,
                    "--out",
                    str(folder / "proxy.txt"),
                    "--report-dir",
                    str(folder / "report"),
                ],
                folder / "proxy.txt",
                folder / "proxy.log",
            )
            direct = open_target(common, middle, DEADLINE_S)
            via = open_target(*_refs(folder / "proxy.txt"), DEADLINE_S)
            results = {}
            for pacing, interval_s in (("paced 1 ms", PACED_INTERVAL_S), ("b2b", 0)):
                for op in ops:
                    times: dict[str, list[float]] = {"direct": [], "proxied": []}
                    _round_trips(direct.common, op, BLOCK)  # warm both connections
                    _round_trips(via.common, op, BLOCK)
                    for _ in range(max(1, calls // BLOCK)):
                        for path, obj in (("direct", direct), ("proxied", via)):
                            times[path] += _round_trips(
                                obj.common, op, BLOCK, interval_s
                            )
                    d = statistics.median(times["direct"])
                    p = statistics.median(times["proxied"])
                    results[f"{op} {pacing}"] = {
                        "calls_each": len(times["direct"]),
                        "direct_median_us": d * 1e6,
                        "proxied_median_us": p * 1e6,
                        "added_median_us": (p - d) * 1e6,
                        "added_ratio": (p - d) / d,
                        "target_ratio": TARGET_ADDED_RATIO,
                    }
            return results
        finally:
            if proxy is not None:
                _stop(proxy)
            _stop(arm)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--calls", type=int, default=DEFAULT_CALLS)
    parser.add_argument("--ops", default=",".join(DEFAULT_OPS))
    args = parser.parse_args()
    ops = tuple(op.strip() for op in args.ops.split(",") if op.strip())
    results = measure(args.calls, ops)
    if args.json:
        print(json.dumps(results, indent=2))
        return 0
    print(
        f"{'operation, pacing':<32}{'direct µs':>11}{'proxied µs':>12}{'added µs':>10}"
        f"{'added/direct':>14}  target"
    )
    for op, r in results.items():
        verdict = "ok" if r["added_ratio"] <= TARGET_ADDED_RATIO else "OVER"
        print(
            f"{op:<32}{r['direct_median_us']:>11.1f}{r['proxied_median_us']:>12.1f}"
            f"{r['added_median_us']:>10.1f}{r['added_ratio']:>14.2f}  "
            f"<= {TARGET_ADDED_RATIO:g} {verdict}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
