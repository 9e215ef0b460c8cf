"""The constrained first axis with exact kinematics: the thesis's sec. 3.5 problem as a CasADi NLP.

`AxisQp` (axis_qp.py) solves the problem with every zone linearised at the current joint angles q. This
module keeps its well-posed objective, box and linear rows, and evaluates the zones at the forward
kinematics of q + dq over the look-ahead step instead (controller/casadi_kinematics.py builds the graph
from the MJCF):

    min_dq  |J_p(q) dq - delta r_hat|² / delta² + mu |dq|²                (the QP's objective)
    s.t.    J_w(q) dq = 0, e_zᵀ J_p(q) dq = 0 (planar), r_hatᵀ J_p(q) dq >= 0   (the QP's linear rows)
            lbx <= dq <= ubx                                              (the QP's box)
            s_j(q + dq) >= min(s_j(q), 0)                                 zones, exact
    column: s = rho(p(q + dq)) - column_radius   floor: s = z - z_min (not planar)
    reach:  s = reach_radius - |p(q + dq) - p_shoulder(q + dq)|

A zone the state already violates may not get deeper, as in the QP, so dq = 0 stays feasible. Solvers:
"nlp-ipopt" (interior point) and "nlp-sqp" (CasADi's sqpmethod with qrqp inside), iteration-capped, built
once and called through `Function.buffer()`. Each solve starts from the previous period's answer, or, after
a reset or a failed solve, from the linearised QP's answer (AxisQp, DAQP; SQP) or from dq = 0 (IPOPT,
which wants an interior start). The QP is also the fallback: if
the NLP's answer is not accepted, the QP's v1 is returned with status "fallback_qp" (the QP's own fallback
statuses pass through when it has no answer either). An
answer is accepted when it is finite, violates no constraint by more than 1e-6 and is stationary (the
gradient of the Lagrangian with the solver's multipliers below 1e-6: an iteration cap that stopped the
solver early shows there); otherwise the QP's answer is used (above). The same `AxisQpResult` comes back.
"""

from __future__ import annotations

import dataclasses
import math
from time import perf_counter_ns
from typing import Any

import casadi as ca
import numpy as np

from controller.axis_qp import (
    AxisQp,
    _INPUT_MAX,
    _R_MIN,
    _VIOLATION_TOL,
    _ZERO_STEP_FRACTION,
    NLP_SOLVERS,
    AxisQpConfig,
    AxisQpResult,
    check_joint_limits,
    fallback_axis,
    step_box,
)
from controller.casadi_kinematics import CasadiKinematics
from controller.errors import ConfigError, ControllerError

_N_JOINTS = 6
_MAX_ITER = {"nlp-ipopt": 50, "nlp-sqp": 20}
_STATIONARITY_TOL = 1e-6  # |grad L|_inf at the answer; the cost is O(1) (misfit in steps delta)


def nlpsol_plugin(solver: str) -> tuple[str, dict[str, Any]]:
    """(CasADi nlpsol plugin, options) for one of NLP_SOLVERS: quiet, never raising on failure, capped."""
    if solver == "nlp-ipopt":
        return "ipopt", {
            "error_on_fail": False, "print_time": False,
            "ipopt": {"print_level": 0, "sb": "yes", "max_iter": _MAX_ITER[solver], "tol": 1e-10,
                      "warm_start_init_point": "yes", "mu_init": 1e-4, "bound_push": 1e-9, "bound_frac": 1e-9},
        }  # fmt: skip
    if solver == "nlp-sqp":
        return "sqpmethod", {
            "error_on_fail": False, "print_time": False, "print_header": False, "print_iteration": False,
            "print_status": False, "max_iter": _MAX_ITER[solver], "tol_pr": 1e-10, "tol_du": 1e-10,
            "qpsol": "qrqp", "qpsol_options": {"print_iter": False, "print_header": False, "print_info": False,
                                               "error_on_fail": False},
        }  # fmt: skip
    raise ConfigError(f"solver={solver!r} is not an NLP solver; valid: {', '.join(NLP_SOLVERS)}")


class AxisNlp:
    """Constrained first axis v1 closest to a reference direction r, with the zones at exact kinematics."""

    def __init__(
        self,
        cfg: AxisQpConfig,
        q_min_rad: np.ndarray,
        q_max_rad: np.ndarray,
        qd_max_rad_s: np.ndarray,
        period_s: float,
        kinematics: CasadiKinematics | None = None,
    ) -> None:
        q_min, q_max, qd_max = check_joint_limits(q_min_rad, q_max_rad, qd_max_rad_s, cfg.margin_rad)
        if not (period_s > 0.0 and cfg.horizon_s >= period_s):
            raise ConfigError(f"period_s={period_s} must be > 0 and <= horizon_s={cfg.horizon_s}")
        if cfg.solver not in NLP_SOLVERS:
            raise ConfigError(f"qp.solver={cfg.solver!r} is not an NLP solver; valid: {', '.join(NLP_SOLVERS)}")
        self.cfg = cfg
        kin = kinematics if kinematics is not None else CasadiKinematics()
        function, n_g = _build(cfg, q_min, q_max, qd_max, kin)
        # Inputs: P = [q (6), r (3)], x0, lam_x0, lam_g0. Outputs: dq, lam_x, lam_g, info.
        self._p = np.zeros(9)
        self._q, self._r = self._p[0:6], self._p[6:9]
        self._x0, self._lam_x0, self._lam_g0 = np.zeros(6), np.zeros(6), np.zeros(n_g)
        self._dq, self._lam_x, self._lam_g = np.zeros(6), np.zeros(6), np.zeros(n_g)
        self._info = np.zeros(6)  # v_hat (3), |v|, worst violation, stationarity residual
        self._buffer, self._eval = function.buffer()
        for i, array in enumerate((self._p, self._x0, self._lam_x0, self._lam_g0)):
            self._buffer.set_arg(i, memoryview(array))
        for i, array in enumerate((self._dq, self._lam_x, self._lam_g, self._info)):
            self._buffer.set_res(i, memoryview(array))
        self._function = function  # keeps the buffer's Function alive
        self._v1_last = (1.0, 0.0, 0.0)
        self._warm = False  # x0/lam hold the previous period's accepted answer
        # SQP starts cold from the QP's answer; the interior point starts from dq = 0 (always feasible,
        # interior): started on the QP's active bounds it took 40 % longer (measured, `vaf bench qp`)
        self._qp_start = cfg.solver == "nlp-sqp"
        self._qp = AxisQp(dataclasses.replace(cfg, solver="daqp"), q_min, q_max, qd_max, period_s)
        self.fail_solves = False  # fault injection, as AxisQp.fail_solves (the QP fallback fails too)

    def reset(self) -> None:
        """Forget the previous task: no warm start from it, and the fallback axis back to world x."""
        self.reset_warm_start()
        self._v1_last = (1.0, 0.0, 0.0)
        self._qp.reset()

    def solve(
        self,
        q_rad: np.ndarray,
        J_grip: np.ndarray,
        r: np.ndarray,
        p_world_grip: np.ndarray,
        p_world_shoulder: np.ndarray,
    ) -> AxisQpResult:
        """v1 for joint state q_rad and reference axis r (the kinematic arguments are AxisQp's signature: the
        NLP computes J, p_e and p_s itself from q, exactly)."""
        t0 = perf_counter_ns()
        if q_rad.shape != (6,) or r.shape != (3,):
            raise ControllerError(f"expected q (6,), r (3,); got {q_rad.shape}, {r.shape}")
        self._q[:] = q_rad
        self._r[:] = r
        rx, ry, rz = self._r.tolist()
        r_norm = math.hypot(rx, ry) if self.cfg.planar else math.sqrt(rx * rx + ry * ry + rz * rz)
        if not (float(np.abs(self._p).max()) < _INPUT_MAX and r_norm > _R_MIN):  # False for NaN too
            return self._fallback("fallback_bad_input", t0)
        qp_res: AxisQpResult | None = None
        if not self._warm and self._qp_start:  # start from the linearised problem's answer
            self._qp.fail_solves = self.fail_solves
            qp_res = self._qp.solve(q_rad, J_grip, r, p_world_grip, p_world_shoulder)
            self._x0[:] = qp_res.dq_rad
            self._lam_x0[:] = 0.0
            self._lam_g0[:] = 0.0
        try:
            if self.fail_solves:
                raise RuntimeError("injected solver failure")
            self._eval()
            v_hat_x, v_hat_y, v_hat_z, v_norm, violation, stationarity = self._info.tolist()
            accepted = (math.isfinite(v_norm) and violation <= _VIOLATION_TOL and stationarity <= _STATIONARITY_TOL
                        and bool(np.all(np.isfinite(self._dq))))  # fmt: skip
        except RuntimeError:
            accepted = False
        if not accepted:
            self.reset_warm_start()
            if qp_res is None:
                self._qp.fail_solves = self.fail_solves
                qp_res = self._qp.solve(q_rad, J_grip, r, p_world_grip, p_world_shoulder)
            self._v1_last = tuple(qp_res.v1.tolist())
            status = "fallback_qp" if qp_res.status == "optimal" else qp_res.status
            return qp_res._replace(status=status, fallback=True, solve_us=(perf_counter_ns() - t0) * 1e-3)
        self._x0[:] = self._dq
        self._lam_x0[:] = self._lam_x
        self._lam_g0[:] = self._lam_g
        self._warm = True
        if v_norm < _ZERO_STEP_FRACTION * self.cfg.step_m:
            return self._fallback("fallback_zero_step", t0, self._dq.copy())
        self._v1_last = (v_hat_x, v_hat_y, v_hat_z)
        return AxisQpResult(np.array(self._v1_last), "optimal", False, (), (perf_counter_ns() - t0) * 1e-3, self._dq.copy())

    def reset_warm_start(self) -> None:
        """The next solve starts from the QP's answer."""
        self._x0[:] = 0.0
        self._lam_x0[:] = 0.0
        self._lam_g0[:] = 0.0
        self._warm = False

    def _fallback(self, status: str, t0: int, dq_rad: np.ndarray | None = None) -> AxisQpResult:
        """r_hat (planar: xy renormalised) if r is a usable direction, else the last v1 (as AxisQp)."""
        self._v1_last = fallback_axis(self._r, self.cfg.planar, self._v1_last)
        dq = np.zeros(6) if dq_rad is None else dq_rad
        return AxisQpResult(np.array(self._v1_last), status, True, (), (perf_counter_ns() - t0) * 1e-3, dq)


def _build(
    cfg: AxisQpConfig, q_min: np.ndarray, q_max: np.ndarray, qd_max: np.ndarray, kin: CasadiKinematics
) -> tuple[ca.Function, int]:
    """CasADi Function (P, x0, lam_x0, lam_g0) -> (dq, lam_x, lam_g, info), and the number of rows of g."""
    P = ca.SX.sym("P", 9)
    dq = ca.SX.sym("dq", _N_JOINTS)
    q, r = P[0:6], P[6:9]
    if cfg.planar:
        r = ca.vertcat(r[0], r[1], 0.0)
    r_hat = r / ca.norm_2(r)
    J = kin.jacobian_grip(q)
    J_p, J_w = J[0:3, :], J[3:6, :]
    v = J_p @ dq  # linear displacement of the grip, as the QP's objective (eq. 3.32)
    p0, _, ps0, _ = kin.fk(q)
    p1, _, ps1, _ = kin.fk(q + dq)

    lbx, ubx = step_box(cfg, q, q_min, q_max, qd_max)[-2:]  # the QP's box

    def slacks(p: ca.SX, p_s: ca.SX) -> list[ca.SX]:
        out = [ca.norm_2(p[0:2]) - cfg.column_radius_m]
        if not cfg.planar:
            out.append(p[2] - cfg.z_min_m)
        out.append(cfg.reach_radius_m - ca.norm_2(p - p_s))
        return out

    s0, s1 = slacks(p0, ps0), slacks(p1, ps1)
    equalities = ([J_w @ dq] if cfg.hold_orientation else []) + ([v[2]] if cfg.planar else [])
    g_eq = ca.vertcat(*equalities) if equalities else ca.SX(0, 1)
    n_eq = g_eq.shape[0]
    g = ca.vertcat(g_eq, *s1, ca.dot(r_hat, v))
    lbg = ca.vertcat(ca.DM.zeros(n_eq), *[ca.fmin(s, 0.0) for s in s0], 0.0)
    ubg = ca.vertcat(ca.DM.zeros(n_eq), ca.DM.inf(len(s1) + 1))
    cost = ca.sumsqr(v / cfg.step_m - r_hat) + cfg.mu * ca.sumsqr(dq)

    plugin, options = nlpsol_plugin(cfg.solver)
    solver = ca.nlpsol("axis_nlp", plugin, {"x": dq, "p": P, "f": cost, "g": g}, options)
    bounds = ca.Function("axis_nlp_bounds", [P], [lbx, ubx, lbg, ubg])
    x = ca.SX.sym("x", _N_JOINTS)
    v_x = ca.substitute(v, dq, x)
    if cfg.planar:
        v_x = ca.vertcat(v_x[0], v_x[1], 0.0)
    v_norm = ca.norm_2(v_x)
    g_x = ca.substitute(g, dq, x)
    violation = ca.mmax(ca.vertcat(lbx - x, x - ubx, lbg - g_x, g_x - ubg, 0.0))
    # Stationarity of the Lagrangian with the solver's multipliers (CasADi's sign convention:
    # grad f + J_gᵀ lam_g + lam_x = 0): an iteration-capped solve that stopped early shows here.
    lam_x, lam_g = ca.SX.sym("lam_x", _N_JOINTS), ca.SX.sym("lam_g", g.shape[0])
    f_x = ca.substitute(cost, dq, x)
    stationarity = ca.norm_inf(ca.gradient(f_x, x) + ca.mtimes(ca.jacobian(g_x, x).T, lam_g) + lam_x)
    # densify: a buffer writes only structural nonzeros (planar v_z is one), which would shift the entries
    post = ca.Function(
        "axis_nlp_post", [P, x, lam_x, lam_g],
        [ca.densify(ca.vertcat(v_x / ca.fmax(v_norm, 1e-300), v_norm, violation, stationarity))],
    )  # fmt: skip

    P_mx = ca.MX.sym("P", 9)
    x0, lam_x0, lam_g0 = ca.MX.sym("x0", 6), ca.MX.sym("lam_x0", 6), ca.MX.sym("lam_g0", g.shape[0])
    lbx_mx, ubx_mx, lbg_mx, ubg_mx = bounds(P_mx)
    x0_clipped = ca.fmin(ca.fmax(x0, lbx_mx), ubx_mx)  # a warm start inside the box
    sol = solver(x0=x0_clipped, p=P_mx, lbx=lbx_mx, ubx=ubx_mx, lbg=lbg_mx, ubg=ubg_mx, lam_x0=lam_x0, lam_g0=lam_g0)
    function = ca.Function(
        "axis_nlp_step",
        [P_mx, x0, lam_x0, lam_g0],
        [sol["x"], sol["lam_x"], sol["lam_g"], post(P_mx, sol["x"], sol["lam_x"], sol["lam_g"])],
        ["P", "x0", "lam_x0", "lam_g0"],
        ["dq", "lam_x", "lam_g", "info"],
    )
    return function, int(g.shape[0])
