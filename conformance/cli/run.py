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
import shlex
import tempfile
from datetime import datetime, timezone
from pathlib import Path

import pytest

import conformance.cases
from conformance.link.client import deadline_s
from conformance.link.orb import client_orb
from conformance.link.target import TargetError, read_reference, read_target_file
from conformance.link.urdf_model import UrdfError, check_urdf
from conformance.openrtm.data_ports import DataPortError, find_data_ports
from conformance.openrtm.discovery import DiscoveryError, attach
from conformance.report import terminal
from conformance.report.expectations import (
    ExpectationsError,
    exit_status,
    load_expectations,
)
from conformance.report.json_report import write_text_atomic
from conformance.report.live import LiveReports, live_reports
from conformance.spec.profile import ProfileError, load_profile
from conformance.spec.rules import base_rule_id, load_catalogue
from conformance.suite import console
from conformance.suite.dry_run import PlannedCase, case_source, plan_lines
from conformance.suite.plugin import SESSION_KEY, case_id_of, case_rules
from conformance.suite.reference_process import (
    ReferenceError_,
    serve_args_of,
    start_reference,
)
from conformance.suite.session import Session

EXIT_USAGE = 2


class UsageProblem(Exception):
    """Bad input: reported in one line, exit 2."""


class _Keep:
    """A pytest plugin object that keeps, for the caller, the run's session and
    what its reports found (the known deviations decide the exit status)."""

    def __init__(self) -> None:
        self.session: Session | None = None
        self.reports: LiveReports | None = None

    @pytest.hookimpl(trylast=True)
    def pytest_unconfigure(self, config: pytest.Config) -> None:
        self.session = config.stash.get(SESSION_KEY, None)
        self.reports = live_reports(config)


def default_report_dir() -> Path:
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    return Path("reports") / stamp


TARGET_TXT = "target.txt"


def write_target_file(report_dir: Path, common: str, middle: str | None) -> Path:
    """``DIR/target.txt``: the target in the two-line format ``--target-file``
    reads (what the rerun commands name)."""
    report_dir.mkdir(parents=True, exist_ok=True)
    path = report_dir / TARGET_TXT
    text = f"common: {common}\n" + (f"middle: {middle}\n" if middle else "")
    write_text_atomic(path, text)
    return path


def _check_options(args: argparse.Namespace) -> None:

    try:
        load_profile(args.profile)
    except ProfileError as exc:
        raise UsageProblem(str(exc)) from exc
    catalogue = load_catalogue()
    include, exclude = _split(args.rules), _split(args.exclude_rules)
    try:
        selected = catalogue.select(include, exclude)
    except ValueError as exc:
        raise UsageProblem(str(exc)) from exc
    if not selected:
        # A run that judges nothing must not be made at all (it would pass).
        if include:
            chosen = (
                f"the {len(catalogue.select(include))} rules --rules "
                f"{','.join(include)!r} selects"
            )
        else:
            chosen = f"all {len(catalogue.ids())} rules"
        raise UsageProblem(
            f"--exclude-rules {','.join(exclude)!r} leaves out {chosen}: "
            "no rule is left to judge"
        )
    if getattr(args, "timeout_scale", 1.0) <= 0:
        raise UsageProblem("--timeout-scale must be a positive number")
    if getattr(args, "expect", None):
        try:
            load_expectations(args.expect)
        except ExpectationsError as exc:
            raise UsageProblem(str(exc)) from exc
    if getattr(args, "urdf", None):
        try:
            check_urdf(args.urdf)
        except UrdfError as exc:
            raise UsageProblem(str(exc)) from exc


def _prepare_report_dir(folder: Path, given: bool) -> list[Path]:
    """Create ``folder`` and check that a file can be written in it, before
    anything is called; returns the directories it created (removed again,
    when empty, if the run is then refused)."""

    what = f"--report-dir {folder}" if given else f"the report directory {folder}"
    missing = []
    for parent in (folder, *folder.parents):
        if parent.exists() or parent.is_symlink():
            break
        missing.append(parent)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise UsageProblem(f"{what} is a file, not a directory") from None
    except OSError as exc:
        raise UsageProblem(
            f"{what} cannot be created: {exc.strerror or exc}"
            + (f" ({exc.filename})" if exc.filename not in (None, str(folder)) else "")
        ) from None
    if not folder.is_dir():
        raise UsageProblem(f"{what} is not a directory")
    try:
        handle, probe = tempfile.mkstemp(prefix=".jara-write-check-", dir=folder)
        os.close(handle)
        os.unlink(probe)
    except OSError as exc:
        _remove_empty(missing)
        raise UsageProblem(f"{what} cannot be written: {exc.strerror or exc}") from None
    return missing


def _remove_empty(created: list[Path]) -> None:
    for folder in created:  # the deepest first
        try:
            folder.rmdir()
        except OSError:
            return


def _split(text: str | None) -> tuple[str, ...]:
    return tuple(g.strip() for g in (text or "").split(",") if g.strip())


def resolve_target(args: argparse.Namespace) -> tuple[str | None, str | None]:
    """The references the user gave, or (None, None) for the bundled arm."""

    given = [bool(args.common), bool(args.target_file), bool(args.naming or args.rtc)]
    if sum(given) > 1:
        raise UsageProblem("give one target: --common, --target-file or --naming")
    if args.middle and not args.common:
        raise UsageProblem("--middle needs --common")
    if args.naming or args.rtc:
        return _attach_component(args)
    if getattr(args, "port", None) or getattr(args, "activate", False):
        raise UsageProblem("--port and --activate need --naming/--rtc")
    try:
        if args.target_file:
            return read_target_file(args.target_file)
        if args.common:
            middle = read_reference(args.middle) if args.middle else None
            return read_reference(args.common), middle
    except TargetError as exc:
        raise UsageProblem(exc.message) from exc
    return None, None


def _attach_component(args: argparse.Namespace) -> tuple[str, str | None]:
    """Find the RT component by name (conformance/openrtm/discovery.py); the connector
    it makes is kept in ``args.component`` and removed after the run."""

    if not args.rtc:
        raise UsageProblem(
            "--naming needs --rtc PATH (jara-conform discover --naming "
            f"{args.naming} lists the components there)"
        )
    try:
        component = attach(
            args.naming,
            args.rtc,
            port_name=getattr(args, "port", None),
            activate_it=getattr(args, "activate", False),
            deadline_s=deadline_s(args.timeout_scale),
            say=console.line,
        )
    except DiscoveryError as exc:
        raise UsageProblem(exc.message) from exc
    args.component = component
    console.line(f"target: {component.describe()}")
    _find_data_ports(args, component)
    return component.common_ref, component.middle_ref


def _find_data_ports(args: argparse.Namespace, component) -> None:
    """A servo-level component's TimedJointPos ports, from the same component
    (conformance/openrtm/data_ports.py); kept in ``args.data_ports``."""

    try:
        found = find_data_ports([p.ref for p in component.info.ports])
    except DataPortError as exc:
        component.release()
        raise UsageProblem(f"{component.info.path}: {exc}") from exc
    if found.complete:
        orb = client_orb()
        args.data_ports = (
            orb.object_to_string(found.command.ref),
            orb.object_to_string(found.feedback.ref),
        )
        console.line(
            f"data ports: {found.command.name} (commands), "
            f"{found.feedback.name} (feedback)"
        )
    elif found.command or found.feedback:
        args.no_data_ports = (
            f"{component.info.path} lacks {found.missing()}: the data-port rules "
            "need both"
        )
    else:
        args.no_data_ports = (
            f"{component.info.path} has no TimedJointPos data ports (not a "
            "servo-level component)"
        )


def _release_component(args: argparse.Namespace) -> None:

    component = getattr(args, "component", None)
    if component is not None:
        for warning in component.release():
            console.line(f"jara-conform run: warning: {warning}", err=True)


def _base_args() -> list[str]:
    """pytest over the packaged cases, untouched by the caller's own config."""
    cases_dir = Path(conformance.cases.__file__).parent
    args = [
        "-p",
        "no:cacheprovider",
        "-p",
        "no:terminal",
        "--capture=no",
        # The cases judge through their own Judge, never pytest's assertion
        # introspection: rewriting every module of the suite (about a hundred,
        # the plugin's whole distribution) cost a second or two of start-up.
        "--assert=plain",
        "-c",
        os.devnull,
        "--rootdir",
        str(cases_dir),
        "-o",
        "python_files=test_*.py",
        str(cases_dir),
    ]
    if os.environ.get("PYTEST_DISABLE_PLUGIN_AUTOLOAD"):
        args[:0] = [
            "-p",
            "conformance.cli.pytest_plugin",
            "-p",
            "hypothesis.extra.pytestplugin",
        ]
    return args


def _selection_args(args: argparse.Namespace) -> list[str]:
    out = []
    if args.profile:
        out += ["--jara-profile", args.profile]
    if args.rules:
        out += ["--jara-rules", args.rules]
    if args.exclude_rules:
        out += ["--jara-exclude-rules", args.exclude_rules]
    return out


def _pytest_args(args, common: str, middle: str | None, target_args, seed: int):
    out = _base_args() + [
        "--jara-common",
        common,
        "--jara-level",
        args.level,
        "--jara-seed",
        str(seed),
        "--jara-timeout-scale",
        str(args.timeout_scale),
        "--jara-target-args",
        shlex.join(target_args),
        f"--hypothesis-seed={seed}",
        *_selection_args(args),
    ]
    if middle:
        out += ["--jara-middle", middle]
    if not args.seed_given:
        out.append("--jara-keep-examples")
    if args.quick:
        out.append("--jara-quick")
    if args.operator:
        out.append("--jara-operator")
    if getattr(args, "urdf", None):
        out += ["--jara-urdf", str(Path(args.urdf).resolve())]
    if args.report_dir is not None:
        out += ["--jara-report-dir", str(args.report_dir)]
    if getattr(args, "expect", None):
        out += ["--jara-expect", str(Path(args.expect).resolve())]
    if getattr(args, "package", False):
        out.append("--jara-package")
    if getattr(args, "bundled_reference", False):
        out.append("--jara-bundled-reference")
        # The run presses its simulated emergency stop (SIGUSR1/SIGUSR2).
        out += ["--jara-reference-pid", str(args.reference_pid)]
    if getattr(args, "yes", False):
        out.append("--jara-yes")
    if getattr(args, "allow_invalid_motions", False):
        out.append("--jara-allow-invalid-motions")
    if getattr(args, "data_ports", None):
        out += ["--jara-command-port", args.data_ports[0]]
        out += ["--jara-feedback-port", args.data_ports[1]]
    elif getattr(args, "no_data_ports", None):
        out += ["--jara-no-data-ports", args.no_data_ports]
    return out


def _import_for_the_run() -> None:
    """What pytest imports first thing (its Hypothesis plugin: about half a
    second), imported while the bundled reference starts."""
    # lazy: only to overlap the reference's start-up; pytest imports it anyway
    import hypothesis  # noqa: F401


def run_suite(args: argparse.Namespace) -> int:

    # Started before this module was imported (conformance.cli), or None.
    early = getattr(args, "early_reference", None)
    try:
        return _run_suite(args, early)
    finally:
        if early is not None and not early.taken:
            early.stop()  # refused before the run took it over


def _run_suite(args: argparse.Namespace, early) -> int:
    if getattr(args, "dry_run", False):
        return dry_run(args)
    created: list[Path] = []
    try:
        _check_options(args)
        report_dir = Path(args.report_dir) if args.report_dir else None
        report_dir = report_dir or default_report_dir()
        created = _prepare_report_dir(report_dir, given=bool(args.report_dir))
        common, middle = resolve_target(args)
        if common is not None and getattr(args, "reference_fault", None):
            raise UsageProblem("--reference-fault is for the bundled reference arm")
    except UsageProblem as exc:
        _remove_empty(created)
        console.line(f"jara-conform run: {exc}", err=True)
        return EXIT_USAGE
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
        # A faulty or benign variant of the reference (serve --fault NAME).
        fault = getattr(args, "reference_fault", None)
        serve_args = serve_args_of(fault)
        if fault:
            target_args += ("--reference-fault", fault)
        console.line(
            "no target option was given: starting the bundled reference arm "
            f"({args.reference_model}"
            + (f", fault {fault}" if fault else "")
            + ") on a free loopback port (--common, --target-file or --rtc "
            "tests your arm)"
        )
        # A sign of life until the run's own progress takes over.
        terminal.activity("starting the bundled reference arm and the run")
        try:
            if early is not None:
                early.taken = True
            reference = start_reference(
                args.reference_model,
                report_dir,
                serve_args,
                _import_for_the_run,
                spawned=early,
            )
        except ReferenceError_ as exc:
            terminal.activity_done()
            console.line(f"jara-conform run: {exc}", err=True)
            return EXIT_USAGE
        common, middle = reference.common_ref, reference.middle_ref
        args.bundled_reference = True
        args.reference_pid = reference.process.pid
    else:
        # The reruns name the target by the file the run keeps, not by IORs.
        try:
            target_file = write_target_file(report_dir, common, middle)
        except OSError as exc:
            _release_component(args)
            console.line(
                f"jara-conform run: cannot write {exc.filename}: {exc.strerror}",
                err=True,
            )
            return EXIT_USAGE
        target_args = ("--target-file", str(target_file))
        if getattr(args, "component", None) is not None:
            target_args = args.component.target_args
    if reference is None:
        # On a terminal only: a run that cannot start stays one line in a log.
        terminal.activity("starting the run", plain=False)
    keep = _Keep()
    try:
        code = pytest.main(
            _pytest_args(args, common, middle, target_args, seed), plugins=[keep]
        )
    finally:
        if reference is not None:
            terminal.activity("stopping the bundled reference arm")
            reference.stop()
            terminal.activity_done()
        _release_component(args)
    session = keep.session
    if session is None or session.summary is None:
        console.line(
            f"jara-conform run: the run could not be made (pytest exit {int(code)})",
            err=True,
        )
        return EXIT_USAGE
    problems = keep.reports.write_errors if keep.reports is not None else []
    if problems:
        written = [p.name for p in keep.reports.paths]
        console.line(
            f"jara-conform run: could not write the reports in {report_dir}: "
            + "; ".join(problems)
            + f"; written: {', '.join(written) if written else 'none'}",
            err=True,
        )
        return EXIT_USAGE
    # Known deviations (--expect) take expected failures out of the status.
    known = keep.reports.expectation_result if keep.reports is not None else None
    return exit_status(session.summary, known)


class _Planned:
    """A pytest plugin object that keeps the collected cases for --dry-run."""

    def __init__(self, selected: set[str]) -> None:
        self.selected = selected
        self.cases: list = []

    @pytest.hookimpl(trylast=True)
    def pytest_collection_modifyitems(self, items: list[pytest.Item]) -> None:

        for item in items:
            rules = case_rules(item)
            if not any(base_rule_id(r) in self.selected for r in rules):
                continue
            mark = item.get_closest_marker("invalid_motion")
            function = getattr(item, "function", None)
            source = case_source(function)
            self.cases.append(
                PlannedCase(
                    case_id=case_id_of(item),
                    rule_ids=rules,
                    generated=bool(getattr(function, "is_hypothesis_test", False))
                    or "StateMachine" in source,
                    invalid_motion=(mark.args[0] if mark.args else "invalid values")
                    if mark
                    else None,
                    source=source,
                    invalid_where_needed=bool(
                        mark and mark.kwargs.get("where_needed", False)
                    ),
                )
            )


def dry_run(args: argparse.Namespace) -> int:
    """--dry-run: the motions of the cases and the envelope; moves nothing."""

    try:
        _check_options(args)
    except UsageProblem as exc:
        console.line(f"jara-conform run: {exc}", err=True)
        return EXIT_USAGE
    bundled = not (args.common or args.target_file or args.naming or args.rtc)
    selected = {
        r.id
        for r in load_catalogue().select(_split(args.rules), _split(args.exclude_rules))
    }
    planned = _Planned(selected)
    code = pytest.main(_base_args() + ["--collect-only"], plugins=[planned])
    if code not in (0, pytest.ExitCode.NO_TESTS_COLLECTED):
        console.line("jara-conform run: the cases could not be collected", err=True)
        return EXIT_USAGE
    lines = plan_lines(
        planned.cases,
        load_profile(args.profile),
        bundled_reference=bundled,
        allow_invalid=args.allow_invalid_motions,
    )
    for text in lines:
        console.line(text)
    return 0


def list_cases(args: argparse.Namespace) -> int:

    try:
        _check_options(args)
    except UsageProblem as exc:
        console.line(f"jara-conform list: {exc}", err=True)
        return EXIT_USAGE
    argv = _base_args() + ["--collect-only", "--jara-list", *_selection_args(args)]
    code = pytest.main(argv)
    return 0 if code in (0, pytest.ExitCode.NO_TESTS_COLLECTED) else EXIT_USAGE
