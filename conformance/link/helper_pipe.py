"""The pipe between a run and a helper process it starts, and the helper's priority.

A helper (the proxy's judge, the figure worker of report.html) reads and
writes *frames*: a length (4 bytes, little-endian), then a pickle. A helper
runs at the lowest CPU priority there is, so that it takes only the time the
run, the arm and the application leave idle.
"""

from __future__ import annotations

import os
import pickle
import struct
from typing import Any, BinaryIO

FRAME_HEADER = struct.Struct("<I")
PICKLE_PROTOCOL = 5
# Where the system has no SCHED_IDLE, a helper runs at this niceness.
HELPER_NICENESS = 19


def frame(value: Any) -> bytes:
    """One frame: length, then the pickle of ``value``."""
    blob = pickle.dumps(value, protocol=PICKLE_PROTOCOL)
    return FRAME_HEADER.pack(len(blob)) + blob


def read_frames(stream: BinaryIO):
    """The values of the frames on ``stream``, until its end (or a cut frame)."""
    while True:
        header = stream.read(FRAME_HEADER.size)
        if len(header) < FRAME_HEADER.size:
            return
        (size,) = FRAME_HEADER.unpack(header)
        blob = stream.read(size)
        if len(blob) < size:
            return
        yield pickle.loads(blob)


def lowest_priority() -> None:
    """SCHED_IDLE where the system has it: any process that wakes takes the
    processor from this one at once; else the highest niceness."""
    try:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
        return
    except (AttributeError, OSError):
        pass
    try:
        os.nice(HELPER_NICENESS)
    except OSError:
        pass  # the helper runs at its parent's priority
