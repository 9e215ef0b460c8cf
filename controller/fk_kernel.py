"""Compiled (numba) forward kinematics and grip Jacobian of the MJCF chain, callable from other numba functions.

It computes what `controller.casadi_kinematics.KinematicStateFunction.state` returns, in the same flat layout, with
the same floating-point operations in the same order as that module's CasADi graph (`CasadiKinematics.__post_init__`):
the chain is read by the same parser (`casadi_kinematics._parse_chain`, which refuses what it cannot represent).

Method. Walking from the world down to the `handle` body, with (p, R) the pose of the current body frame in the world
(p [m], R maps body coordinates to world coordinates; start p = 0, R = I):
- a body placed at (p_b, R_b) in its parent:   p <- p + R p_b,  R <- R R_b;
- each of its hinges, in document order (axis a, unit, and anchor position c, both in the body frame):
      anchor = p + R c,  axis_world = R a,  R <- R Rot(a, q_i),  p <- anchor - R c,
  Rot by Rodrigues as `_axis_rotation` builds it: (I + sin(q_i) K) + (1 - cos(q_i)) K², K = [a]x, K² folded in numpy;
- a site placed at (p_s, R_s) in the body:     p_site = p + R p_s,  R_site = R R_s.
Matrix products sum over the inner index in increasing order, as CasADi's mtimes does; CasADi drops products with a
constant 0 or 1, which changes no finite value (but the sign of a zero), so poses and axes come out bit-identical
(sin and cos from the same libm; tests/test_fk_kernel.py: worst difference 5e-16, in the Jacobian's linear rows).
The grip Jacobian is world-aligned at the grip point (Pinocchio's LOCAL_WORLD_ALIGNED): angular column i = axis_world
of hinge i, linear column i = axis_world_i x (p_grip - anchor_i) [m/rad] (CasADi differentiates its graph instead:
the same values, up to rounding, ~1e-16).

Units: q [rad]; positions [m]; rotation matrices and the angular rows dimensionless.

Layout of `state_into`'s out (N_STATE = 66,), float64, matrices row-major (numpy's C order):
    OUT_P_GRIP 0 (3) p_world_grip | OUT_R_GRIP 3 (9) R_world_grip | OUT_J 12 (36) J_grip (6, 6), rows [linear; angular]
    | OUT_P_SENSOR 48 (3) p_world_sensor (site ft_sensor) | OUT_R_SENSOR 51 (9) R_world_sensor
    | OUT_P_SHOULDER 60 (3) anchor of joint j2 | OUT_P_WRIST 63 (3) anchor of joint j5.
While the chain is walked, the J block holds scratch: hinge i's anchor in its linear rows (J[0:3, i]) and its axis in
the angular rows (J[3:6, i]); the linear rows are replaced by the cross products at the end.

Layout of the chain constants (`chain_constants`), a 2-D float64 array (1 + n_ops, ROW):
    row 0, the header:   [HEAD_N_OPS] number of operation rows, [HEAD_NQ] number of hinges (N_JOINTS),
                         [HEAD_SHOULDER], [HEAD_WRIST] the hinge indices (in q) of j2 and j5;
    rows 1..n_ops, one operation each, in chain order, [COL_OP] its kind:
      OP_BODY   COL_VEC (3) p_b [m], COL_MAT (9) R_b row-major;
      OP_HINGE  COL_INDEX its index in q, COL_VEC (3) axis a (unit), COL_MAT (9) K = [a]x row-major, COL_POS (3)
                anchor c [m], COL_KK (9) K² row-major;
      OP_SITE   COL_INDEX the offset in out of its position (OUT_P_GRIP or OUT_P_SENSOR; R follows at + 3),
                COL_VEC (3) p_s [m], COL_MAT (9) R_s row-major. Only the grip and ft_sensor sites get rows.
    Unused columns are 0. Any chain of bodies, hinges and sites fits; the hinges must number N_JOINTS (the layout of
    out and q is fixed).

`grip_into` walks the same rows but records nothing and stops at the grip's site row (no Jacobian, no sensor).
The per-call functions allocate nothing: the pose is carried in tuples (registers), the scratch lives in out.
Compiled with `cache=True`, no fastmath (the operations must stay as written).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numba import njit

from controller.casadi_kinematics import (
    SHOULDER_JOINT,
    TIP_BODY,
    WRIST_JOINT,
    CasadiKinematicsError,
    _parse_chain,
)
from controller.kinematics import MJCF_PATH, KinematicsError, KinematicState

N_JOINTS = 6

# --- out layout ---
OUT_P_GRIP = 0
OUT_R_GRIP = 3
OUT_J = 12  # J[r, i] = out[OUT_J + 6 r + i]
OUT_P_SENSOR = 48
OUT_R_SENSOR = 51
OUT_P_SHOULDER = 60
OUT_P_WRIST = 63
N_STATE = 66

# --- chain constants layout ---
HEAD_N_OPS = 0
HEAD_NQ = 1
HEAD_SHOULDER = 2
HEAD_WRIST = 3
OP_BODY = 0.0
OP_HINGE = 1.0
OP_SITE = 2.0
COL_OP = 0
COL_INDEX = 1
COL_VEC = 2
COL_MAT = 5
COL_POS = 14
COL_KK = 17
ROW = 26

GRIP_SITE = "grip"
SENSOR_SITE = "ft_sensor"
_SITE_OFFSETS = {GRIP_SITE: OUT_P_GRIP, SENSOR_SITE: OUT_P_SENSOR}


def chain_constants(mjcf_path: Path = MJCF_PATH) -> np.ndarray:
    """The chain of the MJCF as the (1 + n_ops, ROW) float64 array of the module docstring.

    Raises CasadiKinematicsError for what the parser refuses, and for a chain the kernels cannot represent: other than
    N_JOINTS hinges, repeated joint or site names, j2 / j5 / the grip or ft_sensor site missing from the chain."""
    path = Path(mjcf_path)
    links = _parse_chain(path)
    names = [h.name for link in links for h in link.hinges]
    if len(names) != N_JOINTS:
        raise CasadiKinematicsError(
            f"{path}: the chain to '{TIP_BODY}' has {len(names)} hinges ({', '.join(names)}); "
            f"the compiled kinematics handles exactly {N_JOINTS}"
        )
    if len(set(names)) != len(names):
        raise CasadiKinematicsError(f"{path}: joint names on the chain are not unique: {names}")
    for needed in (SHOULDER_JOINT, WRIST_JOINT):
        if needed not in names:
            raise CasadiKinematicsError(f"{path}: joint '{needed}' is not on the chain to '{TIP_BODY}'")
    site_names = [s for link in links for s in link.sites]
    for site in _SITE_OFFSETS:
        if site_names.count(site) != 1:
            raise CasadiKinematicsError(
                f"{path}: site '{site}' appears {site_names.count(site)} times on the chain to '{TIP_BODY}' "
                "(it must appear once)"
            )

    rows: list[np.ndarray] = []
    for link in links:
        row = np.zeros(ROW)
        row[COL_OP] = OP_BODY
        row[COL_VEC:COL_VEC + 3] = link.p_parent_body
        row[COL_MAT:COL_MAT + 9] = link.R_parent_body.reshape(9)
        rows.append(row)
        for hinge in link.hinges:
            x, y, z = (float(v) for v in hinge.axis)
            K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])  # as _axis_rotation builds it
            row = np.zeros(ROW)
            row[COL_OP] = OP_HINGE
            row[COL_INDEX] = names.index(hinge.name)
            row[COL_VEC:COL_VEC + 3] = hinge.axis
            row[COL_MAT:COL_MAT + 9] = K.reshape(9)
            row[COL_POS:COL_POS + 3] = hinge.pos
            row[COL_KK:COL_KK + 9] = (K @ K).reshape(9)
            rows.append(row)
        for site, (p_body_site, R_body_site) in link.sites.items():
            if site not in _SITE_OFFSETS:
                continue  # (tool0: not part of the state)
            row = np.zeros(ROW)
            row[COL_OP] = OP_SITE
            row[COL_INDEX] = _SITE_OFFSETS[site]
            row[COL_VEC:COL_VEC + 3] = p_body_site
            row[COL_MAT:COL_MAT + 9] = R_body_site.reshape(9)
            rows.append(row)

    head = np.zeros(ROW)
    head[HEAD_N_OPS] = len(rows)
    head[HEAD_NQ] = N_JOINTS
    head[HEAD_SHOULDER] = names.index(SHOULDER_JOINT)
    head[HEAD_WRIST] = names.index(WRIST_JOINT)
    return np.ascontiguousarray(np.vstack([head, *rows]))


# --- per-call kernels: the pose as tuples, p = (x, y, z) [m], R = 9 entries row-major ---


@njit(cache=True, inline='always')
def _mat_vec(R, c: np.ndarray, r: int, k: int):
    """R v, v = c[r, k:k + 3]."""
    v0, v1, v2 = c[r, k], c[r, k + 1], c[r, k + 2]
    return (R[0] * v0 + R[1] * v1 + R[2] * v2,
            R[3] * v0 + R[4] * v1 + R[5] * v2,
            R[6] * v0 + R[7] * v1 + R[8] * v2)


@njit(cache=True, inline='always')
def _mat_mat(A, B):
    """A B, both row-major 9-tuples."""
    return (A[0] * B[0] + A[1] * B[3] + A[2] * B[6],
            A[0] * B[1] + A[1] * B[4] + A[2] * B[7],
            A[0] * B[2] + A[1] * B[5] + A[2] * B[8],
            A[3] * B[0] + A[4] * B[3] + A[5] * B[6],
            A[3] * B[1] + A[4] * B[4] + A[5] * B[7],
            A[3] * B[2] + A[4] * B[5] + A[5] * B[8],
            A[6] * B[0] + A[7] * B[3] + A[8] * B[6],
            A[6] * B[1] + A[7] * B[4] + A[8] * B[7],
            A[6] * B[2] + A[7] * B[5] + A[8] * B[8])


@njit(cache=True, inline='always')
def _row_mat(c: np.ndarray, r: int, k: int):
    """The row-major 3x3 at c[r, k:k + 9] as a tuple."""
    return (c[r, k], c[r, k + 1], c[r, k + 2], c[r, k + 3], c[r, k + 4], c[r, k + 5],
            c[r, k + 6], c[r, k + 7], c[r, k + 8])


@njit(cache=True, inline='always')
def _hinge_rotation(c: np.ndarray, r: int, angle: float):
    """Rodrigues, (I + s K) + (1 - cos) K², K and K² from the hinge row r."""
    s = np.sin(angle)
    t = 1.0 - np.cos(angle)
    K, KK = COL_MAT, COL_KK
    return ((1.0 + s * c[r, K]) + t * c[r, KK],
            (0.0 + s * c[r, K + 1]) + t * c[r, KK + 1],
            (0.0 + s * c[r, K + 2]) + t * c[r, KK + 2],
            (0.0 + s * c[r, K + 3]) + t * c[r, KK + 3],
            (1.0 + s * c[r, K + 4]) + t * c[r, KK + 4],
            (0.0 + s * c[r, K + 5]) + t * c[r, KK + 5],
            (0.0 + s * c[r, K + 6]) + t * c[r, KK + 6],
            (0.0 + s * c[r, K + 7]) + t * c[r, KK + 7],
            (1.0 + s * c[r, K + 8]) + t * c[r, KK + 8])


@njit(cache=True)
def state_into(q: np.ndarray, chain: np.ndarray, out: np.ndarray) -> None:
    """q (N_JOINTS,) [rad] -> out (N_STATE,): the kinematic state in the module docstring's layout."""
    n_ops = int(chain[0, HEAD_N_OPS])
    shoulder = int(chain[0, HEAD_SHOULDER])
    wrist = int(chain[0, HEAD_WRIST])
    p = (0.0, 0.0, 0.0)
    R = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    for r in range(1, n_ops + 1):
        op = chain[r, COL_OP]
        if op == OP_BODY:
            d = _mat_vec(R, chain, r, COL_VEC)
            p = (p[0] + d[0], p[1] + d[1], p[2] + d[2])
            R = _mat_mat(R, _row_mat(chain, r, COL_MAT))
        elif op == OP_HINGE:
            i = int(chain[r, COL_INDEX])
            d = _mat_vec(R, chain, r, COL_POS)
            a = (p[0] + d[0], p[1] + d[1], p[2] + d[2])  # anchor [m]
            w = _mat_vec(R, chain, r, COL_VEC)  # axis in the world
            R = _mat_mat(R, _hinge_rotation(chain, r, q[i]))
            d = _mat_vec(R, chain, r, COL_POS)
            p = (a[0] - d[0], a[1] - d[1], a[2] - d[2])
            for k in range(3):
                out[OUT_J + 6 * k + i] = a[k]  # scratch until the end
                out[OUT_J + 6 * (3 + k) + i] = w[k]
                if i == shoulder:
                    out[OUT_P_SHOULDER + k] = a[k]
                if i == wrist:
                    out[OUT_P_WRIST + k] = a[k]
        else:  # OP_SITE
            o = int(chain[r, COL_INDEX])
            d = _mat_vec(R, chain, r, COL_VEC)
            Rs = _mat_mat(R, _row_mat(chain, r, COL_MAT))
            for k in range(3):
                out[o + k] = p[k] + d[k]
            for k in range(9):
                out[o + 3 + k] = Rs[k]
    # linear rows: axis_i x (p_grip - anchor_i) [m/rad]
    gx, gy, gz = out[OUT_P_GRIP], out[OUT_P_GRIP + 1], out[OUT_P_GRIP + 2]
    for i in range(N_JOINTS):
        dx = gx - out[OUT_J + i]
        dy = gy - out[OUT_J + 6 + i]
        dz = gz - out[OUT_J + 12 + i]
        wx, wy, wz = out[OUT_J + 18 + i], out[OUT_J + 24 + i], out[OUT_J + 30 + i]
        out[OUT_J + i] = wy * dz - wz * dy
        out[OUT_J + 6 + i] = wz * dx - wx * dz
        out[OUT_J + 12 + i] = wx * dy - wy * dx


@njit(cache=True)
def grip_into(q: np.ndarray, chain: np.ndarray, out: np.ndarray) -> None:
    """q (N_JOINTS,) [rad] -> out (3,) = p_world_grip [m] (the same operations as state_into, up to the grip)."""
    n_ops = int(chain[0, HEAD_N_OPS])
    p = (0.0, 0.0, 0.0)
    R = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    for r in range(1, n_ops + 1):
        op = chain[r, COL_OP]
        if op == OP_BODY:
            d = _mat_vec(R, chain, r, COL_VEC)
            p = (p[0] + d[0], p[1] + d[1], p[2] + d[2])
            R = _mat_mat(R, _row_mat(chain, r, COL_MAT))
        elif op == OP_HINGE:
            d = _mat_vec(R, chain, r, COL_POS)
            a = (p[0] + d[0], p[1] + d[1], p[2] + d[2])
            R = _mat_mat(R, _hinge_rotation(chain, r, q[int(chain[r, COL_INDEX])]))
            d = _mat_vec(R, chain, r, COL_POS)
            p = (a[0] - d[0], a[1] - d[1], a[2] - d[2])
        elif int(chain[r, COL_INDEX]) == OUT_P_GRIP:
            d = _mat_vec(R, chain, r, COL_VEC)
            out[0] = p[0] + d[0]
            out[1] = p[1] + d[1]
            out[2] = p[2] + d[2]
            return


class FkKernel:
    """The compiled kinematics of one MJCF, with the interface of KinematicStateFunction.

        fk = FkKernel()                    # parses the MJCF and runs both kernels once (loads or compiles them)
        s = fk.state(q)                    # KinematicState, fresh arrays (views of one new (66,) array)
        p = fk.grip_position(q)            # (3,) [m], fresh
        state_into(q, fk.chain, out)       # or directly, also from numba code (out (N_STATE,) float64)
    """

    def __init__(self, mjcf_path: Path = MJCF_PATH) -> None:
        self.chain = chain_constants(Path(mjcf_path))
        q0 = np.zeros(N_JOINTS)
        state_into(q0, self.chain, np.empty(N_STATE))
        grip_into(q0, self.chain, np.empty(3))

    @staticmethod
    def _q(q_rad: np.ndarray) -> np.ndarray:
        q = np.ascontiguousarray(q_rad, dtype=np.float64)  # (one compiled signature: C-contiguous float64)
        if q.shape != (N_JOINTS,):
            raise KinematicsError(f"q_rad must hold {N_JOINTS} joint angles [rad], got shape {q.shape}")
        return q

    def state(self, q_rad: np.ndarray) -> KinematicState:
        s = np.empty(N_STATE)
        state_into(self._q(q_rad), self.chain, s)
        return KinematicState(s[0:3], s[3:12].reshape(3, 3), s[12:48].reshape(6, 6), s[48:51],
                              s[51:60].reshape(3, 3), s[60:63], s[63:66])

    def grip_position(self, q_rad: np.ndarray) -> np.ndarray:
        out = np.empty(3)
        grip_into(self._q(q_rad), self.chain, out)
        return out
