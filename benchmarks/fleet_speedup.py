"""The speed-up of a fleet run on two local workers over one.

    python benchmarks/fleet_speedup.py [--targets N] [--rules GLOBS] [--json]

Writes one fleet file of N bundled targets (models and faulty variants, each
``--quick`` with one seed), runs ``jara-conform fleet`` on it with ``-n 1``
and then ``-n 2`` in the same run, and prints both wall times, their ratio,
and whether both runs gave every target the same verdicts (they must). On a
machine with two cores the ratio is bounded by 2, less the part of each job
that is waiting on the arm rather than computing, and less the load of the
machine's neighbours.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
FLEET_TIMEOUT_S = 1800.0
SEED = 1
# Models and faults in turn; a fault breaks a rule of its own, so the matrix
# has something to show.
TARGETS = (
    ("six_axis", None),
    ("scara4", None),
    ("six_axis", "reserved_return_code"),
    ("three_axis", None),
    ("seven_axis", None),
    ("six_axis", "blocking_motion"),
    ("five_axis", None),
    ("two_axis", None),
)
DEFAULT_RULES = "COMMON.*,MID.SPEED.*,MID.MOVE.8"


def fleet_file(folder: Path, count: int, rules: str) -> Path:
    lines = [f'[fleet]\nname = "speedup"\nseed = {SEED}\nquick = true\n']
    lines.append(f'rules = "{rules}"\n')
    for index in range(count):
        model, fault = TARGETS[index % len(TARGETS)]
        lines.append(f'\n[[target]]\nname = "t{index}-{model}"\n')
        lines.append(f'reference_model = "{model}"\n')
        if fault:
            lines.append(f'reference_fault = "{fault}"\n')
    path = folder / "fleet.toml"
    path.write_text("".join(lines))
    return path


def run_fleet(path: Path, workers: int, out: Path) -> tuple[float, dict]:
    cmd = [sys.executable, "-m", "conformance.cli", "fleet", str(path)]
    cmd += ["-n", str(workers), "--report-dir", str(out)]
    t0 = time.monotonic()
    subprocess.run(
        cmd, cwd=REPO_ROOT, capture_output=True, timeout=FLEET_TIMEOUT_S, check=False
    )
    wall_s = time.monotonic() - t0
    summary = json.loads((out / "fleet.json").read_text())
    return wall_s, summary


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--targets", type=int, default=4, help="fleet size (4)")
    parser.add_argument("--rules", default=DEFAULT_RULES, help="rule globs per target")
    parser.add_argument("--json", action="store_true", help="print JSON")
    args = parser.parse_args()
    if args.targets < 1:
        parser.error("--targets must be at least 1")
    with tempfile.TemporaryDirectory(prefix="jara-fleet-bench-") as tmp:
        folder = Path(tmp)
        path = fleet_file(folder, args.targets, args.rules)
        results = {}
        for workers in (1, 2):
            wall_s, summary = run_fleet(path, workers, folder / f"n{workers}")
            results[workers] = {
                "wall_s": round(wall_s, 2),
                "fleet_duration_s": summary["duration_s"],
                "job_s": [t["duration_s"] for t in summary["targets"]],
                "verdicts": {t["name"]: t["verdicts"] for t in summary["targets"]},
                "exit_status": summary["exit_status"],
            }
    same = results[1]["verdicts"] == results[2]["verdicts"]
    figures = {
        "targets": args.targets,
        "rules": args.rules,
        "wall_s_n1": results[1]["wall_s"],
        "wall_s_n2": results[2]["wall_s"],
        "speedup": round(results[1]["wall_s"] / results[2]["wall_s"], 2),
        "sum_of_jobs_s_n1": round(sum(results[1]["job_s"]), 2),
        "sum_of_jobs_s_n2": round(sum(results[2]["job_s"]), 2),
        "same_verdicts": same,
        "exit_status": [results[1]["exit_status"], results[2]["exit_status"]],
    }
    if args.json:
        print(json.dumps(figures, indent=2))
    else:
        for key, value in figures.items():
            print(f"{key:<18} {value}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
