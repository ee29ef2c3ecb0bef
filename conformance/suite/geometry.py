"""Path geometry of poses and positions: rotation angles and vectors, the
error of a pose in what an arm of N axes controls, the distance of a point
from a segment, and the circle through three points.

Plain numpy on 3x4 poses (rotation and translation, robot frame) and
3-vectors; no samples, no tolerances.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def rotation_angle(r_a: np.ndarray, r_b: np.ndarray) -> float:
    """The angle (rad) of the rotation taking ``r_a`` to ``r_b``."""
    c = (float(np.trace(r_a.T @ r_b)) - 1.0) / 2.0
    return math.acos(max(-1.0, min(1.0, c)))


def yaw_of(rot: np.ndarray) -> float:
    return math.atan2(float(rot[1, 0]), float(rot[0, 0]))


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


# What of a pose a Cartesian target controls (spec 3.2), by axis count.
TASKS = ("full", "position", "xy", "scara", "position_approach")


def pose_error(
    actual: np.ndarray, target: np.ndarray, task: str
) -> tuple[float, float]:
    """Position error (m) and rotation error (rad) in what ``task`` controls."""
    if task not in TASKS:
        raise ValueError(f"task must be one of {', '.join(TASKS)}, not {task!r}")
    dp = actual[:, 3] - target[:, 3]
    if task == "xy":
        return float(np.linalg.norm(dp[:2])), 0.0
    pos = float(np.linalg.norm(dp))
    if task == "position":
        return pos, 0.0
    if task == "scara":
        return pos, abs(_wrap(yaw_of(actual[:, :3]) - yaw_of(target[:, :3])))
    if task == "position_approach":
        c = float(np.dot(actual[:, 2], target[:, 2]))
        return pos, math.acos(max(-1.0, min(1.0, c)))
    return pos, rotation_angle(actual[:, :3], target[:, :3])


def segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    length2 = float(np.dot(ab, ab))
    s = 0.0 if length2 == 0 else max(0.0, min(1.0, float(np.dot(p - a, ab)) / length2))
    return float(np.linalg.norm(p - (a + s * ab)))


@dataclass(frozen=True)
class Circle:
    centre: np.ndarray
    radius: float
    normal: np.ndarray  # oriented so that start -> via -> target runs positive
    u: np.ndarray  # from the centre toward the start
    w: np.ndarray  # normal x u

    def angle(self, p: np.ndarray) -> float:
        """Angle of p about the centre from the start, in [0, 2 pi)."""
        d = p - self.centre
        return math.atan2(float(np.dot(d, self.w)), float(np.dot(d, self.u))) % (
            2.0 * math.pi
        )

    def distance(self, p: np.ndarray) -> float:
        d = p - self.centre
        out = float(np.dot(d, self.normal))
        inplane = d - out * self.normal
        return math.hypot(float(np.linalg.norm(inplane)) - self.radius, out)


def circle_through(p0: np.ndarray, p1: np.ndarray, p2: np.ndarray) -> Circle | None:
    """The circle through three points, None when they lie on one line."""
    a, b = p1 - p0, p2 - p0
    n = np.cross(a, b)
    n2 = float(np.dot(n, n))
    if n2 <= 1e-18 * max(1e-30, float(np.dot(a, a)) * float(np.dot(b, b))):
        return None
    centre = p0 + (
        float(np.dot(a, a)) * np.cross(b, n) + float(np.dot(b, b)) * np.cross(n, a)
    ) / (2.0 * n2)
    normal = n / math.sqrt(n2)
    u = (p0 - centre) / float(np.linalg.norm(p0 - centre))
    return Circle(
        centre, float(np.linalg.norm(p0 - centre)), normal, u, np.cross(normal, u)
    )


def rotation_vector(rot: np.ndarray) -> np.ndarray:
    """The rotation vector of ``rot``: its axis times its angle (rad)."""
    angle = rotation_angle(np.eye(3), rot)
    if angle < 1e-12:
        return np.zeros(3)
    axis = np.array(
        [rot[2, 1] - rot[1, 2], rot[0, 2] - rot[2, 0], rot[1, 0] - rot[0, 1]]
    )
    norm = float(np.linalg.norm(axis))
    if norm < 1e-12:  # angle near pi: take the axis from the diagonal
        axis = np.sqrt(np.maximum(0.0, (np.diag(rot) + 1.0) / 2.0))
        norm = float(np.linalg.norm(axis))
    return axis / norm * angle
