"""The motion envelope guard: what it lets through, what it refuses, and why."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from types import SimpleNamespace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conformance.link.envelope import (
    EnvelopeGuard,
    EnvelopeLimits,
    EnvelopeRefusal,
    arc_points,
    narrowed_box,
)

SOFT = ((-1.0, 1.0), (-1.0, 1.0))
BOX = ((-0.5, 0.5), (-0.5, 0.5))
CAP = 20
IDENTITY_ROT = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]


@dataclass
class FakeRecord:
    """The fields of a CallRecord the guard reads."""

    code: int | None
    outs: list = field(default_factory=list)
    t_start: float = field(default_factory=time.monotonic)


def pose(x: float, y: float, z: float, rot=IDENTITY_ROT):
    mat = [list(rot[i]) + [(x, y, z)[i]] for i in range(3)]
    return SimpleNamespace(carPos=mat, elbow=0.0, structFlag=0)


def make_guard(**kw) -> EnvelopeGuard:
    limits = EnvelopeLimits(
        joint_box=kw.pop("joint_box", BOX),
        soft_limits=SOFT,
        speed_ratio_cap_percent=CAP,
        **kw,
    )
    return EnvelopeGuard(limits, [0.0, 0.0])


def send(guard: EnvelopeGuard, op: str, *args, code: int | None = 0, outs=()):
    """What the client does around one call."""
    ticket = guard.before(op, args)
    record = FakeRecord(code=code, outs=list(outs))
    guard.after(ticket, op, record, tuple(outs))
    return record


def ready(guard: EnvelopeGuard, at=(0.0, 0.0, 0.0)) -> None:
    """Speeds set, the arm seen at rest, its pose read (as after a reset)."""
    send(guard, "setSpeedJoint", CAP)
    send(guard, "setSpeedCartesian", CAP)
    send(guard, "getState", outs=[0x01])
    send(guard, "getFeedbackPosCartesian", outs=[pose(*at)])


def test_joint_targets_inside_the_box_pass_and_outside_are_refused():
    guard = make_guard()
    ready(guard)
    send(guard, "movePTPJointAbs", [0.4, -0.4])
    with pytest.raises(EnvelopeRefusal, match="joint box on axes \\[0\\]"):
        guard.before("movePTPJointAbs", ([0.6, 0.0],))


def test_the_refusal_names_the_case_and_the_command():
    guard = make_guard()
    ready(guard)
    guard.begin_case("s9::a_case", invalid_allowed=False)
    with pytest.raises(EnvelopeRefusal) as caught:
        guard.before("movePTPJointAbs", ([0.6, 0.0],))
    assert "case s9::a_case" in str(caught.value)
    assert "movePTPJointAbs" in str(caught.value)
    assert guard.refusals == [caught.value]


def test_relative_motions_add_up_from_the_predicted_start():
    guard = make_guard()
    ready(guard)
    send(guard, "movePTPJointAbs", [0.3, 0.0])
    send(guard, "movePTPJointRel", [0.15, 0.0])  # ends at 0.45: inside
    with pytest.raises(EnvelopeRefusal, match="joint box"):
        guard.before("movePTPJointRel", ([0.1, 0.0],))  # would end at 0.55


def test_a_stop_widens_the_start_to_everything_passed():
    guard = make_guard()
    ready(guard)
    send(guard, "movePTPJointAbs", [0.4, 0.0])
    send(guard, "stop")  # the arm stops anywhere between 0 and 0.4
    # 0.2 is inside from 0 but not from 0.4.
    with pytest.raises(EnvelopeRefusal):
        guard.before("movePTPJointRel", ([0.2, 0.0],))
    send(guard, "movePTPJointRel", [0.05, 0.0])


def test_a_rest_read_after_the_motion_resyncs_the_start():
    guard = make_guard()
    ready(guard)
    send(guard, "movePTPJointAbs", [0.4, 0.0])
    send(guard, "stop")
    send(guard, "getState", outs=[0x01])
    send(guard, "getFeedbackPosJoint", outs=[[0.1, 0.0]])
    send(guard, "movePTPJointRel", [0.35, 0.0])  # from 0.1: ends at 0.45


def test_a_motion_without_an_accepted_speed_is_refused():
    guard = make_guard()
    with pytest.raises(EnvelopeRefusal, match="speed ratio"):
        guard.before("movePTPJointAbs", ([0.1, 0.1],))


def test_speed_ratios_above_the_cap_are_never_sent():
    guard = make_guard()
    with pytest.raises(EnvelopeRefusal, match="above the cap"):
        guard.before("setSpeedJoint", (CAP + 1,))
    send(guard, "setSpeedJoint", CAP)


def test_an_accepted_ratio_past_100_holds_every_motion():
    guard = make_guard()
    ready(guard)
    send(guard, "setSpeedJoint", 150, code=0)  # a faulty arm takes it
    with pytest.raises(EnvelopeRefusal, match="speed ratio"):
        guard.before("movePTPJointAbs", ([0.1, 0.1],))
    send(guard, "setSpeedJoint", CAP)
    send(guard, "movePTPJointAbs", [0.1, 0.1])


def test_a_refused_ratio_past_100_changes_nothing():
    guard = make_guard()
    ready(guard)
    send(guard, "setSpeedJoint", 150, code=-3)
    send(guard, "movePTPJointAbs", [0.1, 0.1])


def test_a_maximum_speed_above_the_arms_own_is_never_sent():
    guard = make_guard(max_speed_joint=(1.0, 1.0))
    with pytest.raises(EnvelopeRefusal, match="maximum joint speed"):
        guard.before("setMaxSpeedJoint", ([1.0, 1.5],))
    send(guard, "setMaxSpeedJoint", [0.5, 0.5])


@pytest.mark.parametrize(
    "values",
    [[math.nan, 0.0], [math.inf, 0.0], [0.0], [0.0, 0.0, 0.0], [1.5, 0.0]],
    ids=["nan", "inf", "short", "long", "past_soft_limit"],
)
def test_invalid_joint_arguments_need_the_opt_in(values):
    guard = make_guard()
    ready(guard)
    with pytest.raises(EnvelopeRefusal, match="invalid motion argument"):
        guard.before("movePTPJointAbs", (values,))
    guard.begin_case("s9::invalid", invalid_allowed=True)
    send(guard, "movePTPJointAbs", values, code=-3)  # refused: nothing known lost
    send(guard, "movePTPJointAbs", [0.1, 0.1])


def test_an_invalid_motion_the_arm_accepts_holds_every_motion():
    guard = make_guard()
    ready(guard)
    guard.begin_case("s9::invalid", invalid_allowed=True)
    send(guard, "movePTPJointAbs", [1.5, 0.0], code=0)
    with pytest.raises(EnvelopeRefusal):
        guard.before("movePTPJointRel", ([0.01, 0.0],))
    with pytest.raises(EnvelopeRefusal, match="speed ratio"):
        guard.before("movePTPJointAbs", ([0.1, 0.1],))
    assert guard.notes


def test_servo_off_while_moving_needs_the_opt_in():
    guard = make_guard()
    ready(guard)
    send(guard, "servoOFF")  # at rest: fine
    send(guard, "servoON")
    send(guard, "movePTPJointAbs", [0.2, 0.0])
    with pytest.raises(EnvelopeRefusal, match="servo off while moving"):
        guard.before("servoOFF", ())
    send(guard, "getState", outs=[0x01])  # at rest again
    send(guard, "servoOFF")


def test_a_pause_is_not_a_rest():
    guard = make_guard()
    ready(guard)
    send(guard, "movePTPJointAbs", [0.2, 0.0])
    send(guard, "pause")
    send(guard, "getState", outs=[0x01 | 0x10])
    with pytest.raises(EnvelopeRefusal):
        guard.before("servoOFF", ())


def test_go_home_only_to_a_home_inside_the_box():
    guard = make_guard(home=(0.1, 0.1))
    ready(guard)
    send(guard, "goHome")
    send(guard, "setHome", [0.8, 0.0])  # inside the soft limits, not the box
    with pytest.raises(EnvelopeRefusal, match="home"):
        guard.before("goHome", ())
    send(guard, "setHome", [math.nan, 0.0], code=0)  # a faulty arm takes NaN
    with pytest.raises(EnvelopeRefusal, match="home"):
        guard.before("goHome", ())


def test_cartesian_targets_stay_near_a_pose_read_at_rest():
    guard = make_guard()
    ready(guard, at=(0.3, 0.0, 0.4))
    send(guard, "moveLinearCartesianAbs", pose(0.35, 0.05, 0.4))
    with pytest.raises(EnvelopeRefusal, match="nearest pose read at rest"):
        guard.before("moveLinearCartesianAbs", (pose(0.6, 0.0, 0.4),))


def test_cartesian_motions_need_a_pose_read_at_rest():
    guard = make_guard()
    send(guard, "setSpeedCartesian", CAP)
    with pytest.raises(EnvelopeRefusal, match="no Cartesian pose"):
        guard.before("moveLinearCartesianAbs", (pose(0.3, 0.0, 0.4),))


def test_a_frame_change_forgets_the_poses():
    guard = make_guard()
    ready(guard, at=(0.3, 0.0, 0.4))
    offset = [[1.0, 0.0, 0.0, 0.01], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]]
    send(guard, "setBaseOffset", offset)
    with pytest.raises(EnvelopeRefusal, match="no Cartesian pose"):
        guard.before("moveLinearCartesianAbs", (pose(0.3, 0.0, 0.4),))
    send(guard, "getState", outs=[0x01])
    send(guard, "getFeedbackPosCartesian", outs=[pose(0.31, 0.0, 0.4)])
    send(guard, "moveLinearCartesianAbs", pose(0.32, 0.0, 0.4))


def test_relative_cartesian_steps_add_up():
    guard = make_guard()
    ready(guard, at=(0.3, 0.0, 0.4))
    step = pose(0.0, 0.0, 0.1)
    send(guard, "moveLinearCartesianRel", step)
    with pytest.raises(EnvelopeRefusal):
        guard.before("moveLinearCartesianRel", (step,))  # 0.2 m from the pose


def test_a_workspace_box_bounds_the_path_in_the_arms_own_frame():
    guard = make_guard(workspace_box=((0.0, 0.34), (-1.0, 1.0), (0.0, 1.0)))
    ready(guard, at=(0.3, 0.0, 0.4))
    send(guard, "moveLinearCartesianAbs", pose(0.33, 0.0, 0.4))
    with pytest.raises(EnvelopeRefusal, match="workspace box on x"):
        guard.before("moveLinearCartesianAbs", (pose(0.36, 0.0, 0.4),))


def test_an_arc_that_bulges_out_is_refused():
    guard = make_guard(workspace_box=((-1.0, 1.0), (-1.0, 0.04), (0.0, 1.0)))
    ready(guard, at=(0.3, 0.0, 0.4))
    # Start, via and target on a 5 cm circle in XY: the crest reaches y = 0.05.
    via, target = pose(0.35, 0.05, 0.4), pose(0.4, 0.0, 0.4)
    with pytest.raises(EnvelopeRefusal, match="workspace box on y"):
        guard.before("moveCircularCartesianAbs", (via, target))


def test_a_collinear_arc_with_the_via_between_stays_on_the_segment():
    guard = make_guard()
    ready(guard, at=(0.3, 0.0, 0.4))
    send(guard, "moveCircularCartesianAbs", pose(0.32, 0.0, 0.4), pose(0.34, 0.0, 0.4))
    guard2 = make_guard()
    ready(guard2, at=(0.3, 0.0, 0.4))
    with pytest.raises(EnvelopeRefusal, match="collinear"):
        guard2.before(
            "moveCircularCartesianAbs", (pose(0.36, 0.0, 0.4), pose(0.34, 0.0, 0.4))
        )


def test_non_orthonormal_rotations_are_invalid_arguments():
    guard = make_guard()
    ready(guard, at=(0.3, 0.0, 0.4))
    skew = [[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    with pytest.raises(EnvelopeRefusal, match="not orthonormal"):
        guard.before("moveLinearCartesianAbs", (pose(0.3, 0.0, 0.4, skew),))


def test_narrowed_box_is_the_intersection():
    assert narrowed_box(SOFT, ((-2.0, 0.5), (0.0, 3.0))) == [(-1.0, 0.5), (0.0, 1.0)]
    assert narrowed_box(SOFT, None) == list(SOFT)


@settings(max_examples=60, deadline=None)
@given(
    st.floats(0.01, 0.5),
    st.floats(0.1, math.pi * 1.8),
    st.floats(0.05, 0.95),
)
def test_arc_points_lie_on_the_circle_and_pass_the_via(radius, sweep, via_at):
    def on(angle: float):
        return (radius * math.cos(angle), radius * math.sin(angle), 0.0)

    got = arc_points(on(0.0), on(sweep * via_at), on(sweep))
    assert got is not None
    points, sagitta = got
    assert all(abs(math.hypot(p[0], p[1]) - radius) < 1e-9 for p in points)
    end = points[-1]
    assert math.dist(end, on(sweep)) < 1e-9
    assert sagitta >= 0.0
    # The via point lies on the swept side: some sample is close to it.
    spacing = 2 * radius * math.sin(sweep / (2 * (len(points) - 1)))
    assert min(math.dist(p, on(sweep * via_at)) for p in points) <= spacing


def test_where_get_state_fails_rest_is_read_from_joints_kept_still():
    """An arm whose getState raises: the guard learns rest from joint readings
    that keep still over the window, never from a single one."""
    window_s = 0.02
    guard = make_guard(still_window_s=window_s, still_rad=1e-5)
    send(guard, "setSpeedJoint", CAP)
    send(guard, "movePTPJointAbs", [0.4, 0.0])
    send(guard, "stop")  # the arm stops anywhere between 0 and 0.4
    send(guard, "getState", code=None)  # it raised
    send(guard, "getFeedbackPosJoint", outs=[[0.1, 0.0]])
    # One reading is no rest: the start is still anywhere up to 0.4.
    with pytest.raises(EnvelopeRefusal):
        guard.before("movePTPJointRel", ([0.35, 0.0],))
    time.sleep(window_s * 1.5)
    send(guard, "getFeedbackPosJoint", outs=[[0.1, 0.0]])
    send(guard, "movePTPJointRel", [0.35, 0.0])  # from 0.1: ends at 0.45


def test_joints_still_are_no_rest_while_get_state_answers():
    guard = make_guard(still_window_s=0.0001, still_rad=1e-5)
    send(guard, "setSpeedJoint", CAP)
    send(guard, "movePTPJointAbs", [0.4, 0.0])
    send(guard, "stop")
    send(guard, "getState", outs=[0x01 | 0x02])  # it answers: still moving
    for _ in range(3):
        send(guard, "getFeedbackPosJoint", outs=[[0.1, 0.0]])
        time.sleep(0.001)
    with pytest.raises(EnvelopeRefusal):
        guard.before("movePTPJointRel", ([0.35, 0.0],))
