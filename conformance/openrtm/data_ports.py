"""The suite's side of a servo-level component's data ports (spec section 4).

:func:`find_data_ports` picks, by port type and data type (never by name), the
component's ``DataInPort`` and ``DataOutPort`` of ``JARA_ARM::TimedJointPos``.
A :class:`PortSession` connects to both through OpenRTM connectors
(``corba_cdr``, in the byte order it chooses), reads the feedback port, pulling
when the port offers pull and subscribing (an ``InPortCdr`` of the suite's
own) otherwise, and pushes commands from a sender thread at the component's
command cycle.

The sender keeps its period against absolute deadlines: a slot it reaches
late is sent at once, slots it missed entirely are skipped (it sends the
position of the slot it is in), and each send's lateness is recorded, so a
case can tell the suite's own lateness from the arm's (:class:`SendReport`).
Each feedback sample is kept with the time the suite received it and the
component's own stamp; every sample, sent or received, also goes to the run's
recorder (kinds ``port_command`` and ``port_feedback``) for the trace and the
report's plots. Nothing here judges a rule.
"""

from __future__ import annotations

import contextlib
import math
import statistics
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import omniORB
from omniORB import CORBA

from conformance.link.orb import client_orb
from conformance.link.records import Recorder, SampleRecord
from conformance.openrtm import cdr

TIMED_JOINT_POS_TYPE = "JARA_ARM::TimedJointPos"
INPORT_IOR_KEY = "dataport.corba_cdr.inport_ior"
OUTPORT_IOR_KEY = "dataport.corba_cdr.outport_ior"
CONNECTOR_NAME = "jara-conformance-data"
# How many values a pull drains per poll at most: a component whose buffer
# never empties cannot hold the reader in one poll.
PULL_DRAIN_MAX = 64
# The pull reader polls every this share of a command cycle (and no faster
# than MIN_POLL_S), so it drains a one-value buffer before the next value.
PULL_POLL_SHARE = 0.5
MIN_POLL_S = 0.001
# The buffer the suite asks a pull connector for: a reader held up for this
# many cycles loses nothing.
PULL_BUFFER_LENGTH = 64
# Feedback samples kept per session (a minute at 1 ms).
FEEDBACK_HISTORY_MAX = 60_000


class DataPortError(Exception):
    """The data ports cannot be found, connected or used (one clear line)."""


# -- finding ------------------------------------------------------------------------


def _normal(type_name: str) -> str:
    text = type_name.strip()
    if text.startswith("IDL:"):
        text = text[4:].rsplit(":", 1)[0].replace("/", "::")
    return text.lstrip(":")


@dataclass
class DataPortInfo:
    """One data port of the component, as its profile describes it."""

    name: str
    port_type: str  # DataInPort or DataOutPort
    data_type: str
    dataflow_types: tuple[str, ...]
    subscription_types: tuple[str, ...]
    ref: Any = field(repr=False, default=None)

    @property
    def carries_timed_joint_pos(self) -> bool:
        # A bare "TimedJointPos" is what older OpenRTM versions write.
        return _normal(self.data_type) in (TIMED_JOINT_POS_TYPE, "TimedJointPos")


def _text_properties(nvlist: Sequence[Any]) -> dict[str, str]:
    out = {}
    for item in nvlist:
        with contextlib.suppress(Exception):  # a value this process cannot read
            value = item.value.value()
            if isinstance(value, str):
                out[item.name] = value
    return out


def _choices(text: str) -> tuple[str, ...]:
    return tuple(p.strip().lower() for p in text.split(",") if p.strip())


def describe_port(port_ref: Any) -> DataPortInfo:
    profile = port_ref.get_port_profile()
    props = _text_properties(profile.properties)
    return DataPortInfo(
        name=profile.name,
        port_type=props.get("port.port_type", ""),
        data_type=props.get("dataport.data_type", ""),
        dataflow_types=_choices(props.get("dataport.dataflow_type", "")),
        subscription_types=_choices(props.get("dataport.subscription_type", "")),
        ref=port_ref,
    )


@dataclass
class DataPorts:
    """The command in-port and the feedback out-port (either may be missing)."""

    command: DataPortInfo | None
    feedback: DataPortInfo | None

    @property
    def complete(self) -> bool:
        return self.command is not None and self.feedback is not None

    def missing(self) -> str:
        """What is missing, in words ('' when both are there)."""
        gone = [
            what
            for what, port in (
                ("a DataInPort of TimedJointPos (commands)", self.command),
                ("a DataOutPort of TimedJointPos (feedback)", self.feedback),
            )
            if port is None
        ]
        return " and ".join(gone)


def find_data_ports(port_refs: Sequence[Any]) -> DataPorts:
    """The component's TimedJointPos in-port and out-port, by type alone."""
    found: dict[str, list[DataPortInfo]] = {"DataInPort": [], "DataOutPort": []}
    for ref in port_refs:
        try:
            info = describe_port(ref)
        except CORBA.SystemException as exc:
            raise DataPortError(
                f"a port of the component does not describe itself "
                f"(CORBA.{type(exc).__name__})"
            ) from None
        if info.carries_timed_joint_pos and info.port_type in found:
            found[info.port_type].append(info)
    for kind, ports in found.items():
        if len(ports) > 1:
            names = ", ".join(p.name for p in ports)
            raise DataPortError(
                f"the component has several {kind}s of TimedJointPos ({names}): "
                "the suite cannot tell which one the servo level uses"
            )
    return DataPorts(
        command=(found["DataInPort"] or [None])[0],
        feedback=(found["DataOutPort"] or [None])[0],
    )


# -- connectors ---------------------------------------------------------------------


@dataclass
class PortConnector:
    """A connector the suite made on one data port."""

    port: DataPortInfo
    connector_id: str
    properties: dict[str, str]

    def remove(self) -> str | None:
        """Disconnect; returns a warning, or None when it went well."""
        from rtctree.rtc import RTC

        try:
            code = self.port.ref.disconnect(self.connector_id)
        except CORBA.SystemException as exc:
            return f"removing the connector on {self.port.name} failed ({exc})"
        return None if code == RTC.RTC_OK else f"{self.port.name}: disconnect {code}"


def connect_port(
    port: DataPortInfo,
    dataflow: str,
    byte_order: str,
    extra: dict[str, str] | None = None,
) -> PortConnector:
    """Make a ``corba_cdr`` connector of ``dataflow`` on ``port`` alone."""
    from rtctree.rtc import RTC, SDOPackage

    props = {
        "dataport.interface_type": "corba_cdr",
        "dataport.dataflow_type": dataflow,
        "dataport.data_type": cdr.TIMED_JOINT_POS_REPO_ID,
        "dataport.serializer.cdr.endian": byte_order,
        **(extra or {}),
    }
    nv = [
        SDOPackage.NameValue(k, CORBA.Any(CORBA.TC_string, v)) for k, v in props.items()
    ]
    profile = RTC.ConnectorProfile(CONNECTOR_NAME, "", [port.ref], nv)
    try:
        code, profile = port.ref.connect(profile)
    except CORBA.SystemException as exc:
        raise DataPortError(
            f"connecting to {port.name} failed (CORBA.{type(exc).__name__})"
        ) from None
    if code != RTC.RTC_OK:
        raise DataPortError(f"{port.name} refused a {dataflow} connector ({code})")
    return PortConnector(
        port, profile.connector_id, _text_properties(profile.properties)
    )


# -- feedback -----------------------------------------------------------------------


@dataclass(frozen=True)
class FeedbackSample:
    """One value of the feedback port: when it came, and what it said."""

    t_recv: float  # the suite's time.monotonic() when it arrived
    sample: cdr.JointSample | None  # None: octets that were no TimedJointPos
    problem: str = ""


class _Subscriber:
    """The suite's own InPortCdr for a push connector (built on first use)."""

    @staticmethod
    def make(on_data: Callable[[bytes], None]) -> Any:
        from rtctree.rtc import OpenRTM, OpenRTM__POA

        class InPortCdr(OpenRTM__POA.InPortCdr):
            def put(self, data: bytes) -> Any:
                on_data(bytes(data))
                return OpenRTM.PORT_OK

        return InPortCdr()


class FeedbackReader:
    """Reads the feedback port into a list of samples until stopped."""

    def __init__(
        self,
        port: DataPortInfo,
        cycle_s: float,
        byte_order: str,
        recorder: Recorder | None,
        deadline_s: float,
        dataflow: str | None = None,
    ) -> None:
        self.port = port
        self.byte_order = byte_order
        self.dataflow = dataflow or (
            "pull" if "pull" in port.dataflow_types else "push"
        )
        self._cycle_s = cycle_s
        self._recorder = recorder
        self._deadline_s = deadline_s
        self._lock = threading.Lock()
        self._samples: list[FeedbackSample] = []
        self._last_octets: bytes | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._servant: Any = None
        self.connector: PortConnector | None = None
        self.failure = ""  # why reading stopped, when it did

    def start(self) -> None:
        if self.dataflow == "pull":
            self.connector = connect_port(
                self.port,
                "pull",
                self.byte_order,
                {"dataport.buffer.length": str(PULL_BUFFER_LENGTH)},
            )
            ior = self.connector.properties.get(OUTPORT_IOR_KEY, "")
            if not ior:
                self.connector.remove()
                raise DataPortError(
                    f"{self.port.name}: the pull connector holds no {OUTPORT_IOR_KEY}"
                )
            self._start_pull(ior)
        else:
            self._start_push()

    def _start_pull(self, ior: str) -> None:
        from rtctree.rtc import OpenRTM

        try:
            reader = client_orb().string_to_object(ior)._narrow(OpenRTM.OutPortCdr)
        except CORBA.SystemException as exc:
            raise DataPortError(
                f"{self.port.name}: its OutPortCdr cannot be reached ({exc})"
            ) from None
        if reader is None:
            raise DataPortError(f"{self.port.name}: {OUTPORT_IOR_KEY} is no OutPortCdr")
        omniORB.setClientCallTimeout(reader, max(1, round(self._deadline_s * 1000)))
        self._thread = threading.Thread(
            target=self._pull_loop, args=(reader,), name="port-feedback", daemon=True
        )
        self._thread.start()

    def _start_push(self) -> None:
        orb = client_orb()
        poa = orb.resolve_initial_references("RootPOA")
        poa._get_the_POAManager().activate()
        self._servant = _Subscriber.make(self._take)
        poa.activate_object(self._servant)
        ior = orb.object_to_string(poa.servant_to_reference(self._servant))
        self.connector = connect_port(
            self.port,
            "push",
            self.byte_order,
            {"dataport.subscription_type": "flush", INPORT_IOR_KEY: ior},
        )

    def _pull_loop(self, reader: Any) -> None:
        from rtctree.rtc import OpenRTM

        poll_s = max(MIN_POLL_S, self._cycle_s * PULL_POLL_SHARE)
        next_poll = time.monotonic()
        while not self._stop.is_set():
            for _ in range(PULL_DRAIN_MAX):
                try:
                    status, data = reader.get()
                except CORBA.SystemException as exc:
                    self.failure = f"get() on {self.port.name} failed: {exc}"
                    return
                if status != OpenRTM.PORT_OK:
                    break  # BUFFER_EMPTY (or a status a later read may clear)
                self._take(bytes(data), dedupe=True)
            next_poll += poll_s
            self._stop.wait(max(0.0, next_poll - time.monotonic()))
            if time.monotonic() > next_poll + poll_s:
                next_poll = time.monotonic()  # fell behind: do not poll in a burst

    def _take(self, octets: bytes, dedupe: bool = False) -> None:
        t_recv = time.monotonic()
        with self._lock:
            if dedupe and octets == self._last_octets:
                return  # a newest-value buffer read again, not a new sample
            self._last_octets = octets
        try:
            sample: cdr.JointSample | None = cdr.decode(octets, self.byte_order)
            problem = ""
        except cdr.CdrError as exc:
            sample, problem = None, str(exc)
        item = FeedbackSample(t_recv, sample, problem)
        with self._lock:
            if len(self._samples) < FEEDBACK_HISTORY_MAX:
                self._samples.append(item)
        if self._recorder is not None:
            self._recorder.emit(
                SampleRecord(
                    t=t_recv,
                    wall=time.time(),
                    kind="port_feedback",
                    value={
                        "tm": sample.t_s if sample else None,
                        "pos": list(sample.pos) if sample else [],
                    },
                    case_id=self._recorder.case_id,
                )
            )

    def samples(self, since: float | None = None) -> list[FeedbackSample]:
        with self._lock:
            items = list(self._samples)
        return items if since is None else [s for s in items if s.t_recv >= since]

    def wait_for(
        self, count: int, since: float, timeout_s: float
    ) -> list[FeedbackSample]:
        """At least ``count`` samples received since ``since``, or as many as
        came before ``timeout_s`` passed."""
        limit = time.monotonic() + timeout_s
        while True:
            got = self.samples(since)
            if len(got) >= count or time.monotonic() > limit or self.failure:
                return got
            time.sleep(self._cycle_s)

    def stop(self) -> list[str]:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=self._deadline_s * 2)
        warnings = []
        if self.connector is not None:
            warning = self.connector.remove()
            if warning:
                warnings.append(warning)
        if self._servant is not None:
            poa = client_orb().resolve_initial_references("RootPOA")
            with contextlib.suppress(Exception):
                poa.deactivate_object(poa.servant_to_id(self._servant))
        return warnings


# -- commands -----------------------------------------------------------------------


@dataclass(frozen=True)
class SentCommand:
    slot: int  # which cycle of the stream it belongs to
    t_due: float  # when it was due (monotonic)
    t_sent: float  # when put() was called
    t_done: float  # when put() returned
    pos: tuple[float, ...]
    status: str  # PortStatus name, or the CORBA exception


@dataclass
class SendReport:
    """What the sender did: each command and how late it was."""

    cycle_s: float
    sent: list[SentCommand] = field(default_factory=list)
    skipped_slots: int = 0

    @property
    def lateness_s(self) -> list[float]:
        return [c.t_sent - c.t_due for c in self.sent]

    def late_share(self, late_s: float) -> float:
        """The share of sends (and skipped slots) later than ``late_s``."""
        slots = len(self.sent) + self.skipped_slots
        if not slots:
            return 0.0
        late = sum(1 for x in self.lateness_s if x > late_s) + self.skipped_slots
        return late / slots

    def failed(self) -> list[SentCommand]:
        return [c for c in self.sent if c.status != "PORT_OK"]

    def describe(self) -> str:
        late = sorted(self.lateness_s) or [0.0]
        p99 = late[min(len(late) - 1, math.ceil(0.99 * len(late)) - 1)]
        return (
            f"sender: {len(self.sent)} commands at {self.cycle_s * 1e3:g} ms, "
            f"lateness median {statistics.median(late) * 1e3:.2f} ms, p99 "
            f"{p99 * 1e3:.2f} ms, max {late[-1] * 1e3:.2f} ms, "
            f"{self.skipped_slots} slots missed"
        )


class CommandStream:
    """One stream of commands in its own thread; :meth:`join` waits for it."""

    def __init__(self, sender: CommandSender, positions: list[list[float]]) -> None:
        self.report = SendReport(sender.cycle_s)
        self._thread = threading.Thread(
            target=sender.run, args=(positions, self.report), name="port-commands"
        )
        self._thread.daemon = True
        self._thread.start()

    @property
    def running(self) -> bool:
        return self._thread.is_alive()

    def join(self) -> SendReport:
        self._thread.join()
        return self.report


class CommandSender:
    """Pushes commands to the command port's InPortCdr at the command cycle."""

    def __init__(
        self,
        port: DataPortInfo,
        cycle_s: float,
        byte_order: str,
        recorder: Recorder | None,
        deadline_s: float,
    ) -> None:
        from rtctree.rtc import OpenRTM

        self.port = port
        self.cycle_s = cycle_s
        self.byte_order = byte_order
        self._recorder = recorder
        self.connector = connect_port(port, "push", byte_order)
        ior = self.connector.properties.get(INPORT_IOR_KEY, "")
        try:
            obj = client_orb().string_to_object(ior) if ior else None
            self._inport = obj._narrow(OpenRTM.InPortCdr) if obj is not None else None
        except CORBA.SystemException:
            self._inport = None
        if self._inport is None:
            self.connector.remove()
            raise DataPortError(
                f"{port.name}: the push connector holds no usable {INPORT_IOR_KEY}"
            )
        omniORB.setClientCallTimeout(self._inport, max(1, round(deadline_s * 1000)))

    def start(self, positions: list[list[float]]) -> CommandStream:
        """Send ``positions[k]`` in slot k, one slot per command cycle, from
        the next slot on; returns at once."""
        return CommandStream(self, positions)

    def send(self, positions: list[list[float]]) -> SendReport:
        return self.start(positions).join()

    def put(self, pos: Sequence[float]) -> str:
        """Send one command now; the PortStatus name (or the exception)."""
        sec, nsec = cdr.split_time(time.time())
        octets = cdr.encode(sec, nsec, list(pos), self.byte_order)
        t = time.monotonic()
        try:
            status = str(self._inport.put(octets))
        except CORBA.SystemException as exc:
            status = f"CORBA.{type(exc).__name__}"
        if self._recorder is not None:
            self._recorder.emit(
                SampleRecord(
                    t=t,
                    wall=time.time(),
                    kind="port_command",
                    value={
                        "tm": sec + nsec / cdr.NS_PER_S,
                        "pos": [float(v) for v in pos],
                    },
                    case_id=self._recorder.case_id,
                )
            )
        return status

    def run(self, positions: list[list[float]], report: SendReport) -> None:
        t0 = time.monotonic() + self.cycle_s
        slot = 0
        while slot < len(positions):
            due = t0 + slot * self.cycle_s
            now = time.monotonic()
            if now < due:
                time.sleep(due - now)
            now = time.monotonic()
            behind = math.floor((now - due) / self.cycle_s)
            if behind >= 1:
                # Missed whole slots: send the one it is in, not a burst.
                skip = min(behind, len(positions) - 1 - slot)
                report.skipped_slots += skip
                slot += skip
                due = t0 + slot * self.cycle_s
            t_sent = time.monotonic()
            status = self.put(positions[slot])
            report.sent.append(
                SentCommand(
                    slot,
                    due,
                    t_sent,
                    time.monotonic(),
                    tuple(float(v) for v in positions[slot]),
                    status,
                )
            )
            slot += 1

    def close(self) -> list[str]:
        warning = self.connector.remove()
        return [warning] if warning else []


def ramp(
    start: Sequence[float], goal: Sequence[float], speed: float, cycle_s: float
) -> list[list[float]]:
    """Positions one command cycle apart from ``start`` to ``goal``, no axis
    faster than ``speed`` (rad/s or m/s); the last one is ``goal``."""
    distance = max((abs(g - s) for s, g in zip(start, goal, strict=True)), default=0.0)
    steps = max(1, math.ceil(distance / (speed * cycle_s)))
    return [
        [s + (g - s) * k / steps for s, g in zip(start, goal, strict=True)]
        for k in range(1, steps + 1)
    ]


# -- the session ---------------------------------------------------------------------


class PortSession:
    """Both data ports of one component, connected for one case."""

    def __init__(
        self,
        ports: DataPorts,
        cycle_s: float,
        recorder: Recorder | None,
        deadline_s: float,
        byte_order: str = cdr.DEFAULT_BYTE_ORDER,
        feedback_flow: str | None = None,
    ) -> None:
        if not ports.complete:
            raise DataPortError(f"the component lacks {ports.missing()}")
        self.cycle_s = cycle_s
        self.byte_order = byte_order
        self.feedback = FeedbackReader(
            ports.feedback,  # type: ignore[arg-type]
            cycle_s,
            byte_order,
            recorder,
            deadline_s,
            feedback_flow,
        )
        self.feedback.start()
        try:
            self.commands = CommandSender(
                ports.command,  # type: ignore[arg-type]
                cycle_s,
                byte_order,
                recorder,
                deadline_s,
            )
        except DataPortError:
            self.feedback.stop()
            raise

    def latest(self, timeout_s: float) -> FeedbackSample | None:
        """The newest decoded feedback sample received from now on."""
        got = self.feedback.wait_for(1, time.monotonic(), timeout_s)
        decoded = [s for s in got if s.sample is not None]
        return decoded[-1] if decoded else None

    def close(self) -> list[str]:
        """Remove both connectors; the warnings of what did not go well."""
        return self.commands.close() + self.feedback.stop()
