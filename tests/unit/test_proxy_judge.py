"""The proxy's judge without a proxy: ``serve_feed`` on a feed of frames in
memory, as ``conformance.traffic.proxy`` writes it (the start, the calls' tuples, the
end), and what it leaves: the ready answer, the printed lines, trace.mcap,
report.json and the exit status."""

from __future__ import annotations

import io
import json
from dataclasses import dataclass, field
from pathlib import Path

import jara_idl
import pytest

import conformance.report.plots  # noqa: F401 - the judge's lazy imports, at collection
import conformance.report.verifier_report  # noqa: F401 - so that each test's time is its own
from conformance.link.helper_pipe import frame
from conformance.link.records import to_jsonable
from conformance.report.mcap_trace import read_trace
from conformance.spec.profile import DEFAULT_FEEDBACK_NOISE_RAD
from conformance.traffic.judge_process import (
    EXIT_BROKEN,
    READY_LINE,
    UNRECORDED,
    Captured,
    serve_feed,
)

J, _ = jara_idl.load()
INFO = J.ManipInfo("test", "arm", 2, 2, False)
COMMON_URL = "corbaloc::127.0.0.1:2809/JARA_ARM_Common"
PROXY_URL = "corbaloc::127.0.0.1:2810/JARA_ARM_Common"
STEP_S = 1.0  # calls far apart: no state lag or overlap
SERVO_ON = 0x01
RESERVED_CODE = -7  # between the defined codes (0 to -6) and the vendor's
END_OK = {"completed": True, "abort_reason": None}


def start_of(report_dir: Path) -> dict:
    """The start frame as ``proxy._serve`` builds it."""
    manip_info = to_jsonable(INFO)
    return {
        "level": "strict",
        "timeout_scale": 1.0,
        "feedback_noise": DEFAULT_FEEDBACK_NOISE_RAD,
        "report_dir": str(report_dir),
        "manip_info": manip_info,
        "started": "2024-01-01T00:00:00+00:00",
        "target": {
            "common": COMMON_URL,
            "middle": None,
            "manip_info": manip_info,
            "proxy": {"common": PROXY_URL, "middle": None},
        },
    }


class Calls:
    """The tuples of forwarded calls (the fields of ``Captured``), in order."""

    def __init__(self) -> None:
        self.seq = 0
        self.t = 100.0
        self.items: list[tuple] = []

    def add(self, op: str, result, error=None, in_flight=()) -> tuple:
        self.seq += 1
        self.t += STEP_S
        captured = Captured(
            seq=self.seq,
            interface="common",
            op=op,
            args=(),
            result=result,
            error=error,
            t_start=self.t,
            t_end=self.t + 0.001,
            wall_start=1.7e9 + self.t,
            in_flight=tuple(in_flight),
        )
        item = tuple(vars(captured).values())
        self.items.append(item)
        return item

    def servo_on(self) -> None:
        self.add("servoON", J.RETURN_ID(0, ""))

    def state(self, value: int) -> None:
        self.add("getState", (J.RETURN_ID(0, ""), value))


@dataclass
class Said:
    lines: list[tuple[str, bool]] = field(default_factory=list)

    def __call__(self, text: str, err: bool = False) -> None:
        self.lines.append((text, err))

    def out(self) -> str:
        return "\n".join(text for text, err in self.lines if not err)

    def err(self) -> str:
        return "\n".join(text for text, err in self.lines if err)


class Ready(io.BytesIO):
    """The ready stream; keeps what was written past its close."""

    written = b""

    def close(self) -> None:
        self.written = self.getvalue()
        super().close()

    def answer(self) -> bytes:
        return self.written if self.closed else self.getvalue()


def feed_of(*values) -> io.BytesIO:
    return io.BytesIO(b"".join(frame(v) for v in values))


def judge(tmp_path: Path, *values) -> tuple[int, Said, Ready]:
    said, ready = Said(), Ready()
    status = serve_feed(feed_of(*values), ready, said)
    return status, said, ready


def report_of(folder: Path) -> dict:
    return json.loads((folder / "report.json").read_text())


def test_a_feed_that_ends_with_its_end_frame_writes_the_reports(tmp_path):
    folder = tmp_path / "proxy"
    calls = Calls()
    calls.servo_on()
    calls.state(SERVO_ON)
    status, said, ready = judge(tmp_path, start_of(folder), *calls.items, END_OK)
    assert status == 0
    assert ready.answer() == READY_LINE
    report = report_of(folder)
    assert report["kind"] == "verifier"
    assert report["summary"]["completed"] is True
    assert report["abort_reason"] is None
    assert report["verifier"]["calls"] == 2
    assert report["summary"]["counts"]["fail"] == 0
    assert report["target"]["proxy"]["common"] == PROXY_URL
    assert (folder / "report.html").is_file()
    assert said.out().startswith("verifier: 2 calls judged")
    assert f"reports: {folder}" in said.out()
    assert "violation" not in said.out() and said.err() == ""
    trace = read_trace(folder / "trace.mcap")
    assert trace.complete and not trace.problem
    assert [c["op"] for c in trace.calls] == ["servoON", "getState"]
    assert trace.calls[1]["outs"] == [SERVO_ON]
    assert trace.report is not None


@pytest.mark.parametrize("cut", ["at a frame's end", "inside a frame"])
def test_a_feed_cut_short_still_writes_the_reports_not_completed(tmp_path, cut):
    folder = tmp_path / "proxy"
    calls = Calls()
    calls.servo_on()
    calls.state(SERVO_ON)
    data = b"".join(frame(v) for v in (start_of(folder), *calls.items))
    if cut == "inside a frame":
        data += frame(END_OK)[:-3]  # the proxy died while it wrote
    said, ready = Said(), Ready()
    status = serve_feed(io.BytesIO(data), ready, said)
    assert status == 0
    report = report_of(folder)
    assert report["summary"]["completed"] is False
    assert "killed" in report["abort_reason"]
    assert report["verifier"]["calls"] == 2
    assert read_trace(folder / "trace.mcap").complete
    assert said.out().startswith("verifier: 2 calls judged")


def test_a_violation_is_printed_with_its_rule_and_the_status_is_1(tmp_path):
    folder = tmp_path / "proxy"
    calls = Calls()
    calls.servo_on()
    calls.add("servoOFF", J.RETURN_ID(RESERVED_CODE, ""))  # RET.1: a reserved code
    status, said, _ = judge(tmp_path, start_of(folder), *calls.items, END_OK)
    assert status == 1
    printed = [text for text, _ in said.lines if text.startswith("violation ")]
    assert len(printed) == 1
    assert printed[0].startswith("violation RET.1: call #2 servoOFF")
    assert str(RESERVED_CODE) in printed[0]
    assert "  fail     RET.1" in said.out()  # the summary names it too
    rules = {rule["id"]: rule["verdict"] for rule in report_of(folder)["rules"]}
    assert rules["RET.1"] == "fail"


def test_an_unrecorded_call_is_said_and_the_rest_is_judged(tmp_path):
    folder = tmp_path / "proxy"
    calls = Calls()
    calls.servo_on()
    unrecorded = (UNRECORDED, 2, "getFeedbackPosJoint", "TypeError: cannot pickle")
    calls.seq = 2
    calls.state(SERVO_ON)
    values = (start_of(folder), calls.items[0], unrecorded, calls.items[1])
    status, said, _ = judge(tmp_path, *values, END_OK)
    assert status == 0
    assert said.err() == (
        "jara-conform proxy: call #2 getFeedbackPosJoint could not be recorded: "
        "TypeError: cannot pickle"
    )
    assert report_of(folder)["verifier"]["calls"] == 2
    trace = read_trace(folder / "trace.mcap")
    assert [c["seq"] for c in trace.calls] == [1, 3]


def test_a_call_that_cannot_be_judged_is_said_and_not_fatal(tmp_path):
    folder = tmp_path / "proxy"
    calls = Calls()
    calls.add("noSuchOperation", J.RETURN_ID(0, ""))  # not in the IDL
    calls.state(SERVO_ON)
    status, said, _ = judge(tmp_path, start_of(folder), *calls.items, END_OK)
    assert status == 0
    assert "call #1 noSuchOperation could not be judged" in said.err()
    assert report_of(folder)["summary"]["completed"] is True


def test_a_report_folder_that_cannot_be_made_is_answered_on_ready(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    folder = blocker / "proxy"
    status, said, ready = judge(tmp_path, start_of(folder), END_OK)
    assert status == EXIT_BROKEN
    answer = ready.answer().decode()
    assert answer.startswith("error: cannot write ") and str(folder) in answer
    assert answer.endswith("\n") and answer.count("\n") == 1
    assert not blocker.is_dir()


def test_a_feed_without_a_start_is_said_and_ends_2(tmp_path):
    status, said, ready = judge(tmp_path, ("not", "a", "start"))
    assert status == EXIT_BROKEN
    assert "got no start" in said.err()
    status, said, ready = judge(tmp_path)  # nothing at all
    assert status == EXIT_BROKEN
