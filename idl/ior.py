"""Where a stringified ``IOR:`` leads: the host and port of its IIOP profile.

Shared by the suite (the proxy, the fleet's arm identities) and the reference
arm (the address it prints), which both need it without a running ORB.
"""

from __future__ import annotations

import struct

TAG_INTERNET_IOP = 0  # the profile tag of IIOP (CORBA 3, 13.6.2)


class _Cdr:
    """Just enough CDR decoding to read an IOR's IIOP profile."""

    def __init__(self, data: bytes) -> None:
        self.data = data
        self.pos = 1  # offset 0 holds the byte-order flag
        self.order = "<" if data[0] & 1 else ">"

    def _align(self, n: int) -> None:
        self.pos += (-self.pos) % n

    def ulong(self) -> int:
        self._align(4)
        (value,) = struct.unpack_from(self.order + "I", self.data, self.pos)
        self.pos += 4
        return value

    def ushort(self) -> int:
        self._align(2)
        (value,) = struct.unpack_from(self.order + "H", self.data, self.pos)
        self.pos += 2
        return value

    def octets(self, n: int) -> bytes:
        if self.pos + n > len(self.data):
            raise ValueError("truncated")
        value = self.data[self.pos : self.pos + n]
        self.pos += n
        return value

    def string(self) -> str:
        return self.octets(self.ulong()).rstrip(b"\0").decode("latin-1")


def iiop_address(ior: str) -> tuple[str, int] | None:
    """(host, port) of the first IIOP profile of ``ior``; None when it has no
    such profile or is not a well-formed stringified IOR."""
    text = ior.strip()
    if text[:4].upper() != "IOR:":
        return None
    try:
        outer = _Cdr(bytes.fromhex(text[4:]))
        outer.string()  # the repository id
        for _ in range(outer.ulong()):
            tag = outer.ulong()
            body = outer.octets(outer.ulong())
            if tag != TAG_INTERNET_IOP:
                continue
            inner = _Cdr(body)
            inner.octets(2)  # the IIOP version
            host = inner.string()
            return host, inner.ushort()
    except (ValueError, struct.error, IndexError):
        return None
    return None
