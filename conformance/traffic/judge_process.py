"""The proxy's judge: a process of its own that records and judges calls.

``jara-conform proxy`` forwards calls; everything else it does happens here,
in a child process (``python -m conformance.traffic.judge_process``), so that recording
and judging never hold the forwarding process's interpreter lock while a
call is on its way. The proxy writes *frames* to this process's standard
input, a length (4 bytes, little-endian) then a pickle:

1. the start, a dict: the report folder, level, timeout scale, feedback
   noise, the arm's ManipInfo and target, the start time;
2. one tuple per forwarded call, the fields of :class:`Captured` in order,
   in the order the calls ended (which a trace reproduces, see
   :func:`conformance.verifier.ordered_calls`);
3. the end, a dict: whether every call in flight came back.

For each call it builds the record the suite's client would have made,
writes it to ``trace.mcap``, feeds it to the
:class:`~conformance.verifier.Verifier` and prints each violation and client
finding. At the end of its input (the end frame, or the proxy gone) it writes
report.json and report.html, prints the summary and exits with the verifier's
status: 0 no violation, 1 some, 2 it could not start or the feed broke.

It ignores SIGINT and SIGTERM: a terminal's Ctrl-C or a service manager's
stop reaches the whole process group, and the proxy, which ends this process
by closing its input, must still get the report written.
"""

from __future__ import annotations

import functools
import os
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

import jara_idl

from conformance import __version__
from conformance.link.helper_pipe import lowest_priority, read_frames
from conformance.link.records import CallRecord, safe_text, to_jsonable
from conformance.spec.vocabulary import ReplyClass, classify_code

READY_LINE = b"ready\n"
UNRECORDED = "unrecorded"  # the tag of a call the proxy could not capture
EXIT_BROKEN = 2


@dataclass
class Captured:
    """A forwarded call as the proxy saw it: its CORBA values, not yet a record.

    ``error`` is None for a reply, else the reply class value and description
    of the exception the arm raised (exceptions are described in the proxy,
    as omniORB's system exceptions do not pickle).
    """

    seq: int
    interface: str
    op: str
    args: tuple
    result: Any
    error: tuple[str, str] | None
    t_start: float
    t_end: float
    wall_start: float
    in_flight: tuple[str, ...]


@functools.cache
def _n_outs(interface: str, op: str) -> int:
    """How many out-parameters ``op`` has (from the stubs' descriptor)."""
    jara_arm, _ = jara_idl.load()
    cls = getattr(jara_arm, f"ManipulatorCommonInterface_{interface.capitalize()}")
    return len(getattr(cls, f"_d_{op}")[1]) - 1


def record_of(call: Captured) -> CallRecord:
    """The call record of a forwarded call (what the suite's client records)."""
    code: int | None = None
    comment: str | None = None
    outs: list = []
    exception = None
    if call.error is not None:
        reply_class = ReplyClass(call.error[0])
        exception = call.error[1]
    else:
        n_outs = _n_outs(call.interface, call.op)
        result = call.result
        ret = result[0] if n_outs and isinstance(result, tuple) else result
        if n_outs and isinstance(result, tuple):
            outs = list(result[1:])
        if isinstance(getattr(ret, "id", None), int) and isinstance(
            getattr(ret, "comment", None), str
        ):
            code, comment = ret.id, safe_text(ret.comment)
            reply_class = classify_code(code)
        else:
            reply_class = ReplyClass.INVALID
            exception = safe_text(f"the reply is not a RETURN_ID: {result!r}"[:500])
            outs = []
    return CallRecord(
        seq=call.seq,
        interface=call.interface,
        op=call.op,
        args=to_jsonable(list(call.args)),
        code=code,
        comment=comment,
        outs=to_jsonable(outs),
        reply_class=reply_class,
        exception=exception,
        t_start=call.t_start,
        t_end=call.t_end,
        wall_start=call.wall_start,
        case_id=None,
    )


def print_line(text: str, err: bool = False) -> None:
    """Print a line of the proxy (or its judge) to stdout, or stderr."""
    stream = sys.stderr if err else sys.stdout
    try:
        print(text, file=stream, flush=True)
    except BrokenPipeError:
        pass  # nobody reads: calls are still forwarded, verdicts still reported


class Judge:
    """Record, write and judge each call, in order; then the reports."""

    def __init__(self, start: dict, say: Any = print_line) -> None:
        # proxy.py imports this module for its frames: the forwarding process
        # never loads the trace writer, the verifier or the verifier's reports.
        from conformance.report.mcap_trace import TraceWriter  # lazy: as said
        from conformance.report.verifier_report import FindingPrinter  # lazy: as said
        from conformance.verifier import Verifier  # lazy: as said

        self.start = start
        self.say = say
        self.t0 = time.monotonic()
        self.report_dir = Path(start["report_dir"])
        self.verifier = Verifier(
            start["manip_info"],
            start["level"],
            start["timeout_scale"],
            start["feedback_noise"],
        )
        self.report_dir.mkdir(parents=True, exist_ok=True)
        target = start["target"]
        self.trace = TraceWriter(
            self.report_dir / "trace.mcap",
            {
                "kind": "proxy",
                "suite_version": __version__,
                "started": start["started"],
                "common": target["common"],
                "middle": target["middle"] or "",
                "level": start["level"],
                "timeout_scale": start["timeout_scale"],
                "feedback_noise": start["feedback_noise"],
            },
        )
        self.trace.add_metadata("jara.target", {"manip_info": start["manip_info"]})
        self.op_counts: dict[str, int] = {}
        self.show = FindingPrinter(say)

    def one(self, fields: tuple) -> None:
        """Judge one call (the fields of a :class:`Captured`); a call that
        cannot be judged is said, not fatal."""
        try:
            self._one(Captured(*fields))
        except Exception as exc:  # noqa: BLE001 - one bad call, not the judge
            seq = fields[0] if fields else None
            op = fields[2] if len(fields) > 2 else None
            self.say(
                f"jara-conform proxy: call #{seq} {op} could not be "
                f"judged: {type(exc).__name__}: {exc}",
                err=True,
            )

    def _one(self, call: Captured) -> None:
        record = record_of(call)
        self.trace(record)
        self.op_counts[record.op] = self.op_counts.get(record.op, 0) + 1
        for finding in self.verifier.feed(record.to_json(), call.in_flight):
            self.show(finding)

    def records(self) -> list[dict]:
        """What the HTML report needs of the calls: one entry per call."""
        out: list[dict] = []
        for op, count in self.op_counts.items():
            out.extend([{"type": "call", "op": op, "case_id": None}] * count)
        return out

    def finish(self, completed: bool, abort_reason: str | None) -> int:
        """Write the trace's end and the reports, print the summary; the status."""
        # lazy: as in __init__ (the forwarding process never loads them)
        from conformance.report.verifier_report import (
            exit_status,
            publish_verdicts,
            verifier_report,
        )

        report = verifier_report(
            self.verifier,
            target=self.start["target"],
            started=self.start["started"],
            duration_s=time.monotonic() - self.t0,
            completed=completed,
            source={"source": "proxy", "trace": str(self.report_dir / "trace.mcap")},
            abort_reason=abort_reason,
        )
        self.trace.close(report)
        publish_verdicts(report, self.records(), self.report_dir, self.say)
        return exit_status(report)


def serve_feed(stream: BinaryIO, ready: BinaryIO | None, say: Any = print_line) -> int:
    """Judge the feed on ``stream`` to its end; the exit status."""
    frames = read_frames(stream)
    start = next(frames, None)
    if not isinstance(start, dict):
        say("jara-conform proxy: the judge got no start from the proxy", err=True)
        return EXIT_BROKEN
    try:
        judge = Judge(start, say)
    except OSError as exc:
        message = f"cannot write {start.get('report_dir')}: {exc}"
        if ready is not None:
            ready.write(f"error: {message}\n".encode())
            ready.flush()
        return EXIT_BROKEN
    if ready is not None:
        ready.write(READY_LINE)
        ready.flush()
        ready.close()
    end: dict | None = None
    for value in frames:
        if isinstance(value, tuple) and value and value[0] == UNRECORDED:
            say(
                f"jara-conform proxy: call #{value[1]} {value[2]} could not be "
                f"recorded: {value[3]}",
                err=True,
            )
        elif isinstance(value, tuple):
            judge.one(value)
        elif isinstance(value, dict):
            end = value
            break
    if end is None:
        return judge.finish(False, "the proxy ended without stopping (killed?)")
    return judge.finish(bool(end.get("completed")), end.get("abort_reason"))


def main() -> int:
    """``python -m conformance.traffic.judge_process READY_FD``: the proxy's child."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    lowest_priority()
    jara_idl.load()  # the stubs' classes, before any call is unpickled
    ready = os.fdopen(int(sys.argv[1]), "wb") if len(sys.argv) > 1 else None
    try:
        status = serve_feed(sys.stdin.buffer, ready)
    except Exception as exc:  # noqa: BLE001 - one line; the proxy reports from the trace
        print_line(
            f"jara-conform proxy: the judge failed: {type(exc).__name__}: {exc}", True
        )
        status = EXIT_BROKEN
    sys.stdout.flush()
    sys.stderr.flush()
    return status


if __name__ == "__main__":
    sys.exit(main())
