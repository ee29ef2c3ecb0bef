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
from conformance.report.mcap_trace import FLUSH_INTERVAL_S, TraceWriter, read_trace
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


def test_the_trace_queues_records_and_writes_them_before_the_case_they_belong_to(
    tmp_path,
):
    path = tmp_path / "trace.mcap"
    writer = TraceWriter(path, {"seed": 1})
    for i in range(100):
        writer(_call(i, "case0"))
    writer(SampleRecord(time.monotonic(), time.time(), "state", 3, "case0"))
    writer.add_case({"case_id": "case0", "outcomes": {}}, time.time())
    # The flusher thread writes the case's end with everything queued before
    # it, without a flush or close from the run's thread.
    deadline = time.monotonic() + 10 * FLUSH_INTERVAL_S
    live = read_trace(path)
    while not live.cases and time.monotonic() < deadline:
        time.sleep(FLUSH_INTERVAL_S / 20)
        live = read_trace(path)
    assert len(live.calls) == 100 and len(live.samples) == 1
    assert [c["case_id"] for c in live.cases] == ["case0"]
    writer.close()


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


# -- issue 17: plots chosen by the rule, the header's units, re-tarred packages -

from conformance.report import panels as report_panels  # noqa: E402
from conformance.report import plots as report_plots  # noqa: E402
from conformance.report.package import member_name, read_archive  # noqa: E402
from conformance.spec.rules import load_catalogue  # noqa: E402


def _flat_state_series(readings: int = 40) -> report_plots.CaseSeries:
    """A case that read getState and nothing else: the servo bit never rose."""
    s = report_plots.CaseSeries(source="getter calls")
    s.state_t = [0.01 * i for i in range(readings)]
    s.state_v = [0] * readings
    s.t_end = s.state_t[-1] + 0.05
    return s


def _joint_series(axes: int = 3, gripper_axis: int | None = None):
    s = report_plots.CaseSeries(source="samples", gripper_axis=gripper_axis)
    for i in range(50):
        s.joint_t.append(0.01 * i)
        s.joint_q.append([0.01 * i * (a + 1) for a in range(axes)])
        s.state_t.append(0.01 * i)
        s.state_v.append(3 if i < 40 else 1)
    s.joint_targets = [(0.0, [0.5] * axes)]
    s.moved = True
    s.t_end = 0.5
    return s


def test_the_panel_is_chosen_by_the_rule():
    panels = report_panels.rule_panels
    assert panels("STATE.SERVO") == ("state",)
    assert panels("STATE.RESERVED") == ("state",)
    assert panels("COMMON.SERVO.2") == ("state",)
    assert "state" in panels("STATE.MOVING") and "joint" in panels("STATE.MOVING")
    assert panels("MID.GRIP.1") == ("gripper",)
    assert panels("MID.LIN.3") == ("cartesian",)
    assert panels("MID.PTP.J.2") == ("joint",)
    assert panels("PORT.CMD.1") == ("port",)
    assert panels("RET.1") == ()  # judged on the replies: the calls are its evidence
    # Every rule of the spec has its entry: a new rule is given its panel.
    table = report_panels.RULE_PANELS
    for rule_id in load_catalogue().ids():
        assert any(
            rule_id == key or (key.endswith(".") and rule_id.startswith(key))
            for key in table
        ), rule_id


def test_a_flat_state_series_still_gets_its_panel_when_a_state_rule_failed():
    s = _flat_state_series()
    # Nothing moved and no bit changed: the data alone ask for no picture...
    assert report_plots.case_figure("c::flat", s) is None
    # ...but a case that failed a state-bit rule shows the bits it read.
    plot = report_plots.case_figure("c::flat", s, ["COMMON.SERVO.2"])
    assert plot is not None and plot.svg.startswith("<svg")
    assert plot.title == "state bits" and not plot.notes
    assert "servo_on 0x01" in plot.svg and "bit value (1: raised)" in plot.svg


def test_a_panel_a_rule_needs_without_its_data_is_said_not_left_out():
    s = _flat_state_series()
    plot = report_plots.case_figure("c::flat", s, ["MID.PTP.J.2"])
    assert plot is not None and plot.svg == ""
    assert plot.notes == [
        "no joint positions to plot: getFeedbackPosJoint was never read"
    ]


def test_the_gripper_is_labelled_the_gripper():
    s = _joint_series(axes=3, gripper_axis=2)
    s.gripper_commands = [(0.05, 0.0, "closeGripper"), (0.3, 100.0, "openGripper")]
    fig, titles, _ = report_plots.build_figure("c::grip", s, ["MID.GRIP.1"])
    try:
        assert "gripper" in titles
        labels = [
            text.get_text()
            for ax in fig.axes
            if ax.get_legend()
            for text in ax.get_legend().get_texts()
        ]
        assert any(label.startswith("gripper") for label in labels), labels
        assert not any(label.startswith(("J3", "axis 3")) for label in labels)
        assert any("closeGripper (0 %)" in label for label in labels), labels
    finally:
        report_plots.plt.close(fig)


def test_stacked_panels_share_time_and_legends_cover_no_curve():
    s = _joint_series(axes=3)
    s.max_speed_joint = [1.0, 1.0, 1.0]
    fig, titles, _ = report_plots.build_figure("c::ptp", s, ["STATE.MOVING"])
    try:
        assert titles == ["joint positions", "joint speed", "state bits"]
        time_axes = [ax for ax in fig.axes if ax.get_xlabel().startswith("time")]
        assert len(time_axes) == 3
        first = time_axes[0]
        for ax in time_axes[1:]:
            assert first.get_shared_x_axes().joined(first, ax)
        fig.canvas.draw()
        for ax in time_axes:
            legend = ax.get_legend()
            if legend is None:
                continue
            box, inside = legend.get_window_extent(), ax.get_window_extent()
            assert box.x0 >= inside.x1, "the legend overlaps the axes"
        # What the legend's numbers mean is said on the plot.
        legend_title = time_axes[0].get_legend().get_title().get_text()
        assert "at the start (rad or m)" in legend_title
    finally:
        report_plots.plt.close(fig)


def _carpos(x: float, y: float, z: float) -> dict:
    return {
        "carPos": [[1.0, 0.0, 0.0, x], [0.0, 1.0, 0.0, y], [0.0, 0.0, 1.0, z]],
        "elbow": 0.0,
        "structFlag": 0,
    }


def test_a_relative_linear_motion_has_its_ideal_line():
    records = [
        {"type": "call", "seq": 1, "op": "getFeedbackPosCartesian", "args": [],
         "code": 0, "comment": "", "outs": [_carpos(0.5, 0.0, 0.7)],
         "t_start": 1.0, "t_end": 1.001, "case_id": "c::lin"},
        {"type": "call", "seq": 2, "op": "moveLinearCartesianRel",
         "args": [_carpos(0.1, 0.2, -0.1)], "code": 0, "comment": "", "outs": [],
         "t_start": 1.01, "t_end": 1.011, "case_id": "c::lin"},
    ]  # fmt: skip
    for i in range(20):
        f = i / 19
        pose = _carpos(0.5 + 0.1 * f, 0.2 * f, 0.7 - 0.1 * f)["carPos"]
        records.append(
            {"type": "sample", "kind": "cartesian", "t": 1.02 + 0.01 * i,
             "wall": 0.0, "value": pose, "case_id": "c::lin"}
        )  # fmt: skip
    s = report_plots.series_of(records)
    assert [name for name, _ in s.ideal_paths] == ["ideal line"]
    start, goal = s.ideal_paths[0][1]
    assert start == pytest.approx([0.5, 0.0, 0.7])
    assert goal == pytest.approx([0.6, 0.2, 0.6])  # the start + the argument
    plot = report_plots.case_figure("c::lin", s, ["MID.LIN.3"])
    assert plot is not None and "ideal line" in plot.svg


def test_the_header_gives_every_quantity_its_unit():
    page = render_html(made_up_report(), motion_records())
    facts = dict(re.findall(r'<dd id="fact-([a-z]+)"[^>]*>(.*?)</dd>', page, re.S))
    text = {k: re.sub(r"<[^>]+>", "", v).strip() for k, v in facts.items()}
    assert text["cmdcycle"] == "2 ms"
    assert text["took"] == "1.5 s"
    assert text["gripper"] == "no"
    assert text["axes"].startswith("2")
    assert "(the case took 0.25 s)" in page  # each failure card's duration


def test_packages_are_compared_as_files(tmp_path):
    assert member_name("jara-certification/report.json") == "report.json"
    assert member_name("./jara-certification/report.json") == "report.json"
    assert member_name("jara-certification/") == ""
    assert member_name("./") == ""
    path = _package(tmp_path)

    with tarfile.open(path, "r:gz") as tar:
        files = {m.name: tar.extractfile(m).read() for m in tar.getmembers()}
    again = tmp_path / "again.tar.gz"
    with tarfile.open(again, "w:gz") as tar:
        for name in (".", "./jara-certification", "./jara-certification/empty"):
            folder = tarfile.TarInfo(name)
            folder.type = tarfile.DIRTYPE
            tar.addfile(folder)
        for name, data in files.items():
            info = tarfile.TarInfo("./" + name)
            info.size = len(data)
            tar.addfile(info, io.BytesIO(data))
        link = tarfile.TarInfo("jara-certification/trace.mcap")
        link.type = tarfile.SYMTYPE
        link.linkname = "/etc/passwd"
        tar.addfile(link)
    archive = read_archive(again)
    assert set(archive.files) == {n.removeprefix(f"{ROOT}/") for n in files}
    findings = verify(again)
    assert findings == ["trace.mcap is a symbolic link to /etc/passwd, not a file"]


def test_a_name_given_twice_in_a_package_is_a_finding(tmp_path):
    path = _package(tmp_path)

    def twice(files):
        files[f"./{ROOT}/report.html"] = b"<html>another</html>"
        return files

    findings = verify(_repack(path, tmp_path / "twice.tar.gz", twice))
    assert "report.html is in the archive 2 times (which copy is meant?)" in findings
    assert any(f.startswith("report.html was altered") for f in findings)
