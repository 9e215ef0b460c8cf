"""First ellipsoid axis that respects the robot's limits (ALGORITHM.md §6, thesis sec. 3.5).

The thesis's fmincon form is degenerate (dq = 0 satisfies every constraint with cost 0), so
this module solves the well-posed QP, with r_hat = r/|r| (planar: the xy part of r, renormalised):

    min_dq  |J_p dq - delta r_hat|² / delta² + mu |dq|²
    s.t.    J_w dq = 0                         if hold_orientation (handle orientation held)
            e_zᵀ J_p dq = 0                    if planar (v1 horizontal, ALGORITHM.md §7)
            lbx <= dq <= ubx                   box: joint margins, look-ahead speed, wrist
            n_jᵀ J_p dq >= min(-s_j, 0)        linearised zones j: column, floor, reach
            r_hatᵀ J_p dq >= 0                 never turn against r

The misfit is measured in steps delta so that the regulariser bends the direction by only
~mu delta²/sigma_min(J_p)² (about 1e-7 at a working pose) while keeping the step unique.

Box, per joint i (speed bound over the look-ahead horizon T_h):

    lbx_i = max(min(q_min_i + margin - q_i, 0), -qd_max_i T_h)
    ubx_i = min(max(q_max_i - margin - q_i, 0), +qd_max_i T_h)
    wrist, on the side q5 is on:  q5 >= 0: lbx_5 >= min(q5_min - q5, 0)
                                  q5 <  0: ubx_5 <= max(-q5_min - q5, 0)

Zones, each with a signed slack s_j (> 0 inside the allowed region) and unit normal n_j,
so that n_jᵀ(p_e + J_p dq) >= b_j reads n_jᵀ J_p dq >= -s_j:

    column: s = rho - column_radius,  n = (x, y, 0)/rho   (rho = horizontal distance to the z axis)
    floor:  s = z - z_min,            n = e_z             (dropped when planar: implied by e_zᵀ J_p dq = 0)
    reach:  s = reach_radius - |p_e - p_s|,  n = -(p_e - p_s)/|p_e - p_s|   (p_s: shoulder, J2)

The clamps min(., 0) / max(., 0) relax a constraint the current state already violates to
"do not go deeper", so dq = 0 is always feasible and the QP is never infeasible: constraints
that leave no admissible motion show up as a zero step. Relaxed constraints are always listed
in `active`. The result v1 = J_p dq*/|J_p dq*| (planar: xy part renormalised). Otherwise v1
falls back to r_hat (or, if r has no usable direction, the last v1), with `fallback` set and
status
    "fallback_bad_input"      an input entry non-finite or >= 1e6, or |r| (planar: |r_xy|) ~ 0;
    "fallback_zero_step"      |J_p dq*| < 1e-3 delta (no admissible motion, or J_p rank-deficient);
    "fallback_solver_failed"  no solve (the configured solver's, then the retries below) gives an
                              accepted answer.

Accepting an answer. The solver's own "success" is not trusted: an answer x with multipliers
(lam_x, lam_g) (CasADi's signs: > 0 on an upper bound, < 0 on a lower one) is accepted only if it
violates no constraint by more than 1e-6 and its optimality gap bound B <= 1e-6, where, with f
the cost, z = (x, g(x)) the bounded quantities, [lo, hi] their bounds (the rows' infinite upper
bound replaced by sum_j |J_p e_j| max(|lbx_j|, |ubx_j|), which no point of the box exceeds) and
s = grad f(x) + lam_x + (dg/ddq)ᵀ lam_g the stationarity residual,

    B = sum_i  max(lam_i, 0) (hi_i - z_i) + max(-lam_i, 0) (z_i - lo_i)
        + sum_j |s_j| max(ubx_j - x_j, x_j - lbx_j).

By convexity f(x) - f(y) <= B for every feasible y, whatever the multipliers, so an accepted
answer's cost is within 1e-6 of the optimum and, as f - f* >= |J_p (x - x*)|²/delta², its step
J_p x within 1e-3 delta of the optimal one. (DAQP can stop on a working set whose LDL factors have
lost accuracy -- H's eigenvalues span 2 mu to ~1e3, so pivots range over ~12 decades -- and report
"optimal" for a point ~1e-6 rad off a bound it holds with a multiplier of ~500: feasible, stationary
to 1e-13, but with B ~ 7e-4. Correct answers have B < 1e-9 on the bench trajectory.) B is computed, so it is
only as good as its rounding: the compiled solver adds that rounding to B before the test (axis_qp_kernel.py,
DIAG_GAP_ROUNDING; multipliers ~1e9 once made a computed B of 6.4e-7 out of a true gap of 1.1e-3). A rejected
answer is solved again, from a cold start, by other methods in turn (`retry_solvers`: after the compiled
solver DAQP, after DAQP qrqp, then DAQP in proximal-point mode) under the same test; `n_retries` counts the
solves that needed them.

Solvers. The default, "active_set", is the compiled exact solver of axis_qp_kernel.py (null-space QR and a
primal active set from dq = 0; ~2.5 µs a solve against DAQP's ~5.5 µs), which returns the same outputs as the
CasADi graph below and applies the acceptance test itself. The CasADi qpsol plugins (SOLVERS) are its
references and its retries: per solver the problem is built once as a CasADi Function (bounds, QP and
post-processing in one graph) and called through `Function.buffer()` on preallocated numpy arrays.
"""

import math
from dataclasses import dataclass, field
from time import perf_counter_ns
from typing import Any, NamedTuple

import casadi as ca
import numpy as np

from controller.axis_qp_kernel import AxisQpKernel
from controller.errors import ConfigError, ControllerError, check

SOLVERS = ("daqp", "qrqp", "qpoases", "osqp")  # CasADi qpsol plugins
# "active_set": the compiled exact solver of axis_qp_kernel.py (the default); the CasADi plugins are its references
AXIS_SOLVERS = ("active_set", *SOLVERS)
NLP_SOLVERS = ("nlp-ipopt", "nlp-sqp")  # the same problem with the zones at exact kinematics (axis_nlp.py)
_WARM_STARTED = ("qrqp", "qpoases", "osqp")  # solvers that use x0 / lam_x0 / lam_g0
# DAQP for a last retry: proximal-point iterations (H + eps I per subproblem) and a finer
# singularity threshold on the LDL pivots (DAQP's default zero_tol is 1e-11).
_DAQP_PROX_OPTIONS = {"zero_tol": 1e-14, "eps_prox": 1e-4}

_N_JOINTS = 6
_WRIST = 4  # 0-based index of joint 5
_ACTIVE_TOL = 1e-8  # [rad] or [m]: a bound this close to the solution counts as active
_VIOLATION_TOL = 1e-6  # [rad] or [m]: a solver answer violating a constraint more is rejected
_GAP_TOL = 1e-6  # a solver answer whose optimality gap bound B (cost units, see above) is larger is rejected
_ZERO_STEP_FRACTION = 1e-3  # |J_p dq*| below this fraction of delta is a zero step
_R_MIN = 1e-12  # |r| (planar: |r_xy|) below this is not a direction
_INPUT_MAX = 1e6  # an input entry this large (or non-finite) is bad input


def retry_solvers(solver: str) -> tuple[tuple[str, dict[str, Any]], ...]:
    """(solver, qpsol options) of the solves, cold-started, tried in turn after `solver`'s answer
    fails the acceptance test: another active-set method, then DAQP in proximal-point mode
    (not qpOASES: it prints a banner on its first solve, which would happen inside the loop)."""
    prox = qpsol_options("daqp")
    prox["daqp"] = prox["daqp"] | _DAQP_PROX_OPTIONS
    first = "qrqp" if solver == "daqp" else "daqp"  # after the compiled solver: DAQP, then DAQP in proximal mode
    return (first, qpsol_options(first)), ("daqp", prox)


def qpsol_options(solver: str) -> dict[str, Any]:
    """CasADi qpsol options for `solver`: quiet, never raising on failure, tight tolerances."""
    check.choice("solver", solver, SOLVERS)
    opts: dict[str, Any] = {"error_on_fail": False}
    if solver == "daqp":
        # primal_tol 1e-10 made DAQP call degenerate states (several relaxed bounds plus the
        # equalities, dq = 0 feasible) infeasible; at 1e-8 it solves them, within ~1e-6 of exact.
        opts["daqp"] = {"primal_tol": 1e-8, "iter_limit": 200}
    elif solver == "qrqp":
        opts |= {"print_iter": False, "print_header": False, "print_info": False, "max_iter": 200}
    elif solver == "qpoases":
        opts |= {"printLevel": "none", "nWSR": 200, "enableEqualities": True}  # fails in TQ otherwise
    else:  # osqp: its default tolerances (1e-3) are loose at this scale
        opts["osqp"] = {"verbose": False, "eps_abs": 1e-10, "eps_rel": 1e-10, "polish": False, "max_iter": 4000}
    return opts


@dataclass(frozen=True)
class AxisQpConfig:
    """Settings of the constrained-axis QP (defaults for the IRB140 and its handle)."""

    solver: str = "active_set"  # AXIS_SOLVERS or NLP_SOLVERS
    step_m: float = 0.03  # delta, look-ahead step of the grip [m]
    horizon_s: float = 0.05  # T_h: time to move delta at a brisk 0.6 m/s [s]
    mu: float = 1e-4  # regulariser on |dq|², misfit measured in steps delta [1/rad²]
    margin_rad: float = math.radians(5.0)  # kept from every joint limit [rad]
    column_radius_m: float = 0.25  # keep-out cylinder around the world z axis [m]
    z_min_m: float = 0.10  # lowest grip height (floor / table) [m]
    reach_radius_m: float = 0.70  # grip distance from the shoulder (J2) [m]
    q5_min_rad: float = math.radians(10.0)  # wrist singularity keep-out |q5| >= q5_min [rad]
    # v1 horizontal; in a ControllerConfig it follows admittance.planar (one setting, not written to TOML)
    planar: bool = field(default=True, metadata={"derived_from": "admittance.planar"})
    hold_orientation: bool = True  # J_w dq = 0

    def __post_init__(self) -> None:
        check.choice("solver", self.solver, AXIS_SOLVERS + NLP_SOLVERS)
        for name in ("step_m", "horizon_s", "mu", "reach_radius_m"):
            check.positive(name, getattr(self, name))
        for name in ("margin_rad", "column_radius_m"):
            check.non_negative(name, getattr(self, name))
        check.finite("z_min_m", self.z_min_m, "m")
        check.in_range("q5_min_rad", self.q5_min_rad, 0.0, math.pi / 2, "rad", hi_open=True, note="(below pi/2)")
        for name in ("planar", "hold_orientation"):
            check.flag(name, getattr(self, name))


class AxisQpResult(NamedTuple):
    """Outcome of one axis solve."""

    v1: np.ndarray  # (3,) unit vector, world frame
    status: str  # "optimal" | "fallback_bad_input" | "fallback_zero_step" | "fallback_solver_failed"
    fallback: bool  # True when v1 is not the QP's answer
    active: tuple[str, ...]  # active or relaxed constraints, e.g. ("q3_max", "column")
    solve_us: float  # wall time of the whole solve() call [µs]
    dq_rad: np.ndarray  # (6,) QP step (zeros when the QP gave no usable answer)


_N_INFO = 7  # info output: v_hat (3), |v|, violation, n_flags, gap bound B


def check_joint_limits(
    q_min_rad: np.ndarray, q_max_rad: np.ndarray, qd_max_rad_s: np.ndarray, margin_rad: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Validated float copies of the (6,) joint limits; raise ConfigError if unusable."""
    q_min, q_max, qd_max = (
        np.array(check.vector(name, value, _N_JOINTS), dtype=float)
        for name, value in (("q_min_rad", q_min_rad), ("q_max_rad", q_max_rad), ("qd_max_rad_s", qd_max_rad_s))
    )
    if not np.all(q_max - q_min > 2.0 * margin_rad):
        raise ConfigError(
            f"joint ranges q_max_rad - q_min_rad = {q_max - q_min} must exceed 2 * margin_rad = {2 * margin_rad}"
        )
    if not np.all(qd_max > 0.0):
        raise ConfigError(f"qd_max_rad_s={qd_max} must be > 0 for every joint")
    return q_min, q_max, qd_max


class AxisQp:
    """Constrained first axis v1 closest to a reference direction r (ALGORITHM.md §6)."""

    def __init__(
        self,
        cfg: AxisQpConfig,
        q_min_rad: np.ndarray,
        q_max_rad: np.ndarray,
        qd_max_rad_s: np.ndarray,
        period_s: float,
    ) -> None:
        q_min, q_max, qd_max = check_joint_limits(q_min_rad, q_max_rad, qd_max_rad_s, cfg.margin_rad)
        check.positive("period_s", period_s, "s")
        check.less("period_s", period_s, "horizon_s", cfg.horizon_s, "s", strict=False)
        self.cfg = cfg
        compiled = cfg.solver == "active_set"
        casadi_solvers = retry_solvers(cfg.solver)
        if not compiled:
            casadi_solvers = ((cfg.solver, qpsol_options(cfg.solver)), *casadi_solvers)
        self._names, *functions = _build(cfg, q_min, q_max, qd_max, casadi_solvers)
        # Inputs: P = [q (6), J row-major (36), r (3), p_e (3), p_s (3)], x0, lam_x0, lam_g0.
        self._p = np.zeros(51)
        self._q, self._r = self._p[0:6], self._p[42:45]
        self._J = self._p[6:42].reshape(6, 6)
        self._pe, self._ps = self._p[45:48], self._p[48:51]
        n_rows = functions[0].size1_in(3)
        self._x0, self._lam_x0, self._lam_g0 = np.zeros(6), np.zeros(6), np.zeros(n_rows)
        cold = (np.zeros(6), np.zeros(6), np.zeros(n_rows))  # the retries' start, never written
        # Outputs (shared by all solves): dq, lam_x, lam_g, info (_N_INFO), flags; with the compiled solver, views
        # of its output array, which the CasADi retries write into as well.
        self.kernel: AxisQpKernel | None = None  # the compiled solver (also run by the controller's compiled period)
        if compiled:
            self.kernel = kernel = AxisQpKernel(cfg, q_min, q_max, qd_max)
            assert kernel.names == self._names and kernel.layout.n_g == n_rows
            self._dq, self._lam_x, self._lam_g = kernel.dq, kernel.lam_x, kernel.lam_g
            self._info, self._flags = kernel.info, kernel.flags
            call = _KernelCall(kernel, self._p)
            call.evaluate()  # the first call loads (or compiles) the kernel: here, never in a control period
            self._buffer, self._eval = call, call.evaluate
            retry_functions = functions
        else:
            self._dq, self._lam_x, self._lam_g = np.zeros(6), np.zeros(6), np.zeros(n_rows)
            self._info = np.zeros(_N_INFO)
            self._flags = np.zeros(len(self._names))
            self._buffer, self._eval = functions[0].buffer()
            retry_functions = functions[1:]
        self._retries = tuple(f.buffer() for f in retry_functions)  # (buffer, evaluate) each
        inputs = [(retry_buffer, (self._p, *cold)) for retry_buffer, _ in self._retries]
        if not compiled:
            inputs.append((self._buffer, (self._p, self._x0, self._lam_x0, self._lam_g0)))
        results = (self._dq, self._lam_x, self._lam_g, self._info, self._flags)
        for buffer, args in inputs:
            for i, array in enumerate(args):
                buffer.set_arg(i, memoryview(array))
            for i, array in enumerate(results):
                buffer.set_res(i, memoryview(array))
        self._functions = (*functions, cold)  # keep the buffers' Functions and arrays alive
        self._warm_start = cfg.solver in _WARM_STARTED
        self.n_retries = 0  # solves whose first answer was rejected (diagnostics)
        self._v1_last = (1.0, 0.0, 0.0)  # returned when r is unusable before any good axis
        self.fail_solves = False  # fault injection: every solve reports "fallback_solver_failed"

    def reset(self) -> None:
        """Forget the previous task: no warm start from it, and the fallback axis back to world x."""
        self._x0[:] = 0.0
        self._lam_x0[:] = 0.0
        self._lam_g0[:] = 0.0
        self._v1_last = (1.0, 0.0, 0.0)

    def solve(
        self,
        q_rad: np.ndarray,
        J_grip: np.ndarray,
        r: np.ndarray,
        p_world_grip: np.ndarray,
        p_world_shoulder: np.ndarray,
    ) -> AxisQpResult:
        """v1 for joint state q_rad, grip Jacobian J_grip (6, 6) [linear; angular], reference axis r."""
        t0 = perf_counter_ns()
        if J_grip.shape != (6, 6) or q_rad.shape != (6,) or r.shape != (3,):
            raise ControllerError(f"expected q (6,), J (6, 6), r (3,); got {q_rad.shape}, {J_grip.shape}, {r.shape}")
        if p_world_grip.shape != (3,) or p_world_shoulder.shape != (3,):
            raise ControllerError(f"expected points (3,); got {p_world_grip.shape}, {p_world_shoulder.shape}")
        self._q[:] = q_rad
        self._J[:] = J_grip
        self._r[:] = r
        self._pe[:] = p_world_grip
        self._ps[:] = p_world_shoulder
        rx, ry, rz = self._r.tolist()
        r_norm = math.hypot(rx, ry) if self.cfg.planar else math.sqrt(rx * rx + ry * ry + rz * rz)
        if not (float(np.abs(self._p).max()) < _INPUT_MAX and r_norm > _R_MIN):  # False for NaN too
            return self._fallback("fallback_bad_input", (), t0)
        if self.fail_solves:
            return self._fallback("fallback_solver_failed", (), t0)
        info = self._accepted(self._buffer, self._eval)
        if info is None:
            self.n_retries += 1
            for buffer, evaluate in self._retries:
                info = self._accepted(buffer, evaluate)
                if info is not None:
                    break
            else:
                self._x0[:] = 0.0
                self._lam_x0[:] = 0.0
                self._lam_g0[:] = 0.0
                return self._fallback("fallback_solver_failed", (), t0)
        v_hat_x, v_hat_y, v_hat_z, v_norm, _, n_flags, _ = info
        if self._warm_start:
            self._x0[:] = self._dq
            self._lam_x0[:] = self._lam_x
            self._lam_g0[:] = self._lam_g
        active: tuple[str, ...] = ()
        if n_flags > 0.5:
            active = tuple(name for name, flag in zip(self._names, self._flags.tolist()) if flag > 0.5)
        if v_norm < _ZERO_STEP_FRACTION * self.cfg.step_m:
            return self._fallback("fallback_zero_step", active, t0, self._dq.copy())
        self._v1_last = (v_hat_x, v_hat_y, v_hat_z)
        v1 = np.array(self._v1_last)
        return AxisQpResult(v1, "optimal", False, active, (perf_counter_ns() - t0) * 1e-3, self._dq.copy())

    def _accepted(self, buffer: Any, evaluate: Any) -> list[float] | None:
        """Run one solve into the shared outputs; its info if the answer passes the acceptance test."""
        try:
            evaluate()
        except RuntimeError:  # CasADi raises on ill-posed data; never let it reach the loop
            return None
        info = self._info.tolist()
        # A failed solve leaves ret() != 0 and zeros in the outputs; NaN fails the other tests.
        if buffer.ret() == 0 and math.isfinite(info[3]) and info[4] <= _VIOLATION_TOL and info[6] <= _GAP_TOL:
            return info
        return None

    def _fallback(
        self, status: str, active: tuple[str, ...], t0: int, dq_rad: np.ndarray | None = None
    ) -> AxisQpResult:
        """r_hat (planar: xy renormalised) if r is a usable direction, else the last v1."""
        self._v1_last = fallback_axis(self._r, self.cfg.planar, self._v1_last)
        dq = np.zeros(_N_JOINTS) if dq_rad is None else dq_rad
        return AxisQpResult(np.array(self._v1_last), status, True, active, (perf_counter_ns() - t0) * 1e-3, dq)


class _KernelCall:
    """The compiled solver behind the interface of a CasADi Function's buffer: `evaluate()`, then `ret()`
    (0 when the answer passed the kernel's own check, which is `_accepted`'s test)."""

    def __init__(self, kernel: AxisQpKernel, p: np.ndarray) -> None:
        self._solve, self._p = kernel.solve, p
        self._code = 0

    def evaluate(self) -> None:
        self._code = self._solve(self._p)

    def ret(self) -> int:
        return self._code


def fallback_axis(r: np.ndarray, planar: bool, v1_last: tuple[float, float, float]) -> tuple[float, float, float]:
    """The axis when the solver gives none: r_hat (planar: its xy part renormalised) if r is a usable
    direction, else the last good axis (shared by the QP and the NLP, axis_nlp.py)."""
    rx, ry, rz = r.tolist()
    if planar:
        rz = 0.0
    r_norm = math.sqrt(rx * rx + ry * ry + rz * rz)
    if math.isfinite(r_norm) and r_norm > _R_MIN:
        return (rx / r_norm, ry / r_norm, rz / r_norm)
    return v1_last


class StepBox(NamedTuple):
    """The box on the look-ahead step dq (module docstring) and the pieces the active-set flags need."""

    step_max: np.ndarray  # (6,) qd_max T_h [rad]
    lb_pos: ca.SX  # (6,) joint margins, relaxed to "no deeper" inside them
    ub_pos: ca.SX
    upper_side: ca.SX  # q5 >= 0
    lb_wrist: ca.SX
    ub_wrist: ca.SX
    lbx: ca.SX  # (6,) the box
    ubx: ca.SX


def step_box(cfg: AxisQpConfig, q: ca.SX, q_min: np.ndarray, q_max: np.ndarray, qd_max: np.ndarray) -> StepBox:
    """The box bounds on dq at q (shared by the QP and the exact-kinematics NLP, axis_nlp.py)."""
    step_max = qd_max * cfg.horizon_s
    lb_pos = ca.fmin(q_min + cfg.margin_rad - q, 0.0)
    ub_pos = ca.fmax(q_max - cfg.margin_rad - q, 0.0)
    q5 = q[_WRIST]
    upper_side = q5 >= 0.0
    lb_wrist = ca.if_else(upper_side, ca.fmin(cfg.q5_min_rad - q5, 0.0), -math.inf)
    ub_wrist = ca.if_else(upper_side, math.inf, ca.fmax(-cfg.q5_min_rad - q5, 0.0))
    lbx = ca.fmax(lb_pos, -step_max)
    ubx = ca.fmin(ub_pos, step_max)
    lbx[_WRIST] = ca.fmax(lbx[_WRIST], lb_wrist)
    ubx[_WRIST] = ca.fmin(ubx[_WRIST], ub_wrist)
    return StepBox(step_max, lb_pos, ub_pos, upper_side, lb_wrist, ub_wrist, lbx, ubx)


def _build(
    cfg: AxisQpConfig,
    q_min: np.ndarray,
    q_max: np.ndarray,
    qd_max: np.ndarray,
    solvers: tuple[tuple[str, dict[str, Any]], ...],
) -> tuple[Any, ...]:
    """Constraint names, then per (solver, qpsol options) a CasADi Function
    (P, x0, lam_x0, lam_g0) -> (dq, lam_x, lam_g, info, flags)."""
    P = ca.SX.sym("P", 51)
    dq = ca.SX.sym("dq", _N_JOINTS)
    q = P[0:6]
    J = ca.reshape(P[6:42], 6, 6).T  # numpy row-major -> CasADi column-major
    J_p, J_w = J[0:3, :], J[3:6, :]  # (3, 6) each
    r = P[42:45]
    if cfg.planar:
        r = ca.vertcat(r[0], r[1], 0.0)
    r_hat = r / ca.norm_2(r)
    p_e, p_s = P[45:48], P[48:51]
    v = J_p @ dq  # (3,) grip displacement [m], eq. 3.32

    # Box: joint margins (relaxed when already inside the margin), look-ahead speed, wrist.
    box = step_box(cfg, q, q_min, q_max, qd_max)
    step_max, lb_pos, ub_pos, upper_side, lb_wrist, ub_wrist, lbx, ubx = box
    q5 = q[_WRIST]

    # Rows: equalities first, then zones n_jᵀ J_p dq >= min(-s_j, 0), then r_hatᵀ J_p dq >= 0.
    equalities = []
    if cfg.hold_orientation:
        equalities.append(J_w @ dq)
    if cfg.planar:
        equalities.append(v[2])
    rho = ca.norm_2(p_e[0:2])
    n_column = ca.vertcat(p_e[0], p_e[1], 0.0) / ca.fmax(rho, 1e-9)
    d_shoulder = ca.norm_2(p_e - p_s)
    n_reach = -(p_e - p_s) / ca.fmax(d_shoulder, 1e-9)
    zones = [("column", n_column, rho - cfg.column_radius_m)]
    if not cfg.planar:
        zones.append(("floor", ca.DM([0.0, 0.0, 1.0]), p_e[2] - cfg.z_min_m))
    zones.append(("reach", n_reach, cfg.reach_radius_m - d_shoulder))
    normals = [n for _, n, _ in zones] + [r_hat]  # inequality rows n_kᵀ v, |n_k| = 1
    rows = [ca.dot(n, v) for n in normals]
    g_eq = ca.vertcat(*equalities) if equalities else ca.SX(0, 1)
    g = ca.vertcat(g_eq, *rows)
    n_eq = g_eq.shape[0]
    lbg = ca.vertcat(ca.DM.zeros(n_eq), *[ca.fmin(-s, 0.0) for _, _, s in zones], 0.0)
    ubg = ca.vertcat(ca.DM.zeros(n_eq), ca.DM.inf(len(zones) + 1))

    cost = ca.sumsqr(v / cfg.step_m - r_hat) + cfg.mu * ca.sumsqr(dq)
    qp = {"x": dq, "p": P, "f": cost, "g": g}
    bounds = ca.Function("axis_bounds", [P], [lbx, ubx, lbg, ubg])

    # Post-processing on the solution x: unit axis, step length, worst violation, active flags,
    # and the optimality gap bound B of (x, lam_x, lam_g) (module docstring).
    x = ca.SX.sym("x", _N_JOINTS)
    lam_x, lam_g = ca.SX.sym("lam_x", _N_JOINTS), ca.SX.sym("lam_g", g.shape[0])
    v_x = ca.substitute(v, dq, x)
    g_x = ca.substitute(g, dq, x)
    if cfg.planar:
        v_x = ca.vertcat(v_x[0], v_x[1], 0.0)
    v_norm = ca.norm_2(v_x)
    v_hat = v_x / ca.fmax(v_norm, 1e-300)
    violation = ca.mmax(ca.vertcat(lbx - x, x - ubx, lbg - g_x, g_x - ubg, 0.0))
    names: list[str] = []
    flags: list[ca.SX] = []
    for i in range(_N_JOINTS):
        names += [f"q{i + 1}_min", f"q{i + 1}_max", f"q{i + 1}_speed"]
        flags += [
            ca.logic_or(x[i] - lb_pos[i] <= _ACTIVE_TOL, q[i] < q_min[i] + cfg.margin_rad),
            ca.logic_or(ub_pos[i] - x[i] <= _ACTIVE_TOL, q[i] > q_max[i] - cfg.margin_rad),
            ca.logic_or(x[i] + step_max[i] <= _ACTIVE_TOL, step_max[i] - x[i] <= _ACTIVE_TOL),
        ]
    names.append("wrist")
    wrist_at_bound = ca.if_else(upper_side, x[_WRIST] - lb_wrist, ub_wrist - x[_WRIST]) <= _ACTIVE_TOL
    flags.append(ca.logic_or(wrist_at_bound, ca.fabs(q5) < cfg.q5_min_rad))
    for k, (name, _, slack) in enumerate(zones):
        names.append(name)
        flags.append(ca.logic_or(g_x[n_eq + k] - lbg[n_eq + k] <= _ACTIVE_TOL, slack < 0.0))
    names.append("forward")
    flags.append(g_x[n_eq + len(zones)] <= _ACTIVE_TOL)
    flag_vector = ca.vertcat(*flags)
    # Only the inequality rows n_kᵀ J_p dq (|n_k| = 1) have an infinite (upper) bound; over the box,
    # which is finite (speed bounds) and holds every feasible point, they stay below
    # hi = sum_j |J_p e_j| max(|lbx_j|, |ubx_j|).
    hi = ca.dot(ca.sqrt(ca.sum1(J_p * J_p)).T, ca.fmax(ca.fabs(lbx), ca.fabs(ubx)))
    lam_in, g_in = lam_g[n_eq:], g_x[n_eq:]
    # grad f + (dg/ddq)ᵀ lam_g = J_pᵀ (2 (v/delta - r_hat)/delta + u) + J_wᵀ lam_w + 2 mu x + lam_x, with u
    # the rows' J_p-side multipliers: lam_ez e_z (planar) + sum_k lam_k n_k.
    u = 2.0 * (ca.substitute(v, dq, x) / cfg.step_m - r_hat) / cfg.step_m
    u += sum((lam_in[k] * n for k, n in enumerate(normals)), ca.SX.zeros(3))
    if cfg.planar:
        u[2] += lam_g[n_eq - 1]
    residual = J_p.T @ u + 2.0 * cfg.mu * x + lam_x
    if cfg.hold_orientation:
        residual += J_w.T @ lam_g[0:3]
    gap = (
        ca.dot(lam_x, ca.if_else(lam_x > 0.0, ubx, lbx) - x)
        - ca.dot(lam_g[:n_eq], g_x[:n_eq])  # equalities: lo = hi = 0
        + ca.dot(lam_in, ca.if_else(lam_in > 0.0, hi, lbg[n_eq:]) - g_in)
        + ca.dot(ca.fabs(residual), ca.fmax(ubx - x, x - lbx))
    )
    info = ca.cse(ca.vertcat(v_hat, v_norm, violation, ca.sum1(flag_vector), gap))
    assert info.shape[0] == _N_INFO
    post = ca.Function("axis_post", [P, x, lam_x, lam_g], [info, flag_vector])

    # One MX graph per solver: bounds -> QP -> post-processing.
    functions = []
    for k, (solver_name, options) in enumerate(solvers):
        solver = ca.qpsol(f"axis_qp_{k}_{solver_name}", solver_name, qp, options)
        P_mx = ca.MX.sym("P", 51)
        x0, lam_x0 = ca.MX.sym("x0", _N_JOINTS), ca.MX.sym("lam_x0", _N_JOINTS)
        lam_g0 = ca.MX.sym("lam_g0", g.shape[0])
        lbx_mx, ubx_mx, lbg_mx, ubg_mx = bounds(P_mx)
        sol = solver(x0=x0, p=P_mx, lbx=lbx_mx, ubx=ubx_mx, lbg=lbg_mx, ubg=ubg_mx, lam_x0=lam_x0, lam_g0=lam_g0)
        info_mx, flag_out = post(P_mx, sol["x"], sol["lam_x"], sol["lam_g"])
        functions.append(ca.Function(
            f"axis_qp_step_{k}_{solver_name}",
            [P_mx, x0, lam_x0, lam_g0],
            [sol["x"], sol["lam_x"], sol["lam_g"], info_mx, flag_out],
            ["P", "x0", "lam_x0", "lam_g0"],
            ["dq", "lam_x", "lam_g", "info", "flags"],
        ))
    return (tuple(names), *functions)
