"""The ``serve`` program as a process: its lines, its file, signals, options."""

from __future__ import annotations

import os
import re
import signal
import socket
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jara_idl
import pytest

JARA_ARM, _ = jara_idl.load()
TIMEOUT_SCALE = float(os.environ.get("JARA_TEST_TIMEOUT_SCALE", "1"))
# A served arm stops its motion and its ORB in well under a second.
EXIT_PROMPT_S = 5.0 * TIMEOUT_SCALE
SIGNAL_EFFECT_S = 5.0 * TIMEOUT_SCALE
START_S = 30.0 * TIMEOUT_SCALE
Serve = Callable[..., Any]
RunServe = Callable[..., Any]
ServedArm = Any
POLL_S = 0.01
LINE = re.compile(r"^(common|middle): corbaloc::127\.0\.0\.1:(\d+)/(\S+)$")
# TEST-NET-3 (RFC 5737): never an address of this machine, so serving on it
# fails, after the warning, without exposing anything.
NON_LOCAL_HOST = "203.0.113.1"
MODEL_NAMES = (
    "six_axis",
    "one_axis",
    "two_axis",
    "three_axis",
    "scara4",
    "five_axis",
    "seven_axis",
)


def _wait_for(predicate: Callable[[], Any], timeout_s: float, what: str) -> Any:
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            pytest.fail(f"{what}: not within {timeout_s:.1f} s")
        time.sleep(POLL_S)


def _stdout_lines(arm: ServedArm) -> list[str]:
    text = arm.stdout()
    return text.splitlines() if text.count("\n") >= 2 else []


def test_two_lines_on_stdout_and_in_out_file(serve: Serve) -> None:
    arm = serve()
    lines = _wait_for(lambda: _stdout_lines(arm), SIGNAL_EFFECT_S, "two lines")
    assert len(lines) == 2, lines
    assert arm.out_file.read_text() == "\n".join(lines) + "\n"
    matches = [LINE.match(line) for line in lines]
    assert all(matches), lines
    assert [m.group(1) for m in matches] == ["common", "middle"]
    assert matches[0].group(2) == matches[1].group(2), "one ORB, one port"
    assert matches[0].group(3) != matches[1].group(3)
    assert arm.stderr() == "", "loopback serves without a warning"


def test_refs_resolve_to_the_2014_interfaces(serve: Serve) -> None:
    arm = serve()
    common, middle = arm.common, arm.middle
    assert common._is_a(jara_idl.COMMON_REPO_ID)
    assert not common._is_a(jara_idl.MIDDLE_REPO_ID)
    assert not common._is_a(jara_idl.COMMON_REPO_ID_2012)
    assert middle._is_a(jara_idl.MIDDLE_REPO_ID)
    assert not middle._is_a(jara_idl.COMMON_REPO_ID)
    assert not middle._is_a(jara_idl.MIDDLE_REPO_ID_2012)
    ret, info = common.getManipInfo()
    assert ret.id == JARA_ARM.OK
    assert (info.axisNum, info.isGripper) == (6, True)


def test_out_file_appears_whole(serve: Serve, tmp_path: Path) -> None:
    arm = serve(wait=False)
    seen: list[str] = []
    deadline = time.monotonic() + START_S
    while not seen or seen[-1].count("\n") < 2:
        assert arm.proc.poll() is None, arm.stderr()
        assert time.monotonic() < deadline, "serve not ready in time"
        try:
            seen.append(arm.out_file.read_text())
        except FileNotFoundError:
            continue
    assert all(text == seen[-1] for text in seen), "a partial file was seen"
    assert all(LINE.match(line) for line in seen[-1].splitlines())
    leftovers = [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
    assert leftovers == []


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_signal_stops_motion_and_exits_0(serve: Serve, signum: int) -> None:
    arm = serve()
    assert arm.common.servoON().id == JARA_ARM.OK
    assert arm.middle.setSpeedJoint(20).id == JARA_ARM.OK
    ret, home = arm.middle.getHome()
    far = [v + 0.5 for v in home]
    assert arm.middle.movePTPJointAbs(far).id == JARA_ARM.OK
    started = time.monotonic()
    status = arm.stop(signum, timeout_s=EXIT_PROMPT_S)
    assert status == 0, arm.stderr()
    assert time.monotonic() - started < EXIT_PROMPT_S
    assert "Traceback" not in arm.stderr()


def test_list_models(run_serve: RunServe) -> None:
    done = run_serve("--list-models")
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert [line.split("\t")[0] for line in lines] == list(MODEL_NAMES)
    for line in lines:
        name, axes, gripper, task = line.split("\t")
        assert re.fullmatch(r"\d+ ax(is|es)", axes), line
        assert gripper in ("gripper", "no gripper"), line
        assert task, line


def _port_in_use() -> tuple[socket.socket, int]:
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen()
    return listener, listener.getsockname()[1]


BAD_OPTIONS = {
    "unknown model": ["--model", "no_such_arm"],
    "cycle too short": ["--cmd-cycle-ms", "0.5"],
    "cycle too long": ["--cmd-cycle-ms", "11"],
    "cycle not a number": ["--cmd-cycle-ms", "fast"],
    "queue depth 0": ["--queue-depth", "0"],
    "port not a number": ["--port", "x"],
    "port out of range": ["--port", "70000"],
    "unknown option": ["--bogus"],
    "naming later": ["--naming", "127.0.0.1:2809"],
    "unknown servo variant": ["--servo", "--fault", "no-such-variant"],
    "out file folder missing": ["--out", "/nonexistent-folder/refs"],
}


@pytest.mark.parametrize("args", BAD_OPTIONS.values(), ids=BAD_OPTIONS.keys())
def test_bad_option_exits_2_with_one_line(run_serve: RunServe, args: list[str]) -> None:
    done = run_serve(*args)
    assert done.returncode == 2
    assert done.stdout == ""
    lines = done.stderr.splitlines()
    assert len(lines) == 1, done.stderr
    assert "Traceback" not in done.stderr


def test_port_in_use_exits_2_with_one_line(run_serve: RunServe) -> None:
    listener, port = _port_in_use()
    try:
        done = run_serve("--port", str(port))
    finally:
        listener.close()
    assert done.returncode == 2
    lines = done.stderr.splitlines()
    assert len(lines) == 1, done.stderr
    assert str(port) in lines[0]


def test_non_loopback_host_warns(run_serve: RunServe) -> None:
    done = run_serve("--host", NON_LOCAL_HOST)
    warning, error = done.stderr.splitlines()
    assert "reachable from the network" in warning
    # The address is not this machine's, so nothing is served on it.
    assert done.returncode == 2
    assert NON_LOCAL_HOST in error


def _state(arm: ServedArm) -> int:
    ret, state = arm.common.getState()
    assert ret.id == JARA_ARM.OK
    return state


def _alarm_codes(arm: ServedArm) -> list[int]:
    ret, alarms = arm.common.getActiveAlarm()
    assert ret.id == JARA_ARM.OK
    return [alarm.code for alarm in alarms]


ALARM_BIT = 0x04
SERVO_BIT = 0x01
QUEUE_FULL_BIT = 0x08
EMERGENCY_STOP = 0x1


def test_sigusr1_presses_and_sigusr2_releases_the_emergency_stop(serve: Serve) -> None:
    arm = serve()
    assert arm.common.servoON().id == JARA_ARM.OK
    arm.send_signal(signal.SIGUSR1)
    _wait_for(lambda: _state(arm) & ALARM_BIT, SIGNAL_EFFECT_S, "alarm after SIGUSR1")
    assert _state(arm) & SERVO_BIT == 0, "the emergency stop turns the servo off"
    assert EMERGENCY_STOP in _alarm_codes(arm)
    assert arm.common.servoON().id in (JARA_ARM.STATUS_ERR, JARA_ARM.NG)
    arm.send_signal(signal.SIGUSR2)
    _wait_for(
        lambda: arm.common.clearAlarms().id == JARA_ARM.OK and not _alarm_codes(arm),
        SIGNAL_EFFECT_S,
        "alarm cleared after SIGUSR2",
    )
    assert _state(arm) & ALARM_BIT == 0
    assert arm.common.servoON().id == JARA_ARM.OK


def test_emergency_stop_pressed_at_start(serve: Serve) -> None:
    arm = serve("--emergency-stop-pressed")
    assert EMERGENCY_STOP in _alarm_codes(arm)
    arm.common.clearAlarms()  # the cause persists: the alarm stays
    assert EMERGENCY_STOP in _alarm_codes(arm)
    assert _state(arm) & ALARM_BIT
    arm.send_signal(signal.SIGUSR2)
    _wait_for(
        lambda: arm.common.clearAlarms().id == JARA_ARM.OK and not _alarm_codes(arm),
        SIGNAL_EFFECT_S,
        "alarm cleared after SIGUSR2",
    )


def test_options_take_effect(serve: Serve) -> None:
    arm = serve(
        "--model", "seven_axis", "--no-gripper", "--cmd-cycle-ms", "1",
        "--queue-depth", "2",
    )  # fmt: skip
    ret, info = arm.common.getManipInfo()
    assert ret.id == JARA_ARM.OK
    assert (info.axisNum, info.cmdCycle, info.isGripper) == (7, 1, False)
    assert len(arm.common.getFeedbackPosJoint()[1]) == 7
    # A paused motion and one queued behind it fill a queue of depth 2.
    assert arm.common.servoON().id == JARA_ARM.OK
    assert arm.middle.setSpeedJoint(10).id == JARA_ARM.OK
    step = [0.2] * info.axisNum
    assert arm.middle.movePTPJointRel(step).id == JARA_ARM.OK
    assert arm.middle.pause().id == JARA_ARM.OK
    assert arm.middle.movePTPJointRel(step).id == JARA_ARM.OK
    ret = arm.middle.movePTPJointRel(step)
    assert ret.id == JARA_ARM.FULL_MOTION_QUEUE_ERR, ret
    assert _state(arm) & QUEUE_FULL_BIT
