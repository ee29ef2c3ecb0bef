"""Spec 3.4: settings (MID.SPEED.*, MID.ACCEL.*, MID.LIMIT.1, MID.FRAME.*, MID.HOME.*).

Where a rule is about arguments, the case is property-based: every valid value
drawn from ``conformance.spec.strategies`` round-trips through set and get, every
invalid kind answers VALUE_ERR and changes nothing. Valid values stay inside
what the arm reported at the start and inside the profile's envelope (no speed
ratio above its cap, no home outside its joint box), so no setting a case
makes can take a real arm anywhere unsafe. What a setting does to motion
(speeds, accelerations, frames, soft limits) is judged from what the arm does.

``setAccelTime*`` and ``setControlPointOffset`` have no getter: a case that
changes them puts them back itself (the acceleration time to the minimum
acceleration time, the control-point offset to the one it inferred from the
Cartesian feedback).
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from conformance.cases._helpers import (
    STAND_IN_LIMIT_RAD,
    joints_of,
    known_accel_time,
    limit_seq,
    max_abs_diff,
    read,
    wait_rest,
)
from conformance.spec import strategies as gen
from conformance.spec.tolerances import (
    CARTESIAN_REACHED_M,
    ORTHONORMAL_TOLERANCE,
    READBACK_RELATIVE,
    frame_tolerance_m,
    unmoved_rad,
)
from conformance.spec.vocabulary import (
    ALARM_CARTESIAN_SOFT_LIMIT,
    OK,
    SPEED_RATIO_SETTERS,
    VALUE_ERR,
    code_name,
)
from conformance.suite.estimators import (
    MotionWindow,
    fastest_ptp_duration_s,
    fit_window_s,
    motion_window,
    peak_accel_cartesian,
    peak_accel_joint,
    peak_speed_cartesian,
    peak_speed_joint,
)
from conformance.suite.link_timing import MotionTolerances
from conformance.suite.motion_checks import (
    accel_within,
    cruise_not_before,
    judge_finding,
    speed_within,
)
from conformance.suite.preconditions import (
    AXES,
    JOINT_MOTION,
    SETTINGS_IN_LIMITS,
    SETTINGS_ONLY,
)
from conformance.suite.sampling import Trace, require_trace, watch_motion
from conformance.suite.speed_bounds import (
    accel_bound_joint,
    bound_within,
    speed_bound_joint,
)

# Base and control-point offsets drawn: small, so that the control point seen
# in the new frame stays well inside the Cartesian box (m, rad).
OFFSET_MAX_TRANSLATION_M = 0.05
OFFSET_MAX_ANGLE_RAD = 0.3
# How far inside the Cartesian box (m) a predicted pose must stay to be used.
BOX_MARGIN_M = 0.01
# A Cartesian target a frame case moves to: this far from where the tool is (m).
FRAME_MOVE_STEP_M = 0.01
# Valid minimum acceleration times drawn: from the arm's own up to this factor.
ACCEL_TIME_MAX_FACTOR = 3.0
# The Cartesian box drawn for MID.LIMIT.1 is at least this wide on each axis (m).
BOX_MIN_WIDTH_M = 0.02
IDENTITY_HG = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]]


def _same(a: float, b: float) -> bool:
    return abs(float(a) - float(b)) <= READBACK_RELATIVE * max(1.0, abs(float(b)))


def _same_seq(a, b) -> bool:
    a, b = list(a), list(b)
    return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))


def _hg4(m) -> np.ndarray:
    out = np.eye(4)
    out[:3, :] = np.asarray([[float(x) for x in row] for row in m], dtype=float)
    return out


def _hg_list(t: np.ndarray) -> list[list[float]]:
    return [[float(x) for x in row] for row in t[:3, :]]


def _frame_tolerance(session_, arm) -> float:
    return frame_tolerance_m(session_.profile.feedback_noise, arm.axis_num)


def _pose_gap(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a[:3, :] - b[:3, :])))


def _pose(judge, rule: str, middle):
    """(4x4 control-point pose, elbow, structFlag) from getFeedbackPosCartesian.

    A rotation that is not orthonormal is MID.FB.1's to fail, and no evidence
    for the rules that compare poses here: the case is blocked by it."""
    fb = read(judge, rule, middle, "getFeedbackPosCartesian")
    pose = _hg4(fb.carPos)
    rot = pose[:3, :3]
    off = float(np.max(np.abs(rot.T @ rot - np.eye(3))))
    if off > ORTHONORMAL_TOLERANCE:
        judge.blocked(
            rule,
            "getFeedbackPosCartesian",
            "a rotation that is not orthonormal (MID.FB.1)",
            detail=f"R^T R differs from the identity by {off:.3g}",
        )
    return pose, float(fb.elbow), int(fb.structFlag)


def _car(jara, t: np.ndarray, elbow: float, flag: int):
    return jara.CarPosWithElbow(carPos=_hg_list(t), elbow=elbow, structFlag=flag)


def _box_of(judge, rule: str, middle) -> list[tuple[float, float]]:
    x, y, z = read(judge, rule, middle, "getSoftLimitCartesian")
    return [(float(v.lower), float(v.upper)) for v in (x, y, z)]


def _inside_box(p, box, margin: float) -> bool:
    return all(
        lo + margin <= float(v) <= hi - margin
        for v, (lo, hi) in zip(p, box, strict=True)
    )


def _wait_still(judge, rule: str, common, arm, noise: float) -> list[float]:
    """Wait until the bit 0x02 clears and the joint feedback stops changing."""
    wait_rest(common, rule, arm)
    last = joints_of(judge, rule, common)
    limit = time.monotonic() + arm.timing.settle_s
    while time.monotonic() < limit:
        time.sleep(arm.timing.state_lag_s)
        now = joints_of(judge, rule, common)
        if max_abs_diff(now, last) <= noise:
            return now
        last = now
    return last


def _move_and_settle(judge, rule: str, common, middle, arm, session_, op, *args):
    reply = middle.call(op, *args)
    judge.expect_code(rule, reply, OK, op)
    return _wait_still(judge, rule, common, arm, session_.profile.feedback_noise)


def _needs_cartesian_motion(judge, rule: str, manip_info) -> None:
    if manip_info["axisNum"] < 4:
        judge.not_applicable(
            rule,
            f"a {manip_info['axisNum']}-axis arm answers NG to PTP Cartesian "
            "motions (spec 3.2), so no Cartesian target can be judged",
        )


# -- MID.SPEED.1 -----------------------------------------------------------------


@pytest.mark.needs(*SETTINGS_ONLY)
@pytest.mark.rules("MID.SPEED.1")
@pytest.mark.parametrize("op", SPEED_RATIO_SETTERS)
@given(data=st.data())
def test_speed_ratio_up_to_the_cap_is_accepted(arm, middle, judge, session_, op, data):
    arm.reset()
    cap = session_.profile.envelope.speed_ratio_cap_percent
    # The suite never sets a ratio above the profile's cap (safety), so the
    # valid ratios judged are 1..cap; 100 itself only where the cap allows it.
    ratio = data.draw(st.integers(1, min(cap, gen.MAX_RATIO_PERCENT)), label="spdRatio")
    judge.expect_code("MID.SPEED.1", middle.call(op, ratio), OK, f"{op}({ratio})")


@pytest.mark.needs(*SETTINGS_ONLY)
@pytest.mark.rules("MID.SPEED.1")
@pytest.mark.parametrize("op", SPEED_RATIO_SETTERS)
def test_speed_ratio_zero(arm, middle, judge, op):
    reply = middle.call(op, 0)
    judge.usable("MID.SPEED.1", reply)
    judge.lenient(
        "MID.SPEED.1",
        reply.code == OK,
        reply.code == VALUE_ERR,
        f"{op}(0)",
        "OK (0 % is the original's initial value)",
        code_name(reply.code),
        "VALUE_ERR for a ratio of 0",
    )


@pytest.mark.needs(*SETTINGS_ONLY)
@pytest.mark.rules("MID.SPEED.1")
@pytest.mark.parametrize("op", SPEED_RATIO_SETTERS)
@given(data=st.data())
def test_speed_ratio_above_100_is_refused(arm, middle, judge, op, data):
    arm.reset()
    bad = data.draw(gen.invalid_ratio(), label="spdRatio")
    judge.expect_code(
        "MID.SPEED.1", middle.call(op, bad.value), VALUE_ERR, f"{op}{bad.detail}"
    )


# -- MID.SPEED.3 / MID.SPEED.4: maximum speeds ------------------------------------


def _max_joint(judge, rule, middle) -> list[float]:
    return [float(v) for v in read(judge, rule, middle, "getMaxSpeedJoint")]


def _max_cartesian(judge, rule, middle) -> tuple[float, float]:
    v = read(judge, rule, middle, "getMaxSpeedCartesian")
    return (float(v.translation), float(v.rotation))


def _baseline_max_cartesian(arm, judge, rule, middle) -> tuple[float, float]:
    """The maximum Cartesian speed read at the start of the run; when it was
    not read then (its getter did not answer OK), the getter is asked here
    and judged (NOT_IMPLEMENTED from an optional one: not applicable)."""
    base = arm.baseline.max_speed_cartesian
    return base if base is not None else _max_cartesian(judge, rule, middle)


@pytest.mark.needs(*SETTINGS_ONLY)
@pytest.mark.rules("MID.SPEED.3")
def test_max_speed_joint_default(arm, middle, judge, manip_info):
    speeds = _max_joint(judge, "MID.SPEED.3", middle)
    judge.check(
        "MID.SPEED.3",
        len(speeds) == manip_info["axisNum"],
        "getMaxSpeedJoint",
        f"{manip_info['axisNum']} values, one per arm axis",
        f"{len(speeds)} values: {speeds}",
    )
    bad = [(i + 1, v) for i, v in enumerate(speeds) if not (math.isfinite(v) and v > 0)]
    judge.check(
        "MID.SPEED.3",
        not bad,
        "getMaxSpeedJoint",
        "a positive finite speed per axis",
        f"axis, value: {bad}",
    )


@pytest.mark.needs(*SETTINGS_ONLY)
@pytest.mark.rules("MID.SPEED.3")
@given(data=st.data())
def test_max_speed_joint_round_trip(arm, middle, judge, data):
    arm.reset()
    wanted = data.draw(
        gen.valid_positive_seq(arm.baseline.max_speed_joint), label="speeds"
    )
    judge.expect_code(
        "MID.SPEED.3",
        middle.call("setMaxSpeedJoint", wanted),
        OK,
        f"setMaxSpeedJoint({wanted})",
    )
    got = _max_joint(judge, "MID.SPEED.3", middle)
    judge.check(
        "MID.SPEED.3",
        _same_seq(got, wanted),
        "getMaxSpeedJoint after an OK setMaxSpeedJoint",
        f"the set value {wanted}",
        f"{got}",
    )


@pytest.mark.needs(*SETTINGS_ONLY)
@pytest.mark.rules("MID.SPEED.3", "RET.2")
@given(data=st.data())
def test_max_speed_joint_invalid_is_refused(arm, middle, judge, data):
    arm.reset()
    before = _max_joint(judge, "MID.SPEED.3", middle)
    bad = data.draw(
        gen.invalid_positive_seq(arm.baseline.max_speed_joint), label="speeds"
    )
    judge.expect_code(
        "MID.SPEED.3",
        middle.call("setMaxSpeedJoint", bad.value),
        VALUE_ERR,
        f"setMaxSpeedJoint with {bad.reason}",
    )
    after = _max_joint(judge, "RET.2", middle)
    judge.check(
        "RET.2",
        _same_seq(after, before),
        f"getMaxSpeedJoint after a refused setMaxSpeedJoint ({bad.reason})",
        f"the old value {before}",
        f"{after}",
    )


@pytest.mark.needs(*SETTINGS_ONLY)
@pytest.mark.rules("MID.SPEED.4")
def test_max_speed_cartesian_default(arm, middle, judge):
    trans, rot = _max_cartesian(judge, "MID.SPEED.4", middle)
    judge.check(
        "MID.SPEED.4",
        all(math.isfinite(v) and v > 0 for v in (trans, rot)),
        "getMaxSpeedCartesian",
        "positive finite translation (m/s) and rotation (rad/s)",
        f"translation {trans}, rotation {rot}",
    )


@pytest.mark.needs(*SETTINGS_ONLY)
@pytest.mark.rules("MID.SPEED.4")
@given(data=st.data())
def test_max_speed_cartesian_round_trip(arm, middle, judge, jara, data):
    arm.reset()
    base = _baseline_max_cartesian(arm, judge, "MID.SPEED.4", middle)
    trans, rot = data.draw(gen.valid_cartesian_speed(base), label="speed")
    judge.expect_code(
        "MID.SPEED.4",
        middle.call("setMaxSpeedCartesian", jara.CartesianSpeed(trans, rot)),
        OK,
        f"setMaxSpeedCartesian({trans}, {rot})",
    )
    got = _max_cartesian(judge, "MID.SPEED.4", middle)
    judge.check(
        "MID.SPEED.4",
        _same_seq(got, (trans, rot)),
        "getMaxSpeedCartesian after an OK setMaxSpeedCartesian",
        f"the set value ({trans}, {rot})",
        f"{got}",
    )


@pytest.mark.needs(*SETTINGS_ONLY)
@pytest.mark.rules("MID.SPEED.4", "RET.2")
@given(data=st.data())
def test_max_speed_cartesian_invalid_is_refused(arm, middle, judge, jara, data):
    arm.reset()
    before = _max_cartesian(judge, "MID.SPEED.4", middle)
    base = _baseline_max_cartesian(arm, judge, "MID.SPEED.4", middle)
    bad = data.draw(gen.invalid_cartesian_speed(base), label="speed")
    judge.expect_code(
        "MID.SPEED.4",
        middle.call("setMaxSpeedCartesian", jara.CartesianSpeed(*bad.value)),
        VALUE_ERR,
        f"setMaxSpeedCartesian with {bad.reason}",
    )
    after = _max_cartesian(judge, "RET.2", middle)
    judge.check(
        "RET.2",
        _same_seq(after, before),
        f"getMaxSpeedCartesian after a refused setMaxSpeedCartesian ({bad.reason})",
        f"the old value {before}",
        f"{after}",
    )


# -- MID.ACCEL.1 / MID.ACCEL.2: acceleration times --------------------------------

ACCEL_KINDS = ("Joint", "Cartesian")


def _min_accel(judge, rule, middle, kind: str) -> float:
    return float(read(judge, rule, middle, f"getMinAccelTime{kind}"))


def _baseline_min_accel(arm, kind: str) -> float | None:
    base = arm.baseline
    return (
        base.min_accel_time_joint if kind == "Joint" else base.min_accel_time_cartesian
    )


def _restore_accel_time(arm, middle, kind: str, accel_s: float = 0.0) -> None:
    """setAccelTime* has no getter: put the minimum back, the fastest the arm
    declares (the reference's default; a case that set another value knows no
    better one). A motion cut short stops within ``accel_s``, the time set."""
    middle.call("stop")
    arm.wait_at_rest(arm.timing.settle_s + accel_s)
    minimum = _baseline_min_accel(arm, kind)
    if minimum is not None:
        middle.call(f"setMinAccelTime{kind}", minimum)
        middle.call(f"setAccelTime{kind}", minimum)


@pytest.mark.needs(*SETTINGS_ONLY)
@pytest.mark.rules("MID.ACCEL.1")
@pytest.mark.parametrize("kind", ACCEL_KINDS)
def test_min_accel_time_default(arm, middle, judge, kind):
    value = _min_accel(judge, "MID.ACCEL.1", middle, kind)
    judge.check(
        "MID.ACCEL.1",
        math.isfinite(value) and value > 0,
        f"getMinAccelTime{kind}",
        "a positive finite time (s)",
        f"{value}",
    )


@pytest.mark.needs(*SETTINGS_ONLY)
@pytest.mark.rules("MID.ACCEL.1")
@pytest.mark.parametrize("kind", ACCEL_KINDS)
@given(data=st.data())
def test_min_accel_time_round_trip(arm, middle, judge, kind, data):
    arm.reset()
    minimum = _baseline_min_accel(arm, kind)
    if minimum is None:
        judge.expect_code(
            "MID.ACCEL.1", middle.call(f"getMinAccelTime{kind}"), OK, "getter"
        )
    # Only longer times than the arm's own: a shorter one would make it faster.
    wanted = data.draw(
        gen.valid_time_s(minimum, minimum * ACCEL_TIME_MAX_FACTOR), label="time_s"
    )
    try:
        judge.expect_code(
            "MID.ACCEL.1",
            middle.call(f"setMinAccelTime{kind}", wanted),
            OK,
            f"setMinAccelTime{kind}({wanted})",
        )
        got = _min_accel(judge, "MID.ACCEL.1", middle, kind)
        judge.check(
            "MID.ACCEL.1",
            _same(got, wanted),
            f"getMinAccelTime{kind} after an OK set",
            f"the set value {wanted}",
            f"{got}",
        )
    finally:
        _restore_accel_time(arm, middle, kind)


@pytest.mark.needs(*SETTINGS_ONLY)
@pytest.mark.rules("MID.ACCEL.1", "RET.2")
@pytest.mark.parametrize("kind", ACCEL_KINDS)
@given(data=st.data())
def test_min_accel_time_invalid_is_refused(arm, middle, judge, kind, data):
    arm.reset()
    before = _min_accel(judge, "MID.ACCEL.1", middle, kind)
    bad = data.draw(gen.invalid_time_s(), label="time_s")
    judge.expect_code(
        "MID.ACCEL.1",
        middle.call(f"setMinAccelTime{kind}", bad.value),
        VALUE_ERR,
        f"setMinAccelTime{kind} with {bad.reason}",
    )
    after = _min_accel(judge, "RET.2", middle, kind)
    judge.check(
        "RET.2",
        _same(after, before),
        f"getMinAccelTime{kind} after a refused set ({bad.reason})",
        f"the old value {before}",
        f"{after}",
    )


@pytest.mark.needs(*SETTINGS_ONLY)
@pytest.mark.rules("MID.ACCEL.2")
@pytest.mark.parametrize("kind", ACCEL_KINDS)
@given(data=st.data())
def test_accel_time_below_minimum_is_refused(arm, middle, judge, kind, data):
    arm.reset()
    # The minimum is positive (MID.ACCEL.1): a time <= 0 or NaN is below it
    # whatever it is, so the refusal is judged where the minimum is unreadable.
    minimum_reply = middle.call(f"getMinAccelTime{kind}")
    below = (
        [gen.time_below_minimum_s(float(minimum_reply.value))]
        if minimum_reply.code == OK
        else []
    )
    bad = data.draw(st.one_of(*below, gen.invalid_time_s()), label="time_s")
    judge.expect_code(
        "MID.ACCEL.2",
        middle.call(f"setAccelTime{kind}", bad.value),
        VALUE_ERR,
        f"setAccelTime{kind} with {bad.reason}",
    )


@pytest.mark.needs(*SETTINGS_ONLY)
@pytest.mark.rules("MID.ACCEL.2")
@pytest.mark.parametrize("kind", ACCEL_KINDS)
@given(data=st.data())
def test_accel_time_at_or_above_minimum_is_accepted(arm, middle, judge, kind, data):
    arm.reset()
    minimum = _min_accel(judge, "MID.ACCEL.2", middle, kind)
    wanted = data.draw(
        gen.valid_time_s(minimum, minimum * ACCEL_TIME_MAX_FACTOR), label="time_s"
    )
    try:
        judge.expect_code(
            "MID.ACCEL.2",
            middle.call(f"setAccelTime{kind}", wanted),
            OK,
            f"setAccelTime{kind}({wanted}), minimum {minimum}",
        )
    finally:
        _restore_accel_time(arm, middle, kind)


# -- MID.SPEED.2 / .3 / .4, MID.ACCEL.2 / .3: judged from samples of motions -------

# Spec MID.SPEED.2: a peak speed may exceed ratio × maximum by 5 % (plus the
# measurement's own uncertainty, which the estimate carries).
SPEED_MARGIN = 0.05
# MID.SPEED.3/.4 lower the maximum speed to this fraction for one motion.
LOWERED_MAX_FRACTION = 0.5
# The acceleration time MID.ACCEL.3 sets: this many times the minimum.
ACCEL_TEST_FACTOR = 2.0
# How much longer than the acceleration phases a move must last to cruise.
CRUISE_MARGIN = 1.5
# Accelerations are fitted over windows of this fraction of the acceleration
# time: inside the phase a quadratic fit is exact, and a wide window keeps the
# timestamps' jitter from inflating a second derivative.
ACCEL_WINDOW_FRACTION = 0.5
# A Cartesian step of a linear motion (m), along z toward the box's centre.
LINEAR_STEP_M = 0.05
# Under --quick every joint step is this fraction of the envelope's largest.
QUICK_STEP_FRACTION = 0.5


def _full_only(session_, covered_by: str) -> None:
    """Leave a case out of a --quick run; other cases judge its rules."""
    if session_.options.quick:
        pytest.skip(f"left out by --quick ({covered_by} judge the same rules)")


def _step_rad(session_) -> float:
    step = session_.profile.envelope.max_step_rad
    return step * QUICK_STEP_FRACTION if session_.options.quick else step


def _accel_window_s(
    tol: MotionTolerances, accel_s: float, trace: Trace, axes: int | None
) -> float:
    """ACCEL_WINDOW_FRACTION of the acceleration phase: the acceleration
    time, or half the motion when that is shorter (a triangular profile, whose
    phases a window of the acceleration time would straddle or outlast)."""
    phase_s = min(accel_s, _duration(trace, axes, tol) / 2.0)
    return max(2.0 * fit_window_s(trace, tol), ACCEL_WINDOW_FRACTION * phase_s)


def _accel_margin(session_, accel_s: float) -> float:
    """How much a peak acceleration may exceed (max speed × ratio) / accel
    time, beyond the estimate's own uncertainty (which carries the fits'
    residuals and the worst case the timestamps allow, estimators.Fit): the
    spec's "tolerance from the command cycle". An arm that plans its ramp in
    whole command cycles may round the acceleration phase down by one, so
    it accelerates up to T / (T - cycle) as hard: a share of cycle / (T -
    cycle)."""
    cycle_s = session_.timing.cmd_cycle_s
    return cycle_s / max(accel_s - cycle_s, cycle_s)


def _cruising_ratio(arm, target, vmax, accel_s: float) -> int:
    """The highest ratio (up to the reset's) at which a move to ``target``
    cruises: every axis that moves needs longer than the acceleration time at
    that speed, or "cruise no sooner than the acceleration time" means nothing
    (a short, triangular profile never cruises). At least 1 %, which a long
    acceleration time may leave too fast to cruise (see :func:`_cruised`)."""
    start = np.asarray(arm.baseline.start_joint[: arm.axis_num])
    travel = np.abs(np.asarray(target) - start)
    moving = travel > 1e-9
    if not moving.any():
        return arm.speed_ratio_percent
    fits = travel[moving] / (vmax[moving] * accel_s * CRUISE_MARGIN)
    return max(1, min(arm.speed_ratio_percent, int(100 * float(fits.min()))))


def _cruised(trace: Trace, axes: int, tol: MotionTolerances, accel_s: float) -> bool:
    """The motion lasted as long as a trapezoid that cruises for
    CRUISE_MARGIN - 1 of its acceleration time: a profile that honours
    ``accel_s`` and lasts that long cannot be a triangle that accelerates
    at the limit, whose time to its peak says nothing of the acceleration
    time."""
    return _duration(trace, axes, tol) >= (1.0 + CRUISE_MARGIN) * accel_s


def _ratio_fraction(arm) -> float:
    return arm.speed_ratio_percent / 100.0


def _lower_ratio(arm) -> int:
    """A ratio below the reset's, so that the duration can be seen to grow."""
    return max(1, arm.speed_ratio_percent // 2)


def _watched(
    judge,
    rule,
    session_,
    command,
    what: str,
    cartesian: bool = True,
    timeout_s: float | None = None,
) -> Trace:
    return _watched_since(judge, rule, session_, command, what, cartesian, timeout_s)[0]


def _watched_since(
    judge,
    rule,
    session_,
    command,
    what: str,
    cartesian: bool = True,
    timeout_s: float | None = None,
) -> tuple[Trace, float]:
    """The motion's trace and when its command's call began (monotonic s)."""
    reply, trace = watch_motion(
        session_, command, cartesian=cartesian, timeout_s=timeout_s
    )
    judge.expect_code(rule, reply, OK, what)
    require_trace(judge, rule, trace)
    return trace, reply.record.t_start


def _joint_move(
    judge, rule, session_, middle, target, timeout_s: float | None = None
) -> Trace:
    return _joint_move_since(judge, rule, session_, middle, target, timeout_s)[0]


def _joint_move_since(
    judge, rule, session_, middle, target, timeout_s: float | None = None
) -> tuple[Trace, float]:
    return _watched_since(
        judge,
        rule,
        session_,
        lambda: middle.call("movePTPJointAbs", list(target)),
        f"movePTPJointAbs({list(target)})",
        cartesian=False,  # denser joint samples
        timeout_s=timeout_s,
    )


def _require_arrival(judge, rule, trace: Trace, axes: int, tol, waited_s: float):
    """Stop the case as an ``error`` if the motion had not ended when the
    sampling did: a cut trace shows no peak speed and no end to judge."""
    if motion_window(trace, axes, tol.departure).arrived is None:
        judge.error(
            rule,
            f"the motion had not ended after {waited_s:.1f} s of sampling "
            "(the fastest profile within the limits plus the settling time)",
        )


def _joint_speed_within(
    judge, rule: str, trace: Trace, axes: int, tol, limit, what: str
) -> None:
    """Peak joint speeds within ``limit`` (SPEED_MARGIN): the fits' estimate
    with its allowance, and the least the samples prove (speed_bounds: a
    motion that jumps between two samples leaves the fits nothing to show)."""
    # The proof first: a motion too short for the fits is still caught by it.
    for finding in _speed_findings(trace, axes, tol, limit, what):
        judge_finding(judge, rule, finding)


def _speed_findings(trace: Trace, axes: int, tol, limit, what: str = "") -> tuple:
    """The bound the samples prove, then the fits' estimate, against ``limit``."""
    return (
        bound_within(
            speed_bound_joint(trace, axes, tol), limit, SPEED_MARGIN, what, "rad/s"
        ),
        speed_within(
            peak_speed_joint(trace, axes, tol), limit, SPEED_MARGIN, what, "rad/s"
        ),
    )


def _speeds_within(trace: Trace, axes: int, tol, limit) -> bool:
    """Whether the samples show the peak joint speeds within ``limit`` as
    :func:`_joint_speed_within` judges them (nothing judged here)."""
    return all(f.ok or f.unjudged for f in _speed_findings(trace, axes, tol, limit))


def _duration(trace: Trace, axes: int | None, tol: MotionTolerances) -> float:
    return motion_window(trace, axes, tol.departure).duration_s


def _window(trace: Trace, axes: int | None, tol: MotionTolerances) -> MotionWindow:
    return motion_window(trace, axes, tol.departure)


def _longer_at_the_lower_ratio(
    judge, rule: str, what: str, first: tuple[int, MotionWindow], second
) -> None:
    """The motion at the lower ratio lasted longer: failed only when the
    sampling achieved shows it cannot have (its longest possible duration
    not above the other's shortest, MotionWindow.duration_bounds_s; a host
    that stalls the sampler as a motion departs hides part of it)."""
    (r1, w1), (r2, w2) = first, second
    lo1, hi1 = w1.duration_bounds_s
    lo2, hi2 = w2.duration_bounds_s
    judge.check(
        rule,
        hi2 > lo1,
        f"the same {what} at {r1} % and at {r2} %",
        "a longer motion at the lower ratio",
        f"{w1.duration_s:.3f} s ({lo1:.3f}-{hi1:.3f} s as sampled) at {r1} %, "
        f"{w2.duration_s:.3f} s ({lo2:.3f}-{hi2:.3f} s) at {r2} %",
    )


@pytest.mark.needs(*JOINT_MOTION)
@pytest.mark.rules("MID.SPEED.2")
def test_joint_speed_follows_the_ratio(arm, middle, judge, session_):
    rule = "MID.SPEED.2"
    tol = MotionTolerances.for_session(session_)
    n = arm.axis_num
    vmax = np.asarray(_max_joint(judge, rule, middle))
    accel_s = known_accel_time(judge, rule, middle, "Joint")
    envelope = session_.profile.envelope
    start = arm.baseline.start_joint[:n]
    target = arm.step_target(_step_rad(session_), envelope_box=envelope.joint_box)
    delta = [t - s for t, s in zip(target, start, strict=True)]
    durations = []
    for ratio, goal in ((arm.speed_ratio_percent, target), (_lower_ratio(arm), start)):
        judge.expect_code(
            rule, middle.call("setSpeedJoint", ratio), OK, f"setSpeedJoint({ratio})"
        )
        trace = _joint_move(judge, rule, session_, middle, goal)
        limit = vmax * ratio / 100.0
        _joint_speed_within(
            judge,
            rule,
            trace,
            n,
            tol,
            limit,
            f"peak joint speeds at {ratio} % of {vmax.tolist()}",
        )
        fastest = fastest_ptp_duration_s(delta, limit, accel_s)
        durations.append((ratio, _window(trace, n, tol), fastest))
    (r1, w1, f1), (r2, w2, f2) = durations
    _longer_at_the_lower_ratio(judge, rule, "joint step", (r1, w1), (r2, w2))
    d1, d2 = w1.duration_s, w2.duration_s
    judge.passed(
        rule,
        f"duration {d1:.3f} s at {r1} % (fastest within the limits {f1:.3f} s), "
        f"{d2:.3f} s at {r2} % (fastest {f2:.3f} s); reported, not judged",
    )


@pytest.mark.needs(*JOINT_MOTION)
@pytest.mark.rules("MID.SPEED.3")
def test_joint_speed_never_exceeds_the_maximum_set(arm, middle, judge, session_):
    _full_only(session_, "the setMaxSpeedJoint round trips")
    rule = "MID.SPEED.3"
    tol = MotionTolerances.for_session(session_)
    n = arm.axis_num
    original = _max_joint(judge, rule, middle)
    lowered = [v * LOWERED_MAX_FRACTION for v in original]
    judge.expect_code(
        rule,
        middle.call("setMaxSpeedJoint", lowered),
        OK,
        f"setMaxSpeedJoint({lowered})",
    )
    envelope = session_.profile.envelope
    target = arm.step_target(envelope.max_step_rad, envelope_box=envelope.joint_box)
    trace = _joint_move(judge, rule, session_, middle, target)
    limit = np.asarray(lowered) * _ratio_fraction(arm)
    if not _speeds_within(trace, n, tol, limit) and _speeds_within(
        trace, n, tol, np.asarray(lowered)
    ):
        # Above the ratio's share of the lowered maximum, not above the
        # maximum itself: the lowered maximum shows only through the ratio
        # (the speed cap keeps the ratio low). Where the way back, under the
        # maximum read at the start, also runs above the ratio's share, it is
        # the ratio that is not kept (MID.SPEED.2's), and no evidence here.
        judge.expect_code(
            rule,
            middle.call("setMaxSpeedJoint", original),
            OK,
            f"setMaxSpeedJoint({original}) (the maximum read at the start)",
        )
        back = _joint_move(judge, rule, session_, middle, arm.baseline.start_joint[:n])
        if not _speeds_within(
            back, n, tol, np.asarray(original) * _ratio_fraction(arm)
        ):
            judge.blocked(
                rule,
                "setSpeedJoint",
                "OK (0), yet motions run faster than that share of the maximum",
                detail=f"at {arm.speed_ratio_percent} % under the maximum read at "
                "the start too: MID.SPEED.2's to judge",
            )
    _joint_speed_within(
        judge,
        rule,
        trace,
        n,
        tol,
        limit,
        f"peak joint speeds with the maximum lowered to {lowered} at "
        f"{arm.speed_ratio_percent} %",
    )


def _linear_target(judge, rule, middle, session_):
    """A pose LINEAR_STEP_M along z from the tool, toward the box's centre."""
    here, elbow, flag = _pose(judge, rule, middle)
    box = _box_of(judge, rule, middle)
    workspace = session_.profile.envelope.workspace_box
    lo, hi = box[2] if workspace is None else workspace[2]
    target = here.copy()
    target[2, 3] += LINEAR_STEP_M if here[2, 3] < (lo + hi) / 2 else -LINEAR_STEP_M
    return here, target, elbow, flag


def _linear_move(judge, rule, session_, middle, jara, pose, elbow, flag) -> Trace:
    return _watched(
        judge,
        rule,
        session_,
        lambda: middle.call("moveLinearCartesianAbs", _car(jara, pose, elbow, flag)),
        "moveLinearCartesianAbs along z",
    )


@pytest.mark.rules("MID.SPEED.2", "MID.SPEED.4")
def test_tool_speed_follows_the_ratio_and_the_maximum(
    arm, middle, judge, jara, session_, manip_info
):
    _full_only(session_, "joint speeds and setMaxSpeedCartesian round trips")
    rule = "MID.SPEED.2"
    _needs_linear_motion(judge, rule, manip_info)
    tol = MotionTolerances.for_session(session_)
    vmax = np.asarray(_max_cartesian(judge, rule, middle))
    here, target, elbow, flag = _linear_target(judge, rule, middle, session_)
    durations = []
    for ratio, goal in ((arm.speed_ratio_percent, target), (_lower_ratio(arm), here)):
        judge.expect_code(
            rule,
            middle.call("setSpeedCartesian", ratio),
            OK,
            f"setSpeedCartesian({ratio})",
        )
        trace = _linear_move(judge, rule, session_, middle, jara, goal, elbow, flag)
        require_trace(judge, rule, trace, "cartesian")
        judge_finding(
            judge,
            rule,
            speed_within(
                peak_speed_cartesian(trace, tol),
                vmax * ratio / 100.0,
                SPEED_MARGIN,
                f"peak tool speed (translation, rotation) at {ratio} % of "
                f"{vmax.tolist()}",
                "m/s or rad/s",
            ),
        )
        durations.append((ratio, _window(trace, arm.axis_num, tol)))
    _longer_at_the_lower_ratio(judge, rule, "linear step", *durations)
    rule = "MID.SPEED.4"
    lowered = vmax * LOWERED_MAX_FRACTION
    judge.expect_code(
        rule,
        middle.call("setSpeedCartesian", arm.speed_ratio_percent),
        OK,
        "setSpeedCartesian back to the cap",
    )
    judge.expect_code(
        rule,
        middle.call("setMaxSpeedCartesian", jara.CartesianSpeed(*lowered.tolist())),
        OK,
        f"setMaxSpeedCartesian({lowered.tolist()})",
    )
    trace = _linear_move(judge, rule, session_, middle, jara, target, elbow, flag)
    require_trace(judge, rule, trace, "cartesian")
    judge_finding(
        judge,
        rule,
        speed_within(
            peak_speed_cartesian(trace, tol),
            lowered * _ratio_fraction(arm),
            SPEED_MARGIN,
            f"peak tool speed with the maximum lowered to {lowered.tolist()}",
            "m/s or rad/s",
        ),
    )


def _needs_linear_motion(judge, rule: str, manip_info) -> None:
    if manip_info["axisNum"] < 4:
        judge.not_applicable(
            rule,
            f"a {manip_info['axisNum']}-axis arm answers NG to linear motions "
            "(spec 3.2), so no tool speed can be judged",
        )


@pytest.mark.needs(*JOINT_MOTION)
@pytest.mark.rules("MID.ACCEL.3", "MID.ACCEL.2")
def test_joint_acceleration_time_is_honoured(arm, middle, judge, session_):
    rule = "MID.ACCEL.3"
    tol = MotionTolerances.for_session(session_)
    n = arm.axis_num
    vmax = np.asarray(_max_joint(judge, rule, middle))
    minimum = _min_accel(judge, rule, middle, "Joint")
    accel_s = minimum * ACCEL_TEST_FACTOR
    try:
        judge.expect_code(
            "MID.ACCEL.2",
            middle.call("setAccelTimeJoint", accel_s),
            OK,
            f"setAccelTimeJoint({accel_s})",
        )
        # A refused value must leave the one just set in force (MID.ACCEL.2).
        below = minimum * gen.BELOW_MINIMUM_FRACTION / 2
        judge.expect_code(
            "MID.ACCEL.2",
            middle.call("setAccelTimeJoint", below),
            VALUE_ERR,
            f"setAccelTimeJoint({below}), below the minimum {minimum}",
        )
        envelope = session_.profile.envelope
        target = arm.step_target(envelope.max_step_rad, envelope_box=envelope.joint_box)
        ratio = _cruising_ratio(arm, target, vmax, accel_s)
        judge.expect_code(
            rule, middle.call("setSpeedJoint", ratio), OK, f"setSpeedJoint({ratio})"
        )
        start = arm.baseline.start_joint[:n]
        delta = [t - s for t, s in zip(target, start, strict=True)]
        waited_s = session_.timing.settle_s + fastest_ptp_duration_s(
            delta, vmax * ratio / 100.0, accel_s
        )
        trace, sent_s = _joint_move_since(
            judge, rule, session_, middle, target, waited_s
        )
        _require_arrival(judge, rule, trace, n, tol, waited_s)
        limit = vmax * (ratio / 100.0) / accel_s
        window_s = _accel_window_s(tol, accel_s, trace, n)
        peak = accel_within(
            peak_accel_joint(trace, n, tol, window_s),
            limit,
            _accel_margin(session_, accel_s),
            f"peak joint accelerations with accel time {accel_s:.3g} s",
            "rad/s²",
        )
        judge_finding(judge, rule, peak)
        judge.passed(rule, f"peak acceleration: {peak.actual}")
        proved = bound_within(
            accel_bound_joint(trace, n, tol, sent_s),
            limit,
            _accel_margin(session_, accel_s),
            f"joint accelerations with accel time {accel_s:.3g} s",
            "rad/s²",
        )
        judge_finding(judge, rule, proved)
        if _cruised(trace, n, tol, accel_s):
            finding = cruise_not_before(
                trace,
                n,
                accel_s,
                tol,
                "time from departure to cruise after a refused setAccelTimeJoint",
            )
            judge_finding(judge, "MID.ACCEL.2", finding)
            judge_finding(judge, rule, finding)
            judge.passed(rule, f"time to cruise: {finding.actual}, {finding.expected}")
        else:
            # The refused value in force would have doubled the acceleration
            # at least: the peak shows it when no cruise does.
            judge_finding(judge, "MID.ACCEL.2", peak)
            judge_finding(judge, "MID.ACCEL.2", proved)
            judge.passed(
                rule,
                f"the step did not cruise at {ratio} % with accel time "
                f"{accel_s:.3g} s: the time to cruise was not judged, the peak "
                "acceleration was",
            )
    finally:
        _restore_accel_time(arm, middle, "Joint", accel_s)


@pytest.mark.rules("MID.ACCEL.3")
def test_tool_acceleration_time_is_honoured(
    arm, middle, judge, jara, session_, manip_info
):
    _full_only(session_, "joint_acceleration_time_is_honoured")
    rule = "MID.ACCEL.3"
    _needs_linear_motion(judge, rule, manip_info)
    tol = MotionTolerances.for_session(session_)
    vmax = np.asarray(_max_cartesian(judge, rule, middle))
    accel_s = _min_accel(judge, rule, middle, "Cartesian") * ACCEL_TEST_FACTOR
    try:
        judge.expect_code(
            rule,
            middle.call("setAccelTimeCartesian", accel_s),
            OK,
            f"setAccelTimeCartesian({accel_s})",
        )
        _, target, elbow, flag = _linear_target(judge, rule, middle, session_)
        trace = _linear_move(judge, rule, session_, middle, jara, target, elbow, flag)
        require_trace(judge, rule, trace, "cartesian")
        peak = accel_within(
            peak_accel_cartesian(
                trace, tol, _accel_window_s(tol, accel_s, trace, None)
            ),
            vmax * _ratio_fraction(arm) / accel_s,
            _accel_margin(session_, accel_s),
            f"peak tool acceleration with accel time {accel_s:.3g} s",
            "m/s² or rad/s²",
        )
        judge_finding(judge, rule, peak)
        judge.passed(rule, f"peak acceleration: {peak.actual}")
    finally:
        _restore_accel_time(arm, middle, "Cartesian", accel_s)


# -- MID.LIMIT.1: the Cartesian soft-limit box ------------------------------------


@pytest.mark.needs(*SETTINGS_ONLY)
@pytest.mark.rules("MID.LIMIT.1")
def test_cartesian_box_default(arm, middle, judge):
    box = _box_of(judge, "MID.LIMIT.1", middle)
    bad = [
        ("xyz"[i], lo, hi)
        for i, (lo, hi) in enumerate(box)
        if math.isnan(lo) or math.isnan(hi) or lo > hi
    ]
    judge.check(
        "MID.LIMIT.1",
        not bad,
        "getSoftLimitCartesian",
        "x, y, z ranges with lower <= upper",
        f"axis, lower, upper: {bad}",
    )


def _tool_position(judge, rule, middle) -> list[float]:
    t, _, _ = _pose(judge, rule, middle)
    return [float(v) for v in t[:3, 3]]


@pytest.mark.needs(*SETTINGS_ONLY)
@pytest.mark.rules("MID.LIMIT.1")
@given(data=st.data())
def test_cartesian_box_round_trip(arm, middle, judge, jara, data):
    arm.reset()
    # Read once: the case moves nothing, and the draw's bounds must not follow
    # the feedback's noise from one example to the next.
    here = judge.once("tool", lambda: _tool_position(judge, "MID.LIMIT.1", middle))
    base = arm.baseline.soft_limit_cartesian
    # Sub-boxes of the arm's own box holding the tool: setting one can neither
    # widen the arm's limits nor leave the tool outside them.
    wanted = data.draw(
        gen.valid_limit_seq(base, min_width=BOX_MIN_WIDTH_M, containing=here),
        label="box",
    )
    reply = middle.call("setSoftLimitCartesian", *limit_seq(jara, wanted))
    judge.expect_code("MID.LIMIT.1", reply, OK, f"setSoftLimitCartesian({wanted})")
    got = _box_of(judge, "MID.LIMIT.1", middle)
    judge.check(
        "MID.LIMIT.1",
        _same_seq(sum(got, ()), sum((tuple(r) for r in wanted), ())),
        "getSoftLimitCartesian after an OK set",
        f"the set value {wanted}",
        f"{got}",
    )


@pytest.mark.needs(*SETTINGS_ONLY)
@pytest.mark.rules("MID.LIMIT.1", "RET.2")
@given(data=st.data())
def test_cartesian_box_invalid_is_refused(arm, middle, judge, jara, data):
    arm.reset()
    before = _box_of(judge, "MID.LIMIT.1", middle)
    axis = data.draw(st.integers(0, 2), label="axis")
    bad = data.draw(gen.invalid_limit_value(before[axis]), label="range")
    box = list(before)
    box[axis] = bad.value
    reply = middle.call("setSoftLimitCartesian", *limit_seq(jara, box))
    judge.expect_code(
        "MID.LIMIT.1",
        reply,
        VALUE_ERR,
        f"setSoftLimitCartesian with {bad.reason} on {'xyz'[axis]}",
    )
    after = _box_of(judge, "RET.2", middle)
    judge.check(
        "RET.2",
        after == before,
        "getSoftLimitCartesian after a refused set",
        f"the old box {before}",
        f"{after}",
    )


@pytest.mark.needs(*JOINT_MOTION)
@pytest.mark.rules("MID.LIMIT.1")
def test_cartesian_box_applies_to_joint_motions(
    arm, common, middle, judge, jara, session_
):
    """Joint and Cartesian limits apply together: a joint motion inside the
    joint limits whose tool path crosses a narrowed box is refused up front or
    stopped at the box with alarm 0x00000005."""
    _full_only(session_, "the setSoftLimitCartesian round trips")
    rule = "MID.LIMIT.1"
    noise = session_.profile.feedback_noise
    envelope = session_.profile.envelope
    start = arm.baseline.start_joint[: arm.axis_num]
    target = arm.step_target(envelope.max_step_rad, envelope_box=envelope.joint_box)
    p0 = _tool_position(judge, rule, middle)
    # Where the tool stands at the target, under the arm's own box.
    _move_and_settle(
        judge, rule, common, middle, arm, session_, "movePTPJointAbs", target
    )
    p1 = _tool_position(judge, rule, middle)
    _move_and_settle(
        judge, rule, common, middle, arm, session_, "movePTPJointAbs", start
    )
    axis = max(range(3), key=lambda i: abs(p1[i] - p0[i]))
    travel = p1[axis] - p0[axis]
    if abs(travel) < 2 * BOX_MARGIN_M:
        judge.not_applicable(
            rule, f"the joint step moves the tool only {abs(travel):.4f} m"
        )
    box = list(arm.baseline.soft_limit_cartesian)
    edge = p0[axis] + travel / 2
    lo, hi = box[axis]
    box[axis] = (lo, edge) if travel > 0 else (edge, hi)
    judge.expect_code(
        rule,
        middle.call("setSoftLimitCartesian", *limit_seq(jara, box)),
        OK,
        f"setSoftLimitCartesian narrowing {'xyz'[axis]} to {box[axis]}",
    )
    # Sampled until the arm rests, by the bit and the joints (the bit alone
    # would end the watch at once on an arm that never sets it).
    move, trace = watch_motion(
        session_, lambda: middle.call("movePTPJointAbs", target), state=True
    )
    judge.expect_code(rule, move, (OK, VALUE_ERR), "movePTPJointAbs across the box")
    if move.code == VALUE_ERR:
        moved = joints_of(judge, rule, common)[: arm.axis_num]
        judge.check(
            rule,
            max_abs_diff(moved, start) <= unmoved_rad(noise),
            "movePTPJointAbs refused with VALUE_ERR (its path leaves the box)",
            "nothing moved",
            f"joints {moved}, start {start}",
        )
        return
    require_trace(judge, rule, trace, "cartesian")
    worst = max(
        max(box[axis][0] - s.position[axis], s.position[axis] - box[axis][1])
        for s in trace.poses
    )
    worst = max(worst, 0.0)
    tolerance = CARTESIAN_REACHED_M
    judge.check(
        rule,
        worst <= tolerance,
        f"tool {'xyz'[axis]} during a joint motion with the box narrowed",
        f"never past the box by more than {tolerance:g} m",
        f"{worst:.4g} m past it",
    )
    alarms = read(judge, rule, common, "getActiveAlarm")
    codes = [int(a.code) for a in alarms]
    judge.check(
        rule,
        ALARM_CARTESIAN_SOFT_LIMIT in codes,
        "getActiveAlarm after an accepted joint motion across the Cartesian box",
        "alarm 0x00000005 (the arm stopped at the box)",
        f"alarms {[hex(c) for c in codes]}",
    )


# -- MID.FRAME.1: the base offset ---------------------------------------------------


def _offsets() -> st.SearchStrategy[list[list[float]]]:
    span = (-OFFSET_MAX_TRANSLATION_M, OFFSET_MAX_TRANSLATION_M)
    return gen.valid_hg_matrix((span, span, span), max_angle_rad=OFFSET_MAX_ANGLE_RAD)


@pytest.mark.needs(*SETTINGS_ONLY)
@pytest.mark.rules("MID.FRAME.1")
def test_base_offset_default_is_identity(arm, middle, judge):
    got = _hg4(read(judge, "MID.FRAME.1", middle, "getBaseOffset"))
    # A run starts from the arm as found; the baseline is what it read then.
    identity = _pose_gap(got, np.eye(4)) <= READBACK_RELATIVE
    zero = float(np.max(np.abs(got[:3, :]))) <= READBACK_RELATIVE
    rigid = (
        float(np.max(np.abs(got[:3, :3].T @ got[:3, :3] - np.eye(3))))
        <= (ORTHONORMAL_TOLERANCE)
        and abs(float(np.linalg.det(got[:3, :3])) - 1.0) <= ORTHONORMAL_TOLERANCE
    )
    if not identity and rigid:
        # A proper offset other than the identity: the spec speaks only of an
        # offset never set, and an integrator (or an earlier client) may have
        # set this one; the suite cannot tell. Judged on a freshly started arm.
        judge.not_applicable(
            "MID.FRAME.1",
            f"getBaseOffset read {_hg_list(got)} at the start, a rigid transform "
            "other than the identity: it may have been set before the run, and "
            "the default is judged only of an offset never set (start the arm "
            "afresh to judge it)",
        )
    judge.lenient(
        "MID.FRAME.1",
        identity,
        zero,
        "getBaseOffset of an arm whose offset the suite never set",
        "the identity (no offset)",
        f"{_hg_list(got)}",
        "an all-zero matrix read as 'the offset is 0'",
    )


@pytest.mark.needs(*SETTINGS_ONLY)
@pytest.mark.rules("MID.FRAME.1")
@given(data=st.data())
def test_base_offset_changes_feedback_exactly(arm, middle, judge, data, session_):
    arm.reset()
    rule = "MID.FRAME.1"
    old = _hg4(read(judge, rule, middle, "getBaseOffset"))
    if float(np.max(np.abs(old[:3, :3]))) == 0.0:
        old = np.eye(4)  # lenient "no offset" read as all zeros
    before, _, _ = _pose(judge, rule, middle)
    offset = _hg4(data.draw(_offsets(), label="offset"))
    # T_robot = offset⁻¹ · T_arm, and T_arm = old · T_robot before the change.
    predicted = np.linalg.inv(offset) @ old @ before
    box = _box_of(judge, rule, middle)
    assume(_inside_box(predicted[:3, 3], box, BOX_MARGIN_M))
    reply = middle.call("setBaseOffset", _hg_list(offset))
    judge.expect_code(rule, reply, OK, f"setBaseOffset({_hg_list(offset)})")
    got = _hg4(read(judge, rule, middle, "getBaseOffset"))
    judge.check(
        rule,
        _pose_gap(got, offset) <= READBACK_RELATIVE,
        "getBaseOffset after an OK set",
        f"the set value {_hg_list(offset)}",
        f"{_hg_list(got)}",
    )
    after, _, _ = _pose(judge, rule, middle)
    gap = _pose_gap(after, predicted)
    tolerance = _frame_tolerance(session_, arm)
    judge.check(
        rule,
        gap <= tolerance,
        "getFeedbackPosCartesian at rest after setBaseOffset",
        f"offset⁻¹ · T_arm = {_hg_list(predicted)} within {tolerance:g}",
        f"{_hg_list(after)} (off by {gap:.3g})",
    )


@pytest.mark.needs(*SETTINGS_ONLY)
@pytest.mark.rules("MID.FRAME.1", "RET.2")
@given(data=st.data())
def test_base_offset_invalid_rotation_is_refused(arm, middle, judge, data):
    arm.reset()
    before = _hg4(read(judge, "MID.FRAME.1", middle, "getBaseOffset"))
    span = (-OFFSET_MAX_TRANSLATION_M, OFFSET_MAX_TRANSLATION_M)
    bad = data.draw(gen.invalid_hg_matrix((span, span, span)), label="offset")
    judge.expect_code(
        "MID.FRAME.1",
        middle.call("setBaseOffset", bad.value),
        VALUE_ERR,
        f"setBaseOffset with {bad.reason}",
    )
    after = _hg4(read(judge, "RET.2", middle, "getBaseOffset"))
    judge.check(
        "RET.2",
        _pose_gap(after, before) == 0.0,
        "getBaseOffset after a refused setBaseOffset",
        f"the old offset {_hg_list(before)}",
        f"{_hg_list(after)}",
    )


def _step_toward_centre(t: np.ndarray, box) -> np.ndarray:
    """The pose ``t`` moved FRAME_MOVE_STEP_M along z toward the box's centre."""
    lo, hi = box[2]
    sign = 1.0 if t[2, 3] < (lo + hi) / 2 else -1.0
    out = t.copy()
    out[2, 3] += sign * FRAME_MOVE_STEP_M
    return out


@pytest.mark.rules("MID.FRAME.1")
def test_base_offset_applies_to_targets(
    arm, common, middle, judge, jara, session_, manip_info
):
    """A Cartesian target is read in the robot frame the offset defines."""
    rule = "MID.FRAME.1"
    _needs_cartesian_motion(judge, rule, manip_info)
    noise = session_.profile.feedback_noise
    old = read(judge, rule, middle, "getBaseOffset")
    before, elbow, flag = _pose(judge, rule, middle)
    offset = np.eye(4)
    offset[:3, 3] = [OFFSET_MAX_TRANSLATION_M / 2, 0.0, 0.0]
    judge.expect_code(
        rule, middle.call("setBaseOffset", _hg_list(offset)), OK, "setBaseOffset"
    )
    here, _, _ = _pose(judge, rule, middle)
    box = _box_of(judge, rule, middle)
    target = _step_toward_centre(here, box)
    reply = middle.call("movePTPCartesianAbs", _car(jara, target, elbow, flag))
    judge.expect_code(rule, reply, OK, "movePTPCartesianAbs in the offset frame")
    _wait_still(judge, rule, common, arm, noise)
    reached, _, _ = _pose(judge, rule, middle)
    judge.check(
        rule,
        _pose_gap(reached, target) <= CARTESIAN_REACHED_M,
        "getFeedbackPosCartesian after a target given in the offset frame",
        f"the target {_hg_list(target)}",
        f"{_hg_list(reached)}",
    )
    judge.expect_code(
        rule, middle.call("setBaseOffset", old), OK, "setBaseOffset(the old offset)"
    )
    unshifted, _, _ = _pose(judge, rule, middle)
    old4 = _hg4(old)
    if float(np.max(np.abs(old4[:3, :3]))) == 0.0:
        old4 = np.eye(4)  # lenient "no offset" read as all zeros
    # T_arm = offset · T_robot, read again as old⁻¹ · T_arm.
    expected = np.linalg.inv(old4) @ offset @ target
    judge.check(
        rule,
        _pose_gap(unshifted, expected) <= CARTESIAN_REACHED_M,
        "the same pose read back without the offset",
        f"old⁻¹ · offset · target = {_hg_list(expected)}",
        f"{_hg_list(unshifted)}",
    )
    judge.check(
        rule,
        abs(unshifted[2, 3] - before[2, 3]) > FRAME_MOVE_STEP_M / 2,
        "the tool's height after the motion",
        f"moved by about {FRAME_MOVE_STEP_M} m",
        f"moved by {abs(unshifted[2, 3] - before[2, 3]):.4f} m",
    )


# -- MID.FRAME.2: the control-point offset -----------------------------------------


@pytest.mark.needs(*SETTINGS_ONLY)
@pytest.mark.rules("MID.FRAME.2")
@given(data=st.data())
def test_control_point_offset_changes_feedback(
    arm, middle, judge, jara, data, session_
):
    """T_fb = B⁻¹·F·C: with C = I the feedback is the flange; with C = X it is
    the flange times X. The offset found (C0 = T_I⁻¹·T_0) is put back."""
    arm.reset()
    rule = "MID.FRAME.2"
    tolerance = _frame_tolerance(session_, arm)
    first = middle.call("getFeedbackPosCartesian")
    if first.code != OK:
        # Without the feedback the rule has no evidence and the offset found
        # could not be put back anyway; the setter's own reply is still the
        # rule's: the identity (the flange itself) is an offset every arm at
        # rest takes. Then the feedback blocks the rule.
        judge.expect_code(
            rule,
            middle.call("setControlPointOffset", IDENTITY_HG),
            OK,
            "setControlPointOffset(identity), Cartesian feedback unreadable",
        )
    t0, _, _ = _pose(judge, rule, middle)
    judge.expect_code(
        rule,
        middle.call("setControlPointOffset", IDENTITY_HG),
        OK,
        "setControlPointOffset(identity)",
    )
    try:
        flange, _, _ = _pose(judge, rule, middle)
        tool = _hg4(data.draw(_offsets(), label="offset"))
        predicted = flange @ tool
        assume(
            _inside_box(predicted[:3, 3], _box_of(judge, rule, middle), BOX_MARGIN_M)
        )
        judge.expect_code(
            rule,
            middle.call("setControlPointOffset", _hg_list(tool)),
            OK,
            f"setControlPointOffset({_hg_list(tool)})",
        )
        got, _, _ = _pose(judge, rule, middle)
        gap = _pose_gap(got, predicted)
        judge.check(
            rule,
            gap <= tolerance,
            "getFeedbackPosCartesian after setControlPointOffset",
            f"flange · offset = {_hg_list(predicted)} within {tolerance:g}",
            f"{_hg_list(got)} (off by {gap:.3g})",
        )
    finally:
        _restore_control_point(judge, rule, middle, flange_of=t0)


def _restore_control_point(judge, rule, middle, flange_of: np.ndarray) -> None:
    """Set the control-point offset that made the feedback ``flange_of``.

    Only the pose at the arm's current place tells it: C0 = T_I⁻¹ · T_0, with
    T_I the feedback under the identity. The arm has not moved since T_0.
    """
    if middle.call("setControlPointOffset", IDENTITY_HG).code != OK:
        return
    reply = middle.call("getFeedbackPosCartesian")
    if reply.code != OK:
        return
    flange = _hg4(reply.value.carPos)
    original = np.linalg.inv(flange) @ flange_of
    middle.call("setControlPointOffset", _hg_list(original))


@pytest.mark.rules("MID.FRAME.2")
def test_control_point_offset_applies_to_targets(
    arm, common, middle, judge, jara, session_, manip_info
):
    """A Cartesian target is where the control point goes, not the flange."""
    rule = "MID.FRAME.2"
    _needs_cartesian_motion(judge, rule, manip_info)
    noise = session_.profile.feedback_noise
    t0, elbow, flag = _pose(judge, rule, middle)
    judge.expect_code(
        rule,
        middle.call("setControlPointOffset", IDENTITY_HG),
        OK,
        "setControlPointOffset(identity)",
    )
    flange0, _, _ = _pose(judge, rule, middle)
    tool = np.eye(4)
    tool[:3, 3] = [0.0, 0.0, OFFSET_MAX_TRANSLATION_M]
    try:
        judge.expect_code(
            rule,
            middle.call("setControlPointOffset", _hg_list(tool)),
            OK,
            "setControlPointOffset(a tool along the flange's z)",
        )
        here, _, _ = _pose(judge, rule, middle)
        target = _step_toward_centre(here, _box_of(judge, rule, middle))
        reply = middle.call("movePTPCartesianAbs", _car(jara, target, elbow, flag))
        judge.expect_code(rule, reply, OK, "movePTPCartesianAbs of the control point")
        _wait_still(judge, rule, common, arm, noise)
        reached, _, _ = _pose(judge, rule, middle)
        judge.check(
            rule,
            _pose_gap(reached, target) <= CARTESIAN_REACHED_M,
            "getFeedbackPosCartesian with the tool offset after the motion",
            f"the target {_hg_list(target)}",
            f"{_hg_list(reached)}",
        )
        judge.expect_code(
            rule,
            middle.call("setControlPointOffset", IDENTITY_HG),
            OK,
            "setControlPointOffset(identity)",
        )
        flange, _, _ = _pose(judge, rule, middle)
        expected = target @ np.linalg.inv(tool)
        judge.check(
            rule,
            _pose_gap(flange, expected) <= CARTESIAN_REACHED_M,
            "the flange's pose after the control point was moved to the target",
            f"target · offset⁻¹ = {_hg_list(expected)}",
            f"{_hg_list(flange)}",
        )
    finally:
        # C0 = F0⁻¹ · T0 with F0, T0 read at the start pose; set it back.
        middle.call("stop")
        arm.wait_at_rest()
        middle.call("setControlPointOffset", _hg_list(np.linalg.inv(flange0) @ t0))


# -- MID.HOME.1 / MID.HOME.2 --------------------------------------------------------


def _home(judge, rule, middle) -> list[float]:
    return [float(v) for v in read(judge, rule, middle, "getHome")]


@pytest.mark.needs(*SETTINGS_ONLY)
@pytest.mark.rules("MID.HOME.1")
def test_home_default(arm, middle, judge, manip_info):
    home = _home(judge, "MID.HOME.1", middle)
    judge.check(
        "MID.HOME.1",
        len(home) == manip_info["axisNum"] and all(math.isfinite(v) for v in home),
        "getHome",
        f"{manip_info['axisNum']} finite values, one per arm axis",
        f"{home}",
    )


@pytest.mark.needs(*SETTINGS_IN_LIMITS)
@pytest.mark.rules("MID.HOME.1")
@given(data=st.data())
def test_home_round_trip(arm, middle, judge, session_, data):
    arm.reset()
    # Inside the soft limits and the envelope: a later goHome stays safe.
    box = arm.joint_box(session_.profile.envelope.joint_box)
    wanted = data.draw(gen.valid_joint_pos(box), label="home")
    judge.expect_code(
        "MID.HOME.1", middle.call("setHome", wanted), OK, f"setHome({wanted})"
    )
    got = _home(judge, "MID.HOME.1", middle)
    judge.check(
        "MID.HOME.1",
        _same_seq(got, wanted),
        "getHome after an OK setHome",
        f"the set value {wanted}",
        f"{got}",
    )


@pytest.mark.needs(*SETTINGS_ONLY, AXES)
@pytest.mark.rules("MID.HOME.2")
@given(data=st.data())
def test_home_invalid_is_refused(arm, common, middle, judge, data):
    """The refusal needs only the axis count: where the joint soft limits
    cannot be read, only values invalid whatever they are (wrong length, NaN)
    are drawn, around STAND_IN_LIMIT_RAD; that the old home stays is then
    blocked by getHome if it cannot be read, after the refusal is judged."""
    arm.reset()
    rule = "MID.HOME.2"
    before_reply = middle.call("getHome")
    known = arm.baseline.soft_limit_joint
    if known:
        candidates = st.one_of(
            gen.invalid_joint_pos(known), gen.joint_pos_outside(known)
        )
    else:
        candidates = gen.invalid_joint_pos(
            [STAND_IN_LIMIT_RAD] * arm.axis_num,
            kinds=(gen.InvalidKind.WRONG_LENGTH, gen.InvalidKind.NAN),
        )
    bad = data.draw(candidates, label="home")
    judge.expect_code(
        rule, middle.call("setHome", bad.value), VALUE_ERR, f"setHome with {bad.reason}"
    )
    before = [float(v) for v in judge.value(rule, before_reply, "getHome")]
    after = _home(judge, rule, middle)
    judge.check(
        rule,
        _same_seq(after, before),
        f"getHome after a refused setHome ({bad.reason})",
        f"the old home {before}",
        f"{after}",
    )
