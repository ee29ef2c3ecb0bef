"""Spec 1.1: return codes (RET.*).

RET.1 is also judged of every call of every case (see the plugin): these
cases make sure every operation is called at least once in a plain state.
"""

from __future__ import annotations

import time

import pytest

from conformance.cases._helpers import (
    joints_of,
    limit_seq,
    limits,
    max_abs_diff,
    motion_args,
    read,
    watch_state,
)
from conformance.spec.vocabulary import (
    BROKEN_LINK,
    COMMON_OPERATIONS,
    GETTERS,
    MIDDLE_OPERATIONS,
    MOTION_OPERATIONS,
    NOT_IMPLEMENTED,
    NOT_SV_ON_ERR,
    OK,
    STATE_SERVO,
    ReplyClass,
)
from conformance.suite.checks import CaseError, describe_reply
from conformance.suite.preconditions import JOINT_MOTION, SETTINGS_ONLY

CONFORMANT_CLASSES = (ReplyClass.OK, ReplyClass.DEFINED, ReplyClass.VENDOR)
# Every getter of each interface, in the IDL's order.
COMMON_GETTERS = tuple(op for op in COMMON_OPERATIONS if op in GETTERS)
MIDDLE_GETTERS = tuple(op for op in MIDDLE_OPERATIONS if op in GETTERS)


def _judge_code(judge, reply, what: str) -> None:
    if reply.reply_class in BROKEN_LINK:
        raise CaseError("RET.1", f"{what}: {describe_reply(reply)}")
    judge.check(
        "RET.1",
        reply.reply_class in CONFORMANT_CLASSES,
        what,
        "a RETURN_ID whose id is a code of spec 1.1 or a vendor code <= -10000",
        describe_reply(reply),
    )


@pytest.mark.needs()
@pytest.mark.rules("RET.1")
def test_common_operations_answer_defined_codes(arm, common, judge):
    for op in COMMON_GETTERS:
        _judge_code(judge, common.call(op), op)
    current = common.call("getSoftLimitJoint")  # its code is judged above
    if current.code == OK and len(current.outs) == 1:
        _judge_code(
            judge,
            common.call("setSoftLimitJoint", list(current.outs[0])),
            "setSoftLimitJoint(the current limits)",
        )
    _judge_code(judge, common.call("clearAlarms"), "clearAlarms")
    _judge_code(judge, common.call("servoOFF"), "servoOFF")
    _judge_code(judge, common.call("servoON"), "servoON")


@pytest.mark.needs()
@pytest.mark.rules("RET.1")
def test_middle_operations_answer_defined_codes(arm, middle, judge, jara, session_):
    """Every Middle getter, and every setter given back what its getter read."""
    values = {}
    for op in MIDDLE_GETTERS:
        reply = middle.call(op)
        _judge_code(judge, reply, op)
        if reply.code == OK:
            values[op] = reply.outs
    ratio = session_.profile.envelope.speed_ratio_cap_percent
    setters = [("setSpeedJoint", (ratio,)), ("setSpeedCartesian", (ratio,))]
    if "getBaseOffset" in values:
        setters.append(("setBaseOffset", values["getBaseOffset"]))
    if "getMaxSpeedJoint" in values:
        setters.append(("setMaxSpeedJoint", values["getMaxSpeedJoint"]))
    if "getMaxSpeedCartesian" in values:
        setters.append(("setMaxSpeedCartesian", values["getMaxSpeedCartesian"]))
    for name in ("Joint", "Cartesian"):
        if f"getMinAccelTime{name}" in values:
            t = values[f"getMinAccelTime{name}"]
            setters.append((f"setMinAccelTime{name}", t))
            setters.append((f"setAccelTime{name}", t))
    if "getSoftLimitCartesian" in values:
        setters.append(("setSoftLimitCartesian", values["getSoftLimitCartesian"]))
    if "getHome" in values:
        setters.append(("setHome", values["getHome"]))
    identity = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]]
    setters.append(("setControlPointOffset", (identity,)))
    for op, args in setters:
        _judge_code(judge, middle.call(op, *args), f"{op} (the value read back)")
    for op in ("pause", "resume", "stop"):
        _judge_code(judge, middle.call(op), f"{op} at rest")


@pytest.mark.needs(*JOINT_MOTION)
@pytest.mark.rules("RET.2", "MID.MOVE.1")
def test_refused_motion_moves_nothing(arm, common, middle, judge, session_):
    target = arm.step_target(
        session_.profile.envelope.max_step_rad,
        envelope_box=session_.profile.envelope.joint_box,
    )
    before = joints_of(judge, "RET.2", common)
    judge.expect_code("RET.2", common.call("servoOFF"), OK, "servoOFF")
    watch_state(
        common,
        "RET.2",
        lambda s: not s & STATE_SERVO,
        arm.timing.settle_s,
        arm.timing.poll_interval_s,
    )
    reply = middle.call("movePTPJointAbs", target)
    judge.expect_code(
        "MID.MOVE.1", reply, NOT_SV_ON_ERR, "movePTPJointAbs with the servo off"
    )
    judge.expect_code("RET.2", common.call("servoON"), OK, "servoON")
    time.sleep(arm.timing.state_lag_s)
    after = joints_of(judge, "RET.2", common)
    judge.check(
        "RET.2",
        max_abs_diff(before, after) <= max(session_.profile.feedback_noise, 1e-6),
        "getFeedbackPosJoint after a refused motion and servoON",
        "no motion: the command was refused, so nothing runs later either",
        f"moved by {max_abs_diff(before, after):.3g}",
    )


@pytest.mark.needs(*SETTINGS_ONLY)
@pytest.mark.rules("RET.2")
def test_refused_settings_change_nothing(arm, common, middle, judge, jara, manip_info):
    n = manip_info["axisNum"]
    home = read(judge, "RET.2", middle, "getHome")
    reply = middle.call("setHome", [float("nan")] * n)
    if reply.code != OK:
        judge.check(
            "RET.2",
            list(read(judge, "RET.2", middle, "getHome")) == list(home),
            "getHome after a refused setHome(NaN)",
            f"the old home {list(home)}",
            "a changed home",
        )
    box = read(judge, "RET.2", middle, "getSoftLimitCartesian")
    swapped = [jara.LimitValue(upper=v.lower - 1.0, lower=v.upper) for v in box]
    reply = middle.call("setSoftLimitCartesian", *swapped)
    if reply.code != OK:
        now = read(judge, "RET.2", middle, "getSoftLimitCartesian")
        judge.check(
            "RET.2",
            limits(now) == limits(box),
            "getSoftLimitCartesian after a refused set (lower > upper)",
            f"the old box {limits(box)}",
            f"{limits(now)}",
        )
    joint = read(judge, "RET.2", common, "getSoftLimitJoint")
    reply = common.call("setSoftLimitJoint", limit_seq(jara, limits(joint)[:-1]))
    if reply.code != OK:
        now = read(judge, "RET.2", common, "getSoftLimitJoint")
        judge.check(
            "RET.2",
            limits(now) == limits(joint),
            "getSoftLimitJoint after a refused set (one range short)",
            f"the old limits {limits(joint)}",
            f"{limits(now)}",
        )
    judge.passed("RET.2")


@pytest.mark.rules("RET.3")
@pytest.mark.invalid_motion("a NaN joint target and a gripper ratio past 100 %")
def test_not_implemented_is_consistent(arm, common, middle, judge, jara, manip_info):
    """Each operation answering NOT_IMPLEMENTED answers it in every state."""
    n = manip_info["axisNum"]
    joints = joints_of(judge, "RET.3", common)
    pose = read(judge, "RET.3", middle, "getFeedbackPosCartesian")
    answers: dict[str, set[int]] = {}

    def probe(op: str, *args) -> None:
        reply = middle.call(op, *args)
        if reply.reply_class in BROKEN_LINK:
            raise CaseError("RET.3", f"{op}: {describe_reply(reply)}")
        if reply.code is not None:
            answers.setdefault(op, set()).add(reply.code)

    # Motions with the servo off cannot move: safe to send with any argument.
    judge.expect_code("RET.3", common.call("servoOFF"), OK, "servoOFF")
    for op in MOTION_OPERATIONS:
        probe(op, *motion_args(op, jara, joints, pose, n))
    probe("movePTPJointAbs", [float("nan")] * n)
    probe("moveGripper", 101)
    judge.expect_code("RET.3", common.call("servoON"), OK, "servoON")
    # With the servo on, only what answered NOT_IMPLEMENTED before is sent
    # again, with arguments that keep the arm where it is.
    for op in [op for op, codes in answers.items() if NOT_IMPLEMENTED in codes]:
        probe(op, *motion_args(op, jara, joints, pose, n))
    middle.call("stop")
    mixed = {
        op: sorted(codes)
        for op, codes in answers.items()
        if NOT_IMPLEMENTED in codes and len(codes) > 1
    }
    judge.check(
        "RET.3",
        not mixed,
        "motion operations probed with the servo off and on, valid and invalid",
        "NOT_IMPLEMENTED answered always or never by each operation",
        f"operations answering NOT_IMPLEMENTED only sometimes: {mixed}",
    )
