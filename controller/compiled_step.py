"""The controller's period compiled in one call, for the standard configurations (issue #14's fast path).

`AdmittanceController.step` (controller.py) is the reference: readable, one stage per module. At six joints
and 3-vectors its cost is Python's per-call overhead, not arithmetic (~60-100 µs a period in the closed loop
against a few µs of floating point). This module runs the same period, operation for operation, as one
numba-compiled function: the measurement checks, the kinematics at q and at q_ref (fk_kernel.py), the force
preprocessing and force limit, the parameter law (the constant IAF law, or the VAF with its axis QP,
axis_qp_kernel.py), the admittance filter, the workspace and speed limits, the joint references (the box QP
kernel of joint_refs.py) and the speed guard. What the compiled period does not handle it refuses, before it
changes any state, and the reference code runs that period instead:
- every hold: a fault of any kind (measurement, clock, state, tracking, force limit, sensor bias, bad
  parameters), the enabling switch released;
- an axis QP the kernel cannot certify (the reference retries with DAQP), a joint-reference step with
  unusable input or an uncertified solve (the reference brakes), and fault injection (`inject_solver_failure`).
Which configurations it runs (`supports`): the laws "constant" and "vaf" (any VafConfig), the compiled solvers of
both QPs ("active_set", "box"), no oscillation monitor, no energy tank, no injected or plug-in law.

State. The period's state lives in a float array `state` (layout S_* below) while the compiled period runs; the
reference's objects (filter, force preprocessor, safety, law, axis QP, joint references, the controller's own
fields) are brought up to date from it (`unpack`) only when the reference has to run (a refused period, reset,
set_goal, tare), and the array from them (`pack`) afterwards. A refused period leaves `state` unchanged: the
kernel writes the next state into a second array, which replaces the first only when the period was handled.

Compilation. `period` and the kernels it calls (fk_kernel.py, axis_qp_kernel.py, joint_refs._kernel, box_qp.py)
are compiled on first use and kept in numba's on-disk cache (`cache=True`); the first call happens when a
controller is built, never in a control period. numba checks only the calling file for changes: after editing
one of those kernels, delete the cache (`controller/__pycache__/*.nbi`, `*.nbc`) or `period` keeps the old code.

Agreement. The arithmetic is the reference's, in the same order; it differs only where Python computes a
norm with `math.hypot` / `math.dist` of three values (correctly rounded, an extended-precision algorithm) and this
module with sqrt(x² + y² + z²): ~1 ulp. tests/test_compiled_step.py replays random measurement sequences
(faults, holds and limits included) through both and compares every output; tests/test_fast_path_equivalence.py
holds the quick campaign to the reference trials.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from controller.axis_qp import AxisQp, _GAP_TOL, _R_MIN, _VIOLATION_TOL, _ZERO_STEP_FRACTION
from controller.axis_qp import _INPUT_MAX as _QP_INPUT_MAX
from controller.axis_qp_kernel import N_OUT as QP_N_OUT
from controller.axis_qp_kernel import OK as QP_OK
from controller.axis_qp_kernel import OUT_FLAGS as QP_OUT_FLAGS
from controller.axis_qp_kernel import OUT_INFO as QP_OUT_INFO
from controller.axis_qp_kernel import solve_into as qp_solve_into
from controller.fk_kernel import chain_constants, grip_into, state_into
from controller.force import _FUTURE_TOL_S
from controller.joint_refs import _BOUND_TOL, _BOX_MAX_ITER, _INPUT_MAX, _V_MAX_M_S, _kernel
from controller.joint_refs import _VIOLATION_TOL as _JR_VIOLATION_TOL
from controller.min_curvature import EPS_M as _EPS_M
from controller.safety import _SPHERE_MIN_HORIZONTAL, RECOVER_M
from controller.types import Command, Diagnostics, Fault, LawOutput, LimitFlags, StepResult
from controller.vaf import ConstantLaw, VariableAdmittanceLaw

if TYPE_CHECKING:
    from controller.controller import AdmittanceController

HANDLED, REFUSED = 0, 1  # the kernel's return codes

# --- constants K (float64) ---
K_T = 0  # period T [s]
K_CLOCK_GAP = 1  # safety.clock_max_gap_s [s]
K_TRACKING = 2  # safety.tracking_error_max_rad [rad]
K_RANGE_F, K_RANGE_T, K_STALE = 3, 4, 5  # force.range_force_N [N], range_torque_Nm [N·m], stale_timeout_s [s]
K_ALPHA = 6  # the force low-pass's exp(-2 pi f_c T)
K_WEIGHT = 7  # (3) the handle's weight m_handle g_world [N]
K_ZERO_DEADBAND, K_DEADBAND, K_PLANAR = 10, 11, 12  # force.zero_below_deadband (0/1), deadband_N [N], planar (0/1)
K_FORCE_LIMIT, K_FORCE_RELEASE = 13, 14  # safety.force_limit_N, force_release_N [N]
K_VAF = 15  # 1: the VAF, 0: the constant law
K_MIN_CURVATURE, K_QP, K_ASYMMETRIC, K_BANDWIDTH = 16, 17, 18, 19  # vaf.axis, constraint_qp, asymmetric, mass_mode
K_D_MIN, K_D_MAX, K_D_BACK = 20, 21, 22  # [N·s/m]
K_OMEGA_B, K_M_MIN, K_M_MAX, K_TAU, K_GOAL_RADIUS = 23, 24, 25, 26, 27  # [rad/s], [kg], [kg], [s], [m]
K_DD_MAX, K_DM_MAX = 28, 29  # largest change of d [N·s/m] and m [kg] in one period
K_M_Z, K_D_Z = 30, 31  # admittance.m_z_kg, d_z_Ns_per_m
K_QP_STEP = 32  # qp.step_m [m]
K_SPEED_MAX, K_APPROACH, K_DECEL = 33, 34, 35  # safety.speed_max_m_s, speed_approach_s, boundary_decel_m_s2
K_BOX, K_BOX_MIN, K_BOX_MAX = 36, 37, 40  # safety.box (0/1), box_min_m (3), box_max_m (3) [m]
K_CYLINDER, K_CYL_CENTER, K_CYL_RADIUS = 43, 44, 46  # keepout_cylinder (0/1), center (2), radius [m]
K_REACH, K_REACH_RADIUS, K_REACH_DECEL = 47, 48, 49  # reach_sphere (0/1), reach_radius_m [m], reach_decel [m/s²]
K_DAMPING = 50  # joint_refs.damping_m2 [m²]
K_Q_LO, K_Q_HI, K_QD_MAX = 51, 57, 63  # (6) each: joint range with its tolerance [rad], speed tolerance [rad/s]
N_K = 69

# --- state S (float64; flags 0/1) ---
S_Q_REF = 0  # (6) the controller's reference q_ref [rad]
S_T_PREV, S_FIRST, S_T_LAST, S_RELEASED, S_BIAS_LATCHED = 6, 7, 8, 9, 10  # controller clock and switch fields
S_P_E, S_F = 11, 14  # (3) each: last measured grip position [m], last preprocessed force [N]
S_BIAS, S_F_LP = 17, 20  # (3) each: the sensor's force bias (sensor frame) [N], the low-passed force [N]
S_V = 23  # (3) the admittance filter's velocity [m/s]
S_FORCE_LATCHED, S_SPEED_PREV = 26, 27  # safety: the force latch, the speed allowed last period [m/s]
S_D, S_M, S_C = 28, 29, 30  # VAF: d [N·s/m], m [kg], c
S_V1, S_P_START, S_P_GOAL = 31, 34, 37  # (3) each: VAF axis, task start, goal (projected)
S_V1_LAST = 40  # (3) the axis QP's last good axis
S_QD_PREV = 43  # (6) joint references: the last joint speeds [rad/s]
S_Q_LAST = 49  # (6) joint references: the last output [rad] (valid if S_HAS_Q_LAST)
S_HAS_Q_LAST, S_JR_STATUS = 55, 56  # joint references: an output exists; the last status (JR_STATUSES index)
N_S = 57
JR_STATUSES = ("ok", "limited", "failed", "bad_input")

# --- outputs O (float64) ---
O_Q_NEXT, O_QD, O_V, O_F, O_P_E = 0, 6, 12, 15, 18  # q_ref_next (6), qd_ref (6), v_ref (3), f (3), p_grip (3)
O_M, O_D, O_M_Z, O_D_Z = 21, 22, 23, 24  # the law's parameters
O_V1, O_S_BAR, O_C, O_QP_STATUS, O_AXES = 25, 28, 29, 30, 31  # VAF: v1 (3), s_bar, c, status code, semi-axes (3)
O_CAPPED, O_CLIPPED, O_LIMITED, O_JR_STATUS, O_GUARDED = 34, 35, 36, 37, 38  # the limit flags
O_N_FLAGS, O_FLAGS = 39, 40  # the axis QP's active constraints: count, flags (up to 23)
N_O = 63
QP_STATUSES = ("off", "at_goal", "optimal", "fallback_bad_input", "fallback_zero_step")

# --- work array W (float64) ---
W_KIN, W_KIN_REF, W_GRIP = 0, 66, 132  # kinematic states at q and q_ref (fk_kernel layout), a grip position
W_QP_P, W_QP_OUT = 135, 186  # the axis QP's P (51) and out
W_JR_P = W_QP_OUT + QP_N_OUT  # joint references: P (45), out (34), work (48)
W_JR_OUT = W_JR_P + 45
W_JR_WORK = W_JR_OUT + 34
W_Q_TRY = W_JR_WORK + 48  # (6)
N_W = W_Q_TRY + 6

# fk_kernel layout: p_grip (3), R_grip (9), J_grip (36), p_sensor (3), R_sensor (9), p_shoulder (3), p_wrist (3)
_KIN_P, _KIN_J, _KIN_R_SENSOR, _KIN_SHOULDER, _KIN_WRIST = 0, 12, 51, 60, 63
# the speed guard's (both engines'): rescaling attempts before it gives up and stands still, and the fraction below
# the cap it aims at
GUARD_ITERATIONS, GUARD_SHRINK = 8, 1e-6


@njit(cache=True)
def _norm3(x: float, y: float, z: float) -> float:
    return math.sqrt(x * x + y * y + z * z)


@njit(cache=True)
def _zoh(m: float, d: float, T: float) -> tuple[float, float]:
    """admittance._zoh: (a, b) of v[k+1] = a v[k] + b f[k] (eq. 2.15)."""
    return math.exp(-d * T / m), -math.expm1(-d * T / m) / d


@njit(cache=True)
def _allowed_speed(gap: float, T: float, decel: float) -> float:
    """safety.allowed_speed."""
    if gap >= 0.0:
        aT = decel * T
        return min(gap / T, aT * (math.sqrt(0.25 + 2.0 * gap / (aT * T)) - 0.5))
    if gap >= -RECOVER_M:
        return gap / T
    return 0.0


@njit(cache=True)
def _clip_to_box(K: np.ndarray, p: np.ndarray, v: np.ndarray) -> bool:
    """safety.clip_to_box on v (3,) in place; True if it clipped."""
    T, a = K[K_T], K[K_DECEL]
    clipped = False
    for i in range(3):
        vi, up, down = v[i], K[K_BOX_MAX + i] - p[i], p[i] - K[K_BOX_MIN + i]
        if not (up >= 0.0 and down >= 0.0):
            out = max(min(vi, _allowed_speed(up, T, a)), -_allowed_speed(down, T, a))
        elif vi > 0.0:
            out = min(vi, _allowed_speed(up, T, a))
        elif vi < 0.0:
            out = max(vi, -_allowed_speed(down, T, a))
        else:
            out = vi
        clipped = clipped or out != vi
        v[i] = out
    return clipped


@njit(cache=True)
def _clip_to_cylinder(K: np.ndarray, p: np.ndarray, v: np.ndarray) -> bool:
    """safety.clip_to_cylinder on v (3,) in place."""
    dx, dy = p[0] - K[K_CYL_CENTER], p[1] - K[K_CYL_CENTER + 1]
    rho = math.hypot(dx, dy)
    if rho < 1e-9:
        clipped = v[0] != 0.0 or v[1] != 0.0
        v[0] = 0.0
        v[1] = 0.0
        return clipped
    nx, ny = dx / rho, dy / rho
    v_radial = v[0] * nx + v[1] * ny
    v_radial_min = -_allowed_speed(rho - K[K_CYL_RADIUS], K[K_T], K[K_DECEL])
    if v_radial >= v_radial_min:
        return False
    k = v_radial_min - v_radial
    v[0] = v[0] + k * nx
    v[1] = v[1] + k * ny
    return True


@njit(cache=True)
def _clip_to_sphere(K: np.ndarray, p: np.ndarray, center: np.ndarray, v: np.ndarray) -> bool:
    """safety.clip_to_sphere on v (3,) in place (p: the wrist centre, center: the shoulder)."""
    dx, dy, dz = p[0] - center[0], p[1] - center[1], p[2] - center[2]
    dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    if dist < 1e-9:
        return False
    nx, ny, nz = dx / dist, dy / dist, dz / dist
    v_radial = v[0] * nx + v[1] * ny + v[2] * nz
    v_radial_max = _allowed_speed(K[K_REACH_RADIUS] - dist, K[K_T], K[K_REACH_DECEL])
    if v_radial <= v_radial_max:
        return False
    excess = v_radial - v_radial_max
    h2 = nx * nx + ny * ny
    if h2 >= _SPHERE_MIN_HORIZONTAL**2:
        v[0] = v[0] - excess * nx / h2
        v[1] = v[1] - excess * ny / h2
    else:
        v[0] = v[0] - excess * nx
        v[1] = v[1] - excess * ny
        v[2] = v[2] - excess * nz
    return True


@njit(cache=True)
def _ellipsoid_parameter(c: float, h_min: float, h_max: float) -> float:
    """ellipsoid.ellipsoid_parameter (eq. 3.6)."""
    c2 = min(c * c, 1.0)
    return 1.0 / math.sqrt(c2 / (h_min * h_min) + (1.0 - c2) / (h_max * h_max))  # eq. 3.6


@njit(cache=True)
def _goal_axis(px: float, py: float, pz: float, g: np.ndarray, fallback: np.ndarray, r: np.ndarray) -> None:
    """min_curvature.goal_axis (eq. 3.2) into r."""
    dx, dy, dz = g[0] - px, g[1] - py, g[2] - pz
    n = _norm3(dx, dy, dz)
    if n < _EPS_M:
        r[0], r[1], r[2] = fallback[0], fallback[1], fallback[2]
    else:
        r[0], r[1], r[2] = dx / n, dy / n, dz / n


@njit(cache=True)
def _min_curvature_axis(px: float, py: float, pz: float, vx: float, vy: float, vz: float, s0: np.ndarray,
                        g: np.ndarray, tau: float, fallback: np.ndarray, r: np.ndarray) -> float:
    """min_curvature.min_curvature_axis (eqs. 3.25-3.31) into r; returns s_bar."""
    d_goal = _norm3(px - g[0], py - g[1], pz - g[2])
    if d_goal < _EPS_M:
        r[0], r[1], r[2] = fallback[0], fallback[1], fallback[2]
        return 1.0
    s = -math.expm1(-_norm3(px - s0[0], py - s0[1], pz - s0[2]) / d_goal)  # eq. 3.31
    gx, gy, gz = g[0] - px, g[1] - py, g[2] - pz
    b1x, b1y, b1z = tau * vx, tau * vy, tau * vz  # eq. 3.26
    b2x, b2y, b2z = 3.0 * gx - 2.0 * b1x, 3.0 * gy - 2.0 * b1y, 3.0 * gz - 2.0 * b1z  # eq. 3.27
    b3x, b3y, b3z = -2.0 * gx + b1x, -2.0 * gy + b1y, -2.0 * gz + b1z  # eq. 3.28
    cx, cy, cz = b1x + s * (b2x + s * b3x), b1y + s * (b2y + s * b3y), b1z + s * (b2z + s * b3z)
    n = _norm3(cx, cy, cz)
    if n >= _EPS_M:
        r[0], r[1], r[2] = cx / n, cy / n, cz / n  # eq. 3.30
        return s
    tx = b1x + s * (2.0 * b2x + 3.0 * s * b3x)  # eq. 3.12
    ty = b1y + s * (2.0 * b2y + 3.0 * s * b3y)
    tz = b1z + s * (2.0 * b2z + 3.0 * s * b3z)
    n = _norm3(tx, ty, tz)
    if n >= _EPS_M:
        r[0], r[1], r[2] = tx / n, ty / n, tz / n
        return s
    _goal_axis(px, py, pz, g, fallback, r)
    return s


@njit(cache=True)
def _fallback_axis(r: np.ndarray, planar: bool, v1_last: np.ndarray) -> None:
    """axis_qp.fallback_axis into v1_last: r_hat if r has a direction, else v1_last unchanged."""
    rx, ry, rz = r[0], r[1], 0.0 if planar else r[2]
    n = _norm3(rx, ry, rz)
    if math.isfinite(n) and n > _R_MIN:
        v1_last[0], v1_last[1], v1_last[2] = rx / n, ry / n, rz / n


@njit(cache=True)
def _axis(K, S, N, q, kin, qp_k, W, O) -> bool:
    """VariableAdmittanceLaw.update's first part: v1 into N[S_V1] (False: the axis QP needs the reference)."""
    planar = K[K_PLANAR] != 0.0
    px, py, pz = kin[_KIN_P], kin[_KIN_P + 1], 0.0 if planar else kin[_KIN_P + 2]
    g = S[S_P_GOAL:S_P_GOAL + 3]
    O[O_S_BAR] = 1.0
    O[O_QP_STATUS] = 0.0  # off
    O[O_N_FLAGS] = 0.0
    if _norm3(px - g[0], py - g[1], pz - g[2]) < K[K_GOAL_RADIUS]:
        O[O_QP_STATUS] = 1.0  # at_goal: v1 frozen
        return True
    v1 = N[S_V1:S_V1 + 3]
    r = np.empty(3)
    if K[K_MIN_CURVATURE] == 0.0:
        _goal_axis(px, py, pz, g, S[S_V1:S_V1 + 3], r)  # eq. 3.2
    else:
        vx, vy, vz = S[S_V], S[S_V + 1], 0.0 if planar else S[S_V + 2]  # the filter's velocity, projected
        O[O_S_BAR] = _min_curvature_axis(px, py, pz, vx, vy, vz, S[S_P_START:S_P_START + 3], g, K[K_TAU],
                                         S[S_V1:S_V1 + 3], r)
    if K[K_QP] == 0.0:
        v1[0], v1[1], v1[2] = r[0], r[1], r[2]
        return True
    # AxisQp.solve
    P = W[W_QP_P:W_QP_P + 51]
    for i in range(6):
        P[i] = q[i]
    for i in range(36):
        P[6 + i] = kin[_KIN_J + i]
    for i in range(3):
        P[42 + i] = r[i]
        P[45 + i] = kin[_KIN_P + i]
        P[48 + i] = kin[_KIN_SHOULDER + i]
    r_norm = math.hypot(r[0], r[1]) if planar else _norm3(r[0], r[1], r[2])
    p_max = 0.0
    for i in range(51):
        p_max = max(p_max, abs(P[i]))
    v1_last = N[S_V1_LAST:S_V1_LAST + 3]
    if not (p_max < _QP_INPUT_MAX and r_norm > _R_MIN):  # False for NaN too
        O[O_QP_STATUS] = 3.0  # fallback_bad_input
        _fallback_axis(r, planar, v1_last)
        v1[0], v1[1], v1[2] = v1_last[0], v1_last[1], v1_last[2]
        return True
    out = W[W_QP_OUT:W_QP_OUT + QP_N_OUT]
    code = qp_solve_into(P, qp_k, out)
    info = out[QP_OUT_INFO:QP_OUT_INFO + 7]
    if not (code == QP_OK and math.isfinite(info[3]) and info[4] <= _VIOLATION_TOL and info[6] <= _GAP_TOL):
        return False  # AxisQp._accepted's test failed: the reference retries with DAQP
    n_flags = info[5]
    if n_flags > 0.5:
        O[O_N_FLAGS] = n_flags
        for i in range(23):
            O[O_FLAGS + i] = out[QP_OUT_FLAGS + i]
    if info[3] < _ZERO_STEP_FRACTION * K[K_QP_STEP]:
        O[O_QP_STATUS] = 4.0  # fallback_zero_step
        _fallback_axis(r, planar, v1_last)
    else:
        O[O_QP_STATUS] = 2.0  # optimal
        v1_last[0], v1_last[1], v1_last[2] = info[0], info[1], info[2]
    v1[0], v1[1], v1[2] = v1_last[0], v1_last[1], v1_last[2]
    return True


@njit(cache=True)
def _parameters(K, N, f, O) -> None:
    """VariableAdmittanceLaw.update's second part (after the axis): c, d, m and the semi-axes into N and O."""
    fx, fy, fz = f[0], f[1], 0.0 if K[K_PLANAR] != 0.0 else f[2]
    f_norm = _norm3(fx, fy, fz)
    d_lo, d_across, d_back = K[K_D_MIN], K[K_D_MAX], K[K_D_BACK]
    asymmetric = K[K_ASYMMETRIC] != 0.0
    if f_norm >= K[K_DEADBAND]:  # else: u undefined, parameters held
        c = max(-1.0, min(1.0, (fx * N[S_V1] + fy * N[S_V1 + 1] + fz * N[S_V1 + 2]) / f_norm))
        N[S_C] = c
        if asymmetric:
            d = _ellipsoid_parameter(c, d_lo if c >= 0.0 else d_back, d_across)  # sec. 3.3
        else:
            d = _ellipsoid_parameter(c, d_lo, d_across)  # eq. 3.6
        N[S_D] = min(max(d, N[S_D] - K[K_DD_MAX]), N[S_D] + K[K_DD_MAX])
        if K[K_BANDWIDTH] != 0.0:
            N[S_M] = N[S_D] / K[K_OMEGA_B]  # m = d / omega_b
        else:
            m = _ellipsoid_parameter(c, K[K_M_MIN], K[K_M_MAX])  # eq. 3.6, symmetric mass
            N[S_M] = min(max(m, N[S_M] - K[K_DM_MAX]), N[S_M] + K[K_DM_MAX])
    O[O_AXES] = d_back if asymmetric and N[S_C] < 0.0 else d_lo
    O[O_AXES + 1] = d_across
    O[O_AXES + 2] = d_across
    O[O_M], O[O_D], O[O_C] = N[S_M], N[S_D], N[S_C]
    if K[K_PLANAR] != 0.0:
        O[O_M_Z], O[O_D_Z] = K[K_M_Z], K[K_D_Z]
    else:
        O[O_M_Z], O[O_D_Z] = N[S_M], N[S_D]
    for i in range(3):
        O[O_V1 + i] = N[S_V1 + i]


@njit(cache=True)
def _checks(K, S, N, t, w, age, q, qd) -> bool:
    """The controller's clock, sensor and state checks (True: no fault). The clock's fields go to N either way."""
    dt = t - S[S_T_PREV]
    ok = dt > 0.0 and (dt <= K[K_CLOCK_GAP] or S[S_FIRST] != 0.0)
    if not math.isfinite(t):
        return False
    N[S_T_PREV] = t
    N[S_FIRST] = 0.0
    if not ok:
        return False
    for i in range(6):
        if not math.isfinite(w[i]):
            return False
    if max(abs(w[0]), abs(w[1]), abs(w[2])) > K[K_RANGE_F] or max(abs(w[3]), abs(w[4]), abs(w[5])) > K[K_RANGE_T]:
        return False
    if not age <= K[K_STALE] or age < -_FUTURE_TOL_S:
        return False
    for i in range(6):
        if not (math.isfinite(q[i]) and math.isfinite(qd[i])):
            return False
    tracking = K[K_TRACKING]
    for i in range(6):
        x, v, r = q[i], qd[i], S[S_Q_REF + i]
        v_max = K[K_QD_MAX + i]
        if x < K[K_Q_LO + i] or x > K[K_Q_HI + i] or v > v_max or v < -v_max:
            return False
        if x - r > tracking or r - x > tracking:
            return False
    return True


@njit(cache=True)
def _force(K, S, N, w, kin, O) -> bool:
    """ForcePreprocessor.update and the force limit's latch (False: a FORCE_LIMIT hold)."""
    R = kin[_KIN_R_SENSOR:_KIN_R_SENSOR + 9]
    x, y, z = w[0] - S[S_BIAS], w[1] - S[S_BIAS + 1], w[2] - S[S_BIAS + 2]
    raw_x = R[0] * x + R[1] * y + R[2] * z - K[K_WEIGHT]
    raw_y = R[3] * x + R[4] * y + R[5] * z - K[K_WEIGHT + 1]
    raw_z = R[6] * x + R[7] * y + R[8] * z - K[K_WEIGHT + 2]
    a = K[K_ALPHA]
    b = 1.0 - a
    fx = N[S_F_LP] = a * S[S_F_LP] + b * raw_x  # y[k] = a y[k-1] + (1-a) x[k]
    fy = N[S_F_LP + 1] = a * S[S_F_LP + 1] + b * raw_y
    fz = N[S_F_LP + 2] = a * S[S_F_LP + 2] + b * raw_z
    if K[K_ZERO_DEADBAND] != 0.0:
        dead = K[K_DEADBAND]
        if K[K_PLANAR] == 0.0:
            if _norm3(fx, fy, fz) < dead:
                fx = fy = fz = 0.0
        else:
            if math.hypot(fx, fy) < dead:
                fx = fy = 0.0
            if abs(fz) < dead:
                fz = 0.0
    N[S_F], N[S_F + 1], N[S_F + 2] = fx, fy, fz
    f_raw = _norm3(raw_x, raw_y, raw_z)
    if f_raw > K[K_FORCE_LIMIT]:
        N[S_FORCE_LATCHED] = 1.0
    elif f_raw < K[K_FORCE_RELEASE]:
        N[S_FORCE_LATCHED] = 0.0
    return N[S_FORCE_LATCHED] == 0.0


@njit(cache=True)
def _safe_velocity(K, S, N, kin_ref, v, O) -> None:
    """Safety.limit_velocity on v (3,) in place, at the reference pose kin_ref."""
    p_ref = kin_ref[_KIN_P:_KIN_P + 3]
    reach = box = cyl = False
    if K[K_REACH] != 0.0:
        reach = _clip_to_sphere(K, kin_ref[_KIN_WRIST:_KIN_WRIST + 3], kin_ref[_KIN_SHOULDER:_KIN_SHOULDER + 3], v)
    if K[K_BOX] != 0.0:
        box = _clip_to_box(K, p_ref, v)
    if K[K_CYLINDER] != 0.0:
        cyl = _clip_to_cylinder(K, p_ref, v)
        if cyl and K[K_BOX] != 0.0:  # the cylinder's outward push may cross a face: the box has the last word
            _clip_to_box(K, p_ref, v)
    speed_max, T = K[K_SPEED_MAX], K[K_T]
    s_prev = min(max(S[S_SPEED_PREV], 0.0), speed_max)  # safety.approach_limit
    speed = min(speed_max, s_prev + (speed_max - s_prev) * min(T / K[K_APPROACH], 1.0))
    n = _norm3(v[0], v[1], v[2])  # safety.cap_speed
    capped = n > speed
    if capped:
        k = speed / n
        v[0], v[1], v[2] = v[0] * k, v[1] * k, v[2] * k
    N[S_SPEED_PREV] = _norm3(v[0], v[1], v[2])
    O[O_CAPPED] = 1.0 if capped else 0.0
    O[O_CLIPPED] = 1.0 if (box or cyl or reach) else 0.0


@njit(cache=True)
def _joint_refs(K, N, q_ref, kin_ref, v, jr_c, W, O) -> bool:
    """JointReferenceGenerator.step (False: an input or an answer the reference must handle)."""
    P = W[W_JR_P:W_JR_P + 45]
    p_max = 0.0
    for i in range(6):
        P[i] = q_ref[i]
        p_max = max(p_max, abs(q_ref[i]))
    for i in range(36):
        P[6 + i] = kin_ref[_KIN_J + i]
        p_max = max(p_max, abs(P[6 + i]))
    if not p_max < _INPUT_MAX:
        return False
    v_norm = _norm3(v[0], v[1], v[2])
    if not math.isfinite(v_norm):
        return False
    scale = min(1.0, _V_MAX_M_S / v_norm) if v_norm > 0.0 else 1.0
    for i in range(3):
        P[42 + i] = v[i] * scale
    qd_prev = N[S_QD_PREV:S_QD_PREV + 6]
    out = W[W_JR_OUT:W_JR_OUT + 34]
    status = _kernel(P, qd_prev, jr_c, K[K_DAMPING], K[K_T], _BOUND_TOL, _BOX_MAX_ITER, out,
                     W[W_JR_WORK:W_JR_WORK + 48])
    n_at_bound, violation, qd_max, nan_check = out[18], out[19], out[20], out[21]
    if not (status >= 0 and violation <= _JR_VIOLATION_TOL and qd_max < _INPUT_MAX and nan_check == 0.0):
        return False
    for i in range(6):
        O[O_Q_NEXT + i] = out[22 + i]
        O[O_QD + i] = out[28 + i]
    at_bound = n_at_bound > 0.5
    O[O_JR_STATUS] = 1.0 if at_bound else 0.0
    O[O_LIMITED] = 1.0 if at_bound else 0.0
    _grip_velocity(kin_ref, O)
    return True


@njit(cache=True)
def _grip_velocity(kin_ref, O) -> None:
    """v_ref = J_p qd (the grip velocity the joint references realise) into O."""
    for r in range(3):
        s = 0.0
        for j in range(6):
            s += kin_ref[_KIN_J + 6 * r + j] * O[O_QD + j]
        O[O_V + r] = s


@njit(cache=True)
def _speed_guard(K, q_ref, kin_ref, chain, W, O) -> None:
    """AdmittanceController._speed_guard and JointReferenceGenerator.rescale on the step in O."""
    T = K[K_T]
    step_max = K[K_SPEED_MAX] * T
    p_ref = kin_ref[_KIN_P:_KIN_P + 3]
    grip = W[W_GRIP:W_GRIP + 3]
    tangent = _norm3(O[O_V], O[O_V + 1], O[O_V + 2]) * T
    grip_into(O[O_Q_NEXT:O_Q_NEXT + 6], chain, grip)
    chord = _norm3(grip[0] - p_ref[0], grip[1] - p_ref[1], grip[2] - p_ref[2])
    O[O_GUARDED] = 0.0
    if tangent <= step_max and chord <= step_max:
        return
    q_try = W[W_Q_TRY:W_Q_TRY + 6]
    alpha, step = 1.0, max(tangent, chord)
    for _ in range(GUARD_ITERATIONS):
        alpha *= step_max / step * (1.0 - GUARD_SHRINK)
        for i in range(6):
            q_try[i] = q_ref[i] + alpha * (O[O_Q_NEXT + i] - q_ref[i])
        grip_into(q_try, chain, grip)
        chord = _norm3(grip[0] - p_ref[0], grip[1] - p_ref[1], grip[2] - p_ref[2])
        step = max(alpha * tangent, chord)
        if step <= step_max:
            break
    else:
        alpha = 0.0
    alpha = min(max(alpha, 0.0), 1.0)  # rescale(alpha)
    for i in range(6):
        q_next = q_ref[i] + alpha * (O[O_Q_NEXT + i] - q_ref[i])
        O[O_QD + i] = (q_next - q_ref[i]) / T
        O[O_Q_NEXT + i] = q_next
    O[O_LIMITED] = 1.0
    O[O_JR_STATUS] = 1.0  # "limited" (the step was "ok" or "limited" already)
    O[O_GUARDED] = 1.0
    _grip_velocity(kin_ref, O)


@njit(cache=True)
def period(t, t_sample, enabled, meas, K, chain, qp_k, jr_c, S, N, W, O) -> int:
    """One control period from state S into N (HANDLED) or nothing changed for the reference to run (REFUSED).
    meas: the measurement's w (6), q (6), qd (6); K: constants, chain: fk_kernel's, qp_k: the axis QP kernel's,
    jr_c: the joint references' kernel's; W: work; O: outputs (layouts O_*, S_*, K_*, W_* above)."""
    w, q, qd = meas[0:6], meas[6:12], meas[12:18]
    for i in range(N_S):
        N[i] = S[i]
    if not enabled or S[S_BIAS_LATCHED] != 0.0:
        return REFUSED
    if not _checks(K, S, N, t, w, t - t_sample, q, qd):
        return REFUSED
    N[S_RELEASED] = math.nan  # the switch is held
    kin = W[W_KIN:W_KIN + 66]
    state_into(q, chain, kin)
    for i in range(3):
        N[S_P_E + i] = kin[_KIN_P + i]
    if not _force(K, S, N, w, kin, O):
        return REFUSED
    if K[K_VAF] != 0.0:
        if not _axis(K, S, N, q, kin, qp_k, W, O):
            return REFUSED
        _parameters(K, N, N[S_F:S_F + 3], O)
    m_xy, d_xy, m_z, d_z = O[O_M], O[O_D], O[O_M_Z], O[O_D_Z]  # the constant law's are written by the caller
    if not (0.0 < m_xy < math.inf and 0.0 < d_xy < math.inf and 0.0 < m_z < math.inf and 0.0 < d_z < math.inf):
        return REFUSED
    # the admittance filter (eq. 2.15)
    T = K[K_T]
    a_xy, b_xy = _zoh(m_xy, d_xy, T)
    a_z, b_z = _zoh(m_z, d_z, T)
    v = np.empty(3)
    v[0] = a_xy * S[S_V] + b_xy * N[S_F]
    v[1] = a_xy * S[S_V + 1] + b_xy * N[S_F + 1]
    v[2] = a_z * S[S_V + 2] + b_z * N[S_F + 2]
    for i in range(3):
        N[S_V + i] = v[i]
    q_ref = S[S_Q_REF:S_Q_REF + 6]
    kin_ref = W[W_KIN_REF:W_KIN_REF + 66]
    state_into(q_ref, chain, kin_ref)
    _safe_velocity(K, S, N, kin_ref, v, O)
    if not _joint_refs(K, N, q_ref, kin_ref, v, jr_c, W, O):
        return REFUSED
    _speed_guard(K, q_ref, kin_ref, chain, W, O)
    for i in range(6):
        N[S_QD_PREV + i] = O[O_QD + i]
        N[S_Q_LAST + i] = O[O_Q_NEXT + i]
        N[S_Q_REF + i] = O[O_Q_NEXT + i]
    N[S_HAS_Q_LAST] = 1.0
    N[S_JR_STATUS] = O[O_JR_STATUS]
    if O[O_LIMITED] != 0.0:
        for i in range(3):
            N[S_V + i] = O[O_V + i]
    elif O[O_CAPPED] != 0.0 or O[O_CLIPPED] != 0.0:
        for i in range(3):
            N[S_V + i] = v[i]
    N[S_T_LAST] = t
    for i in range(3):
        O[O_F + i] = N[S_F + i]
        O[O_P_E + i] = N[S_P_E + i]
    return HANDLED


# --- the binding to an AdmittanceController ---------------------------------------------------------------------


def supports(ctrl: AdmittanceController) -> bool:
    """Whether the compiled period runs `ctrl`'s configuration (module docstring)."""
    cfg = ctrl.config
    law = ctrl.law
    if type(law) is ConstantLaw:  # configured, or given (e.g. the Gymnasium env's, whose agent sets m and d)
        law_ok = True
    elif type(law) is VariableAdmittanceLaw:
        law_ok = (cfg.admittance.law == "vaf" and not law.tensor and law._intent is None
                  and (ctrl._axis_qp is None or (type(ctrl._axis_qp) is AxisQp and ctrl._axis_qp.kernel is not None)))
    else:
        law_ok = False
    return law_ok and ctrl._monitor is None and ctrl._tank is None and ctrl._joint_refs.kernel_constants is not None


class CompiledPeriod:
    """The compiled period of one AdmittanceController (`supports` it), with the copies of its state in and out."""

    def __init__(self, ctrl: AdmittanceController) -> None:
        cfg, kin = ctrl.config, ctrl.kin
        self._ctrl = ctrl
        self._vaf = type(ctrl.law) is VariableAdmittanceLaw
        K = np.zeros(N_K)
        f, sc, adm, v = cfg.force, cfg.safety, cfg.admittance, cfg.vaf
        K[K_T], K[K_CLOCK_GAP], K[K_TRACKING] = cfg.period_s, sc.clock_max_gap_s, sc.tracking_error_max_rad
        K[K_RANGE_F], K[K_RANGE_T], K[K_STALE] = f.range_force_N, f.range_torque_Nm, f.stale_timeout_s
        force = ctrl._force
        K[K_ALPHA] = force._alpha
        K[K_WEIGHT:K_WEIGHT + 3] = force._weight
        K[K_ZERO_DEADBAND], K[K_DEADBAND], K[K_PLANAR] = f.zero_below_deadband, f.deadband_N, adm.planar
        K[K_FORCE_LIMIT], K[K_FORCE_RELEASE] = sc.force_limit_N, sc.force_release_N
        K[K_VAF] = self._vaf
        if self._vaf:
            law = ctrl.law
            K[K_MIN_CURVATURE], K[K_QP] = v.axis == "min_curvature", law._qp is not None
            K[K_ASYMMETRIC], K[K_BANDWIDTH] = v.asymmetric_damping, v.mass_mode == "bandwidth"
            K[K_D_MIN], K[K_D_MAX], K[K_D_BACK] = v.d_min_Ns_per_m, v.d_max_Ns_per_m, v.d_back_Ns_per_m
            K[K_OMEGA_B], K[K_M_MIN], K[K_M_MAX], K[K_TAU] = v.bandwidth_rad_s, v.m_min_kg, v.m_max_kg, v.tau_s
            K[K_GOAL_RADIUS], K[K_DD_MAX], K[K_DM_MAX] = v.goal_radius_m, law._dd_max, law._dm_max
            K[K_M_Z], K[K_D_Z] = law._m_z_kg, law._d_z_Ns_per_m
            K[K_QP_STEP] = cfg.qp.step_m
        K[K_SPEED_MAX], K[K_APPROACH], K[K_DECEL] = sc.speed_max_m_s, sc.speed_approach_s, sc.boundary_decel_m_s2
        K[K_BOX], K[K_BOX_MIN:K_BOX_MIN + 3], K[K_BOX_MAX:K_BOX_MAX + 3] = sc.box, sc.box_min_m, sc.box_max_m
        K[K_CYLINDER], K[K_CYL_CENTER:K_CYL_CENTER + 2] = sc.keepout_cylinder, sc.cylinder_center_xy_m
        K[K_CYL_RADIUS] = sc.cylinder_radius_m
        K[K_REACH], K[K_REACH_RADIUS], K[K_REACH_DECEL] = sc.reach_sphere, sc.reach_radius_m, sc.reach_decel_m_s2
        K[K_DAMPING] = cfg.joint_refs.damping_m2
        K[K_Q_LO:K_Q_LO + 6], K[K_Q_HI:K_Q_HI + 6] = ctrl._q_lo_tol, ctrl._q_hi_tol
        K[K_QD_MAX:K_QD_MAX + 6] = ctrl._qd_tol
        qp = ctrl._axis_qp
        self._qp_names = qp._names if qp is not None else ()
        self._args = (K, _chain(kin.mjcf_path), qp.kernel.constants if qp is not None else np.zeros(0),
                      ctrl._joint_refs.kernel_constants)
        self._S, self._N = np.zeros(N_S), np.zeros(N_S)
        self._W, self._O = np.zeros(N_W), np.zeros(N_O)
        # the measurement's arrays are copied in: one contiguous argument whatever their layout (a new layout
        # would make numba compile another version of `period`, inside a control period)
        self._meas = np.zeros(18)
        self._w, self._q, self._qd = self._meas[0:6], self._meas[6:12], self._meas[12:18]
        period(0.0, 0.0, False, self._meas, *self._args, self._S, self._N, self._W, self._O)  # load or compile it here
        self._constant_out = None  # the constant law's LawOutput whose parameters are in O
        self.stale = False  # the controller's objects lag behind the state array (`unpack` brings them up to date)

    def step(self, t: float, w: np.ndarray, t_sample: float, q: np.ndarray, qd: np.ndarray,
             enabled: bool) -> StepResult | None:
        """The period, or None (nothing changed) for the reference to run it."""
        O = self._O
        ctrl = self._ctrl
        if not self._vaf:
            law = ctrl._law.last  # the constant law may be set between periods (ConstantLaw.set_parameters)
            if law is not self._constant_out:
                O[O_M], O[O_D], O[O_M_Z], O[O_D_Z] = law.m_xy_kg, law.d_xy_Ns_per_m, law.m_z_kg, law.d_z_Ns_per_m
                self._constant_out = law
        S, N = self._S, self._N
        self._w[:] = w
        self._q[:] = q
        self._qd[:] = qd
        if period(t, t_sample, enabled, self._meas, *self._args, S, N, self._W, O) != HANDLED:
            return None
        self._S, self._N = N, S
        self.stale = True
        out = O[:O_M].copy()  # q_next, qd, v, f, p_e: fresh arrays (the caller may keep them)
        q_next, qd_ref, f, p_e = out[O_Q_NEXT:O_QD], out[O_QD:O_V], out[O_F:O_P_E], out[O_P_E:O_M]
        if self._vaf:
            status = QP_STATUSES[int(O[O_QP_STATUS])]
            active: tuple[str, ...] = ()
            if O[O_N_FLAGS] > 0.5:
                flags = O[O_FLAGS:O_FLAGS + len(self._qp_names)].tolist()
                active = tuple(name for name, flag in zip(self._qp_names, flags) if flag > 0.5)
            o = O[O_M:O_CAPPED].tolist()
            law = LawOutput(o[0], o[1], o[2], o[3], (o[4], o[5], o[6]), o[7], o[8], status,
                            0.0 if o[9] < 2.0 else math.nan, active, (o[10], o[11], o[12]))  # QP called: not timed
            ctrl._law._last, ctrl._law._v1 = law, law.v1  # what the law's public `last` and `axes` read
        ctrl._law_out = law
        ctrl._q_ref, ctrl._p_e, ctrl._f, ctrl._t_last_step_s = q_next, p_e, f, t
        capped, clipped, limited, jr_status, guarded = O[O_CAPPED:O_N_FLAGS].tolist()
        limits = LimitFlags(capped != 0.0, clipped != 0.0, limited != 0.0, JR_STATUSES[int(jr_status)], guarded != 0.0)
        diag = Diagnostics(t, f, out[O_V:O_F], p_e, law, Fault.NONE, False, limits, None)
        return StepResult(Command(q_next, qd_ref), diag)

    def pack(self) -> None:
        """The state array from the controller's objects (after the reference ran)."""
        c = self._ctrl
        S = self._S
        S[S_Q_REF:S_Q_REF + 6] = c._q_ref
        S[S_T_PREV], S[S_FIRST], S[S_T_LAST] = c._t_prev_s, c._first_step, c._t_last_step_s
        S[S_RELEASED], S[S_BIAS_LATCHED] = c._released_at_s, c._bias_latched
        S[S_P_E:S_P_E + 3], S[S_F:S_F + 3] = c._p_e, c._f
        S[S_BIAS:S_BIAS + 3], S[S_F_LP:S_F_LP + 3] = c._force._bias, c._force._f_lp
        S[S_V:S_V + 3] = c._filter._v
        S[S_FORCE_LATCHED], S[S_SPEED_PREV] = c._safety._force_latched, c._safety._speed_prev_m_s
        if self._vaf:
            law = c._law
            S[S_D], S[S_M], S[S_C] = law._d, law._m, law._c
            S[S_V1:S_V1 + 3], S[S_P_START:S_P_START + 3], S[S_P_GOAL:S_P_GOAL + 3] = law._v1, law._p_start, law._p_goal
            if c._axis_qp is not None:
                S[S_V1_LAST:S_V1_LAST + 3] = c._axis_qp._v1_last
        jr = c._joint_refs
        S[S_QD_PREV:S_QD_PREV + 6] = jr._qd_prev
        S[S_HAS_Q_LAST] = jr._q_last is not None
        if jr._q_last is not None:
            S[S_Q_LAST:S_Q_LAST + 6] = jr._q_last
        S[S_JR_STATUS] = JR_STATUSES.index(jr._status_last)
        self.stale = False

    def unpack(self) -> None:
        """The controller's objects from the state array (before the reference runs), if they lag behind it."""
        if not self.stale:
            return
        c = self._ctrl
        s = self._S.tolist()
        c._q_ref = self._S[S_Q_REF:S_Q_REF + 6].copy()
        c._t_prev_s, c._first_step, c._t_last_step_s = s[S_T_PREV], s[S_FIRST] != 0.0, s[S_T_LAST]
        c._released_at_s, c._bias_latched = s[S_RELEASED], s[S_BIAS_LATCHED] != 0.0
        c._p_e, c._f = self._S[S_P_E:S_P_E + 3].copy(), self._S[S_F:S_F + 3].copy()
        c._force._bias, c._force._f_lp = tuple(s[S_BIAS:S_BIAS + 3]), tuple(s[S_F_LP:S_F_LP + 3])
        c._filter._v = tuple(s[S_V:S_V + 3])
        c._safety._force_latched, c._safety._speed_prev_m_s = s[S_FORCE_LATCHED] != 0.0, s[S_SPEED_PREV]
        if self._vaf:
            law = c._law
            law._d, law._m, law._c = s[S_D], s[S_M], s[S_C]
            law._v1, law._p_start, law._p_goal = (tuple(s[i:i + 3]) for i in (S_V1, S_P_START, S_P_GOAL))
            if c._axis_qp is not None:
                c._axis_qp._v1_last = tuple(s[S_V1_LAST:S_V1_LAST + 3])
        jr = c._joint_refs
        jr._qd_prev[:] = self._S[S_QD_PREV:S_QD_PREV + 6]
        jr._q_last = self._S[S_Q_LAST:S_Q_LAST + 6].copy() if s[S_HAS_Q_LAST] != 0.0 else None
        jr._status_last = JR_STATUSES[int(s[S_JR_STATUS])]
        self.stale = False


def _chain(mjcf_path: Path) -> np.ndarray:
    """fk_kernel's chain constants of the MJCF (one parse per process and model)."""
    key = str(mjcf_path)
    if key not in _CHAINS:
        _CHAINS[key] = chain_constants(Path(mjcf_path))
    return _CHAINS[key]


_CHAINS: dict[str, np.ndarray] = {}
