"""The suite against the bundled reference configured as a heavy or slow arm.

    python benchmarks/heavy_arm.py [--accel-time-s S] [--max-speed-fraction F]
                                   [--cmd-cycle-ms MS] [--queue-depth N]
                                   [--rules GLOB,...] [--seed N] [--quick]
                                   [--keep DIR] [--json]

Issue 19's reproductions of the suite accusing a conformant arm: the
reference is served (``jara-conform serve``, a process of its own, stopped by
its pid) with the command cycle and queue depth given, then, before the run,
a plain omniORBpy client leaves legal settings behind as a vendor would:

- ``--accel-time-s S``: the minimum and current acceleration times, joint
  and Cartesian, set to S (``setMinAccelTime*`` then ``setAccelTime*``);
- ``--max-speed-fraction F``: the maximum joint and Cartesian speeds set to F
  times what the arm reported.

Then ``jara-conform run --seed N --yes`` judges it (every rule unless
``--rules``) at strict. Prints the settings applied, the run's exit status,
every rule that is ``fail`` or ``error`` with its message, and the rules
that passed. The arm is conformant in every configuration, so exit 0 means
the suite accused nothing; 1 means it accused a rule; 2 the run could not be
made. Examples (the issue's)::

    python benchmarks/heavy_arm.py --accel-time-s 2 --rules 'MID.ACCEL.*'
    python benchmarks/heavy_arm.py --accel-time-s 11 --rules 'MID.ACCEL.*'
    python benchmarks/heavy_arm.py --accel-time-s 0.05 --rules 'MID.ACCEL.*'
    python benchmarks/heavy_arm.py --cmd-cycle-ms 10 --queue-depth 1 \\
        --max-speed-fraction 0.3 --rules 'MID.FLOW.*,MID.MOVE.*'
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
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO_ROOT))

import jara_idl  # noqa: E402

SERVE_START_TIMEOUT_S = 60.0
SERVE_STOP_TIMEOUT_S = 10.0
RUN_TIMEOUT_S = 1800.0
POLL_S = 0.05
OK = 0  # JARA_ARM's RETURN_ID OK


def serve(args: argparse.Namespace, folder: Path) -> subprocess.Popen[bytes]:
    refs = folder / "refs"
    command = [sys.executable, "-m", "conformance.cli", "serve", "--out", str(refs)]
    if args.cmd_cycle_ms is not None:
        command += ["--cmd-cycle-ms", str(args.cmd_cycle_ms)]
    if args.queue_depth is not None:
        command += ["--queue-depth", str(args.queue_depth)]
    proc = subprocess.Popen(
        command,
        stdout=subprocess.DEVNULL,
        stderr=(folder / "serve.stderr").open("wb"),
        cwd=REPO_ROOT,
    )
    deadline = time.monotonic() + SERVE_START_TIMEOUT_S
    while not refs.exists():
        if proc.poll() is not None or time.monotonic() > deadline:
            stop(proc)
            raise RuntimeError(
                "serve did not start: " + (folder / "serve.stderr").read_text()[-500:]
            )
        time.sleep(POLL_S)
    return proc


def stop(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is not None:
        return
    os.kill(proc.pid, signal.SIGTERM)
    try:
        proc.wait(timeout=SERVE_STOP_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()


def _code(reply) -> int:
    ret = reply[0] if isinstance(reply, tuple) else reply
    return int(ret.id)


def apply_settings(args: argparse.Namespace, refs: Path) -> list[str]:
    """Leave the settings behind over plain omniORBpy; what was set, as lines."""
    from omniORB import CORBA

    jara, _poa = jara_idl.load()
    orb = CORBA.ORB_init(["heavy_arm"], CORBA.ORB_ID)
    lines = dict(
        line.split(": ", 1) for line in refs.read_text().splitlines() if ": " in line
    )
    middle = orb.string_to_object(lines["middle"])
    middle = middle._narrow(jara.ManipulatorCommonInterface_Middle)
    done: list[str] = []

    def call(op: str, *values) -> None:
        code = _code(getattr(middle, op)(*values))
        done.append(f"{op}{values!r} -> {code}")
        if code != OK:
            raise RuntimeError(f"{op}{values!r} answered {code}")

    if args.accel_time_s is not None:
        s = float(args.accel_time_s)
        for kind in ("Joint", "Cartesian"):
            call(f"setMinAccelTime{kind}", s)
            call(f"setAccelTime{kind}", s)
    if args.max_speed_fraction is not None:
        f = float(args.max_speed_fraction)
        _ret, joint = middle.getMaxSpeedJoint()
        call("setMaxSpeedJoint", [float(v) * f for v in joint])
        _ret, cart = middle.getMaxSpeedCartesian()
        call(
            "setMaxSpeedCartesian",
            jara.CartesianSpeed(cart.translation * f, cart.rotation * f),
        )
    orb.destroy()
    return done


def run_suite(args: argparse.Namespace, folder: Path) -> tuple[int, dict]:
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
    if args.rules:
        command += ["--rules", args.rules]
    if args.quick:
        command.append("--quick")
    done = subprocess.run(
        command,
        stdout=(folder / "run.stdout").open("wb"),
        stderr=subprocess.STDOUT,
        stdin=subprocess.DEVNULL,
        timeout=RUN_TIMEOUT_S,
        cwd=REPO_ROOT,
    )
    report = folder / "report" / "report.json"
    return done.returncode, json.loads(report.read_text()) if report.exists() else {}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--accel-time-s", type=float)
    parser.add_argument("--max-speed-fraction", type=float)
    parser.add_argument("--cmd-cycle-ms", type=int)
    parser.add_argument("--queue-depth", type=int)
    parser.add_argument("--rules", help="comma-separated rule id globs")
    parser.add_argument("--seed", type=int, default=1234)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--keep", type=Path, help="keep the run's folder here")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="heavy_arm-") as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        started = time.monotonic()
        proc = serve(args, folder)
        try:
            try:
                settings = apply_settings(args, folder / "refs")
            except RuntimeError as exc:
                print(f"heavy_arm: the arm refused a setting: {exc}", file=sys.stderr)
                return 2
            status, report = run_suite(args, folder)
        finally:
            stop(proc)
        took_s = time.monotonic() - started
        rules = report.get("rules", [])
        cases = {c["id"]: c for r in rules for c in r.get("cases", [])}
        unjudged = {
            cid: f"{c['verdict']}: {c.get('message', '')}"
            for cid, c in cases.items()
            if c["verdict"] in ("not_applicable", "skipped")
        }
        notes: dict[str, list[str]] = {}
        for r in rules:  # a case of several rules carries its notes once
            for c in r.get("cases", []):
                if c.get("notes"):
                    notes[c["id"]] = c["notes"]
        bad = [r for r in rules if r.get("verdict") in ("fail", "error")]
        passed = [r["id"] for r in rules if r.get("verdict") == "pass"]
        if args.json:
            print(
                json.dumps(
                    {
                        "settings": settings,
                        "exit": status,
                        "accused": {r["id"]: r.get("message", "") for r in bad},
                        "passed": passed,
                        "cases_unjudged": unjudged,
                        "notes": notes,
                        "took_s": round(took_s, 1),
                    },
                    indent=2,
                )
            )
        else:
            for line in settings:
                print(f"set {line}")
            print(f"run exit {status} ({took_s:.0f} s)")
            for r in bad:
                print(f"{r['verdict'].upper()} {r['id']}: {r.get('message', '')}")
            print(f"pass: {', '.join(passed) or 'none'}")
            for cid, why in unjudged.items():
                print(f"  case {cid}: {why}")
            for cid, lines in notes.items():
                for line in lines:
                    print(f"  note {cid}: {line}")
        if not report:
            return 2
        return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
