"""Ellipsoid axes and parameters (eqs. 3.1-3.6, sec. 3.3), checked against the matrix route."""

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from controller.ellipsoid import asymmetric_damping, ellipsoid_parameter, principal_axes
from controller.errors import ControllerError

components = st.floats(-1.0, 1.0, allow_nan=False)
vectors = st.tuples(components, components, components).filter(lambda v: math.hypot(*v) > 1e-3)
bounds = st.tuples(st.floats(1.0, 1000.0), st.floats(1.001, 10.0)).map(lambda b: (b[0], b[0] * b[1]))


def unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def assert_frame(axes, v1):
    Q = axes.matrix()
    assert np.all(np.isfinite(Q))
    np.testing.assert_allclose(Q.T @ Q, np.eye(3), atol=1e-12)  # orthonormal
    assert np.linalg.det(Q) == pytest.approx(1.0, abs=1e-12)  # right-handed
    np.testing.assert_allclose(Q[:, 0], unit(v1), atol=1e-12)
    np.testing.assert_allclose(np.cross(axes.v1, axes.v2), axes.v3, atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(v1=vectors)
def test_axes_are_orthonormal_right_handed_and_v2_is_horizontal(v1):
    axes = principal_axes(v1)
    assert_frame(axes, v1)
    if math.hypot(v1[0], v1[1]) > 1e-6:
        assert axes.v2[2] == 0.0  # eq. 3.2: v2 = z × v1 / |z × v1|
        np.testing.assert_allclose(axes.v2, unit(np.cross([0.0, 0.0, 1.0], v1)), atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(hint=vectors, sign=st.sampled_from([1.0, -1.0]), tilt=st.sampled_from([0.0, 1e-12, -3e-13]))
def test_vertical_v1_takes_v2_from_the_hint_never_nan(hint, sign, tilt):
    v1 = (tilt, 0.0, sign)
    axes = principal_axes(v1, hint)
    assert_frame(axes, v1)
    h = np.array(hint, dtype=float)
    h_perp = h - (h @ unit(v1)) * unit(v1)
    if np.linalg.norm(h_perp) > 1e-3:  # the hint survives, made orthogonal to v1
        np.testing.assert_allclose(axes.v2, unit(h_perp), atol=1e-9)


def test_vertical_v1_with_a_parallel_hint_falls_back_to_world_x():
    axes = principal_axes((0.0, 0.0, 1.0), (0.0, 0.0, 5.0))
    assert axes.v2 == pytest.approx((1.0, 0.0, 0.0))
    assert axes.v3 == pytest.approx((0.0, 1.0, 0.0))


@pytest.mark.parametrize("v1", [(0.0, 0.0, 0.0), (math.nan, 0.0, 1.0), (math.inf, 0.0, 0.0)])
def test_axes_reject_a_degenerate_v1(v1):
    with pytest.raises(ControllerError, match="v1"):
        principal_axes(v1)


@settings(max_examples=200, deadline=None)
@given(v1=vectors, u=vectors, b=bounds)
def test_plain_float_formula_equals_the_matrix_route(v1, u, b):
    h_min, h_max = b
    Q = principal_axes(v1).matrix()
    A = Q @ np.diag([1.0 / h_min**2, 1.0 / h_max**2, 1.0 / h_max**2]) @ Q.T  # eqs. 3.4-3.5
    u_hat = unit(u)
    h_matrix = 1.0 / math.sqrt(u_hat @ A @ u_hat)  # eq. 3.6
    c = float(u_hat @ unit(v1))
    assert ellipsoid_parameter(c, h_min, h_max) == pytest.approx(h_matrix, rel=1e-10)
    assert h_min * (1 - 1e-12) <= h_matrix <= h_max * (1 + 1e-12)


@settings(max_examples=100, deadline=None)
@given(v1=vectors, b=bounds)
def test_h_min_along_v1_and_h_max_across_it(v1, b):
    h_min, h_max = b
    axes = principal_axes(v1)
    for u, expected in ((axes.v1, h_min), (tuple(-x for x in axes.v1), h_min), (axes.v2, h_max), (axes.v3, h_max)):
        c = float(np.dot(u, axes.v1))
        assert ellipsoid_parameter(c, h_min, h_max) == pytest.approx(expected, rel=1e-12)


def test_rounding_beyond_unit_cosine_is_harmless():
    assert ellipsoid_parameter(1.0 + 1e-15, 100.0, 400.0) == pytest.approx(100.0)
    assert ellipsoid_parameter(-1.0 - 1e-15, 100.0, 400.0) == pytest.approx(100.0)


@settings(max_examples=100, deadline=None)
@given(d_min=st.floats(1.0, 500.0), k_max=st.floats(1.001, 10.0), k_back=st.floats(1.0, 5.0))
def test_asymmetric_damping_is_continuous_at_zero_and_d_back_behind(d_min, k_max, k_back):
    d_max = d_min * k_max
    d_back = d_max * k_back
    assert asymmetric_damping(1.0, d_min, d_max, d_back) == pytest.approx(d_min, rel=1e-12)
    assert asymmetric_damping(-1.0, d_min, d_max, d_back) == pytest.approx(d_back, rel=1e-12)
    assert asymmetric_damping(0.0, d_min, d_max, d_back) == pytest.approx(d_max, rel=1e-12)
    eps = 1e-7
    ahead, behind = asymmetric_damping(eps, d_min, d_max, d_back), asymmetric_damping(-eps, d_min, d_max, d_back)
    assert abs(ahead - behind) <= 1e-9 * d_back  # no step at c = 0
    cs = np.linspace(-1.0, 1.0, 401)
    d = np.array([asymmetric_damping(c, d_min, d_max, d_back) for c in cs])
    assert np.all(np.diff(d[cs >= 0]) <= 1e-9)  # toward the goal: falls to d_min
    assert np.all(np.diff(d[cs <= 0]) <= 1e-9)  # from behind (c = -1) to across: falls from d_back
    assert d.min() >= d_min * (1 - 1e-12) and d.max() <= max(d_back, d_max) * (1 + 1e-12)


def test_asymmetric_with_d_back_equal_d_max_is_flat_behind():
    for c in np.linspace(-1.0, 0.0, 11):
        assert asymmetric_damping(float(c), 100.0, 400.0, 400.0) == pytest.approx(400.0)


@settings(max_examples=100, deadline=None)
@given(v1=vectors, u=vectors, d_min=st.floats(1.0, 500.0), k=st.floats(1.01, 5.0))
def test_back_half_is_an_ellipsoid_with_first_semi_axis_d_back(v1, u, d_min, k):
    """Behind the plane normal to v1 the damping is the matrix-route ellipsoid with semi-axes (d_back, d_max)."""
    d_max, d_back = d_min * k, d_min * k * k
    u_hat, v1_hat = unit(u), unit(v1)
    c = float(u_hat @ v1_hat)
    assume(c < 0)
    Q = principal_axes(v1).matrix()
    A_back = Q @ np.diag([1.0 / d_back**2, 1.0 / d_max**2, 1.0 / d_max**2]) @ Q.T
    assert asymmetric_damping(c, d_min, d_max, d_back) == pytest.approx(1.0 / math.sqrt(u_hat @ A_back @ u_hat))
