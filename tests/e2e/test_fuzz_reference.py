"""The reference arm facing a bad client: every operation, any arguments, any order.

A real ``serve`` process on loopback is driven by Hypothesis with arguments
built from each operation's IDL signature: sequences of any length (0 to
10^5), NaN, ±inf, -0.0, huge and tiny magnitudes, non-orthonormal and
singular matrices, ratios past 100, in arbitrary order. After every call:
the process is alive, the reply is a RETURN_ID with a defined code (spec 1.1),
and the arm's state is consistent (getState answers with defined bits only,
the feedback has one finite value per axis, and the alarm list is empty
exactly when bit 0x04 is 0), and the process has written nothing to its
stderr (no numpy RuntimeWarning, no internal error's traceback: an argument
is refused before anything is computed with it, issue 19 item 4).
"""

from __future__ import annotations

import math
from typing import Any

import jara_idl
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from omniORB import tcInternal as tc

from conformance.spec.vocabulary import ReplyClass, classify_code

JARA_ARM, _POA = jara_idl.load()
# CI runs this on every submission: a bounded number of call sequences.
FUZZ_EXAMPLES = 120
CALLS_PER_EXAMPLE = 12
LONGEST_SEQUENCE = 10**5
DEFINED_STATE_BITS = 0x1F
STATE_ALARM = 0x04
ULONG_MAX = 2**32 - 1

SPECIAL_FLOATS = [
    math.nan,
    math.inf,
    -math.inf,
    -0.0,
    0.0,
    1e308,
    -1e308,
    5e-324,
    1e-300,
    1.0,
    -1.0,
    math.pi,
]
floats = st.one_of(
    st.sampled_from(SPECIAL_FLOATS),
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-4.0, 4.0),
)
lengths = st.one_of(
    st.integers(0, 8), st.sampled_from([0, 1, 5, 6, 7, 100, LONGEST_SEQUENCE])
)
ulongs = st.one_of(
    st.integers(0, 120), st.sampled_from([100, 101, 255, 2**31, ULONG_MAX])
)


def _operations() -> dict[str, tuple[str, tuple]]:
    ops = {}
    for interface in ("Common", "Middle"):
        cls = getattr(JARA_ARM, f"ManipulatorCommonInterface_{interface}")
        for name in dir(cls):
            if name.startswith("_d_"):
                ops[name[3:]] = (interface.lower(), getattr(cls, name)[0])
    return ops


OPERATIONS = _operations()


def value_of(descriptor: Any) -> st.SearchStrategy:
    """Any value of the IDL type ``descriptor`` that omniORB will marshal."""
    if descriptor == tc.tv_double:
        return floats
    if descriptor == tc.tv_ulong:
        return ulongs
    kind = descriptor[0]
    if kind == tc.tv_alias:
        return value_of(descriptor[3])
    if kind == tc.tv_sequence:
        element = descriptor[1]
        # A long sequence repeats a few drawn values: 10^5 fresh draws per
        # call would make the test slow, not harder for the arm.
        return st.tuples(
            lengths, st.lists(value_of(element), min_size=1, max_size=3)
        ).map(lambda pair: [pair[1][i % len(pair[1])] for i in range(pair[0])])
    if kind == tc.tv_array:
        return st.lists(
            value_of(descriptor[1]), min_size=descriptor[2], max_size=descriptor[2]
        )
    if kind == tc.tv_struct:
        cls = descriptor[1]
        fields = [value_of(d) for d in descriptor[5::2]]
        return st.tuples(*fields).map(lambda values: cls(*values))
    raise NotImplementedError(f"no strategy for IDL type {descriptor!r}")


@st.composite
def calls(draw) -> list[tuple[str, str, list]]:
    chosen = []
    for _ in range(draw(st.integers(1, CALLS_PER_EXAMPLE))):
        op = draw(st.sampled_from(sorted(OPERATIONS)))
        interface, ins = OPERATIONS[op]
        chosen.append((interface, op, [draw(value_of(d)) for d in ins]))
    return chosen


def _code(result: Any) -> int:
    ret = result[0] if isinstance(result, tuple) else result
    assert isinstance(ret, JARA_ARM.RETURN_ID), f"not a RETURN_ID: {result!r}"
    return ret.id


def _check_consistent(arm, axis_values: int, what: str) -> None:
    assert arm.proc.poll() is None, f"the arm died after {what}"
    result = arm.common.getState()
    assert _code(result) == 0, f"getState after {what}: {result!r}"
    state = result[1]
    assert not state & ~DEFINED_STATE_BITS, f"state 0x{state:08x} after {what}"
    result = arm.common.getFeedbackPosJoint()
    assert _code(result) == 0, f"getFeedbackPosJoint after {what}"
    feedback = list(result[1])
    assert len(feedback) == axis_values, f"{len(feedback)} values after {what}"
    assert all(math.isfinite(x) for x in feedback), f"{feedback} after {what}"
    result = arm.common.getActiveAlarm()
    assert _code(result) == 0, f"getActiveAlarm after {what}"
    assert bool(result[1]) == bool(state & STATE_ALARM), (
        f"alarms {list(result[1])} with state 0x{state:08x} after {what}"
    )


def _check_quiet(arm, written_before: int, what: str) -> int:
    """Nothing was added to the reference's stderr since ``written_before``
    characters (it warns and logs only when something went wrong inside it);
    returns how many it holds now."""
    text = arm.stderr()
    added = text[written_before:]
    assert not added, f"the arm wrote to its stderr after {what}:\n{added[-2000:]}"
    return len(text)


def test_any_operation_with_any_arguments_in_any_order(serve, monkeypatch):
    # Every RuntimeWarning printed, not only its first at each line, so that
    # a shrunk example shows its warning again.
    monkeypatch.setenv("PYTHONWARNINGS", "always::RuntimeWarning")
    arm = serve()
    _check_quiet(arm, 0, "starting")
    info = arm.common.getManipInfo()[1]
    axis_values = info.axisNum + (1 if info.isGripper else 0)

    @settings(
        max_examples=FUZZ_EXAMPLES,
        deadline=None,
        database=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )
    @given(sequence=calls())
    def drive(sequence) -> None:
        written = len(arm.stderr())
        for interface, op, args in sequence:
            target = arm.common if interface == "common" else arm.middle
            what = f"{op}{tuple(args) if len(repr(args)) < 300 else '(…)'}"
            code = _code(getattr(target, op)(*args))
            assert classify_code(code) in (ReplyClass.OK, ReplyClass.DEFINED), (
                f"{what} answered {code}, not a code of spec 1.1"
            )
            _check_consistent(arm, axis_values, what)
            written = _check_quiet(arm, written, what)
        # Leave the arm able to move for the next sequence.
        arm.middle.stop()
        arm.common.clearAlarms()
        arm.common.servoON()

    drive()
