"""What the protocol verifier's proxy adds to a call: direct against proxied.

    python benchmarks/proxy_latency.py [--json] [--rounds N] [--ops OP,...]

Starts the reference arm (``jara-conform serve``), a proxy in front of it
(``jara-conform proxy``, recording and judging every call as it would for an
application) and a bare forwarder (``bare_forwarder.py``: a servant that only
forwards, the floor of any Python hop), all child processes on loopback ports
the OS chooses. Then, from this process, for each operation and each pacing
(one call per ``PACED_INTERVAL_S``, as an application polls, and back to
back), ``--rounds`` rounds of one block of ``BLOCK`` calls on each path:
direct, through the proxy, through the bare forwarder, in an order rotated
every round, so the three see the same noise. A round gives the median round
trip of each path; the figures are the medians over the rounds of:

- ``added/direct``: (proxied - direct) / direct, the issue's target ratio
  (``TARGET_ADDED_RATIO``);
- ``floor/direct``: (bare - direct) / direct, what one more process on the
  way costs on this host, whoever forwards;
- ``own``: proxied - bare, in µs: what the proxy's own work adds.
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

DEFAULT_ROUNDS = 20
# An application polls at its own period, about the arm's cmdCycle (s).
PACED_INTERVAL_S = 0.001
DEFAULT_OPS = ("getState", "getFeedbackPosJoint")
BLOCK = 100  # calls per path per round
WARM_CALLS = 200  # per path before measuring: connections up, caches warm
TARGET_ADDED_RATIO = 2.0  # the target: added <= 2x the direct round trip
START_TIMEOUT_S = 60.0
STOP_TIMEOUT_S = 30.0
DEADLINE_S = 5.0
PATHS = ("direct", "proxied", "bare")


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


def _refs(path: Path) -> dict[str, str]:
    return dict(line.split(": ", 1) for line in path.read_text().splitlines())


def _round_trips(method, count: int, interval_s: float) -> list[float]:
    times = []
    for _ in range(count):
        t0 = time.perf_counter()
        method()
        t1 = time.perf_counter()
        times.append(t1 - t0)
        if interval_s:
            time.sleep(max(0.0, interval_s - (t1 - t0)))
    return times


def _figures(rounds: list[dict[str, float]]) -> dict:
    """The medians over rounds of each path's median and of the ratios."""

    def over_rounds(value) -> float:
        return statistics.median(value(r) for r in rounds)

    return {
        "rounds": len(rounds),
        "calls_per_path": len(rounds) * BLOCK,
        "direct_median_us": over_rounds(lambda r: r["direct"]) * 1e6,
        "proxied_median_us": over_rounds(lambda r: r["proxied"]) * 1e6,
        "bare_median_us": over_rounds(lambda r: r["bare"]) * 1e6,
        "added_ratio": over_rounds(
            lambda r: (r["proxied"] - r["direct"]) / r["direct"]
        ),
        "floor_ratio": over_rounds(lambda r: (r["bare"] - r["direct"]) / r["direct"]),
        "own_us": over_rounds(lambda r: r["proxied"] - r["bare"]) * 1e6,
        "rounds_within_target": sum(
            (r["proxied"] - r["direct"]) / r["direct"] <= TARGET_ADDED_RATIO
            for r in rounds
        ),
        "target_ratio": TARGET_ADDED_RATIO,
    }


def measure(rounds: int, ops: tuple[str, ...]) -> dict:
    from conformance.link.target import open_target

    python = sys.executable
    here = Path(__file__).resolve().parent
    with tempfile.TemporaryDirectory(prefix="proxy-latency-") as tmp:
        folder = Path(tmp)
        started: list[subprocess.Popen] = []
        try:
            started.append(
                _start(
                    [python, "-m", "reference_impl", "--out", str(folder / "arm")],
                    folder / "arm",
                    folder / "arm.log",
                )
            )
            arm = _refs(folder / "arm")
            started.append(
                _start(
                    [
                        python,
                        "-m",
                        "conformance.cli",
                        "proxy",
                        "--common",
                        arm["common"],
                        "--middle",
                        arm["middle"],
                        "--out",
                        str(folder / "proxy"),
                        "--report-dir",
                        str(folder / "report"),
                    ],
                    folder / "proxy",
                    folder / "proxy.log",
                )
            )
            started.append(
                _start(
                    [
                        python,
                        str(here / "bare_forwarder.py"),
                        arm["common"],
                        str(folder / "bare"),
                    ],
                    folder / "bare",
                    folder / "bare.log",
                )
            )
            objects = {
                "direct": open_target(arm["common"], None, DEADLINE_S).common,
                "proxied": open_target(
                    _refs(folder / "proxy")["common"], None, DEADLINE_S
                ).common,
                "bare": open_target(
                    _refs(folder / "bare")["common"], None, DEADLINE_S
                ).common,
            }
            results = {}
            for pacing, interval_s in (("paced 1 ms", PACED_INTERVAL_S), ("b2b", 0.0)):
                for op in ops:
                    methods = {path: getattr(objects[path], op) for path in PATHS}
                    for method in methods.values():
                        _round_trips(method, WARM_CALLS, interval_s)
                    measured: list[dict[str, float]] = []
                    for index in range(rounds):
                        order = PATHS[index % 3 :] + PATHS[: index % 3]
                        measured.append(
                            {
                                path: statistics.median(
                                    _round_trips(methods[path], BLOCK, interval_s)
                                )
                                for path in order
                            }
                        )
                    results[f"{op} {pacing}"] = _figures(measured)
            return results
        finally:
            for process in reversed(started):
                _stop(process)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--rounds", type=int, default=DEFAULT_ROUNDS)
    parser.add_argument("--ops", default=",".join(DEFAULT_OPS))
    args = parser.parse_args()
    if args.rounds < 1:
        parser.error("--rounds must be at least 1")
    ops = tuple(op.strip() for op in args.ops.split(",") if op.strip())
    results = measure(args.rounds, ops)
    if args.json:
        print(json.dumps(results, indent=2))
        return 0
    print(
        f"{'operation, pacing':<32}{'direct':>8}{'proxied':>9}{'bare':>8}"
        f"{'added/direct':>14}{'floor/direct':>14}{'own µs':>8}  target"
    )
    for name, r in results.items():
        verdict = "ok" if r["added_ratio"] <= TARGET_ADDED_RATIO else "OVER"
        print(
            f"{name:<32}{r['direct_median_us']:>8.1f}{r['proxied_median_us']:>9.1f}"
            f"{r['bare_median_us']:>8.1f}{r['added_ratio']:>14.2f}"
            f"{r['floor_ratio']:>14.2f}{r['own_us']:>8.1f}  "
            f"<= {TARGET_ADDED_RATIO:g} {verdict} "
            f"({r['rounds_within_target']}/{r['rounds']} rounds)"
        )
    print("round trips in µs, medians over rounds of each round's median")
    return 0


if __name__ == "__main__":
    sys.exit(main())
