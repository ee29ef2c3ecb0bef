"""Soak the reference arm: several clients at once for minutes.

Starts ``python -m reference_impl`` on a free loopback port, then runs pollers
(getState, feedback, getActiveAlarm in a loop) and commanders (small relative
joint motions back and forth, speed changes, pause/resume/stop) in threads,
each with its own object references and the suite's call deadline. Every
``--window`` seconds it samples the arm process's resident memory and thread
count (psutil) and the reply latencies of that window, and at the end says
whether memory, threads and latency stayed flat and whether any call hung
(a deadlock shows as calls timing out or a window with no reply at all).

    .venv/bin/python benchmarks/soak.py --duration 180 --pollers 4 --commanders 2

Exit status 0 when everything stayed flat, 1 otherwise.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import jara_idl
import omniORB
import psutil
from omniORB import CORBA

REPO_ROOT = Path(__file__).resolve().parent.parent
START_TIMEOUT_S = 60.0
CALL_DEADLINE_MS = 3000
# "Flat": the last window's figure against the first steady one's.
MEMORY_GROWTH_LIMIT = 1.25  # resident memory may grow by a quarter
LATENCY_GROWTH_LIMIT = 3.0  # p99 reply latency may triple (a shared machine)
# omniORB's pool starts and reaps worker threads as calls come: the count
# moves by a few; a leak shows as a count that keeps climbing past this.
THREAD_SLACK = 3
# Commanders step this far (rad) and back, so the arm never drifts.
STEP_RAD = 0.02
WARMUP_WINDOWS = 1


@dataclass
class Window:
    calls: int = 0
    timeouts: int = 0
    errors: int = 0
    latencies_s: list[float] = field(default_factory=list)


class Stats:
    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.window = Window()

    def add(self, latency_s: float | None, timed_out: bool = False) -> None:
        with self.lock:
            self.window.calls += 1
            if timed_out:
                self.window.timeouts += 1
            elif latency_s is None:
                self.window.errors += 1
            else:
                self.window.latencies_s.append(latency_s)

    def take(self) -> Window:
        with self.lock:
            window, self.window = self.window, Window()
            return window


def start_arm(folder: Path) -> tuple[subprocess.Popen, str, str]:
    out = folder / "refs"
    proc = subprocess.Popen(
        [sys.executable, "-m", "reference_impl", "--out", str(out)],
        cwd=REPO_ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + START_TIMEOUT_S
    while not out.exists():
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            raise SystemExit("soak: the reference arm did not start")
        time.sleep(0.05)
    refs = dict(line.split(": ", 1) for line in out.read_text().splitlines())
    return proc, refs["common"], refs["middle"]


def narrow(orb, url: str, cls):
    obj = orb.string_to_object(url)
    omniORB.setClientCallTimeout(obj, CALL_DEADLINE_MS)
    return obj._narrow(cls)


def timed(stats: Stats, call) -> object:
    start = time.perf_counter()
    try:
        result = call()
    except CORBA.TRANSIENT as exc:
        stats.add(None, timed_out=exc.minor == omniORB.TRANSIENT_CallTimedout)
        return None
    except CORBA.TIMEOUT:
        stats.add(None, timed_out=True)
        return None
    except CORBA.SystemException:
        stats.add(None)
        return None
    stats.add(time.perf_counter() - start)
    return result


def poller(orb, urls, stats: Stats, halt: threading.Event) -> None:
    jara, _ = jara_idl.load()
    common = narrow(orb, urls[0], jara.ManipulatorCommonInterface_Common)
    middle = narrow(orb, urls[1], jara.ManipulatorCommonInterface_Middle)
    while not halt.is_set():
        timed(stats, common.getState)
        timed(stats, common.getFeedbackPosJoint)
        timed(stats, middle.getFeedbackPosCartesian)
        timed(stats, common.getActiveAlarm)


def commander(orb, urls, stats: Stats, halt: threading.Event, index: int) -> None:
    jara, _ = jara_idl.load()
    common = narrow(orb, urls[0], jara.ManipulatorCommonInterface_Common)
    middle = narrow(orb, urls[1], jara.ManipulatorCommonInterface_Middle)
    axes = common.getManipInfo()[1].axisNum
    timed(stats, common.servoON)
    sign = 1.0
    step = 0
    while not halt.is_set():
        delta = [0.0] * axes
        delta[index % axes] = sign * STEP_RAD
        timed(stats, lambda d=delta: middle.movePTPJointRel(d))
        sign = -sign
        step += 1
        if step % 5 == 0:
            timed(stats, lambda r=10 + step % 40: middle.setSpeedJoint(r))
        if step % 7 == 0:
            timed(stats, middle.pause)
            timed(stats, middle.resume)
        if step % 11 == 0:
            timed(stats, middle.stop)
            sign = 1.0  # after a stop the back-and-forth starts again
        time.sleep(0.01)


def percentile(values: list[float], q: float) -> float:
    if not values:
        return float("nan")
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=180.0, help="seconds")
    parser.add_argument("--window", type=float, default=15.0, help="seconds")
    parser.add_argument("--pollers", type=int, default=4)
    parser.add_argument("--commanders", type=int, default=2)
    args = parser.parse_args(argv)
    if args.duration <= 0 or args.window <= 0 or args.duration < 2 * args.window:
        parser.error("--duration must be positive and at least two windows")

    with tempfile.TemporaryDirectory() as folder:
        proc, common_url, middle_url = start_arm(Path(folder))
        try:
            return _soak(proc, (common_url, middle_url), args)
        finally:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def _soak(proc: subprocess.Popen, urls, args) -> int:
    orb = CORBA.ORB_init(["-ORBclientCallTimeOutPeriod", str(CALL_DEADLINE_MS)])
    stats = Stats()
    halt = threading.Event()
    threads = [
        threading.Thread(target=poller, args=(orb, urls, stats, halt), daemon=True)
        for _ in range(args.pollers)
    ] + [
        threading.Thread(
            target=commander, args=(orb, urls, stats, halt, i), daemon=True
        )
        for i in range(args.commanders)
    ]
    arm = psutil.Process(proc.pid)
    for thread in threads:
        thread.start()
    rows = []
    print("  t (s)   calls/s   p50 (ms)  p99 (ms)  timeouts  RSS (MiB)  threads")
    end = time.monotonic() + args.duration
    while time.monotonic() < end:
        time.sleep(args.window)
        window = stats.take()
        rss = arm.memory_info().rss / 2**20
        row = (
            args.window * (len(rows) + 1),
            window.calls / args.window,
            1000 * percentile(window.latencies_s, 0.5),
            1000 * percentile(window.latencies_s, 0.99),
            window.timeouts,
            rss,
            arm.num_threads(),
        )
        rows.append(row)
        print("  {:5.0f}  {:8.0f}  {:9.2f} {:9.2f}  {:8d}  {:9.1f}  {:7d}".format(*row))
    halt.set()
    for thread in threads:
        thread.join(timeout=CALL_DEADLINE_MS / 1000 * 2)
    steady = rows[WARMUP_WINDOWS:] or rows
    first, last = steady[0], steady[-1]
    problems = []
    if any(r[4] for r in rows) or any(r[1] == 0 for r in rows):
        problems.append("calls timed out or a window had no reply (a hang)")
    if last[5] > first[5] * MEMORY_GROWTH_LIMIT:
        problems.append(f"memory grew from {first[5]:.1f} to {last[5]:.1f} MiB")
    if last[6] > first[6] + THREAD_SLACK:
        problems.append(f"threads went from {first[6]} to {last[6]}")
    if last[3] > first[3] * LATENCY_GROWTH_LIMIT:
        problems.append(f"p99 latency grew from {first[3]:.2f} to {last[3]:.2f} ms")
    p99s = [r[3] for r in steady]
    print(
        f"summary: {sum(r[1] * args.window for r in rows):.0f} calls, p99 median "
        f"{statistics.median(p99s):.2f} ms, RSS {first[5]:.1f} -> {last[5]:.1f} MiB, "
        f"threads {first[6]} -> {last[6]}"
    )
    for problem in problems:
        print(f"soak: {problem}")
    print("soak: flat, no hang" if not problems else "soak: NOT flat")
    orb.destroy()
    return 0 if not problems else 1


if __name__ == "__main__":
    sys.exit(main())
