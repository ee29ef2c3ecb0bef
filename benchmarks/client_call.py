"""The cost of the suite's instrumented call next to a bare omniORBpy call.

    python benchmarks/client_call.py [--calls N] [--op getState] [--json]

Serves the bundled reference in a child process (``python -m reference_impl``)
and calls one operation on its Common object from this process in three ways,
in alternating blocks of ``BLOCK_CALLS`` so that all see the same noise:

- *bare*: ``obj.getState()`` on the narrowed omniORBpy reference;
- *recorder*: ``ArmClient.call("getState")`` with its recorder (issue 18's
  measure);
- *run*: the same as a run makes it, with a ``trace.mcap`` writer subscribed
  to the recorder and the envelope guard installed.

It does this twice: with this process and the reference pinned to the same
core (the ratio issue 18 sets a target for: ≤ ``TARGET_RATIO``) and pinned to
different cores. Prints the medians and p99 of each and the ratio of the
medians. Judges nothing; exit status 0 unless the measurement could not be
made.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO_ROOT))

from conformance.link.client import ArmClient  # noqa: E402
from conformance.link.envelope import EnvelopeGuard, EnvelopeLimits  # noqa: E402
from conformance.link.records import Recorder  # noqa: E402
from conformance.link.target import open_target  # noqa: E402
from conformance.report.mcap_trace import TraceWriter  # noqa: E402
from conformance.suite.reference_process import start_reference  # noqa: E402

BLOCK_CALLS = 100  # calls of one kind before switching to the other
DEFAULT_CALLS = 5000  # of each kind, per placement
WARMUP_CALLS = 200
TARGET_RATIO = 1.2  # instrumented / bare median, same core (issue 18)
# "recorder": ArmClient with its recorder only (issue 18's measure); "run": as
# a run has it, with the trace writer subscribed and the envelope guard.
VARIANTS = ("recorder", "run")
CALL_DEADLINE_S = 3.0
US_PER_S = 1e6


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q / 100.0 * len(ordered)))]


def measure(bare, clients: dict[str, ArmClient], op: str, calls: int) -> dict:
    """Per-call seconds of the bare call and of each client, in turn by block."""
    bare_call = getattr(bare, op)
    calls_of = {"bare": bare_call}
    for name, client in clients.items():
        calls_of[name] = functools.partial(client.call, op)
    times: dict[str, list[float]] = {name: [] for name in calls_of}
    for fn in calls_of.values():
        for _ in range(WARMUP_CALLS):
            fn()
    clock = time.perf_counter
    while len(times["bare"]) < calls:
        for name, fn in calls_of.items():
            block = times[name]
            for _ in range(BLOCK_CALLS):
                t0 = clock()
                fn()
                block.append(clock() - t0)
    return times


def summary(times: dict[str, list[float]]) -> dict[str, float]:
    bare = statistics.median(times["bare"]) * US_PER_S
    out: dict[str, float] = {
        "calls_each": len(times["bare"]),
        "bare_median_us": bare,
        "bare_p99_us": percentile(times["bare"], 99) * US_PER_S,
    }
    for name in VARIANTS:
        median = statistics.median(times[name]) * US_PER_S
        out[f"{name}_median_us"] = median
        out[f"{name}_p99_us"] = percentile(times[name], 99) * US_PER_S
        out[f"{name}_ratio"] = median / bare
    return out


def instrumented_client(target, folder: Path) -> tuple[ArmClient, TraceWriter]:
    """An ArmClient as a run has it: recorder, trace writer, envelope guard."""
    recorder = Recorder()
    writer = TraceWriter(folder / "trace.mcap", {"benchmark": "client_call"})
    recorder.subscribe(writer.queue)
    client = ArmClient(target.common, "common", recorder, CALL_DEADLINE_S)
    limits = client.call("getSoftLimitJoint").outs[0]
    box = tuple((float(v.lower), float(v.upper)) for v in limits)
    start = [float(q) for q in client.call("getFeedbackPosJoint").outs[0]]
    client.guard = EnvelopeGuard(
        EnvelopeLimits(joint_box=box, soft_limits=box, speed_ratio_cap_percent=50),
        start,
    )
    recorder.case_id = "benchmark::client_call"
    return client, writer


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--calls", type=int, default=DEFAULT_CALLS)
    parser.add_argument("--op", default="getState")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    cores = sorted(os.sched_getaffinity(0))
    placements = {"same core": (cores[0], cores[0])}
    if len(cores) > 1:
        placements["different cores"] = (cores[0], cores[1])
    results: dict[str, dict[str, float]] = {}
    with tempfile.TemporaryDirectory(prefix="jara-bench-") as tmp:
        folder = Path(tmp)
        arm = start_reference("six_axis", folder)
        try:
            target = open_target(arm.common_ref, None, CALL_DEADLINE_S)
            client, writer = instrumented_client(target, folder)
            for name, (mine, theirs) in placements.items():
                os.sched_setaffinity(0, {mine})
                os.sched_setaffinity(arm.pid, {theirs})
                clients = {
                    "recorder": ArmClient(
                        target.common, "common", Recorder(), CALL_DEADLINE_S
                    ),
                    "run": client,
                }
                results[name] = summary(
                    measure(target.common, clients, args.op, args.calls)
                )
            writer.close()
        finally:
            arm.stop()
    if args.json:
        print(
            json.dumps(
                {"op": args.op, "target_ratio": TARGET_RATIO, **results}, indent=2
            )
        )
        return 0
    print(f"{args.op}: the instrumented ArmClient.call against the bare omniORBpy call")
    for name, r in results.items():
        print(
            f"  {name:16} bare {r['bare_median_us']:6.1f} us"
            f" (p99 {r['bare_p99_us']:6.1f})"
            + "".join(
                f"  {v} {r[f'{v}_median_us']:6.1f} us (p99 {r[f'{v}_p99_us']:6.1f},"
                f" ratio {r[f'{v}_ratio']:.2f})"
                for v in VARIANTS
            )
            + (f"  target <= {TARGET_RATIO}" if name == "same core" else "")
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
