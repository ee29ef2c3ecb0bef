"""What a person sees on the terminal during and after a run.

One line per finished case while the run goes (coloured on a terminal, plain
when the output is a file or a pipe); at the end a table of every rule and its
verdict, why the run is or is not certifiable, the report paths, and for each
failure the command that reruns just it.
"""

from __future__ import annotations

import sys
from pathlib import Path

from conformance.report.rerun import rerun_command
from conformance.spec.verdicts import Verdict, worst

COLOURS = {
    Verdict.PASS: "32",
    Verdict.FAIL: "31;1",
    Verdict.ERROR: "35;1",
    Verdict.WARNING: "33",
    Verdict.NOT_APPLICABLE: "36",
    Verdict.SKIPPED: "2",
}
LABEL_WIDTH = 16


def _tty(stream) -> bool:
    return hasattr(stream, "isatty") and stream.isatty()


def _label(verdict: Verdict, stream) -> str:
    text = verdict.value.ljust(LABEL_WIDTH)
    if _tty(stream):
        return f"\033[{COLOURS[verdict]}m{text}\033[0m"
    return text


def case_line(result) -> None:
    """Progress: the verdict this case gave each of its rules."""

    out = sys.stdout
    verdict = worst(v for v, _ in result.outcomes.values())
    rules = ", ".join(
        f"{r}={v.value}" if v != verdict else r for r, (v, _) in result.outcomes.items()
    )
    print(
        f"{_label(verdict, out)}{result.case_id}  [{rules}]  {result.duration_s:.2f}s",
        file=out,
        flush=True,
    )


def summary(run, table, summary, paths: list[Path]) -> None:
    out = sys.stdout
    print("", file=out)
    print("rules:", file=out)
    for result in table:
        rule = run.catalogue.get(result.rule_id)
        note = result.reason or rule.title
        print(f"  {_label(result.verdict, out)}{result.rule_id:<18} {note}", file=out)
    counts = ", ".join(f"{n} {k}" for k, n in summary.counts.items() if n)
    print("", file=out)
    print(f"verdicts: {counts}", file=out)
    if not summary.completed:
        print(f"the run did not complete: {run.abort_reason}", file=out)
    if summary.conformant:
        print("conformant: yes", file=out)
    else:
        print("conformant: no", file=out)
    if summary.certifiable:
        print("certifiable: yes", file=out)
    else:
        print("certifiable: no, because", file=out)
        for reason in summary.not_certifiable_because:
            print(f"  - {reason}", file=out)
    failures = [r for r in table if r.verdict in (Verdict.FAIL, Verdict.ERROR)]
    if failures:
        print("", file=out)
        print("failures (and how to rerun each):", file=out)
        for result in failures:
            for case in result.cases:
                if case.verdict not in (Verdict.FAIL, Verdict.ERROR):
                    continue
                print(f"  {result.rule_id} in {case.case_id}:", file=out)
                for text in case.message.splitlines():
                    print(f"    {text}", file=out)
            print(f"    rerun: {rerun_command(run, result.rule_id)}", file=out)
    for path in paths:
        print(f"report: {path}", file=out)
    out.flush()
