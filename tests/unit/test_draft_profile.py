"""``jara-conform draft-profile`` (conformance/cli/draft_profile.py) on
constructed reports and calls; a real run's: tests/e2e/test_ladder_and_draft.py."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from conformance.cli import main
from conformance.cli.draft_profile import Evidence, _from_trace, draft
from conformance.report.json_report import SCHEMA
from conformance.spec.ladder import Basis, StopBasis
from conformance.spec.profile import load_profile
from conformance.spec.vocabulary import CARTESIAN_AND_FRAME_OPERATIONS as CARTESIAN


def report(notes: dict[str, list[str]] | None = None, **target) -> dict:
    """A run's report.json with one case per rule holding ``notes``."""
    info = {
        "manufactur": "ACME",
        "type": 'A6 "arm"\n2\x07',
        "axisNum": 6,
        "cmdCycle": 4,
        "isGripper": True,
    }
    return {
        "schema": SCHEMA,
        "target": {"common": "IOR:0", "middle": "IOR:1", "manip_info": info, **target},
        "level": "strict",
        "profile": {"name": "full", "optional": []},
        "seed": 1,
        "started": "2026-12-17T12:00:00+00:00",
        "rules": [
            {
                "id": rule_id,
                "verdict": "fail",
                "cases": [{"id": f"c-{rule_id}", "notes": n}],
            }
            for rule_id, n in (notes or {}).items()
        ],
    }


def write(folder: Path, data: dict) -> Path:
    path = folder / "report.json"
    path.write_text(json.dumps(data))
    return path


def loads(text: str, tmp_path: Path):
    path = tmp_path / "draft.toml"
    path.write_text(text)
    return load_profile(str(path))


def call(op: str, code: int, outs=None, case_id: str = "c") -> dict:
    return {"op": op, "code": code, "outs": outs or [], "case_id": case_id}


def test_without_a_trace_the_bases_say_what_was_not_implemented(tmp_path, capsys):
    basis = StopBasis("MID.HOME.1", Basis.NOT_IMPLEMENTED, "goHome").note()
    grip = StopBasis("MID.GRIP.1", Basis.NOT_IMPLEMENTED, "openGripper").note()
    queue = "MID.MOVE.3: the queue took 16 motions"
    path = write(tmp_path, report({"MID.HOME.1": [basis], "MID.GRIP.1": [grip, queue]}))
    assert main(["draft-profile", str(path)]) == 0
    text = capsys.readouterr().out
    assert text.startswith("# DRAFT")
    assert 'extends = "no-gripper"' in text
    assert '"goHome",  # the verdict of c-MID.HOME.1 rested on' in text
    assert "queue_depth = 16" in text
    assert "ManipInfo.cmdCycle was 4" in text
    assert "no trace.mcap" in text
    profile = loads(text, tmp_path)
    assert profile.optional_operations == load_profile(
        "no-gripper"
    ).optional_operations | {"goHome"}
    assert profile.queue_depth == 16
    assert profile.envelope.joint_box is None
    assert profile.name == "a6-arm-2-draft"  # the arm's string, tamed


def test_the_trace_gives_always_sometimes_and_the_soft_limits(tmp_path):
    limits = [[{"lower": -1.5, "upper": 1.5}, {"lower": -0.25, "upper": 2.0}]]
    calls = [call(op, -6) for op in sorted(CARTESIAN)]
    calls += [call("moveGripper", -6), call("moveGripper", -6)]
    calls += [call("goHome", -6), call("goHome", 0)]  # RET.3: always or never
    calls += [call("getSoftLimitJoint", 0, limits, case_id="run:start")]
    calls += [call("getSoftLimitJoint", 0, [[{"lower": 0.0, "upper": 0.1}]])]
    evidence = Evidence(tmp_path / "report.json", report(), tmp_path / "trace.mcap")
    _from_trace(evidence, calls)
    text = draft(evidence)
    assert 'extends = "joint-only"' in text
    assert '"moveGripper",  # 2 calls, each NOT_IMPLEMENTED' in text
    assert "not made optional: goHome answered NOT_IMPLEMENTED 1 of 2 times" in text
    assert "answered at the start of the run" in text
    profile = loads(text, tmp_path)
    assert "goHome" not in profile.optional_operations
    assert profile.optional_operations >= CARTESIAN | {"moveGripper"}
    assert profile.envelope.joint_box == ((-1.5, 1.5), (-0.25, 2.0))


def test_limits_that_are_no_ranges_are_said_not_written(tmp_path):
    bad = [[{"lower": float("-inf"), "upper": 1.0}]]
    evidence = Evidence(tmp_path / "report.json", report(), tmp_path / "trace.mcap")
    _from_trace(evidence, [call("getSoftLimitJoint", 0, bad)])
    text = draft(evidence)
    assert "not finite" in text and "\n[envelope]" not in text
    assert loads(text, tmp_path).envelope.joint_box is None


def test_a_common_only_run_that_judged_the_ports_extends_servo_level(tmp_path):
    data = report(middle=None)
    data["rules"].append({"id": "PORT.FB.1", "verdict": "pass", "cases": []})
    text = draft(Evidence(tmp_path / "report.json", data))
    assert 'extends = "servo-level"' in text
    assert loads(text, tmp_path).interfaces == frozenset({"common"})


@pytest.mark.parametrize(
    ("make", "said"),
    [
        (lambda d: d / "nope", "no such file or directory"),
        (lambda d: d, "no report.json there"),
        (lambda d: _file(d / "x.json", "not json"), "is not JSON"),
        (lambda d: _file(d / "x.json", '{"schema": "other"}'), "is not a report"),
        (
            lambda d: _file(
                d / "x.json", json.dumps({"schema": SCHEMA, "kind": "verifier"})
            ),
            "verifier",
        ),
        (
            lambda d: _file(d / "x.json", json.dumps({"schema": SCHEMA})),
            "no list of rules",
        ),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, make, said):
    assert main(["draft-profile", str(make(tmp_path))]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    (line,) = captured.err.splitlines()
    assert line.startswith("jara-conform draft-profile: ") and said in line


def test_an_output_in_a_missing_directory_is_refused(tmp_path, capsys):
    path = write(tmp_path, report())
    assert (
        main(["draft-profile", str(path), "-o", str(tmp_path / "no" / "p.toml")]) == 2
    )
    assert "no such directory" in capsys.readouterr().err


def _file(path: Path, text: str) -> Path:
    path.write_text(text)
    return path
