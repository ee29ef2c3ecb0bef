"""Benchmarks of the reference arm: servo period, getter accuracy, IK, round trip.

    python benchmarks/reference_arm.py [--json] [--seconds S] [--ik-samples N]
                                       [--calls N]

Measures, in one run (see benchmarks/README.md):
- the servo thread's achieved period at cmdCycle 2 ms and 1 ms, as
  |period - cmdCycle| (median, p99, worst), while a second process polls
  ``getState`` as fast as it can and the arm runs motions;
- the largest error of ``getFeedbackPosJoint`` against the planned trajectory
  at the same instant (``engine.planned_joint_at``), during motions;
- IK solve time (median, p99) for six_axis and seven_axis;
- the ``getState`` round trip on the reference against a bare omniORBpy
  servant that returns a constant, as a ratio of medians.

The arm is served in this process (the benchmark reads its engine); the
pollers and the round-trip client are child processes of this script
(``--poll`` and ``--roundtrip``, internal).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import jara_idl  # noqa: E402

JARA_ARM, JARA_ARM__POA = jara_idl.load()

CYCLES_MS = (2.0, 1.0)
DEFAULT_SECONDS = 4.0
DEFAULT_IK_SAMPLES = 300
DEFAULT_CALLS = 3000
ROUND_TRIP_BLOCK = 100  # calls per object before switching, to share the noise
ROUND_TRIP_TARGET_RATIO = 1.5
MOTION_RATIO_PERCENT = 100
MOTION_SWING_RAD = 0.6  # joint excursion of the back-and-forth motions
IK_SEED_NOISE_RAD = 0.05
BARE_KEY = "BareCommon"
CHILD_TIMEOUT_S = 120.0


def percentile(values: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(values), q)) if values else float("nan")


# ----------------------------------------------------------------------
# Child processes
# ----------------------------------------------------------------------


def _client_orb() -> Any:
    from omniORB import CORBA

    return CORBA.ORB_init([sys.argv[0]], CORBA.ORB_ID)


def poll_main(url: str, seconds: float) -> int:
    """Child: call getState as fast as possible for ``seconds``; print count."""
    orb = _client_orb()
    common = orb.string_to_object(url)._narrow(
        JARA_ARM.ManipulatorCommonInterface_Common
    )
    count = 0
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        common.getState()
        count += 1
    print(json.dumps({"calls": count, "seconds": seconds}), flush=True)
    orb.destroy()
    return 0


def roundtrip_main(ref_url: str, bare_url: str, calls: int) -> int:
    """Child: time getState on both objects, alternating in blocks."""
    orb = _client_orb()
    kind = JARA_ARM.ManipulatorCommonInterface_Common
    objects = {
        "reference": orb.string_to_object(ref_url)._narrow(kind),
        "bare": orb.string_to_object(bare_url)._narrow(kind),
    }
    times: dict[str, list[float]] = {name: [] for name in objects}
    for obj in objects.values():  # connect before timing
        obj.getState()
    while len(times["bare"]) < calls:
        for name, obj in objects.items():
            for _ in range(ROUND_TRIP_BLOCK):
                t0 = time.perf_counter()
                obj.getState()
                times[name].append(time.perf_counter() - t0)
    print(json.dumps(times), flush=True)
    orb.destroy()
    return 0


def _child(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, __file__, *args], stdout=subprocess.PIPE, text=True
    )


def _child_result(proc: subprocess.Popen[str]) -> Any:
    out, _ = proc.communicate(timeout=CHILD_TIMEOUT_S)
    if proc.returncode != 0:
        raise RuntimeError(f"benchmark child {proc.args} exited {proc.returncode}")
    return json.loads(out)


# ----------------------------------------------------------------------
# Measurements
# ----------------------------------------------------------------------


class BareCommon(JARA_ARM__POA.ManipulatorCommonInterface_Common):
    """The round trip's baseline: a Common servant whose getState returns a
    constant. Only getState is called on it."""

    def getState(self) -> Any:
        return JARA_ARM.RETURN_ID(JARA_ARM.OK, ""), 0


def _swing(engine: Any, q_home: list[float], index: int) -> list[float]:
    sign = 1.0 if index % 2 == 0 else -1.0
    return [q + sign * MOTION_SWING_RAD / 2 for q in q_home]


def servo_period(cmd_cycle_ms: float, seconds: float) -> dict[str, Any]:
    """Achieved servo period while a child polls getState, during motions;
    and the getter-vs-plan error over the same motions."""
    from reference_impl.server import serve_in_process

    handle = serve_in_process(cmd_cycle_ms=cmd_cycle_ms)
    engine = handle.engine
    try:
        engine.servo_on()
        engine.set_speed_joint(MOTION_RATIO_PERCENT)
        q_home = engine.home()
        poller = _child("--poll", handle.common_url, str(seconds))
        time.sleep(0.5)  # the poller's start-up (imports, connection)
        t_start = time.monotonic()
        counter = [0, 0]
        worst_getter = 0.0
        worst_bracket = 0.0
        samples = 0
        while time.monotonic() - t_start < seconds - 0.5:
            if not engine.state_bits() & 0x02:
                engine.move_ptp_joint(_swing(engine, q_home, counter[0]), False)
                counter[0] += 1
            t0 = time.monotonic()
            ret, q = handle.common_ref.getFeedbackPosJoint()
            t1 = time.monotonic()
            planned0 = np.asarray(engine.planned_joint_at(t0))
            planned1 = np.asarray(engine.planned_joint_at(t1))
            low = np.minimum(planned0, planned1)
            high = np.maximum(planned0, planned1)
            got = np.asarray(q)
            # The reply was one instant between t0 and t1: judge it against
            # the plan over that interval.
            error = np.maximum(low - got, got - high).clip(min=0.0)
            worst_getter = max(worst_getter, float(error.max()))
            worst_bracket = max(worst_bracket, t1 - t0)
            samples += 1
            time.sleep(0.001)
        t_end = time.monotonic()
        polled = _child_result(poller)
    finally:
        handle.shutdown()
    starts = [t for t in engine.servo_cycle_starts() if t_start <= t <= t_end]
    periods = np.diff(starts)
    deviation_ms = (np.abs(periods - cmd_cycle_ms / 1000.0) * 1000.0).tolist()
    return {
        "cmd_cycle_ms": cmd_cycle_ms,
        "cycles": len(periods),
        "median_abs_dev_ms": percentile(deviation_ms, 50),
        "p99_abs_dev_ms": percentile(deviation_ms, 99),
        "worst_abs_dev_ms": max(deviation_ms) if deviation_ms else float("nan"),
        "poller_calls_per_s": polled["calls"] / polled["seconds"],
        "motions": counter[0],
        "getter_samples": samples,
        "getter_vs_plan_max_error_rad": worst_getter,
        "getter_bracket_max_ms": worst_bracket * 1000.0,
    }


def ik_times(model_name: str, samples: int) -> dict[str, Any]:
    from reference_impl.kinematics import Kinematics
    from reference_impl.models import load_model

    model = load_model(model_name)
    kin = Kinematics(model)
    rng = np.random.default_rng(1234)
    lower, upper = np.asarray(model.lower), np.asarray(model.upper)
    # Stay clear of the hard limits, where a seed would be clipped.
    margin = 0.1 * (upper - lower)
    redundant = model.task == "full_elbow"
    times, solved = [], 0
    for _ in range(samples):
        q = rng.uniform(lower + margin, upper - margin)
        target = kin.fk(q)
        seed = q + rng.normal(0.0, IK_SEED_NOISE_RAD, size=q.shape)
        flag = kin.struct_flag(q)
        elbow = float(kin.elbow(q)) if redundant else None
        t0 = time.perf_counter()
        result = kin.ik(target, seed, flag, elbow)
        times.append(time.perf_counter() - t0)
        solved += result is not None
    ms = [t * 1000.0 for t in times]
    return {
        "model": model_name,
        "samples": samples,
        "solved": solved,
        "median_ms": percentile(ms, 50),
        "p99_ms": percentile(ms, 99),
    }


def round_trip(calls: int) -> dict[str, Any]:
    from reference_impl.server import serve_in_process

    handle = serve_in_process()
    try:
        poa = handle.orb.resolve_initial_references("omniINSPOA")
        poa.activate_object_with_id(BARE_KEY.encode(), BareCommon())
        bare_url = f"corbaloc::{handle.host}:{handle.port}/{BARE_KEY}"
        times = _child_result(
            _child("--roundtrip", handle.common_url, bare_url, str(calls))
        )
        poa.deactivate_object(BARE_KEY.encode())
    finally:
        handle.shutdown()
    ref_us = statistics.median(times["reference"]) * 1e6
    bare_us = statistics.median(times["bare"]) * 1e6
    return {
        "calls_each": len(times["bare"]),
        "reference_median_us": ref_us,
        "bare_median_us": bare_us,
        "reference_p99_us": percentile(times["reference"], 99) * 1e6,
        "bare_p99_us": percentile(times["bare"], 99) * 1e6,
        "ratio": ref_us / bare_us,
        "target_ratio": ROUND_TRIP_TARGET_RATIO,
    }


# ----------------------------------------------------------------------
# Driver
# ----------------------------------------------------------------------


def run(seconds: float, ik_samples: int, calls: int) -> dict[str, Any]:
    from omniORB import CORBA

    # One ORB for every arm served here, on loopback; each arm reuses it.
    orb = CORBA.ORB_init([sys.argv[0], "-ORBendPoint", "giop:tcp:127.0.0.1:"])
    try:
        results = {
            "servo": [servo_period(c, seconds) for c in CYCLES_MS],
            "ik": [ik_times(m, ik_samples) for m in ("six_axis", "seven_axis")],
            "round_trip": round_trip(calls),
        }
    finally:
        orb.destroy()
    return results


def table(results: dict[str, Any]) -> str:
    rows: list[tuple[str, str]] = []
    for s in results["servo"]:
        c = f"{s['cmd_cycle_ms']:g} ms"
        rows += [
            (
                f"servo period |dev| at {c} (median / p99 / worst)",
                f"{s['median_abs_dev_ms']:.3f} / {s['p99_abs_dev_ms']:.3f} / "
                f"{s['worst_abs_dev_ms']:.3f} ms over {s['cycles']} cycles",
            ),
            (
                f"  poller getState rate at {c}",
                f"{s['poller_calls_per_s']:.0f} calls/s",
            ),
            (
                f"  getFeedbackPosJoint vs plan, max error at {c}",
                f"{s['getter_vs_plan_max_error_rad']:.3g} rad over "
                f"{s['getter_samples']} reads, {s['motions']} motions",
            ),
        ]
    for k in results["ik"]:
        rows.append(
            (
                f"IK {k['model']} (median / p99)",
                f"{k['median_ms']:.3f} / {k['p99_ms']:.3f} ms "
                f"({k['solved']}/{k['samples']} solved)",
            )
        )
    r = results["round_trip"]
    rows.append(
        (
            "getState round trip, reference / bare (median)",
            f"{r['reference_median_us']:.1f} / {r['bare_median_us']:.1f} us = "
            f"{r['ratio']:.2f} (target <= {r['target_ratio']:g})",
        )
    )
    rows.append(
        (
            "  getState round trip, reference / bare (p99)",
            f"{r['reference_p99_us']:.1f} / {r['bare_p99_us']:.1f} us",
        )
    )
    width = max(len(name) for name, _ in rows)
    return "\n".join(f"{name:<{width}}  {value}" for name, value in rows)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", action="store_true", help="print JSON")
    parser.add_argument("--seconds", type=float, default=DEFAULT_SECONDS)
    parser.add_argument("--ik-samples", type=int, default=DEFAULT_IK_SAMPLES)
    parser.add_argument("--calls", type=int, default=DEFAULT_CALLS)
    parser.add_argument(
        "--poll", nargs=2, metavar=("URL", "SECONDS"), help=argparse.SUPPRESS
    )
    parser.add_argument("--roundtrip", nargs=3, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.poll:
        return poll_main(args.poll[0], float(args.poll[1]))
    if args.roundtrip:
        return roundtrip_main(
            args.roundtrip[0], args.roundtrip[1], int(args.roundtrip[2])
        )
    if args.seconds <= 1.0 or args.ik_samples < 1 or args.calls < ROUND_TRIP_BLOCK:
        parser.error(
            f"--seconds must exceed 1, --ik-samples be >= 1, "
            f"--calls >= {ROUND_TRIP_BLOCK}"
        )
    results = run(args.seconds, args.ik_samples, args.calls)
    print(json.dumps(results, indent=2) if args.json else table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
