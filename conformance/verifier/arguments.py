"""Arguments: which arguments the spec makes invalid, and VALUE_ERR for them.

An argument is invalid by the spec when it has the wrong length for the
arm's axes, is NaN or infinite, a speed or time that is not positive, a ratio
above 100 %, a range with lower > upper, a home outside the soft limits, an
acceleration time below the minimum set, or a rotation that is not
orthonormal. Such a call is a client finding (CLIENT.INVALID_ARGUMENT); the
rule its reply is judged by is the motion's or the setter's, which hand it to
:meth:`ArgumentRules._judge_invalid`. So this family declares no rule of its
own.
"""

from __future__ import annotations

import math

from conformance.spec.tolerances import READBACK_RELATIVE
from conformance.spec.vocabulary import (
    JOINT_MOTION_OPERATIONS,
    OK,
    RATIO_MAX_PERCENT,
    VALUE_ERR,
)
from conformance.verifier.model import Model, Obs
from conformance.verifier.values import (
    as_number,
    as_numbers,
    limit_problem,
    rotation_problem,
)

RULES: tuple[str, ...] = ()


class ArgumentRules(Model):
    """Find invalid arguments; judge the reply to one."""

    def _argument_problem(self, op: str, args: list) -> str:
        """Why the arguments are invalid by the spec ("" when valid or unknown)."""
        axes = self._axes
        first = args[0] if args else None
        if op in (*JOINT_MOTION_OPERATIONS, "setHome", "setMaxSpeedJoint"):
            nums = as_numbers(first)
            if nums is None:
                return ""
            if axes is not None and len(nums) != axes:
                return f"{len(nums)} values for {axes} axes"
            if not all(math.isfinite(v) for v in nums):
                return "a value is NaN or infinite"
            if op == "setMaxSpeedJoint" and any(v <= 0 for v in nums):
                return "a speed <= 0"
            if op == "setHome":
                limits = self._settings["setSoftLimitJoint"].known
                if isinstance(limits, list) and len(limits) == len(nums):
                    for i, (v, lim) in enumerate(zip(nums, limits, strict=True)):
                        if not isinstance(lim, dict):
                            continue
                        lo, hi = (
                            as_number(lim.get("lower")),
                            as_number(lim.get("upper")),
                        )
                        if lo is not None and hi is not None and not lo <= v <= hi:
                            return (
                                f"J{i + 1} = {v:g} outside the soft limit "
                                f"[{lo:g}, {hi:g}]"
                            )
            return ""
        if op == "setSoftLimitJoint" and isinstance(first, list):
            if axes is not None and len(first) != axes:
                return f"{len(first)} ranges for {axes} axes"
            bad = [p for p in map(limit_problem, first) if p]
            return bad[0] if bad else ""
        if op == "setSoftLimitCartesian":
            bad = [p for p in map(limit_problem, args) if p]
            return bad[0] if bad else ""
        if op in ("setSpeedJoint", "setSpeedCartesian", "moveGripper"):
            if isinstance(first, int) and first > RATIO_MAX_PERCENT:
                return f"ratio {first} > {RATIO_MAX_PERCENT}"
            return ""
        if op == "setMaxSpeedCartesian" and isinstance(first, dict):
            for key in ("translation", "rotation"):
                v = as_number(first.get(key))
                if v is not None and not (math.isfinite(v) and v > 0):
                    return f"{key} {first.get(key)} is not positive"
            return ""
        if op in (
            "setMinAccelTimeJoint",
            "setMinAccelTimeCartesian",
            "setAccelTimeJoint",
            "setAccelTimeCartesian",
        ):
            v = as_number(first)
            if v is None:
                return ""
            if not (math.isfinite(v) and v > 0):
                return f"time {first} is not positive"
            if op.startswith("setAccelTime"):
                minimum = self._settings[op.replace("Accel", "MinAccel")].known
                low = as_number(minimum)
                if low is not None and v < low * (1 - READBACK_RELATIVE):
                    return f"{v:g} s below the minimum acceleration time {low:g} s"
            return ""
        if op == "setBaseOffset":
            problem = rotation_problem(first)
            return f"the rotation is not orthonormal ({problem})" if problem else ""
        return ""

    def _judge_invalid(self, rule: str, obs: Obs, code: int, problem: str) -> None:
        if code == VALUE_ERR:
            self._pass(rule)
        elif code == OK:
            self._violate(
                rule,
                obs,
                f"{obs.op} with an invalid argument",
                "VALUE_ERR",
                "OK",
                problem,
            )
        else:
            self.not_judged += 1  # another reason to refuse may apply
