"""Reading the values of a recorded call (``CallRecord.to_json()``).

Numbers travel as JSON (NaN and the infinities as strings), structs as dicts,
sequences and matrices as lists; these helpers read them back and say what is
wrong with one, for every rule family alike.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from conformance.spec.tolerances import ORTHONORMAL_TOLERANCE, READBACK_RELATIVE


def as_number(value: Any) -> float | None:
    """A recorded number (NaN and the infinities travel as strings)."""
    if isinstance(value, bool):
        return None
    if isinstance(value, (int, float)):
        return float(value)
    if value in ("NaN", "Infinity", "-Infinity"):
        return float(value)
    return None


def as_numbers(value: Any) -> list[float] | None:
    if not isinstance(value, list):
        return None
    out = [as_number(v) for v in value]
    return None if any(v is None for v in out) else out  # type: ignore[misc]


def same_value(a: Any, b: Any) -> bool:
    """Equal up to the last bits of a double, through lists and structs."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(same_value(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(
            same_value(x, y) for x, y in zip(a, b, strict=True)
        )
    x, y = as_number(a), as_number(b)
    if x is None or y is None:
        return a == b
    if math.isnan(x) or math.isnan(y):
        return math.isnan(x) and math.isnan(y)
    return x == y or abs(x - y) <= READBACK_RELATIVE * max(1.0, abs(y))


def rotation_problem(matrix: Any) -> str | None:
    """Why a recorded 3x4 HgMatrix's rotation is not orthonormal, or None."""
    if not (
        isinstance(matrix, list)
        and len(matrix) == 3
        and all(isinstance(r, list) and len(r) == 4 for r in matrix)
    ):
        return "not a 3x4 matrix"
    rows = [as_numbers(r) for r in matrix]
    if any(r is None or not all(math.isfinite(x) for x in r) for r in rows):
        return "not finite"
    rot = np.array([r[:3] for r in rows], dtype=float)  # type: ignore[index]
    error = float(np.max(np.abs(rot.T @ rot - np.eye(3))))
    det = float(np.linalg.det(rot))
    if error > ORTHONORMAL_TOLERANCE or abs(det - 1.0) > ORTHONORMAL_TOLERANCE:
        return f"RᵀR deviates from I by {error:.3g}, det R = {det:.6g}"
    return None


def is_zero_matrix(matrix: Any) -> bool:
    return isinstance(matrix, list) and all(
        isinstance(r, list) and all(as_number(x) == 0.0 for x in r) for r in matrix
    )


def hg4(matrix: Any) -> np.ndarray:
    """A recorded 3x4 HgMatrix (checked by ``rotation_problem`` or
    ``is_zero_matrix``) as a 4x4 homogeneous transform."""
    out = np.eye(4)
    out[:3, :] = np.array([[float(x) for x in row] for row in matrix], dtype=float)
    return out


def hg_text(t: np.ndarray) -> str:
    return (
        "["
        + ", ".join("[" + ", ".join(f"{x:.6g}" for x in row) + "]" for row in t[:3, :])
        + "]"
    )


def limit_problem(value: Any) -> str | None:
    """Why a recorded LimitValue is invalid (NaN, lower > upper), or None."""
    if not isinstance(value, dict):
        return "not a LimitValue"
    upper, lower = as_number(value.get("upper")), as_number(value.get("lower"))
    if upper is None or lower is None:
        return "not a LimitValue"
    if math.isnan(upper) or math.isnan(lower):
        return "NaN"
    if lower > upper:
        return f"lower {lower:g} > upper {upper:g}"
    return None


def state_text(state: int) -> str:
    return f"state 0x{state:08x}"
