"""Built-in and vendor profiles, and the messages for a bad profile file."""

from __future__ import annotations

from pathlib import Path

import pytest

from conformance.spec.profile import (
    BUILTIN_PROFILES,
    DEFAULT_FEEDBACK_NOISE_RAD,
    DEFAULT_MAX_STEP_RAD,
    DEFAULT_SPEED_RATIO_CAP_PERCENT,
    ProfileError,
    load_profile,
)
from conformance.spec.vocabulary import ALL_OPERATIONS, MIDDLE_OPERATIONS

EXAMPLE = Path(__file__).resolve().parents[2] / "conformance/spec/profiles/example.toml"


def test_default_is_full_and_requires_everything() -> None:
    profile = load_profile(None)
    assert profile.name == "full" and profile.source == "built-in"
    assert profile.optional_operations == frozenset()
    assert not any(profile.is_optional(op) for op in ALL_OPERATIONS)
    assert profile.interfaces == {"common", "middle"} and not profile.data_ports
    assert profile.feedback_noise == DEFAULT_FEEDBACK_NOISE_RAD
    assert profile.cmd_cycle_unit_s == 1e-3
    assert profile.queue_depth is None
    env = profile.envelope
    assert env.joint_box is None and env.workspace_box is None
    assert env.speed_ratio_cap_percent == DEFAULT_SPEED_RATIO_CAP_PERCENT == 20
    assert env.max_step_rad == DEFAULT_MAX_STEP_RAD == 0.2


def test_builtins() -> None:
    assert BUILTIN_PROFILES == ("full", "no-gripper", "joint-only", "servo-level")
    assert load_profile("no-gripper").optional_operations == {
        "openGripper",
        "closeGripper",
        "moveGripper",
    }
    joint_only = load_profile("joint-only").optional_operations
    assert len(joint_only) == 18 and joint_only <= set(MIDDLE_OPERATIONS)
    assert (
        "movePTPJointAbs" not in joint_only and "getFeedbackPosCartesian" in joint_only
    )
    servo = load_profile("servo-level")
    assert servo.interfaces == {"common"} and servo.data_ports and not servo.has_middle


def test_the_shipped_example_loads() -> None:
    profile = load_profile(str(EXAMPLE))
    assert profile.name == "example-six-axis" and profile.source == str(EXAMPLE)
    assert {"openGripper", "setControlPointOffset"} <= profile.optional_operations
    assert profile.needs_operator("COMMON.ALARM.1")
    assert not profile.needs_operator("COMMON.ALARM.2")
    assert profile.queue_depth == 32 and profile.feedback_noise == 1e-5
    assert len(profile.envelope.joint_box) == 6
    assert profile.envelope.workspace_box[2] == (0.1, 0.6)
    assert profile.envelope.speed_ratio_cap_percent == 25
    assert profile.to_json()["optional"] == sorted(profile.optional_operations)


def write(tmp_path: Path, text: str) -> str:
    path = tmp_path / "arm.toml"
    path.write_text(text, encoding="utf-8")
    return str(path)


def test_a_minimal_file_extends_full_and_takes_its_stem_as_name(tmp_path) -> None:
    profile = load_profile(write(tmp_path, 'cmd_cycle_unit = "us"\n'))
    assert profile.name == "arm" and profile.cmd_cycle_unit_s == 1e-6
    assert profile.optional_operations == frozenset()


def test_operator_globs(tmp_path) -> None:
    profile = load_profile(write(tmp_path, 'operator_rules = ["MID.MOVE.*"]\n'))
    assert profile.needs_operator("MID.MOVE.2")
    assert not profile.needs_operator("MID.FLOW.1")


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("name = \n", "not valid TOML.*line 1"),
        ('colour = "red"\n', "unknown key 'colour'"),
        ("[envelope]\nmax_speed = 1\n", "unknown key 'envelope.max_speed'"),
        (
            'optional_operations = ["goHome", "getFeedbackPosdoint"]\n',
            "getFeedbackPosdoint",
        ),
        ('optional_operations = "goHome"\n', "optional_operations must be a list"),
        ("queue_depth = 2.5\n", "queue_depth must be an integer"),
        ("queue_depth = 0\n", "queue_depth must be >= 1"),
        ('feedback_noise = "small"\n', "feedback_noise must be a number"),
        ("data_ports = 1\n", "data_ports must be true or false"),
        ('cmd_cycle_unit = "ns"\n', "cmd_cycle_unit must be one of ms, us, s"),
        ('extends = "everything"\n', "extends must name a built-in"),
        ('interfaces = ["middle"]\n', "interfaces must be"),
        ('operator_rules = ["NOPE.*"]\n', "matches no rule id"),
        ("[envelope]\nspeed_ratio_cap_percent = 150\n", "1 to 100"),
        ("[envelope]\nmax_step_rad = -1\n", "must be positive"),
        ("[envelope]\njoint_box = [[1.0, -1.0]]\n", r"joint_box\[0\]"),
        (
            "[envelope]\njoint_box = [[0.0]]\n",
            r"joint_box\[0\] must be \[lower, upper\]",
        ),
        ("[envelope]\nworkspace_box = [[0, 1], [0, 1]]\n", "three ranges"),
    ],
)
def test_bad_files_get_one_clear_line(tmp_path, text: str, message: str) -> None:
    with pytest.raises(ProfileError, match=message) as caught:
        load_profile(write(tmp_path, text))
    assert "\n" not in str(caught.value)
    assert "arm.toml" in str(caught.value)


def test_unknown_name_lists_the_builtins(tmp_path) -> None:
    with pytest.raises(ProfileError, match="full, no-gripper, joint-only, servo-level"):
        load_profile("half")


def test_unreadable_file(tmp_path) -> None:
    with pytest.raises(ProfileError, match="cannot be read"):
        load_profile(str(tmp_path))  # a folder
    bad = tmp_path / "latin1.toml"
    bad.write_bytes(b'name = "\xe9"\n')
    with pytest.raises(ProfileError, match="cannot be read"):
        load_profile(str(bad))
