"""Tests of the compiled axis QP (controller/axis_qp_kernel.py).

Three independent judges of its answers:
  * the reference: axis_qp.py's CasADi Function with DAQP (`_build`), and its bounds Function `axis_bounds` and
    post-processing Function `axis_post`, both found inside that Function's graph (bounds bit-identical, dq equal
    to 1e-9 rad where DAQP's answer is accepted, or else the kernel proved exact, flags equal but near a threshold);
  * exact rational arithmetic (fractions, Bareiss elimination): a backward-error certificate. The QP, its data the
    given doubles, with the bounds moved by the kernel's own slacks and violations (~1e-17) so that its answer is
    exactly feasible, is solved exactly by the primal active-set method started at the kernel's answer; the kernel's
    dq must be within what rounding allows of that exact optimum (a first-order bound from the conditioning of the
    optimum's active constraints and reduced Hessian, ~1e-13 rad at working poses);
  * the KKT conditions in numpy (feasibility, normwise relative stationarity and complementarity, multiplier signs).
States: the bench trajectory (experiments/bench/qp.py `record`), its random states (`random_states`: uniform in the
joint ranges, near the column, many inside a zone), hypothesis-generated joint states (with edge values: limits,
margins, the wrist keep-out, q5 = ±0.0) and directions, hypothesis-found edge states kept as examples (exact
singularities), random Jacobians, and degenerate problems: dq = 0 the only feasible point, fixed variables,
rank-deficient equalities, the grip on a zone boundary. The distributions are printed (not asserted) by the tests
named *_report, and the timing by test_timing_report.
"""

from __future__ import annotations

import functools
import math
import timeit
from fractions import Fraction
from math import lcm
from typing import NamedTuple

import casadi as ca
import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from controller import axis_qp_kernel as K
from controller.axis_qp import AxisQpConfig, _build, qpsol_options
from controller.kinematics import Kinematics
from experiments.bench.qp import record, random_states

KIN = Kinematics()
Q_MIN, Q_MAX, QD_MAX = KIN.limits
CONFIGS = {
    "planar": AxisQpConfig(),
    "spatial": AxisQpConfig(planar=False),
    "planar_free": AxisQpConfig(hold_orientation=False),
    "spatial_free": AxisQpConfig(planar=False, hold_orientation=False),
}
N_TRAJECTORY = 2000
N_RANDOM = 1000
ACCEPT = 1e-6  # axis_qp.py's acceptance of a solver answer: violation and gap bound B
AGREE_RAD = 1e-9  # kernel vs accepted DAQP answers
NEAR_ACTIVE = 1e-7  # flags may differ where the constraint is this close to its 1e-8 threshold


# --- the reference and the kernel, built once per configuration ---


class Reference(NamedTuple):
    names: tuple[str, ...]
    step: ca.Function  # (P, x0, lam_x0, lam_g0) -> (dq, lam_x, lam_g, info, flags), DAQP
    bounds: ca.Function  # P -> (lbx, ubx, lbg, ubg)
    post: ca.Function  # (P, x, lam_x, lam_g) -> (info, flags)


@functools.cache
def reference(cfg: AxisQpConfig) -> Reference:
    names, step = _build(cfg, Q_MIN, Q_MAX, QD_MAX, (("daqp", qpsol_options("daqp")),))
    inner = {}
    for i in range(step.n_instructions()):
        if step.instruction_id(i) == ca.OP_CALL:
            f = step.instruction_MX(i).which_function()
            inner[f.name()] = f
    return Reference(names, step, inner["axis_bounds"], inner["axis_post"])


@functools.cache
def kernel(cfg: AxisQpConfig, enumerate_only: bool = False) -> K.AxisQpKernel:
    return K.AxisQpKernel(cfg, Q_MIN, Q_MAX, QD_MAX, enumerate_only=enumerate_only)


class Solution(NamedTuple):
    code: int  # the kernel's return code (0 for the reference)
    dq: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    info: np.ndarray
    flags: np.ndarray
    out: np.ndarray | None  # the kernel's whole output


def solve_kernel(cfg: AxisQpConfig, P: np.ndarray, enumerate_only: bool = False) -> Solution:
    kern = kernel(cfg, enumerate_only)
    out = np.full(K.N_OUT, np.nan)
    code = kern.solve_into(P, out)
    assert not np.isnan(out).any(), out  # every entry written
    L = kern.layout
    return Solution(code, out[L.dq], out[L.lam_x], out[L.lam_g], out[L.info], out[L.flags], out)


def solve_daqp(cfg: AxisQpConfig, P: np.ndarray) -> Solution:
    ref = reference(cfg)
    n_g = ref.step.size1_in(3)
    res = [np.array(v).ravel() for v in ref.step(P, np.zeros(6), np.zeros(6), np.zeros(n_g))]
    return Solution(0, *res, None)


def accepted(sol: Solution) -> bool:
    """axis_qp.py's acceptance test."""
    return bool(math.isfinite(sol.info[3]) and sol.info[4] <= ACCEPT and sol.info[6] <= ACCEPT)


def pack(q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """P = [q, J row-major, r, p_grip, p_shoulder] at joint state q."""
    s = KIN.compute(np.asarray(q, dtype=float))
    return np.concatenate([q, s.J_grip.ravel(), r, s.p_world_grip, s.p_world_shoulder])


@functools.cache
def trajectory_params() -> tuple[np.ndarray, ...]:
    return tuple(pack(s.q_rad, s.r) for s in record(KIN, N_TRAJECTORY))


@functools.cache
def _random_params() -> tuple[np.ndarray, ...]:
    return tuple(pack(s.q_rad, s.r) for s in random_states(KIN, N_RANDOM, AxisQpConfig(), seed=11))


def random_params(cfg: AxisQpConfig) -> tuple[np.ndarray, ...]:
    """The bench's random states (they depend on the configuration only through its column radius, the default)."""
    assert cfg.column_radius_m == AxisQpConfig().column_radius_m
    return _random_params()


# --- an independent statement of the QP (numpy, from P and the bounds) ---


class QpData(NamedTuple):
    J_p: np.ndarray  # (3, 6)
    r_hat: np.ndarray  # (3,)
    normals: np.ndarray  # (n_rows, 3) the rows' unit normals (zones, r_hat), the doubles the graphs compute
    G: np.ndarray  # (n_g, 6) rows of g: equalities, then n_rᵀ J_p
    n_eq: int
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray


def qp_data(cfg: AxisQpConfig, P: np.ndarray, lbx: np.ndarray, ubx: np.ndarray, lbg: np.ndarray,
            ubg: np.ndarray) -> QpData:
    """The QP at P (module docstring of axis_qp.py) with the given bounds. Normals in the graphs' order of operations
    (Python floats: IEEE like CasADi's SX), so the exact certificate uses the same data as the solvers."""
    J = P[6:42].reshape(6, 6)
    J_p, J_w = J[:3], J[3:]
    rx, ry, rz = (float(v) for v in P[42:45])
    if cfg.planar:
        r_norm = math.sqrt(rx * rx + ry * ry)
        r_hat = (rx / r_norm, ry / r_norm, 0.0)
    else:
        r_norm = math.sqrt((rx * rx + ry * ry) + rz * rz)
        r_hat = (rx / r_norm, ry / r_norm, rz / r_norm)
    pe0, pe1, pe2 = (float(v) for v in P[45:48])
    rho_safe = max(math.sqrt(pe0 * pe0 + pe1 * pe1), 1e-9)
    normals = [(pe0 / rho_safe, pe1 / rho_safe, 0.0)]
    if not cfg.planar:
        normals.append((0.0, 0.0, 1.0))
    dx, dy, dz = pe0 - float(P[48]), pe1 - float(P[49]), pe2 - float(P[50])
    d_safe = max(math.sqrt((dx * dx + dy * dy) + dz * dz), 1e-9)
    normals += [(-(dx / d_safe), -(dy / d_safe), -(dz / d_safe)), r_hat]
    N = np.array(normals)
    eq = ([J_w] if cfg.hold_orientation else []) + ([J_p[2:3]] if cfg.planar else [])
    G = np.vstack(eq + [N @ J_p])
    return QpData(J_p, np.array(r_hat), N, G, sum(len(e) for e in eq), lbx, ubx, lbg, ubg)


def cost(cfg: AxisQpConfig, D: QpData, x: np.ndarray) -> float:
    """|J_p x / delta - r_hat|² + mu |x|²."""
    return float(np.sum((D.J_p @ x / cfg.step_m - D.r_hat) ** 2) + cfg.mu * x @ x)


def data_of(cfg: AxisQpConfig, P: np.ndarray) -> QpData:
    """The QP with the reference's own bounds."""
    lbx, ubx, lbg, ubg = (np.array(v).ravel() for v in reference(cfg).bounds(P))
    return qp_data(cfg, P, lbx, ubx, lbg, ubg)


class Kkt(NamedTuple):
    violation: float  # worst bound or row violation [rad] / [m]
    stationarity: float  # |grad f + lam_x + Gᵀ lam_g|_inf / max(|grad f(0)|, 1, |grad f| + |lam_x| + |Gᵀ| |lam_g|)
    complementarity: float  # max |lam| * slack / max(|grad f(0)|, 1, |lam| (|a| |x| + |bound|))
    wrong_signs: float  # largest multiplier with the wrong sign or on an inactive bound, same scale


def kkt(cfg: AxisQpConfig, D: QpData, x: np.ndarray, lam_x: np.ndarray, lam_g: np.ndarray,
        active_tol: float = 1e-12) -> Kkt:
    """The KKT conditions of (x, lam_x, lam_g) with CasADi's signs (> 0 on an upper bound, < 0 on a lower one)."""
    g = D.G @ x
    violation = max(0.0, *(D.lbx - x), *(x - D.ubx), *(D.lbg - g), *(g - D.ubg))
    grad = 2.0 * D.J_p.T @ (D.J_p @ x / cfg.step_m - D.r_hat) / cfg.step_m + 2.0 * cfg.mu * x
    scale = max(1.0, float(np.abs(2.0 * D.J_p.T @ D.r_hat / cfg.step_m).max()))
    # normwise relative residual (backward error): relative to |grad| + |lam_x| + |Gᵀ| |lam_g| (rounding is
    # proportional to them: multipliers reach 1e7 where E is nearly rank-deficient), at least the gradient's scale
    G_norm = float(np.abs(D.G).sum(axis=1).max())  # |G|_inf
    terms = max(scale, float(np.abs(grad).max() + np.abs(lam_x).max() + G_norm * np.abs(lam_g).max()))
    stationarity = float(np.abs(grad + lam_x + D.G.T @ lam_g).max()) / terms
    slack_lo, slack_hi, row_slack, lam_in = x - D.lbx, D.ubx - x, (g - D.lbg)[D.n_eq:], lam_g[D.n_eq:]
    # normwise relative too: lam slack against max(scale, |lam| (|a| |x| + |bound|)), slack's rounding ~eps of that
    bound_max = max(np.abs(D.lbx).max(), np.abs(D.ubx).max(), np.abs(D.lbg).max())
    size = float(max(np.abs(lam_x).max(), np.abs(lam_in).max(initial=0.0)) * (G_norm * np.abs(x).max() + bound_max))
    complementarity = max(
        float(np.max(np.maximum(lam_x, 0.0) * np.abs(slack_hi))),
        float(np.max(np.maximum(-lam_x, 0.0) * np.abs(slack_lo))),
        float(np.max(np.abs(lam_in) * np.abs(row_slack), initial=0.0)),
    ) / max(scale, size)
    wrong = [0.0]
    wrong += [abs(lam) for lam, lo, hi in zip(lam_x, slack_lo, slack_hi)
              if (lam > 0.0 and hi > active_tol) or (lam < 0.0 and lo > active_tol)]
    wrong += [abs(lam) for lam, sl in zip(lam_in, row_slack) if lam > 0.0 or (lam < 0.0 and sl > active_tol)]
    return Kkt(violation, stationarity, complementarity, max(wrong) / scale)


def violation_allowance(D: QpData, s: Solution) -> float:
    """The violation [rad or m] the kernel's answer may show: 1e-12, plus the rounding of a solve on its final working
    set (DIAG_ROUNDING |dq| |a|; DIAG_ROUNDING ~2e-14 unless constraints in it are nearly parallel or nearly implied by
    the equalities), plus what dropping constraints implied by the equalities allows (DROP_TOL |a| |dq|)."""
    a_max = max(1.0, float(np.abs(D.G).sum(axis=1).max()))
    return 1e-12 + (float(s.out[K.OUT_DIAG + K.DIAG_ROUNDING]) + K.DROP_TOL) * float(np.linalg.norm(s.dq)) * a_max


def assert_kkt(cfg: AxisQpConfig, D: QpData, s: Solution) -> Kkt:
    """The kernel's answer satisfies the KKT conditions to rounding: violations within violation_allowance,
    stationarity and complementarity to max(1e-12, DIAG_ROUNDING) relative (the multipliers of a nearly dependent
    active set are that ill-conditioned: in dq they are the reduced ones times kappa)."""
    rounding = float(s.out[K.OUT_DIAG + K.DIAG_ROUNDING])
    violation_tol = violation_allowance(D, s)
    relative_tol = max(1e-12, rounding)
    r = kkt(cfg, D, s.dq, s.lam_x, s.lam_g, active_tol=violation_tol)
    assert r.violation <= violation_tol, (r, violation_tol)
    assert r.stationarity <= relative_tol and r.complementarity <= relative_tol, (r, relative_tol)
    assert r.wrong_signs == 0.0, r
    return r


# --- exact rational certificate ---


def _solve_exact(A: list[list[Fraction]], b: list[Fraction]) -> list[Fraction] | None:
    """A x = b exactly (consistent singular systems: free unknowns 0); None if inconsistent. Rows scaled to
    integers, then Bareiss's fraction-free elimination (Bareiss 1968), back substitution in fractions."""
    M = []
    for row, bb in zip(A, b):
        den = 1
        for v in (*row, bb):
            den = lcm(den, v.denominator)
        M.append([v.numerator * (den // v.denominator) for v in (*row, bb)])
    n, n_cols = len(M), len(M[0]) - 1
    prev, r, pivots = 1, 0, []
    for c in range(n_cols):
        p = next((i for i in range(r, n) if M[i][c] != 0), None)
        if p is None:
            continue
        M[r], M[p] = M[p], M[r]
        piv, Mr = M[r][c], M[r]
        for i in range(r + 1, n):
            Mi, mic = M[i], M[i][c]
            for j in range(c + 1, n_cols + 1):
                Mi[j] = (Mi[j] * piv - mic * Mr[j]) // prev
            Mi[c] = 0
        prev = piv
        pivots.append(c)
        r += 1
        if r == n:
            break
    if any(M[i][n_cols] != 0 for i in range(r, n)):
        return None
    x = [Fraction(0)] * n_cols
    for i in range(r - 1, -1, -1):
        c = pivots[i]
        s = Fraction(M[i][n_cols])
        for j in range(c + 1, n_cols):
            if M[i][j] and x[j]:
                s -= M[i][j] * x[j]
        x[c] = s / M[i][c]
    return x


class Exact(NamedTuple):
    dq: np.ndarray  # the exact optimum of the perturbed QP, rounded
    mask: int  # its working set (bits as DIAG_WORKING_SET)
    changes: int  # working-set changes from the kernel's to the exact one (0 unless degenerate)
    perturbation: float  # the largest move of a bound (or equality right-hand side) [rad] or [m]
    bound: float  # first-order bound on a backward-stable solver's forward error [rad], on the kernel's working set
    #               and on the exact one (the larger)
    ratio: float = math.nan  # |dq_kernel - dq| / bound (set by assert_exact)


class ExactQp(NamedTuple):
    """The QP with doubles as exact rationals: f/2 = ½ xᵀ H x + hᵀ x + const, E x = e, a_tᵀ x >= d_t."""

    H: list[list[Fraction]]
    h: list[Fraction]
    E: list[list[Fraction]]
    e: list[Fraction]
    constraints: list[tuple[list[Fraction], Fraction]]  # numbered t as DIAG_WORKING_SET


def exact_qp(cfg: AxisQpConfig, D: QpData) -> ExactQp:
    Fr = Fraction
    J_p = [[Fr(float(v)) for v in row] for row in D.J_p]
    r_hat = [Fr(float(v)) for v in D.r_hat]
    delta, mu = Fr(cfg.step_m), Fr(cfg.mu)
    H = [[sum(J_p[i][a] * J_p[i][b] for i in range(3)) / delta**2 + (mu if a == b else 0) for b in range(6)]
         for a in range(6)]
    h = [-sum(J_p[i][a] * r_hat[i] for i in range(3)) / delta for a in range(6)]
    E = [[Fr(float(v)) for v in D.G[i]] for i in range(D.n_eq)]
    constraints = []
    for j in range(6):
        e = [Fr(int(b == j)) for b in range(6)]
        constraints.append((e, Fr(float(D.lbx[j]))))
        constraints.append(([-v for v in e], -Fr(float(D.ubx[j]))))
    for r, n in enumerate(D.normals):  # rows n_rᵀ J_p, exactly from the double normals
        n = [Fr(float(v)) for v in n]
        constraints.append(([sum(J_p[i][b] * n[i] for i in range(3)) for b in range(6)], Fr(float(D.lbg[D.n_eq + r]))))
    return ExactQp(H, h, E, [Fr(0)] * len(E), constraints)


def _dot(a: list[Fraction], x: list[Fraction]) -> Fraction:
    return sum((ai * xi for ai, xi in zip(a, x)), Fraction(0))


def exact_eqp(Q: ExactQp, W: list[int]) -> tuple[list[Fraction], list[Fraction]] | None:
    """(x, y): the minimiser of f on {E x = e, a_tᵀ x = d_t, t in W} and the multipliers of W (None: inconsistent;
    a consistent singular system gives one of its solutions, x being unique)."""
    A_act = Q.E + [Q.constraints[t][0] for t in W]
    n_a = len(A_act)
    A = [Q.H[a] + [-A_act[i][a] for i in range(n_a)] for a in range(6)]  # H x - A_actᵀ y = -h
    A += [A_act[i] + [Fraction(0)] * n_a for i in range(n_a)]  # A_act x = (e, d_W)
    sol = _solve_exact(A, [-v for v in Q.h] + list(Q.e) + [Q.constraints[t][1] for t in W])
    return None if sol is None else (sol[:6], sol[6 + len(Q.E):])


def exact_active_set(Q: ExactQp, x: list[Fraction], W: list[int]) -> tuple[list[Fraction], list[int], int]:
    """The primal active-set method (Nocedal & Wright, Algorithm 16.3) in exact arithmetic from a feasible x with the
    constraints W active at it: a constraint dependent on the working set cannot block (aᵀp = 0 exactly), ties go to
    the lowest index, the most negative multiplier leaves. Returns the optimum, its working set and the number of
    working-set changes."""
    W, changes = list(W), 0
    for _ in range(100):
        sol = exact_eqp(Q, W)
        assert sol is not None, "inconsistent working set"
        x_star, y = sol
        p = [xs - xi for xs, xi in zip(x_star, x)]
        if not any(p):
            if all(v >= 0 for v in y):
                return x, W, changes
            W.pop(min(range(len(y)), key=lambda i: y[i]))
            changes += 1
            continue
        alpha, block = Fraction(1), None
        for t, (a, d) in enumerate(Q.constraints):
            ap = _dot(a, p)
            if t not in W and ap < 0:
                step = (d - _dot(a, x)) / ap
                if step < alpha:
                    alpha, block = step, t
        x = [xi + alpha * pi for xi, pi in zip(x, p)]
        if block is None:  # at the subproblem's minimiser: decided by the multipliers at the next pass
            continue
        W.append(block)
        changes += 1
    raise AssertionError("the exact active set did not end")


def exact_optimum(cfg: AxisQpConfig, D: QpData, dq: np.ndarray, mask: int) -> Exact:
    """A backward-error certificate for the kernel's answer (dq, working set `mask`, bits as DIAG_WORKING_SET).

    The QP is taken with its data as exact rationals (the given doubles: J, r_hat, normals, bounds, delta, mu), and
    its bounds moved as little as makes dq exactly feasible with its working set exactly active: d_t := a_tᵀ dq on
    the working set (its slacks, ~rounding), d_t := min(d_t, a_tᵀ dq) elsewhere (its violations, ~rounding; this
    also covers the constraints the kernel drops as implied by the equalities, |Zᵀ a| <= DROP_TOL |a|), and E x = E dq
    (~rounding). The exact optimum of that QP is found by the exact active-set method from (dq, W); `perturbation` is
    the largest move, `bound` what rounding allows between dq and that optimum (forward_error_bound)."""
    Q = exact_qp(cfg, D)
    x = [Fraction(float(v)) for v in dq]
    W = [t for t in range(len(Q.constraints)) if (mask >> t) & 1]
    moved = []
    constraints = []
    for t, (a, d) in enumerate(Q.constraints):
        value = _dot(a, x)
        d_new = value if t in W else min(d, value)
        moved.append(abs(float(d_new - d)))
        constraints.append((a, d_new))
    e = [_dot(row, x) for row in Q.E]
    moved += [abs(float(v)) for v in e]
    Q = Q._replace(constraints=constraints, e=e)
    x_opt, W_opt, changes = exact_active_set(Q, x, W)
    x_float = np.array([float(v) for v in x_opt])

    def rows_of(W: list[int]) -> np.ndarray:
        return np.array([[float(v) for v in Q.constraints[t][0]] for t in W]).reshape(-1, 6)

    bound = max(forward_error_bound(cfg, D, x_float, rows_of(W)), forward_error_bound(cfg, D, x_float, rows_of(W_opt)))
    return Exact(x_float, sum(1 << t for t in W_opt), changes, max(moved, default=0.0), bound)


def forward_error_bound(cfg: AxisQpConfig, D: QpData, x: np.ndarray, rows: np.ndarray) -> float:
    """First-order perturbation bound on |x_computed - x*| for a backward-stable solve (backward error 100 eps: sums
    of ~10 terms through ~10 stages) of the optimum's equality-constrained problem min f s.t. A x = b, A = [E; active
    rows] (rows normalised, condition kappa_A), H the Hessian of f/2, lam_min the smallest eigenvalue of the reduced
    Hessian Zᵀ H Z on null(A):  100 eps (1 + kappa_A) (|x| + (|H| |x| + |h|) / lam_min)  (the range-space part moves
    with A, the null-space part with the rotation of null(A), ~eps kappa_A, acting on the gradient). lam_min is mu in
    directions J_p does not see (no orientation hold, or the wrist singularity q5 = 0), and kappa_A is large where an
    active bound acts on a quantity the equalities almost fix: there the optimum itself is that sensitive."""
    eps = np.finfo(float).eps
    H = D.J_p.T @ D.J_p / cfg.step_m**2 + cfg.mu * np.eye(6)
    h = D.J_p.T @ D.r_hat / cfg.step_m
    A = np.vstack([D.G[:D.n_eq], rows])
    x_norm = float(np.linalg.norm(x))
    kappa_A, Zw = 1.0, np.eye(6)
    if len(A):
        A = A / np.maximum(np.linalg.norm(A, axis=1, keepdims=True), 1e-300)
        _, sv, Vt = np.linalg.svd(A)
        rank = int(np.sum(sv > 45 * eps * sv[0])) if sv[0] > 0 else 0  # below: dependent to rounding
        kappa_A = sv[0] / sv[rank - 1] if rank else 1.0
        Zw = Vt[rank:].T
    inner = x_norm
    if Zw.shape[1]:
        inner += (np.linalg.norm(H, 2) * x_norm + np.linalg.norm(h)) / float(np.linalg.eigvalsh(Zw.T @ H @ Zw).min())
    return 100.0 * eps * (1.0 + kappa_A) * inner


def assert_exact(cfg: AxisQpConfig, D: QpData, s: Solution) -> Exact:
    """The kernel's dq is, to within a backward-stable solver's rounding (forward_error_bound), the exact optimum of
    the QP with its bounds moved by at most violation_allowance (exact_optimum). Returns the certificate, with the
    ratio error / bound."""
    ex = exact_optimum(cfg, D, s.dq, int(s.out[K.OUT_DIAG + K.DIAG_WORKING_SET]))
    allowed = violation_allowance(D, s)
    assert ex.perturbation <= allowed, (ex.perturbation, allowed)
    err = float(np.abs(s.dq - ex.dq).max())
    assert err <= ex.bound, (err, ex.bound, s.dq, ex.dq)
    return ex._replace(ratio=err / ex.bound if ex.bound > 0 else 0.0)


# --- flags ---


def flag_margins(cfg: AxisQpConfig, D: QpData, P: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The quantity each of `_build`'s flags compares with 1e-8 (<= 1e-8: active), in the flags' order."""
    k = kernel(cfg).constants
    q = P[:6]
    lo, hi, step = k[K.CONST_LO_MARGIN:][:6], k[K.CONST_HI_MARGIN:][:6], k[K.CONST_STEP:][:6]
    out = []
    for i in range(6):
        out += [x[i] - min(lo[i] - q[i], 0.0), max(hi[i] - q[i], 0.0) - x[i], min(x[i] + step[i], step[i] - x[i])]
    q5 = q[4]
    out.append(x[4] - min(cfg.q5_min_rad - q5, 0.0) if q5 >= 0.0 else max(-cfg.q5_min_rad - q5, 0.0) - x[4])
    g = D.G @ x
    out += list(g[D.n_eq:] - D.lbg[D.n_eq:])
    return np.array(out)


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    a, b = np.ascontiguousarray(a, dtype=float), np.ascontiguousarray(b, dtype=float)
    return a.shape == b.shape and np.array_equal(a.view(np.int64), b.view(np.int64))


# --- comparison with the reference on one state ---


class Comparison(NamedTuple):
    accepted: bool  # DAQP's answer passes axis_qp.py's acceptance test
    dq_diff: float  # max |dq_kernel - dq_daqp| [rad]
    exact_err: float | None  # |dq_kernel - dq_exact| when certified (disagreement or asked for), else None
    exact_ratio: float | None  # that error / forward_error_bound
    kkt: Kkt
    gap: float  # the kernel's B
    lam_diff: float  # max |lam_kernel - lam_daqp| / (1 + |lam_daqp|) over lam_x, lam_g
    flags_equal: bool
    rounding: float  # the kernel's DIAG_ROUNDING
    uncertified: bool = False  # the kernel said NOT_CERTIFIED (edge states only)


HUGE_MULTIPLIER = 1e8  # above it B (rounding ~ eps |lam| in its residual) cannot reach 1e-6 for any solver


def compare(cfg: AxisQpConfig, P: np.ndarray, certify: bool = False, edge: bool = False) -> Comparison:
    """Kernel vs DAQP on P: the kernel must answer (code OK, KKT to rounding); where DAQP's answer is accepted the
    two steps agree to AGREE_RAD, or else the exact certificate proves the kernel right; flags agree except where a
    constraint is within NEAR_ACTIVE of its threshold for either answer. On edge states (`edge`: exact singularities
    from hypothesis) the kernel may say NOT_CERTIFIED, but only with multipliers above HUGE_MULTIPLIER (a bound on a
    quantity the equalities almost fix) and a feasible point."""
    ks, ds = solve_kernel(cfg, P), solve_daqp(cfg, P)
    D = data_of(cfg, P)
    uncertified = edge and ks.code == K.NOT_CERTIFIED
    assert ks.code == K.OK or uncertified, (ks.code, ks.out[K.OUT_DIAG:])
    if uncertified:  # reported, with its reason: then the point is feasible, for diagnosis only (module docstring)
        assert max(np.abs(ks.lam_x).max(), np.abs(ks.lam_g).max()) >= HUGE_MULTIPLIER, (ks.lam_x, ks.lam_g)
        assert kkt(cfg, D, ks.dq, ks.lam_x, ks.lam_g).violation <= violation_allowance(D, ks)
        return Comparison(accepted(ds), float(np.abs(ks.dq - ds.dq).max()), None, None,
                          kkt(cfg, D, ks.dq, ks.lam_x, ks.lam_g), float(ks.info[6]), math.nan, False, math.nan, True)
    assert same_bits(ks.out[kernel(cfg).layout.lbx], D.lbx) and same_bits(ks.out[kernel(cfg).layout.ubx], D.ubx)
    assert same_bits(ks.out[kernel(cfg).layout.lbg], D.lbg) and same_bits(ks.out[kernel(cfg).layout.ubg], D.ubg)
    r = assert_kkt(cfg, D, ks)
    ok = accepted(ds)
    diff = float(np.abs(ks.dq - ds.dq).max())
    ex = assert_exact(cfg, D, ks) if certify or (ok and diff > AGREE_RAD) else None
    exact_err = None if ex is None else float(np.abs(ks.dq - ex.dq).max())
    lam_diff = float(max(np.abs(ks.lam_x - ds.lam_x).max() / (1.0 + np.abs(ds.lam_x).max()),
                         np.abs(ks.lam_g - ds.lam_g).max() / (1.0 + np.abs(ds.lam_g).max())))
    flags_equal = bool(np.array_equal(ks.flags, ds.flags))
    if ok and not flags_equal:
        near = np.minimum(flag_margins(cfg, D, P, ks.dq), flag_margins(cfg, D, P, ds.dq)) <= 1e-8 + NEAR_ACTIVE
        assert np.all((ks.flags == ds.flags) | near), (reference(cfg).names, ks.flags, ds.flags)
    ratio = None if ex is None else ex.ratio
    rounding = float(ks.out[K.OUT_DIAG + K.DIAG_ROUNDING])
    return Comparison(ok, diff, exact_err, ratio, r, float(ks.info[6]), lam_diff, flags_equal, rounding)


def percentiles(values: list[float]) -> str:
    if not values:
        return "-"
    v = np.array(values)
    return "p50 {:.1e}  p99 {:.1e}  max {:.1e}".format(*np.percentile(v, [50, 99, 100]))


# --- strategies ---

SPAN = Q_MAX - Q_MIN
MARGIN = AxisQpConfig().margin_rad
Q5_MIN = AxisQpConfig().q5_min_rad


def joint_values(j: int) -> st.SearchStrategy[float]:
    """Joint j anywhere in its range, or on an edge: a limit, a margin (and the next doubles), the wrist keep-out."""
    lo, hi = float(Q_MIN[j]), float(Q_MAX[j])
    edges = [lo, hi, lo + MARGIN, hi - MARGIN, float(np.nextafter(lo + MARGIN, -np.inf)),
             float(np.nextafter(hi - MARGIN, np.inf)), lo + 0.5 * MARGIN, hi - 0.5 * MARGIN]
    if j == 4:
        edges += [0.0, -0.0, Q5_MIN, -Q5_MIN, float(np.nextafter(Q5_MIN, 0.0)), float(np.nextafter(-Q5_MIN, 0.0)),
                  0.5 * Q5_MIN, -0.5 * Q5_MIN]
    return st.one_of(st.floats(lo, hi), st.sampled_from(edges))


joint_states = st.tuples(*(joint_values(j) for j in range(6))).map(np.array)
directions = st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3).map(np.array).filter(
    lambda r: math.hypot(r[0], r[1]) > 1e-3)
config_keys = st.sampled_from(sorted(CONFIGS))


# ---------------------------------------------------------------------------------------------------------------
# Tests
# ---------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("key", sorted(CONFIGS))
def test_names_and_layout_match_the_reference(key: str) -> None:
    cfg = CONFIGS[key]
    ref, kern = reference(cfg), kernel(cfg)
    assert kern.names == ref.names
    assert kern.layout.n_g == ref.step.size1_in(3) == ref.step.size1_out(2)
    assert kern.layout.n_flags == ref.step.size1_out(4) == len(ref.names)
    assert ref.step.size1_out(3) == K.N_INFO
    assert kern.constants.shape == (K.N_CONST,) and K.N_OUT == K.OUT_DIAG + K.N_DIAG


@pytest.mark.parametrize("key", sorted(CONFIGS))
def test_bounds_are_bit_identical_on_the_bench_states(key: str) -> None:
    cfg = CONFIGS[key]
    L = kernel(cfg).layout
    for P in trajectory_params() + random_params(cfg):
        s = solve_kernel(cfg, P)
        for got, want in zip((L.lbx, L.ubx, L.lbg, L.ubg), reference(cfg).bounds(P)):
            assert same_bits(s.out[got], np.array(want).ravel()), (P[:6], s.out[got], want)


@given(joint_states, directions, config_keys,
       st.sampled_from(["kinematics", "on the column", "on the reach sphere", "on the floor", "random point"]),
       st.floats(-1.0, 1.0))
@settings(max_examples=400, deadline=None)
def test_bounds_are_bit_identical_on_edge_values(q, r, key, where, t) -> None:
    """Joints on their margins and limits, q5 = ±0.0 or on the keep-out, the grip exactly on a zone boundary (the
    slack is then ±0.0, where fmin's tie rule decides the sign of the bound)."""
    cfg = CONFIGS[key]
    P = pack(q, r)
    if where == "on the column":
        P[45:48] = (cfg.column_radius_m, 0.0, 0.4) if t >= 0 else (0.0, -cfg.column_radius_m, 0.4)
    elif where == "on the reach sphere":
        P[48:51] = 0.0
        P[45:48] = (cfg.reach_radius_m, 0.0, 0.0)
    elif where == "on the floor":
        P[47] = cfg.z_min_m
    elif where == "random point":
        P[45:51] = t * np.array([0.3, -0.7, 0.5, 0.1, 0.2, -0.4])
    out = np.zeros(K.N_OUT)
    K.bounds_into(P, kernel(cfg).constants, out)
    L = kernel(cfg).layout
    for got, want in zip((L.lbx, L.ubx, L.lbg, L.ubg), reference(cfg).bounds(P)):
        assert same_bits(out[got], np.array(want).ravel()), (where, out[got], want)


@pytest.mark.parametrize("key", sorted(CONFIGS))
def test_matches_daqp_on_the_bench_states_report(key: str, capsys: pytest.CaptureFixture) -> None:
    """Every state: the kernel answers, to rounding (KKT); where DAQP's answer is accepted, dq agrees to 1e-9 rad or
    the disagreement is DAQP's (exact certificate of the kernel). Prints the distributions."""
    cfg = CONFIGS[key]
    rows = [compare(cfg, P) for P in trajectory_params() + random_params(cfg)]
    acc = [c for c in rows if c.accepted]
    disagree = [c for c in acc if c.dq_diff > AGREE_RAD]
    assert len(acc) >= 0.95 * len(rows)
    assert all(c.exact_err is not None for c in disagree)  # certified (assert_exact) inside compare
    with capsys.disabled():
        print(f"\n[{key}] {len(rows)} states, DAQP accepted {len(acc)}; disagreements > {AGREE_RAD:g} rad: "
              f"{len(disagree)} (all: the kernel certified exact, max error "
              f"{max([c.exact_err for c in disagree], default=0.0):.1e} rad)")
        print(f"[{key}]   max|dq_kernel - dq_daqp| (accepted): {percentiles([c.dq_diff for c in acc])}")
        print(f"[{key}]   kernel KKT stationarity (relative):  {percentiles([c.kkt.stationarity for c in rows])}")
        print(f"[{key}]   kernel violation [rad or m]:         {percentiles([c.kkt.violation for c in rows])}")
        print(f"[{key}]   kernel gap bound B:                  {percentiles([c.gap for c in rows])}")
        print(f"[{key}]   multipliers vs DAQP (relative, accepted and agreeing): "
              f"{percentiles([c.lam_diff for c in acc if c.dq_diff <= AGREE_RAD])}")
        print(f"[{key}]   flags differ (near-active only): {sum(not c.flags_equal for c in acc)}")
        print(f"[{key}]   kernel DIAG_ROUNDING (solve accuracy): {percentiles([c.rounding for c in rows])}")


# States hypothesis found while the kernel was written (exact singularities, joints on their limits): kept as examples.
EDGE_STATES = [
    ((0.0, 0.0, 0.0, 0.0, 2.00713, -1.0), (0.0, 1.0, 0.0), "planar"),  # q5 on its limit, fixed by the equalities
    ((0.0, 0.0, 0.0, 0.0, 0.0, 0.5), (0.0, 1.0, 0.0), "planar"),  # wrist singular: q4, q6 aligned
    ((0.0, 0.0, 0.0, 1.5708, 0.0, 0.0), (1.0, 1.0, 0.0), "planar"),  # E nearly rank-deficient: multipliers 2e7
    ((0.0, 0.0, 0.0, 1.5708, 0.0, 0.0), (0.0, 1.0, 0.0), "planar"),
    ((1.0, -1.5, 0.0, 0.0, 1.0, 0.0), (0.0, 1.0, 0.0), "planar"),
    ((3.0, 0.015625, 0.0, 0.0, 0.0, 0.0), (1.0, 0.0, 0.0), "planar"),
    ((0.0, 0.0, 0.0, 1.0, 1.192092896e-07, -6.9375), (1.0, 0.0, 0.0), "planar"),  # |Zᵀ e_5| ~ 1e-7
    ((1.0, 1.192092896e-07, 0.0, 0.0, 0.0, 0.0), (0.0, -1.0, 0.0), "planar"),
    ((1.0, 1.192092896e-07, 0.0, 1.0, 0.0, -6.9375), (1.0, 0.0, 0.0), "planar"),
    ((3.125, 0.015625, -4.0, 1.192092896e-07, 0.0, 0.0), (1.0, 0.0, 0.0), "planar"),  # multipliers 3e9
    ((3.125, 1.192092896e-07, -4.0, 1.192092896e-07, 0.0, 0.0), (1.0, 0.0, 0.0), "planar"),
    ((-3.125, 0.0, 0.0, 0.0, -5.960464477539063e-08, -6.9375), (-1.0, 0.0, 0.0), "planar"),  # dq1 ~ -dq6 / 1e7
    ((0.0, -1.5708, 0.0, -0.75, -1.1125369292536007e-308, -6.9375), (0.0, -1.0, 0.0), "planar"),  # |Zᵀ e_2| ~ 1e-11
    # arm straight down along the column axis, q2 and q3 on their limits: near-parallel relaxed constraints
    ((0.0, -1.5708, -4.01426, 3.4375, 6.103515625e-05, 0.0), (0.0, -1.0, 0.0), "planar_free"),
    ((0.0, -1.5703125, -4.01171875, 3.1875, 6.103515625e-05, 0.0), (0.5, -1.0, 0.0), "planar_free"),
    ((0.0, -1.5703125, -4.01171875, 3.1875, 0.0078125, 0.0), (0.0, -1.0, 0.0), "planar_free"),
    ((0.0, -1.5703125, -4.01171875, 3.1875, 0.03125, 6.9375), (0.0, -1.0, 0.0), "planar_free"),
    ((0.0, -1.5703125, -4.01171875, 3.25, 0.00390625, 0.0), (0.0, -1.0, 0.0), "planar_free"),
    ((0.0, -1.5708, -4.01426, -3.447026768700142, 6.103515625e-05, 6.98132), (0.0, -1.0, 0.0), "planar_free"),
    ((0.0, -1.5703125, -4.01171875, 3.25, 6.103515625e-05, 0.0), (0.25, -1.0, 0.0), "planar_free"),
    ((0.0, -1.5703125, -4.01171875, 3.25, 6.103515625e-05, 0.0), (0.0, -1.0, 0.0), "planar_free"),
    ((0.0, -1.5703125, -4.0, -3.4375, 6.103515625e-05, 0.0), (0.0, -1.0, 0.0), "planar_free"),
    ((0.0, -1.5, -4.0, -3.4375, 0.015625, 0.0), (0.0, -1.0, 0.0), "planar_free"),
    ((2.0, 1.875, 0.8125, 3.484375, -1e-05, 0.0), (0.0, 1.0, 0.0), "planar_free"),  # a wedge of angle 4e-11 at dq = 0
    # test_axis_qp.py's DAQP_SHORT_OF_BOUND (in its limits, here the model's)
    (tuple(Q_MIN + np.array([0.875, 0.0, 0.171875, 0.875, 0.0, 1.0]) * (Q_MAX - Q_MIN)), (-1.0, 0.0, 0.0), "planar"),
]


def _with_examples(test):
    for q, r, key in EDGE_STATES:
        test = example(q=np.array(q), r=np.array(r), key=key)(test)
    return test


@_with_examples
@given(joint_states, directions, config_keys)
@settings(max_examples=200, deadline=None)
def test_matches_daqp_and_is_exact_on_hypothesis_states(q, r, key) -> None:
    cfg = CONFIGS[key]
    compare(cfg, pack(q, r), certify=True, edge=True)


@pytest.mark.parametrize("key", sorted(CONFIGS))
def test_exact_certificate_on_bench_states_report(key: str, capsys: pytest.CaptureFixture) -> None:
    """The exact optimum (rational arithmetic, from the kernel's working set) and the kernel's dq within a
    backward-stable solver's rounding of it. Prints the errors, their ratio to the bound, and how often the exact
    working set differed from the kernel's (degenerate vertices, constraints active to ~1e-30)."""
    cfg = CONFIGS[key]
    errors, ratios, changed, perturbed = [], [], 0, []  # perturbed: the bounds' moves [rad] / [m]
    states = trajectory_params()[::40] + random_params(cfg)[::8]
    for P in states:
        s = solve_kernel(cfg, P)
        ex = assert_exact(cfg, data_of(cfg, P), s)
        errors.append(float(np.abs(s.dq - ex.dq).max()))
        ratios.append(ex.ratio)
        changed += ex.changes > 0
        perturbed.append(ex.perturbation)
    with capsys.disabled():
        print(f"\n[{key}] exact certificate, {len(states)} states: |dq_kernel - dq_exact| {percentiles(errors)}; "
              f"ratio to the rounding bound {percentiles(ratios)}; bounds moved by {percentiles(perturbed)}; exact "
              f"working set differs on {changed}")


@pytest.mark.parametrize("key", sorted(CONFIGS))
def test_post_processing_matches_the_reference_graph(key: str) -> None:
    """info and flags of the kernel's answer as `_build`'s own post-processing Function computes them."""
    cfg = CONFIGS[key]
    for P in random_params(cfg)[::5]:
        s = solve_kernel(cfg, P)
        info, flags = (np.array(v).ravel() for v in reference(cfg).post(P, s.dq, s.lam_x, s.lam_g))
        assert np.array_equal(flags, s.flags)
        np.testing.assert_allclose(s.info[:6], info[:6], rtol=1e-12, atol=1e-15)
        assert abs(s.info[6] - info[6]) <= 1e-12 * (1.0 + abs(info[6]))


@given(st.integers(0, 2**32 - 1), config_keys, st.sampled_from(["full rank", "rank-deficient J_w", "J_w = 0"]))
@settings(max_examples=200, deadline=None)
def test_kkt_on_random_problems(seed: int, key: str, kind: str) -> None:
    """Random Jacobians, grip points (zones active, relaxed or far) and joint states: KKT to rounding, exact."""
    cfg = CONFIGS[key]
    rng = np.random.default_rng(seed)
    q = Q_MIN + rng.uniform(0.0, 1.0, 6) * SPAN
    J = rng.normal(scale=0.4, size=(6, 6))
    if kind == "rank-deficient J_w":
        J[5] = J[3] + 2.0 * J[4]
    elif kind == "J_w = 0":
        J[3:] = 0.0
    p_e = rng.uniform(-0.8, 0.8, 3)
    p_s = np.array([0.07, 0.0, 0.352]) + rng.normal(scale=0.05, size=3)
    P = np.concatenate([q, J.ravel(), rng.normal(size=3), p_e, p_s])
    s = solve_kernel(cfg, P)
    assert s.code == K.OK, s.out[K.OUT_DIAG:]
    D = data_of(cfg, P)
    assert_kkt(cfg, D, s)
    assert_exact(cfg, D, s)
    if kind != "full rank" and cfg.hold_orientation:
        assert s.out[K.OUT_DIAG + K.DIAG_NULL_DIM] > 6 - D.n_eq  # the dependent rows were detected


@pytest.mark.parametrize("key", sorted(CONFIGS))
def test_enumeration_agrees_with_the_active_set(key: str) -> None:
    """The fallback (every candidate working set, smallest first) is an independent method: same answers."""
    cfg = CONFIGS[key]
    for P in random_params(cfg)[::4]:
        a, b = solve_kernel(cfg, P), solve_kernel(cfg, P, enumerate_only=True)
        assert a.code == b.code == K.OK
        assert b.out[K.OUT_DIAG + K.DIAG_METHOD] == 1 and a.out[K.OUT_DIAG + K.DIAG_METHOD] == 0
        D = data_of(cfg, P)
        assert_kkt(cfg, D, b)
        ex_a, ex_b = assert_exact(cfg, D, a), assert_exact(cfg, D, b)
        assert np.abs(a.dq - b.dq).max() <= ex_a.bound + ex_b.bound  # both within rounding of the exact optimum


def _feasible_set_is_origin(D: QpData) -> bool:
    """LP: max ±dq_j over the feasible set is 0 for every j."""
    A_ub = -D.G[D.n_eq:]
    b_ub = -D.lbg[D.n_eq:]
    for j in range(6):
        for sign in (1.0, -1.0):
            c = np.zeros(6)
            c[j] = -sign
            lp = linprog(c, A_ub=A_ub, b_ub=b_ub, A_eq=D.G[:D.n_eq] if D.n_eq else None,
                         b_eq=np.zeros(D.n_eq) if D.n_eq else None, bounds=list(zip(D.lbx, D.ubx)), method="highs")
            assert lp.status == 0
            if -lp.fun > 1e-9:
                return False
    return True


@pytest.mark.parametrize("key", sorted(CONFIGS))
def test_zero_is_the_only_feasible_point(key: str, capsys: pytest.CaptureFixture) -> None:
    """Joints beyond their margins, the grip inside the column and beyond the reach sphere: relaxed "do not go
    deeper" half-spaces through dq = 0. Where dq = 0 is the only feasible point (LP check) the kernel answers it,
    exactly, with certifying multipliers; the other states are exact too. (Without the orientation hold the null
    space has 5 or 6 dimensions and these bounds never close it: there the count of such states is not asserted.)"""
    base = CONFIGS[key]
    cfg = AxisQpConfig(planar=base.planar, hold_orientation=base.hold_orientation, column_radius_m=0.6,
                       reach_radius_m=0.3)
    rng = np.random.default_rng(5)
    found, daqp_rejected = 0, 0
    for _ in range(60):
        q = Q_MIN + rng.uniform(0.0, 1.0, 6) * SPAN
        beyond = rng.random(6) < 0.6  # these joints inside a margin
        upper = rng.random(6) < 0.5
        inside = np.where(upper, Q_MAX - rng.uniform(0, MARGIN, 6), Q_MIN + rng.uniform(0, MARGIN, 6))
        q = np.where(beyond, inside, q)
        P = pack(q, rng.normal(size=3))
        D = data_of(cfg, P)
        s = solve_kernel(cfg, P)
        assert s.code == K.OK
        assert_kkt(cfg, D, s)
        assert_exact(cfg, D, s)
        if _feasible_set_is_origin(D):
            found += 1
            assert np.all(s.dq == 0.0)
            daqp_rejected += not accepted(solve_daqp(cfg, P))
    if cfg.hold_orientation:
        assert found >= 10, found  # the generator must produce such states
    with capsys.disabled():
        print(f"\n[{key}] relaxed states: 60, of which dq = 0 the only feasible point: {found} (kernel: dq = 0 "
              f"exactly, certified); DAQP's answer rejected by axis_qp.py's test on {daqp_rejected} of those")


def test_pushing_into_the_column_and_contradictory_zones() -> None:
    """The grip on or inside the column with r pointing into it, and inside the column while beyond the reach sphere
    (test_axis_qp.py's contradictory zones): zero or tangential steps, exact."""
    q = np.radians([0.0, 9.106, 1.887, 0.0, 79.007, 0.0])  # grip 0.5 m in front, tool down
    P0 = pack(q, np.array([1.0, 0.0, 0.0]))
    p_e = P0[45:48]
    rho = math.hypot(p_e[0], p_e[1])
    inward = -np.array([p_e[0], p_e[1], 0.0]) / rho
    cases = []
    for radius in (rho, rho + 0.02, rho - 0.01):
        for side in (0.0, 0.3, -0.3):
            r = inward + side * np.array([0.0, 1.0, 0.0])
            cases += [(AxisQpConfig(column_radius_m=radius, planar=planar), r) for planar in (True, False)]
    cases.append((AxisQpConfig(column_radius_m=0.6, reach_radius_m=0.3), -inward))
    cases.append((AxisQpConfig(column_radius_m=0.6, reach_radius_m=0.3, hold_orientation=False), -inward))
    for cfg, r in cases:
        P = P0.copy()
        P[42:45] = r
        s = solve_kernel(cfg, P)
        D = data_of(cfg, P)
        assert s.code == K.OK
        assert_kkt(cfg, D, s)
        assert_exact(cfg, D, s)
        v = D.J_p @ s.dq
        assert -inward @ v >= min(-(rho - cfg.column_radius_m), 0.0) - 1e-12  # ends outside, or goes no deeper
        ds = solve_daqp(cfg, P)
        if accepted(ds):
            assert np.abs(ds.dq - s.dq).max() <= 1e-6


@pytest.mark.parametrize("q5", [0.0, -0.0, Q5_MIN, -Q5_MIN, float(np.nextafter(Q5_MIN, 0.0)), 0.5 * Q5_MIN,
                                -0.5 * Q5_MIN, 1e-12, -1e-12])
@pytest.mark.parametrize("key", sorted(CONFIGS))
def test_wrist_keep_out(q5: float, key: str) -> None:
    """q5 at or inside the keep-out |q5| >= q5_min (the kernel's and the reference's box, and the step never takes
    q5 deeper in), and at the wrist singularity q5 = 0 (J's columns 4 and 6 aligned)."""
    cfg = CONFIGS[key]
    rng = np.random.default_rng(abs(hash((q5, key))) % 2**32)
    for _ in range(8):
        q = Q_MIN + rng.uniform(0.1, 0.9, 6) * SPAN
        q[4] = q5
        P = pack(q, rng.normal(size=3))
        compare(cfg, P, certify=True)
        s = solve_kernel(cfg, P)
        if abs(q5) >= Q5_MIN:
            assert abs(q5 + s.dq[4]) >= Q5_MIN - 1e-12
        else:  # no deeper in
            assert (s.dq[4] >= -1e-15) if q5 >= 0.0 else (s.dq[4] <= 1e-15)


@pytest.mark.parametrize("key", sorted(CONFIGS))
def test_fixed_variables(key: str) -> None:
    """lbx_j = ubx_j (= 0): constants with the joint inside both margins at once (not reachable through
    check_joint_limits, the kernel does not need it). Its multiplier may have either sign."""
    cfg = CONFIGS[key]
    rng = np.random.default_rng(9)
    for trial in range(20):
        k = kernel(cfg).constants.copy()
        fixed = rng.choice(6, size=1 + trial % 3, replace=False)
        q = Q_MIN + rng.uniform(0.1, 0.9, 6) * SPAN
        for j in fixed:
            k[K.CONST_LO_MARGIN + j] = q[j] + 0.1
            k[K.CONST_HI_MARGIN + j] = q[j] - 0.1
        P = pack(q, rng.normal(size=3))
        out = np.zeros(K.N_OUT)
        assert K.solve_into(P, k, out) == K.OK
        L = kernel(cfg).layout
        assert np.all(out[L.lbx][fixed] == 0.0) and np.all(out[L.ubx][fixed] == 0.0)
        s = Solution(K.OK, out[L.dq], out[L.lam_x], out[L.lam_g], out[L.info], out[L.flags], out)
        D = qp_data(cfg, P, out[L.lbx], out[L.ubx], out[L.lbg], out[L.ubg])
        assert np.all(np.abs(s.dq[fixed]) <= 1e-15)  # held at lbx = ubx = 0 (to rounding)
        assert_kkt(cfg, D, s)
        assert_exact(cfg, D, s)


def test_rank_deficient_equalities_with_real_kinematics() -> None:
    """E's rows dependent: the planar row e_zᵀ J_p inside J_w's span (forced), J_w of rank 2; compared with DAQP."""
    rng = np.random.default_rng(4)
    for key in ("planar", "spatial"):
        cfg = CONFIGS[key]
        for trial in range(30):
            q = Q_MIN + rng.uniform(0.1, 0.9, 6) * SPAN
            P = pack(q, rng.normal(size=3))
            J = P[6:42].reshape(6, 6)
            if cfg.planar and trial % 2 == 0:
                J[2] = 0.3 * J[3] - 0.2 * J[5]  # e_zᵀ J_p in the span of J_w
            else:
                J[5] = J[3] - J[4]  # J_w of rank 2
            P[6:42] = J.ravel()
            s = solve_kernel(cfg, P)
            assert s.code == K.OK and s.out[K.OUT_DIAG + K.DIAG_NULL_DIM] == 6 - (K._n_eq(kernel(cfg).constants) - 1)
            D = data_of(cfg, P)
            assert_kkt(cfg, D, s)
            assert_exact(cfg, D, s)
            ds = solve_daqp(cfg, P)
            if accepted(ds):
                assert cost(cfg, D, s.dq) <= cost(cfg, D, ds.dq) + 1e-12


@pytest.mark.parametrize("block", ["q", "J", "r", "p_e", "p_s"])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_bad_input_is_reported_not_solved(block: str, bad: float) -> None:
    cfg = CONFIGS["planar"]
    P = pack(np.radians([0.0, 9.106, 1.887, 0.0, 79.007, 0.0]), np.array([0.0, 1.0, 0.0]))
    start = {"q": 0, "J": 6, "r": 42, "p_e": 45, "p_s": 48}[block]
    P[start + 1] = bad
    out = np.full(K.N_OUT, 7.0)
    assert kernel(cfg).solve_into(P, out) == K.BAD_INPUT
    assert not out.any()


def test_r_without_a_direction_is_bad_input() -> None:
    P = pack(np.radians([0.0, 9.106, 1.887, 0.0, 79.007, 0.0]), np.array([0.0, 0.0, 1.0]))
    assert kernel(CONFIGS["planar"]).solve(P) == K.BAD_INPUT  # planar: no xy part
    assert kernel(CONFIGS["spatial"]).solve(P) == K.OK
    P[42:45] = 0.0
    assert kernel(CONFIGS["spatial"]).solve(P) == K.BAD_INPUT


def test_the_checks_reject_wrong_answers() -> None:
    """The judges used above fail on an answer 1e-7 rad off, on flipped multipliers and on a feasible point that is
    not the optimum (dq = 0; the working set is only the exact certificate's starting guess, it cannot be fooled)."""
    cfg = CONFIGS["planar"]
    for P in random_params(cfg)[:50]:
        s = solve_kernel(cfg, P)
        D = data_of(cfg, P)
        if (not np.any(s.lam_x) and not np.any(s.lam_g[D.n_eq:])) or np.abs(s.dq).max() < 1e-3:
            continue  # no active inequality to flip, or dq = 0 optimal
        shifted = s._replace(dq=s.dq + 1e-7 * np.ones(6))
        with pytest.raises(AssertionError):
            assert_kkt(cfg, D, shifted)
        with pytest.raises(AssertionError):
            assert_exact(cfg, D, shifted)
        with pytest.raises(AssertionError):
            assert_kkt(cfg, D, s._replace(lam_x=-s.lam_x, lam_g=np.r_[s.lam_g[:D.n_eq], -s.lam_g[D.n_eq:]]))
        out = s.out.copy()
        out[K.OUT_DIAG + K.DIAG_WORKING_SET] = 0  # no active inequality, as at dq = 0 (feasible: relaxed bounds)
        with pytest.raises(AssertionError):
            assert_exact(cfg, D, s._replace(dq=np.zeros(6), out=out))
        with pytest.raises(AssertionError):
            assert_kkt(cfg, D, s._replace(dq=np.zeros(6), lam_x=np.zeros(6), lam_g=np.zeros(D.G.shape[0])))
        return
    pytest.fail("no state with an active inequality")


def test_timing_report(capsys: pytest.CaptureFixture) -> None:
    """µs per call (timeit, not asserted): the kernel through the wrapper vs the reference Function's buffered
    evaluation (as AxisQp calls it), on trajectory and random states."""
    lines = []
    for key, cfg in CONFIGS.items():
        kern = kernel(cfg)
        step = reference(cfg).step
        buffer, evaluate = step.buffer()
        p = np.zeros(51)
        args = [p, np.zeros(6), np.zeros(6), np.zeros(kern.layout.n_g)]
        n_g, n_flags = kern.layout.n_g, kern.layout.n_flags
        results = [np.zeros(6), np.zeros(6), np.zeros(n_g), np.zeros(K.N_INFO), np.zeros(n_flags)]
        for i, a in enumerate(args):
            buffer.set_arg(i, memoryview(a))
        for i, a in enumerate(results):
            buffer.set_res(i, memoryview(a))
        states = trajectory_params()[::20] + random_params(cfg)[::10]
        out = np.zeros(K.N_OUT)
        t_kernel = t_ref = 0.0
        n = 50
        for P in states:
            p[:] = P
            t_kernel += min(timeit.repeat(lambda: kern.solve_into(P, out), number=n, repeat=3)) / n
            t_ref += min(timeit.repeat(evaluate, number=n, repeat=3)) / n
        lines.append(f"[{key}] kernel {1e6 * t_kernel / len(states):.2f} µs/call, reference (DAQP, buffered) "
                     f"{1e6 * t_ref / len(states):.2f} µs/call, mean over {len(states)} states")
    with capsys.disabled():
        print("\n" + "\n".join(lines))
