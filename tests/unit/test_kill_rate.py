"""``benchmarks/kill_rate.py``'s judgement of a run, without running one.

The serve process and the suite run are replaced by a report made up here, so
that each criterion (a single fault caught by one of its rules, a composite
only by all of them, collateral, unjudged rules outside ``rules`` and
``may_block``) is shown on the verdicts that decide it.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest
from conftest import REPO_ROOT

from reference_impl.faults import Fault

EXIT_NOT_CONFORMANT = 1


def _load_kill_rate() -> ModuleType:
    path = REPO_ROOT / "benchmarks" / "kill_rate.py"
    spec = importlib.util.spec_from_file_location("kill_rate_under_test", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


kill_rate = _load_kill_rate()

COMPOSITE = Fault(
    "made_up_composite",
    ("RET.1", "STATE.SERVO"),
    "two rules broken, one blocked",
    composite=True,
    may_block=("MID.MOVE.4",),
)
SINGLE = Fault("made_up_single", ("RET.1", "STATE.SERVO"), "two rules, one enough")


def _judge(
    fault: Fault, verdicts: dict[str, str], monkeypatch: Any, tmp_path: Path
) -> Any:
    """``kill_rate.judge`` on a run that reported ``verdicts`` (exit 1)."""
    report = {"rules": [{"id": r, "verdict": v} for r, v in verdicts.items()]}
    monkeypatch.setattr(kill_rate, "_serve", lambda fault, folder: None)
    monkeypatch.setattr(kill_rate, "_stop", lambda proc: None)
    monkeypatch.setattr(
        kill_rate, "_run", lambda fault, folder, args: (EXIT_NOT_CONFORMANT, report)
    )
    args = argparse.Namespace(
        verify=False, concerned=False, quick=False, seed=1, estop=False
    )
    return kill_rate.judge(fault, args, tmp_path)


def test_a_composite_is_caught_when_every_rule_fails(monkeypatch, tmp_path) -> None:
    verdicts = {
        "RET.1": "fail",
        "STATE.SERVO": "fail",
        "MID.MOVE.4": "error",
        "MID.PTP.J.2": "pass",
    }
    outcome = _judge(COMPOSITE, verdicts, monkeypatch, tmp_path)
    assert outcome.ok and outcome.composite
    assert outcome.missing == [] and outcome.unjudged == []
    assert outcome.collateral == [] and outcome.blocked == 1
    assert not outcome.got_wrong  # --keep drops its folder


def test_a_composite_with_one_rule_passing_is_missed(monkeypatch, tmp_path) -> None:
    verdicts = {"RET.1": "fail", "STATE.SERVO": "pass"}
    outcome = _judge(COMPOSITE, verdicts, monkeypatch, tmp_path)
    assert not outcome.ok
    assert outcome.missing == ["STATE.SERVO"]
    # the same verdicts catch a single fault: one of its rules is enough
    single = _judge(SINGLE, verdicts, monkeypatch, tmp_path)
    assert single.ok and not single.composite and single.missing == []


def test_errors_outside_rules_and_may_block_are_unjudged(monkeypatch, tmp_path) -> None:
    verdicts = {
        "RET.1": "fail",
        "STATE.SERVO": "fail",
        "MID.MOVE.4": "error",
        "MID.PTP.J.2": "error",
        "COMMON.FB.1": "fail",
    }
    outcome = _judge(COMPOSITE, verdicts, monkeypatch, tmp_path)
    assert outcome.ok, "caught: every declared rule failed"
    assert outcome.got_wrong  # --keep keeps its folder
    assert outcome.unjudged == ["MID.PTP.J.2"]
    assert outcome.collateral == ["COMMON.FB.1"]
    line = kill_rate._table_line(COMPOSITE, outcome)
    assert "UNJUDGED error (1): MID.PTP.J.2" in line
    assert "(1 may_block rules error)" in line
    assert "COLLATERAL fail: COMMON.FB.1" in line
    assert outcome.verdict_counts == {"error": 2, "fail": 3}
    assert line.endswith("[2 error, 3 fail]")


def test_a_silent_call_may_leave_a_composite_rule_error(monkeypatch, tmp_path) -> None:
    silent = Fault(
        "made_up_silent", ("COMMON.LIMIT.1",), "hangs", composite=True, answers=False
    )
    outcome = _judge(silent, {"COMMON.LIMIT.1": "error"}, monkeypatch, tmp_path)
    assert outcome.ok and outcome.unjudged == []
    answering = Fault("made_up_answering", ("COMMON.LIMIT.1",), "x", composite=True)
    outcome = _judge(answering, {"COMMON.LIMIT.1": "error"}, monkeypatch, tmp_path)
    assert not outcome.ok and outcome.missing == ["COMMON.LIMIT.1"]


@pytest.mark.parametrize(
    ("unjudged", "status"), [([], 0), (["MID.PTP.J.2"], EXIT_NOT_CONFORMANT)]
)
def test_exit_status_needs_no_unjudged_rule(
    monkeypatch, capsys, unjudged: list[str], status: int
) -> None:
    def judged(fault: Fault, args: Any, root: Path) -> Any:
        (root / fault.name).mkdir()
        outcome = kill_rate.Outcome(
            fault.name, "fault", "fail", 1, list(fault.rules), True, 0.0
        )
        outcome.composite = True
        outcome.unjudged = list(unjudged)
        return outcome

    monkeypatch.setattr(kill_rate, "FAULTS", (COMPOSITE,))
    monkeypatch.setattr(kill_rate, "judge", judged)
    assert kill_rate.main(["--only", COMPOSITE.name]) == status
    out = capsys.readouterr().out
    assert f"unjudged: {1 if unjudged else 0} composites" in out


def test_estop_lets_the_run_start_the_variant_itself(monkeypatch, tmp_path) -> None:
    """With --estop nothing is served apart: the run starts the variant as its
    bundled reference, whose simulated emergency stop it can press."""
    commands: list[list[str]] = []

    def served(fault, folder):
        raise AssertionError("--estop serves nothing apart")

    def ran(command, **kwargs):
        commands.append(command)
        return argparse.Namespace(returncode=EXIT_NOT_CONFORMANT)

    monkeypatch.setattr(kill_rate, "_serve", served)
    monkeypatch.setattr(kill_rate.subprocess, "run", ran)
    args = argparse.Namespace(
        verify=False, concerned=False, quick=False, seed=1, estop=True
    )
    kill_rate.judge(SINGLE, args, tmp_path)
    (command,) = commands
    at = command.index("--reference-fault")
    assert command[at + 1] == SINGLE.name and "--target-file" not in command
