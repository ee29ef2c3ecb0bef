"""Joint steps kept inside the arm's Cartesian soft-limit box, where the
suite has the arm's URDF (``--urdf``).

MID.MOVE.6 has an arm stop with alarm 0x5 where the control point would
leave the Cartesian soft-limit box during any motion, joint PTP included.
The suite's joint steps are sized from the joint soft limits alone, so on an
arm whose box is narrow for its joint ranges a step meets the box: the arm
answers conformantly, and every case whose evidence is that step is blocked
(drawn arm 32, finding F5: a SCARA's prismatic J3 stepped 0.15 m down, below
its box's z floor of 0.1 m).

With the arm's forward kinematics the step's path can be predicted:
``getFeedbackPosCartesian`` = inv(base offset) · FK(q) · control-point
offset (spec 3.2, 3.4). The base offset is read at the start; the
control-point offset has no getter, so it is measured once, from the
Cartesian and joint feedback read together at the start:
``cp = (inv(base) · FK(q0))⁻¹ · pose0``. A synchronised PTP joint path is a
straight line in joint space (MID.PTP.J.1), sampled at
:data:`BOX_FIT_PATH_SAMPLES` points. A step whose path leaves the box (less
:data:`BOX_FIT_MARGIN_M`) has the axis whose shortening helps most halved,
until it fits; one that cannot be made to fit is left as it was (the arm's
answer to it is then conformant, and the cases say what blocked them).

Without ``--urdf``, or where the start's Cartesian feedback or the box cannot
be read, steps are left as they are.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from conformance.spec.tolerances import (
    BOX_FIT_MARGIN_M,
    BOX_FIT_PATH_SAMPLES,
    BOX_FIT_ROUNDS,
)

Fk = Callable[[Sequence[float]], np.ndarray]  # arm joints -> 3x4 flange pose


def _homogeneous(pose) -> np.ndarray:
    out = np.eye(4)
    out[:3, :] = np.asarray(pose, dtype=float)
    return out


class BoxFit:
    """Predicts where a joint step's PTP path takes the control point, and
    shortens steps that would leave the Cartesian soft-limit box."""

    def __init__(
        self,
        fk: Fk,
        base_offset,
        start_joints: Sequence[float],
        start_pose,
        box: Sequence[tuple[float, float]],
    ) -> None:
        self._fk = fk
        self._base_inv = np.linalg.inv(_homogeneous(base_offset))
        flange0 = self._base_inv @ _homogeneous(fk(list(start_joints)))
        self._cp = np.linalg.inv(flange0) @ _homogeneous(start_pose)
        self._lo = np.asarray([lo for lo, _ in box], dtype=float) + BOX_FIT_MARGIN_M
        self._hi = np.asarray([hi for _, hi in box], dtype=float) - BOX_FIT_MARGIN_M

    def position(self, q: Sequence[float]) -> np.ndarray:
        """The control point's position (robot frame, m) at arm joints ``q``."""
        pose = self._base_inv @ _homogeneous(self._fk(list(q))) @ self._cp
        return pose[:3, 3]

    def _beyond_m(self, q: Sequence[float]) -> float:
        p = self.position(q)
        return float(np.max(np.maximum(np.maximum(self._lo - p, p - self._hi), 0.0)))

    def excursion_m(self, start: Sequence[float], target: Sequence[float]) -> float:
        """How far the PTP path from ``start`` to ``target`` goes beyond the
        box (less the margin) past where the start already is (m); 0 inside."""
        a = np.asarray(start, dtype=float)
        b = np.asarray(target, dtype=float)
        worst = max(
            self._beyond_m((a + s * (b - a)).tolist())
            for s in np.linspace(0.0, 1.0, BOX_FIT_PATH_SAMPLES)[1:]
        )
        return max(0.0, worst - self._beyond_m(start))

    def fit(self, start: Sequence[float], target: Sequence[float]) -> list[float]:
        """``target``, or the nearest shortening of it whose path keeps inside
        the box: each round halves the one axis's step that helps most."""
        start = [float(v) for v in start]
        best = [float(v) for v in target]
        over = self.excursion_m(start, best)
        for _ in range(BOX_FIT_ROUNDS):
            if over <= 0.0:
                return best
            tries = []
            for i, (s, t) in enumerate(zip(start, best, strict=True)):
                if t == s:
                    continue
                shorter = list(best)
                shorter[i] = s + (t - s) / 2.0
                tries.append((self.excursion_m(start, shorter), i, shorter))
            if not tries:
                break
            over, _i, best = min(tries, key=lambda t: (t[0], t[1]))
        return best if over <= 0.0 else [float(v) for v in target]
