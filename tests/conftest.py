"""Shared fixtures: a client ORB and a factory of real ``serve`` processes.

``serve(*args)`` starts ``python -m reference_impl --out FILE ARGS`` on a free
loopback port, waits (with a deadline) for its two-line out file, and returns
a ``ServedArm`` with the references and the pid. Every process it started is
stopped at teardown by its pid: SIGTERM, then SIGKILL after a deadline.

Waiting times scale with ``JARA_TEST_TIMEOUT_SCALE`` (default 1), for slow or
loaded machines.
"""

from __future__ import annotations

import compileall
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jara_idl
import pytest
from hypothesis import settings

# The project's own property tests draw the same examples every run, so that
# a submission's CI cannot fail by the luck of a draw (a generator bug found
# so, a soft limit rounded past its hard one, is fixed in
# reference_impl/benign_arms.py). JARA_TEST_RANDOM=1 draws afresh, to hunt.
settings.register_profile("project", derandomize=True, print_blob=True)
settings.register_profile("hunt", print_blob=True)
settings.load_profile("hunt" if os.environ.get("JARA_TEST_RANDOM") else "project")

REPO_ROOT = Path(__file__).resolve().parent.parent
TIMEOUT_SCALE = float(os.environ.get("JARA_TEST_TIMEOUT_SCALE", "1"))
# Start-up imports numpy, Pinocchio and the stubs: seconds on a loaded machine.
SERVE_START_TIMEOUT_S = 30.0 * TIMEOUT_SCALE
SERVE_STOP_TIMEOUT_S = 10.0 * TIMEOUT_SCALE
CLIENT_CALL_TIMEOUT_MS = int(10_000 * TIMEOUT_SCALE)
OUT_FILE_POLL_S = 0.02

JARA_ARM, JARA_ARM__POA = jara_idl.load()

# The packages whose modules the tests' processes import: the suite, the
# reference arm and the stubs' loader (pyproject.toml's packages).
COMPILED_PACKAGES = ("conformance", "reference_impl", "idl")


def pytest_configure(config: pytest.Config) -> None:
    """Compile the project's own modules once for the whole session.

    The tests start a few hundred processes of the suite and the reference
    arm. Where Python is asked not to write bytecode (PYTHONDONTWRITEBYTECODE,
    as on this project's CI machines), each of them compiled every module of
    the project again from source: about two seconds a run. The bytecode goes
    where Python looks for it, beside the sources (``__pycache__``, which git
    ignores); installed packages have theirs already.
    """
    if sys.dont_write_bytecode:
        for package in COMPILED_PACKAGES:
            compileall.compile_dir(REPO_ROOT / package, quiet=1)


def serve_command(*args: str) -> list[str]:
    """The command line of the serve program with ``args``."""
    return [sys.executable, "-m", "reference_impl", *args]


def _run_serve(*args: str, timeout_s: float = SERVE_START_TIMEOUT_S) -> Any:
    """Run a serve program that is expected to exit on its own (bad options,
    ``--list-models``); ``subprocess.run`` kills it if the deadline passes."""
    return subprocess.run(
        serve_command(*args),
        capture_output=True,
        text=True,
        timeout=timeout_s,
        cwd=REPO_ROOT,
    )


@dataclass
class ServedArm:
    """One running serve process and what it published."""

    proc: subprocess.Popen[bytes]
    out_file: Path
    stdout_file: Path
    stderr_file: Path
    common_url: str = ""
    middle_url: str = ""
    common: Any = None
    middle: Any = None
    _orb: Any = field(default=None, repr=False)

    @property
    def pid(self) -> int:
        return self.proc.pid

    def stdout(self) -> str:
        return self.stdout_file.read_text()

    def stderr(self) -> str:
        return self.stderr_file.read_text()

    def send_signal(self, signum: int) -> None:
        os.kill(self.pid, signum)

    def stop(
        self, signum: int = signal.SIGTERM, timeout_s: float = SERVE_STOP_TIMEOUT_S
    ) -> int | None:
        """Send ``signum`` and wait for the exit; returns the exit status, or
        None when it had to be killed."""
        if self.proc.poll() is not None:
            return self.proc.returncode
        os.kill(self.pid, signum)
        try:
            return self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            os.kill(self.pid, signal.SIGKILL)
            self.proc.wait()
            return None


def _read_lines(path: Path) -> dict[str, str]:
    refs = {}
    for line in path.read_text().splitlines():
        name, _, ref = line.partition(": ")
        refs[name] = ref
    return refs


@pytest.fixture
def run_serve() -> Callable[..., Any]:
    """``run_serve(*args)``: run a serve program that exits on its own and
    return its ``CompletedProcess`` (text stdout and stderr)."""
    return _run_serve


@pytest.fixture(scope="session")
def client_orb() -> Iterator[Any]:
    """The test process's ORB, with a client call timeout on every call.

    Its endpoint is loopback, so anything a test serves from this process is
    not reachable from the network either.
    """
    import omniORB
    from omniORB import CORBA

    args = [sys.argv[0], "-ORBendPoint", "giop:tcp:127.0.0.1:"]
    orb = CORBA.ORB_init(args, CORBA.ORB_ID)
    omniORB.setClientCallTimeout(CLIENT_CALL_TIMEOUT_MS)
    yield orb


def connect(orb: Any, common_url: str, middle_url: str) -> tuple[Any, Any]:
    """Narrowed references to the Common and Middle objects."""
    common = orb.string_to_object(common_url)._narrow(
        JARA_ARM.ManipulatorCommonInterface_Common
    )
    middle = orb.string_to_object(middle_url)._narrow(
        JARA_ARM.ManipulatorCommonInterface_Middle
    )
    return common, middle


ServeFactory = Callable[..., ServedArm]


def _starter(
    folder: Path, orb: Any, started: list[ServedArm]
) -> Callable[..., ServedArm]:
    def start(*args: str, wait: bool = True) -> ServedArm:
        index = len(started)
        out_file = folder / f"serve{index}.refs"
        stdout_file = folder / f"serve{index}.stdout"
        stderr_file = folder / f"serve{index}.stderr"
        with stdout_file.open("wb") as out, stderr_file.open("wb") as err:
            proc = subprocess.Popen(
                serve_command("--out", str(out_file), *args),
                stdout=out,
                stderr=err,
                cwd=REPO_ROOT,
            )
        arm = ServedArm(proc, out_file, stdout_file, stderr_file, _orb=orb)
        started.append(arm)
        if not wait:
            return arm
        deadline = time.monotonic() + SERVE_START_TIMEOUT_S
        while not out_file.exists():
            if proc.poll() is not None:
                pytest.fail(
                    f"serve {' '.join(args)} exited with {proc.returncode} before "
                    f"it was ready: {arm.stderr().strip()}"
                )
            if time.monotonic() > deadline:
                pytest.fail(f"serve {' '.join(args)} not ready in time")
            time.sleep(OUT_FILE_POLL_S)
        refs = _read_lines(out_file)
        arm.common_url, arm.middle_url = refs["common"], refs["middle"]
        arm.common, arm.middle = connect(orb, arm.common_url, arm.middle_url)
        return arm

    return start


@pytest.fixture
def serve(tmp_path: Path, client_orb: Any) -> Iterator[ServeFactory]:
    """A factory: ``serve(*args, wait=True)`` starts a serve process.

    With ``wait`` (the default) it returns once the out file exists, with the
    references narrowed; without, it returns at once (for tests of start-up).
    The processes are stopped when the test ends.
    """
    started: list[ServedArm] = []
    yield _starter(tmp_path, client_orb, started)
    for arm in started:
        arm.stop(signal.SIGTERM)


@pytest.fixture(scope="module")
def serve_module(
    tmp_path_factory: pytest.TempPathFactory, client_orb: Any
) -> Iterator[ServeFactory]:
    """As ``serve``, but the processes live until the module's tests end
    (for a file of tests that share one arm and reset it between tests)."""
    started: list[ServedArm] = []
    yield _starter(tmp_path_factory.mktemp("serve"), client_orb, started)
    for arm in started:
        arm.stop(signal.SIGTERM)
