"""How long the suite takes against the bundled reference, and where it goes.

    python benchmarks/suite_timing.py [--model six_axis] [--only full|quick]
                                      [--seed N] [--json] [--keep DIR]
                                      [--rounds N] [--against CHECKOUT]

Runs ``jara-conform run`` (the full strict suite, then ``--quick``) against
the bundled reference, reads its output line by line as it comes (each line
stamped), then its report.json and trace.mcap, and prints for each run:

- the wall time and the time the arm was moving (the spans between
  consecutive getState readings, calls or samples, that both show bit 0x02),
  and their ratio (issue 18: full ≤ 1.5, quick wall ≤ 15 s);
- the wall time split: start-up (process start to the first case: imports,
  the ORB, starting the reference, reading the arm's settings), each case's
  phases from report.json's ``phases_s`` (setup: the known-state reset;
  call: the case, judging included; teardown: the arm put back), each with
  the time the arm moved in it, the rest of the run between cases (collection,
  the final reset), and report writing (the last case's line to the exit);
- the longest stretch without a line of output, and where it was.

With ``--rounds N`` every run is made N times and the medians are shown.
With ``--against CHECKOUT`` (another checkout of this repository, say a git
worktree of the commit to compare with) each round runs that checkout's suite
too, alternately with this one, so that both see the same machine; the
medians of both are shown, with this checkout's share of the other's, and
whether the verdict of every rule and case was the same in every run (issue
18: the verdicts do not change under a fixed seed).

Judges nothing; exit status 0 unless a run could not be measured.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections import defaultdict
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO_ROOT))

from conformance.report.mcap_trace import read_trace  # noqa: E402
from conformance.spec.vocabulary import STATE_MOVING  # noqa: E402

RUN_TIMEOUT_S = 900.0
DEFAULT_SEED = 1
FULL_TARGET_RATIO = 1.5  # wall / moving, full strict run (issue 18)
QUICK_TARGET_WALL_S = 15.0
SILENCE_TARGET_S = 2.0
CASE_LINE = re.compile(r"^\S+\s+\d+/\d+\s+\S+::")
PHASES = ("setup", "call", "teardown")


def run(
    model: str, quick: bool, seed: int, folder: Path, root: Path = REPO_ROOT
) -> tuple[float, list]:
    """Wall time, and the output lines as (seconds since the start, text), of
    the suite of the checkout ``root``."""
    args = [sys.executable, "-m", "conformance.cli", "run", "--seed", str(seed)]
    args += ["--reference-model", model, "--report-dir", str(folder)]
    if quick:
        args.append("--quick")
    lines: list[tuple[float, str]] = []
    t0 = time.monotonic()
    process = subprocess.Popen(
        args,
        cwd=root,
        env={**os.environ, "PYTHONPATH": str(root)},
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        bufsize=1,
    )

    def read() -> None:
        assert process.stdout is not None
        for text in process.stdout:
            lines.append((time.monotonic() - t0, text.rstrip("\n")))

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        process.wait(RUN_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
    wall = time.monotonic() - t0
    reader.join(5.0)
    return wall, lines


def moving_spans(trace_path: Path) -> list[tuple[float, float]]:
    """Spans (monotonic s) between consecutive state readings both moving."""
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
    return [
        (t0, t1)
        for (t0, a), (t1, b) in zip(stamps, stamps[1:], strict=False)
        if a & STATE_MOVING and b & STATE_MOVING
    ]


def overlap(spans: list[tuple[float, float]], lo: float, hi: float) -> float:
    return sum(max(0.0, min(b, hi) - max(a, lo)) for a, b in spans)


def case_ends(trace_path: Path) -> dict[str, float]:
    """Each case's last record (monotonic s): the end of its teardown."""
    ends: dict[str, float] = {}
    for record in read_trace(trace_path).records():
        case_id = record.get("case_id")
        if case_id:
            t = record.get("t_end", record.get("t", 0.0))
            ends[case_id] = max(ends.get(case_id, t), t)
    return ends


def phases(report: dict, ends: dict[str, float], spans) -> dict[str, list[float]]:
    """Per phase: [seconds, seconds the arm moved in it], each case once."""
    seen: dict[str, dict[str, float]] = {}
    for rule in report["rules"]:
        for case in rule["cases"]:
            if case.get("phases_s"):
                seen[case["id"]] = case["phases_s"]
    out: dict[str, list[float]] = defaultdict(lambda: [0.0, 0.0])
    for case_id, split in seen.items():
        end = ends.get(case_id)
        windows = []
        for name in reversed(PHASES):
            seconds = split.get(name, 0.0)
            if end is not None:
                windows.append((name, end - seconds, end))
                end -= seconds
            out[name][0] += seconds
        for name, lo, hi in windows:
            out[name][1] += overlap(spans, lo, hi)
    return dict(out)


def silence(lines: list[tuple[float, str]], wall: float) -> tuple[float, str]:
    """The longest stretch without output, and the line it came after."""
    stamps = [(0.0, "(the start)"), *lines, (wall, "(the exit)")]
    gap, after = 0.0, ""
    for (t0, text), (t1, _next) in zip(stamps, stamps[1:], strict=False):
        if t1 - t0 > gap:
            gap, after = t1 - t0, text
    return gap, after


def verdicts_of(report: dict) -> dict[str, str]:
    """The verdict of every rule and of every case of each rule."""
    out = {}
    for rule in report["rules"]:
        out[rule["id"]] = rule["verdict"]
        for case in rule["cases"]:
            out[f"{rule['id']} {case['id']}"] = case["verdict"]
    return out


def measure(
    model: str, quick: bool, seed: int, keep: Path | None, root: Path = REPO_ROOT
) -> dict:
    folder = Path(tempfile.mkdtemp(prefix="jara-timing-"))
    try:
        wall, lines = run(model, quick, seed, folder, root)
        report = json.loads((folder / "report.json").read_text())
        spans = moving_spans(folder / "trace.mcap")
        ends = case_ends(folder / "trace.mcap")
    finally:
        if keep is not None:
            target = keep / ("quick" if quick else "full")
            shutil.rmtree(target, ignore_errors=True)
            shutil.copytree(folder, target)
        shutil.rmtree(folder, ignore_errors=True)
    case_times = [t for t, text in lines if CASE_LINE.match(text)]
    first_case = case_times[0] if case_times else wall
    last_case = case_times[-1] if case_times else wall
    split = phases(report, ends, spans)
    in_cases = sum(v[0] for v in split.values())
    moving = sum(b - a for a, b in spans)
    gap, after = silence(lines, wall)
    return {
        "suite": "quick" if quick else "full",
        "model": model,
        "seed": seed,
        "wall_s": round(wall, 2),
        "moving_s": round(moving, 2),
        "wall_per_moving": round(wall / moving, 2) if moving else None,
        "startup_s": round(first_case, 2),
        "phases_s": {k: [round(a, 2), round(b, 2)] for k, (a, b) in split.items()},
        "between_cases_s": round(max(0.0, last_case - first_case - in_cases), 2),
        "report_writing_s": round(wall - last_case, 2),
        "longest_silence_s": round(gap, 2),
        "longest_silence_after": after[:120],
        "counts": report["summary"]["counts"],
        "verdicts": verdicts_of(report),
    }


def show(r: dict) -> None:
    wall = r["wall_s"]

    def share(seconds: float) -> str:
        return f"{seconds:6.2f} s {seconds / wall:6.1%}"

    target = (
        f"target wall <= {QUICK_TARGET_WALL_S:.0f} s"
        if r["suite"] == "quick"
        else f"target <= {FULL_TARGET_RATIO}"
    )
    print(
        f"{r['suite']} suite on {r['model']} (seed {r['seed']}): wall {wall:.1f} s, "
        f"arm moving {r['moving_s']:.1f} s, wall/moving {r['wall_per_moving']} "
        f"({target}); verdicts {r['counts']}"
    )
    print(f"  start-up (to the first case)       {share(r['startup_s'])}")
    for name in PHASES:
        seconds, moved = r["phases_s"].get(name, [0.0, 0.0])
        print(f"  case {name:<9} (arm moving {moved:5.2f} s) {share(seconds)}")
    print(f"  between cases, final reset         {share(r['between_cases_s'])}")
    print(f"  report writing (after last case)   {share(r['report_writing_s'])}")
    print(
        f"  longest silence {r['longest_silence_s']:.2f} s (target <= "
        f"{SILENCE_TARGET_S:.0f} s), after: {r['longest_silence_after']}"
    )


# What --rounds summarises, by its median.
SUMMED = (
    "wall_s",
    "moving_s",
    "wall_per_moving",
    "startup_s",
    "between_cases_s",
    "report_writing_s",
    "longest_silence_s",
)


def medians(runs: list[dict]) -> dict:
    """The median of each SUMMED figure over runs of one kind."""
    out = {k: round(statistics.median(r[k] for r in runs), 2) for k in SUMMED}
    for name in PHASES:
        out[f"{name}_s"] = round(
            statistics.median(r["phases_s"].get(name, [0.0, 0.0])[0] for r in runs), 2
        )
    return out


def show_medians(kind: str, label: str, m: dict, n: int) -> None:
    print(
        f"{kind} ({label}, median of {n}): wall {m['wall_s']:.1f} s, moving "
        f"{m['moving_s']:.1f} s, wall/moving {m['wall_per_moving']}, start-up "
        f"{m['startup_s']:.2f} s, setup {m['setup_s']:.2f} s, call "
        f"{m['call_s']:.2f} s, teardown {m['teardown_s']:.2f} s, between "
        f"{m['between_cases_s']:.2f} s, report {m['report_writing_s']:.2f} s, "
        f"longest silence {m['longest_silence_s']:.2f} s"
    )


def compare_rounds(args, kinds: list[str]) -> int:
    """--rounds and --against: alternate the checkouts, then the medians."""
    roots = {"this checkout": REPO_ROOT}
    if args.against is not None:
        roots = {"against": args.against.resolve(), **roots}
    runs: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for i in range(args.rounds):
        for kind in kinds:
            for label, root in roots.items():
                try:
                    r = measure(args.model, kind == "quick", args.seed, None, root)
                except (OSError, ValueError, KeyError) as exc:
                    print(f"suite_timing: a {kind} run of {root} failed: {exc}")
                    return 1
                runs[(kind, label)].append(r)
                print(
                    f"round {i + 1} {kind} {label}: wall {r['wall_s']:.1f} s, "
                    f"moving {r['moving_s']:.1f} s, wall/moving "
                    f"{r['wall_per_moving']}",
                    flush=True,
                )
    summary = {}
    for kind in kinds:
        for label in roots:
            m = summary[f"{kind} {label}"] = medians(runs[(kind, label)])
            show_medians(kind, label, m, args.rounds)
        every = [r["verdicts"] for label in roots for r in runs[(kind, label)]]
        same = all(v == every[0] for v in every)
        summary[f"{kind} verdicts identical"] = same
        if args.against is not None:
            new, old = summary[f"{kind} this checkout"], summary[f"{kind} against"]
            print(
                f"{kind}: wall {new['wall_s'] / old['wall_s']:.2f} x the other's, "
                f"wall/moving {old['wall_per_moving']} -> {new['wall_per_moving']}; "
                f"every rule's and case's verdict the same in all "
                f"{len(every)} runs: {'yes' if same else 'NO'}"
            )
    if args.json:
        print(json.dumps(summary, indent=2))
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default="six_axis")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--only", choices=("full", "quick"))
    parser.add_argument("--seed", type=int, default=DEFAULT_SEED)
    parser.add_argument("--keep", type=Path, help="keep each run's folder here")
    parser.add_argument("--rounds", type=int, default=0, help="runs of each kind")
    parser.add_argument(
        "--against", type=Path, help="another checkout, run alternately with this"
    )
    args = parser.parse_args(argv)
    kinds = [k for k in ("full", "quick") if args.only in (None, k)]
    if args.against is not None and not (args.against / "conformance").is_dir():
        parser.error(f"--against {args.against}: not a checkout of this repository")
    if args.rounds < 0:
        parser.error("--rounds must be at least 1")
    if args.rounds or args.against is not None:
        args.rounds = args.rounds or 1
        return compare_rounds(args, kinds)
    results = []
    for kind in kinds:
        try:
            results.append(measure(args.model, kind == "quick", args.seed, args.keep))
        except (OSError, ValueError, KeyError) as exc:
            print(f"suite_timing: the {kind} run could not be measured: {exc}")
            return 1
    if args.json:
        # The verdicts are for --against's comparison, not the figures.
        shown = [{k: v for k, v in r.items() if k != "verdicts"} for r in results]
        print(json.dumps(shown, indent=2))
        return 0
    for r in results:
        show(r)
    return 0


if __name__ == "__main__":
    sys.exit(main())
