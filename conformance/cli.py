"""The ``jara-conform`` command: parse the command line, then hand over.

``serve`` runs the reference arm as a program of its own (``python -m
reference_impl``): the suite never imports the reference arm, and the pid a
caller started is the pid of the arm itself, so it can be stopped by it.
"""

from __future__ import annotations

import argparse
import os
import sys

from conformance import __version__

DESCRIPTION = (
    "Conformance suite for the JARA Manipulator Common Interface "
    "(JARA_ARM::ManipulatorCommonInterface_Common / _Middle)."
)
EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one clear line, exit 2, never a traceback
        self.exit(EXIT_USAGE, f"{self.prog}: {message}\n")


def _add_selection(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--rules", default="", metavar="GLOB,...", help="only these rules (id globs)"
    )
    p.add_argument(
        "--exclude-rules", default="", metavar="GLOB,...", help="leave these rules out"
    )
    p.add_argument(
        "--profile",
        default=None,
        metavar="NAME|FILE",
        help="full (default), no-gripper, joint-only, servo-level, or a TOML file",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="jara-conform", description=DESCRIPTION)
    parser.add_argument("--version", action="version", version=__version__)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    run = sub.add_parser("run", help="run the suite against an arm")
    target = run.add_argument_group(
        "target (none: the bundled reference arm on a free loopback port)"
    )
    target.add_argument(
        "--common", metavar="REF", help="IOR:, corbaloc:, corbaname:, file:PATH"
    )
    target.add_argument("--middle", metavar="REF", help="the Middle object (optional)")
    target.add_argument(
        "--target-file", metavar="FILE", help="the two-line file `serve --out` writes"
    )
    target.add_argument("--naming", metavar="HOST:PORT", help="a naming service")
    target.add_argument("--rtc", metavar="PATH", help="an RT component's naming path")
    run.add_argument("--level", choices=("strict", "lenient"), default="strict")
    _add_selection(run)
    run.add_argument("--report-dir", metavar="DIR", help="default reports/<UTC time>/")
    run.add_argument("--seed", type=int, help="repeat the generated cases exactly")
    run.add_argument(
        "--quick", action="store_true", help="fewer examples (not certifiable)"
    )
    run.add_argument(
        "--reference-model",
        default="six_axis",
        metavar="NAME",
        help="model of the bundled reference arm (no target given)",
    )
    run.add_argument(
        "--timeout-scale",
        type=float,
        default=1.0,
        metavar="X",
        help="scale every deadline and time tolerance (slow links, slow arms)",
    )
    run.add_argument(
        "--operator",
        action="store_true",
        help="a person is at the arm and will act when asked (e.g. an e-stop)",
    )

    lst = sub.add_parser("list", help="list the cases and the rules each checks")
    _add_selection(lst)

    sub.add_parser(
        "serve",
        help="serve the reference arm (jara-conform serve --help)",
        add_help=False,
    )
    return parser


def main(argv: list[str] | None = None) -> int:
    args_list = list(sys.argv[1:] if argv is None else argv)
    if args_list and args_list[0] == "serve":
        os.execv(
            sys.executable, [sys.executable, "-m", "reference_impl", *args_list[1:]]
        )
    parser = build_parser()
    args = parser.parse_args(args_list)
    if args.command is None:
        parser.print_help()
        return EXIT_USAGE
    if args.command == "run":
        from conformance.run import run_suite

        return run_suite(args)
    if args.command == "list":
        from conformance.run import list_cases

        return list_cases(args)
    parser.error(f"unknown command {args.command!r}")
    return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
