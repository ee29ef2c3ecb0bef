"""The instrumented client: every call the suite makes to an arm goes through it.

A call is made in four steps, always the same:

1. prepare: numpy values become plain lists and floats, and each argument is
   checked against the operation's IDL type before anything is sent (an
   argument omniORB would refuse to marshal is the case's mistake, never the
   arm's, so it raises :class:`ClientUsageError` rather than being recorded as
   a BAD_PARAM from the arm);
2. invoke, under the deadline set on the object reference;
3. classify what came back into a :class:`ReplyClass` (a code, or the kind of
   exception; a call that outlives its deadline is TIMEOUT);
4. record the call on the run's :class:`Recorder`.

The arm's behaviour never raises out of :meth:`ArmClient.call`: a CORBA
exception, a timeout or a malformed reply is a :class:`Reply` like any other.

The motion envelope (the profile's safety bounds) belongs between steps 1
and 2, so that no case can send a motion outside it.

An operation that hangs is met once (issue 16, item 3): once it has outlived
its deadline :data:`CALLS_PAST_DEADLINE` times, it is not called again in the
run. Each later call of it returns at once a TIMEOUT reply whose exception
says so (``not called: getHome never answered (3.0 s) earlier in the run``),
recorded like any call, so that a hanging getter costs the run seconds, not a
deadline per case.
"""

from __future__ import annotations

import copy
import functools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import jara_idl
import omniORB
from omniORB import CORBA, tcInternal

from conformance.link.orb import client_orb
from conformance.link.records import CallRecord, Recorder, safe_text, to_jsonable
from conformance.spec.vocabulary import (
    COMMON_OPERATIONS,
    MIDDLE_OPERATIONS,
    ReplyClass,
    classify_code,
)

# The base deadline of one call (s) before --timeout-scale: generous for a
# getter or a motion command that only queues, short enough that an arm that
# never answers costs a run seconds, not minutes.
BASE_CALL_DEADLINE_S = 3.0
# However small the scale, a call gets at least this long (s).
MIN_CALL_DEADLINE_S = 1.0
# How many calls of one operation may outlive their deadline before it is no
# longer called in the run: the first, and once more (a loaded host may delay
# one reply; an operation that hangs twice hangs).
CALLS_PAST_DEADLINE = 2
# The exception text of a call not made because its operation hung before.
NOT_CALLED_PREFIX = "not called: "

_OPERATIONS = {"common": COMMON_OPERATIONS, "middle": MIDDLE_OPERATIONS}
_OPERATION_SETS = {name: frozenset(ops) for name, ops in _OPERATIONS.items()}

# CORBA system exceptions the spec names, by their IDL name.
_EXCEPTION_CLASSES = {
    "NO_IMPLEMENT": ReplyClass.NO_IMPLEMENT,
    "BAD_PARAM": ReplyClass.BAD_PARAM,
    "MARSHAL": ReplyClass.MARSHAL,
    "UNKNOWN": ReplyClass.UNKNOWN,
    "TRANSIENT": ReplyClass.TRANSIENT,
    "COMM_FAILURE": ReplyClass.COMM_FAILURE,
    "OBJECT_NOT_EXIST": ReplyClass.OBJECT_NOT_EXIST,
    "TIMEOUT": ReplyClass.TIMEOUT,
}


def deadline_s(timeout_scale: float) -> float:
    """The deadline of one call (s) for a ``--timeout-scale``."""
    if not (isinstance(timeout_scale, (int, float)) and math.isfinite(timeout_scale)):
        raise ValueError(f"the timeout scale must be a number, not {timeout_scale!r}")
    if timeout_scale <= 0:
        raise ValueError(f"the timeout scale must be positive, not {timeout_scale}")
    return max(MIN_CALL_DEADLINE_S, BASE_CALL_DEADLINE_S * timeout_scale)


class ClientUsageError(TypeError):
    """A case asked for something no arm could be sent (a bug of the case)."""


class NoValueError(LookupError):
    """``Reply.value`` was read where the reply has no single out-parameter."""


@dataclass(slots=True)
class Reply:
    """What one call gave back.

    ``code`` is the RETURN_ID's id (None when the call raised or the reply
    was malformed); ``outs`` the out-parameters as omniORB gave them (CORBA
    structs and lists), empty when there was no proper reply.
    """

    code: int | None
    comment: str
    outs: tuple
    reply_class: ReplyClass
    exception: str | None
    record: CallRecord

    @property
    def ok(self) -> bool:
        return self.code == 0

    @property
    def is_exception(self) -> bool:
        return self.exception is not None

    @property
    def value(self) -> Any:
        """The one out-parameter of the reply."""
        if len(self.outs) != 1:
            why = self.exception or f"it has {len(self.outs)} out-parameters"
            raise NoValueError(f"{self.record.op} gave no single value: {why}")
        return self.outs[0]

    def __str__(self) -> str:
        if self.exception:
            return f"{self.record.op}: {self.exception}"
        return f"{self.record.op}: {self.code} ({self.reply_class}) {self.comment!r}"


def describe_exception(exc: BaseException) -> str:
    """A short, stable description: ``CORBA.TIMEOUT(TIMEOUT_CallTimedOutOnClient,
    COMPLETED_MAYBE)``, or the Python exception's type and message."""
    if isinstance(exc, CORBA.SystemException):
        minor = omniORB.minorCodeToString(exc) or f"0x{exc.minor:x}"
        completed = getattr(exc.completed, "_n", str(exc.completed))
        return f"CORBA.{_corba_name(exc)}({minor}, {completed})"
    if isinstance(exc, CORBA.UserException):
        return f"user exception {getattr(exc, '_NP_RepositoryId', type(exc).__name__)}"
    return safe_text(f"{type(exc).__name__}: {exc}")


def _corba_name(exc: CORBA.SystemException) -> str:
    # "IDL:omg.org/CORBA/TRANSIENT:1.0" -> "TRANSIENT"
    repo_id = getattr(exc, "_NP_RepositoryId", "") or type(exc).__name__
    return repo_id.rsplit("/", 1)[-1].split(":", 1)[0]


def classify_exception(exc: BaseException) -> ReplyClass:
    if isinstance(exc, CORBA.SystemException):
        name = _corba_name(exc)
        # omniORB 4.3 raises TIMEOUT; older releases TRANSIENT_CallTimedout.
        if name == "TRANSIENT" and exc.minor == omniORB.TRANSIENT_CallTimedout:
            return ReplyClass.TIMEOUT
        return _EXCEPTION_CLASSES.get(name, ReplyClass.OTHER_EXCEPTION)
    return ReplyClass.OTHER_EXCEPTION


def _plain(value: Any) -> Any:
    """numpy values (and containers or structs holding them) as plain Python."""
    if isinstance(value, (bool, int, float, str, bytes)) or value is None:
        return value
    if type(value).__module__.startswith("numpy"):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    fields = getattr(value, "__dict__", None)
    if isinstance(fields, dict) and hasattr(value, "_NP_RepositoryId"):
        plain = copy.copy(value)  # a CORBA struct: convert its fields
        for key, field_value in fields.items():
            setattr(plain, key, _plain(field_value))
        return plain
    return value


@functools.cache
def _signature(interface: str, op: str) -> tuple[tuple[CORBA.TypeCode, ...], int]:
    """The TypeCodes of ``op``'s in-arguments and its number of out-parameters."""
    jara_arm, _ = jara_idl.load()
    cls = getattr(jara_arm, f"ManipulatorCommonInterface_{interface.capitalize()}")
    ins, outs, _raises = getattr(cls, f"_d_{op}")
    return tuple(tcInternal.createTypeCode(d) for d in ins), len(outs) - 1


# What the ORB gave back, read: (code, comment, outs, reply class, exception).
_Outcome = tuple[int | None, str | None, tuple, ReplyClass, str | None]


_monotonic = time.monotonic
_OK = ReplyClass.OK
_wall_clock = time.time


def _read(n_outs: int, result: Any) -> _Outcome:
    """Split omniORB's result into the RETURN_ID and the out-parameters."""
    if n_outs:
        if type(result) is tuple and len(result) == n_outs + 1:
            ret, outs = result[0], result[1:]
        else:
            ret, outs = None, ()
    else:
        ret, outs = result, ()
    code = getattr(ret, "id", None)
    comment = getattr(ret, "comment", None)
    if type(code) is not int or not isinstance(comment, str):
        message = safe_text(f"the reply is not a RETURN_ID: {result!r}"[:500])
        return None, None, (), ReplyClass.INVALID, message
    return code, comment, outs, classify_code(code), None


class ArmClient:
    """One interface (Common or Middle) of the arm under test, instrumented.

    ``client.call("getState")`` or, the same, ``client.getState()``.
    """

    def __init__(
        self, obj: Any, interface: str, recorder: Recorder, deadline_s: float
    ) -> None:
        if interface not in _OPERATIONS:
            raise ValueError(
                f"interface must be 'common' or 'middle', not {interface!r}"
            )
        client_orb()  # argument checks marshal locally: the ORB must exist
        self.obj = obj
        self.interface = interface
        self._operations = _OPERATION_SETS[interface]
        # op -> (in-argument TypeCodes, number of out-parameters), as used.
        self._signatures: dict[str, tuple[tuple[CORBA.TypeCode, ...], int]] = {}
        # The operations without in-arguments already called once: their bound
        # method and number of out-parameters (the short path of call()).
        self._getters: dict[str, tuple[Callable[..., Any], int]] = {}
        # op -> how many of its calls outlived their deadline so far.
        self._timeouts: dict[str, int] = {}
        # op -> the exception text of its calls from now on: those it has
        # hung in (CALLS_PAST_DEADLINE), which are no longer made.
        self._hung: dict[str, str] = {}
        self.recorder = recorder
        self._deadline_s = 0.0
        self.deadline_s = deadline_s
        # The motion envelope (conformance/link/envelope.py), shared by the Common
        # and Middle clients of a run; None sends everything.
        self.guard: Any = None

    @property
    def deadline_s(self) -> float:
        return self._deadline_s

    @deadline_s.setter
    def deadline_s(self, seconds: float) -> None:
        if not (math.isfinite(seconds) and seconds > 0):
            raise ValueError(f"a call deadline must be positive, not {seconds!r}")
        self._deadline_s = float(seconds)
        if isinstance(self.obj, CORBA.Object):  # a stand-in object has no ORB side
            omniORB.setClientCallTimeout(self.obj, max(1, round(seconds * 1000)))

    @property
    def operations(self) -> tuple[str, ...]:
        return _OPERATIONS[self.interface]

    def hung(self, op: str) -> str | None:
        """Why ``op`` is no longer called (it hung before), or None."""
        return self._hung.get(op)

    def __getattr__(self, op: str) -> Callable[..., Reply]:
        if op.startswith("_") or op not in _OPERATIONS.get(
            self.__dict__.get("interface", ""), ()
        ):
            raise AttributeError(op)
        return functools.partial(self.call, op)

    def call(self, op: str, *args: Any) -> Reply:
        """Call ``op`` on the arm and return what happened; never raises for
        anything the arm does (see the module docstring).

        Only what a call needs is on its path: the arguments checked, the
        envelope, the deadline, the reply classified and a record of plain
        values; whatever a subscriber makes of the record (JSON text, the
        trace) is made off it, by the subscriber's own thread. The path of
        the commonest call (a getter once seen, answered with OK) touches as
        little as it can: on a core shared with the arm, every line it runs
        runs with caches the arm's process has just emptied (issue 18).
        """
        guard = self.guard
        if guard is not None and guard.halted is not None and guard.interrupting:
            # Ctrl-C or SIGTERM: the case ends here, at a call, never inside
            # one (an ORB up-call would swallow the interruption).
            raise KeyboardInterrupt(guard.interrupting)
        known = None if args else self._getters.get(op)
        if known is None:
            args = self._prepare(op, args)
            method, n_outs = self._method(op)
        else:
            method, n_outs = known
        if self._hung and op in self._hung:
            return self._not_called(op, args, self._hung[op])
        # The envelope: raises EnvelopeRefusal (nothing sent) for a command
        # that would leave it.
        ticket = guard.before(op, args) if guard is not None else None
        recorder = self.recorder
        seq = next(recorder.seq)
        wall_start = _wall_clock()
        t_start = _monotonic()
        try:
            result = method(*args)
        except Exception as exc:  # noqa: BLE001 - every failure is a reply
            t_end = _monotonic()
            code, comment, outs = None, None, ()
            reply_class = classify_exception(exc)
            exception: str | None = describe_exception(exc)
            if reply_class is ReplyClass.TIMEOUT:
                self._past_deadline(op, t_end - t_start)
        else:
            t_end = _monotonic()
            # The commonest reply, read in line: (RETURN_ID OK, outs...).
            if not n_outs:
                ret, outs = result, ()
            elif type(result) is tuple and len(result) == n_outs + 1:
                ret, outs = result[0], result[1:]
            else:
                ret = None  # malformed: _read says how
            code = getattr(ret, "id", None)
            comment = getattr(ret, "comment", None)
            if code == 0 and type(code) is int and type(comment) is str:
                reply_class, exception = _OK, None
            else:
                code, comment, outs, reply_class, exception = _read(n_outs, result)
        record = CallRecord(
            seq,
            self.interface,
            op,
            to_jsonable(args) if args else [],
            code,
            comment if comment is None or comment.isascii() else safe_text(comment),
            [outs[0]] if len(outs) == 1 and type(outs[0]) is int else to_jsonable(outs),
            reply_class,
            exception,
            t_start,
            t_end,
            wall_start,
            recorder.case_id,
        )
        recorder.emit(record)
        if guard is not None:
            guard.after(ticket, op, record, outs)
        return Reply(code, comment or "", outs, reply_class, exception, record)

    def _past_deadline(self, op: str, waited_s: float) -> None:
        """Count a call of ``op`` that outlived its deadline; the last one
        allowed makes ``op`` one that is no longer called."""
        count = self._timeouts[op] = self._timeouts.get(op, 0) + 1
        if count >= CALLS_PAST_DEADLINE:
            self._hung[op] = (
                f"{NOT_CALLED_PREFIX}{op} never answered ({waited_s:.1f} s) "
                "earlier in the run"
            )

    def _not_called(self, op: str, args: list, why: str) -> Reply:
        """The reply of a call of a hung operation, which is not sent: a
        TIMEOUT that says why, recorded like a call (nothing reaches the arm,
        so the envelope is not consulted)."""
        recorder = self.recorder
        now = time.monotonic()
        record = CallRecord(
            recorder.next_seq(),
            self.interface,
            op,
            to_jsonable(args) if args else [],
            None,
            None,
            [],
            ReplyClass.TIMEOUT,
            why,
            now,
            now,
            time.time(),
            recorder.case_id,
        )
        recorder.emit(record)
        return Reply(None, "", (), ReplyClass.TIMEOUT, why, record)

    def _method(self, op: str) -> tuple[Callable[..., Any], int]:
        """The object's bound method for ``op`` and its number of out-parameters
        (after :meth:`_prepare` checked the call); a call without arguments is
        remembered, so that it skips the checks next time."""
        method = getattr(self.obj, op)
        n_outs = self._signatures[op][1]
        if not self._signatures[op][0]:
            self._getters[op] = (method, n_outs)
        return method, n_outs

    def _prepare(self, op: str, args: tuple) -> list:
        if op not in self._operations:
            raise ClientUsageError(
                f"{op!r} is not an operation of the {self.interface.capitalize()} "
                f"interface"
            )
        signature = self._signatures.get(op)
        if signature is None:
            signature = self._signatures[op] = _signature(self.interface, op)
        types = signature[0]
        if len(args) != len(types):
            raise ClientUsageError(
                f"{op} takes {len(types)} argument(s), {len(args)} given"
            )
        if not args:
            return []
        plain = [_plain(a) for a in args]
        for i, (tc, value) in enumerate(zip(types, plain, strict=True)):
            try:
                omniORB.cdrMarshal(tc, value)
            except CORBA.BAD_PARAM as exc:
                info = getattr(exc, "_info", None) or describe_exception(exc)
                detail = info if isinstance(info, str) else "; ".join(map(str, info))
                raise ClientUsageError(
                    f"{op}: argument {i + 1} cannot be sent as "
                    f"{tc.name() or tc.id()}: {detail}"
                ) from None
        return plain
