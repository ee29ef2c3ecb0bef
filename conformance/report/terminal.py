"""What a person (or a CI log) sees on the terminal during and after a run.

- At the start (once the target answered and motion was confirmed) and again
  at the end: the seed, level, profile and target (:func:`run_lines`).
- One line per finished case: its verdict, "n/N", the case and its rules.
- Never more than :data:`HEARTBEAT_S` without a sign of life while something
  runs (a case, the reports being written): on a terminal a progress line
  ("case n of N: ID [RULES]  12 s") redrawn in place; elsewhere (a pipe, a
  file) a plain line "  ... case n of N: ID: 4 s". A thread of this module
  does that, so a case that waits on a call that never answers shows too.
- At the end: every rule in spec order under its section, with its verdict
  and, when it has one, its reason (a not_applicable rule's reason is the
  case's); why the run is or is not certifiable; the failures, each with the
  command that reruns it, and one command for them all; the report paths.
- A run that could not start (the target cannot be opened, is not a JARA
  arm, motion was not confirmed) says so in the one line the suite printed,
  and here only where its report is: no table of 74 identical errors.

Colour only on a terminal, and never when ``NO_COLOR`` is set (no-color.org).
"""

from __future__ import annotations

import os
import sys
import threading
import time
from pathlib import Path

from conformance.report.blocked import cause_lines, only_blocked
from conformance.report.rerun import rerun_all_command, rerun_command
from conformance.report.sections import section_title
from conformance.spec.ladder import BLOCKED_LACK, UNCONFIRMED_LACK
from conformance.spec.verdicts import Verdict, worst
from conformance.suite import console
from conformance.suite.results import DESELECTED, ladder_of

COLOURS = {
    Verdict.PASS: "32",
    Verdict.FAIL: "31;1",
    Verdict.ERROR: "35;1",
    Verdict.WARNING: "33",
    Verdict.NOT_APPLICABLE: "36",
    Verdict.SKIPPED: "2",
}
LABEL_WIDTH = 16
# A sign of life at least this often while something runs (the promise is 2 s).
HEARTBEAT_S = 1.0
TICK_S = 0.25
# An IOR in a target line is shortened to this many characters.
REF_SHOWN = 72


def _tty(stream) -> bool:
    return hasattr(stream, "isatty") and stream.isatty()


def colour_on(stream) -> bool:
    """ANSI colour: on a terminal, unless NO_COLOR is set (to anything)."""
    return _tty(stream) and not os.environ.get("NO_COLOR")


def _label(verdict: Verdict, stream) -> str:
    text = verdict.value.ljust(LABEL_WIDTH)
    if colour_on(stream):
        return f"\033[{COLOURS[verdict]}m{text}\033[0m"
    return text


class _Progress:
    """What is running now, and the thread that shows it is still running."""

    def __init__(self) -> None:
        self.lock = threading.RLock()
        self.activity: str | None = None
        self.plain = True  # also heartbeat lines in a pipe (else a terminal only)
        self.since = 0.0
        self.last_output = time.monotonic()
        self.drawn = 0  # characters of the progress line now on the terminal
        self.shown = ""  # and its text
        self.thread: threading.Thread | None = None
        console.on_output(self._suite_line)

    def _suite_line(self) -> None:
        """The suite prints a line of its own (a warning, a question)."""
        with self.lock:
            self.clear()
            self.last_output = time.monotonic()

    def begin(self, text: str, plain: bool = True) -> None:
        with self.lock:
            self.activity = text
            self.plain = plain
            self.since = time.monotonic()
            if self.thread is None or not self.thread.is_alive():
                self.thread = threading.Thread(
                    target=self._tick, name="jara-progress", daemon=True
                )
                self.thread.start()
            self._show(time.monotonic())

    def end(self) -> None:
        with self.lock:
            self.activity = None
            self.clear()

    def clear(self) -> None:
        """Take the progress line off the terminal (before a line is printed)."""
        with self.lock:
            if self.drawn:
                out = sys.stdout
                if colour_on(out):
                    out.write("\r\033[K")
                else:
                    out.write("\r" + " " * self.drawn + "\r")
                out.flush()
                self.drawn = 0

    def emit(self, text: str) -> None:
        with self.lock:
            self.clear()
            print(text, file=sys.stdout, flush=True)
            self.last_output = time.monotonic()
            self._show(self.last_output)

    def _show(self, now: float) -> None:
        if self.activity is None or console.waiting.is_set():
            return
        out = sys.stdout
        elapsed = now - self.since
        if _tty(out):
            text = f"{self.activity}  {elapsed:.0f} s"
            width = _columns() - 1
            if len(text) > width:
                text = text[: max(0, width - 3)] + "..."
            if self.drawn and text == self.shown:
                return  # the same line is already there
            self.shown = text
            pad = max(0, self.drawn - len(text))
            out.write("\r" + text + " " * pad)
            out.flush()
            self.drawn = len(text) + pad
        elif self.plain and now - max(self.last_output, self.since) >= HEARTBEAT_S:
            print(f"  ... {self.activity}: {elapsed:.0f} s", file=out, flush=True)
            self.last_output = now

    def _tick(self) -> None:
        while True:
            time.sleep(TICK_S)
            with self.lock:
                if self.activity is None:
                    self.thread = None
                    return
                self._show(time.monotonic())


def _columns() -> int:
    try:
        columns = os.get_terminal_size(sys.stdout.fileno()).columns
    except (OSError, ValueError, AttributeError):
        columns = 0
    return columns if columns > 20 else 80  # a new pseudo-terminal says 0


PROGRESS = _Progress()


def activity(text: str, plain: bool = True) -> None:
    """Something that may take a while begins: show that it is running (with
    ``plain`` false only on a terminal, where the progress line is erased: a
    pipe then gets no line for it)."""
    PROGRESS.begin(text, plain)


def activity_done() -> None:
    PROGRESS.end()


def line(text: str = "") -> None:
    PROGRESS.emit(text)


def _short(ref: str) -> str:
    if len(ref) <= REF_SHOWN:
        return ref
    return f"{ref[: REF_SHOWN - 20]}...({len(ref)} characters)"


def target_line(run) -> str:
    options = run.options
    args = list(options.target_args)
    if options.bundled_reference:
        what = args[args.index("--reference-model") + 1] if args else "six_axis"
        if "--reference-fault" in args:
            what += f", fault {args[args.index('--reference-fault') + 1]}"
        ref = _short(options.common_ref)
        return f"target: the bundled reference arm ({what}) at {ref}"
    text = f"target: common {_short(options.common_ref)}"
    if options.middle_ref:
        text += f", middle {_short(options.middle_ref)}"
    else:
        text += ", no Middle object"
    if "--target-file" in args:
        text += f" (in {args[args.index('--target-file') + 1]})"
    elif "--rtc" in args:
        text += f" (RT component {args[args.index('--rtc') + 1]})"
    return text


def run_lines(run) -> list[str]:
    """The seed, level, profile and target of the run (at its start and end)."""
    options = run.options
    profile = options.profile.name if options.profile is not None else "full"
    words = [f"seed {options.seed}", f"level {options.level}", f"profile {profile}"]
    if options.quick:
        words.append("quick")
    if options.include:
        words.append(f"rules {','.join(options.include)}")
    if options.exclude:
        words.append(f"excluding {','.join(options.exclude)}")
    if options.timeout_scale != 1.0:
        words.append(f"timeout scale {options.timeout_scale:g}")
    return ["run: " + ", ".join(words), target_line(run)]


def run_header(run) -> None:
    for text in run_lines(run):
        line(text)


def case_started(case_id: str, rule_ids, number: int, total: int) -> None:
    activity(f"case {number} of {total}: {case_id} [{', '.join(rule_ids)}]")


def case_line(result, number: int = 0, total: int = 0) -> None:
    """Progress: the verdict this case gave each of its rules."""

    activity_done()
    out = sys.stdout
    verdict = worst(v for v, _ in result.outcomes.values())
    rules = ", ".join(
        f"{r}={v.value}" if v != verdict else r for r, (v, _) in result.outcomes.items()
    )
    count = f"{number:>{len(str(total))}}/{total}  " if number else ""
    line(
        f"{_label(verdict, out)}{count}{result.case_id}  [{rules}]  "
        f"{result.duration_s:.2f}s"
    )


def could_not_start(run) -> bool:
    """The run stopped before its first case: the target could not be opened
    or used, or motion was not confirmed (the suite said why, in one line)."""
    return run.common is None and not run.results and run.abort_reason is not None


def _by_section(run, table) -> list[tuple[str, list]]:
    """The table (in spec order, as rules.toml lists the rules) cut into its
    sections, each once, in the order they first appear."""
    sections: dict[str, list] = {}
    for result in table:
        section = run.catalogue.get(result.rule_id).section
        sections.setdefault(section, []).append(result)
    return list(sections.items())


def _note(result, catalogue) -> str:
    if result.reason:
        return result.reason
    if result.verdict == Verdict.NOT_APPLICABLE:
        for case in result.cases:
            if case.verdict == Verdict.NOT_APPLICABLE and case.message:
                return case.message.splitlines()[0]
    return catalogue.get(result.rule_id).title


def summary(run, table, summary, paths: list[Path]) -> None:
    activity_done()
    out = sys.stdout
    if could_not_start(run):
        # The reason was the one line; a CI job keeps the report directory
        # (junit.xml names every rule as an error with that reason).
        if paths:
            line(f"report: {paths[0].parent} (every rule error: the run did not start)")
        return
    line()
    line("rules:")
    for section, results in _by_section(run, table):
        line(f"  {section_title(section)}")
        shown = [r for r in results if r.reason != DESELECTED]
        for result in shown:
            note = _note(result, run.catalogue)
            line(f"    {_label(result.verdict, out)}{result.rule_id:<18} {note}")
        if len(shown) < len(results):
            left_out = len(results) - len(shown)
            rules = "rule" if left_out == 1 else "rules"
            label = _label(Verdict.SKIPPED, out)
            line(f"    {label}{left_out} {rules} deselected")
    counts = ", ".join(f"{n} {k}" for k, n in summary.counts.items() if n)
    line()
    for text in run_lines(run):
        line(text)
    line(f"verdicts: {counts}")
    if not summary.completed:
        line(f"the run did not complete: {run.abort_reason}")
    line("conformant: yes" if summary.conformant else "conformant: no")
    if summary.certifiable:
        line("certifiable: yes")
    else:
        line("certifiable: no, because")
        for reason in summary.not_certifiable_because:
            line(f"  - {reason}")
    _ladder(run, table)
    _causes(table)
    _failures(run, table)
    for path in paths:
        line(f"report: {path}")


# A rung's lacks name this many rule ids of each kind, then "+N".
LADDER_IDS_SHOWN = 3
# What a kind of lack says on the terminal, where its name alone says too little.
LACK_WORDS = {
    UNCONFIRMED_LACK: "unconfirmed (a run at --level lenient judges it)",
    BLOCKED_LACK: "blocked by a NOT_IMPLEMENTED it allows (a run with it judges)",
}


def _ladder(run, table) -> None:
    """The certification ladder (conformance/spec/ladder.py), in a few lines:
    the built-in profiles this run certifies at strict, or else each rung
    with what it lacks, those lacking least first."""
    ladder = ladder_of(run, table)
    certified = [r.profile for r in ladder.rungs if r.certifiable]
    if certified:
        text = f"ladder: certifiable at strict as {', '.join(certified)}"
        if ladder.profile not in certified:  # the certificate names its profile
            text += f" (a run with --profile {certified[0]} makes the certificate)"
        line(text)
        return
    if not any(r.lacks or r.holds for r in ladder.rungs):
        # A quick or narrowed run: every rung holds for what was judged.
        line(
            "ladder: every built-in profile holds for the rules judged; "
            "a certificate needs a full run"
        )
        return
    line("ladder: no built-in profile certifies this run; what each still lacks:")
    width = max(len(f"{r.profile} {r.level}") for r in ladder.rungs)
    for rung in ladder.by_distance():
        if rung.holds:  # at lenient: only strict certifies (spec section 5)
            what = "conformant at lenient (a level that certifies nothing)"
        elif rung.lacks:
            what = "; ".join(
                f"{LACK_WORDS.get(lack.what, lack.what)}: {_some(lack.rules)}"
                for lack in rung.lacks
            )
        else:
            what = "nothing among the rules judged; a certificate needs a full run"
        line(f"  {f'{rung.profile} {rung.level}':<{width}}  {what}")


def _some(ids) -> str:
    shown = ", ".join(ids[:LADDER_IDS_SHOWN])
    more = len(ids) - LADDER_IDS_SHOWN
    return f"{shown} +{more}" if more > 0 else shown


def _causes(table) -> None:
    """What blocked the rules left in error, each cause once, the largest
    first (conformance/report/blocked.py): the first things to fix."""
    lines = cause_lines(table)
    if lines:
        line()
    for text in lines:
        line(text)


def _failures(run, table) -> None:
    failing = [r for r in table if r.verdict in (Verdict.FAIL, Verdict.ERROR)]
    with_cases = [r for r in failing if r.cases]
    if not failing:
        return
    shown = [r for r in with_cases if not only_blocked(r)]
    line()
    line("failures (and how to rerun each):")
    if len(shown) < len(with_cases):
        n = len(with_cases) - len(shown)
        line(f"  ({n} blocked rule{'s' if n != 1 else ''}: see 'blocked' above)")
    for result in shown:
        for case in result.cases:
            if case.verdict not in (Verdict.FAIL, Verdict.ERROR):
                continue
            line(f"  {result.rule_id} in {case.case_id}:")
            for text in case.message.splitlines():
                line(f"    {text}")
        line(f"    rerun: {rerun_command(run, result.rule_id)}")
    unreached = [r.rule_id for r in failing if not r.cases]
    if unreached:
        line(f"  {len(unreached)} rules not judged ({run.abort_reason})")
    if with_cases:
        line()
        line(
            "rerun all failures: "
            + rerun_all_command(run, (r.rule_id for r in with_cases))
        )
