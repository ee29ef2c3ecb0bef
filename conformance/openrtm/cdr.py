"""``JARA_ARM::TimedJointPos`` as the octets of an OpenRTM ``corba_cdr`` port.

OpenRTM's data ports carry a value as its plain CDR stream in the byte order
the connector names (``dataport.serializer.cdr.endian``), with no
encapsulation header: omniORB's ``cdrMarshal(tc, value, little_endian)`` and
``cdrUnmarshal(tc, octets, little_endian)`` with the endian flag given.

The stream of a ``TimedJointPos`` is ``tm.sec`` (ulong), ``tm.nsec`` (ulong),
the sequence length (ulong), then, aligned to 8 from the stream's start, one
double per axis. omniORB leaves the four alignment bytes before the first
double as it found them in memory; CDR gives padding no value, so
:func:`encode` zeroes them and the same value always gives the same bytes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from conformance.link.orb import client_orb

BYTE_ORDERS = ("little", "big")
DEFAULT_BYTE_ORDER = "little"  # what OpenRTM's connectors default to
TIMED_JOINT_POS_REPO_ID = "IDL:JARA_ARM/TimedJointPos:1.0"
NS_PER_S = 1_000_000_000
ULONG_MAX = 2**32 - 1
# Where the padding before the first double lies: after sec, nsec and length.
_PADDING = slice(12, 16)


class CdrError(ValueError):
    """Octets that are no ``TimedJointPos``, or a value that cannot be sent."""


@dataclass(frozen=True)
class JointSample:
    """One decoded ``TimedJointPos``: the component's time and positions."""

    sec: int
    nsec: int
    pos: tuple[float, ...]

    @property
    def t_s(self) -> float:
        """The timestamp in seconds."""
        return self.sec + self.nsec / NS_PER_S

    @property
    def time_valid(self) -> bool:
        """``nsec`` below one second, as RTC::Time requires."""
        return 0 <= self.nsec < NS_PER_S

    @property
    def finite(self) -> bool:
        return all(math.isfinite(v) for v in self.pos)


def _stubs() -> tuple[Any, Any]:
    import jara_idl
    from rtctree.rtc import RTC

    client_orb()  # omniORB marshals only once an ORB exists
    jara, _ = jara_idl.load()
    return jara, RTC


def _little(byte_order: str) -> bool:
    if byte_order not in BYTE_ORDERS:
        raise CdrError(
            f"byte order {byte_order!r} is not one of {', '.join(BYTE_ORDERS)}"
        )
    return byte_order == "little"


def connector_byte_order(value: str | None) -> str:
    """The byte order a connector's ``dataport.serializer.cdr.endian`` names:
    its first choice (``little,big`` means little), little when unset."""
    first = (value or "").split(",")[0].strip().lower()
    if not first:
        return DEFAULT_BYTE_ORDER
    if first not in BYTE_ORDERS:
        raise CdrError(f"dataport.serializer.cdr.endian {value!r}: not little or big")
    return first


def split_time(t_s: float) -> tuple[int, int]:
    """Seconds as RTC::Time's (sec, nsec)."""
    if not (math.isfinite(t_s) and t_s >= 0):
        raise CdrError(f"time {t_s!r} s cannot be an RTC::Time")
    sec = int(t_s)
    nsec = min(round((t_s - sec) * NS_PER_S), NS_PER_S - 1)
    if sec > ULONG_MAX:
        raise CdrError(f"time {t_s!r} s is past RTC::Time's range")
    return sec, nsec


def encode(sec: int, nsec: int, pos: list[float], byte_order: str) -> bytes:
    """The octets of ``TimedJointPos{tm={sec, nsec}, pos}`` in ``byte_order``."""
    import omniORB
    from omniORB import CORBA

    jara, rtc = _stubs()
    little = _little(byte_order)
    if not (0 <= sec <= ULONG_MAX and 0 <= nsec <= ULONG_MAX):
        raise CdrError(f"RTC::Time ({sec}, {nsec}) is outside unsigned long")
    value = jara.TimedJointPos(rtc.Time(int(sec), int(nsec)), [float(v) for v in pos])
    try:
        octets = bytearray(omniORB.cdrMarshal(jara._tc_TimedJointPos, value, little))
    except CORBA.BAD_PARAM as exc:
        raise CdrError(f"not a TimedJointPos: {exc}") from None
    if pos:
        octets[_PADDING] = bytes(4)
    return bytes(octets)


def decode(octets: bytes, byte_order: str) -> JointSample:
    """The ``TimedJointPos`` in ``octets`` (all of them) in ``byte_order``."""
    import omniORB
    from omniORB import CORBA

    jara, _ = _stubs()
    little = _little(byte_order)
    try:
        value = omniORB.cdrUnmarshal(jara._tc_TimedJointPos, bytes(octets), little)
    except CORBA.MARSHAL as exc:
        raise CdrError(
            f"{len(octets)} octets are no {byte_order}-endian TimedJointPos "
            f"(CORBA.MARSHAL, minor {exc.minor:#x})"
        ) from None
    return JointSample(
        int(value.tm.sec), int(value.tm.nsec), tuple(float(v) for v in value.pos)
    )
