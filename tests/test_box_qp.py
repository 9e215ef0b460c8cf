"""The compiled box-QP solver (controller/box_qp.py) against the KKT conditions and scipy's bounded least squares."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import lsq_linear

from controller.box_qp import solve_box_qp


def kkt_residual(H: np.ndarray, g: np.ndarray, lo: np.ndarray, hi: np.ndarray, x: np.ndarray) -> float:
    """Largest violation of: lo <= x <= hi, grad = 0 where free, >= 0 at lo, <= 0 at hi (x at a bound exactly)."""
    grad = H @ x + g
    worst = max(0.0, float(np.max(lo - x)), float(np.max(x - hi)))
    for i in range(len(x)):
        if lo[i] == hi[i]:
            continue
        if x[i] == lo[i]:
            worst = max(worst, -grad[i])
        elif x[i] == hi[i]:
            worst = max(worst, grad[i])
        else:
            worst = max(worst, abs(grad[i]))
    return worst


problems = st.integers(1, 8).flatmap(lambda n: st.tuples(
    st.lists(st.floats(-3, 3), min_size=n * n, max_size=n * n),
    st.lists(st.floats(-50, 50), min_size=n, max_size=n),
    st.lists(st.floats(-2, 2), min_size=n, max_size=n),
    st.lists(st.floats(0, 2), min_size=n, max_size=n),
    st.lists(st.floats(-5, 5), min_size=n, max_size=n),
    st.floats(1e-6, 1.0),
))


@settings(max_examples=300, deadline=None)
@given(problems)
def test_random_problems_meet_kkt_and_match_bounded_least_squares(problem) -> None:
    a, g, lo, width, x0, eps = problem
    n = len(g)
    A = np.array(a).reshape(n, n)
    H = A.T @ A + eps * np.eye(n)
    g, lo = np.array(g), np.array(lo)
    hi = lo + np.array(width)  # width 0: a fixed variable
    x = np.array(x0)
    iterations = solve_box_qp(H, g, lo, hi, x, 100)
    assert 0 < iterations <= 100
    scale = 1.0 + float(np.max(np.abs(g))) + float(np.max(np.abs(H)))
    assert kkt_residual(H, g, lo, hi, x) <= 1e-9 * scale
    # the same problem as bounded least squares: H = L Lᵀ, ½ xᵀHx + gᵀx = ½ |Lᵀx + L⁻¹g|² + const
    L = np.linalg.cholesky(H)
    free = lo < hi
    if free.any():
        ref = lsq_linear(L.T, -np.linalg.solve(L, g), bounds=(np.where(free, lo, lo - 1e-12), np.where(free, hi, hi + 1e-12)),
                         method="bvls", tol=1e-14).x
        cost = lambda y: 0.5 * y @ H @ y + g @ y  # noqa: E731
        assert cost(x) <= cost(np.clip(ref, lo, hi)) + 1e-9 * scale * (1.0 + float(np.abs(x).sum()))


def test_the_minimiser_does_not_depend_on_the_start() -> None:
    rng = np.random.default_rng(3)
    for _ in range(200):
        A = rng.normal(size=(6, 6))
        H, g = A.T @ A + 1e-4 * np.eye(6), rng.normal(size=6) * 5
        lo, hi = -rng.uniform(0, 1, 6), rng.uniform(0, 1, 6)
        answers = []
        for start in (np.zeros(6), rng.normal(size=6) * 10, hi.copy(), lo.copy()):
            x = start.copy()
            assert solve_box_qp(H, g, lo, hi, x, 100) > 0
            answers.append(x)
        for x in answers[1:]:
            np.testing.assert_allclose(x, answers[0], rtol=0, atol=1e-10)


def test_closed_forms_interior_and_clamped() -> None:
    """Diagonal H: the answer is -g/h clipped to the box (exactly at a bound, to rounding inside)."""
    h, g = np.array([2.0, 4.0, 1.0]), np.array([-1.0, 8.0, -0.25])
    lo, hi = np.array([-1.0, -1.0, 0.5]), np.array([1.0, 1.0, 1.0])
    x = np.zeros(3)
    assert solve_box_qp(np.diag(h), g, lo, hi, x, 20) > 0
    assert x[1] == -1.0 and x[2] == 0.5  # at lo; at lo (0.25 < 0.5)
    assert x[0] == pytest.approx(0.5, abs=1e-15)  # interior


def test_failures_are_reported_and_leave_a_feasible_point() -> None:
    lo, hi = -np.ones(2), np.ones(2)
    x = np.array([5.0, -5.0])
    assert solve_box_qp(np.array([[1.0, 2.0], [2.0, 1.0]]), np.array([1.0, 0.0]), lo, hi, x, 20) == -2  # indefinite H
    assert np.all(lo <= x) and np.all(x <= hi)
    x = np.array([5.0, -5.0])
    assert solve_box_qp(np.eye(2), np.array([10.0, -10.0]), lo, hi, x, 0) == -1  # no iterations allowed
    np.testing.assert_array_equal(x, [1.0, -1.0])


@pytest.mark.parametrize("n", [1, 6])
def test_fixed_variables_stay_at_their_value(n: int) -> None:
    lo = hi = np.full(n, 0.25)
    x = np.zeros(n)
    assert solve_box_qp(np.eye(n), np.ones(n), lo.copy(), hi.copy(), x, 10) > 0
    np.testing.assert_array_equal(x, np.full(n, 0.25))
