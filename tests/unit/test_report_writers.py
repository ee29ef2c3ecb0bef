"""The report writers on a made-up run: junit, html, trace, compare, package."""

from __future__ import annotations

import copy
import io
import json
import math
import re
import tarfile
import time
from pathlib import Path

import pytest
from junitparser import Error, Failure, JUnitXml, Skipped

from conformance.cli.compare import compare_command
from conformance.link.records import CallRecord, SampleRecord
from conformance.report.compare import compare
from conformance.report.html import parse_message, render_html
from conformance.report.junit import write_junit
from conformance.report.mcap_trace import TraceWriter, read_trace
from conformance.report.package import (
    MANIFEST,
    ROOT,
    verify,
    verify_command,
    write_package,
)
from conformance.report.plots import _arc, windowed_speed
from conformance.spec.vocabulary import ReplyClass

FAIL_MESSAGE = (
    "MID.PTP.J.1: movePTPJointAbs, then getFeedbackPosJoint\n"
    "  expected: axis 1 at 0.5 rad within 0.001\n"
    "  actual:   0.4 rad"
)


def _rule(rule_id, section, verdict, cases, **extra):
    return {
        "id": rule_id,
        "verdict": verdict,
        "title": f"title of {rule_id}",
        "section": section,
        "origin": "original",
        "sentence": f"the sentence of {rule_id}",
        "operations": ["getState", "movePTPJointAbs"],
        "cases": cases,
        **extra,
    }


def _case(case_id, verdict, message="", ops=("getState",)):
    return {
        "id": case_id,
        "verdict": verdict,
        "message": message,
        "duration_s": 0.25,
        "operations": list(ops),
    }


def made_up_report() -> dict:
    counts = dict.fromkeys(
        ("pass", "fail", "warning", "not_applicable", "error", "skipped"), 0
    )
    rules = [
        _rule("RET.1", "1.1", "pass", [_case("c::codes", "pass")]),
        _rule(
            "MID.PTP.J.1",
            "3.1",
            "fail",
            [_case("c::ptp", "fail", FAIL_MESSAGE, ("movePTPJointAbs", "getState"))],
            rerun="jara-conform run --rules MID.PTP.J.1 --seed 7",
        ),
        _rule("MID.FLOW.1", "3.3", "error", [_case("c::flow", "error", "timeout")]),
        _rule("MID.GRIP.1", "3.1", "not_applicable", [_case("c::g", "not_applicable")]),
        _rule("PORT.FB.1", "4", "skipped", [], message="no case yet"),
        _rule("STATE.PAUSE", "1.2", "warning", [_case("c::pause", "warning", "w")]),
    ]
    for rule in rules:
        counts[rule["verdict"]] += 1
    return {
        "schema": "jara-conformance/report/1",
        "suite": {"name": "jara-conformance", "version": "0.1.0"},
        "target": {
            "common": "corbaloc::127.0.0.1:1/C",
            "middle": "corbaloc::127.0.0.1:1/M",
            "manip_info": {
                "manufactur": "Acme",
                "type": "RA-6",
                "axisNum": 2,
                "cmdCycle": 2,
                "isGripper": False,
            },
        },
        "level": "strict",
        "profile": {"name": "full", "optional": []},
        "seed": 7,
        "started": "2026-01-01T00:00:00+00:00",
        "duration_s": 1.5,
        "summary": {
            "completed": True,
            "conformant": False,
            "certifiable": False,
            "counts": counts,
            "not_certifiable_because": ["1 rule failed: MID.PTP.J.1."],
        },
        "rules": rules,
    }


def motion_records() -> list[dict]:
    """A two-axis PTP motion of case c::ptp: a command, then samples."""
    records = [
        {"type": "call", "seq": 1, "op": "getMaxSpeedJoint", "args": [], "code": 0,
         "comment": "", "outs": [[1.0, 1.0]], "t_start": 0.0, "t_end": 0.001,
         "case_id": "run:start"},
        {"type": "call", "seq": 2, "op": "movePTPJointAbs", "args": [[0.5, 0.2]],
         "code": 0, "comment": "", "outs": [], "t_start": 1.0, "t_end": 1.001,
         "case_id": "c::ptp"},
    ]  # fmt: skip
    for i in range(60):
        t = 1.0 + i * 0.01
        s = min(1.0, i / 40)
        records.append(
            {"type": "sample", "kind": "joint", "t": t, "wall": t,
             "value": [0.4 * s, 0.2 * s], "case_id": "c::ptp"}
        )  # fmt: skip
        records.append(
            {"type": "sample", "kind": "state", "t": t, "wall": t,
             "value": 3 if s < 1 else 1, "case_id": "c::ptp"}
        )  # fmt: skip
    return records


# -- junit ---------------------------------------------------------------------


def test_junit_maps_every_verdict_so_viewers_do_not_show_it_passed(tmp_path):
    path = write_junit(made_up_report(), tmp_path / "junit.xml")
    xml = JUnitXml.fromfile(str(path))
    cases = {(c.classname, c.name): c for suite in xml for c in suite}
    assert len(cases) == 6
    kinds = {key[0]: [type(r) for r in c.result] for key, c in cases.items()}
    assert kinds["RET.1"] == [] and kinds["STATE.PAUSE"] == []
    assert kinds["MID.PTP.J.1"] == [Failure]
    assert kinds["MID.FLOW.1"] == [Error]
    assert kinds["MID.GRIP.1"] == [Skipped] and kinds["PORT.FB.1"] == [Skipped]
    failure = cases[("MID.PTP.J.1", "c::ptp")].result[0]
    assert "expected: axis 1" in failure.text
    assert xml.failures == 1 and xml.errors == 1 and xml.skipped == 2


def test_junit_shows_expected_failures_as_skipped_and_unexpected_passes(tmp_path):
    report = made_up_report()
    report["expectations"] = {
        "file": "e.toml",
        "gate_passed": False,
        "entries": [
            {"rule_id": "MID.PTP.J.1", "expected": "fail", "actual": "fail",
             "reason": "known", "status": "expected", "note": ""},
            {"rule_id": "RET.1", "expected": "fail", "actual": "pass",
             "reason": "old", "status": "unexpected_pass", "note": ""},
        ],
        "unlisted_failures": ["MID.FLOW.1"],
    }  # fmt: skip
    xml = JUnitXml.fromfile(str(write_junit(report, tmp_path / "junit.xml")))
    cases = {c.classname: c for suite in xml for c in suite}
    assert isinstance(cases["MID.PTP.J.1"].result[0], Skipped)
    assert isinstance(cases["RET.1"].result[0], Failure)
    assert "update the expectations file" in cases["RET.1"].result[0].message


# -- html and plots ------------------------------------------------------------


def test_html_holds_header_table_matrix_failure_and_a_plot():
    page = render_html(made_up_report(), motion_records())
    assert "NOT CONFORMANT" in page and "Not certifiable, because" in page
    assert 'id="rule-table"' in page and 'data-verdict="fail"' in page
    assert "3.1 Motions" in page and "the sentence of MID.PTP.J.1" in page
    assert 'id="coverage-matrix"' in page and "moveCircularCartesianRel" in page
    assert "axis 1 at 0.5 rad within 0.001" in page  # expected
    assert "jara-conform run --rules MID.PTP.J.1 --seed 7" in page
    assert "movePTPJointAbs" in page and "<svg" in page
    # Self-contained: nothing is loaded from anywhere.
    loads = r"""(src|href)\s*=\s*["']?(https?:|//)|@import|url\((?!#)"""
    assert not re.search(loads, page)


def test_parse_message_splits_expected_and_actual():
    parsed = parse_message(FAIL_MESSAGE)
    assert parsed["expected"] == "axis 1 at 0.5 rad within 0.001"
    assert parsed["actual"] == "0.4 rad"
    assert parsed["what"].startswith("MID.PTP.J.1")


def test_arc_passes_through_start_via_and_target():
    start, via, goal = [1, 0, 0], [0, 1, 0], [-1, 0, 0]
    points = _arc(start, via, goal)
    assert points[0] == pytest.approx(start, abs=1e-9)
    assert points[-1] == pytest.approx(goal, abs=1e-9)
    assert min(math.dist(p, via) for p in points) < 0.03
    assert all(math.hypot(p[0], p[1]) == pytest.approx(1) for p in points)
    assert _arc([0, 0, 0], [1, 1, 1], [2, 2, 2]) is None  # collinear


def test_windowed_speed_of_a_ramp():
    t = [i * 0.01 for i in range(20)]
    _mids, speeds = windowed_speed(t, [[2.0 * x, -1.0 * x] for x in t])
    assert speeds[:, 0] == pytest.approx(2.0) and speeds[:, 1] == pytest.approx(1.0)


# -- the trace -----------------------------------------------------------------


def _call(seq: int, case_id: str) -> CallRecord:
    now = time.monotonic()
    return CallRecord(
        seq, "common", "getState", [], 0, "", [3], ReplyClass.OK, None,
        now, now + 1e-4, time.time(), case_id,
    )  # fmt: skip


def test_trace_is_readable_while_written_when_cut_and_when_closed(tmp_path):
    path = tmp_path / "trace.mcap"
    writer = TraceWriter(path, {"seed": 7})
    for i in range(40):
        writer(_call(i, f"case{i // 10}"))
        writer(SampleRecord(time.monotonic(), time.time(), "joint", [0.1 * i]))
    writer.flush()
    live = read_trace(path)
    assert len(live.calls) == 40 and len(live.samples) == 40
    assert not live.complete and "did not finish" in live.problem
    data = path.read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) - 11])
    cut = read_trace(tmp_path / "cut.mcap")
    assert cut.metadata["jara.run"] == {"seed": 7} and len(cut.calls) >= 30
    writer.add_case({"case_id": "case0", "outcomes": {}}, time.time())
    writer.close({"summary": {"completed": True}, "rules": []})
    done = read_trace(path)
    assert done.complete and done.report["summary"]["completed"]
    assert [c["case_id"] for c in done.cases] == ["case0"]


# -- compare -------------------------------------------------------------------


def test_compare_finds_worse_and_better(tmp_path, capsys):
    a = made_up_report()
    b = copy.deepcopy(a)
    b["rules"][0]["verdict"] = "fail"  # RET.1 pass -> fail
    b["rules"][1]["verdict"] = "pass"  # MID.PTP.J.1 fail -> pass
    changes, _ = compare(a, b)
    kinds = {c.rule_id: c.kind for c in changes}
    assert kinds == {"RET.1": "worse", "MID.PTP.J.1": "better"}
    for name, report in (("a", a), ("b", b)):
        (tmp_path / name).mkdir()
        (tmp_path / name / "report.json").write_text(json.dumps(report))
    assert compare_command(str(tmp_path / "a"), str(tmp_path / "b")) == 1
    assert "RET.1" in capsys.readouterr().out
    assert compare_command(str(tmp_path / "b"), str(tmp_path / "b")) == 0
    assert compare_command(str(tmp_path / "a"), str(tmp_path / "none")) == 2


# -- the package ---------------------------------------------------------------


def _package(tmp_path: Path) -> Path:
    report = made_up_report()
    (tmp_path / "report.json").write_text(json.dumps(report))
    write_junit(report, tmp_path / "junit.xml")
    (tmp_path / "report.html").write_text("<html></html>")
    return write_package(tmp_path, report)


def _repack(src: Path, dst: Path, change) -> Path:
    with tarfile.open(src, "r:gz") as tar:
        files = {m.name: tar.extractfile(m).read() for m in tar.getmembers()}
    files = change(files)
    with tarfile.open(dst, "w:gz") as tar:
        for name, data in files.items():
            info = tarfile.TarInfo(name)
            info.size = len(data)
            tar.addfile(info, io.BytesIO(data))
    return dst


def test_an_untouched_package_verifies(tmp_path, capsys):
    path = _package(tmp_path)
    assert verify(path) == []
    assert verify_command(str(path)) == 0
    assert "intact" in capsys.readouterr().out


def test_verify_names_what_was_altered(tmp_path, capsys):
    path = _package(tmp_path)

    def edit_report(files):
        name = f"{ROOT}/report.json"
        report = json.loads(files[name])
        report["rules"][1]["verdict"] = "pass"
        files[name] = json.dumps(report).encode()
        files[f"{ROOT}/extra.txt"] = b"x"
        del files[f"{ROOT}/report.html"]
        return files

    altered = _repack(path, tmp_path / "altered.tar.gz", edit_report)
    findings = "\n".join(verify(altered))
    assert "report.json was altered" in findings
    assert "report.html was removed" in findings
    assert "extra.txt was added" in findings
    assert "not the worst of its cases" in findings
    assert verify_command(str(altered)) == 1
    assert "ALTERED" in capsys.readouterr().out


def test_a_consistent_forgery_of_the_manifest_is_still_caught(tmp_path):
    """Changing report.json and its hash in the manifest leaves the summary
    inconsistent with the rules, or the manifest with report.json."""
    import hashlib

    path = _package(tmp_path)

    def forge(files):
        report = json.loads(files[f"{ROOT}/report.json"])
        report["summary"]["conformant"] = True
        data = json.dumps(report).encode()
        files[f"{ROOT}/report.json"] = data
        manifest = json.loads(files[f"{ROOT}/{MANIFEST}"])
        manifest["files"]["report.json"]["sha256"] = hashlib.sha256(data).hexdigest()
        files[f"{ROOT}/{MANIFEST}"] = json.dumps(manifest).encode()
        return files

    findings = "\n".join(verify(_repack(path, tmp_path / "f.tar.gz", forge)))
    assert "disagree on summary" in findings
    assert "says conformant, but rules failed" in findings


def test_verify_package_on_a_file_that_is_no_package(tmp_path, capsys):
    junk = tmp_path / "junk.tar.gz"
    junk.write_bytes(b"not a tarball")
    assert verify_command(str(junk)) == 2
    assert "not a readable" in capsys.readouterr().err
