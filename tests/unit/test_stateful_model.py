"""The flow-control model of the stateful case, without an arm.

The model must explain every behaviour the spec allows and no other: each
test feeds it replies and state bits as an arm would give them.
"""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from conformance.cases.test_s3_stateful import (
    LATCHED_PAUSE,
    NG_IN_ALARM,
    PAUSED_MOVING_BIT,
    Command,
    Model,
    Possible,
    advance,
    outcomes,
)
from conformance.spec.vocabulary import (
    FULL_MOTION_QUEUE_ERR,
    NG,
    NOT_IMPLEMENTED,
    NOT_SV_ON_ERR,
    OK,
    STATE_ALARM,
    STATE_BUFFER_FULL,
    STATE_MOVING,
    STATE_PAUSED,
    STATE_SERVO,
    STATUS_ERR,
    VALUE_ERR,
)

MOVE = Command("move")
ON = STATE_SERVO


def running_model(stored: int = 1) -> Model:
    model = Model()
    for _ in range(stored):
        assert model.reply(MOVE, OK)[0]
    assert model.observe(ON | STATE_MOVING)
    return model


def paused_at_rest(stored: int = 1) -> Model:
    model = running_model(stored)
    assert model.reply(Command("pause"), OK)[0]
    assert model.observe(ON | STATE_PAUSED)
    assert model.still()
    return model


def test_a_move_at_rest_is_queued_and_runs():
    model = Model()
    explained, allowed = model.reply(MOVE, OK)
    assert explained and OK in allowed
    assert model.observe(ON | STATE_MOVING)
    assert all(p.stored == 1 for p in model.states)


def test_a_motion_may_have_ended_before_the_state_is_read():
    model = Model()
    model.reply(MOVE, OK)
    assert model.observe(ON)
    assert all(p.stored == 0 for p in model.states)


def test_a_refused_move_at_rest_is_not_explained():
    model = Model()
    explained, allowed = model.reply(MOVE, STATUS_ERR)
    assert not explained
    assert allowed == [OK]


def test_servo_off_refuses_moves_with_not_sv_on_err():
    model = Model()
    model.reply(Command("servo_off"), OK)
    assert model.observe(0)
    assert not model.reply(MOVE, OK)[0]
    assert model.reply(MOVE, NOT_SV_ON_ERR)[0]


def test_alarm_refuses_moves_ng_only_leniently():
    model = Model()
    model.alarm()
    assert model.observe(ON | STATE_ALARM)
    assert not Model.reply(_copy(model), MOVE, OK)[0]
    assert _copy(model).reply(MOVE, STATUS_ERR)[0]
    lenient = _copy(model)
    assert lenient.reply(MOVE, NG)[0]
    assert lenient.lenient_only() == (NG_IN_ALARM,)


def test_an_alarm_may_switch_the_servo_off():
    model = Model()
    model.alarm()
    assert model.observe(STATE_ALARM)
    assert model.reply(MOVE, NOT_SV_ON_ERR)[0]


def test_pause_while_running_sets_the_bit_and_holds_the_queue():
    model = running_model(stored=2)
    assert model.reply(Command("pause"), OK)[0]
    assert model.observe(ON | STATE_PAUSED | STATE_MOVING)  # decelerating
    assert model.still()
    assert model.observe(ON | STATE_PAUSED)
    assert not _copy(model).observe(ON)  # the pause bit must stay
    # Motions accepted while paused are queued; none runs.
    assert model.reply(MOVE, OK)[0]
    assert model.observe(ON | STATE_PAUSED)
    assert model.certainly(lambda p: p.paused and p.stored >= 1)


def test_paused_at_rest_moving_bit_passes_only_leniently():
    model = paused_at_rest(stored=2)  # one motion is left whatever the pause did
    assert model.observe(ON | STATE_PAUSED | STATE_MOVING)
    assert model.lenient_only() == (PAUSED_MOVING_BIT,)


def test_pause_at_rest_is_ignored_and_latching_is_lenient():
    model = Model()
    assert model.reply(Command("pause"), STATUS_ERR)[0]
    strict = _copy(model)
    assert strict.observe(ON) and strict.lenient_only() == ()
    assert model.observe(ON | STATE_PAUSED)
    assert model.lenient_only() == (LATCHED_PAUSE,)


def test_resume_continues_and_clears_the_bit():
    model = paused_at_rest()
    assert model.reply(Command("resume"), OK)[0]
    assert not _copy(model).observe(ON | STATE_PAUSED)
    assert model.observe(ON | STATE_MOVING) or model.observe(ON)


def test_resume_when_not_paused_is_ignored():
    model = Model()
    assert model.reply(Command("resume"), STATUS_ERR)[0]
    assert model.observe(ON)


def test_stop_discards_everything_and_lifts_the_pause():
    model = paused_at_rest()
    model.reply(MOVE, OK)
    assert model.reply(Command("stop"), OK)[0]
    assert not _copy(model).observe(ON | STATE_PAUSED)
    assert model.observe(ON)
    assert model.certainly(lambda p: p.stored == 0 and not p.paused)


def test_stop_while_running_may_decelerate_with_the_bit_set():
    model = running_model(stored=3)
    assert model.reply(Command("stop"), OK)[0]
    assert model.observe(ON | STATE_MOVING)
    assert model.still()
    assert not model.observe(ON | STATE_MOVING)  # at rest, nothing left


def test_stop_with_servo_off_is_ignored():
    model = Model()
    model.reply(Command("servo_off"), OK)
    assert model.reply(Command("stop"), STATUS_ERR)[0]
    assert model.observe(0)


def test_queue_full_only_with_something_stored_and_beyond_a_known_depth():
    assert not Model().reply(MOVE, FULL_MOTION_QUEUE_ERR)[0]
    deep = Model(queue_depth=8)
    deep.reply(MOVE, OK)
    deep.observe(ON | STATE_MOVING)
    assert not deep.reply(MOVE, FULL_MOTION_QUEUE_ERR)[0]
    unknown = running_model(stored=1)
    assert unknown.reply(MOVE, FULL_MOTION_QUEUE_ERR)[0]


def test_buffer_bit_never_with_an_empty_queue():
    assert not Model().observe(ON | STATE_BUFFER_FULL)


def test_a_one_deep_queue_may_stay_full_while_a_stop_decelerates():
    """A drawn arm (queue depth 1, acceleration time 1.4 s) read 0x0b after
    stop: its deceleration held the queue's one slot. Once still, nothing
    is stored and the bit must be 0."""
    model = Model(queue_depth=1)
    assert model.reply(MOVE, OK)[0]
    assert model.observe(ON | STATE_MOVING | STATE_BUFFER_FULL)
    assert model.reply(Command("stop"), OK)[0]
    assert model.observe(ON | STATE_MOVING | STATE_BUFFER_FULL)
    assert model.reply(MOVE, FULL_MOTION_QUEUE_ERR)[0]
    assert model.still()
    assert not model.observe(ON | STATE_BUFFER_FULL)


def test_a_kind_the_arm_cannot_do_answers_ng_only():
    cannot = Command("move", cannot=frozenset({NG}))
    model = Model()
    assert not _copy(model).reply(cannot, OK)[0]
    assert model.reply(cannot, NG)[0]
    optional = Command("move", cannot=frozenset({NOT_IMPLEMENTED}))
    assert _copy(model).reply(optional, OK)[0]
    assert _copy(model).reply(optional, NOT_IMPLEMENTED)[0]


def test_setters_refuse_invalid_values_and_may_refuse_while_busy():
    idle = Model()
    assert idle.reply(Command("setter", valid=False), VALUE_ERR)[0]
    assert not Model().reply(Command("setter", valid=False), OK)[0]
    assert not Model().reply(Command("setter", valid=True), STATUS_ERR)[0]
    busy = running_model()
    assert busy.reply(Command("setter", valid=True), STATUS_ERR)[0]


def test_servo_on_during_an_alarm_is_refused():
    model = Model()
    model.alarm()
    model.observe(ON | STATE_ALARM)
    assert not _copy(model).reply(Command("servo_on"), OK)[0]
    assert model.reply(Command("clear_alarms"), OK)[0]
    assert model.observe(ON)
    assert model.reply(Command("servo_on"), OK)[0]


def test_unknown_command_kind_is_named():
    with pytest.raises(ValueError, match="unknown command kind"):
        outcomes(Possible(), Command("dance"), None)


possibles = st.builds(
    Possible,
    servo=st.booleans(),
    alarm=st.booleans(),
    paused=st.booleans(),
    stored=st.integers(0, 3),
    coasting=st.booleans(),
)


@given(st.frozensets(possibles, min_size=1, max_size=4))
def test_time_passing_is_closed(states):
    once = advance(states)
    assert advance(once) == once
    assert set(states) <= once


def _copy(model: Model) -> Model:
    other = Model(model.queue_depth)
    other.states = model.states
    return other
