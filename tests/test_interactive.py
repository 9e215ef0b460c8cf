"""The control path of `vaf interactive`, headless, with a scripted push instead of the mouse."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from sim.errors import SimConfigError
from sim.interactive import InteractiveSession

T_S = 0.004


def _push(session: InteractiveSession, push: np.ndarray, seconds: float) -> list:
    return [session.step(push) for _ in range(round(seconds / T_S))]


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.degrees(np.arccos(np.clip(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)), -1.0, 1.0))))


def test_push_moves_the_handle_at_the_admittance_speed():
    """IAF-L, 15 N along +y: the grip moves along the push at v = f/d = 0.15 m/s once settled."""
    s = InteractiveSession("IAF-L")
    p0 = s.state.p_world_grip.copy()
    f = np.array([0.0, 15.0, 0.0])
    _push(s, f, 1.5)
    dp = s.state.p_world_grip - p0
    assert dp[1] > 0.15
    assert np.hypot(dp[0], dp[2]) < 0.01
    v = s.state.v_world_grip
    np.testing.assert_allclose(v[1], 15.0 / 100.0, rtol=0.08)


def test_viewer_perturbation_is_measured_by_the_ft_sensor():
    """The array MuJoCo's viewer writes for a mouse push on the handle (mjv_applyPerturbForce at the
    grip) moves the handle and is what the controller measures, within the plant's own ~1 % (its
    ideal force sensor reads 12.12 N for 12.00 N in steady motion) and the sensor noise."""
    s = InteractiveSession("IAF-M")
    m, d = s.model, s.data
    handle = m.body("handle").id
    pert = mujoco.MjvPerturb()
    pert.select = handle
    pert.active = int(mujoco.mjtPertBit.mjPERT_TRANSLATE)
    pert.localpos[:] = m.site_pos[m.site("grip").id]  # the grip, in the handle's frame
    pert.localmass = 0.4
    pert.scale = 1.0
    p0 = s.state.p_world_grip.copy()
    pert.refselpos[:] = p0 + (0.3, 0.2, 0.0)  # the mouse held 36 cm away
    d.xfrc_applied[:] = 0.0
    mujoco.mjv_applyPerturbForce(m, d, pert)
    push = d.xfrc_applied.copy()
    f = push[handle, :3]
    assert np.linalg.norm(f) > 10.0
    steps = _push(s, push, 1.0)
    measured = np.mean([r.diag.f_world_N for r in steps[-50:]], axis=0)
    np.testing.assert_allclose(measured, f, rtol=0.03, atol=0.3)
    dp = s.state.p_world_grip - p0
    assert _angle_deg(dp[:2], f[:2]) < 5.0


def test_switching_technique_changes_m_and_d():
    s = InteractiveSession("IAF-L")
    f = np.array([0.0, 10.0, 0.0])
    for name, (m_kg, d_Ns_per_m) in {"IAF-L": (10, 100), "IAF-H": (40, 400), "IAF-M": (25, 250)}.items():
        s.set_technique(name)
        diag = _push(s, f, 0.1)[-1].diag
        assert s.technique == name
        assert (diag.law.m_xy_kg, diag.law.d_xy_Ns_per_m) == (m_kg, d_Ns_per_m)
        assert s.status().d_xy_Ns_per_m == d_Ns_per_m
    s.set_technique("VAF")
    diag = _push(s, f, 0.3)[-1].diag  # pushing toward the goal: d falls toward d_min = 100
    assert 100.0 <= diag.law.d_xy_Ns_per_m < 200.0
    np.testing.assert_allclose(diag.law.m_xy_kg, diag.law.d_xy_Ns_per_m / 10.0)  # m = d / bandwidth
    with pytest.raises(SimConfigError, match="technique"):
        s.set_technique("IAF-X")


def test_moving_the_goal_turns_the_vafs_v1():
    """At rest v1 points at the goal (eq. 3.30 with zero velocity); moving the goal turns it."""
    s = InteractiveSession("VAF")
    v1_before = _push(s, np.zeros(3), 0.05)[-1].diag.law.v1
    p = s.state.p_world_grip
    old_goal, new_goal = s.goal_world, p + np.array([0.4, 0.0, 0.0])
    s.move_goal((new_goal - old_goal)[:2])
    np.testing.assert_allclose(s.goal_world[:2], new_goal[:2])
    v1_after = _push(s, np.zeros(3), 0.05)[-1].diag.law.v1
    assert _angle_deg(v1_before, v1_after) > 45.0
    assert _angle_deg(v1_after, new_goal - p) < _angle_deg(v1_after, old_goal - p)
    s.reset_goal()
    np.testing.assert_allclose(s.goal_world, old_goal)


def test_push_of_the_wrong_shape_is_refused():
    s = InteractiveSession("IAF-L")
    with pytest.raises(SimConfigError, match="shape"):
        s.step(np.zeros(6))
    with pytest.raises(SimConfigError, match="finite"):
        s.step(np.array([np.nan, 0.0, 0.0]))
