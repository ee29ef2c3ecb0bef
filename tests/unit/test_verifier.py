"""The traffic judge on synthetic calls: each rule it judges, the state model's
caution (lag, overlapping calls), client findings, the offline order, and the
verifier report against the report schema."""

from __future__ import annotations

import json
from importlib import resources

import jsonschema
import pytest

from conformance.report.json_report import VERIFIER_KIND
from conformance.rules import load_catalogue
from conformance.verdicts import Verdict
from conformance.verifier import (
    JUDGED_RULES,
    NOT_EXERCISED,
    NOT_JUDGEABLE,
    ClientFinding,
    Verifier,
    Violation,
    ordered_calls,
    verifier_report,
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
STEP_S = 1.0  # far apart: no state lag or overlap unless a test asks for it
LIMITS = [{"upper": 1.0, "lower": -1.0}, {"upper": 2.0, "lower": -2.0}]


class Traffic:
    """Builds calls one after another, ``STEP_S`` apart, and feeds them."""

    def __init__(self, **kwargs) -> None:
        self.verifier = Verifier(INFO, **kwargs)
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


@pytest.mark.parametrize("rule_id", JUDGED_RULES)
def test_judged_rules_are_spec_ids(rule_id):
    assert rule_id in load_catalogue()
