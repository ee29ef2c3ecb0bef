"""How long the suite takes against the bundled reference, and where.

    python benchmarks/suite_timing.py [--model six_axis] [--json] [--only full|quick]

Runs ``jara-conform run`` (the full strict suite, then ``--quick``) against
the bundled reference and prints, for each: the wall time, the run's own
duration, the time per spec section (from the cases' durations in
report.json), and the share of the time the arm was moving (from the trace:
the spans between consecutive getState readings, calls or samples, that both
show bit 0x02). Judges nothing.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO_ROOT))

from conformance.report.mcap_trace import read_trace  # noqa: E402

STATE_MOVING = 0x02
RUN_TIMEOUT_S = 600.0
SEED = 1


def run(model: str, quick: bool, folder: Path) -> float:
    args = [sys.executable, "-m", "conformance.cli", "run", "--seed", str(SEED)]
    args += ["--reference-model", model, "--report-dir", str(folder)]
    if quick:
        args.append("--quick")
    t0 = time.monotonic()
    subprocess.run(
        args, cwd=REPO_ROOT, capture_output=True, timeout=RUN_TIMEOUT_S, check=False
    )
    return time.monotonic() - t0


def by_section(report: dict) -> dict[str, float]:
    """Seconds per case file (one file per spec section), each case once."""
    seen: dict[str, float] = {}
    for rule in report["rules"]:
        for case in rule["cases"]:
            seen[case["id"]] = case["duration_s"]
    out: dict[str, float] = defaultdict(float)
    for case_id, seconds in seen.items():
        out[case_id.split("::")[0]] += seconds
    return dict(sorted(out.items()))


def moving_s(trace_path: Path) -> float:
    """Time between consecutive getState readings that both show bit 0x02."""
    stamps: list[tuple[float, int]] = []
    for record in read_trace(trace_path).records():
        if record.get("type") == "call" and record.get("op") == "getState":
            outs = record.get("outs") or []
            if record.get("code") == 0 and outs and isinstance(outs[0], int):
                stamps.append((record["t_end"], outs[0]))
        elif record.get("type") == "sample" and record.get("kind") == "state":
            if isinstance(record.get("value"), int):
                stamps.append((record["t"], record["value"]))
    stamps.sort()
    total = 0.0
    for (t0, a), (t1, b) in zip(stamps, stamps[1:], strict=False):
        if a & STATE_MOVING and b & STATE_MOVING:
            total += t1 - t0
    return total


def measure(model: str, quick: bool) -> dict:
    with tempfile.TemporaryDirectory(prefix="jara-timing-") as tmp:
        folder = Path(tmp)
        wall = run(model, quick, folder)
        report = json.loads((folder / "report.json").read_text())
        moving = moving_s(folder / "trace.mcap")
    duration = float(report["duration_s"])
    return {
        "suite": "quick" if quick else "full",
        "model": model,
        "wall_s": round(wall, 2),
        "run_s": round(duration, 2),
        "moving_s": round(moving, 2),
        "moving_share": round(moving / duration, 3) if duration else 0.0,
        "sections_s": {k: round(v, 2) for k, v in by_section(report).items()},
        "counts": report["summary"]["counts"],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default="six_axis")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--only", choices=("full", "quick"))
    args = parser.parse_args(argv)
    kinds = [k for k in ("full", "quick") if args.only in (None, k)]
    results = [measure(args.model, kind == "quick") for kind in kinds]
    if args.json:
        print(json.dumps(results, indent=2))
        return 0
    for r in results:
        print(
            f"{r['suite']} suite on {r['model']}: wall {r['wall_s']:.1f} s, run "
            f"{r['run_s']:.1f} s, arm moving {r['moving_s']:.1f} s "
            f"({r['moving_share']:.0%}); verdicts {r['counts']}"
        )
        for section, seconds in r["sections_s"].items():
            print(f"  {section:<22} {seconds:6.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
