"""The getters' replies: what each value must be, whatever came before.

The ManipInfo is complete and never changes (COMMON.INFO.1); joint feedback
has axisNum values (and the gripper's) and stands still at rest within the
feedback noise (COMMON.FB.1, COMMON.FB.2); soft limits, home, maximum speeds
and minimum acceleration times have the arm's length and sense
(COMMON.LIMIT.1, MID.HOME.1, MID.SPEED.3, MID.SPEED.4, MID.ACCEL.1,
MID.LIMIT.1); rotations are orthonormal (MID.FRAME.1, MID.FB.1). A getter of a
setting then goes on to the read-back (:mod:`.readback`); joint and Cartesian
feedback at rest feed the pause watch, the gripper and the frame families.
"""

from __future__ import annotations

import math
from typing import Any

from conformance.spec.tolerances import ORTHONORMAL_TOLERANCE
from conformance.verifier.model import SETTER_OF, Model, Obs
from conformance.verifier.values import (
    as_number,
    as_numbers,
    hg4,
    is_zero_matrix,
    limit_problem,
    rotation_problem,
)

RULES: tuple[str, ...] = (
    "COMMON.FB.1",
    "COMMON.FB.2",
    "COMMON.INFO.1",
    "COMMON.LIMIT.1",
    "MID.SPEED.3",
    "MID.SPEED.4",
    "MID.ACCEL.1",
    "MID.LIMIT.1",
    "MID.FRAME.1",
    "MID.HOME.1",
    "MID.FB.1",
)


class GetterRules(Model):
    """Judge the value of each getter that answered OK (but getState and
    getActiveAlarm, which the state-bit and alarm families judge)."""

    def _on_getter(self, obs: Obs, outs: list) -> None:
        op = obs.op
        value = outs[0] if outs else None
        axes = self._axes
        if op == "getManipInfo" and isinstance(value, dict):
            self._judge_info(obs, value)
        elif op == "getFeedbackPosJoint":
            self._judge_feedback(obs, value)
        elif op == "getSoftLimitJoint" and isinstance(value, list):
            bad = [p for p in map(limit_problem, value) if p]
            ok = not bad and (axes is None or len(value) == axes)
            self._check(
                "COMMON.LIMIT.1",
                ok,
                obs,
                "getSoftLimitJoint",
                f"{axes if axes is not None else 'axisNum'} ranges, lower <= upper",
                f"{len(value)} ranges" + (f"; {bad[0]}" if bad else ""),
            )
        elif op == "getHome" and isinstance(value, list) and axes is not None:
            self._check(
                "MID.HOME.1",
                len(value) == axes,
                obs,
                "getHome",
                f"{axes} values",
                f"{len(value)} values",
            )
        elif op == "getMaxSpeedJoint" and isinstance(value, list):
            nums = as_numbers(value) or []
            ok = len(nums) == len(value) and all(
                math.isfinite(v) and v > 0 for v in nums
            )
            self._check(
                "MID.SPEED.3",
                ok and (axes is None or len(value) == axes),
                obs,
                "getMaxSpeedJoint",
                f"{axes if axes is not None else 'axisNum'} positive values",
                f"{value}",
            )
        elif op == "getMaxSpeedCartesian" and isinstance(value, dict):
            parts = [as_number(value.get(k)) for k in ("translation", "rotation")]
            ok = all(p is not None and math.isfinite(p) and p > 0 for p in parts)
            self._check(
                "MID.SPEED.4",
                ok,
                obs,
                "getMaxSpeedCartesian",
                "positive translation and rotation",
                f"{value}",
            )
        elif op in ("getMinAccelTimeJoint", "getMinAccelTimeCartesian"):
            number = as_number(value)
            self._check(
                "MID.ACCEL.1",
                number is not None and math.isfinite(number) and number > 0,
                obs,
                op,
                "a positive time (s)",
                f"{value!r}",
            )
        elif op == "getSoftLimitCartesian" and len(outs) == 3:
            bad = [p for p in map(limit_problem, outs) if p]
            self._check(
                "MID.LIMIT.1",
                not bad,
                obs,
                "getSoftLimitCartesian",
                "x, y, z ranges with lower <= upper",
                "; ".join(bad),
            )
        elif op == "getBaseOffset":
            problem = rotation_problem(value)
            if problem and is_zero_matrix(value):
                self._violate(
                    "MID.FRAME.1",
                    obs,
                    "getBaseOffset",
                    "an orthonormal rotation (identity when never set)",
                    "an all-zero matrix",
                    lenient_ok=True,
                )
                problem = None
            else:
                self._check(
                    "MID.FRAME.1",
                    problem is None,
                    obs,
                    "getBaseOffset",
                    "an orthonormal rotation",
                    problem or "",
                )
        elif op == "getFeedbackPosCartesian" and isinstance(value, dict):
            problem = rotation_problem(value.get("carPos"))
            self._check(
                "MID.FB.1",
                problem is None,
                obs,
                "getFeedbackPosCartesian",
                f"an orthonormal rotation (within {ORTHONORMAL_TOLERANCE:g})",
                problem or "",
            )
            if problem is None:
                self._note_cartesian(obs, hg4(value["carPos"]))
        if op in SETTER_OF:
            self._judge_readback(obs, SETTER_OF[op], outs)

    def _judge_info(self, obs: Obs, value: dict) -> None:
        try:
            now = {
                "manufactur": str(value["manufactur"]),
                "type": str(value["type"]),
                "axisNum": int(value["axisNum"]),
                "cmdCycle": int(value["cmdCycle"]),
                "isGripper": bool(value["isGripper"]),
            }
        except (KeyError, TypeError, ValueError):
            self._violate(
                "COMMON.INFO.1", obs, "getManipInfo", "a ManipInfo", f"{value!r}"
            )
            return
        problems = []
        if now["axisNum"] < 1:
            problems.append(f"axisNum {now['axisNum']}")
        if now["cmdCycle"] < 1:
            problems.append(f"cmdCycle {now['cmdCycle']}")
        if not now["manufactur"].strip() or not now["type"].strip():
            problems.append("empty manufactur or type")
        first = self._first_info or self.manip_info
        if first is not None and now != first:
            problems.append(f"changed from {first}")
        self._check(
            "COMMON.INFO.1",
            not problems,
            obs,
            "getManipInfo",
            "axisNum >= 1, cmdCycle >= 1, strings non-empty, never changing",
            "; ".join(problems),
        )
        if self._first_info is None:
            self._first_info = now
        self._learn_info(now)

    def _judge_feedback(self, obs: Obs, value: Any) -> None:
        info = self.manip_info
        nums = as_numbers(value)
        if nums is None:
            return
        self._note_paused_joints(obs, nums)
        finite = all(math.isfinite(v) for v in nums)
        if info is not None:
            length = info["axisNum"] + (1 if info["isGripper"] else 0)
            self._check(
                "COMMON.FB.1",
                len(nums) == length and finite,
                obs,
                "getFeedbackPosJoint",
                f"{length} finite values (axisNum + gripper)",
                f"{len(nums)} values" + ("" if finite else ", not all finite"),
            )
        rest = self._rest_held(obs)
        if rest is not None and finite:
            self._note_gripper(obs, rest, nums)
        # COMMON.FB.2: at rest since a getState read it, nothing could move it.
        if rest is None:
            return
        if self._rest_reading is None or self._rest_reading[0] is not rest:
            self._rest_reading = (rest, nums)
            return
        first = self._rest_reading[1]
        if len(first) != len(nums):
            return
        drift = max((abs(a - b) for a, b in zip(first, nums, strict=True)), default=0.0)
        if drift <= self.feedback_noise:
            self._pass("COMMON.FB.2")
            return
        if self._toward_last_target(obs, rest, first, nums):
            return
        # A still arm that moves: unless the moving bit hid a motion still
        # running (STATE.MOVING, when other evidence shows that bit broken).
        self._violate(
            "COMMON.FB.2",
            obs,
            "getFeedbackPosJoint at rest",
            f"the same as before within {self.feedback_noise:g}",
            f"moved by {drift:.3g}",
            f"at rest since call #{rest.seq}, no motion command since",
            rests_on=("STATE.MOVING",) if self._last_motion is not None else (),
        )

    def _toward_last_target(
        self, obs: Obs, rest: Obs, first: list[float], nums: list[float]
    ) -> bool:
        """Joints that moved toward the target of the last motion accepted
        (before a getState read the arm at rest, ``lag`` after it) show that
        motion still running: bit 0x02 read 0 while it ran (STATE.MOVING),
        which the rest reading rested on; COMMON.FB.2 is then not judged."""
        motion = self._last_motion
        if motion is None or motion[1] is None:
            return False
        command, target = motion
        n = min(len(target), len(nums))
        before = max(abs(a - b) for a, b in zip(first[:n], target[:n], strict=True))
        now = max(abs(a - b) for a, b in zip(nums[:n], target[:n], strict=True))
        if before - now <= 2.0 * self.feedback_noise:
            return False
        self.not_judged += 1
        if self._moving_bit_shown_for == command.seq:
            return True  # this motion's hidden run is told once
        self._moving_bit_shown_for = command.seq
        self._violate(
            "STATE.MOVING",
            rest,
            "getState while a motion ran",
            "bit 0x02 = 1 while the arm executes a motion",
            "bit 0x02 = 0",
            f"call #{obs.seq} read the joints {before - now:.3g} closer to the "
            f"target of call #{command.seq} {command.op} than after that reading",
        )
        return True
