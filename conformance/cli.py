"""The ``jara-conform`` command: parse the command line, then hand over.

``serve`` runs the reference arm as a program of its own (``python -m
reference_impl``): the suite never imports the reference arm, and the pid a
caller started is the pid of the arm itself, so it can be stopped by it.
"""

from __future__ import annotations

import os
import sys

USAGE = """usage: jara-conform COMMAND [ARGS...]

commands:
  serve     serve the reference arm (jara-conform serve --help)
"""


def main(argv: list[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help"):
        print(USAGE, end="")
        return 0 if args else 2
    command, rest = args[0], args[1:]
    if command == "serve":
        os.execv(sys.executable, [sys.executable, "-m", "reference_impl", *rest])
    print(
        f"jara-conform: unknown command {command!r}\n\n{USAGE}", file=sys.stderr, end=""
    )
    return 2


if __name__ == "__main__":
    sys.exit(main())
