"""The pytest plugin that runs the conformance cases against one arm.

Registered through the ``pytest11`` entry point, it stays inert unless
``--jara-common`` (or ``--jara-list``) is given, so the project's own tests and
any other pytest run are untouched. ``jara-conform run`` drives it; it can also
be used directly::

    pytest --pyargs conformance.cases --jara-common corbaloc::127.0.0.1:2809/...

It provides the ``@pytest.mark.rules(...)`` marker, the fixtures cases use
(``jara``, ``common``, ``middle``, ``manip_info``, ``arm``, ``judge``,
``session_``), turns each case's outcome into a verdict per rule, and at the
end writes the reports and prints the terminal summary. Opening the target is
conformance/suite/opening.py's, the envelope and the stop on a signal
conformance/suite/safety.py's.
"""

from __future__ import annotations

import gc
import random
import shlex
import time
import traceback
from pathlib import Path

import pytest

from conformance.link.client import deadline_s
from conformance.link.records import Recorder
from conformance.link.target import TargetError
from conformance.openrtm.data_ports import (
    DataPortError,
    PortSession,
)
from conformance.spec.profile import for_bundled_reference, load_profile
from conformance.spec.rules import base_rule_id, load_catalogue
from conformance.spec.verdicts import LEVELS, Verdict
from conformance.spec.vocabulary import (
    BROKEN_LINK,
    NONCONFORMING_REPLIES,
)
from conformance.suite import console, hooks
from conformance.suite.arm_state import ArmStateError
from conformance.suite.case_verdicts import (
    NOT_APPLICABLE_PREFIX,
    CaseVerdicts,
    SetupBroken,
    from_exception,
    judged,
)
from conformance.suite.checks import Judge
from conformance.suite.emergency_stop import SignalledStop
from conformance.suite.opening import ArmSetupError, choose_emergency_stop, open_arm
from conformance.suite.preconditions import (
    ALL,
    PRECONDITIONS,
    Blocker,
    UnknownPrecondition,
    needs_of,
)
from conformance.suite.results import (
    INTERRUPTED_DURING_CASE,
    rule_results,
    summary_of,
)
from conformance.suite.safety import (
    StopOnSignal,
    confirm_motion,
    install_guard,
    invalid_motion_reason,
    refuse_without_terminal,
)
from conformance.suite.session import CaseResult, RunOptions, Session

SESSION_KEY = pytest.StashKey[Session]()
HYPOTHESIS_PROFILE = "jara-live"
EXAMPLES_FULL = 25
EXAMPLES_QUICK = 6


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("jara", "JARA arm conformance")
    group.addoption("--jara-common", help="reference of the Common object")
    group.addoption("--jara-middle", help="reference of the Middle object")
    group.addoption("--jara-level", default="strict", choices=LEVELS)
    group.addoption("--jara-profile", default=None, help="built-in name or TOML")
    group.addoption("--jara-rules", default="", help="rule id globs, comma-separated")
    group.addoption("--jara-exclude-rules", default="", help="rule id globs")
    group.addoption("--jara-seed", type=int, default=None)
    group.addoption("--jara-quick", action="store_true")
    group.addoption("--jara-timeout-scale", type=float, default=1.0)
    group.addoption("--jara-report-dir", default=None)
    group.addoption("--jara-operator", action="store_true")
    group.addoption(
        "--jara-target-args",
        default="",
        help="how a rerun command addresses the target (set by jara-conform run)",
    )
    group.addoption(
        "--jara-keep-examples",
        action="store_true",
        help="the seed was chosen, not given: keep an example database per "
        "target so that earlier failures are replayed first",
    )
    group.addoption(
        "--jara-urdf",
        default=None,
        help="the arm's URDF: Cartesian feedback checked against its kinematics",
    )
    group.addoption(
        "--jara-expect",
        default=None,
        help="known deviations: rule id -> expected verdict and reason (TOML)",
    )
    group.addoption(
        "--jara-package",
        action="store_true",
        help="also write a certification package of the reports",
    )
    # Safety on a real arm (conformance/link/envelope.py).
    group.addoption(
        "--jara-bundled-reference",
        action="store_true",
        help="the target is the bundled reference arm (set by jara-conform run)",
    )
    group.addoption(
        "--jara-reference-pid",
        type=int,
        default=None,
        help="the pid of the bundled reference this process started (with "
        "--jara-bundled-reference): its simulated emergency stop is pressed "
        "with SIGUSR1 and released with SIGUSR2 (set by jara-conform run)",
    )
    group.addoption(
        "--jara-yes", action="store_true", help="do not ask before the first motion"
    )
    group.addoption(
        "--jara-allow-invalid-motions",
        action="store_true",
        help="run the cases that send invalid motion arguments to any arm",
    )
    group.addoption("--jara-list", action="store_true", help="list cases and rules")
    # A servo-level component's data ports (set by jara-conform run --rtc).
    group.addoption("--jara-command-port", default=None, help="IOR of its in-port")
    group.addoption("--jara-feedback-port", default=None, help="IOR of its out-port")
    group.addoption(
        "--jara-no-data-ports",
        default=None,
        help="why the target has no data ports (their rules are not applicable)",
    )


def _globs(text: str) -> tuple[str, ...]:
    return tuple(g.strip() for g in text.split(",") if g.strip())


def _session(config: pytest.Config) -> Session | None:
    return config.stash.get(SESSION_KEY, None)


def pytest_addhooks(pluginmanager: pytest.PytestPluginManager) -> None:
    pluginmanager.add_hookspecs(hooks)


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers", "rules(*ids): the spec rule ids a conformance case checks"
    )
    config.addinivalue_line(
        "markers", "motion: the case moves the arm (left out by --dry-run lists)"
    )
    config.addinivalue_line(
        "markers",
        "needs(*preconditions): what the case needs of the arm before it starts "
        f"(default: all of {', '.join(PRECONDITIONS)}; see "
        "conformance/suite/preconditions.py)",
    )
    config.addinivalue_line(
        "markers",
        "invalid_motion(why, where_needed=False): the case sends invalid "
        "motion arguments or switches the servo off while moving (run only "
        "against the bundled reference or with --allow-invalid-motions; with "
        "where_needed=True it runs always and sends them only where allowed, "
        "and only where it has no valid ones: Session.invalid_motions_allowed)",
    )
    if not (config.getoption("jara_common") or config.getoption("jara_list")):
        return

    catalogue = load_catalogue()
    seed_opt = config.getoption("jara_seed")
    options = RunOptions(
        common_ref=config.getoption("jara_common") or "",
        middle_ref=config.getoption("jara_middle"),
        level=config.getoption("jara_level"),
        profile=load_profile(config.getoption("jara_profile")),
        include=_globs(config.getoption("jara_rules")),
        exclude=_globs(config.getoption("jara_exclude_rules")),
        seed=seed_opt
        if seed_opt is not None
        else random.SystemRandom().randrange(2**31),
        seed_given=seed_opt is not None and not config.getoption("jara_keep_examples"),
        quick=config.getoption("jara_quick"),
        timeout_scale=config.getoption("jara_timeout_scale"),
        report_dir=Path(config.getoption("jara_report_dir"))
        if config.getoption("jara_report_dir")
        else None,
        operator=config.getoption("jara_operator"),
        target_args=tuple(shlex.split(config.getoption("jara_target_args"))),
        expect_file=Path(config.getoption("jara_expect"))
        if config.getoption("jara_expect")
        else None,
        package=config.getoption("jara_package"),
        urdf=Path(config.getoption("jara_urdf"))
        if config.getoption("jara_urdf")
        else None,
        bundled_reference=config.getoption("jara_bundled_reference"),
        assume_yes=config.getoption("jara_yes"),
        allow_invalid_motions=config.getoption("jara_allow_invalid_motions"),
        command_port_ref=config.getoption("jara_command_port"),
        feedback_port_ref=config.getoption("jara_feedback_port"),
        no_data_ports_reason=config.getoption("jara_no_data_ports"),
    )
    if options.bundled_reference and config.getoption("jara_profile") is None:
        options.profile = for_bundled_reference(options.profile)
    session = Session(
        options=options,
        catalogue=catalogue,
        recorder=Recorder(),
        deadline_s=deadline_s(options.timeout_scale),
    )
    session.selected_rules = {
        r.id for r in catalogue.select(options.include, options.exclude)
    }
    config.stash[SESSION_KEY] = session
    config.hook.pytest_jara_run_configured(config=config, run=session)
    _configure_hypothesis(session)


def _configure_hypothesis(session: Session) -> None:
    """Settings for a live arm: no deadline, bounded examples, exact reruns."""
    from hypothesis import HealthCheck, Phase, settings
    from hypothesis.database import DirectoryBasedExampleDatabase

    options = session.options
    if options.seed_given:
        database = None  # the seed alone decides: the run repeats exactly
    else:
        database = DirectoryBasedExampleDatabase(
            str(_example_db_dir(options.common_ref))
        )
    settings.register_profile(
        HYPOTHESIS_PROFILE,
        deadline=None,
        max_examples=EXAMPLES_QUICK if options.quick else EXAMPLES_FULL,
        database=database,
        derandomize=False,
        # The rerun command (same --seed) replays a failure exactly.
        print_blob=False,
        report_multiple_bugs=False,
        # A real arm pays for every replayed motion: keep shrinking, but it
        # is bounded by the example budget of each phase.
        phases=(Phase.explicit, Phase.reuse, Phase.generate, Phase.shrink),
        suppress_health_check=[
            HealthCheck.function_scoped_fixture,
            HealthCheck.too_slow,
            HealthCheck.data_too_large,
        ],
    )
    settings.load_profile(HYPOTHESIS_PROFILE)


def _example_db_dir(common_ref: str) -> Path:
    import hashlib
    import os

    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    key = hashlib.sha256(common_ref.encode()).hexdigest()[:16]
    return Path(base) / "jara-conformance" / "examples" / key


# -- the target ----------------------------------------------------------------


def pytest_sessionstart(session: pytest.Session) -> None:
    run = _session(session.config)
    if run is None or session.config.getoption("jara_list"):
        return

    # Before the first call, so that the trace holds them all.
    session.config.hook.pytest_jara_run_started(config=session.config, run=run)
    try:
        refuse_without_terminal(run)
        open_arm(run)
        install_guard(run)
        choose_emergency_stop(run, session.config.getoption("jara_reference_pid"))
        session.config.hook.pytest_jara_target_known(config=session.config, run=run)
        confirm_motion(run)
        StopOnSignal.install(run)
        session.config.hook.pytest_jara_target_ready(config=session.config, run=run)
    except (TargetError, ArmSetupError) as exc:
        # No case can run: collection keeps none, and the end of the session
        # writes the report of what was done (pytest.exit would print more).
        run.completed = False
        run.abort_reason = str(exc)
        run.common = None
        console.line(f"jara-conform run: {exc}", err=True)


# -- safety on a real arm (conformance/link/envelope.py) ----------------------------


# -- collection ---------------------------------------------------------------


def case_rules(item: pytest.Item) -> tuple[str, ...]:
    ids: list[str] = []
    for mark in item.iter_markers("rules"):
        ids.extend(mark.args)
    return tuple(dict.fromkeys(ids))


def about_operations(catalogue, rule_id: str) -> frozenset[str]:
    """The operations a rule's evidence may fail it by (Judge.usable): the
    rule's ``subject`` in rules.toml. A non-conforming reply of any other
    operation the rule uses is a means that broke, and blocks the rule."""
    return frozenset(catalogue.get(base_rule_id(rule_id)).subject)


def case_needs(item: pytest.Item) -> frozenset[str]:
    """What the case needs of the arm (its closest ``needs`` marker; all the
    preconditions when it has none)."""
    mark = item.get_closest_marker("needs")
    return ALL if mark is None else needs_of(mark.args)


def case_id_of(item: pytest.Item) -> str:
    module = Path(str(item.fspath)).stem.removeprefix("test_")
    name = item.name.removeprefix("test_")
    return f"{module}::{name}"


def pytest_collection_modifyitems(
    session: pytest.Session, config: pytest.Config, items: list[pytest.Item]
) -> None:
    run = _session(config)
    if run is None:
        return

    keep: list[pytest.Item] = []
    dropped: list[pytest.Item] = []
    for item in items:
        rules = case_rules(item)
        if not rules:
            raise pytest.UsageError(f"case {item.nodeid} names no rule")
        for rule_id in rules:
            try:
                base_rule_id(rule_id)
            except KeyError as exc:
                raise pytest.UsageError(
                    f"case {item.nodeid} names {rule_id}, which the rule "
                    "catalogue does not have"
                ) from exc
        run.rules_with_cases.update(base_rule_id(r) for r in rules)
        if run.abort_reason is None and any(
            base_rule_id(r) in run.selected_rules for r in rules
        ):
            keep.append(item)
        else:
            dropped.append(item)
    if dropped:
        config.hook.pytest_deselected(items=dropped)
    items[:] = keep
    if config.getoption("jara_list"):
        for item in items:
            console.line(f"{case_id_of(item)}  {' '.join(case_rules(item))}")


# -- fixtures -----------------------------------------------------------------


def _live(request: pytest.FixtureRequest) -> Session:
    run = _session(request.config)
    if run is None or run.common is None:
        pytest.skip("not a conformance run (no --jara-common)")
    return run


@pytest.fixture
def session_(request: pytest.FixtureRequest) -> Session:
    """The run: options, profile, timing, catalogue."""
    return _live(request)


@pytest.fixture
def jara(request: pytest.FixtureRequest):
    """The JARA_ARM stubs module (for constructing IDL values)."""
    return _live(request).jara


@pytest.fixture
def common(request: pytest.FixtureRequest):
    return _live(request).common


@pytest.fixture
def middle(request: pytest.FixtureRequest):
    run = _live(request)
    if run.middle is None:
        pytest.skip(
            NOT_APPLICABLE_PREFIX + "no Middle object was given (--middle): "
            "only the Common interface is tested"
        )
    return run.middle


@pytest.fixture
def manip_info(request: pytest.FixtureRequest) -> dict:
    """The arm's ManipInfo as read at the start; where getManipInfo could
    not be read (or gave no axis count), the axes the run took from elsewhere
    (the strings empty and cmdCycle None if unread), or the case is blocked."""
    run = _live(request)
    info, guess = run.manip_info, run.arm.axes_guess
    if guess is None:
        if info is None or info["axisNum"] < 1:
            blocker = run.arm.axes_blocker
            raise SetupBroken(blocker.message if blocker else "", blocker)
        return dict(info)
    known = dict(info or {"manufactur": "", "type": "", "cmdCycle": None})
    return known | {"axisNum": guess.axis_num, "isGripper": guess.is_gripper}


@pytest.fixture
def judge(request: pytest.FixtureRequest) -> Judge:
    run = _live(request)
    rules = case_rules(request.node)
    judge = Judge(
        rule_ids=rules,
        level=run.options.level,
        optional_operations=run.optional_operations(),
        rule_operations={r: about_operations(run.catalogue, r) for r in rules},
    )
    request.node.stash[JUDGE_KEY] = judge
    return judge


JUDGE_KEY = pytest.StashKey[Judge]()


@pytest.fixture
def arm(request: pytest.FixtureRequest):
    """The arm, brought to the known state; stopped again after the case."""

    run = _live(request)
    try:
        run.arm.needs = case_needs(request.node)
    except UnknownPrecondition as exc:
        raise SetupBroken(f"harness error: the case's needs marker: {exc}") from exc
    try:
        run.arm.reset()
    except ArmStateError as exc:
        raise SetupBroken(str(exc), exc.blocker) from exc
    yield run.arm
    if run.target_dead or run.interrupted:
        return  # gone, or stopped where it is: nothing is moved back
    run.arm.release_emergency_stop(settle=True)
    # Put the arm back now, so that the case's time includes its own cleanup
    # and the arm is never left moving; a failure here shows in the next
    # case's setup, which tries again.
    if run.middle is not None:
        run.middle.call("stop")
    try:
        run.arm.reset()
    except ArmStateError:
        pass


@pytest.fixture
def ports(request: pytest.FixtureRequest):
    """A servo-level component's data ports, connected for the case
    (``conformance.openrtm.data_ports.PortSession``); the rules are not applicable to
    a target without them. Then the ``arm`` fixture brings the arm to the known
    state (after: a target without ports is not applicable, whatever its state)."""

    run = _live(request)
    if run.data_ports_error:
        raise SetupBroken(run.data_ports_error)
    if run.data_ports is None:
        pytest.skip(NOT_APPLICABLE_PREFIX + run.data_ports_absent)
    request.getfixturevalue("arm")
    try:
        session = PortSession(
            run.data_ports, run.timing.cmd_cycle_s, run.recorder, run.deadline_s
        )
    except DataPortError as exc:
        raise SetupBroken(f"the data ports cannot be connected: {exc}") from exc
    yield session
    for warning in session.close():
        console.line(f"jara-conform: warning: {warning}", err=True)


# -- running ------------------------------------------------------------------


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item: pytest.Item) -> None:
    run = _session(item.config)
    if run is None or run.common is None:
        return
    run.recorder.case_id = case_id_of(item)
    items = item.session.items
    item.config.hook.pytest_jara_case_started(
        config=item.config,
        run=run,
        case_id=case_id_of(item),
        nodeid=item.nodeid,
        rule_ids=case_rules(item),
        number=items.index(item) + 1 if item in items else 0,
        total=len(items),
    )
    item.stash[START_KEY] = time.monotonic()
    mark = item.get_closest_marker("invalid_motion")
    marked = mark is not None
    if run.guard is not None:
        run.guard.begin_case(case_id_of(item), marked and run.invalid_motions_allowed)
    # A case marked where_needed runs either way, and sends its invalid
    # arguments only where it has no valid ones and they are allowed.
    where_needed = marked and mark.kwargs.get("where_needed", False)
    if marked and not where_needed and not run.invalid_motions_allowed:
        if run.middle is None and "middle" in getattr(item, "fixturenames", ()):
            return  # the middle fixture makes it not applicable: nothing moves
        pytest.skip(invalid_motion_reason(item))


START_KEY = pytest.StashKey[float]()
PHASES_KEY = pytest.StashKey[dict]()
# When each of pytest's phases began (monotonic s), for CaseResult.phases_s.
PHASE_START_KEY = pytest.StashKey[dict]()


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_call(item: pytest.Item) -> None:
    item.stash.setdefault(PHASE_START_KEY, {})["call"] = time.monotonic()


def _phases_s(item: pytest.Item, end: float) -> dict[str, float]:
    starts = dict(item.stash.get(PHASE_START_KEY, {}))
    if START_KEY in item.stash:
        starts["setup"] = item.stash[START_KEY]
    order = sorted((t, name) for name, t in starts.items())
    ends = [t for t, _name in order[1:]] + [end]
    return {name: e - t for (t, name), e in zip(order, ends, strict=True)}


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo):
    outcome = yield
    run = _session(item.config)
    if run is None or run.common is None:
        return
    report = outcome.get_result()
    phases = item.stash.setdefault(PHASES_KEY, {})
    phases[call.when] = (report, call.excinfo)


def pytest_runtest_protocol(item: pytest.Item, nextitem) -> None:
    run = _session(item.config)
    if run is None or run.common is None:
        return None
    if run.interrupted:
        # The signal's KeyboardInterrupt can be lost inside an ORB up-call;
        # the flag the watcher set ends the run here all the same.
        raise KeyboardInterrupt("the run was interrupted")
    if run.target_dead:
        rules = case_rules(item)
        _add_result(
            run,
            item,
            {r: (Verdict.ERROR, f"not run: {run.abort_reason}") for r in rules},
            0.0,
        )
        return True  # handled: the target is gone
    return None


def _verdicts_of(item: pytest.Item) -> CaseVerdicts:
    rules = case_rules(item)
    phases = item.stash.get(PHASES_KEY, {})
    judge = item.stash.get(JUDGE_KEY, None)
    outcomes: dict[str, tuple[Verdict, str]] = {}
    if judge is not None:
        outcomes = {r: (o.verdict, o.message) for r, o in judge.outcomes.items()}
    _setup_report, setup_exc = phases.get("setup", (None, None))
    _call_report, call_exc = phases.get("call", (None, None))
    if setup_exc is not None:
        return from_exception(rules, {}, setup_exc, "setup")
    if call_exc is not None:
        return from_exception(rules, outcomes, call_exc, "call")
    return judged(rules, outcomes)


def _add_result(
    run: Session,
    item: pytest.Item,
    outcomes,
    duration_s: float,
    phases_s: dict[str, float] | None = None,
    blocked_by: dict[str, Blocker] | None = None,
):
    case_id = case_id_of(item)
    if run.interrupted:
        # Whatever the case saw once the arm was stopped under it is no
        # verdict on the arm.
        outcomes = {r: (Verdict.SKIPPED, INTERRUPTED_DURING_CASE) for r in outcomes}
        blocked_by = {}
    ops = sorted(
        {rec.op for rec in run.recorder.of_case(case_id) if hasattr(rec, "op")}
    )
    judge = item.stash.get(JUDGE_KEY, None)
    result = CaseResult(
        case_id=case_id,
        nodeid=item.nodeid,
        rule_ids=case_rules(item),
        outcomes=outcomes,
        duration_s=duration_s,
        operations=ops,
        notes=list(judge.notes) if judge is not None else [],
        phases_s=phases_s or {},
        blocked_by=dict(blocked_by or {}),
    )
    run.results.append(result)
    item.config.hook.pytest_jara_case_finished(
        config=item.config, run=run, result=result
    )
    return result


def _judge_every_reply(run: Session, item: pytest.Item) -> None:
    """RET.1 holds of every call of every case: judge the calls themselves."""
    if "RET.1" not in run.selected_rules:
        return
    case_id = case_id_of(item)
    bad = [
        rec
        for rec in run.recorder.of_case(case_id)
        if getattr(rec, "reply_class", None) in NONCONFORMING_REPLIES
    ]
    if not bad:
        return
    first = bad[0]
    what = (
        f"CORBA exception {first.reply_class.value.upper()} ({first.exception})"
        if first.exception
        else f"code {first.code}"
    )
    message = (
        f"RET.1: {first.op} in case {case_id}\n"
        "  expected: a RETURN_ID with a code of spec 1.1 (or a vendor code)\n"
        f"  actual:   {what}"
        + (f" (and {len(bad) - 1} more such replies)" if len(bad) > 1 else "")
    )
    run.results.append(
        CaseResult(
            case_id=f"{case_id} (every reply)",
            nodeid=item.nodeid,
            rule_ids=("RET.1",),
            outcomes={"RET.1": (Verdict.FAIL, message)},
            duration_s=0.0,
            operations=sorted({r.op for r in bad}),
        )
    )


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_teardown(item: pytest.Item, nextitem):
    item.stash.setdefault(PHASE_START_KEY, {})["teardown"] = time.monotonic()
    yield
    run = _session(item.config)
    if run is None or run.common is None:
        return
    end = time.monotonic()
    start = item.stash.get(START_KEY, end)
    verdicts = _verdicts_of(item)
    _add_result(
        run,
        item,
        verdicts.outcomes,
        end - start,
        _phases_s(item, end),
        verdicts.blocked_by,
    )
    _judge_every_reply(run, item)
    # The run keeps every record to its end: out of the garbage collector's
    # way, so that its full collections stay short (they grew to a tenth of a
    # second each, pauses in the middle of the next case's sampling).
    gc.freeze()
    case_id = case_id_of(item)
    if run.link_broken(case_id) and not _target_alive(run):
        run.target_dead = True
        run.completed = False
        run.abort_reason = (
            f"the target stopped answering during {case_id}: the run was aborted"
        )
        console.line(f"jara-conform: {run.abort_reason}", err=True)
    run.recorder.case_id = None


def _target_alive(run: Session) -> bool:
    return run.common.call("getState").reply_class not in BROKEN_LINK


# -- the end ------------------------------------------------------------------


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    run = _session(session.config)
    if run is None or session.config.getoption("jara_list"):
        return
    if run.common is None:
        _finish(session.config, run)  # the target could not be opened
        return
    try:
        _put_back(session, run, exitstatus)
    except Exception:  # noqa: BLE001 - a fault of the suite's must not lose the report
        console.line(
            "jara-conform: internal error while putting the arm back (the "
            "report is still written; please report this):\n"
            + traceback.format_exc().rstrip(),
            err=True,
        )
    _finish(session.config, run)


def _put_back(session: pytest.Session, run: Session, exitstatus: int) -> None:
    """Stop the arm and put it back as it was at the start (its settings only,
    never moving it, where the run was interrupted)."""
    StopOnSignal.uninstall()
    interrupted = exitstatus == pytest.ExitCode.INTERRUPTED or run.interrupted
    if session.shouldfail or interrupted:
        run.completed = False
        run.abort_reason = run.abort_reason or "the run was interrupted"
    if interrupted:
        run.interrupted = True  # also without a watcher (a Common-only target)
    if interrupted and not run.target_dead:
        # Stop at once; put the settings back but never move the arm back.

        run.recorder.case_id = "run:interrupted"
        if run.guard is not None:
            run.guard.clean_up()
        if run.middle is not None:
            run.middle.call("stop")
        try:
            run.arm.restore_settings()
        except ArmStateError as exc:
            console.line(
                f"jara-conform: could not put the arm's settings back: {exc}",
                err=True,
            )
        run.recorder.case_id = None
        # The bundled reference is no longer needed: it shuts down while the
        # reports are written (jara-conform run then waits for it), so that
        # the run ends within the README's 2 s of the Ctrl-C.
        reference = getattr(run.arm, "emergency_stop", None)
        if isinstance(reference, SignalledStop):
            reference.let_go()
    elif not run.target_dead:
        run.recorder.case_id = "run:finish"
        try:
            left = run.arm.finish()
        except ArmStateError as exc:
            left = [exc.blocker or Blocker("", "", str(exc))]
        if left:
            console.line(
                "jara-conform: could not put the arm back as it was: "
                + "; ".join(b.message for b in left),
                err=True,
            )
        run.recorder.case_id = None
        # Nothing more is asked of a bundled reference: it shuts down while
        # the reports are written (jara-conform run waits for it after).
        reference = getattr(run.arm, "emergency_stop", None)
        if isinstance(reference, SignalledStop):
            reference.let_go()


def _finish(config: pytest.Config, run: Session) -> None:
    """Give every rule its verdict and tell the listeners (the writers)."""
    table = rule_results(run)
    summary = summary_of(run, table)
    run.summary = summary
    config.hook.pytest_jara_run_finished(
        config=config, run=run, table=table, summary=summary
    )
