"""MID.FRAME.1: Cartesian feedback at rest across a base-offset change.

"After an OK set, Cartesian feedback of an arm at rest changes by exactly
that transform": with T_robot = offset⁻¹ · T_arm, a reading C1 under the
offset O and a reading C2 under N of an arm that did not move satisfy
C2 = N⁻¹ · O · C1 (as the suite's test_base_offset_changes_feedback_
exactly). Judged when C1 and C2 are read at rest under one getState's rest
(no call that could move the arm since, bit lag included), the OK
setBaseOffset between them is the only frame operation (setBaseOffset,
setControlPointOffset) called since C1, none in flight, and O is known (what
the arm last read back or accepted; an all-zero read is "no offset", as the
suite reads it).

(The offset's own rotation, read back or set, the getter, read-back and
setter families judge.)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from conformance.spec.tolerances import frame_tolerance_m
from conformance.spec.vocabulary import FRAME_OPERATIONS, OK
from conformance.verifier.model import Model, Obs
from conformance.verifier.values import hg4, hg_text, is_zero_matrix, rotation_problem

RULES: tuple[str, ...] = ("MID.FRAME.1",)


@dataclass(frozen=True)
class FrameAnchor:
    """A Cartesian feedback reading taken at rest (MID.FRAME.1)."""

    read: Obs
    rest: Obs
    pose: np.ndarray  # 4x4
    frame_calls: int  # frame operations seen so far


@dataclass(frozen=True)
class FrameChange:
    """An OK setBaseOffset after an anchor, with nothing else in between."""

    anchor: FrameAnchor
    set_call: Obs
    old: np.ndarray  # 4x4, the offset in effect at the anchor
    new: np.ndarray  # 4x4, the offset set
    frame_calls: int  # frame operations once it is counted


class FrameRules(Model):
    """Judge what a setBaseOffset did to Cartesian feedback at rest."""

    def _note_cartesian(self, obs: Obs, pose: np.ndarray) -> None:
        """A Cartesian feedback reading with an orthonormal rotation."""
        rest = self._rest_held(obs)
        if rest is None or any(op in FRAME_OPERATIONS for op in self._in_flight):
            self._frame_anchor = self._frame_change = None
            return
        change = self._frame_change
        self._frame_change = None
        if (
            change is not None
            and change.frame_calls == self._frame_calls
            and change.anchor.rest is rest
            and change.set_call.t_end <= obs.t_start
        ):
            self._judge_frame(change, obs, pose)
        self._frame_anchor = FrameAnchor(obs, rest, pose, self._frame_calls)

    def _note_base_offset_set(
        self, obs: Obs, code: int, new: Any, invalid: str
    ) -> None:
        """A setBaseOffset (before it counts, and before its value is taken
        as the one held): with an anchor just before it, what it predicts."""
        self._frame_change = None
        anchor = self._frame_anchor
        setting = self._settings["setBaseOffset"]
        old = setting.known
        if (
            code != OK
            or invalid
            or setting.overlapped
            or anchor is None
            or anchor.frame_calls != self._frame_calls
            or anchor.read.t_end > obs.t_start
            or any(op in FRAME_OPERATIONS for op in self._in_flight)
            or self._caused_since(("setBaseOffset",), obs.t_start)
            or old is None
            or rotation_problem(new) is not None
        ):
            return
        if is_zero_matrix(old) and not setting.from_set:
            old4 = np.eye(4)  # read as the lenient "no offset"
        elif rotation_problem(old) is None:
            old4 = hg4(old)
        else:
            return
        self._frame_change = FrameChange(
            anchor, obs, old4, hg4(new), self._frame_calls + 1
        )

    def _judge_frame(self, change: FrameChange, obs: Obs, pose: np.ndarray) -> None:
        anchor = change.anchor
        predicted = np.linalg.inv(change.new) @ change.old @ anchor.pose
        gap = float(np.max(np.abs(pose[:3, :] - predicted[:3, :])))
        axes = (self.manip_info or {}).get("axisNum")
        if not isinstance(axes, int) or axes < 1:
            if self.feedback_noise > 0:
                # How far the noise moves the tool depends on the axes: with
                # no ManipInfo seen, the change cannot be bounded.
                self.not_judged += 1
                return
            axes = 1
        tolerance = frame_tolerance_m(self.feedback_noise, axes)
        self._check(
            "MID.FRAME.1",
            gap <= tolerance,
            obs,
            "getFeedbackPosCartesian at rest after setBaseOffset",
            f"offset⁻¹ · T_arm = new⁻¹ · old · before = {hg_text(predicted)} "
            f"within {tolerance:g}",
            f"{hg_text(pose)} (off by {gap:.3g})",
            f"call #{anchor.read.seq} read {hg_text(anchor.pose)} under the offset "
            f"{hg_text(change.old)}; call #{change.set_call.seq} setBaseOffset"
            f"({hg_text(change.new)}) answered OK; at rest since call "
            f"#{anchor.rest.seq}, no motion, servo or other frame call in between",
        )
