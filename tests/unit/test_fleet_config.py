"""FLEET.toml: what a fleet file may say, its one-line errors, the arm
identity of an address, the job's command line, and the xdist arguments."""

from __future__ import annotations

import struct
from pathlib import Path

import pytest

from conformance.fleet.config import (
    DEFAULT_REFERENCE_MODEL,
    Fleet,
    FleetError,
    arm_of_reference,
    check_reference_names,
    ior_endpoint,
    load_fleet,
)
from conformance.fleet.runner import pytest_args

LOC = "corbaloc::127.0.0.1:2810/JARA_ARM_Common"


def _fleet(tmp_path: Path, text: str) -> Fleet:
    path = tmp_path / "f.toml"
    path.write_text(text)
    return load_fleet(path)


def _error(tmp_path: Path, text: str) -> str:
    with pytest.raises(FleetError) as info:
        _fleet(tmp_path, text)
    message = str(info.value)
    assert "\n" not in message
    return message


def test_defaults_are_inherited_and_targets_override(tmp_path: Path) -> None:
    fleet = _fleet(
        tmp_path,
        """
[fleet]
name = "line"
seed = 3
quick = true
rules = ["MID.*"]
level = "lenient"

[[target]]
name = "a"

[[target]]
name = "b"
reference_model = "scara4"
reference_fault = "blocking_motion"
seed = 4
rules = "COMMON.*, RET.1"
""",
    )
    a, b = fleet.targets
    assert fleet.name == "line"
    assert (a.reference_model, a.seed, a.quick, a.level) == (
        DEFAULT_REFERENCE_MODEL,
        3,
        True,
        "lenient",
    )
    assert a.rules == ("MID.*",)
    assert (b.reference_model, b.reference_fault, b.seed) == (
        "scara4",
        "blocking_motion",
        4,
    )
    assert b.rules == ("COMMON.*", "RET.1")
    # Each bundled target starts an arm of its own.
    assert a.arm != b.arm
    assert Fleet.from_json(fleet.to_json()) == fleet


def test_name_defaults_to_the_file_stem(tmp_path: Path) -> None:
    assert _fleet(tmp_path, '[[target]]\nname = "a"\n').name == "f"


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("[fleet]\nname = 'x'\n", "no [[target]]"),
        ("[[target]]\nreference_model = 'six_axis'\n", "needs a name"),
        ("[[target]]\nname = 'a b'\n", "name 'a b' must be"),
        ("[[target]]\nname = 'a'\n[[target]]\nname = 'a'\n", "a second target"),
        ("[[target]]\nname = 'a'\nmodle = 'x'\n", "unknown key 'modle'"),
        ("[fleet]\nmodel = 'x'\n[[target]]\nname = 'a'\n", "unknown key 'model'"),
        ("[[target]]\nname = 'a'\nseed = true\n", "'seed' must be an integer"),
        ("[[target]]\nname = 'a'\nquick = 1\n", "'quick' must be true or false"),
        ("[[target]]\nname = 'a'\nlevel = 'loose'\n", "strict or lenient"),
        ("[[target]]\nname = 'a'\nrules = 'NOPE.*'\n", "rules 'NOPE.*' matches"),
        ("[[target]]\nname = 'a'\ntimeout_scale = 0\n", "positive"),
        ("[[target]]\nname = 'a'\nprofile = 'nosuch'\n", "neither a built-in"),
        (
            f"[[target]]\nname = 'a'\ncommon = '{LOC}'\nreference_fault = 'x'\n",
            "'reference_fault' is for a bundled",
        ),
        (
            f"[[target]]\nname = 'a'\ncommon = '{LOC}'\ntarget_file = 't'\n",
            "give one address",
        ),
        ("[[target]]\nname = 'a'\nmiddle = 'corbaloc::h:1/M'\n", "needs 'common'"),
        (
            f"[[target]]\nname = 'a'\ncommon = '{LOC}'\nreference_model = 'x'\n",
            "not both",
        ),
        ("[[target]]\nname = 'a'\nnaming = 'h:2809'\n", "go together"),
        ("[[target]]\nname = 'a'\ncommon = 'nonsense'\n", "is not a reference"),
        ("[[target]]\nname = 'a'\ntarget_file = 'missing.txt'\n", "missing.txt"),
        ("[[target]\nname = 'a'\n", "not valid TOML"),
        ("x = 1\n[[target]]\nname = 'a'\n", "unknown table or key 'x'"),
    ],
)
def test_mistakes_are_one_line_errors(tmp_path: Path, text: str, expected) -> None:
    assert expected in _error(tmp_path, text)


def test_missing_file_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(FleetError, match="cannot read it"):
        load_fleet(tmp_path / "nope.toml")


def test_files_are_relative_to_the_fleet_file_and_travel_with_it(
    tmp_path: Path,
) -> None:
    (tmp_path / "acme.toml").write_text('optional_operations = ["goHome"]\n')
    (tmp_path / "known.toml").write_text(
        '["MID.HOME.1"]\nverdict = "fail"\nreason = "firmware 2.1"\n'
    )
    (tmp_path / "arm.txt").write_text(f"common: {LOC}\n")
    fleet = _fleet(
        tmp_path,
        """
[[target]]
name = "a"
target_file = "arm.txt"
profile = "acme.toml"
expect = "known.toml"
yes = true
""",
    )
    (target,) = fleet.targets
    assert target.common == LOC and target.middle is None
    job = tmp_path / "job"
    target.write_inputs(job)
    args = target.run_args(job)
    profile = Path(args[args.index("--profile") + 1])
    expect = Path(args[args.index("--expect") + 1])
    # The file name is kept: a profile without 'name' is named by its stem.
    assert profile.name == "acme.toml" and "goHome" in profile.read_text()
    assert expect.name == "known.toml" and "firmware" in expect.read_text()
    assert args[args.index("--common") + 1] == LOC
    assert "--yes" in args and "--middle" not in args


def test_run_args_of_a_bundled_faulty_target(tmp_path: Path) -> None:
    fleet = _fleet(
        tmp_path,
        """
[[target]]
name = "f"
reference_model = "two_axis"
reference_fault = "blocking_motion"
profile = "no-gripper"
seed = 9
quick = true
exclude_rules = ["PORT.*"]
timeout_scale = 2.5
""",
    )
    args = fleet.targets[0].run_args(Path("/j"))
    assert args[:3] == ["run", "--report-dir", "/j/report"]
    joined = " ".join(args)
    for part in (
        "--reference-model two_axis",
        "--reference-fault blocking_motion",
        "--profile no-gripper",
        "--seed 9",
        "--quick",
        "--exclude-rules PORT.*",
        "--timeout-scale 2.5",
    ):
        assert part in joined
    assert "--yes" not in args  # only when the fleet file says so


def test_targets_of_one_server_are_one_arm(tmp_path: Path) -> None:
    fleet = _fleet(
        tmp_path,
        f"""
[[target]]
name = "a"
common = "{LOC}"
middle = "corbaloc::127.0.0.1:2810/JARA_ARM_Middle"
[[target]]
name = "b"
common = "corbaloc:iiop:1.2@127.0.0.1:2810/JARA_ARM_Common"
rules = "COMMON.*"
[[target]]
name = "c"
common = "corbaloc::127.0.0.1:2811/JARA_ARM_Common"
[[target]]
name = "d"
common = "corbaloc::127.0.0.1:2811/JARA_ARM_Common"
arm = "bench-1"
""",
    )
    a, b, c, d = fleet.targets
    assert a.arm == b.arm == "iiop:127.0.0.1:2810"
    assert c.arm == "iiop:127.0.0.1:2811"
    assert d.arm == "bench-1"


def _ior(host: str, port: int, little_endian: bool = True) -> str:
    """A stringified IOR with one IIOP 1.2 profile, CDR-encoded by hand."""
    order = "<" if little_endian else ">"

    def cdr_string(data: bytearray, text: str) -> None:
        while len(data) % 4:
            data.append(0)
        raw = text.encode() + b"\0"
        data += struct.pack(order + "I", len(raw)) + raw

    body = bytearray([1 if little_endian else 0, 1, 2])  # order, IIOP 1.2
    cdr_string(body, host)
    while len(body) % 2:
        body.append(0)
    body += struct.pack(order + "H", port)
    body += b"\0" * 4  # (the object key would follow)
    outer = bytearray([1 if little_endian else 0])
    cdr_string(outer, "IDL:JARA_ARM/ManipulatorCommonInterface_Common:1.0")
    while len(outer) % 4:
        outer.append(0)
    outer += struct.pack(order + "I", 1)  # one profile
    outer += struct.pack(order + "I", 0)  # TAG_INTERNET_IOP
    outer += struct.pack(order + "I", len(body)) + body
    return "IOR:" + outer.hex()


@pytest.mark.parametrize("little_endian", [True, False])
def test_an_ior_names_its_endpoint(little_endian: bool) -> None:
    ior = _ior("Arm-7.local", 2810, little_endian)
    assert ior_endpoint(ior) == "arm-7.local:2810"
    assert arm_of_reference(ior) == "iiop:arm-7.local:2810"


def test_unreadable_references_are_their_own_identity() -> None:
    assert ior_endpoint("IOR:00ff") is None
    assert arm_of_reference("IOR:00ff") == "IOR:00ff"
    ns = "corbaname::ns.example:2809#arms/a6.rtc"
    assert arm_of_reference(ns) == "corbaname:ns.example:2809#arms/a6.rtc"
    assert arm_of_reference("corbaloc::h/K") == "iiop:h:2809"  # default port


def test_pytest_args_choose_local_or_gateway_workers(tmp_path: Path) -> None:
    fleet = _fleet(tmp_path, '[[target]]\nname = "a"\n')
    local = pytest_args(fleet, 2, [])
    assert local[local.index("-n") + 1] == "2"
    assert local[local.index("--dist") + 1] == "loadgroup"
    remote = pytest_args(fleet, 0, ["ssh=h//python=/opt/py", "popen"])
    assert "-n" not in remote
    assert remote.count("--tx") == 2 and "ssh=h//python=/opt/py" in remote
    in_process = pytest_args(fleet, 0, [])
    assert "-n" not in in_process and "--dist" not in in_process
    # No path in the collection: workers on any host collect the same items.
    assert local[-2:] == ["--pyargs", "conformance.fleet"]


@pytest.mark.parametrize(
    ("line", "expected"),
    [
        ('reference_model = "six_axes"', "unknown reference model 'six_axes'"),
        ('reference_fault = "gremlins"', "unknown reference fault 'gremlins'"),
    ],
)
def test_reference_models_and_faults_are_checked(
    tmp_path: Path, line: str, expected: str
) -> None:
    fleet = _fleet(tmp_path, f'[[target]]\nname = "a"\n{line}\n')
    with pytest.raises(FleetError, match=expected) as info:
        check_reference_names(fleet)
    assert "known: " in str(info.value) and "\n" not in str(info.value)
    check_reference_names(_fleet(tmp_path, '[[target]]\nname = "b"\n'))
