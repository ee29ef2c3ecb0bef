"""The reference's servants refuse absurd arguments before computing with them.

Huge, tiny and non-finite values (issue 19 item 4) must get a defined refusal
(``VALUE_ERR``) and raise no numpy ``RuntimeWarning``: every case runs with
``warnings.simplefilter("error")``, so a warning would turn into an internal
error (``NG``) and fail the test. The servants are driven in-process over a
real engine (no CORBA).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Iterator
from typing import Any

import jara_idl
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reference_impl import engine as eng
from reference_impl.kinematics import Kinematics
from reference_impl.models import load_model
from reference_impl.servants import (
    MAX_ACCEL_TIME_S,
    MAX_TRANSLATION_M,
    MIN_MAX_SPEED_RAD_OR_M_PER_S,
    CommonServant,
    MiddleServant,
)

JARA_ARM, _POA = jara_idl.load()
CMD_CYCLE_S = 0.002
IDENTITY_HG = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]]
HUGE = 1e308
SUBNORMAL = 5e-324
# Hypothesis examples per property: the servants answer in microseconds.
EXAMPLES = 200


class Arm:
    def __init__(self, engine: eng.Engine) -> None:
        self.engine = engine
        self.common = CommonServant(engine)
        self.middle = MiddleServant(engine)
        self.axes = engine.manip_info()[2]


@pytest.fixture(scope="module")
def arm() -> Iterator[Arm]:
    model = load_model("six_axis", gripper=True)
    engine = eng.Engine(model, Kinematics(model), cmd_cycle_s=CMD_CYCLE_S)
    engine.start()
    try:
        a = Arm(engine)
        assert a.common.servoON().id == JARA_ARM.OK
        assert a.middle.setSpeedJoint(50).id == JARA_ARM.OK
        assert a.middle.setSpeedCartesian(50).id == JARA_ARM.OK
        yield a
    finally:
        engine.shutdown()


def _answer(call: Callable[[], Any]) -> Any:
    """The reply of ``call`` with every warning an error (an internal error
    then answers NG, never VALUE_ERR)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        reply = call()
    return reply[0] if isinstance(reply, tuple) else reply


def _refused(call: Callable[[], Any]) -> None:
    ret = _answer(call)
    assert ret.id == JARA_ARM.VALUE_ERR, f"{ret.id}: {ret.comment}"
    assert "internal error" not in ret.comment


def _hg(value: float, row: int, col: int) -> list[list[float]]:
    matrix = [list(r) for r in IDENTITY_HG]
    matrix[row][col] = value
    return matrix


def _car(matrix: list[list[float]]) -> Any:
    return JARA_ARM.CarPosWithElbow(matrix, 0.0, 0)


# Every operation that takes an HgMatrix (offsets, Cartesian targets): how it
# is called on a Middle servant with the matrix.
MATRIX_TAKERS: dict[str, Callable[[MiddleServant, list[list[float]]], Any]] = {
    "setBaseOffset": lambda m, x: m.setBaseOffset(x),
    "setControlPointOffset": lambda m, x: m.setControlPointOffset(x),
    "movePTPCartesianAbs": lambda m, x: m.movePTPCartesianAbs(_car(x)),
    "movePTPCartesianRel": lambda m, x: m.movePTPCartesianRel(_car(x)),
    "moveLinearCartesianAbs": lambda m, x: m.moveLinearCartesianAbs(_car(x)),
    "moveLinearCartesianRel": lambda m, x: m.moveLinearCartesianRel(_car(x)),
    "moveCircularCartesianAbs": lambda m, x: m.moveCircularCartesianAbs(
        _car(x), _car(x)
    ),
    "moveCircularCartesianRel": lambda m, x: m.moveCircularCartesianRel(
        _car(IDENTITY_HG), _car(x)
    ),
}


@pytest.mark.parametrize("operation", sorted(MATRIX_TAKERS))
@pytest.mark.parametrize(
    "matrix",
    [
        [[HUGE] * 4 for _ in range(3)],
        [[-HUGE] * 4 for _ in range(3)],
        _hg(HUGE, 0, 0),
        _hg(1.0 + 1e-3, 1, 1),
        _hg(HUGE, 2, 3),
        _hg(-MAX_TRANSLATION_M * 2, 0, 3),
        _hg(math.nan, 1, 2),
        _hg(math.inf, 0, 3),
    ],
    ids=[
        "all-huge",
        "all-minus-huge",
        "huge-rotation-entry",
        "rotation-entry-above-1",
        "huge-translation",
        "translation-beyond-bound",
        "nan",
        "inf",
    ],
)
def test_matrices_out_of_range_are_refused_without_warning(
    arm: Arm, operation: str, matrix: list[list[float]]
) -> None:
    _refused(lambda: MATRIX_TAKERS[operation](arm.middle, matrix))


entries = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([HUGE, -HUGE, SUBNORMAL, 1e154, -1e154, 1.0 + 1e-3]),
)


@settings(max_examples=EXAMPLES, deadline=None, database=None)
@given(
    rotation=st.lists(entries, min_size=9, max_size=9),
    translation=st.lists(entries, min_size=3, max_size=3),
)
def test_any_offset_answers_a_defined_code_without_warning(
    arm: Arm, rotation: list[float], translation: list[float]
) -> None:
    matrix = [rotation[3 * r : 3 * r + 3] + [translation[r]] for r in range(3)]
    for operation in ("setBaseOffset", "setControlPointOffset"):
        ret = _answer(lambda op=operation: MATRIX_TAKERS[op](arm.middle, matrix))
        assert ret.id in (JARA_ARM.OK, JARA_ARM.VALUE_ERR), ret.comment
        assert "internal error" not in ret.comment
    # Put the identity back for the next example.
    assert _answer(lambda: arm.middle.setBaseOffset(IDENTITY_HG)).id == JARA_ARM.OK
    ret = _answer(lambda: arm.middle.setControlPointOffset(IDENTITY_HG))
    assert ret.id == JARA_ARM.OK


@pytest.mark.parametrize("value", [SUBNORMAL, 1e-300, MIN_MAX_SPEED_RAD_OR_M_PER_S / 2])
def test_vanishing_maximum_speeds_are_refused(arm: Arm, value: float) -> None:
    _refused(lambda: arm.middle.setMaxSpeedJoint([value] * arm.axes))
    speed = JARA_ARM.CartesianSpeed
    _refused(lambda: arm.middle.setMaxSpeedCartesian(speed(value, 0.1)))
    _refused(lambda: arm.middle.setMaxSpeedCartesian(speed(0.1, value)))


@pytest.mark.parametrize("value", [HUGE, 1e300, MAX_ACCEL_TIME_S * 2])
@pytest.mark.parametrize(
    "setter",
    [
        "setAccelTimeJoint",
        "setAccelTimeCartesian",
        "setMinAccelTimeJoint",
        "setMinAccelTimeCartesian",
    ],
)
def test_endless_acceleration_times_are_refused(
    arm: Arm, setter: str, value: float
) -> None:
    _refused(lambda: getattr(arm.middle, setter)(value))


def test_in_range_values_are_still_accepted(arm: Arm) -> None:
    """The bounds refuse only the absurd: a far base offset, a slow speed and
    a long acceleration time are set, and then put back."""
    m = arm.middle
    far = _hg(MAX_TRANSLATION_M / 10, 0, 3)
    assert _answer(lambda: m.setBaseOffset(far)).id == JARA_ARM.OK
    assert _answer(lambda: m.setBaseOffset(IDENTITY_HG)).id == JARA_ARM.OK
    rated = [float(v) for v in m.getMaxSpeedJoint()[1]]
    slow = [MIN_MAX_SPEED_RAD_OR_M_PER_S * 10] * arm.axes
    assert _answer(lambda: m.setMaxSpeedJoint(slow)).id == JARA_ARM.OK
    assert _answer(lambda: m.setMaxSpeedJoint(rated)).id == JARA_ARM.OK
    minimum = float(m.getMinAccelTimeJoint()[1])
    assert _answer(lambda: m.setAccelTimeJoint(MAX_ACCEL_TIME_S)).id == JARA_ARM.OK
    assert _answer(lambda: m.setAccelTimeJoint(minimum)).id == JARA_ARM.OK
