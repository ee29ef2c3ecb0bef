"""Serve a drawn benign arm, run the suite against it, and say what it accused.

    python -m reference_impl.benign_harness serve --config JSON --dir DIR

serves one arm of ``reference_impl.benign_arms`` (a JSON text of
``BenignArm.to_json``) until SIGTERM or SIGINT: the reference in a process of
its own with the arm's serve options, the arm's settings made through CORBA
(:func:`apply_settings`), then the delay link in front of it. It writes
``DIR/target.txt`` (the link's ``common:`` / ``middle:`` lines, what
``jara-conform run --target-file`` reads), ``DIR/arm.txt`` (the arm's own
lines), ``DIR/profile.toml`` and ``DIR/arm.json``, and prints the
``jara-conform run`` command that tests it.

:class:`ServedBenignArm` is the same from a program (the e2e test and
``benchmarks/benign_sweep.py``); :func:`run_suite` runs ``jara-conform run``
against it and returns the :class:`Accusation` list (a rule ``fail`` or
``error``: a drawn arm is conformant, so any is a false positive unless the
configuration is not). Every process is stopped by its pid. The suite never
imports this module.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from reference_impl.benign_arms import (
    BenignArm,
    ConfigError,
    link_args,
    profile_toml,
    serve_args,
)
from reference_impl.models import load_model

REPO_ROOT = Path(__file__).resolve().parent.parent
TIMEOUT_SCALE = float(os.environ.get("JARA_TEST_TIMEOUT_SCALE", "1"))
START_TIMEOUT_S = 60.0 * TIMEOUT_SCALE
STOP_TIMEOUT_S = 10.0 * TIMEOUT_SCALE
CALL_TIMEOUT_MS = int(10_000 * TIMEOUT_SCALE)
# The move to the drawn home: the slowest draw (0.1 x speed, 2 s accel) takes
# seconds; this bounds it.
HOME_MOVE_TIMEOUT_S = 120.0 * TIMEOUT_SCALE
# The ratio the harness moves home at, and the distance that counts as there.
HOME_MOVE_RATIO_PERCENT = 50
HOME_REACHED_RAD = 1e-3
# The control point at the start must lie this far inside the Cartesian box.
BOX_MARGIN_M = 0.01
POLL_S = 0.02
# A full strict run of a slow drawn arm takes minutes.
RUN_TIMEOUT_S = 1800.0 * TIMEOUT_SCALE
BIT_MOVING = 0x02
OK = 0
ACCUSING = ("fail", "error")
PROG = "python -m reference_impl.benign_harness"


class HarnessError(Exception):
    """The drawn arm could not be served as drawn (a harness failure, not an
    accusation by the suite)."""


@dataclass
class Accusation:
    """A rule the suite did not pass on a drawn arm."""

    rule: str
    verdict: str
    message: str
    rerun: str


@dataclass
class SuiteOutcome:
    exit_status: int | None
    accusations: list[Accusation]
    seconds: float
    report_dir: Path
    command: list[str]
    counts: dict[str, int] = field(default_factory=dict)


def _orb() -> Any:
    import omniORB
    from omniORB import CORBA

    if omniORB.orb is None:
        args = [PROG, "-ORBendPoint", "giop:tcp:127.0.0.1:"]
        CORBA.ORB_init(args, CORBA.ORB_ID)
        omniORB.setClientCallTimeout(CALL_TIMEOUT_MS)
    return omniORB.orb


def _read_lines(path: Path) -> dict[str, str]:
    refs = {}
    for line in path.read_text().splitlines():
        name, _, ref = line.partition(": ")
        refs[name] = ref
    return refs


def _start(command: list[str], out: Path, log: Path) -> subprocess.Popen[bytes]:
    """Start ``command`` and wait until it has written ``out``."""
    with log.open("wb") as stderr:
        proc = subprocess.Popen(
            command,
            stdout=subprocess.DEVNULL,
            stderr=stderr,
            stdin=subprocess.DEVNULL,
            cwd=REPO_ROOT,
        )
    deadline = time.monotonic() + START_TIMEOUT_S
    while not out.exists():
        if proc.poll() is not None or time.monotonic() > deadline:
            _stop(proc)
            raise HarnessError(
                f"{shlex.join(command)} did not start: "
                f"{log.read_text(errors='replace')[-500:]}"
            )
        time.sleep(POLL_S)
    return proc


def _stop(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is not None:
        return
    os.kill(proc.pid, signal.SIGTERM)
    try:
        proc.wait(timeout=STOP_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()


def _code(result: Any) -> int:
    ret = result[0] if isinstance(result, tuple) else result
    return int(ret.id)


def _expect_ok(what: str, result: Any) -> Any:
    ret = result[0] if isinstance(result, tuple) else result
    if int(ret.id) != OK:
        raise HarnessError(f"{what} answered {ret.id} ({ret.comment!r})")
    return result


def apply_settings(arm: BenignArm, common: Any, middle: Any) -> None:
    """Make the drawn settings through CORBA, as a client would, and leave the
    arm at its new home with the servo off and the speed ratios at 0.

    Home first (the soft limits are narrowed around it, and an arm standing
    outside its soft limits could not move), then the move there, then the
    narrowed soft limits. HarnessError if the arm refuses one, or if the
    drawn offsets leave the control point outside the Cartesian box.
    """
    import jara_idl

    jara, _ = jara_idl.load()
    hg = [list(row) for row in arm.base_offset]
    _expect_ok("setBaseOffset", middle.setBaseOffset(hg))
    hg = [list(row) for row in arm.control_point_offset]
    _expect_ok("setControlPointOffset", middle.setControlPointOffset(hg))
    _expect_ok("setMaxSpeedJoint", middle.setMaxSpeedJoint(list(arm.max_speed_joint)))
    speed = jara.CartesianSpeed(
        arm.max_speed_translation_m_s, arm.max_speed_rotation_rad_s
    )
    _expect_ok("setMaxSpeedCartesian", middle.setMaxSpeedCartesian(speed))
    _expect_ok(
        "setMinAccelTimeJoint", middle.setMinAccelTimeJoint(arm.min_accel_time_joint_s)
    )
    _expect_ok(
        "setMinAccelTimeCartesian",
        middle.setMinAccelTimeCartesian(arm.min_accel_time_cartesian_s),
    )
    _expect_ok("setHome", middle.setHome(list(arm.home)))
    _expect_ok("servoON", common.servoON())
    _expect_ok("setSpeedJoint", middle.setSpeedJoint(HOME_MOVE_RATIO_PERCENT))
    _expect_ok("goHome", middle.goHome())
    _wait_at(common, arm.home)
    limits = [jara.LimitValue(upper=up, lower=lo) for lo, up in arm.soft_limits]
    _expect_ok("setSoftLimitJoint", common.setSoftLimitJoint(limits))
    _expect_ok("servoOFF", common.servoOFF())
    _expect_ok("setSpeedJoint", middle.setSpeedJoint(0))
    _check_inside_box(middle)


def _wait_at(common: Any, home: tuple[float, ...]) -> None:
    deadline = time.monotonic() + HOME_MOVE_TIMEOUT_S
    while True:
        _, state = _expect_ok("getState", common.getState())
        _, q = _expect_ok("getFeedbackPosJoint", common.getFeedbackPosJoint())
        far = max(abs(a - b) for a, b in zip(q, home, strict=False))
        if not state & BIT_MOVING and far <= HOME_REACHED_RAD:
            return
        if time.monotonic() > deadline:
            raise HarnessError(
                f"the arm did not reach its drawn home in {HOME_MOVE_TIMEOUT_S:g} s "
                f"(state 0x{state:x}, {far:.3g} from it)"
            )
        time.sleep(POLL_S)


def _check_inside_box(middle: Any) -> None:
    _, pose = _expect_ok("getFeedbackPosCartesian", middle.getFeedbackPosCartesian())
    _, *box = _expect_ok("getSoftLimitCartesian", middle.getSoftLimitCartesian())
    for axis, row, limit in zip("xyz", pose.carPos, box, strict=True):
        p = row[3]
        if not limit.lower + BOX_MARGIN_M <= p <= limit.upper - BOX_MARGIN_M:
            raise HarnessError(
                f"the drawn offsets put the control point at {axis} = {p:.4f} m, "
                f"not {BOX_MARGIN_M} m inside the Cartesian box "
                f"[{limit.lower}, {limit.upper}]"
            )


class ServedBenignArm:
    """A drawn arm, served and set up, behind its delay link, in ``folder``.

    ``start()`` serves it (or raises HarnessError, having stopped what it
    started), ``stop()`` stops both processes by their pids, and a suite run
    by ``run_suite`` (from another thread) first.
    """

    def __init__(self, arm: BenignArm, folder: Path) -> None:
        self.arm = arm
        self.folder = folder
        self.target_file = folder / "target.txt"
        self.profile_file = folder / "profile.toml"
        self.arm_file = folder / "arm.txt"
        self.urdf = load_model(arm.model, gripper=arm.gripper).urdf_path
        self._procs: list[subprocess.Popen[bytes]] = []
        # The suite run against it while run_suite runs (stop() stops it too).
        self._suite: subprocess.Popen[bytes] | None = None

    def serve_command(self) -> list[str]:
        """The command that serves this arm by hand, exactly as drawn."""
        return [
            sys.executable,
            "-m",
            "reference_impl.benign_harness",
            "serve",
            "--config",
            self.arm.to_json(),
            "--dir",
            str(self.folder),
        ]

    def start(self) -> ServedBenignArm:
        self.folder.mkdir(parents=True, exist_ok=True)
        for stale in (self.target_file, self.arm_file):
            stale.unlink(missing_ok=True)
        (self.folder / "arm.json").write_text(self.arm.to_json() + "\n")
        self.profile_file.write_text(profile_toml(self.arm))
        try:
            serve = [
                sys.executable,
                "-m",
                "reference_impl",
                "--out",
                str(self.arm_file),
            ]
            serve += serve_args(self.arm)
            self._procs.append(_start(serve, self.arm_file, self.folder / "serve.log"))
            refs = _read_lines(self.arm_file)
            orb = _orb()
            import jara_idl

            jara, _ = jara_idl.load()
            common = orb.string_to_object(refs["common"])._narrow(
                jara.ManipulatorCommonInterface_Common
            )
            middle = orb.string_to_object(refs["middle"])._narrow(
                jara.ManipulatorCommonInterface_Middle
            )
            apply_settings(self.arm, common, middle)
            address = refs["common"].removeprefix("corbaloc::").split("/")[0]
            link = [
                sys.executable,
                "-m",
                "reference_impl.delay_link",
                "--to",
                address,
                "--out",
                str(self.target_file),
                *link_args(self.arm),
            ]
            self._procs.append(_start(link, self.target_file, self.folder / "link.log"))
        except BaseException:
            self.stop()
            raise
        return self

    def serve_log(self) -> str:
        path = self.folder / "serve.log"
        return path.read_text(errors="replace") if path.exists() else ""

    def stop(self) -> None:
        suite = self._suite
        if suite is not None:
            _stop(suite)
        for proc in reversed(self._procs):
            _stop(proc)
        self._procs.clear()

    def __enter__(self) -> ServedBenignArm:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def suite_command(
        self,
        seed: int,
        report_dir: Path,
        quick: bool = False,
        rules: str | None = None,
    ) -> list[str]:
        """``jara-conform run`` against this arm, at strict, every rule (or
        the ``rules`` globs)."""
        command = [
            sys.executable,
            "-m",
            "conformance.cli",
            "run",
            "--target-file",
            str(self.target_file),
            "--profile",
            str(self.profile_file),
            "--urdf",
            str(self.urdf),
            "--seed",
            str(seed),
            "--level",
            "strict",
            "--yes",
            "--allow-invalid-motions",
            "--report-dir",
            str(report_dir),
        ]
        if rules:
            command += ["--rules", rules]
        return [*command, "--quick"] if quick else command

    def run_suite(
        self, seed: int, quick: bool = False, rules: str | None = None
    ) -> SuiteOutcome:
        report_dir = self.folder / "report"
        command = self.suite_command(seed, report_dir, quick, rules)
        t0 = time.monotonic()
        with (self.folder / "suite.log").open("wb") as log:
            proc = subprocess.Popen(
                command,
                stdout=log,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                cwd=REPO_ROOT,
            )
            self._suite = proc
            status: int | None
            try:
                status = proc.wait(timeout=RUN_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                status = None
            finally:
                # Timed out, or interrupted (Ctrl-C here, or stop() from
                # another thread): stopped by its pid.
                _stop(proc)
                self._suite = None
        seconds = time.monotonic() - t0
        accusations, counts = _accusations(report_dir / "report.json", status)
        return SuiteOutcome(status, accusations, seconds, report_dir, command, counts)


def _accusations(
    report: Path, status: int | None
) -> tuple[list[Accusation], dict[str, int]]:
    if not report.exists():
        why = "timed out" if status is None else f"exited {status}"
        return [Accusation("(run)", "error", f"no report.json: the run {why}", "")], {}
    data = json.loads(report.read_text())
    found = []
    for rule in data["rules"]:
        if rule["verdict"] not in ACCUSING:
            continue
        cases = [c for c in rule.get("cases", []) if c["verdict"] in ACCUSING]
        message = rule.get("message") or "; ".join(
            f"{c['id']}: {c['message']}" for c in cases
        )
        found.append(
            Accusation(rule["id"], rule["verdict"], message, rule.get("rerun", ""))
        )
    if status not in (0, 1) and not found:
        found.append(Accusation("(run)", "error", f"the run exited {status}", ""))
    return found, dict(data.get("summary", {}).get("counts", {}))


def render_outcome(served: ServedBenignArm, outcome: SuiteOutcome) -> str:
    """The configuration, every accused rule, and the commands to rerun."""
    lines = [f"arm: {served.arm.describe()}"]
    # The suite's rerun names its own copy of the target file, whose link
    # port dies with this serving; the serve command below writes the file
    # the rerun must read.
    copy = str(outcome.report_dir / "target.txt")
    for a in outcome.accusations:
        lines.append(f"  ACCUSED {a.rule} ({a.verdict}): {a.message}")
        if a.rerun:
            rerun = a.rerun.replace(copy, str(served.target_file))
            lines.append(f"    rerun the rule (serve it first): {rerun}")
    if outcome.accusations:
        lines.append(f"  serve it: {shlex.join(served.serve_command())}")
        lines.append(f"  run the suite: {shlex.join(outcome.command)}")
    return "\n".join(lines)


def _serve_main(args: argparse.Namespace) -> int:
    try:
        arm = BenignArm.from_json(args.config)
    except (ConfigError, TypeError) as exc:
        print(f"{PROG} serve: --config: {exc}", file=sys.stderr)
        return 2
    served = ServedBenignArm(arm, Path(args.dir))
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    try:
        served.start()
    except HarnessError as exc:
        print(f"{PROG} serve: {exc}", file=sys.stderr)
        return 2
    try:
        print(f"arm: {arm.describe()}")
        print(f"target: {served.target_file}")
        command = served.suite_command(0, served.folder / "report")
        print(f"test it: {shlex.join(command)}", flush=True)
        while not stop.wait(1.0):
            pass
    finally:
        served.stop()
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[1])
    commands = parser.add_subparsers(dest="command", required=True)
    serve = commands.add_parser("serve", help="serve one drawn arm until SIGTERM")
    serve.add_argument("--config", required=True, help="the arm, as BenignArm JSON")
    serve.add_argument("--dir", required=True, help="where its files go")
    args = parser.parse_args(argv)
    return _serve_main(args)


if __name__ == "__main__":
    sys.exit(main())
