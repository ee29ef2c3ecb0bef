"""The small geometry the envelope guard checks motions with: rotation
matrices from the IDL's flat rows, vectors, and the points of an arc
(:func:`arc_points`), on 3-vectors and 3x3 matrices as Python sequences."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from conformance.spec.tolerances import ORTHONORMAL_TOLERANCE

Box = list[tuple[float, float]]

# An arc is checked at this many points, plus a margin for the chord between
# two of them (its sagitta).
ARC_CHECK_POINTS = 64


def finite(values: Sequence[Any]) -> bool:
    try:
        return all(math.isfinite(float(v)) for v in values)
    except (TypeError, ValueError):
        return False


def flat(matrix: Any) -> list[float] | None:
    """A 3x4 HgMatrix as 12 floats, or None when it is not one."""
    try:
        rows = [list(row) for row in matrix]
    except TypeError:
        return None
    if len(rows) != 3 or any(len(row) != 4 for row in rows):
        return None
    try:
        return [float(x) for row in rows for x in row]
    except (TypeError, ValueError):
        return None


def rotation(flat: list[float]) -> list[list[float]]:
    return [flat[0:3], flat[4:7], flat[8:11]]


def position(flat: list[float]) -> tuple[float, float, float]:
    return (flat[3], flat[7], flat[11])


def orthonormal(rot: list[list[float]]) -> bool:
    for i in range(3):
        for j in range(3):
            product = sum(rot[k][i] * rot[k][j] for k in range(3))
            if abs(product - (1.0 if i == j else 0.0)) > ORTHONORMAL_TOLERANCE:
                return False
    det = (
        rot[0][0] * (rot[1][1] * rot[2][2] - rot[1][2] * rot[2][1])
        - rot[0][1] * (rot[1][0] * rot[2][2] - rot[1][2] * rot[2][0])
        + rot[0][2] * (rot[1][0] * rot[2][1] - rot[1][1] * rot[2][0])
    )
    return det > 0


def angle_between(a: list[list[float]], b: list[list[float]]) -> float:
    """The angle (rad) of the rotation taking ``a`` to ``b``."""
    trace = sum(a[k][i] * b[k][i] for i in range(3) for k in range(3))
    return math.acos(max(-1.0, min(1.0, (trace - 1.0) / 2.0)))


def angle_of(rot: list[list[float]]) -> float:
    trace = rot[0][0] + rot[1][1] + rot[2][2]
    return math.acos(max(-1.0, min(1.0, (trace - 1.0) / 2.0)))


def sub(a, b) -> tuple[float, float, float]:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def add(a, b) -> tuple[float, float, float]:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def norm(v) -> float:
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


def cross(a, b) -> tuple[float, float, float]:
    return (
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    )


def dot(a, b) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def scale(v, s: float) -> tuple[float, float, float]:
    return (v[0] * s, v[1] * s, v[2] * s)


def arc_points(start, via, target, count: int = ARC_CHECK_POINTS):
    """Points along the arc from ``start`` through ``via`` to ``target``, and
    the largest distance of the arc from them; None when the points are
    collinear (no arc exists: the arm must refuse, MID.CIRC.2)."""
    ab, ac = sub(via, start), sub(target, start)
    normal = cross(ab, ac)
    n2 = dot(normal, normal)
    span = max(norm(ab), norm(ac), 1e-12)
    if n2 <= (1e-9 * span * span) ** 2:
        return None
    # The circumcentre of the three points.
    centre = add(
        start,
        scale(
            add(
                scale(cross(normal, ab), dot(ac, ac)),
                scale(cross(ac, normal), dot(ab, ab)),
            ),
            1.0 / (2.0 * n2),
        ),
    )
    u = sub(start, centre)
    radius = norm(u)
    u = scale(u, 1.0 / radius)
    w = scale(normal, 1.0 / math.sqrt(n2))
    v = cross(w, u)

    def angle(p) -> float:
        d = sub(p, centre)
        return math.atan2(dot(d, v), dot(d, u)) % (2 * math.pi)

    # The normal is (via - start) x (target - start): going from start in the
    # positive sense passes via before target.
    sweep = angle(target) or 2 * math.pi
    points = []
    for i in range(count + 1):
        t = sweep * i / count
        points.append(
            add(
                centre,
                add(scale(u, radius * math.cos(t)), scale(v, radius * math.sin(t))),
            )
        )
    sagitta = radius * (1.0 - math.cos(sweep / count / 2.0))
    return points, sagitta


def between(start, via, target) -> bool:
    """Whether ``via`` lies on the segment from ``start`` to ``target``."""
    seg = sub(target, start)
    length2 = dot(seg, seg)
    if length2 == 0.0:
        return norm(sub(via, start)) == 0.0
    t = dot(sub(via, start), seg) / length2
    return 0.0 <= t <= 1.0


def hull(a: Box, b: Box) -> Box:
    return [
        (min(alo, blo), max(ahi, bhi))
        for (alo, ahi), (blo, bhi) in zip(a, b, strict=True)
    ]


def matmul(a: list[list[float]], b: list[list[float]]) -> list[list[float]]:
    return [
        [sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)
    ]
