"""Who can press the arm's emergency stop in a run: a person at the arm
(:class:`OperatorStop`, ``--operator``) or the bundled reference's simulated
stop (:class:`SignalledStop`); the known-state reset presses and releases it
(``ArmState.press_emergency_stop``) for the cases that need it."""

from __future__ import annotations

import os
import signal
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from conformance.suite.arm_errors import ArmStateError


class EmergencyStop(Protocol):
    """Someone or something that can press the arm's emergency stop."""

    who: str  # for messages: "the operator", "the reference's simulated stop"

    def press(self) -> bool:
        """Press it (and keep it pressed); False when that cannot be done."""

    def release(self) -> None:
        """Release it again."""


@dataclass
class OperatorStop:
    """A person at the arm (``--operator``), asked on the terminal."""

    ask: Callable[[str], bool]  # prompt -> False when the person cannot
    who: str = "the operator"

    def press(self) -> bool:
        return self.ask(
            "OPERATOR: press the arm's emergency stop now and keep it pressed, "
            "then press Enter (type 'no' and Enter if you cannot)"
        )

    def release(self) -> None:
        self.ask("OPERATOR: release the emergency stop now, then press Enter")


@dataclass
class SignalledStop:
    """The bundled reference's simulated emergency stop, through its own
    public control (``jara-conform serve``: SIGUSR1 presses it, SIGUSR2
    releases it), sent to the process the run started. The suite never
    imports the reference; the effect is judged through CORBA like any other.
    """

    pid: int
    who: str = "the bundled reference's simulated emergency stop"

    @classmethod
    def of_child(cls, pid: int) -> SignalledStop:
        """Only a child of this process is ever signalled (a pid given by
        mistake must not receive a SIGUSR1, which would end most programs)."""
        try:
            with open(f"/proc/{pid}/stat", encoding="ascii") as stat:
                # "pid (comm) state ppid ...": comm may hold spaces and ")".
                ppid = int(stat.read().rpartition(")")[2].split()[1])
        except (OSError, ValueError, IndexError) as exc:
            raise ArmStateError(f"no reference process {pid}: {exc}") from exc
        if ppid != os.getpid():
            raise ArmStateError(
                f"process {pid} is not a reference arm this run started"
            )
        return cls(pid)

    def press(self) -> bool:
        return self._send(signal.SIGUSR1)

    def release(self) -> None:
        self._send(signal.SIGUSR2)

    def let_go(self) -> None:
        """SIGTERM: the reference stops its motion and exits (serve's
        contract); whoever started it still waits for it."""
        self._send(signal.SIGTERM)

    def _send(self, signum: int) -> bool:
        try:
            os.kill(self.pid, signum)
        except ProcessLookupError:
            return False  # gone: the calls that follow say so
        return True
