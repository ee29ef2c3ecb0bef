"""The suite against the whole catalogue of faulty and benign arms.

    python benchmarks/kill_rate.py [--concerned] [--quick] [--only NAME,...]
                                   [--estop] [--seed N] [--json] [--verify]
                                   [--keep DIR]

For every variant of ``reference_impl/faults.py`` it starts ``jara-conform
serve --fault NAME`` as a process of its own, runs ``jara-conform run``
against it (by default every rule at full depth, strict; ``--concerned`` runs
only the rules the variant concerns, as the quality tests do) and stops the
serve process by its pid (with ``--estop``, the run starts the variant
itself as its bundled reference, ``run --reference-fault NAME``, and presses
its simulated emergency stop: the cases that otherwise need ``--operator``
run too). A fault is *caught* when the run exits 1 and one of
the rules it breaks is ``fail`` (``error`` for a call that never answers); a
benign variant is *accused* when any rule is ``fail`` or ``error``. A fault's
*collateral* is the rules it does not declare that got ``fail``.

A *composite* (``Fault.composite``: the multi-defect arms of
``reference_impl/composite_faults.py``) is judged as a whole: it is caught
only when the run exits 1 and EVERY rule of its ``rules`` is ``fail`` (or
``error``, for one whose call never answers); the rules it names in
``may_block`` may be left ``error`` (blocked by what it breaks); a rule left
``error`` outside ``rules`` and ``may_block`` is *unjudged*, listed on its
line and counted. Single faults keep the one-rule criterion.

Prints a table, then the kill rate (faults caught / faults), the
false-positive rate (benign variants accused / benign variants), the
collateral and unjudged counts and the time the catalogue took. Exit status 0
exactly when the kill rate is 100 %, the false-positive rate 0 %, no fault has
collateral and no composite has an unjudged rule.

``--verify`` also judges the protocol verifier: after each suite run it runs
``jara-conform verify`` on the run's trace.mcap. A fault is *judgeable from
traffic* when one of its rules is in ``conformance.verifier.judge.JUDGED_RULES``
(otherwise its verifier outcome is ``n/a``); the verifier *catches* it when one
of those rules has the verdict the suite must give (``fail``; ``warning`` for a
lenient-only fault in a lenient trace), and *accuses* a benign variant when any
rule is ``fail``. It prints the verifier kill rate (caught / judgeable faults),
its false-positive rate (accused / benign variants) and the faults it missed.
These figures are informational: they leave the exit status alone. ``--keep
DIR`` keeps the folders (serve stderr, suite report and trace, verify report)
of the variants the suite or the verifier got wrong in DIR (a fault with
collateral, a composite with an unjudged rule too).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO_ROOT))

from reference_impl.faults import FAULTS, Fault  # noqa: E402

SERVE_START_TIMEOUT_S = 60.0
SERVE_STOP_TIMEOUT_S = 10.0
# A full strict run against a fault whose calls time out takes minutes.
RUN_TIMEOUT_S = 1200.0
# Judging a recorded trace offline takes seconds; a full-depth trace, longer.
VERIFY_TIMEOUT_S = 600.0
POLL_S = 0.05
DEFAULT_SEED = 1


@dataclass
class VerifierOutcome:
    """What ``jara-conform verify`` made of one variant's suite trace."""

    # fault: "caught" | "missed" | "n/a"; benign: "clean" | "accused";
    # either: "error" when verify gave no report
    outcome: str
    expected: str  # the verdict a judgeable rule of a fault must get
    judgeable: list[str]  # the fault's rules in JUDGED_RULES
    rules_hit: list[str]  # fault: judgeable rules with the verdict; benign: fail
    verdicts: dict[str, str]  # what verify said of each judgeable rule
    failed: list[str]  # every rule verify gave fail
    exit_status: int | None
    seconds: float
    note: str = ""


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
    verifier: VerifierOutcome | None = None
    # fault: the rules it does not declare that failed (precision: a run must
    # fail nothing else), and how many it does not declare were error
    collateral: list[str] = field(default_factory=list)
    blocked: int = 0
    # composite: judged as a whole (every declared rule must be hit); the
    # declared rules that were not, and the rules left error outside its
    # rules and may_block
    composite: bool = False
    missing: list[str] = field(default_factory=list)
    unjudged: list[str] = field(default_factory=list)
    # how many rules got each verdict in the run
    verdict_counts: dict[str, int] = field(default_factory=dict)

    @property
    def got_wrong(self) -> bool:
        """Whether the suite or the verifier got this variant wrong: missed or
        accused it, failed a rule it does not declare, left one unjudged."""
        return (
            not self.ok
            or bool(self.collateral)
            or bool(self.unjudged)
            or self.verifier_wrong
        )

    @property
    def verifier_wrong(self) -> bool:
        """Whether the verifier missed, accused or failed on this variant."""
        return self.verifier is not None and self.verifier.outcome in (
            "missed",
            "accused",
            "error",
        )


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
        *(
            ("--reference-fault", fault.name)
            if args.estop
            else ("--target-file", str(folder / "refs"))
        ),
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


def _verify(fault: Fault, folder: Path) -> VerifierOutcome:
    """Run ``jara-conform verify`` on the suite's trace and judge its report."""
    from conformance.verifier.judge import JUDGED_RULES

    judgeable = [r for r in fault.rules if r in JUDGED_RULES]
    t0 = time.monotonic()
    trace = folder / "report" / "trace.mcap"
    out = folder / "verify"
    status: int | None = None
    note = ""
    report: dict = {}
    if not trace.is_file():
        note = "the suite wrote no trace.mcap"
    else:
        command = [
            sys.executable,
            "-m",
            "conformance.cli",
            "verify",
            str(trace),
            "--report-dir",
            str(out),
        ]
        with (folder / "verify.stderr").open("wb") as stderr:
            try:
                done = subprocess.run(
                    command,
                    stdout=subprocess.DEVNULL,
                    stderr=stderr,
                    stdin=subprocess.DEVNULL,
                    timeout=VERIFY_TIMEOUT_S,
                    cwd=REPO_ROOT,
                )
                status = done.returncode
            except subprocess.TimeoutExpired:
                note = f"verify timed out after {VERIFY_TIMEOUT_S:.0f} s"
        path = out / "report.json"
        if path.exists():
            report = json.loads(path.read_text())
        elif not note:
            stderr = (folder / "verify.stderr").read_text(errors="replace")
            note = f"verify wrote no report.json (exit {status}): {stderr[-300:]}"
    seconds = time.monotonic() - t0
    found = {rule["id"]: rule["verdict"] for rule in report.get("rules", [])}
    failed = sorted(r for r, v in found.items() if v == "fail")
    verdicts = {r: found.get(r, "absent") for r in judgeable}
    # The suite runs strict, so a fault must get fail; only a lenient trace
    # lets a lenient-only fault get warning (as the suite at --level lenient).
    lenient = fault.lenient_warning and report.get("level") == "lenient"
    expected = "pass" if fault.benign else ("warning" if lenient else "fail")
    if fault.benign:
        hit = failed
        outcome = "accused" if hit else "clean"
    else:
        hit = [r for r in judgeable if found.get(r) == expected]
        outcome = "n/a" if not judgeable else "caught" if hit else "missed"
    if not report and outcome != "n/a":
        outcome = "error"
    return VerifierOutcome(
        outcome, expected, judgeable, hit, verdicts, failed, status, seconds, note
    )


def judge(fault: Fault, args: argparse.Namespace, root: Path) -> Outcome:
    folder = root / fault.name
    folder.mkdir()
    t0 = time.monotonic()
    kind = "benign" if fault.benign else "fault"
    expected = "pass" if fault.benign else ("error" if not fault.answers else "fail")
    try:
        # --estop: the run starts the variant itself (its bundled reference).
        proc = None if args.estop else _serve(fault, folder)
    except RuntimeError as exc:
        failed = Outcome(fault.name, kind, expected, None, [], False, 0.0, str(exc))
        failed.composite = fault.composite
        failed.missing = list(fault.rules) if fault.composite else []
        if args.verify:
            failed.verifier = _verify(fault, folder)
        return failed
    try:
        status, report = _run(fault, folder, args)
    finally:
        if proc is not None:
            _stop(proc)
    seconds = time.monotonic() - t0
    found = {rule["id"]: rule["verdict"] for rule in report.get("rules", [])}
    if fault.benign:
        hit = sorted(r for r, v in found.items() if v in ("fail", "error"))
        ok = status == 0 and not hit
    elif fault.composite:
        # A call that never answers may leave its own rules error, not fail.
        accepted = {"fail"} if fault.answers else {"fail", "error"}
        hit = [r for r in fault.rules if found.get(r) in accepted]
        ok = status == 1 and len(hit) == len(fault.rules)
    else:
        hit = [r for r in fault.rules if found.get(r) == expected]
        ok = status == 1 and bool(hit)
    note = "" if report else "no report.json"
    outcome = Outcome(fault.name, kind, expected, status, hit, ok, seconds, note)
    outcome.verdict_counts = dict(sorted(Counter(found.values()).items()))
    if not fault.benign:
        declared = set(fault.rules)
        outcome.collateral = sorted(
            r for r, v in found.items() if v == "fail" and r not in declared
        )
        outcome.blocked = sum(
            1 for r, v in found.items() if v == "error" and r not in declared
        )
    if fault.composite:
        outcome.composite = True
        outcome.missing = [r for r in fault.rules if r not in hit]
        allowed = declared | set(fault.may_block)
        outcome.unjudged = sorted(
            r for r, v in found.items() if v == "error" and r not in allowed
        )
    if args.verify:
        outcome.verifier = _verify(fault, folder)
    return outcome


def _table_line(fault: Fault, outcome: Outcome) -> str:
    """One variant's line of the table."""
    mark = "ok " if outcome.ok else "MISS" if not fault.benign else "FP "
    kind = "comp." if outcome.composite else outcome.kind
    hit = ",".join(outcome.rules_hit) or "-"
    extra = ""
    if outcome.composite:
        hit = f"{len(outcome.rules_hit)}/{len(fault.rules)} rules"
        if outcome.missing:
            extra += f"  MISSING: {','.join(outcome.missing)}"
    if outcome.collateral:
        extra += f"  COLLATERAL fail: {','.join(outcome.collateral)}"
    if outcome.composite:
        in_may_block = outcome.blocked - len(outcome.unjudged)
        if in_may_block:
            extra += f"  ({in_may_block} may_block rules error)"
        if outcome.unjudged:
            extra += (
                f"  UNJUDGED error ({len(outcome.unjudged)}): "
                f"{','.join(outcome.unjudged)}"
            )
        counts = ", ".join(f"{n} {v}" for v, n in outcome.verdict_counts.items())
        extra += f"  [{counts}]"
    elif outcome.blocked:
        extra += f"  ({outcome.blocked} other rules error)"
    return (
        f"{mark} {kind:6} {outcome.name:32} exit "
        f"{outcome.exit_status!s:4} {outcome.seconds:6.1f} s  "
        f"{outcome.expected}: {hit} {outcome.note}{extra}"
        f"{_verifier_column(outcome)}"
    )


def _verifier_column(outcome: Outcome) -> str:
    """The table's verifier column for one variant."""
    v = outcome.verifier
    if v is None:
        return ""
    if v.outcome == "n/a":
        return "| verify n/a (no rule judgeable from traffic)"
    if v.outcome == "error":
        return f"| verify ERROR {v.note}"
    if v.outcome in ("caught", "missed"):
        said = ",".join(f"{r}={verdict}" for r, verdict in v.verdicts.items())
        mark = "caught" if v.outcome == "caught" else "MISSED"
        return f"| verify {mark} {v.expected}: {','.join(v.rules_hit) or '-'} ({said})"
    return f"| verify {v.outcome}: {','.join(v.rules_hit) or '-'}"


def _verifier_summary(outcomes: list[Outcome]) -> dict:
    """The verifier's figures over the catalogue (informational)."""
    judged = [o for o in outcomes if o.verifier is not None]
    faults = [
        o
        for o in judged
        if o.kind == "fault" and o.verifier and o.verifier.outcome != "n/a"
    ]
    benign = [o for o in judged if o.kind == "benign"]
    caught = [o for o in faults if o.verifier and o.verifier.outcome == "caught"]
    accused = [o for o in benign if o.verifier and o.verifier.outcome != "clean"]
    not_judgeable = [
        o.name
        for o in judged
        if o.kind == "fault" and o.verifier and o.verifier.outcome == "n/a"
    ]
    missed = [
        {
            "name": o.name,
            "rules": o.verifier.judgeable,
            "verdicts": o.verifier.verdicts,
            "note": o.verifier.note,
        }
        for o in faults
        if o.verifier and o.verifier.outcome != "caught"
    ]
    return {
        "kill_rate": len(caught) / len(faults) if faults else 1.0,
        "false_positive_rate": len(accused) / len(benign) if benign else 0.0,
        "caught": len(caught),
        "judgeable_faults": len(faults),
        "accused": len(accused),
        "benign": len(benign),
        "missed": missed,
        "accused_variants": [
            {
                "name": o.name,
                "rules": o.verifier.rules_hit,
                "note": o.verifier.note,
            }
            for o in accused
            if o.verifier
        ],
        "not_judgeable": not_judgeable,
        "seconds": sum(o.verifier.seconds for o in judged if o.verifier),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--concerned",
        action="store_true",
        help="run only the rules each variant concerns (as the quality tests)",
    )
    parser.add_argument("--quick", action="store_true", help="jara-conform run --quick")
    parser.add_argument("--only", default="", help="comma-separated variant names")
    parser.add_argument(
        "--estop",
        action="store_true",
        help="let each run start its variant as the bundled reference "
        "(run --reference-fault NAME), whose simulated emergency stop it "
        "presses: the cases that need a person at the e-stop run too",
    )
    parser.add_argument("--seed", type=int, default=DEFAULT_SEED)
    parser.add_argument("--json", action="store_true", help="print JSON, not a table")
    parser.add_argument(
        "--verify",
        action="store_true",
        help="also run jara-conform verify on each suite trace and judge it "
        "(informational: the exit status stays the suite's)",
    )
    parser.add_argument(
        "--keep",
        metavar="DIR",
        type=Path,
        help="keep the folders of the variants the suite or the verifier got "
        "wrong in DIR (created if missing)",
    )
    args = parser.parse_args(argv)
    names = {n.strip() for n in args.only.split(",") if n.strip()}
    unknown = names - {f.name for f in FAULTS}
    if unknown:
        parser.error(f"unknown variants: {', '.join(sorted(unknown))}")
    chosen = [f for f in FAULTS if not names or f.name in names]
    if args.keep is not None:
        if args.keep.exists() and not args.keep.is_dir():
            parser.error(f"--keep {args.keep}: not a directory")
        taken = sorted(f.name for f in chosen if (args.keep / f.name).exists())
        if taken:
            parser.error(f"--keep {args.keep} already holds: {', '.join(taken)}")
        try:
            args.keep.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            parser.error(f"--keep {args.keep}: {exc}")
    t0 = time.monotonic()
    outcomes = []
    with tempfile.TemporaryDirectory(prefix="kill_rate.") as root:
        for fault in chosen:
            outcome = judge(fault, args, Path(root))
            outcomes.append(outcome)
            if args.keep is not None and outcome.got_wrong:
                shutil.move(str(Path(root) / fault.name), str(args.keep / fault.name))
            if not args.json:
                print(_table_line(fault, outcome), flush=True)
    total_s = time.monotonic() - t0
    faults = [o for o in outcomes if o.kind == "fault"]
    benign = [o for o in outcomes if o.kind == "benign"]
    caught = sum(o.ok for o in faults)
    accused = sum(not o.ok for o in benign)
    spilled = [o for o in faults if o.collateral]
    unjudged = [o for o in faults if o.unjudged]
    kill = caught / len(faults) if faults else 1.0
    false_positive = accused / len(benign) if benign else 0.0
    verifier = _verifier_summary(outcomes) if args.verify else None
    if args.json:
        document = {
            "kill_rate": kill,
            "false_positive_rate": false_positive,
            "seconds": total_s,
            "collateral": len(spilled),
            "unjudged": {
                "composites": len(unjudged),
                "rules": sum(len(o.unjudged) for o in unjudged),
            },
            "outcomes": [asdict(o) for o in outcomes],
        }
        if verifier is not None:
            document["verifier"] = verifier
        print(json.dumps(document, indent=2))
    else:
        print(f"kill rate: {caught}/{len(faults)} = {kill:.0%}")
        print(f"false-positive rate: {accused}/{len(benign)} = {false_positive:.0%}")
        print(f"collateral: {len(spilled)} faults failed rules they do not declare")
        print(
            f"unjudged: {len(unjudged)} composites left "
            f"{sum(len(o.unjudged) for o in unjudged)} rules error outside their "
            "rules and may_block"
        )
        depth = "concerned rules" if args.concerned else "every rule"
        print(
            f"catalogue time: {total_s:.0f} s ({depth}"
            f"{', --quick' if args.quick else ', full depth'})"
        )
        if verifier is not None:
            _print_verifier(verifier)
    clean = not spilled and not unjudged
    return 0 if kill == 1.0 and false_positive == 0.0 and clean else 1


def _print_verifier(summary: dict) -> None:
    """The verifier section of the table's summary."""
    print(
        f"verifier kill rate: {summary['caught']}/{summary['judgeable_faults']} "
        f"= {summary['kill_rate']:.0%} (judgeable faults; "
        f"{len(summary['not_judgeable'])} not judgeable from traffic)"
    )
    print(
        f"verifier false-positive rate: {summary['accused']}/{summary['benign']} "
        f"= {summary['false_positive_rate']:.0%}"
    )
    for item in summary["missed"]:
        said = ", ".join(f"{r} {v}" for r, v in item["verdicts"].items())
        note = f" [{item['note']}]" if item["note"] else ""
        print(
            f"  verifier missed {item['name']}: should have named "
            f"{', '.join(item['rules'])} (it said: {said}){note}"
        )
    for item in summary["accused_variants"]:
        note = f" [{item['note']}]" if item["note"] else ""
        print(
            f"  verifier accused {item['name']}: "
            f"{', '.join(item['rules']) or '-'}{note}"
        )
    print(f"verifier time: {summary['seconds']:.0f} s")


if __name__ == "__main__":
    sys.exit(main())
