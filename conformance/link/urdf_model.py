"""The arm's own model, from the URDF a vendor gives with ``--urdf FILE``.

With it the suite knows the forward kinematics of the arm: MID.FB.1 compares
``getFeedbackPosCartesian`` with the FK of ``getFeedbackPosJoint`` at rest.
The arm axes are the URDF's first ``axisNum`` movable joints in tree order;
the control point is the link ``flange`` (or ``tool0``) when the file has one,
else the link the last arm axis moves. Poses are in the URDF's root frame,
which the suite takes as the arm's own frame (before any base offset).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

# Link names that mark the flange in common URDF conventions, in preference.
CONTROL_POINT_LINKS = ("flange", "tool0")


class UrdfError(ValueError):
    """A URDF the suite cannot use, with a one-line reason."""


class UrdfModel:
    """Forward kinematics of the first ``axis_num`` movable joints of a URDF."""

    def __init__(self, path: Path | str, axis_num: int | None = None) -> None:
        import pinocchio as pin

        self.path = Path(path)
        if not self.path.is_file():
            raise UrdfError(f"--urdf {self.path}: no such file")
        try:
            self._model = pin.buildModelFromUrdf(str(self.path))
        except (RuntimeError, ValueError) as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
            raise UrdfError(
                f"--urdf {self.path} cannot be read as a URDF: {first}"
            ) from None
        movable = [
            j for j in range(1, self._model.njoints) if self._model.joints[j].nv == 1
        ]
        if not movable:
            raise UrdfError(f"--urdf {self.path} has no movable joint")
        n = len(movable) if axis_num is None else axis_num
        if n > len(movable):
            raise UrdfError(
                f"--urdf {self.path} has {len(movable)} movable joints, but the "
                f"arm reports {n} axes"
            )
        self.axis_num = n
        self._joints = movable[:n]
        self._data = self._model.createData()
        self.control_point = self._control_point_frame()

    def _control_point_frame(self) -> str:
        for name in CONTROL_POINT_LINKS:
            if self._model.existFrame(name):
                return name
        last = self._joints[-1]
        for frame in self._model.frames:
            if frame.parentJoint == last and str(frame.type).endswith("BODY"):
                return frame.name
        raise UrdfError(f"--urdf {self.path}: no link moves with the last arm axis")

    @property
    def joint_names(self) -> list[str]:
        return [self._model.names[j] for j in self._joints]

    def fk(self, q: Sequence[float]) -> np.ndarray:
        """The control point's 3x4 pose for arm joints ``q`` (other joints 0)."""
        import pinocchio as pin

        if len(q) < self.axis_num:
            raise ValueError(f"{self.axis_num} joint values needed, {len(q)} given")
        config = pin.neutral(self._model)
        for j, value in zip(self._joints, q, strict=False):
            joint = self._model.joints[j]
            if joint.nq == 2:  # an unbounded revolute joint: cos, sin
                config[joint.idx_q] = math.cos(value)
                config[joint.idx_q + 1] = math.sin(value)
            else:
                config[joint.idx_q] = float(value)
        pin.framesForwardKinematics(self._model, self._data, config)
        placement = self._data.oMf[self._model.getFrameId(self.control_point)]
        return np.hstack([placement.rotation, placement.translation.reshape(3, 1)])


def check_urdf(path: Path | str) -> None:
    """Raise :class:`UrdfError` unless ``path`` is a URDF the suite can use."""
    UrdfModel(path)
