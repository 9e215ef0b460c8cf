"""The two engines of Kinematics.compute / grip_position (CasADi, the default; Pinocchio, the reference) agree."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.kinematics import ENGINES, Kinematics, KinematicsError


@pytest.fixture(scope="module")
def engines() -> tuple[Kinematics, Kinematics]:
    return Kinematics(), Kinematics(engine="pinocchio")


def test_default_engine_is_casadi_and_unknown_engines_are_refused() -> None:
    assert Kinematics().engine == "casadi" and ENGINES == ("casadi", "pinocchio")
    with pytest.raises(KinematicsError, match="engine='numba' is not one of casadi, pinocchio"):
        Kinematics(engine="numba")


@settings(max_examples=200, deadline=None)
@given(u=st.lists(st.floats(0.0, 1.0), min_size=6, max_size=6))
def test_every_quantity_agrees_to_1e_15_across_the_joint_range(engines, u) -> None:
    fast, ref = engines
    q = fast.q_min_rad + np.array(u) * (fast.q_max_rad - fast.q_min_rad)
    a, b = fast.compute(q), ref.compute(q)
    for name, x, y in zip(a._fields, a, b):
        assert x.shape == y.shape, name
        np.testing.assert_allclose(x, y, rtol=0, atol=2e-15, err_msg=name)
    np.testing.assert_allclose(fast.grip_position(q), ref.grip_position(q), rtol=0, atol=2e-15)
    np.testing.assert_allclose(fast.grip_position(q), a.p_world_grip, rtol=0, atol=0)


def test_each_call_returns_new_arrays(engines) -> None:
    """The controller keeps p_world_grip (and a law may keep any field) across periods: a later call must not
    overwrite what an earlier one returned."""
    fast, _ = engines
    q0, q1 = fast.home_q_rad, fast.home_q_rad + 0.2
    first = fast.compute(q0)
    kept = [x.copy() for x in first]
    p_first = fast.grip_position(q0)
    p_kept = p_first.copy()
    fast.compute(q1)
    fast.grip_position(q1)
    for x, y in zip(first, kept):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(p_first, p_kept)
    assert not np.allclose(fast.compute(q1).p_world_grip, first.p_world_grip)
