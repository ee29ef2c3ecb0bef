"""The proxy's forwarding side without an ORB: the feed that writes captured
calls to the judge's pipe (when it writes, its bound on delay, backpressure, a
judge gone, the end), and the forwarder that captures each call.

The feed writes to one end of an ``os.pipe()``; the test reads the other end
(with ``select`` and deadlines) or closes it to play a judge that died.
"""

from __future__ import annotations

import fcntl
import io
import os
import select
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import jara_idl
import pytest
from conftest import TIMEOUT_SCALE

from conformance.link.helper_pipe import FRAME_HEADER, frame, read_frames
from conformance.traffic import proxy
from conformance.traffic.judge_process import UNRECORDED
from conformance.traffic.proxy import Forwarder, JudgeFeed

J, _ = jara_idl.load()
# How long a test waits for what must happen (s): only a failing test waits so.
DEADLINE_S = 5.0 * TIMEOUT_SCALE
# Late, on a shared machine, by this much past the feed's own bound (s).
TOLERANCE_S = 0.25 * TIMEOUT_SCALE
# How long an add() that should block is given to return anyway (s).
BLOCKED_FOR_S = 0.2
# The pace of calls that never pause (s between two call ends).
CALL_PERIOD_S = 0.0005
FAR_S = 60.0  # a call end stamped this far ahead: the max-delay bound is far off
SMALL_PENDING_CALLS = 2
BIG_PAYLOAD = 2048


# -- helpers -------------------------------------------------------------------


class Busy:
    """``busy()`` of the forwarder, set by the test; counts how often asked."""

    def __init__(self, value: bool) -> None:
        self.value = value
        self.asked = 0
        self._cond = threading.Condition()

    def __call__(self) -> bool:
        with self._cond:
            self.asked += 1
            self._cond.notify_all()
            return self.value

    def wait_asked(self, times: int, timeout_s: float) -> bool:
        with self._cond:
            return self._cond.wait_for(lambda: self.asked >= times, timeout_s)


@dataclass
class Said:
    """A ``say`` that keeps what it was given."""

    lines: list[tuple[str, bool]] = field(default_factory=list)

    def __call__(self, text: str, err: bool = False) -> None:
        self.lines.append((text, err))


@dataclass
class Harness:
    """A feed on a pipe whose read end the test holds."""

    feed: JudgeFeed
    read_fd: int
    busy: Busy
    said: Said
    feed_closed: bool = False
    reader_closed: bool = False

    def close_feed(
        self, end: dict | None = None, timeout_s: float | None = None
    ) -> bool:
        self.feed_closed = True
        end = {"completed": True, "reasons": []} if end is None else end
        return self.feed.close(end, DEADLINE_S if timeout_s is None else timeout_s)

    def close_reader(self) -> None:
        self.reader_closed = True
        os.close(self.read_fd)


@pytest.fixture
def make_feed() -> Iterator[Callable[..., Harness]]:
    made: list[Harness] = []

    def make(busy: bool = False, pipe_bytes: int | None = None) -> Harness:
        read_fd, write_fd = os.pipe()
        if pipe_bytes is not None:
            fcntl.fcntl(write_fd, fcntl.F_SETPIPE_SZ, pipe_bytes)
        flag, said = Busy(busy), Said()
        harness = Harness(JudgeFeed(write_fd, flag, said), read_fd, flag, said)
        made.append(harness)
        return harness

    yield make
    for harness in made:
        # the reader first: a feeder blocked on a full pipe then gets EPIPE
        if not harness.reader_closed:
            harness.close_reader()
        if not harness.feed_closed:
            harness.close_feed()


def call(i: int, payload: int = 0) -> tuple:
    return ("call", i, b"x" * payload)


def readable(fd: int, timeout_s: float) -> bool:
    return bool(select.select([fd], [], [], timeout_s)[0])


def decode(data: bytes) -> list:
    return list(read_frames(io.BytesIO(data)))


def whole_frames(data: bytes) -> int:
    """How many whole frames ``data`` begins with."""
    count = pos = 0
    while pos + FRAME_HEADER.size <= len(data):
        (size,) = FRAME_HEADER.unpack_from(data, pos)
        if pos + FRAME_HEADER.size + size > len(data):
            break
        pos += FRAME_HEADER.size + size
        count += 1
    return count


def read_frames_from(fd: int, count: int, timeout_s: float = DEADLINE_S) -> bytes:
    """Read ``fd`` until ``count`` whole frames came; fails at the deadline."""
    data = b""
    limit = time.monotonic() + timeout_s
    while whole_frames(data) < count:
        left = limit - time.monotonic()
        if left <= 0 or not readable(fd, left):
            pytest.fail(f"{whole_frames(data)} of {count} frames in {timeout_s} s")
        chunk = os.read(fd, 1 << 16)
        assert chunk, "the pipe ended early"
        data += chunk
    return data


def read_to_eof(fd: int, timeout_s: float = DEADLINE_S) -> bytes:
    data = b""
    limit = time.monotonic() + timeout_s
    while True:
        left = limit - time.monotonic()
        if left <= 0 or not readable(fd, left):
            pytest.fail(f"no end of the pipe in {timeout_s} s")
        chunk = os.read(fd, 1 << 16)
        if not chunk:
            return data
        data += chunk


def wait_until(predicate: Callable[[], bool], timeout_s: float = DEADLINE_S) -> bool:
    limit = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > limit:
            return False
        time.sleep(0.001)
    return True


# -- when the feed writes --------------------------------------------------------


@pytest.mark.timing
def test_nothing_is_written_while_a_call_is_in_flight(make_feed):
    h = make_feed(busy=True)
    now = time.monotonic()
    # The first end is stamped far ahead, so that the max-delay bound is far off
    # and only busy() and the quiet time decide.
    h.feed.add(call(0), now + FAR_S)
    h.feed.add(call(1), now)
    h.feed.add(call(2), now)
    asked = h.busy.asked
    assert h.busy.wait_asked(asked + 3, DEADLINE_S), "the feeder never looked"
    assert not readable(h.read_fd, 0), "written while a call was in flight"
    h.busy.value = False
    data = read_frames_from(h.read_fd, 3)
    assert decode(data) == [("call", i, b"") for i in range(3)]


@pytest.mark.timing
def test_what_waits_is_written_once_the_quiet_time_passed(make_feed):
    h = make_feed(busy=False)
    now = time.monotonic()
    h.feed.add(call(0), now + FAR_S)
    # A call that ends "just now" when the feeder next looks (it looks at the
    # latest FEED_MAX_DELAY_S after it started), as the feed sees it.
    quiet_from = now + 2 * proxy.FEED_MAX_DELAY_S
    h.feed.add(call(1), quiet_from)
    data = read_frames_from(h.read_fd, 2)
    assert time.monotonic() >= quiet_from + proxy.FEED_QUIET_S
    assert decode(data) == [("call", 0, b""), ("call", 1, b"")]


@pytest.mark.timing
def test_calls_that_never_pause_are_written_within_the_max_delay(make_feed):
    h = make_feed(busy=True)
    stop = threading.Event()
    added = [0]

    def calls() -> None:
        while not stop.is_set():
            h.feed.add(call(added[0]), time.monotonic())
            added[0] += 1
            stop.wait(CALL_PERIOD_S)

    first_end = time.monotonic()
    h.feed.add(call(0), first_end)
    added[0] = 1
    thread = threading.Thread(target=calls)
    thread.start()
    try:
        limit = first_end + proxy.FEED_MAX_DELAY_S + TOLERANCE_S
        assert readable(h.read_fd, limit - time.monotonic()), (
            f"nothing written in {proxy.FEED_MAX_DELAY_S} s + {TOLERANCE_S} s"
        )
        arrived = time.monotonic()
        # busy all along: only the max-delay bound may have written
        assert arrived >= first_end + proxy.FEED_MAX_DELAY_S
        data = os.read(h.read_fd, 1 << 20)
        # ... and again, within the bound, while the calls go on
        limit = arrived + proxy.FEED_MAX_DELAY_S + TOLERANCE_S
        count = whole_frames(data)
        while whole_frames(data) <= count:
            left = limit - time.monotonic()
            assert left > 0 and readable(h.read_fd, left), "no second write in time"
            data += os.read(h.read_fd, 1 << 20)
    finally:
        stop.set()
        thread.join(DEADLINE_S)
    assert not thread.is_alive()
    frames = decode(data)
    assert [f[1] for f in frames] == list(range(len(frames)))


@pytest.mark.timing
def test_a_judge_behind_makes_add_wait_until_it_reads(make_feed, monkeypatch):
    monkeypatch.setattr(proxy, "FEED_MAX_PENDING_CALLS", SMALL_PENDING_CALLS)
    h = make_feed(busy=False, pipe_bytes=4096)
    capacity = fcntl.fcntl(h.read_fd, fcntl.F_GETPIPE_SZ)
    # more than the pipe, the batch the feeder holds and what may wait
    total = 4 * capacity // BIG_PAYLOAD + 4 * SMALL_PENDING_CALLS + 4
    done = [0]

    def calls() -> None:
        for i in range(total):
            h.feed.add(call(i, BIG_PAYLOAD), time.monotonic())
            done[0] += 1

    thread = threading.Thread(target=calls)
    thread.start()
    try:
        thread.join(BLOCKED_FOR_S)
        assert thread.is_alive(), "add() never waited for the judge"
        stuck_at = done[0]
        assert stuck_at < total
        data = read_frames_from(h.read_fd, total)
    finally:
        if thread.is_alive() and not h.reader_closed:
            # a failed test: let the adder go (the feed is lost) before the join
            h.close_reader()
        thread.join(DEADLINE_S)
    assert not thread.is_alive()
    assert decode(data) == [("call", i, b"x" * BIG_PAYLOAD) for i in range(total)]
    assert h.feed.lost is None and h.said.lines == []


def test_a_judge_gone_while_add_waits_lets_add_go_on(make_feed, monkeypatch):
    monkeypatch.setattr(proxy, "FEED_MAX_PENDING_CALLS", SMALL_PENDING_CALLS)
    h = make_feed(busy=False, pipe_bytes=4096)
    capacity = fcntl.fcntl(h.read_fd, fcntl.F_GETPIPE_SZ)
    total = 4 * capacity // BIG_PAYLOAD + 4 * SMALL_PENDING_CALLS + 4

    def calls() -> None:
        for i in range(total):
            h.feed.add(call(i, BIG_PAYLOAD), time.monotonic())

    thread = threading.Thread(target=calls)
    thread.start()
    thread.join(BLOCKED_FOR_S)
    assert thread.is_alive(), "add() never waited for the judge"
    h.close_reader()
    thread.join(DEADLINE_S)
    assert not thread.is_alive(), "add() still waits for a judge that is gone"
    assert h.feed.lost is not None
    assert len(h.said.lines) == 1


def test_a_judge_gone_is_said_once_and_add_no_longer_waits(make_feed, monkeypatch):
    monkeypatch.setattr(proxy, "FEED_MAX_PENDING_CALLS", SMALL_PENDING_CALLS)
    h = make_feed(busy=False)
    h.close_reader()
    h.feed.add(call(0), time.monotonic())
    assert wait_until(lambda: h.feed.lost is not None), "the broken pipe went unseen"
    assert "BrokenPipeError" in h.feed.lost
    assert wait_until(lambda: bool(h.said.lines))
    (text, err), *_ = h.said.lines
    assert err and "judge process is gone" in text and "\n" not in text

    def calls() -> None:
        for i in range(1, 200):  # far more than may wait for a judge
            h.feed.add(call(i, BIG_PAYLOAD), time.monotonic())

    thread = threading.Thread(target=calls)
    thread.start()
    thread.join(DEADLINE_S)
    assert not thread.is_alive(), "add() waits for a judge that is gone"
    h.close_feed()
    assert len(h.said.lines) == 1


def test_close_writes_what_waits_then_the_last_frame_then_ends(make_feed):
    h = make_feed(busy=True)  # a call in flight: nothing would be written yet
    now = time.monotonic()
    for i in range(3):
        h.feed.add(call(i), now + FAR_S)
    last = frame({"completed": True, "abort_reason": None})
    h.close_feed({"completed": True, "reasons": []})
    data = read_to_eof(h.read_fd)
    assert decode(data) == [
        ("call", 0, b""),
        ("call", 1, b""),
        ("call", 2, b""),
        {"completed": True, "abort_reason": None},
    ]
    assert data.endswith(last)


def test_close_with_nothing_waiting_writes_only_the_last_frame(make_feed):
    h = make_feed(busy=False)
    h.close_feed({"completed": False, "reasons": ["why"]})
    assert decode(read_to_eof(h.read_fd)) == [
        {"completed": False, "abort_reason": "why"}
    ]


# -- the forwarder ---------------------------------------------------------------


class FakeCommon:
    """An arm's Common object: pause waits for the test, servoON fails."""

    def __init__(self) -> None:
        self.pause_may_end = threading.Event()
        self.pausing = threading.Event()
        self.error: Exception = RuntimeError("the arm fell over")

    def getState(self) -> tuple:
        return J.RETURN_ID(0, "ok"), 0x01

    def pause(self) -> object:
        self.pausing.set()
        assert self.pause_may_end.wait(DEADLINE_S)
        return J.RETURN_ID(0, "paused")

    def servoON(self) -> object:
        raise self.error

    def getFeedbackPosJoint(self) -> tuple:
        return J.RETURN_ID(0, ""), threading.Lock()  # does not pickle


@dataclass
class Done:
    """``on_done``: the calls and the end times it was given, as the judge
    will see them (through a frame and back)."""

    given: list[tuple] = field(default_factory=list)
    ends: list[float] = field(default_factory=list)

    def __call__(self, call: tuple, t_end: float) -> None:
        self.given.append(call)
        self.ends.append(t_end)

    def calls(self) -> list[tuple]:
        return decode(b"".join(map(frame, self.given)))


def test_forward_captures_calls_in_the_order_they_ended():
    arm = FakeCommon()
    done = Done()
    forwarder = Forwarder({"common": arm}, done)
    results: list = []
    slow = threading.Thread(
        target=lambda: results.append(forwarder.forward("common", "pause", ()))
    )
    slow.start()
    try:
        assert arm.pausing.wait(DEADLINE_S)
        assert forwarder.busy()
        ret, state = forwarder.forward("common", "getState", ())
        assert (ret.id, state) == (0, 0x01)
    finally:
        arm.pause_may_end.set()
        slow.join(DEADLINE_S)
    assert not slow.is_alive() and results[0].comment == "paused"
    assert not forwarder.busy()
    with pytest.raises(RuntimeError) as raised:
        forwarder.forward("common", "servoON", ())
    assert raised.value is arm.error  # given back to the caller as it came

    calls = done.calls()
    assert [c[0] for c in calls] == [1, 2, 3]
    assert [c[2] for c in calls] == ["getState", "pause", "servoON"]
    assert [c[1] for c in calls] == ["common"] * 3
    assert [c[9] for c in calls] == [("pause",), (), ()]  # what was in flight
    state_call, pause_call, servo_call = calls
    assert state_call[4][0].id == 0 and state_call[4][1] == 0x01
    assert state_call[5] is None
    assert pause_call[4].comment == "paused"
    assert servo_call[4] is None
    assert servo_call[5] == ("other_exception", "RuntimeError: the arm fell over")
    for captured, t_end in zip(calls, done.ends, strict=True):
        assert captured[7] == t_end  # the end the feed is told is the call's own
        assert captured[6] <= captured[7]
    assert pause_call[6] < state_call[6]  # started first, ended last
    assert done.ends == sorted(done.ends)


def test_forward_gives_back_a_corba_exception_and_describes_it():
    from omniORB import CORBA

    arm = FakeCommon()
    arm.error = CORBA.BAD_PARAM(0, CORBA.COMPLETED_NO)
    done = Done()
    forwarder = Forwarder({"common": arm}, done)
    with pytest.raises(CORBA.BAD_PARAM) as raised:
        forwarder.forward("common", "servoON", ())
    assert raised.value is arm.error
    ((_, _, op, args, result, error, *_),) = done.calls()
    assert (op, args, result) == ("servoON", (), None)
    assert error[0] == "bad_param"
    assert error[1].startswith("CORBA.BAD_PARAM(") and "COMPLETED_NO" in error[1]


def test_a_reply_that_does_not_pickle_is_forwarded_and_said_unrecorded(make_feed):
    h = make_feed(busy=False)
    forwarder = Forwarder({"common": FakeCommon()}, h.feed.add)
    ret, lock = forwarder.forward("common", "getFeedbackPosJoint", ())
    assert ret.id == 0 and hasattr(lock, "acquire")
    h.close_feed()
    frames = decode(read_to_eof(h.read_fd))
    assert h.feed.unrecorded == 1
    (tag, seq, op, why), end = frames
    assert (tag, seq, op) == (UNRECORDED, 1, "getFeedbackPosJoint")
    assert "pickle" in why
    assert end == {"completed": False, "abort_reason": "1 calls could not be recorded"}


def test_drain_waits_for_calls_in_flight_then_refuses_new_ones():
    from omniORB import CORBA

    arm = FakeCommon()
    forwarder = Forwarder({"common": arm}, Done())
    slow = threading.Thread(target=forwarder.forward, args=("common", "pause", ()))
    slow.start()
    try:
        assert arm.pausing.wait(DEADLINE_S)
        assert forwarder.drain(0.01) is False  # the pause is still out
    finally:
        arm.pause_may_end.set()
        slow.join(DEADLINE_S)
    assert forwarder.drain(DEADLINE_S) is True
    with pytest.raises(CORBA.TRANSIENT):
        forwarder.forward("common", "getState", ())


def test_close_gives_up_on_a_judge_that_no_longer_reads(make_feed):
    """A judge alive but not reading, its pipe full: close() returns False
    by its deadline (it does not block for ever); once the judge is gone
    (here: the read end closed), abandon() ends the feeder."""
    h = make_feed(busy=False, pipe_bytes=4096)
    for i in range(64):
        h.feed.add(call(i, BIG_PAYLOAD), time.monotonic())
    closed = h.close_feed(timeout_s=0.3)
    assert closed is False
    h.close_reader()
    ender = threading.Thread(target=h.feed.abandon, daemon=True)
    ender.start()
    ender.join(DEADLINE_S)
    assert not ender.is_alive(), "abandon() waits for a feeder that cannot end"
    assert h.feed.lost is not None
