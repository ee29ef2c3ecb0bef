"""Finding arms the OpenRTM way, with a real omniNames and OpenRTM's own tools.

Each test starts a private omniNames (``reference_impl.naming``) on a free
loopback port and stops it by its pid. Reference arms are ``serve --naming``
processes; components of other shapes (two arms on one component, none at
all) are served from the test process with ``reference_impl.rtc``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import psutil
import pytest
from conftest import REPO_ROOT, SERVE_START_TIMEOUT_S, TIMEOUT_SCALE

from conformance.openrtm import discovery
from reference_impl import naming, rtc
from reference_impl.server import iiop_address

BIN = Path(sys.executable).parent
CLI_TIMEOUT_S = 120.0 * TIMEOUT_SCALE
DEADLINE_S = 10.0 * TIMEOUT_SCALE


@pytest.fixture
def naming_service() -> Iterator[naming.PrivateNamingService]:
    service = naming.start_private_naming()
    yield service
    service.stop()


def _address(service: naming.PrivateNamingService) -> str:
    return f"{service.host}:{service.port}"


def _rtc_path(arm: Any) -> str:
    for line in arm.out_file.read_text().splitlines():
        key, _, value = line.partition(": ")
        if key == "rtc":
            return value
    raise AssertionError(f"serve wrote no rtc: line: {arm.out_file.read_text()!r}")


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(BIN / "jara-conform"), *args],
        capture_output=True,
        text=True,
        timeout=CLI_TIMEOUT_S,
        cwd=REPO_ROOT,
    )


def _tool(name: str, *args: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "NO_COLOR": "1"}
    return subprocess.run(
        [str(BIN / name), *args],
        capture_output=True,
        text=True,
        timeout=CLI_TIMEOUT_S,
        cwd=REPO_ROOT,
        env=env,
    )


@pytest.fixture
def in_process_components(client_orb: Any) -> Iterator[Any]:
    """``make(servant, address)``: activate a component in this process and
    bind it; each is unbound and withdrawn when the test ends."""
    poa = client_orb.resolve_initial_references("RootPOA")
    poa._get_the_POAManager().activate()
    made: list[tuple[Any, Any]] = []

    def make(servant: rtc.RTObjectServant, address: tuple[str, int]) -> Any:
        ref = servant.activate(poa)
        registration = naming.register(client_orb, address, servant.instance_name, ref)
        made.append((servant, registration))
        return registration

    yield make
    for servant, registration in made:
        registration.unbind()
        servant.deactivate()


def _profile(instance: str) -> rtc.ComponentProfileData:
    return rtc.ComponentProfileData(instance_name=instance, type_name="TestComponent")


def test_rtls_and_rtcat_list_the_reference(serve, naming_service):
    arm = serve("--naming", _address(naming_service))
    path = _rtc_path(arm)
    assert path.startswith(f"/{_address(naming_service)}/")
    assert path.endswith(".host_cxt/JaraReferenceArm0.rtc")

    listing = _tool("rtls", "-l", path.rsplit("/", 1)[0])
    assert listing.returncode == 0, listing.stderr
    assert "Active" in listing.stdout and "JaraReferenceArm0.rtc" in listing.stdout

    shown = _tool("rtcat", "-l", path)
    assert shown.returncode == 0, shown.stderr
    for text in (
        "JaraReferenceArm0.rtc  Active",
        "Type name      JaraReferenceArm",
        "CorbaPort: manipCommon",
        "CorbaPort: manipMiddle",
        "Type name      JARA_ARM::ManipulatorCommonInterface_Common",
        "Type name      JARA_ARM::ManipulatorCommonInterface_Middle",
        "Polarity       Provided",
        "Kind   Periodic",
    ):
        assert text in shown.stdout, shown.stdout

    # rtshell's own deactivate/activate drive the component's context.
    assert _tool("rtdeact", path).returncode == 0
    assert "Inactive" in _tool("rtls", "-l", path.rsplit("/", 1)[0]).stdout
    assert _tool("rtact", path).returncode == 0
    assert "Active" in _tool("rtls", "-l", path.rsplit("/", 1)[0]).stdout


@pytest.mark.parametrize("key_format", ["1.x", "2.x", "both"])
def test_attach_reads_either_key_format_and_removes_the_connector(
    serve, naming_service, key_format
):
    arm = serve("--naming", _address(naming_service), "--connector-keys", key_format)
    found = discovery.attach(None, _rtc_path(arm), None, False, DEADLINE_S)
    try:
        assert found.choice.describe() == (
            "port manipCommon (Common) and port manipMiddle (Middle)"
        )
        served_port = int(arm.common_url.rsplit(":", 1)[1].split("/")[0])
        assert iiop_address(found.common_ref)[1] == served_port
        assert iiop_address(found.middle_ref)[1] == served_port
        keys = [k for k in found.connector.properties if k.endswith("_Common.common")]
        expected = {
            "1.x": ["port.JARA_ARM::ManipulatorCommonInterface_Common.common"],
            "2.x": [
                "JaraReferenceArm0.port.manipCommon.provided."
                "JARA_ARM::ManipulatorCommonInterface_Common.common"
            ],
        }
        if key_format in expected:
            assert keys == expected[key_format]
        else:
            assert len(keys) == 2
        assert all(p.ref.get_connector_profiles() for p in found.choice.ports)
    finally:
        assert found.release() == []
    assert not any(p.ref.get_connector_profiles() for p in found.choice.ports)


def test_run_by_name_then_the_connector_is_gone(serve, naming_service, tmp_path):
    arm = serve(
        "--naming",
        _address(naming_service),
        "--instance-name",
        "Arm7",
        "--port-names",
        "mnipCommon,mnipMiddle",
    )
    path = _rtc_path(arm)
    report_dir = tmp_path / "report"
    done = _cli(
        "run",
        "--yes",
        "--naming",
        _address(naming_service),
        "--rtc",
        "Arm7",  # the bare instance name is searched for
        "--rules",
        "RET.1",
        "--seed",
        "1",
        "--report-dir",
        str(report_dir),
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert f"target: RT component {path}" in done.stdout
    assert "port mnipCommon (Common) and port mnipMiddle (Middle)" in done.stdout
    report = json.loads((report_dir / "report.json").read_text())
    assert report["summary"]["completed"] is True
    assert report["target"]["middle"] is not None
    info = discovery.describe(_lookup(path), path, DEADLINE_S)
    assert [p.ref.get_connector_profiles() for p in info.ports] == [[], []]


def _lookup(path: str) -> Any:
    address, name = discovery.parse_rtc_path(path, None)
    return discovery.find_component(address, name, DEADLINE_S)[1]


def test_inactive_component_is_refused_and_activate_restores_it(
    serve, naming_service, tmp_path
):
    arm = serve("--naming", _address(naming_service), "--inactive")
    path = _rtc_path(arm)
    refused = _cli("run", "--rtc", path, "--report-dir", str(tmp_path / "r1"))
    assert refused.returncode == 2
    assert refused.stderr.count("\n") == 1, refused.stderr
    assert "INACTIVE" in refused.stderr and "--activate" in refused.stderr

    done = _cli(
        "run",
        "--yes",
        "--rtc",
        path,
        "--activate",
        "--rules",
        "RET.1",
        "--report-dir",
        str(tmp_path / "r2"),
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert f"activating {path}" in done.stdout
    info = discovery.describe(_lookup(path), path, DEADLINE_S)
    assert info.state == "INACTIVE"


def test_discover_lists_jara_components_only(
    serve, naming_service, in_process_components, client_orb
):
    address = _address(naming_service)
    serve("--naming", address, "--instance-name", "ArmA")
    serve(
        "--naming",
        address,
        "--instance-name",
        "ArmB",
        "--port-names",
        "ManipulatorCommonInterface_Common,ManipulatorCommonInterface_Middle",
    )
    other = rtc.RTObjectServant(_profile("Camera0"), rate_hz=30.0)
    naming_ref = client_orb.string_to_object(
        f"corbaloc::{address}/NameService"
    )  # any object will do: only its type name is listed
    other.add_port(
        rtc.CorbaPort(
            "image",
            [rtc.ProvidedInterface("cam", "Img::CameraService", naming_ref)],
            client_orb,
        )
    )
    in_process_components(other, naming_service.address)

    listed = _cli("discover", "--naming", address)
    assert listed.returncode == 0, listed.stderr
    out = listed.stdout
    assert "ArmA.rtc  ACTIVE  JaraReferenceArm" in out
    assert "ArmB.rtc  ACTIVE  JaraReferenceArm" in out
    assert (
        "  ManipulatorCommonInterface_Middle  provides "
        "JARA_ARM::ManipulatorCommonInterface_Middle (middle)"
    ) in out
    assert "Camera0" not in out
    assert out.strip().splitlines()[-1] == (
        f"2 of 3 components at {address} provide a JARA_ARM interface"
    )

    none = _cli("run", "--naming", address, "--rtc", "Camera0")
    assert none.returncode == 2
    assert "provides no JARA_ARM interface (its ports: image (CorbaPort))" in (
        none.stderr
    )


def test_dual_arm_component_needs_port_and_pairs_by_name(
    serve, naming_service, in_process_components, client_orb
):
    right, left = serve(), serve()
    dual = rtc.RTObjectServant(_profile("Dual0"), rate_hz=100.0)
    for side, arm in (("right", right), ("left", left)):
        for word, type_name, url in (
            ("Common", rtc.COMMON_TYPE_NAME, arm.common_url),
            ("Middle", rtc.MIDDLE_TYPE_NAME, arm.middle_url),
        ):
            provided = rtc.ProvidedInterface(
                word.lower(), type_name, client_orb.string_to_object(url)
            )
            dual.add_port(rtc.CorbaPort(f"{side}Manip{word}", [provided], client_orb))
    registration = in_process_components(dual, naming_service.address)

    refused = _cli("run", "--rtc", registration.rtshell_path)
    assert refused.returncode == 2
    assert refused.stderr.count("\n") == 1
    assert (
        "several JARA ports: rightManipCommon (Common), rightManipMiddle (Middle), "
        "leftManipCommon (Common), leftManipMiddle (Middle); choose one with "
        "--port NAME"
    ) in refused.stderr

    found = discovery.attach(
        None, registration.rtshell_path, "leftManipMiddle", False, DEADLINE_S
    )
    try:
        assert found.choice.describe() == (
            "port leftManipCommon (Common) and port leftManipMiddle (Middle)"
        )
        left_port = int(left.common_url.rsplit(":", 1)[1].split("/")[0])
        assert iiop_address(found.common_ref)[1] == left_port
        assert iiop_address(found.middle_ref)[1] == left_port
    finally:
        assert found.release() == []


def test_naming_service_down_is_one_line_and_exit_2(naming_service):
    address = _address(naming_service)
    naming_service.stop()  # now nothing listens there
    for args in (
        ("run", "--naming", address, "--rtc", "Arm0"),
        ("discover", "--naming", address),
    ):
        done = _cli(*args)
        assert done.returncode == 2, done.stdout
        assert done.stderr.count("\n") == 1, done.stderr
        assert f"the naming service at {address} cannot be reached" in done.stderr


def test_serve_to_a_naming_service_that_is_down_exits_2(run_serve, naming_service):
    address = _address(naming_service)
    naming_service.stop()
    done = run_serve("--naming", address)
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1, done.stderr
    assert "cannot be reached" in done.stderr


def test_serve_naming_start_runs_and_stops_its_own_omninames(serve):
    arm = serve("--naming", "start")
    path = _rtc_path(arm)
    children = psutil.Process(arm.pid).children()
    names = [c for c in children if c.name() == "omniNames"]
    assert len(names) == 1
    assert _lookup(path) is not None
    assert arm.stop() == 0
    names[0].wait(SERVE_START_TIMEOUT_S)  # raises if it outlives serve
    assert not psutil.pid_exists(names[0].pid) or (
        names[0].status() == psutil.STATUS_ZOMBIE
    )
