"""``jara-conform run`` and ``list``: drive the pytest plugin over the cases.

Run order: check the options (bad input is one clear line and exit 2), start
the bundled reference when no target is given, run pytest in this process with
the plugin and the packaged cases, stop the reference, and exit with the code
the contract gives (0 conformant, 1 not conformant, 2 not completed).
"""

from __future__ import annotations

import argparse
import os
import random
from datetime import datetime, timezone
from pathlib import Path

import pytest

import conformance.cases
from conformance.plugin import SESSION_KEY
from conformance.session import Session

EXIT_USAGE = 2


class UsageProblem(Exception):
    """Bad input: reported in one line, exit 2."""


class _Keep:
    """A pytest plugin object that keeps the run's session for the caller."""

    def __init__(self) -> None:
        self.session: Session | None = None

    @pytest.hookimpl(trylast=True)
    def pytest_unconfigure(self, config: pytest.Config) -> None:
        self.session = config.stash.get(SESSION_KEY, None)


def default_report_dir() -> Path:
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    return Path("reports") / stamp


def _check_options(args: argparse.Namespace) -> None:
    from conformance.profile import ProfileError, load_profile
    from conformance.rules import load_catalogue

    try:
        load_profile(args.profile)
    except ProfileError as exc:
        raise UsageProblem(str(exc)) from exc
    catalogue = load_catalogue()
    try:
        catalogue.select(_split(args.rules), _split(args.exclude_rules))
    except ValueError as exc:
        raise UsageProblem(str(exc)) from exc
    if getattr(args, "timeout_scale", 1.0) <= 0:
        raise UsageProblem("--timeout-scale must be a positive number")


def _split(text: str | None) -> tuple[str, ...]:
    return tuple(g.strip() for g in (text or "").split(",") if g.strip())


def resolve_target(args: argparse.Namespace) -> tuple[str | None, str | None]:
    """The references the user gave, or (None, None) for the bundled arm."""
    from conformance.target import TargetError, read_reference, read_target_file

    given = [bool(args.common), bool(args.target_file), bool(args.naming)]
    if sum(given) > 1:
        raise UsageProblem("give one target: --common, --target-file or --naming")
    if args.middle and not args.common:
        raise UsageProblem("--middle needs --common")
    if args.naming or args.rtc:
        raise UsageProblem(
            "--naming/--rtc (finding an RT component by name) is not available "
            "in this version: give --common/--middle or --target-file"
        )
    try:
        if args.target_file:
            return read_target_file(args.target_file)
        if args.common:
            middle = read_reference(args.middle) if args.middle else None
            return read_reference(args.common), middle
    except TargetError as exc:
        raise UsageProblem(exc.message) from exc
    return None, None


def _pytest_args(args, common: str, middle: str | None, target_args, seed: int):
    cases_dir = Path(conformance.cases.__file__).parent
    out = [
        "-p",
        "no:cacheprovider",
        "-p",
        "no:terminal",
        "--capture=no",
        "-c",
        os.devnull,
        "--rootdir",
        str(cases_dir),
        "-o",
        "python_files=test_*.py",
        str(cases_dir),
        "--jara-common",
        common,
        "--jara-level",
        args.level,
        "--jara-seed",
        str(seed),
        "--jara-timeout-scale",
        str(args.timeout_scale),
        "--jara-target-args",
        " ".join(target_args),
        f"--hypothesis-seed={seed}",
    ]
    if os.environ.get("PYTEST_DISABLE_PLUGIN_AUTOLOAD"):
        out[:0] = ["-p", "conformance.plugin", "-p", "hypothesis.extra.pytestplugin"]
    if middle:
        out += ["--jara-middle", middle]
    if args.profile:
        out += ["--jara-profile", args.profile]
    if args.rules:
        out += ["--jara-rules", args.rules]
    if args.exclude_rules:
        out += ["--jara-exclude-rules", args.exclude_rules]
    if not args.seed_given:
        out.append("--jara-keep-examples")
    if args.quick:
        out.append("--jara-quick")
    if args.operator:
        out.append("--jara-operator")
    if args.report_dir is not None:
        out += ["--jara-report-dir", str(args.report_dir)]
    return out


def run_suite(args: argparse.Namespace) -> int:
    from conformance import terminal
    from conformance.reference_process import ReferenceError_, start_reference
    from conformance.verdicts import exit_code

    try:
        _check_options(args)
        common, middle = resolve_target(args)
    except UsageProblem as exc:
        terminal.line(f"jara-conform: {exc}", err=True)
        return EXIT_USAGE
    args.report_dir = Path(args.report_dir) if args.report_dir else None
    report_dir = args.report_dir or default_report_dir()
    args.report_dir = report_dir
    seed = (
        args.seed if args.seed is not None else random.SystemRandom().randrange(2**31)
    )
    # A chosen seed is reported, so that the run can be repeated exactly with
    # --seed; only a given one also turns the example database off.
    args.seed_given = args.seed is not None
    args.seed = seed
    reference = None
    if common is None:
        target_args: tuple[str, ...] = ("--reference-model", args.reference_model)
        terminal.line(
            f"starting the bundled reference arm ({args.reference_model}) "
            "on a free loopback port"
        )
        try:
            reference = start_reference(args.reference_model, report_dir)
        except ReferenceError_ as exc:
            terminal.line(f"jara-conform: {exc}", err=True)
            return EXIT_USAGE
        common, middle = reference.common_ref, reference.middle_ref
    else:
        target_args = ("--common", common) + (("--middle", middle) if middle else ())
    terminal.line(f"target: common {common}" + (f", middle {middle}" if middle else ""))
    keep = _Keep()
    try:
        code = pytest.main(
            _pytest_args(args, common, middle, target_args, seed), plugins=[keep]
        )
    finally:
        if reference is not None:
            reference.stop()
    session = keep.session
    if session is None or session.summary is None:
        terminal.line(
            f"jara-conform: the run could not be made (pytest exit {int(code)})",
            err=True,
        )
        return EXIT_USAGE
    return exit_code(session.summary)


def list_cases(args: argparse.Namespace) -> int:
    from conformance import terminal

    try:
        _check_options(args)
    except UsageProblem as exc:
        terminal.line(f"jara-conform: {exc}", err=True)
        return EXIT_USAGE
    cases_dir = Path(conformance.cases.__file__).parent
    argv = [
        "-p",
        "no:cacheprovider",
        "-p",
        "no:terminal",
        "-c",
        os.devnull,
        "--rootdir",
        str(cases_dir),
        "-o",
        "python_files=test_*.py",
        str(cases_dir),
        "--collect-only",
        "--jara-list",
    ]
    if args.rules:
        argv += ["--jara-rules", args.rules]
    if args.exclude_rules:
        argv += ["--jara-exclude-rules", args.exclude_rules]
    code = pytest.main(argv)
    return 0 if code in (0, pytest.ExitCode.NO_TESTS_COLLECTED) else EXIT_USAGE
