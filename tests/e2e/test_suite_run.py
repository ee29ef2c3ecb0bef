"""The suite as a user runs it: ``jara-conform run`` in a subprocess.

Against the bundled reference (sections 1-2 must pass at strict), against
small broken servants written here (the right rule must fail), and against
targets that cannot be tested at all (exit 2, one clear line, a report).
"""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import JARA_ARM, JARA_ARM__POA, REPO_ROOT, TIMEOUT_SCALE

SECTIONS_1_2 = ("1.1", "1.2", "2")
RUN_TIMEOUT_S = 240 * TIMEOUT_SCALE


def jara_conform(*args: str, timeout_s: float = RUN_TIMEOUT_S):
    return subprocess.run(
        [sys.executable, "-m", "conformance.cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout_s,
        cwd=REPO_ROOT,
        stdin=subprocess.DEVNULL,
    )


def report_of(folder: Path) -> dict:
    return json.loads((folder / "report.json").read_text())


def verdicts(report: dict) -> dict[str, str]:
    return {rule["id"]: rule["verdict"] for rule in report["rules"]}


def spec_ids() -> list[str]:
    from conformance.spec.rules import load_catalogue

    return load_catalogue().ids()


@pytest.fixture(scope="module")
def reference_run(tmp_path_factory) -> tuple[subprocess.CompletedProcess, dict]:
    """One whole run against the bundled six_axis reference."""
    folder = tmp_path_factory.mktemp("reference-run")
    done = jara_conform("run", "--seed", "7", "--report-dir", str(folder))
    return done, report_of(folder)


def test_reference_passes_every_rule_of_sections_1_and_2(reference_run):
    done, report = reference_run
    assert done.returncode == 0, done.stdout + done.stderr
    from conformance.spec.rules import load_catalogue

    catalogue = load_catalogue()
    found = verdicts(report)
    for rule in catalogue.rules:
        if rule.section in SECTIONS_1_2:
            assert found[rule.id] == "pass", (rule.id, report["rules"])


def test_reference_is_driven_into_every_motion_rule_of_section_3(reference_run):
    """The whole run passes section 3 too: every rule that applies to a
    six-axis arm passes, the seven-axis rule does not apply (the default
    tier's one run of the motion rules; the other models are the slow tier's,
    tests/e2e/test_reference_models.py)."""
    _, report = reference_run
    section_3 = {
        rule["id"]: rule["verdict"]
        for rule in report["rules"]
        if rule["section"].startswith("3")
    }
    assert section_3 and all(
        v in ("pass", "not_applicable") for v in section_3.values()
    ), section_3
    for rule_id in ("MID.PTP.J.1", "MID.LIN.2", "MID.CIRC.1", "MID.AXES.6", "MID.FB.1"):
        assert section_3[rule_id] == "pass", rule_id
    assert section_3["MID.AXES.7"] == "not_applicable"


def test_report_lists_every_spec_rule_once(reference_run):
    _, report = reference_run
    ids = [rule["id"] for rule in report["rules"]]
    assert ids == spec_ids()
    assert report["schema"] == "jara-conformance/report/1"
    assert report["summary"]["completed"] is True
    assert report["seed"] == 7
    assert report["target"]["manip_info"]["axisNum"] == 6
    assert sum(report["summary"]["counts"].values()) == len(ids)


def test_rules_without_case_are_skipped_not_passed(reference_run):
    _, report = reference_run
    by_id = {rule["id"]: rule for rule in report["rules"]}
    skipped = [r for r in by_id.values() if r.get("message") == "no case yet"]
    for rule in skipped:
        assert rule["verdict"] == "skipped"
        assert rule["cases"] == []
    if skipped:
        assert report["summary"]["certifiable"] is False
        assert any(
            "no case" in reason
            for reason in report["summary"]["not_certifiable_because"]
        )


def test_terminal_output_names_report_and_certifiability(reference_run):
    done, _ = reference_run
    assert "report: " in done.stdout
    assert "certifiable:" in done.stdout
    assert "Traceback" not in done.stdout + done.stderr


# -- broken servants ---------------------------------------------------------


@pytest.fixture
def in_process_arm(client_orb):
    """The reference served from this test process, to wrap with faults."""
    from reference_impl.server import serve_in_process

    handle = serve_in_process(model="six_axis")
    yield handle
    handle.shutdown()


def _activate(orb, servant) -> str:
    poa = orb.resolve_initial_references("RootPOA")
    poa._get_the_POAManager().activate()
    poa.activate_object(servant)
    return orb.object_to_string(servant._this())


def _broken_common(engine, fault: str):
    from omniORB import CORBA

    from reference_impl.servants import CommonServant

    class Broken(CommonServant):
        def getState(self):  # noqa: N802 - IDL name
            result = super().getState()
            if fault == "servo_bit_stuck":
                return result[0], result[1] | 0x01
            return result

        def getActiveAlarm(self):  # noqa: N802
            if fault == "alarm_no_implement":
                raise CORBA.NO_IMPLEMENT(0, CORBA.COMPLETED_NO)
            return super().getActiveAlarm()

        def setSoftLimitJoint(self, limits):  # noqa: N802
            if fault == "limits_accept_inverted" and any(
                v.lower > v.upper for v in limits
            ):
                return JARA_ARM.RETURN_ID(0, "")
            return super().setSoftLimitJoint(limits)

    assert issubclass(Broken, JARA_ARM__POA.ManipulatorCommonInterface_Common)
    return Broken(engine)


@pytest.mark.parametrize(
    ("fault", "rules", "failing"),
    [
        ("servo_bit_stuck", "COMMON.SERVO.1", "COMMON.SERVO.1"),
        ("alarm_no_implement", "COMMON.ALARM.2", "COMMON.ALARM.2"),
        ("limits_accept_inverted", "COMMON.LIMIT.3", "COMMON.LIMIT.3"),
    ],
)
def test_broken_servant_fails_the_right_rule(
    in_process_arm, client_orb, tmp_path, fault, rules, failing
):
    common_ior = _activate(client_orb, _broken_common(in_process_arm.engine, fault))
    done = jara_conform(
        "run",
        "--yes",
        "--common",
        common_ior,
        "--middle",
        in_process_arm.middle_url,
        "--rules",
        rules,
        "--seed",
        "3",
        "--report-dir",
        str(tmp_path),
    )
    assert done.returncode == 1, done.stdout + done.stderr
    report = report_of(tmp_path)
    assert verdicts(report)[failing] == "fail"
    rerun = f"rerun: jara-conform run --target-file {tmp_path / 'target.txt'} "
    assert rerun in done.stdout
    assert "Traceback" not in done.stdout + done.stderr


def test_no_implement_exception_also_fails_ret1(in_process_arm, client_orb, tmp_path):
    common_ior = _activate(
        client_orb, _broken_common(in_process_arm.engine, "alarm_no_implement")
    )
    done = jara_conform(
        "run",
        "--yes",
        "--common",
        common_ior,
        "--middle",
        in_process_arm.middle_url,
        "--rules",
        "RET.1,COMMON.ALARM.2",
        "--seed",
        "3",
        "--report-dir",
        str(tmp_path),
    )
    assert done.returncode == 1
    found = verdicts(report_of(tmp_path))
    assert found["RET.1"] == "fail"
    case_messages = [
        case["message"]
        for rule in report_of(tmp_path)["rules"]
        if rule["id"] == "RET.1"
        for case in rule["cases"]
    ]
    assert any("NO_IMPLEMENT" in m for m in case_messages)


def test_common_only_target_makes_middle_rules_not_applicable(in_process_arm, tmp_path):
    done = jara_conform(
        "run",
        "--common",
        in_process_arm.common_url,
        "--rules",
        "COMMON.*,STATE.*",
        "--seed",
        "5",
        "--report-dir",
        str(tmp_path),
    )
    assert done.returncode == 0, done.stdout + done.stderr
    found = verdicts(report_of(tmp_path))
    assert found["STATE.PAUSE"] == "not_applicable"
    assert found["COMMON.SERVO.2"] == "pass"
    assert found["COMMON.LIMIT.2"] == "pass"


# -- targets that cannot be tested ----------------------------------------------


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _one_line_exit_2(done) -> str:
    assert done.returncode == 2, done.stdout + done.stderr
    assert "Traceback" not in done.stdout + done.stderr
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, done.stderr
    return lines[0]


def test_refused_connection_exits_2_with_a_report(tmp_path):
    ref = f"corbaloc::127.0.0.1:{_free_port()}/JARA_ARM_Common"
    done = jara_conform("run", "--common", ref, "--report-dir", str(tmp_path))
    line = _one_line_exit_2(done)
    assert "refused" in line or "unreachable" in line or "no server" in line, line
    report = report_of(tmp_path)
    assert report["summary"]["completed"] is False
    assert [rule["id"] for rule in report["rules"]] == spec_ids()


def test_wrong_interface_is_named(in_process_arm, tmp_path):
    done = jara_conform(
        "run", "--common", in_process_arm.middle_url, "--report-dir", str(tmp_path)
    )
    line = _one_line_exit_2(done)
    assert "Middle" in line, line


def test_bad_reference_and_bad_options_exit_2():
    _one_line_exit_2(jara_conform("run", "--common", "not-a-reference"))
    _one_line_exit_2(jara_conform("run", "--profile", "no-such-profile"))
    _one_line_exit_2(jara_conform("run", "--rules", "NO.SUCH.*"))
    _one_line_exit_2(jara_conform("run", "--common", "file:/no/such/file"))
    _one_line_exit_2(jara_conform("run", "--level", "sloppy"))


def test_list_names_every_case_with_known_rules():
    done = jara_conform("list")
    assert done.returncode == 0, done.stderr
    from conformance.spec.rules import load_catalogue

    catalogue = load_catalogue()
    lines = [line.split() for line in done.stdout.splitlines() if line.strip()]
    assert lines
    for case_id, *rule_ids in lines:
        assert "::" in case_id
        assert rule_ids and all(r in catalogue for r in rule_ids)
    filtered = jara_conform("list", "--rules", "COMMON.SERVO.*")
    assert all(
        any(r.startswith("COMMON.SERVO.") for r in line.split()[1:])
        for line in filtered.stdout.splitlines()
        if line.strip()
    )


def test_operator_presses_and_releases_the_emergency_stop(serve, tmp_path):
    """--operator asks at the right moment; here the "person" is a signal."""
    arm = serve()
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "conformance.cli",
            "run",
            "--yes",
            "--common",
            arm.common_url,
            "--middle",
            arm.middle_url,
            "--rules",
            "COMMON.ALARM.1",
            "--operator",
            "--seed",
            "2",
            "--report-dir",
            str(tmp_path),
        ],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO_ROOT,
    )
    asked = []
    try:
        for line in proc.stdout:
            if line.startswith("OPERATOR: press"):
                asked.append("press")
                arm.send_signal(signal.SIGUSR1)
                proc.stdin.write("\n")
                proc.stdin.flush()
            elif line.startswith("OPERATOR: release"):
                asked.append("release")
                arm.send_signal(signal.SIGUSR2)
                proc.stdin.write("\n")
                proc.stdin.flush()
        proc.wait(RUN_TIMEOUT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert asked == ["press", "release"]
    assert proc.returncode == 0, proc.stderr.read()
    report = report_of(tmp_path)
    cases = {
        case["id"]: case["verdict"]
        for rule in report["rules"]
        if rule["id"] == "COMMON.ALARM.1"
        for case in rule["cases"]
    }
    assert cases["s2_common::persisting_alarm_stays_until_released"] == "pass"
