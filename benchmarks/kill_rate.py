"""The suite against the whole catalogue of faulty and benign arms.

    python benchmarks/kill_rate.py [--concerned] [--quick] [--only NAME,...]
                                   [--seed N] [--json]

For every variant of ``reference_impl/faults.py`` it starts ``jara-conform
serve --fault NAME`` as a process of its own, runs ``jara-conform run``
against it (by default every rule at full depth, strict; ``--concerned`` runs
only the rules the variant concerns, as the quality tests do) and stops the
serve process by its pid. A fault is *caught* when the run exits 1 and one of
the rules it breaks is ``fail`` (``error`` for a call that never answers); a
benign variant is *accused* when any rule is ``fail`` or ``error``. Prints a
table, then the kill rate (faults caught / faults), the false-positive rate
(benign variants accused / benign variants) and the time the catalogue took.
Exit status 0 exactly when the kill rate is 100 % and the false-positive rate
0 %.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO_ROOT))

from reference_impl.faults import FAULTS, Fault  # noqa: E402

SERVE_START_TIMEOUT_S = 60.0
SERVE_STOP_TIMEOUT_S = 10.0
# A full strict run against a fault whose calls time out takes minutes.
RUN_TIMEOUT_S = 1200.0
POLL_S = 0.05
DEFAULT_SEED = 1


@dataclass
class Outcome:
    name: str
    kind: str  # "fault" | "benign"
    expected: str  # what the variant must give
    exit_status: int | None
    rules_hit: list[str]  # fault: its rules with the expected verdict; benign: accused
    ok: bool
    seconds: float
    note: str = ""


def _serve(fault: Fault, folder: Path) -> subprocess.Popen[bytes]:
    out = folder / "refs"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "reference_impl",
            "--fault",
            fault.name,
            "--out",
            str(out),
        ],
        stdout=subprocess.DEVNULL,
        stderr=(folder / "serve.stderr").open("wb"),
        cwd=REPO_ROOT,
    )
    deadline = time.monotonic() + SERVE_START_TIMEOUT_S
    while not out.exists():
        if proc.poll() is not None or time.monotonic() > deadline:
            _stop(proc)
            raise RuntimeError(
                f"serve --fault {fault.name} did not start: "
                + (folder / "serve.stderr").read_text()[-500:]
            )
        time.sleep(POLL_S)
    return proc


def _stop(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is not None:
        return
    os.kill(proc.pid, signal.SIGTERM)
    try:
        proc.wait(timeout=SERVE_STOP_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()


def _run(fault: Fault, folder: Path, args: argparse.Namespace) -> tuple[int, dict]:
    command = [
        sys.executable,
        "-m",
        "conformance.cli",
        "run",
        "--target-file",
        str(folder / "refs"),
        "--seed",
        str(args.seed),
        "--yes",
        "--allow-invalid-motions",
        "--report-dir",
        str(folder / "report"),
    ]
    if args.concerned:
        command += ["--rules", ",".join(fault.checked_rules)]
    if args.quick:
        command.append("--quick")
    if fault.profile:
        command += ["--profile", fault.profile]
    done = subprocess.run(
        command,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        stdin=subprocess.DEVNULL,
        timeout=RUN_TIMEOUT_S,
        cwd=REPO_ROOT,
    )
    report = folder / "report" / "report.json"
    return done.returncode, json.loads(report.read_text()) if report.exists() else {}


def judge(fault: Fault, args: argparse.Namespace, root: Path) -> Outcome:
    folder = root / fault.name
    folder.mkdir()
    t0 = time.monotonic()
    kind = "benign" if fault.benign else "fault"
    expected = "pass" if fault.benign else ("error" if not fault.answers else "fail")
    try:
        proc = _serve(fault, folder)
    except RuntimeError as exc:
        return Outcome(fault.name, kind, expected, None, [], False, 0.0, str(exc))
    try:
        status, report = _run(fault, folder, args)
    finally:
        _stop(proc)
    seconds = time.monotonic() - t0
    found = {rule["id"]: rule["verdict"] for rule in report.get("rules", [])}
    if fault.benign:
        hit = sorted(r for r, v in found.items() if v in ("fail", "error"))
        ok = status == 0 and not hit
    else:
        hit = [r for r in fault.rules if found.get(r) == expected]
        ok = status == 1 and bool(hit)
    note = "" if report else "no report.json"
    return Outcome(fault.name, kind, expected, status, hit, ok, seconds, note)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--concerned",
        action="store_true",
        help="run only the rules each variant concerns (as the quality tests)",
    )
    parser.add_argument("--quick", action="store_true", help="jara-conform run --quick")
    parser.add_argument("--only", default="", help="comma-separated variant names")
    parser.add_argument("--seed", type=int, default=DEFAULT_SEED)
    parser.add_argument("--json", action="store_true", help="print JSON, not a table")
    args = parser.parse_args(argv)
    names = {n.strip() for n in args.only.split(",") if n.strip()}
    unknown = names - {f.name for f in FAULTS}
    if unknown:
        parser.error(f"unknown variants: {', '.join(sorted(unknown))}")
    chosen = [f for f in FAULTS if not names or f.name in names]
    t0 = time.monotonic()
    outcomes = []
    with tempfile.TemporaryDirectory(prefix="kill_rate.") as root:
        for fault in chosen:
            outcome = judge(fault, args, Path(root))
            outcomes.append(outcome)
            if not args.json:
                mark = "ok " if outcome.ok else "MISS" if not fault.benign else "FP "
                hit = ",".join(outcome.rules_hit) or "-"
                print(
                    f"{mark} {outcome.kind:6} {outcome.name:32} exit "
                    f"{outcome.exit_status!s:4} {outcome.seconds:6.1f} s  "
                    f"{outcome.expected}: {hit} {outcome.note}",
                    flush=True,
                )
    total_s = time.monotonic() - t0
    faults = [o for o in outcomes if o.kind == "fault"]
    benign = [o for o in outcomes if o.kind == "benign"]
    caught = sum(o.ok for o in faults)
    accused = sum(not o.ok for o in benign)
    kill = caught / len(faults) if faults else 1.0
    false_positive = accused / len(benign) if benign else 0.0
    if args.json:
        print(
            json.dumps(
                {
                    "kill_rate": kill,
                    "false_positive_rate": false_positive,
                    "seconds": total_s,
                    "outcomes": [asdict(o) for o in outcomes],
                },
                indent=2,
            )
        )
    else:
        print(f"kill rate: {caught}/{len(faults)} = {kill:.0%}")
        print(f"false-positive rate: {accused}/{len(benign)} = {false_positive:.0%}")
        depth = "concerned rules" if args.concerned else "every rule"
        print(
            f"catalogue time: {total_s:.0f} s ({depth}"
            f"{', --quick' if args.quick else ', full depth'})"
        )
    return 0 if kill == 1.0 and false_positive == 0.0 else 1


if __name__ == "__main__":
    sys.exit(main())
