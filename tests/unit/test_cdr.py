"""TimedJointPos CDR against golden bytes written by hand with struct.

The golden streams follow CDR by the book (CORBA 3, 9.3): sec, nsec and the
sequence length as unsigned longs, four bytes of padding to align the first
double to 8 from the start of the stream, then the doubles; no encapsulation
header, as OpenRTM's corba_cdr ports send it.
"""

from __future__ import annotations

import math
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conformance.openrtm import cdr

SEC, NSEC = 1_700_000_000, 123_456_789
POS = [0.5, -1.25, 3.0]


def golden(order: str, sec: int, nsec: int, pos: list[float]) -> bytes:
    mark = "<" if order == "little" else ">"
    head = struct.pack(f"{mark}III", sec, nsec, len(pos))
    if not pos:
        return head
    return head + bytes(4) + struct.pack(f"{mark}{len(pos)}d", *pos)


GOLDEN_LITTLE = bytes.fromhex(
    "00f15365"  # sec 1700000000
    "15cd5b07"  # nsec 123456789
    "03000000"  # three values
    "00000000"  # padding to 8
    "000000000000e03f"  # 0.5
    "000000000000f4bf"  # -1.25
    "0000000000000840"  # 3.0
)


def test_the_hand_written_stream_is_the_struct_one():
    assert golden("little", SEC, NSEC, POS) == GOLDEN_LITTLE
    big = golden("big", SEC, NSEC, POS)
    assert big[:4] == bytes.fromhex("6553f100") and big[16:24] == bytes.fromhex(
        "3fe0000000000000"
    )


@pytest.mark.parametrize("order", cdr.BYTE_ORDERS)
def test_golden_bytes_decode(order):
    sample = cdr.decode(golden(order, SEC, NSEC, POS), order)
    assert (sample.sec, sample.nsec, list(sample.pos)) == (SEC, NSEC, POS)
    assert sample.t_s == pytest.approx(SEC + NSEC / 1e9)


@pytest.mark.parametrize("order", cdr.BYTE_ORDERS)
def test_encode_gives_the_golden_bytes(order):
    assert cdr.encode(SEC, NSEC, POS, order) == golden(order, SEC, NSEC, POS)


@pytest.mark.parametrize("order", cdr.BYTE_ORDERS)
def test_an_empty_sequence_has_no_padding(order):
    assert cdr.encode(1, 2, [], order) == golden(order, 1, 2, [])
    assert cdr.decode(golden(order, 1, 2, []), order).pos == ()


def test_the_byte_order_matters():
    wrong = cdr.decode(golden("big", 1, 0, []), "little")
    assert wrong.sec == 1 << 24


@pytest.mark.parametrize(
    "octets",
    [
        b"",
        golden("little", 1, 2, [1.0])[:-1],  # truncated
        golden("little", 1, 2, [1.0]) + b"\0",  # trailing octet
        struct.pack("<III", 1, 2, 1_000_000),  # a length the stream does not hold
    ],
    ids=["empty", "truncated", "trailing", "long-length"],
)
def test_malformed_octets_are_a_clear_error(octets):
    with pytest.raises(cdr.CdrError, match="no little-endian TimedJointPos"):
        cdr.decode(octets, "little")


def test_bad_arguments_are_clear_errors():
    with pytest.raises(cdr.CdrError, match="byte order"):
        cdr.encode(1, 2, [], "middle")
    with pytest.raises(cdr.CdrError, match="unsigned long"):
        cdr.encode(-1, 0, [], "little")
    with pytest.raises(cdr.CdrError, match="not little or big"):
        cdr.connector_byte_order("pdp")


def test_connector_byte_order():
    assert cdr.connector_byte_order(None) == "little"
    assert cdr.connector_byte_order("big,little") == "big"
    assert cdr.connector_byte_order(" Little ") == "little"


def test_split_time():
    assert cdr.split_time(12.5) == (12, 500_000_000)
    assert cdr.split_time(3.9999999999) == (3, 999_999_999)
    with pytest.raises(cdr.CdrError):
        cdr.split_time(math.nan)


@settings(max_examples=50, deadline=None)
@given(
    order=st.sampled_from(cdr.BYTE_ORDERS),
    sec=st.integers(0, 2**32 - 1),
    nsec=st.integers(0, 2**32 - 1),
    pos=st.lists(st.floats(allow_nan=False), max_size=9),
)
def test_any_value_matches_struct(order, sec, nsec, pos):
    octets = cdr.encode(sec, nsec, pos, order)
    assert octets == golden(order, sec, nsec, pos)
    sample = cdr.decode(octets, order)
    assert (sample.sec, sample.nsec, list(sample.pos)) == (sec, nsec, pos)
