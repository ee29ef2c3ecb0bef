"""``trace.mcap``: every call and every sample of a run, written as the run goes.

The writer is a :class:`~conformance.link.records.Recorder` subscriber opened when
the run starts. Each record becomes one JSON message on a JSON-schema channel
(readable in Foxglove):

``/jara/call``               every call: operation, arguments, reply, times
``/jara/feedback/joint``     joint samples (``positions``, rad or m per axis)
``/jara/feedback/cartesian`` Cartesian samples (``position`` x, y, z in m)
``/jara/state``              state samples (``state`` and one flag per bit)
``/jara/port/command``       TimedJointPos sent to a data port (``tm``, ``positions``)
``/jara/port/feedback``      TimedJointPos read from a data port (``tm``, ``positions``)
``/jara/case``               each case's verdicts when it ends

Metadata records hold the run's options (``jara.run``), the arm's ManipInfo
(``jara.target``) and, at the end, the summary (``jara.summary``); the final
``report.json`` is attached, so a finished trace rebuilds every report alone.

A record only joins a queue on the path of the call that made it: it is
encoded and written by the writer's own thread, at least every
:data:`FLUSH_INTERVAL_S` and when a case ends, so a run that is killed leaves
a file whose records up to the last flush are readable (:func:`read_trace`
reads such a file to its last whole record; it has no summary section).
"""

from __future__ import annotations

import json
import struct
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from mcap.records import Attachment, Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from conformance.link.records import CallRecord, Record, SampleRecord
from conformance.spec.vocabulary import STATE_BITS

PROFILE = "jara-conformance"
FLUSH_INTERVAL_S = 0.5  # the most a killed run can lose of its trace
DRAIN_BATCH_RECORDS = 32  # records encoded per hold of the interpreter lock
CHUNK_SIZE_BYTES = 256 * 1024
NS_PER_S = 1_000_000_000

CALL_TOPIC = "/jara/call"
JOINT_TOPIC = "/jara/feedback/joint"
CARTESIAN_TOPIC = "/jara/feedback/cartesian"
STATE_TOPIC = "/jara/state"
CASE_TOPIC = "/jara/case"
PORT_COMMAND_TOPIC = "/jara/port/command"
PORT_FEEDBACK_TOPIC = "/jara/port/feedback"
SAMPLE_TOPICS = {
    "joint": JOINT_TOPIC,
    "cartesian": CARTESIAN_TOPIC,
    "state": STATE_TOPIC,
    "port_command": PORT_COMMAND_TOPIC,
    "port_feedback": PORT_FEEDBACK_TOPIC,
}
_PORT_KINDS = ("port_command", "port_feedback")


_ANY = {}  # a JSON-schema "anything" (arguments and replies vary by operation)
_NUMBER_OR_TEXT = {"type": ["number", "string"]}  # NaN travels as "NaN"
SCHEMAS: dict[str, dict] = {
    CALL_TOPIC: {
        "title": "jara.Call",
        "description": "One call of the suite to the arm and what came back.",
        "type": "object",
        "properties": {
            "seq": {"type": "integer"},
            "interface": {"type": "string", "enum": ["common", "middle"]},
            "op": {"type": "string"},
            "args": {"type": "array", "items": _ANY},
            "code": {"type": ["integer", "null"]},
            "comment": {"type": ["string", "null"]},
            "outs": {"type": "array", "items": _ANY},
            "reply_class": {"type": "string"},
            "exception": {"type": ["string", "null"]},
            "t_start": {"type": "number", "description": "monotonic clock, s"},
            "t_end": {"type": "number", "description": "monotonic clock, s"},
            "wall_start": {"type": "number", "description": "Unix time, s"},
            "duration_s": {"type": "number"},
            "case_id": {"type": ["string", "null"]},
        },
        "required": ["seq", "op", "args", "reply_class", "t_start", "t_end"],
    },
    JOINT_TOPIC: {
        "title": "jara.JointSample",
        "type": "object",
        "properties": {
            "t": {"type": "number"},
            "wall": {"type": "number"},
            "case_id": {"type": ["string", "null"]},
            "positions": {"type": "array", "items": _NUMBER_OR_TEXT},
        },
        "required": ["t", "positions"],
    },
    CARTESIAN_TOPIC: {
        "title": "jara.CartesianSample",
        "type": "object",
        "properties": {
            "t": {"type": "number"},
            "wall": {"type": "number"},
            "case_id": {"type": ["string", "null"]},
            "position": {
                "type": "object",
                "properties": {k: _NUMBER_OR_TEXT for k in ("x", "y", "z")},
            },
            "value": _ANY,
        },
        "required": ["t", "value"],
    },
    STATE_TOPIC: {
        "title": "jara.State",
        "type": "object",
        "properties": {
            "t": {"type": "number"},
            "wall": {"type": "number"},
            "case_id": {"type": ["string", "null"]},
            "state": {"type": "integer"},
            **{name: {"type": "boolean"} for name in STATE_BITS},
        },
        "required": ["t", "state"],
    },
    **{
        topic: {
            "title": f"jara.Port{kind.split('_')[1].title()}",
            "description": "A TimedJointPos of a data port: the component's "
            "stamp tm (s) and its positions; t is when the suite sent or got it.",
            "type": "object",
            "properties": {
                "t": {"type": "number"},
                "wall": {"type": "number"},
                "case_id": {"type": ["string", "null"]},
                "tm": {"type": ["number", "null"]},
                "positions": {"type": "array", "items": _NUMBER_OR_TEXT},
            },
            "required": ["t", "positions"],
        }
        for kind, topic in (
            ("port_command", PORT_COMMAND_TOPIC),
            ("port_feedback", PORT_FEEDBACK_TOPIC),
        )
    },
    CASE_TOPIC: {
        "title": "jara.CaseResult",
        "type": "object",
        "properties": {
            "case_id": {"type": "string"},
            "nodeid": {"type": "string"},
            "duration_s": {"type": "number"},
            "operations": {"type": "array", "items": {"type": "string"}},
            "outcomes": {
                "type": "object",
                "additionalProperties": {
                    "type": "object",
                    "properties": {
                        "verdict": {"type": "string"},
                        "message": {"type": "string"},
                    },
                },
            },
        },
        "required": ["case_id", "outcomes"],
    },
}


def carpos_translation(value: Any) -> list[float] | None:
    """The x, y, z of a CarPosWithElbow or HgMatrix as recorded, else None.

    Accepts ``{"carPos": [[..4], [..4], [..4]], ...}``, a bare 3x4 matrix (a
    fourth row, as the motion sampler adds, is ignored), or 12 numbers.
    """
    if isinstance(value, dict):
        value = value.get("carPos")
    if isinstance(value, list) and len(value) == 12 and not isinstance(value[0], list):
        value = [value[0:4], value[4:8], value[8:12]]
    if (
        isinstance(value, list)
        and len(value) in (3, 4)  # the sampler's 4th row holds elbow, structFlag
        and all(isinstance(row, list) and len(row) == 4 for row in value[:3])
    ):
        column = [row[3] for row in value[:3]]
        if all(isinstance(c, (int, float)) for c in column):
            return [float(c) for c in column]
    return None


def sample_message(sample: dict) -> dict:
    """The message of a sample (``SampleRecord.to_json()``) on its channel."""
    base = {"t": sample["t"], "wall": sample["wall"], "case_id": sample["case_id"]}
    value = sample["value"]
    kind = sample["kind"]
    if kind == "joint":
        return {**base, "positions": value}
    if kind in _PORT_KINDS:
        value = value if isinstance(value, dict) else {}
        return {**base, "tm": value.get("tm"), "positions": value.get("pos", [])}
    if kind == "state":
        state = int(value)
        flags = {name: bool(state & bit) for name, bit in STATE_BITS.items()}
        return {**base, "state": state, **flags}
    message = {**base, "value": value}
    xyz = carpos_translation(value)
    if xyz is not None:
        message["position"] = dict(zip(("x", "y", "z"), xyz, strict=True))
    return message


@dataclass(frozen=True)
class _CaseEnd:
    """A case's result, queued among the records (TraceWriter.add_case)."""

    case: dict[str, Any]
    wall: float


def _ns(seconds: float) -> int:
    return max(0, int(seconds * NS_PER_S))


class TraceWriter:
    """Writes the records of one run into an MCAP file as they are emitted.

    Use: ``writer = TraceWriter(path, run_metadata)``, then
    ``recorder.subscribe(writer.queue)``; ``add_metadata(name, data)`` at any time,
    ``add_case(case_json)`` when a case ends, ``close(report=None)`` at the end.
    Thread-safe. After ``close`` further records are ignored.
    """

    def __init__(self, path: Path, run_metadata: dict[str, Any]) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        self._stream = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        self._writer = Writer(
            self._stream,
            chunk_size=CHUNK_SIZE_BYTES,
            compression=CompressionType.ZSTD,
        )
        self._writer.start(profile=PROFILE, library="jara-conformance")
        self._channels: dict[str, int] = {}
        for topic, schema in SCHEMAS.items():
            schema_id = self._writer.register_schema(
                name=schema["title"],
                encoding="jsonschema",
                data=json.dumps(schema).encode(),
            )
            self._channels[topic] = self._writer.register_channel(
                topic=topic, message_encoding="json", schema_id=schema_id
            )
        self._dirty = False
        self._closed = False
        # Records not yet written: appended by the calls' threads (a deque's
        # append and popleft are atomic), drained under _lock.
        self._pending: deque[Record] = deque()
        # What a recorder subscribes (``recorder.subscribe(writer.queue)``):
        # the deque's own append, so that a call's path runs no Python code
        # of the writer's at all.
        self.queue: Callable[[Record], None] = self._pending.append
        self.add_metadata("jara.run", run_metadata)
        self._stop = threading.Event()
        # Set by close: the flusher stops waiting.
        self._wake = threading.Event()
        self._flusher = threading.Thread(
            target=self._flush_regularly, name="trace-flush", daemon=True
        )
        self._flusher.start()

    # -- writing -----------------------------------------------------------
    def __call__(self, record: Record) -> None:
        """Queue ``record`` (the call's path: nothing is encoded here)."""
        self._pending.append(record)

    def _drain(self, most: int | None = None) -> None:
        """Encode and write the queued records and case ends (at most
        ``most``), in order. Under ``_lock``."""
        pending = self._pending
        count = len(pending) if most is None else min(most, len(pending))
        for _ in range(count):
            record = pending.popleft()
            if isinstance(record, _CaseEnd):
                self._message(CASE_TOPIC, record.case, record.wall, 0)
            elif isinstance(record, CallRecord):
                data = record.to_json()
                data.pop("type", None)
                self._message(CALL_TOPIC, data, record.wall_start, record.seq)
            elif isinstance(record, SampleRecord):
                data = sample_message(record.to_json())
                self._message(SAMPLE_TOPICS[record.kind], data, record.wall, 0)

    def add_case(self, case: dict[str, Any], wall: float) -> None:
        """A case's result (``outcomes`` rule -> verdict and message), queued
        after the records queued before it. The flusher thread writes it with
        them within FLUSH_INTERVAL_S, as it writes every record: off the run's
        thread, mostly while the run waits on the arm (issue 18: encoding and
        compressing a case's records at its end took the run's time between
        cases)."""
        if self._closed:
            return
        self._pending.append(_CaseEnd(case, wall))

    def add_metadata(self, name: str, data: dict[str, Any]) -> None:
        """Metadata values are text: anything else is written as JSON."""
        text = {
            str(k): v if isinstance(v, str) else json.dumps(v, ensure_ascii=False)
            for k, v in data.items()
        }
        with self._lock:
            if self._closed:
                return
            self._drain()
            self._writer.add_metadata(name, text)
            self._writer.flush()

    def _message(self, topic: str, data: dict, wall: float, seq: int) -> None:
        """One message into the open chunk. Under ``_lock``."""
        payload = json.dumps(data, ensure_ascii=False, allow_nan=False).encode()
        self._writer.add_message(
            channel_id=self._channels[topic],
            log_time=_ns(wall),
            publish_time=_ns(wall),
            data=payload,
            sequence=seq,
        )
        self._dirty = True

    def flush(self) -> None:
        """Write every queued record and make the file readable up to it."""
        with self._lock:
            if self._closed:
                return
            self._drain()
            self._flush_locked()

    def _flush_locked(self) -> None:
        if self._dirty:
            self._writer.flush()
            self._dirty = False

    def _flush_regularly(self) -> None:
        while True:
            self._wake.wait(FLUSH_INTERVAL_S)
            self._wake.clear()
            if self._stop.is_set():
                return  # close() writes what is left
            # In batches, giving up the interpreter lock between them: the
            # run's calls and its sampler never wait long behind the encoding.
            while len(self._pending) > DRAIN_BATCH_RECORDS:
                with self._lock:
                    if self._closed:
                        return
                    self._drain(DRAIN_BATCH_RECORDS)
                time.sleep(0)
            self.flush()

    def close(self, report: dict[str, Any] | None = None) -> None:
        """Write the summary and the footer; attach ``report`` as report.json."""
        self._stop.set()
        self._wake.set()
        if report is not None:
            summary = dict(report.get("summary", {}))
            if "expectations" in report:
                summary["expectations"] = report["expectations"]
            self.add_metadata("jara.summary", summary)
        with self._lock:
            if self._closed:
                return
            self._drain()
            if report is not None:
                data = json.dumps(report, indent=2, ensure_ascii=False).encode()
                self._writer.add_attachment(
                    create_time=0,
                    log_time=0,
                    name="report.json",
                    media_type="application/json",
                    data=data,
                )
            self._writer.finish()
            self._stream.close()
            self._closed = True
        self._flusher.join(timeout=FLUSH_INTERVAL_S * 4)


# -- reading -------------------------------------------------------------------


@dataclass
class Trace:
    """What a trace file holds, in file order."""

    calls: list[dict] = field(default_factory=list)
    samples: list[dict] = field(default_factory=list)  # SampleRecord.to_json()
    cases: list[dict] = field(default_factory=list)
    metadata: dict[str, dict[str, Any]] = field(default_factory=dict)
    report: dict | None = None  # the attached report.json, when the run ended
    complete: bool = False  # the footer was read: the writer closed the file
    problem: str = ""  # why reading stopped early, when it did

    def records(self) -> list[dict]:
        """Calls and samples together in time order (the ``to_json`` forms)."""
        calls = [{**c, "type": "call"} for c in self.calls]
        both = calls + self.samples
        return sorted(both, key=lambda r: r.get("t_start", r.get("t", 0.0)))


_KIND_OF_TOPIC = {topic: kind for kind, topic in SAMPLE_TOPICS.items()}


def _decode_metadata(values: dict[str, str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, text in values.items():
        try:
            out[key] = json.loads(text)
        except ValueError:
            out[key] = text
    return out


def _sample_from(kind: str, message: dict) -> dict:
    if kind == "joint":
        value: Any = message.get("positions")
    elif kind in _PORT_KINDS:
        value = {"tm": message.get("tm"), "pos": message.get("positions") or []}
    elif kind == "state":
        value = message.get("state")
    else:
        value = message.get("value")
    return {
        "type": "sample",
        "t": message.get("t"),
        "wall": message.get("wall"),
        "kind": kind,
        "value": value,
        "case_id": message.get("case_id"),
    }


def _records(path: Path) -> Iterator[object]:
    with open(path, "rb") as stream:
        yield from StreamReader(stream, skip_magic=False).records


def read_trace(path: Path) -> Trace:
    """Read a trace, also one whose run was killed (to its last whole record).

    Raises :class:`TraceError` when the file is not an MCAP trace at all.
    """
    trace = Trace()
    channels: dict[int, str] = {}
    path = Path(path)
    iterator = _records(path)
    seen_any = False
    while True:
        try:
            record = next(iterator)
        except StopIteration:
            break
        except (McapError, ValueError, EOFError, OSError, struct.error) as exc:
            if not seen_any:
                raise TraceError(f"{path} is not a readable MCAP trace: {exc}") from exc
            trace.problem = (
                "the file ends before its summary: the run that wrote it did not "
                f"finish ({type(exc).__name__}{': ' + str(exc) if str(exc) else ''})"
            )
            break
        seen_any = True
        if isinstance(record, Schema):
            continue
        if isinstance(record, Channel):
            channels[record.id] = record.topic
        elif isinstance(record, Message):
            topic = channels.get(record.channel_id)
            try:
                message = json.loads(record.data)
            except ValueError:
                continue
            if topic == CALL_TOPIC:
                trace.calls.append(message)
            elif topic == CASE_TOPIC:
                trace.cases.append(message)
            elif topic in _KIND_OF_TOPIC:
                trace.samples.append(_sample_from(_KIND_OF_TOPIC[topic], message))
        elif isinstance(record, Metadata):
            trace.metadata[record.name] = _decode_metadata(record.metadata)
        elif isinstance(record, Attachment) and record.name == "report.json":
            try:
                trace.report = json.loads(record.data)
            except ValueError:
                trace.problem = "the attached report.json is not JSON"
        elif type(record).__name__ == "Footer":
            trace.complete = True
    return trace


class TraceError(Exception):
    """A file that is not an MCAP trace (clear message, no traceback)."""
