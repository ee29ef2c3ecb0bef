"""The multi-defect variants (``reference_impl/composite_faults.py``) have the
defects they declare.

Each test serves one composite (``serve --fault NAME``, a process of its own
on a loopback port, stopped by its pid when the test ends) and shows its
defects through CORBA directly, with omniORBpy calls, not through the suite:
whether the suite then judges them right is ``benchmarks/kill_rate.py``'s
question. A first test checks the declarations themselves against the spec's
rule catalogue.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import omniORB
import pytest
from conftest import JARA_ARM, TIMEOUT_SCALE
from omniORB import CORBA

from conformance.spec.rules import load_catalogue
from reference_impl.composite_faults import (
    COMPOSITE_FAULTS,
    NO_HARDWARE_ANSWERING,
    STUB_NO_IMPLEMENT_OPERATIONS,
)
from reference_impl.faults import FAULTS, RESERVED_CODE, get_fault

Serve = Callable[..., Any]

# The issue asks for at least this many composites.
MIN_COMPOSITES = 8
# A motion long enough to be stopped (s at the ratio below) and one short
# enough to watch whole, on the six-axis model's J1 (2.5 rad/s rated).
LONG_MOVE_RAD = 1.0
SHORT_MOVE_RAD = 0.3
SLOW_RATIO_PERCENT = 20
FAST_RATIO_PERCENT = 50
# When the long motion is stopped, after its start (s).
STOP_AFTER_S = 0.3
# Longest wait for a motion to end (s): the long one takes about 2.1 s.
MOTION_END_S = 10.0 * TIMEOUT_SCALE
POLL_S = 0.01
# How close a settled joint lies to its target (rad).
SETTLED_RAD = 1e-6
# The client's deadline for a call that never answers (ms).
HANG_DEADLINE_MS = int(500 * TIMEOUT_SCALE)
# A gripper ratio and speed ratio that every arm accepts (%).
VALID_RATIO_PERCENT = 50
OVER_RATIO_PERCENT = 101


def test_composites_are_in_the_catalogue_and_declare_spec_rules() -> None:
    assert len(COMPOSITE_FAULTS) >= MIN_COMPOSITES
    names = [fault.name for fault in FAULTS]
    assert len(names) == len(set(names)), "variant names clash"
    known = set(load_catalogue().ids())
    for fault in COMPOSITE_FAULTS:
        assert get_fault(fault.name) is fault
        assert fault.composite and not fault.benign, fault.name
        assert fault.rules, fault.name
        assert set(fault.rules) <= known, (fault.name, set(fault.rules) - known)
        assert set(fault.may_block) <= known, (fault.name, set(fault.may_block) - known)
        assert not set(fault.rules) & set(fault.may_block), fault.name
        assert len(set(fault.rules)) == len(fault.rules), fault.name
    assert not [f.name for f in FAULTS if f.may_block and not f.composite]


# ---------------------------------------------------------------------------
# Arguments that marshal for every operation (values a six-axis arm accepts)
# ---------------------------------------------------------------------------


def _identity_hg() -> list[list[float]]:
    return [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]]


def _pose() -> Any:
    return JARA_ARM.CarPosWithElbow(_identity_hg(), 0.0, 0)


def _limit() -> Any:
    return JARA_ARM.LimitValue(upper=1.0, lower=-1.0)


def _call(obj: Any, name: str, axes: int) -> Any:
    """Call operation ``name`` with well-formed arguments."""
    joints = [0.0] * axes
    arguments: dict[str, tuple[Any, ...]] = {
        "movePTPJointAbs": (joints,),
        "movePTPJointRel": (joints,),
        "movePTPCartesianAbs": (_pose(),),
        "movePTPCartesianRel": (_pose(),),
        "moveLinearCartesianAbs": (_pose(),),
        "moveLinearCartesianRel": (_pose(),),
        "moveCircularCartesianAbs": (_pose(), _pose()),
        "moveCircularCartesianRel": (_pose(), _pose()),
        "moveGripper": (VALID_RATIO_PERCENT,),
        "setBaseOffset": (_identity_hg(),),
        "setControlPointOffset": (_identity_hg(),),
        "setSoftLimitCartesian": (_limit(), _limit(), _limit()),
        "setMaxSpeedCartesian": (JARA_ARM.CartesianSpeed(1.0, 1.0),),
        "setMaxSpeedJoint": ([1.0] * axes,),
        "setMinAccelTimeJoint": (0.1,),
        "setMinAccelTimeCartesian": (0.1,),
        "setAccelTimeJoint": (0.2,),
        "setAccelTimeCartesian": (0.2,),
        "setSpeedJoint": (VALID_RATIO_PERCENT,),
        "setSpeedCartesian": (VALID_RATIO_PERCENT,),
        "setHome": (joints,),
        "setSoftLimitJoint": ([_limit()] * axes,),
    }
    return getattr(obj, name)(*arguments.get(name, ()))


def _code(reply: Any) -> int:
    """The RETURN_ID's code of any reply (bare or with out-parameters)."""
    return int((reply[0] if isinstance(reply, tuple) else reply).id)


def _state(arm: Any) -> int:
    ret, bits = arm.common.getState()
    assert ret.id == JARA_ARM.OK
    return int(bits)


def _joints(arm: Any) -> list[float]:
    ret, values = arm.common.getFeedbackPosJoint()
    assert ret.id == JARA_ARM.OK
    return list(values)


def _ready(arm: Any, ratio_percent: int) -> tuple[list[float], int]:
    """Servo on, speed ratio set; the arm axes' position and their count."""
    ret, info = arm.common.getManipInfo()
    assert ret.id == JARA_ARM.OK
    assert arm.common.servoON().id == JARA_ARM.OK
    assert arm.middle.setSpeedJoint(ratio_percent).id == JARA_ARM.OK
    return _joints(arm)[: info.axisNum], int(info.axisNum)


def _move_j1(arm: Any, ratio_percent: int, distance_rad: float) -> list[float]:
    """Servo on, ratio set, J1 commanded ``distance_rad`` on: the start."""
    start, _ = _ready(arm, ratio_percent)
    target = [start[0] + distance_rad, *start[1:]]
    assert arm.middle.movePTPJointAbs(target).id == JARA_ARM.OK
    return start


def _wait_at_rest(arm: Any, target: list[float]) -> list[float]:
    """The arm axes' feedback once it has stopped changing at ``target``."""
    deadline = time.monotonic() + MOTION_END_S
    while True:
        now = _joints(arm)[: len(target)]
        if max(abs(a - b) for a, b in zip(now, target, strict=True)) < SETTLED_RAD:
            return now
        assert time.monotonic() < deadline, f"not at {target} in time: {now}"
        time.sleep(POLL_S)


# ---------------------------------------------------------------------------
# One test per composite
# ---------------------------------------------------------------------------


def test_stub_heavy(serve: Serve) -> None:
    arm = serve("--fault", "stub_heavy")
    start, axes = _ready(arm, VALID_RATIO_PERCENT)
    for name in sorted(STUB_NO_IMPLEMENT_OPERATIONS):
        with pytest.raises(CORBA.NO_IMPLEMENT):
            _call(arm.middle, name, axes)
    with pytest.raises(CORBA.BAD_PARAM):
        arm.middle.setSpeedCartesian(VALID_RATIO_PERCENT)
    # servoON answered OK, yet bit 0x01 is not set
    assert not _state(arm) & JARA_ARM.CONST_BINARY_00000001
    # a motion with the servo off is accepted, and over as soon as it answers
    assert arm.common.servoOFF().id == JARA_ARM.OK
    target = [start[0] + SHORT_MOVE_RAD, *start[1:]]
    assert arm.middle.movePTPJointAbs(target).id == JARA_ARM.OK
    assert _joints(arm)[:axes] == pytest.approx(target, abs=SETTLED_RAD)
    assert not _state(arm) & JARA_ARM.CONST_BINARY_00000010


def test_no_hardware(serve: Serve) -> None:
    arm = serve("--fault", "no_hardware")
    ret, info = arm.common.getManipInfo()
    assert ret.id == JARA_ARM.OK
    axes = int(info.axisNum)
    assert arm.common.servoON().id == JARA_ARM.NG
    assert arm.common.getFeedbackPosJoint()[0].id == JARA_ARM.NG
    assert not _state(arm) & JARA_ARM.CONST_BINARY_00000001
    for name in ("getSoftLimitJoint", "setSoftLimitJoint"):
        assert _code(_call(arm.common, name, axes)) == JARA_ARM.NG, name
    for name in NO_HARDWARE_ANSWERING:
        assert _code(_call(arm.common, name, axes)) == JARA_ARM.OK, name
    middle = sorted(n for n in dir(arm.middle) if n[0].islower() and n[0] != "_")
    assert "movePTPJointAbs" in middle and "getHome" in middle
    for name in middle:
        assert _code(_call(arm.middle, name, axes)) == JARA_ARM.NG, name


def test_get_state_unknown(serve: Serve) -> None:
    arm = serve("--fault", "get_state_unknown")
    with pytest.raises(CORBA.UNKNOWN):
        arm.common.getState()
    start = _move_j1(arm, FAST_RATIO_PERCENT, SHORT_MOVE_RAD)
    _wait_at_rest(arm, [start[0] + SHORT_MOVE_RAD, *start[1:]])  # the rest works


def test_stop_ignored_composite(serve: Serve) -> None:
    arm = serve("--fault", "stop_ignored_composite")
    start = _move_j1(arm, SLOW_RATIO_PERCENT, LONG_MOVE_RAD)
    time.sleep(STOP_AFTER_S)
    assert arm.middle.stop().id == JARA_ARM.OK
    assert _state(arm) & JARA_ARM.CONST_BINARY_00000010, "moving on after stop"
    # the stopped motion reaches its target
    _wait_at_rest(arm, [start[0] + LONG_MOVE_RAD, *start[1:]])


def test_moving_bit_never_set(serve: Serve) -> None:
    arm = serve("--fault", "moving_bit_never_set")
    start = _move_j1(arm, FAST_RATIO_PERCENT, SHORT_MOVE_RAD)
    target = start[0] + SHORT_MOVE_RAD
    seen_between = False
    deadline = time.monotonic() + MOTION_END_S
    while True:
        bits = _state(arm)
        j1 = _joints(arm)[0]
        assert not bits & JARA_ARM.CONST_BINARY_00000010
        if abs(j1 - target) < SETTLED_RAD:
            break
        seen_between = seen_between or abs(j1 - start[0]) > SETTLED_RAD
        assert time.monotonic() < deadline, "the motion did not end in time"
        time.sleep(POLL_S)
    assert seen_between, "no reading while the arm was on its way"


def test_soft_limits_never_answer(serve: Serve) -> None:
    arm = serve("--fault", "soft_limits_never_answer")
    ret, info = arm.common.getManipInfo()
    assert ret.id == JARA_ARM.OK
    limits = [JARA_ARM.LimitValue(upper=1.0, lower=-1.0)] * int(info.axisNum)
    assert arm.common.setSoftLimitJoint(limits).id == JARA_ARM.OK
    omniORB.setClientCallTimeout(arm.common, HANG_DEADLINE_MS)
    with pytest.raises((CORBA.TIMEOUT, CORBA.TRANSIENT)):
        arm.common.getSoftLimitJoint()


def test_manip_info_unmarshallable(serve: Serve) -> None:
    arm = serve("--fault", "manip_info_unmarshallable")
    with pytest.raises(CORBA.BAD_PARAM):
        arm.common.getManipInfo()
    assert _state(arm) == 0  # the rest answers


def test_three_unrelated_faults(serve: Serve) -> None:
    arm = serve("--fault", "three_unrelated_faults")
    home, axes = _ready(arm, VALID_RATIO_PERCENT)  # the arm starts at home
    assert arm.middle.setSpeedJoint(OVER_RATIO_PERCENT).id == RESERVED_CODE
    kinds = {arm.common.getManipInfo()[1].type for _ in range(2)}
    assert len(kinds) == 2, "getManipInfo's type changes from call to call"
    moved = [home[0] + SHORT_MOVE_RAD, *home[1:]]
    assert arm.middle.setHome(moved).id == JARA_ARM.OK
    assert list(arm.middle.getHome()[1]) == pytest.approx(moved)
    assert arm.middle.goHome().id == JARA_ARM.OK
    deadline = time.monotonic() + MOTION_END_S
    while _state(arm) & JARA_ARM.CONST_BINARY_00000010:
        assert time.monotonic() < deadline, "goHome did not end in time"
        time.sleep(POLL_S)
    # at the model's home, not at the one setHome set
    assert _joints(arm)[:axes] == pytest.approx(home, abs=SETTLED_RAD)
