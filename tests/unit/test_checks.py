"""The shared checkers: what a case's checks make of each reply."""

from __future__ import annotations

import pytest

from conformance.link.records import CallRecord
from conformance.spec.verdicts import Verdict
from conformance.spec.vocabulary import (
    NOT_IMPLEMENTED,
    OK,
    VALUE_ERR,
    ReplyClass,
    code_name,
)
from conformance.suite.checks import CaseError, CheckFailed, Judge, NotApplicable


class FakeReply:
    def __init__(self, code, reply_class=None, op="setSoftLimitJoint", exc=None):
        self.code = code
        self.comment = ""
        self.outs = ()
        self.exception = exc
        self.reply_class = reply_class or (
            ReplyClass.OK if code == 0 else ReplyClass.DEFINED
        )
        self.is_exception = code is None
        self.record = CallRecord(
            seq=1,
            interface="common",
            op=op,
            args=[],
            code=code,
            comment="",
            outs=[],
            reply_class=self.reply_class,
            exception=exc,
            t_start=0.0,
            t_end=0.0,
            wall_start=0.0,
            case_id="c",
        )


def judge(level="strict", optional=()):
    return Judge(
        rule_ids=("R.1", "R.2"), level=level, optional_operations=frozenset(optional)
    )


def test_expected_code_passes_the_rule():
    j = judge()
    j.expect_code("R.1", FakeReply(VALUE_ERR), VALUE_ERR)
    assert j.outcomes["R.1"].verdict == Verdict.PASS


def test_wrong_code_stops_with_expected_and_actual():
    j = judge()
    with pytest.raises(CheckFailed) as info:
        j.expect_code("R.1", FakeReply(OK), VALUE_ERR, "setSoftLimitJoint(lower>upper)")
    text = info.value.message
    assert "expected: VALUE_ERR (-3)" in text and "actual:   OK (0)" in text


def test_no_implement_exception_always_fails():
    j = judge(optional=("setSoftLimitJoint",))
    reply = FakeReply(None, ReplyClass.NO_IMPLEMENT, exc="NO_IMPLEMENT")
    with pytest.raises(CheckFailed):
        j.expect_code("R.1", reply, OK)


def test_not_implemented_code_is_not_applicable_only_when_optional():
    with pytest.raises(NotApplicable):
        judge(optional=("setSoftLimitJoint",)).expect_code(
            "R.1", FakeReply(NOT_IMPLEMENTED), OK
        )
    with pytest.raises(CheckFailed) as info:
        judge().expect_code("R.1", FakeReply(NOT_IMPLEMENTED), OK)
    assert "required by this profile" in info.value.message


def test_broken_link_is_an_error_not_a_failure():
    reply = FakeReply(None, ReplyClass.TIMEOUT, exc="TIMEOUT")
    with pytest.raises(CaseError) as info:
        judge().expect_code("R.1", reply, OK)
    assert info.value.verdict == Verdict.ERROR


def test_lenient_alternative_warns_at_lenient_and_fails_at_strict():
    lenient = judge(level="lenient")
    lenient.lenient("R.1", False, True, "x", "A", "B", "alt")
    assert lenient.outcomes["R.1"].verdict == Verdict.WARNING
    with pytest.raises(CheckFailed) as info:
        judge().lenient("R.1", False, True, "x", "A", "B", "alt")
    assert "--level lenient" in info.value.message
    with pytest.raises(CheckFailed):
        judge(level="lenient").lenient("R.1", False, False, "x", "A", "B", "alt")


def test_a_case_may_only_judge_the_rules_it_names():
    with pytest.raises(ValueError):
        judge().check("OTHER.1", True, "x", "y", "z")


def test_code_names():
    assert code_name(-5) == "FULL_MOTION_QUEUE_ERR (-5)"
    assert code_name(-7) == "reserved code -7"
    assert code_name(-10001) == "vendor code -10001"
    assert code_name(3) == "undefined code 3"


def test_once_reads_a_value_the_first_time_and_keeps_it():
    judge = Judge(rule_ids=("MID.LIMIT.1",))
    readings = iter([0.1, 0.2])
    assert judge.once("tool", lambda: next(readings)) == 0.1
    assert judge.once("tool", lambda: next(readings)) == 0.1  # no second read
