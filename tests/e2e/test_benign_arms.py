"""The suite never accuses a conformant arm: drawn benign arms at strict.

Each case draws one arm of ``reference_impl.benign_arms`` (a fixed seed and
index of ``draw_arms``), serves it the way ``benchmarks/benign_sweep.py``
does (``reference_impl.benign_harness``: the reference with the arm's serve
options, its settings made through CORBA, a delay link in front), runs
``jara-conform run`` against it at strict, and stops both processes by their
pids. A rule ``fail`` or ``error`` fails the test with the configuration, the
accused rules with their rerun commands, and the two commands that serve the
arm again and run the suite against it.

The default tier runs a few arms of the fast draw (``draw_arms(..., fast=True)``:
acceleration times and speeds narrowed to what CI's time allows, every other
dimension in full) with ``--quick``; ``-m slow`` runs one arm of every model,
with and without gripper, of the full draw at full depth. The
sweep over many arms is ``benchmarks/benign_sweep.py``.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import pytest

from reference_impl.benign_arms import MODEL_NAMES, BenignArm, draw_arms
from reference_impl.benign_harness import ServedBenignArm, render_outcome

# The arms of the default tier: (index of draw_arms(DEFAULT_SEED,
# DEFAULT_COUNT, fast=True), the rules it runs): a six-axis arm with its
# gripper (cmdCycle 7 ms), a seven-axis arm with its gripper (4 ms, queue 4)
# and a five-axis arm without (5 ms, queue 1, state lag 4 cycles). The whole
# suite on each would not fit CI's time (a --quick run of one of these arms
# takes 60-90 s here); the Cartesian path, gripper and axis-count rules are
# left to the slow tier and the sweep.
DEFAULT_SEED = 19
DEFAULT_COUNT = 14
DEFAULT_TIER = (
    (0, "STATE.*,MID.MOVE.*,MID.PTP.*"),
    (6, "RET.*,COMMON.*,MID.HOME.*,MID.FB.*"),
    (12, "MID.FLOW.*,MID.SPEED.*,MID.ACCEL.*,MID.FRAME.*,MID.LIMIT.*"),
)
SLOW_TIER_SEED = 20
SUITE_SEED = 1
# The drawn arms a sweep once accused, by configuration (an index drew
# another arm in another process before draw_arms pinned Hypothesis's local
# constants), each with the rules it was accused of and the finding; slow
# tier: their accelerations take 1-2 s.
ACCUSED_ARMS = json.loads(
    (Path(__file__).with_name("benign_accused_arms.json")).read_text("utf-8")
)["arms"]
# Accusations of drawn arms already written up as suite findings (issue 19,
# /tmp/benign_findings.md of the session that found them): rule -> finding.
# Such an accusation is reported as a warning, not a failure; any other fails
# the test. Remove an entry once the suite no longer makes it.
# (Empty: F2, MID.FRAME.1 judging the never-set offset on an arm whose offset
# was set before the run, was fixed in 404f444.)
KNOWN_ACCUSATIONS: dict[str, str] = {}


def _run(
    tmp_path: Path,
    arm: BenignArm,
    what: str,
    quick: bool,
    rules: str | None = None,
    suite_seed: int = SUITE_SEED,
    known_here: dict[str, str] | None = None,
) -> None:
    """Serve ``arm`` (``what`` says where it comes from) and run the suite
    against it; fail on any accusation but the known ones
    (KNOWN_ACCUSATIONS, and ``known_here`` of this arm alone)."""
    findings = {**KNOWN_ACCUSATIONS, **(known_here or {})}
    served = ServedBenignArm(arm, tmp_path / "arm")
    served.start()
    try:
        outcome = served.run_suite(suite_seed, quick=quick, rules=rules)
    finally:
        served.stop()
    known = [a for a in outcome.accusations if a.rule in findings]
    for accusation in known:
        warnings.warn(
            f"known suite finding {findings[accusation.rule]}: "
            f"{accusation.rule} on {what}: {accusation.message}",
            stacklevel=1,
        )
    unknown = [a for a in outcome.accusations if a.rule not in findings]
    if unknown:
        outcome.accusations = unknown
        pytest.fail(
            f"the suite accused {what}:\n{render_outcome(served, outcome)}\n"
            f"(suite log: {served.folder / 'suite.log'})",
            pytrace=False,
        )
    assert outcome.exit_status in ((1,) if known else (0,)), (
        f"jara-conform exited {outcome.exit_status} with the accusations {known}"
    )


@pytest.mark.parametrize(("index", "rules"), DEFAULT_TIER)
def test_drawn_arm_passes_quick_strict(tmp_path, index, rules):
    arm = draw_arms(DEFAULT_SEED, DEFAULT_COUNT, fast=True)[index]
    what = f"drawn arm {index} of draw_arms({DEFAULT_SEED}, {DEFAULT_COUNT}, fast=True)"
    _run(tmp_path, arm, what, True, rules)


@pytest.mark.slow
@pytest.mark.parametrize(
    "entry", ACCUSED_ARMS, ids=[f"sweep-{e['sweep_index']}" for e in ACCUSED_ARMS]
)
def test_drawn_arm_once_accused_passes(tmp_path, entry):
    arm = BenignArm.from_json(json.dumps(entry["arm"]))
    what = f"the arm the sweep once accused as its arm {entry['sweep_index']}"
    # The sweep's suite seed (its --seed), as when it accused the arm.
    _run(
        tmp_path,
        arm,
        what,
        False,
        entry["rules"],
        suite_seed=2027,
        known_here=entry.get("known", {}),
    )


@pytest.mark.slow
@pytest.mark.parametrize("index", range(2 * len(MODEL_NAMES)))
def test_drawn_arm_passes_full_strict(tmp_path, index):
    count = 2 * len(MODEL_NAMES)
    arm = draw_arms(SLOW_TIER_SEED, count, fast=False)[index]
    what = f"drawn arm {index} of draw_arms({SLOW_TIER_SEED}, {count})"
    _run(tmp_path, arm, what, False)
