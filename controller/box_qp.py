"""A compiled solver for small box-constrained convex QPs (the joint references' problem, joint_refs.py):

    min_x  ½ xᵀ H x + gᵀ x    s.t.  lo <= x <= hi,    H symmetric positive definite, n <= 8.

Primal active set (Nocedal & Wright, Numerical Optimization, 2nd ed., Algorithm 16.3), specialised to bounds: the
working set W holds the variables fixed at a bound. Each iteration solves the equality-constrained problem on the
free variables (Cholesky of H_FF), steps toward its solution until the first bound blocks (that variable joins W),
and, at a full step, releases the variable of W whose multiplier has the wrong sign (the largest violation; the
lowest index on ties). H positive definite makes the minimiser unique and every reduced system solvable, so the
method ends in finitely many iterations; `max_iter` guards against cycling on rounding (reported, never seen).

Compiled with numba (no fastmath: IEEE arithmetic, as in the CasADi graphs it stands in for); `cache=True` keeps
the machine code across processes (in __pycache__ beside this file, or numba's user-wide cache where that is not
writable), so a campaign worker loads it instead of compiling it (see `vaf bench sim`, warm-up).
"""

from __future__ import annotations

import numpy as np
from numba import njit

@njit(cache=True)
def _solve_free(H: np.ndarray, g: np.ndarray, x: np.ndarray, state: np.ndarray, y: np.ndarray, L: np.ndarray) -> bool:
    """y_F = argmin over the free variables (state 0) with the others at x; y = x on W. False if H_FF is not
    positive definite (to rounding)."""
    n = H.shape[0]
    free = np.empty(n, np.int64)
    m = 0
    for i in range(n):
        if state[i] == 0:
            free[m] = i
            m += 1
    rhs = np.empty(m)
    for a in range(m):
        i = free[a]
        s = -g[i]
        for k in range(n):
            if state[k] != 0:
                s -= H[i, k] * x[k]
        rhs[a] = s
    for a in range(m):  # Cholesky H_FF = L Lᵀ
        for b in range(a + 1):
            s = H[free[a], free[b]]
            for c in range(b):
                s -= L[a, c] * L[b, c]
            if a == b:
                if not s > 0.0:
                    return False
                L[a, a] = np.sqrt(s)
            else:
                L[a, b] = s / L[b, b]
    for a in range(m):  # L z = rhs
        s = rhs[a]
        for c in range(a):
            s -= L[a, c] * rhs[c]
        rhs[a] = s / L[a, a]
    for a in range(m - 1, -1, -1):  # Lᵀ y = z
        s = rhs[a]
        for c in range(a + 1, m):
            s -= L[c, a] * rhs[c]
        rhs[a] = s / L[a, a]
    for i in range(n):
        y[i] = x[i]
    for a in range(m):
        y[free[a]] = rhs[a]
    return True


@njit(cache=True)
def solve_box_qp(H: np.ndarray, g: np.ndarray, lo: np.ndarray, hi: np.ndarray, x: np.ndarray, max_iter: int) -> int:
    """The minimiser into x (its start: any point, clipped into the box first). lo <= hi is required. Returns the
    number of iterations, -1 if max_iter was reached and -2 if H is not positive definite (x then holds a feasible
    point, not the minimiser)."""
    n = H.shape[0]
    state = np.zeros(n, np.int8)  # 0 free, -1 at lo, +1 at hi
    y = np.empty(n)
    L = np.empty((n, n))
    for i in range(n):
        x[i] = min(max(x[i], lo[i]), hi[i])
        if lo[i] == hi[i]:
            state[i] = -1
    scale = 1.0
    for i in range(n):
        scale = max(scale, abs(g[i]))
    tol = 1e-14 * scale  # a multiplier this close to 0 has the right sign
    for it in range(max_iter):
        if not _solve_free(H, g, x, state, y, L):
            return -2
        alpha, block, side = 1.0, -1, 0
        for i in range(n):
            if state[i] != 0:
                continue
            d = y[i] - x[i]
            if d < 0.0 and y[i] < lo[i]:
                a = (lo[i] - x[i]) / d
                if a < alpha:
                    alpha, block, side = a, i, -1
            elif d > 0.0 and y[i] > hi[i]:
                a = (hi[i] - x[i]) / d
                if a < alpha:
                    alpha, block, side = a, i, 1
        if block >= 0:  # a bound blocks the step: move to it, fix that variable there
            for i in range(n):
                if state[i] == 0:
                    x[i] = x[i] + alpha * (y[i] - x[i])
            x[block] = lo[block] if side < 0 else hi[block]
            state[block] = side
            continue
        for i in range(n):
            x[i] = y[i]
        worst, release = tol, -1
        for i in range(n):  # multipliers of W: the gradient must point out of the box
            if state[i] == 0 or lo[i] == hi[i]:
                continue
            grad = g[i]
            for k in range(n):
                grad += H[i, k] * x[k]
            violation = -grad if state[i] < 0 else grad
            if violation > worst:
                worst, release = violation, i
        if release < 0:
            return it + 1
        state[release] = 0
    return -1
