"""The instrumented client, the records and reaching a target, against small
omniORBpy servants served by a subprocess on 127.0.0.1.

The subprocess serves, under corbaloc keys: a Common object whose operations
answer each kind of reply (codes of every class, the exceptions the spec
names, a call that outlives the deadline), a Middle object, an object of the
2012 edition (its IDL is written and compiled here), an RT component and a
naming context that knows the Common object as ``jara/common``.
"""

from __future__ import annotations

import math
import os
import signal
import socket
import subprocess
import sys
import textwrap
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import jara_idl
import numpy as np
import pytest

from conformance.link.client import (
    MIN_CALL_DEADLINE_S,
    ArmClient,
    ClientUsageError,
    NoValueError,
    deadline_s,
)
from conformance.link.orb import client_orb
from conformance.link.records import CallRecord, Recorder, SampleRecord, to_jsonable
from conformance.link.target import (
    TargetError,
    open_target,
    read_reference,
    read_target_file,
)
from conformance.spec.verdicts import Verdict
from conformance.spec.vocabulary import ReplyClass, classify_code

TIMEOUT_SCALE = float(os.environ.get("JARA_TEST_TIMEOUT_SCALE", "1"))
SERVER_START_TIMEOUT_S = 30.0 * TIMEOUT_SCALE
SERVER_STOP_TIMEOUT_S = 10.0 * TIMEOUT_SCALE
POLL_S = 0.02
# Short, so the timeout test is quick; the servant sleeps well past it.
SHORT_DEADLINE_S = 0.4 * TIMEOUT_SCALE
SLOW_CALL_S = 3 * SHORT_DEADLINE_S
# How late past its deadline a timed-out call may return (scheduling noise).
TIMEOUT_MARGIN_S = 0.5 * TIMEOUT_SCALE
CALL_DEADLINE_S = 5.0 * TIMEOUT_SCALE

JARA_ARM, _ = jara_idl.load()

LEGACY_IDL = """
// The 2012 edition (rev. 20100502) had no module JARA_ARM.
interface ManipulatorCommonInterface_Common {
  long getState(out unsigned long state);
};
"""

SERVER = textwrap.dedent(
    """
    import os, sys, time
    from omniORB import CORBA
    import jara_idl

    port, legacy_dir, refs_file, slow_s = sys.argv[1:5]
    orb = CORBA.ORB_init(
        [sys.argv[0], "-ORBendPoint", f"giop:tcp:127.0.0.1:{port}",
         "-ORBnativeCharCodeSet", "UTF-8"],
        CORBA.ORB_ID,
    )
    J, P = jara_idl.load()
    sys.path.insert(0, legacy_dir)
    import _GlobalIDL__POA
    import CosNaming, CosNaming__POA
    from rtctree.rtc import RTC__POA

    def ret(code, comment=""):
        return J.RETURN_ID(code, comment)

    class Common(P.ManipulatorCommonInterface_Common):
        def getState(self):
            return ret(0, "fine"), 5
        def getManipInfo(self):
            return ret(0), J.ManipInfo("ACME 日本", "T-1", 6, 1, True)
        def servoON(self):
            return ret(-7, "reserved")
        def servoOFF(self):
            time.sleep(float(slow_s))
            return ret(0)
        def clearAlarms(self):
            raise CORBA.NO_IMPLEMENT(0, CORBA.COMPLETED_NO)
        def setSoftLimitJoint(self, limits):
            raise CORBA.BAD_PARAM(0, CORBA.COMPLETED_NO)
        def getActiveAlarm(self):
            raise ValueError("a bug in the servant")
        def getFeedbackPosJoint(self):
            return ret(-10001, "vendor"), [0.5, float("nan")]
        def getSoftLimitJoint(self):
            return ret(4, "positive"), [J.LimitValue(1.0, -1.0)]

    class Middle(P.ManipulatorCommonInterface_Middle):
        def movePTPJointAbs(self, pos):
            return ret(0, f"{len(pos)} values " + ",".join(map(repr, pos)))
        def moveLinearCartesianAbs(self, point):
            row = ",".join(map(repr, point.carPos[0]))
            return ret(0, f"elbow {point.elbow!r} row {row}")
        def getSoftLimitCartesian(self):
            return ret(0), J.LimitValue(1, -1), J.LimitValue(2, -2), J.LimitValue(3, 0)
        def getFeedbackPosCartesian(self):
            eye = [[1.0, 0.0, 0.0, 0.1], [0.0, 1.0, 0.0, 0.2], [0.0, 0.0, 1.0, 0.3]]
            return ret(0), J.CarPosWithElbow(eye, 0.0, 1)

    class Legacy(_GlobalIDL__POA.ManipulatorCommonInterface_Common):
        def getState(self):
            return 0, 0

    class Component(RTC__POA.RTObject):
        pass

    class Iterator(CosNaming__POA.BindingIterator):
        pass

    class Naming(CosNaming__POA.NamingContext):
        def resolve(self, name):
            if [(c.id, c.kind) for c in name] == [("jara", ""), ("common", "")]:
                return ins.id_to_reference(b"Common")
            raise CosNaming.NamingContext.NotFound(
                CosNaming.NamingContext.missing_node, name
            )

    ins = orb.resolve_initial_references("omniINSPOA")
    for key, servant in [
        (b"Common", Common()), (b"Middle", Middle()), (b"Legacy", Legacy()),
        (b"RTC", Component()), (b"NameService", Naming()),
        (b"Iterator", Iterator()),
    ]:
        ins.activate_object_with_id(key, servant)
    ins._get_the_POAManager().activate()
    with open(refs_file + ".tmp", "w") as out:
        for key in (b"Middle", b"Iterator", b"Common"):
            print(orb.object_to_string(ins.id_to_reference(key)), file=out)
    os.rename(refs_file + ".tmp", refs_file)
    orb.run()
    """
)


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@dataclass
class Servants:
    port: int
    middle_ior: str
    iterator_ior: str
    common_ior: str
    pid: int

    def loc(self, key: str) -> str:
        return f"corbaloc::127.0.0.1:{self.port}/{key}"


@pytest.fixture(scope="module")
def servants(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Servants]:
    folder = tmp_path_factory.mktemp("servants")
    (folder / "legacy2012.idl").write_text(LEGACY_IDL)
    subprocess.run(
        [str(jara_idl.omniidl_path()), "-bpython", f"-C{folder}", "legacy2012.idl"],
        cwd=folder,
        check=True,
        capture_output=True,
        timeout=SERVER_START_TIMEOUT_S,
    )
    script = folder / "server.py"
    script.write_text(SERVER, encoding="utf-8")
    refs = folder / "refs"
    port = free_port()
    with (folder / "server.err").open("wb") as err:
        proc = subprocess.Popen(
            [sys.executable, str(script), str(port), str(folder), str(refs)]
            + [str(SLOW_CALL_S)],
            stdout=subprocess.DEVNULL,
            stderr=err,
        )
    try:
        deadline = time.monotonic() + SERVER_START_TIMEOUT_S
        while not refs.exists():
            if proc.poll() is not None or time.monotonic() > deadline:
                pytest.fail(
                    "the test servants did not start: "
                    + (folder / "server.err").read_text(errors="replace")
                )
            time.sleep(POLL_S)
        middle_ior, iterator_ior, common_ior = refs.read_text().split()
        yield Servants(port, middle_ior, iterator_ior, common_ior, proc.pid)
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGTERM)
            try:
                proc.wait(timeout=SERVER_STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                os.kill(proc.pid, signal.SIGKILL)
                proc.wait()


def common_client(servants: Servants, recorder: Recorder, deadline: float):
    # By IOR: only an IOR tells the client the server's code sets, without
    # which omniORB sends text as ISO-8859-1 (and the Japanese name fails).
    target = open_target(servants.common_ior, None, CALL_DEADLINE_S)
    return ArmClient(target.common, "common", recorder, deadline)


# -- the client -----------------------------------------------------------------


def test_codes_of_every_class(servants: Servants) -> None:
    recorder = Recorder()
    recorder.case_id = "case-1"
    client = common_client(servants, recorder, CALL_DEADLINE_S)

    state = client.getState()
    assert state.ok and state.reply_class is ReplyClass.OK and state.value == 5
    assert state.comment == "fine" and not state.is_exception

    info = client.call("getManipInfo").value
    assert info.axisNum == 6 and info.manufactur == "ACME 日本"

    reserved = client.servoON()
    assert (reserved.code, reserved.reply_class) == (-7, ReplyClass.RESERVED)

    vendor = client.getFeedbackPosJoint()
    assert vendor.reply_class is ReplyClass.VENDOR and vendor.code == -10001
    assert math.isnan(vendor.value[1])
    assert vendor.record.outs == [[0.5, "NaN"]]

    positive = client.getSoftLimitJoint()
    assert positive.reply_class is ReplyClass.INVALID and positive.code == 4

    calls = [r for r in recorder.records if isinstance(r, CallRecord)]
    assert [c.op for c in calls] == [
        "getState",
        "getManipInfo",
        "servoON",
        "getFeedbackPosJoint",
        "getSoftLimitJoint",
    ]
    assert [c.seq for c in calls] == sorted({c.seq for c in calls})
    assert all(c.case_id == "case-1" and c.interface == "common" for c in calls)
    assert all(c.t_start <= c.t_end and c.duration_s >= 0 for c in calls)
    assert calls[1].outs[0]["manufactur"] == "ACME 日本"
    assert calls[1].to_json()["reply_class"] == "ok"


@pytest.mark.parametrize(
    ("op", "args", "expected"),
    [
        ("clearAlarms", (), ReplyClass.NO_IMPLEMENT),
        (
            "setSoftLimitJoint",
            ([JARA_ARM.LimitValue(1.0, -1.0)],),
            ReplyClass.BAD_PARAM,
        ),
        ("getActiveAlarm", (), ReplyClass.UNKNOWN),
    ],
)
def test_exceptions_become_replies(servants: Servants, op, args, expected) -> None:
    recorder = Recorder()
    reply = common_client(servants, recorder, CALL_DEADLINE_S).call(op, *args)
    assert reply.reply_class is expected and reply.is_exception
    assert reply.code is None and reply.outs == () and not reply.ok
    assert reply.exception.startswith(f"CORBA.{expected.name}(")
    assert recorder.records[-1].exception == reply.exception
    with pytest.raises(NoValueError, match=op):
        _ = reply.value


@pytest.mark.timing
def test_a_call_past_its_deadline_is_a_timeout(servants: Servants) -> None:
    recorder = Recorder()
    client = common_client(servants, recorder, SHORT_DEADLINE_S)
    reply = client.servoOFF()
    assert reply.reply_class is ReplyClass.TIMEOUT, reply
    assert reply.exception.startswith("CORBA.TIMEOUT(")
    assert SHORT_DEADLINE_S * 0.9 <= reply.record.duration_s
    assert reply.record.duration_s <= SHORT_DEADLINE_S + TIMEOUT_MARGIN_S
    # The arm is still there for the next call.
    assert client.getState().ok


def test_middle_calls_take_numpy_and_give_structs(servants: Servants) -> None:
    recorder = Recorder()
    target = open_target(
        servants.loc("Common"), servants.loc("Middle"), CALL_DEADLINE_S
    )
    middle = ArmClient(target.middle, "middle", recorder, CALL_DEADLINE_S)

    reply = middle.movePTPJointAbs(np.array([0.1, np.float32(0.25), 1]))
    assert reply.ok and reply.comment == "3 values 0.1,0.25,1.0"
    assert recorder.records[-1].args == [[0.1, 0.25, 1.0]]

    limits = middle.getSoftLimitCartesian()
    assert [lim.upper for lim in limits.outs] == [1, 2, 3]
    with pytest.raises(NoValueError, match="3 out-parameters"):
        _ = limits.value

    pose = middle.getFeedbackPosCartesian()
    assert pose.value.structFlag == 1
    assert recorder.records[-1].outs == [
        {
            "carPos": [
                [1.0, 0.0, 0.0, 0.1],
                [0.0, 1.0, 0.0, 0.2],
                [0.0, 0.0, 1.0, 0.3],
            ],
            "elbow": 0.0,
            "structFlag": 1,
        }
    ]
    # A struct holding numpy values is sent as well.
    send = JARA_ARM.CarPosWithElbow(np.eye(3, 4), np.float64(0.5), 0)
    moved = middle.call("moveLinearCartesianAbs", send)
    assert moved.ok and moved.comment == "elbow 0.5 row 1.0,0.0,0.0,0.0"
    assert recorder.records[-1].args[0]["carPos"][2] == [0.0, 0.0, 1.0, 0.0]


def test_arguments_no_arm_could_receive_raise(servants: Servants) -> None:
    client = common_client(servants, Recorder(), CALL_DEADLINE_S)
    with pytest.raises(ClientUsageError, match="takes 1 argument"):
        client.call("setSoftLimitJoint")
    with pytest.raises(ClientUsageError, match="argument 1 cannot be sent as LimitSeq"):
        client.call("setSoftLimitJoint", [1.0, 2.0])
    with pytest.raises(ClientUsageError, match="not an operation of the Common"):
        client.call("goHome")
    with pytest.raises(AttributeError):
        client.goHome  # noqa: B018 - the sugar knows the interface's operations
    assert client.recorder.records == []


class _FakeCommon:
    """A stand-in object that answers with things omniORB never would."""

    def getState(self):
        return 5

    def servoON(self):
        raise RuntimeError("oops")


def test_a_reply_of_the_wrong_shape_is_invalid() -> None:
    recorder = Recorder()
    client = ArmClient(_FakeCommon(), "common", recorder, CALL_DEADLINE_S)
    reply = client.getState()
    assert reply.reply_class is ReplyClass.INVALID and reply.code is None
    assert "not a RETURN_ID" in reply.exception
    other = client.servoON()
    assert other.reply_class is ReplyClass.OTHER_EXCEPTION
    assert other.exception == "RuntimeError: oops"


def test_a_failing_subscriber_is_reported_once_and_dropped(capsys) -> None:
    recorder = Recorder()
    seen: list = []

    def broken(record) -> None:
        raise OSError("disk full")

    recorder.subscribe(broken)
    recorder.subscribe(seen.append)
    client = ArmClient(_FakeCommon(), "common", recorder, CALL_DEADLINE_S)
    client.getState()
    client.getState()
    assert len(seen) == 2 and len(recorder.records) == 2
    err = capsys.readouterr().err
    assert err.count("disk full") == 1 and "dropped" in err


def test_two_threads_emitting_at_once_lose_no_record() -> None:
    """Recorder.emit takes no lock: a case's thread and its sampler's, each
    switching cases, every record kept once in the run's list, once in its
    case's, and each thread's records in its own order everywhere."""
    recorder = Recorder()
    delivered: list = []
    recorder.subscribe(delivered.append)
    per_thread = 20000
    cases = ("a", "b", "c")

    def emit(thread: int) -> None:
        for i in range(per_thread):
            case = cases[(i + thread) % len(cases)] if i % 11 else None
            recorder.emit(
                SampleRecord(float(i), float(thread), "state", i, case_id=case)
            )

    threads = [threading.Thread(target=emit, args=(t,)) for t in (0, 1)]
    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # switch threads as often as it can
    try:
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        sys.setswitchinterval(old)
    assert len(recorder.records) == len(delivered) == 2 * per_thread
    by_case = [r for case in cases for r in recorder.of_case(case)]
    assert len(by_case) == len({id(r) for r in by_case})
    assert sorted(id(r) for r in by_case) == sorted(
        id(r) for r in recorder.records if r.case_id is not None
    )
    for case in cases:
        assert all(r.case_id == case for r in recorder.of_case(case))
    for seen in (recorder.records, delivered, *map(recorder.of_case, cases)):
        for thread in (0, 1):
            order = [r.t for r in seen if r.wall == thread]
            assert order == sorted(order)


def test_deadline_scales_with_a_floor() -> None:
    assert deadline_s(2.0) == 2 * deadline_s(1.0)
    assert deadline_s(1e-3) == MIN_CALL_DEADLINE_S
    for bad in (0, -1, float("nan"), float("inf")):
        with pytest.raises(ValueError):
            deadline_s(bad)


# -- records --------------------------------------------------------------------


def test_classify_code_boundaries() -> None:
    cases = {
        0: ReplyClass.OK,
        -1: ReplyClass.DEFINED,
        -6: ReplyClass.DEFINED,
        -7: ReplyClass.RESERVED,
        -9999: ReplyClass.RESERVED,
        -10000: ReplyClass.VENDOR,
        -(2**31): ReplyClass.VENDOR,
        1: ReplyClass.INVALID,
    }
    for code, expected in cases.items():
        assert classify_code(code) is expected, code


def test_to_jsonable() -> None:
    client_orb()
    alarm = JARA_ARM.Alarm(4, JARA_ARM.FAULT, "soft limit \udcff")
    assert to_jsonable(alarm) == {
        "code": 4,
        "type": "FAULT",
        "description": "soft limit \\udcff",
    }
    assert to_jsonable(np.array([[1, 2]], dtype=np.int8)) == [[1, 2]]
    assert to_jsonable((np.float64(1.5), np.bool_(True))) == [1.5, True]
    values = [float("nan"), float("inf"), -float("inf")]
    assert to_jsonable(values) == ["NaN", "Infinity", "-Infinity"]
    assert to_jsonable(Verdict.PASS) == "pass"
    assert to_jsonable(b"\xff\x00ok") == "\\xff\x00ok"
    assert to_jsonable({1: None}) == {"1": None}
    sample = SampleRecord(t=1.0, wall=2.0, kind="joint", value=[0.0], case_id=None)
    assert sample.to_json()["kind"] == "joint"
    with pytest.raises(ValueError, match="sample kind"):
        SampleRecord(t=1.0, wall=2.0, kind="torque", value=[0.0])


# -- the target -----------------------------------------------------------------


def test_open_target_by_corbaloc_ior_and_corbaname(servants: Servants) -> None:
    target = open_target(servants.loc("Common"), servants.middle_ior, CALL_DEADLINE_S)
    assert target.middle_ref == servants.middle_ior
    assert isinstance(target.common, JARA_ARM._objref_ManipulatorCommonInterface_Common)
    assert isinstance(target.middle, JARA_ARM._objref_ManipulatorCommonInterface_Middle)
    named = open_target(
        f"corbaname::127.0.0.1:{servants.port}#jara/common", None, CALL_DEADLINE_S
    )
    assert named.middle is None
    assert named.common.getState()[1] == 5


def expect_error(kind: str, common: str, middle: str | None = None) -> str:
    with pytest.raises(TargetError) as caught:
        open_target(common, middle, CALL_DEADLINE_S)
    assert caught.value.kind == kind, caught.value.message
    assert "\n" not in caught.value.message
    return caught.value.message


def test_what_the_object_is_instead(servants: Servants) -> None:
    loc = servants.loc
    message = expect_error("wrong_interface", loc("Middle"))
    assert "this is the Middle object, given as Common" in message
    message = expect_error("wrong_interface", loc("Common"), loc("Common"))
    assert "this is the Common object, given as Middle" in message
    message = expect_error("edition_2012", loc("Legacy"))
    assert "IDL:ManipulatorCommonInterface_Common:1.0" in message
    assert "the 2012 edition (rev. 20100502), not this interface" in message
    assert "an RT component" in expect_error("wrong_interface", loc("RTC"))
    assert "--rtc" in expect_error("wrong_interface", loc("RTC"))
    assert "naming service" in expect_error("wrong_interface", loc("NameService"))
    assert "no such object" in expect_error("no_object", loc("Nothing"))


def test_otherwise_the_type_the_reference_names(servants: Servants) -> None:
    message = expect_error("wrong_interface", servants.iterator_ior)
    assert "names the type IDL:omg.org/CosNaming/BindingIterator:1.0" in message
    message = expect_error("wrong_interface", servants.loc("Iterator"))
    assert "names no type" in message


def test_unreachable_and_silent_addresses() -> None:
    refused = f"corbaloc::127.0.0.1:{free_port()}/Common"
    assert "refused" in expect_error("unreachable", refused)
    with socket.socket() as silent:  # accepts connections, never answers
        silent.bind(("127.0.0.1", 0))
        silent.listen(4)
        port = silent.getsockname()[1]
        with pytest.raises(TargetError) as caught:
            open_target(f"corbaloc::127.0.0.1:{port}/Common", None, SHORT_DEADLINE_S)
        assert caught.value.kind == "timeout"


def test_naming_failures(servants: Servants) -> None:
    ref = f"corbaname::127.0.0.1:{servants.port}#jara/nothing"
    assert "nothing bound under 'jara/nothing'" in expect_error("naming", ref)
    refused = f"corbaname::127.0.0.1:{free_port()}#jara/common"
    assert "naming service" in expect_error("unreachable", refused)


@pytest.mark.parametrize(
    "ref",
    ["IOR:zz", "IOR:", "corbaloc::127.0.0.1:notaport/X", "corbaloc:nope", "corbaname:"],
)
def test_bad_references(ref: str) -> None:
    expect_error("bad_reference", ref)


def test_read_reference(tmp_path: Path) -> None:
    assert read_reference("  corbaloc::h:1/X\n") == "corbaloc::h:1/X"
    assert read_reference("ior:00ab") == "ior:00ab"
    holder = tmp_path / "ref.txt"
    holder.write_text("corbaloc::127.0.0.1:2809/Common\n")
    assert read_reference(f"file:{holder}") == "corbaloc::127.0.0.1:2809/Common"
    assert read_reference(f"file://{holder}") == "corbaloc::127.0.0.1:2809/Common"
    for bad, kind, words in [
        ("", "bad_reference", "empty"),
        ("somewhere", "bad_reference", "expected IOR:"),
        (str(holder), "bad_reference", f"file:{holder}"),
        (f"file:{tmp_path / 'missing'}", "bad_file", "does not exist"),
        (f"file:{tmp_path}", "bad_file", "folder"),
    ]:
        with pytest.raises(TargetError, match=words) as caught:
            read_reference(bad)
        assert caught.value.kind == kind
    empty = tmp_path / "empty"
    empty.write_text("  \n")
    with pytest.raises(TargetError, match="is empty"):
        read_reference(f"file:{empty}")
    two_lines = tmp_path / "target"
    two_lines.write_text("common: IOR:00\nmiddle: IOR:00\n")
    with pytest.raises(TargetError, match="--target-file"):
        read_reference(f"file:{two_lines}")
    junk = tmp_path / "junk"
    junk.write_text("hello\n")
    with pytest.raises(TargetError, match="does not hold one"):
        read_reference(f"file:{junk}")


def test_read_target_file(tmp_path: Path, servants: Servants) -> None:
    path = tmp_path / "arm.refs"
    path.write_text(
        f"common: {servants.loc('Common')}\nmiddle: {servants.middle_ior}\n"
    )
    common, middle = read_target_file(str(path))
    assert (common, middle) == (servants.loc("Common"), servants.middle_ior)
    assert open_target(common, middle, CALL_DEADLINE_S).middle is not None
    path.write_text("common: corbaloc::h:1/C\nrtc: /host.cxt/Arm0.rtc\n")
    assert read_target_file(str(path)) == ("corbaloc::h:1/C", None)
    for text, words in [
        ("middle: corbaloc::h:1/M\n", "no 'common: REF' line"),
        ("common: corbaloc::h:1/C\ncommon: corbaloc::h:1/C\n", "a second 'common'"),
        ("common: corbaloc::h:1/C\nleft: x\n", "line 2: expected"),
        ("corbaloc::h:1/C\n", "bare reference"),
        ("common: nowhere\n", "'common' line"),
    ]:
        path.write_text(text)
        with pytest.raises(TargetError, match=words) as caught:
            read_target_file(str(path))
        assert caught.value.kind == "bad_file"
    with pytest.raises(TargetError, match="does not exist"):
        read_target_file(str(tmp_path / "missing"))
