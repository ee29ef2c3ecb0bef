"""The strategies are right about validity: valid draws satisfy the spec's
conditions inside the caller's bounds, each invalid draw breaks exactly the
condition its kind names, values marshal as the IDL types, and shrinking
finds simple examples."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, find, given, settings
from hypothesis import strategies as st

from conformance.spec import strategies as S
from conformance.spec.strategies import Invalid, InvalidKind
from conformance.spec.tolerances import ORTHONORMAL_TOLERANCE

FAST = settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
# Tighter than the spec's 1e-6: what a freshly built rotation must meet.
BUILT_ROTATION_TOLERANCE = 1e-12

BOX = [(-1.0, 2.0), (0.5, 1.5), (-3.0, -2.0), (0.0, 0.0)]
BOUNDS = [(-3.0, 3.0), (0.0, 0.5), (-2.0, -1.0)]
POSITION_BOX = ((-0.5, 0.5), (0.1, 0.2), (0.0, 1.0))
SPEED_UPPER = [1.5, 3.0, 0.25]


def inside(value: float, rng: tuple[float, float]) -> bool:
    return rng[0] <= value <= rng[1]


def valid_range(r: tuple[float, float], bound, min_width: float) -> bool:
    lower, upper = r
    return (
        math.isfinite(lower)
        and math.isfinite(upper)
        and bound[0] <= lower < upper <= bound[1]
        and upper - lower >= min_width * (1 - 1e-9)
    )


def orthonormality_errors(rotation) -> tuple[float, float]:
    """(max |RᵀR - I|, |det R - 1|): the spec's two measures (section 3)."""
    r = np.array(rotation, dtype=float)
    with np.errstate(invalid="ignore"):  # NaN/inf entries give NaN errors, by design
        return float(np.max(np.abs(r.T @ r - np.eye(3)))), float(
            abs(np.linalg.det(r) - 1)
        )


def spec_orthonormal(rotation) -> bool:
    gram, det = orthonormality_errors(rotation)
    # NaN compares false, so a matrix with NaN is never orthonormal.
    return gram <= ORTHONORMAL_TOLERANCE and det <= ORTHONORMAL_TOLERANCE


def rotation_of(hg) -> list[list[float]]:
    return [row[:3] for row in hg]


def kinds_of(table) -> st.SearchStrategy[InvalidKind]:
    return st.sampled_from(table)


# -- JointPos ------------------------------------------------------------------


@FAST
@given(S.valid_joint_pos(BOX))
def test_valid_joint_pos_inside_box(pos):
    assert len(pos) == len(BOX)
    assert all(type(v) is float and inside(v, r) for v, r in zip(pos, BOX, strict=True))


@FAST
@given(S.valid_joint_pos(BOX[:3], margin=0.1))
def test_valid_joint_pos_keeps_margin(pos):
    assert all(r[0] + 0.1 <= v <= r[1] - 0.1 for v, r in zip(pos, BOX[:3], strict=True))


@FAST
@given(st.data())
def test_invalid_joint_pos_breaks_only_its_kind(data):
    kind = data.draw(kinds_of(S.JOINT_POS_INVALID_KINDS))
    inv = data.draw(S.invalid_joint_pos(BOX, kinds=[kind]))
    assert inv.kind is kind
    n = len(BOX)
    if kind is InvalidKind.WRONG_LENGTH:
        assert len(inv.value) != n
        assert all(inside(v, BOX[i % n]) for i, v in enumerate(inv.value))
        return
    assert len(inv.value) == n
    bad = [i for i, v in enumerate(inv.value) if not math.isfinite(v)]
    assert len(bad) == 1
    v = inv.value[bad[0]]
    assert math.isnan(v) if kind is InvalidKind.NAN else math.isinf(v)
    assert f"axis {bad[0]}" in inv.reason
    assert all(inside(v, BOX[i]) for i, v in enumerate(inv.value) if i != bad[0])


@FAST
@given(S.joint_pos_outside(BOX))
def test_joint_pos_outside_one_axis_clearly(inv):
    assert inv.kind is InvalidKind.OUTSIDE_LIMITS
    out = [i for i, v in enumerate(inv.value) if not inside(v, BOX[i])]
    assert len(out) == 1
    (axis,) = out
    lower, upper = BOX[axis]
    v = inv.value[axis]
    assert math.isfinite(v)
    assert v >= upper + S.CLEAR_GAP_RAD_OR_M or v <= lower - S.CLEAR_GAP_RAD_OR_M
    assert f"axis {axis}" in inv.reason


# -- LimitSeq / LimitValue -----------------------------------------------------


@FAST
@given(S.valid_limit_seq(BOUNDS))
def test_valid_limit_seq_sub_ranges(limits):
    assert len(limits) == len(BOUNDS)
    assert all(
        valid_range(r, b, S.LIMIT_MIN_WIDTH_RAD_OR_M)
        for r, b in zip(limits, BOUNDS, strict=True)
    )


@FAST
@given(st.data())
def test_valid_limit_seq_containing_a_point(data):
    point = data.draw(S.valid_joint_pos(BOUNDS))
    limits = data.draw(S.valid_limit_seq(BOUNDS, min_width=0.2, containing=point))
    for r, b, p in zip(limits, BOUNDS, point, strict=True):
        assert valid_range(r, b, 0.2)
        assert r[0] <= p <= r[1]


@FAST
@given(st.data())
def test_invalid_limit_seq_breaks_only_its_kind(data):
    kind = data.draw(kinds_of(S.LIMIT_SEQ_INVALID_KINDS))
    inv = data.draw(S.invalid_limit_seq(BOUNDS, kinds=[kind]))
    assert inv.kind is kind
    n = len(BOUNDS)
    w = S.LIMIT_MIN_WIDTH_RAD_OR_M
    if kind is InvalidKind.WRONG_LENGTH:
        assert len(inv.value) != n
        assert all(valid_range(r, BOUNDS[i % n], w) for i, r in enumerate(inv.value))
        return
    assert len(inv.value) == n
    bad = [i for i, r in enumerate(inv.value) if not valid_range(r, BOUNDS[i], w)]
    assert len(bad) == 1
    lower, upper = inv.value[bad[0]]
    assert f"axis {bad[0]}" in inv.reason
    if kind is InvalidKind.NAN:
        assert math.isnan(lower) or math.isnan(upper)
    else:
        assert math.isfinite(lower) and math.isfinite(upper)
        assert valid_range((upper, lower), BOUNDS[bad[0]], w)  # swapped, clear gap


@FAST
@given(S.valid_limit_value((-0.2, 0.8), containing=0.75))
def test_valid_limit_value(r):
    assert valid_range(r, (-0.2, 0.8), S.LIMIT_MIN_WIDTH_RAD_OR_M)
    assert r[0] <= 0.75 <= r[1]


@FAST
@given(S.invalid_limit_value((-0.2, 0.8)))
def test_invalid_limit_value(inv):
    lower, upper = inv.value
    if inv.kind is InvalidKind.NAN:
        assert math.isnan(lower) or math.isnan(upper)
    else:
        assert inv.kind is InvalidKind.LOWER_ABOVE_UPPER
        assert lower - upper >= S.LIMIT_MIN_WIDTH_RAD_OR_M * (1 - 1e-9)
        assert inside(lower, (-0.2, 0.8)) and inside(upper, (-0.2, 0.8))


# -- rotations and HgMatrix ----------------------------------------------------


@settings(max_examples=200, deadline=None)
@given(S.valid_rotation())
def test_valid_rotation_orthonormal(r):
    gram, det = orthonormality_errors(r)
    assert gram <= BUILT_ROTATION_TOLERANCE and det <= BUILT_ROTATION_TOLERANCE


@FAST
@given(S.valid_rotation(max_angle_rad=0.3))
def test_valid_rotation_respects_max_angle(r):
    gram, det = orthonormality_errors(r)
    assert gram <= BUILT_ROTATION_TOLERANCE and det <= BUILT_ROTATION_TOLERANCE
    trace = r[0][0] + r[1][1] + r[2][2]
    angle = math.acos(max(-1.0, min(1.0, (trace - 1) / 2)))
    assert angle <= 0.3 + 1e-9


def test_valid_rotation_covers_large_angles():
    # Uniform on SO(3): angles near pi must turn up (a bias toward identity
    # would test only small rotations).
    find(
        S.valid_rotation(),
        lambda r: (r[0][0] + r[1][1] + r[2][2] - 1) / 2 < -0.9,
        settings=settings(max_examples=2000, deadline=None),
    )


@FAST
@given(S.valid_hg_matrix(POSITION_BOX))
def test_valid_hg_matrix(hg):
    assert len(hg) == 3 and all(len(row) == 4 for row in hg)
    assert all(type(v) is float for row in hg for v in row)
    gram, det = orthonormality_errors(rotation_of(hg))
    assert gram <= BUILT_ROTATION_TOLERANCE and det <= BUILT_ROTATION_TOLERANCE
    assert all(inside(hg[i][3], POSITION_BOX[i]) for i in range(3))


@settings(max_examples=150, deadline=None)
@given(S.invalid_hg_matrix(POSITION_BOX))
def test_invalid_hg_matrix_fails_spec_test(inv):
    r = rotation_of(inv.value)
    assert not spec_orthonormal(r)
    assert all(inside(inv.value[i][3], POSITION_BOX[i]) for i in range(3))
    if inv.kind in (InvalidKind.NAN, InvalidKind.INF):
        bad = [v for row in r for v in row if not math.isfinite(v)]
        assert len(bad) == 1
        assert math.isnan(bad[0]) if inv.kind is InvalidKind.NAN else math.isinf(bad[0])
        return
    assert all(math.isfinite(v) for row in r for v in row)
    gram, det = orthonormality_errors(r)
    error = S.NON_ORTHONORMAL_MIN_ERROR * (1 - 1e-9)
    if inv.kind is InvalidKind.SCALED:
        assert gram >= error
    elif inv.kind is InvalidKind.SHEARED:
        assert gram >= error and det <= BUILT_ROTATION_TOLERANCE
    elif inv.kind is InvalidKind.REFLECTION:
        assert gram <= BUILT_ROTATION_TOLERANCE
        assert abs(np.linalg.det(np.array(r)) + 1) <= BUILT_ROTATION_TOLERANCE
    else:
        assert inv.kind is InvalidKind.SINGULAR
        assert abs(np.linalg.det(np.array(r))) <= BUILT_ROTATION_TOLERANCE
        assert any(v != 0 for row in r for v in row)


@FAST
@given(st.data())
def test_every_rotation_kind_is_drawn_as_named(data):
    kind = data.draw(kinds_of(S.ROTATION_INVALID_KINDS))
    inv = data.draw(S.invalid_rotation(kinds=[kind]))
    assert inv.kind is kind
    assert not spec_orthonormal(inv.value)


# -- speeds, times, ratios -----------------------------------------------------


@FAST
@given(S.valid_positive_seq(SPEED_UPPER))
def test_valid_positive_seq(seq):
    assert len(seq) == len(SPEED_UPPER)
    assert all(
        S.MIN_SPEED_FRACTION * u <= v <= u and v > 0
        for v, u in zip(seq, SPEED_UPPER, strict=True)
    )


@FAST
@given(st.data())
def test_invalid_positive_seq_breaks_only_its_kind(data):
    kind = data.draw(kinds_of(S.POSITIVE_SEQ_INVALID_KINDS))
    inv = data.draw(S.invalid_positive_seq(SPEED_UPPER, kinds=[kind]))
    n = len(SPEED_UPPER)

    def ok(v: float, i: int) -> bool:
        return 0 < v <= SPEED_UPPER[i % n]

    if kind is InvalidKind.WRONG_LENGTH:
        assert len(inv.value) != n
        assert all(ok(v, i) for i, v in enumerate(inv.value))
        return
    assert len(inv.value) == n
    bad = [i for i, v in enumerate(inv.value) if not ok(v, i)]
    assert len(bad) == 1
    v = inv.value[bad[0]]
    assert math.isnan(v) if kind is InvalidKind.NAN else v <= 0


@FAST
@given(S.valid_cartesian_speed((0.5, 2.0)))
def test_valid_cartesian_speed(speed):
    trans, rot = speed
    assert 0.5 * S.MIN_SPEED_FRACTION <= trans <= 0.5
    assert 2.0 * S.MIN_SPEED_FRACTION <= rot <= 2.0


@FAST
@given(S.invalid_cartesian_speed((0.5, 2.0)))
def test_invalid_cartesian_speed_one_component(inv):
    bad = [i for i, v in enumerate(inv.value) if not v > 0]
    assert len(bad) == 1
    v = inv.value[bad[0]]
    assert math.isnan(v) if inv.kind is InvalidKind.NAN else v <= 0
    assert ("translation", "rotation")[bad[0]] in inv.reason


@FAST
@given(S.valid_time_s(0.05, 2.0))
def test_valid_time(t):
    assert 0.05 <= t <= 2.0


@FAST
@given(S.invalid_time_s())
def test_invalid_time(inv):
    assert not inv.value > 0
    assert math.isnan(inv.value) == (inv.kind is InvalidKind.NAN)


@FAST
@given(S.time_below_minimum_s(0.2))
def test_time_below_minimum(inv):
    assert 0 < inv.value <= 0.2 * S.BELOW_MINIMUM_FRACTION


@FAST
@given(S.valid_speed_ratio(), S.valid_gripper_ratio(), S.invalid_ratio())
def test_ratios(speed, gripper, inv):
    assert 1 <= speed <= 100
    assert 0 <= gripper <= 100
    assert 100 < inv.value <= 2**32 - 1 and inv.kind is InvalidKind.ABOVE_100


def test_zero_speed_ratio_is_apart():
    assert find(S.zero_speed_ratio(), lambda v: True) == 0
    assert find(S.valid_speed_ratio(), lambda v: True) == 1


# -- wrong lengths -------------------------------------------------------------


def test_wrong_length_covers_short_long_and_huge():
    strat = S.invalid_joint_pos(BOX, kinds=[InvalidKind.WRONG_LENGTH])
    n = len(BOX)
    cases = settings(max_examples=500, deadline=None)
    for wanted in (0, n - 1, n + 1, n + S.WRONG_LENGTH_EXTRA, S.HUGE_SEQ_LENGTH):
        found = find(strat, lambda inv, w=wanted: len(inv.value) == w, settings=cases)
        assert all(inside(v, BOX[i % n]) for i, v in enumerate(found.value))


def test_huge_limit_seq_entries_are_valid():
    inv = find(
        S.invalid_limit_seq(BOUNDS, kinds=[InvalidKind.WRONG_LENGTH]),
        lambda inv: len(inv.value) == S.HUGE_SEQ_LENGTH,
        settings=settings(max_examples=500, deadline=None),
    )
    n = len(BOUNDS)
    assert all(
        valid_range(r, BOUNDS[i % n], S.LIMIT_MIN_WIDTH_RAD_OR_M)
        for i, r in enumerate(inv.value)
    )


# -- shrinking -----------------------------------------------------------------


def test_shrinks_to_simple_examples():
    assert find(S.invalid_joint_pos(BOX), lambda inv: True).value == []
    nan = find(S.invalid_joint_pos(BOX), lambda inv: inv.kind is InvalidKind.NAN)
    assert math.isnan(nan.value[0]) and nan.reason == "NaN on axis 0 (nan)"
    swapped = find(
        S.invalid_limit_seq(BOUNDS, kinds=[InvalidKind.LOWER_ABOVE_UPPER]),
        lambda inv: True,
    )
    assert swapped.reason.startswith("lower > upper on axis 0")
    assert find(S.invalid_ratio(), lambda inv: True).value == 101
    time = find(S.invalid_time_s(), lambda inv: True).value
    assert time == 0.0 or math.isnan(time)
    identity = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    assert (
        rotation_of(find(S.valid_hg_matrix(POSITION_BOX), lambda m: True)) == identity
    )
    assert find(S.valid_joint_pos(BOX), lambda p: True) == [0.0, 1.0, -2.0, 0.0]


def test_shrinking_keeps_the_failing_axis_small():
    # The case that fails only for axis >= 2 shrinks to axis 2 exactly.
    inv = find(
        S.invalid_joint_pos(BOX, kinds=[InvalidKind.INF]),
        lambda inv: any(math.isinf(v) for v in inv.value[2:]),
    )
    assert math.isinf(inv.value[2]) and "axis 2" in inv.reason


# -- plain values that marshal as the IDL types --------------------------------


@settings(max_examples=30, deadline=None)
@given(
    S.valid_limit_seq(BOUNDS),
    S.invalid_limit_seq(BOUNDS),
    S.valid_hg_matrix(POSITION_BOX),
    S.invalid_hg_matrix(POSITION_BOX),
    S.valid_cartesian_speed((0.5, 2.0)),
    S.invalid_ratio(),
)
def test_values_marshal_as_idl_types(limits, bad_limits, hg, bad_hg, speed, ratio):
    omniORB = pytest.importorskip("omniORB")
    import CORBA
    import jara_idl

    arm, _ = jara_idl.load()
    CORBA.ORB_init(
        [], CORBA.ORB_ID
    )  # cdrMarshal needs an ORB; this one listens on nothing
    for seq in (limits, bad_limits.value):
        value = [arm.LimitValue(upper=u, lower=lo) for lo, u in seq]
        omniORB.cdrMarshal(arm._tc_LimitSeq, value)
    for matrix in (hg, bad_hg.value):
        omniORB.cdrMarshal(arm._tc_HgMatrix, matrix)
    omniORB.cdrMarshal(arm._tc_CartesianSpeed, arm.CartesianSpeed(*speed))
    omniORB.cdrMarshal(CORBA.TC_ulong, ratio.value)


# -- bad input -----------------------------------------------------------------


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (lambda: S.valid_joint_pos([(1.0, 0.0)]), "lower > upper"),
        (lambda: S.valid_joint_pos([(0.0, math.inf)]), "finite"),
        (lambda: S.valid_joint_pos([]), "no axis"),
        (lambda: S.valid_joint_pos([(0.0,)]), "(lower, upper) pair"),
        (lambda: S.valid_joint_pos([(0.0, 1.0)], margin=0.6), "margin"),
        (lambda: S.valid_limit_seq([(0.0, 1e-4)]), "narrower than min_width"),
        (lambda: S.valid_limit_seq([(0.0, 1.0)], containing=[2.0]), "does not contain"),
        (lambda: S.valid_limit_seq([(0.0, 1.0)], containing=[]), "0 values"),
        (lambda: S.valid_limit_seq([(0.0, 1.0)], min_width=0.0), "min_width"),
        (lambda: S.invalid_limit_seq(BOUNDS, kinds=[InvalidKind.INF]), "offers"),
        (lambda: S.invalid_joint_pos(BOX, kinds=["bogus"]), "no invalid kind"),
        (lambda: S.invalid_joint_pos(BOX, kinds=[]), "no invalid kind chosen"),
        (lambda: S.valid_hg_matrix(((0.0, 1.0),)), "3 ranges"),
        (lambda: S.valid_rotation(4.0), "max_angle_rad"),
        (lambda: S.valid_positive_seq([1.0, 0.0]), "> 0"),
        (lambda: S.valid_positive_seq([1.0], min_fraction=0.0), "min_fraction"),
        (lambda: S.valid_cartesian_speed((1.0,)), "(translation, rotation)"),
        (lambda: S.valid_time_s(0.0, 1.0), "> 0"),
        (lambda: S.valid_time_s(2.0, 1.0), "lower 2.0 > upper 1.0"),
        (lambda: S.time_below_minimum_s(math.nan), "> 0"),
        (lambda: S.joint_pos_outside(BOX, min_gap=-1.0), "min_gap"),
    ],
)
def test_bad_bounds_are_refused_clearly(build, message):
    with pytest.raises(ValueError) as err:
        build()
    assert message in str(err.value)


def test_kinds_accept_their_string_names():
    inv = find(S.invalid_limit_seq(BOUNDS, kinds=["nan"]), lambda inv: True)
    assert inv.kind is InvalidKind.NAN
    assert isinstance(inv, Invalid)


def test_a_memoized_strategy_draws_what_a_fresh_one_draws():
    """The constructors keep the strategy built for equal arguments (a case
    asks for one per example); Hypothesis draws the same values from it as
    from one built afresh, and arguments equal in value but not in type
    (1 and 1.0) are not taken for each other."""
    box = [(-3.0, 3.0)] * 4
    assert S.invalid_limit_seq(box) is S.invalid_limit_seq(list(box))
    assert S._frozen([1, True]) != S._frozen([1.0, 1])
    builds = (
        (S.invalid_limit_seq, (box,)),
        (S.valid_hg_matrix, (((-1.0, 1.0),) * 3,)),
        (S.invalid_ratio, ()),
    )

    def drawn(fresh: bool) -> list[str]:
        values: list[str] = []

        @settings(
            max_examples=40,
            database=None,
            derandomize=True,
            suppress_health_check=list(HealthCheck),
        )
        @given(data=st.data())
        def draw(data):
            for build, args in builds:
                strategy = build.__wrapped__(*args) if fresh else build(*args)
                values.append(repr(data.draw(strategy)))

        draw()
        return values

    assert drawn(fresh=False) == drawn(fresh=True)
