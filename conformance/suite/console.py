"""What the suite says to, and asks of, the person running it.

One line at a time, flushed at once (a run's output interleaves with the
arm's and pytest's); a question is answered on standard input, and no answer
(end of input) counts as no.

Whoever draws on the terminal between these lines (the report layer's
progress line, :mod:`conformance.report.terminal`) registers with
:func:`on_output` to be told before each line, and reads :data:`waiting` to
keep quiet while a question waits for its answer.
"""

from __future__ import annotations

import os
import sys
import threading
from collections.abc import Callable

# Set while a question waits for the person's answer on standard input.
waiting = threading.Event()
_before_output: list[Callable[[], None]] = []


def on_output(callback: Callable[[], None]) -> None:
    """Call ``callback`` before each line this module prints (once per callback)."""
    if callback not in _before_output:
        _before_output.append(callback)


def line(text: str, err: bool = False) -> None:
    for callback in _before_output:
        callback()
    stream = sys.stderr if err else sys.stdout
    try:
        print(text, file=stream, flush=True)
    except BrokenPipeError:
        _reader_gone(stream)


def _reader_gone(stream) -> None:
    """The reader of ``stream`` went away (``jara-conform list | head``): what
    is left to say goes nowhere, and the command goes on (a run still writes
    its reports), never a traceback."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, stream.fileno())
    finally:
        os.close(devnull)


def answer(prompt: str) -> str:
    """Print ``prompt`` and read one line from the person at the arm ("" at
    end of input)."""
    waiting.set()
    try:
        line(prompt)
        return input()
    except EOFError:
        return ""
    finally:
        waiting.clear()


def ask(prompt: str) -> bool:
    """Ask the person at the arm; False when they answer no or cannot answer."""
    waiting.set()  # before the prompt: nothing is drawn under it
    try:
        line(prompt)
        answer_ = input()
    except EOFError:
        return False
    finally:
        waiting.clear()
    return answer_.strip().lower() not in ("no", "n")
