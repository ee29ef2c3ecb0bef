"""A link with latency and jitter: a TCP forwarder that delays every byte.

    python -m reference_impl.delay_link --to HOST:PORT --out FILE
        [--latency-ms L] [--jitter-ms J] [--seed N] [--keys COMMON,MIDDLE]

Listens on a free loopback port and forwards every connection to ``--to``
(the served arm's IIOP endpoint); each chunk read from either side is written
to the other ``L`` ms plus a uniform draw in [0, ``J``] ms after it arrived
(seeded), never before the chunk ahead of it, so the byte stream keeps its
order, as TCP does. A client reaches the arm's objects through it by
corbaloc (``corbaloc::127.0.0.1:PORT/KEY``: the object key travels in each
request, so no IOR of the arm's own address is ever needed); the two lines
``common: REF`` / ``middle: REF`` of those references are written to
``--out`` once it listens. Ends on SIGTERM or SIGINT. It is a harness piece
for the benign-arm runs (``reference_impl/benign_arms.py``), not part of the
arm.
"""

from __future__ import annotations

import argparse
import random
import signal
import socket
import sys
import threading
import time
from collections import deque
from pathlib import Path

LOOPBACK_HOST = "127.0.0.1"
CHUNK_BYTES = 65536
MAX_LATENCY_MS = 1000.0
EXIT_USAGE = 2
DEFAULT_KEYS = ("JARA_ARM_Common", "JARA_ARM_Middle")
PROG = "python -m reference_impl.delay_link"


class _Direction:
    """One direction of one connection: chunks wait for their release time."""

    def __init__(self, source: socket.socket, sink: socket.socket, link: DelayLink):
        self.source, self.sink, self.link = source, sink, link
        self.pending: deque[tuple[float, bytes]] = deque()
        self.ready = threading.Condition()
        self.closed = False
        self.last_release = 0.0

    def read(self) -> None:
        try:
            while True:
                data = self.source.recv(CHUNK_BYTES)
                if not data:
                    break
                release = max(self.last_release, time.monotonic() + self.link.delay_s())
                self.last_release = release
                with self.ready:
                    self.pending.append((release, data))
                    self.ready.notify()
        except OSError:
            pass
        with self.ready:
            self.closed = True
            self.ready.notify()

    def write(self) -> None:
        try:
            while True:
                with self.ready:
                    while not self.pending and not self.closed:
                        self.ready.wait()
                    if not self.pending:
                        break
                    release, data = self.pending.popleft()
                wait_s = release - time.monotonic()
                if wait_s > 0:
                    time.sleep(wait_s)
                self.sink.sendall(data)
        except OSError:
            pass
        for sock in (self.sink, self.source):
            try:
                sock.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass


class DelayLink:
    """The forwarder: ``start()`` listens, ``stop()`` closes the listener."""

    def __init__(
        self,
        to_host: str,
        to_port: int,
        latency_ms: float = 0.0,
        jitter_ms: float = 0.0,
        seed: int = 0,
    ) -> None:
        self.to = (to_host, to_port)
        self.latency_s = latency_ms / 1000.0
        self.jitter_s = jitter_ms / 1000.0
        self._random = random.Random(seed)
        self._random_lock = threading.Lock()
        self._listener = socket.create_server((LOOPBACK_HOST, 0))
        self.port = int(self._listener.getsockname()[1])

    def delay_s(self) -> float:
        with self._random_lock:
            return self.latency_s + self._random.uniform(0.0, self.jitter_s)

    def start(self) -> None:
        threading.Thread(target=self._accept, name="delay-accept", daemon=True).start()

    def stop(self) -> None:
        self._listener.close()

    def _accept(self) -> None:
        while True:
            try:
                client, _ = self._listener.accept()
            except OSError:
                return  # the listener was closed
            try:
                server = socket.create_connection(self.to)
            except OSError:
                client.close()
                continue
            for sock in (client, server):
                sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            for source, sink in ((client, server), (server, client)):
                direction = _Direction(source, sink, self)
                for job in (direction.read, direction.write):
                    threading.Thread(target=job, daemon=True).start()


def _address(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise argparse.ArgumentTypeError(f"{text!r} is not HOST:PORT")
    return host, int(port)


def _milliseconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not 0.0 <= value <= MAX_LATENCY_MS:
        raise argparse.ArgumentTypeError(
            f"{text} is outside 0 to {MAX_LATENCY_MS:g} ms"
        )
    return value


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        print(f"{PROG}: {message}", file=sys.stderr)
        raise SystemExit(EXIT_USAGE)


def main(argv: list[str] | None = None) -> int:
    parser = _Parser(prog=PROG, description=__doc__.split("\n\n")[2])
    parser.add_argument("--to", type=_address, required=True, metavar="HOST:PORT")
    parser.add_argument("--out", type=Path, required=True, metavar="FILE")
    parser.add_argument("--latency-ms", type=_milliseconds, default=0.0)
    parser.add_argument("--jitter-ms", type=_milliseconds, default=0.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--keys", default=",".join(DEFAULT_KEYS), metavar="C,M")
    args = parser.parse_args(argv)
    keys = args.keys.split(",")
    if len(keys) != 2 or not all(keys):
        return _fail(f"--keys {args.keys!r}: give two object keys, COMMON,MIDDLE")
    try:
        link = DelayLink(*args.to, args.latency_ms, args.jitter_ms, args.seed)
    except OSError as exc:
        return _fail(f"cannot listen on {LOOPBACK_HOST}: {exc.strerror}")
    link.start()
    lines = "".join(
        f"{name}: corbaloc::{LOOPBACK_HOST}:{link.port}/{key}\n"
        for name, key in zip(("common", "middle"), keys, strict=True)
    )
    temp = args.out.with_name(args.out.name + ".tmp")
    try:
        temp.write_text(lines)
        temp.replace(args.out)
    except OSError as exc:
        link.stop()
        return _fail(f"cannot write --out {args.out}: {exc.strerror}")
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    while not stop.wait(1.0):
        pass
    link.stop()
    return 0


def _fail(message: str) -> int:
    print(f"{PROG}: {message}", file=sys.stderr)
    return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
