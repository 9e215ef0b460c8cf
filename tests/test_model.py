"""The IRB140 model: MJCF against the DH table, Pinocchio against MuJoCo, servo, sensor and scene physics."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import models
from controller.kinematics import MJCF_PATH, Kinematics, KinematicsError

SCENE_PATH = models.scene_path()

# MODEL.md / thesis table 4.1: (a [m], d [m], alpha [rad], theta offset [rad]); theta_i = q_i + offset.
DH = [
    (0.070, 0.352, -np.pi / 2, 0.0),
    (0.360, 0.0, 0.0, -np.pi / 2),
    (0.0, 0.0, np.pi / 2, np.pi),
    (0.0, 0.380, -np.pi / 2, 0.0),
    (0.0, 0.0, np.pi / 2, 0.0),
    (0.0, 0.065, np.pi / 2, -np.pi / 2),
]


def dh_frames(q: np.ndarray) -> list[np.ndarray]:
    """Homogeneous transforms of DH frames 0..6 (standard DH: Rz(theta) Tz(d) Tx(a) Rx(alpha))."""
    T = np.eye(4)
    frames = [T.copy()]
    for (a, d, alpha, offset), qi in zip(DH, q):
        th = qi + offset
        ct, st, ca, sa = np.cos(th), np.sin(th), np.cos(alpha), np.sin(alpha)
        T = T @ np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st], [0, sa, ca, d], [0, 0, 0, 1]])
        frames.append(T.copy())
    return frames


@pytest.fixture(scope="module")
def kin() -> Kinematics:
    return Kinematics()


@pytest.fixture(scope="module")
def mj() -> tuple[mujoco.MjModel, mujoco.MjData]:
    m = mujoco.MjModel.from_xml_path(str(MJCF_PATH))
    return m, mujoco.MjData(m)


def random_qs(kin: Kinematics, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(kin.q_min_rad, kin.q_max_rad, size=(n, 6))


def mj_site(m, d, q, name):
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    return d.site(name).xpos.copy(), d.site(name).xmat.reshape(3, 3).copy()


def test_tool0_matches_dh_table_at_random_configurations(kin, mj):
    m, d = mj
    # tool0 = DH frame 6 rotated by a constant R_6_tool0 (MODEL.md: at q = 0 tool0 z is world +x, x is down).
    R_world_tool0_at_zero = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # columns x, y, z
    T0 = dh_frames(np.zeros(6))[6]
    R_6_tool0 = T0[:3, :3].T @ R_world_tool0_at_zero
    np.testing.assert_allclose(T0[:3, 3], [0.515, 0.0, 0.712], atol=1e-12)
    for q in random_qs(kin, 150, seed=1):
        T6 = dh_frames(q)[6]
        p, R = mj_site(m, d, q, "tool0")
        assert np.linalg.norm(p - T6[:3, 3]) <= 1e-9
        np.testing.assert_allclose(R, T6[:3, :3] @ R_6_tool0, atol=1e-9)


def test_dh_landmarks_at_zero(mj):
    m, d = mj
    F = dh_frames(np.zeros(6))
    np.testing.assert_allclose(F[1][:3, 3], [0.07, 0, 0.352], atol=1e-12)  # J2
    np.testing.assert_allclose(F[2][:3, 3], [0.07, 0, 0.712], atol=1e-12)  # J3, 0.36 m above J2
    np.testing.assert_allclose(F[4][:3, 3], [0.45, 0, 0.712], atol=1e-12)  # wrist centre
    p, R = mj_site(m, d, np.zeros(6), "tool0")
    np.testing.assert_allclose(p, [0.515, 0, 0.712], atol=1e-12)
    np.testing.assert_allclose(R[:, 2], [1, 0, 0], atol=1e-12)  # flange normal along world +x
    np.testing.assert_allclose(R[:, 0], [0, 0, -1], atol=1e-12)  # x down


def test_pinocchio_agrees_with_mujoco_on_poses_jacobians_and_mass_matrix(kin, mj):
    m, d = mj
    for q in random_qs(kin, 40, seed=2):
        d.qpos[:] = q
        mujoco.mj_forward(m, d)
        for site in ("tool0", "ft_sensor", "grip"):
            p, R = kin.frame_pose(q, site)
            np.testing.assert_allclose(p, d.site(site).xpos, atol=1e-12)
            np.testing.assert_allclose(R, d.site(site).xmat.reshape(3, 3), atol=1e-12)
            jp, jr = np.zeros((3, 6)), np.zeros((3, 6))
            mujoco.mj_jacSite(m, d, jp, jr, m.site(site).id)
            np.testing.assert_allclose(kin.jacobian(q, site), np.vstack([jp, jr]), atol=1e-12)
        M = np.zeros((6, 6))
        mujoco.mj_fullM(m, d, M)
        np.testing.assert_allclose(kin.mass_matrix(q), M, atol=1e-10)


def test_jacobians_match_finite_differences(kin):
    eps = 1e-6
    for q in random_qs(kin, 20, seed=3):
        for site in ("tool0", "grip"):
            J = kin.jacobian(q, site)
            p0, R0 = kin.frame_pose(q, site)
            for i in range(6):
                dq = np.zeros(6)
                dq[i] = eps
                p1, R1 = kin.frame_pose(q + dq, site)
                pm, Rm = kin.frame_pose(q - dq, site)
                np.testing.assert_allclose((p1 - pm) / (2 * eps), J[:3, i], atol=1e-7)
                W = (R1 - Rm) / (2 * eps) @ R0.T  # skew(omega)
                np.testing.assert_allclose([W[2, 1], W[0, 2], W[1, 0]], J[3:, i], atol=1e-7)


def test_compute_bundles_the_same_quantities(kin):
    q = random_qs(kin, 1, seed=4)[0]
    st = kin.compute(q)  # the default engine (CasADi) against Pinocchio's frame_pose and jacobian: ~1e-16 apart
    p, R = kin.frame_pose(q, "grip")
    np.testing.assert_allclose(st.p_world_grip, p, atol=1e-12)
    np.testing.assert_allclose(st.R_world_grip, R, atol=1e-12)
    np.testing.assert_allclose(st.J_grip, kin.jacobian(q, "grip"), atol=1e-12)
    np.testing.assert_allclose(st.p_world_sensor, kin.frame_pose(q, "ft_sensor")[0], atol=1e-12)
    F = dh_frames(q)
    # the J2 axis point lies on the DH axis z1 through frame 1's origin
    r = st.p_world_shoulder - F[1][:3, 3]
    np.testing.assert_allclose(np.cross(r, F[1][:3, 2]), 0, atol=1e-12)


def test_kinematics_limits_and_home_from_the_mjcf(kin):
    deg = np.rad2deg
    np.testing.assert_allclose(deg(kin.q_min_rad), [-180, -90, -230, -200, -115, -400], atol=1e-3)
    np.testing.assert_allclose(deg(kin.q_max_rad), [180, 110, 50, 200, 115, 400], atol=1e-3)
    np.testing.assert_allclose(deg(kin.qd_max_rad_s), [200, 200, 260, 360, 360, 450], atol=1e-2)
    p, R = kin.frame_pose(kin.home_q_rad, "grip")
    np.testing.assert_allclose(p, [0.50, 0.0, 0.45], atol=1e-5)  # in front, comfortable height
    np.testing.assert_allclose(R[:, 2], [0, 0, -1], atol=1e-5)  # handle points down
    assert kin.handle_mass_kg == pytest.approx(0.300 + 0.400)


def test_kinematics_rejects_bad_input(kin, tmp_path):
    with pytest.raises(KinematicsError, match="available: tool0, ft_sensor, grip"):
        kin.frame_pose(kin.home_q_rad, "flange")
    with pytest.raises(KinematicsError, match="6 finite joint angles"):
        kin.frame_pose(np.array([0.0, np.nan, 0, 0, 0, 0]), "grip")
    with pytest.raises(KinematicsError, match="not found"):
        Kinematics(tmp_path / "missing.xml")
    with pytest.raises(KinematicsError, match="unreachable"):
        kin.inverse_kinematics([2.0, 0.0, 0.45], np.diag([-1.0, 1.0, -1.0]))


def test_inverse_kinematics_reaches_the_experiment_poses(kin):
    R_down = np.diag([-1.0, 1.0, -1.0])
    for target in ([0.10, -0.50, 0.45], [0.10, 0.50, 0.45], [0.55, 0.2, 0.35]):
        q = kin.inverse_kinematics(target, R_down)
        p, R = kin.frame_pose(q, "grip")
        np.testing.assert_allclose(p, target, atol=1e-8)
        np.testing.assert_allclose(R, R_down, atol=1e-8)
        assert np.all(q >= kin.q_min_rad) and np.all(q <= kin.q_max_rad)


def test_joint_sign_convention_is_abbs(kin):
    """DH with all signs +1 and ABB's ranges (J2 -90..110, J3 -230..50), not the thesis's mirrored ones.

    ABB: +J2 tilts the upper arm forward, +J3 tilts the forearm down. Across J3's range the forearm must never
    fold into the upper arm; with the thesis's range (J3 up to +230 deg) it would pass through it.
    """
    q = np.zeros(6)
    q[1] = 0.3
    assert dh_frames(q)[2][0, 3] > dh_frames(np.zeros(6))[2][0, 3]  # elbow moves forward (+x)
    q = np.zeros(6)
    q[2] = 0.3
    assert dh_frames(q)[4][2, 3] < 0.712  # wrist centre moves down

    def fold_angle_deg(q3: float) -> float:
        F = dh_frames(np.array([0.0, 0.0, q3, 0, 0, 0]))
        to_shoulder = F[1][:3, 3] - F[2][:3, 3]
        forearm = F[4][:3, 3] - F[2][:3, 3]
        c = to_shoulder @ forearm / np.linalg.norm(to_shoulder) / np.linalg.norm(forearm)
        return float(np.rad2deg(np.arccos(np.clip(c, -1, 1))))

    q3s = np.linspace(kin.q_min_rad[2], kin.q_max_rad[2], 200)
    assert min(fold_angle_deg(x) for x in q3s) >= 35.0
    assert fold_angle_deg(np.deg2rad(90.0)) < 1.0  # inside the thesis's -50..230: arm folded through itself
    # the elbow stays above the robot's base plate at both J2 limits
    for q2 in (kin.q_min_rad[1], kin.q_max_rad[1]):
        assert dh_frames(np.array([0, q2, 0, 0, 0, 0]))[2][2, 3] > 0.15


def _has_warning(d: mujoco.MjData) -> bool:
    return any(w.number > 0 for w in d.warning)


@pytest.mark.parametrize("path", [MJCF_PATH, SCENE_PATH], ids=["irb140", "scene"])
def test_every_scene_steps_5_s_with_random_targets_without_warnings(path):
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    rng = np.random.default_rng(5)
    q_home = m.key("home").qpos.copy()
    for k in range(int(5.0 / m.opt.timestep)):
        if k % 4 == 0:
            d.ctrl[:6] = q_home + rng.normal(0, 0.05, 6)
            d.ctrl[6:] = rng.normal(0, 0.1, 6)
        mujoco.mj_step(m, d)
    assert not _has_warning(d), [(i, w.number) for i, w in enumerate(d.warning) if w.number]
    assert np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))


def test_home_pose_holds_under_gravity(mj):
    m, d = mj
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    mujoco.mj_forward(m, d)
    p0 = d.site("grip").xpos.copy()
    for _ in range(int(3.0 / m.opt.timestep)):
        mujoco.mj_step(m, d)
    assert np.linalg.norm(d.site("grip").xpos - p0) < 1e-3


def test_ft_sensor_reads_the_weight_after_it_and_a_known_grip_force(mj, kin):
    m, d = mj
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    for _ in range(500):
        mujoco.mj_step(m, d)
    R = d.site("ft_sensor").xmat.reshape(3, 3)
    # MuJoCo reports what the parent exerts on the sensor body: it holds the payload up (+z world).
    weight_N = kin.handle_mass_kg * 9.81
    f_world = R @ d.sensordata[:3]
    assert f_world[2] == pytest.approx(weight_N, rel=0.01)
    assert np.linalg.norm(f_world[:2]) < 0.01 * weight_N

    b = m.body("handle").id
    f_hand = np.array([12.0, -7.0, 4.0])
    for _ in range(1500):
        d.xfrc_applied[b, :3] = f_hand
        d.xfrc_applied[b, 3:] = np.cross(d.site("grip").xpos - d.xipos[b], f_hand)
        mujoco.mj_step(m, d)
    R = d.site("ft_sensor").xmat.reshape(3, 3)
    f_world = R @ d.sensordata[:3]
    np.testing.assert_allclose(-f_world, f_hand + kin.handle_mass_kg * np.array([0, 0, -9.81]), rtol=0, atol=0.05)
    # and the torque about the sensor is the grip force's moment plus the payload's
    t_world = R @ d.sensordata[3:]
    r_grip = d.site("grip").xpos - d.site("ft_sensor").xpos
    assert np.linalg.norm(-t_world - np.cross(r_grip, f_hand)) < 0.05 + 0.7 * 9.81 * 0.1


def test_servo_cannot_drive_a_joint_beyond_its_range(mj):
    m, d = mj
    for j in range(6):
        mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
        lo, hi = m.jnt_range[j]
        for target in (hi + 1.0, lo - 1.0):
            d.ctrl[j] = target  # beyond the range: clamped to it by ctrlrange
            for _ in range(3000):
                mujoco.mj_step(m, d)
            assert lo - 0.01 <= d.qpos[j] <= hi + 0.01, (j, target, d.qpos[j])
    assert not _has_warning(d)
