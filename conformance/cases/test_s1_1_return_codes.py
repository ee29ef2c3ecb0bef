"""Spec 1.1: return codes (RET.*).

RET.1 is also judged of every call of every case (see the plugin): these
cases make sure every operation is called at least once in a plain state.
"""

from __future__ import annotations

import math
import time

import pytest

from conformance.cases._helpers import (
    STAND_IN_LIMIT_RAD,
    joints_of,
    limit_seq,
    limits,
    max_abs_diff,
    motion_args,
    read,
    still_cartesian_args,
    watch_state,
)
from conformance.spec.vocabulary import (
    BROKEN_LINK,
    CARTESIAN_MOTION_OPERATIONS,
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
from conformance.suite.checks import Blocked, CaseError, describe_reply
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
    """Three setters sent a value every arm refuses, each read back after.

    The invalid values need nothing read (a NaN home, a box with lower >
    upper, one joint range short), so each setter is asked even where its
    getter does not answer. Only a refusal (a code, not OK) is RET.2's: then
    the value read before must be read again, and where it could not be read
    the rule is blocked by that getter, after the other setters are judged.
    An exception is no refusal (RET.1 judges it), and an OK is the setter's
    own rule's to fail."""
    n = manip_info["axisNum"]
    stand_in = [STAND_IN_LIMIT_RAD] * n
    unread: list = []

    def kept(client, getter, setter, bad_args, same, what: str) -> None:
        before = client.call(getter)
        reply = client.call(setter, *bad_args(before))
        if reply.code is None or reply.code == OK:
            return  # no refusal to judge here
        if before.code != OK:
            if before.code == NOT_IMPLEMENTED and getter in judge.optional_operations:
                return  # a setting the profile lets the arm leave out
            unread.append(before)
            return
        old = before.outs[0] if len(before.outs) == 1 else before.outs
        now = read(judge, "RET.2", client, getter)
        judge.check(
            "RET.2",
            same(now, old),
            f"{getter} after a refused {setter} ({what})",
            f"the old value {old}",
            f"{now}",
        )

    def box_of(before):
        if before.code == OK:
            return [
                jara.LimitValue(upper=v.lower - 1.0, lower=v.upper) for v in before.outs
            ]
        return [jara.LimitValue(upper=lo, lower=hi) for lo, hi in stand_in[:3]]

    def joint_short(before):
        known = limits(before.outs[0]) if before.code == OK else stand_in
        return (limit_seq(jara, known[:-1]),)

    kept(
        middle,
        "getHome",
        "setHome",
        lambda _before: ([float("nan")] * n,),
        lambda now, old: list(now) == list(old),
        "NaN",
    )
    kept(
        middle,
        "getSoftLimitCartesian",
        "setSoftLimitCartesian",
        box_of,
        lambda now, old: limits(now) == limits(old),
        "lower > upper",
    )
    kept(
        common,
        "getSoftLimitJoint",
        "setSoftLimitJoint",
        joint_short,
        lambda now, old: limits(now) == limits(old),
        "one range short",
    )
    if unread:
        judge.blocked("RET.2", unread[0].record.op, describe_reply(unread[0]))
    judge.passed("RET.2")


@pytest.mark.needs(*JOINT_MOTION)
@pytest.mark.rules("RET.3")
@pytest.mark.invalid_motion("a NaN joint target and a gripper ratio past 100 %")
def test_not_implemented_is_consistent(
    arm, common, middle, judge, jara, manip_info, session_
):
    """Each operation answering NOT_IMPLEMENTED answers it in every state.

    Every motion is asked with the servo off, then what answered
    NOT_IMPLEMENTED again with the servo on: first with arguments that keep
    the arm where it is, then with invalid ones (a NaN joint target, a gripper
    ratio past 100 %, and a NaN Cartesian target for a Cartesian motion whose
    speed ratio or pose cannot be had, still_cartesian_args). The invalid
    ones go last: the suite's guard holds every valid motion after an invalid
    one the arm did not refuse."""
    n = manip_info["axisNum"]
    joints = joints_of(judge, "RET.3", common)
    calls: list[tuple[str, tuple]] = []  # (op, args) that keep the arm still
    invalid: list[tuple[str, tuple]] = [
        ("movePTPJointAbs", ([float("nan")] * n,)),
        ("moveGripper", (101,)),
    ]
    unsent: list = []
    for op in MOTION_OPERATIONS:
        if op not in CARTESIAN_MOTION_OPERATIONS:
            calls.append((op, motion_args(op, jara, joints, None, n)))
            continue
        args, blocker = still_cartesian_args(arm, middle, jara, op, session_)
        if blocker is not None:
            unsent.append(blocker)
        elif not _has_nan(args):
            calls.append((op, args))
        else:
            invalid.append((op, args))
    answers: dict[str, set[int]] = {}

    def probe(op: str, *args) -> None:
        reply = middle.call(op, *args)
        if reply.reply_class in BROKEN_LINK:
            raise CaseError("RET.3", f"{op}: {describe_reply(reply)}")
        if reply.code is not None:
            answers.setdefault(op, set()).add(reply.code)

    def not_implemented(batch):
        return [
            (op, args) for op, args in batch if NOT_IMPLEMENTED in answers.get(op, ())
        ]

    for batch in (calls, invalid):
        # Motions with the servo off cannot move: safe to send with any
        # argument; with the servo on only what answered NOT_IMPLEMENTED.
        judge.expect_code("RET.3", common.call("servoOFF"), OK, "servoOFF")
        for op, args in batch:
            probe(op, *args)
        judge.expect_code("RET.3", common.call("servoON"), OK, "servoON")
        for op, args in not_implemented(batch):
            probe(op, *args)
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
    if unsent:  # what could not be asked is not judged
        raise Blocked("RET.3", unsent[0])


def _has_nan(args) -> bool:
    return any(
        math.isnan(x)
        for value in args
        for row in getattr(value, "carPos", ())
        for x in row
    )
