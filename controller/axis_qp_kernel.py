"""A compiled exact solver for the constrained-axis QP of axis_qp.py, with its CasADi Function's inputs and outputs.

The problem (axis_qp.py, module docstring and `_build`), with the joint step dq [rad] (n = 6):

    min_dq  f(dq) = |J_p dq / delta - r_hat|² + mu |dq|²
    s.t.    E dq = 0                 E: the rows of J_w (hold_orientation), e_zᵀ J_p (planar)
            lbx <= dq <= ubx         the box of `step_box`
            a_rᵀ dq >= lbg_r         rows a_r = J_pᵀ n_r: the zones (column, [floor], reach), then r_hat (forward)

Bounds. lbx, ubx, lbg, ubg are computed operation for operation as CasADi evaluates `step_box` and `_build`'s
bounds (their printed SX graph): the same constants (folded in numpy as `_build` folds them), the same order of
floating-point operations, fmin / fmax with the C library's semantics here (on a tie the first operand is returned:
fmin(-0.0, 0.0) = -0.0) and if_else(c, a, b) as CasADi's SX evaluates it, (c ? a : 0) + (!c ? b : 0). So they are
bit-identical to the reference's, signed zeros included.

Method (dense, IEEE double, no fastmath; Nocedal & Wright, Numerical Optimization, 2nd ed., ch. 15-16, "N&W"):

1. Equalities by a null-space basis (N&W sec. 15.3, 16.2): Householder QR with column pivoting of Eᵀ (Golub & Van
   Loan, Matrix Computations, 4th ed., sec. 5.4.2), rank = the columns with |R_jj| > RANK_TOL |R_00|, Z (6 x m,
   m = 6 - rank, orthonormal) from its reflectors, dq = Z y. Dependent rows of E only make Z larger; their
   multipliers are then not unique and the basic solution (zeros on the dependent rows) is returned.
2. The reduced cost as least squares: f/2 = ½ |M y - b|² + const, M = [J_p Z / delta; sqrt(mu) I], b = [r_hat; 0]
   (ZᵀZ = I). M has full column rank (sigma_min >= sqrt(mu)): the minimiser is unique.
3. Each inequality a_iᵀ dq >= d_i (box sides, rows) becomes c_iᵀ y >= d_i / |Zᵀ a_i| with the unit normal
   c_i = Zᵀ a_i / |Zᵀ a_i|, slacks in rad of y (= of dq). Its direction is known to ~eps kappa_i, kappa_i =
   |a_i| / |Zᵀ a_i| >= 1, large where the equalities almost fix the constrained quantity (near the wrist singularity
   q5 = 0, |Zᵀ e_5| ~ 1e-7). A constraint with |Zᵀ a_i| <= DROP_TOL |a_i| is taken as implied by the equalities and
   dropped: every d_i <= 0 (the bounds are relaxed so that dq = 0 is feasible), so it holds for every y, and the
   answer violates it by at most DROP_TOL |a_i| |dq| (~1e-11 rad). Kept, its direction would be noise (eps kappa_i >
   2e-6), and where the cost is flat (curvature mu only) that noise would move the optimum by O(1). So is a zone row
   with |a_i| <= NOISE_ROW_TOL |J_p|_F: the arm cannot move along the zone's normal, and the row is rounding noise.
4. The primal active-set method (N&W Algorithm 16.3) from y = 0, which satisfies every constraint exactly: no phase
   1, and the degenerate problems whose only feasible point is dq = 0 (relaxed constraints surrounding it) are solved
   by the same iterations (zero steps between working sets at the vertex) instead of being misjudged infeasible, as
   dual methods can. The subproblems by the null-space method with Householder QR throughout: C_Wᵀ = Q [T; 0], the
   step from the current point in null(C_W) (N&W eq. 16.39), its length u the least-squares solution of
   (M Q_2) u = b - M y (M's condition number, never the Hessian MᵀM's), the multipliers from
   T lam = Q_1ᵀ Mᵀ (M y* - b). Numerical dependence: a constraint within _dependence_tol of the working set's span
   (INDEP_TOL kappa_i, plus that span's own uncertainty eps kappa_W / min |T_jj|: near-parallel constraints in the
   working set make T ill-conditioned) never blocks, since it changes by rounding only along the step; without this,
   two bounds on a quantity the equalities almost fix, both through dq = 0, look like a vertex with multipliers
   ~1e17 though they are parallel but for rounding. Among the constraints blocking a degenerate (zero) step, as at
   dq = 0 where all the relaxed ones pass, the one farthest from the working set's span relative to its own
   uncertainty kappa joins it (like partial pivoting: a well-conditioned working set of well-determined
   constraints); at a true step the first blocking one does (ties: the lowest index).
5. The end point must satisfy every constraint to FEAS_TOL (kappa_i + |d_i|) plus the rounding of a solve on the
   final working set, ROUNDING max(kappa_i, kappa_W) |y| / min |T_jj| (DIAG_ROUNDING reports that level), with
   multipliers >= -DUAL_TOL |grad (f/2)(0)| / min |T_jj| (their rounding). If the iterations do not end within
   MAX_ITER or end on a point that fails this check, the candidate working sets are enumerated instead: every
   independent subset of at most m constraints, smallest first; for a strictly convex QP the optimum is the unique
   point that solves the subproblem of some such subset and is primal and dual feasible (N&W Theorem 16.4 with
   Caratheodory's theorem), within MAX_SUBSETS. Then dq = Z y, the inequality multipliers are mapped back to dq
   (divided by |Zᵀ a_i|, doubled for f) and those of the equalities solved from stationarity, Eᵀ nu = grad f/2 - sum
   lam_i a_i, with the QR of step 1. CasADi's signs: lam > 0 on an upper bound, < 0 on a lower one, and grad f +
   lam_x + (dg/ddq)ᵀ lam_g = 0.
6. info and flags by axis_qp.py's formulas (`_build`'s post-processing graph), the optimality gap bound B included.
   The answer is accepted (return code OK) only if its worst violation <= ACCEPT_VIOLATION and B <= ACCEPT_GAP,
   axis_qp.py's own acceptance test, with B's own rounding (DIAG_GAP_ROUNDING) added to it. If it is not (or steps
   4-5 found no verified point), steps 4-6 run again with the dependence floor ROBUST_INDEP (~sqrt(eps)): constraints
   closer than that to the working set's span count as dependent, so a near-parallel pair acts as one plane; skipping
   one moves it by at most 1e-8 of the step, while keeping both would cost eps / their angle (the classical balance;
   a thin wedge of relaxed constraints through dq = 0, angle 4e-11, cost 1e-6 rad). DIAG_METHOD tells which pass answered (rare: hypothesis-found edge states).
   Typical answers have B ~ 1e-14; B is only as small as rounding allows in its residual grad f + lam_x + (dg/ddq)ᵀ
   lam_g, ~eps |lam|, and near singular configurations the exact multipliers reach 1e7 or more.

Return codes: OK (0); BAD_INPUT (1: an entry of P non-finite, or r without a direction: nothing is solved, outputs
zero); NOT_CONVERGED (2: neither the active set nor the enumeration found a verified point); NOT_CERTIFIED (3: a
verified point that fails the acceptance test). With codes 2 and 3 the outputs hold the best point found, for
diagnosis only.

Layouts (fixed offsets; the lengths that depend on the configuration are n_g = n_eq + n_zones + 1 and
n_flags = 20 + n_zones, with n_eq = 3 hold_orientation + planar, n_zones = 2 + (not planar)):

    constants (N_CONST,):  CONST_LO_MARGIN (6) q_min + margin [rad], CONST_HI_MARGIN (6) q_max - margin [rad],
                           CONST_STEP (6) qd_max horizon [rad], CONST_NEG_STEP (6) -qd_max horizon [rad],
                           CONST_DELTA [m], CONST_MU [1/rad²], CONST_COLUMN [m], CONST_Z_MIN [m], CONST_REACH [m],
                           CONST_Q5_MIN [rad], CONST_NEG_Q5_MIN [rad], CONST_PLANAR (0/1), CONST_HOLD (0/1),
                           CONST_ENUMERATE (0/1: 1 skips the active set, for tests)
    out (N_OUT,):          OUT_DQ (6), OUT_LAM_X (6), OUT_LAM_G (n_g of MAX_G), OUT_INFO (7), OUT_FLAGS (n_flags of
                           MAX_FLAGS), OUT_LBX (6), OUT_UBX (6), OUT_LBG (n_g), OUT_UBG (n_g), OUT_DIAG (N_DIAG):
                           DIAG_KKT (|grad f + lam_x + (dg/ddq)ᵀ lam_g|_inf), DIAG_COMPLEMENTARITY
                           (max |lam_i| min(z_i - lo_i, hi_i - z_i)), DIAG_NULL_DIM (m), DIAG_ITERATIONS,
                           DIAG_METHOD (0 active set, 1 enumeration; + 2 in the fallback pass with the dependence
                           floor ROBUST_INDEP), DIAG_N_ACTIVE (size of the final working
                           set), DIAG_WORKING_SET (its members as a bit mask: bit 2j the lower bound of joint j, bit
                           2j + 1 its upper bound, bit 12 + r inequality row r of g after the equalities),
                           DIAG_ROUNDING (ROUNDING kappa_W / min |T_jj| of the final working set, plus the floor:
                           the relative rounding its solve allows, ~2e-14 unless constraints in it are nearly
                           parallel or nearly implied by the equalities), DIAG_GAP_ROUNDING (how far the computed
                           B may be below the exact one: GAP_ROUNDING sum_j w_j (|grad f|_j + |lam_x,j| + sum_i
                           |dg_i/ddq_j| |lam_g,i|), the rounding of the residual it sums; an answer is accepted only
                           with B + DIAG_GAP_ROUNDING <= ACCEPT_GAP, so multipliers ~1e9 on a nearly dependent working
                           set cannot certify a point: one certified a zero step 1.1e-3 above the optimal cost)

Compiled with numba, `cache=True` (as box_qp.py). Work arrays: three allocations per solve (a stack of matrices,
one of vectors, one of integers), taken apart by integer indexing only (numba's slices and reshapes cost ~15 ns
each, and the solve needs dozens).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numba import njit

if TYPE_CHECKING:  # axis_qp.py may import this module: no import of it at module level
    from controller.axis_qp import AxisQpConfig

N_JOINTS = 6
N_P = 51  # P = [q (6), J row-major (36), r (3), p_e (3), p_s (3)]
_WRIST = 4  # 0-based index of joint 5
_P_J = 6  # J[i, j] = P[_P_J + 6 i + j]: rows 0-2 J_p [m/rad], rows 3-5 J_w [1]

# --- constants layout ---
CONST_LO_MARGIN = 0
CONST_HI_MARGIN = 6
CONST_STEP = 12
CONST_NEG_STEP = 18
CONST_DELTA = 24
CONST_MU = 25
CONST_COLUMN = 26
CONST_Z_MIN = 27
CONST_REACH = 28
CONST_Q5_MIN = 29
CONST_NEG_Q5_MIN = 30
CONST_PLANAR = 31
CONST_HOLD = 32
CONST_ENUMERATE = 33  # 0: active set (enumeration only as its fallback); 1: enumeration only (a cross-check)
N_CONST = 34

# --- output layout ---
MAX_G = 7  # n_eq + n_zones + 1 <= 7 in every configuration
MAX_FLAGS = 23
N_INFO = 7  # v_hat (3), |v|, worst violation, number of flags, gap bound B
OUT_DQ = 0
OUT_LAM_X = 6
OUT_LAM_G = 12
OUT_INFO = OUT_LAM_G + MAX_G  # 19
OUT_FLAGS = OUT_INFO + N_INFO  # 26
OUT_LBX = OUT_FLAGS + MAX_FLAGS  # 49
OUT_UBX = OUT_LBX + 6  # 55
OUT_LBG = OUT_UBX + 6  # 61
OUT_UBG = OUT_LBG + MAX_G  # 68
OUT_DIAG = OUT_UBG + MAX_G  # 75
DIAG_KKT = 0
DIAG_COMPLEMENTARITY = 1
DIAG_NULL_DIM = 2
DIAG_ITERATIONS = 3
DIAG_METHOD = 4
DIAG_N_ACTIVE = 5
DIAG_WORKING_SET = 6
DIAG_ROUNDING = 7
DIAG_GAP_ROUNDING = 8
N_DIAG = 9
N_OUT = OUT_DIAG + N_DIAG  # 84

# --- return codes ---
OK = 0
BAD_INPUT = 1
NOT_CONVERGED = 2
NOT_CERTIFIED = 3

# --- tolerances ---
_ACTIVE_TOL = 1e-8  # [rad] or [m]: axis_qp.py's flags threshold
RANK_TOL = 1e-12  # pivoted-QR diagonal of Eᵀ, relative to the largest: below it a row of E is dependent
DROP_TOL = 1e-10  # |Zᵀ a| / |a| below it: implied by the equalities (its unit normal would be known to > 2e-6 only)
# |a| of a zone row J_pᵀ n below it, times |J_p|_F: the arm cannot move along the zone's normal n (to first order), and
# the row is J_p's and n's rounding (~eps |J_p|), its direction noise. Kept, that noise is an O(1) half-space through
# dq = 0 (one forbade the +y push with the arm stretched along x: a zero step 0.29 above the optimal cost); dropped,
# the answer violates it by at most NOISE_ROW_TOL |J_p|_F |dq| (~1e-13 m)
NOISE_ROW_TOL = 1e-12
INDEP_TOL = 1e-12  # distance of unit normals from the working set's span below it, times kappa: dependent
FEAS_TOL = 1e-12  # slack of a unit-normal constraint in y accepted as >= 0, times (kappa_i + |d_i|)
ROUNDING = 100.0 * 2.220446049250313e-16  # relative rounding of a solve, divided by the working set's min |T_jj|
BASIS_ROUNDING = 10.0 * 2.220446049250313e-16  # the same for the span of the working set's normals (Householder QR)
ROBUST_INDEP = 1e-8  # ~sqrt(eps): the dependence floor of the fallback pass (near-parallel pairs as one plane)
DUAL_TOL = ROUNDING  # multiplier (unit normals) accepted as >= 0: times |grad (f/2)(0)| / min |T_jj| (its rounding;
#                     a larger one would move the optimum by dual_tol / mu in the directions J_p does not see)
MAX_ITER = 100  # active-set iterations (adds + drops)
ALPHA_TIE = 1e-14  # step lengths (fractions of the step) this small count as 0: a degenerate step
MAX_SUBSETS = 20000  # enumeration budget (m = 2: 137 subsets of 16 constraints, m = 3: 697)
ACCEPT_VIOLATION = 1e-6  # [rad] or [m]: worst violation of an accepted answer (axis_qp.py's _VIOLATION_TOL)
ACCEPT_GAP = 1e-6  # cost units: gap bound B of an accepted answer (axis_qp.py's _GAP_TOL), its rounding included
GAP_ROUNDING = 16.0 * 2.220446049250313e-16  # relative rounding of a residual sum of ~12 products (B's |s_j|)

# --- work arrays: mats[_MAT_*] (16, 9), vecs[_VEC_*] (16,), ints[_INT_*] (16,) ---
_MAT_NORMALS = 0  # (4, 3) the rows' unit normals n_r: zones (column, [floor], reach), then r_hat
_MAT_E_T = 1  # (6, n_eq) Eᵀ, then the R factor of its pivoted QR
_MAT_Z = 2  # (6, m) orthonormal basis of null(E)
_MAT_V = 3  # (9, 9) Householder vectors (rows) of the subproblems
_MAT_M = 4  # (3 + m, m + 1) [J_p Z / delta; sqrt(mu) I | r_hat; 0]
_MAT_C = 5  # (n_c, m) unit normals of the inequalities in y: n_c <= 16, box sides (t = 2 j + upper), rows (12 + r)
_MAT_A = 6  # (m, k) subproblem: C_Wᵀ, then its R factor T
_MAT_QW = 7  # (m, m) subproblem: orthogonal factor of C_Wᵀ
_MAT_G = 8  # (3 + m, m - k + 1) subproblem: least squares on the working set's null space
_MAT_VE = 9  # (4, 6) Householder vectors (rows) of the null-space QR
_N_MATS = 10
_VEC_LBX, _VEC_UBX, _VEC_LBG, _VEC_UBG = 0, 1, 2, 3  # the bounds (lbg, ubg: all n_g rows)
_VEC_DQ, _VEC_LAM_X, _VEC_LAM_G = 4, 5, 6  # the solution and its multipliers (CasADi's signs)
_VEC_SLACK = 7  # zones' signed slacks s [m]
_VEC_D, _VEC_SCALE = 8, 9  # inequalities in y: c_iᵀ y >= d_i, |Zᵀ a_i|
_VEC_Y, _VEC_LAM = 10, 11  # reduced solution, working set's multipliers (unit normals, f/2)
_VEC_Y_STAR, _VEC_P, _VEC_U = 12, 13, 14  # subproblem minimiser, active-set step, subproblem work
_VEC_WORK = 15  # scratch: column norms, gradient, ...
_VEC_WORK2 = 16
_VEC_WORK3 = 17
_VEC_KAPPA = 18  # |a_i| / |Zᵀ a_i| (>= 1): the unit normal c_i is known to ~eps kappa_i
_N_VECS = 19
_INT_PERM, _INT_IDENT, _INT_W, _INT_IN_W = 0, 1, 2, 3  # QR column order, constraint numbers t, working set, flags
_N_INTS = 4


# ---------------------------------------------------------------------------------------------------------------
# Bounds, bit-identical to the CasADi graph
# ---------------------------------------------------------------------------------------------------------------


@njit(cache=True, inline='always')
def _fmin(x: float, y: float) -> float:
    """C fmin as CasADi's SX evaluates it here: x unless y < x (or x is NaN); fmin(-0.0, 0.0) = -0.0."""
    if y < x or x != x:
        return y
    return x


@njit(cache=True, inline='always')
def _fmax(x: float, y: float) -> float:
    """C fmax as CasADi's SX evaluates it here: x unless y > x (or x is NaN)."""
    if y > x or x != x:
        return y
    return x


@njit(cache=True, inline='always')
def _if_else(c: bool, a: float, b: float) -> float:
    """CasADi's SX if_else(c, a, b) = if_else_zero(c, a) + if_else_zero(!c, b) (so a + 0.0 or 0.0 + b)."""
    return (a if c else 0.0) + (0.0 if c else b)


@njit(cache=True, inline='always')
def _n_eq(k: np.ndarray) -> int:
    return (3 if k[CONST_HOLD] != 0.0 else 0) + (1 if k[CONST_PLANAR] != 0.0 else 0)


@njit(cache=True)
def _box(P: np.ndarray, k: np.ndarray, lbx: np.ndarray, ubx: np.ndarray) -> None:
    """lbx, ubx of `step_box`, in its order of operations."""
    for i in range(N_JOINTS):
        lbx[i] = _fmax(_fmin(k[CONST_LO_MARGIN + i] - P[i], 0.0), k[CONST_NEG_STEP + i])
        ubx[i] = _fmin(_fmax(k[CONST_HI_MARGIN + i] - P[i], 0.0), k[CONST_STEP + i])
    q5 = P[_WRIST]
    upper_side = 0.0 <= q5
    lb_wrist = _if_else(upper_side, _fmin(k[CONST_Q5_MIN] - q5, 0.0), -math.inf)
    ub_wrist = _if_else(upper_side, math.inf, _fmax(k[CONST_NEG_Q5_MIN] - q5, 0.0))
    lbx[_WRIST] = _fmax(lbx[_WRIST], lb_wrist)
    ubx[_WRIST] = _fmin(ubx[_WRIST], ub_wrist)


@njit(cache=True)
def _rows(P: np.ndarray, k: np.ndarray, normals: np.ndarray, slack: np.ndarray, lbg: np.ndarray,
          ubg: np.ndarray) -> int:
    """The inequality rows n_rᵀ J_p dq >= lbg: unit normals n_r (zones, then r_hat) into normals, the zones' signed
    slacks s [m], and lbg, ubg for all n_g rows (equalities first), as `_build` computes them. Returns n_rows."""
    planar = k[CONST_PLANAR] != 0.0
    n_eq = _n_eq(k)
    pe0, pe1, pe2 = P[45], P[46], P[47]
    rho = math.sqrt(pe0 * pe0 + pe1 * pe1)  # sqrt(sq(P_45) + sq(P_46))
    rho_safe = _fmax(rho, 1e-9)
    normals[0, 0], normals[0, 1], normals[0, 2] = pe0 / rho_safe, pe1 / rho_safe, 0.0
    slack[0] = rho - k[CONST_COLUMN]
    n_zones = 1
    if not planar:
        normals[1, 0], normals[1, 1], normals[1, 2] = 0.0, 0.0, 1.0
        slack[1] = pe2 - k[CONST_Z_MIN]
        n_zones = 2
    dx, dy, dz = pe0 - P[48], pe1 - P[49], pe2 - P[50]
    d_shoulder = math.sqrt((dx * dx + dy * dy) + dz * dz)
    d_safe = _fmax(d_shoulder, 1e-9)
    normals[n_zones, 0], normals[n_zones, 1], normals[n_zones, 2] = -(dx / d_safe), -(dy / d_safe), -(dz / d_safe)
    slack[n_zones] = k[CONST_REACH] - d_shoulder
    n_zones += 1
    rx, ry, rz = P[42], P[43], P[44]
    if planar:
        r_norm = math.sqrt(rx * rx + ry * ry)
        normals[n_zones, 0], normals[n_zones, 1], normals[n_zones, 2] = rx / r_norm, ry / r_norm, 0.0
    else:
        r_norm = math.sqrt((rx * rx + ry * ry) + rz * rz)
        normals[n_zones, 0], normals[n_zones, 1], normals[n_zones, 2] = rx / r_norm, ry / r_norm, rz / r_norm
    for i in range(n_eq):
        lbg[i] = 0.0
        ubg[i] = 0.0
    for j in range(n_zones):
        lbg[n_eq + j] = _fmin(-slack[j], 0.0)
        ubg[n_eq + j] = math.inf
    lbg[n_eq + n_zones] = 0.0
    ubg[n_eq + n_zones] = math.inf
    return n_zones + 1


@njit(cache=True)
def bounds_into(P: np.ndarray, k: np.ndarray, out: np.ndarray) -> None:
    """Only the bounds (OUT_LBX, OUT_UBX, OUT_LBG, OUT_UBG of out), e.g. to compare them with the reference's."""
    mats = np.zeros((1, 16, 9))
    vecs = np.zeros((5, 16))
    _box(P, k, vecs[_VEC_LBX], vecs[_VEC_UBX])
    _rows(P, k, mats[0], vecs[4], vecs[_VEC_LBG], vecs[_VEC_UBG])
    for i in range(6):
        out[OUT_LBX + i] = vecs[_VEC_LBX, i]
        out[OUT_UBX + i] = vecs[_VEC_UBX, i]
    for i in range(MAX_G):
        out[OUT_LBG + i] = vecs[_VEC_LBG, i]
        out[OUT_UBG + i] = vecs[_VEC_UBG, i]


# ---------------------------------------------------------------------------------------------------------------
# Dense linear algebra (tiny, in place, by index: no slices)
# ---------------------------------------------------------------------------------------------------------------


@njit(cache=True, inline='always')
def _householder(A: np.ndarray, row0: int, col: int, n: int, V: np.ndarray, v_row: int) -> float:
    """Reflector I - 2 v vᵀ / vᵀv mapping x = A[row0:row0 + n, col] to beta e_0, v into V[v_row, :n]; returns beta
    (0 if x = 0, then v = 0)."""
    s = 0.0
    for i in range(n):
        s += A[row0 + i, col] * A[row0 + i, col]
    norm = math.sqrt(s)
    if norm == 0.0:
        for i in range(n):
            V[v_row, i] = 0.0
        return 0.0
    x0 = A[row0, col]
    beta = -norm if x0 >= 0.0 else norm
    for i in range(n):
        V[v_row, i] = A[row0 + i, col]
    V[v_row, 0] = x0 - beta
    return beta


@njit(cache=True, inline='always')
def _apply_reflector(V: np.ndarray, v_row: int, n: int, A: np.ndarray, row0: int, col0: int, col1: int) -> None:
    """A[row0:row0 + n, col0:col1] <- (I - 2 v vᵀ / vᵀv) A[...], v = V[v_row, :n]."""
    vv = 0.0
    for i in range(n):
        vv += V[v_row, i] * V[v_row, i]
    if vv == 0.0:
        return
    for c in range(col0, col1):
        s = 0.0
        for i in range(n):
            s += V[v_row, i] * A[row0 + i, c]
        s = 2.0 * s / vv
        for i in range(n):
            A[row0 + i, c] -= s * V[v_row, i]


@njit(cache=True, inline='always')
def _solve_upper(R: np.ndarray, m: int, rhs: np.ndarray, x: np.ndarray) -> None:
    """x = R⁻¹ rhs (R upper triangular, m x m)."""
    for a in range(m - 1, -1, -1):
        s = rhs[a]
        for b in range(a + 1, m):
            s -= R[a, b] * x[b]
        x[a] = s / R[a, a]


@njit(cache=True)
def _null_space(E_T: np.ndarray, n_eq: int, V: np.ndarray, perm: np.ndarray, col_norm: np.ndarray,
                Z: np.ndarray) -> int:
    """Householder QR with column pivoting of E_T (6, n_eq) in place, Eᵀ Π = H_0 ... H_{rank-1} [R; 0] (R in E_T's
    upper triangle, the reflectors' vectors in V's rows, Π in perm), rank = the columns with |R_jj| > RANK_TOL |R_00|.
    Z (6, 6 - rank) = the last 6 - rank columns of H_0 ... H_{rank-1}: an orthonormal basis of the null space of E.
    Returns rank."""
    n = N_JOINTS
    for j in range(n_eq):
        perm[j] = j
    rank = 0
    r00 = 0.0
    for j in range(n_eq):
        for c in range(j, n_eq):  # remaining column norms, recomputed (no downdating error)
            s = 0.0
            for i in range(j, n):
                s += E_T[i, c] * E_T[i, c]
            col_norm[c] = s
        best = j
        for c in range(j + 1, n_eq):
            if col_norm[c] > col_norm[best]:
                best = c
        if best != j:
            for i in range(n):
                E_T[i, j], E_T[i, best] = E_T[i, best], E_T[i, j]
            perm[j], perm[best] = perm[best], perm[j]
        beta = _householder(E_T, j, j, n - j, V, j)
        if j == 0:
            r00 = abs(beta)
        if not abs(beta) > RANK_TOL * r00 or beta == 0.0:
            break
        _apply_reflector(V, j, n - j, E_T, j, j + 1, n_eq)
        E_T[j, j] = beta
        for i in range(j + 1, n):
            E_T[i, j] = 0.0
        rank += 1
    for i in range(n):
        for a in range(n - rank):
            Z[i, a] = 1.0 if i == rank + a else 0.0
    for j in range(rank - 1, -1, -1):
        _apply_reflector(V, j, n - j, Z, j, 0, n - rank)
    return rank


@njit(cache=True, inline='always')
def _apply_reflectors_transposed(V: np.ndarray, rank: int, x: np.ndarray) -> None:
    """x <- H_{rank-1} ... H_0 x (= Qᵀ x for the null-space QR; each H_j acts on x[j:])."""
    n = N_JOINTS
    for j in range(rank):
        vv = 0.0
        s = 0.0
        for i in range(n - j):
            vv += V[j, i] * V[j, i]
            s += V[j, i] * x[j + i]
        if vv == 0.0:
            continue
        s = 2.0 * s / vv
        for i in range(n - j):
            x[j + i] -= s * V[j, i]


# ---------------------------------------------------------------------------------------------------------------
# The reduced QP  min ½|M y - b|²  s.t.  c_iᵀ y >= d_i (unit c_i), y = 0 feasible
# ---------------------------------------------------------------------------------------------------------------


@njit(cache=True, inline='always')
def _eqp(C: np.ndarray, d: np.ndarray, kappa: np.ndarray, m: int, M: np.ndarray, W: np.ndarray, k: int,
         mats: np.ndarray, vecs: np.ndarray, from_y: bool, floor: float) -> float:
    """The equality-constrained subproblem by the null-space method (Nocedal & Wright, sec. 16.2): the minimiser
    y* (vecs[_VEC_Y_STAR]) of ½|M[:3 + m, :m] y - M[:3 + m, m]|² on {c_iᵀ y = d_i, i in W[:k]} and its multipliers
    lam[:k] (vecs[_VEC_LAM]: Mᵀ(M y* - b) = sum lam_i c_i). Householder QR C_Wᵀ = Q [T; 0]; y* = y_p + Q_2 u with u
    the least-squares solution of (M Q_2) u = b - M y_p (QR again: M's conditioning, never that of MᵀM). The
    particular solution y_p: with `from_y` the current point vecs[_VEC_Y] (on the face to rounding: the step y* - y_p
    then lies in null(C_W), as N&W's (16.39) prescribes, and a face that is ill-conditioned does not amplify the
    point's rounding into a step across it), else Q_1 T⁻ᵀ d_W.
    Returns min |T_jj| (1 if k = 0: W's conditioning, unit normals), or 0 if W is numerically dependent: a diagonal
    |T_jj| within _dependence_tol of 0."""
    A, Q, G, V = mats[_MAT_A], mats[_MAT_QW], mats[_MAT_G], mats[_MAT_V]
    u, y, lam = vecs[_VEC_U], vecs[_VEC_Y_STAR], vecs[_VEC_LAM]
    rows = 3 + m
    for j in range(k):
        for a in range(m):
            A[a, j] = C[W[j], a]
    kappa_max, t_min = 1.0, 1.0  # over the columns before: the largest kappa and the smallest |T_jj|
    for j in range(k):
        beta = _householder(A, j, j, m - j, V, j)
        if not abs(beta) > _dependence_tol(kappa[W[j]], kappa_max, t_min, floor):
            return 0.0
        kappa_max = max(kappa_max, kappa[W[j]])
        t_min = min(t_min, abs(beta))
        _apply_reflector(V, j, m - j, A, j, j + 1, k)
        A[j, j] = beta
    for i in range(m):
        for a in range(m):
            Q[i, a] = 1.0 if i == a else 0.0
    for j in range(k - 1, -1, -1):
        _apply_reflector(V, j, m - j, Q, j, 0, m)
    if from_y:
        for a in range(m):
            y[a] = vecs[_VEC_Y, a]
    else:
        for j in range(k):  # y_p = Q_1 T⁻ᵀ d_W (u[:k] holds T⁻ᵀ d_W)
            s = d[W[j]]
            for i in range(j):
                s -= A[i, j] * u[i]
            u[j] = s / A[j, j]
        for a in range(m):
            s = 0.0
            for j in range(k):
                s += Q[a, j] * u[j]
            y[a] = s
    n_free = m - k
    for i in range(rows):  # G = [M Q_2 | b - M y_p]
        for c in range(n_free):
            s = 0.0
            for a in range(m):
                s += M[i, a] * Q[a, k + c]
            G[i, c] = s
        s = M[i, m]
        for a in range(m):
            s -= M[i, a] * y[a]
        G[i, n_free] = s
    for c in range(n_free):
        _householder(G, c, c, rows - c, V, c)
        _apply_reflector(V, c, rows - c, G, c, c, n_free + 1)
    for c in range(n_free - 1, -1, -1):
        s = G[c, n_free]
        for c2 in range(c + 1, n_free):
            s -= G[c, c2] * u[c2]
        u[c] = s / G[c, c]
    for a in range(m):
        s = y[a]
        for c in range(n_free):
            s += Q[a, k + c] * u[c]
        y[a] = s
    if k == 0:
        return 1.0
    for a in range(m):  # multipliers: T lam = Q_1ᵀ Mᵀ (M y* - b)
        u[a] = 0.0
    for i in range(rows):
        res = -M[i, m]
        for a in range(m):
            res += M[i, a] * y[a]
        for a in range(m):
            u[a] += M[i, a] * res
    for j in range(k):
        s = 0.0
        for a in range(m):
            s += Q[a, j] * u[a]
        G[j, 0] = s
    for j in range(k - 1, -1, -1):
        s = G[j, 0]
        for i in range(j + 1, k):
            s -= A[j, i] * lam[i]
        lam[j] = s / A[j, j]
    return t_min


@njit(cache=True, inline='always')
def _distance_from_span(C: np.ndarray, i: int, Q: np.ndarray, m: int, k: int) -> float:
    """|Q_2ᵀ c_i|: the distance of C's row i from the span of the first k columns of the orthogonal Q."""
    s = 0.0
    for a in range(k, m):
        h = 0.0
        for b in range(m):
            h += Q[b, a] * C[i, b]
        s += h * h
    return math.sqrt(s)


@njit(cache=True, inline='always')
def _dependence_tol(kappa_i: float, kappa_W: float, t_min: float, floor: float) -> float:
    """Distance of the unit normal c_i from the span of the working set's below which it counts as dependent: its own
    tolerance INDEP_TOL kappa_i (in dq: 1e-12 |a_i|) plus the span's uncertainty, BASIS_ROUNDING kappa_W / t_min
    (kappa_W: the working set's largest kappa, t_min: its smallest |T_jj|), plus `floor` (0, or ROBUST_INDEP in the
    fallback pass)."""
    return INDEP_TOL * kappa_i + BASIS_ROUNDING * kappa_W / t_min + floor


@njit(cache=True, inline='always')
def _feasible(C: np.ndarray, d: np.ndarray, kappa: np.ndarray, n_c: int, m: int, y: np.ndarray,
              t_min: float, kappa_W: float, floor: float) -> bool:
    """c_iᵀ y >= d_i - FEAS_TOL (kappa_i + |d_i|) - (ROUNDING max(kappa_i, kappa_W) / t_min + 2 floor) |y| for every
    constraint (in dq: FEAS_TOL (|a_i| + |bound_i|), plus the rounding of a solve on the working set and what
    _dependence_tol lets a skipped constraint change along the steps)."""
    y_norm = 0.0
    for a in range(m):
        y_norm += y[a] * y[a]
    y_norm = math.sqrt(y_norm)
    for i in range(n_c):
        s = -d[i]
        for a in range(m):
            s += C[i, a] * y[a]
        if s < -FEAS_TOL * (kappa[i] + abs(d[i])) - (ROUNDING * max(kappa[i], kappa_W) / t_min + 2.0 * floor) * y_norm:
            return False
    return True


@njit(cache=True, inline='always')
def _active_set(n_c: int, m: int, dual_tol: float, floor: float, mats: np.ndarray, vecs: np.ndarray,
                ints: np.ndarray) -> tuple[int, int, float, float]:
    """Primal active set (Nocedal & Wright, Algorithm 16.3) from y = 0 with W empty. Returns (k, iterations, t_min,
    kappa_W): the final working set W[:k] (k = -1 if MAX_ITER was reached), its multipliers lam[:k], y, W's
    conditioning (smallest |T_jj|) and largest kappa."""
    C, M, Q = mats[_MAT_C], mats[_MAT_M], mats[_MAT_QW]
    d, y, lam, y_star, p = vecs[_VEC_D], vecs[_VEC_Y], vecs[_VEC_LAM], vecs[_VEC_Y_STAR], vecs[_VEC_P]
    kappa = vecs[_VEC_KAPPA]
    W, in_W = ints[_INT_W], ints[_INT_IN_W]
    for i in range(n_c):
        in_W[i] = 0
    for a in range(m):
        y[a] = 0.0
    k = 0
    kappa_W = 1.0  # the largest kappa in W
    for it in range(MAX_ITER):
        t_min = _eqp(C, d, kappa, m, M, W, k, mats, vecs, True, floor)  # W's conditioning (unit normals: <= 1)
        if t_min == 0.0:
            return -1, it + 1, 0.0, kappa_W  # not expected: a dependent constraint never joins W
        for a in range(m):
            p[a] = y_star[a] - y[a]
        alpha, block, block_score = 1.0, -1, 0.0
        for i in range(n_c):  # ratio test; ties at degenerate steps (alpha <= ALPHA_TIE): the best determined
            if in_W[i]:
                continue
            slope = 0.0
            for a in range(m):
                slope += C[i, a] * p[a]
            if not slope < 0.0:
                continue
            s = -d[i]
            for a in range(m):
                s += C[i, a] * y[a]
            a_i = max(s, 0.0) / -slope
            if a_i <= ALPHA_TIE:
                a_i = 0.0
            if a_i > alpha or (a_i == alpha and a_i > 0.0):
                continue  # not the first to block (a true tie keeps the lowest index; alpha = 1: no block)
            dist = _distance_from_span(C, i, Q, m, k)
            if dist <= _dependence_tol(kappa[i], kappa_W, t_min, floor):
                continue  # dependent on W: changes by rounding only along p
            score = dist / kappa[i]  # distance from W's span relative to the normal's own uncertainty
            if a_i < alpha or score > block_score:
                alpha, block, block_score = a_i, i, score
        if block >= 0:  # step to the blocking constraint, which joins W
            for a in range(m):
                y[a] += alpha * p[a]
            W[k] = block
            in_W[block] = 1
            k += 1
            kappa_W = max(kappa_W, kappa[block])
            continue
        for a in range(m):  # at the subproblem's minimiser: optimal unless a multiplier is negative
            y[a] = y_star[a]
        worst, drop = -dual_tol / t_min, -1
        for j in range(k):
            if lam[j] < worst:
                worst, drop = lam[j], j
        if drop < 0:
            return k, it + 1, t_min, kappa_W
        in_W[W[drop]] = 0
        for j in range(drop, k - 1):
            W[j] = W[j + 1]
            lam[j] = lam[j + 1]
        k -= 1
        kappa_W = 1.0
        for j in range(k):
            kappa_W = max(kappa_W, kappa[W[j]])
    return -1, MAX_ITER, 0.0, 1.0


@njit(cache=True)
def _enumerate(n_c: int, m: int, dual_tol: float, floor: float, mats: np.ndarray, vecs: np.ndarray,
               ints: np.ndarray) -> tuple[int, int, float, float]:
    """The first linearly independent subset W (size 0..m, lexicographic) whose subproblem minimiser is feasible
    with multipliers >= -dual_tol / min |T_jj|, into W, lam and y. Returns (k, subsets tried, its min |T_jj|, its
    largest kappa), k = -1 if none within MAX_SUBSETS."""
    C, M = mats[_MAT_C], mats[_MAT_M]
    d, y, lam, y_star, kappa = vecs[_VEC_D], vecs[_VEC_Y], vecs[_VEC_LAM], vecs[_VEC_Y_STAR], vecs[_VEC_KAPPA]
    W = ints[_INT_W]
    tried = 0
    for k in range(min(m, n_c) + 1):
        for j in range(k):
            W[j] = j
        while True:
            tried += 1
            if tried > MAX_SUBSETS:
                return -1, tried, 0.0, 1.0
            t_min = _eqp(C, d, kappa, m, M, W, k, mats, vecs, False, floor)
            if t_min > 0.0:
                dual_ok = True
                kappa_W = 1.0
                for j in range(k):
                    kappa_W = max(kappa_W, kappa[W[j]])
                    if lam[j] < -dual_tol / t_min:
                        dual_ok = False
                if dual_ok and _feasible(C, d, kappa, n_c, m, y_star, t_min, kappa_W, floor):
                    for a in range(m):
                        y[a] = y_star[a]
                    return k, tried, t_min, kappa_W
            j = k - 1  # next combination
            while j >= 0 and W[j] == n_c - k + j:
                j -= 1
            if j < 0:
                break
            W[j] += 1
            for i in range(j + 1, k):
                W[i] = W[i - 1] + 1
    return -1, tried, 0.0, 1.0


# ---------------------------------------------------------------------------------------------------------------
# Steps of the solve
# ---------------------------------------------------------------------------------------------------------------


@njit(cache=True)
def _usable(P: np.ndarray, k: np.ndarray) -> bool:
    """Every entry of P finite and r with a direction (planar: in xy)."""
    for i in range(N_P):
        if not math.isfinite(P[i]):
            return False
    r_norm_sq = P[42] * P[42] + P[43] * P[43] + (0.0 if k[CONST_PLANAR] != 0.0 else P[44] * P[44])
    return r_norm_sq > 0.0


@njit(cache=True)
def _equalities(P: np.ndarray, k: np.ndarray, mats: np.ndarray, vecs: np.ndarray, ints: np.ndarray) -> int:
    """E = [J_w (hold_orientation); e_zᵀ J_p (planar)]: the basis Z of its null space and the pivoted QR of Eᵀ (R in
    E_T). Returns rank."""
    E_T = mats[_MAT_E_T]
    col = 0
    if k[CONST_HOLD] != 0.0:
        for i in range(3):
            for j in range(N_JOINTS):
                E_T[j, col] = P[_P_J + 6 * (3 + i) + j]
            col += 1
    if k[CONST_PLANAR] != 0.0:
        for j in range(N_JOINTS):
            E_T[j, col] = P[_P_J + 12 + j]
        col += 1
    return _null_space(E_T, col, mats[_MAT_VE], ints[_INT_PERM], vecs[_VEC_WORK], mats[_MAT_Z])


@njit(cache=True)
def _reduced_cost(P: np.ndarray, k: np.ndarray, rank: int, n_rows: int, mats: np.ndarray) -> float:
    """M = [J_p Z / delta; sqrt(mu) I | r_hat; 0], so that f/2 = ½ |M y - b|² + const. Returns |Mᵀ b|_inf (at least
    1): the scale of the gradient, hence of the multipliers."""
    M, Z, normals = mats[_MAT_M], mats[_MAT_Z], mats[_MAT_NORMALS]
    m = N_JOINTS - rank
    delta = k[CONST_DELTA]
    for i in range(3 + m):
        for a in range(m + 1):
            M[i, a] = 0.0
    for i in range(3):
        for a in range(m):
            s = 0.0
            for j in range(N_JOINTS):
                s += P[_P_J + 6 * i + j] * Z[j, a]
            M[i, a] = s / delta
        M[i, m] = normals[n_rows - 1, i]  # r_hat
    sqrt_mu = math.sqrt(k[CONST_MU])
    for a in range(m):
        M[3 + a, a] = sqrt_mu
    grad_scale = 1.0
    for a in range(m):
        s = 0.0
        for i in range(3):
            s += M[i, a] * M[i, m]
        grad_scale = max(grad_scale, abs(s))
    return grad_scale


@njit(cache=True, inline='always')
def _constraint_row(P: np.ndarray, normals: np.ndarray, t: int, a: np.ndarray) -> None:
    """a = the dq-space normal of inequality t: box side (t = 2 j lower, 2 j + 1 upper) or row t - 12 (J_pᵀ n_r)."""
    if t < 2 * N_JOINTS:
        sign = 1.0 if t % 2 == 0 else -1.0
        for b in range(N_JOINTS):
            a[b] = sign if b == t // 2 else 0.0
    else:
        r = t - 2 * N_JOINTS
        for b in range(N_JOINTS):
            a[b] = (P[_P_J + b] * normals[r, 0] + P[_P_J + 6 + b] * normals[r, 1]) + P[_P_J + 12 + b] * normals[r, 2]


@njit(cache=True)
def _reduced_constraints(P: np.ndarray, rank: int, n_eq: int, n_rows: int, mats: np.ndarray, vecs: np.ndarray,
                         ints: np.ndarray) -> int:
    """The inequalities in y with unit normals: c_i = Zᵀ a_i / |Zᵀ a_i| (C), d_i = bound / |Zᵀ a_i| (d),
    |Zᵀ a_i| (scale), |a_i| / |Zᵀ a_i| (kappa) and the constraint number t (ident); those implied by the equalities
    dropped, and the zone rows that are rounding noise (NOISE_ROW_TOL). Returns their number."""
    Z, C, normals = mats[_MAT_Z], mats[_MAT_C], mats[_MAT_NORMALS]
    lbx, ubx, lbg, d, scale, a_row = (vecs[_VEC_LBX], vecs[_VEC_UBX], vecs[_VEC_LBG], vecs[_VEC_D], vecs[_VEC_SCALE],
                                      vecs[_VEC_WORK])
    kappa = vecs[_VEC_KAPPA]
    ident = ints[_INT_IDENT]
    m = N_JOINTS - rank
    j_norm = 0.0  # |J_p|_F
    for b in range(3 * N_JOINTS):
        j_norm += P[_P_J + b] * P[_P_J + b]
    j_norm = math.sqrt(j_norm)
    n_c = 0
    for t in range(2 * N_JOINTS + n_rows):
        _constraint_row(P, normals, t, a_row)
        if t < 2 * N_JOINTS:
            bound = lbx[t // 2] if t % 2 == 0 else -ubx[t // 2]
        else:
            bound = lbg[n_eq + t - 2 * N_JOINTS]
        a_norm = 0.0
        for b in range(N_JOINTS):
            a_norm += a_row[b] * a_row[b]
        if t >= 2 * N_JOINTS and not math.sqrt(a_norm) > NOISE_ROW_TOL * j_norm:
            continue  # a zone the arm cannot move along: its bound <= 0 holds for every y, to rounding
        c_norm = 0.0
        for a in range(m):
            s = 0.0
            for b in range(N_JOINTS):
                s += Z[b, a] * a_row[b]
            C[n_c, a] = s
            c_norm += s * s
        c_norm = math.sqrt(c_norm)
        if not c_norm > DROP_TOL * math.sqrt(a_norm):
            continue  # implied by the equalities: bound <= 0 holds for every y
        for a in range(m):
            C[n_c, a] /= c_norm
        d[n_c] = bound / c_norm
        scale[n_c] = c_norm
        kappa[n_c] = math.sqrt(a_norm) / c_norm
        ident[n_c] = t
        n_c += 1
    return n_c


@njit(cache=True)
def _recover(P: np.ndarray, k: np.ndarray, rank: int, n_eq: int, n_rows: int, n_w: int, mats: np.ndarray,
             vecs: np.ndarray, ints: np.ndarray) -> None:
    """dq = Z y and the multipliers with CasADi's signs: the working set's mapped back to dq (lam_i / |Zᵀ a_i| for
    f/2, doubled for f), the equalities' from Eᵀ nu = grad f/2 - sum lam_i a_i (in range(Eᵀ) to rounding; solved
    with the pivoted QR of Eᵀ, zeros on dependent rows)."""
    Z, normals, E_T = mats[_MAT_Z], mats[_MAT_NORMALS], mats[_MAT_E_T]
    y, lam, scale = vecs[_VEC_Y], vecs[_VEC_LAM], vecs[_VEC_SCALE]
    dq, lam_x, lam_g = vecs[_VEC_DQ], vecs[_VEC_LAM_X], vecs[_VEC_LAM_G]
    grad, a_row, work = vecs[_VEC_WORK], vecs[_VEC_WORK2], vecs[_VEC_WORK3]
    W, ident, perm = ints[_INT_W], ints[_INT_IDENT], ints[_INT_PERM]
    m = N_JOINTS - rank
    delta, mu = k[CONST_DELTA], k[CONST_MU]
    for j in range(N_JOINTS):
        s = 0.0
        for a in range(m):
            s += Z[j, a] * y[a]
        dq[j] = s
        lam_x[j] = 0.0
    for i in range(MAX_G):
        lam_g[i] = 0.0
    for i in range(3):  # grad f/2 = J_pᵀ w + mu dq, w = work[:3] = (J_p dq / delta - r_hat) / delta
        s = 0.0
        for j in range(N_JOINTS):
            s += P[_P_J + 6 * i + j] * dq[j]
        work[i] = (s / delta - normals[n_rows - 1, i]) / delta
    for j in range(N_JOINTS):
        grad[j] = mu * dq[j] + ((P[_P_J + j] * work[0] + P[_P_J + 6 + j] * work[1]) + P[_P_J + 12 + j] * work[2])
    for jj in range(n_w):
        i = W[jj]
        lam_i = max(lam[jj], 0.0) / scale[i]
        t = ident[i]
        if t < 2 * N_JOINTS:
            sign = 1.0 if t % 2 == 1 else -1.0  # upper bound: lam_x > 0
            lam_x[t // 2] += sign * (2.0 * lam_i)
            grad[t // 2] += sign * lam_i
        else:
            lam_g[n_eq + t - 2 * N_JOINTS] -= 2.0 * lam_i
            _constraint_row(P, normals, t, a_row)
            for b in range(N_JOINTS):
                grad[b] -= lam_i * a_row[b]
    if rank > 0:  # grad <- Qᵀ grad, a_row[:rank] = nu (pivoted) = R⁻¹ (Qᵀ grad)[:rank]
        _apply_reflectors_transposed(mats[_MAT_VE], rank, grad)
        _solve_upper(E_T, rank, grad, a_row)
        for a in range(rank):
            lam_g[perm[a]] = -2.0 * a_row[a]


@njit(cache=True)
def _post(P: np.ndarray, k: np.ndarray, n_eq: int, n_rows: int, mats: np.ndarray, vecs: np.ndarray,
          out: np.ndarray) -> None:
    """info (v_hat, |v|, violation, n_flags, B), flags and the diagnostics KKT / complementarity of (dq, lam_x,
    lam_g) into out, by `_build`'s post-processing formulas."""
    planar = k[CONST_PLANAR] != 0.0
    hold = k[CONST_HOLD] != 0.0
    delta, mu = k[CONST_DELTA], k[CONST_MU]
    normals = mats[_MAT_NORMALS]
    x, lam_x, lam_g = vecs[_VEC_DQ], vecs[_VEC_LAM_X], vecs[_VEC_LAM_G]
    lbx, ubx, lbg, ubg, slack = vecs[_VEC_LBX], vecs[_VEC_UBX], vecs[_VEC_LBG], vecs[_VEC_UBG], vecs[_VEC_SLACK]
    v, g, u = vecs[_VEC_WORK], vecs[_VEC_WORK2], vecs[_VEC_WORK3]  # J_p x; g(x); J_p-side multiplier sum
    n_g = n_eq + n_rows
    for i in range(3):
        s = 0.0
        for j in range(N_JOINTS):
            s += P[_P_J + 6 * i + j] * x[j]
        v[i] = s
    row = 0
    if hold:
        for i in range(3):
            s = 0.0
            for j in range(N_JOINTS):
                s += P[_P_J + 6 * (3 + i) + j] * x[j]
            g[row] = s
            row += 1
    if planar:
        g[row] = v[2]
    for r in range(n_rows):
        g[n_eq + r] = (normals[r, 0] * v[0] + normals[r, 1] * v[1]) + normals[r, 2] * v[2]
    vz = 0.0 if planar else v[2]
    v_norm = math.sqrt((v[0] * v[0] + v[1] * v[1]) + vz * vz)
    v_div = _fmax(v_norm, 1e-300)
    out[OUT_INFO + 0] = v[0] / v_div
    out[OUT_INFO + 1] = v[1] / v_div
    out[OUT_INFO + 2] = vz / v_div
    out[OUT_INFO + 3] = v_norm
    violation = 0.0
    for j in range(N_JOINTS):
        violation = max(violation, lbx[j] - x[j], x[j] - ubx[j])
    for i in range(n_g):
        violation = max(violation, lbg[i] - g[i], g[i] - ubg[i])
    out[OUT_INFO + 4] = violation
    # flags, in _build's order: q1_min, q1_max, q1_speed, ..., wrist, zones, forward
    n_flags = 0
    for i in range(N_JOINTS):
        q = P[i]
        lb_pos = _fmin(k[CONST_LO_MARGIN + i] - q, 0.0)
        ub_pos = _fmax(k[CONST_HI_MARGIN + i] - q, 0.0)
        step = k[CONST_STEP + i]
        at_min = x[i] - lb_pos <= _ACTIVE_TOL or q < k[CONST_LO_MARGIN + i]
        at_max = ub_pos - x[i] <= _ACTIVE_TOL or k[CONST_HI_MARGIN + i] < q
        at_speed = x[i] + step <= _ACTIVE_TOL or step - x[i] <= _ACTIVE_TOL
        out[OUT_FLAGS + 3 * i] = 1.0 if at_min else 0.0
        out[OUT_FLAGS + 3 * i + 1] = 1.0 if at_max else 0.0
        out[OUT_FLAGS + 3 * i + 2] = 1.0 if at_speed else 0.0
        n_flags += at_min + at_max + at_speed
    q5 = P[_WRIST]
    upper_side = 0.0 <= q5
    lb_wrist = _if_else(upper_side, _fmin(k[CONST_Q5_MIN] - q5, 0.0), -math.inf)
    ub_wrist = _if_else(upper_side, math.inf, _fmax(k[CONST_NEG_Q5_MIN] - q5, 0.0))
    wrist_gap = _if_else(upper_side, x[_WRIST] - lb_wrist, ub_wrist - x[_WRIST])
    at_wrist = wrist_gap <= _ACTIVE_TOL or abs(q5) < k[CONST_Q5_MIN]
    out[OUT_FLAGS + 18] = 1.0 if at_wrist else 0.0
    n_flags += at_wrist
    n_zones = n_rows - 1
    for z in range(n_zones):
        at_zone = g[n_eq + z] - lbg[n_eq + z] <= _ACTIVE_TOL or slack[z] < 0.0
        out[OUT_FLAGS + 19 + z] = 1.0 if at_zone else 0.0
        n_flags += at_zone
    at_forward = g[n_eq + n_zones] <= _ACTIVE_TOL
    out[OUT_FLAGS + 19 + n_zones] = 1.0 if at_forward else 0.0
    n_flags += at_forward
    out[OUT_INFO + 5] = float(n_flags)
    # gap bound B (axis_qp.py docstring): hi bounds the rows over the box; residual = grad f + lam_x + (dg/ddq)ᵀ lam_g
    hi = 0.0
    for j in range(N_JOINTS):
        j0, j1, j2 = P[_P_J + j], P[_P_J + 6 + j], P[_P_J + 12 + j]
        col = math.sqrt((j0 * j0 + j1 * j1) + j2 * j2)  # |J_p e_j|
        hi += col * _fmax(abs(lbx[j]), abs(ubx[j]))
    for i in range(3):
        u[i] = 2.0 * (v[i] / delta - normals[n_rows - 1, i]) / delta
        for r in range(n_rows):
            u[i] += lam_g[n_eq + r] * normals[r, i]
    if planar:
        u[2] += lam_g[n_eq - 1]
    for i in range(3):  # u[3 + i]: the magnitudes u[i] sums (for B's rounding)
        u[3 + i] = abs(2.0 * (v[i] / delta - normals[n_rows - 1, i]) / delta)
        for r in range(n_rows):
            u[3 + i] += abs(lam_g[n_eq + r] * normals[r, i])
    if planar:
        u[5] += abs(lam_g[n_eq - 1])
    kkt = 0.0
    gap = 0.0
    gap_rounding = 0.0  # sum_j w_j (the magnitudes the residual res_j sums), times GAP_ROUNDING below
    complementarity = 0.0
    for j in range(N_JOINTS):
        res = 2.0 * mu * x[j] + lam_x[j]
        size = abs(2.0 * mu * x[j]) + abs(lam_x[j])
        for i in range(3):
            res += P[_P_J + 6 * i + j] * u[i]
            size += abs(P[_P_J + 6 * i + j]) * u[3 + i]
        if hold:
            for i in range(3):
                res += P[_P_J + 6 * (3 + i) + j] * lam_g[i]
                size += abs(P[_P_J + 6 * (3 + i) + j] * lam_g[i])
        gap_rounding += size * max(ubx[j] - x[j], x[j] - lbx[j])
        kkt = max(kkt, abs(res))
        gap += lam_x[j] * ((ubx[j] if lam_x[j] > 0.0 else lbx[j]) - x[j])
        gap += abs(res) * max(ubx[j] - x[j], x[j] - lbx[j])
        complementarity = max(complementarity, abs(lam_x[j]) * min(x[j] - lbx[j], ubx[j] - x[j]))
    for i in range(n_eq):
        gap -= lam_g[i] * g[i]
    for r in range(n_rows):
        lam = lam_g[n_eq + r]
        gap += lam * ((hi if lam > 0.0 else lbg[n_eq + r]) - g[n_eq + r])
        complementarity = max(complementarity, abs(lam) * (g[n_eq + r] - lbg[n_eq + r]))
    out[OUT_INFO + 6] = gap
    out[OUT_DIAG + DIAG_GAP_ROUNDING] = GAP_ROUNDING * gap_rounding
    out[OUT_DIAG + DIAG_KKT] = kkt
    out[OUT_DIAG + DIAG_COMPLEMENTARITY] = complementarity


@njit(cache=True, inline='always')
def _solve_reduced(n_c: int, m: int, dual_tol: float, floor: float, enumerate_only: bool, mats: np.ndarray,
                   vecs: np.ndarray, ints: np.ndarray) -> tuple[int, int, int, bool, float]:
    """The reduced QP by the active set, else by enumeration, with the dependence floor `floor`. Returns (size of the
    working set, iterations, method (0 active set, 1 enumeration), verified, relative rounding of the final solve:
    ROUNDING kappa_W / min |T_jj| + floor)."""
    n_w, iterations, method, verified, t_min, kappa_W = -1, 0, 0, False, 1.0, 1.0
    if not enumerate_only:
        n_w, iterations, t_min, kappa_W = _active_set(n_c, m, dual_tol, floor, mats, vecs, ints)
        verified = n_w >= 0 and _feasible(mats[_MAT_C], vecs[_VEC_D], vecs[_VEC_KAPPA], n_c, m, vecs[_VEC_Y], t_min,
                                          kappa_W, floor)
    if not verified:
        n_w, tried, t_min, kappa_W = _enumerate(n_c, m, dual_tol, floor, mats, vecs, ints)
        iterations += tried
        method = 1
        verified = n_w >= 0
    return max(n_w, 0), iterations, method, verified, ROUNDING * kappa_W / max(t_min, 1e-300) + floor


@njit(cache=True)
def solve_into(P: np.ndarray, k: np.ndarray, out: np.ndarray) -> int:
    """Solve the axis QP for parameters P (51,) and constants k (N_CONST,) into out (N_OUT,); a return code."""
    for i in range(N_OUT):
        out[i] = 0.0
    if not _usable(P, k):
        return BAD_INPUT
    mats = np.empty((_N_MATS, 16, 9))
    vecs = np.empty((_N_VECS, 16))
    ints = np.empty((_N_INTS, 16), np.int64)
    n_eq = _n_eq(k)
    _box(P, k, vecs[_VEC_LBX], vecs[_VEC_UBX])
    n_rows = _rows(P, k, mats[_MAT_NORMALS], vecs[_VEC_SLACK], vecs[_VEC_LBG], vecs[_VEC_UBG])
    n_g = n_eq + n_rows

    rank = _equalities(P, k, mats, vecs, ints)
    m = N_JOINTS - rank
    grad_scale = _reduced_cost(P, k, rank, n_rows, mats)
    n_c = _reduced_constraints(P, rank, n_eq, n_rows, mats, vecs, ints)
    dual_tol = DUAL_TOL * grad_scale
    # first with rounding-level tolerances; if that answer fails (near-parallel constraints in the working set, a
    # solve too ill-conditioned for the acceptance test), again with the dependence floor ROBUST_INDEP
    code, iterations, n_w, method, rounding = OK, 0, 0, 0, ROUNDING
    for attempt in range(2):
        floor = 0.0 if attempt == 0 else ROBUST_INDEP
        n_w, its, method, verified, rounding = _solve_reduced(n_c, m, dual_tol, floor, k[CONST_ENUMERATE] != 0.0,
                                                              mats, vecs, ints)
        iterations += its
        method += 2 * attempt
        _recover(P, k, rank, n_eq, n_rows, n_w, mats, vecs, ints)
        _post(P, k, n_eq, n_rows, mats, vecs, out)
        if not verified:
            code = NOT_CONVERGED
        elif not (out[OUT_INFO + 4] <= ACCEPT_VIOLATION
                  and out[OUT_INFO + 6] + out[OUT_DIAG + DIAG_GAP_ROUNDING] <= ACCEPT_GAP):
            code = NOT_CERTIFIED
        else:
            code = OK
            break

    for j in range(N_JOINTS):
        out[OUT_DQ + j] = vecs[_VEC_DQ, j]
        out[OUT_LAM_X + j] = vecs[_VEC_LAM_X, j]
        out[OUT_LBX + j] = vecs[_VEC_LBX, j]
        out[OUT_UBX + j] = vecs[_VEC_UBX, j]
    for i in range(n_g):
        out[OUT_LAM_G + i] = vecs[_VEC_LAM_G, i]
        out[OUT_LBG + i] = vecs[_VEC_LBG, i]
        out[OUT_UBG + i] = vecs[_VEC_UBG, i]
    mask = 0
    for j in range(n_w):
        mask |= 1 << ints[_INT_IDENT, ints[_INT_W, j]]
    out[OUT_DIAG + DIAG_NULL_DIM] = m
    out[OUT_DIAG + DIAG_ITERATIONS] = iterations
    out[OUT_DIAG + DIAG_METHOD] = method
    out[OUT_DIAG + DIAG_N_ACTIVE] = n_w
    out[OUT_DIAG + DIAG_WORKING_SET] = mask
    out[OUT_DIAG + DIAG_ROUNDING] = rounding
    return code


# ---------------------------------------------------------------------------------------------------------------
# Python-level wrapper
# ---------------------------------------------------------------------------------------------------------------


def constraint_names(planar: bool) -> tuple[str, ...]:
    """The flags' names, in `_build`'s order."""
    names = [f"q{i + 1}_{side}" for i in range(N_JOINTS) for side in ("min", "max", "speed")]
    return (*names, "wrist", "column", *(() if planar else ("floor",)), "reach", "forward")


def kernel_constants(cfg: AxisQpConfig, q_min: np.ndarray, q_max: np.ndarray, qd_max: np.ndarray,
                     enumerate_only: bool = False) -> np.ndarray:
    """The constants array (N_CONST,), folded as `_build` / `step_box` fold them (numpy, float64)."""
    k = np.zeros(N_CONST)
    step_max = qd_max * cfg.horizon_s
    k[CONST_LO_MARGIN:CONST_LO_MARGIN + 6] = q_min + cfg.margin_rad
    k[CONST_HI_MARGIN:CONST_HI_MARGIN + 6] = q_max - cfg.margin_rad
    k[CONST_STEP:CONST_STEP + 6] = step_max
    k[CONST_NEG_STEP:CONST_NEG_STEP + 6] = -step_max
    k[CONST_DELTA] = cfg.step_m
    k[CONST_MU] = cfg.mu
    k[CONST_COLUMN] = cfg.column_radius_m
    k[CONST_Z_MIN] = cfg.z_min_m
    k[CONST_REACH] = cfg.reach_radius_m
    k[CONST_Q5_MIN] = cfg.q5_min_rad
    k[CONST_NEG_Q5_MIN] = -cfg.q5_min_rad
    k[CONST_PLANAR] = 1.0 if cfg.planar else 0.0
    k[CONST_HOLD] = 1.0 if cfg.hold_orientation else 0.0
    k[CONST_ENUMERATE] = 1.0 if enumerate_only else 0.0
    return k


class OutputLayout(NamedTuple):
    """Slices of `out` for one configuration: n_g rows of g (lam_g, lbg, ubg), n_flags flags (names as `_build`)."""

    n_g: int
    n_flags: int
    dq: slice
    lam_x: slice
    lam_g: slice
    info: slice
    flags: slice
    lbx: slice
    ubx: slice
    lbg: slice
    ubg: slice
    diag: slice


def output_layout(planar: bool, hold_orientation: bool) -> OutputLayout:
    """The slices of `out` (module docstring, Layouts) for a configuration."""
    n_zones = 2 if planar else 3
    n_g = 3 * hold_orientation + planar + n_zones + 1
    n_flags = 20 + n_zones
    return OutputLayout(
        n_g, n_flags,
        slice(OUT_DQ, OUT_DQ + 6), slice(OUT_LAM_X, OUT_LAM_X + 6), slice(OUT_LAM_G, OUT_LAM_G + n_g),
        slice(OUT_INFO, OUT_INFO + N_INFO), slice(OUT_FLAGS, OUT_FLAGS + n_flags),
        slice(OUT_LBX, OUT_LBX + 6), slice(OUT_UBX, OUT_UBX + 6), slice(OUT_LBG, OUT_LBG + n_g),
        slice(OUT_UBG, OUT_UBG + n_g), slice(OUT_DIAG, OUT_DIAG + N_DIAG),
    )  # fmt: skip


class AxisQpKernel:
    """The compiled axis QP for one configuration (the joint limits validated as AxisQp does).

        kern = AxisQpKernel(cfg, q_min, q_max, qd_max)
        code = kern.solve(P)          # P: (51,) float64 = [q, J_grip row-major, r, p_grip, p_shoulder]
        if code == OK: kern.dq, kern.lam_x, kern.lam_g, kern.info, kern.flags   # views of kern.out
        # or kern.solve_into(P, out) with any float64 out of length N_OUT (read it with kern.layout's slices)

    The outputs are those of `_build`'s Function (dq, lam_x, lam_g, info, flags; CasADi's signs), then the bounds and
    the diagnostics (module docstring, Layouts). Codes: OK, BAD_INPUT, NOT_CONVERGED, NOT_CERTIFIED. The constants
    array (`constants`) is built once; each call costs ~2-3 µs (numba's dispatch of three arrays included)."""

    def __init__(self, cfg: AxisQpConfig, q_min_rad: np.ndarray, q_max_rad: np.ndarray, qd_max_rad_s: np.ndarray,
                 enumerate_only: bool = False) -> None:
        from controller.axis_qp import check_joint_limits  # here: axis_qp.py may import this module

        q_min, q_max, qd_max = check_joint_limits(q_min_rad, q_max_rad, qd_max_rad_s, cfg.margin_rad)
        self.cfg = cfg
        self.constants = kernel_constants(cfg, q_min, q_max, qd_max, enumerate_only)  # enumerate_only: for tests
        self.names = constraint_names(cfg.planar)
        self.layout = L = output_layout(cfg.planar, cfg.hold_orientation)
        self.out = np.zeros(N_OUT)
        self.dq, self.lam_x, self.lam_g = self.out[L.dq], self.out[L.lam_x], self.out[L.lam_g]
        self.info, self.flags, self.diag = self.out[L.info], self.out[L.flags], self.out[L.diag]
        self.lbx, self.ubx, self.lbg, self.ubg = self.out[L.lbx], self.out[L.ubx], self.out[L.lbg], self.out[L.ubg]

    def solve_into(self, P: np.ndarray, out: np.ndarray) -> int:
        """P (51,) float64 -> out (N_OUT,) float64; the return code (OK = 0)."""
        return solve_into(P, self.constants, out)

    def solve(self, P: np.ndarray) -> int:
        """solve_into self.out (read it through the views)."""
        return solve_into(P, self.constants, self.out)
