"""The suite against every variant of the catalogue (``reference_impl/faults.py``).

In the spirit of Hypothesis's ``quality/`` tests: a conformance suite is worth
what it catches. For each faulty variant a real ``serve --fault NAME`` process
is started, ``jara-conform run`` is run against it with only the rules the
fault concerns (``--rules``, ``--quick``), and the run must exit 1 with
``fail`` (``error`` for a call that never answers) on one of the rules the
fault breaks; a fault that only breaks a strict Ruling must give ``warning``
there at ``--level lenient``. Each benign variant must exit 0 at strict with
no rule ``fail`` or ``error`` and at least one of its rules judged ``pass``.
The process is stopped by its pid when the test ends (the ``serve`` fixture).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from conftest import REPO_ROOT, TIMEOUT_SCALE

from reference_impl.faults import FAULTS, Fault

SEED = 1
# One --quick run of a handful of rules takes seconds; this bounds a hung one.
RUN_TIMEOUT_S = 180.0 * TIMEOUT_SCALE
EXIT_CONFORMANT = 0
EXIT_NOT_CONFORMANT = 1


def run_suite(
    fault: Fault, refs: Path, report_dir: Path, level: str = "strict"
) -> tuple[subprocess.CompletedProcess[str], dict[str, Any]]:
    """``jara-conform run`` against the served variant; its result and report."""
    command = [
        sys.executable,
        "-m",
        "conformance.cli",
        "run",
        "--target-file",
        str(refs),
        "--rules",
        ",".join(fault.checked_rules),
        "--seed",
        str(SEED),
        "--level",
        level,
        "--yes",
        "--allow-invalid-motions",
        "--timeout-scale",
        str(TIMEOUT_SCALE),
        "--report-dir",
        str(report_dir),
    ]
    if not fault.full_depth:
        command.append("--quick")
    if fault.profile:
        command += ["--profile", fault.profile]
    done = subprocess.run(
        command,
        capture_output=True,
        text=True,
        timeout=RUN_TIMEOUT_S,
        cwd=REPO_ROOT,
        stdin=subprocess.DEVNULL,
    )
    report_file = report_dir / "report.json"
    assert report_file.exists(), f"no report.json; stderr: {done.stderr[-2000:]}"
    return done, json.loads(report_file.read_text())


def verdicts(report: dict[str, Any]) -> dict[str, str]:
    return {rule["id"]: rule["verdict"] for rule in report["rules"]}


def _explain(done: subprocess.CompletedProcess[str], report: dict[str, Any]) -> str:
    judged = {k: v for k, v in verdicts(report).items() if v != "skipped"}
    return f"exit {done.returncode}; verdicts {judged}\n{done.stdout[-3000:]}"


# The default tier runs one or two variants of each kind (codes and CORBA
# exceptions, a call that never answers, state bits, servo and alarms, limits,
# motions, flow control, settings, frames; a lenient Ruling; the timing-bound
# benign variants), so CI stays within minutes; ``-m slow`` runs the rest.
DEFAULT_TIER = frozenset(
    {
        "never_answers",
        "wrong_reply_shape",
        "no_implement_exception",
        "moving_bit_late",
        "pause_bit_missing",
        "moves_with_servo_off",
        "soft_limit_not_enforced",
        "blocking_motion",
        "relative_as_absolute",
        "arc_misses_via",
        "stop_keeps_queue",
        "speed_ratio_ignored",
        "base_offset_ignored",
        "limits_ng_while_moving",
        "sjis_comments",
        "slow_acknowledgements",
        "cmd_cycle_8ms",
        "refuse_limit_paths",
    }
)


# Findings about the suite, not yet fixed in it: each test fails until the
# suite is fixed, and then (strict xfail) fails again until its entry goes.
SUITE_FINDINGS: dict[str, str] = {
    # name of a variant the suite is known to judge wrongly -> why. Each is a
    # strict xfail, so that fixing the suite turns it into a failure to remove.
}


def _params(benign: bool) -> list[Any]:
    params = []
    for f in FAULTS:
        if f.benign != benign:
            continue
        marks = [] if f.name in DEFAULT_TIER else [pytest.mark.slow]
        if f.name in SUITE_FINDINGS:
            marks.append(pytest.mark.xfail(strict=True, reason=SUITE_FINDINGS[f.name]))
        params.append(pytest.param(f, id=f.name, marks=marks))
    return params


def test_the_default_tier_names_variants_of_the_catalogue() -> None:
    assert DEFAULT_TIER <= {f.name for f in FAULTS}


@pytest.mark.parametrize("fault", _params(benign=False))
def test_fault_is_caught(fault: Fault, serve: Any, tmp_path: Path) -> None:
    arm = serve("--fault", fault.name)
    done, report = run_suite(fault, arm.out_file, tmp_path / "strict")
    expected = "fail" if fault.answers else "error"
    found = verdicts(report)
    assert done.returncode == EXIT_NOT_CONFORMANT, _explain(done, report)
    caught = [rule for rule in fault.rules if found.get(rule) == expected]
    assert caught, (
        f"{fault.name} breaks {fault.rules}: none is {expected!r}\n"
        + _explain(done, report)
    )
    if fault.lenient_warning:
        # A fresh arm: the strict run has put its settings back its own way
        # (an all-zero base offset comes back as the identity).
        again = serve("--fault", fault.name)
        done, report = run_suite(fault, again.out_file, tmp_path / "lenient", "lenient")
        found = verdicts(report)
        warned = [rule for rule in fault.rules if found.get(rule) == "warning"]
        assert warned, f"no warning on {fault.rules} at lenient\n" + _explain(
            done, report
        )
        assert not [r for r in fault.rules if found.get(r) == "fail"], _explain(
            done, report
        )


@pytest.mark.parametrize("fault", _params(benign=True))
def test_benign_variant_passes(fault: Fault, serve: Any, tmp_path: Path) -> None:
    arm = serve("--fault", fault.name)
    done, report = run_suite(fault, arm.out_file, tmp_path / "strict")
    found = verdicts(report)
    accused = {k: v for k, v in found.items() if v in ("fail", "error")}
    assert not accused, f"{fault.name} is benign\n" + _explain(done, report)
    assert done.returncode == EXIT_CONFORMANT, _explain(done, report)
    assert "pass" in found.values(), "nothing was judged\n" + _explain(done, report)
    assert report["level"] == "strict"


def test_the_reference_passes_at_strict(serve: Any, tmp_path: Path) -> None:
    """Without a fault, every rule the catalogue concerns passes at strict."""
    arm = serve()
    rules = sorted({rule for fault in FAULTS for rule in fault.checked_rules})
    plain = Fault(
        "reference", (), "the reference arm", benign=True, checks=tuple(rules)
    )
    done, report = run_suite(plain, arm.out_file, tmp_path / "strict")
    accused = {k: v for k, v in verdicts(report).items() if v in ("fail", "error")}
    assert not accused, _explain(done, report)
    assert done.returncode == EXIT_CONFORMANT, _explain(done, report)
