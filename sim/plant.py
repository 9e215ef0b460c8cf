"""The simulated plant: the IRB140 in MuJoCo with its axis servos, a reference delay and the hand's force.

One `advance()` covers one control period: the joint references that reach the servo are those the
controller sent `delay_periods` periods earlier (ABB EGM shows tens of ms of dead time), and the hand
force is held constant over the period and applied at the grip point.
"""

from __future__ import annotations

import math
import operator
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import mujoco
import numpy as np

import models
from sim.errors import SimConfigError, check

_DIVERGENCE_WARNINGS = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL)
_DIVERGENCE_WARNING_INDICES = tuple(int(w) for w in _DIVERGENCE_WARNINGS)
# Picks those counters out of the list of all of them in one call (`is_finite` runs every period).
_divergence_counts = operator.itemgetter(*_DIVERGENCE_WARNING_INDICES)
SCENE_PATH = models.scene_path()


@dataclass(frozen=True)
class PlantConfig:
    period_s: float = 0.004  # controller period, 250 Hz as the IRC5 open interface
    physics_dt_s: float = 0.001  # MuJoCo step (implicitfast)
    delay_periods: int = 3  # reference -> servo dead time, 12 ms by default

    def __post_init__(self) -> None:
        check.in_range("plant.physics_dt_s", self.physics_dt_s, 0, 0.002, "s", lo_open=True)
        check.positive("plant.period_s", self.period_s, "s")
        n = self.period_s / self.physics_dt_s
        if abs(n - round(n)) > 1e-9:
            raise SimConfigError(
                f"plant.period_s={self.period_s} must be a whole multiple of physics_dt_s={self.physics_dt_s}"
            )
        check.integer_in("plant.delay_periods", self.delay_periods, 0, 50)

    @property
    def substeps(self) -> int:
        return int(round(self.period_s / self.physics_dt_s))


class PlantState(NamedTuple):
    t_s: float
    q_rad: np.ndarray  # (6,)
    qd_rad_s: np.ndarray  # (6,)
    p_world_grip: np.ndarray  # (3,)
    v_world_grip: np.ndarray  # (3,) linear velocity of the grip point


def _quiet_warning(message: str) -> None:
    """MuJoCo's default handler appends to MUJOCO_LOG.TXT in the working directory; the plant reads the
    warning counters instead (see `is_finite`), so the text is dropped."""


class Plant:
    """MuJoCo IRB140 scene with delayed joint references and a hand force at `grip`."""

    def __init__(self, cfg: PlantConfig = PlantConfig(), scene_path: Path = SCENE_PATH,
                 model: mujoco.MjModel | None = None) -> None:
        """The scene at scene_path, or `model` (another plant's, shared: see `sibling`)."""
        self.cfg = cfg
        mujoco.set_mju_user_warning(_quiet_warning)
        self.model = mujoco.MjModel.from_xml_path(str(scene_path)) if model is None else model
        self.model.opt.timestep = cfg.physics_dt_s
        self.data = mujoco.MjData(self.model)
        self._grip = self.model.site("grip").id
        self._handle = self.model.body("handle").id
        self._goal_mocap = self.model.body("goal_marker").mocapid[0]
        self._start_mocap = self.model.body("start_marker").mocapid[0]
        self.q_min_rad = self.model.jnt_range[:6, 0].copy()
        self.q_max_rad = self.model.jnt_range[:6, 1].copy()
        self._q_min_list, self._q_max_list = self.q_min_rad.tolist(), self.q_max_rad.tolist()
        self._substeps = cfg.substeps
        self._jac_p = np.zeros((3, self.model.nv))
        self._pending: deque[tuple[np.ndarray, np.ndarray]] = deque()
        # Views into self.data, made once: MjData's array properties build a new numpy view on every access
        # (~0.1-0.3 µs each, several per period). MjData never reallocates, so the views stay live.
        d = self.data
        self._qpos, self._qvel = d.qpos, d.qvel
        self._q6, self._qd6 = d.qpos[:6], d.qvel[:6]
        self._ctrl_q, self._ctrl_qd = d.ctrl[:6], d.ctrl[6:12]
        self._p_grip = d.site_xpos[self._grip]
        self._p_handle_com = d.xipos[self._handle]
        self._xfrc_handle = d.xfrc_applied[self._handle]
        self._warning_counts = d.warning.number  # (mjNWARNING,) live view of the counters

    def sibling(self, cfg: PlantConfig) -> Plant:
        """Another plant on this one's MjModel (not parsed again) with its own MjData: trials run side by side
        (sim/lockstep.py). `cfg` may differ in its servo delay only: the model's timestep is shared."""
        if cfg.physics_dt_s != self.cfg.physics_dt_s:
            raise SimConfigError(f"a sibling plant shares the model's timestep {self.cfg.physics_dt_s} s; "
                                 f"plant.physics_dt_s={cfg.physics_dt_s} differs")
        return Plant(cfg, model=self.model)

    def reset(self, q_rad: np.ndarray, goal_xy: np.ndarray | None = None, start_xy: np.ndarray | None = None) -> PlantState:
        """Place the robot at rest at `q_rad` with the servo holding it; clear the delay line."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:6] = q_rad
        self.data.ctrl[:6] = q_rad
        self.data.ctrl[6:12] = 0.0
        if goal_xy is not None:
            self.data.mocap_pos[self._goal_mocap, :2] = goal_xy
        if start_xy is not None:
            self.data.mocap_pos[self._start_mocap, :2] = start_xy
        q = np.asarray(q_rad, dtype=float).copy()
        self._pending = deque([(q, np.zeros(6))] * self.cfg.delay_periods)
        mujoco.mj_forward(self.model, self.data)
        return self.state()

    def state(self) -> PlantState:
        """The state after the last step. mj_step leaves positions computed before its final integration,
        so the kinematics are refreshed first (the grip would otherwise be one substep old)."""
        m, d, jac_p = self.model, self.data, self._jac_p
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_jacSite(m, d, jac_p, None, self._grip)
        # jac_p.dot rather than `@`: the same BLAS matrix-vector product (cblas_dgemv, row-major, so the same
        # bits), without matmul's generalised-ufunc dispatch, ~0.3 µs less per period.
        return PlantState(d.time, self._q6.copy(), self._qd6.copy(), self._p_grip.copy(), jac_p.dot(self._qvel))

    def advance(self, q_ref_rad: np.ndarray, qd_ref_rad_s: np.ndarray, f_hand_world_N: np.ndarray) -> PlantState:
        """Queue this period's references, apply the oldest to the servo, step one control period."""
        pending = self._pending
        pending.append((q_ref_rad, qd_ref_rad_s))
        q_servo, qd_servo = pending.popleft()
        self._ctrl_q[:] = q_servo
        self._ctrl_qd[:] = qd_servo
        # The hand pushes at the grip point: a force at the handle's COM plus its moment about the COM.
        # (xfrc_applied, unlike qfrc_applied/mj_applyFT, is seen by the force sensor.) Plain floats: the same
        # subtractions and products as on numpy scalars, ~1.6 µs less per period.
        gx, gy, gz = self._p_grip.tolist()
        cx, cy, cz = self._p_handle_com.tolist()
        rx, ry, rz = gx - cx, gy - cy, gz - cz
        fx, fy, fz = f_hand_world_N.tolist() if isinstance(f_hand_world_N, np.ndarray) else f_hand_world_N
        self._xfrc_handle[:] = (fx, fy, fz, ry * fz - rz * fy, rz * fx - rx * fz, rx * fy - ry * fx)
        mujoco.mj_step(self.model, self.data, self._substeps)
        return self.state()

    def joint_limit_violation_rad(self) -> float:
        """How far (rad) the worst joint is beyond its range (0 when all are inside; a non-finite joint counts 0
        here: `is_finite` is the check for it). Plain floats: at six joints numpy's per-call overhead is most of
        the cost (the same subtractions, so the same value; `>` as `max` compares, so NaN never wins)."""
        worst = 0.0
        for q, lo, hi in zip(self._q6.tolist(), self._q_min_list, self._q_max_list):
            below, above = lo - q, q - hi
            if below > worst:
                worst = below
            if above > worst:
                worst = above
        return worst

    def is_finite(self) -> bool:
        """False once the state went non-finite or huge. MuJoCo resets the state itself when that happens
        (and raises a BADQACC/BADQPOS/BADQVEL warning), so the warning counters are what tells."""
        if any(_divergence_counts(self._warning_counts.tolist())):
            return False
        return all(map(math.isfinite, self._qpos.tolist())) and all(map(math.isfinite, self._qvel.tolist()))
