"""Start the bundled reference arm as a separate process, and stop it by pid.

``jara-conform run`` with no target tests the reference like any other arm:
through the addresses it prints, never by importing it.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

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

    def stop(self) -> None:
        """SIGTERM, then SIGKILL if it does not exit in time."""
        if self.process.poll() is not None:
            return
        self.process.send_signal(signal.SIGTERM)
        try:
            self.process.wait(STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait(STOP_TIMEOUT_S)


def parse_target_lines(text: str) -> tuple[str | None, str | None]:
    common = middle = None
    for raw in text.splitlines():
        key, _, value = raw.partition(":")
        if key.strip() == "common":
            common = value.strip()
        elif key.strip() == "middle":
            middle = value.strip()
    return common, middle


def start_reference(
    model: str, log_dir: Path, extra_args: tuple[str, ...] = ()
) -> ReferenceArm:
    log_dir.mkdir(parents=True, exist_ok=True)
    log_path = log_dir / "reference-arm.log"
    out_dir = Path(tempfile.mkdtemp(prefix="jara-ref-"))
    out_file = out_dir / "target.txt"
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
    process = subprocess.Popen(
        cmd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL
    )
    limit = time.monotonic() + START_TIMEOUT_S
    try:
        while True:
            if out_file.exists():
                common, middle = parse_target_lines(out_file.read_text())
                if common:
                    return ReferenceArm(process, common, middle, log_path)
            if process.poll() is not None:
                log.flush()
                tail = log_path.read_text(errors="replace").strip().splitlines()[-3:]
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
    finally:
        if out_file.exists():
            os.unlink(out_file)
        os.rmdir(out_dir)
