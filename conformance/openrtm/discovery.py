"""Find an arm the OpenRTM way: naming service, RT component, service ports.

A user knows a component's name, not an IOR. OpenRTM-aist binds components
in a CORBA naming service as ``<host>.host_cxt/<instance>.rtc``; the
component's ``RTC::RTObject`` lists its ports; a service port's profile lists
its interfaces by type name; the object references are handed out only in
the properties of a connector, under ``port.<type>.<instance>`` (OpenRTM 1.x)
or ``<component>.port.<port>.provided.<type>.<instance>`` (2.x).

:func:`attach` goes the whole way for ``jara-conform run --naming --rtc``:
it resolves the component, chooses its ports by interface type (never by
name; a component with several JARA ports needs ``--port NAME``), checks its
execution-context state (and activates it when asked), makes one connector
over the chosen ports and reads both references from it. The returned
:class:`AttachedComponent` removes the connector (and deactivates what it
activated) in :meth:`~AttachedComponent.release`. :func:`discover` lists
every component of a naming service that provides a JARA_ARM interface.
Every failure is a :class:`DiscoveryError`: one clear line, exit 2.
"""

from __future__ import annotations

import contextlib
import ipaddress
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import omniORB
from omniORB import CORBA

from conformance.link.orb import client_orb

COMMON_TYPE_NAME = "JARA_ARM::ManipulatorCommonInterface_Common"
MIDDLE_TYPE_NAME = "JARA_ARM::ManipulatorCommonInterface_Middle"
# The 2012 edition had no module: a port of that type is not this interface.
EDITION_2012_TYPE_NAMES = (
    "ManipulatorCommonInterface_Common",
    "ManipulatorCommonInterface_Middle",
)
DEFAULT_NAMING_PORT = 2809  # OpenRTM's rtm-naming
COMPONENT_KIND = "rtc"
RTOBJECT_REPO_ID = "IDL:omg.org/RTC/RTObject:1.0"
CONNECTOR_NAME = "jara-conformance"
# How deep the naming tree is searched (OpenRTM uses two levels: host, rtc).
MAX_NAMING_DEPTH = 8
BINDINGS_PER_CALL = 100
# How often an execution-context state is read while waiting for a change.
STATE_POLL_INTERVAL_S = 0.01
# How many names an error message lists before it says "…".
LISTED_NAMES_MAX = 10

DISCOVERY_ERROR_KINDS = (
    "usage",
    "naming",
    "not_found",
    "unreachable",
    "not_component",
    "no_jara_port",
    "ambiguous",
    "inactive",
    "error_state",
    "connect",
)
_ROLE_TYPES = {"common": COMMON_TYPE_NAME, "middle": MIDDLE_TYPE_NAME}
_ROLE_WORDS = {"common": "Common", "middle": "Middle"}


class DiscoveryError(Exception):
    """The component cannot be found or used; ``kind`` names why."""

    def __init__(self, kind: str, message: str) -> None:
        if kind not in DISCOVERY_ERROR_KINDS:
            raise ValueError(f"unknown DiscoveryError kind {kind!r}")
        super().__init__(message)
        self.kind = kind
        self.message = message

    def __str__(self) -> str:
        return self.message


def _rtc_stubs() -> tuple[Any, Any]:
    """OpenRTM's stubs from rtctree-aist (loaded with the client ORB)."""
    client_orb()
    from rtctree.rtc import RTC, SDOPackage

    return RTC, SDOPackage


def _listed(names: list[str]) -> str:
    shown = names[:LISTED_NAMES_MAX]
    more = len(names) - len(shown)
    return ", ".join(shown) + (f" and {more} more" if more > 0 else "")


# -- addresses and paths ----------------------------------------------------------


@dataclass(frozen=True)
class NamingAddress:
    """Where a naming service listens."""

    host: str
    port: int

    def __str__(self) -> str:
        shown = f"[{self.host}]" if ":" in self.host else self.host
        return f"{shown}:{self.port}"

    @property
    def corbaloc(self) -> str:
        return f"corbaloc::{self}/NameService"


def parse_naming(text: str) -> NamingAddress:
    """``HOST[:PORT]`` or ``[V6]:PORT``; the port is 2809 when left out."""
    text = (text or "").strip()
    where = f"naming address {text!r}"
    if not text:
        raise DiscoveryError("usage", "the naming address is empty: give HOST:PORT")
    if text.startswith("["):
        host, sep, rest = text[1:].partition("]")
        if not sep or (rest and not rest.startswith(":")):
            raise DiscoveryError("usage", f"{where}: write it as [HOST]:PORT")
        port_text = rest[1:]
    elif text.count(":") > 1:
        try:
            ipaddress.IPv6Address(text)
        except ValueError:
            raise DiscoveryError(
                "usage", f"{where}: write an IPv6 host as [HOST]:PORT"
            ) from None
        return NamingAddress(text, DEFAULT_NAMING_PORT)
    else:
        host, _, port_text = text.partition(":")
    if not host or "/" in host:
        raise DiscoveryError("usage", f"{where}: expected HOST:PORT")
    if not port_text:
        return NamingAddress(host, DEFAULT_NAMING_PORT)
    if not port_text.isdigit() or not 0 < int(port_text) <= 65535:
        raise DiscoveryError("usage", f"{where}: {port_text!r} is not a TCP port")
    return NamingAddress(host, int(port_text))


def _split_element(element: str) -> tuple[str, str]:
    # OpenRTM writes id.kind; a host name may hold dots, a kind never does.
    name, dot, kind = element.rpartition(".")
    return (name, kind) if dot and name else (element, "")


def parse_rtc_path(
    path: str, naming: str | None
) -> tuple[NamingAddress, list[tuple[str, str]]]:
    """The naming service and the name (``[(id, kind), …]``) of ``--rtc``.

    ``host.host_cxt/Arm0.rtc`` is a name inside ``--naming``; rtshell's
    ``/HOST[:PORT]/host.host_cxt/Arm0.rtc`` also names the naming service,
    so ``--naming`` may then be left out (and must agree when given). The
    last element's kind defaults to ``rtc``.
    """
    text = (path or "").strip()
    if not text:
        raise DiscoveryError("usage", "--rtc is empty: give the component's path")
    given = parse_naming(naming) if naming else None
    if text.startswith("/"):
        head, _, rest = text[1:].partition("/")
        address = parse_naming(head)
        if given is not None and given != address:
            raise DiscoveryError(
                "usage",
                f"--rtc {text!r} names the naming service {address}, but "
                f"--naming says {given}",
            )
        text = rest
    elif given is None:
        raise DiscoveryError(
            "usage",
            f"--rtc {text!r} needs --naming HOST:PORT (or write the path as "
            "/HOST:PORT/host.host_cxt/NAME.rtc)",
        )
    else:
        address = given
    elements = [e for e in text.split("/") if e]
    if not elements:
        raise DiscoveryError("usage", f"--rtc {path!r} names no component")
    name = [_split_element(e) for e in elements]
    if not name[-1][1]:
        name[-1] = (name[-1][0], COMPONENT_KIND)
    return address, name


def name_text(name: list[tuple[str, str]]) -> str:
    return "/".join(f"{i}.{k}" if k else i for i, k in name)


# -- talking to the naming service and the component ------------------------------


def _bounded(obj: Any, deadline_s: float) -> Any:
    if obj is not None:
        omniORB.setClientCallTimeout(obj, max(1, round(deadline_s * 1000)))
    return obj


def _is_timeout(exc: CORBA.SystemException) -> bool:
    return isinstance(exc, CORBA.TIMEOUT) or (
        isinstance(exc, CORBA.TRANSIENT) and exc.minor == omniORB.TRANSIENT_CallTimedout
    )


def _naming_down(address: NamingAddress, exc: CORBA.SystemException) -> DiscoveryError:
    if _is_timeout(exc):
        return DiscoveryError(
            "naming", f"the naming service at {address} did not answer in time"
        )
    return DiscoveryError(
        "naming",
        f"the naming service at {address} cannot be reached "
        f"(CORBA.{type(exc).__name__}): is a naming service (omniNames) running "
        "there?",
    )


class NamingBrowser:
    """Resolve and walk one naming service, every call under the deadline."""

    def __init__(self, address: NamingAddress, deadline_s: float) -> None:
        import CosNaming

        self.address = address
        self.deadline_s = deadline_s
        orb = client_orb()
        root = orb.string_to_object(address.corbaloc)
        self._root = _bounded(
            root._unchecked_narrow(CosNaming.NamingContext), deadline_s
        )

    def resolve(self, name: list[tuple[str, str]]) -> Any | None:
        """The object bound under ``name``, or None when nothing is."""
        import CosNaming

        components = [CosNaming.NameComponent(i, k) for i, k in name]
        try:
            return _bounded(self._root.resolve(components), self.deadline_s)
        except (CosNaming.NamingContext.NotFound, CosNaming.NamingContext.InvalidName):
            return None
        except CosNaming.NamingContext.CannotProceed:
            return None
        except CORBA.SystemException as exc:
            raise _naming_down(self.address, exc) from None

    def _bindings(self, context: Any) -> list[Any]:
        found, iterator = context.list(BINDINGS_PER_CALL)
        found = list(found)
        if iterator is not None:
            _bounded(iterator, self.deadline_s)
            try:
                more = True
                while more:
                    more, batch = iterator.next_n(BINDINGS_PER_CALL)
                    found += list(batch)
            finally:
                with contextlib.suppress(CORBA.SystemException):
                    iterator.destroy()
        return found

    def components(self) -> list[tuple[list[tuple[str, str]], Any]]:
        """Every object of kind ``rtc`` in the tree: ``(name, reference)``."""
        import CosNaming

        out: list[tuple[list[tuple[str, str]], Any]] = []

        def walk(context: Any, prefix: list[tuple[str, str]], depth: int) -> None:
            for binding in self._bindings(context):
                part = binding.binding_name[0]
                name = prefix + [(part.id, part.kind)]
                if binding.binding_type == CosNaming.ncontext:
                    if depth < MAX_NAMING_DEPTH:
                        child = context.resolve(binding.binding_name)
                        child = _bounded(
                            child._unchecked_narrow(CosNaming.NamingContext),
                            self.deadline_s,
                        )
                        walk(child, name, depth + 1)
                elif part.kind == COMPONENT_KIND:
                    obj = context.resolve(binding.binding_name)
                    out.append((name, _bounded(obj, self.deadline_s)))

        try:
            walk(self._root, [], 1)
        except CORBA.SystemException as exc:
            raise _naming_down(self.address, exc) from None
        return out


def normal_type_name(type_name: str) -> str:
    """``JARA_ARM::X`` for ``JARA_ARM::X``, ``::JARA_ARM::X`` or the
    repository id ``IDL:JARA_ARM/X:1.0`` (components write either)."""
    text = type_name.strip()
    if text.startswith("IDL:"):
        text = text[4:].rsplit(":", 1)[0].replace("/", "::")
    return text.lstrip(":")


@dataclass(frozen=True)
class InterfaceInfo:
    instance_name: str
    type_name: str
    provided: bool

    @property
    def role(self) -> str | None:
        """``common`` / ``middle`` for a provided JARA interface, else None."""
        if not self.provided:
            return None
        for role, type_name in _ROLE_TYPES.items():
            if normal_type_name(self.type_name) == type_name:
                return role
        return None

    @property
    def is_2012_edition(self) -> bool:
        return normal_type_name(self.type_name) in EDITION_2012_TYPE_NAMES


@dataclass
class PortInfo:
    name: str  # as the port says, often <component>.<port>
    short_name: str  # without the component's prefix, as rtshell shows it
    port_type: str
    interfaces: list[InterfaceInfo]
    ref: Any = field(repr=False, default=None)

    def provided(self, role: str) -> InterfaceInfo | None:
        for interface in self.interfaces:
            if interface.role == role:
                return interface
        return None

    @property
    def is_jara(self) -> bool:
        return any(i.role for i in self.interfaces)


@dataclass
class ComponentInfo:
    path: str  # rtshell's form, /HOST:PORT/host.host_cxt/NAME.rtc
    instance_name: str
    type_name: str
    state: str  # ACTIVE, INACTIVE, ERROR, CREATED, or NO_CONTEXT
    ports: list[PortInfo]
    ref: Any = field(repr=False, default=None)
    contexts: list[Any] = field(repr=False, default_factory=list)

    @property
    def jara_ports(self) -> list[PortInfo]:
        return [p for p in self.ports if p.is_jara]


def _strings(nvlist: list[Any]) -> dict[str, Any]:
    out = {}
    for item in nvlist:
        try:
            out[item.name] = item.value.value()
        except Exception:  # a value of a type this process has no stub for
            out[item.name] = None
    return out


def _state_of(rtobj: Any, contexts: list[Any]) -> str:
    """The merged state, as rtctree merges it: ERROR > ACTIVE > INACTIVE."""
    RTC, _ = _rtc_stubs()
    if not contexts:
        return "NO_CONTEXT"
    states = [ec.get_component_state(rtobj) for ec in contexts]
    for state, text in (
        (RTC.ERROR_STATE, "ERROR"),
        (RTC.ACTIVE_STATE, "ACTIVE"),
        (RTC.INACTIVE_STATE, "INACTIVE"),
    ):
        if state in states:
            return text
    return "CREATED"


def describe(obj: Any, path: str, deadline_s: float) -> ComponentInfo:
    """Read a component's profile, ports and state (raises DiscoveryError)."""
    RTC, _ = _rtc_stubs()
    try:
        if not obj._is_a(RTOBJECT_REPO_ID):
            raise DiscoveryError(
                "not_component", f"{path} is not an RT component (RTC::RTObject)"
            )
        rtobj = _bounded(obj._unchecked_narrow(RTC.RTObject), deadline_s)
        profile = rtobj.get_component_profile()
        ports = []
        for port_ref in rtobj.get_ports():
            port_ref = _bounded(port_ref, deadline_s)
            pp = port_ref.get_port_profile()
            short = pp.name
            if short.startswith(profile.instance_name + "."):
                short = short[len(profile.instance_name) + 1 :]
            ports.append(
                PortInfo(
                    name=pp.name,
                    short_name=short,
                    port_type=str(
                        _strings(pp.properties).get("port.port_type", "") or ""
                    ),
                    interfaces=[
                        InterfaceInfo(
                            i.instance_name, i.type_name, i.polarity == RTC.PROVIDED
                        )
                        for i in pp.interfaces
                    ],
                    ref=port_ref,
                )
            )
        contexts = [_bounded(ec, deadline_s) for ec in rtobj.get_owned_contexts()]
        if not contexts:
            contexts = [
                _bounded(ec, deadline_s) for ec in rtobj.get_participating_contexts()
            ]
        state = _state_of(rtobj, contexts)
    except CORBA.SystemException as exc:
        if _is_timeout(exc):
            why = "did not answer in time"
        elif isinstance(exc, (CORBA.TRANSIENT, CORBA.OBJECT_NOT_EXIST)):
            why = (
                "does not answer: its name is bound, but the component is gone "
                "(a stale binding of a component that exited?)"
            )
        else:
            why = f"answered with CORBA.{type(exc).__name__}"
        raise DiscoveryError("unreachable", f"the component {path} {why}") from None
    return ComponentInfo(
        path=path,
        instance_name=profile.instance_name,
        type_name=profile.type_name,
        state=state,
        ports=ports,
        ref=rtobj,
        contexts=contexts,
    )


# -- choosing ports ---------------------------------------------------------------


def _pair_key(port_name: str) -> str:
    # rightManipCommon ~ rightManipMiddle: the name without its last role word.
    lowered = port_name.lower()
    for word in ("common", "middle"):
        at = lowered.rfind(word)
        if at >= 0:
            return lowered[:at] + lowered[at + len(word) :]
    return lowered


@dataclass
class PortChoice:
    """The chosen ports: Common always, Middle when the component has it."""

    common: tuple[PortInfo, InterfaceInfo]
    middle: tuple[PortInfo, InterfaceInfo] | None

    @property
    def ports(self) -> list[PortInfo]:
        """The distinct ports of the choice, Common's first."""
        out = [self.common[0]]
        if self.middle is not None and self.middle[0] is not self.common[0]:
            out.append(self.middle[0])
        return out

    def describe(self) -> str:
        text = f"port {self.common[0].short_name} (Common)"
        if self.middle is None:
            return text + ", no Middle port"
        if self.middle[0] is self.common[0]:
            return f"port {self.common[0].short_name} (Common and Middle)"
        return text + f" and port {self.middle[0].short_name} (Middle)"


def _port_list(info: ComponentInfo) -> str:
    parts = []
    for port in info.jara_ports:
        roles = [_ROLE_WORDS[r] for r in ("common", "middle") if port.provided(r)]
        parts.append(f"{port.short_name} ({'+'.join(roles)})")
    return ", ".join(parts)


def _find_port(info: ComponentInfo, name: str) -> PortInfo:
    for port in info.ports:
        if name in (port.short_name, port.name):
            if not port.is_jara:
                raise DiscoveryError(
                    "no_jara_port",
                    f"--port {name}: that port of {info.path} provides no JARA_ARM "
                    f"interface; its JARA ports are: {_port_list(info) or 'none'}",
                )
            return port
    raise DiscoveryError(
        "not_found",
        f"--port {name}: {info.path} has no such port; its JARA ports are: "
        f"{_port_list(info) or 'none'}",
    )


def _counterpart(
    info: ComponentInfo, chosen: PortInfo, role: str
) -> tuple[PortInfo, InterfaceInfo] | None:
    """The port providing ``role`` that goes with ``chosen``: the same port,
    else the one whose name differs only by Common/Middle, else the only one."""
    own = chosen.provided(role)
    if own is not None:
        return chosen, own
    candidates = [p for p in info.ports if p.provided(role)]
    if not candidates:
        return None
    named = [
        p for p in candidates if _pair_key(p.short_name) == _pair_key(chosen.short_name)
    ]
    if len(named) == 1:
        return named[0], named[0].provided(role)  # type: ignore[return-value]
    if len(candidates) == 1:
        return candidates[0], candidates[0].provided(role)  # type: ignore[return-value]
    raise DiscoveryError(
        "ambiguous",
        f"{info.path}: several ports provide {_ROLE_TYPES[role]} and none is "
        f"named like {chosen.short_name}: {_port_list(info)}; choose with "
        f"--port NAME",
    )


def choose_ports(info: ComponentInfo, port_name: str | None = None) -> PortChoice:
    """Choose the Common port (and its Middle) by interface type.

    Without ``port_name`` the component must have exactly one port providing
    the Common interface; with it, that port (Common or Middle) is the
    choice and its counterpart is matched by name.
    """
    if not info.jara_ports:
        old = [
            p.short_name
            for p in info.ports
            if any(i.is_2012_edition and i.provided for i in p.interfaces)
        ]
        if old:
            raise DiscoveryError(
                "no_jara_port",
                f"{info.path} provides only the 2012 edition of the interface "
                f"(ports {', '.join(old)}: no JARA_ARM module), not this one",
            )
        ports = ", ".join(f"{p.short_name} ({p.port_type or '?'})" for p in info.ports)
        raise DiscoveryError(
            "no_jara_port",
            f"{info.path} provides no JARA_ARM interface (its ports: "
            f"{ports or 'none'})",
        )
    if port_name:
        chosen = _find_port(info, port_name)
    else:
        commons = [p for p in info.ports if p.provided("common")]
        if len(commons) > 1:
            raise DiscoveryError(
                "ambiguous",
                f"{info.path} has several JARA ports: {_port_list(info)}; choose "
                f"one with --port NAME",
            )
        if not commons:
            raise DiscoveryError(
                "no_jara_port",
                f"{info.path} provides {MIDDLE_TYPE_NAME} but no {COMMON_TYPE_NAME} "
                f"(ports: {_port_list(info)}); the suite needs the Common interface",
            )
        chosen = commons[0]
    common = _counterpart(info, chosen, "common")
    if common is None:
        raise DiscoveryError(
            "no_jara_port",
            f"{info.path} provides no {COMMON_TYPE_NAME} to go with port "
            f"{chosen.short_name}; the suite needs the Common interface",
        )
    return PortChoice(common=common, middle=_counterpart(info, common[0], "middle"))


# -- the connector ----------------------------------------------------------------


def connector_keys(
    component_instance: str, port: PortInfo, interface: InterfaceInfo
) -> list[str]:
    """Where a connector holds the reference: 2.x's key, then 1.x's."""
    descriptor = f"{interface.type_name}.{interface.instance_name}"
    prefix = component_instance + "."
    rest = port.name[len(prefix) :] if port.name.startswith(prefix) else port.name
    return [
        f"{component_instance}.port.{rest}.provided.{descriptor}",
        f"port.{descriptor}",
    ]


def reference_from_properties(
    properties: dict[str, Any],
    component_instance: str,
    port: PortInfo,
    interface: InterfaceInfo,
) -> str | None:
    """The stringified reference of ``interface`` in a connector's properties,
    under either key format (a value may be a string or an object)."""
    keys = connector_keys(component_instance, port, interface)
    value = next((properties[k] for k in keys if k in properties), None)
    if value is None:
        # A component named otherwise: the 2.x suffix alone identifies it.
        suffix = f".provided.{interface.type_name}.{interface.instance_name}"
        found = [v for k, v in properties.items() if k.endswith(suffix)]
        value = found[0] if len(found) == 1 else None
    if isinstance(value, CORBA.Object):
        return client_orb().object_to_string(value)
    if isinstance(value, str) and value.strip():
        return value.strip()
    return None


@dataclass
class Connector:
    """A connector the suite made; ``remove()`` takes it away."""

    connector_id: str
    ports: list[PortInfo]
    properties: dict[str, Any]

    def remove(self) -> str | None:
        """Disconnect; returns a warning, or None when it went well."""
        RTC, _ = _rtc_stubs()
        try:
            code = self.ports[0].ref.disconnect(self.connector_id)
        except CORBA.SystemException as exc:
            return (
                f"the connector {self.connector_id} could not be removed "
                f"(CORBA.{type(exc).__name__})"
            )
        if code != RTC.RTC_OK:
            return f"removing the connector {self.connector_id} answered {code}"
        return None


def connect(info: ComponentInfo, choice: PortChoice) -> Connector:
    """Make one connector over the chosen ports and return it."""
    RTC, _ = _rtc_stubs()
    ports = choice.ports
    profile = RTC.ConnectorProfile(CONNECTOR_NAME, "", [p.ref for p in ports], [])
    try:
        code, profile = ports[0].ref.connect(profile)
    except CORBA.SystemException as exc:
        raise DiscoveryError(
            "connect",
            f"{info.path}: connecting port {ports[0].short_name} failed "
            f"(CORBA.{type(exc).__name__})",
        ) from None
    if code != RTC.RTC_OK:
        raise DiscoveryError(
            "connect",
            f"{info.path}: port {ports[0].short_name} refused the connector ({code})",
        )
    return Connector(profile.connector_id, ports, _strings(profile.properties))


# -- the execution context ----------------------------------------------------------


def _wait_state(info: ComponentInfo, wanted: str, deadline_s: float) -> str:
    limit = time.monotonic() + deadline_s
    while True:
        state = _state_of(info.ref, info.contexts)
        if state == wanted or time.monotonic() > limit:
            return state
        time.sleep(STATE_POLL_INTERVAL_S)


def activate(info: ComponentInfo, deadline_s: float) -> Any:
    """Activate an INACTIVE component in its first context; returns that context."""
    RTC, _ = _rtc_stubs()
    ec = info.contexts[0]
    code = ec.activate_component(info.ref)
    if code != RTC.RTC_OK:
        raise DiscoveryError(
            "inactive", f"{info.path}: activating it was refused ({code})"
        )
    state = _wait_state(info, "ACTIVE", deadline_s)
    if state != "ACTIVE":
        raise DiscoveryError(
            "inactive",
            f"{info.path}: still {state} {deadline_s:g} s after it was activated",
        )
    return ec


def deactivate(info: ComponentInfo, ec: Any, deadline_s: float) -> str | None:
    """Deactivate again; returns a warning, or None when it went well."""
    RTC, _ = _rtc_stubs()
    try:
        code = ec.deactivate_component(info.ref)
        state = _wait_state(info, "INACTIVE", deadline_s)
    except CORBA.SystemException as exc:
        return f"{info.path} could not be deactivated (CORBA.{type(exc).__name__})"
    if code != RTC.RTC_OK or state != "INACTIVE":
        return f"{info.path}: deactivating it answered {code}; it is {state}"
    return None


# -- the whole way --------------------------------------------------------------------


def _rtshell_path(address: NamingAddress, name: list[tuple[str, str]]) -> str:
    return f"/{address}/{name_text(name)}"


def find_component(
    address: NamingAddress, name: list[tuple[str, str]], deadline_s: float
) -> tuple[list[tuple[str, str]], Any]:
    """Resolve ``name``; a bare ``NAME.rtc`` is also searched for in every
    context (OpenRTM puts it under its host's context)."""
    browser = NamingBrowser(address, deadline_s)
    obj = browser.resolve(name)
    if obj is not None:
        return name, obj
    everything = browser.components()
    if len(name) == 1:
        matches = [(n, o) for n, o in everything if n[-1] == name[0]]
        if len(matches) == 1:
            return matches[0]
        if matches:
            paths = [_rtshell_path(address, n) for n, _ in matches]
            raise DiscoveryError(
                "ambiguous",
                f"{name_text(name)} is bound more than once at {address}: "
                f"{_listed(paths)}; give the whole path",
            )
    held = [name_text(n) for n, _ in everything]
    raise DiscoveryError(
        "not_found",
        f"no component {name_text(name)} in the naming service at {address} "
        f"(it holds: {_listed(held) if held else 'no component'})",
    )


@dataclass
class AttachedComponent:
    """The arm found by name: both references, and what to undo after the run."""

    info: ComponentInfo
    choice: PortChoice
    connector: Connector
    common_ref: str
    middle_ref: str | None
    target_args: tuple[str, ...]
    deadline_s: float
    activated_in: Any = field(repr=False, default=None)
    released: bool = False

    def describe(self) -> str:
        return (
            f"RT component {self.info.path} ({self.info.type_name}, "
            f"{self.info.state.lower()}): {self.choice.describe()}"
        )

    def release(self) -> list[str]:
        """Remove the connector, deactivate what was activated; the warnings."""
        if self.released:
            return []
        self.released = True
        warnings = [w for w in [self.connector.remove()] if w]
        if self.activated_in is not None:
            warning = deactivate(self.info, self.activated_in, self.deadline_s)
            if warning:
                warnings.append(warning)
        return warnings


def attach(
    naming: str | None,
    rtc_path: str,
    port_name: str | None,
    activate_it: bool,
    deadline_s: float,
    say: Callable[[str], None] = lambda _line: None,
) -> AttachedComponent:
    """Find the component, choose its ports, check (or make) it ACTIVE, and
    obtain both references through one connector."""
    address, name = parse_rtc_path(rtc_path, naming)
    name, obj = find_component(address, name, deadline_s)
    path = _rtshell_path(address, name)
    info = describe(_bounded(obj, deadline_s), path, deadline_s)
    choice = choose_ports(info, port_name)
    activated_in = None
    if info.state == "ERROR":
        raise DiscoveryError(
            "error_state",
            f"{path} is in the ERROR state: reset it first (rtreset {path}); the "
            "suite does not reset a component that failed",
        )
    if info.state in ("INACTIVE", "CREATED"):
        if not activate_it:
            raise DiscoveryError(
                "inactive",
                f"{path} is {info.state} in its execution context: activate it "
                f"(rtact {path}) or run with --activate",
            )
        say(f"activating {path}")
        activated_in = activate(info, deadline_s)
        info.state = "ACTIVE"
    try:
        connector = connect(info, choice)
        refs = {}
        for role, picked in (("common", choice.common), ("middle", choice.middle)):
            if picked is None:
                continue
            ref = reference_from_properties(
                connector.properties, info.instance_name, *picked
            )
            if ref is None:
                connector.remove()
                raise DiscoveryError(
                    "connect",
                    f"{path}: the connector over port {picked[0].short_name} holds "
                    f"no reference of {picked[1].type_name} (looked for "
                    f"{' and '.join(connector_keys(info.instance_name, *picked))})",
                )
            refs[role] = ref
    except DiscoveryError:
        if activated_in is not None:
            deactivate(info, activated_in, deadline_s)
        raise
    target_args: tuple[str, ...] = ("--rtc", path)
    if port_name:
        target_args += ("--port", port_name)
    if activate_it:
        target_args += ("--activate",)
    return AttachedComponent(
        info=info,
        choice=choice,
        connector=connector,
        common_ref=refs["common"],
        middle_ref=refs.get("middle"),
        target_args=target_args,
        deadline_s=deadline_s,
        activated_in=activated_in,
    )


def discover(
    naming: str, deadline_s: float
) -> tuple[list[ComponentInfo], list[str], int]:
    """The components providing a JARA_ARM interface, the names that could
    not be read (with why), and how many components there are in all."""
    address = parse_naming(naming)
    found, problems = [], []
    everything = NamingBrowser(address, deadline_s).components()
    for name, obj in everything:
        path = _rtshell_path(address, name)
        try:
            info = describe(obj, path, deadline_s)
        except DiscoveryError as exc:
            problems.append(exc.message)
            continue
        if info.jara_ports:
            found.append(info)
    return found, problems, len(everything)


def format_component(info: ComponentInfo) -> list[str]:
    """``PATH  STATE  TYPE`` and one indented line per port."""
    lines = [f"{info.path}  {info.state}  {info.type_name}"]
    for port in info.ports:
        if not port.interfaces:
            lines.append(f"  {port.short_name}  {port.port_type or 'Port'}")
        for i in port.interfaces:
            how = "provides" if i.provided else "requires"
            note = "  (2012 edition)" if i.is_2012_edition else ""
            lines.append(
                f"  {port.short_name}  {how} {i.type_name} ({i.instance_name}){note}"
            )
    return lines
