"""Joint references from the Cartesian reference velocity of the grip (ALGORITHM.md §9).

Every period the velocity [v; 0] (the grip's linear velocity, zero angular velocity: the handle
holds its orientation) is mapped to joint speeds by a small box-constrained QP,

    min_qd  |J qd - [v; 0]|²_W + lambda |qd|²,   W = diag(1, 1, 1, w, w, w)
    s.t.    lo <= qd <= hi

and integrated: q_ref_next = q_ref + qd T. The bounds, per joint i, with remaining distances
d_up = q_max - margin - q_ref and d_down = q_ref - (q_min + margin):

    lo_lim = -cap(d_down),  hi_lim = cap(d_up)          position and speed limits
    lo     = clip(qd_prev - a T, lo_lim, hi_lim)         acceleration limit, subordinate to the
    hi     = clip(qd_prev + a T, lo_lim, hi_lim)         limits (clip is monotone: lo <= hi)

with s = speed_scale, a = qd_max / accel_time_s, and cap(d) the speed allowed toward a limit d
away: min(s qd_max, the largest speed from which the joint stops within d, slowing by a_b T per
period), with the braking deceleration a_b = (s qd_max)²/(2 b), b = brake_distance_rad. Writing
x = d/(a_b T²), n = floor(sqrt(1/4 + 2x) - 1/2) (whole braking periods) and
f = (x - n(n+1)/2)/(n+1) in [0, 1):

    cap(d) = min(s qd_max, a_b T (n + f))

Riding the cap, the speed drops by exactly a_b T per period and the joint stops on the margin
without overshoot (a continuous sqrt(2 a_b d) profile drops by up to 2 a_b T in the last periods).
The constructor requires a_b <= a, so the acceleration bound is never overridden. A state already
inside the margin may not go deeper but may come back. Near a singularity the damping and the
bounds slow the robot down instead of letting a joint whip round.

After the QP the speeds are clipped to [lo, hi] and q_ref_next to [q_min, q_max] as a last
safety net (q_ref is expected inside [q_min, q_max]; the generator's own output always is).
A non-finite v is treated as v = 0 (brake to a stop at the acceleration limit); a non-finite or
huge (>= 1e6) J as J = 0 (every joint brakes on its own; v_achieved reported as zeros); a solver
failure brakes too; |v| above 10 m/s is scaled down to 10 m/s. All but the last set `limited`.
A non-finite q_ref repeats the last output at rest (there is nothing else safe to send).

Two implementations of the same step (`JointRefConfig.solver`): "box" (the default), compiled with numba
(`_kernel`, the QP solved by box_qp.py's active set, exact to rounding; 7 against 14 µs a step, timeit), and any
CasADi qpsol plugin through one Function of the same graph (`_build`; DAQP is the reference). They agree to the
QP's tolerance (DAQP's primal_tol, ~1e-10 rad/s on a trajectory); tests/test_fast_path_equivalence.py holds the
quick campaign to the reference's trials.

`rescale(alpha)` shrinks the last step toward q_ref (the controller's final speed check, when the grip
would move faster than the cap: the cap wins over the acceleration bound). Setting `fail_solves` makes
every solve count as failed (fault injection: what a solver failure does, without needing one).
"""

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import casadi as ca
import numpy as np
from numba import njit

from controller.axis_qp import SOLVERS, check_joint_limits, qpsol_options
from controller.box_qp import solve_box_qp
from controller.errors import ConfigError, ControllerError, check

_N_JOINTS = 6
_V_MAX_M_S = 10.0  # larger requests are scaled down to this (the IRB140 cannot follow either)
_INPUT_MAX = 1e6  # a q_ref or J entry this large (or non-finite) is bad input
_BOUND_TOL = 1e-9  # [rad/s]: a speed this close to lo or hi counts as limited
_VIOLATION_TOL = 1e-6  # [rad/s]: a solver answer further outside [lo, hi] is rejected
_BOX_MAX_ITER = 50  # active-set iterations of the "box" solver (it needs at most a few; more means cycling)
JOINT_REF_SOLVERS = ("box", *SOLVERS)


@dataclass(frozen=True)
class JointRefConfig:
    """Settings of the joint reference generator (defaults for the IRB140)."""

    solver: str = "box"  # "box": the compiled active set of box_qp.py; or a CasADi qpsol plugin (the reference: daqp)
    damping_m2: float = 1e-4  # lambda on |qd|² [m²]
    margin_rad: float = math.radians(5.0)  # references stay this far inside every joint limit [rad]
    speed_scale: float = 1.0  # s: fraction of qd_max allowed
    brake_distance_rad: float = 0.4  # b: full speed toward a limit brakes to 0 over this [rad]
    accel_time_s: float = 0.1  # time from rest to full speed: a_i = qd_max_i / accel_time_s [s]
    orientation_weight_m2: float = 100.0  # w: 1 rad/s of rotation costs like sqrt(w) m/s of position [m²]

    def __post_init__(self) -> None:
        check.choice("solver", self.solver, JOINT_REF_SOLVERS)
        for name in ("damping_m2", "brake_distance_rad", "accel_time_s", "orientation_weight_m2"):
            check.positive(name, getattr(self, name))
        check.non_negative("margin_rad", self.margin_rad, "rad")
        check.in_range("speed_scale", self.speed_scale, 0, 1, lo_open=True)


class JointRefResult(NamedTuple):
    """Joint references for the next period."""

    q_ref_next_rad: np.ndarray  # (6,)
    qd_ref_rad_s: np.ndarray  # (6,)
    v_achieved_m_s: np.ndarray  # (3,) J_p qd, the grip velocity the references realise
    limited: bool  # a bound was active, an input was unusable or the solver failed
    status: str  # "ok" | "limited" (a bound acted) | "failed" (solver) | "bad_input" | "hold" (q_ref unusable)


class JointReferenceGenerator:
    """Maps the grip's reference velocity to joint position and speed references."""

    def __init__(
        self,
        cfg: JointRefConfig,
        q_min_rad: np.ndarray,
        q_max_rad: np.ndarray,
        qd_max_rad_s: np.ndarray,
        period_s: float,
    ) -> None:
        self._q_min, self._q_max, qd_max = check_joint_limits(q_min_rad, q_max_rad, qd_max_rad_s, cfg.margin_rad)
        check.positive("period_s", period_s, "s")
        # Braking at (s qd_max)²/(2b) must not need more than the acceleration limit qd_max/accel_time_s.
        b_min = float(np.max(cfg.speed_scale**2 * qd_max * cfg.accel_time_s / 2.0))
        if cfg.brake_distance_rad < b_min:
            raise ConfigError(
                f"brake_distance_rad={cfg.brake_distance_rad} must be >= {b_min:.4f}: the fastest joint "
                f"cannot stop within it at accel_time_s={cfg.accel_time_s}, speed_scale={cfg.speed_scale}"
            )
        self.cfg = cfg
        self._period_s = period_s
        self._accel_step = qd_max / cfg.accel_time_s * period_s  # (6,) largest speed change per period [rad/s]
        self._qd_max = qd_max
        # Inputs: P = [q_ref (6), J row-major (36), v (3)], qd_prev (6).
        self._p = np.zeros(45)
        self._q, self._v = self._p[0:6], self._p[42:45]
        self._J = self._p[6:42].reshape(6, 6)
        self._qd_prev = np.zeros(_N_JOINTS)
        # Outputs: qd (the QP's), lo, hi, info = [number of speeds at a bound, worst bound violation, largest |qd|,
        # 0 * sum(qd)], then q_next and qd after the safety net (used when the solve is accepted).
        self._out = np.zeros(34)  # one array (the compiled solver writes it in one argument), viewed as:
        self._qd, self._lo, self._hi = self._out[0:6], self._out[6:12], self._out[12:18]
        self._info = self._out[18:22]
        self._q_next, self._qd_next = self._out[22:28], self._out[28:34]
        self.kernel_constants: np.ndarray | None = None  # "box" only: `_kernel`'s C
        self._solve = self._compiled_solver() if cfg.solver == "box" else self._casadi_solver()
        self._solve()  # a first call here, not in the first period: it loads (or compiles) the compiled kernel
        self._q_last: np.ndarray | None = None
        self.fail_solves = False  # fault injection: treat every solve as failed
        self._status_last = "ok"

    def reset(self) -> None:
        """Forget the previous joint speeds (start from rest) and the last output."""
        self._qd_prev[:] = 0.0
        self._q_last = None

    def step(self, q_ref_rad: np.ndarray, J_grip: np.ndarray, v_world_grip_ref: np.ndarray) -> JointRefResult:
        """References for the next period from q_ref, J_grip (6, 6) [linear; angular] and v (3,) [m/s]."""
        if q_ref_rad.shape != (6,) or J_grip.shape != (6, 6) or v_world_grip_ref.shape != (3,):
            raise ControllerError(
                f"expected q_ref (6,), J (6, 6), v (3,); got {q_ref_rad.shape}, {J_grip.shape}, {v_world_grip_ref.shape}"
            )
        self._q[:] = q_ref_rad
        self._J[:] = J_grip
        bad_input = False
        if not float(np.abs(self._p[0:42]).max()) < _INPUT_MAX:  # q_ref and J at once (False for NaN too)
            if not float(np.abs(self._q).max()) < _INPUT_MAX:
                return self._hold()
            self._J[:] = 0.0
            bad_input = True
        vx, vy, vz = v_world_grip_ref.tolist()
        v_norm = math.hypot(vx, vy, vz)
        if not math.isfinite(v_norm):
            self._v[:] = 0.0
            bad_input = True
        else:
            scale = min(1.0, _V_MAX_M_S / v_norm) if v_norm > 0.0 else 1.0
            self._v[:] = (vx * scale, vy * scale, vz * scale)
        try:
            if self.fail_solves:
                raise RuntimeError("injected solver failure")
            ok = self._solve()
            n_at_bound, violation, qd_max, nan_check = self._info.tolist()
            # qrqp can report success with an answer outside the box (CasADi's fmax drops NaN, hence the NaN check).
            solved = (
                ok
                and violation <= _VIOLATION_TOL
                and qd_max < _INPUT_MAX  # largest |qd|
                and nan_check == 0.0  # 0 * sum(qd): NaN if any qd is NaN or infinite
            )
        except RuntimeError:  # never let a solver error reach the loop; lo, hi are stale then
            solved = False
            self._lo[:] = self._qd_prev - self._accel_step
            self._hi[:] = self._qd_prev + self._accel_step
        if solved:  # the safety net below, evaluated in the Function's graph (the same operations)
            q_next, qd = self._q_next.copy(), self._qd_next.copy()
        else:  # brake at the acceleration limit
            q_next, qd = self._integrate(np.zeros(_N_JOINTS))
        self._qd_prev[:] = qd
        self._q_last = q_next
        at_bound = solved and n_at_bound > 0.5
        status = "failed" if not solved else "bad_input" if bad_input else "limited" if at_bound else "ok"
        self._status_last = status
        return JointRefResult(q_next, qd, self._J[0:3] @ qd, status != "ok", status)

    def _casadi_solver(self) -> Callable[[], bool]:
        """One evaluation of the CasADi Function of `_build` into the output arrays; True if the solver succeeded."""
        function = _build(self.cfg, self._q_min, self._q_max, self._qd_max, self._period_s)
        buffer, evaluate = function.buffer()
        for i, array in enumerate((self._p, self._qd_prev)):
            buffer.set_arg(i, memoryview(array))
        for i, array in enumerate((self._qd, self._lo, self._hi, self._info, self._q_next, self._qd_next)):
            buffer.set_res(i, memoryview(array))

        def solve() -> bool:
            evaluate()
            return buffer.ret() == 0

        self._keep = (function, buffer)  # the buffer's Function stays alive
        return solve

    def _compiled_solver(self) -> Callable[[], bool]:
        """The same step as `_build`'s Function, compiled (`_kernel`, box_qp.py), into the same output arrays."""
        cfg, T = self.cfg, self._period_s
        speed = cfg.speed_scale * self._qd_max
        brake_step = speed**2 / (2.0 * cfg.brake_distance_rad) * T
        constants = np.array([self._q_min + cfg.margin_rad, self._q_max - cfg.margin_rad, speed, self._accel_step,
                              brake_step, brake_step * T, self._q_min, self._q_max,
                              [1.0, 1.0, 1.0] + [cfg.orientation_weight_m2] * 3])  # (9, 6): see `_kernel`
        self.kernel_constants = constants  # for the controller's compiled period (compiled_step.py)
        work = np.zeros(48)  # H (6, 6), g, x
        p, qd_prev, out = self._p, self._qd_prev, self._out

        def solve() -> bool:
            return _kernel(p, qd_prev, constants, cfg.damping_m2, T, _BOUND_TOL, _BOX_MAX_ITER, out, work) >= 0

        return solve

    def _integrate(self, qd_rad_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(q_next, qd) from the speeds qd: the safety net, clipped to [lo, hi], and q_next to the joint range
        (`_build` has the same operations in the Function's graph, for a solved step)."""
        qd = np.minimum(np.maximum(qd_rad_s, self._lo), self._hi)  # (np.clip costs 3x more at this size)
        # A reference already beyond a limit may not go deeper but is never snapped back (that would jump).
        q_lo, q_hi = np.minimum(self._q_min, self._q), np.maximum(self._q_max, self._q)
        q_next = np.minimum(np.maximum(self._q + qd * self._period_s, q_lo), q_hi)
        return q_next, (q_next - self._q) / self._period_s

    def rescale(self, alpha: float) -> JointRefResult:
        """The last step scaled by alpha in [0, 1] toward the q_ref it started from (limited; the status kept
        unless it was "ok", which becomes "limited"). Scaling toward q_ref stays inside every position bound."""
        if self._q_last is None:
            raise ControllerError("rescale() needs a previous step()")
        alpha = min(max(float(alpha), 0.0), 1.0)
        q_next = self._q + alpha * (self._q_last - self._q)
        qd = (q_next - self._q) / self._period_s
        self._qd_prev[:] = qd
        self._q_last = q_next
        status = "limited" if self._status_last == "ok" else self._status_last
        return JointRefResult(q_next, qd, self._J[0:3] @ qd, True, status)

    def _hold(self) -> JointRefResult:
        """Non-finite q_ref: repeat the last output at rest."""
        if self._q_last is None:
            raise ControllerError("q_ref_rad is not finite and there is no previous reference to hold")
        self._qd_prev[:] = 0.0
        return JointRefResult(self._q_last.copy(), np.zeros(_N_JOINTS), np.zeros(3), True, "hold")


def _build(
    cfg: JointRefConfig, q_min: np.ndarray, q_max: np.ndarray, qd_max: np.ndarray, period_s: float
) -> ca.Function:
    """CasADi Function (P, qd_prev) -> (qd, lo, hi, [n_limited, violation, max |qd|, 0 sum(qd)], q_next, qd_next)."""
    P = ca.SX.sym("P", 45)
    qd_prev = ca.SX.sym("qd_prev", _N_JOINTS)
    qd = ca.SX.sym("qd", _N_JOINTS)
    q = P[0:6]
    J = ca.reshape(P[6:42], 6, 6).T  # numpy row-major -> CasADi column-major
    v = P[42:45]

    speed = cfg.speed_scale * qd_max  # (6,) [rad/s]
    accel_step = qd_max / cfg.accel_time_s * period_s  # (6,) largest speed change per period [rad/s]
    brake_step = speed**2 / (2.0 * cfg.brake_distance_rad) * period_s  # (6,) a_b T [rad/s]

    def cap(d: ca.SX) -> ca.SX:
        x = ca.fmax(d, 0.0) / (brake_step * period_s)  # distance in units of a_b T²
        n = ca.floor(ca.sqrt(0.25 + 2.0 * x) - 0.5)  # whole braking periods
        f = ca.fmin(ca.fmax((x - 0.5 * n * (n + 1.0)) / (n + 1.0), 0.0), 1.0)
        return ca.fmin(speed, brake_step * (n + f))

    lo_lim = -cap(q - (q_min + cfg.margin_rad))
    hi_lim = cap(q_max - cfg.margin_rad - q)
    lo = ca.fmin(ca.fmax(qd_prev - accel_step, lo_lim), hi_lim)
    hi = ca.fmin(ca.fmax(qd_prev + accel_step, lo_lim), hi_lim)

    weights = ca.DM([1.0, 1.0, 1.0] + [cfg.orientation_weight_m2] * 3)
    error = J @ qd - ca.vertcat(v, 0.0, 0.0, 0.0)  # (6,) twist error [m/s; rad/s]
    cost = ca.dot(weights, error * error) + cfg.damping_m2 * ca.sumsqr(qd)
    solver = ca.qpsol("joint_refs_qp", cfg.solver, {"x": qd, "p": P, "f": cost}, qpsol_options(cfg.solver))
    bounds = ca.Function("joint_ref_bounds", [P, qd_prev], [lo, hi])

    x = ca.SX.sym("x", _N_JOINTS)
    n_limited = ca.sum1((x - lo <= _BOUND_TOL) + (hi - x <= _BOUND_TOL))
    violation = ca.mmax(ca.vertcat(lo - x, x - hi, 0.0))
    nan_check = 0.0 * ca.sum1(x)  # NaN if any entry is NaN or infinite (mmax drops NaN)
    check = ca.Function("joint_ref_check", [P, qd_prev, x], [ca.vertcat(n_limited, violation, ca.mmax(ca.fabs(x)), nan_check)])
    # The safety net of JointReferenceGenerator._integrate, the same operations in the same order.
    x_net = ca.fmin(ca.fmax(x, lo), hi)
    q_next = ca.fmin(ca.fmax(q + x_net * period_s, ca.fmin(q_min, q)), ca.fmax(q_max, q))
    net = ca.Function("joint_ref_net", [P, qd_prev, x], [q_next, (q_next - q) / period_s])

    P_mx, qd_prev_mx = ca.MX.sym("P", 45), ca.MX.sym("qd_prev", _N_JOINTS)
    lo_mx, hi_mx = bounds(P_mx, qd_prev_mx)
    sol = solver(x0=qd_prev_mx, p=P_mx, lbx=lo_mx, ubx=hi_mx)
    q_next_mx, qd_next_mx = net(P_mx, qd_prev_mx, sol["x"])
    return ca.Function(
        "joint_refs_step",
        [P_mx, qd_prev_mx],
        [sol["x"], lo_mx, hi_mx, check(P_mx, qd_prev_mx, sol["x"]), q_next_mx, qd_next_mx],
        ["P", "qd_prev"],
        ["qd", "lo", "hi", "info", "q_next", "qd_next"],
    )


@njit(cache=True)
def _cap(d: float, speed: float, brake_step: float, brake_den: float) -> float:
    """cap(d) of `_build` (module docstring): the speed from which the joint stops within d, slowing by a_b T per
    period; brake_step = a_b T, brake_den = a_b T²."""
    x = max(d, 0.0) / brake_den
    n = np.floor(np.sqrt(0.25 + 2.0 * x) - 0.5)
    f = min(max((x - 0.5 * n * (n + 1.0)) / (n + 1.0), 0.0), 1.0)
    return min(speed, brake_step * (n + f))


@njit(cache=True)
def _kernel(P, qd_prev, C, damping, period_s, bound_tol, max_iter, out, work) -> int:
    """`_build`'s Function, compiled: the bounds, the QP (box_qp.solve_box_qp, started at qd_prev), the check and
    the safety net, operation for operation as in the graph (only the QP's own arithmetic differs, to ~1e-16).
    C rows: q_min + margin, q_max - margin, speed s qd_max, accel step a T, brake step a_b T, a_b T², q_min, q_max,
    the weights W; `out` is the generator's output array (qd, lo, hi, info, q_next, qd_next), `work` holds H, g, x.
    Returns the solver's iteration count (< 0: it failed; qd then holds a feasible point)."""
    q_lo_margin, q_hi_margin, speed, accel_step, brake_step, brake_den, q_min, q_max, weights = (
        C[0], C[1], C[2], C[3], C[4], C[5], C[6], C[7], C[8])
    qd, lo, hi, info, q_next, qd_next = out[0:6], out[6:12], out[12:18], out[18:22], out[22:28], out[28:34]
    H, g, x = work[0:36].reshape(6, 6), work[36:42], work[42:48]
    q, v = P[0:6], P[42:45]
    for i in range(6):
        lo_lim = -_cap(q[i] - q_lo_margin[i], speed[i], brake_step[i], brake_den[i])
        hi_lim = _cap(q_hi_margin[i] - q[i], speed[i], brake_step[i], brake_den[i])
        lo[i] = min(max(qd_prev[i] - accel_step[i], lo_lim), hi_lim)
        hi[i] = min(max(qd_prev[i] + accel_step[i], lo_lim), hi_lim)
    # cost |J qd - [v; 0]|²_W + lambda |qd|² = qdᵀ (JᵀWJ + lambda I) qd - 2 (J_pᵀ v)ᵀ qd + const: H, g of ½ xᵀHx + gᵀx
    for a in range(6):
        for b in range(6):
            s = 0.0
            for r in range(6):
                s += weights[r] * P[6 + 6 * r + a] * P[6 + 6 * r + b]
            H[a, b] = 2.0 * s + (2.0 * damping if a == b else 0.0)
        g[a] = -2.0 * (P[6 + a] * v[0] + P[12 + a] * v[1] + P[18 + a] * v[2])
        x[a] = qd_prev[a]
    status = solve_box_qp(H, g, lo, hi, x, max_iter)
    n_limited, violation, x_max, x_sum = 0.0, 0.0, 0.0, 0.0
    for i in range(6):
        qd[i] = x[i]
        n_limited += (x[i] - lo[i] <= bound_tol) + (hi[i] - x[i] <= bound_tol)
        violation = max(violation, lo[i] - x[i], x[i] - hi[i])
        x_max = max(x_max, abs(x[i]))
        x_sum += x[i]
        x_net = min(max(x[i], lo[i]), hi[i])
        q_next[i] = min(max(q[i] + x_net * period_s, min(q_min[i], q[i])), max(q_max[i], q[i]))
        qd_next[i] = (q_next[i] - q[i]) / period_s
    info[0], info[1], info[2], info[3] = n_limited, violation, x_max, 0.0 * x_sum
    return status
