"""Start the bundled reference arm as a separate process, and stop it by pid.

``jara-conform run`` with no target tests the reference like any other arm:
through the addresses it prints, never by importing it; the run also presses
its simulated emergency stop, through the reference's own control (SIGUSR1 and
SIGUSR2 to its pid, see ``conformance.suite.emergency_stop.SignalledStop``).

The reference runs in a session of its own, so that Ctrl-C (SIGINT to the
terminal's process group) reaches the suite alone: the suite sends stop, puts
the arm's settings back and writes the report while the reference still
answers, and only then stops it (:meth:`ReferenceArm.stop`). On Linux it also
gets SIGTERM from the kernel if the thread that started it dies without
stopping it (killed, or a hang-up), so it never outlives the run.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import IO

START_TIMEOUT_S = 60.0
STOP_TIMEOUT_S = 10.0


class ReferenceError_(RuntimeError):
    """The reference arm did not start."""


@dataclass
class ReferenceArm:
    process: subprocess.Popen
    common_ref: str
    middle_ref: str | None
    log_path: Path
    # Where the log is copied once the process has ended (where it could not
    # be moved into the report folder: SpawnedReference.move_log).
    log_copy: Path | None = None

    @property
    def pid(self) -> int:
        return self.process.pid

    def stop(self) -> None:
        """SIGTERM, then SIGKILL if it does not exit in time; reaped."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(STOP_TIMEOUT_S)
        if self.log_copy is not None:
            with contextlib.suppress(OSError):
                shutil.copyfile(self.log_path, self.log_copy)
                self.log_path.unlink()
                self.log_path.parent.rmdir()
                self.log_path = self.log_copy
            self.log_copy = None


def parse_target_lines(text: str) -> tuple[str | None, str | None]:
    common = middle = None
    for raw in text.splitlines():
        key, _, value = raw.partition(":")
        if key.strip() == "common":
            common = value.strip()
        elif key.strip() == "middle":
            middle = value.strip()
    return common, middle


PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def _die_with_parent() -> Callable[[], None] | None:
    """A ``preexec_fn`` that asks Linux to send the child SIGTERM when the
    thread that started it dies; None elsewhere. The libc function is looked
    up here, before the fork: the child only calls it."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        prctl = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True).prctl
    except (OSError, AttributeError):
        return None
    parent = os.getpid()

    def preexec() -> None:
        prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
        if os.getppid() != parent:  # the parent died before prctl took hold
            os.kill(os.getpid(), signal.SIGTERM)

    return preexec


def serve_args_of(fault: str | None) -> tuple[str, ...]:
    """The options of ``serve`` for a variant of the reference (none for the
    reference itself)."""
    return ("--fault", fault) if fault else ()


@dataclass
class SpawnedReference:
    """A reference process started, not yet known to be ready.

    :func:`spawn_reference` may start it before the run has checked its
    report folder (the imports of the run overlap the reference's own
    start-up): its log then goes to a temporary file until
    :func:`start_reference` moves it into that folder.
    """

    process: subprocess.Popen
    out_file: Path
    log: IO[str]
    log_path: Path
    # The log's final place where it could not be moved there (another file
    # system): copied at the end (ReferenceArm.stop).
    log_copy: Path | None = None
    # Taken over by start_reference, which stops it from then on.
    taken: bool = False

    def move_log(self, path: Path) -> None:
        if path == self.log_path:
            return
        try:
            os.replace(self.log_path, path)  # the process keeps writing to it
            self.log_path = path
        except OSError:
            self.log_copy = path

    def stop(self) -> None:
        """Stop the process (by its pid) and remove its temporary files."""
        arm = ReferenceArm(self.process, "", None, self.log_path, self.log_copy)
        arm.stop()
        self.log.close()
        self.out_file.unlink(missing_ok=True)
        if arm.log_path.parent == self.out_file.parent:
            arm.log_path.unlink(missing_ok=True)  # never moved out: temporary
        with contextlib.suppress(OSError):
            self.out_file.parent.rmdir()


def spawn_reference(
    model: str, extra_args: tuple[str, ...] = (), log_path: Path | None = None
) -> SpawnedReference:
    """Start the bundled reference arm (model ``model``, ``serve`` options
    ``extra_args``) without waiting for it; its log goes to ``log_path``, or
    to a temporary file."""
    out_dir = Path(tempfile.mkdtemp(prefix="jara-ref-"))
    out_file = out_dir / "target.txt"
    log_path = log_path or out_dir / "reference-arm.log"
    log = open(log_path, "w", encoding="utf-8")  # noqa: SIM115 - lives with the process
    cmd = [
        sys.executable,
        "-m",
        "reference_impl",
        "--model",
        model,
        "--host",
        "127.0.0.1",
        "--out",
        str(out_file),
        *extra_args,
    ]
    # A session of its own: Ctrl-C (SIGINT to the terminal's process group)
    # reaches the suite only, which stops the arm, puts its settings back,
    # writes the report and then stops the reference (ReferenceArm.stop).
    process = subprocess.Popen(
        cmd,
        stdout=log,
        stderr=subprocess.STDOUT,
        stdin=subprocess.DEVNULL,
        start_new_session=True,
        preexec_fn=_die_with_parent(),  # noqa: PLW1509 - prctl only, no locks
    )
    return SpawnedReference(process, out_file, log, log_path)


def start_reference(
    model: str,
    log_dir: Path,
    extra_args: tuple[str, ...] = (),
    while_starting: Callable[[], object] | None = None,
    spawned: SpawnedReference | None = None,
) -> ReferenceArm:
    """Start the bundled reference arm (or take over ``spawned``, started
    with the same model and options) and wait until it is ready; its log is
    ``log_dir``/reference-arm.log.

    ``while_starting`` is called once the process is started and before the
    wait: work the caller needs anyway (its imports) overlaps the arm's own
    start-up.
    """
    log_dir.mkdir(parents=True, exist_ok=True)
    final_log = log_dir / "reference-arm.log"
    if spawned is None:
        spawned = spawn_reference(model, extra_args, final_log)
    else:
        spawned.move_log(final_log)
    process, out_file, log = spawned.process, spawned.out_file, spawned.log
    limit = time.monotonic() + START_TIMEOUT_S
    try:
        if while_starting is not None:
            while_starting()
        while True:
            if out_file.exists():
                common, middle = parse_target_lines(out_file.read_text())
                if common:
                    return ReferenceArm(
                        process, common, middle, spawned.log_path, spawned.log_copy
                    )
            if process.poll() is not None:
                log.flush()
                text = spawned.log_path.read_text(errors="replace")
                tail = text.strip().splitlines()[-3:]
                raise ReferenceError_(
                    f"the reference arm exited ({process.returncode}) before it "
                    f"was ready: {' / '.join(tail) or 'no output'}"
                )
            if time.monotonic() > limit:
                process.kill()
                process.wait()
                raise ReferenceError_(
                    f"the reference arm was not ready after {START_TIMEOUT_S:.0f} s"
                )
            time.sleep(0.05)
    except BaseException:
        # Ctrl-C while it starts (it is in a session of its own: the signal
        # did not reach it) or not ready: never left running.
        spawned.stop()
        raise
    finally:
        out_file.unlink(missing_ok=True)
        with contextlib.suppress(OSError):
            out_file.parent.rmdir()
