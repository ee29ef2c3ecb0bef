"""The suite against many drawn benign arms: its false-positive rate.

    python benchmarks/benign_sweep.py --arms N --seed S [--only I,J,...]
                                      [--quick] [--jobs J] [--suite-seed K]
                                      [--keep DIR]
                                      [--json] [--findings FILE]
                                      [--known RULE,...]

Draws N arms from ``reference_impl.benign_arms`` (Hypothesis, seed S: the
same N arms for the same N, S and Hypothesis version), and for each one
(``--jobs J`` of them at once, default 1) serves it
(``reference_impl.benign_harness``: the reference with the arm's serve
options, its settings made through CORBA, the delay link in front), runs
``jara-conform run`` against it at strict with every rule (seed K, default
S), and stops it by its pids. ``--only`` runs just those indices of the N
drawn (the same arms as in the full sweep). A run spends most of its time
waiting on its arm's motions, so on two cores three arms at once take about
a third of the time; many more load the host until its timing, not the
arm's, is what the suite judges.

Prints per arm its index, configuration, time and every rule the suite
accused (``fail`` or ``error``) with its message and the rerun command of the
rule, the command that serves the arm again exactly as drawn and the
``jara-conform run`` command; then the false-positive rate (arms accused /
arms run) and its exact 95 % one-sided upper bound (Clopper-Pearson; with no
accusation that is 1 - 0.05^(1/n), about 3/n, the rule of three). An arm the
harness could not serve is counted apart, never as a pass. SIGTERM or Ctrl-C
stops the arm under test and sums up the arms that ran. Exit status 0
exactly when every chosen arm ran, was served, and none was accused.

Each arm's files (serve and link logs, profile, report) are kept in
``--keep DIR/arm-I`` when given (else a temporary folder, removed at the end
unless the arm was accused, in which case its folder is named). ``--findings
FILE`` appends each accused arm's configuration, accusations and commands to
FILE as it is found. ``--known RULE,...`` names rules already reported as
suite findings: the summary then also gives the rate over the arms accused
of any other rule (the exit status still counts every accusation).
"""

from __future__ import annotations

import argparse
import json
import shlex
import shutil
import signal
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO_ROOT))

from reference_impl.benign_arms import draw_arms  # noqa: E402
from reference_impl.benign_harness import (  # noqa: E402
    HarnessError,
    ServedBenignArm,
    render_outcome,
)

CONFIDENCE = 0.95


def clopper_pearson_upper(
    accused: int, n: int, confidence: float = CONFIDENCE
) -> float:
    """The exact one-sided upper bound of a binomial rate (``accused`` of
    ``n``) at ``confidence``: the p with P(X <= accused | n, p) = 1 - confidence,
    found by bisection on the binomial distribution function."""
    if n <= 0:
        return 1.0
    if accused >= n:
        return 1.0
    alpha = 1.0 - confidence

    def cdf(p: float) -> float:
        term, total = (1.0 - p) ** n, 0.0
        for k in range(accused + 1):
            if k:
                term *= (n - k + 1) / k * p / (1.0 - p)
            total += term
        return total

    lo, hi = accused / n, 1.0
    for _ in range(200):
        mid = (lo + hi) / 2.0
        if cdf(mid) > alpha:
            lo = mid
        else:
            hi = mid
    return hi


def _indices(text: str | None, count: int) -> list[int]:
    if text is None:
        return list(range(count))
    try:
        chosen = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise SystemExit(
            f"benign_sweep: --only {text!r}: give indices, I,J,..."
        ) from None
    bad = [i for i in chosen if not 0 <= i < count]
    if bad or not chosen:
        raise SystemExit(f"benign_sweep: --only {text!r}: indices 0 to {count - 1}")
    return chosen


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[1])
    parser.add_argument("--arms", type=int, required=True, help="arms to draw")
    parser.add_argument("--seed", type=int, required=True, help="the draw's seed")
    parser.add_argument("--suite-seed", type=int, help="jara-conform --seed")
    parser.add_argument("--only", help="run only these indices, I,J,...")
    parser.add_argument("--quick", action="store_true", help="jara-conform --quick")
    parser.add_argument(
        "--jobs",
        type=int,
        default=1,
        help="arms judged at once (default 1): a run mostly waits on the arm's "
        "motions, using about a fifth of a core with its arm",
    )
    parser.add_argument("--keep", type=Path, help="keep every arm's folder here")
    parser.add_argument("--json", action="store_true", help="a JSON summary too")
    parser.add_argument(
        "--findings", type=Path, help="append each accused arm's text to this file"
    )
    parser.add_argument(
        "--known",
        default="",
        metavar="RULE,...",
        help="rules already reported as suite findings: the rate is also given "
        "counting only the arms accused of another rule (the exit status and the "
        "first rate count every accusation)",
    )
    args = parser.parse_args()
    # SIGTERM unwinds like Ctrl-C: the suite run is killed (subprocess.run
    # does so on any exception) and the arm's processes are stopped.
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    if args.arms < 1:
        raise SystemExit("benign_sweep: --arms must be at least 1")
    if args.jobs < 1:
        raise SystemExit("benign_sweep: --jobs must be at least 1")
    if not 0 <= args.seed <= 2**32 - 1:
        raise SystemExit("benign_sweep: --seed must be 0 to 4294967295")
    suite_seed = args.seed if args.suite_seed is None else args.suite_seed
    arms = draw_arms(args.seed, args.arms)
    chosen = _indices(args.only, len(arms))
    base = args.keep or Path(tempfile.mkdtemp(prefix="benign-sweep-"))
    print(
        f"benign sweep: {len(chosen)} of {len(arms)} arms drawn with seed "
        f"{args.seed}; suite seed {suite_seed}, strict"
        f"{', quick' if args.quick else ''}; {args.jobs} at once; files in {base}",
        flush=True,
    )
    t_start = time.monotonic()
    known = {rule.strip() for rule in args.known.split(",") if rule.strip()}
    ran, accused, unserved, accused_beyond = 0, [], [], []
    results = []
    interrupted = False
    stopping = threading.Event()
    active: dict[int, ServedBenignArm] = {}

    def judge_arm(index: int):
        """Serve arm ``index``, run the suite against it, stop it: its
        ServedBenignArm and outcome, or the HarnessError that kept it from
        being served; None where the sweep is stopping."""
        if stopping.is_set():
            return None
        served = ServedBenignArm(arms[index], base / f"arm-{index}")
        active[index] = served
        try:
            try:
                served.start()
            except HarnessError as exc:
                return served, exc
            return served, served.run_suite(suite_seed, quick=args.quick)
        finally:
            served.stop()
            active.pop(index, None)

    pool = ThreadPoolExecutor(max_workers=args.jobs, thread_name_prefix="arm")
    try:
        futures = {pool.submit(judge_arm, index): index for index in chosen}
        for future in as_completed(futures):
            index, done = futures[future], future.result()
            if done is None or stopping.is_set():
                continue
            served, outcome = done
            arm = served.arm
            if isinstance(outcome, HarnessError):
                unserved.append(index)
                print(
                    f"[{index}] NOT SERVED: {outcome}\n  arm: {arm.describe()}",
                    flush=True,
                )
                results.append({"index": index, "served": False, "error": str(outcome)})
                continue
            ran += 1
            verdict = "ACCUSED" if outcome.accusations else "pass"
            print(
                f"[{index}] {verdict} in {outcome.seconds:.0f} s (exit "
                f"{outcome.exit_status}, {outcome.counts})",
                flush=True,
            )
            print(render_outcome(served, outcome), flush=True)
            if any(a.rule not in known for a in outcome.accusations):
                accused_beyond.append(index)
            if outcome.accusations:
                accused.append(index)
                if args.findings is not None:
                    with args.findings.open("a") as findings:
                        text = render_outcome(served, outcome)
                        findings.write(
                            f"\n## sweep --arms {args.arms} --seed {args.seed}: "
                            f"arm {index}\n\n```\n{text}\n```\n"
                        )
            results.append(
                {
                    "index": index,
                    "served": True,
                    "arm": json.loads(arm.to_json()),
                    "seconds": round(outcome.seconds, 1),
                    "exit_status": outcome.exit_status,
                    "accused": [a.__dict__ for a in outcome.accusations],
                    "serve_command": shlex.join(served.serve_command()),
                    "suite_command": shlex.join(outcome.command),
                }
            )
    except KeyboardInterrupt:
        # SIGTERM or Ctrl-C: the arms under test are stopped (their suite
        # runs first) and their outcomes left out; sum up the arms that ran.
        interrupted = True
        stopping.set()
        for served in list(active.values()):
            served.stop()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    elapsed = time.monotonic() - t_start
    upper = clopper_pearson_upper(len(accused), ran)
    rate = len(accused) / ran if ran else float("nan")
    print(
        f"\nfalse-positive rate: {len(accused)}/{ran} arms accused = {rate:.1%}; "
        f"95 % upper bound {upper:.1%} (Clopper-Pearson, one-sided)"
    )
    if known:
        upper_beyond = clopper_pearson_upper(len(accused_beyond), ran)
        rate_beyond = len(accused_beyond) / ran if ran else float("nan")
        print(
            f"leaving out the known findings ({', '.join(sorted(known))}): "
            f"{len(accused_beyond)}/{ran} arms accused = {rate_beyond:.1%}; 95 % "
            f"upper bound {upper_beyond:.1%}"
        )
    if accused:
        print(f"accused arms: {', '.join(map(str, accused))} (folders kept in {base})")
    if unserved:
        print(f"not served (not counted): {', '.join(map(str, unserved))}")
    if interrupted:
        print(f"interrupted: {ran} of {len(chosen)} arms ran")
    print(f"time: {elapsed:.0f} s for {ran} arms")
    if args.json:
        summary = {
            "seed": args.seed,
            "arms": args.arms,
            "suite_seed": suite_seed,
            "quick": args.quick,
            "ran": ran,
            "accused": accused,
            "known": sorted(known),
            "accused_beyond_known": accused_beyond,
            "unserved": unserved,
            "false_positive_rate": rate if ran else None,
            "upper_bound_95": upper,
            "interrupted": interrupted,
            "seconds": round(elapsed, 1),
            "results": results,
        }
        print(json.dumps(summary, indent=1))
    if args.keep is None and not accused and not unserved:
        shutil.rmtree(base, ignore_errors=True)
    return 0 if not accused and not unserved and ran and not interrupted else 1


if __name__ == "__main__":
    sys.exit(main())
