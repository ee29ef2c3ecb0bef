"""The pytest plugin that runs the conformance cases against one arm.

Registered through the ``pytest11`` entry point, it stays inert unless
``--jara-common`` (or ``--jara-list``) is given, so the project's own tests and
any other pytest run are untouched. ``jara-conform run`` drives it; it can also
be used directly::

    pytest --pyargs conformance.cases --jara-common corbaloc::127.0.0.1:2809/...

It provides the ``@pytest.mark.rules(...)`` marker, the fixtures cases use
(``jara``, ``common``, ``middle``, ``manip_info``, ``arm``, ``judge``,
``session_``), turns each case's outcome into a verdict per rule, and at the
end writes the reports and prints the terminal summary.
"""

from __future__ import annotations

import random
import re
import time
from pathlib import Path

import pytest

from conformance import terminal
from conformance.checks import CaseStop, Judge, describe_reply
from conformance.records import ReplyClass
from conformance.session import LEVELS, CaseResult, RunOptions, Session
from conformance.verdicts import Verdict

NOT_APPLICABLE_PREFIX = "not_applicable: "
# Replies that break RET.1 wherever they occur (link failures are errors).
RET1_BREAKERS = frozenset(
    {
        ReplyClass.RESERVED,
        ReplyClass.INVALID,
        ReplyClass.NO_IMPLEMENT,
        ReplyClass.BAD_PARAM,
        ReplyClass.MARSHAL,
        ReplyClass.UNKNOWN,
        ReplyClass.OTHER_EXCEPTION,
    }
)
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
    group.addoption("--jara-list", action="store_true", help="list cases and rules")


def _globs(text: str) -> tuple[str, ...]:
    return tuple(g.strip() for g in text.split(",") if g.strip())


def _session(config: pytest.Config) -> Session | None:
    return config.stash.get(SESSION_KEY, None)


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers", "rules(*ids): the spec rule ids a conformance case checks"
    )
    config.addinivalue_line(
        "markers", "motion: the case moves the arm (left out by --dry-run lists)"
    )
    if not (config.getoption("jara_common") or config.getoption("jara_list")):
        return
    from conformance.client import deadline_s
    from conformance.profile import load_profile
    from conformance.records import Recorder
    from conformance.rules import load_catalogue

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
        target_args=tuple(config.getoption("jara_target_args").split()),
    )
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
    from conformance.target import TargetError

    try:
        _open(run)
    except (TargetError, _ArmSetupError) as exc:
        # No case can run: collection keeps none, and the end of the session
        # writes the report of what was done (pytest.exit would print more).
        run.completed = False
        run.abort_reason = str(exc)
        run.common = None
        terminal.line(f"jara-conform: {exc}", err=True)


class _ArmSetupError(Exception):
    pass


def _open(run: Session) -> None:
    import jara_idl

    from conformance.arm_state import ArmState, ArmStateError
    from conformance.client import ArmClient
    from conformance.target import open_target
    from conformance.tolerances import Timing

    jara, _ = jara_idl.load()
    options = run.options
    run.recorder.case_id = "run:start"
    target = open_target(options.common_ref, options.middle_ref, run.deadline_s)
    run.target = target
    run.common = ArmClient(target.common, "common", run.recorder, run.deadline_s)
    if target.middle is not None:
        run.middle = ArmClient(target.middle, "middle", run.recorder, run.deadline_s)
    reply = run.common.call("getManipInfo")
    if reply.code != 0:
        raise _ArmSetupError(
            f"getManipInfo answered {describe_reply(reply)}: the suite needs "
            "the arm's axis count and command cycle to go on"
        )
    info = reply.value
    run.manip_info = {
        "manufactur": str(info.manufactur),
        "type": str(info.type),
        "axisNum": int(info.axisNum),
        "cmdCycle": int(info.cmdCycle),
        "isGripper": bool(info.isGripper),
    }
    cycle_s = max(1, int(info.cmdCycle)) * run.profile.cmd_cycle_unit_s
    run.timing = Timing(cmd_cycle_s=cycle_s, scale=options.timeout_scale)
    run.arm = ArmState(
        jara,
        run.common,
        run.middle,
        int(info.axisNum),
        run.timing,
        speed_ratio_percent=run.profile.envelope.speed_ratio_cap_percent,
    )
    try:
        run.arm.read_baseline()
    except ArmStateError as exc:
        raise _ArmSetupError(f"could not read the arm's settings: {exc}") from exc
    run.jara = jara
    run.recorder.case_id = None


# -- collection ---------------------------------------------------------------


def case_rules(item: pytest.Item) -> tuple[str, ...]:
    ids: list[str] = []
    for mark in item.iter_markers("rules"):
        ids.extend(mark.args)
    return tuple(dict.fromkeys(ids))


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
    from conformance.rules import base_rule_id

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
            terminal.line(f"{case_id_of(item)}  {' '.join(case_rules(item))}")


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
    return dict(_live(request).manip_info or {})


@pytest.fixture
def judge(request: pytest.FixtureRequest) -> Judge:
    run = _live(request)
    judge = Judge(
        rule_ids=case_rules(request.node),
        level=run.options.level,
        optional_operations=run.optional_operations(),
    )
    request.node.stash[JUDGE_KEY] = judge
    return judge


JUDGE_KEY = pytest.StashKey[Judge]()


@pytest.fixture
def arm(request: pytest.FixtureRequest):
    """The arm, brought to the known state; stopped again after the case."""
    from conformance.arm_state import ArmStateError

    run = _live(request)
    try:
        run.arm.reset()
    except ArmStateError as exc:
        raise _SetupBroken(f"could not bring the arm to a known state: {exc}") from exc
    yield run.arm
    if run.target_dead:
        return
    run.arm.operator_release(terminal.ask)
    # Put the arm back now, so that the case's time includes its own cleanup
    # and the arm is never left moving; a failure here shows in the next
    # case's setup, which tries again.
    if run.middle is not None:
        run.middle.call("stop")
    try:
        run.arm.reset()
    except ArmStateError:
        pass


class _SetupBroken(Exception):
    """The arm could not be prepared for a case: an error of that case."""


# -- running ------------------------------------------------------------------


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item: pytest.Item) -> None:
    run = _session(item.config)
    if run is None or run.common is None:
        return
    run.recorder.case_id = case_id_of(item)
    item.stash[START_KEY] = time.monotonic()


START_KEY = pytest.StashKey[float]()
PHASES_KEY = pytest.StashKey[dict]()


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


def _verdicts_of(item: pytest.Item) -> dict[str, tuple[Verdict, str]]:
    rules = case_rules(item)
    phases = item.stash.get(PHASES_KEY, {})
    judge = item.stash.get(JUDGE_KEY, None)
    outcomes: dict[str, tuple[Verdict, str]] = {}
    if judge is not None:
        outcomes = {r: (o.verdict, o.message) for r, o in judge.outcomes.items()}
    setup_report, setup_exc = phases.get("setup", (None, None))
    call_report, call_exc = phases.get("call", (None, None))
    if setup_exc is not None:
        return _from_exception(rules, {}, setup_exc, "setup")
    if call_exc is not None:
        return _from_exception(rules, outcomes, call_exc, "call")
    missing = [r for r in rules if r not in outcomes]
    for rule_id in missing:
        outcomes[rule_id] = (
            Verdict.ERROR,
            "harness error: the case ended without judging this rule",
        )
    return outcomes


# Hypothesis's note repeats every fixture argument; the draws are what matter.
_FAILING_CALL = re.compile(r"(Falsifying example|Failing test case): .*?\n\)\n?", re.S)


def _hypothesis_notes(exc: BaseException) -> str:
    notes = "\n".join(getattr(exc, "__notes__", []) or [])
    return _FAILING_CALL.sub("", notes).strip()


def _from_exception(rules, outcomes, excinfo, phase: str):
    exc = excinfo.value
    notes = _hypothesis_notes(exc)
    if isinstance(exc, CaseStop):
        message = exc.message + (f"\n{notes}" if notes else "")
        outcomes = dict(outcomes)
        outcomes[exc.rule_id] = (exc.verdict, message)
        for rule_id in rules:
            if rule_id in outcomes:
                continue
            if exc.verdict == Verdict.ERROR:
                outcomes[rule_id] = (Verdict.ERROR, message)
            else:
                outcomes[rule_id] = (
                    Verdict.SKIPPED,
                    f"not reached: the case stopped at {exc.rule_id}",
                )
        return outcomes
    if excinfo.errisinstance(pytest.skip.Exception):
        reason = str(exc.msg if hasattr(exc, "msg") else exc)
        if reason.startswith(NOT_APPLICABLE_PREFIX):
            text = reason[len(NOT_APPLICABLE_PREFIX) :]
            return {r: (Verdict.NOT_APPLICABLE, text) for r in rules}
        return {r: (Verdict.SKIPPED, reason) for r in rules}
    if isinstance(exc, _SetupBroken):
        return {r: (Verdict.ERROR, str(exc)) for r in rules}
    text = f"harness error in {phase}: {type(exc).__name__}: {exc}"
    if notes:
        text += f"\n{notes}"
    return {r: (Verdict.ERROR, text) for r in rules}


def _add_result(run: Session, item: pytest.Item, outcomes, duration_s: float):
    case_id = case_id_of(item)
    ops = sorted(
        {
            rec.op
            for rec in run.recorder.records
            if getattr(rec, "case_id", None) == case_id and hasattr(rec, "op")
        }
    )
    result = CaseResult(
        case_id=case_id,
        nodeid=item.nodeid,
        rule_ids=case_rules(item),
        outcomes=outcomes,
        duration_s=duration_s,
        operations=ops,
    )
    run.results.append(result)
    terminal.case_line(result)
    return result


def _judge_every_reply(run: Session, item: pytest.Item) -> None:
    """RET.1 holds of every call of every case: judge the calls themselves."""
    if "RET.1" not in run.selected_rules:
        return
    case_id = case_id_of(item)
    bad = [
        rec
        for rec in run.recorder.records
        if getattr(rec, "case_id", None) == case_id
        and getattr(rec, "reply_class", None) in RET1_BREAKERS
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
    yield
    run = _session(item.config)
    if run is None or run.common is None:
        return
    start = item.stash.get(START_KEY, time.monotonic())
    outcomes = _verdicts_of(item)
    _add_result(run, item, outcomes, time.monotonic() - start)
    _judge_every_reply(run, item)
    case_id = case_id_of(item)
    if run.link_broken(case_id) and not _target_alive(run):
        run.target_dead = True
        run.completed = False
        run.abort_reason = (
            f"the target stopped answering during {case_id}: the run was aborted"
        )
        terminal.line(f"jara-conform: {run.abort_reason}", err=True)
    run.recorder.case_id = None


def _target_alive(run: Session) -> bool:
    reply = run.common.call("getState")
    return reply.reply_class not in (
        ReplyClass.TRANSIENT,
        ReplyClass.COMM_FAILURE,
        ReplyClass.OBJECT_NOT_EXIST,
        ReplyClass.TIMEOUT,
    )


# -- the end ------------------------------------------------------------------


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    run = _session(session.config)
    if run is None or session.config.getoption("jara_list"):
        return
    if run.common is None:
        _write_reports(run)  # the target could not be opened
        return
    if session.shouldfail or exitstatus == pytest.ExitCode.INTERRUPTED:
        run.completed = False
        run.abort_reason = run.abort_reason or "the run was interrupted"
    if not run.target_dead:
        from conformance.arm_state import ArmStateError

        run.recorder.case_id = "run:finish"
        try:
            run.arm.finish()
        except ArmStateError as exc:
            terminal.line(
                f"jara-conform: could not put the arm's settings back: {exc}",
                err=True,
            )
        run.recorder.case_id = None
    _write_reports(run)


def _write_reports(run: Session) -> None:
    from conformance.report import write_all
    from conformance.results import rule_results, summary_of

    table = rule_results(run)
    summary = summary_of(run, table)
    run.summary = summary
    paths = write_all(run, table, summary) if run.options.report_dir else []
    terminal.summary(run, table, summary, paths)
