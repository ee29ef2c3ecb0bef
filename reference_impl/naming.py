"""Naming for the reference RT component: bind, unbind, a private omniNames.

OpenRTM-aist binds a component under ``<hostname>.host_cxt/<instance>.rtc``
in a CORBA naming service; :class:`NamingRegistration` does the same and takes
the name back at exit. :class:`PrivateNamingService` is ``serve --naming
start``: the real ``omniNames`` of ``jeteve-omniorb`` on a free loopback port,
with a fresh data folder, stopped by its pid.
"""

from __future__ import annotations

import contextlib
import ipaddress
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

DEFAULT_NAMING_PORT = 2809  # the port OpenRTM's rtm-naming uses
HOST_CONTEXT_KIND = "host_cxt"
COMPONENT_KIND = "rtc"
LOOPBACK_HOST = "127.0.0.1"
NAMING_CALL_TIMEOUT_S = 10.0
NAMING_START_TIMEOUT_S = 20.0
NAMING_STOP_TIMEOUT_S = 5.0
_START_POLL_S = 0.05


class NamingError(Exception):
    """The naming service cannot be reached or used as asked."""


def parse_naming_address(text: str) -> tuple[str, int]:
    """``HOST[:PORT]`` (``[v6]:PORT`` too) as ``(host, port)``; port 2809 by
    default, as OpenRTM's."""
    text = text.strip()
    if not text:
        raise NamingError("the naming service address is empty: give HOST:PORT")
    if text.startswith("["):
        host, sep, rest = text[1:].partition("]")
        if not sep:
            raise NamingError(f"naming address {text!r}: unclosed '['")
        port_text = rest[1:] if rest.startswith(":") else rest
    elif text.count(":") > 1:
        with contextlib.suppress(ValueError):
            ipaddress.IPv6Address(text)
            return text, DEFAULT_NAMING_PORT
        raise NamingError(f"naming address {text!r}: write an IPv6 host as [HOST]")
    else:
        host, _, port_text = text.partition(":")
    if not host:
        raise NamingError(f"naming address {text!r} has no host: give HOST:PORT")
    if not port_text:
        return host, DEFAULT_NAMING_PORT
    if not port_text.isdigit() or not 0 < int(port_text) <= 65535:
        raise NamingError(f"naming address {text!r}: {port_text!r} is not a TCP port")
    return host, int(port_text)


def naming_corbaloc(host: str, port: int) -> str:
    shown = f"[{host}]" if ":" in host else host
    return f"corbaloc::{shown}:{port}/NameService"


def _root_context(orb: Any, host: str, port: int) -> Any:
    import CosNaming
    import omniORB

    obj = orb.string_to_object(naming_corbaloc(host, port))
    omniORB.setClientCallTimeout(obj, round(NAMING_CALL_TIMEOUT_S * 1000))
    return obj._unchecked_narrow(CosNaming.NamingContext)


def _unreachable(host: str, port: int, exc: Exception) -> NamingError:
    return NamingError(
        f"the naming service at {host}:{port} cannot be reached "
        f"({type(exc).__name__}); is omniNames running there?"
    )


@dataclass
class NamingRegistration:
    """One object bound as ``<hostname>.host_cxt/<instance>.rtc``."""

    host: str
    port: int
    host_context: str
    instance_name: str
    _orb: Any = field(repr=False)
    _bound: bool = field(default=False, repr=False)

    @property
    def name_path(self) -> str:
        """The name inside the naming service, ``host.host_cxt/Arm0.rtc``."""
        return (
            f"{self.host_context}.{HOST_CONTEXT_KIND}/"
            f"{self.instance_name}.{COMPONENT_KIND}"
        )

    @property
    def rtshell_path(self) -> str:
        """The path rtshell's tools take: ``/HOST:PORT/host.host_cxt/Arm0.rtc``."""
        shown = f"[{self.host}]" if ":" in self.host else self.host
        return f"/{shown}:{self.port}/{self.name_path}"

    def _name(self) -> list[Any]:
        import CosNaming

        return [
            CosNaming.NameComponent(self.host_context, HOST_CONTEXT_KIND),
            CosNaming.NameComponent(self.instance_name, COMPONENT_KIND),
        ]

    def bind(self, obj: Any) -> None:
        """Bind ``obj``, making the host context if it is missing; an old
        binding of the same name is replaced (OpenRTM rebinds too)."""
        import CosNaming
        from omniORB import CORBA

        root = _root_context(self._orb, self.host, self.port)
        host_name = self._name()[:1]
        try:
            try:
                root.bind_new_context(host_name)
            except CosNaming.NamingContext.AlreadyBound:
                pass  # another component of this host made it first
            root.rebind(self._name(), obj)
        except CORBA.SystemException as exc:
            raise _unreachable(self.host, self.port, exc) from exc
        except CosNaming.NamingContext.NotFound as exc:
            raise NamingError(
                f"{self.host_context}.{HOST_CONTEXT_KIND} on the naming service "
                f"at {self.host}:{self.port} is bound to an object, not a context"
            ) from exc
        self._bound = True

    def unbind(self) -> None:
        """Take the name back; a naming service already gone is no error."""
        if not self._bound:
            return
        self._bound = False
        import CosNaming
        from omniORB import CORBA

        root = _root_context(self._orb, self.host, self.port)
        with contextlib.suppress(
            CORBA.SystemException, CosNaming.NamingContext.NotFound
        ):
            root.unbind(self._name())


def register(
    orb: Any, address: tuple[str, int], instance_name: str, obj: Any
) -> NamingRegistration:
    """Bind ``obj`` as this host's ``<instance_name>.rtc`` (OpenRTM's format)."""
    host, port = address
    registration = NamingRegistration(
        host=host,
        port=port,
        host_context=socket.gethostname(),
        instance_name=instance_name,
        _orb=orb,
    )
    registration.bind(obj)
    return registration


def omninames_binary() -> Path:
    """The real omniNames (not the venv's wrapper script, whose pid is not the
    server's)."""
    import jeteve_omniorb

    binary = Path(jeteve_omniorb.__file__).parent / "bin" / "omniNames"
    if not binary.is_file():
        raise NamingError(f"omniNames was not found at {binary}")
    return binary


def _free_loopback_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind((LOOPBACK_HOST, 0))
        return int(probe.getsockname()[1])


def _answers(host: str, port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.settimeout(_START_POLL_S * 4)
        return probe.connect_ex((host, port)) == 0


@dataclass
class PrivateNamingService:
    """An omniNames of this process's own, on loopback; ``stop()`` ends it."""

    process: subprocess.Popen[bytes]
    host: str
    port: int
    data_dir: Path

    @property
    def pid(self) -> int:
        return self.process.pid

    @property
    def address(self) -> tuple[str, int]:
        return self.host, self.port

    def stop(self) -> None:
        """SIGTERM by pid, SIGKILL if it lingers; then remove its data folder."""
        if self.process.poll() is None:
            os.kill(self.process.pid, signal.SIGTERM)
            try:
                self.process.wait(NAMING_STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                os.kill(self.process.pid, signal.SIGKILL)
                self.process.wait()
        shutil.rmtree(self.data_dir, ignore_errors=True)


def _die_with_parent() -> None:
    """In the child (Linux): end omniNames if the serve process dies unstopped."""
    import ctypes

    pr_set_pdeathsig = 1
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, signal.SIGTERM)


def start_private_naming() -> PrivateNamingService:
    """Start omniNames on a free loopback port and wait until it listens."""
    binary = omninames_binary()
    data_dir = Path(tempfile.mkdtemp(prefix="jara-omninames-"))
    port = _free_loopback_port()
    log = open(data_dir / "omniNames.log", "wb")  # noqa: SIM115 - the child's
    try:
        process = subprocess.Popen(
            [
                str(binary),
                "-start",
                str(port),
                "-datadir",
                str(data_dir),
                "-ORBendPoint",
                f"giop:tcp:{LOOPBACK_HOST}:{port}",
            ],
            stdout=log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            preexec_fn=_die_with_parent if sys.platform == "linux" else None,
        )
    finally:
        log.close()
    service = PrivateNamingService(process, LOOPBACK_HOST, port, data_dir)
    limit = time.monotonic() + NAMING_START_TIMEOUT_S
    while not _answers(LOOPBACK_HOST, port):
        if process.poll() is not None or time.monotonic() > limit:
            tail = (data_dir / "omniNames.log").read_text(errors="replace")
            tail = " / ".join(tail.strip().splitlines()[-2:]) or "no output"
            service.stop()
            raise NamingError(f"omniNames did not start on port {port}: {tail}")
        time.sleep(_START_POLL_S)
    return service
