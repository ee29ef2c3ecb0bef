"""Kinematics of every model: FK/IK round trips, branches, swivel, errors."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reference_impl.kinematics import (
    ELBOW_DOWN,
    SHOULDER_BACK,
    WRIST_FLIP,
    Kinematics,
)
from reference_impl.models import MODEL_NAMES, load_model

ROUND_TRIP_TOLERANCE = 1e-6  # m and rad, on the controlled components
EXACT_TOLERANCE = 1e-9  # the closed forms are refined to this
# A configuration this close (in rad) to a branch boundary is not "generic".
BOUNDARY_MARGIN_RAD = 0.05
# Generic poses whose eight branches all lie inside the joint limits.
GENERIC_Q = {
    "six_axis": [0.3, -0.3, -1.0, 0.5, 0.8, 0.3],
    "seven_axis": [0.4, 0.5, 0.3, 1.1, 0.4, 0.9, 0.2],
}
HYPOTHESIS = settings(max_examples=40, deadline=None, derandomize=True)


@functools.cache
def kin(name: str) -> Kinematics:
    return Kinematics(load_model(name))


def joint_vectors(name: str, margin: float = 0.01) -> st.SearchStrategy:
    """Configurations strictly inside the limits (margin: fraction of span)."""
    m = load_model(name)
    return st.tuples(
        *(
            st.floats(lo + margin * (up - lo), up - margin * (up - lo))
            for lo, up in zip(m.lower, m.upper, strict=True)
        )
    ).map(np.array)


def assert_reaches(k: Kinematics, q: np.ndarray, target: np.ndarray, tol: float):
    assert q is not None
    assert k.within_limits(q), q
    pos, rot = k.task_error(target, k.fk(q))
    assert pos <= tol and rot <= tol, (pos, rot)


def wrapped(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


# ------------------------------------------------------------------ FK, J
@pytest.mark.parametrize("name", MODEL_NAMES)
def test_fk_is_a_rigid_transform_and_jacobian_matches_it(name: str) -> None:
    k = kin(name)
    q = np.array(load_model(name).home)
    t = k.fk(q)
    assert t.shape == (4, 4)
    np.testing.assert_allclose(t[3], [0, 0, 0, 1])
    np.testing.assert_allclose(t[:3, :3].T @ t[:3, :3], np.eye(3), atol=1e-12)
    jac = k.jacobian(q)
    assert jac.shape == (6, k.n)
    step = 1e-6
    for i in range(k.n):
        dq = np.zeros(k.n)
        dq[i] = step
        hi, lo = k.fk(q + dq), k.fk(q - dq)
        np.testing.assert_allclose(
            (hi[:3, 3] - lo[:3, 3]) / (2 * step), jac[:3, i], atol=1e-6
        )
        # angular part: world-frame rotation rate
        w = hi[:3, :3] @ lo[:3, :3].T
        omega = np.array([w[2, 1] - w[1, 2], w[0, 2] - w[2, 0], w[1, 0] - w[0, 1]])
        np.testing.assert_allclose(omega / (4 * step), jac[3:, i], atol=1e-6)


@pytest.mark.parametrize("bad", [[0.0] * 5, [0.0] * 7, [0.0, 0, 0, 0, 0, math.nan]])
def test_fk_refuses_bad_joint_vectors_clearly(bad: list[float]) -> None:
    with pytest.raises(ValueError, match="joint values|finite"):
        kin("six_axis").fk(bad)


def test_ik_refuses_a_malformed_target_clearly() -> None:
    k = kin("six_axis")
    with pytest.raises(ValueError, match="4x4"):
        k.ik(np.eye(3), k.model.home)
    with pytest.raises(ValueError, match="finite"):
        k.ik(np.full((4, 4), math.inf), k.model.home)


# ------------------------------------------------------------- round trips
@pytest.mark.parametrize("name", MODEL_NAMES)
@HYPOTHESIS
@given(data=st.data())
def test_round_trip_from_home(name: str, data: st.DataObject) -> None:
    k = kin(name)
    q = data.draw(joint_vectors(name))
    target = k.fk(q)
    assert_reaches(k, k.ik(target, k.model.home), target, ROUND_TRIP_TOLERANCE)


@pytest.mark.parametrize("name", MODEL_NAMES)
@HYPOTHESIS
@given(data=st.data())
def test_round_trip_seeded_at_the_answer_returns_it(name: str, data: st.DataObject):
    k = kin(name)
    q = data.draw(joint_vectors(name))
    target = k.fk(q)
    solution = k.ik(target, q)
    assert_reaches(k, solution, target, EXACT_TOLERANCE)
    # nearest the seed: the seed itself solves the target
    np.testing.assert_allclose(solution, q, atol=1e-6)
    # deterministic
    np.testing.assert_array_equal(solution, k.ik(target, q))


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_nearby_seed_gives_the_nearby_solution(name: str) -> None:
    k = kin(name)
    home = np.array(k.model.home)
    nudged = home + 0.02 * np.sign(np.array(k.model.upper) - home)
    if name == "five_axis":
        nudged[4] = home[4]  # the roll is not controlled: it keeps the seed's
    target = k.fk(nudged)
    solution = k.ik(target, home, elbow=k.elbow(nudged))
    np.testing.assert_allclose(solution, nudged, atol=1e-6)


# ---------------------------------------------------------------- branches
@pytest.mark.parametrize("name", ["six_axis", "seven_axis"])
@pytest.mark.parametrize("flag", range(8))
def test_every_branch_of_a_generic_pose(name: str, flag: int) -> None:
    k = kin(name)
    q = np.array(GENERIC_Q[name])
    target = k.fk(q)
    swivel = k.elbow(q)
    solution = k.ik(target, k.model.home, struct_flag=flag, elbow=swivel)
    assert_reaches(k, solution, target, EXACT_TOLERANCE)
    assert k.struct_flag(solution) == flag
    if name == "seven_axis":
        assert abs(wrapped(k.elbow(solution) - swivel)) < EXACT_TOLERANCE


@pytest.mark.parametrize("name", ["six_axis", "seven_axis"])
def test_branches_are_distinct_postures(name: str) -> None:
    k = kin(name)
    q = GENERIC_Q[name]
    target, swivel = k.fk(q), k.elbow(q)
    solutions = [
        k.ik(target, k.model.home, struct_flag=f, elbow=swivel) for f in range(8)
    ]
    for i in range(8):
        for j in range(i):
            assert np.linalg.norm(solutions[i] - solutions[j]) > 0.1


def _generic(k: Kinematics, q: np.ndarray) -> bool:
    """True unless q is near a branch boundary, where the flag is undecided."""
    if k.model.task == "full":
        six = k._closed  # noqa: SLF001 - the boundary quantities of its flags
        wrist = k.joint_origins(q)[4]
        ahead = wrist[0] * math.cos(q[0]) + wrist[1] * math.sin(q[0])
        return (
            abs(ahead) > 0.02
            and abs(math.cos(q[2] - six.phi)) > math.sin(BOUNDARY_MARGIN_RAD)
            and abs(math.sin(q[4])) > math.sin(BOUNDARY_MARGIN_RAD)
        )
    return (
        abs(math.sin(q[1])) > math.sin(BOUNDARY_MARGIN_RAD)
        and abs(q[3]) > BOUNDARY_MARGIN_RAD
        and abs(math.sin(q[5])) > math.sin(BOUNDARY_MARGIN_RAD)
    )


@pytest.mark.parametrize("name", ["six_axis", "seven_axis"])
@HYPOTHESIS
@given(data=st.data())
def test_requested_branch_is_the_one_returned(name: str, data: st.DataObject):
    k = kin(name)
    q = data.draw(joint_vectors(name))
    flag = data.draw(st.integers(0, 7))
    target = k.fk(q)
    own = k.ik(target, k.model.home, struct_flag=k.struct_flag(q), elbow=k.elbow(q))
    if _generic(k, q):
        # q's own posture is always possible: q itself is one
        assert_reaches(k, own, target, EXACT_TOLERANCE)
        assert k.struct_flag(own) == k.struct_flag(q)
    other = k.ik(target, k.model.home, struct_flag=flag, elbow=k.elbow(q))
    if other is not None:
        assert_reaches(k, other, target, EXACT_TOLERANCE)
        if _generic(k, other):
            assert k.struct_flag(other) == flag


def test_struct_flag_bits_of_known_postures() -> None:
    six = kin("six_axis")
    home = np.array(six.model.home)
    assert six.struct_flag(home) == 0
    flipped = home.copy()
    flipped[4] = -flipped[4]
    assert six.struct_flag(flipped) == WRIST_FLIP
    folded = np.array([0.0, 1.2, -2.2, 0.0, 1.0, 0.0])  # forearm folded under
    assert six.struct_flag(folded) == ELBOW_DOWN
    leaning_back = np.array([0.0, -1.2, -0.5, 0.0, 1.0, 0.0])  # wrist behind axis 1
    assert six.struct_flag(leaning_back) & SHOULDER_BACK
    seven = kin("seven_axis")
    q = np.array(seven.model.home)
    assert seven.struct_flag(q) == 0
    q[1], q[3], q[5] = -q[1], -q[3], -q[5]
    assert seven.struct_flag(q) == SHOULDER_BACK | ELBOW_DOWN | WRIST_FLIP
    for name in ("one_axis", "two_axis", "three_axis", "scara4", "five_axis"):
        k = kin(name)
        assert k.struct_flag(k.model.home) == 0
        assert k.elbow(k.model.home) == 0.0


# ------------------------------------------------------------------ swivel
@pytest.mark.parametrize("swivel", [-2.5, -1.0, -0.3, 0.0, 0.4, 1.2, 2.8])
def test_seven_axis_honours_the_swivel_angle(swivel: float) -> None:
    k = kin("seven_axis")
    target = k.fk(GENERIC_Q["seven_axis"])
    solution = k.ik(target, k.model.home, elbow=swivel)
    assert_reaches(k, solution, target, EXACT_TOLERANCE)
    assert abs(wrapped(k.elbow(solution) - swivel)) < EXACT_TOLERANCE


def test_seven_axis_swivel_reference_is_elbow_up() -> None:
    k = kin("seven_axis")
    q = np.array([0.0, 0.5, 0.0, 1.2, 0.0, 0.9, 0.0])  # arm in the XZ plane
    assert k.elbow(q) == pytest.approx(0.0, abs=1e-12)
    elbow_z, wrist_z = k.joint_origins(q)[3][2], k.joint_origins(q)[5][2]
    assert elbow_z > wrist_z  # the elbow is above the shoulder-wrist line
    q[2] = 0.5  # turning J3 swings the elbow about the upper arm
    assert abs(k.elbow(q)) > 0.1


@HYPOTHESIS
@given(data=st.data())
def test_seven_axis_swivel_round_trip(data: st.DataObject) -> None:
    k = kin("seven_axis")
    q = data.draw(joint_vectors("seven_axis"))
    target = k.fk(q)
    solution = k.ik(target, k.model.home, elbow=k.elbow(q))
    assert_reaches(k, solution, target, EXACT_TOLERANCE)
    assert abs(wrapped(k.elbow(solution) - k.elbow(q))) < 1e-6


def test_elbow_is_ignored_up_to_six_axes() -> None:
    for name in ("six_axis", "five_axis", "scara4", "three_axis"):
        k = kin(name)
        target = k.fk(k.model.home)
        np.testing.assert_array_equal(
            k.ik(target, k.model.home), k.ik(target, k.model.home, elbow=2.0)
        )


def test_struct_flag_is_ignored_without_branches() -> None:
    for name in ("one_axis", "two_axis", "three_axis", "scara4", "five_axis"):
        k = kin(name)
        target = k.fk(k.model.home)
        np.testing.assert_array_equal(
            k.ik(target, k.model.home),
            k.ik(target, k.model.home, struct_flag=7),
        )


# ------------------------------------------------------------- unreachable
def _pose_at(x: float, y: float, z: float) -> np.ndarray:
    t = np.eye(4)
    t[:3, 3] = [x, y, z]
    return t


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_a_pose_out_of_reach_is_none(name: str) -> None:
    k = kin(name)
    far = k.fk(k.model.home)
    far[:3, 3] += [3.0, 3.0, 3.0]
    assert k.ik(far, k.model.home) is None


@pytest.mark.parametrize(
    ("name", "target"),
    [
        ("one_axis", _pose_at(0.65, 0.0, 0.1)),  # just past J1's upper limit
        ("two_axis", _pose_at(0.3, -0.01, 0.15)),
        ("three_axis", _pose_at(0.3, 0.2, 0.45)),
        ("scara4", _pose_at(0.2, 0.0, 0.4)),  # above the quill's top
    ],
)
def test_a_pose_beyond_the_joint_limits_is_none(name: str, target) -> None:
    k = kin(name)
    assert k.ik(target, k.model.home) is None


def test_five_axis_refuses_an_approach_out_of_the_arm_plane() -> None:
    k = kin("five_axis")
    target = k.fk(k.model.home)  # arm in the XZ plane, tool tilted in it
    target[:3, :3] = np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0]]) @ target[:3, :3]
    assert k.ik(target, k.model.home) is None


def test_six_axis_impossible_posture_is_none() -> None:
    k = kin("six_axis")
    # far out in front: the back-shoulder postures cannot reach it
    target = k.fk([0.0, 0.9, 0.3, 0.0, 0.5, 0.0])
    assert k.ik(target, k.model.home) is not None
    assert k.ik(target, k.model.home, struct_flag=SHOULDER_BACK) is None


# -------------------------------------------------------------- task error
def test_task_error_counts_the_controlled_components_only() -> None:
    base = np.eye(4)
    moved = np.eye(4)
    moved[:3, 3] = [0.0, 0.0, 0.3]
    turn = np.eye(4)
    turn[:3, :3] = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]])  # 90 deg about Z
    tilt = np.eye(4)
    tilt[:3, :3] = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]])  # 90 deg about X
    assert kin("two_axis").task_error(base, moved) == (0.0, 0.0)
    assert kin("three_axis").task_error(base, moved) == pytest.approx((0.3, 0.0))
    assert kin("three_axis").task_error(base, turn) == (0.0, 0.0)
    scara = kin("scara4")
    assert scara.task_error(base, turn) == pytest.approx((0.0, math.pi / 2))
    assert scara.task_error(base, tilt) == pytest.approx((0.0, 0.0))
    five = kin("five_axis")
    assert five.task_error(base, turn) == pytest.approx((0.0, 0.0))  # about tool Z
    assert five.task_error(base, tilt) == pytest.approx((0.0, math.pi / 2))
    assert kin("six_axis").task_error(base, turn) == pytest.approx((0.0, math.pi / 2))
    assert kin("one_axis").task_error(base, moved) == (0.0, 0.0)


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_a_rotation_rounded_to_the_spec_tolerance_is_still_solved(name: str):
    k = kin(name)
    target = np.round(k.fk(GENERIC_Q.get(name, k.model.home)), 7)
    given = target.copy()
    solution = k.ik(target, k.model.home)
    np.testing.assert_array_equal(target, given)  # the caller's pose untouched
    assert_reaches(k, solution, target, ROUND_TRIP_TOLERANCE)


def test_ik_accepts_a_3x4_hg_matrix() -> None:
    k = kin("six_axis")
    target = k.fk(GENERIC_Q["six_axis"])
    np.testing.assert_array_equal(
        k.ik(target[:3], k.model.home), k.ik(target, k.model.home)
    )


@HYPOTHESIS
@given(data=st.data())
def test_six_axis_bits_mean_what_they_say(data: st.DataObject) -> None:
    k = kin("six_axis")
    q = data.draw(joint_vectors("six_axis"))
    if not _generic(k, q):
        return
    o = k.joint_origins(q)
    shoulder, elbow, wrist = o[1], o[2], o[4]
    flag = k.struct_flag(q)
    heading = np.array([math.cos(q[0]), math.sin(q[0]), 0.0])
    assert bool(flag & SHOULDER_BACK) == (wrist @ heading < 0)
    # in the arm plane, with the wrist ahead: is the elbow left of (above) S->W?
    ahead = np.append(wrist[:2], 0.0) / np.linalg.norm(wrist[:2])
    d, e = wrist - shoulder, elbow - shoulder
    above = (d @ ahead) * e[2] - d[2] * (e @ ahead) > 0
    assert bool(flag & ELBOW_DOWN) == (not above)
    assert bool(flag & WRIST_FLIP) == (math.sin(q[4]) < 0)
