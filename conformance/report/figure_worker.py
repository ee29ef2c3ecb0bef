"""The figures of report.html, drawn in a process of its own while the run goes.

A figure costs a few tenths of a second of matplotlib; drawn at the end, two
dozen of them kept the reports from being written for seconds after the last
case. So the run hands each finished case that will get a picture to this
worker (``python -m conformance.report.figure_worker``), which runs at the
lowest CPU priority (:func:`~conformance.link.helper_pipe.lowest_priority`: it
takes only the time the run and the arm leave idle), imports matplotlib once,
draws and sends the SVG back. When the reports are written,
:meth:`FigureWorker.finish` hands over what it drew; report.html draws any
figure it still lacks itself (the worker fell behind, or died), so a picture
is never lost, only later.

A job is a :class:`FigureJob` frame on the worker's standard input; each
answer a frame ``(key, Plot or None, error text or None)`` on its output.
Which cases get a figure is report.html's rule
(:func:`conformance.report.html.figure_wanted`): the cases that did not pass,
then as many of the passing cases that moved the arm, in the order they ran,
as :data:`conformance.report.html.MAX_FIGURES` leaves room for.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Any

from conformance.link.helper_pipe import frame, lowest_priority, read_frames

# How long the reports wait for the figures still being drawn (s): enough for
# the last case's figure; past it report.html draws what is missing itself.
FINISH_WAIT_S = 5.0
STOP_WAIT_S = 2.0


@dataclass(frozen=True)
class FigureJob:
    """What one case's figure is drawn from."""

    case_id: str
    # The case's own records: Record objects (converted to their to_json
    # forms in the worker, off the run's thread) or those forms.
    records: list
    context: list[dict]  # the settings calls before it (speed limits in force)
    manip_info: dict | None
    unpassed: tuple[str, ...]  # the rules the case did not pass

    @property
    def key(self) -> tuple[str, tuple[str, ...]]:
        return figure_key(self.case_id, self.unpassed)


def figure_key(case_id: str, unpassed) -> tuple[str, tuple[str, ...]]:
    """A drawn figure fits a case exactly when case and unpassed rules match."""
    return case_id, tuple(sorted(unpassed))


def draw(job: FigureJob) -> Any:
    """The case's Plot (None when there is nothing to draw)."""
    # lazy: matplotlib (a second to import) only in the process that draws
    from conformance.report.plots import case_figure, series_of

    records = [r if isinstance(r, dict) else r.to_json() for r in job.records]
    series = series_of(records, job.context, job.manip_info)
    return case_figure(job.case_id, series, list(job.unpassed))


class FigureWorker:
    """The run's side: submit jobs as cases end, collect the figures at the end.

    Nothing here waits on the worker while the run goes: jobs are queued and
    written by a feeder thread, answers read by a reader thread. If the worker
    cannot start or dies, its jobs are simply not answered.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._jobs: deque[FigureJob] = deque()
        self._wake = threading.Event()
        self._closing = False
        self.drawn: dict[tuple[str, tuple[str, ...]], Any] = {}
        self.errors: list[str] = []
        # How many answers had nothing to draw (they take no figure's room).
        self.empty = 0
        self._pending = 0
        self._answered = threading.Condition(self._lock)
        self.process: subprocess.Popen | None = None
        try:
            self.process = subprocess.Popen(
                [sys.executable, "-m", "conformance.report.figure_worker"],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=subprocess.DEVNULL,
                start_new_session=True,  # Ctrl-C is the run's to handle
            )
        except OSError as exc:
            self.errors.append(f"the figure worker did not start: {exc}")
            return
        self._feeder = threading.Thread(
            target=self._feed, name="figure-feed", daemon=True
        )
        self._reader = threading.Thread(
            target=self._read, name="figure-read", daemon=True
        )
        self._feeder.start()
        self._reader.start()

    def submit(self, job: FigureJob) -> None:
        if self.process is None:
            return
        with self._lock:
            if self._closing:
                return
            self._jobs.append(job)
            self._pending += 1
        self._wake.set()

    def _feed(self) -> None:
        assert self.process is not None and self.process.stdin is not None
        stdin = self.process.stdin
        while True:
            self._wake.wait()
            with self._lock:
                job = self._jobs.popleft() if self._jobs else None
                if job is None:
                    self._wake.clear()
                    if self._closing:
                        break
                    continue
            try:
                stdin.write(frame(job))
                stdin.flush()
            except (OSError, ValueError):
                break  # the worker is gone: its jobs stay unanswered
        try:
            stdin.close()
        except OSError:
            pass

    def _read(self) -> None:
        assert self.process is not None and self.process.stdout is not None
        for key, plot, error in read_frames(self.process.stdout):
            with self._lock:
                if error is None:
                    self.drawn[key] = plot
                    self.empty += plot is None
                else:
                    self.errors.append(error)
                self._pending -= 1
                self._answered.notify_all()
        with self._lock:
            self._pending = 0  # ended: nothing more will come
            self._answered.notify_all()

    def finish(self, wait_s: float = FINISH_WAIT_S) -> dict:
        """The figures drawn, after waiting (at most ``wait_s``) for those
        still being drawn; the worker is stopped."""
        limit = time.monotonic() + wait_s
        with self._lock:
            self._closing = True
            self._wake.set()
            while self._pending > 0:
                left = limit - time.monotonic()
                if left <= 0:
                    break
                self._answered.wait(left)
            drawn = dict(self.drawn)
        self.stop()
        return drawn

    def stop(self) -> None:
        """End the worker (by its pid), whatever it is doing."""
        with self._lock:
            self._closing = True
            self._jobs.clear()
        self._wake.set()
        process = self.process
        if process is None or process.poll() is not None:
            return
        process.terminate()
        try:
            process.wait(STOP_WAIT_S)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(STOP_WAIT_S)


def main() -> int:
    """The worker: draw each job on standard input, answer on standard output."""
    lowest_priority()
    out = os.fdopen(sys.stdout.fileno(), "wb", closefd=False)
    for job in read_frames(sys.stdin.buffer):
        try:
            answer = (job.key, draw(job), None)
        except Exception as exc:  # noqa: BLE001 - one case's figure, not the run
            answer = (job.key, None, f"{job.case_id}: {type(exc).__name__}: {exc}")
        out.write(frame(answer))
        out.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
