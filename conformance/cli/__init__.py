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
import gc
import math
import os
import sys
import textwrap

from conformance import __version__

DESCRIPTION = (
    "Conformance suite for the JARA Manipulator Common Interface "
    "(JARA_ARM::ManipulatorCommonInterface_Common / _Middle)."
)
EXIT_USAGE = 2

# What a reference may be (the target options' help and their empty-value line).
REF_FORMS = "IOR:…, corbaloc:…, corbaname:… or file:PATH"
# The ranges of the numeric options, said in their help and in their errors.
TIMEOUT_SCALE_RANGE = (0.1, 100.0)
SEED_RANGE = (0, 2**32 - 1)
WORKERS_RANGE = (0, 256)
TCP_PORT_RANGE = (0, 65535)
_BUNDLED_HINT = "; give no target option at all to test the bundled reference arm"


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one clear line, exit 2, never a traceback
        self.exit(EXIT_USAGE, f"{self.prog}: {message}\n")


# -- option types: bad values are refused while parsing, before anything starts


def _text(what: str, hint: str = ""):
    """A value that may not be empty (nor only blanks): an unset variable in a
    CI job (``--common "$ARM_IOR"``) must never fall back to another target."""

    def parse(value: str) -> str:
        if not value.strip():
            raise argparse.ArgumentTypeError(
                f"the value is empty (an unset variable?): give {what}{hint}"
            )
        return value

    return parse


def _globs(value: str) -> str:
    """Rule id globs, comma-separated; at least one."""
    if not any(glob.strip() for glob in value.split(",")):
        raise argparse.ArgumentTypeError(
            "the value is empty (an unset variable?): give rule id globs, "
            "e.g. 'MID.FLOW.*,COMMON.SERVO.1'"
        )
    return value


def _number(low: float, high: float, *, integer: bool = False):
    """A finite number from ``low`` to ``high`` (an integer when ``integer``)."""
    kind = "a whole number" if integer else "a number"
    shown = f"{kind} from {_range((low, high))}"

    def parse(value: str) -> float | int:
        try:
            number: float | int = int(value, 10) if integer else float(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{value!r} is not {shown}") from None
        if not (math.isfinite(number) and low <= number <= high):
            raise argparse.ArgumentTypeError(f"{value!r} is not {shown}")
        return number

    return parse


def _shown_number(x: float) -> str:
    return str(int(x)) if float(x).is_integer() else f"{x:g}"


def _range(bounds: tuple[float, float]) -> str:
    return f"{_shown_number(bounds[0])} to {_shown_number(bounds[1])}"


_timeout_scale = _number(*TIMEOUT_SCALE_RANGE)


# -- each command's description, exit status and examples (its --help)


def _epilog(exits: tuple[tuple[int, str], ...], examples: tuple[str, ...]) -> str:
    lines = ["exit status:"]
    for code, meaning in exits:
        lines += textwrap.wrap(
            meaning, width=79, initial_indent=f"  {code}  ", subsequent_indent="     "
        )
    lines += ["", "examples:"]
    lines += [f"  {example}" for example in examples]
    return "\n".join(lines)


_USAGE_EXIT = "bad input (one line says what is wrong)"


def _command(
    sub,
    name: str,
    help: str,
    description: str,
    exits: tuple[tuple[int, str], ...],
    examples: tuple[str, ...],
) -> argparse.ArgumentParser:
    return sub.add_parser(
        name,
        help=help,
        description=textwrap.fill(description, width=79),
        epilog=_epilog(exits, examples),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )


def _add_selection(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--rules",
        type=_globs,
        default=None,
        metavar="GLOB,...",
        help="only these rules (id globs, e.g. 'MID.FLOW.*'; default: every rule)",
    )
    p.add_argument(
        "--exclude-rules",
        type=_globs,
        default=None,
        metavar="GLOB,...",
        help="leave these rules out (id globs); a selection must leave a rule",
    )
    p.add_argument(
        "--profile",
        type=_text("a profile name or a TOML file"),
        default=None,
        metavar="NAME|FILE",
        help="full (default), no-gripper, joint-only, servo-level, or a TOML file",
    )


def _add_level(p: argparse.ArgumentParser, default: str | None, help: str) -> None:
    p.add_argument("--level", choices=("strict", "lenient"), default=default, help=help)


def _add_run(sub) -> None:
    run = _command(
        sub,
        "run",
        help="run the suite against an arm",
        description="Run every case of the suite (or the rules selected) against "
        "an arm through CORBA, print a table of every rule of the spec with its "
        "verdict, and write report.json, junit.xml, report.html and trace.mcap "
        "into the report directory. Without any target option it starts the "
        "bundled reference arm on a free loopback port, tests it and stops it, "
        "and says so in the terminal and in the reports. Before the first motion "
        "of an arm that is not the bundled reference it asks for confirmation "
        "(--yes gives it up front).",
        exits=(
            (0, "the run completed and the arm is conformant"),
            (
                1,
                "the run completed and the arm is not conformant (a rule failed "
                "or could not be judged)",
            ),
            (
                2,
                "the run could not be made: " + _USAGE_EXIT + ", target "
                "unreachable, aborted; the report of what it did is still written",
            ),
        ),  # fmt: skip
        examples=(
            "jara-conform run                            # the bundled reference arm",
            "jara-conform run --target-file target.txt --yes",
            "jara-conform run --common file:common.ior --middle file:middle.ior --yes",
        ),
    )
    target = run.add_argument_group(
        "target (none at all: the bundled reference arm on a free loopback port)"
    )
    target.add_argument(
        "--common",
        type=_text(f"the Common object's reference ({REF_FORMS})", _BUNDLED_HINT),
        metavar="REF",
        help=f"the arm's Common object: {REF_FORMS}",
    )
    target.add_argument(
        "--middle",
        type=_text(f"the Middle object's reference ({REF_FORMS})"),
        metavar="REF",
        help="the arm's Middle object (optional: without it only the Common "
        "interface is tested)",
    )
    target.add_argument(
        "--target-file",
        type=_text("a file of 'common: REF' / 'middle: REF' lines", _BUNDLED_HINT),
        metavar="FILE",
        help="the two-line file `serve --out` writes ('common: REF', 'middle: REF')",
    )
    target.add_argument(
        "--naming",
        type=_text("the naming service as HOST:PORT", _BUNDLED_HINT),
        metavar="HOST:PORT",
        help="a naming service (with --rtc)",
    )
    target.add_argument(
        "--rtc",
        type=_text("an RT component's naming path", _BUNDLED_HINT),
        metavar="PATH",
        help="an RT component's naming path (host.host_cxt/NAME.rtc, or "
        "rtshell's /HOST:PORT/host.host_cxt/NAME.rtc without --naming)",
    )
    target.add_argument(
        "--port",
        type=_text("the name of a JARA port of the component"),
        metavar="NAME",
        help="with --rtc: the JARA port to test, for a component with several "
        "(its Common/Middle partner is matched by name)",
    )
    target.add_argument(
        "--activate",
        action="store_true",
        help="with --rtc: activate an inactive component, deactivate it after",
    )
    _add_level(
        run,
        "strict",
        "the level judged at: strict (default; the certification level) or "
        "lenient (also passes what a rule's lenient entries allow, as warning)",
    )
    _add_selection(run)
    run.add_argument(
        "--report-dir",
        type=_text("a directory for the reports"),
        metavar="DIR",
        help="where the reports go (default reports/<UTC time>/); created, and "
        "checked writable before anything starts",
    )
    run.add_argument(
        "--seed",
        type=_number(*SEED_RANGE, integer=True),
        metavar="N",
        help=f"repeat the generated cases exactly ({_range(SEED_RANGE)}; "
        "default: chosen and reported)",
    )
    run.add_argument(
        "--quick", action="store_true", help="fewer examples (not certifiable)"
    )
    run.add_argument(
        "--reference-model",
        type=_text("a model name (jara-conform serve --list-models)"),
        default="six_axis",
        metavar="NAME",
        help="model of the bundled reference arm, when no target is given "
        "(default %(default)s; jara-conform serve --list-models)",
    )
    run.add_argument(
        "--reference-fault",
        type=_text("a variant name (jara-conform serve --list-faults)"),
        default=None,
        metavar="NAME",
        help="serve the bundled reference as this faulty or benign variant "
        "(jara-conform serve --list-faults)",
    )
    run.add_argument(
        "--timeout-scale",
        type=_timeout_scale,
        default=1.0,
        metavar="X",
        help="scale every deadline and time tolerance (slow links, slow arms; "
        f"{_range(TIMEOUT_SCALE_RANGE)}, default %(default)s)",
    )
    run.add_argument(
        "--operator",
        action="store_true",
        help="a person is at the arm and will act when asked (e.g. an e-stop)",
    )
    run.add_argument(
        "--urdf",
        type=_text("the arm's URDF file"),
        metavar="FILE",
        help="the arm's own URDF: Cartesian feedback checked against its "
        "forward kinematics, and the suite's joint steps kept inside the arm's "
        "Cartesian soft-limit box",
    )
    run.add_argument(
        "--expect",
        type=_text("a TOML file of known deviations"),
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


def _add_discover(sub) -> None:
    discover = _command(
        sub,
        "discover",
        help="list the RT components of a naming service that provide JARA_ARM",
        description="List every RT component bound in a naming service that "
        "provides a JARA_ARM interface, with its ports and the `run --rtc` path "
        "that tests it.",
        exits=(
            (0, "some component provides JARA_ARM (each is listed)"),
            (1, "no component there provides JARA_ARM"),
            (2, "the naming service cannot be read, or " + _USAGE_EXIT),
        ),
        examples=(
            "jara-conform discover --naming arm-host:2809",
            "jara-conform discover --naming 127.0.0.1:2809 --timeout-scale 3",
        ),
    )
    discover.add_argument(
        "--naming",
        type=_text("the naming service as HOST:PORT"),
        metavar="HOST:PORT",
        required=True,
        help="the naming service",
    )
    discover.add_argument(
        "--timeout-scale",
        type=_timeout_scale,
        default=1.0,
        metavar="X",
        help=f"scale the call deadline (slow links; {_range(TIMEOUT_SCALE_RANGE)}, "
        "default %(default)s)",
    )


def _add_list(sub) -> None:
    lst = _command(
        sub,
        "list",
        help="list the cases and the rules each checks",
        description="Print one line per case of the suite: its id, then the ids "
        "of the rules it checks. Connects to nothing.",
        exits=((0, "the cases were listed"), (2, _USAGE_EXIT)),
        examples=(
            "jara-conform list",
            "jara-conform list --rules 'COMMON.SERVO.*'",
        ),
    )
    _add_selection(lst)


def _add_report(sub) -> None:
    rebuild = _command(
        sub,
        "report",
        help="rebuild report.html and junit.xml from a run's files",
        description="Rebuild report.html and junit.xml from a run's report "
        "directory (its report.json, with the plots from its trace.mcap) or from "
        "a trace.mcap alone.",
        exits=(
            (0, "the reports were written (each is named)"),
            (2, "the input cannot be read or the output written, or " + _USAGE_EXIT),
        ),  # fmt: skip
        examples=(
            "jara-conform report reports/20260101T120000Z",
            "jara-conform report run/trace.mcap --out rebuilt/",
        ),
    )
    rebuild.add_argument(
        "source",
        type=_text("a report directory or a trace.mcap"),
        metavar="DIR_OR_TRACE",
        help="a report directory or a trace.mcap",
    )
    rebuild.add_argument(
        "--out",
        type=_text("a directory"),
        metavar="DIR",
        help="where to write them (default: beside the input)",
    )


def _add_compare(sub) -> None:
    compare = _command(
        sub,
        "compare",
        help="the rules whose verdict changed from run A to run B",
        description="Compare two run reports (or two fleet reports) and print "
        "every rule whose verdict changed from A to B, and whether B is worse.",
        exits=(
            (0, "B is not worse than A"),
            (1, "B is worse than A (a rule got worse, or the run did)"),
            (2, "a report cannot be read, or " + _USAGE_EXIT),
        ),
        examples=(
            "jara-conform compare reports/before reports/after",
            "jara-conform compare fleet-a/fleet.json fleet-b/fleet.json",
        ),
    )
    for name in ("a", "b"):
        compare.add_argument(
            name,
            type=_text("a report directory or report.json"),
            metavar=name.upper(),
            help=f"run {name.upper()}: a report directory or report.json "
            "(or a fleet's)",
        )


def _add_fleet(sub) -> None:
    fleet = _command(
        sub,
        "fleet",
        help="run the suite against every target of a FLEET.toml on "
        "pytest-xdist workers",
        description="Run one `jara-conform run` per target of a fleet file "
        "(bundled reference models, or arms by address) on pytest-xdist workers, "
        "one arm never on two workers at once, and write the targets × rules "
        "matrix (fleet.html, fleet.json, a combined junit.xml). docs/fleet.md "
        "gives the format.",
        exits=(
            (0, "every target is conformant"),
            (1, "some target is not conformant"),
            (2, "some target's run could not be made, or " + _USAGE_EXIT),
        ),
        examples=(
            "jara-conform fleet FLEET.toml -n 2",
            "jara-conform fleet FLEET.toml "
            "--tx ssh=ci@rig1//python=/opt/jara/bin/python",
        ),
    )
    fleet.add_argument(
        "fleet_file",
        type=_text("a fleet file (TOML)"),
        metavar="FLEET.toml",
        help="the fleet's targets",
    )
    fleet.add_argument(
        "-n",
        dest="numprocesses",
        type=_number(*WORKERS_RANGE, integer=True),
        default=None,
        metavar="N",
        help="local worker processes (default: one per target, at most one per "
        f"CPU; 0: run the targets one by one in this process; {_range(WORKERS_RANGE)})",
    )
    fleet.add_argument(
        "--tx",
        action="append",
        type=_text("an execnet gateway spec"),
        default=[],
        metavar="SPEC",
        help="an execnet gateway to run workers on, e.g. "
        "ssh=user@host//python=/opt/jara/bin/python (repeatable; the suite "
        "must be installed there; docs/fleet.md)",
    )
    fleet.add_argument(
        "--report-dir",
        type=_text("a directory for the reports"),
        metavar="DIR",
        help="default reports/fleet-<UTC time>/",
    )


def _add_verify_package(sub) -> None:
    verify = _command(
        sub,
        "verify-package",
        help="check a certification package and say what changed",
        description="Check a certification package (`run --package`) against "
        "its manifest and say exactly what was altered, and whether it was made "
        "by this suite.",
        exits=(
            (0, "the package is intact"),
            (1, "the package was altered (each finding is said)"),
            (2, "not a readable package, or " + _USAGE_EXIT),
        ),
        examples=("jara-conform verify-package run/certification-package.tar.gz",),
    )
    verify.add_argument(
        "file",
        type=_text("a package file (.tar.gz)"),
        metavar="FILE",
        help="the package (.tar.gz)",
    )


def _add_proxy(sub) -> None:
    # -- the protocol verifier (traffic/proxy.py, traffic/judge_process.py, verifier/)
    proxy = _command(
        sub,
        "proxy",
        help="stand between an application and an arm: forward, record, judge",
        description="Serves both interfaces (prints and writes 'common:' and "
        "'middle:' lines like serve), forwards every call to the arm unchanged, "
        "records it to trace.mcap and judges every reply by the rules traffic "
        "can show; each violation is printed as it happens. SIGINT/SIGTERM "
        "write report.json and report.html. A verifier report never claims "
        "conformance (docs/verifier.md).",
        exits=(
            (0, "no violation was seen"),
            (1, "some violation was seen"),
            (
                2,
                "it could not start (bad input, arm unreachable: one line says "
                "why), or the judge process was lost (calls are still forwarded; the "
                "report says what was judged)",
            ),
        ),  # fmt: skip
        examples=(
            "jara-conform proxy --common file:common.ior --middle file:middle.ior "
            "--out proxy.txt",
            "jara-conform proxy --common corbaloc::arm-host:2809/JARA_ARM_Common "
            "--report-dir watched/",
        ),
    )
    proxy.add_argument(
        "--common",
        type=_text(f"the arm's Common object's reference ({REF_FORMS})"),
        metavar="REF",
        required=True,
        help=f"the arm's Common object, where calls are forwarded: {REF_FORMS}",
    )
    proxy.add_argument(
        "--middle",
        type=_text(f"the arm's Middle object's reference ({REF_FORMS})"),
        metavar="REF",
        help="the arm's Middle object (optional: without it the proxy serves "
        "the Common interface only)",
    )
    proxy.add_argument(
        "--out",
        type=_text("a file for the proxy's two lines"),
        metavar="FILE",
        help="also write the two lines here, atomically",
    )
    proxy.add_argument(
        "--report-dir",
        type=_text("a directory for the reports"),
        metavar="DIR",
        help="default reports/<UTC time>-proxy/",
    )
    proxy.add_argument(
        "--host",
        type=_text("an address to listen on"),
        default="127.0.0.1",
        help="address to listen on (%(default)s)",
    )
    proxy.add_argument(
        "--port",
        type=_number(*TCP_PORT_RANGE, integer=True),
        default=0,
        help=f"TCP port to listen on (default: a free one; {_range(TCP_PORT_RANGE)})",
    )
    _add_level(
        proxy,
        "strict",
        "the level judged at: strict (default) or lenient (also passes what a "
        "rule's lenient entries allow)",
    )
    proxy.add_argument(
        "--profile",
        type=_text("a profile name or a TOML file"),
        metavar="NAME|FILE",
        help="the arm's profile, for the feedback noise (COMMON.FB.2)",
    )
    proxy.add_argument(
        "--timeout-scale",
        type=_timeout_scale,
        default=1.0,
        metavar="X",
        help="scale the time a state bit is given to follow a command "
        f"({_range(TIMEOUT_SCALE_RANGE)}, default %(default)s)",
    )


def _add_verify(sub) -> None:
    verify_trace = _command(
        sub,
        "verify",
        help="judge a recorded trace (suite or proxy) as the proxy would",
        description="Judge a trace.mcap written by the suite or the proxy by "
        "the rules traffic can show, as the proxy judges live traffic, and "
        "write report.json and report.html (no conformance claim).",
        exits=(
            (0, "no violation was seen"),
            (1, "some violation was seen"),
            (2, "the trace cannot be read or the report written, or " + _USAGE_EXIT),
        ),
        examples=(
            "jara-conform verify reports/20260101T120000Z-proxy/trace.mcap",
            "jara-conform verify run/trace.mcap --level lenient --report-dir judged/",
        ),
    )
    verify_trace.add_argument(
        "trace",
        type=_text("a trace.mcap file"),
        metavar="TRACE.mcap",
        help="the trace a run or the proxy wrote",
    )
    verify_trace.add_argument(
        "--report-dir",
        type=_text("a directory for the reports"),
        metavar="DIR",
        help="default reports/<UTC time>-verify/",
    )
    _add_level(verify_trace, None, "default: the level of the traced run")
    verify_trace.add_argument(
        "--timeout-scale",
        type=_timeout_scale,
        default=None,
        metavar="X",
        help=f"default: the scale of the traced run ({_range(TIMEOUT_SCALE_RANGE)})",
    )


def _add_draft_profile(sub) -> None:
    draft = _command(
        sub,
        "draft-profile",
        help="draft a vendor profile (TOML) from what an arm answered in a run",
        description="Write a commented vendor profile draft from a run's reports: "
        "the built-in it extends, the operations the arm answered NOT_IMPLEMENTED "
        "(optional_operations), its cmdCycle's unit, its queue depth if seen, and "
        "its joint soft limits as the envelope's joint box; every line says where "
        "it came from. Nothing is called or moved. A draft is for review: a run "
        "uses it only when given --profile FILE.",
        exits=(
            (0, "the draft was written (or printed)"),
            (2, "the source is no run's report, the output exists, or " + _USAGE_EXIT),
        ),
        examples=(
            "jara-conform draft-profile reports/20260101T120000Z -o my-arm.toml",
            "jara-conform draft-profile run/report.json       # print it",
        ),
    )
    draft.add_argument(
        "source",
        type=_text("a report directory, report.json or trace.mcap"),
        metavar="DIR_OR_REPORT",
        help="a run's report directory, its report.json or its trace.mcap "
        "(the trace adds the replies of every call: the soft limits, every "
        "NOT_IMPLEMENTED)",
    )
    draft.add_argument(
        "-o",
        "--out",
        type=_text("a file for the draft"),
        metavar="FILE",
        help="write the draft here (never over an existing file; default: print it)",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="jara-conform",
        description=DESCRIPTION,
        epilog="Each command's --help says what it does, its exit status and examples.",
    )
    parser.add_argument("--version", action="version", version=__version__)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    _add_run(sub)
    _add_discover(sub)
    _add_list(sub)
    _add_report(sub)
    _add_compare(sub)
    _add_fleet(sub)
    _add_verify_package(sub)
    _add_proxy(sub)
    _add_verify(sub)
    _add_draft_profile(sub)
    sub.add_parser(
        "serve",
        help="serve the reference arm (jara-conform serve --help)",
        add_help=False,
    )
    return parser


def _parse(parser: argparse.ArgumentParser, argv: list[str]) -> argparse.Namespace:
    """``parse_args``, but a word left over is refused by the command's own
    parser, so that its line starts ``jara-conform <command>:`` too."""
    args, extra = parser.parse_known_args(argv)
    if extra:
        command = _subparser(parser, args.command)
        (command or parser).error(f"unrecognized arguments: {' '.join(extra)}")
    return args


def _subparser(
    parser: argparse.ArgumentParser, name: str | None
) -> argparse.ArgumentParser | None:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return action.choices.get(name) if name else None
    return None


def main(argv: list[str] | None = None) -> int:
    """The ``jara-conform`` command (``argv``: its arguments, default the
    process's own)."""
    code = _dispatch(argv)
    if argv is None:
        # The command line itself: the process ends now. Its objects (a run's
        # records, hundreds of thousands) need no final garbage collection,
        # which took about a second at exit after a run.
        gc.freeze()
    return code


def _start_reference_early(args: argparse.Namespace):
    """A run with no target option tests the bundled reference: start it
    before the run's own imports (pytest, numpy, the cases: about 0.4 s),
    which its start-up then overlaps. ``run`` takes it over once the options
    and the report folder are checked, or stops it by its pid."""
    if args.dry_run or args.common or args.target_file or args.naming or args.rtc:
        return None
    # lazy: only a run of the bundled reference needs it
    from conformance.suite.reference_process import serve_args_of, spawn_reference

    return spawn_reference(args.reference_model, serve_args_of(args.reference_fault))


def _dispatch(argv: list[str] | None) -> int:
    args_list = list(sys.argv[1:] if argv is None else argv)
    if args_list and args_list[0] == "serve":
        os.execv(
            sys.executable, [sys.executable, "-m", "reference_impl", *args_list[1:]]
        )
    parser = build_parser()
    args = _parse(parser, args_list)
    if args.command is None:
        parser.print_help()
        return EXIT_USAGE
    if args.command == "run":
        args.early_reference = _start_reference_early(args)
        try:
            # (while the bundled reference starts)
            # lazy: each command loads only its own modules
            from conformance.cli.run import run_suite
        except BaseException:
            if args.early_reference is not None:
                args.early_reference.stop()
            raise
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
    if args.command == "draft-profile":
        # lazy: each command loads only its own modules
        from conformance.cli.draft_profile import draft_profile_command

        return draft_profile_command(args.source, args.out)
    if args.command == "verify-package":
        # lazy: each command loads only its own modules
        from conformance.report.package import verify_command

        return verify_command(args.file)
    parser.error(f"unknown command {args.command!r}")
    return EXIT_USAGE
