"""Arm impedance: the closed-form force, muscle saturation, the hand-mass reaction."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from human_model.arm import ArmImpedance

vec = st.tuples(*[st.floats(-1.0, 1.0)] * 3)


@settings(max_examples=100, deadline=None)
@given(vec, vec, vec, vec, vec, st.floats(10, 5000), st.floats(0, 200), st.floats(0, 3), st.floats(1, 100))
def test_force_is_saturated_impedance_minus_hand_inertia(xd, vd, x, v, a, k, b, m, peak) -> None:
    arm = ArmImpedance(k, b, m, peak)
    f = np.array(arm.force(xd, vd, x, v, a))
    muscle = k * (np.subtract(xd, x)) + b * (np.subtract(vd, v))
    norm = np.linalg.norm(muscle)
    expected = muscle * min(1.0, peak / norm) if norm > 0 else muscle
    assert f == pytest.approx(expected - m * np.asarray(a), abs=1e-9)
    assert np.linalg.norm(f + m * np.asarray(a)) <= peak + 1e-9


def test_passive_response_is_instantaneous_and_linear_below_saturation() -> None:
    arm = ArmImpedance(400.0, 20.0, 1.0, 50.0)
    zero = (0.0, 0.0, 0.0)
    assert arm.force(zero, zero, (0.01, 0.0, 0.0), zero, zero) == pytest.approx((-4.0, 0.0, 0.0))
    assert arm.force(zero, zero, zero, (0.0, 0.1, 0.0), zero) == pytest.approx((0.0, -2.0, 0.0))
    assert arm.force(zero, zero, zero, zero, (0.0, 0.0, 2.0)) == pytest.approx((0.0, 0.0, -2.0))
