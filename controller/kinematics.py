"""Forward kinematics and Jacobians of the IRB140 handle, from the same MJCF the simulator loads.

Pinocchio reads `models/irb140/irb140.xml` (the one source of truth for the robot). Two things the
MJCF parser does not give us are read from the XML directly, without MuJoCo:
- the joint speed limits (`<custom><numeric name="qd_max_rad_s">`), since MJCF has no such attribute;
- the placement of sites on bodies welded to welded bodies (the handle after the sensor after the
  flange): pin 4.1.0 misplaces them (the `grip` site was 19 cm off), so every site frame is re-placed
  from the XML's body chain at load. `tests/test_model.py` checks every site against MuJoCo.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pinocchio as pin

import models
from controller.errors import ControllerError
from controller.robot_limits import JointLimits

MJCF_PATH = models.mjcf_path()
SITES = ("tool0", "ft_sensor", "grip")
ENGINES = ("casadi", "pinocchio")  # how `compute` and `grip_position` are evaluated (Kinematics docstring)


class KinematicsError(ControllerError):
    """The robot model cannot be loaded or queried."""


class KinematicState(NamedTuple):
    """Everything the controller needs from kinematics at one joint configuration (world frame, SI)."""

    p_world_grip: np.ndarray  # (3,) m
    R_world_grip: np.ndarray  # (3, 3)
    J_grip: np.ndarray  # (6, 6) rows [linear; angular], LOCAL_WORLD_ALIGNED at the grip point
    p_world_sensor: np.ndarray  # (3,) m
    R_world_sensor: np.ndarray  # (3, 3)
    p_world_shoulder: np.ndarray  # (3,) m, a point on the J2 axis (centre of the reach sphere)
    p_world_wrist: np.ndarray  # (3,) m, the wrist centre (J5 origin, where the J4, J5, J6 axes meet)


def _quat_wxyz_to_matrix(wxyz: np.ndarray) -> np.ndarray:
    w, x, y, z = wxyz / np.linalg.norm(wxyz)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _local_placement(elem: ET.Element) -> pin.SE3:
    """Placement of an MJCF body/site relative to its parent (this model uses pos and quat only)."""
    for attr in ("euler", "axisangle", "xyaxes", "zaxis"):
        if attr in elem.attrib:
            raise KinematicsError(f"{elem.get('name')}: orientation attribute '{attr}' is not supported; use quat")
    pos = np.array([float(v) for v in elem.get("pos", "0 0 0").split()])
    quat = np.array([float(v) for v in elem.get("quat", "1 0 0 0").split()])
    return pin.SE3(_quat_wxyz_to_matrix(quat), pos)


def _site_placements_from_xml(root: ET.Element) -> dict[str, tuple[str, pin.SE3]]:
    """For each site: (name of the nearest ancestor body that has a joint, placement in that body)."""
    out: dict[str, tuple[str, pin.SE3]] = {}

    def walk(body: ET.Element, jointed_ancestor: str | None, M_anc_body: pin.SE3) -> None:
        if body.find("joint") is not None:
            jointed_ancestor, M_anc_body = body.get("name"), pin.SE3.Identity()
        for site in body.findall("site"):
            if jointed_ancestor is not None:
                out[site.get("name")] = (jointed_ancestor, M_anc_body * _local_placement(site))
        for child in body.findall("body"):
            walk(child, jointed_ancestor, M_anc_body * _local_placement(child))

    for top in root.find("worldbody").findall("body"):
        walk(top, None, _local_placement(top))
    return out


class Kinematics:
    """Pinocchio model of the IRB140 with FT sensor and handle, loaded from the MJCF.

    `engine` evaluates the two per-period queries, `compute` and `grip_position`: "casadi" (the default) through
    one CasADi Function of the same MJCF chain (controller/casadi_kinematics.py), "pinocchio" with Pinocchio, the
    reference. They agree to ~1e-16 (tests/test_kinematics_engines.py); every other method uses Pinocchio."""

    def __init__(self, mjcf_path: str | Path = MJCF_PATH, engine: str = "casadi") -> None:
        if engine not in ENGINES:
            raise KinematicsError(f"engine={engine!r} is not one of {', '.join(ENGINES)}")
        mjcf_path = Path(mjcf_path)
        if not mjcf_path.is_file():
            raise KinematicsError(f"robot model not found: {mjcf_path}")
        root = ET.parse(mjcf_path).getroot()
        self.mjcf_path = mjcf_path
        self.model = pin.buildModelFromMJCF(str(mjcf_path))
        if self.model.nq != 6:
            raise KinematicsError(f"expected a 6-joint arm in {mjcf_path}, got nq={self.model.nq}")

        self.q_min_rad = np.array(self.model.lowerPositionLimit, dtype=float)
        self.q_max_rad = np.array(self.model.upperPositionLimit, dtype=float)
        numeric = {n.get("name"): n.get("data") for n in root.iter("numeric")}
        if "qd_max_rad_s" not in numeric:
            raise KinematicsError(f"{mjcf_path} lacks <numeric name='qd_max_rad_s'> (joint speed limits)")
        self.qd_max_rad_s = np.array([float(v) for v in numeric["qd_max_rad_s"].split()])
        if self.qd_max_rad_s.shape != (6,) or np.any(self.qd_max_rad_s <= 0):
            raise KinematicsError(f"qd_max_rad_s must hold 6 positive speeds, got {numeric['qd_max_rad_s']!r}")
        self.limits = JointLimits(self.q_min_rad, self.q_max_rad, self.qd_max_rad_s)  # the three above, as one record
        home = next((k for k in root.iter("key") if k.get("name") == "home"), None)
        if home is None:
            raise KinematicsError(f"{mjcf_path} has no 'home' keyframe")
        self.home_q_rad = np.array([float(v) for v in home.get("qpos").split()])

        # Re-place every site frame from the XML body chain (works around pin's welded-chain bug).
        for site, (body, M_body_site) in _site_placements_from_xml(root).items():
            fid = self.model.getFrameId(site)
            body_fid = self.model.getFrameId(body, pin.FrameType.BODY)
            if fid >= self.model.nframes or body_fid >= self.model.nframes:
                raise KinematicsError(f"site '{site}' or body '{body}' missing from the Pinocchio model")
            frame = self.model.frames[fid]
            frame.parentJoint = self.model.frames[body_fid].parentJoint
            frame.placement = self.model.frames[body_fid].placement * M_body_site
            self.model.frames[fid] = frame
        self.data = self.model.createData()

        self._fid = {s: self.model.getFrameId(s) for s in SITES}
        self._fid_grip, self._fid_sensor = self._fid["grip"], self._fid["ft_sensor"]
        self._jid_j2 = self.model.getJointId("j2")
        self._jid_j5 = self.model.getJointId("j5")
        # The mass hanging after the FT sensor: the sensor's own body and everything after it (README step 7).
        ft = next(b for b in root.iter("body") if b.get("name") == "ft300")
        self.handle_mass_kg = float(sum(float(b.find("inertial").get("mass")) for b in ft.iter("body")))
        self.engine = engine
        self._fast = None
        if engine == "casadi":
            from controller.casadi_kinematics import KinematicStateFunction  # (it imports this module)

            self._fast = KinematicStateFunction(mjcf_path)

    def grip_position(self, q_rad: np.ndarray) -> np.ndarray:
        """(3,) grip position [m] at q_rad: forward kinematics of that one frame (no Jacobian; q unchecked)."""
        if self._fast is not None:
            return self._fast.grip_position(q_rad)
        pin.forwardKinematics(self.model, self.data, q_rad)
        return pin.updateFramePlacement(self.model, self.data, self._fid_grip).homogeneous[:3, 3]

    def frame_pose(self, q_rad: np.ndarray, frame: str) -> tuple[np.ndarray, np.ndarray]:
        """(p_world_frame (3,), R_world_frame (3, 3)) of a site: 'tool0', 'ft_sensor' or 'grip'."""
        fid = self._frame_id(frame)
        pin.framesForwardKinematics(self.model, self.data, self._check_q(q_rad))
        M = self.data.oMf[fid]
        return M.translation.copy(), M.rotation.copy()

    def jacobian(self, q_rad: np.ndarray, frame: str) -> np.ndarray:
        """(6, 6) Jacobian of a site, rows [linear; angular], world-aligned axes at the site's origin."""
        fid = self._frame_id(frame)
        q = self._check_q(q_rad)
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        return pin.getFrameJacobian(self.model, self.data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED).copy()

    def compute(self, q_rad: np.ndarray) -> KinematicState:
        """All the controller's per-period kinematics in one pass. (Each placement is read as one homogeneous
        matrix, p and R are views of that fresh copy: half the cost of copying translation and rotation apart.)"""
        if self._fast is not None:
            return self._fast.state(q_rad)
        model, data = self.model, self.data
        pin.computeJointJacobians(model, data, np.asarray(q_rad, dtype=float))  # also runs forward kinematics
        pin.updateFramePlacements(model, data)
        oMf, oMi = data.oMf, data.oMi
        grip = oMf[self._fid_grip].homogeneous
        sensor = oMf[self._fid_sensor].homogeneous
        J = pin.getFrameJacobian(model, data, self._fid_grip, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        return KinematicState(
            grip[:3, 3],
            grip[:3, :3],
            J,
            sensor[:3, 3],
            sensor[:3, :3],
            oMi[self._jid_j2].homogeneous[:3, 3],
            oMi[self._jid_j5].homogeneous[:3, 3],
        )

    def mass_matrix(self, q_rad: np.ndarray) -> np.ndarray:
        """(6, 6) joint-space mass matrix including armature [kg·m²]."""
        M = pin.crba(self.model, self.data, self._check_q(q_rad))
        return np.triu(M) + np.triu(M, 1).T

    def inverse_kinematics(
        self,
        p_world_grip: np.ndarray,
        R_world_grip: np.ndarray,
        q_init_rad: np.ndarray | None = None,
        tol_m: float = 1e-9,
        max_iter: int = 200,
    ) -> np.ndarray:
        """Joint angles placing the grip at a pose (damped Gauss-Newton); raises if unreachable."""
        target = pin.SE3(np.asarray(R_world_grip, float), np.asarray(p_world_grip, float))
        q = np.array(self.home_q_rad if q_init_rad is None else q_init_rad, dtype=float)
        err = np.inf
        for _ in range(max_iter):
            pin.framesForwardKinematics(self.model, self.data, q)
            M = self.data.oMf[self._fid["grip"]]
            e_p = target.translation - M.translation
            e_w = M.rotation @ pin.log3(M.rotation.T @ target.rotation)
            e = np.concatenate([e_p, e_w])
            err = float(np.linalg.norm(e_p)) + float(np.linalg.norm(e_w))
            if err < tol_m:
                break
            J = self.jacobian(q, "grip")
            q = q + J.T @ np.linalg.solve(J @ J.T + 1e-8 * np.eye(6), e)
            q = np.clip(q, self.q_min_rad, self.q_max_rad)
        if err > 1e-6:
            raise KinematicsError(
                f"grip pose p={np.round(p_world_grip, 4).tolist()} is unreachable (residual {err:.2e})"
            )
        return q

    def _frame_id(self, frame: str) -> int:
        if frame not in self._fid:
            raise KinematicsError(f"frame '{frame}' does not exist; available: {', '.join(SITES)}")
        return self._fid[frame]

    @staticmethod
    def _check_q(q_rad: np.ndarray) -> np.ndarray:
        q = np.asarray(q_rad, dtype=float)
        if q.shape != (6,) or not np.all(np.isfinite(q)):
            raise KinematicsError(f"q_rad must be 6 finite joint angles [rad], got {q_rad!r}")
        return q
