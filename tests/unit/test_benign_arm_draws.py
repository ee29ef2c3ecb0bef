"""The benign-arm generator (reference_impl/benign_arms.py) and the sweep's bound.

Every drawn arm lies inside the ranges of issue 19 item 1 and inside what
the suite allows where the spec gives no figure; its JSON form gives it back
exactly; a bad configuration is refused with a message; the same seed draws
the same arms; the false-positive bound is the exact Clopper-Pearson one.
"""

from __future__ import annotations

import importlib.util
import json
import math
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO_ROOT
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conformance.spec.tolerances import STATE_LAG_CYCLES
from reference_impl import benign_arms as ba
from reference_impl.models import MODEL_NAMES, load_model


def _sweep_module():
    path = REPO_ROOT / "benchmarks" / "benign_sweep.py"
    spec = importlib.util.spec_from_file_location("benign_sweep_under_test", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


_SWEEP = _sweep_module()


@settings(
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.large_base_example, HealthCheck.too_slow],
)
@given(arm=ba.benign_arms())
def test_every_drawn_arm_lies_inside_the_ranges(arm: ba.BenignArm) -> None:
    arm.check()  # raises ConfigError naming the value otherwise
    model = load_model(arm.model, gripper=arm.gripper)
    assert ba.BenignArm.from_json(arm.to_json()) == arm
    for rows in (arm.base_offset, arm.control_point_offset):
        transform = np.asarray(rows)
        assert not np.allclose(transform, np.eye(4)[:3]), "an identity offset"
    for h, base in zip(arm.home, model.home, strict=True):
        assert abs(h - base) >= min(ba.HOME_SHIFT_M[0], ba.HOME_SHIFT_RAD[0]) - 1e-12
    if model.task in ba.PRISMATIC_TASKS:
        assert np.allclose(np.asarray(arm.base_offset)[:, :3], np.eye(3))


def test_the_state_lag_drawn_stays_inside_what_the_suite_allows() -> None:
    # The bits are sampled once a cycle: a lag of N cycles shows as N to N+1.
    assert ba.MAX_STATE_LAG_CYCLES + 1 <= STATE_LAG_CYCLES


def test_every_model_is_drawn_with_and_without_gripper() -> None:
    arms = ba.draw_arms(seed=7, count=2 * len(MODEL_NAMES))
    seen = {(arm.model, arm.gripper) for arm in arms}
    assert seen == {(m, g) for m in MODEL_NAMES for g in (True, False)}


def test_the_same_seed_draws_the_same_arms() -> None:
    assert ba.draw_arms(3, 6) == ba.draw_arms(3, 6)
    assert ba.draw_arms(3, 6) != ba.draw_arms(4, 6)


_DRAW = (
    "import json, sys\n"
    "{imports}\n"
    "from reference_impl.benign_arms import draw_arms\n"
    "print(json.dumps([a.to_json() for a in draw_arms(2027, 40)]))\n"
)


def _drawn_in_a_process(imports: str) -> list[str]:
    done = subprocess.run(
        [sys.executable, "-c", _DRAW.format(imports=imports)],
        capture_output=True,
        text=True,
        cwd=REPO_ROOT,
        timeout=300,
        check=True,
    )
    return json.loads(done.stdout)


def test_the_arms_drawn_do_not_depend_on_what_else_the_process_imported() -> None:
    """Hypothesis mixes constants from the source of the local modules
    imported so far into its draws: the sweep's process and pytest's drew
    different arms for one index until draw_arms pinned that pool
    (benign_arms._without_local_constants). The Hypothesis internal it pins
    must exist, or the pin does nothing."""
    from hypothesis.internal.conjecture import providers

    assert callable(providers._get_local_constants)
    assert hasattr(providers, "CONSTANTS_CACHE")
    bare = _drawn_in_a_process("pass")
    loaded = _drawn_in_a_process(
        "import conformance.suite.plugin, conformance.cases, "
        "reference_impl.benign_harness"
    )
    assert bare == loaded


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d.update(model="nine_axis"), "unknown model"),
        (lambda d: d.update(cmd_cycle_ms=11), "cmd_cycle_ms = 11"),
        (lambda d: d.update(feedback_noise_rad=math.inf), "feedback_noise_rad"),
        (lambda d: d.update(state_lag_cycles=5), "state_lag_cycles = 5"),
        (lambda d: d.pop("home"), "missing ['home']"),
        (lambda d: d.update(home=[0.0]), "need"),
    ],
)
def test_a_bad_configuration_is_refused_with_a_message(edit, message) -> None:
    data = json.loads(ba.draw_arms(1, 1)[0].to_json())
    edit(data)
    with pytest.raises(ba.ConfigError, match=message.replace("[", r"\[")):
        ba.BenignArm.from_json(json.dumps(data))


def test_not_json_is_refused() -> None:
    with pytest.raises(ba.ConfigError, match="not JSON"):
        ba.BenignArm.from_json("{model: six_axis")


def test_the_profile_declares_the_noise_and_the_queue() -> None:
    arm = ba.draw_arms(2, 1)[0]
    text = ba.profile_toml(arm)
    assert f"queue_depth = {arm.queue_depth}\n" in text
    declared = max(arm.feedback_noise_rad, ba.DEFAULT_NOISE_DECLARED_RAD)
    assert f"feedback_noise = {declared!r}\n" in text


@pytest.mark.parametrize(
    ("accused", "n", "upper"),
    [
        (0, 200, 1.0 - 0.05 ** (1 / 200)),  # about 3/n: the rule of three
        (0, 1, 0.95),
        (1, 10, 0.3941633),  # scipy.stats.beta.ppf(0.95, 2, 9)
        (10, 10, 1.0),
    ],
)
def test_clopper_pearson_upper_bound(accused: int, n: int, upper: float) -> None:
    assert _SWEEP.clopper_pearson_upper(accused, n) == pytest.approx(upper, abs=1e-6)


@given(accused=st.integers(0, 50), extra=st.integers(1, 200))
def test_the_bound_lies_above_the_rate(accused: int, extra: int) -> None:
    n = accused + extra
    assert accused / n <= _SWEEP.clopper_pearson_upper(accused, n) <= 1.0


def test_the_harness_refuses_a_bad_config_in_one_line(tmp_path, capsys) -> None:
    from reference_impl.benign_harness import main

    assert main(["serve", "--config", "{", "--dir", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--config: not JSON" in err
    assert not (tmp_path / "target.txt").exists()


def test_an_accusation_is_printed_with_the_commands_that_rerun_it(tmp_path) -> None:
    from reference_impl.benign_harness import (
        Accusation,
        ServedBenignArm,
        SuiteOutcome,
        render_outcome,
    )

    arm = ba.draw_arms(5, 1)[0]
    served = ServedBenignArm(arm, tmp_path / "arm")
    report = served.folder / "report"
    command = served.suite_command(9, report)
    rerun = f"jara-conform run --target-file {report / 'target.txt'} --rules X.1"
    outcome = SuiteOutcome(
        1, [Accusation("X.1", "fail", "bad", rerun)], 1.0, report, command
    )
    text = render_outcome(served, outcome)
    assert arm.describe() in text and "ACCUSED X.1 (fail): bad" in text
    assert f"--target-file {served.target_file} --rules X.1" in text
    assert arm.to_json() in text  # the serve command, exactly as drawn
    assert "--seed 9" in text and "--allow-invalid-motions" in text
