"""Safety on a real arm: the envelope every motion of the run is checked
against (:func:`install_guard`, conformance/link/envelope.py), the consent to
move an arm that is not the bundled reference (:func:`confirm_motion`), and
Ctrl-C or SIGTERM stopping the arm at once (:class:`StopOnSignal`)."""

from __future__ import annotations

import pytest

from conformance.link.envelope import (
    EnvelopeGuard,
    EnvelopeLimits,
    describe_limits,
    narrowed_box,
)
from conformance.suite import console
from conformance.suite.opening import ArmSetupError
from conformance.suite.results import ALLOW_INVALID_MOTIONS, needs_option
from conformance.suite.session import Session


def invalid_motion_reason(item: pytest.Item) -> str:
    """Why a case marked ``invalid_motion`` is left out (``skipped``, and its
    rule with it: see conformance/suite/results.py)."""
    mark = item.get_closest_marker("invalid_motion")
    what = "invalid motion arguments"
    if mark is not None and mark.args:
        what = mark.args[0]
    return needs_option(
        ALLOW_INVALID_MOTIONS,
        f"the case sends {what}, which a faulty arm might act on",
    )


def install_guard(run: Session) -> None:
    """The envelope every motion of the run is checked against, from the
    profile and the baseline just read; both clients share it."""

    base = run.arm.baseline
    env = run.profile.envelope
    limits = EnvelopeLimits(
        joint_box=tuple(narrowed_box(base.soft_limit_joint, env.joint_box)),
        soft_limits=tuple(base.soft_limit_joint),
        speed_ratio_cap_percent=env.speed_ratio_cap_percent,
        workspace_box=env.workspace_box,
        max_speed_joint=tuple(base.max_speed_joint) if base.max_speed_joint else None,
        max_speed_cartesian=base.max_speed_cartesian,
        home=tuple(base.home) if base.home else None,
        base_offset=tuple(tuple(r) for r in base.base_offset)
        if base.base_offset
        else None,
        still_window_s=run.timing.still_window_s,
        still_rad=run.arm.still_rad,
    )
    run.guard = EnvelopeGuard(limits, base.start_joint)
    for client in (run.common, run.middle):
        if client is not None:
            client.guard = run.guard


def refuse_without_terminal(run: Session) -> None:
    """No terminal to confirm motion on, and no --yes: refused before the
    target is called (the arm could only be refused after it was read)."""
    import sys

    options = run.options
    if options.bundled_reference or options.assume_yes or not options.middle_ref:
        return
    if not sys.stdin.isatty():
        raise ArmSetupError(
            "the target is not the bundled reference and there is no terminal "
            "to confirm motion on: pass --yes to let the suite move the arm"
        )


def confirm_motion(run: Session) -> None:
    """Before the first motion of an arm that is not the bundled reference:
    ask, unless --yes; without a terminal to ask on, refuse to move it."""
    options = run.options
    if options.bundled_reference or options.assume_yes or run.middle is None:
        return
    refuse_without_terminal(run)

    console.line("The suite is about to move the arm under test, inside:")
    for text in describe_limits(run.guard.limits):
        console.line(f"  {text}")
    console.line("Type 'yes' and Enter to go on (anything else stops the run):")
    try:
        answer = input()
    except EOFError:
        answer = ""
    if answer.strip().lower() not in ("yes", "y"):
        raise ArmSetupError("motion was not confirmed: nothing was moved")


class StopOnSignal:
    """Ctrl-C or SIGTERM at any moment: ``stop`` goes to the arm at once,
    from a thread of its own (the main thread may be waiting on a call); the
    guard then refuses every motion, and the case ends with KeyboardInterrupt
    at its next call (or the run at the next case), through pytest's
    interruption path, with the partial report. Both signals take that one
    path: raised from a signal handler, the interruption could land inside an
    ORB up-call, which swallows it."""

    _active: StopOnSignal | None = None

    def __init__(self, run: Session) -> None:
        import signal
        import socket
        import threading

        self.run = run
        self.reader, self.writer = socket.socketpair()
        self.writer.setblocking(False)
        self.previous_fd = signal.set_wakeup_fd(self.writer.fileno())
        self.previous_term = signal.signal(signal.SIGTERM, _note_signal)
        self.previous_int = signal.signal(signal.SIGINT, _note_signal)
        self.thread = threading.Thread(
            target=self._watch, name="jara-stop-on-signal", daemon=True
        )
        self.thread.start()

    @classmethod
    def install(cls, run: Session) -> None:
        import threading

        if run.middle is None:
            return  # nothing moves without a Middle object
        if threading.current_thread() is not threading.main_thread():
            return  # signals reach the main thread only
        cls._active = cls(run)

    def _watch(self) -> None:
        import signal

        while True:
            try:
                data = self.reader.recv(64)
            except OSError:
                return
            if not data:
                return  # closed: the run is over
            if {signal.SIGINT, signal.SIGTERM} & set(data):
                # No motion after this one stop, whatever the case goes on to
                # do before the interruption reaches it.
                self.run.interrupted = True
                self.run.guard.halt("the run was interrupted (Ctrl-C or SIGTERM)")
                self.run.middle.call("stop")

    @classmethod
    def uninstall(cls) -> None:
        import signal

        active, cls._active = cls._active, None
        if active is None:
            return
        signal.set_wakeup_fd(active.previous_fd)
        signal.signal(signal.SIGTERM, active.previous_term)
        signal.signal(signal.SIGINT, active.previous_int)
        active.writer.close()
        active.reader.close()


def _note_signal(signum, frame) -> None:
    """Nothing here: the wakeup fd wakes the watcher thread, which acts."""
