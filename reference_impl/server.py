"""The ``serve`` program: ORB, POA, corbaloc keys and the process's life.

``serve_in_process`` builds one simulated arm (model, kinematics, engine),
activates its Common and Middle servants in omniORB's INS POA under fixed keys
(so ``corbaloc::HOST:PORT/KEY`` reaches them) and returns a handle; ``main`` is
the command line around it (``python -m reference_impl``, ``jara-conform
serve``), which prints and writes the two reference lines and runs until
SIGINT or SIGTERM.
"""

from __future__ import annotations

import argparse
import ipaddress
import logging
import os
import signal
import socket
import sys
import tempfile
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NoReturn

import jara_idl.ior

COMMON_KEY = "JARA_ARM_Common"
MIDDLE_KEY = "JARA_ARM_Middle"
LOOPBACK_HOST = "127.0.0.1"
DEFAULT_CMD_CYCLE_MS = 2.0
MIN_CMD_CYCLE_MS = 1.0
MAX_CMD_CYCLE_MS = 10.0
DEFAULT_QUEUE_DEPTH = 8
# Bounds of the benign options (reference_impl.engine.ArmOptions): beyond
# them an option is a typo, not an arm.
MAX_FEEDBACK_NOISE_RAD = 0.01
MAX_ACK_LATENCY_MS = 1000.0
MAX_STATE_LAG_CYCLES = 100
MAX_SEED = 2**32 - 1
PROG = "jara-conform serve"  # what a user types; it runs python -m reference_impl
EXIT_USAGE = 2
# TAG_INTERNET_IOP: the IIOP profile of an IOR, which holds host and port.

log = logging.getLogger(__name__)


class ServeError(Exception):
    """The arm cannot be served as asked (bad option, port in use, ...)."""


@dataclass
class ServerHandle:
    """A served arm: its references, its engine, and how to stop it."""

    orb: Any
    engine: Any
    common_ref: Any
    middle_ref: Any
    common_url: str
    middle_url: str
    host: str
    port: int
    _poa: Any = field(repr=False)
    _owns_orb: bool = field(repr=False, default=False)
    _stopped: bool = field(repr=False, default=False)
    # A servo-level arm (--servo): its ServoLevel, and no Middle object.
    servo_level: Any = field(repr=False, default=None)

    def lines(self) -> str:
        """The lines the serve program prints and writes (no middle line for
        a servo-level arm)."""
        if self.servo_level is not None:
            return f"common: {self.common_url}\n"
        return f"common: {self.common_url}\nmiddle: {self.middle_url}\n"

    def shutdown(self) -> None:
        """Stop the simulated motion, withdraw both objects, end an owned ORB."""
        if self._stopped:
            return
        self._stopped = True
        self.engine.shutdown()
        for key in (COMMON_KEY, MIDDLE_KEY):
            try:
                self._poa.deactivate_object(key.encode())
            except Exception:  # already gone: nothing left to withdraw
                pass
        if self._owns_orb:
            self.orb.shutdown(True)
            self.orb.destroy()


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _endpoint(host: str, port: int) -> str:
    if host in ("", "0.0.0.0"):
        return f"giop:tcp::{port or ''}"
    if ":" in host:
        return f"giop:tcp:[{host}]:{port or ''}"
    return f"giop:tcp:{host}:{port or ''}"


def _check_port_free(host: str, port: int) -> None:
    """Refuse a port in use before the ORB tries it (its own log is noisy)."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    probe = socket.socket(family, socket.SOCK_STREAM)
    try:
        # Same option as omniORB's listener, so a port in TIME_WAIT still passes.
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        probe.bind((host if host != "0.0.0.0" else "", port))
    except OSError as exc:
        raise ServeError(
            f"cannot listen on {host} port {port}: {exc.strerror}"
        ) from exc
    finally:
        probe.close()


def iiop_address(ior: str) -> tuple[str, int]:
    """The (host, port) of the IIOP profile of a stringified ``IOR:``."""
    address = jara_idl.ior.iiop_address(ior)
    if address is None:
        raise ServeError("the ORB published no IIOP address")
    return address


def _corbaloc(host: str, port: int, key: str) -> str:
    shown = f"[{host}]" if ":" in host else host
    return f"corbaloc::{shown}:{port}/{key}"


def _validate_options(
    feedback_noise_rad: float, ack_latency_ms: float, state_lag_cycles: int, seed: int
) -> None:
    import math

    if not (math.isfinite(feedback_noise_rad) and 0 <= feedback_noise_rad):
        raise ServeError(
            f"--feedback-noise-rad {feedback_noise_rad:g} must be a finite number >= 0"
        )
    if feedback_noise_rad > MAX_FEEDBACK_NOISE_RAD:
        raise ServeError(
            f"--feedback-noise-rad {feedback_noise_rad:g} is above "
            f"{MAX_FEEDBACK_NOISE_RAD:g} rad"
        )
    if not (
        math.isfinite(ack_latency_ms) and 0 <= ack_latency_ms <= MAX_ACK_LATENCY_MS
    ):
        raise ServeError(
            f"--ack-latency-ms {ack_latency_ms:g} is outside 0 to "
            f"{MAX_ACK_LATENCY_MS:g} ms"
        )
    if not 0 <= state_lag_cycles <= MAX_STATE_LAG_CYCLES:
        raise ServeError(
            f"--state-lag-cycles {state_lag_cycles} is outside 0 to "
            f"{MAX_STATE_LAG_CYCLES}"
        )
    if not 0 <= seed <= MAX_SEED:
        raise ServeError(f"--seed {seed} is outside 0 to {MAX_SEED}")


def _validate(model: str, cmd_cycle_ms: float, queue_depth: int, port: int) -> None:
    from reference_impl.models import MODEL_NAMES

    if model not in MODEL_NAMES:
        raise ServeError(
            f"unknown model {model!r}; the models are: {', '.join(MODEL_NAMES)}"
        )
    if not MIN_CMD_CYCLE_MS <= cmd_cycle_ms <= MAX_CMD_CYCLE_MS:
        raise ServeError(
            f"--cmd-cycle-ms {cmd_cycle_ms:g} is outside "
            f"{MIN_CMD_CYCLE_MS:g} to {MAX_CMD_CYCLE_MS:g} ms"
        )
    if queue_depth < 1:
        raise ServeError(f"--queue-depth {queue_depth} must be at least 1")
    if not 0 <= port <= 65535:
        raise ServeError(f"--port {port} is not a TCP port (0 to 65535)")


def serve_in_process(
    model: str | None = None,
    gripper: bool = True,
    host: str = LOOPBACK_HOST,
    port: int = 0,
    cmd_cycle_ms: float = DEFAULT_CMD_CYCLE_MS,
    queue_depth: int = DEFAULT_QUEUE_DEPTH,
    emergency_stop_pressed: bool = False,
    fault: str | None = None,
    servo: bool = False,
    feedback_noise_rad: float = 0.0,
    ack_latency_ms: float = 0.0,
    state_lag_cycles: int = 0,
    seed: int = 0,
) -> ServerHandle:
    """Serve one simulated arm from this process and return its handle.

    The process has one ORB: the first call creates it, listening on
    ``host``:``port`` (0: a port the OS chooses), and the handle's
    ``shutdown()`` ends it. If this process already has an ORB (a test's
    client ORB, say), the arm is served on that ORB's endpoint instead, and
    ``port`` must then be 0. The engine's ``press_emergency_stop()`` and
    ``release_emergency_stop()`` are the simulated emergency stop.
    ``fault`` names a faulty or benign variant (``reference_impl.faults``),
    whose serve options (command cycle, queue depth) override the arguments.
    ``servo`` serves a servo-level arm (``reference_impl.servo_level``): the
    Common object only, and the handle's ``servo_level`` for the data ports
    of its RT component (:func:`serve_component`); ``fault`` then names a
    variant of ``reference_impl.servo_faults``. ``feedback_noise_rad``,
    ``ack_latency_ms``, ``state_lag_cycles`` and ``seed`` are the arm's benign
    options (``reference_impl.engine.ArmOptions``).
    Raises ``ServeError`` for anything that cannot be served as asked.
    """
    import omniORB
    from omniORB import CORBA

    from reference_impl.engine import ArmOptions, Engine
    from reference_impl.kinematics import Kinematics
    from reference_impl.models import DEFAULT_MODEL, ModelError, load_model
    from reference_impl.servants import CommonServant, MiddleServant

    model = DEFAULT_MODEL if model is None else model
    # -- a faulty or benign variant (reference_impl/faults.py)
    engine_class, common_class, middle_class = Engine, CommonServant, MiddleServant
    servo_class = _servo_class(fault) if servo else None
    if fault is not None and not servo:
        from reference_impl.faults import get_fault

        try:
            variant = get_fault(fault)
        except KeyError as exc:
            raise ServeError(str(exc.args[0])) from None
        engine_class = variant.engine
        common_class, middle_class = variant.common, variant.middle
        cmd_cycle_ms = variant.serve.get("cmd_cycle_ms", cmd_cycle_ms)
        queue_depth = variant.serve.get("queue_depth", queue_depth)
        gripper = variant.serve.get("gripper", gripper)
    _validate(model, cmd_cycle_ms, queue_depth, port)
    _validate_options(feedback_noise_rad, ack_latency_ms, state_lag_cycles, seed)
    options = ArmOptions(
        feedback_noise_rad=feedback_noise_rad,
        ack_latency_s=ack_latency_ms / 1000.0,
        state_lag_cycles=state_lag_cycles,
        seed=seed,
    )
    try:
        arm = load_model(model, gripper=gripper)
    except ModelError as exc:
        raise ServeError(f"model {model!r} cannot be loaded: {exc}") from exc

    owns_orb = omniORB.orb is None
    if owns_orb:
        # Also with port 0: it proves the address is this machine's.
        _check_port_free(host, port)
        args = [PROG, "-ORBendPoint", _endpoint(host, port)]
        orb = CORBA.ORB_init(args, CORBA.ORB_ID)
    elif port:
        raise ServeError("this process already has an ORB: serve with port 0")
    else:
        orb = omniORB.orb
    try:
        poa = orb.resolve_initial_references("omniINSPOA")
        poa._get_the_POAManager().activate()
    except CORBA.INITIALIZE as exc:
        raise ServeError(f"cannot listen on {host} port {port}: {exc}") from exc

    engine = engine_class(
        arm,
        Kinematics(arm),
        cmd_cycle_s=cmd_cycle_ms / 1000.0,
        queue_depth=queue_depth,
        options=options,
    )
    engine.start()
    if emergency_stop_pressed:
        engine.press_emergency_stop()
    try:
        poa.activate_object_with_id(COMMON_KEY.encode(), common_class(engine))
        if servo_class is None:
            poa.activate_object_with_id(MIDDLE_KEY.encode(), middle_class(engine))
    except Exception as exc:
        engine.shutdown()
        raise ServeError(f"cannot activate the arm's objects: {exc}") from exc
    common_ref = poa.id_to_reference(COMMON_KEY.encode())
    middle_ref = None
    servo_level = None
    if servo_class is None:
        middle_ref = poa.id_to_reference(MIDDLE_KEY.encode())
    else:
        import jara_idl
        from rtctree.rtc import RTC

        servo_level = servo_class(engine, jara_idl.load()[0], RTC.Time)
    published_host, real_port = iiop_address(orb.object_to_string(common_ref))
    shown_host = host if host not in ("", "0.0.0.0") else published_host
    return ServerHandle(
        orb=orb,
        engine=engine,
        common_ref=common_ref,
        middle_ref=middle_ref,
        common_url=_corbaloc(shown_host, real_port, COMMON_KEY),
        middle_url="" if servo_level else _corbaloc(shown_host, real_port, MIDDLE_KEY),
        host=shown_host,
        port=real_port,
        _poa=poa,
        _owns_orb=owns_orb,
        servo_level=servo_level,
    )


def _servo_class(fault: str | None) -> type:
    """The servo level to serve: the reference's, or a variant of it."""
    from reference_impl.servo_level import ServoLevel

    if fault is None:
        return ServoLevel
    from reference_impl.servo_faults import get_servo_fault

    try:
        return get_servo_fault(fault).servo
    except KeyError as exc:
        raise ServeError(str(exc.args[0])) from None


@dataclass
class ServedComponent:
    """The arm as an RT component, bound in a naming service."""

    servant: Any
    registration: Any
    private_naming: Any | None
    path: str

    def withdraw(self) -> None:
        """Unbind the name, then withdraw the component's objects."""
        if self.registration is not None:
            self.registration.unbind()
        self.servant.deactivate()

    def stop_naming(self) -> None:
        """Stop the private omniNames of ``--naming start``, if there is one."""
        if self.private_naming is not None:
            self.private_naming.stop()


def serve_component(
    handle: ServerHandle, args: argparse.Namespace, on_exit: Any = None
) -> ServedComponent:
    """Serve ``handle``'s arm as an RT component and bind it as
    ``<hostname>.host_cxt/<instance>.rtc`` in the ``--naming`` service."""
    from reference_impl import naming, rtc

    port_names = rtc.DEFAULT_PORT_NAMES
    if args.port_names:
        parts = tuple(p.strip() for p in args.port_names.split(","))
        if len(parts) != 2 or not all(parts) or parts[0] == parts[1]:
            raise ServeError(
                f"--port-names {args.port_names!r}: give two different names, "
                "COMMON,MIDDLE"
            )
        port_names = parts  # type: ignore[assignment]
    instance = args.instance_name or rtc.DEFAULT_INSTANCE_NAME
    if not instance or any(c in instance for c in "/.\\"):
        raise ServeError(f"--instance-name {instance!r}: no '/', '.' or '\\'")
    private = None
    try:
        if args.naming == "start":
            private = naming.start_private_naming()
            address = private.address
        else:
            address = naming.parse_naming_address(args.naming)
        servant = rtc.arm_component(
            handle.orb,
            handle.common_ref,
            handle.middle_ref,
            cmd_cycle_s=handle.engine.cmd_cycle_s,
            instance_name=instance,
            port_names=port_names,
            key_format=args.connector_keys,
            on_exit=on_exit,
        )
        poa = handle.orb.resolve_initial_references("RootPOA")
        poa._get_the_POAManager().activate()
        ref = servant.activate(poa, active=not args.inactive)
        try:
            registration = naming.register(handle.orb, address, instance, ref)
        except naming.NamingError:
            servant.deactivate()
            raise
    except naming.NamingError as exc:
        if private is not None:
            private.stop()
        raise ServeError(str(exc)) from exc
    return ServedComponent(servant, registration, private, registration.rtshell_path)


def serve_servo_component(
    handle: ServerHandle, args: argparse.Namespace, on_exit: Any = None
) -> ServedComponent:
    """Serve ``handle``'s servo-level arm as an RT component (its Common
    service port and its two data ports) and, with ``--naming``, bind it as
    ``<hostname>.host_cxt/<instance>.rtc``; the path is empty without it."""
    from reference_impl import naming, servo_level

    port_name = servo_level.COMMON_PORT_NAME
    if args.port_names:
        port_name = args.port_names.strip()
        if not port_name or "," in port_name:
            raise ServeError(
                f"--port-names {args.port_names!r}: a servo-level component has "
                "one service port: give one name"
            )
    instance = args.instance_name or servo_level.DEFAULT_SERVO_INSTANCE_NAME
    if not instance or any(c in instance for c in "/.\\"):
        raise ServeError(f"--instance-name {instance!r}: no '/', '.' or '\\'")
    poa = handle.orb.resolve_initial_references("RootPOA")
    poa._get_the_POAManager().activate()
    servant = servo_level.servo_component(
        handle.orb,
        poa,
        handle.common_ref,
        handle.servo_level,
        instance_name=instance,
        common_port_name=port_name,
        key_format=args.connector_keys,
        on_exit=on_exit,
    )
    ref = servant.activate(poa, active=not args.inactive)
    if args.naming is None:
        return ServedComponent(servant, None, None, "")
    private = None
    try:
        if args.naming == "start":
            private = naming.start_private_naming()
            address = private.address
        else:
            address = naming.parse_naming_address(args.naming)
        registration = naming.register(handle.orb, address, instance, ref)
    except naming.NamingError as exc:
        servant.deactivate()
        if private is not None:
            private.stop()
        raise ServeError(str(exc)) from exc
    return ServedComponent(servant, registration, private, registration.rtshell_path)


def write_atomically(path: Path, text: str) -> None:
    """Write ``text`` so that ``path`` appears whole or not at all."""
    folder = path.parent if str(path.parent) else Path(".")
    fd, temp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "w") as stream:
            stream.write(text)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temp, path)
    except BaseException:
        Path(temp).unlink(missing_ok=True)
        raise


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line on stderr and exit 2."""

    def error(self, message: str) -> NoReturn:
        print(f"{self.prog}: {message} (see --help)", file=sys.stderr)
        raise SystemExit(EXIT_USAGE)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog=PROG,
        description=(
            "Serve the reference arm: one JARA_ARM::ManipulatorCommonInterface_"
            "Common and one _Middle object of a simulated arm. When both are "
            "ready, prints 'common: REF' and 'middle: REF' (corbaloc) and "
            "writes the same two lines to --out; runs until SIGINT or SIGTERM."
        ),
        epilog=(
            "signals: SIGINT/SIGTERM stop the motion and exit 0; SIGUSR1 presses "
            "the simulated emergency stop (alarm 0x1, servo off), SIGUSR2 "
            "releases it (clearAlarms then clears the alarm)."
        ),
    )
    parser.add_argument("--model", help="arm model (see --list-models)")
    parser.add_argument(
        "--no-gripper", action="store_true", help="serve the arm without its gripper"
    )
    parser.add_argument(
        "--host",
        default=LOOPBACK_HOST,
        help="address to listen on (default %(default)s; anything else is "
        "reachable from the network)",
    )
    parser.add_argument(
        "--port", type=int, default=0, help="TCP port (default: one the OS chooses)"
    )
    parser.add_argument(
        "--out", type=Path, help="also write the two lines to this file, atomically"
    )
    parser.add_argument(
        "--cmd-cycle-ms",
        type=float,
        default=DEFAULT_CMD_CYCLE_MS,
        help="servo cycle in ms, %(default)g by default "
        f"({MIN_CMD_CYCLE_MS:g} to {MAX_CMD_CYCLE_MS:g})",
    )
    parser.add_argument(
        "--queue-depth",
        type=int,
        default=DEFAULT_QUEUE_DEPTH,
        help="motion queue depth (default %(default)s)",
    )
    # -- benign options: choices a real arm makes that the spec allows
    parser.add_argument(
        "--feedback-noise-rad",
        type=float,
        default=0.0,
        metavar="F",
        help="encoder noise: every joint reading is off by a uniform draw in "
        "[-F/2, F/2] per axis, so readings at rest differ by at most F (rad or "
        f"m; default 0, at most {MAX_FEEDBACK_NOISE_RAD:g})",
    )
    parser.add_argument(
        "--ack-latency-ms",
        type=float,
        default=0.0,
        metavar="MS",
        help="every motion command is acknowledged (queued) this long after it "
        "arrives (default 0)",
    )
    parser.add_argument(
        "--state-lag-cycles",
        type=int,
        default=0,
        metavar="N",
        help="getState shows the arm as it was N servo cycles ago (sampled once "
        "a cycle: the bits lag by N to N+1 cycles; default 0)",
    )
    parser.add_argument(
        "--seed",
        type=int,
        default=0,
        help="seed of the encoder noise (default 0)",
    )
    parser.add_argument(
        "--emergency-stop-pressed",
        action="store_true",
        help="start with the simulated emergency stop pressed",
    )
    parser.add_argument(
        "--list-models", action="store_true", help="list the models and exit"
    )
    # -- faulty and benign variants (reference_impl/faults.py)
    parser.add_argument(
        "--fault",
        metavar="NAME",
        help="serve a faulty or benign variant of the arm (see --list-faults)",
    )
    parser.add_argument(
        "--list-faults",
        action="store_true",
        help="list the variants, what each does and the rules it breaks, and exit",
    )
    # -- as an OpenRTM RT component (reference_impl/rtc.py, naming.py)
    parser.add_argument(
        "--naming",
        metavar="HOST:PORT|start",
        help="also serve the arm as an RT component bound in this naming service "
        "as <hostname>.host_cxt/<instance>.rtc (start: a private omniNames on a "
        "free loopback port, stopped at exit); adds the line 'rtc: PATH'",
    )
    parser.add_argument(
        "--instance-name",
        default=None,
        metavar="NAME",
        help="the component's instance name (default JaraReferenceArm0)",
    )
    parser.add_argument(
        "--port-names",
        default=None,
        metavar="COMMON,MIDDLE",
        help="names of its two service ports (default manipCommon,manipMiddle)",
    )
    parser.add_argument(
        "--connector-keys",
        choices=("both", "1.x", "2.x"),
        default="both",
        help="connector property keys of the references: OpenRTM 1.x "
        "port.<type>.<instance>, 2.x <comp>.port.<port>.provided.<type>."
        "<instance>, or both (default)",
    )
    parser.add_argument(
        "--inactive",
        action="store_true",
        help="the component starts INACTIVE in its execution context (default ACTIVE)",
    )
    parser.add_argument(
        "--servo",
        action="store_true",
        help="serve a servo-level component instead: the Common object and two "
        "TimedJointPos data ports (commands in, feedback out), no Middle; prints "
        "'common: REF' and, with --naming, 'rtc: PATH' (--fault and "
        "--list-faults then name its own variants)",
    )
    return parser


def list_models() -> str:
    """One line per model: name, axes, gripper, task."""
    from reference_impl.models import MODEL_NAMES, load_model

    lines = []
    for name in MODEL_NAMES:
        arm = load_model(name)
        gripper = "gripper" if arm.gripper is not None else "no gripper"
        axes = f"{arm.axis_num} {'axis' if arm.axis_num == 1 else 'axes'}"
        lines.append(f"{name}\t{axes}\t{gripper}\t{arm.task}")
    return "".join(line + "\n" for line in lines)


def _fail(message: str) -> int:
    print(f"{PROG}: {message}", file=sys.stderr)
    return EXIT_USAGE


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(
        stream=sys.stderr, format="reference_impl: %(levelname)s: %(message)s"
    )
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    component_options = (args.instance_name, args.port_names, args.inactive)
    if args.naming is None and (
        any(component_options) or args.connector_keys != "both"
    ):
        return _fail(
            "--instance-name, --port-names, --connector-keys and --inactive "
            "need --naming"
        )
    if args.list_faults and args.servo:
        from reference_impl.servo_faults import list_servo_faults

        print(list_servo_faults(), end="", flush=True)
        return 0
    if args.list_faults:
        from reference_impl.faults import list_faults

        print(list_faults(), end="", flush=True)
        return 0
    if args.list_models:
        from reference_impl.models import ModelError

        try:
            listing = list_models()
        except ModelError as exc:
            return _fail(str(exc))
        print(listing, end="", flush=True)
        return 0
    if not _is_loopback(args.host):
        print(
            f"{PROG}: warning: listening on {args.host}: the arm is reachable "
            "from the network",
            file=sys.stderr,
            flush=True,
        )

    stop = threading.Event()
    served: list[ServerHandle] = []

    def emergency_stop(pressed: bool) -> None:
        for handle in served:
            if pressed:
                handle.engine.press_emergency_stop()
            else:
                handle.engine.release_emergency_stop()

    # Handlers go in first, so a signal sent as soon as the lines appear is
    # seen (and an early SIGUSR1 does not kill the process).
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGUSR1, lambda *_: emergency_stop(True))
    signal.signal(signal.SIGUSR2, lambda *_: emergency_stop(False))
    try:
        handle = serve_in_process(
            model=args.model,
            gripper=not args.no_gripper,
            host=args.host,
            port=args.port,
            cmd_cycle_ms=args.cmd_cycle_ms,
            queue_depth=args.queue_depth,
            emergency_stop_pressed=args.emergency_stop_pressed,
            fault=args.fault,
            servo=args.servo,
            feedback_noise_rad=args.feedback_noise_rad,
            ack_latency_ms=args.ack_latency_ms,
            state_lag_cycles=args.state_lag_cycles,
            seed=args.seed,
        )
    except ServeError as exc:
        return _fail(str(exc))
    served.append(handle)
    component: ServedComponent | None = None
    try:
        lines = handle.lines()
        if args.servo:
            try:
                component = serve_servo_component(handle, args, on_exit=stop.set)
            except ServeError as exc:
                return _fail(str(exc))
            if component.path:
                lines += f"rtc: {component.path}\n"
        elif args.naming is not None:
            try:
                component = serve_component(handle, args, on_exit=stop.set)
            except ServeError as exc:
                return _fail(str(exc))
            lines += f"rtc: {component.path}\n"
        if args.out is not None:
            try:
                write_atomically(args.out, lines)
            except OSError as exc:
                return _fail(f"cannot write --out {args.out}: {exc.strerror}")
        try:
            print(lines, end="", flush=True)
        except BrokenPipeError:
            pass  # nobody reads stdout: the arm is still served
        while not stop.wait(timeout=1.0):
            pass
    finally:
        if component is not None:
            component.withdraw()
        handle.shutdown()
        if component is not None:
            component.stop_naming()
    return 0
