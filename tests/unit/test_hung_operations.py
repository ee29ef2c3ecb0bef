"""An operation that hangs or lies is met once (issue 16, item 3).

Stand-in objects (no ORB side) raise omniORB's own TIMEOUT or answer
malformed replies, so that the client's bookkeeping, the known-state keeper's
tolerance and the run's reading of ManipInfo are checked in milliseconds.
"""

from __future__ import annotations

from types import SimpleNamespace

import jara_idl
import omniORB
import pytest
from omniORB import CORBA

from conformance.link.client import (
    CALLS_PAST_DEADLINE,
    NOT_CALLED_PREFIX,
    ArmClient,
)
from conformance.link.records import Recorder
from conformance.spec.tolerances import Timing
from conformance.spec.vocabulary import NONCONFORMING_REPLIES, ReplyClass
from conformance.suite.arm_state import ArmState, ArmStateError
from conformance.suite.axes_guess import AxesGuess, guess_axes
from conformance.suite.opening import guess_manip_info, read_manip_info
from conformance.suite.preconditions import AXES as PRE_AXES
from conformance.suite.preconditions import NO_ALARM, Blocker

JARA_ARM, _ = jara_idl.load()
DEADLINE_S = 3.0
AXES = 6


def _ok():
    return JARA_ARM.RETURN_ID(JARA_ARM.OK, "")


def _timeout() -> CORBA.TIMEOUT:
    return CORBA.TIMEOUT(omniORB.TIMEOUT_CallTimedOutOnClient, CORBA.COMPLETED_MAYBE)


class _Counting:
    """Counts the calls that reached it, by operation."""

    def __init__(self) -> None:
        self.calls: dict[str, int] = {}

    def _seen(self, op: str) -> None:
        self.calls[op] = self.calls.get(op, 0) + 1


class _HangingCommon(_Counting):
    """getActiveAlarm never answers in time; the rest answers at once."""

    def getActiveAlarm(self):
        self._seen("getActiveAlarm")
        raise _timeout()

    def getState(self):
        self._seen("getState")
        return _ok(), 0x01

    def clearAlarms(self):
        self._seen("clearAlarms")
        return _ok()

    def servoON(self):
        self._seen("servoON")
        return _ok()

    def setSoftLimitJoint(self, limits):
        self._seen("setSoftLimitJoint")
        return _ok()

    def getSoftLimitJoint(self):
        self._seen("getSoftLimitJoint")
        return _ok(), [JARA_ARM.LimitValue(upper=1.0, lower=-1.0)] * AXES

    def getFeedbackPosJoint(self):
        self._seen("getFeedbackPosJoint")
        return _ok(), [0.0] * AXES

    def getManipInfo(self):
        self._seen("getManipInfo")
        return _ok()  # the RETURN_ID without its ManipInfo


class _OnceSlowCommon(_Counting):
    """getState outlives one deadline, then answers again."""

    def getState(self):
        self._seen("getState")
        if self.calls["getState"] == 1:
            raise _timeout()
        return _ok(), 0


class _HomeHangsMiddle(_Counting):
    """getHome never answers; every other getter of the baseline says
    NOT_IMPLEMENTED."""

    def getHome(self):
        self._seen("getHome")
        raise _timeout()

    def __getattr__(self, op: str):
        if not op.startswith("get"):
            raise AttributeError(op)

        def refuse():
            self._seen(op)
            return (JARA_ARM.RETURN_ID(JARA_ARM.NOT_IMPLEMENTED, ""), None)

        return refuse


def _client(obj, interface: str = "common", recorder: Recorder | None = None):
    return ArmClient(obj, interface, recorder or Recorder(), DEADLINE_S)


def test_an_operation_that_hung_twice_is_not_called_again() -> None:
    recorder = Recorder()
    arm = _HangingCommon()
    client = _client(arm, recorder=recorder)
    first = [client.getActiveAlarm() for _ in range(CALLS_PAST_DEADLINE)]
    assert all(r.reply_class is ReplyClass.TIMEOUT for r in first)
    assert all(r.exception.startswith("CORBA.TIMEOUT(") for r in first)
    assert client.hung("getActiveAlarm") is not None
    later = [client.getActiveAlarm() for _ in range(5)]
    # Made only as often as allowed: the later calls never reached the arm.
    assert arm.calls["getActiveAlarm"] == CALLS_PAST_DEADLINE
    for reply in later:
        assert reply.reply_class is ReplyClass.TIMEOUT and reply.code is None
        assert reply.exception.startswith(NOT_CALLED_PREFIX)
        assert "getActiveAlarm never answered" in reply.exception
        assert "earlier in the run" in reply.exception
        assert reply.record.duration_s == 0.0
    # Recorded like any call, so that the trace shows them.
    assert [r.op for r in recorder.records] == ["getActiveAlarm"] * (
        CALLS_PAST_DEADLINE + 5
    )
    assert recorder.records[-1].exception == later[-1].exception
    # Other operations are made as usual.
    assert client.getState().ok and arm.calls["getState"] == 1
    assert client.hung("getState") is None


def test_a_synthetic_reply_is_no_second_ret1_failure() -> None:
    """RET.1 judges the replies themselves: a call not made is a TIMEOUT,
    like the original, never a reply of a non-conforming kind."""
    client = _client(_HangingCommon())
    replies = [client.getActiveAlarm() for _ in range(CALLS_PAST_DEADLINE + 2)]
    assert not {r.reply_class for r in replies} & NONCONFORMING_REPLIES


def test_one_late_reply_is_forgiven() -> None:
    arm = _OnceSlowCommon()
    client = _client(arm)
    assert client.getState().reply_class is ReplyClass.TIMEOUT
    assert client.getState().ok
    assert client.getState().ok
    assert arm.calls["getState"] == 3 and client.hung("getState") is None


def _arm_state(common, middle=None) -> ArmState:
    return ArmState(
        JARA_ARM,
        _client(common),
        _client(middle, "middle") if middle is not None else None,
        AXES,
        Timing(cmd_cycle_s=0.01),
        speed_ratio_percent=10,
    )


def test_a_hanging_optional_getter_leaves_its_setting_unread() -> None:
    middle = _HomeHangsMiddle()
    state = _arm_state(_HangingCommon(), middle)
    base = state.read_baseline()
    assert base.home is None and len(base.start_joint) == AXES
    assert middle.calls["getHome"] == 1


def test_the_reset_does_without_a_hanging_alarm_getter() -> None:
    common = _HangingCommon()
    state = _arm_state(common)
    state.read_baseline()
    for _ in range(4):
        state.reset()  # the state bits show no alarm: the reset goes on
        state.state()  # a case's call: the next reset has work to do
    assert common.calls["getActiveAlarm"] == CALLS_PAST_DEADLINE
    assert common.calls["servoON"] == 4


def test_a_reset_with_no_call_since_the_last_one_sends_nothing() -> None:
    """A teardown's reset and the next case's setup, with nothing between:
    the second finds the preconditions the first established; one call
    since, or a precondition the first did not establish, and it resets."""
    common = _HangingCommon()
    state = _arm_state(common)
    state.read_baseline()
    state.reset()
    sent = sum(common.calls.values())
    state.reset()
    assert sum(common.calls.values()) == sent
    state.state()
    state.reset()
    assert common.calls["servoON"] == 2
    state.reset(frozenset({PRE_AXES}))  # a subset: still established
    assert common.calls["servoON"] == 2


def test_a_malformed_manip_info_is_not_used() -> None:
    client = _client(_HangingCommon())
    info, why = read_manip_info(client.getManipInfo())
    assert info is None
    assert why.startswith("getManipInfo answered CORBA exception INVALID")


@pytest.mark.parametrize(
    ("feedback", "limits", "box", "expected"),
    [
        (6, 6, None, AxesGuess(6, False, "")),
        (7, 6, None, AxesGuess(6, True, "")),
        (6, 6, 6, AxesGuess(6, False, "")),
        (7, 3, 6, AxesGuess(6, True, "")),
        (6, 4, None, None),
        (0, 0, None, None),
        (9, 6, 6, None),
    ],
)
def test_the_axes_from_the_profile_or_the_feedback(
    feedback: int, limits: int, box: int | None, expected: AxesGuess | None
) -> None:
    guess = guess_axes(feedback, limits, box)
    if expected is None:
        assert isinstance(guess, str) and str(feedback) in guess
    else:
        assert isinstance(guess, AxesGuess)
        assert (guess.axis_num, guess.is_gripper) == (
            expected.axis_num,
            expected.is_gripper,
        )


def test_without_an_axis_count_the_cases_that_need_the_arm_are_blocked() -> None:
    state = _arm_state(_HangingCommon())
    state.axis_num = 0  # getManipInfo unreadable, nothing else told the count
    state.axes_blocker = Blocker(PRE_AXES, "getManipInfo", "NG (-1)")
    state.read_baseline()
    with pytest.raises(ArmStateError, match="unknown: getManipInfo answered NG") as e:
        state.reset()
    assert e.value.blocker == state.axes_blocker
    # The settings are still put back; what needs the axes is said once.
    assert state.finish() == [state.axes_blocker]
    # A case that needs no axes is not blocked.
    state.reset(frozenset({NO_ALARM}))


@pytest.mark.parametrize(
    ("feedback", "expected_axes", "blocked"),
    [([0.0] * (AXES + 1), AXES, ""), ([0.0] * 2, 0, "getManipInfo")],
)
def test_the_run_takes_the_axes_from_the_feedback_or_blocks(
    feedback: list[float], expected_axes: int, blocked: str, capsys
) -> None:
    state = _arm_state(_HangingCommon())
    state.axis_num = 0
    base = state.read_baseline()
    base.start_joint = feedback
    run = SimpleNamespace(
        profile=SimpleNamespace(envelope=SimpleNamespace(joint_box=None)),
        arm=state,
        manip_info=None,
    )
    guess_manip_info(run, base, "getManipInfo answered NG (-1)")
    assert state.axis_num == expected_axes
    blocker = state.axes_blocker
    assert (blocker.operation if blocker else "") == blocked
    warning = capsys.readouterr().err
    assert "getManipInfo answered NG (-1)" in warning and "ms command cycle" in warning
    if blocked:
        with pytest.raises(ArmStateError, match="unknown: getManipInfo answered NG"):
            state.reset()
    else:
        assert state.axes_guess.is_gripper
        state.reset()


def test_a_hanging_alarm_getter_leaves_the_alarm_to_the_state_bit() -> None:
    """Provoking or awaiting an alarm reads getActiveAlarm; one that hangs is
    no reason to call the attempt impossible (the stateful case then took a
    raised alarm for none and accused STATE.MOVING)."""
    state = _arm_state(_HangingCommon())
    assert [state._active_alarms() for _ in range(3)] == [[], [], []]
