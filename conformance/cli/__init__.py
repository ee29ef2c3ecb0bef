"""The face: the ``jara-conform`` command parses its command line, then hands
over to the layers below (each command loads only its own modules).

Owns the parser and dispatch (this module), the commands that compose several
layers (:mod:`.run`: run and list, :mod:`.discover`, :mod:`.compare`,
:mod:`.fleet`) and the pytest entry point (:mod:`.pytest_plugin`). May import
every layer of ``conformance``, never ``reference_impl``.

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
    target.add_argument(
        "--rtc",
        metavar="PATH",
        help="an RT component's naming path (host.host_cxt/NAME.rtc, or "
        "rtshell's /HOST:PORT/host.host_cxt/NAME.rtc without --naming)",
    )
    target.add_argument(
        "--port",
        metavar="NAME",
        help="with --rtc: the JARA port to test, for a component with several "
        "(its Common/Middle partner is matched by name)",
    )
    target.add_argument(
        "--activate",
        action="store_true",
        help="with --rtc: activate an inactive component, deactivate it after",
    )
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
        "--reference-fault",
        default=None,
        metavar="NAME",
        help="serve the bundled reference as this faulty or benign variant "
        "(jara-conform serve --list-faults)",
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
    run.add_argument(
        "--urdf",
        metavar="FILE",
        help="the arm's own URDF: Cartesian feedback checked against its "
        "forward kinematics",
    )

    run.add_argument(
        "--expect",
        metavar="FILE",
        help="known deviations (TOML: rule id -> verdict, reason): expected "
        "failures do not fail the run, unexpected passes do",
    )
    run.add_argument(
        "--package",
        action="store_true",
        help="also write a certification package (.tar.gz with a manifest)",
    )
    # -- safety on a real arm (link/envelope.py, suite/dry_run.py)
    safety = run.add_argument_group("safety on a real arm")
    safety.add_argument(
        "--dry-run",
        action="store_true",
        help="list the motions the cases would command and the envelope, "
        "without connecting to or moving anything",
    )
    safety.add_argument(
        "--yes",
        action="store_true",
        help="do not ask before the first motion of an arm that is not the "
        "bundled reference (needed when stdin is not a terminal)",
    )
    safety.add_argument(
        "--allow-invalid-motions",
        action="store_true",
        help="also run the cases that send invalid motion arguments (NaN, out "
        "of range) or switch the servo off while moving, against an arm that "
        "is not the bundled reference",
    )

    discover = sub.add_parser(
        "discover",
        help="list the RT components of a naming service that provide JARA_ARM",
    )
    discover.add_argument(
        "--naming", metavar="HOST:PORT", required=True, help="the naming service"
    )
    discover.add_argument(
        "--timeout-scale",
        type=float,
        default=1.0,
        metavar="X",
        help="scale the call deadline (slow links)",
    )

    lst = sub.add_parser("list", help="list the cases and the rules each checks")
    _add_selection(lst)

    rebuild = sub.add_parser(
        "report", help="rebuild report.html and junit.xml from a run's files"
    )
    rebuild.add_argument(
        "source", metavar="DIR_OR_TRACE", help="a report directory or a trace.mcap"
    )
    rebuild.add_argument(
        "--out", metavar="DIR", help="where to write them (default: beside the input)"
    )
    compare = sub.add_parser(
        "compare", help="the rules whose verdict changed from run A to run B"
    )
    compare.add_argument("a", metavar="A", help="report directory or report.json")
    compare.add_argument("b", metavar="B", help="report directory or report.json")
    # -- fleet runs (conformance/fleet/)
    fleet = sub.add_parser(
        "fleet",
        help="run the suite against every target of a FLEET.toml on "
        "pytest-xdist workers",
    )
    fleet.add_argument("fleet_file", metavar="FLEET.toml", help="the fleet's targets")
    fleet.add_argument(
        "-n",
        dest="numprocesses",
        type=int,
        default=None,
        metavar="N",
        help="local worker processes (default: one per target, at most one per "
        "CPU; 0: run the targets one by one in this process)",
    )
    fleet.add_argument(
        "--tx",
        action="append",
        default=[],
        metavar="SPEC",
        help="an execnet gateway to run workers on, e.g. "
        "ssh=user@host//python=/opt/jara/bin/python (repeatable; the suite "
        "must be installed there; docs/fleet.md)",
    )
    fleet.add_argument(
        "--report-dir", metavar="DIR", help="default reports/fleet-<UTC time>/"
    )
    verify = sub.add_parser(
        "verify-package", help="check a certification package and say what changed"
    )
    verify.add_argument("file", metavar="FILE", help="the package (.tar.gz)")

    # -- the protocol verifier (traffic/proxy.py, traffic/judge_process.py, verifier/)
    proxy = sub.add_parser(
        "proxy",
        help="stand between an application and an arm: forward, record, judge",
        description="Serves both interfaces (prints and writes 'common:' and "
        "'middle:' lines like serve), forwards every call to the arm unchanged, "
        "records it to trace.mcap and judges every reply by the rules traffic "
        "can show; each violation is printed as it happens. SIGINT/SIGTERM "
        "write report.json and report.html. Exit 0: no violation, 1: some, "
        "2: could not start, or the judge process was lost (calls are still "
        "forwarded; the report says what was judged).",
    )
    proxy.add_argument("--common", metavar="REF", required=True, help="the arm's")
    proxy.add_argument("--middle", metavar="REF", help="the arm's Middle object")
    proxy.add_argument(
        "--out", metavar="FILE", help="also write the two lines here, atomically"
    )
    proxy.add_argument(
        "--report-dir", metavar="DIR", help="default reports/<UTC time>-proxy/"
    )
    proxy.add_argument(
        "--host", default="127.0.0.1", help="address to listen on (%(default)s)"
    )
    proxy.add_argument("--port", type=int, default=0, help="TCP port (default: free)")
    proxy.add_argument("--level", choices=("strict", "lenient"), default="strict")
    proxy.add_argument(
        "--profile", metavar="NAME|FILE", help="for the feedback noise (COMMON.FB.2)"
    )
    proxy.add_argument(
        "--timeout-scale",
        type=float,
        default=1.0,
        metavar="X",
        help="scale the time a state bit is given to follow a command",
    )
    verify_trace = sub.add_parser(
        "verify",
        help="judge a recorded trace (suite or proxy) as the proxy would",
    )
    verify_trace.add_argument("trace", metavar="TRACE.mcap")
    verify_trace.add_argument(
        "--report-dir", metavar="DIR", help="default reports/<UTC time>-verify/"
    )
    verify_trace.add_argument(
        "--level",
        choices=("strict", "lenient"),
        default=None,
        help="default: the level of the traced run",
    )
    verify_trace.add_argument(
        "--timeout-scale",
        type=float,
        default=None,
        metavar="X",
        help="default: the scale of the traced run",
    )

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
        # lazy: each command loads only its own modules
        from conformance.cli.run import run_suite

        return run_suite(args)
    if args.command == "discover":
        # lazy: each command loads only its own modules
        from conformance.cli.discover import discover_command

        return discover_command(args.naming, args.timeout_scale)
    if args.command == "list":
        # lazy: each command loads only its own modules
        from conformance.cli.run import list_cases

        return list_cases(args)
    if args.command == "report":
        # lazy: each command loads only its own modules
        from conformance.report.rebuild import rebuild_command

        return rebuild_command(args.source, args.out)
    if args.command == "compare":
        # lazy: each command loads only its own modules
        from conformance.cli.compare import compare_command

        return compare_command(args.a, args.b)
    if args.command == "fleet":
        # lazy: each command loads only its own modules
        from conformance.cli.fleet import fleet_command

        return fleet_command(args)
    if args.command == "proxy":
        # lazy: each command loads only its own modules
        from conformance.traffic.proxy import proxy_command

        return proxy_command(args)
    if args.command == "verify":
        # lazy: each command loads only its own modules
        from conformance.traffic.recorded import verify_command as verify_trace_command

        return verify_trace_command(args)
    if args.command == "verify-package":
        # lazy: each command loads only its own modules
        from conformance.report.package import verify_command

        return verify_command(args.file)
    parser.error(f"unknown command {args.command!r}")
    return EXIT_USAGE
