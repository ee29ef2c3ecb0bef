"""Every one of the 44 operations, through a real serve process on loopback.

One six_axis arm serves the whole file; before each test it is stopped,
cleared, switched on, given back its initial settings and sent home, so each
test starts from the same arm. Motions are observed by polling state and
feedback with deadlines made of the motion's planned duration plus a number of
servo cycles (scaled by ``JARA_TEST_TIMEOUT_SCALE``).
"""

from __future__ import annotations

import math
import os
import signal
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import jara_idl
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

JARA_ARM, _ = jara_idl.load()
OK = JARA_ARM.OK
NG = JARA_ARM.NG
STATUS_ERR = JARA_ARM.STATUS_ERR
VALUE_ERR = JARA_ARM.VALUE_ERR
NOT_SV_ON_ERR = JARA_ARM.NOT_SV_ON_ERR
FULL_MOTION_QUEUE_ERR = JARA_ARM.FULL_MOTION_QUEUE_ERR
NOT_IMPLEMENTED = JARA_ARM.NOT_IMPLEMENTED

SERVO, MOVING, ALARM, QUEUE_FULL, PAUSED = 0x01, 0x02, 0x04, 0x08, 0x10
ALARM_EMERGENCY_STOP = 0x1
ALARM_CARTESIAN_SOFT_LIMIT = 0x5

TIMEOUT_SCALE = float(os.environ.get("JARA_TEST_TIMEOUT_SCALE", "1"))
# Slack beyond a motion's planned duration before a test gives up on it.
MOTION_MARGIN_CYCLES = 250
# A refused motion is watched this long for a start it must not make.
REFUSAL_WATCH_CYCLES = 25
# Joint targets are met exactly by the plan; Cartesian ones through IK and a
# sampled path (its own tolerance is 1e-4 m / 1e-4 rad).
REACH_TOLERANCE_RAD = 1e-6
REACH_TOLERANCE_M = 1e-4
POSE_ROTATION_TOLERANCE = 1e-4
PATH_TOLERANCE_M = 5e-4
LIMIT_TOLERANCE = 1e-6
STILL_TOLERANCE = 1e-9
ABSURD_LENGTH = 100_000
ABSURD_REPLY_S = 2.0 * TIMEOUT_SCALE
LONG_MOVE_RATIO_PERCENT = 30

COMMON_OPS = {
    "clearAlarms",
    "getActiveAlarm",
    "getFeedbackPosJoint",
    "getManipInfo",
    "getSoftLimitJoint",
    "getState",
    "servoOFF",
    "servoON",
    "setSoftLimitJoint",
}
MIDDLE_OPS = {
    name[len("_d_") :]
    for name in vars(JARA_ARM.ManipulatorCommonInterface_Middle)
    if name.startswith("_d_")
}
CALLED: set[str] = set()


class _Recorder:
    """A reference that notes which operations the tests called."""

    def __init__(self, ref: Any) -> None:
        self._ref = ref

    def __getattr__(self, name: str) -> Any:
        target = getattr(self._ref, name)
        if name.startswith("_") or not callable(target):
            return target

        def call(*args: Any) -> Any:
            CALLED.add(name)
            return target(*args)

        return call


class Sample(NamedTuple):
    t: float
    state: int
    q: list[float]
    pose: np.ndarray | None


def hg(matrix: Sequence[Sequence[float]]) -> np.ndarray:
    out = np.eye(4)
    out[:3, :] = np.asarray(matrix, dtype=float)
    return out


def hg_out(transform: np.ndarray) -> list[list[float]]:
    return [[float(v) for v in row] for row in transform[:3, :4]]


def rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    out = np.eye(4)
    out[:2, :2] = [[c, -s], [s, c]]
    return out


def translation(x: float, y: float, z: float) -> np.ndarray:
    out = np.eye(4)
    out[:3, 3] = (x, y, z)
    return out


def limits(pairs: Sequence[tuple[float, float]]) -> list[Any]:
    return [JARA_ARM.LimitValue(upper=up, lower=lo) for lo, up in pairs]


def pairs_of(seq: Sequence[Any]) -> list[tuple[float, float]]:
    return [(lim.lower, lim.upper) for lim in seq]


@dataclass
class Arm:
    """The module's served arm, with the helpers the tests share."""

    served: Any
    common: Any
    middle: Any
    cycle_s: float
    axis_num: int
    initial: dict[str, Any] = field(default_factory=dict)

    # --- reading

    def state(self) -> int:
        ret, state = self.common.getState()
        assert ret.id == OK, ret
        return state

    def q(self) -> list[float]:
        ret, q = self.common.getFeedbackPosJoint()
        assert ret.id == OK, ret
        return q

    def cartesian(self) -> Any:
        ret, pos = self.middle.getFeedbackPosCartesian()
        assert ret.id == OK, ret
        return pos

    def pose(self) -> np.ndarray:
        return hg(self.cartesian().carPos)

    def alarm_codes(self) -> list[int]:
        ret, alarms = self.common.getActiveAlarm()
        assert ret.id == OK, ret
        return [alarm.code for alarm in alarms]

    def settings(self) -> dict[str, Any]:
        """Every setting a getter shows, for "a refusal changes nothing"."""
        m, c = self.middle, self.common
        x, y, z = m.getSoftLimitCartesian()[1:]
        speed = m.getMaxSpeedCartesian()[1]
        return {
            "soft_joint": pairs_of(c.getSoftLimitJoint()[1]),
            "max_speed_joint": m.getMaxSpeedJoint()[1],
            "max_speed_cartesian": (speed.translation, speed.rotation),
            "min_accel_joint": m.getMinAccelTimeJoint()[1],
            "min_accel_cartesian": m.getMinAccelTimeCartesian()[1],
            "soft_cartesian": pairs_of([x, y, z]),
            "base_offset": m.getBaseOffset()[1],
            "home": m.getHome()[1],
        }

    # --- timing

    def margin_s(self) -> float:
        return MOTION_MARGIN_CYCLES * self.cycle_s * TIMEOUT_SCALE

    def ptp_duration_bound_s(
        self, q0: Sequence[float], q1: Sequence[float], ratio_percent: int = 100
    ) -> float:
        """An upper bound of a synchronised trapezoid PTP's duration."""
        speeds = self.middle.getMaxSpeedJoint()[1]
        accel_s = self.middle.getMinAccelTimeJoint()[1]
        ratio = ratio_percent / 100.0
        cruise = max(
            abs(b - a) / (v * ratio) for a, b, v in zip(q0, q1, speeds, strict=False)
        )
        return cruise + 2.0 * accel_s

    def cartesian_duration_bound_s(self, distance_m: float) -> float:
        translation_m_s = self.middle.getMaxSpeedCartesian()[1].translation
        accel_s = self.middle.getMinAccelTimeCartesian()[1]
        # Joint speeds may slow a Cartesian path: allow three times the
        # translational estimate.
        return 3.0 * distance_m / translation_m_s + 2.0 * accel_s

    # --- motions

    def watch(self, deadline_s: float, cartesian: bool = False) -> list[Sample]:
        """Poll until the arm is at rest; every sample, the first included."""
        samples = []
        give_up = time.monotonic() + deadline_s + self.margin_s()
        while True:
            t = time.monotonic()
            state = self.state()
            q = self.q()
            pose = self.pose() if cartesian else None
            samples.append(Sample(t, state, q, pose))
            if not state & MOVING:
                return samples
            if time.monotonic() > give_up:
                pytest.fail(f"still moving after {deadline_s + self.margin_s():.2f} s")
            time.sleep(self.cycle_s)

    def wait_until(self, what: str, predicate: Callable[[], bool]) -> None:
        give_up = time.monotonic() + self.margin_s()
        while not predicate():
            if time.monotonic() > give_up:
                pytest.fail(f"{what}: not within {self.margin_s():.2f} s")
            time.sleep(self.cycle_s)

    def move_joint(self, target: Sequence[float], ratio_percent: int = 100) -> Any:
        """movePTPJointAbs to ``target`` and watch it to the end."""
        q0 = self.q()[: self.axis_num]
        assert self.middle.movePTPJointAbs(list(target)).id == OK
        return self.watch(self.ptp_duration_bound_s(q0, target, ratio_percent))

    def assert_no_motion(self) -> None:
        """Nothing moves for a while (after a refused command)."""
        before = self.q()
        for _ in range(REFUSAL_WATCH_CYCLES):
            assert not self.state() & MOVING
            time.sleep(self.cycle_s)
        assert np.allclose(self.q(), before, atol=STILL_TOLERANCE, rtol=0)

    def refused(self, code: int | tuple[int, ...], call: Callable[[], Any]) -> None:
        """``call`` returns ``code`` (or one of them) and changes nothing."""
        codes = code if isinstance(code, tuple) else (code,)
        before = self.settings()
        ret = call()
        assert ret.id in codes, ret
        assert ret.comment, "a refusal says why"
        self.assert_no_motion()
        assert self.settings() == before

    def press_emergency_stop(self) -> None:
        self.served.send_signal(signal.SIGUSR1)
        self.wait_until("alarm after SIGUSR1", lambda: bool(self.state() & ALARM))

    def release_emergency_stop(self) -> None:
        self.served.send_signal(signal.SIGUSR2)
        self.wait_until(
            "alarm cleared after SIGUSR2",
            lambda: self.common.clearAlarms().id == OK and not self.alarm_codes(),
        )

    def reset(self) -> None:
        """Back to the arm as the module found it, at rest at home."""
        self.middle.stop()
        self.wait_until("rest", lambda: not self.state() & MOVING)
        if self.alarm_codes():
            self.release_emergency_stop()
        assert self.common.servoON().id == OK
        init = self.initial
        calls = [
            self.common.setSoftLimitJoint(limits(init["soft_joint"])),
            self.middle.setMaxSpeedJoint(init["max_speed_joint"]),
            self.middle.setMaxSpeedCartesian(
                JARA_ARM.CartesianSpeed(*init["max_speed_cartesian"])
            ),
            self.middle.setMinAccelTimeJoint(init["min_accel_joint"]),
            self.middle.setMinAccelTimeCartesian(init["min_accel_cartesian"]),
            self.middle.setAccelTimeJoint(init["min_accel_joint"]),
            self.middle.setAccelTimeCartesian(init["min_accel_cartesian"]),
            self.middle.setSoftLimitCartesian(*limits(init["soft_cartesian"])),
            self.middle.setBaseOffset(init["base_offset"]),
            self.middle.setControlPointOffset(hg_out(np.eye(4))),
            self.middle.setHome(init["home"]),
            self.middle.setSpeedJoint(100),
            self.middle.setSpeedCartesian(100),
        ]
        assert [ret.id for ret in calls] == [OK] * len(calls), calls
        if self.q()[: self.axis_num] != init["home"]:
            self.move_joint(init["home"])
        if self.q()[self.axis_num :] != init["gripper"]:
            assert self.middle.openGripper().id == OK
            self.watch(1.0)


@pytest.fixture(scope="module")
def module_arm(serve_module: Any) -> Arm:
    served = serve_module()
    common, middle = _Recorder(served.common), _Recorder(served.middle)
    ret, info = common.getManipInfo()
    assert ret.id == OK
    arm = Arm(served, common, middle, info.cmdCycle / 1000.0, info.axisNum)
    arm.initial = arm.settings()
    arm.initial["gripper"] = arm.q()[arm.axis_num :]
    return arm


@pytest.fixture
def arm(module_arm: Arm) -> Iterator[Arm]:
    module_arm.reset()
    yield module_arm


def point(transform: np.ndarray, elbow: float, flag: int) -> Any:
    return JARA_ARM.CarPosWithElbow(hg_out(transform), float(elbow), int(flag))


def assert_pose_reached(actual: np.ndarray, wanted: np.ndarray) -> None:
    assert np.linalg.norm(actual[:3, 3] - wanted[:3, 3]) <= REACH_TOLERANCE_M
    assert np.max(np.abs(actual[:3, :3] - wanted[:3, :3])) <= POSE_ROTATION_TOLERANCE


def assert_motion_seen(samples: list[Sample]) -> None:
    """MID.MOVE.4: moving from the start of the motion until its end."""
    assert samples[0].state & MOVING, "bit 0x02 is 1 once the motion is queued"
    assert all(s.state & MOVING for s in samples[:-1])
    assert not samples[-1].state & MOVING


# ----------------------------------------------------------------------
# Common
# ----------------------------------------------------------------------


def test_manip_info_and_joint_feedback(arm: Arm) -> None:
    ret, info = arm.common.getManipInfo()
    assert ret.id == OK
    assert info.manufactur and info.type
    assert (info.axisNum, info.cmdCycle, info.isGripper) == (6, 2, True)
    again = arm.common.getManipInfo()[1]
    assert vars(again) == vars(info), "ManipInfo never changes"
    reads = [arm.q() for _ in range(5)]
    assert len(reads[0]) == info.axisNum + 1
    assert all(math.isfinite(v) for v in reads[0])
    assert all(np.allclose(r, reads[0], atol=STILL_TOLERANCE, rtol=0) for r in reads)
    for value, (lo, up) in zip(reads[0], arm.initial["soft_joint"], strict=False):
        assert lo - LIMIT_TOLERANCE <= value <= up + LIMIT_TOLERANCE
    assert arm.state() == SERVO
    assert arm.alarm_codes() == []
    assert arm.common.clearAlarms().id == OK


def test_servo_off_refuses_every_motion(arm: Arm) -> None:
    assert arm.common.servoOFF().id == OK
    assert not arm.state() & SERVO
    here = arm.cartesian()
    q = arm.q()[: arm.axis_num]
    motions = [
        lambda: arm.middle.movePTPJointAbs(q),
        lambda: arm.middle.movePTPJointRel([0.1] * arm.axis_num),
        lambda: arm.middle.movePTPCartesianAbs(here),
        lambda: arm.middle.movePTPCartesianRel(point(np.eye(4), 0.0, here.structFlag)),
        lambda: arm.middle.moveLinearCartesianAbs(here),
        lambda: arm.middle.moveLinearCartesianRel(
            point(np.eye(4), 0.0, here.structFlag)
        ),
        lambda: arm.middle.moveCircularCartesianAbs(here, here),
        lambda: arm.middle.moveCircularCartesianRel(here, here),
        lambda: arm.middle.goHome(),
        lambda: arm.middle.openGripper(),
        lambda: arm.middle.closeGripper(),
        lambda: arm.middle.moveGripper(50),
    ]
    for motion in motions:
        arm.refused(NOT_SV_ON_ERR, motion)
    assert arm.common.servoON().id == OK
    assert arm.state() & SERVO
    assert arm.common.servoON().id == OK, "servoON is idempotent"


def test_soft_limit_joint(arm: Arm) -> None:
    ret, current = arm.common.getSoftLimitJoint()
    assert ret.id == OK and len(current) == arm.axis_num
    assert all(lim.lower <= lim.upper for lim in current)
    home = arm.initial["home"]
    narrow = [(h - 0.4, h + 0.4) for h in home]
    assert arm.common.setSoftLimitJoint(limits(narrow)).id == OK
    assert pairs_of(arm.common.getSoftLimitJoint()[1]) == narrow
    bad = {
        "too few": narrow[:-1],
        "too many": [*narrow, (-1.0, 1.0)],
        "lower above upper": [*narrow[:2], (0.2, -0.2), *narrow[3:]],
        "NaN": [*narrow[:1], (math.nan, 0.5), *narrow[2:]],
        "inf": [*narrow[:4], (-0.5, math.inf), *narrow[5:]],
    }
    for _, value in bad.items():
        arm.refused(VALUE_ERR, lambda v=value: arm.common.setSoftLimitJoint(limits(v)))
    beyond = list(home)
    beyond[0] += 0.5
    arm.refused(VALUE_ERR, lambda: arm.middle.movePTPJointAbs(beyond))
    # COMMON.LIMIT.5: refused while moving, the old limits kept.
    target = list(home)
    target[0] += 0.35
    assert arm.middle.movePTPJointAbs(target).id == OK
    ret = arm.common.setSoftLimitJoint(limits(arm.initial["soft_joint"]))
    assert ret.id == STATUS_ERR, ret
    assert pairs_of(arm.common.getSoftLimitJoint()[1]) == narrow
    samples = arm.watch(arm.ptp_duration_bound_s(home, target))
    for sample in samples:
        for value, (lo, up) in zip(sample.q, narrow, strict=False):
            assert lo - LIMIT_TOLERANCE <= value <= up + LIMIT_TOLERANCE


# ----------------------------------------------------------------------
# Joint motions and home
# ----------------------------------------------------------------------


def test_ptp_joint_abs_reaches_target_inside_limits(arm: Arm) -> None:
    home = arm.initial["home"]
    target = [
        h + d for h, d in zip(home, (0.6, -0.3, 0.4, 0.5, -0.4, 0.8), strict=True)
    ]
    samples = arm.move_joint(target)
    assert_motion_seen(samples)
    assert all(s.state & SERVO for s in samples)
    for sample in samples:
        for value, (lo, up) in zip(sample.q, arm.initial["soft_joint"], strict=False):
            assert lo - LIMIT_TOLERANCE <= value <= up + LIMIT_TOLERANCE
    final = arm.q()[: arm.axis_num]
    assert np.allclose(final, target, atol=REACH_TOLERANCE_RAD, rtol=0)
    assert np.allclose(arm.q()[: arm.axis_num], final, atol=STILL_TOLERANCE, rtol=0)


def test_ptp_joint_rel_queues_from_where_the_previous_ended(arm: Arm) -> None:
    start = arm.q()[: arm.axis_num]
    first = [0.2, 0.1, -0.1, 0.0, 0.1, 0.3]
    second = [-0.1, 0.1, 0.2, 0.3, -0.2, 0.1]
    assert arm.middle.movePTPJointRel(first).id == OK
    assert arm.middle.movePTPJointRel(second).id == OK
    target = [s + a + b for s, a, b in zip(start, first, second, strict=True)]
    mid = [s + a for s, a in zip(start, first, strict=True)]
    bound = arm.ptp_duration_bound_s(start, mid) + arm.ptp_duration_bound_s(mid, target)
    assert_motion_seen(arm.watch(bound))
    assert np.allclose(arm.q()[: arm.axis_num], target, atol=REACH_TOLERANCE_RAD)


def test_joint_motion_arguments_refused(arm: Arm) -> None:
    n = arm.axis_num
    bad = {
        "empty": [],
        "too few": [0.0] * (n - 1),
        "too many": [0.0] * (n + 1),
        "NaN": [0.0] * (n - 1) + [math.nan],
        "+inf": [math.inf] + [0.0] * (n - 1),
        "-inf": [0.0, -math.inf] + [0.0] * (n - 2),
    }
    for value in bad.values():
        arm.refused(VALUE_ERR, lambda v=value: arm.middle.movePTPJointAbs(v))
        arm.refused(VALUE_ERR, lambda v=value: arm.middle.movePTPJointRel(v))
        arm.refused(VALUE_ERR, lambda v=value: arm.middle.setHome(v))


def test_absurd_lengths_refused_quickly(arm: Arm) -> None:
    huge = [0.0] * ABSURD_LENGTH
    calls = {
        "movePTPJointAbs": lambda: arm.middle.movePTPJointAbs(huge),
        "setHome": lambda: arm.middle.setHome(huge),
        "setMaxSpeedJoint": lambda: arm.middle.setMaxSpeedJoint(huge),
        "setSoftLimitJoint": lambda: arm.common.setSoftLimitJoint(
            [JARA_ARM.LimitValue(1.0, -1.0)] * ABSURD_LENGTH
        ),
    }
    for name, call in calls.items():
        started = time.monotonic()
        ret = call()
        elapsed = time.monotonic() - started
        assert ret.id == VALUE_ERR, (name, ret)
        assert elapsed < ABSURD_REPLY_S, (name, elapsed)
        assert str(ABSURD_LENGTH) in ret.comment


def test_home_set_get_and_go_home(arm: Arm) -> None:
    ret, home = arm.middle.getHome()
    assert ret.id == OK and home == arm.initial["home"]
    new_home = [h + 0.3 for h in home]
    assert arm.middle.setHome(new_home).id == OK
    assert arm.middle.getHome()[1] == new_home
    assert arm.middle.goHome().id == OK
    assert_motion_seen(arm.watch(arm.ptp_duration_bound_s(home, new_home)))
    assert np.allclose(arm.q()[: arm.axis_num], new_home, atol=REACH_TOLERANCE_RAD)
    outside = list(new_home)
    outside[2] = arm.initial["soft_joint"][2][1] + 0.1
    arm.refused(VALUE_ERR, lambda: arm.middle.setHome(outside))


# ----------------------------------------------------------------------
# Cartesian motions
# ----------------------------------------------------------------------


def test_ptp_cartesian_abs_and_rel(arm: Arm) -> None:
    here = arm.cartesian()
    start = hg(here.carPos)
    target = translation(-0.05, 0.03, 0.02) @ start
    assert arm.middle.movePTPCartesianAbs(point(target, 0.0, here.structFlag)).id == OK
    assert_motion_seen(arm.watch(arm.cartesian_duration_bound_s(0.1)))
    assert_pose_reached(arm.pose(), target)
    delta = translation(0.0, 0.0, 0.05)
    ret = arm.middle.movePTPCartesianRel(point(delta, 0.0, here.structFlag))
    assert ret.id == OK
    assert_motion_seen(arm.watch(arm.cartesian_duration_bound_s(0.05)))
    assert_pose_reached(arm.pose(), translation(0.0, 0.0, 0.05) @ target)


def _distance_to_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = float(np.clip(np.dot(p - a, ab) / np.dot(ab, ab), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + t * ab)))


def test_linear_abs_and_rel_stay_on_the_segment(arm: Arm) -> None:
    here = arm.cartesian()
    start = hg(here.carPos)
    target = translation(0.06, -0.04, 0.03) @ start
    ret = arm.middle.moveLinearCartesianAbs(point(target, 0.0, here.structFlag))
    assert ret.id == OK
    samples = arm.watch(arm.cartesian_duration_bound_s(0.08), cartesian=True)
    assert_motion_seen(samples)
    for sample in samples:
        distance = _distance_to_segment(sample.pose[:3, 3], start[:3, 3], target[:3, 3])
        assert distance <= PATH_TOLERANCE_M
    assert_pose_reached(arm.pose(), target)
    delta = translation(-0.06, 0.0, 0.0)
    ret = arm.middle.moveLinearCartesianRel(point(delta, 0.0, here.structFlag))
    assert ret.id == OK
    samples = arm.watch(arm.cartesian_duration_bound_s(0.06), cartesian=True)
    end = delta @ target
    for sample in samples:
        distance = _distance_to_segment(sample.pose[:3, 3], target[:3, 3], end[:3, 3])
        assert distance <= PATH_TOLERANCE_M
    assert_pose_reached(arm.pose(), end)


def test_circular_abs_and_rel_follow_the_arc(arm: Arm) -> None:
    here = arm.cartesian()
    start = hg(here.carPos)
    radius = 0.04
    center = start[:3, 3] + (radius, 0.0, 0.0)
    via = translation(radius, radius, 0.0) @ start
    target = translation(2 * radius, 0.0, 0.0) @ start
    ret = arm.middle.moveCircularCartesianAbs(
        point(via, 0.0, here.structFlag), point(target, 0.0, here.structFlag)
    )
    assert ret.id == OK, ret
    samples = arm.watch(arm.cartesian_duration_bound_s(math.pi * radius), True)
    assert_motion_seen(samples)
    for sample in samples:
        p = sample.pose[:3, 3]
        assert abs(np.linalg.norm(p - center) - radius) <= PATH_TOLERANCE_M
        assert abs(p[2] - center[2]) <= PATH_TOLERANCE_M
    assert_pose_reached(arm.pose(), target)
    # Relative: back to the start by the other half of the circle.
    rel_via = translation(-radius, -radius, 0.0)
    rel_target = translation(-2 * radius, 0.0, 0.0)
    ret = arm.middle.moveCircularCartesianRel(
        point(rel_via, 0.0, here.structFlag), point(rel_target, 0.0, here.structFlag)
    )
    assert ret.id == OK, ret
    samples = arm.watch(arm.cartesian_duration_bound_s(math.pi * radius), True)
    for sample in samples:
        p = sample.pose[:3, 3]
        assert abs(np.linalg.norm(p - center) - radius) <= PATH_TOLERANCE_M
    assert_pose_reached(arm.pose(), start)
    # MID.CIRC.2: collinear points.
    on_line = translation(0.02, 0.0, 0.0) @ start
    beyond = translation(0.04, 0.0, 0.0) @ start
    arm.refused(
        VALUE_ERR,
        lambda: arm.middle.moveCircularCartesianAbs(
            point(on_line, 0.0, here.structFlag), point(beyond, 0.0, here.structFlag)
        ),
    )


def test_cartesian_arguments_refused(arm: Arm) -> None:
    here = arm.cartesian()
    good = hg(here.carPos)
    scaled = good.copy()
    scaled[:3, :3] *= 1.01
    sheared = good.copy()
    sheared[0, 1] += 0.01
    mirrored = good.copy()
    mirrored[:3, 0] *= -1.0  # orthogonal, det -1
    with_nan = hg_out(good)
    with_nan[1][3] = math.nan
    flag = here.structFlag
    bad_points = [
        point(scaled, 0.0, flag),
        point(sheared, 0.0, flag),
        point(mirrored, 0.0, flag),
        JARA_ARM.CarPosWithElbow(with_nan, 0.0, flag),
        point(good, math.inf, flag),
    ]
    ok_point = point(good, 0.0, flag)
    m = arm.middle
    for bad in bad_points:
        for op in (
            m.movePTPCartesianAbs,
            m.movePTPCartesianRel,
            m.moveLinearCartesianAbs,
            m.moveLinearCartesianRel,
        ):
            arm.refused(VALUE_ERR, lambda op=op, bad=bad: op(bad))
        arm.refused(
            VALUE_ERR, lambda bad=bad: m.moveCircularCartesianAbs(bad, ok_point)
        )
        arm.refused(
            VALUE_ERR, lambda bad=bad: m.moveCircularCartesianRel(ok_point, bad)
        )
    for matrix in (scaled, sheared, mirrored):
        arm.refused(VALUE_ERR, lambda x=matrix: m.setBaseOffset(hg_out(x)))
        arm.refused(VALUE_ERR, lambda x=matrix: m.setControlPointOffset(hg_out(x)))
    arm.refused(VALUE_ERR, lambda: m.setBaseOffset(with_nan))


# ----------------------------------------------------------------------
# Gripper
# ----------------------------------------------------------------------


def test_gripper_open_close_and_ratio(arm: Arm) -> None:
    n = arm.axis_num

    def grip(call: Callable[[], Any]) -> float:
        assert call().id == OK
        assert_motion_seen(arm.watch(1.0))
        return arm.q()[n]

    closed = grip(arm.middle.closeGripper)
    half = grip(lambda: arm.middle.moveGripper(50))
    opened = grip(arm.middle.openGripper)
    assert closed < half < opened
    arm.refused(VALUE_ERR, lambda: arm.middle.moveGripper(101))


def test_arm_without_gripper_answers_not_implemented(serve: Any) -> None:
    served = serve("--no-gripper")
    common, middle = served.common, served.middle
    ret, info = common.getManipInfo()
    assert ret.id == OK and info.isGripper is False
    assert len(common.getFeedbackPosJoint()[1]) == info.axisNum
    # RET.3: consistently, whatever the state and the argument.
    for _ in ("servo off", "servo on"):
        assert middle.openGripper().id == NOT_IMPLEMENTED
        assert middle.closeGripper().id == NOT_IMPLEMENTED
        assert middle.moveGripper(50).id == NOT_IMPLEMENTED
        assert middle.moveGripper(101).id == NOT_IMPLEMENTED
        assert common.servoON().id == OK


# ----------------------------------------------------------------------
# Flow control
# ----------------------------------------------------------------------


def _long_move(arm: Arm) -> tuple[list[float], float]:
    """Start a slow motion; returns its target and a bound of its duration."""
    home = arm.initial["home"]
    target = list(home)
    target[0] += 1.2
    assert arm.middle.setSpeedJoint(LONG_MOVE_RATIO_PERCENT).id == OK
    assert arm.middle.movePTPJointAbs(target).id == OK
    arm.wait_until("moving", lambda: arm.q()[0] > home[0] + 0.05)
    return target, arm.ptp_duration_bound_s(home, target, LONG_MOVE_RATIO_PERCENT)


def test_pause_then_resume_continues_to_the_target(arm: Arm) -> None:
    target, bound = _long_move(arm)
    assert arm.middle.pause().id == OK
    arm.wait_until("rest after pause", lambda: not arm.state() & MOVING)
    assert arm.state() & PAUSED
    held = arm.q()
    assert abs(held[0] - target[0]) > 0.1, "paused before the end"
    then = [t + 0.1 for t in target]
    assert arm.middle.movePTPJointAbs(then).id == OK, "queued while paused"
    arm.assert_no_motion()
    assert arm.state() & PAUSED
    assert arm.middle.resume().id == OK
    assert not arm.state() & PAUSED
    samples = arm.watch(bound + arm.ptp_duration_bound_s(target, then))
    assert_motion_seen(samples)
    assert any(abs(s.q[0] - target[0]) < 0.05 for s in samples), "passed the target"
    assert np.allclose(arm.q()[: arm.axis_num], then, atol=REACH_TOLERANCE_RAD)


def test_stop_discards_the_queue(arm: Arm) -> None:
    target, bound = _long_move(arm)
    assert arm.middle.movePTPJointRel([0.1] * arm.axis_num).id == OK
    assert arm.middle.stop().id == OK
    arm.wait_until("rest after stop", lambda: not arm.state() & MOVING)
    assert not arm.state() & (MOVING | PAUSED)
    stopped = arm.q()
    assert abs(stopped[0] - target[0]) > 0.1, "stopped before the target"
    arm.assert_no_motion()
    # MID.FLOW.3: a new command starts from the stopped position.
    assert arm.middle.setSpeedJoint(100).id == OK
    delta = [0.05] * arm.axis_num
    assert arm.middle.movePTPJointRel(delta).id == OK
    arm.watch(arm.ptp_duration_bound_s(stopped, [s + 0.05 for s in stopped]))
    wanted = [s + d for s, d in zip(stopped, delta, strict=False)]
    assert np.allclose(arm.q()[: arm.axis_num], wanted, atol=REACH_TOLERANCE_RAD)


def test_full_queue_is_refused_and_flagged(arm: Arm) -> None:
    _long_move(arm)
    assert arm.middle.pause().id == OK
    accepted = 1  # the halted motion is still stored
    while True:
        ret = arm.middle.movePTPJointRel([0.01] * arm.axis_num)
        if ret.id != OK:
            break
        accepted += 1
        assert accepted <= 1000, "the queue never fills"
    assert ret.id == FULL_MOTION_QUEUE_ERR, ret
    assert arm.state() & QUEUE_FULL
    assert arm.middle.stop().id == OK
    arm.wait_until("rest after stop", lambda: not arm.state() & MOVING)
    assert not arm.state() & QUEUE_FULL


# ----------------------------------------------------------------------
# Settings
# ----------------------------------------------------------------------


def test_speed_ratios(arm: Arm) -> None:
    for op in (arm.middle.setSpeedJoint, arm.middle.setSpeedCartesian):
        arm.refused(VALUE_ERR, lambda op=op: op(101))
        assert op(0).id == OK, "0 % is accepted (Ruling of MID.SPEED.1)"
    arm.refused((STATUS_ERR, VALUE_ERR), lambda: arm.middle.movePTPJointRel([0.1] * 6))
    home = arm.initial["home"]
    target = [h + 0.4 for h in home]
    durations = []
    for ratio in (100, 50):
        assert arm.middle.setSpeedJoint(ratio).id == OK
        samples = arm.move_joint(target if ratio == 100 else home, ratio)
        durations.append(samples[-1].t - samples[0].t)
    assert durations[1] > durations[0] * 1.5, durations


def test_max_speeds(arm: Arm) -> None:
    ret, speeds = arm.middle.getMaxSpeedJoint()
    assert ret.id == OK and len(speeds) == arm.axis_num and min(speeds) > 0
    half = [v / 2 for v in speeds]
    assert arm.middle.setMaxSpeedJoint(half).id == OK
    assert arm.middle.getMaxSpeedJoint()[1] == half
    for bad in (half[:-1], [0.0, *half[1:]], [*half[:-1], -1.0], [math.nan, *half[1:]]):
        arm.refused(VALUE_ERR, lambda b=bad: arm.middle.setMaxSpeedJoint(b))
    ret, cart = arm.middle.getMaxSpeedCartesian()
    assert ret.id == OK and cart.translation > 0 and cart.rotation > 0
    slower = JARA_ARM.CartesianSpeed(cart.translation / 2, cart.rotation / 2)
    assert arm.middle.setMaxSpeedCartesian(slower).id == OK
    got = arm.middle.getMaxSpeedCartesian()[1]
    assert (got.translation, got.rotation) == (slower.translation, slower.rotation)
    for t, r in ((0.0, 1.0), (0.1, -1.0), (math.nan, 1.0), (0.1, math.inf)):
        speed = JARA_ARM.CartesianSpeed(t, r)
        arm.refused(VALUE_ERR, lambda s=speed: arm.middle.setMaxSpeedCartesian(s))


def test_acceleration_times(arm: Arm) -> None:
    m = arm.middle
    pairs = (
        (m.getMinAccelTimeJoint, m.setMinAccelTimeJoint, m.setAccelTimeJoint),
        (
            m.getMinAccelTimeCartesian,
            m.setMinAccelTimeCartesian,
            m.setAccelTimeCartesian,
        ),
    )
    for get_min, set_min, set_accel in pairs:
        ret, minimum = get_min()
        assert ret.id == OK and minimum > 0
        for bad in (0.0, -0.1, math.nan, math.inf):
            arm.refused(VALUE_ERR, lambda b=bad, f=set_min: f(b))
            arm.refused(VALUE_ERR, lambda b=bad, f=set_accel: f(b))
        raised = minimum * 2
        assert set_min(raised).id == OK
        assert get_min()[1] == raised
        arm.refused(VALUE_ERR, lambda f=set_accel, t=minimum: f(t))
        assert set_accel(raised * 1.5).id == OK


def test_soft_limit_cartesian(arm: Arm) -> None:
    ret, x, y, z = arm.middle.getSoftLimitCartesian()
    assert ret.id == OK
    box = pairs_of([x, y, z])
    assert all(lo <= up for lo, up in box)
    p = arm.pose()[:3, 3]
    narrow = [(float(v) - 0.03, float(v) + 0.03) for v in p]
    assert arm.middle.setSoftLimitCartesian(*limits(narrow)).id == OK
    assert pairs_of(arm.middle.getSoftLimitCartesian()[1:]) == narrow
    for axis in range(3):
        for bad_pair in ((0.1, -0.1), (math.nan, 0.1), (-math.inf, 0.1)):
            bad = list(narrow)
            bad[axis] = bad_pair
            arm.refused(
                VALUE_ERR, lambda b=bad: arm.middle.setSoftLimitCartesian(*limits(b))
            )
    # MID.MOVE.6: a joint motion that would carry the tool out of the box is
    # refused, or stops at the box with alarm 0x5; it never leaves the box.
    target = list(arm.initial["home"])
    target[0] += 0.5
    ret = arm.middle.movePTPJointAbs(target)
    if ret.id == VALUE_ERR:
        arm.assert_no_motion()
        return
    assert ret.id == OK, ret
    samples = arm.watch(arm.ptp_duration_bound_s(arm.initial["home"], target), True)
    for sample in samples:
        for value, (lo, up) in zip(sample.pose[:3, 3], narrow, strict=True):
            assert lo - LIMIT_TOLERANCE <= value <= up + LIMIT_TOLERANCE
    assert ALARM_CARTESIAN_SOFT_LIMIT in arm.alarm_codes()
    assert arm.state() & ALARM
    # COMMON.ALARM.3: with an alarm, motions and servoON are refused, getters
    # answer, clearAlarms is accepted.
    arm.refused((STATUS_ERR, NG), lambda: arm.middle.goHome())
    arm.refused((STATUS_ERR, NG), lambda: arm.common.servoON())
    arm.refused(
        (STATUS_ERR, NG),
        lambda: arm.common.setSoftLimitJoint(limits(arm.initial["soft_joint"])),
    )
    assert arm.common.clearAlarms().id == OK
    assert arm.alarm_codes() == [] and not arm.state() & ALARM


def test_base_offset_moves_the_robot_frame(arm: Arm) -> None:
    ret, offset = arm.middle.getBaseOffset()
    assert ret.id == OK
    assert np.allclose(hg(offset), np.eye(4))
    before = arm.pose()
    new = translation(0.1, -0.2, 0.05) @ rot_z(math.pi / 2)
    assert arm.middle.setBaseOffset(hg_out(new)).id == OK
    assert np.allclose(hg(arm.middle.getBaseOffset()[1]), new)
    assert np.allclose(arm.pose(), np.linalg.inv(new) @ before, atol=1e-9)


def test_control_point_offset_moves_the_tool_point(arm: Arm) -> None:
    before = arm.pose()
    tool = translation(0.0, 0.0, 0.12)
    assert arm.middle.setControlPointOffset(hg_out(tool)).id == OK
    assert np.allclose(arm.pose(), before @ tool, atol=1e-9)


# ----------------------------------------------------------------------
# Alarms
# ----------------------------------------------------------------------


def test_emergency_stop_alarm_refuses_motions(arm: Arm) -> None:
    target, _ = _long_move(arm)
    arm.press_emergency_stop()
    try:
        assert not arm.state() & (MOVING | SERVO)
        ret, alarms = arm.common.getActiveAlarm()
        assert [a.code for a in alarms] == [ALARM_EMERGENCY_STOP]
        assert alarms[0].type in (JARA_ARM.FAULT, JARA_ARM.WARNING, JARA_ARM.UNKNOWN)
        assert alarms[0].description
        arm.assert_no_motion()
        # The servo is off too: either reason's code passes (1.1).
        either = (STATUS_ERR, NOT_SV_ON_ERR, NG)
        arm.refused(either, lambda: arm.middle.movePTPJointAbs(target))
        arm.refused(either, lambda: arm.middle.goHome())
        arm.refused((STATUS_ERR, NG), lambda: arm.common.servoON())
        arm.common.clearAlarms()  # the button is still pressed
        assert ALARM_EMERGENCY_STOP in arm.alarm_codes()
    finally:
        arm.release_emergency_stop()
    assert not arm.state() & ALARM
    assert arm.common.servoON().id == OK


# ----------------------------------------------------------------------
# Whatever a client sends, the servant answers
# ----------------------------------------------------------------------

VALID_CODES = {OK, NG, STATUS_ERR, VALUE_ERR, NOT_SV_ON_ERR, FULL_MOTION_QUEUE_ERR}
ANY_ARGUMENTS_EXAMPLES = 150
_doubles = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e308, -1e308, 5e-324, 0.1, -0.1]),
)
_sequences = st.one_of(
    st.lists(_doubles, max_size=12),
    st.builds(
        lambda n, v: [v] * n, st.sampled_from([0, 5, 6, 7, ABSURD_LENGTH]), _doubles
    ),
)
_matrices = st.one_of(
    st.lists(st.lists(_doubles, min_size=4, max_size=4), min_size=3, max_size=3),
    st.builds(
        lambda x, y, z: hg_out(translation(x, y, z)), _doubles, _doubles, _doubles
    ),
)
_ulongs = st.integers(0, 2**32 - 1)
_points = st.builds(JARA_ARM.CarPosWithElbow, _matrices, _doubles, _ulongs)
_limits = st.builds(JARA_ARM.LimitValue, _doubles, _doubles)
_CALLS = {
    "setSoftLimitJoint": st.tuples(st.lists(_limits, max_size=8)),
    "movePTPJointAbs": st.tuples(_sequences),
    "movePTPJointRel": st.tuples(_sequences),
    "setHome": st.tuples(_sequences),
    "setMaxSpeedJoint": st.tuples(_sequences),
    "movePTPCartesianAbs": st.tuples(_points),
    "movePTPCartesianRel": st.tuples(_points),
    "moveLinearCartesianAbs": st.tuples(_points),
    "moveLinearCartesianRel": st.tuples(_points),
    "moveCircularCartesianAbs": st.tuples(_points, _points),
    "moveCircularCartesianRel": st.tuples(_points, _points),
    "moveGripper": st.tuples(_ulongs),
    "setSpeedJoint": st.tuples(_ulongs),
    "setSpeedCartesian": st.tuples(_ulongs),
    "setAccelTimeJoint": st.tuples(_doubles),
    "setAccelTimeCartesian": st.tuples(_doubles),
    "setMinAccelTimeJoint": st.tuples(_doubles),
    "setMinAccelTimeCartesian": st.tuples(_doubles),
    "setBaseOffset": st.tuples(_matrices),
    "setControlPointOffset": st.tuples(_matrices),
    "setMaxSpeedCartesian": st.tuples(
        st.builds(JARA_ARM.CartesianSpeed, _doubles, _doubles)
    ),
    "setSoftLimitCartesian": st.tuples(_limits, _limits, _limits),
}
_any_call = st.sampled_from(sorted(_CALLS)).flatmap(
    lambda name: st.tuples(st.just(name), _CALLS[name])
)


def test_any_arguments_get_an_answer(serve: Any) -> None:
    """RET.1 for the reference: every reply is a RETURN_ID with a code of the
    interface, never a CORBA exception, whatever the arguments."""
    served = serve()
    assert served.common.servoON().id == OK

    @settings(
        max_examples=ANY_ARGUMENTS_EXAMPLES,
        deadline=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )
    @given(_any_call)
    def answers(call: tuple[str, tuple[Any, ...]]) -> None:
        name, args = call
        target = served.common if name in COMMON_OPS else served.middle
        reply = getattr(target, name)(*args)
        assert reply.id in VALID_CODES, (name, reply)
        assert isinstance(reply.comment, str)

    answers()
    # The arm still answers its getters after all that.
    assert served.common.getState()[0].id == OK
    assert served.middle.getFeedbackPosCartesian()[0].id == OK


class _BrokenEngine:
    """An engine whose every operation fails, for the servants' last resort."""

    def manip_info(self) -> tuple[str, str, int, int, bool]:
        return ("maker", "broken", 6, 2, True)

    def __getattr__(self, name: str) -> Any:
        def fail(*args: Any, **kwargs: Any) -> Any:
            raise RuntimeError(f"{name} is broken")

        return fail


def test_an_engine_failure_is_answered_with_ng(client_orb: Any) -> None:
    """The servants never raise: an unexpected exception becomes NG with
    well-formed out-parameters (served here in the test's own ORB)."""
    from reference_impl.servants import CommonServant, MiddleServant

    engine = _BrokenEngine()
    poa = client_orb.resolve_initial_references("RootPOA")
    poa._get_the_POAManager().activate()
    servants = (CommonServant(engine), MiddleServant(engine))
    ids = [poa.activate_object(servant) for servant in servants]
    try:
        common, middle = (poa.id_to_reference(i) for i in ids)
        common = common._narrow(JARA_ARM.ManipulatorCommonInterface_Common)
        middle = middle._narrow(JARA_ARM.ManipulatorCommonInterface_Middle)
        good = point(np.eye(4), 0.0, 0)
        q = [0.0] * 6
        calls = {
            **{op: (common, ()) for op in COMMON_OPS - {"setSoftLimitJoint"}},
            "setSoftLimitJoint": (common, ([JARA_ARM.LimitValue(1.0, -1.0)] * 6,)),
            **{
                op: (middle, ())
                for op in MIDDLE_OPS
                if op.startswith("get")
                or op
                in {"closeGripper", "openGripper", "pause", "resume", "stop", "goHome"}
            },
            "moveGripper": (middle, (50,)),
            "movePTPJointAbs": (middle, (q,)),
            "movePTPJointRel": (middle, (q,)),
            "setHome": (middle, (q,)),
            "setMaxSpeedJoint": (middle, ([1.0] * 6,)),
            "movePTPCartesianAbs": (middle, (good,)),
            "movePTPCartesianRel": (middle, (good,)),
            "moveLinearCartesianAbs": (middle, (good,)),
            "moveLinearCartesianRel": (middle, (good,)),
            "moveCircularCartesianAbs": (middle, (good, good)),
            "moveCircularCartesianRel": (middle, (good, good)),
            "setSpeedJoint": (middle, (50,)),
            "setSpeedCartesian": (middle, (50,)),
            "setAccelTimeJoint": (middle, (0.5,)),
            "setAccelTimeCartesian": (middle, (0.5,)),
            "setMinAccelTimeJoint": (middle, (0.5,)),
            "setMinAccelTimeCartesian": (middle, (0.5,)),
            "setBaseOffset": (middle, (hg_out(np.eye(4)),)),
            "setControlPointOffset": (middle, (hg_out(np.eye(4)),)),
            "setMaxSpeedCartesian": (middle, (JARA_ARM.CartesianSpeed(0.5, 0.5),)),
            "setSoftLimitCartesian": (middle, (JARA_ARM.LimitValue(1.0, -1.0),) * 3),
        }
        assert set(calls) == COMMON_OPS | MIDDLE_OPS
        # getManipInfo is the one operation the broken engine still serves.
        assert common.getManipInfo()[0].id == OK
        del calls["getManipInfo"]
        for name, (target, args) in calls.items():
            reply = getattr(target, name)(*args)
            ret = reply[0] if isinstance(reply, tuple) else reply
            assert ret.id == NG, (name, ret)
            assert ret.comment.startswith("internal error"), (name, ret)
    finally:
        for i in ids:
            poa.deactivate_object(i)


def test_every_operation_was_exercised(request: pytest.FixtureRequest) -> None:
    mine = [
        item
        for item in request.session.items
        if item.module is request.module and item is not request.node
    ]
    defined = [
        name
        for name in vars(request.module)
        if name.startswith("test_") and name != request.node.name
    ]
    if len({item.originalname for item in mine}) < len(defined):
        pytest.skip("only part of this file ran")
    assert len(MIDDLE_OPS) == 35
    missing = (COMMON_OPS | MIDDLE_OPS) - CALLED
    assert not missing, sorted(missing)
