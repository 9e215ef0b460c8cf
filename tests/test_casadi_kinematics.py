"""CasADi forward kinematics against Pinocchio (controller.kinematics), finite differences and MuJoCo."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.casadi_kinematics import CasadiKinematics, CasadiKinematicsError
from controller.kinematics import MJCF_PATH, Kinematics, KinematicsError

TOL = 1e-12
N_RANDOM = 200


@pytest.fixture(scope="module")
def kin() -> Kinematics:
    return Kinematics()


@pytest.fixture(scope="module")
def ck() -> CasadiKinematics:
    return CasadiKinematics()


def _configs(kin: Kinematics) -> np.ndarray:
    """Home pose plus N_RANDOM uniform configurations within the joint limits (fixed seed)."""
    rng = np.random.default_rng(20240611)
    return np.vstack([kin.home_q_rad, rng.uniform(kin.q_min_rad, kin.q_max_rad, size=(N_RANDOM, 6))])


def _v(x: ca.DM) -> np.ndarray:
    return np.array(x, dtype=float).reshape(-1)


def _assert_matches_pinocchio(ck: CasadiKinematics, kin: Kinematics, q: np.ndarray) -> None:
    ref = kin.compute(q)
    p, R, p_sh, p_wr = ck.fk(q)
    np.testing.assert_allclose(_v(p), ref.p_world_grip, rtol=0, atol=TOL)
    np.testing.assert_allclose(np.array(R), ref.R_world_grip, rtol=0, atol=TOL)
    np.testing.assert_allclose(_v(p_sh), ref.p_world_shoulder, rtol=0, atol=TOL)
    np.testing.assert_allclose(_v(p_wr), ref.p_world_wrist, rtol=0, atol=TOL)
    np.testing.assert_allclose(np.array(ck.jacobian_grip(q)), ref.J_grip, rtol=0, atol=TOL)


# --- against Pinocchio ----------------------------------------------------------------------------


def test_chain_is_the_six_arm_joints(ck):
    assert ck.joint_names == ("j1", "j2", "j3", "j4", "j5", "j6")
    assert ck.nq == 6
    assert ck.jacobian_grip.size_out(0) == (6, 6)
    assert set(ck.functions()) == {"fk_grip", "points", "jacobian_grip", "fk_all",
                                   "pose_tool0", "pose_ft_sensor", "pose_grip"}


def test_matches_pinocchio_at_home_and_random_configurations(ck, kin):
    for q in _configs(kin):
        _assert_matches_pinocchio(ck, kin, q)


def test_sites_match_pinocchio_frame_pose(ck, kin):
    for q in _configs(kin):
        for site in ("grip", "ft_sensor", "tool0"):
            p_ref, R_ref = kin.frame_pose(q, site)
            p, R = ck.site_pose[site](q)
            np.testing.assert_allclose(_v(p), p_ref, rtol=0, atol=TOL, err_msg=site)
            np.testing.assert_allclose(np.array(R), R_ref, rtol=0, atol=TOL, err_msg=site)


def test_other_functions_agree_with_fk(ck, kin):
    q = _configs(kin)[7]
    p, R, p_sh, p_wr = (np.array(x) for x in ck.fk(q))
    p2, R2 = ck.fk_grip(q)
    pg, ps, pw = ck.points(q)
    for a, b in ((p, p2), (R, R2), (p, pg), (p_sh, ps), (p_wr, pw)):
        np.testing.assert_array_equal(a, np.array(b))


def test_home_pose_is_the_documented_one(ck, kin):
    """The keyframe comment in irb140.xml: grip at (0.50, 0, 0.45) m, handle pointing down."""
    p, R = ck.fk_grip(kin.home_q_rad)
    np.testing.assert_allclose(_v(p), [0.50, 0.0, 0.45], atol=1e-5)
    np.testing.assert_allclose(np.array(R)[:, 2], [0.0, 0.0, -1.0], atol=1e-5)


@settings(max_examples=40, deadline=None, database=None)
@given(u=st.lists(st.floats(0.0, 1.0, allow_nan=False), min_size=6, max_size=6))
def test_property_matches_pinocchio(ck, kin, u):
    q = kin.q_min_rad + np.array(u) * (kin.q_max_rad - kin.q_min_rad)
    _assert_matches_pinocchio(ck, kin, q)
    R = np.array(ck.fk_grip(q)[1])
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-14)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-14)


# --- against finite differences -------------------------------------------------------------------


def test_jacobian_equals_central_differences_of_fk(ck, kin):
    h = 1e-6
    for q in _configs(kin)[:60]:
        J = np.array(ck.jacobian_grip(q))
        J_fd = np.zeros((6, 6))
        for i in range(6):
            dq = np.zeros(6)
            dq[i] = h
            p_plus, R_plus = (np.array(x) for x in ck.fk_grip(q + dq))
            p_minus, R_minus = (np.array(x) for x in ck.fk_grip(q - dq))
            J_fd[:3, i] = (p_plus - p_minus).ravel() / (2 * h)
            # angular velocity: [w]x = dR/dq_i R^T (world frame)
            W = (R_plus - R_minus) / (2 * h) @ np.array(ck.fk_grip(q)[1]).T
            J_fd[3:, i] = 0.5 * np.array([W[2, 1] - W[1, 2], W[0, 2] - W[2, 0], W[1, 0] - W[0, 1]])
        np.testing.assert_allclose(J[:3], J_fd[:3], rtol=0, atol=1e-7)
        np.testing.assert_allclose(J[3:], J_fd[3:], rtol=0, atol=1e-7)


# --- symbolic and buffered use ----------------------------------------------------------------------


@pytest.mark.parametrize("sym", [ca.SX, ca.MX])
def test_fk_on_symbols(ck, kin, sym):
    q = sym.sym("q", 6)
    p, R, p_sh, p_wr = ck.fk(q)
    assert all(isinstance(x, sym) for x in (p, R, p_sh, p_wr))
    assert (p.shape, R.shape, p_sh.shape, p_wr.shape) == ((3, 1), (3, 3), (3, 1), (3, 1))
    # the graph differentiates: ca.jacobian of the symbolic p is the linear Jacobian
    f = ca.Function("f", [q], [ca.jacobian(p, q), ca.dot(p - p_sh, p - p_sh)])
    q0 = _configs(kin)[3]
    J_lin, d2 = f(q0)
    ref = kin.compute(q0)
    np.testing.assert_allclose(np.array(J_lin), ref.J_grip[:3], rtol=0, atol=TOL)
    assert float(d2) == pytest.approx(float(np.sum((ref.p_world_grip - ref.p_world_shoulder) ** 2)), abs=TOL)


def test_numeric_input_gives_dm(ck, kin):
    p, R = ck.fk_grip(kin.home_q_rad)
    assert isinstance(p, ca.DM) and isinstance(R, ca.DM)
    assert isinstance(ck.jacobian_grip(kin.home_q_rad.tolist()), ca.DM)


def test_buffer_evaluation_matches_call(ck, kin):
    """The allocation-free path controller/axis_qp.py uses: dense, column-major outputs."""
    q = np.zeros(6)
    p, R_flat, J_flat = np.zeros(3), np.zeros(9), np.zeros(36)
    R, J = R_flat.reshape(3, 3, order="F"), J_flat.reshape(6, 6, order="F")
    buf_fk, run_fk = ck.fk_grip.buffer()
    buf_fk.set_arg(0, memoryview(q))
    buf_fk.set_res(0, memoryview(p))
    buf_fk.set_res(1, memoryview(R_flat))
    buf_j, run_j = ck.jacobian_grip.buffer()
    buf_j.set_arg(0, memoryview(q))
    buf_j.set_res(0, memoryview(J_flat))
    for q_new in _configs(kin)[:20]:
        q[:] = q_new
        run_fk()
        run_j()
        ref = kin.compute(q_new)
        np.testing.assert_allclose(p, ref.p_world_grip, rtol=0, atol=TOL)
        np.testing.assert_allclose(R, ref.R_world_grip, rtol=0, atol=TOL)
        np.testing.assert_allclose(J, ref.J_grip, rtol=0, atol=TOL)


# --- modified models --------------------------------------------------------------------------------


def _modified(tmp_path: Path, old: str, new: str) -> Path:
    text = MJCF_PATH.read_text()
    assert text.count(old) == 1, old
    path = tmp_path / "irb140_modified.xml"
    path.write_text(text.replace(old, new))
    return path


@pytest.mark.parametrize(
    ("old", "new", "match"),
    [
        ('<body name="link3" pos="0 0 0.36"', '<body name="link3" pos="0 0 0.36" euler="0 0 0"', "euler"),
        ('<body name="link5" pos="0.2 0 0"', '<body name="link5" pos="0.2 0 0" axisangle="0 0 1 0"', "axisangle"),
        ('<site name="grip" pos="0 0 0.09"', '<site name="grip" pos="0 0 0.09" xyaxes="1 0 0 0 1 0"', "xyaxes"),
        ('<site name="tool0" quat="0.70710678 0 0.70710678 0"', '<site name="tool0" zaxis="0 0 1"', "zaxis"),
        ('<joint name="j3" axis="0 1 0"', '<joint name="j3" type="slide" axis="0 1 0"', "only hinge"),
        ('<joint name="j3" axis="0 1 0"', '<joint name="j3" ref="0.1" axis="0 1 0"', "ref"),
        ('<joint damping="2.0"', '<joint damping="2.0" axis="1 0 0"', "default"),
        ('<body name="handle"', '<body name="grip_bar"', "handle"),
        ('<body name="link2" pos="0.07 0 0.352"', '<body name="link2" pos="0.07 0.352"', "3 finite numbers"),
    ],
)
def test_unsupported_or_broken_model_is_refused_clearly(tmp_path, old, new, match):
    path = _modified(tmp_path, old, new)
    with pytest.raises(CasadiKinematicsError, match=match):
        CasadiKinematics(path)


def test_error_is_a_kinematics_error(tmp_path):
    with pytest.raises(KinematicsError, match="not found"):
        CasadiKinematics(tmp_path / "missing.xml")


@pytest.mark.parametrize(
    "edits",
    [
        pytest.param(
            [('<joint name="j2" axis="0 1 0"', '<joint name="j2" axis="0 1 0" pos="0.03 -0.02 0.05"'),
             ('<joint name="j5" axis="0 1 0"', '<joint name="j5" axis="0 1 0.2" pos="0.01 0.02 -0.015"')],
            id="joint-pos-and-unnormalised-axis",
        ),
        pytest.param(
            [('<joint name="j4" axis="1 0 0" range="-3.49066 3.49066"',
              '<joint name="j4" axis="1 0 0" range="-3.49066 3.49066"/><joint name="j4b" axis="0 0 1" '
              'pos="0.02 0.01 0" range="-1 1"')],
            id="two-hinges-in-one-body",
        ),
    ],
)
def test_joint_anchor_and_extra_hinge_match_mujoco(tmp_path, edits):
    """Cases the IRB140 model does not use, checked against MuJoCo itself (the simulator)."""
    text = MJCF_PATH.read_text()
    for old, new in edits:
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    text = text.split("<actuator>")[0] + "</mujoco>\n"  # keep only the kinematics (no keyframe/actuators)
    path = tmp_path / "irb140_joints.xml"
    path.write_text(text)
    ck = CasadiKinematics(path)
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    assert m.nq == ck.nq and ck.joint_names == tuple(m.joint(i).name for i in range(m.njnt))
    rng = np.random.default_rng(7)
    for _ in range(20):
        q = rng.uniform(-1.5, 1.5, ck.nq)
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        p, R, p_sh, p_wr = (np.array(x) for x in ck.fk(q))
        np.testing.assert_allclose(p.ravel(), d.site("grip").xpos, rtol=0, atol=TOL)
        np.testing.assert_allclose(R, d.site("grip").xmat.reshape(3, 3), rtol=0, atol=TOL)
        np.testing.assert_allclose(p_sh.ravel(), d.joint("j2").xanchor, rtol=0, atol=TOL)
        np.testing.assert_allclose(p_wr.ravel(), d.joint("j5").xanchor, rtol=0, atol=TOL)
        for site in ("ft_sensor", "tool0"):
            p_s, R_s = ck.site_pose[site](q)
            np.testing.assert_allclose(_v(p_s), d.site(site).xpos, rtol=0, atol=TOL)
            np.testing.assert_allclose(np.array(R_s), d.site(site).xmat.reshape(3, 3), rtol=0, atol=TOL)
        jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        mujoco.mj_jacSite(m, d, jacp, jacr, m.site("grip").id)
        np.testing.assert_allclose(np.array(ck.jacobian_grip(q)), np.vstack([jacp, jacr]), rtol=0, atol=TOL)
