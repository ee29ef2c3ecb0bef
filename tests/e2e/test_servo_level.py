"""The servo level end to end: a real omniNames, ``serve --servo`` processes,
the suite's PORT.* cases through ``jara-conform run --rtc``.

The command cycle is 10 ms: a Python sender beside a Python arm on a loaded
two-core machine cannot promise 1 ms. The reference passes every PORT rule;
each faulty variant of ``reference_impl/servo_faults.py`` fails its rule.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from conftest import JARA_ARM, REPO_ROOT, SERVE_START_TIMEOUT_S, TIMEOUT_SCALE

from conformance.openrtm import cdr, discovery
from conformance.openrtm.data_ports import PortSession, find_data_ports, ramp
from reference_impl import naming
from reference_impl.servo_faults import SERVO_FAULTS

BIN = Path(sys.executable).parent
CMD_CYCLE_MS = 10
RUN_TIMEOUT_S = 180.0 * TIMEOUT_SCALE
DEADLINE_S = 10.0 * TIMEOUT_SCALE
URDF = REPO_ROOT / "reference_impl" / "models" / "six_axis.urdf"
SIX_AXIS_WIDTH = 7  # six arm axes and the gripper

pytestmark = pytest.mark.timing


@pytest.fixture(scope="module")
def naming_service() -> Iterator[naming.PrivateNamingService]:
    service = naming.start_private_naming()
    yield service
    service.stop()


def _serve_servo(serve, service, *extra: str) -> tuple[Any, dict[str, str]]:
    """A ``serve --servo --naming`` process and the lines it wrote."""
    arm = serve(
        "--servo",
        "--naming",
        f"{service.host}:{service.port}",
        "--cmd-cycle-ms",
        str(CMD_CYCLE_MS),
        *extra,
        wait=False,
    )
    deadline = time.monotonic() + SERVE_START_TIMEOUT_S
    while not arm.out_file.exists():
        assert arm.proc.poll() is None, arm.stderr()
        assert time.monotonic() < deadline, "serve --servo not ready in time"
        time.sleep(0.02)
    lines = dict(line.split(": ", 1) for line in arm.out_file.read_text().splitlines())
    return arm, lines


def _run(path: str, report_dir: Path, *extra: str) -> tuple[int, dict, str]:
    done = subprocess.run(
        [
            str(BIN / "jara-conform"),
            "run",
            "--rtc",
            path,
            "--urdf",
            str(URDF),
            "--seed",
            "1",
            "--report-dir",
            str(report_dir),
            "--yes",  # the suite may move this arm: it is the test's own
            *extra,
        ],
        capture_output=True,
        text=True,
        timeout=RUN_TIMEOUT_S,
        cwd=REPO_ROOT,
    )
    report = json.loads((report_dir / "report.json").read_text())
    return done.returncode, report, done.stdout + done.stderr


def _verdicts(report: dict, prefix: str = "PORT.") -> dict[str, str]:
    return {
        r["id"]: r["verdict"] for r in report["rules"] if r["id"].startswith(prefix)
    }


@pytest.fixture(scope="module")
def servo_arm(serve_module, naming_service) -> dict[str, str]:
    """One servo-level reference for the tests that need no variant."""
    return _serve_servo(serve_module, naming_service)[1]


def test_serve_servo_writes_common_and_rtc_lines(serve, naming_service):
    arm, lines = _serve_servo(serve, naming_service)
    assert set(lines) == {"common", "rtc"}, lines
    assert lines["rtc"].endswith(".host_cxt/JaraReferenceServoArm0.rtc")
    assert arm.stdout().splitlines() == [
        f"common: {lines['common']}",
        f"rtc: {lines['rtc']}",
    ]
    info = discovery.describe(
        discovery.find_component(
            *discovery.parse_rtc_path(lines["rtc"], None), DEADLINE_S
        )[1],
        lines["rtc"],
        DEADLINE_S,
    )
    choice = discovery.choose_ports(info)
    assert choice.middle is None
    ports = find_data_ports([p.ref for p in info.ports])
    assert ports.command.port_type == "DataInPort"
    assert ports.feedback.port_type == "DataOutPort"
    assert ports.feedback.dataflow_types == ("push", "pull")
    assert ports.command.data_type == cdr.TIMED_JOINT_POS_REPO_ID
    assert arm.stop() == 0


@pytest.mark.parametrize("order", cdr.BYTE_ORDERS)
@pytest.mark.parametrize("flow", ["pull", "push"])
def test_both_byte_orders_and_flows_on_the_wire(servo_arm, client_orb, order, flow):
    lines = servo_arm
    component = discovery.attach(None, lines["rtc"], None, False, DEADLINE_S)
    common = client_orb.string_to_object(component.common_ref)._narrow(
        JARA_ARM.ManipulatorCommonInterface_Common
    )
    assert common.servoON().id == 0
    ports = find_data_ports([p.ref for p in component.info.ports])
    session = PortSession(
        ports, CMD_CYCLE_MS / 1000, None, DEADLINE_S, order, feedback_flow=flow
    )
    try:
        assert session.feedback.dataflow == flow
        first = session.latest(DEADLINE_S)
        assert first is not None and len(first.sample.pos) == SIX_AXIS_WIDTH
        goal = list(first.sample.pos)
        goal[0] += 0.01
        report = session.commands.send(
            ramp(first.sample.pos, goal, 0.2, CMD_CYCLE_MS / 1000) + [goal] * 10
        )
        assert report.failed() == []
        last = session.latest(DEADLINE_S)
        # Decoded by the arm and followed, read back in the same byte order.
        assert last.sample.pos == pytest.approx(goal, abs=1e-9)
        _, fed_back = common.getFeedbackPosJoint()
        assert fed_back == pytest.approx(goal, abs=1e-9)
        assert all(s.sample is not None for s in session.feedback.samples())
    finally:
        assert session.close() == []
        component.release()


def test_reference_servo_level_passes_every_port_rule(servo_arm, tmp_path):
    code, report, output = _run(servo_arm["rtc"], tmp_path, "--rules", "PORT.*")
    assert code == 0, output
    assert set(_verdicts(report).values()) == {"pass"}, _verdicts(report)
    assert report["target"]["middle"] is None
    from conformance.report.mcap_trace import read_trace

    trace = read_trace(tmp_path / "trace.mcap")
    kinds = {s["kind"] for s in trace.samples}
    assert {"port_command", "port_feedback"} <= kinds
    html = (tmp_path / "report.html").read_text()
    assert "command against feedback" in html


# One variant per rule runs by default; the others of PORT.FB.1 with -m slow.
DEFAULT_TIER_FAULTS = (
    "servo-backwards-stamps",
    "servo-overspeed-followed",
    "servo-soft-limits-ignored",
)


@pytest.mark.parametrize(
    "fault",
    [
        f if f.name in DEFAULT_TIER_FAULTS else pytest.param(f, marks=pytest.mark.slow)
        for f in SERVO_FAULTS
    ],
    ids=lambda f: f.name,
)
def test_each_faulty_variant_fails_its_rule(serve, naming_service, tmp_path, fault):
    _, lines = _serve_servo(serve, naming_service, "--fault", fault.name)
    code, report, output = _run(
        lines["rtc"], tmp_path, "--rules", ",".join(fault.rules)
    )
    verdicts = _verdicts(report)
    assert code == 1, output
    for rule in fault.rules:
        assert verdicts[rule] == "fail", (rule, verdicts, output)


def test_a_target_without_data_ports_makes_them_not_applicable(
    serve, naming_service, tmp_path
):
    arm = serve("--naming", f"{naming_service.host}:{naming_service.port}")
    path = dict(line.split(": ", 1) for line in arm.out_file.read_text().splitlines())[
        "rtc"
    ]
    # COMMON.INFO.1 beside the port rules: a run that judges no rule at all is
    # never conformant, and this one is about the port rules' verdict.
    code, report, output = _run(path, tmp_path, "--rules", "PORT.*,COMMON.INFO.1")
    assert code == 0, output
    assert _verdicts(report, "COMMON.INFO.1") == {"COMMON.INFO.1": "pass"}, output
    verdicts = _verdicts(report)
    assert set(verdicts.values()) == {"not_applicable"}, verdicts
    cases = [c for r in report["rules"] if r["id"] == "PORT.FB.1" for c in r["cases"]]
    assert "no TimedJointPos data ports" in cases[0]["message"]
