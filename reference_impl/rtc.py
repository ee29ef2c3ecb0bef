"""The reference arm as an OpenRTM-aist RT component.

Enough of ``RTC::RTObject`` (an ``OpenRTM::DataFlowComponent``),
``RTC::PortService`` and ``RTC::ExecutionContextService`` for discovery by
interface type and for OpenRTM's own tools (rtctree, rtshell's ``rtls`` and
``rtcat``, ``rtact``/``rtdeact``) to list, inspect and drive it. The stubs
are the ones ``rtctree-aist`` ships (``rtctree.rtc``).

Ports are objects of their own: :class:`PortBase` holds OpenRTM's connector
protocol (``connect`` asks the first port of the profile to
``notify_connect``, each port publishes its part and passes the profile on to
the next, then subscribes; ``disconnect`` runs the same chain with
``notify_disconnect``), and a kind of port only says what it publishes and
subscribes. :class:`CorbaPort` is a service port with provided interfaces; a
data port is another subclass, added with :meth:`RTObjectServant.add_port`.

Choices of this component, where OpenRTM leaves room: it owns one periodic
execution context whose rate is the arm's servo rate (the engine's own loop is
the component's periodic work, so the rate is fixed and ``set_rate`` answers
UNSUPPORTED); a state change happens within the call (OpenRTM may take one
cycle); the service ports answer whatever the component's state, as OpenRTM's
do; it has no configuration parameters, so ``get_configuration`` raises
``InterfaceNotImplemented``, as ``get_monitoring`` does in OpenRTM itself.
"""

from __future__ import annotations

import threading
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from omniORB import CORBA
from rtctree.rtc import RTC, RTC__POA, OpenRTM__POA, SDOPackage

COMMON_TYPE_NAME = "JARA_ARM::ManipulatorCommonInterface_Common"
MIDDLE_TYPE_NAME = "JARA_ARM::ManipulatorCommonInterface_Middle"
# Which connector property keys a service port publishes its references under:
# OpenRTM 1.x's ``port.<type>.<instance>``, 2.x's
# ``<component>.port.<port>.provided.<type>.<instance>``, or both (1.1 and 1.2
# publish both, for older peers).
CONNECTOR_KEY_FORMATS = ("both", "1.x", "2.x")
# OpenRTM numbers the contexts a component joins from this handle on; those it
# owns from 0.
PARTICIPATING_HANDLE_OFFSET = 1000
NO_HANDLE = -1

_OK = RTC.RTC_OK
_STATE_NAMES = {
    RTC.CREATED_STATE: "CREATED",
    RTC.INACTIVE_STATE: "INACTIVE",
    RTC.ACTIVE_STATE: "ACTIVE",
    RTC.ERROR_STATE: "ERROR",
}


def state_name(state: Any) -> str:
    """``ACTIVE``, ``INACTIVE``, ... for an ``RTC::LifeCycleState``."""
    return _STATE_NAMES.get(state, str(state))


def nvlist(values: dict[str, str]) -> list[Any]:
    """An ``SDOPackage::NVList`` of strings, as OpenRTM writes properties."""
    return [
        SDOPackage.NameValue(name, CORBA.Any(CORBA.TC_string, str(value)))
        for name, value in values.items()
    ]


def _index_of(ref: Any, ports: list[Any]) -> int | None:
    for index, port in enumerate(ports):
        if port is not None and port._is_equivalent(ref):
            return index
    return None


def _empty_connector_profile() -> Any:
    return RTC.ConnectorProfile("", "", [], [])


class PortBase(RTC__POA.PortService):
    """One port of an RT component: its profile and the connector protocol.

    A subclass says what kind of port it is (``port_type``), which interfaces
    it lists, and what it does when a connector is made or removed
    (``publish_interfaces``, ``subscribe_interfaces``,
    ``unsubscribe_interfaces``); everything else is common to all ports.
    """

    port_type = "Port"

    def __init__(self, name: str) -> None:
        self.short_name = name
        self.ref: Any = None
        self._owner: RTObjectServant | None = None
        self._lock = threading.Lock()
        self._connectors: dict[str, Any] = {}

    # -- what a kind of port adds --------------------------------------------
    def interfaces(self) -> list[Any]:
        """The ``PortInterfaceProfile`` list of this port."""
        return []

    def extra_properties(self) -> dict[str, str]:
        """Properties besides ``port.port_type``."""
        return {}

    def publish_interfaces(self, profile: Any) -> tuple[Any, dict[str, str]]:
        """This port's part of a new connector: (return code, properties)."""
        return _OK, {}

    def subscribe_interfaces(self, profile: Any) -> Any:
        """Take what the other ports published; returns a return code."""
        return _OK

    def unsubscribe_interfaces(self, profile: Any) -> None:
        """Let go of what ``subscribe_interfaces`` took."""

    # -- the owner -----------------------------------------------------------
    def attach(self, owner: RTObjectServant, ref: Any) -> None:
        self._owner = owner
        self.ref = ref

    @property
    def owner_instance_name(self) -> str:
        return self._owner.instance_name if self._owner else ""

    @property
    def name(self) -> str:
        """OpenRTM's port name, ``<component instance>.<port>``."""
        owner = self.owner_instance_name
        return f"{owner}.{self.short_name}" if owner else self.short_name

    def connector_profiles(self) -> list[Any]:
        with self._lock:
            return list(self._connectors.values())

    # -- RTC::PortService ------------------------------------------------------
    def get_port_profile(self) -> Any:
        properties = {"port.port_type": self.port_type, **self.extra_properties()}
        return RTC.PortProfile(
            self.name,
            self.interfaces(),
            self.ref,
            self.connector_profiles(),
            self._owner.ref if self._owner else None,
            nvlist(properties),
        )

    def get_connector_profiles(self) -> list[Any]:
        return self.connector_profiles()

    def get_connector_profile(self, connector_id: str) -> Any:
        with self._lock:
            found = self._connectors.get(connector_id)
        return found if found is not None else _empty_connector_profile()

    def connect(self, connector_profile: Any) -> tuple[Any, Any]:
        profile = connector_profile
        ports = list(profile.ports)
        if not ports or _index_of(self.ref, ports) is None:
            return RTC.BAD_PARAMETER, profile
        if not profile.connector_id:
            profile.connector_id = str(uuid.uuid4())
        else:
            with self._lock:
                if profile.connector_id in self._connectors:
                    return RTC.BAD_PARAMETER, profile
        try:
            return ports[0].notify_connect(profile)
        except CORBA.SystemException:
            return RTC.RTC_ERROR, profile

    def notify_connect(self, connector_profile: Any) -> tuple[Any, Any]:
        profile = connector_profile
        ports = list(profile.ports)
        index = _index_of(self.ref, ports)
        if index is None or not profile.connector_id:
            return RTC.BAD_PARAMETER, profile
        code, published = self.publish_interfaces(profile)
        if code != _OK:
            return code, profile
        profile.properties = list(profile.properties) + nvlist(published)
        if index + 1 < len(ports):
            try:
                code, profile = ports[index + 1].notify_connect(profile)
            except CORBA.SystemException:
                code = RTC.RTC_ERROR
            if code != _OK:
                return code, profile
        code = self.subscribe_interfaces(profile)
        if code != _OK:
            return code, profile
        with self._lock:
            self._connectors[profile.connector_id] = profile
        return _OK, profile

    def disconnect(self, connector_id: str) -> Any:
        with self._lock:
            profile = self._connectors.get(connector_id)
        if profile is None:
            return RTC.BAD_PARAMETER
        try:
            return profile.ports[0].notify_disconnect(connector_id)
        except CORBA.SystemException:
            # The first port is gone: this port still lets go of its part.
            return self.notify_disconnect(connector_id)

    def disconnect_all(self) -> Any:
        code = _OK
        for profile in self.connector_profiles():
            if self.disconnect(profile.connector_id) != _OK:
                code = RTC.RTC_ERROR
        return code

    def notify_disconnect(self, connector_id: str) -> Any:
        with self._lock:
            profile = self._connectors.get(connector_id)
        if profile is None:
            return RTC.BAD_PARAMETER
        self.unsubscribe_interfaces(profile)
        ports = list(profile.ports)
        index = _index_of(self.ref, ports)
        if index is not None and index + 1 < len(ports):
            try:
                ports[index + 1].notify_disconnect(connector_id)
            except CORBA.SystemException:
                pass  # a peer that is gone has nothing left to remove
        with self._lock:
            self._connectors.pop(connector_id, None)
        return _OK


@dataclass(frozen=True)
class ProvidedInterface:
    """An interface a service port provides: its names and its object."""

    instance_name: str
    type_name: str
    ref: Any


class CorbaPort(PortBase):
    """A service port: its provided interfaces' references are handed out in
    the properties of each connector made with it."""

    port_type = "CorbaPort"

    def __init__(
        self,
        name: str,
        provided: list[ProvidedInterface],
        orb: Any,
        key_format: str = "both",
    ) -> None:
        if key_format not in CONNECTOR_KEY_FORMATS:
            raise ValueError(
                f"connector key format {key_format!r} is not one of "
                f"{', '.join(CONNECTOR_KEY_FORMATS)}"
            )
        super().__init__(name)
        self.provided = list(provided)
        self.key_format = key_format
        self._orb = orb

    def interfaces(self) -> list[Any]:
        return [
            RTC.PortInterfaceProfile(p.instance_name, p.type_name, RTC.PROVIDED)
            for p in self.provided
        ]

    def connector_keys(self, interface: ProvidedInterface) -> list[str]:
        """The property keys this port publishes ``interface`` under."""
        descriptor = f"{interface.type_name}.{interface.instance_name}"
        keys = []
        if self.key_format in ("both", "2.x"):
            keys.append(
                f"{self.owner_instance_name}.port.{self.short_name}"
                f".provided.{descriptor}"
            )
        if self.key_format in ("both", "1.x"):
            keys.append(f"port.{descriptor}")
        return keys

    def publish_interfaces(self, profile: Any) -> tuple[Any, dict[str, str]]:
        published = {}
        for interface in self.provided:
            ior = self._orb.object_to_string(interface.ref)
            for key in self.connector_keys(interface):
                published[key] = ior
        return _OK, published


class ExecutionContextServant(RTC__POA.ExecutionContextService):
    """A periodic execution context: who takes part, and in which state."""

    def __init__(self, rate_hz: float) -> None:
        self.rate_hz = float(rate_hz)
        self.ref: Any = None
        self.owner_ref: Any = None
        self._lock = threading.RLock()
        self._running = False
        # [component reference, its handle for this context, its state]
        self._members: list[list[Any]] = []

    def add_owner(self, owner_ref: Any, handle: int) -> None:
        self.owner_ref = owner_ref
        with self._lock:
            self._members.append([owner_ref, handle, RTC.INACTIVE_STATE])

    def _member(self, comp: Any) -> list[Any] | None:
        if comp is None:
            return None
        with self._lock:
            for member in self._members:
                if member[0]._is_equivalent(comp):
                    return member
        return None

    def state_of(self, comp: Any) -> Any:
        member = self._member(comp)
        return member[2] if member is not None else RTC.CREATED_STATE

    # -- RTC::ExecutionContext -------------------------------------------------
    def is_running(self) -> bool:
        return self._running

    def _tell_all(self, action: str) -> None:
        with self._lock:
            members = [(m[0], m[1]) for m in self._members]
        for comp, handle in members:
            try:
                getattr(comp, action)(handle)
            except CORBA.SystemException:
                pass  # a member that cannot be told keeps its own state

    def start(self) -> Any:
        with self._lock:
            if self._running:
                return RTC.PRECONDITION_NOT_MET
            self._running = True
        self._tell_all("on_startup")
        return _OK

    def stop(self) -> Any:
        with self._lock:
            if not self._running:
                return RTC.PRECONDITION_NOT_MET
            self._running = False
        self._tell_all("on_shutdown")
        return _OK

    def get_rate(self) -> float:
        return self.rate_hz

    def set_rate(self, rate: float) -> Any:
        if not rate > 0:
            return RTC.BAD_PARAMETER
        return RTC.UNSUPPORTED  # the rate is the arm's servo rate, fixed at start

    def add_component(self, comp: Any) -> Any:
        if comp is None:
            return RTC.BAD_PARAMETER
        if self._member(comp) is not None:
            return RTC.PRECONDITION_NOT_MET
        try:
            lightweight = comp._narrow(RTC.LightweightRTObject)
            if lightweight is None:
                return RTC.BAD_PARAMETER
            handle = lightweight.attach_context(self.ref)
        except CORBA.SystemException:
            return RTC.BAD_PARAMETER
        if handle == NO_HANDLE:
            return RTC.RTC_ERROR
        with self._lock:
            self._members.append([lightweight, handle, RTC.INACTIVE_STATE])
        return _OK

    def remove_component(self, comp: Any) -> Any:
        member = self._member(comp)
        if member is None or member[0]._is_equivalent(self.owner_ref):
            return RTC.BAD_PARAMETER
        if member[2] == RTC.ACTIVE_STATE:
            return RTC.PRECONDITION_NOT_MET
        with self._lock:
            self._members.remove(member)
        try:
            member[0].detach_context(member[1])
        except CORBA.SystemException:
            pass  # it is out of this context either way
        return _OK

    def _transition(self, comp: Any, source: Any, action: str, target: Any) -> Any:
        member = self._member(comp)
        if member is None:
            return RTC.BAD_PARAMETER
        with self._lock:
            if member[2] != source:
                return RTC.PRECONDITION_NOT_MET
        try:
            code = getattr(member[0], action)(member[1])
        except CORBA.SystemException:
            code = RTC.RTC_ERROR
        with self._lock:
            member[2] = target if code == _OK else RTC.ERROR_STATE
        return _OK if code == _OK else RTC.RTC_ERROR

    def activate_component(self, comp: Any) -> Any:
        return self._transition(
            comp, RTC.INACTIVE_STATE, "on_activated", RTC.ACTIVE_STATE
        )

    def deactivate_component(self, comp: Any) -> Any:
        return self._transition(
            comp, RTC.ACTIVE_STATE, "on_deactivated", RTC.INACTIVE_STATE
        )

    def reset_component(self, comp: Any) -> Any:
        return self._transition(comp, RTC.ERROR_STATE, "on_reset", RTC.INACTIVE_STATE)

    def get_component_state(self, comp: Any) -> Any:
        return self.state_of(comp)

    def get_kind(self) -> Any:
        return RTC.PERIODIC

    # -- RTC::ExecutionContextService ------------------------------------------
    def get_profile(self) -> Any:
        with self._lock:
            participants = [
                m[0]._narrow(RTC.RTObject)
                for m in self._members
                if not m[0]._is_equivalent(self.owner_ref)
            ]
        return RTC.ExecutionContextProfile(
            RTC.PERIODIC,
            self.rate_hz,
            self.owner_ref,
            participants,
            nvlist({"type": "PeriodicExecutionContext", "rate": f"{self.rate_hz:g}"}),
        )


@dataclass
class ComponentProfileData:
    """The descriptive part of a ComponentProfile."""

    instance_name: str
    type_name: str
    description: str = ""
    version: str = "1.0.0"
    vendor: str = ""
    category: str = ""


class RTObjectServant(OpenRTM__POA.DataFlowComponent):
    """An RT component: its profile, its ports and its execution contexts.

    Create it, ``add_port`` its ports, then ``activate(poa)``; ports added
    later are activated as they come. ``exit()`` (rtshell's ``rtexit``)
    deactivates it and calls ``on_exit``.
    """

    def __init__(
        self,
        profile: ComponentProfileData,
        rate_hz: float,
        properties: dict[str, str] | None = None,
        on_exit: Callable[[], None] | None = None,
    ) -> None:
        self.profile = profile
        self.properties = dict(properties or {})
        self.on_exit = on_exit
        self.ref: Any = None
        self._poa: Any = None
        self._lock = threading.RLock()
        self._ports: list[PortBase] = []
        self._owned = ExecutionContextServant(rate_hz)
        self._participating: list[Any] = []  # contexts of others; None when left
        self._exited = False

    @property
    def instance_name(self) -> str:
        return self.profile.instance_name

    @property
    def ports(self) -> list[PortBase]:
        with self._lock:
            return list(self._ports)

    @property
    def execution_context(self) -> ExecutionContextServant:
        """The context this component owns (handle 0)."""
        return self._owned

    def add_port(self, port: PortBase) -> None:
        """Add a port; its name must be new on this component."""
        with self._lock:
            if any(p.short_name == port.short_name for p in self._ports):
                raise ValueError(f"port {port.short_name!r} exists already")
            self._ports.append(port)
            if self._poa is not None:
                self._activate_port(port)

    def _activate_port(self, port: PortBase) -> None:
        self._poa.activate_object(port)
        port.attach(self, self._poa.servant_to_reference(port))

    def activate(self, poa: Any, active: bool = True) -> Any:
        """Activate the component, its context and its ports in ``poa``; the
        component starts ACTIVE or, with ``active=False``, INACTIVE."""
        with self._lock:
            self._poa = poa
            poa.activate_object(self)
            self.ref = poa.servant_to_reference(self)
            poa.activate_object(self._owned)
            self._owned.ref = poa.servant_to_reference(self._owned)
            self._owned.add_owner(self.ref, 0)
            for port in self._ports:
                self._activate_port(port)
        self._owned.start()
        if active:
            self._owned.activate_component(self.ref)
        return self.ref

    def deactivate(self) -> None:
        """Withdraw every object of the component from its POA."""
        with self._lock:
            poa, self._poa = self._poa, None
            if poa is None:
                return
            servants = [*self._ports, self._owned, self]
        for servant in servants:
            try:
                poa.deactivate_object(poa.servant_to_id(servant))
            except Exception:  # already withdrawn: nothing left to do
                pass

    # -- RTC::ComponentAction: the arm's engine does the work, so each step
    # -- of the life cycle succeeds at once.
    def on_initialize(self) -> Any:
        return _OK

    def on_finalize(self) -> Any:
        return _OK

    def on_startup(self, exec_handle: int) -> Any:
        return _OK

    def on_shutdown(self, exec_handle: int) -> Any:
        return _OK

    def on_activated(self, exec_handle: int) -> Any:
        return _OK

    def on_deactivated(self, exec_handle: int) -> Any:
        return _OK

    def on_aborting(self, exec_handle: int) -> Any:
        return _OK

    def on_error(self, exec_handle: int) -> Any:
        return _OK

    def on_reset(self, exec_handle: int) -> Any:
        return _OK

    # -- RTC::DataFlowComponentAction --------------------------------------------
    def on_execute(self, exec_handle: int) -> Any:
        return _OK

    def on_state_update(self, exec_handle: int) -> Any:
        return _OK

    def on_rate_changed(self, exec_handle: int) -> Any:
        return _OK

    # -- RTC::LightweightRTObject ------------------------------------------------
    def initialize(self) -> Any:
        return RTC.PRECONDITION_NOT_MET  # it is alive from the start

    def finalize(self) -> Any:
        return RTC.PRECONDITION_NOT_MET  # only exit() ends it, as in OpenRTM

    def _contexts(self) -> list[tuple[int, Any]]:
        with self._lock:
            found = [(0, self._owned.ref)]
            found += [
                (PARTICIPATING_HANDLE_OFFSET + i, ec)
                for i, ec in enumerate(self._participating)
                if ec is not None
            ]
        return found

    def is_alive(self, exec_context: Any) -> bool:
        if self._exited or exec_context is None:
            return False
        return any(ec._is_equivalent(exec_context) for _, ec in self._contexts())

    def exit(self) -> Any:
        with self._lock:
            if self._exited:
                return RTC.PRECONDITION_NOT_MET
            self._exited = True
        if self._owned.state_of(self.ref) == RTC.ACTIVE_STATE:
            self._owned.deactivate_component(self.ref)
        self._owned.stop()
        for port in self.ports:
            port.disconnect_all()
        if self.on_exit is not None:
            self.on_exit()
        return _OK

    def attach_context(self, exec_context: Any) -> int:
        if exec_context is None:
            return NO_HANDLE
        with self._lock:
            for handle, ec in self._contexts():
                if ec._is_equivalent(exec_context):
                    return handle
            self._participating.append(exec_context)
            return PARTICIPATING_HANDLE_OFFSET + len(self._participating) - 1

    def detach_context(self, exec_handle: int) -> Any:
        index = exec_handle - PARTICIPATING_HANDLE_OFFSET
        with self._lock:
            if not 0 <= index < len(self._participating):
                return RTC.BAD_PARAMETER  # unknown, or the context it owns
            if self._participating[index] is None:
                return RTC.BAD_PARAMETER
            self._participating[index] = None
        return _OK

    def get_context(self, exec_handle: int) -> Any:
        for handle, ec in self._contexts():
            if handle == exec_handle:
                return ec
        return None

    def get_owned_contexts(self) -> list[Any]:
        return [self._owned.ref]

    def get_participating_contexts(self) -> list[Any]:
        return [ec for handle, ec in self._contexts() if handle != 0]

    def get_context_handle(self, cxt: Any) -> int:
        if cxt is None:
            return NO_HANDLE
        for handle, ec in self._contexts():
            if ec._is_equivalent(cxt):
                return handle
        return NO_HANDLE

    # -- RTC::RTObject -------------------------------------------------------------
    def get_component_profile(self) -> Any:
        p = self.profile
        properties = {
            "implementation_id": p.type_name,
            "type_name": p.type_name,
            "instance_name": p.instance_name,
            "description": p.description,
            "version": p.version,
            "vendor": p.vendor,
            "category": p.category,
            "activity_type": "PERIODIC",
            "language": "Python",
            "lang_type": "SCRIPT",
            "exec_cxt.periodic.rate": f"{self._owned.rate_hz:g}",
            **self.properties,
        }
        return RTC.ComponentProfile(
            p.instance_name,
            p.type_name,
            p.description,
            p.version,
            p.vendor,
            p.category,
            [port.get_port_profile() for port in self.ports],
            None,
            nvlist(properties),
        )

    def get_ports(self) -> list[Any]:
        return [port.ref for port in self.ports]

    # -- SDOPackage::SDOSystemElement and SDO ------------------------------------
    def get_owned_organizations(self) -> list[Any]:
        return []  # not a composite component

    def get_organizations(self) -> list[Any]:
        return []  # a member of no composite

    def get_sdo_id(self) -> str:
        return self.profile.instance_name

    def get_sdo_type(self) -> str:
        return self.profile.type_name

    def get_device_profile(self) -> Any:
        p = self.profile
        return SDOPackage.DeviceProfile(
            p.category, p.vendor, p.type_name, p.version, []
        )

    def get_service_profiles(self) -> list[Any]:
        return []

    def get_service_profile(self, id: str) -> Any:
        raise SDOPackage.InvalidParameter(f"this component has no SDO service {id!r}")

    def get_sdo_service(self, id: str) -> Any:
        raise SDOPackage.InvalidParameter(f"this component has no SDO service {id!r}")

    def get_configuration(self) -> Any:
        raise SDOPackage.InterfaceNotImplemented(
            "this component has no configuration parameters"
        )

    def get_monitoring(self) -> Any:
        raise SDOPackage.InterfaceNotImplemented("monitoring is not implemented")

    def get_status_list(self) -> list[Any]:
        return []

    def get_status(self, nme: str) -> Any:
        raise SDOPackage.InvalidParameter(f"no status {nme!r}")


# The reference component's names, as an OpenRTM manager would give them.
ARM_COMPONENT_TYPE_NAME = "JaraReferenceArm"
DEFAULT_INSTANCE_NAME = f"{ARM_COMPONENT_TYPE_NAME}0"
DEFAULT_PORT_NAMES = ("manipCommon", "manipMiddle")
_INTERFACE_INSTANCE_NAMES = ("common", "middle")


def arm_component(
    orb: Any,
    common_ref: Any,
    middle_ref: Any,
    cmd_cycle_s: float,
    instance_name: str = DEFAULT_INSTANCE_NAME,
    port_names: tuple[str, str] = DEFAULT_PORT_NAMES,
    key_format: str = "both",
    description: str = "",
    on_exit: Callable[[], None] | None = None,
) -> RTObjectServant:
    """The reference arm as a component: a service port providing the Common
    object and one providing the Middle object (not yet activated)."""
    if len(set(port_names)) != 2 or not all(port_names):
        raise ValueError(f"two different port names are needed, not {port_names}")
    component = RTObjectServant(
        ComponentProfileData(
            instance_name=instance_name,
            type_name=ARM_COMPONENT_TYPE_NAME,
            description=description or "JARA_ARM reference arm (simulated)",
            vendor="jara-conformance",
            category="Manipulator",
        ),
        rate_hz=1.0 / cmd_cycle_s,
        on_exit=on_exit,
    )
    for port_name, interface_name, type_name, ref in zip(
        port_names,
        _INTERFACE_INSTANCE_NAMES,
        (COMMON_TYPE_NAME, MIDDLE_TYPE_NAME),
        (common_ref, middle_ref),
        strict=True,
    ):
        provided = [ProvidedInterface(interface_name, type_name, ref)]
        component.add_port(CorbaPort(port_name, provided, orb, key_format))
    return component
