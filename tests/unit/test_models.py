"""The arm models: names, errors, limits as declared, gripper, figures."""

from __future__ import annotations

import functools
import itertools
import math
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reference_impl.kinematics import Kinematics
from reference_impl.models import (
    BASE_LINK,
    DEFAULT_MODEL,
    FLANGE_LINK,
    GRIPPER_JOINT,
    MODEL_NAMES,
    ArmModel,
    ModelError,
    load_model,
)

EXPECTED = {  # name: (axis count, kinds as letters, task)
    "six_axis": (6, "RRRRRR", "full"),
    "one_axis": (1, "P", "x"),
    "two_axis": (2, "PP", "xy"),
    "three_axis": (3, "PPP", "xyz"),
    "scara4": (4, "RRPR", "scara"),
    "five_axis": (5, "RRRRR", "position_approach"),
    "seven_axis": (7, "RRRRRRR", "full_elbow"),
}
KIND_LETTER = {"revolute": "R", "prismatic": "P"}


@functools.cache
def _kin(name: str) -> Kinematics:
    return Kinematics(load_model(name))


def test_names_and_default() -> None:
    assert MODEL_NAMES == tuple(EXPECTED)
    assert DEFAULT_MODEL == "six_axis"
    assert load_model().name == "six_axis"


@pytest.mark.parametrize("bad", ["", "six-axis", "SIX_AXIS", "eight_axis"])
def test_unknown_model_is_a_clear_error(bad: str) -> None:
    with pytest.raises(ModelError) as info:
        load_model(bad)
    message = str(info.value)
    assert repr(bad) in message
    assert all(name in message for name in MODEL_NAMES)
    assert isinstance(info.value, ValueError)


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_axes_task_and_strings(name: str) -> None:
    axes, kinds, task = EXPECTED[name]
    m = load_model(name)
    assert m.axis_num == axes
    assert m.joint_names == tuple(f"joint{i}" for i in range(1, axes + 1))
    assert "".join(KIND_LETTER[k] for k in m.joint_kinds) == kinds
    assert m.task == task
    assert m.manufacturer.strip() and m.type_name.strip()
    assert m.urdf_path.is_file()


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_urdf_limits_load_as_declared(name: str) -> None:
    m = load_model(name)
    declared = {
        j.get("name"): j.find("limit")
        for j in ET.parse(m.urdf_path).getroot().iter("joint")
        if j.find("limit") is not None
    }
    for i, jn in enumerate(m.joint_names):
        lim = declared[jn]
        assert m.lower[i] == float(lim.get("lower"))
        assert m.upper[i] == float(lim.get("upper"))
        assert m.max_speed[i] == float(lim.get("velocity"))
    # Pinocchio, reading the same file on its own, agrees
    pm = pin.buildModelFromUrdf(str(m.urdf_path))
    for i, jn in enumerate(m.joint_names):
        iq = pm.idx_qs[pm.getJointId(jn)]
        assert pm.lowerPositionLimit[iq] == pytest.approx(m.lower[i], abs=1e-12)
        assert pm.upperPositionLimit[iq] == pytest.approx(m.upper[i], abs=1e-12)
        assert pm.velocityLimit[iq] == pytest.approx(m.max_speed[i], abs=1e-12)
    links = {ln.get("name") for ln in ET.parse(m.urdf_path).getroot().iter("link")}
    assert {BASE_LINK, FLANGE_LINK} <= links


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_gripper_default_and_removed(name: str) -> None:
    with_gripper = load_model(name)
    g = with_gripper.gripper
    assert g is not None
    assert g.joint_name == GRIPPER_JOINT
    assert g.closed_m == 0.0 and g.open_m == pytest.approx(0.04)
    assert g.max_speed_m_s > 0 and g.min_accel_time_s > 0
    without = load_model(name, gripper=False)
    assert without.gripper is None
    # the gripper does not count as an arm axis
    assert without.axis_num == with_gripper.axis_num
    assert without.joint_names == with_gripper.joint_names


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_gripper_does_not_move_the_flange(name: str) -> None:
    m = load_model(name)
    pm = pin.buildModelFromUrdf(str(m.urdf_path))
    data = pm.createData()
    fid = pm.getFrameId(FLANGE_LINK)
    grip = pm.idx_qs[pm.getJointId(GRIPPER_JOINT)]
    q = pin.neutral(pm)
    poses = []
    for opening in (m.gripper.closed_m, m.gripper.open_m):
        q[grip] = opening
        pin.framesForwardKinematics(pm, data, q)
        poses.append(data.oMf[fid].homogeneous.copy())
    np.testing.assert_array_equal(poses[0], poses[1])


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_quick_drives_and_home_away_from_singularities(name: str) -> None:
    m = load_model(name)
    for kind, v in zip(m.joint_kinds, m.max_speed, strict=True):
        if kind == "revolute":
            assert 1.5 <= v <= 4.0
        else:
            assert 0.2 <= v <= 2.0
    assert 0.05 <= m.min_accel_time_s <= 0.15
    assert 0.05 <= m.min_accel_time_cartesian_s <= 0.15
    assert all(v > 0 for v in m.max_speed_cartesian)
    assert all(lo < h < up for lo, h, up in zip(m.lower, m.home, m.upper, strict=True))
    jac = _kin(name).jacobian(m.home)
    assert np.linalg.matrix_rank(jac, tol=1e-3) == min(m.axis_num, 6)


def _in_box(m: ArmModel, p: np.ndarray) -> bool:
    return all(lo <= v <= up for v, (lo, up) in zip(p, m.cartesian_box, strict=True))


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_cartesian_box_holds_the_limit_corners(name: str) -> None:
    m = load_model(name)
    kin = _kin(name)
    # every combination of joint limits (plus home) lands inside the box
    for corner in itertools.product(*zip(m.lower, m.upper, strict=True)):
        assert _in_box(m, kin.fk(corner)[:3, 3]), corner
    assert _in_box(m, kin.fk(m.home)[:3, 3])


@pytest.mark.parametrize("name", MODEL_NAMES)
@settings(max_examples=60, deadline=None, derandomize=True)
@given(data=st.data())
def test_cartesian_box_holds_the_workspace(name: str, data: st.DataObject) -> None:
    m = load_model(name)
    q = [
        data.draw(st.floats(lo, up, allow_nan=False))
        for lo, up in zip(m.lower, m.upper, strict=True)
    ]
    p = _kin(name).fk(q)[:3, 3]
    assert _in_box(m, p), (q, p.tolist())


def test_models_are_frozen_and_finite() -> None:
    m = load_model()
    with pytest.raises(AttributeError):
        m.name = "other"  # type: ignore[misc]
    numbers = [*m.lower, *m.upper, *m.max_speed, *m.home, *m.max_speed_cartesian]
    assert all(math.isfinite(v) for v in numbers)
