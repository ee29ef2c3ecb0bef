"""What the suite says to, and asks of, the person running it.

One line at a time, flushed at once (a run's output interleaves with the
arm's and pytest's); a question is answered on standard input, and no answer
(end of input) counts as no.
"""

from __future__ import annotations

import sys


def line(text: str, err: bool = False) -> None:
    stream = sys.stderr if err else sys.stdout
    print(text, file=stream, flush=True)


def ask(prompt: str) -> bool:
    """Ask the person at the arm; False when they answer no or cannot answer."""
    print(prompt, flush=True)
    try:
        answer = input()
    except EOFError:
        return False
    return answer.strip().lower() not in ("no", "n")
