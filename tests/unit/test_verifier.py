"""The traffic judge on synthetic calls: each rule it judges, the state model's
caution (lag, overlapping calls), client findings, the offline order, and the
verifier report against the report schema."""

from __future__ import annotations

import json
from importlib import resources

import jsonschema
import pytest

from conformance.report.json_report import VERIFIER_KIND
from conformance.report.verifier_report import verifier_report
from conformance.spec.rules import load_catalogue
from conformance.spec.tolerances import frame_tolerance_m
from conformance.spec.verdicts import Verdict
from conformance.verifier import (
    JUDGED_RULES,
    NOT_EXERCISED,
    NOT_JUDGEABLE,
    ClientFinding,
    Verifier,
    Violation,
    ordered_calls,
    verify_calls,
)

INFO = {
    "manufactur": "test",
    "type": "arm",
    "axisNum": 2,
    "cmdCycle": 2,
    "isGripper": False,
}
SERVO_ON = 0x01
MOVING = 0x02
ALARM = 0x04
PAUSED = 0x10
VENDOR_BIT = 0x20
STEP_S = 1.0  # far apart: no state lag or overlap unless a test asks for it
# Calls this close follow each other within the state lag (60 ms at cmdCycle 2).
CLOSE_S = 0.002
# Past servoON's deciding time (settle_s, 10 s at scale 1).
SERVO_SETTLE_PASSED_S = 10.5
JOINTS = [0.1, 0.2]
LIMITS = [{"upper": 1.0, "lower": -1.0}, {"upper": 2.0, "lower": -2.0}]
GRIPPER_INFO = {**INFO, "isGripper": True}
# Gripper openings (m): the axis after the arm axes, larger = wider (MID.GRIP.1).
GRIP_CLOSED_M = 0.0
GRIP_NARROW_M = 0.012
GRIP_WIDE_M = 0.026
GRIP_OPEN_M = 0.04
IDENTITY_HG = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]]
ZERO_HG = [[0.0] * 4 for _ in range(3)]
# A base offset that moves the robot frame this far along the arm's x (m).
OFFSET_SHIFT_M = 0.025
SHIFT_HG = [[1.0, 0.0, 0.0, OFFSET_SHIFT_M], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]]
# A tool pose in the robot frame (rotation half a turn about y, as the
# reference's home pose), and the same pose read under SHIFT_HG (offset⁻¹ · it).
POSE_HG = [[-1.0, 0.0, 0.0, 0.52], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.76]]
SHIFTED_POSE_HG = [
    [-1.0, 0.0, 0.0, 0.52 - OFFSET_SHIFT_M],
    [0.0, 1.0, 0.0, 0.0],
    [0.0, 0.0, -1.0, 0.76],
]


class Traffic:
    """Builds calls one after another, ``STEP_S`` apart, and feeds them."""

    def __init__(self, info=INFO, **kwargs) -> None:
        self.verifier = Verifier(info, **kwargs)
        self.t = 0.0
        self.seq = 0
        self.found: list = []

    def call(self, op, code=0, args=(), outs=(), gap_s=STEP_S, flying=(), **extra):
        self.seq += 1
        self.t += gap_s
        record = {
            "seq": self.seq,
            "interface": "common",
            "op": op,
            "args": list(args),
            "code": code,
            "comment": "",
            "outs": list(outs),
            "reply_class": "ok" if code == 0 else "defined",
            "exception": None,
            "t_start": self.t,
            "t_end": self.t + 0.001,
            **extra,
        }
        self.found += self.verifier.feed(record, flying)
        return record

    def state(self, value, **kw):
        return self.call("getState", outs=[value], **kw)

    def verdict(self, rule):
        return self.verifier.tallies[rule].verdict

    def violated(self) -> set[str]:
        return {f.rule_id for f in self.found if isinstance(f, Violation)}

    def clients(self) -> set[str]:
        return {f.kind for f in self.found if isinstance(f, ClientFinding)}


def test_reserved_code_and_exception_fail_ret1():
    t = Traffic()
    t.call("getState", code=-7, outs=[1])
    t.call("setSpeedJoint", code=None, args=[10], reply_class="unknown",
           exception="CORBA.UNKNOWN(...)")  # fmt: skip
    assert [f.rule_id for f in t.found if isinstance(f, Violation)] == ["RET.1"] * 2
    t2 = Traffic()
    t2.call("getState", code=-10001, outs=[1])  # a vendor code passes
    assert t2.verdict("RET.1") is Verdict.PASS


def test_timeout_is_not_judged():
    t = Traffic()
    t.call("getState", code=None, reply_class="timeout", exception="CORBA.TIMEOUT")
    assert t.verdict("RET.1") is Verdict.SKIPPED


def test_not_implemented_must_be_consistent():
    t = Traffic()
    t.call("getHome", code=-6)
    t.call("getHome", code=-6)
    assert t.verdict("RET.3") is Verdict.PASS
    t.call("getHome", code=0, outs=[[0.0, 0.0]])
    assert t.verdict("RET.3") is Verdict.FAIL


def test_motion_accepted_with_the_servo_read_off_fails():
    t = Traffic()
    t.call("servoOFF")
    t.state(0)
    t.call("movePTPJointAbs", code=-4, args=[[0.1, 0.2]])
    assert t.verdict("MID.MOVE.1") is Verdict.PASS
    t.call("movePTPJointAbs", code=0, args=[[0.1, 0.2]])
    assert {"MID.MOVE.1", "COMMON.SERVO.3"} <= t.violated()
    assert t.verdict("COMMON.SERVO.1") is Verdict.PASS  # the bit did clear


def test_servo_off_status_err_is_a_violation_only_without_an_alarm():
    """STATUS_ERR is the alarm's code: with the servo off it passes while an
    alarm may be active, and is a violation once a reading showed none."""
    t = Traffic()
    t.call("servoOFF")
    t.state(0x04)  # servo off, and an alarm
    t.call("movePTPJointAbs", code=-2, args=[[0.1, 0.2]])
    assert not t.violated()
    t = Traffic()
    t.call("servoOFF")
    t.call("movePTPJointAbs", code=-2, args=[[0.1, 0.2]])  # nothing read yet
    assert not t.violated()
    t.state(0)  # servo off, no alarm
    t.call("movePTPJointAbs", code=-2, args=[[0.1, 0.2]])
    assert {"MID.MOVE.1", "COMMON.SERVO.3"} <= t.violated()
    violation = next(f for f in t.found if isinstance(f, Violation))
    assert "read no alarm" in violation.line()


def test_servo_off_status_err_after_an_empty_alarm_list():
    t = Traffic()
    t.call("servoOFF")
    t.state(0x04)
    t.call("clearAlarms")
    t.call("getActiveAlarm", outs=[[]])
    t.state(0)
    t.call("movePTPJointAbs", code=-2, args=[[0.1, 0.2]])
    assert "MID.MOVE.1" in t.violated()


def test_servo_on_seen_late_is_not_blamed():
    """A servoON just before the reading: the bit may lag, so a motion that
    the arm accepts is no violation."""
    t = Traffic()
    t.state(0)
    t.call("servoON")
    t.state(0, gap_s=0.002)  # within the state lag of the servoON
    t.call("movePTPJointAbs", code=0, args=[[0.1, 0.2]], gap_s=0.002)
    assert not t.violated()


def test_servo_on_in_flight_is_not_blamed():
    t = Traffic()
    t.state(0)
    t.call("movePTPJointAbs", code=0, args=[[0.1, 0.2]], flying=("servoON",))
    assert not t.violated()


def test_motion_during_an_alarm():
    t = Traffic()
    t.state(SERVO_ON | 0x04)
    t.call("movePTPJointAbs", code=-2, args=[[0.1, 0.2]])
    assert t.verdict("MID.MOVE.2") is Verdict.PASS
    t.call("movePTPJointAbs", code=-1, args=[[0.1, 0.2]])
    assert t.verdict("MID.MOVE.2") is Verdict.FAIL  # NG: lenient only
    lenient = Traffic(level="lenient")
    lenient.state(SERVO_ON | 0x04)
    lenient.call("movePTPJointAbs", code=-1, args=[[0.1, 0.2]])
    assert lenient.verdict("MID.MOVE.2") is Verdict.WARNING
    cleared = Traffic()
    cleared.state(SERVO_ON | 0x04)
    cleared.call("clearAlarms")
    cleared.call("movePTPJointAbs", code=0, args=[[0.1, 0.2]])
    assert not cleared.violated()


def test_alarm_bit_and_list_agree():
    t = Traffic()
    t.call("getActiveAlarm", outs=[[{"code": 5, "type": "FAULT", "description": ""}]])
    t.state(SERVO_ON)
    assert "STATE.ALARM" in t.violated()
    t2 = Traffic()
    t2.state(SERVO_ON | 0x04)
    t2.call("getActiveAlarm", outs=[[]])
    assert "COMMON.ALARM.2" in t2.violated()
    t3 = Traffic()
    t3.call("getActiveAlarm", outs=[[{"code": 6, "type": "FAULT", "description": ""}]])
    assert "COMMON.ALARM.2" in t3.violated()  # a reserved alarm code


ALARM_LIST = [{"code": 5, "type": "FAULT", "description": ""}]


def test_a_getter_failing_during_an_alarm_fails_alarm3_if_it_answers_without_one():
    """As the suite judges COMMON.ALARM.3: the getter answered OK before the
    alarm (or does after it), so its NG during the alarm is the alarm's."""
    before = Traffic()
    before.call("getSoftLimitJoint", outs=[LIMITS])
    before.call("getActiveAlarm", outs=[ALARM_LIST])
    before.call("getSoftLimitJoint", code=-1)
    assert before.verdict("COMMON.ALARM.3") is Verdict.FAIL
    after = Traffic()
    after.call("getActiveAlarm", outs=[ALARM_LIST])
    after.call("getSoftLimitJoint", code=-1)
    assert "COMMON.ALARM.3" not in after.violated()  # not yet known to work
    after.call("clearAlarms")
    after.call("getActiveAlarm", outs=[[]])
    after.call("getSoftLimitJoint", outs=[LIMITS])
    assert after.verdict("COMMON.ALARM.3") is Verdict.FAIL
    [v] = after.verifier.tallies["COMMON.ALARM.3"].violations
    assert v.seq == 2  # the call made during the alarm


def test_a_getter_that_never_answers_ok_is_no_evidence_for_alarm3():
    t = Traffic()
    t.call("getSoftLimitJoint", code=-1)
    t.call("getActiveAlarm", outs=[ALARM_LIST])
    t.call("getSoftLimitJoint", code=-1)
    t.call("clearAlarms")
    t.call("getActiveAlarm", outs=[[]])
    t.call("getSoftLimitJoint", code=-1)
    assert "COMMON.ALARM.3" not in t.violated()
    assert t.verdict("COMMON.ALARM.3") is not Verdict.FAIL


def test_setting_read_back():
    t = Traffic()
    t.call("setSoftLimitJoint", args=[LIMITS])
    t.call("getSoftLimitJoint", outs=[LIMITS])
    assert t.verdict("COMMON.LIMIT.2") is Verdict.PASS
    other = [{"upper": 0.5, "lower": -0.5}, {"upper": 2.0, "lower": -2.0}]
    t.call("setSoftLimitJoint", args=[other])
    t.call("getSoftLimitJoint", outs=[LIMITS])
    assert t.verdict("COMMON.LIMIT.2") is Verdict.FAIL


def test_a_refused_set_changes_nothing():
    bad = [{"upper": -1.0, "lower": 1.0}, {"upper": 2.0, "lower": -2.0}]
    t = Traffic()
    t.call("getSoftLimitJoint", outs=[LIMITS])
    t.call("setSoftLimitJoint", code=-3, args=[bad])
    t.call("getSoftLimitJoint", outs=[LIMITS])
    assert t.verdict("RET.2") is Verdict.PASS
    assert t.verdict("COMMON.LIMIT.3") is Verdict.PASS
    t.call("setSoftLimitJoint", code=-3, args=[bad])
    t.call("getSoftLimitJoint", outs=[bad])
    assert t.verdict("RET.2") is Verdict.FAIL


def test_overlapping_set_and_get_is_not_judged():
    t = Traffic()
    t.call("setMaxSpeedJoint", args=[[1.0, 1.0]])
    t.call("getMaxSpeedJoint", outs=[[2.0, 2.0]], flying=("setMaxSpeedJoint",))
    assert t.verdict("MID.SPEED.3") is Verdict.PASS  # only the values' sanity


def test_invalid_arguments_must_be_refused():
    t = Traffic()
    t.call("setSoftLimitJoint", code=0, args=[LIMITS[:1]])  # one range, two axes
    t.call("movePTPJointAbs", code=0, args=[[0.1]])
    t.call("setSpeedJoint", code=0, args=[101])
    t.call("setMinAccelTimeJoint", code=0, args=[0.5])
    t.call("setAccelTimeJoint", code=0, args=[0.1])  # below the minimum
    assert {"COMMON.LIMIT.3", "MID.PTP.J.1", "MID.SPEED.1", "MID.ACCEL.2"} <= (
        t.violated()
    )
    assert "CLIENT.INVALID_ARGUMENT" in t.clients()


def test_speed_zero_is_accepted_at_strict():
    t = Traffic()
    t.call("setSpeedJoint", code=-3, args=[0])
    assert t.verdict("MID.SPEED.1") is Verdict.FAIL
    lenient = Traffic(level="lenient")
    lenient.call("setSpeedJoint", code=-3, args=[0])
    assert lenient.verdict("MID.SPEED.1") is Verdict.WARNING


def test_pause_bit_lasts_until_resume_and_clears_after():
    t = Traffic()
    t.state(SERVO_ON | 0x10)
    t.state(SERVO_ON)  # nothing could have ended the pause
    assert "STATE.PAUSE" in t.violated()
    t2 = Traffic()
    t2.state(SERVO_ON | 0x10)
    t2.call("resume")
    t2.state(SERVO_ON | 0x10)  # a full second after resume
    assert {"MID.FLOW.2", "STATE.PAUSE"} <= t2.violated()
    t3 = Traffic()
    t3.state(SERVO_ON | 0x10)
    t3.call("resume")
    t3.state(SERVO_ON | 0x10, gap_s=0.002)  # the bit may still follow
    t3.state(SERVO_ON, gap_s=0.002)
    assert not t3.violated()
    assert t3.verdict("MID.FLOW.2") is Verdict.PASS


def test_motion_without_a_command_after_rest():
    t = Traffic()
    t.state(SERVO_ON)
    t.state(SERVO_ON | 0x02)
    assert "STATE.MOVING" in t.violated()
    t2 = Traffic()
    t2.state(SERVO_ON)
    t2.call("movePTPJointAbs", code=-4, args=[[0.1, 0.2]])
    t2.state(SERVO_ON | 0x02)
    assert "RET.2" in t2.violated()
    t3 = Traffic()
    t3.state(SERVO_ON)
    t3.call("movePTPJointAbs", code=0, args=[[0.1, 0.2]])
    t3.state(SERVO_ON | 0x02)
    assert not t3.violated()


def test_feedback_at_rest_is_steady():
    t = Traffic()
    t.state(SERVO_ON)
    t.call("getFeedbackPosJoint", outs=[[0.1, 0.2]])
    t.call("getFeedbackPosJoint", outs=[[0.1, 0.2]])
    assert t.verdict("COMMON.FB.2") is Verdict.PASS
    t.call("getFeedbackPosJoint", outs=[[0.1, 0.3]])
    assert t.verdict("COMMON.FB.2") is Verdict.FAIL
    t.call("getFeedbackPosJoint", outs=[[0.1]])
    assert t.verdict("COMMON.FB.1") is Verdict.FAIL  # one value for two axes


def test_limits_set_while_moving_throughout():
    t = Traffic()
    t.call("movePTPJointAbs", code=0, args=[[0.1, 0.2]])
    t.state(SERVO_ON | 0x02)
    t.call("setSoftLimitJoint", code=0, args=[LIMITS])
    t.state(SERVO_ON | 0x02)  # no command between: it moved all along
    assert "COMMON.LIMIT.5" in t.violated()


def test_client_findings():
    t = Traffic()
    t.call("movePTPJointAbs", code=0, args=[[0.1, 0.2]])
    t.call("servoOFF")
    t.call("movePTPJointAbs", code=-4, args=[[0.1, 0.2]])
    t.call("movePTPJointRel", code=-4, args=[[0.1, 0.2]])
    assert t.clients() == {
        "CLIENT.SPEED_NOT_SET",
        "CLIENT.SERVO_OFF_WHILE_MOVING",
        "CLIENT.MOTION_SERVO_OFF",
        "CLIENT.REFUSAL_IGNORED",
    }
    polite = Traffic()
    polite.call("setSpeedJoint", args=[20])
    polite.state(SERVO_ON)
    polite.call("movePTPJointAbs", code=0, args=[[0.1, 0.2]])
    assert not polite.clients()


def test_offline_order_and_in_flight():
    calls = [
        {"seq": 1, "op": "servoON", "t_start": 0.0, "t_end": 0.5},
        {"seq": 2, "op": "getState", "t_start": 0.1, "t_end": 0.2},
        {"seq": 3, "op": "getState", "t_start": 0.3, "t_end": 0.6},
    ]
    order = ordered_calls(calls)
    assert [c["seq"] for c, _ in order] == [2, 1, 3]
    assert order[0][1] == ("servoON",)
    assert order[1][1] == ("getState",)
    assert order[2][1] == ()


def test_same_verdicts_live_and_offline():
    t = Traffic()
    t.call("servoOFF")
    t.state(0)
    t.call("movePTPJointAbs", code=0, args=[[0.1, 0.2]])
    t.call("setSoftLimitJoint", args=[LIMITS])
    t.call("getSoftLimitJoint", outs=[LIMITS])
    calls = [json.loads(json.dumps(c)) for c in _calls_of(t)]
    again = Verifier(INFO)
    verify_calls(again, list(reversed(calls)))
    ids = load_catalogue().ids()
    assert again.rule_entries(ids) == t.verifier.rule_entries(ids)


def _calls_of(traffic: Traffic) -> list[dict]:
    # Rebuild what Traffic fed from its findings' source: replay the same script.
    replay = Traffic()
    out = []
    original = replay.verifier.feed

    def keep(record, flying=()):
        out.append(record)
        return original(record, flying)

    replay.verifier.feed = keep  # type: ignore[method-assign]
    replay.call("servoOFF")
    replay.state(0)
    replay.call("movePTPJointAbs", code=0, args=[[0.1, 0.2]])
    replay.call("setSoftLimitJoint", args=[LIMITS])
    replay.call("getSoftLimitJoint", outs=[LIMITS])
    return out


def test_report_follows_the_schema_and_claims_nothing():
    t = Traffic()
    t.call("servoOFF")
    t.state(0)
    t.call("movePTPJointAbs", code=0, args=[[0.1, 0.2]])
    report = verifier_report(
        t.verifier,
        target={"common": "corbaloc::x/y", "middle": None, "manip_info": INFO},
        started="2024-01-01T00:00:00+00:00",
        duration_s=1.0,
        completed=True,
        source={"source": "test"},
    )
    schema = json.loads(
        resources.files("conformance.report")
        .joinpath("report.schema.json")
        .read_text("utf-8")
    )
    jsonschema.validate(report, schema)
    assert report["kind"] == VERIFIER_KIND
    assert report["summary"]["conformant"] is False
    assert report["summary"]["certifiable"] is False
    assert report["summary"]["exercised"] == len(t.verifier.exercised)
    by_id = {r["id"]: r for r in report["rules"]}
    assert by_id["MID.MOVE.1"]["verdict"] == "fail"
    assert by_id["MID.LIN.2"]["message"] == NOT_JUDGEABLE
    assert by_id["MID.HOME.1"]["message"] == NOT_EXERCISED
    assert len(by_id) == len(load_catalogue().ids())
    assert report["client_findings"]["count"] >= 1


def test_vendor_state_bit_is_only_a_warning():
    """Spec 1.2: a vendor bit is reported as a warning, never as a failure,
    at strict as at lenient."""
    for level in ("strict", "lenient"):
        t = Traffic(level=level)
        t.state(SERVO_ON | VENDOR_BIT)
        assert t.verdict("STATE.RESERVED") is Verdict.WARNING
        (found,) = [f for f in t.found if isinstance(f, Violation)]
        assert found.verdict is Verdict.WARNING and "0x20" in found.actual


def test_servo_bit_that_never_comes_on_fails():
    """servoON's expectation checks the servo bit itself: it must not wait
    for that bit as one of its conditions."""
    t = Traffic()
    t.call("servoON")
    t.state(0)  # the servo may still be coming on
    assert not t.violated()
    t.state(0, gap_s=SERVO_SETTLE_PASSED_S)
    assert not t.violated()  # an alarm bit lagging behind may explain it
    t.state(0)  # still no alarm a second later: none came in between
    assert {"COMMON.SERVO.2", "STATE.SERVO"} <= t.violated()


def test_servo_bit_off_with_an_alarm_is_not_blamed():
    t = Traffic()
    t.call("servoON")
    t.state(0, gap_s=SERVO_SETTLE_PASSED_S)
    t.state(ALARM)  # an alarm turned the servo off
    t.state(ALARM)
    assert not t.violated()
    assert t.verdict("COMMON.SERVO.2") is Verdict.SKIPPED
    cleared = Traffic()
    cleared.call("servoON")
    cleared.state(0, gap_s=SERVO_SETTLE_PASSED_S)
    cleared.call("clearAlarms")  # it may have cleared an alarm not yet read
    cleared.state(0)
    assert not cleared.violated()


def test_a_servo_bit_that_contradicts_the_arms_reply_is_no_evidence_for_motions():
    """Issue 16 item 6: an arm whose servo bit never shows (STATE.SERVO, the
    suite's servo_bit_missing) answered servoON with OK; its motions accepted
    after that are no MID.MOVE.1 or COMMON.SERVO.3 violation on the word of
    that bit. With an alarm read since, the servo may really be off."""
    t = Traffic()
    t.call("servoON")
    t.state(0, gap_s=SERVO_SETTLE_PASSED_S)
    t.state(0)
    t.call("movePTPJointAbs", code=0, args=[JOINTS], gap_s=CLOSE_S)
    assert {"STATE.SERVO", "COMMON.SERVO.2"} <= t.violated()
    assert not {"MID.MOVE.1", "COMMON.SERVO.3"} & t.violated()
    t = Traffic()
    t.call("servoON")
    t.state(ALARM, gap_s=SERVO_SETTLE_PASSED_S)  # an alarm turned it off
    t.call("clearAlarms")
    t.state(0)
    t.call("movePTPJointAbs", code=0, args=[JOINTS], gap_s=CLOSE_S)
    assert {"MID.MOVE.1", "COMMON.SERVO.3"} <= t.violated()


def test_servo_on_superseded_by_servo_off_keeps_the_servo_off():
    """servoON, servoOFF, getState and a motion within a few ms: the servoON
    may not show in the reading yet, but servoOFF came after it."""
    t = Traffic()
    t.call("servoON")
    t.call("servoOFF", gap_s=CLOSE_S)
    t.state(0, gap_s=CLOSE_S)
    t.call("movePTPJointAbs", code=-4, args=[JOINTS], gap_s=CLOSE_S)
    assert t.verdict("MID.MOVE.1") is Verdict.PASS
    t.call("movePTPJointAbs", code=0, args=[JOINTS], gap_s=CLOSE_S)
    assert {"MID.MOVE.1", "COMMON.SERVO.3"} <= t.violated()
    violation = next(f for f in t.found if isinstance(f, Violation))
    assert "servoOFF answered OK" in violation.line()


def test_servo_on_last_or_unanswered_servo_off_is_not_blamed():
    t = Traffic()
    t.call("servoOFF")
    t.call("servoON", gap_s=CLOSE_S)  # the last servo command
    t.state(0, gap_s=CLOSE_S)
    t.call("movePTPJointAbs", code=0, args=[JOINTS], gap_s=CLOSE_S)
    assert not t.violated()
    t = Traffic()
    t.call("servoON")
    t.call("servoOFF", code=None, reply_class="timeout", gap_s=CLOSE_S)
    t.state(0, gap_s=CLOSE_S)
    t.call("movePTPJointAbs", code=0, args=[JOINTS], gap_s=CLOSE_S)
    assert not t.violated()
    t = Traffic()  # STATUS_ERR: the servoON may still raise an alarm unseen
    t.call("servoON")
    t.call("servoOFF", gap_s=CLOSE_S)
    t.state(0, gap_s=CLOSE_S)
    t.call("movePTPJointAbs", code=-2, args=[JOINTS], gap_s=CLOSE_S)
    assert not t.violated()


def _moving_then_paused(t: Traffic) -> None:
    t.state(SERVO_ON)
    t.call("movePTPJointAbs", args=[JOINTS])
    t.state(SERVO_ON | MOVING)
    t.call("pause")


def test_moving_arm_must_read_paused_after_pause():
    t = Traffic()
    _moving_then_paused(t)
    t.state(SERVO_ON | MOVING, gap_s=CLOSE_S)  # the bit may still follow
    assert not t.violated()
    t.state(SERVO_ON | MOVING)
    assert t.violated() == {"MID.FLOW.1"}
    good = Traffic()
    _moving_then_paused(good)
    good.state(SERVO_ON | MOVING | PAUSED)
    assert not good.violated()
    assert good.verdict("MID.FLOW.1") is Verdict.PASS


def test_pause_not_judged_when_something_else_may_explain_the_motion():
    resumed = Traffic()
    _moving_then_paused(resumed)
    resumed.call("resume")
    resumed.state(SERVO_ON | MOVING)
    overlapping = Traffic()  # a motion command overlapping the pause
    overlapping.state(SERVO_ON)
    overlapping.call("movePTPJointAbs", args=[JOINTS])
    overlapping.call("pause", flying=("movePTPJointAbs",))
    overlapping.call("movePTPJointAbs", args=[JOINTS], gap_s=CLOSE_S)
    overlapping.state(SERVO_ON | MOVING)
    stopping = Traffic()  # paused while a stop brought the arm to rest
    stopping.state(SERVO_ON)
    stopping.call("movePTPJointAbs", args=[JOINTS])
    stopping.call("stop")
    stopping.call("pause", gap_s=CLOSE_S)
    stopping.state(SERVO_ON | MOVING)
    for t in (resumed, overlapping, stopping):
        assert "MID.FLOW.1" not in t.violated()
        assert t.verdict("MID.FLOW.1") is Verdict.SKIPPED


def _paused_at_rest(t: Traffic) -> None:
    _moving_then_paused(t)
    t.state(SERVO_ON | MOVING | PAUSED)
    t.call("getFeedbackPosJoint", outs=[[0.1, 0.25]])  # still decelerating
    t.call("getFeedbackPosJoint", outs=[JOINTS])
    t.call("getFeedbackPosJoint", outs=[JOINTS])  # the same: at rest


def test_paused_arm_at_rest_reads_not_moving():
    """The Ruling: a paused arm that has come to rest reads 0 (lenient: 1
    while the halted motion is pending)."""
    t = Traffic()
    _paused_at_rest(t)
    t.state(SERVO_ON | MOVING | PAUSED)
    assert t.violated() == {"STATE.MOVING"}
    assert t.verdict("STATE.MOVING") is Verdict.FAIL
    lenient = Traffic(level="lenient")
    _paused_at_rest(lenient)
    lenient.state(SERVO_ON | MOVING | PAUSED)
    assert lenient.verdict("STATE.MOVING") is Verdict.WARNING
    good = Traffic()
    _paused_at_rest(good)
    good.state(SERVO_ON | PAUSED)
    assert not good.violated()
    assert good.verdict("STATE.MOVING") is Verdict.PASS


def test_paused_arm_not_shown_at_rest_is_not_judged():
    close = Traffic()  # two equal readings, but within the state lag
    _moving_then_paused(close)
    close.call("getFeedbackPosJoint", outs=[JOINTS])
    close.call("getFeedbackPosJoint", outs=[JOINTS], gap_s=CLOSE_S)
    close.state(SERVO_ON | MOVING | PAUSED)
    moving = Traffic()  # the joints still change
    _moving_then_paused(moving)
    moving.call("getFeedbackPosJoint", outs=[[0.1, 0.25]])
    moving.call("getFeedbackPosJoint", outs=[JOINTS])
    moving.state(SERVO_ON | MOVING | PAUSED)
    early = Traffic()  # the reading follows the rest within the state lag
    _paused_at_rest(early)
    early.state(SERVO_ON | MOVING | PAUSED, gap_s=CLOSE_S)
    for t in (close, moving, early):
        assert not t.violated()


# -- MID.GRIP.1 from the gripper axis at rest ----------------------------------------


def _grip(t: Traffic, opening: float, **kw) -> None:
    """The arm read at rest, then the joints with the gripper at ``opening``."""
    t.state(SERVO_ON, **kw)
    t.call("getFeedbackPosJoint", outs=[[*JOINTS, opening]])


def _gripper_after(op: str, args=(), before=GRIP_NARROW_M, after=GRIP_CLOSED_M):
    t = Traffic(info=GRIPPER_INFO)
    _grip(t, before)
    t.call(op, args=args)
    _grip(t, after)
    return t


def test_open_gripper_that_closes_fails():
    """gripper_inverted: openGripper (100 % = fully open) leaves the gripper
    closer than it stood; closeGripper leaves it wider."""
    assert _gripper_after("openGripper").verdict("MID.GRIP.1") is Verdict.FAIL
    moved = _gripper_after("moveGripper", args=[100])
    assert moved.verdict("MID.GRIP.1") is Verdict.FAIL
    closed = _gripper_after("closeGripper", before=GRIP_WIDE_M, after=GRIP_OPEN_M)
    assert closed.verdict("MID.GRIP.1") is Verdict.FAIL
    opened = _gripper_after("openGripper", after=GRIP_OPEN_M)
    assert opened.verdict("MID.GRIP.1") is Verdict.PASS
    blocked = _gripper_after("closeGripper", before=GRIP_OPEN_M, after=GRIP_WIDE_M)
    assert blocked.verdict("MID.GRIP.1") is Verdict.PASS  # an object stopped it
    assert not (opened.violated() | blocked.violated())


def test_ratio_at_least_that_of_a_visible_opening_must_not_close():
    t = Traffic(info=GRIPPER_INFO)
    _grip(t, GRIP_NARROW_M)
    t.call("moveGripper", args=[35])
    _grip(t, GRIP_WIDE_M)  # it opened: 35 % lies at GRIP_WIDE_M or wider
    assert not t.violated()
    t.call("moveGripper", args=[70])
    _grip(t, GRIP_NARROW_M)
    assert t.violated() == {"MID.GRIP.1"}
    lower = Traffic(info=GRIPPER_INFO)  # a smaller ratio may close it
    _grip(lower, GRIP_NARROW_M)
    lower.call("moveGripper", args=[35])
    _grip(lower, GRIP_WIDE_M)
    lower.call("moveGripper", args=[20])
    _grip(lower, GRIP_NARROW_M)
    assert not lower.violated()


def test_gripper_ratios_alone_are_not_compared():
    """Where a ratio's target lies is the maker's, and where the gripper stops
    is not the target (an object stops a closing gripper): a larger ratio that
    ends narrower is judged only when the spec decides the direction."""
    still = Traffic(info=GRIPPER_INFO)  # 35 % moved nothing: its target unknown
    _grip(still, GRIP_WIDE_M)
    still.call("moveGripper", args=[35])
    _grip(still, GRIP_WIDE_M)
    still.call("moveGripper", args=[70])
    _grip(still, GRIP_NARROW_M)
    held = Traffic(info=GRIPPER_INFO)  # closed on an object, then it slipped
    _grip(held, GRIP_OPEN_M)
    held.call("moveGripper", args=[10])
    _grip(held, GRIP_WIDE_M)
    held.call("moveGripper", args=[30])
    _grip(held, GRIP_NARROW_M)
    unseen = Traffic(info=GRIPPER_INFO)  # no reading at rest before the command
    unseen.call("moveGripper", args=[35])
    _grip(unseen, GRIP_WIDE_M)
    unseen.call("moveGripper", args=[70])
    _grip(unseen, GRIP_NARROW_M)
    for t in (still, held, unseen):
        assert not t.violated()


def test_gripper_not_judged_without_rest_or_with_motion_in_between():
    between = Traffic(info=GRIPPER_INFO)  # a motion between reading and command
    _grip(between, GRIP_NARROW_M)
    between.call("movePTPJointAbs", args=[JOINTS])
    between.call("openGripper")
    _grip(between, GRIP_CLOSED_M)
    after = Traffic(info=GRIPPER_INFO)  # a motion between command and reading
    _grip(after, GRIP_NARROW_M)
    after.call("openGripper")
    after.call("movePTPJointAbs", args=[JOINTS])
    _grip(after, GRIP_CLOSED_M)
    moving = Traffic(info=GRIPPER_INFO)  # not read at rest after the command
    _grip(moving, GRIP_NARROW_M)
    moving.call("openGripper")
    moving.state(SERVO_ON | MOVING)
    moving.call("getFeedbackPosJoint", outs=[[*JOINTS, GRIP_CLOSED_M]])
    close = Traffic(info=GRIPPER_INFO)  # at rest read within the state lag
    _grip(close, GRIP_NARROW_M)
    close.call("openGripper")
    _grip(close, GRIP_CLOSED_M, gap_s=CLOSE_S)
    resumed = Traffic(info=GRIPPER_INFO)  # resume may run a halted motion
    _grip(resumed, GRIP_NARROW_M)
    resumed.call("openGripper")
    resumed.call("resume")
    _grip(resumed, GRIP_CLOSED_M)
    cases = [between, after, moving, close, resumed]
    for bits in (ALARM, PAUSED):  # the reading at rest shows an alarm or pause
        flagged = Traffic(info=GRIPPER_INFO)
        _grip(flagged, GRIP_NARROW_M)
        flagged.call("openGripper")
        flagged.state(SERVO_ON | bits)
        flagged.call("getFeedbackPosJoint", outs=[[*JOINTS, GRIP_CLOSED_M]])
        cases.append(flagged)
    for t in cases:
        assert "MID.GRIP.1" not in t.violated()
        assert t.verdict("MID.GRIP.1") is Verdict.SKIPPED


# -- MID.FRAME.1: Cartesian feedback across setBaseOffset ----------------------------


def _cartesian(t: Traffic, pose, **kw) -> None:
    t.call(
        "getFeedbackPosCartesian",
        outs=[{"carPos": pose, "elbow": 0.0, "structFlag": 0}],
        **kw,
    )


def _offset_changed(
    after_pose, known=IDENTITY_HG, before=(), between=(), traffic=None, **kw
) -> Traffic:
    """At rest: the offset read, a Cartesian reading, ``before`` (op names),
    setBaseOffset(SHIFT_HG), ``between`` and another Cartesian reading (in
    ``traffic``, else a new Traffic)."""
    t = traffic or Traffic()
    if known is not None:
        t.call("getBaseOffset", outs=[known])
    t.state(SERVO_ON)
    _cartesian(t, POSE_HG)
    for ops in (before, ("setBaseOffset",), between):
        for op in ops:
            args = [JOINTS] if op.startswith("move") else [IDENTITY_HG]
            t.call(op, args=[SHIFT_HG] if op == "setBaseOffset" else args)
    _cartesian(t, after_pose, **kw)
    return t


def test_base_offset_ignored_by_the_feedback_fails():
    ignored = _offset_changed(POSE_HG)
    assert ignored.violated() == {"MID.FRAME.1"}
    applied = _offset_changed(SHIFTED_POSE_HG)
    assert not applied.violated()
    assert applied.verdict("MID.FRAME.1") is Verdict.PASS
    zero = _offset_changed(POSE_HG, known=ZERO_HG)  # read as "no offset"
    assert "MID.FRAME.1" in zero.violated()
    inverted = _offset_changed(  # composed the other way: offset · T_robot
        [[-1.0, 0.0, 0.0, 0.52 + OFFSET_SHIFT_M], POSE_HG[1], POSE_HG[2]]
    )
    assert inverted.violated() == {"MID.FRAME.1"}


def test_base_offset_feedback_allows_every_axis_s_noise():
    """With feedback noise, the reading after the set may differ from the
    prediction by each axis's noise (frame_tolerance_m): a seven-axis arm's
    reading 1.5e-4 off at 7e-5 rad of noise passes; past the bound fails;
    with no ManipInfo the bound is unknown and nothing is judged."""
    noise = 7e-5
    seven = {**INFO, "axisNum": 7}
    bound = frame_tolerance_m(noise, 7)

    def reading(off: float):
        pose = [list(row) for row in SHIFTED_POSE_HG]
        pose[1][3] += off  # the position (a rotation entry would not be one)
        return pose

    near = _offset_changed(
        reading(1.5e-4), traffic=Traffic(seven, feedback_noise=noise)
    )
    assert near.verdict("MID.FRAME.1") is Verdict.PASS
    far = _offset_changed(
        reading(bound * 1.1), traffic=Traffic(seven, feedback_noise=noise)
    )
    assert far.violated() == {"MID.FRAME.1"}
    unknown = _offset_changed(
        reading(bound * 1.1), traffic=Traffic(None, feedback_noise=noise)
    )
    assert "MID.FRAME.1" not in unknown.violated()  # as far fails with axes known


def test_base_offset_feedback_not_judged_when_unsure():
    cases = [
        _offset_changed(POSE_HG, known=None),  # the old offset never shown
        _offset_changed(POSE_HG, between=["movePTPJointAbs"]),
        _offset_changed(POSE_HG, between=["setControlPointOffset"]),
        _offset_changed(POSE_HG, before=["setControlPointOffset"]),
        _offset_changed(POSE_HG, before=["movePTPJointAbs"]),
        _offset_changed(POSE_HG, between=["servoON"]),
    ]
    moving = Traffic()  # not at rest
    moving.call("getBaseOffset", outs=[IDENTITY_HG])
    moving.state(SERVO_ON | MOVING)
    _cartesian(moving, POSE_HG)
    moving.call("setBaseOffset", args=[SHIFT_HG])
    _cartesian(moving, POSE_HG)
    close = Traffic()  # read at rest within the state lag of a motion command
    close.call("getBaseOffset", outs=[IDENTITY_HG])
    close.call("movePTPJointAbs", args=[JOINTS])
    close.state(SERVO_ON, gap_s=CLOSE_S)
    _cartesian(close, POSE_HG, gap_s=CLOSE_S)
    close.call("setBaseOffset", args=[SHIFT_HG], gap_s=CLOSE_S)
    _cartesian(close, POSE_HG, gap_s=CLOSE_S)
    refused = Traffic()  # a refused set changes nothing (RET.2)
    refused.call("getBaseOffset", outs=[IDENTITY_HG])
    refused.state(SERVO_ON)
    _cartesian(refused, POSE_HG)
    refused.call("setBaseOffset", code=-2, args=[SHIFT_HG])
    _cartesian(refused, POSE_HG)
    # The offset read overlapped a set and shows the old value; the set won, and
    # the feedback follows it (then the identity again) as it should.
    overlapped = Traffic()
    overlapped.call("setBaseOffset", args=[SHIFT_HG])
    overlapped.call("getBaseOffset", outs=[IDENTITY_HG], gap_s=CLOSE_S / 4)
    overlapped.state(SERVO_ON)
    _cartesian(overlapped, SHIFTED_POSE_HG)
    overlapped.call("setBaseOffset", args=[IDENTITY_HG])
    _cartesian(overlapped, POSE_HG)
    cases += [moving, close, refused, overlapped]
    for t in cases:
        assert "MID.FRAME.1" not in t.violated()


@pytest.mark.parametrize("rule_id", JUDGED_RULES)
def test_judged_rules_are_spec_ids(rule_id):
    assert rule_id in load_catalogue()


def test_joints_running_on_to_the_target_while_the_moving_bit_reads_zero():
    """The moving bit never set: a getState reads rest while the joints still
    move toward the accepted target. That is STATE.MOVING's breach, told once
    per motion; COMMON.FB.2 (still feedback at rest) is not accused."""
    t = Traffic()
    t.state(SERVO_ON)
    t.call("movePTPJointAbs", args=[[0.5, 0.6]])
    t.state(SERVO_ON)  # a second later: rest, says the bit
    t.call("getFeedbackPosJoint", outs=[[0.2, 0.3]])
    t.call("getFeedbackPosJoint", outs=[[0.3, 0.4]])
    t.call("getFeedbackPosJoint", outs=[[0.4, 0.5]])
    assert [f.rule_id for f in t.found if isinstance(f, Violation)] == ["STATE.MOVING"]
    assert "COMMON.FB.2" not in {v.rule_id for v in t.verifier.violations()}
    # Drift away from the target proves no motion: FB.2's own breach, set
    # aside only if other evidence shows the moving bit broken.
    t2 = Traffic()
    t2.state(SERVO_ON)
    t2.call("movePTPJointAbs", args=[[0.5, 0.6]])
    t2.state(SERVO_ON)
    t2.call("getFeedbackPosJoint", outs=[[0.5, 0.6]])
    t2.call("getFeedbackPosJoint", outs=[[0.4, 0.6]])
    assert {v.rule_id for v in t2.verifier.violations()} == {"COMMON.FB.2"}


def test_a_violation_resting_on_a_rule_shown_broken_is_set_aside():
    """stop ignored: after an OK stop the pause bit still reads 1. Either the
    stop failed (MID.FLOW.3) or the bit lies (STATE.PAUSE); once the stopped
    arm is also seen moving with nothing to start a motion (MID.FLOW.3 alone), the
    bit's accusation rests on a stop shown broken and is set aside."""
    t = Traffic()
    t.state(SERVO_ON | PAUSED)
    t.call("stop")
    t.state(SERVO_ON | PAUSED)  # a second later
    both = {v.rule_id for v in t.verifier.violations()}
    assert {"MID.FLOW.3", "STATE.PAUSE"} <= both  # the traffic cannot tell
    # moving, with nothing to start a motion since the arm read at rest
    t.state(SERVO_ON | PAUSED | MOVING, gap_s=SERVO_SETTLE_PASSED_S)
    counted = {v.rule_id for v in t.verifier.violations()}
    assert "MID.FLOW.3" in counted and "STATE.PAUSE" not in counted
    entry = {e["id"]: e for e in t.verifier.rule_entries(["STATE.PAUSE", "MID.FLOW.3"])}
    assert "set aside" in entry["STATE.PAUSE"]["message"]
    assert "MID.FLOW.3" in entry["STATE.PAUSE"]["message"]


def test_a_motion_resumed_after_a_stop_shows_a_command_the_stop_kept():
    t = Traffic()
    t.state(SERVO_ON)
    t.call("movePTPJointAbs", args=[[0.5, 0.6]])
    t.call("pause", gap_s=CLOSE_S)
    t.call("stop")
    t.state(SERVO_ON)  # the stopped arm at rest
    t.call("resume")
    t.state(SERVO_ON | MOVING)
    flow = [v for v in t.verifier.violations() if v.rule_id == "MID.FLOW.3"]
    assert flow and flow[0].rests_on == ("STATE.MOVING",)
    # A motion command after the stop explains the motion.
    t2 = Traffic()
    t2.state(SERVO_ON)
    t2.call("stop")
    t2.state(SERVO_ON)
    t2.call("movePTPJointAbs", args=[[0.5, 0.6]])
    t2.call("resume")
    t2.state(SERVO_ON | MOVING)
    assert "MID.FLOW.3" not in {v.rule_id for v in t2.verifier.violations()}
