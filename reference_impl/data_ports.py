"""OpenRTM data ports (``corba_cdr``) for the reference's RT component.

:class:`DataInPort` takes data pushed to it: each connector gets its own
``OpenRTM::InPortCdr`` object, published in the connector's properties as
``dataport.corba_cdr.inport_ior``; ``put(CdrData)`` decodes the octets in the
connector's byte order and hands the value to the port's receiver.
:class:`DataOutPort` publishes what the component writes to every connector:
a push connector gets a sender thread that calls ``put`` on the subscriber's
``InPortCdr`` (its ``dataport.corba_cdr.inport_ior``); a pull connector gets
an ``OpenRTM::OutPortCdr`` object (``dataport.corba_cdr.outport_ior``) whose
``get`` returns the oldest unread value of the connector's ring buffer, or
``BUFFER_EMPTY``.

The octets are the value's plain CDR stream in the byte order the connector
asks for (``dataport.serializer.cdr.endian``: ``little`` unless it says
``big``), as OpenRTM's Python side writes them with omniORB's ``cdrMarshal``.

Choices where OpenRTM leaves room: the in-port takes push connectors only (an
in-port pulling from an out-port is a component-to-component connection the
suite never makes); subscription types ``flush`` (every value in order) and
``new`` (only the newest) for push; ring buffers of ``dataport.buffer.length``
values (default 8) that overwrite the oldest when full, as OpenRTM's default
buffer does.
"""

from __future__ import annotations

import collections
import logging
import threading
from collections.abc import Callable
from typing import Any

import omniORB
from omniORB import CORBA
from rtctree.rtc import RTC, OpenRTM, OpenRTM__POA

from reference_impl.rtc import PortBase

INTERFACE_TYPE = "corba_cdr"
INPORT_IOR_KEY = "dataport.corba_cdr.inport_ior"
OUTPORT_IOR_KEY = "dataport.corba_cdr.outport_ior"
ENDIAN_KEY = "dataport.serializer.cdr.endian"
DEFAULT_BUFFER_LENGTH = 8  # OpenRTM's default ring buffer
MAX_BUFFER_LENGTH = 1024
# A subscriber that does not take a value within this is skipped for it.
PUSH_CALL_TIMEOUT_S = 1.0
# A flush sender more than this many values behind drops the oldest.
PUSH_BACKLOG_MAX = 64

_OK = RTC.RTC_OK
log = logging.getLogger(__name__)


def properties_of(profile: Any) -> dict[str, str]:
    """A connector profile's properties as text (non-text values left out)."""
    out = {}
    for item in profile.properties:
        try:
            value = item.value.value()
        except Exception:  # a value of a type this process has no stub for
            continue
        if isinstance(value, str):
            out[item.name] = value
    return out


def byte_order(properties: dict[str, str]) -> str | None:
    """The connector's byte order, or None when it names neither."""
    first = properties.get(ENDIAN_KEY, "little").split(",")[0].strip().lower()
    return first if first in ("little", "big") else None


def buffer_length(properties: dict[str, str]) -> int | None:
    text = properties.get("dataport.buffer.length", str(DEFAULT_BUFFER_LENGTH))
    try:
        length = int(text)
    except ValueError:
        return None
    return length if 1 <= length <= MAX_BUFFER_LENGTH else None


class DataPortBase(PortBase):
    """What both data ports share: the data type and the connector checks."""

    dataflow_types: tuple[str, ...] = ()
    subscription_types: tuple[str, ...] = ()

    def __init__(self, name: str, typecode: Any, repo_id: str, poa: Any) -> None:
        super().__init__(name)
        self.typecode = typecode
        self.repo_id = repo_id
        self._poa = poa
        # IDL:JARA_ARM/TimedJointPos:1.0, and the names older peers write.
        scoped = repo_id.split(":")[1]
        self._type_names = {
            repo_id,
            scoped,
            scoped.replace("/", "::"),
            scoped.rsplit("/", 1)[-1],
        }

    def extra_properties(self) -> dict[str, str]:
        return {
            "dataport.data_type": self.repo_id,
            "dataport.interface_type": INTERFACE_TYPE,
            "dataport.dataflow_type": ",".join(self.dataflow_types),
            "dataport.subscription_type": ",".join(self.subscription_types) or "Any",
        }

    def _check(self, properties: dict[str, str]) -> str | None:
        """Why a connector with these properties is refused, or None."""
        interface = properties.get("dataport.interface_type", INTERFACE_TYPE)
        if interface != INTERFACE_TYPE:
            return f"interface type {interface!r}: only {INTERFACE_TYPE}"
        flow = properties.get("dataport.dataflow_type", "push")
        if flow not in self.dataflow_types:
            return f"dataflow type {flow!r}: only {', '.join(self.dataflow_types)}"
        data_type = properties.get("dataport.data_type", self.repo_id)
        if data_type not in self._type_names:
            return f"data type {data_type!r}: this port carries {self.repo_id}"
        if byte_order(properties) is None:
            return f"{ENDIAN_KEY} {properties[ENDIAN_KEY]!r}: not little or big"
        if buffer_length(properties) is None:
            return "dataport.buffer.length must be 1 to " + str(MAX_BUFFER_LENGTH)
        return None

    def _activate(self, servant: Any) -> Any:
        self._poa.activate_object(servant)
        return self._poa.servant_to_reference(servant)

    def _deactivate(self, servant: Any) -> None:
        try:
            self._poa.deactivate_object(self._poa.servant_to_id(servant))
        except Exception:  # already withdrawn: nothing left to do
            pass


# -- in-port ----------------------------------------------------------------------


class _InPortCdr(OpenRTM__POA.InPortCdr):
    """The object one push connector's sender puts data to."""

    def __init__(self, port: DataInPort, order: str) -> None:
        self._port = port
        self._little = order == "little"

    def put(self, data: bytes) -> Any:
        try:
            value = omniORB.cdrUnmarshal(self._port.typecode, bytes(data), self._little)
        except CORBA.MARSHAL:
            return OpenRTM.PORT_ERROR
        self._port.deliver(value)
        return OpenRTM.PORT_OK


class DataInPort(DataPortBase):
    """A ``DataInPort``: pushed values go to ``receiver(value)``."""

    port_type = "DataInPort"
    dataflow_types = ("push",)

    def __init__(
        self,
        name: str,
        typecode: Any,
        repo_id: str,
        poa: Any,
        receiver: Callable[[Any], None],
    ) -> None:
        super().__init__(name, typecode, repo_id, poa)
        self._receiver = receiver
        self._providers: dict[str, _InPortCdr] = {}

    def deliver(self, value: Any) -> None:
        self._receiver(value)

    def publish_interfaces(self, profile: Any) -> tuple[Any, dict[str, str]]:
        properties = properties_of(profile)
        problem = self._check(properties)
        if problem:
            log.warning("port %s refused a connector: %s", self.name, problem)
            return RTC.BAD_PARAMETER, {}
        provider = _InPortCdr(self, byte_order(properties) or "little")
        ref = self._activate(provider)
        with self._lock:
            self._providers[profile.connector_id] = provider
        ior = omniORB.orb.object_to_string(ref)
        return _OK, {INPORT_IOR_KEY: ior}

    def unsubscribe_interfaces(self, profile: Any) -> None:
        with self._lock:
            provider = self._providers.pop(profile.connector_id, None)
        if provider is not None:
            self._deactivate(provider)


# -- out-port ---------------------------------------------------------------------


class _OutPortCdr(OpenRTM__POA.OutPortCdr):
    """The object one pull connector's reader gets data from."""

    def __init__(self, length: int) -> None:
        self._lock = threading.Lock()
        self._buffer: collections.deque[bytes] = collections.deque(maxlen=length)

    def write(self, octets: bytes) -> None:
        with self._lock:
            self._buffer.append(octets)

    def get(self) -> tuple[Any, bytes]:
        with self._lock:
            if not self._buffer:
                return OpenRTM.BUFFER_EMPTY, b""
            return OpenRTM.PORT_OK, self._buffer.popleft()


class _PushSender:
    """Sends one push connector's values to its subscriber, in its own thread."""

    def __init__(self, name: str, subscriber: Any, newest_only: bool) -> None:
        self._subscriber = subscriber
        self._newest_only = newest_only
        self._pending: collections.deque[bytes] = collections.deque(
            maxlen=1 if newest_only else PUSH_BACKLOG_MAX
        )
        self._wake = threading.Condition()
        self._stopped = False
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def write(self, octets: bytes) -> None:
        with self._wake:
            self._pending.append(octets)
            self._wake.notify()

    def stop(self) -> None:
        with self._wake:
            self._stopped = True
            self._wake.notify()
        self._thread.join(timeout=PUSH_CALL_TIMEOUT_S * 2)

    def _run(self) -> None:
        while True:
            with self._wake:
                while not self._pending and not self._stopped:
                    self._wake.wait()
                if self._stopped:
                    return
                octets = self._pending.popleft()
            try:
                self._subscriber.put(octets)
            except CORBA.SystemException as exc:
                # The subscriber is slow or gone: this value is lost to it;
                # removing the connector is its owner's business, as in OpenRTM.
                log.debug("push to a subscriber failed: %s", exc)


class DataOutPort(DataPortBase):
    """A ``DataOutPort``: ``write(value)`` reaches every connector."""

    port_type = "DataOutPort"
    dataflow_types = ("push", "pull")
    subscription_types = ("flush", "new")

    def __init__(self, name: str, typecode: Any, repo_id: str, poa: Any) -> None:
        super().__init__(name, typecode, repo_id, poa)
        # connector id -> (byte order, the pull provider or the push sender)
        self._sinks: dict[str, tuple[str, Any]] = {}

    def write(self, value: Any) -> None:
        """Encode ``value`` once per byte order in use and hand it to every
        connector (never blocks on a subscriber)."""
        with self._lock:
            sinks = list(self._sinks.values())
        encoded: dict[str, bytes] = {}
        for order, sink in sinks:
            if order not in encoded:
                encoded[order] = omniORB.cdrMarshal(
                    self.typecode, value, order == "little"
                )
            sink.write(encoded[order])

    def _check(self, properties: dict[str, str]) -> str | None:
        problem = super()._check(properties)
        if problem is None and properties.get("dataport.dataflow_type") == "push":
            kind = properties.get("dataport.subscription_type", "flush")
            if kind not in self.subscription_types:
                return (
                    f"subscription type {kind!r}: only "
                    f"{', '.join(self.subscription_types)}"
                )
        return problem

    def publish_interfaces(self, profile: Any) -> tuple[Any, dict[str, str]]:
        properties = properties_of(profile)
        problem = self._check(properties)
        if problem:
            log.warning("port %s refused a connector: %s", self.name, problem)
            return RTC.BAD_PARAMETER, {}
        if properties.get("dataport.dataflow_type", "push") != "pull":
            return _OK, {}  # push: the subscriber publishes, this port takes it
        provider = _OutPortCdr(buffer_length(properties) or DEFAULT_BUFFER_LENGTH)
        ref = self._activate(provider)
        with self._lock:
            self._sinks[profile.connector_id] = (
                byte_order(properties) or "little",
                provider,
            )
        return _OK, {OUTPORT_IOR_KEY: omniORB.orb.object_to_string(ref)}

    def subscribe_interfaces(self, profile: Any) -> Any:
        properties = properties_of(profile)
        if properties.get("dataport.dataflow_type", "push") == "pull":
            return _OK
        ior = properties.get(INPORT_IOR_KEY, "")
        try:
            obj = omniORB.orb.string_to_object(ior) if ior else None
            subscriber = obj._narrow(OpenRTM.InPortCdr) if obj is not None else None
        except CORBA.SystemException:
            subscriber = None
        if subscriber is None:
            log.warning(
                "port %s: a push connector without %s", self.name, INPORT_IOR_KEY
            )
            return RTC.BAD_PARAMETER
        omniORB.setClientCallTimeout(subscriber, round(PUSH_CALL_TIMEOUT_S * 1000))
        newest = properties.get("dataport.subscription_type", "flush") == "new"
        sender = _PushSender(f"push-{self.short_name}", subscriber, newest)
        with self._lock:
            self._sinks[profile.connector_id] = (
                byte_order(properties) or "little",
                sender,
            )
        return _OK

    def unsubscribe_interfaces(self, profile: Any) -> None:
        with self._lock:
            found = self._sinks.pop(profile.connector_id, None)
        if found is None:
            return
        sink = found[1]
        if isinstance(sink, _PushSender):
            sink.stop()
        else:
            self._deactivate(sink)
