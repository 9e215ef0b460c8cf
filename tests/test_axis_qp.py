"""Tests of the constrained-axis QP (controller/axis_qp.py, ALGORITHM.md §6).

Jacobians come from a small DH model of the IRB140 (MODEL.md table) with finite differences, so
these tests do not depend on controller/kinematics.py.
"""

import itertools
import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy.linalg import null_space
from scipy.optimize import linprog, lsq_linear, minimize

from controller.axis_qp import AXIS_SOLVERS, AxisQp, AxisQpConfig, AxisQpResult
from controller.errors import ConfigError, ControllerError

Q_MIN = np.radians([-180.0, -90.0, -230.0, -200.0, -115.0, -400.0])
Q_MAX = np.radians([180.0, 110.0, 50.0, 200.0, 115.0, 400.0])
QD_MAX = np.radians([200.0, 200.0, 260.0, 360.0, 360.0, 450.0])
PERIOD_S = 0.004
# Grip 0.5 m in front of the robot at z = 0.45 m, tool pointing down (solved with the DH model below).
Q_WORK = np.radians([0.0, 9.106, 1.887, 0.0, 79.007, 0.0])

# DH rows (a [m], d [m], alpha, theta offset), MODEL.md / thesis table 4.1.
DH = ((0.070, 0.352, -math.pi / 2, 0.0), (0.360, 0.0, 0.0, -math.pi / 2), (0.0, 0.0, math.pi / 2, math.pi),
      (0.0, 0.380, -math.pi / 2, 0.0), (0.0, 0.0, math.pi / 2, 0.0), (0.0, 0.065, math.pi / 2, -math.pi / 2))
TOOL_M = 0.12  # grip point beyond the flange, along the flange normal (sensor + handle)


def dh_frames(q: np.ndarray) -> list[np.ndarray]:
    """World poses (4, 4) of DH frames 0..6."""
    T, frames = np.eye(4), [np.eye(4)]
    for (a, d, alpha, offset), qi in zip(DH, q):
        ct, stt, ca, sa = math.cos(qi + offset), math.sin(qi + offset), math.cos(alpha), math.sin(alpha)
        T = T @ np.array([[ct, -stt * ca, stt * sa, a * ct], [stt, ct * ca, -ct * sa, a * stt], [0, sa, ca, d], [0, 0, 0, 1]])
        frames.append(T)
    return frames


def grip_pose(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(p_world_grip, R_world_flange, p_world_shoulder); the flange normal is DH frame 5's z axis."""
    frames = dh_frames(q)
    return frames[6][:3, 3] + TOOL_M * frames[5][:3, 2], frames[6][:3, :3], frames[1][:3, 3]


def jacobian(q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """(6, 6) [linear; angular] grip Jacobian by central differences (angular from dR Rᵀ)."""
    _, R0, _ = grip_pose(q)
    J = np.zeros((6, 6))
    for i in range(6):
        e = np.zeros(6)
        e[i] = h
        p1, R1, _ = grip_pose(q + e)
        p2, R2, _ = grip_pose(q - e)
        W = (R1 - R2) / (2 * h) @ R0.T  # skew(omega)
        J[:3, i] = (p1 - p2) / (2 * h)
        J[3:, i] = (W[2, 1], W[0, 2], W[1, 0])
    return J


def state(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    p_e, _, p_s = grip_pose(q)
    return q, jacobian(q), p_e, p_s


_QPS: dict[tuple, AxisQp] = {}


def make_qp(**kwargs: object) -> AxisQp:
    """AxisQp for AxisQpConfig(**kwargs), built once per configuration."""
    key = tuple(sorted(kwargs.items()))
    if key not in _QPS:
        _QPS[key] = AxisQp(AxisQpConfig(**kwargs), Q_MIN, Q_MAX, QD_MAX, PERIOD_S)
    return _QPS[key]


def unit(x: np.ndarray) -> np.ndarray:
    return x / np.linalg.norm(x)


def r_hat(cfg: AxisQpConfig, r: np.ndarray) -> np.ndarray:
    return unit(np.array([r[0], r[1], 0.0])) if cfg.planar else unit(r)


# --- an independent statement of the QP (numpy), from the module docstring ---


def box(cfg: AxisQpConfig, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    step = QD_MAX * cfg.horizon_s
    lbx = np.maximum(np.minimum(Q_MIN + cfg.margin_rad - q, 0.0), -step)
    ubx = np.minimum(np.maximum(Q_MAX - cfg.margin_rad - q, 0.0), step)
    if q[4] >= 0.0:
        lbx[4] = max(lbx[4], min(cfg.q5_min_rad - q[4], 0.0))
    else:
        ubx[4] = min(ubx[4], max(-cfg.q5_min_rad - q[4], 0.0))
    return lbx, ubx


def rows(cfg: AxisQpConfig, J: np.ndarray, r: np.ndarray, p_e: np.ndarray, p_s: np.ndarray):
    """(A_eq (k, 6), A_in (m, 6), b_in (m,), names): A_eq dq = 0, A_in dq >= b_in."""
    J_p, J_w = J[:3], J[3:]
    eq = ([J_w] if cfg.hold_orientation else []) + ([J_p[2:3]] if cfg.planar else [])
    A_eq = np.vstack(eq) if eq else np.zeros((0, 6))
    rho = math.hypot(p_e[0], p_e[1])
    zones = [("column", np.array([p_e[0], p_e[1], 0.0]) / rho, rho - cfg.column_radius_m)]
    if not cfg.planar:
        zones.append(("floor", np.array([0.0, 0.0, 1.0]), p_e[2] - cfg.z_min_m))
    d = np.linalg.norm(p_e - p_s)
    zones.append(("reach", -(p_e - p_s) / d, cfg.reach_radius_m - d))
    A_in = np.array([n @ J_p for _, n, _ in zones] + [r_hat(cfg, r) @ J_p])
    b_in = np.array([min(-s, 0.0) for _, _, s in zones] + [0.0])
    return A_eq, A_in, b_in, [name for name, _, _ in zones] + ["forward"]


def cost_terms(cfg: AxisQpConfig, J: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(H, g) with cost = ½ dqᵀ H dq + gᵀ dq + const."""
    J_p = J[:3]
    H = 2.0 * (J_p.T @ J_p / cfg.step_m**2 + cfg.mu * np.eye(6))
    g = -2.0 * J_p.T @ r_hat(cfg, r) / cfg.step_m
    return H, g


def cost(cfg: AxisQpConfig, J: np.ndarray, r: np.ndarray, dq: np.ndarray) -> float:
    """The QP's cost |J_p dq / delta - r_hat|² + mu |dq|² (what AxisQp minimises)."""
    return float(np.sum((J[:3] @ dq / cfg.step_m - r_hat(cfg, r)) ** 2) + cfg.mu * dq @ dq)


def slsqp(cfg, q, J, r, p_e, p_s):
    """scipy's SLSQP on the same QP, from dq = 0 (always feasible): the OptimizeResult."""
    lbx, ubx = box(cfg, q)
    A_eq, A_in, b_in, _ = rows(cfg, J, r, p_e, p_s)
    H, g = cost_terms(cfg, J, r)
    return minimize(
        lambda x: 0.5 * x @ H @ x + g @ x,
        np.zeros(6),
        jac=lambda x: H @ x + g,
        method="SLSQP",
        bounds=list(zip(lbx, ubx)),
        constraints=[{"type": "eq", "fun": lambda x: A_eq @ x, "jac": lambda x: A_eq},
                     {"type": "ineq", "fun": lambda x: A_in @ x - b_in, "jac": lambda x: A_in}],
        options={"ftol": 1e-15, "maxiter": 500},
    )


def assert_feasible(cfg, q, J, r, p_e, p_s, dq, tol=1e-7) -> None:
    lbx, ubx = box(cfg, q)
    assert np.all(dq >= lbx - tol) and np.all(dq <= ubx + tol), (dq, lbx, ubx)
    A_eq, A_in, b_in, _ = rows(cfg, J, r, p_e, p_s)
    assert np.allclose(A_eq @ dq, 0.0, atol=tol)
    assert np.all(A_in @ dq >= b_in - tol), (A_in @ dq, b_in)


def assert_kkt_optimal(cfg, q, J, r, p_e, p_s, dq, active_tol=1e-8) -> None:
    """Optimality certificate: multipliers lam >= 0 on the active inequalities (free on the equalities)
    with H dq + g = Cᵀ lam. With dq feasible and H positive definite this proves dq is the optimum."""
    lbx, ubx = box(cfg, q)
    A_eq, A_in, b_in, _ = rows(cfg, J, r, p_e, p_s)
    H, g = cost_terms(cfg, J, r)
    eye = np.eye(6)
    on_row, on_lb, on_ub = A_in @ dq - b_in < active_tol, dq - lbx < active_tol, ubx - dq < active_tol
    C = np.vstack([A_eq, A_in[on_row], eye[on_lb], -eye[on_ub]])  # active rows, all as C dq >= d
    n_eq = len(A_eq)
    lower = np.r_[np.full(n_eq, -np.inf), np.zeros(len(C) - n_eq)]
    gradient = H @ dq + g
    if len(C) == 0:
        residual = np.linalg.norm(gradient)
    else:
        residual = np.linalg.norm(C.T @ lsq_linear(C.T, gradient, bounds=(lower, np.inf), tol=1e-14).x - gradient)
    assert residual <= 1e-6 * (np.linalg.norm(g) + 1.0), (residual, dq)


def gap_bound(cfg, q, J, r, p_e, p_s, dq) -> float:
    """Upper bound on cost(dq) - (optimal cost), certified by multipliers (a small LP, least squares).

    Constraints as C dq >= d (rows, box lower and upper) and A_eq dq = 0; for any lam >= 0, any mu,
    e = H dq + g - Cᵀ lam - A_eqᵀ mu and w_j = max(ubx_j - dq_j, dq_j - lbx_j), convexity gives for
    every feasible y:  f(dq) - f(y) <= lamᵀ (C dq - d) + muᵀ A_eq dq + sum_j |e_j| w_j.
    No active set is guessed: a bound held s short with multiplier lam costs lam s. (dq may be
    infeasible by up to AxisQp's 1e-6; then the bound may be negative: f(dq) below the optimum.)"""
    lbx, ubx = box(cfg, q)
    A_eq, A_in, b_in, _ = rows(cfg, J, r, p_e, p_s)
    H, g = cost_terms(cfg, J, r)
    eye = np.eye(6)
    C, d = np.vstack([A_in, eye, -eye]), np.r_[b_in, lbx, -ubx]
    slack, eq_res = C @ dq - d, A_eq @ dq
    w, grad = np.maximum(ubx - dq, dq - lbx), H @ dq + g
    # Variables [lam, mu+, mu-, t] >= 0 with |Cᵀ lam + A_eqᵀ (mu+ - mu-) - grad| <= t; the LP's cost
    # takes the violations as 0 (else it could trade them against t).
    M = np.hstack([C.T, A_eq.T, -A_eq.T])
    lp = linprog(
        np.r_[np.maximum(slack, 0.0), np.abs(eq_res), np.abs(eq_res), w],
        A_ub=np.block([[M, -eye], [-M, -eye]]),
        b_ub=np.r_[grad, -grad],
        bounds=(0.0, None),
        method="highs",
        options={"presolve": False},  # HiGHS's presolve reports numerical trouble on some of these
    )
    assert lp.status == 0, lp.message  # always feasible (lam = mu = 0, t = |grad|) and bounded
    n_in, n_eq = len(C), len(A_eq)

    def bound(lam: np.ndarray, mu: np.ndarray) -> float:  # evaluated exactly, whatever the LP's tolerances
        e = grad - C.T @ lam - A_eq.T @ mu
        return float(lam @ slack + mu @ eq_res + np.abs(e) @ w)

    lam, mu = lp.x[:n_in], lp.x[n_in:n_in + n_eq] - lp.x[n_in + n_eq:n_in + 2 * n_eq]
    best = bound(lam, mu)
    # HiGHS's tolerances (~1e-7) can leave |e| w ~ 1e-8 or a poor support: also try exact multipliers
    # (least squares, lam >= 0) on the LP's support and on the constraints within 1e-9..1e-5 of their bound.
    for on in (lam > 0.0, *(slack < tol for tol in (1e-9, 1e-7, 1e-5))):
        if on.sum() + n_eq == 0:
            continue
        lower = np.r_[np.zeros(on.sum()), np.full(n_eq, -np.inf)]
        x = lsq_linear(np.hstack([C[on].T, A_eq.T]), grad, bounds=(lower, np.inf), method="bvls", tol=1e-14).x
        lam = np.zeros(n_in)
        lam[on] = x[:on.sum()]
        best = min(best, bound(lam, x[on.sum():]))
    return best


def exact_gap(cfg, q, J, r, p_e, p_s, dq) -> float:
    """cost(dq) - (optimal cost), the optimum found exactly: in the equalities' null space (2 or 3 dimensions) the
    cost is strictly convex, so its minimum over the polytope is the unconstrained minimum restricted to the affine
    span of some independent set of at most that many constraints held as equalities; every such set is tried and
    the best feasible point kept. No multipliers are needed, so a degenerate vertex (more constraints held than
    dimensions: the multipliers are not unique and a least-squares fit of them can diverge) is decided too."""
    lbx, ubx = box(cfg, q)
    A_eq, A_in, b_in, _ = rows(cfg, J, r, p_e, p_s)
    H, g = cost_terms(cfg, J, r)
    N = null_space(A_eq)  # dq = N z
    eye = np.eye(6)
    C, d = np.vstack([A_in, eye, -eye]) @ N, np.r_[b_in, lbx, -ubx]
    Hz, gz = N.T @ H @ N, N.T @ g
    k = N.shape[1]
    best = math.inf
    for size in range(k + 1):
        for held in itertools.combinations(range(len(C)), size):
            A = C[list(held)]
            K = np.block([[Hz, -A.T], [A, np.zeros((size, size))]])
            if np.linalg.matrix_rank(K) < k + size:
                continue  # dependent rows: the same point comes from an independent subset
            z = np.linalg.solve(K, np.r_[-gz, d[list(held)]])[:k]
            if np.all(C @ z >= d - 1e-12):
                best = min(best, 0.5 * z @ Hz @ z + gz @ z)
    return float(0.5 * dq @ H @ dq + g @ dq - best)


# --- configuration ---


@pytest.mark.parametrize(
    "kwargs",
    [
        {"solver": "ipopt"},
        {"step_m": -0.03},
        {"step_m": math.nan},
        {"horizon_s": 0.0},
        {"mu": -1e-4},
        {"margin_rad": -0.1},
        {"column_radius_m": math.inf},
        {"z_min_m": math.nan},
        {"reach_radius_m": 0.0},
        {"q5_min_rad": 2.0},
        {"planar": 1},
        {"hold_orientation": "yes"},
    ],
)
def test_config_rejects_bad_values_naming_them(kwargs: dict) -> None:
    name = next(iter(kwargs))
    with pytest.raises(ConfigError, match=name):
        AxisQpConfig(**kwargs)


@given(st.floats(allow_nan=True, allow_infinity=True))
@settings(max_examples=100, deadline=None)
def test_config_step_accepted_iff_positive_and_finite(step: float) -> None:
    if step > 0.0 and math.isfinite(step):
        assert AxisQpConfig(step_m=step).step_m == step
    else:
        with pytest.raises(ConfigError, match=r"step_m=.* must be a finite number > 0"):
            AxisQpConfig(step_m=step)


def test_constructor_rejects_bad_limits() -> None:
    cfg = AxisQpConfig()
    with pytest.raises(ConfigError, match="q_min_rad"):
        AxisQp(cfg, Q_MIN[:5], Q_MAX, QD_MAX, PERIOD_S)
    with pytest.raises(ConfigError, match="margin_rad"):
        AxisQp(AxisQpConfig(margin_rad=4.0), Q_MIN, Q_MAX, QD_MAX, PERIOD_S)
    with pytest.raises(ConfigError, match="qd_max_rad_s"):
        AxisQp(cfg, Q_MIN, Q_MAX, -QD_MAX, PERIOD_S)
    with pytest.raises(ConfigError, match="period_s"):
        AxisQp(cfg, Q_MIN, Q_MAX, QD_MAX, 1.0)  # longer than the look-ahead horizon


def test_wrong_shapes_raise() -> None:
    q, J, p_e, p_s = state(Q_WORK)
    qp = make_qp()
    with pytest.raises(ControllerError, match="J"):
        qp.solve(q, J[:3], np.array([1.0, 0.0, 0.0]), p_e, p_s)
    with pytest.raises(ControllerError, match="points"):
        qp.solve(q, J, np.array([1.0, 0.0, 0.0]), p_e[:2], p_s)


# --- free motion: v1 = r ---


@given(st.floats(0.0, 2 * math.pi))
@settings(max_examples=60, deadline=None)
def test_free_planar_axis_equals_horizontal_r(angle: float) -> None:
    q, J, p_e, p_s = state(Q_WORK)
    r = np.array([math.cos(angle), math.sin(angle), 0.0])
    res = make_qp().solve(q, J, r, p_e, p_s)
    assert res.status == "optimal" and not res.fallback and res.active == ()
    assert np.allclose(res.v1, r, atol=1e-6)
    assert res.v1[2] == 0.0
    assert np.allclose(J[3:] @ res.dq_rad, 0.0, atol=1e-9)  # orientation held
    assert np.allclose(J[:3] @ res.dq_rad, 0.03 * r, atol=1e-5)  # the step is delta r


@given(st.floats(0.0, 2 * math.pi), st.floats(-1.2, 1.2))
@settings(max_examples=60, deadline=None)
def test_free_spatial_axis_equals_r(azimuth: float, elevation: float) -> None:
    q, J, p_e, p_s = state(Q_WORK)
    r = np.array([math.cos(azimuth) * math.cos(elevation), math.sin(azimuth) * math.cos(elevation), math.sin(elevation)])
    res = make_qp(planar=False).solve(q, J, 2.5 * r, p_e, p_s)  # |r| does not matter
    assert res.status == "optimal" and res.active == ()
    assert np.allclose(res.v1, r, atol=1e-6)


def test_planar_axis_is_xy_part_of_tilted_r() -> None:
    q, J, p_e, p_s = state(Q_WORK)
    res = make_qp().solve(q, J, np.array([0.3, -0.4, 0.8]), p_e, p_s)
    assert res.status == "optimal"
    assert np.allclose(res.v1, [0.6, -0.8, 0.0], atol=1e-6)


def test_without_orientation_hold_the_step_may_rotate() -> None:
    q, J, p_e, p_s = state(Q_WORK)
    r = np.array([0.0, 0.0, 1.0])
    held = make_qp(planar=False).solve(q, J, r, p_e, p_s)
    free = make_qp(planar=False, hold_orientation=False).solve(q, J, r, p_e, p_s)
    assert np.allclose(held.v1, r, atol=1e-6) and np.allclose(free.v1, r, atol=1e-6)
    assert np.linalg.norm(J[3:] @ held.dq_rad) < 1e-9
    assert np.linalg.norm(free.dq_rad) < np.linalg.norm(held.dq_rad)  # the cheaper step turns the handle


# --- joint limits, speed, wrist ---


def test_near_q1_max_the_axis_turns_away() -> None:
    cfg = AxisQpConfig()
    for gap, cos_max in ((0.01, 0.99), (0.0, 1e-6)):  # 10 mrad before the margin, on it
        q = Q_WORK.copy()
        q[0] = Q_MAX[0] - cfg.margin_rad - gap
        q, J, p_e, p_s = state(q)
        tangent = unit(np.cross([0.0, 0.0, 1.0], p_e))  # needs q1 to grow
        r = unit(tangent + 0.5 * unit(p_e * [1.0, 1.0, 0.0]))
        res = make_qp().solve(q, J, r, p_e, p_s)
        assert res.status == "optimal" and "q1_max" in res.active
        assert res.dq_rad[0] == pytest.approx(gap, abs=1e-8)  # stops at the margin
        assert res.v1 @ tangent < cos_max * (r @ tangent)  # turned away from the tangent
        assert res.v1 @ r > 0.4
        assert_feasible(cfg, q, J, r, p_e, p_s, res.dq_rad)
        assert_kkt_optimal(cfg, q, J, r, p_e, p_s, res.dq_rad)


def test_inside_the_margin_the_joint_does_not_go_deeper() -> None:
    q = Q_WORK.copy()
    q[0] = Q_MAX[0] - 0.02  # past the 5 deg margin
    q, J, p_e, p_s = state(q)
    tangent = unit(np.cross([0.0, 0.0, 1.0], p_e))  # needs q1 to grow
    deeper = make_qp().solve(q, J, tangent, p_e, p_s)
    assert deeper.status == "fallback_zero_step" and "q1_max" in deeper.active
    assert deeper.dq_rad[0] <= 1e-10
    out = make_qp().solve(q, J, -tangent, p_e, p_s)
    assert out.status == "optimal" and "q1_max" in out.active  # relaxed constraint reported
    assert np.allclose(out.v1, -tangent, atol=1e-6)  # leading out of the margin is free
    assert_feasible(AxisQpConfig(), q, J, -tangent, p_e, p_s, out.dq_rad)


def test_speed_bound_over_the_horizon() -> None:
    cfg = AxisQpConfig(horizon_s=0.01)  # qd_max T_h: 0.035 rad for joint 1
    q, J, p_e, p_s = state(Q_WORK)
    r = np.array([0.0, 1.0, 0.0])  # sideways: mostly joint 1 (needs ~0.06 rad for 3 cm at 0.5 m)
    res = make_qp(horizon_s=0.01).solve(q, J, r, p_e, p_s)
    assert "q1_speed" in res.active
    assert np.all(np.abs(res.dq_rad) <= QD_MAX * cfg.horizon_s + 1e-9)
    assert res.v1 @ r > 0.9  # the direction survives, the step is shorter
    assert_kkt_optimal(cfg, q, J, r, p_e, p_s, res.dq_rad)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_wrist_keeps_q5_on_its_side(sign: float) -> None:
    cfg = AxisQpConfig(planar=False, hold_orientation=False)
    q = Q_WORK.copy()
    q[4] = sign * (cfg.q5_min_rad + 0.005)
    q, J, p_e, p_s = state(q)
    # Push along the direction q5 moves toward 0 (column 5 of J_p, signed).
    r = -sign * unit(J[:3, 4])
    res = make_qp(planar=False, hold_orientation=False).solve(q, J, r, p_e, p_s)
    assert "wrist" in res.active
    assert abs(q[4] + res.dq_rad[4]) >= cfg.q5_min_rad - 1e-9
    assert_kkt_optimal(cfg, q, J, r, p_e, p_s, res.dq_rad)
    q_bad = q.copy()
    q_bad[4] = sign * 0.5 * cfg.q5_min_rad  # already in the keep-out: do not go deeper
    q_bad, J, p_e, p_s = state(q_bad)
    res = make_qp(planar=False, hold_orientation=False).solve(q_bad, J, r, p_e, p_s)
    assert "wrist" in res.active and sign * res.dq_rad[4] >= -1e-10


# --- workspace zones ---


def test_near_the_column_the_axis_does_not_point_into_it() -> None:
    q, J, p_e, p_s = state(Q_WORK)
    rho = math.hypot(p_e[0], p_e[1])
    n = np.array([p_e[0], p_e[1], 0.0]) / rho
    r = -n  # straight at the column
    for radius in (rho - 0.01, rho):  # 1 cm outside the cylinder, on it
        cfg = AxisQpConfig(column_radius_m=radius)
        res = make_qp(column_radius_m=radius).solve(q, J, unit(r + np.array([0.0, 0.3, 0.0])), p_e, p_s)
        assert res.status == "optimal" and "column" in res.active
        assert n @ (J[:3] @ res.dq_rad) >= -(rho - radius) - 1e-9  # the step ends outside
        assert_kkt_optimal(cfg, q, J, unit(r + np.array([0.0, 0.3, 0.0])), p_e, p_s, res.dq_rad)
    res = make_qp(column_radius_m=rho).solve(q, J, unit(r + np.array([0.0, 0.3, 0.0])), p_e, p_s)
    assert abs(res.v1 @ n) < 1e-6 and res.v1[1] > 0.99  # tangent on the boundary
    res = make_qp(column_radius_m=rho + 0.02).solve(q, J, unit(r + np.array([0.0, 0.3, 0.0])), p_e, p_s)
    assert "column" in res.active and res.v1 @ n >= -1e-6  # inside: leads out, never deeper


def test_floor_and_reach_zones() -> None:
    q, J, p_e, p_s = state(Q_WORK)
    down = np.array([0.0, 0.0, -1.0])
    cfg = AxisQpConfig(planar=False, z_min_m=p_e[2] - 0.01)
    res = make_qp(planar=False, z_min_m=p_e[2] - 0.01).solve(q, J, unit(down + [0.5, 0, 0]), p_e, p_s)
    assert "floor" in res.active and (J[:3] @ res.dq_rad)[2] >= -0.01 - 1e-9
    assert_kkt_optimal(cfg, q, J, unit(down + [0.5, 0, 0]), p_e, p_s, res.dq_rad)
    d = np.linalg.norm(p_e - p_s)
    out = unit(p_e - p_s)
    cfg = AxisQpConfig(planar=False, reach_radius_m=d + 0.005)
    res = make_qp(planar=False, reach_radius_m=d + 0.005).solve(q, J, out, p_e, p_s)
    assert "reach" in res.active and out @ (J[:3] @ res.dq_rad) <= 0.005 + 1e-9
    assert_kkt_optimal(cfg, q, J, out, p_e, p_s, res.dq_rad)


# --- fallbacks ---


def test_contradictory_zones_give_a_flagged_zero_step() -> None:
    # Inside the column (push out only) and outside the reach sphere (pull in only), r radial.
    q, J, p_e, p_s = state(Q_WORK)
    r = unit(np.array([p_e[0], p_e[1], 0.0]))
    res = make_qp(column_radius_m=0.6, reach_radius_m=0.3).solve(q, J, r, p_e, p_s)
    assert res.status == "fallback_zero_step" and res.fallback
    assert {"column", "reach"} <= set(res.active)
    assert np.allclose(res.v1, r)


def test_rank_deficient_jacobian_falls_back() -> None:
    q, _, p_e, p_s = state(Q_WORK)
    r = np.array([1.0, 0.0, 0.0])
    J = np.zeros((6, 6))
    J[:3, 0] = (0.0, 0.0, 1.0)  # the only joint moves the grip vertically
    res = make_qp().solve(q, J, r, p_e, p_s)
    assert res.status == "fallback_zero_step" and res.fallback and np.allclose(res.v1, r)


@pytest.mark.parametrize("which", ["q", "J", "r", "p_e", "p_s"])
@pytest.mark.parametrize("bad", [math.nan, math.inf, 1e200])
def test_bad_input_falls_back_without_raising(which: str, bad: float) -> None:
    qp = AxisQp(AxisQpConfig(), Q_MIN, Q_MAX, QD_MAX, PERIOD_S)
    q, J, p_e, p_s = state(Q_WORK)
    r = np.array([0.0, 1.0, 0.0])
    good = qp.solve(q, J, r, p_e, p_s)
    args = {"q": q.copy(), "J": J.copy(), "r": r.copy(), "p_e": p_e.copy(), "p_s": p_s.copy()}
    args[which].flat[1] = bad
    res = qp.solve(args["q"], args["J"], args["r"], args["p_e"], args["p_s"])
    assert res.status == "fallback_bad_input" and res.fallback
    assert np.all(np.isfinite(res.v1)) and np.linalg.norm(res.v1) == pytest.approx(1.0)
    assert np.array_equal(res.dq_rad, np.zeros(6))
    # r usable -> r; r itself bad -> the last axis.
    assert np.allclose(res.v1, good.v1 if which == "r" else r, atol=1e-6)
    again = qp.solve(q, J, r, p_e, p_s)  # the bad call left no trace
    assert again.status == "optimal" and np.array_equal(again.v1, good.v1)


@pytest.mark.parametrize("r", [[0.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
def test_no_direction_in_r_falls_back(r: list[float]) -> None:
    q, J, p_e, p_s = state(Q_WORK)
    qp = AxisQp(AxisQpConfig(), Q_MIN, Q_MAX, QD_MAX, PERIOD_S)
    first = qp.solve(q, J, np.array(r), p_e, p_s)
    assert first.status == "fallback_bad_input" and np.allclose(first.v1, [1.0, 0.0, 0.0])  # initial axis
    qp.solve(q, J, np.array([0.0, 1.0, 0.0]), p_e, p_s)
    assert np.allclose(qp.solve(q, J, np.array(r), p_e, p_s).v1, [0.0, 1.0, 0.0], atol=1e-6)  # last axis


def test_solver_errors_are_flagged_not_raised(monkeypatch: pytest.MonkeyPatch) -> None:
    q, J, p_e, p_s = state(Q_WORK)
    r = np.array([0.0, 1.0, 0.0])
    qp = AxisQp(AxisQpConfig(), Q_MIN, Q_MAX, QD_MAX, PERIOD_S)

    def raises() -> None:
        raise RuntimeError("solver crashed")

    def violates() -> None:
        qp._info[:] = (1.0, 0.0, 0.0, 0.03, 1e-3, 0.0, 0.0)  # a step 1 mm outside its bounds

    def uncertified() -> None:
        qp._info[:] = (1.0, 0.0, 0.0, 0.03, 0.0, 0.0, 1e-3)  # gap bound B = 1e-3 > 1e-6

    for fake in (raises, violates, uncertified):
        for retry_fake in (raises, violates, uncertified):  # every solve fails
            monkeypatch.setattr(qp, "_eval", fake)
            monkeypatch.setattr(qp, "_retries", tuple((buffer, retry_fake) for buffer, _ in qp._retries))
            res = qp.solve(q, J, r, p_e, p_s)
            assert res.status == "fallback_solver_failed" and res.fallback and np.allclose(res.v1, r)
            assert not res.dq_rad.any()


# --- random instances: feasibility, optimality, agreement ---


joint_states = st.lists(st.floats(0.0, 1.0), min_size=6, max_size=6).map(lambda u: Q_MIN + np.array(u) * (Q_MAX - Q_MIN))
directions = st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3).map(np.array).filter(lambda r: np.linalg.norm(r[:2]) > 0.1)


# Joints 2 and 5 on their lower limits, joint 6 on its upper one: DAQP alone answered ~1.3e-6 rad
# short of the q2 bound it held (cost 6.7e-4 above the optimum, see the test after this one).
DAQP_SHORT_OF_BOUND = (Q_MIN + np.array([0.875, 0.0, 0.171875, 0.875, 0.0, 1.0]) * (Q_MAX - Q_MIN), np.array([-1.0, 0.0, 0.0]))
# Joints 2 and 4 on their lower limits, 3 and 6 on their upper ones, pushed at 45°: five constraints held at a zero
# step in a 2-dimensional null space (a degenerate vertex), the optimum (found by a CI run).
DEGENERATE_ZERO_STEP = Q_MIN + np.array([0.5, 0.0, 0.984375, 0.0, 0.1875, 1.0]) * (Q_MAX - Q_MIN)
# The arm stretched along x beyond the reach radius, joints 1, 2, 4 and 6 on their lower limits: it cannot move along x,
# so the reach zone's row J_pᵀ n is rounding noise (~7e-17), and normalised it forbade the +y push (found by a hypothesis
# run with another seed).
STRETCHED_ALONG_X = Q_MIN + np.array([0.0, 0.0, 0.5, 0.0, 0.5, 0.0]) * (Q_MAX - Q_MIN)
# Joints 1-3 near their upper limits, the grip inside the column and below the floor: the kernel's working set at a zero
# step was nearly dependent, its multipliers ~8e9, and its gap bound (6.4e-7, computed) below its own rounding (~4e-5):
# it certified a zero step 1.1e-3 above the optimal cost.
HUGE_MULTIPLIERS = (Q_MIN + np.array([0.984375, 0.984375, 0.984375, 0.5, 0.5105255415130319, 0.8995230362693271])
                    * (Q_MAX - Q_MIN), np.array([0.6081349852025424, -0.03231542689774547, -0.5630537360590007]))


@given(joint_states, directions, st.booleans(), st.sampled_from([0.0, 0.2, 0.3]))
@example(q=DAQP_SHORT_OF_BOUND[0], r=DAQP_SHORT_OF_BOUND[1], planar=True, column_radius=0.0)
@example(q=DEGENERATE_ZERO_STEP, r=np.array([1.0, 1.0, 0.0]), planar=True, column_radius=0.0)
@example(q=STRETCHED_ALONG_X, r=np.array([0.0, 1.0, 0.0]), planar=False, column_radius=0.0)
@example(q=HUGE_MULTIPLIERS[0], r=HUGE_MULTIPLIERS[1], planar=False, column_radius=0.2)
@settings(max_examples=150, deadline=None)
def test_random_states_satisfy_every_constraint_and_are_optimal(q, r, planar, column_radius) -> None:
    cfg = AxisQpConfig(planar=planar, column_radius_m=column_radius)
    q, J, p_e, p_s = state(q)
    res = make_qp(planar=planar, column_radius_m=column_radius).solve(q, J, r, p_e, p_s)
    assert isinstance(res, AxisQpResult) and res.solve_us > 0.0
    assert np.linalg.norm(res.v1) == pytest.approx(1.0)
    if res.status == "fallback_solver_failed":  # rare (see the next test), and flagged: v1 = r
        assert res.fallback and np.allclose(res.v1, r_hat(cfg, r)) and not res.dq_rad.any()
        return
    assert res.status in ("optimal", "fallback_zero_step")
    assert_feasible(cfg, q, J, r, p_e, p_s, res.dq_rad, tol=1e-6)  # what AxisQp itself accepts
    # Optimal to what AxisQp itself accepts: cost within 1e-6 of the optimum. An active-set KKT test
    # (assert_kkt_optimal) is no certificate here: whatever its active_tol, a bound held s short
    # with multiplier lam costs lam s. With 1e-6 it passed answers 3e-3 above the optimal cost
    # (s ~ 1e-7, lam ~ 500); with 1e-8 it fails answers 2.4e-8 short of a bound (lam = 38, 9e-7 above).
    # At a degenerate vertex the certificate can be loose (multipliers ~1e9 from bvls, a residual of ~1e-5): there
    # the exact optimum decides (joints 2 and 4 on their lower bounds, 3 and 6 on their upper ones, the "forward" row
    # held, a zero step that is the optimum, certified only to 5.7e-6).
    assert (gap_bound(cfg, q, J, r, p_e, p_s, res.dq_rad) <= 1e-6 + 1e-9
            or exact_gap(cfg, q, J, r, p_e, p_s, res.dq_rad) <= 1e-6 + 1e-9)
    if res.status == "fallback_zero_step":
        assert np.linalg.norm(J[:3] @ res.dq_rad) < 1e-3 * cfg.step_m
        assert np.allclose(res.v1, r_hat(cfg, r))
    else:
        v = J[:3] @ res.dq_rad
        if planar:
            v[2] = 0.0
        assert np.allclose(res.v1, unit(v), atol=1e-9)
        assert res.v1 @ r_hat(cfg, r) >= -1e-9
    if planar:
        assert res.v1[2] == 0.0


@given(joint_states, directions, st.booleans())
@settings(max_examples=40, deadline=None)
def test_the_exact_optimum_is_never_above_a_feasible_point_and_is_daqps(q, r, planar) -> None:
    """The oracle `exact_gap` itself, against points it did not compute: never negative at a feasible point (dq = 0,
    SLSQP's answer), so no optimum is missed; at most 1e-6 at DAQP's accepted answers, so no infeasible point is
    taken for the optimum. (SLSQP's own "success" is no reference: at degenerate vertices it stops short. DAQP's
    answers may be below the optimum: feasible only to its tolerance, which bounds held with multipliers ~500 turn
    into ~5e-6 of cost.)"""
    cfg = AxisQpConfig(planar=planar)
    q, J, p_e, p_s = state(q)
    ref = slsqp(cfg, q, J, r, p_e, p_s)
    assert exact_gap(cfg, q, J, r, p_e, p_s, np.zeros(6)) >= -1e-12
    if ref.success:  # SLSQP's answer, feasible to its ~1e-10 (bounds held with multipliers ~500: ~1e-7 of cost)
        assert exact_gap(cfg, q, J, r, p_e, p_s, ref.x) >= -1e-7
    daqp = AxisQp(AxisQpConfig(planar=planar, solver="daqp"), Q_MIN, Q_MAX, QD_MAX, PERIOD_S).solve(q, J, r, p_e, p_s)
    if daqp.status != "fallback_solver_failed":
        assert exact_gap(cfg, q, J, r, p_e, p_s, daqp.dq_rad) <= 1e-6


def test_the_exact_optimum_sees_an_answer_short_of_a_held_bound() -> None:
    cfg = AxisQpConfig()
    q, J, p_e, p_s = state(DAQP_SHORT_OF_BOUND[0])
    r = DAQP_SHORT_OF_BOUND[1]
    ref = slsqp(cfg, q, J, r, p_e, p_s)
    short = ref.x.copy()
    short[1] = 1.29e-6  # DAQP's answer: dq2 1.29e-6 above the q2 bound it held (6.7e-4 above the optimal cost)
    assert exact_gap(cfg, q, J, r, p_e, p_s, ref.x) == pytest.approx(0.0, abs=1e-9)
    assert exact_gap(cfg, q, J, r, p_e, p_s, short) > 1e-6


def test_a_zone_row_that_is_rounding_noise_does_not_block_the_step() -> None:
    cfg = AxisQpConfig(planar=False)
    q, J, p_e, p_s = state(STRETCHED_ALONG_X)
    r = np.array([0.0, 1.0, 0.0])
    _, A_in, _, names = rows(cfg, J, r, p_e, p_s)
    assert np.linalg.norm(A_in[names.index("reach")]) < 1e-12 * np.linalg.norm(J[:3])  # the reach row: noise
    res = AxisQp(cfg, Q_MIN, Q_MAX, QD_MAX, PERIOD_S).solve(q, J, r, p_e, p_s)
    daqp = AxisQp(AxisQpConfig(planar=False, solver="daqp"), Q_MIN, Q_MAX, QD_MAX, PERIOD_S).solve(q, J, r, p_e, p_s)
    assert res.status == daqp.status == "optimal" and not res.fallback
    assert exact_gap(cfg, q, J, r, p_e, p_s, res.dq_rad) <= 1e-9  # a zero step would be 0.29 above the optimum
    assert np.allclose(res.dq_rad, daqp.dq_rad, atol=1e-8) and res.v1 @ r > 0.5


@pytest.mark.parametrize("planar", [False, True])
def test_a_gap_bound_below_its_own_rounding_certifies_nothing(planar: bool) -> None:
    cfg = AxisQpConfig(planar=planar, column_radius_m=0.2)
    q, J, p_e, p_s = state(HUGE_MULTIPLIERS[0])
    r = HUGE_MULTIPLIERS[1]
    qp = AxisQp(cfg, Q_MIN, Q_MAX, QD_MAX, PERIOD_S)
    qp._p[:] = np.concatenate([q, J.ravel(), r, p_e, p_s])
    qp._eval()  # the kernel alone: certified only if it is right
    kernel_ok = qp._buffer.ret() == 0
    assert not kernel_ok or exact_gap(cfg, q, J, r, p_e, p_s, qp._dq) <= 1e-6
    res = qp.solve(q, J, r, p_e, p_s)  # and the axis: the optimum, not a zero step
    assert res.status == "optimal" and exact_gap(cfg, q, J, r, p_e, p_s, res.dq_rad) <= 1e-6
    assert cost(cfg, J, r, res.dq_rad) < cost(cfg, J, r, np.zeros(6)) - 1e-3


def test_daqp_answer_short_of_a_held_bound_is_rejected_and_solved_again() -> None:
    # The hypothesis example above, deterministic. DAQP returns dq2 = 1.29e-6 while holding the
    # q2_min bound (dq2 >= 0) with multiplier -519: feasible, stationary to 1e-13, but 6.7e-4 above
    # the optimal cost (-0.499330 vs -0.4999988; SLSQP, qrqp, qpOASES and OSQP agree on the latter).
    cfg = AxisQpConfig()
    q, J, p_e, p_s = state(DAQP_SHORT_OF_BOUND[0])
    r = DAQP_SHORT_OF_BOUND[1]
    qp = AxisQp(cfg, Q_MIN, Q_MAX, QD_MAX, PERIOD_S)
    ref = slsqp(cfg, q, J, r, p_e, p_s)
    assert ref.success
    # The first solver alone: whatever it answers, the gap bound must cover its distance to the optimum.
    qp._p[:] = np.concatenate([q, J.ravel(), r, p_e, p_s])
    qp._eval()
    assert cost(cfg, J, r, qp._dq) - cost(cfg, J, r, ref.x) <= qp._info[6] + 1e-9
    res = qp.solve(q, J, r, p_e, p_s)
    assert res.status == "optimal" and set(res.active) == {"q2_min", "q5_min", "q6_max"}
    assert cost(cfg, J, r, res.dq_rad) == pytest.approx(cost(cfg, J, r, ref.x), abs=1e-9)
    assert np.allclose(res.dq_rad, ref.x, atol=1e-8)
    assert abs(res.dq_rad[1]) <= 1e-9  # on the q2 bound, not 1.3e-6 short of it
    assert_kkt_optimal(cfg, q, J, r, p_e, p_s, res.dq_rad)
    assert gap_bound(cfg, q, J, r, p_e, p_s, res.dq_rad) <= 1e-9


def test_a_rejected_answer_is_solved_again_by_the_retry_solvers(monkeypatch: pytest.MonkeyPatch) -> None:
    q, J, p_e, p_s = state(Q_WORK)
    r = np.array([0.0, 1.0, 0.0])
    qp = AxisQp(AxisQpConfig(), Q_MIN, Q_MAX, QD_MAX, PERIOD_S)
    good = qp.solve(q, J, r, p_e, p_s)
    assert good.status == "optimal" and qp.n_retries == 0
    assert len(qp._retries) == 2  # after the compiled solver: DAQP, then DAQP in proximal-point mode

    def uncertified() -> None:  # feasible, but its gap bound says it may be 1e-3 above the optimum
        qp._info[:] = (0.0, 1.0, 0.0, 0.03, 0.0, 0.0, 1e-3)

    def raises() -> None:
        raise RuntimeError("solver crashed")

    monkeypatch.setattr(qp, "_eval", uncertified)
    retries = qp._retries
    for n_failing in (0, 1):  # the first retry answers, or fails and the second one answers
        monkeypatch.setattr(qp, "_retries", tuple((b, raises if k < n_failing else e) for k, (b, e) in enumerate(retries)))
        res = qp.solve(q, J, r, p_e, p_s)
        assert res.status == "optimal" and not res.fallback and qp.n_retries == 1 + n_failing
        assert np.allclose(res.v1, good.v1, atol=1e-9) and np.allclose(res.dq_rad, good.dq_rad, atol=1e-9)
        assert res.active == good.active


def test_solver_failures_are_rare_on_uniform_random_states() -> None:
    # DAQP misjudges ~0.1 % of random states as infeasible (degenerate vertices at dq = 0 with
    # joints on or past their margins) and the qrqp retry solves most of those; on the realistic
    # bench trajectory neither fails.
    rng = np.random.default_rng(2)
    n_failed = 0
    for planar in (True, False):
        qp = make_qp(planar=planar)
        for _ in range(250):
            q, J, p_e, p_s = state(rng.uniform(Q_MIN, Q_MAX))
            n_failed += qp.solve(q, J, unit(rng.normal(size=3)), p_e, p_s).status == "fallback_solver_failed"
    assert n_failed <= 3  # of 500


def test_matches_scipy_slsqp_on_random_instances() -> None:
    rng = np.random.default_rng(7)
    cfg = AxisQpConfig(planar=False, column_radius_m=0.3)
    qp = make_qp(planar=False, column_radius_m=0.3)
    for _ in range(25):
        q, J, p_e, p_s = state(Q_MIN + rng.uniform(0.05, 0.95, 6) * (Q_MAX - Q_MIN))
        r = unit(rng.normal(size=3))
        res = qp.solve(q, J, r, p_e, p_s)
        ref = slsqp(cfg, q, J, r, p_e, p_s)
        assert ref.success
        assert np.allclose(res.dq_rad, ref.x, atol=1e-6), (res.dq_rad, ref.x)


@pytest.mark.parametrize("solver", [s for s in AXIS_SOLVERS if s != "daqp"])
def test_other_solvers_agree_with_daqp_or_say_they_failed(solver: str) -> None:
    rng = np.random.default_rng(3)
    tol = 1e-5 if solver == "osqp" else 1e-7  # OSQP is a first-order method
    n_agree = 0
    for planar in (True, False):
        ref_qp, qp = make_qp(solver="daqp", planar=planar), make_qp(solver=solver, planar=planar)
        for _ in range(20):
            q, J, p_e, p_s = state(Q_MIN + rng.uniform(0.05, 0.95, 6) * (Q_MAX - Q_MIN))
            r = unit(rng.normal(size=3))
            a, b = ref_qp.solve(q, J, r, p_e, p_s), qp.solve(q, J, r, p_e, p_s)  # b is warm-started
            assert a.status != "fallback_solver_failed"
            if b.status == "fallback_solver_failed":  # qrqp cycles on ~6 % of these states
                assert b.fallback and np.allclose(b.v1, r) and not b.dq_rad.any()
                continue
            assert a.status == b.status and a.active == b.active
            assert np.allclose(a.dq_rad, b.dq_rad, atol=tol)
            assert np.allclose(a.v1, b.v1, atol=1e3 * tol)
            n_agree += 1
    assert n_agree >= 30


def test_random_full_rank_jacobians() -> None:
    rng = np.random.default_rng(11)
    cfg = AxisQpConfig(planar=False)
    qp = make_qp(planar=False)
    q, _, p_e, p_s = state(Q_WORK)
    for _ in range(50):
        J = rng.normal(scale=0.4, size=(6, 6))
        r = unit(rng.normal(size=3))
        res = qp.solve(q, J, r, p_e, p_s)
        assert res.status == "optimal"
        assert_feasible(cfg, q, J, r, p_e, p_s, res.dq_rad)
        assert_kkt_optimal(cfg, q, J, r, p_e, p_s, res.dq_rad)
