"""The reference arm's engine in-process (no CORBA), with a 2 ms cycle.

Waits poll the state with deadlines derived from the planned end of motion,
the command cycle and JARA_TEST_TIMEOUT_SCALE, never with bare sleeps.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Callable, Iterator

import numpy as np
import pytest

from reference_impl import engine as eng
from reference_impl.kinematics import Kinematics
from reference_impl.models import load_model

pytestmark = pytest.mark.timing

TIMEOUT_SCALE = float(os.environ.get("JARA_TEST_TIMEOUT_SCALE", "1"))
CMD_CYCLE_S = 0.002
# Slack past the planned end: scheduling jitter of a loaded 2-core machine.
SLACK_CYCLES = 50
EXACT = 1e-12
PATH_TOLERANCE_M = 1e-4

_KIN: dict[str, tuple] = {}


def _model(name: str, gripper: bool = True):
    key = f"{name}:{gripper}"
    if key not in _KIN:
        model = load_model(name, gripper=gripper)
        _KIN[key] = (model, Kinematics(model))
    return _KIN[key]


@pytest.fixture
def make_engine() -> Iterator[Callable[..., eng.Engine]]:
    started: list[eng.Engine] = []

    def make(
        name: str = "six_axis", queue_depth: int = 8, gripper: bool = True
    ) -> eng.Engine:
        model, kin = _model(name, gripper)
        e = eng.Engine(model, kin, cmd_cycle_s=CMD_CYCLE_S, queue_depth=queue_depth)
        e.start()
        started.append(e)
        return e

    yield make
    for e in started:
        e.shutdown()


def ready(e: eng.Engine, ratio: int = 100) -> None:
    assert e.servo_on().code == eng.OK
    assert e.set_speed_joint(ratio).code == eng.OK
    assert e.set_speed_cartesian(ratio).code == eng.OK


def slack_s(e: eng.Engine) -> float:
    return SLACK_CYCLES * e.cmd_cycle_s * TIMEOUT_SCALE


def wait_until(e: eng.Engine, pred: Callable[[], bool], what: str) -> None:
    deadline = e.planned_rest_time() + slack_s(e)
    while not pred():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(e.cmd_cycle_s)


def wait_idle(e: eng.Engine) -> None:
    wait_until(e, lambda: not e.state_bits() & eng.BIT_MOVING, "the arm at rest")


def sample_while_moving(e: eng.Engine, getter: Callable[[], object]) -> list:
    out = []
    deadline = e.planned_rest_time() + slack_s(e)
    while e.state_bits() & eng.BIT_MOVING:
        assert time.monotonic() < deadline, "timed out sampling a motion"
        out.append(getter())
        time.sleep(e.cmd_cycle_s)
    out.append(getter())
    return out


def moved(home: list[float], axis: int, delta: float) -> list[float]:
    q = list(home)
    q[axis] += delta
    return q


# --------------------------------------------------------------- basics


def test_initial_state_and_speed_ratio_zero_refused(make_engine):
    e = make_engine()
    assert e.state_bits() == 0
    assert e.feedback_joint()[:6] == list(e.home())
    assert len(e.feedback_joint()) == 7  # six axes and the gripper
    assert e.move_ptp_joint(e.home(), False).code == eng.NOT_SV_ON_ERR
    assert e.servo_on().code == eng.OK
    assert e.servo_on().code == eng.OK  # idempotent
    reply = e.move_ptp_joint(moved(e.home(), 0, 0.1), False)
    assert reply.code == eng.STATUS_ERR and "speed ratio" in reply.comment
    assert e.state_bits() == eng.BIT_SERVO
    assert e.manip_info() == (e.model.manufacturer, e.model.type_name, 6, 2, True)


def test_motion_reaches_target_and_moving_bit_follows(make_engine):
    e = make_engine()
    ready(e)
    target = moved(e.home(), 1, 0.3)
    t0 = time.monotonic()
    assert e.move_ptp_joint(target, False).code == eng.OK
    assert time.monotonic() - t0 < 0.1  # returns at once (MID.MOVE.8)
    assert e.state_bits() & eng.BIT_MOVING
    wait_idle(e)
    assert e.state_bits() == eng.BIT_SERVO
    np.testing.assert_allclose(e.feedback_joint()[:6], target, atol=EXACT)


def test_queue_runs_in_order_and_relative_starts_where_previous_ended(make_engine):
    e = make_engine()
    ready(e)
    home = e.home()
    a = moved(home, 0, 0.25)
    assert e.move_ptp_joint(a, False).code == eng.OK
    assert e.move_ptp_joint([0, 0.2, 0, 0, 0, 0], True).code == eng.OK
    samples = sample_while_moving(e, e.feedback_joint)
    for q in samples:
        if abs(q[1] - home[1]) > EXACT:
            # J2 moves only once the first motion has ended exactly at a.
            assert q[0] == pytest.approx(a[0], abs=EXACT)
    final = e.feedback_joint()
    np.testing.assert_allclose(final[:6], np.add(a, [0, 0.2, 0, 0, 0, 0]), atol=EXACT)


def test_queue_full_sets_the_bit_and_refuses(make_engine):
    e = make_engine(queue_depth=3)
    ready(e, ratio=20)
    home = e.home()
    for k in range(3):
        assert e.move_ptp_joint(moved(home, 0, 0.1 * (k + 1)), False).code == eng.OK
    assert e.state_bits() & eng.BIT_QUEUE_FULL
    before = e.planned_rest_time()
    assert e.move_ptp_joint(home, False).code == eng.FULL_MOTION_QUEUE_ERR
    assert e.planned_rest_time() == before  # the refusal queued nothing
    assert e.stop().code == eng.OK
    assert not e.state_bits() & eng.BIT_QUEUE_FULL
    wait_idle(e)


def test_getter_equals_the_plan_at_the_same_instant(make_engine):
    e = make_engine()
    ready(e)
    target = moved(moved(e.home(), 0, 0.4), 2, -0.3)
    assert e.move_ptp_joint(target, False).code == eng.OK
    checked = 0
    while e.state_bits() & eng.BIT_MOVING:
        t1 = time.monotonic()
        q = np.array(e.feedback_joint())
        t2 = time.monotonic()
        lo, hi = np.array(e.planned_joint_at(t1)), np.array(e.planned_joint_at(t2))
        # Each axis moves monotonically: the reading lies between the plan
        # at the instants just before and just after the call.
        assert np.all(q >= np.minimum(lo, hi) - EXACT)
        assert np.all(q <= np.maximum(lo, hi) + EXACT)
        checked += 1
        time.sleep(e.cmd_cycle_s)
    assert checked > 5
    starts = np.diff(e.servo_cycle_starts())
    assert np.median(starts) == pytest.approx(CMD_CYCLE_S, rel=0.25)


# ---------------------------------------------------------- flow control


def test_pause_then_resume_reaches_the_original_target_then_the_queue(make_engine):
    e = make_engine()
    ready(e, ratio=30)
    home = e.home()
    first = moved(home, 0, 0.6)
    assert e.move_ptp_joint(first, False).code == eng.OK
    wait_until(e, lambda: abs(e.feedback_joint()[0] - home[0]) > 0.05, "motion")
    assert e.pause().code == eng.OK
    assert e.state_bits() & eng.BIT_PAUSED
    wait_idle(e)
    bits = e.state_bits()
    assert bits & eng.BIT_PAUSED and not bits & eng.BIT_MOVING
    halted = e.feedback_joint()
    assert home[0] < halted[0] < first[0]
    # Accepted while paused, but nothing moves until resume.
    assert e.move_ptp_joint([0, 0.1, 0, 0, 0, 0], True).code == eng.OK
    assert e.pause().code == eng.OK  # already paused: ignored
    assert e.feedback_joint() == halted
    assert not e.state_bits() & eng.BIT_MOVING
    assert e.resume().code == eng.OK
    assert not e.state_bits() & eng.BIT_PAUSED
    samples = sample_while_moving(e, e.feedback_joint)
    assert any(q[0] == pytest.approx(first[0], abs=EXACT) for q in samples)
    np.testing.assert_allclose(
        e.feedback_joint()[:6], np.add(first, [0, 0.1, 0, 0, 0, 0]), atol=EXACT
    )
    assert e.resume().code == eng.OK  # not paused: ignored
    assert e.pause().code == eng.OK  # at rest: ignored
    assert not e.state_bits() & eng.BIT_PAUSED


def test_stop_decelerates_discards_and_new_commands_start_there(make_engine):
    e = make_engine()
    ready(e, ratio=30)
    home = e.home()
    assert e.move_ptp_joint(moved(home, 0, 0.6), False).code == eng.OK
    assert e.move_ptp_joint(moved(home, 1, 0.3), False).code == eng.OK
    wait_until(e, lambda: abs(e.feedback_joint()[0] - home[0]) > 0.05, "motion")
    assert e.stop().code == eng.OK
    assert e.state_bits() & eng.BIT_MOVING  # decelerating: still moving
    wait_idle(e)
    assert e.state_bits() == eng.BIT_SERVO
    stopped = e.feedback_joint()
    assert home[0] < stopped[0] < home[0] + 0.6
    assert stopped[1] == home[1]  # the queued motion was discarded
    assert e.move_ptp_joint([0, 0, 0.1, 0, 0, 0], True).code == eng.OK
    wait_idle(e)
    np.testing.assert_allclose(
        e.feedback_joint()[:6], np.add(stopped[:6], [0, 0, 0.1, 0, 0, 0]), atol=EXACT
    )


def test_stop_while_paused_leaves_the_pause(make_engine):
    e = make_engine()
    ready(e, ratio=30)
    assert e.move_ptp_joint(moved(e.home(), 0, 0.5), False).code == eng.OK
    assert e.pause().code == eng.OK
    wait_idle(e)
    assert e.stop().code == eng.OK
    assert e.state_bits() == eng.BIT_SERVO
    assert e.resume().code == eng.OK
    assert e.state_bits() == eng.BIT_SERVO  # nothing left to resume


def test_servo_off_stops_at_once(make_engine):
    e = make_engine()
    ready(e, ratio=30)
    assert e.move_ptp_joint(moved(e.home(), 0, 0.6), False).code == eng.OK
    wait_until(e, lambda: e.feedback_joint()[0] > e.home()[0] + 0.05, "motion")
    assert e.servo_off().code == eng.OK
    frozen = e.feedback_joint()
    assert e.state_bits() == 0
    assert e.feedback_joint() == frozen
    assert e.move_ptp_joint(e.home(), False).code == eng.NOT_SV_ON_ERR
    assert e.stop().code == eng.OK and e.pause().code == eng.OK  # ignored
    assert e.servo_on().code == eng.OK
    assert e.feedback_joint() == frozen


# -------------------------------------------------------------- refusals


def test_refusals_change_nothing(make_engine):
    e = make_engine()
    ready(e)
    home = e.home()
    limits = e.soft_limit_joint()
    outside = moved(home, 0, limits[0][1] + 0.1 - home[0])
    assert e.move_ptp_joint(outside, False).code == eng.VALUE_ERR
    pose, elbow, flag = e.feedback_cartesian()
    far = pose.copy()
    far[:3, 3] = [5.0, 0.0, 0.5]
    assert e.move_ptp_cartesian(far, elbow, flag, False).code == eng.VALUE_ERR
    assert e.move_linear(far, elbow, flag, False).code == eng.VALUE_ERR
    assert e.state_bits() == eng.BIT_SERVO
    assert e.feedback_joint()[:6] == home
    # Settings keep their old values when refused.
    rated = e.max_speed_joint()
    assert e.set_max_speed_joint([v * 2 for v in rated]).code == eng.VALUE_ERR
    assert e.max_speed_joint() == rated
    assert e.set_home(outside).code == eng.VALUE_ERR and e.home() == home
    bad = list(limits)
    bad[0] = (1.0, -1.0)
    assert e.set_soft_limit_joint(bad).code == eng.VALUE_ERR
    bad[0] = (-10.0, 10.0)
    assert e.set_soft_limit_joint(bad).code == eng.VALUE_ERR
    assert e.soft_limit_joint() == limits
    t_min = e.min_accel_time_joint()
    assert e.set_min_accel_time_joint(t_min / 2).code == eng.VALUE_ERR
    assert e.set_accel_time_joint(t_min / 2).code == eng.VALUE_ERR
    assert e.min_accel_time_joint() == t_min
    assert e.set_speed_joint(101).code == eng.VALUE_ERR
    # Frames and limits cannot change under a moving arm.
    assert e.move_ptp_joint(moved(home, 0, 0.3), False).code == eng.OK
    assert e.set_soft_limit_joint(limits).code == eng.STATUS_ERR
    assert e.set_base_offset(np.eye(4)).code == eng.STATUS_ERR
    wait_idle(e)
    assert e.set_soft_limit_joint(limits).code == eng.OK


def test_settings_round_trip(make_engine):
    e = make_engine()
    limits = [(lo + 0.1, up - 0.1) for lo, up in e.soft_limit_joint()]
    assert e.set_soft_limit_joint(limits).code == eng.OK
    assert e.soft_limit_joint() == limits
    box = ((-0.5, 0.9), (-0.8, 0.8), (0.0, 1.2))
    assert e.set_soft_limit_cartesian(*box).code == eng.OK
    assert e.soft_limit_cartesian() == box
    speeds = [v / 2 for v in e.max_speed_joint()]
    assert e.set_max_speed_joint(speeds).code == eng.OK
    assert e.max_speed_joint() == speeds
    assert e.set_max_speed_cartesian(0.5, 1.0).code == eng.OK
    assert e.max_speed_cartesian() == (0.5, 1.0)
    assert e.set_min_accel_time_joint(0.3).code == eng.OK
    assert e.min_accel_time_joint() == 0.3
    assert e.set_accel_time_joint(0.2).code == eng.VALUE_ERR  # below the new min
    assert e.set_accel_time_joint(0.4).code == eng.OK
    assert e.set_min_accel_time_cartesian(0.25).code == eng.OK
    assert e.min_accel_time_cartesian() == 0.25
    home = [0.1, 0.2, -0.3, 0.0, 1.0, 0.5]
    assert e.set_home(home).code == eng.OK and e.home() == home
    np.testing.assert_array_equal(e.base_offset(), np.eye(4))


def test_base_offset_moves_cartesian_feedback_by_its_inverse(make_engine):
    e = make_engine()
    before, _, _ = e.feedback_cartesian()
    offset = np.eye(4)
    c, s = math.cos(0.3), math.sin(0.3)
    offset[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    offset[:3, 3] = [0.1, -0.2, 0.05]
    assert e.set_base_offset(offset).code == eng.OK
    np.testing.assert_array_equal(e.base_offset(), offset)
    after, _, _ = e.feedback_cartesian()
    np.testing.assert_allclose(after, np.linalg.inv(offset) @ before, atol=1e-12)


def test_accel_time_stretches_the_motion(make_engine):
    e = make_engine()
    ready(e)
    start = time.monotonic()
    assert e.move_ptp_joint(moved(e.home(), 0, 0.2), False).code == eng.OK
    fast = e.planned_rest_time() - start
    wait_idle(e)
    assert e.set_accel_time_joint(0.4).code == eng.OK
    start = time.monotonic()
    assert e.move_ptp_joint(e.home(), False).code == eng.OK
    slow = e.planned_rest_time() - start
    assert slow > fast + 0.15
    wait_idle(e)


# ---------------------------------------------------------- soft limits


def test_ptp_leaving_the_box_stops_at_the_limit_with_alarm(make_engine):
    e = make_engine()
    ready(e)
    home = e.home()
    assert e.move_ptp_joint(moved(home, 0, -0.5), False).code == eng.OK
    wait_idle(e)
    x_end = e.feedback_cartesian()[0][0, 3]
    x_peak = e.feedback_cartesian()[0][0, 3] / math.cos(0.5)  # J1 = 0 is nearest x
    x_limit = 0.5 * (x_end + x_peak)
    box = list(e.soft_limit_cartesian())
    box[0] = (box[0][0], x_limit)
    assert e.set_soft_limit_cartesian(*box).code == eng.OK
    assert e.move_ptp_joint(moved(home, 0, 0.5), False).code == eng.OK
    assert e.move_ptp_joint(home, False).code == eng.OK  # discarded by the alarm
    wait_idle(e)
    alarms = e.active_alarms()
    assert [a.code for a in alarms] == [eng.ALARM_CARTESIAN_SOFT_LIMIT]
    assert alarms[0].severity == "WARNING" and "x" in alarms[0].description
    x = e.feedback_cartesian()[0][0, 3]
    assert x <= x_limit and x_limit - x < PATH_TOLERANCE_M
    assert e.state_bits() & eng.BIT_ALARM
    assert e.move_ptp_joint(home, False).code == eng.STATUS_ERR
    assert e.servo_on().code == eng.STATUS_ERR
    assert e.clear_alarms().code == eng.OK
    assert e.active_alarms() == [] and not e.state_bits() & eng.BIT_ALARM
    assert e.move_ptp_joint(moved(home, 0, -0.5), False).code == eng.OK
    wait_idle(e)
    assert e.active_alarms() == []


def test_line_leaving_the_joint_limits_stops_at_the_limit_with_alarm(make_engine):
    e = make_engine()
    ready(e)
    pose, elbow, flag = e.feedback_cartesian()
    start, target = pose.copy(), pose.copy()
    start[1, 3] -= 0.3
    target[1, 3] += 0.3
    assert e.move_linear(start, elbow, flag, False).code == eng.OK
    wait_idle(e)
    kin = _model("six_axis")[1]
    q_start = np.array(e.feedback_joint()[:6])
    q_end = kin.ik(target, q_start, flag)
    q_mid = kin.ik(pose, q_start, flag)
    # An axis whose value in the middle lies beyond both ends (J1 does not
    # bulge, but the arm reaches furthest at the ends: J3 bends least there).
    bulge = np.minimum(q_start, q_end) - q_mid
    axis = int(np.argmax(bulge))
    assert bulge[axis] > 0.01
    limit = q_mid[axis] + 0.5 * bulge[axis]
    limits = e.soft_limit_joint()
    limits[axis] = (limit, limits[axis][1])
    assert e.set_soft_limit_joint(limits).code == eng.OK
    assert e.move_linear(target, elbow, flag, False).code == eng.OK
    wait_idle(e)
    alarms = e.active_alarms()
    assert [a.code for a in alarms] == [eng.ALARM_JOINT_SOFT_LIMIT]
    assert f"J{axis + 1}" in alarms[0].description
    q = e.feedback_joint()[axis]
    assert q >= limit and q - limit < PATH_TOLERANCE_M
    assert e.clear_alarms().code == eng.OK
    assert e.move_linear(start, elbow, flag, False).code == eng.OK  # back inside
    wait_idle(e)
    assert e.active_alarms() == []


# ------------------------------------------------------- emergency stop


def test_emergency_stop_press_release_clear(make_engine):
    e = make_engine()
    ready(e, ratio=30)
    assert e.move_ptp_joint(moved(e.home(), 0, 0.6), False).code == eng.OK
    wait_until(e, lambda: e.feedback_joint()[0] > e.home()[0] + 0.05, "motion")
    e.press_emergency_stop()
    frozen = e.feedback_joint()
    assert e.state_bits() == eng.BIT_ALARM
    assert e.feedback_joint() == frozen
    (alarm,) = e.active_alarms()
    assert alarm.code == eng.ALARM_EMERGENCY_STOP and alarm.severity == "WARNING"
    assert e.clear_alarms().code == eng.STATUS_ERR
    assert e.active_alarms() == [alarm]
    assert e.servo_on().code == eng.STATUS_ERR
    e.release_emergency_stop()
    assert e.clear_alarms().code == eng.OK
    assert e.state_bits() == 0  # the servo stays off until switched on
    assert e.servo_on().code == eng.OK
    assert e.move_ptp_joint(e.home(), False).code == eng.OK
    wait_idle(e)


# ------------------------------------------------------ Cartesian paths


def test_linear_motion_stays_on_the_segment(make_engine):
    e = make_engine()
    ready(e, ratio=50)
    pose, elbow, flag = e.feedback_cartesian()
    target = pose.copy()
    target[:3, 3] += [0.1, -0.15, -0.1]
    assert e.move_linear(target, elbow, flag, False).code == eng.OK
    p0, p1 = pose[:3, 3], target[:3, 3]
    direction = (p1 - p0) / np.linalg.norm(p1 - p0)
    samples = sample_while_moving(e, lambda: e.feedback_cartesian()[0][:3, 3])
    assert len(samples) > 5
    for p in samples:
        off = (p - p0) - np.dot(p - p0, direction) * direction
        assert np.linalg.norm(off) < PATH_TOLERANCE_M
    np.testing.assert_allclose(samples[-1], p1, atol=1e-9)


def test_relative_cartesian_composes_rotation_on_the_left(make_engine):
    e = make_engine()
    ready(e)
    pose, elbow, flag = e.feedback_cartesian()
    delta = np.eye(4)
    c, s = math.cos(0.2), math.sin(0.2)
    delta[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    delta[:3, 3] = [0.05, 0.0, -0.05]
    assert e.move_ptp_cartesian(delta, elbow, flag, True).code == eng.OK
    wait_idle(e)
    reached = e.feedback_cartesian()[0]
    np.testing.assert_allclose(reached[:3, 3], pose[:3, 3] + delta[:3, 3], atol=1e-9)
    np.testing.assert_allclose(reached[:3, :3], delta[:3, :3] @ pose[:3, :3], atol=1e-9)


def test_arc_passes_the_via_point_and_refuses_collinear(make_engine):
    e = make_engine()
    ready(e, ratio=50)
    pose, elbow, flag = e.feedback_cartesian()
    via, target = pose.copy(), pose.copy()
    via[:3, 3] += [0.1, 0.1, 0.0]
    target[:3, 3] += [0.0, 0.2, 0.0]
    line = pose.copy()
    line[:3, 3] += [0.0, 0.1, 0.0]
    reply = e.move_circular(line, elbow, flag, target, elbow, flag, False)
    assert reply.code == eng.VALUE_ERR
    assert e.move_circular(via, elbow, flag, target, elbow, flag, False).code == 0
    center = pose[:3, 3] + [0.0, 0.1, 0.0]
    samples = sample_while_moving(e, lambda: e.feedback_cartesian()[0][:3, 3])
    for p in samples:
        assert abs(np.linalg.norm(p - center) - 0.1) < PATH_TOLERANCE_M
    assert min(np.linalg.norm(p - via[:3, 3]) for p in samples) < 0.01
    np.testing.assert_allclose(samples[-1], target[:3, 3], atol=1e-9)


# ------------------------------------------------------------ other arms


def test_axis_count_rules(make_engine):
    one = make_engine("one_axis", gripper=False)
    ready(one)
    pose, _, _ = one.feedback_cartesian()
    assert one.move_linear(pose, 0.0, 0, False).code == eng.NG
    assert one.move_ptp_cartesian(pose, 0.0, 0, False).code == eng.NG
    assert one.move_circular(pose, 0.0, 0, pose, 0.0, 0, False).code == eng.NG
    assert one.move_gripper(50).code == eng.NOT_IMPLEMENTED
    assert len(one.feedback_joint()) == 1
    three = make_engine("three_axis")
    ready(three)
    assert three.move_linear(pose, 0.0, 0, False).code == eng.NG


def test_two_axis_arc_in_the_xy_plane_ignores_z_and_rotation(make_engine):
    e = make_engine("two_axis")
    ready(e)
    pose, _, _ = e.feedback_cartesian()
    rot = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    via, target = np.eye(4), np.eye(4)
    via[:3, :3] = target[:3, :3] = rot  # ignored
    via[:3, 3] = pose[:3, 3] + [0.1, 0.1, 0.07]  # z ignored
    target[:3, 3] = pose[:3, 3] + [0.2, 0.0, -0.03]
    assert e.move_circular(via, 0.0, 0, target, 0.0, 0, False).code == eng.OK
    center = pose[:3, 3] + [0.1, 0.0, 0.0]
    samples = sample_while_moving(e, lambda: e.feedback_cartesian()[0][:3, 3])
    for p in samples:
        assert abs(np.hypot(*(p - center)[:2]) - 0.1) < PATH_TOLERANCE_M
        assert p[2] == pytest.approx(pose[2, 3], abs=1e-12)
    np.testing.assert_allclose(samples[-1][:2], target[:2, 3], atol=1e-9)


def test_gripper_moves_between_closed_and_open(make_engine):
    e = make_engine()
    grip = e.model.gripper
    ready(e)
    assert e.move_gripper(0).code == eng.OK
    wait_idle(e)
    assert e.feedback_joint()[6] == grip.closed_m
    assert e.move_gripper(50).code == eng.OK
    wait_idle(e)
    assert e.feedback_joint()[6] == pytest.approx(
        0.5 * (grip.closed_m + grip.open_m), abs=EXACT
    )
    assert e.move_gripper(101).code == eng.VALUE_ERR


def test_seven_axis_elbow_selects_the_swivel(make_engine):
    e = make_engine("seven_axis")
    ready(e)
    pose, elbow, flag = e.feedback_cartesian()
    assert e.move_ptp_cartesian(pose, elbow + 0.3, flag, False).code == eng.OK
    wait_idle(e)
    reached, new_elbow, _ = e.feedback_cartesian()
    assert new_elbow == pytest.approx(elbow + 0.3, abs=1e-6)
    np.testing.assert_allclose(reached, pose, atol=1e-9)


def test_the_batch_limit_checks_answer_as_the_checks_of_one_pose(make_engine):
    """_joints_inside and _box_inside (a motion's planning, in one batch) say
    of each pose what _joint_violation and _box_violation say of it."""
    e = make_engine()
    snap = e._snapshot()
    rng = np.random.default_rng(7)
    lo, up = np.array(snap.soft_joint).T
    qs = lo + (up - lo) * rng.uniform(-0.2, 1.2, (300, len(lo)))
    # A box that holds about half the control points reached.
    reached = np.array([e._cp_pose(q, snap)[:3, 3] for q in qs])
    low, high = np.percentile(reached, [10, 90], axis=0)
    snap = dataclasses.replace(snap, soft_cartesian=tuple(zip(low, high, strict=True)))
    joints = e._joints_inside(qs, snap)
    box = e._box_inside(qs, snap)
    for q, j, b in zip(qs, joints, box, strict=True):
        assert j == (e._joint_violation(q, snap, 0.0) is None)
        position = e._cp_pose(q, snap)[:3, 3]
        assert b == (e._box_violation(position, snap, 0.0) is None)
    assert 0 < joints.sum() < len(qs) and 0 < box.sum() < len(qs)
