"""``jara-conform proxy``: stand between an application and an arm, and judge.

The proxy serves one Common and one Middle object (corbaloc keys, like
``serve``), forwards every call to the arm unchanged (a CORBA exception from
the arm is raised to the application as it came) and hands each call to its
judge, a child process (:mod:`conformance.traffic.judge_process`) that records it to
``trace.mcap``, judges it with the :class:`~conformance.verifier.Verifier`
and prints each violation and client finding. On SIGINT or SIGTERM the proxy
stops forwarding and closes the judge's input; the judge writes report.json
and report.html, and the proxy exits with its status: 0 when no rule was
violated, 1 when one was, 2 when it could not start or the judge was lost.

Only forwarding happens in this process. At a call's end the servant stamps
it and keeps a reference to its CORBA values, under one lock (so the judge
sees calls in the order they ended, which a trace reproduces exactly, see
:func:`conformance.verifier.ordered_calls`); a feeder thread pickles them and
writes them to the judge only when no call is in flight and none ended for
``FEED_QUIET_S``, so that neither the write nor the judging (on another core,
in another interpreter) competes with a call on its way
(``benchmarks/proxy_latency.py`` measures what is left). Under traffic that
never pauses, it writes at least every ``FEED_MAX_DELAY_S``, so findings are
printed promptly all the same.
"""

from __future__ import annotations

import argparse
import fcntl
import gc
import itertools
import math
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import jara_idl
import jara_idl.ior

from conformance.link.client import classify_exception, describe_exception
from conformance.link.helper_pipe import frame
from conformance.link.orb import FALLBACK_CALL_TIMEOUT_S
from conformance.link.records import to_jsonable
from conformance.link.target import TargetError, open_target, read_reference
from conformance.report.json_report import write_text_atomic
from conformance.spec.profile import (
    DEFAULT_FEEDBACK_NOISE_RAD,
    ProfileError,
    load_profile,
)
from conformance.spec.vocabulary import COMMON_OPERATIONS, MIDDLE_OPERATIONS
from conformance.traffic.judge_process import READY_LINE, UNRECORDED
from conformance.traffic.judge_process import print_line as _say

COMMON_KEY = "JARA_ARM_Common"
MIDDLE_KEY = "JARA_ARM_Middle"
LOOPBACK_HOST = "127.0.0.1"
# The proxy's own deadline on a forwarded call (s, before --timeout-scale):
# longer than any application's, so the application's deadline decides.
FORWARD_DEADLINE_S = 30.0
EXIT_USAGE = 2
EXIT_JUDGE_LOST = 2
# The feeder looks this often (s), and writes to the judge at the latest this
# long after a call ended, whatever the traffic: findings print this promptly.
FEED_MAX_DELAY_S = 0.1
# ... but, traffic allowing, only once no call has been in flight for this
# long (s): past the reply's way back and the next call of a burst, well
# inside an application's polling period of 1 ms.
FEED_QUIET_S = 0.0003
# Calls wait for the judge once this many wait for it (about a second of
# calls flat out): the judge's backlog, and the proxy's memory, stay bounded.
FEED_MAX_PENDING_CALLS = 20_000
# While a call is in flight the feeder looks again after FEED_QUIET_S, then
# twice as long each time, up to 2**this times as long (and FEED_MAX_DELAY_S).
FEED_MAX_BUSY_DOUBLINGS = 9
# The pipe to the judge holds this much (bytes), where the system lets it.
FEED_PIPE_BYTES = 1 << 20
JUDGE_START_TIMEOUT_S = 60.0
JUDGE_END_TIMEOUT_S = 120.0


class ProxyError(Exception):
    """The proxy cannot start as asked (one clear line for the user)."""


def _iiop_port(ior: str) -> int:
    """The port of the IIOP profile of the ORB's own stringified ``IOR:``."""
    address = jara_idl.ior.iiop_address(ior)
    if address is None:
        raise ProxyError("the ORB published no IIOP address")
    return address[1]


def _endpoint(host: str, port: int) -> str:
    shown = f"[{host}]" if ":" in host else host
    return f"giop:tcp:{shown}:{port or ''}"


def _corbaloc(host: str, port: int, key: str) -> str:
    shown = f"[{host}]" if ":" in host else host
    return f"corbaloc::{shown}:{port}/{key}"


class JudgeFeed:
    """Writes the captured calls to the judge's pipe when the proxy is quiet.

    :meth:`add` is called at each call's end, under the forwarder's lock, and
    only appends: it wakes nobody, so nothing competes with the reply on its
    way out. The feeder thread looks every ``FEED_MAX_DELAY_S`` and writes
    what waits once ``busy()`` is false and no call ended for
    ``FEED_QUIET_S`` (under traffic that never pauses, when the oldest call
    waited ``FEED_MAX_DELAY_S``). When the judge falls
    ``FEED_MAX_PENDING_CALLS`` behind, :meth:`add` waits for it: calls are
    slowed to the judge's pace rather than any being lost or memory growing
    without bound. A judge that is gone (its pipe broken) is said once;
    calls are still forwarded, no longer judged.
    """

    def __init__(self, fd: int, busy: Callable[[], bool], say: Any) -> None:
        self._fd = fd
        self._busy = busy
        self._say = say
        self._cond = threading.Condition()
        self._pending: list[tuple] = []
        self._first_end = 0.0  # when the oldest waiting call ended
        self._last_end = 0.0
        self._closing = False
        self._end: dict = {}  # what the end frame says, given by close()
        self._busy_looks = 0
        self.unrecorded = 0  # calls whose values would not pickle
        self.lost: str | None = None
        self._thread = threading.Thread(target=self._run, name="proxy-feed")
        self._thread.daemon = True
        self._thread.start()

    def add(self, call: tuple, t_end: float) -> None:
        """Keep a call (the fields of a ``proxy_judge.Captured``) for the judge.

        Only a reference is kept: the feeder pickles it when it writes, off
        the call's way (the values are the call's own, which nobody changes).
        """
        with self._cond:
            while len(self._pending) >= FEED_MAX_PENDING_CALLS and not self.lost:
                self._cond.notify()
                self._cond.wait()
            if self.lost is not None:
                return
            if not self._pending:
                self._first_end = t_end
            self._pending.append(call)
            self._last_end = t_end

    def close(self, end: dict, timeout_s: float) -> bool:
        """Have the feeder write what waits, then the end frame, and end; close
        the pipe. ``end`` holds ``completed`` and a list of ``reasons``; the
        feeder adds the calls it could not record.

        False when it could not within ``timeout_s`` (a judge that no longer
        reads): the pipe is left open, for the caller to end the judge (the
        feeder's write then fails) and call :meth:`abandon`.
        """
        with self._cond:
            self._closing = True
            self._end = end
            self._cond.notify_all()
        self._thread.join(timeout_s)
        if self._thread.is_alive():
            return False
        os.close(self._fd)
        return True

    def abandon(self) -> None:
        """Once the judge is ended: wait for the feeder to see it, close the pipe."""
        self._thread.join()
        os.close(self._fd)

    def _wait_s(self, now: float) -> float:
        """0 when what waits is to be written now, else how long to wait (s)."""
        if self._closing or len(self._pending) >= FEED_MAX_PENDING_CALLS:
            return 0.0
        if not self._pending:
            return FEED_MAX_DELAY_S
        latest = self._first_end + FEED_MAX_DELAY_S - now
        if latest <= 0:
            return 0.0
        quiet = self._last_end + FEED_QUIET_S - now
        if self._busy():
            # A call is on its way: look again ever less often, since every
            # look takes the interpreter lock the call may need.
            quiet = max(quiet, FEED_QUIET_S * 2.0**self._busy_looks)
            self._busy_looks = min(self._busy_looks + 1, FEED_MAX_BUSY_DOUBLINGS)
        else:
            self._busy_looks = 0
        return max(0.0, min(quiet, latest))

    def _run(self) -> None:
        while True:
            with self._cond:
                wait_s = self._wait_s(time.monotonic())
                if wait_s > 0:
                    self._cond.wait(wait_s)
                    continue
                batch, self._pending = self._pending, []
                closing = self._closing
                self._cond.notify_all()  # a call waiting in add() may go on
            if batch:
                self._write(b"".join(map(self._frame, batch)))
            if closing:
                self._write(self._end_frame())
                return

    def _end_frame(self) -> bytes:
        reasons = list(self._end.get("reasons", ()))
        if self.unrecorded:
            reasons.append(f"{self.unrecorded} calls could not be recorded")
        return frame(
            {
                "completed": bool(self._end.get("completed")) and not reasons,
                "abort_reason": "; ".join(reasons) or None,
            }
        )

    def _frame(self, call: tuple) -> bytes:
        try:
            return frame(call)
        except Exception as exc:  # noqa: BLE001 - omniORB values pickle
            self.unrecorded += 1
            reason = f"{type(exc).__name__}: {exc}"
            return frame((UNRECORDED, call[0], call[2], reason))

    def _write(self, data: bytes) -> None:
        view = memoryview(data)
        while view and self.lost is None:
            try:
                view = view[os.write(self._fd, view) :]
            except InterruptedError:
                continue
            except OSError as exc:
                with self._cond:
                    self.lost = f"{type(exc).__name__}: {exc}"
                    self._pending = []
                    self._cond.notify_all()
                self._say(
                    "jara-conform proxy: the judge process is gone; calls are "
                    "still forwarded but no longer recorded or judged",
                    err=True,
                )


def _describe_error(exc: BaseException) -> tuple[str, str]:
    return classify_exception(exc).value, describe_exception(exc)


@dataclass
class Forwarder:
    """The forwarding core: both servants call :meth:`forward`."""

    targets: dict[str, Any]  # interface -> narrowed object of the arm
    on_done: Any  # callable(call tuple, t_end), called under the lock
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _tokens: Any = field(default_factory=itertools.count)
    _seq: Any = field(default_factory=lambda: itertools.count(1))
    _in_flight: dict[int, str] = field(default_factory=dict)
    _idle: threading.Condition = field(init=False)
    stopping: bool = False

    def __post_init__(self) -> None:
        self._idle = threading.Condition(self._lock)

    def busy(self) -> bool:
        return bool(self._in_flight)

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
            self.on_done(
                (
                    next(self._seq),
                    interface,
                    op,
                    args,
                    result if error is None else None,
                    None if error is None else _describe_error(error),
                    t_start,
                    t_end,
                    wall_start,
                    tuple(self._in_flight.values()),
                ),
                t_end,
            )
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


def start_judge(start: dict) -> tuple[subprocess.Popen, int]:
    """The judge process, given its start; it and the write end of its feed.

    Raises :class:`ProxyError` with the judge's own reason when it cannot
    start (a report folder it cannot write, say).
    """
    read_fd, write_fd = os.pipe()
    ready_read, ready_write = os.pipe()
    try:
        fcntl.fcntl(write_fd, fcntl.F_SETPIPE_SZ, FEED_PIPE_BYTES)
    except (AttributeError, OSError):
        pass  # the system's default size; a full pipe only makes the feeder wait
    try:
        process = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "conformance.traffic.judge_process",
                str(ready_write),
            ],
            stdin=read_fd,
            pass_fds=(ready_write,),
        )
    finally:
        os.close(read_fd)
        os.close(ready_write)
    os.write(write_fd, frame(start))
    answer = _read_line(ready_read, JUDGE_START_TIMEOUT_S)
    os.close(ready_read)
    if answer != READY_LINE:
        os.close(write_fd)
        _end(process)
        reason = answer.decode(errors="replace").strip().removeprefix("error: ")
        raise ProxyError(reason or "the judge process did not start")
    return process, write_fd


def _read_line(fd: int, timeout_s: float) -> bytes:
    import selectors

    data = b""
    limit = time.monotonic() + timeout_s
    with selectors.DefaultSelector() as selector:
        selector.register(fd, selectors.EVENT_READ)
        while not data.endswith(b"\n"):
            left = limit - time.monotonic()
            if left <= 0 or not selector.select(left):
                return data
            chunk = os.read(fd, 4096)
            if not chunk:
                return data
            data += chunk
    return data


def _end(process: subprocess.Popen, timeout_s: float = 5.0) -> int | None:
    try:
        return process.wait(timeout_s)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
        return None


@dataclass
class ProxyHandle:
    """A running proxy: its addresses, and how to stop it and report."""

    orb: Any
    poa: Any
    forwarder: Forwarder
    feed: JudgeFeed
    judge: subprocess.Popen
    report_dir: Path
    common_url: str
    middle_url: str | None
    say: Any = _say

    def lines(self) -> str:
        text = f"common: {self.common_url}\n"
        if self.middle_url:
            text += f"middle: {self.middle_url}\n"
        return text

    def stop(self) -> int:
        """Stop forwarding; the judge writes the reports; its exit status."""
        drained = self.forwarder.drain(FORWARD_DEADLINE_S)
        end = {
            "completed": drained,
            "reasons": [] if drained else ["calls were still in flight at the end"],
        }
        if not self.feed.close(end, JUDGE_END_TIMEOUT_S):
            self.say(
                f"jara-conform proxy: the judge took no calls for "
                f"{JUDGE_END_TIMEOUT_S:g} s; ending it",
                err=True,
            )
            self.judge.kill()
            self.judge.wait()
            self.feed.abandon()
        status = _end(self.judge, JUDGE_END_TIMEOUT_S)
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
        if status in (0, 1) and self.feed.lost is None:
            return status
        self._report_from_trace(status)
        return EXIT_JUDGE_LOST

    def _report_from_trace(self, status: int | None) -> None:
        """The judge was lost: judge what it recorded, offline, and say so.

        The trace is flushed as it grows, so it holds the calls the judge
        recorded before it ended; the calls after were forwarded unjudged.
        """
        # lazy: the forwarding process reads a trace only once its judge is lost
        from conformance.report.mcap_trace import TraceError

        # lazy: and only then loads the verifier and its reports
        from conformance.report.verifier_report import publish_verdicts
        from conformance.traffic.recorded import verify_trace  # lazy: as above

        how = "was killed" if status is None or status < 0 else f"exited {status}"
        reason = (
            f"the judge process {how} before the end; the calls after the last one "
            "in the trace were forwarded but not judged"
        )
        trace = self.report_dir / "trace.mcap"
        try:
            report, records, _ = verify_trace(trace)
        except (TraceError, OSError) as exc:
            self.say(f"jara-conform proxy: {reason}; no report: {exc}", err=True)
            return
        report["summary"]["completed"] = False
        report["abort_reason"] = reason
        report["verifier"]["source"] = "proxy"
        self.say(f"jara-conform proxy: {reason}", err=True)
        try:
            publish_verdicts(report, records, self.report_dir, self.say)
        except OSError as exc:
            self.say(f"jara-conform proxy: cannot write the report: {exc}", err=True)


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
    """Reach the arm, start the judge, serve the two forwarding objects.

    Raises :class:`ProxyError` (or ``conformance.link.target.TargetError``) when
    it cannot; the process must not have an ORB yet.
    """
    import omniORB
    from omniORB import CORBA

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
    try:
        return _serve(
            orb,
            poa,
            open_target(common_ref, middle_ref, FORWARD_DEADLINE_S * timeout_scale),
            host,
            report_dir,
            say,
            {
                "level": level,
                "timeout_scale": timeout_scale,
                "feedback_noise": DEFAULT_FEEDBACK_NOISE_RAD
                if feedback_noise is None
                else feedback_noise,
            },
        )
    except BaseException:
        orb.destroy()
        raise


def _serve(
    orb: Any,
    poa: Any,
    target: Any,
    host: str,
    report_dir: Path,
    say: Any,
    judging: dict,
) -> ProxyHandle:
    """Ask the arm who it is, start the judge, then serve (the ORB is ours)."""
    from omniORB import CORBA

    try:
        ret, info = target.common.getManipInfo()
    except CORBA.Exception as exc:
        raise ProxyError(f"the arm's getManipInfo failed: {exc}") from exc
    manip_info = to_jsonable(info) if ret.id == 0 else None
    targets = {"common": target.common}
    if target.middle is not None:
        targets["middle"] = target.middle
    keys = {"common": COMMON_KEY, "middle": MIDDLE_KEY}
    forwarder = Forwarder(targets, None)
    for interface in targets:
        servant = servant_class(interface, forwarder)()
        poa.activate_object_with_id(keys[interface].encode(), servant)
    ior = orb.object_to_string(poa.id_to_reference(COMMON_KEY.encode()))
    real_port = _iiop_port(ior)
    urls = {
        interface: _corbaloc(host, real_port, keys[interface]) for interface in targets
    }
    judge, feed_fd = start_judge(
        {
            **judging,
            "report_dir": str(report_dir),
            "manip_info": manip_info,
            "started": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "target": {
                "common": target.common_ref,
                "middle": target.middle_ref,
                "manip_info": manip_info,
                "proxy": {"common": urls["common"], "middle": urls.get("middle")},
            },
        }
    )
    feed = JudgeFeed(feed_fd, forwarder.busy, say)
    forwarder.on_done = feed.add
    poa._get_the_POAManager().activate()
    return ProxyHandle(
        orb=orb,
        poa=poa,
        forwarder=forwarder,
        feed=feed,
        judge=judge,
        report_dir=report_dir,
        common_url=urls["common"],
        middle_url=urls.get("middle"),
        say=say,
    )


def proxy_command(args: argparse.Namespace) -> int:
    """The ``proxy`` program: serve, forward and judge until SIGINT/SIGTERM."""
    if not (math.isfinite(args.timeout_scale) and args.timeout_scale > 0):
        _say("jara-conform proxy: --timeout-scale must be a positive number", err=True)
        return EXIT_USAGE
    noise = None
    if args.profile:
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
    status = handle.stop()  # the judge prints the summary and where the reports are
    # Everything is written and closed, and the ORB is destroyed; omniORB's
    # C++ teardown at interpreter exit can still abort ("terminate called
    # without an active exception") when the machine is loaded, turning a
    # clean run's status into SIGABRT. So end here, with the status.
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)
