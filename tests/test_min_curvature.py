"""Minimum-curvature path and look-ahead axis (eqs. 3.7-3.31, ALGORITHM.md §5)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.min_curvature import (
    goal_axis,
    look_ahead,
    min_curvature_axis,
    min_curvature_path,
)

coords = st.floats(-1.0, 1.0)
points = st.tuples(coords, coords, coords)
speeds = st.tuples(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(-0.5, 0.5))
taus = st.floats(0.1, 3.0)

# Gauss-Legendre nodes on [0, 1]: exact for the polynomials (degree <= 8) integrated below.
_X, _W = np.polynomial.legendre.leggauss(8)
S_NODES, S_WEIGHTS = 0.5 * (_X + 1.0), 0.5 * _W


def second_derivative(coeffs, s):
    """p''(s) (n, 3) for p = sum_k coeffs[k] s^k."""
    out = np.zeros((len(s), 3))
    for k in range(2, len(coeffs)):
        out += k * (k - 1) * np.outer(s ** (k - 2), coeffs[k])
    return out


def curvature_cost(coeffs):
    """Eq. 3.8: integral over [0, 1] of |p''(s)|²."""
    pdd = second_derivative(coeffs, S_NODES)
    return float(S_WEIGHTS @ np.sum(pdd * pdd, axis=1))


@settings(max_examples=200, deadline=None)
@given(p_e=points, v=speeds, p_g=points, tau=taus)
def test_the_four_boundary_conditions_hold(p_e, v, p_g, tau):
    path = min_curvature_path(p_e, v, p_g, tau)
    np.testing.assert_allclose(path.position(0.0), p_e, atol=1e-12)
    np.testing.assert_allclose(path.tangent(0.0), tau * np.array(v), atol=1e-12)
    np.testing.assert_allclose(path.position(1.0), p_g, atol=1e-12)
    np.testing.assert_allclose(path.tangent(1.0), 0.0, atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(p_e=points, v=speeds, p_g=points, tau=taus, c=points.filter(lambda c: math.hypot(*c) > 1e-3))
def test_the_cubic_beats_every_quartic_with_the_same_boundary_conditions(p_e, v, p_g, tau, c):
    path = min_curvature_path(p_e, v, p_g, tau)
    cubic = [np.array(a) for a in path] + [np.zeros(3)]
    c = np.array(c)
    # s²(1-s)² c = c s² - 2c s³ + c s⁴ vanishes with its slope at both ends: same boundary conditions
    quartic = [cubic[0], cubic[1], cubic[2] + c, cubic[3] - 2 * c, c]
    for s in (0.0, 1.0):
        p_s = np.polynomial.polynomial.polyval(s, np.array(quartic))
        np.testing.assert_allclose(p_s, np.array(path.position(s)), atol=1e-12)
    j_cubic, j_quartic = curvature_cost(cubic), curvature_cost(quartic)
    assert j_quartic > j_cubic
    # optimality: the first variation vanishes, so the cost grows by exactly the perturbation's own cost
    perturbation = [np.zeros(3), np.zeros(3), c, -2 * c, c]
    assert j_quartic - j_cubic == pytest.approx(curvature_cost(perturbation), rel=1e-9, abs=1e-12)


def test_cubic_cost_has_the_closed_form():
    path = min_curvature_path((0.1, 0.2, 0.3), (0.4, -0.1, 0.2), (0.6, -0.5, 0.3), 1.0)
    a2, a3 = np.array(path.a2), np.array(path.a3)
    closed = 4 * a2 @ a2 + 12 * a2 @ a3 + 12 * a3 @ a3  # ∫ |2 a2 + 6 a3 s|² ds
    assert curvature_cost([np.array(a) for a in path]) == pytest.approx(closed, rel=1e-12)


def test_s_bar_is_zero_at_the_start_and_rises_to_one_at_the_goal():
    p0, pg = (0.0, 0.0, 0.0), (1.0, 0.0, 0.0)
    assert look_ahead(p0, p0, pg) == 0.0
    assert look_ahead(pg, p0, pg) == 1.0
    xs = np.linspace(0.0, 1.0 - 1e-6, 200)
    s = np.array([look_ahead((x, 0.0, 0.0), p0, pg) for x in xs])
    assert np.all(np.diff(s) >= 0) and s[0] == 0.0 and s[-1] > 1.0 - 1e-12  # saturates at 1 in floats
    assert np.all(np.diff(s[s < 0.999]) > 0)
    assert look_ahead((0.5, 0.0, 0.0), p0, pg) == pytest.approx(1.0 - math.exp(-1.0))  # eq. 3.31


@settings(max_examples=100, deadline=None)
@given(p_e=points, v=speeds.filter(lambda v: math.hypot(*v) > 1e-6), p_g=points, tau=taus)
def test_at_the_start_v1_follows_the_current_velocity(p_e, v, p_g, tau):
    choice = min_curvature_axis(p_e, v, p_e, p_g, tau, (1.0, 0.0, 0.0))
    if math.dist(p_e, p_g) > 1e-6:
        assert choice.s_bar == 0.0 and choice.source == "chord"
        np.testing.assert_allclose(choice.v1, np.array(v) / np.linalg.norm(v), atol=1e-9)


@settings(max_examples=100, deadline=None)
@given(p_e=points, p0=points, p_g=points, tau=taus)
def test_at_rest_v1_points_at_the_goal(p_e, p0, p_g, tau):
    if math.dist(p_e, p_g) < 1e-6:
        return
    choice = min_curvature_axis(p_e, (0.0, 0.0, 0.0), p0, p_g, tau, (1.0, 0.0, 0.0))
    np.testing.assert_allclose(choice.v1, goal_axis(p_e, p_g, (1.0, 0.0, 0.0)), atol=1e-9)


@settings(max_examples=200, deadline=None)
@given(p_e=points, v=speeds, p0=points, p_g=points, tau=taus)
def test_v1_is_the_unit_chord_to_the_look_ahead_point(p_e, v, p0, p_g, tau):
    choice = min_curvature_axis(p_e, v, p0, p_g, tau, (1.0, 0.0, 0.0))
    assert np.all(np.isfinite(choice.v1)) and np.linalg.norm(choice.v1) == pytest.approx(1.0)
    chord = np.array(min_curvature_path(p_e, v, p_g, tau).position(choice.s_bar)) - np.array(p_e)
    if choice.source == "chord" and np.linalg.norm(chord) > 1e-6:
        np.testing.assert_allclose(choice.v1, chord / np.linalg.norm(chord), atol=1e-7)  # eq. 3.30


def test_close_to_the_goal_v1_turns_to_the_goal():
    p0, pg = (0.0, 0.0, 0.0), (1.0, 0.0, 0.0)
    v = (0.0, 0.3, 0.0)  # moving across the goal line
    near = min_curvature_axis((1.0 - 1e-4, 0.0, 0.0), v, p0, pg, 1.0, (0.0, 1.0, 0.0))
    assert near.s_bar > 1.0 - 1e-12
    np.testing.assert_allclose(near.v1, (1.0, 0.0, 0.0), atol=1e-6)


def test_chord_through_p_e_uses_the_tangent():
    # p(0.5) = p_e when tau pdot_e = -s(3-2s)/(1-s)² (p_G - p_e) = -4 (p_G - p_e) at s = 0.5;
    # s = 0.5 needs |p_e - p_0| / |p_e - p_G| = ln 2.
    p_e, p_g, p0 = (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, math.log(2.0), 0.0)
    choice = min_curvature_axis(p_e, (-4.0, 0.0, 0.0), p0, p_g, 1.0, (0.0, 1.0, 0.0))
    assert choice.s_bar == pytest.approx(0.5)
    assert choice.source == "tangent"
    np.testing.assert_allclose(choice.v1, (1.0, 0.0, 0.0), atol=1e-12)  # p'(0.5) = 2.5 (p_G - p_e)


def test_at_rest_at_the_start_uses_the_goal_direction():
    p_e = (0.2, 0.0, 0.0)
    choice = min_curvature_axis(p_e, (0.0, 0.0, 0.0), p_e, (0.2, 0.5, 0.0), 1.0, (1.0, 0.0, 0.0))
    assert choice.source == "goal" and choice.s_bar == 0.0
    assert choice.v1 == pytest.approx((0.0, 1.0, 0.0))


def test_at_the_goal_the_fallback_is_kept_even_when_start_equals_goal():
    fallback = (0.0, -1.0, 0.0)
    for p0 in ((0.3, 0.3, 0.0), (0.5, 0.5, 0.0)):
        choice = min_curvature_axis((0.5, 0.5, 0.0), (0.1, 0.0, 0.0), p0, (0.5, 0.5, 0.0), 1.0, fallback)
        assert choice.v1 == fallback and choice.s_bar == 1.0 and choice.source == "fallback"
    assert goal_axis((0.5, 0.5, 0.0), (0.5, 0.5, 0.0), fallback) == fallback


@settings(max_examples=200, deadline=None)
@given(
    p_e=points,
    v=st.one_of(speeds, st.just((0.0, 0.0, 0.0))),
    p0=st.one_of(points, st.just(None)),
    p_g=st.one_of(points, st.just(None)),
    tau=taus,
)
def test_never_nan(p_e, v, p0, p_g, tau):
    p0 = p_e if p0 is None else p0  # robot at the start
    p_g = p_e if p_g is None else p_g  # robot at the goal
    choice = min_curvature_axis(p_e, v, p0, p_g, tau, (1.0, 0.0, 0.0))
    assert all(math.isfinite(x) for x in choice.v1) and 0.0 <= choice.s_bar <= 1.0
    assert math.hypot(*choice.v1) == pytest.approx(1.0)
