"""The records that flow from the client and the cases to the writers.

Every call the suite makes becomes a :class:`CallRecord`, every sample of a
moving arm a :class:`SampleRecord`; both go to the one :class:`Recorder` of a
run, which keeps them and hands each to its subscribers (the trace writer, the
live progress). Records hold JSON-able values only (:func:`to_jsonable`).
"""

from __future__ import annotations

import itertools
import math
import sys
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from enum import Enum
from typing import Any

from conformance.spec.vocabulary import ReplyClass


@dataclass(slots=True)
class CallRecord:
    """One call: what was sent, what came back, and when (monotonic clock)."""

    seq: int
    interface: str  # "common" or "middle"
    op: str
    args: list
    code: int | None
    comment: str | None
    outs: list
    reply_class: ReplyClass
    exception: str | None
    t_start: float  # time.monotonic()
    t_end: float
    wall_start: float  # time.time(), to place the call in the day
    case_id: str | None = None

    @property
    def duration_s(self) -> float:
        return self.t_end - self.t_start

    def to_json(self) -> dict:
        return {
            "type": "call",
            "seq": self.seq,
            "interface": self.interface,
            "op": self.op,
            "args": self.args,
            "code": self.code,
            "comment": self.comment,
            "outs": self.outs,
            "reply_class": self.reply_class.value,
            "exception": self.exception,
            "t_start": self.t_start,
            "t_end": self.t_end,
            "wall_start": self.wall_start,
            "duration_s": self.duration_s,
            "case_id": self.case_id,
        }


# port_command / port_feedback: a TimedJointPos sent to or read from a data
# port (spec section 4), as {"tm": the stamp in s, "pos": [values]}.
SAMPLE_KINDS = ("joint", "cartesian", "state", "port_command", "port_feedback")


@dataclass
class SampleRecord:
    """One sample of the arm taken while observing it (a position or a state)."""

    t: float  # time.monotonic()
    wall: float  # time.time()
    kind: str  # one of SAMPLE_KINDS
    value: list | int | dict
    case_id: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in SAMPLE_KINDS:
            raise ValueError(
                f"sample kind must be one of {', '.join(SAMPLE_KINDS)}, "
                f"not {self.kind!r}"
            )

    def to_json(self) -> dict:
        return {
            "type": "sample",
            "t": self.t,
            "wall": self.wall,
            "kind": self.kind,
            "value": self.value,
            "case_id": self.case_id,
        }


Record = CallRecord | SampleRecord


class Recorder:
    """The one stream of records of a run; safe to use from several threads.

    Records are kept in ``records`` in the order they were emitted and handed
    to every subscriber as they are. Each thread's records keep its order
    everywhere; two records emitted by two threads at the same moment (a
    case's call and its sampler's) may reach a subscriber in the other order
    than ``records`` holds them (each carries its times). A subscriber that
    raises is reported once on stderr and dropped: a broken writer never
    breaks a call.

    ``emit`` is on the path of every call and takes no lock (issue 18: on a
    core shared with the arm, taking one cost more than the rest of the
    record): each step it takes is one atomic step of the interpreter (a
    list's append, a dict's setdefault, reading or replacing one attribute).
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()  # for subscribe only
        # The sequence numbers of the calls (``next(recorder.seq)``: one
        # atomic step under the interpreter lock).
        self.seq = itertools.count(1)
        self._subscribers: tuple[Callable[[Record], None], ...] = ()
        self.records: list[Record] = []
        self._of_case: dict[str, list[Record]] = {}
        # The case of the last record kept by case and its list, as one value
        # (read and replaced whole, never half).
        self._last: tuple[str | None, list[Record]] = (None, [])
        self.case_id: str | None = None

    def subscribe(self, fn: Callable[[Record], None]) -> None:
        with self._lock:
            self._subscribers = (*self._subscribers, fn)

    def next_seq(self) -> int:
        return next(self.seq)

    def emit(self, record: Record) -> None:
        # A subscriber only queues (see conformance.report.mcap_trace), the
        # subscribers are a tuple, replaced when they change, and the current
        # case's list is at hand.
        self.records.append(record)
        case_id = record.case_id
        if case_id is not None:
            last = self._last
            if last[0] == case_id:
                last[1].append(record)
            else:
                of_case = self._of_case.setdefault(case_id, [])
                of_case.append(record)
                self._last = (case_id, of_case)
        for fn in self._subscribers:
            try:
                fn(record)
            except Exception as exc:  # noqa: BLE001 - any writer bug
                self._drop(fn, exc)

    def _drop(self, fn: Callable[[Record], None], exc: Exception) -> None:
        self._subscribers = tuple(f for f in self._subscribers if f is not fn)
        name = getattr(fn, "__qualname__", repr(fn))
        print(
            f"jara-conformance: record subscriber {name} failed and "
            f"was dropped: {type(exc).__name__}: {exc}",
            file=sys.stderr,
        )

    def of_case(self, case_id: str) -> list[Record]:
        """The records of one case, in order (kept by case: no scan of the run)."""
        return list(self._of_case.get(case_id, ()))

    def calls(self, case_id: str | None = None) -> list[CallRecord]:
        """The call records, all or those of one case."""
        records = self.records if case_id is None else self._of_case.get(case_id, [])
        return [r for r in list(records) if isinstance(r, CallRecord)]


def safe_text(value: str | bytes) -> str:
    """Text that encodes as UTF-8 whatever it held (lone surrogates, bytes)."""
    if isinstance(value, (bytes, bytearray)):
        return bytes(value).decode("utf-8", errors="backslashreplace")
    if value.isascii():
        return value  # the common case, at the cost of one scan
    return value.encode("utf-8", errors="backslashreplace").decode("utf-8")


def _float(value: float) -> float | str:
    # JSON has no NaN or infinity; the suite sends them on purpose, so keep
    # them readable as the strings Python's json module would have written.
    if math.isnan(value):
        return "NaN"
    if math.isinf(value):
        return "Infinity" if value > 0 else "-Infinity"
    return value


def to_jsonable(value: Any) -> Any:
    """Plain JSON types for CORBA values, numpy values and containers.

    Structs become objects of their fields, enum items their name, sequences
    and arrays lists, numpy scalars and arrays Python numbers and lists, NaN
    and infinities the strings "NaN", "Infinity", "-Infinity", text safe
    UTF-8. Anything else becomes its repr, so a record never fails to write.
    """
    # The plain types first, by exact type (the path of every call).
    kind = type(value)
    if kind is int or kind is bool or value is None:
        return value
    if kind is float:
        return value if math.isfinite(value) else _float(value)
    if kind is list or kind is tuple:
        return [to_jsonable(v) for v in value]
    if isinstance(value, Enum):
        return to_jsonable(value.value)
    if isinstance(value, int):
        return value
    if isinstance(value, float):
        return _float(value)
    if isinstance(value, (str, bytes, bytearray)):
        return safe_text(value)
    if isinstance(value, Mapping):
        return {safe_text(str(k)): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    tolist = getattr(value, "tolist", None)  # numpy arrays and scalars
    if callable(tolist) and type(value).__module__.startswith("numpy"):
        return to_jsonable(tolist())
    name = getattr(value, "_n", None)  # omniORB.EnumItem
    if isinstance(name, str) and hasattr(value, "_v"):
        return name
    fields = getattr(value, "__dict__", None)  # CORBA structs and exceptions
    if isinstance(fields, dict) and not callable(value):
        return {k: to_jsonable(v) for k, v in fields.items() if not k.startswith("_")}
    return safe_text(repr(value))
