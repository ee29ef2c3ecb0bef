"""``jara-conform proxy``: stand between an application and an arm, and judge.

The proxy serves one Common and one Middle object (corbaloc keys, like
``serve``), forwards every call to the arm unchanged (a CORBA exception from
the arm is raised to the application as it came), records every call to
``trace.mcap`` and feeds it to the :class:`~conformance.verifier.Verifier`,
which prints each violation and client finding as it happens. On SIGINT or
SIGTERM it writes report.json and report.html and exits: 0 when no rule was
violated, 1 when one was, 2 when it could not start.

Only the forwarding is on the call's path: the servant stamps the call's
start and end under one lock (so the order calls are judged in is the order
they ended, which a trace reproduces exactly, see
``verifier.ordered_calls``) and hands the raw reply to a worker thread that
builds the record, writes it and judges it.
"""

from __future__ import annotations

import argparse
import gc
import itertools
import math
import os
import queue
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import jara_idl

from conformance import __version__
from conformance.records import CallRecord, classify_code, safe_text, to_jsonable

COMMON_KEY = "JARA_ARM_Common"
MIDDLE_KEY = "JARA_ARM_Middle"
LOOPBACK_HOST = "127.0.0.1"
# The proxy's own deadline on a forwarded call (s, before --timeout-scale):
# longer than any application's, so the application's deadline decides.
FORWARD_DEADLINE_S = 30.0
EXIT_USAGE = 2
_TAG_INTERNET_IOP = 0  # the IIOP profile of an IOR, which holds host and port
_STOP = object()  # tells the worker to end


class ProxyError(Exception):
    """The proxy cannot start as asked (one clear line for the user)."""


def _iiop_port(ior: str) -> int:
    """The port of the IIOP profile of a stringified ``IOR:`` (CDR encoded)."""
    data = bytes.fromhex(ior[len("IOR:") :])
    order = "little" if data[0] & 1 else "big"
    pos = 1

    def ulong() -> int:
        nonlocal pos
        pos += (-pos) % 4
        value = int.from_bytes(data[pos : pos + 4], order)
        pos += 4
        return value

    id_length = ulong()  # the repository id
    pos += id_length
    for _ in range(ulong()):
        tag, length = ulong(), ulong()
        start = pos
        pos += length
        if tag != _TAG_INTERNET_IOP:
            continue
        profile = data[start : start + length]
        inner_order = "little" if profile[0] & 1 else "big"
        at = 4  # byte order, IIOP version (2), padding to the host's length
        host_len = int.from_bytes(profile[at : at + 4], inner_order)
        at += 4 + host_len
        at += (-at) % 2
        return int.from_bytes(profile[at : at + 2], inner_order)
    raise ProxyError("the ORB published no IIOP address")


def _endpoint(host: str, port: int) -> str:
    shown = f"[{host}]" if ":" in host else host
    return f"giop:tcp:{shown}:{port or ''}"


def _corbaloc(host: str, port: int, key: str) -> str:
    shown = f"[{host}]" if ":" in host else host
    return f"corbaloc::{shown}:{port}/{key}"


def _n_outs(interface: str, op: str) -> int:
    jara_arm, _ = jara_idl.load()
    cls = getattr(jara_arm, f"ManipulatorCommonInterface_{interface.capitalize()}")
    return len(getattr(cls, f"_d_{op}")[1]) - 1


@dataclass
class _Done:
    """A forwarded call as the servant saw it, before it becomes a record."""

    seq: int
    interface: str
    op: str
    args: tuple
    result: Any
    error: BaseException | None
    t_start: float
    t_end: float
    wall_start: float
    in_flight: tuple[str, ...]


@dataclass
class Forwarder:
    """The forwarding core: both servants call :meth:`forward`."""

    targets: dict[str, Any]  # interface -> narrowed object of the arm
    on_done: Any  # callable(_Done), called from the call's thread
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _tokens: Any = field(default_factory=itertools.count)
    _seq: Any = field(default_factory=lambda: itertools.count(1))
    _in_flight: dict[int, str] = field(default_factory=dict)
    _idle: threading.Condition = field(init=False)
    stopping: bool = False

    def __post_init__(self) -> None:
        self._idle = threading.Condition(self._lock)

    def forward(self, interface: str, op: str, args: tuple) -> Any:
        from omniORB import CORBA

        with self._lock:
            if self.stopping:
                raise CORBA.TRANSIENT(0, CORBA.COMPLETED_NO)
            token = next(self._tokens)
            self._in_flight[token] = op
            wall_start = time.time()
            t_start = time.monotonic()
        error: BaseException | None = None
        result: Any = None
        try:
            result = getattr(self.targets[interface], op)(*args)
        except Exception as exc:  # noqa: BLE001 - given back as it came
            error = exc
        with self._lock:
            t_end = time.monotonic()
            del self._in_flight[token]
            done = _Done(
                next(self._seq),
                interface,
                op,
                args,
                result,
                error,
                t_start,
                t_end,
                wall_start,
                tuple(self._in_flight.values()),
            )
            self.on_done(done)
            if not self._in_flight:
                self._idle.notify_all()
        if error is not None:
            raise error
        return result

    def drain(self, timeout_s: float) -> bool:
        """Refuse new calls, wait for those in flight; False if some remain."""
        with self._lock:
            self.stopping = True
            return self._idle.wait_for(lambda: not self._in_flight, timeout_s)


def servant_class(interface: str, forwarder: Forwarder) -> type:
    """A servant class of ``interface`` whose every operation forwards."""
    from conformance.rules import COMMON_OPERATIONS, MIDDLE_OPERATIONS

    _, jara_poa = jara_idl.load()
    base = getattr(jara_poa, f"ManipulatorCommonInterface_{interface.capitalize()}")
    operations = COMMON_OPERATIONS if interface == "common" else MIDDLE_OPERATIONS

    def make(op: str):
        def method(self, *args):
            return forwarder.forward(interface, op, args)

        method.__name__ = op
        return method

    namespace = {op: make(op) for op in operations}
    return type(f"Forwarding{interface.capitalize()}", (base,), namespace)


def record_of(done: _Done) -> CallRecord:
    """The call record of a forwarded call (what the suite's client records)."""
    from conformance.client import classify_exception, describe_exception
    from conformance.records import ReplyClass

    code: int | None = None
    comment: str | None = None
    outs: list = []
    exception = None
    if done.error is not None:
        reply_class = classify_exception(done.error)
        exception = describe_exception(done.error)
    else:
        n_outs = _n_outs(done.interface, done.op)
        result = done.result
        ret = result[0] if n_outs and isinstance(result, tuple) else result
        if n_outs and isinstance(result, tuple):
            outs = list(result[1:])
        if isinstance(getattr(ret, "id", None), int) and isinstance(
            getattr(ret, "comment", None), str
        ):
            code, comment = ret.id, safe_text(ret.comment)
            reply_class = classify_code(code)
        else:
            reply_class = ReplyClass.INVALID
            exception = safe_text(f"the reply is not a RETURN_ID: {result!r}"[:500])
            outs = []
    return CallRecord(
        seq=done.seq,
        interface=done.interface,
        op=done.op,
        args=to_jsonable(list(done.args)),
        code=code,
        comment=comment,
        outs=to_jsonable(outs),
        reply_class=reply_class,
        exception=exception,
        t_start=done.t_start,
        t_end=done.t_end,
        wall_start=done.wall_start,
        case_id=None,
    )


class Judging:
    """The worker: record, write and judge each forwarded call, in order."""

    def __init__(self, verifier: Any, trace: Any, say: Any) -> None:
        self.verifier = verifier
        self.trace = trace
        self.say = say
        self.op_counts: dict[str, int] = {}
        self.printed: dict[str, int] = {}
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._run, name="proxy-judge")
        self._thread.daemon = True
        self._thread.start()

    def submit(self, done: _Done) -> None:
        self._queue.put(done)

    def close(self) -> None:
        self._queue.put(_STOP)
        self._thread.join()

    def _run(self) -> None:
        while True:
            done = self._queue.get()
            if done is _STOP:
                return
            try:
                self._one(done)
            except Exception as exc:  # noqa: BLE001 - one bad call, not the proxy
                self.say(
                    f"jara-conform proxy: call #{done.seq} {done.op} could not be "
                    f"judged: {type(exc).__name__}: {exc}",
                    err=True,
                )

    def _one(self, done: _Done) -> None:
        from conformance.verifier import PRINTED_CLIENT_FINDINGS_PER_KIND, ClientFinding

        record = record_of(done)
        if self.trace is not None:
            self.trace(record)
        self.op_counts[record.op] = self.op_counts.get(record.op, 0) + 1
        for finding in self.verifier.feed(record.to_json(), done.in_flight):
            if isinstance(finding, ClientFinding):
                shown = self.printed.get(finding.kind, 0)
                self.printed[finding.kind] = shown + 1
                if shown < PRINTED_CLIENT_FINDINGS_PER_KIND:
                    self.say(finding.line())
                elif shown == PRINTED_CLIENT_FINDINGS_PER_KIND:
                    self.say(
                        f"client {finding.kind}: further findings of this kind are "
                        "counted in the report"
                    )
            else:
                self.say(finding.line())

    def records(self) -> list[dict]:
        """What the HTML report needs of the calls: one entry per call."""
        out: list[dict] = []
        for op, count in self.op_counts.items():
            out.extend([{"type": "call", "op": op, "case_id": None}] * count)
        return out


def _say(text: str, err: bool = False) -> None:
    stream = sys.stderr if err else sys.stdout
    try:
        print(text, file=stream, flush=True)
    except BrokenPipeError:
        pass  # nobody reads: the proxy still forwards


@dataclass
class ProxyHandle:
    """A running proxy: its addresses, and how to stop it and report."""

    orb: Any
    poa: Any
    forwarder: Forwarder
    judging: Judging
    verifier: Any
    trace: Any
    report_dir: Path
    target: dict
    common_url: str
    middle_url: str | None
    started: str
    t0: float

    def lines(self) -> str:
        text = f"common: {self.common_url}\n"
        if self.middle_url:
            text += f"middle: {self.middle_url}\n"
        return text

    def stop(self) -> dict:
        """Stop forwarding, judge what is left, write the reports; the report."""
        from conformance.report import write_verifier_reports
        from conformance.verifier import verifier_report

        drained = self.forwarder.drain(FORWARD_DEADLINE_S)
        self.judging.close()
        report = verifier_report(
            self.verifier,
            target=self.target,
            started=self.started,
            duration_s=time.monotonic() - self.t0,
            completed=drained,
            source={"source": "proxy", "trace": str(self.report_dir / "trace.mcap")},
            abort_reason=None if drained else "calls were still in flight at the end",
        )
        if self.trace is not None:
            self.trace.close(report)
        write_verifier_reports(report, self.judging.records(), self.report_dir)
        # Withdraw the servants and drop the arm's references before the ORB
        # goes: an object released after the ORB is destroyed aborts omniORB.
        for key in (COMMON_KEY, MIDDLE_KEY):
            try:
                self.poa.deactivate_object(key.encode())
            except Exception:  # noqa: BLE001 - not served (no Middle object)
                pass
        self.forwarder.targets.clear()
        gc.collect()
        self.orb.shutdown(True)
        self.orb.destroy()
        return report


def start_proxy(
    common_ref: str,
    middle_ref: str | None,
    *,
    host: str = LOOPBACK_HOST,
    port: int = 0,
    report_dir: Path,
    level: str = "strict",
    timeout_scale: float = 1.0,
    feedback_noise: float | None = None,
    say: Any = _say,
) -> ProxyHandle:
    """Reach the arm, serve the two forwarding objects, start recording.

    Raises :class:`ProxyError` (or ``conformance.target.TargetError``) when
    it cannot; the process must not have an ORB yet.
    """
    import omniORB
    from omniORB import CORBA

    from conformance.orb import FALLBACK_CALL_TIMEOUT_S
    from conformance.profile import DEFAULT_FEEDBACK_NOISE_RAD
    from conformance.report.mcap_trace import TraceWriter
    from conformance.target import open_target
    from conformance.verifier import Verifier

    if omniORB.orb is not None:
        raise ProxyError("this process already has an ORB: the proxy needs its own")
    if not 0 <= port <= 65535:
        raise ProxyError(f"--port {port} is not a TCP port (0 to 65535)")
    jara_idl.load()  # stubs before the ORB, so replies unmarshal
    args = [
        "jara-conform proxy",
        "-ORBendPoint",
        _endpoint(host, port),
        "-ORBclientConnectTimeOutPeriod",
        "0",
        "-ORBclientCallTimeOutPeriod",
        str(int(FALLBACK_CALL_TIMEOUT_S * 1000)),
    ]
    try:
        orb = CORBA.ORB_init(args, CORBA.ORB_ID)
        poa = orb.resolve_initial_references("omniINSPOA")
    except CORBA.INITIALIZE as exc:
        raise ProxyError(f"cannot listen on {host} port {port}: {exc}") from exc
    deadline_s = FORWARD_DEADLINE_S * timeout_scale
    target = open_target(common_ref, middle_ref, deadline_s)
    try:
        ret, info = target.common.getManipInfo()
    except CORBA.Exception as exc:
        raise ProxyError(f"the arm's getManipInfo failed: {exc}") from exc
    manip_info = to_jsonable(info) if ret.id == 0 else None
    noise = DEFAULT_FEEDBACK_NOISE_RAD if feedback_noise is None else feedback_noise
    verifier = Verifier(manip_info, level, timeout_scale, noise)
    started = datetime.now(timezone.utc).isoformat(timespec="seconds")
    report_dir.mkdir(parents=True, exist_ok=True)
    trace = TraceWriter(
        report_dir / "trace.mcap",
        {
            "kind": "proxy",
            "suite_version": __version__,
            "started": started,
            "common": target.common_ref,
            "middle": target.middle_ref or "",
            "level": level,
            "timeout_scale": timeout_scale,
            "feedback_noise": noise,
        },
    )
    trace.add_metadata("jara.target", {"manip_info": manip_info})
    judging = Judging(verifier, trace, say)
    targets = {"common": target.common}
    if target.middle is not None:
        targets["middle"] = target.middle
    forwarder = Forwarder(targets, judging.submit)
    keys = {"common": COMMON_KEY, "middle": MIDDLE_KEY}
    for interface in targets:
        servant = servant_class(interface, forwarder)()
        poa.activate_object_with_id(keys[interface].encode(), servant)
    poa._get_the_POAManager().activate()
    ior = orb.object_to_string(poa.id_to_reference(COMMON_KEY.encode()))
    real_port = _iiop_port(ior)
    return ProxyHandle(
        orb=orb,
        poa=poa,
        forwarder=forwarder,
        judging=judging,
        verifier=verifier,
        trace=trace,
        report_dir=report_dir,
        target={
            "common": target.common_ref,
            "middle": target.middle_ref,
            "manip_info": manip_info,
            "proxy": {
                "common": _corbaloc(host, real_port, COMMON_KEY),
                "middle": _corbaloc(host, real_port, MIDDLE_KEY)
                if target.middle is not None
                else None,
            },
        },
        common_url=_corbaloc(host, real_port, COMMON_KEY),
        middle_url=_corbaloc(host, real_port, MIDDLE_KEY)
        if target.middle is not None
        else None,
        started=started,
        t0=time.monotonic(),
    )


def proxy_command(args: argparse.Namespace) -> int:
    """The ``proxy`` program: serve, forward and judge until SIGINT/SIGTERM."""
    from conformance.report.json_report import write_text_atomic
    from conformance.target import TargetError, read_reference

    if not (math.isfinite(args.timeout_scale) and args.timeout_scale > 0):
        _say("jara-conform proxy: --timeout-scale must be a positive number", err=True)
        return EXIT_USAGE
    noise = None
    if args.profile:
        from conformance.profile import ProfileError, load_profile

        try:
            noise = load_profile(args.profile).feedback_noise
        except ProfileError as exc:
            _say(f"jara-conform proxy: {exc}", err=True)
            return EXIT_USAGE
    if args.report_dir:
        report_dir = Path(args.report_dir)
    else:
        stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
        report_dir = Path("reports") / f"{stamp}-proxy"
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    try:
        common = read_reference(args.common)
        middle = read_reference(args.middle) if args.middle else None
        handle = start_proxy(
            common,
            middle,
            host=args.host,
            port=args.port,
            report_dir=report_dir,
            level=args.level,
            timeout_scale=args.timeout_scale,
            feedback_noise=noise,
        )
    except (ProxyError, TargetError) as exc:
        _say(f"jara-conform proxy: {exc}", err=True)
        return EXIT_USAGE
    except OSError as exc:
        _say(f"jara-conform proxy: cannot write {report_dir}: {exc}", err=True)
        return EXIT_USAGE
    lines = handle.lines()
    if args.out:
        try:
            write_text_atomic(Path(args.out), lines)
        except OSError as exc:
            _say(f"jara-conform proxy: cannot write --out {args.out}: {exc}", err=True)
            handle.stop()
            return EXIT_USAGE
    _say(lines.rstrip("\n"))
    _say(f"proxy: forwarding to {common}; trace and reports in {report_dir}", err=True)
    while not stop.wait(timeout=1.0):
        pass
    from conformance.verifier import exit_status, summary_lines

    report = handle.stop()
    for line in summary_lines(report):
        _say(line)
    _say(f"reports: {report_dir}")
    status = exit_status(report)
    # Everything is written and closed, and the ORB is destroyed; omniORB's
    # C++ teardown at interpreter exit can still abort ("terminate called
    # without an active exception") when the machine is loaded, turning a
    # clean run's status into SIGABRT. So end here, with the status.
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)
