"""frame_tolerance_m bounds what the joint noise moves a pose by, on the
bundled seven-axis model (drawn arm 41: noise 7e-5 rad, poses read 1.5e-4
apart at rest, past the old bound of one lever's worth)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from conformance.link.urdf_model import UrdfModel
from conformance.spec.tolerances import frame_tolerance_m

MODELS = Path(__file__).resolve().parents[2] / "reference_impl/models"
SEVEN = UrdfModel(MODELS / "seven_axis.urdf", 7)
NOISE_RAD = 7e-5  # peak to peak, as drawn arm 41's


@settings(max_examples=200, deadline=None, derandomize=True)
@given(
    q=st.lists(st.floats(-1.5, 1.5), min_size=7, max_size=7),
    signs=st.lists(st.sampled_from([-1.0, 1.0]), min_size=7, max_size=7),
)
def test_two_readings_at_rest_differ_within_the_frame_tolerance(q, signs) -> None:
    """Each axis read up to the noise apart, all at once, in any direction."""
    moved = [a + s * NOISE_RAD for a, s in zip(q, signs, strict=True)]
    gap = float(np.max(np.abs(SEVEN.fk(q) - SEVEN.fk(moved))))
    assert gap <= frame_tolerance_m(NOISE_RAD, 7)


def test_the_worst_case_needs_every_axis() -> None:
    """One lever's worth is not enough where every axis adds (the old bound)."""
    q = [0.3, 0.9, -0.4, 1.2, 0.5, -0.7, 0.2]
    worst = max(
        float(np.max(np.abs(SEVEN.fk(q) - SEVEN.fk([a + s * NOISE_RAD for a in q]))))
        for s in (-1.0, 1.0)
    )
    assert worst > frame_tolerance_m(NOISE_RAD, 1)
