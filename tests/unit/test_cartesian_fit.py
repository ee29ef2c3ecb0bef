"""Joint steps kept inside the Cartesian soft-limit box (conformance.suite.
cartesian_fit), on the bundled scara4 model: drawn arm 32's case (F5)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from conformance.link.urdf_model import UrdfModel
from conformance.spec.tolerances import BOX_FIT_MARGIN_M
from conformance.suite.cartesian_fit import BoxFit

SCARA = Path(__file__).resolve().parents[2] / "reference_impl/models/scara4.urdf"

# Drawn arm 32 (tests/e2e/benign_accused_arms.json): its start, offsets and
# Cartesian box; its step moved the prismatic J3 0.149 m down.
START = [0.24749405034474709, 0.9227228184687473, 0.02, -0.15]
BASE = [
    [0.9889825525211956, -0.14803212762323117, 0.0, 0.01],
    [0.14803212762323117, 0.9889825525211956, 0.0, 0.04035516987865732],
    [0.0, 0.0, 1.0, -0.016898425551383645],
]
CONTROL_POINT = [
    [0.9774913937578241, -0.2109752950688457, 0.0, 0.022043201576449862],
    [0.2109752950688457, 0.9774913937578241, 0.0, -0.024799302480088645],
    [0.0, 0.0, 1.0, 0.12271594175329822],
]
BOX = [(-0.8, 0.8), (-0.8, 0.8), (0.1, 0.4)]
STEP = [0.24749405034474709 + 0.2, 0.9227228184687473 - 0.2, 0.169, 0.05]


def _h(pose) -> np.ndarray:
    out = np.eye(4)
    out[:3, :] = np.asarray(pose, dtype=float)
    return out


@pytest.fixture(scope="module")
def model() -> UrdfModel:
    return UrdfModel(SCARA, 4)


def _arm_pose(model: UrdfModel, q) -> np.ndarray:
    """What the arm reports: inv(base) · FK(q) · control point (spec 3.2)."""
    return (np.linalg.inv(_h(BASE)) @ _h(model.fk(q)) @ _h(CONTROL_POINT))[:3, :]


def _fit(model: UrdfModel) -> BoxFit:
    return BoxFit(model.fk, BASE, START, _arm_pose(model, START), BOX)


def test_the_measured_control_point_predicts_the_arm_s_pose(model) -> None:
    fit = _fit(model)
    assert fit.position(STEP) == pytest.approx(_arm_pose(model, STEP)[:, 3], abs=1e-9)


def test_a_step_that_leaves_the_box_is_shortened_until_its_path_keeps_inside(
    model,
) -> None:
    fit = _fit(model)
    assert _arm_pose(model, STEP)[2, 3] < BOX[2][0]  # the step does leave it
    fitted = fit.fit(START, STEP)
    assert fit.excursion_m(START, fitted) == 0.0
    for s in np.linspace(0.0, 1.0, 101):
        q = [a + s * (b - a) for a, b in zip(START, fitted, strict=True)]
        z = _arm_pose(model, q)[2, 3]
        assert BOX[2][0] + BOX_FIT_MARGIN_M / 2 <= z <= BOX[2][1]
    # Only the prismatic axis, which takes z out, was shortened.
    assert fitted[:2] == STEP[:2] and fitted[3] == STEP[3]
    assert 0.02 < fitted[2] < STEP[2]


def test_a_step_inside_the_box_is_left_as_it_is(model) -> None:
    fit = _fit(model)
    inside = [START[0] + 0.2, START[1] - 0.2, 0.03, 0.05]
    assert fit.fit(START, inside) == inside


def test_a_step_that_cannot_be_made_to_fit_is_left_as_it_is(model) -> None:
    z = float(_arm_pose(model, START)[2, 3])
    # A box whose z range, less the margin, is empty: nothing fits.
    fit = BoxFit(
        model.fk, BASE, START, _arm_pose(model, START), [*BOX[:2], (z, z + 0.001)]
    )
    assert fit.fit(START, STEP) == STEP
