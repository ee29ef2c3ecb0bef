"""The certification ladder and ``draft-profile`` on a real run: the bundled
reference as ``joint_only_not_implemented`` (its Cartesian and frame
operations answer NOT_IMPLEMENTED), judged at the default profile ``full``.

One short run (three rules, ``--quick``) is shared by the module; the draft
is made from its report directory and must load with ``--profile``.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest
from test_suite_run import jara_conform

from conformance.cli import main
from conformance.spec.profile import load_profile

RULES = "MID.FRAME.1,MID.PTP.C.1,MID.MOVE.3"


@pytest.fixture(scope="module")
def joint_only_run(tmp_path_factory) -> tuple[subprocess.CompletedProcess, Path]:
    folder = tmp_path_factory.mktemp("joint-only")
    done = jara_conform(
        "run",
        "--reference-fault",
        "joint_only_not_implemented",
        "--rules",
        RULES,
        "--quick",
        "--seed",
        "5",
        "--report-dir",
        str(folder),
    )
    assert (folder / "report.json").exists(), done.stderr[-2000:]
    return done, folder


def _rung(report: dict, profile: str, level: str = "strict") -> dict:
    (rung,) = [
        r
        for r in report["ladder"]["rungs"]
        if (r["profile"], r["level"]) == (profile, level)
    ]
    return rung


def test_the_ladder_lifts_the_frame_failure_under_joint_only_only(joint_only_run):
    done, folder = joint_only_run
    assert done.returncode == 1, done.stdout + done.stderr
    report = json.loads((folder / "report.json").read_text())
    notes = [
        note
        for rule in report["rules"]
        if rule["id"] == "MID.FRAME.1"
        for case in rule["cases"]
        for note in case.get("notes", [])
    ]
    assert any("basis: the fail rests on the NOT_IMPLEMENTED reply" in n for n in notes)
    ladder = report["ladder"]
    assert ladder["from"] == {"profile": "full", "level": "strict"}
    # MID.PTP.C.1's motion case is blocked by setSpeedCartesian's
    # NOT_IMPLEMENTED; its row fails on movePTPCartesianAbs's own, asked with
    # the servo off (cartesian_motion_is_provided).
    assert _rung(report, "full")["lacks"] == [
        {"what": "fail", "rules": ["MID.PTP.C.1", "MID.FRAME.1"]},
    ]
    assert _rung(report, "no-gripper")["lacks"] == _rung(report, "full")["lacks"]
    joint_only = _rung(report, "joint-only")
    # Both rest on NOT_IMPLEMENTED replies alone, which joint-only allows.
    assert joint_only["lacks"] == []
    assert joint_only["changed"] == {
        "MID.FRAME.1": "not_applicable",
        "MID.PTP.C.1": "not_applicable",
    }
    # A quick run of three rules certifies nothing, and every rung says so.
    assert not any(r["holds"] for r in ladder["rungs"])
    assert any("--quick" in r for r in joint_only["not_certifiable_because"])
    assert ladder["nearest"] == {
        "profile": "joint-only",  # it lacks nothing but a full run
        "level": "strict",
        "holds": False,
    }
    # The terminal: right after the certifiable block, the nearest rung first.
    lines = done.stdout.splitlines()
    start = lines.index(
        "ladder: no built-in profile certifies this run; what each still lacks:"
    )
    assert lines[start - 1].startswith("  - ")  # the last "because" line
    assert lines[start + 1].split()[:2] == ["joint-only", "strict"]
    shown = "\n".join(lines[start : start + 9])
    assert "fail: MID.PTP.C.1, MID.FRAME.1" in shown
    assert 'id="ladder-table"' in (folder / "report.html").read_text()


def test_draft_profile_from_the_run_loads_with_profile(
    joint_only_run, tmp_path, capsys
):
    _done, folder = joint_only_run
    out = tmp_path / "my-arm.toml"
    done = jara_conform("draft-profile", str(folder), "-o", str(out))
    assert done.returncode == 0, done.stderr
    assert "DRAFT" in done.stdout and "--profile" in done.stdout
    text = out.read_text()
    assert text.startswith("# DRAFT vendor profile")
    assert 'extends = "joint-only"' in text
    assert "queue_depth = " in text
    values = _values(text)
    assert all("#" in ln for ln in values if ln != "]"), values
    profile = load_profile(str(out))
    assert profile.optional_operations >= {"setSpeedCartesian", "getBaseOffset"}
    assert profile.envelope.joint_box is not None
    assert len(profile.envelope.joint_box) == 6  # six_axis's arm axes
    # The run takes it with --profile (a dry run: nothing is started or moved).
    dry = jara_conform("run", "--dry-run", "--profile", str(out), "--rules", RULES)
    assert dry.returncode == 0, dry.stdout + dry.stderr
    assert f"profile {profile.name}" in dry.stdout
    # A trace alone carries its report: the same draft.
    alone = tmp_path / "alone"
    alone.mkdir()
    shutil.copy(folder / "trace.mcap", alone / "trace.mcap")
    assert main(["draft-profile", str(alone / "trace.mcap")]) == 0
    from_trace = capsys.readouterr().out
    assert _values(from_trace) == _values(text)
    # And it is never written over.
    assert main(["draft-profile", str(folder), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("jara-conform draft-profile: ") and "exists" in err
    assert out.read_text() == text


def _values(text: str) -> list[str]:
    """The draft's TOML lines, without the header (it names its source)."""
    return [ln for ln in text.splitlines() if ln and not ln.startswith("#")]
