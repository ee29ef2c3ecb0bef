"""The known-state reset by precondition: what it establishes, what it
carries on past, and how a blocked case's verdicts and causes read
(conformance/suite/preconditions.py, arm_state.py, case_verdicts.py,
results.py)."""

from __future__ import annotations

import time

import jara_idl
import pytest
from omniORB import CORBA

from conformance.link.client import ArmClient
from conformance.link.records import Recorder
from conformance.spec.rules import load_catalogue
from conformance.spec.tolerances import STATE_LAG_CYCLES, Timing
from conformance.spec.verdicts import Verdict
from conformance.spec.vocabulary import ALL_OPERATIONS
from conformance.suite.arm_state import ArmState, ArmStateError
from conformance.suite.case_verdicts import SetupBroken, from_exception
from conformance.suite.checks import Blocked, CheckFailed, Judge
from conformance.suite.plugin import about_operations
from conformance.suite.preconditions import (
    ALL,
    AT_REST,
    JOINT_MOTION,
    NO_ALARM,
    PRECONDITIONS,
    SERVO_ON,
    SETTINGS,
    SETTINGS_ONLY,
    SPEED_CARTESIAN,
    START_POSE,
    Blocker,
    UnknownPrecondition,
    needs_of,
)
from conformance.suite.results import CaseVerdict, RuleResult, causes_of

JARA_ARM, _ = jara_idl.load()
AXES = 3
DEADLINE_S = 3.0


def _ok():
    return JARA_ARM.RETURN_ID(JARA_ARM.OK, "")


class _Arm:
    """A Common and Middle arm at rest that answers OK, except where told:
    ``answers`` maps an operation to its RETURN_ID id, or to an exception to
    raise."""

    def __init__(self, **answers) -> None:
        self.answers = answers
        self.calls: list[str] = []
        self.alarm = False

    def _reply(self, op: str):
        self.calls.append(op)
        answer = self.answers.get(op, JARA_ARM.OK)
        if isinstance(answer, Exception):
            raise answer
        return JARA_ARM.RETURN_ID(answer, "")

    def getState(self):
        return self._reply("getState"), 0x01 | (0x04 if self.alarm else 0)

    def getActiveAlarm(self):
        return self._reply("getActiveAlarm"), []

    def getSoftLimitJoint(self):
        limits = [JARA_ARM.LimitValue(upper=1.0, lower=-1.0)] * AXES
        return self._reply("getSoftLimitJoint"), limits

    def getFeedbackPosJoint(self):
        return self._reply("getFeedbackPosJoint"), [0.0] * AXES

    def __getattr__(self, op: str):
        if op.startswith("_"):
            raise AttributeError(op)
        if op.startswith("get"):
            # Every other getter of the baseline: not implemented.
            def getter():
                self.calls.append(op)
                if isinstance(self.answers.get(op), Exception):
                    raise self.answers[op]
                return JARA_ARM.RETURN_ID(JARA_ARM.NOT_IMPLEMENTED, ""), None

            return getter
        return lambda *args: self._reply(op)


def _state(arm: _Arm, middle: bool = True) -> ArmState:
    recorder = Recorder()
    state = ArmState(
        JARA_ARM,
        ArmClient(arm, "common", recorder, DEADLINE_S),
        ArmClient(arm, "middle", recorder, DEADLINE_S) if middle else None,
        AXES,
        Timing(cmd_cycle_s=0.01),
        speed_ratio_percent=10,
    )
    state.read_baseline()
    return state


def test_a_broken_setter_blocks_only_the_cases_that_need_it() -> None:
    arm = _Arm(setSpeedCartesian=CORBA.BAD_PARAM(0, CORBA.COMPLETED_NO))
    state = _state(arm)
    state.reset(JOINT_MOTION)  # needs no Cartesian speed: goes on
    with pytest.raises(ArmStateError) as caught:
        state.reset(ALL)
    blocker = caught.value.blocker
    assert blocker is not None
    assert (blocker.precondition, blocker.operation) == (
        SPEED_CARTESIAN,
        "setSpeedCartesian",
    )
    assert blocker.cause.startswith(
        "setSpeedCartesian raised CORBA exception BAD_PARAM"
    )
    assert str(caught.value).startswith(
        "blocked: the Cartesian speed ratio could not be set: setSpeedCartesian raised"
    )
    # The reset carried on past it: the start pose was still established.
    assert set(state.unmet) == {SPEED_CARTESIAN}


def test_what_rests_on_an_unmet_precondition_is_blocked_by_the_same_cause() -> None:
    arm = _Arm(servoON=JARA_ARM.NG)
    state = _state(arm)
    with pytest.raises(ArmStateError) as caught:
        state.reset(ALL)
    assert caught.value.blocker.precondition == SERVO_ON
    assert state.unmet[START_POSE] == state.unmet[SERVO_ON]
    # Nothing was moved: the start pose rests on the servo.
    assert "movePTPJointAbs" not in arm.calls
    # A case that needs only the settings runs.
    state.reset(SETTINGS_ONLY)


def test_the_reset_establishes_only_what_the_case_needs() -> None:
    arm = _Arm()
    state = _state(arm)
    arm.calls.clear()
    state.reset(frozenset({AT_REST}))
    assert "servoON" not in arm.calls and "setSpeedJoint" not in arm.calls
    assert "stop" in arm.calls
    arm.calls.clear()
    state.reset(frozenset())
    assert arm.calls == []


def test_an_alarm_that_stays_blocks_the_servo_and_the_settings() -> None:
    arm = _Arm()
    state = _state(arm)
    arm.alarm = True
    with pytest.raises(ArmStateError) as caught:
        state.reset(ALL)
    assert caught.value.blocker.precondition == NO_ALARM
    assert "yet alarms persist (state bit 0x04 set)" in caught.value.blocker.cause
    assert state.unmet[SERVO_ON] == state.unmet[SETTINGS] == state.unmet[NO_ALARM]
    assert "servoON" not in arm.calls[-10:]


class _LaggingAlarmBit(_Arm):
    """An arm whose alarm bit clears ``lag_s`` after clearAlarms answers (its
    list at once), as the spec's state lag allows."""

    def __init__(self, lag_s: float) -> None:
        super().__init__()
        self.alarm = True
        self.lag_s = lag_s
        self.cleared_at: float | None = None

    def clearAlarms(self):
        self.cleared_at = time.monotonic()
        return self._reply("clearAlarms")

    def getState(self):
        if self.cleared_at is not None and time.monotonic() >= self.cleared_at + (
            self.lag_s
        ):
            self.alarm = False
        return super().getState()


def test_an_alarm_bit_that_lags_the_clear_is_waited_for() -> None:
    """Issue 19's drawn arm 174 (bits 4 cycles of 8 ms late) showed bit 0x04
    10 ms after an OK clearAlarms had emptied its list: the reset reported
    the alarm as persisting, and blocked ten rules."""
    timing = Timing(cmd_cycle_s=0.01)
    lag_s = (STATE_LAG_CYCLES - 1) * timing.cmd_cycle_s
    arm = _LaggingAlarmBit(lag_s)
    state = _state(arm)
    state.reset(ALL)
    assert not arm.alarm and "servoON" in arm.calls
    # An alarm that outlasts the state lag still blocks.
    stuck = _LaggingAlarmBit(10 * timing.state_lag_s)
    with pytest.raises(ArmStateError, match="yet alarms persist"):
        _state(stuck).reset(ALL)


class _LaggingPauseBit(_Arm):
    """A paused arm whose bit 0x10 clears ``lag_s`` after stop answers."""

    def __init__(self, lag_s: float) -> None:
        super().__init__()
        self.lag_s = lag_s
        self.stopped_at: float | None = None

    def stop(self):
        self.stopped_at = time.monotonic()
        return self._reply("stop")

    def getState(self):
        paused = self.stopped_at is None or (
            time.monotonic() < self.stopped_at + self.lag_s
        )
        return self._reply("getState"), 0x01 | (0x10 if paused else 0)


def test_a_pause_bit_that_lags_the_stop_is_waited_for() -> None:
    """Issue 19's drawn arm 46 (bits 2 cycles of 9 ms late) still read paused
    just after an OK stop: the reset said the arm stayed paused, and blocked
    STATE.PAUSE."""
    timing = Timing(cmd_cycle_s=0.01)
    arm = _LaggingPauseBit((STATE_LAG_CYCLES - 1) * timing.cmd_cycle_s)
    state = _state(arm)
    state.moving_bit_seen = True  # the rest is then confirmed at once
    state.reset(ALL)
    assert "resume" not in arm.calls


def test_unreadable_start_readings_block_the_motion_cases_not_the_others() -> None:
    arm = _Arm(getFeedbackPosJoint=JARA_ARM.NG, getSoftLimitJoint=JARA_ARM.NG)
    state = _state(arm)  # no abort: the run goes on
    assert state.start_blocker is not None and state.limits_blocker is not None
    with pytest.raises(ArmStateError, match="getSoftLimitJoint answered NG"):
        state.reset(JOINT_MOTION)
    state.reset(frozenset({AT_REST, NO_ALARM, SERVO_ON}))
    # Said once at the end: what could not be put back (the start pose rests
    # on the limits: one cause).
    assert [b.operation for b in state.finish()] == ["getSoftLimitJoint"]
    only_feedback = _state(_Arm(getFeedbackPosJoint=JARA_ARM.NG))
    with pytest.raises(ArmStateError, match="getFeedbackPosJoint answered NG"):
        only_feedback.reset(JOINT_MOTION)
    assert [b.precondition for b in only_feedback.finish()] == [START_POSE]


def test_a_needs_marker_with_a_typo_is_refused() -> None:
    assert needs_of(["servo_on"]) == {SERVO_ON}
    with pytest.raises(UnknownPrecondition, match="servo_onn"):
        needs_of(["servo_onn"])


class _Info:
    def __init__(self, exc: BaseException) -> None:
        self.value = exc

    def errisinstance(self, kind) -> bool:
        return isinstance(self.value, kind)


def test_a_blocked_case_is_error_with_its_blocker_a_failure_found_stands() -> None:
    blocker = Blocker(SERVO_ON, "servoON", "NG (-1)")
    verdicts = from_exception(
        ("A", "B", "C"),
        {"A": (Verdict.FAIL, "found"), "B": (Verdict.PASS, "so far")},
        _Info(ArmStateError(blocker.message, blocker)),
        "call",
    )
    assert verdicts.outcomes["A"] == (Verdict.FAIL, "found")
    assert verdicts.outcomes["B"][0] is verdicts.outcomes["C"][0] is Verdict.ERROR
    assert set(verdicts.blocked_by) == {"B", "C"}
    setup = from_exception(
        ("A",), {}, _Info(SetupBroken(blocker.message, blocker)), "setup"
    )
    assert setup.outcomes["A"] == (
        Verdict.ERROR,
        "blocked: the servo could not be switched on: servoON answered NG (-1)",
    )


def _rule(rule_id: str, blocker: Blocker | None, verdict=Verdict.ERROR) -> RuleResult:
    case = CaseVerdict(f"case-{rule_id}", verdict, "m", 0.0, [], blocked_by=blocker)
    return RuleResult(rule_id, verdict, [case])


def test_errors_are_grouped_by_cause_the_largest_first() -> None:
    state = Blocker(AT_REST, "getState", "CORBA exception UNKNOWN")
    also_state = Blocker(NO_ALARM, "getState", "CORBA exception UNKNOWN")
    speed = Blocker(SPEED_CARTESIAN, "setSpeedCartesian", "NG (-1)")
    table = [
        _rule("R1", speed),
        _rule("R2", state),
        _rule("R3", also_state),
        _rule("R4", None),  # a harness error: no cause
        _rule("R5", None, Verdict.PASS),
    ]
    causes = causes_of(table)
    assert [c.cause for c in causes] == [
        "getState raised CORBA exception UNKNOWN",
        "setSpeedCartesian answered NG (-1)",
    ]
    assert causes[0].rules == ["R2", "R3"]
    assert causes[0].preconditions == [AT_REST, NO_ALARM]
    assert table[3].blocked_by is None and table[4].blocked_by is None


def test_every_precondition_has_a_message() -> None:
    assert all(PRECONDITIONS.values())
    assert JOINT_MOTION == ALL - {SPEED_CARTESIAN}


class _NoMovingBitArm(_Arm):
    """Its moving bit never shows; its joints move toward a target for
    ``steps`` readings after each motion command."""

    def __init__(self, steps: int = 5, **answers) -> None:
        super().__init__(**answers)
        self.q = [0.0] * AXES
        self.target = list(self.q)
        self.steps_left = 0
        self.steps = steps

    def getFeedbackPosJoint(self):
        self.calls.append("getFeedbackPosJoint")
        if self.steps_left:
            self.steps_left -= 1
            share = 1.0 / (self.steps_left + 1)
            self.q = [
                a + (b - a) * share for a, b in zip(self.q, self.target, strict=True)
            ]
        return _ok(), list(self.q)

    def movePTPJointAbs(self, target):
        self.calls.append("movePTPJointAbs")
        self.target, self.steps_left = list(target), self.steps
        return _ok()


def test_rest_is_known_from_the_joints_when_the_moving_bit_never_shows() -> None:
    arm = _NoMovingBitArm()
    state = _state(arm)
    state.go_to([0.1] * AXES)
    assert arm.steps_left == 0 and arm.q == pytest.approx([0.1] * AXES)


# How far _ShortArm stops from its targets, on its first axis.
SHORT_BY_RAD = 0.02


class _ShortArm(_NoMovingBitArm):
    """Stops SHORT_BY_RAD past every absolute joint target on axis 1 (as the
    fault catalogue's ptp_misses_target): sent the same target again, it
    stays where it is."""

    def movePTPJointAbs(self, target):
        return super().movePTPJointAbs([target[0] + SHORT_BY_RAD, *target[1:]])


def test_an_arm_that_stops_short_is_sent_to_a_target_once_and_blocks_arrivals():
    arm = _ShortArm(steps=2)
    state = _state(arm)
    assert state.joint_target_missed() is None  # at its start: nothing sent
    state.go_to([0.1] * AXES)
    sent = arm.calls.count("movePTPJointAbs")
    state.go_to([0.1] * AXES)  # where this target took it: not sent again
    assert arm.calls.count("movePTPJointAbs") == sent
    blocker = state.joint_target_missed()  # the last move tells
    assert blocker is not None and blocker.operation == "movePTPJointAbs"
    assert "away from its target" in blocker.cause
    state.go_to([0.0] * AXES)  # the start pose, as a reset sends it there
    # The cases judge a motion from where the start pose took the arm.
    assert state.start_here() == pytest.approx([SHORT_BY_RAD, 0.0, 0.0])
    arm.q = [0.3] * AXES  # elsewhere: it is sent to its start pose to tell
    sent = arm.calls.count("movePTPJointAbs")
    assert state.joint_target_missed() is not None
    assert arm.calls.count("movePTPJointAbs") == sent + 1
    correct = _NoMovingBitArm(steps=2)
    state = _state(correct)
    state.go_to([0.1] * AXES)
    assert state.joint_target_missed() is None
    assert state.start_here() == pytest.approx([0.0] * AXES)


class _SlowReadingArm(_NoMovingBitArm):
    """Each joint reading takes longer than the whole still window (a slow
    link in front of a 1 ms arm)."""

    def getFeedbackPosJoint(self):
        time.sleep(SLOW_READING_S)
        return super().getFeedbackPosJoint()


# Longer than Timing(cmd_cycle_s=0.01).still_window_s (10 cycles, 0.1 s).
SLOW_READING_S = 0.12


def test_rest_is_known_when_one_reading_outlasts_the_still_window() -> None:
    """Three readings still are needed however long each takes (a sweep's
    drawn arm was never seen at rest: two readings fitted the window)."""
    arm = _SlowReadingArm(steps=2)
    state = _state(arm)
    state.go_to([0.1] * AXES)
    assert arm.steps_left == 0 and arm.q == pytest.approx([0.1] * AXES)


def test_rest_is_known_from_the_joints_when_get_state_raises() -> None:
    arm = _NoMovingBitArm(getState=CORBA.UNKNOWN(0, CORBA.COMPLETED_NO))
    state = _state(arm)
    state.reset(JOINT_MOTION)  # stop, no alarm (getActiveAlarm), servo, pose
    state.go_to([0.2] * AXES)
    assert arm.q == pytest.approx([0.2] * AXES)
    both_broken = _state(
        _Arm(
            getState=CORBA.UNKNOWN(0, CORBA.COMPLETED_NO),
            getActiveAlarm=CORBA.UNKNOWN(0, CORBA.COMPLETED_NO),
        )
    )
    with pytest.raises(ArmStateError) as caught:
        both_broken.reset(frozenset({NO_ALARM}))
    assert caught.value.blocker.cause.startswith("getState raised CORBA exception")


def test_a_broken_reply_fails_the_rule_about_it_and_blocks_the_others() -> None:
    arm = _Arm(getFeedbackPosCartesian=CORBA.NO_IMPLEMENT(0, CORBA.COMPLETED_NO))
    middle = ArmClient(arm, "middle", Recorder(), DEADLINE_S)
    reply = middle.call("getFeedbackPosCartesian")
    judge = Judge(
        rule_ids=("MID.FB.1", "COMMON.SERVO.3"),
        rule_operations={
            "MID.FB.1": frozenset({"getFeedbackPosCartesian"}),
            "COMMON.SERVO.3": frozenset({"movePTPJointAbs"}),
        },
    )
    with pytest.raises(CheckFailed):
        judge.value("MID.FB.1", reply)
    with pytest.raises(Blocked) as caught:
        judge.value("COMMON.SERVO.3", reply)
    verdicts = from_exception(
        ("COMMON.SERVO.3", "MID.FB.1"), {}, _Info(caught.value), "call"
    )
    assert verdicts.outcomes["COMMON.SERVO.3"][0] is Verdict.ERROR
    assert verdicts.blocked_by["COMMON.SERVO.3"].cause.startswith(
        "getFeedbackPosCartesian raised CORBA exception NO_IMPLEMENT"
    )
    # Without the catalogue's operations (a rule about every operation as
    # far as the Judge knows), it fails as before.
    with pytest.raises(CheckFailed):
        Judge(rule_ids=("COMMON.SERVO.3",)).value("COMMON.SERVO.3", reply)


def test_a_getter_that_fails_blocks_a_rule_of_every_operation() -> None:
    """RET.2 reads what a refused call changed with getters: a getter that
    answers NG is MID.HOME.1's failure, no evidence for RET.2."""
    arm = _Arm(getHome=JARA_ARM.NG)
    arm.getHome = lambda: (arm._reply("getHome"), [0.0] * AXES)
    middle = ArmClient(arm, "middle", Recorder(), DEADLINE_S)
    reply = middle.call("getHome")
    judge = Judge(
        rule_ids=("RET.2", "MID.HOME.1"),
        rule_operations={
            "RET.2": frozenset(),
            "MID.HOME.1": frozenset({"setHome", "getHome"}),
        },
    )
    with pytest.raises(Blocked):
        judge.value("RET.2", reply)
    with pytest.raises(CheckFailed):
        judge.value("MID.HOME.1", reply)


class _StopIgnoredArm(_Arm):
    """stop answers OK and does nothing: a pause stays until resume."""

    def __init__(self, lift_on_resume: bool = True) -> None:
        super().__init__()
        self.paused = True
        self.lift_on_resume = lift_on_resume

    def getState(self):
        return self._reply("getState"), 0x01 | (0x10 if self.paused else 0)

    def resume(self):
        self.paused = self.paused and not self.lift_on_resume
        return self._reply("resume")


def test_a_pause_stop_did_not_lift_is_lifted_by_resume_or_blocks() -> None:
    arm = _StopIgnoredArm()
    state = _state(arm)
    state.reset(frozenset({AT_REST}))
    assert not arm.paused and "resume" in arm.calls
    stuck = _StopIgnoredArm(lift_on_resume=False)
    with pytest.raises(ArmStateError) as caught:
        _state(stuck).reset(frozenset({AT_REST}))
    assert caught.value.blocker.cause == (
        "stop answered OK (0), yet the arm stays paused (bit 0x10)"
    )


def test_a_means_getter_that_answers_ng_blocks_the_rule_it_only_reads() -> None:
    """COMMON.SERVO.1 reads its bit with getState (a means, not its subject):
    a getState that answers NG blocks it; STATE.SERVO, whose subject it is,
    fails on the same reply."""
    arm = _Arm(getState=JARA_ARM.NG)
    arm.getState = lambda: (arm._reply("getState"), 0)
    common = ArmClient(arm, "common", Recorder(), DEADLINE_S)
    reply = common.call("getState")
    catalogue = load_catalogue()
    rules = ("COMMON.SERVO.1", "STATE.SERVO")
    judge = Judge(
        rule_ids=rules,
        rule_operations={r: about_operations(catalogue, r) for r in rules},
    )
    with pytest.raises(Blocked) as caught:
        judge.value("COMMON.SERVO.1", reply)
    assert caught.value.blocker.operation == "getState"
    with pytest.raises(CheckFailed):
        judge.value("STATE.SERVO", reply)


def test_the_subject_of_a_rule_is_what_its_evidence_may_fail_it_by() -> None:
    catalogue = load_catalogue()
    # stop's rule: a pause that raises blocks it (MID.FLOW.1 and RET.1 judge
    # the pause); a stop that raises fails it.
    assert about_operations(catalogue, "MID.FLOW.3") == frozenset({"stop"})
    assert "pause" in catalogue.get("MID.FLOW.3").operations
    # Every operation is RET.1's subject, none RET.2's.
    assert about_operations(catalogue, "RET.1") == frozenset(ALL_OPERATIONS)
    assert about_operations(catalogue, "RET.2") == frozenset()
    # Left out in rules.toml, the subject is every operation of the rule.
    info = catalogue.get("COMMON.INFO.1")
    assert info.subject == info.operations
    for rule in catalogue:
        assert set(rule.subject) <= set(rule.operations), rule.id


def test_a_setting_set_during_a_case_is_put_back_whatever_its_getter_reads() -> None:
    """soft_limit_read_back_stale: getSoftLimitJoint still reads the start's
    limits after a case narrowed them; the reset must set them back anyway,
    or every later motion meets the narrowed limits."""
    arm = _Arm()  # getSoftLimitJoint always reads the start's limits
    state = _state(arm)
    state.reset(SETTINGS_ONLY)
    assert "setSoftLimitJoint" not in arm.calls  # nothing to put back
    narrow = state.limit_seq([(-0.1, 0.1)] * AXES)
    state.common.call("setSoftLimitJoint", narrow)  # the case's own call
    arm.calls.clear()
    state.reset(SETTINGS_ONLY)
    assert arm.calls.count("setSoftLimitJoint") == 1
    arm.calls.clear()
    state.reset(SETTINGS_ONLY)  # put back once: not again
    assert "setSoftLimitJoint" not in arm.calls


class _LateBitArm(_NoMovingBitArm):
    """Its moving bit works, but lags: for the first readings after a motion
    command neither the bit nor the joints show the motion (benign finding
    F9: a lagging bit and a long acceleration)."""

    def __init__(self, quiet: int = 2) -> None:
        super().__init__(steps=4)
        self.quiet = quiet
        self.quiet_left = 0

    def movePTPJointAbs(self, target):
        self.quiet_left = self.quiet
        return super().movePTPJointAbs(target)

    def getState(self):
        moving = self.steps_left > 0 and self.quiet_left == 0
        return self._reply("getState"), 0x01 | (0x02 if moving else 0)

    def getFeedbackPosJoint(self):
        if self.quiet_left:
            self.quiet_left -= 1
            self.calls.append("getFeedbackPosJoint")
            return _ok(), list(self.q)
        return super().getFeedbackPosJoint()


def test_a_motion_that_shows_late_is_not_taken_for_rest_once_the_bit_is_known():
    arm = _LateBitArm()
    state = _state(arm)
    state.moving_bit_seen = True  # the bit has been seen working earlier
    state.middle.call("movePTPJointAbs", [0.1] * AXES)  # the case's own motion
    state.wait_at_rest(commanded=True)  # as the cases' wait_rest asks
    assert arm.steps_left == 0 and arm.q == pytest.approx([0.1] * AXES)


class _CreepingStartArm(_NoMovingBitArm):
    """Its moving bit works but lags the arm's own lag (Timing.arm_lag_s)
    behind a motion command; meanwhile its joints creep once, a little more
    than the suite's stillness, and then keep within it (a long acceleration):
    drawn arm 158's start (finding F6)."""

    def __init__(self, creep_rad: float, lag_s: float) -> None:
        super().__init__(steps=4)
        self.creep_rad = creep_rad
        self.lag_s = lag_s
        self.commanded_at: float | None = None
        self.crept = 0

    def _creeping(self) -> bool:
        """For the lag, and for at least the readings that show the creep."""
        if self.commanded_at is None:
            return False
        return self.crept < 3 or time.monotonic() - self.commanded_at < self.lag_s

    def movePTPJointAbs(self, target):
        self.commanded_at = time.monotonic()
        self.crept = 0
        reply = super().movePTPJointAbs(target)
        self.steps_left = 0  # the motion shows once the lag has passed
        return reply

    def getState(self):
        if self.commanded_at is not None and not self._creeping():
            if self.steps_left == 0 and self.q != self.target:
                self.steps_left = self.steps  # the motion proper begins
        moving = self.steps_left > 0
        return self._reply("getState"), 0x01 | (0x02 if moving else 0)

    def getFeedbackPosJoint(self):
        if self._creeping():
            self.calls.append("getFeedbackPosJoint")
            self.crept += 1
            if self.crept == 2:  # the first reading is where it stood
                self.q = [a + self.creep_rad for a in self.q]
            return _ok(), list(self.q)
        return super().getFeedbackPosJoint()


def test_a_clear_bit_within_the_state_lag_of_a_command_is_not_rest() -> None:
    """The joints leave by a hair and then keep still while the lagging bit
    still reads clear: that is a motion starting, not its end."""
    state = _state(_Arm())
    arm = _CreepingStartArm(2 * state.still_rad, state.timing.arm_lag_s)
    state = _state(arm)
    state.moving_bit_seen = True  # the bit has been seen working earlier
    target = [0.1] * AXES
    state.middle.call("movePTPJointAbs", target)  # the case's own motion
    state.wait_at_rest(target=target, commanded=True)
    assert arm.q == pytest.approx(target)


def test_a_failure_hypothesis_cannot_reproduce_is_the_failure_observed() -> None:
    """An example failed on a live arm and passed when Hypothesis replayed it
    (FlakyFailure): the verdict is the first run's fail, with a note, and not
    a harness error whose text repeats every fixture (drawn arm 41)."""
    from hypothesis import given, settings
    from hypothesis import strategies as st

    calls = []

    @settings(database=None, derandomize=True, max_examples=5)
    @given(st.integers(0, 3))
    def case(_x: int) -> None:
        calls.append(_x)
        if len(calls) == 1:
            Judge(rule_ids=("MID.FRAME.1",)).check(
                "MID.FRAME.1", False, "the pose", "within 1e-4", "off by 2e-4"
            )

    with pytest.raises(Exception) as caught:
        case()
    assert type(caught.value).__name__ == "FlakyFailure"  # what is tested
    verdicts = from_exception(("MID.FRAME.1",), {}, _Info(caught.value), "call")
    verdict, message = verdicts.outcomes["MID.FRAME.1"]
    assert verdict is Verdict.FAIL
    assert "off by 2e-4" in message and "did not recur" in message
    assert "harness error" not in message and "FlakyFailure" not in message
