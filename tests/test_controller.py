"""The whole controller on the real kinematics, with a perfect servo (measured q = last q_ref)."""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.config import AdmittanceConfig, ControllerConfig, SafetyConfig, VafConfig
from controller.controller import AdmittanceController
from controller.errors import StateError
from controller.force import G_WORLD_M_S2
from controller.kinematics import Kinematics
from controller.safety import Safety, allowed_speed, cap_speed, clip_to_box, clip_to_cylinder
from controller.types import Fault, Measurement
from controller.vaf import ConstantLaw

T = 0.004
KIN = Kinematics()
Q0 = KIN.home_q_rad.copy()
P0 = KIN.compute(Q0).p_world_grip  # (0.5, 0, 0.45)
GOAL = np.array([0.0, 0.5, P0[2]])  # around the column from the start
BIAS = np.array([1.5, -2.0, 0.8])


def reading(f_hand_world, q, bias=BIAS) -> np.ndarray:
    """The sim's sensor convention: F = R_world_sensorᵀ (f_hand + m g) + bias, zero torque."""
    R = KIN.compute(q).R_world_sensor
    F = R.T @ (np.asarray(f_hand_world, float) + KIN.handle_mass_kg * G_WORLD_M_S2) + bias
    return np.concatenate([F, np.zeros(3)])


class Rig:
    """A controller, a perfect servo and a clock."""

    def __init__(self, cfg: ControllerConfig, q0=Q0, goal=GOAL) -> None:
        self.ctl = AdmittanceController(cfg, KIN)
        self.q = np.array(q0, float)
        self.k = 0
        self.ctl.tare(reading((0.0, 0.0, 0.0), self.q), self.q)
        self.ctl.reset(self.q, goal, 0.0)
        self.results = []

    def step(self, f_hand_world, w=None, t_sample=None, q=None):
        self.k += 1
        t = self.k * T
        q_meas = self.q if q is None else q
        w = reading(f_hand_world, self.q) if w is None else w
        res = self.ctl.step(Measurement(t, w, t if t_sample is None else t_sample, q_meas, np.zeros(6)))
        self.q = res.command.q_ref_rad
        self.results.append(res)
        return res

    def run(self, f_hand_world, n):
        for _ in range(n):
            res = self.step(f_hand_world)
        return res

    @property
    def p(self) -> np.ndarray:
        return KIN.compute(self.q).p_world_grip


def assert_all_finite(results):
    for res in results:
        d = res.diag
        values = [d.f_world_N, d.v_ref_m_s, d.p_world_grip, d.law.v1, res.command.q_ref_rad, res.command.qd_ref_rad_s]
        assert all(np.all(np.isfinite(x)) for x in values)
        assert all(math.isfinite(x) for x in (d.law.m_xy_kg, d.law.d_xy_Ns_per_m, d.law.m_z_kg, d.law.d_z_Ns_per_m, d.law.s_bar, d.law.c))


def goal_only_vaf(**vaf) -> ControllerConfig:
    """The basic VAF (goal axis, no QP) whose axis is known exactly."""
    return ControllerConfig(vaf=VafConfig(axis="goal", constraint_qp=False, **vaf))


def test_iaf_l_constant_force_converges_to_f_over_d():
    rig = Rig(ControllerConfig.preset("IAF-L"))
    f = np.array([0.0, 10.0, 0.0])
    rig.run(f, 400)
    p_before = rig.p
    res = rig.run(f, 100)
    np.testing.assert_allclose(res.diag.v_ref_m_s, f / 100.0, atol=2e-4)  # f/d = 0.1 m/s
    np.testing.assert_allclose((rig.p - p_before) / (100 * T), f / 100.0, atol=3e-4)  # the grip really moves so
    assert (res.diag.law.m_xy_kg, res.diag.law.d_xy_Ns_per_m, res.diag.law.m_z_kg, res.diag.law.d_z_Ns_per_m) == (10, 100, 25, 250)
    assert not res.diag.holding and res.diag.faults == Fault.NONE
    assert_all_finite(rig.results)


def test_velocity_rises_with_the_admittance_time_constant():
    rig = Rig(ControllerConfig.preset("IAF-M"))  # tau = m/d = 0.1 s
    f = np.array([20.0, 0.0, 0.0])
    speeds = [rig.step(-f).diag.v_ref_m_s[0] for _ in range(100)]
    # at t = tau (25 periods) the speed is 63 % of f/d, delayed slightly by the 15 Hz force filter
    assert -speeds[24] == pytest.approx(0.08 * (1 - math.exp(-1)), rel=0.15)
    assert np.all(np.diff(-np.array(speeds)) >= -1e-9)  # monotone rise, no overshoot


def test_speed_cap_holds_for_huge_forces_and_does_not_wind_up():
    rig = Rig(ControllerConfig.preset("IAF-L"))
    f = np.array([-30.0, 140.0, 0.0])  # f/d = 1.43 m/s, below the 150 N force limit
    for _ in range(250):
        res = rig.step(f)
        assert np.linalg.norm(res.diag.v_ref_m_s) <= 0.25 + 1e-9
    assert res.diag.limits.speed_capped
    v = res.diag.v_ref_m_s
    assert np.linalg.norm(v) == pytest.approx(0.25, rel=1e-3)
    np.testing.assert_allclose(v / np.linalg.norm(v), f / np.linalg.norm(f), atol=2e-3)  # direction kept
    res = rig.run(np.zeros(3), 100)  # let go: the filter starts from 0.25 m/s, not from 1.43 m/s
    assert np.linalg.norm(res.diag.v_ref_m_s) < 0.25 * math.exp(-0.4 / 0.1) * 2  # windup would give > 0.02


def test_force_limit_holds_and_is_latched_until_the_force_is_released():
    rig = Rig(ControllerConfig.preset("IAF-L"))
    rig.run(np.array([0.0, 20.0, 0.0]), 50)
    q_before = rig.q.copy()
    res = rig.step(np.array([0.0, 200.0, 0.0]))
    assert res.diag.holding and res.diag.faults == Fault.FORCE_LIMIT
    np.testing.assert_array_equal(res.command.q_ref_rad, q_before)  # the reference holds, never jumps
    np.testing.assert_array_equal(res.command.qd_ref_rad_s, 0.0)
    for f in (100.0, 50.0, 11.0):  # below the limit but not released
        res = rig.step(np.array([0.0, f, 0.0]))
        assert res.diag.holding and res.diag.faults == Fault.FORCE_LIMIT
    np.testing.assert_array_equal(rig.q, q_before)
    res = rig.step(np.array([0.0, 5.0, 0.0]))  # released
    assert not res.diag.holding and res.diag.faults == Fault.NONE
    rig.step(np.array([0.0, 200.0, 0.0]))
    rig.ctl.reset(rig.q, GOAL, rig.k * T)  # reset clears the latch too
    assert not rig.step(np.array([0.0, 20.0, 0.0])).diag.holding


@pytest.mark.parametrize(
    ("bad", "fault"),
    [
        ({"w": np.array([math.nan, 0, 0, 0, 0, 0])}, Fault.SENSOR_NONFINITE),
        ({"w": np.array([0, math.inf, 0, 0, 0, 0])}, Fault.SENSOR_NONFINITE),
        ({"w": np.array([0, 0, 350.0, 0, 0, 0])}, Fault.SENSOR_RANGE),
        ({"w": np.array([0, 0, 0, 0, 0, -31.0])}, Fault.SENSOR_RANGE),
        ({"t_sample": -1.0}, Fault.SENSOR_STALE),
        ({"q": np.full(6, math.nan)}, Fault.STATE_NONFINITE),
    ],
)
def test_bad_readings_hold_at_zero_velocity_and_report_a_fault(bad, fault):
    rig = Rig(ControllerConfig.preset("VAF"))
    f = np.array([-10.0, 10.0, 0.0])
    rig.run(f, 100)
    q_before = rig.q.copy()
    res = rig.step(f, **bad)
    assert res.diag.holding and res.diag.faults == fault
    np.testing.assert_array_equal(res.command.q_ref_rad, q_before)
    np.testing.assert_array_equal(res.command.qd_ref_rad_s, 0.0)
    np.testing.assert_array_equal(res.diag.v_ref_m_s, 0.0)
    assert res.diag.law.qp_status == "hold"
    res = rig.step(f)  # good again: motion restarts from rest, smoothly
    assert not res.diag.holding and res.diag.faults == Fault.NONE
    assert 0.0 < np.linalg.norm(res.diag.v_ref_m_s) < 0.01
    assert_all_finite(rig.results)


def test_a_sensor_that_stops_sampling_is_stale_after_the_timeout():
    rig = Rig(ControllerConfig.preset("IAF-L"))
    f = np.array([0.0, 10.0, 0.0])
    rig.run(f, 10)
    t_last = rig.k * T
    faults = [rig.step(f, t_sample=t_last).diag.faults for _ in range(20)]
    assert faults[:12] == [Fault.NONE] * 12  # 12 periods = 48 ms <= 50 ms
    assert all(x == Fault.SENSOR_STALE for x in faults[13:])


def test_time_that_does_not_advance_holds():
    rig = Rig(ControllerConfig.preset("IAF-L"))
    rig.run(np.zeros(3), 5)
    rig.k -= 1  # repeat the last time stamp
    res = rig.step(np.zeros(3))
    assert res.diag.holding and res.diag.faults == Fault.CLOCK


def test_hands_off_after_tare_the_robot_stands_still_despite_bias_and_noise():
    rig = Rig(ControllerConfig.preset("IAF-L"))
    rng = np.random.default_rng(0)
    for _ in range(500):
        w = reading((0.0, 0.0, 0.0), rig.q) + np.concatenate([rng.normal(0.0, 0.1, 3), np.zeros(3)])
        res = rig.step(None, w=w)
        assert not res.diag.holding
    np.testing.assert_allclose(rig.p, P0, atol=1e-12)


def test_vaf_damping_is_d_min_pushing_along_v1_and_d_back_pulling_back():
    rig = Rig(goal_only_vaf(d_back_Ns_per_m=600.0))
    to_goal = (GOAL - P0) / np.linalg.norm(GOAL - P0)
    res = rig.run(20.0 * to_goal, 50)
    d = res.diag
    np.testing.assert_allclose(d.law.v1[:2], to_goal[:2] / np.linalg.norm(to_goal[:2]), atol=1e-3)
    assert d.law.c == pytest.approx(1.0, abs=1e-5)
    assert d.law.d_xy_Ns_per_m == pytest.approx(100.0, rel=1e-4)
    assert d.law.m_xy_kg == pytest.approx(d.law.d_xy_Ns_per_m / 10.0)  # bandwidth mode
    assert (d.law.m_z_kg, d.law.d_z_Ns_per_m) == (25.0, 250.0)  # planar: constant z
    res = rig.run(-20.0 * to_goal, 30)
    assert res.diag.law.c == pytest.approx(-1.0, abs=1e-3)
    assert res.diag.law.d_xy_Ns_per_m == pytest.approx(600.0, rel=1e-3)
    across = np.array([-to_goal[1], to_goal[0], 0.0])
    res = rig.run(20.0 * across, 5)
    assert abs(res.diag.law.c) < 0.2 and 380.0 < res.diag.law.d_xy_Ns_per_m <= 600.0  # ~d_max across
    assert_all_finite(rig.results)


def test_vaf_with_every_stage_on():
    rig = Rig(ControllerConfig.preset("VAF"))
    to_goal = (GOAL - P0) / np.linalg.norm(GOAL - P0)
    first = rig.step(20.0 * to_goal).diag
    np.testing.assert_allclose(first.law.v1, to_goal, atol=0.05)  # at rest at the start: goal direction, QP-corrected
    res = rig.run(20.0 * to_goal, 60)
    d = res.diag
    assert d.law.qp_status == "optimal"
    assert d.law.qp_solve_us > 0.0 if not rig.ctl.compiled else math.isnan(d.law.qp_solve_us)  # not timed inside
    assert d.law.c > 0.99 and d.law.d_xy_Ns_per_m < 105.0
    assert 0.0 < d.law.s_bar < 1.0
    np.testing.assert_allclose(d.law.v1[2], 0.0, atol=1e-12)  # planar axis
    res = rig.run(-20.0 * np.asarray(d.law.v1), 40)
    assert res.diag.law.c < -0.99 and res.diag.law.d_xy_Ns_per_m > 395.0  # d_back = 400 behind
    assert_all_finite(rig.results)


def test_at_the_goal_v1_is_frozen_and_leaving_meets_d_back():
    goal = P0 + np.array([0.0, 0.05, 0.0])
    rig = Rig(goal_only_vaf(d_back_Ns_per_m=600.0), goal=goal)
    for _ in range(1000):  # push toward the goal until inside the 1 cm goal radius
        res = rig.step(np.array([0.0, 15.0, 0.0]))
        if res.diag.law.qp_status == "at_goal":
            break
    assert res.diag.law.qp_status == "at_goal"
    v1 = np.array(res.diag.law.v1)
    np.testing.assert_allclose(v1, (0.0, 1.0, 0.0), atol=5e-3)
    res = rig.run(np.array([0.0, -15.0, 0.0]), 10)  # braking / pulling back out of the goal
    np.testing.assert_array_equal(res.diag.law.v1, v1)
    assert res.diag.law.d_xy_Ns_per_m == pytest.approx(600.0, rel=1e-3)
    assert_all_finite(rig.results)


@pytest.mark.parametrize("preset", ["VAF", "basic"])
def test_starting_at_the_goal_never_gives_nan(preset):
    cfg = ControllerConfig.preset("VAF") if preset == "VAF" else goal_only_vaf()
    rig = Rig(cfg, goal=P0.copy())
    for f in ((0.0, 0.0, 0.0), (10.0, 0.0, 0.0), (0.0, -10.0, 5.0), (-10.0, 10.0, 0.0)):
        res = rig.run(np.array(f), 40)
        assert np.linalg.norm(res.diag.law.v1) == pytest.approx(1.0)
    assert_all_finite(rig.results)


def test_set_goal_restarts_the_task_from_the_current_position():
    rig = Rig(ControllerConfig.preset("VAF"))
    rig.run(np.array([-10.0, 10.0, 0.0]), 100)
    assert rig.results[-1].diag.law.s_bar > 0.05
    new_goal = np.array([0.5, -0.4, 0.45])
    rig.ctl.set_goal(new_goal)
    np.testing.assert_array_equal(rig.ctl.goal_world, new_goal)
    assert rig.step(np.array([-10.0, 10.0, 0.0])).diag.law.s_bar < 0.01  # p_0 is here now


def test_rate_limit_bounds_parameter_changes_per_period():
    rig = Rig(goal_only_vaf(d_rate_max_Ns_per_m_s=1000.0))
    to_goal = (GOAL - P0) / np.linalg.norm(GOAL - P0)
    rig.run(20.0 * to_goal, 200)
    rig.run(-20.0 * to_goal, 200)
    d = np.array([r.diag.law.d_xy_Ns_per_m for r in rig.results])
    m = np.array([r.diag.law.m_xy_kg for r in rig.results])
    assert np.max(np.abs(np.diff(d))) <= 1000.0 * T + 1e-9
    np.testing.assert_allclose(m, d / 10.0, rtol=1e-12)  # bandwidth mode: m follows the limited d
    assert d.min() == pytest.approx(100.0, rel=1e-3) and d[-1] == pytest.approx(400.0, rel=1e-3)


def test_mass_ellipsoid_mode():
    rig = Rig(goal_only_vaf(mass_mode="ellipsoid", m_min_kg=5.0, m_max_kg=30.0))
    to_goal = (GOAL - P0) / np.linalg.norm(GOAL - P0)
    res = rig.run(20.0 * to_goal, 30)
    assert res.diag.law.m_xy_kg == pytest.approx(5.0, rel=1e-4)
    res = rig.run(-20.0 * to_goal, 30)
    assert res.diag.law.m_xy_kg == pytest.approx(5.0, rel=1e-3)  # the mass ellipsoid is symmetric


def test_non_planar_vaf_uses_one_set_of_parameters_for_all_axes():
    cfg = ControllerConfig(
        admittance=AdmittanceConfig(planar=False),
        vaf=VafConfig(axis="goal", constraint_qp=False),
        qp=dataclasses.replace(ControllerConfig().qp, planar=False),
    )
    goal = P0 + np.array([0.0, 0.3, 0.2])
    rig = Rig(cfg, goal=goal)
    to_goal = (goal - P0) / np.linalg.norm(goal - P0)
    d = rig.run(20.0 * to_goal, 50).diag
    np.testing.assert_allclose(d.law.v1, to_goal, atol=0.02)
    assert d.law.d_xy_Ns_per_m == d.law.d_z_Ns_per_m and d.law.m_xy_kg == d.law.m_z_kg
    assert d.law.d_xy_Ns_per_m < 101.0


def test_the_reference_stays_inside_the_box():
    z_top = P0[2] + 0.01
    cfg = ControllerConfig(
        admittance=AdmittanceConfig(law="constant"), safety=SafetyConfig(box_max_m=(0.9, 0.9, z_top))
    )
    rig = Rig(cfg)
    for _ in range(300):
        res = rig.step(np.array([0.0, 10.0, 30.0]))  # up into the lid, and sideways
        assert rig.p[2] <= z_top + 1e-7
    assert res.diag.limits.workspace_clipped
    assert rig.p[2] == pytest.approx(z_top, abs=1e-6)
    assert rig.p[1] > 0.05  # keeps sliding along the lid


def test_the_reference_stays_out_of_the_keep_out_cylinder():
    radius = 0.45  # the grip starts 0.5 m from the column axis
    cfg = ControllerConfig(
        admittance=AdmittanceConfig(law="constant"), safety=SafetyConfig(cylinder_radius_m=radius)
    )
    rig = Rig(cfg)
    for _ in range(300):
        rig.step(np.array([-30.0, 10.0, 0.0]))  # toward the column, and around it
        assert math.hypot(rig.p[0], rig.p[1]) >= radius - 1e-7
    assert math.hypot(rig.p[0], rig.p[1]) == pytest.approx(radius, abs=1e-4)
    assert rig.p[1] > 0.05


def test_calls_before_reset_are_refused():
    ctl = AdmittanceController(ControllerConfig.preset("IAF-L"), KIN)
    with pytest.raises(StateError, match="reset"):
        ctl.step(Measurement(0.004, np.zeros(6), 0.004, Q0, np.zeros(6)))
    with pytest.raises(StateError, match="reset"):
        ctl.set_goal(GOAL)
    with pytest.raises(StateError, match="reset"):
        _ = ctl.q_ref_rad


def test_the_first_step_may_carry_the_reset_time():
    ctl = AdmittanceController(ControllerConfig.preset("IAF-L"), KIN)
    ctl.reset(Q0, GOAL, 2.0)
    res = ctl.step(Measurement(2.0, reading((0, 0, 0), Q0), 2.0, Q0, np.zeros(6)))
    assert res.diag.faults == Fault.NONE
    res = ctl.step(Measurement(2.0, reading((0, 0, 0), Q0), 2.0, Q0, np.zeros(6)))
    assert res.diag.faults == Fault.CLOCK


def test_an_injected_law_replaces_the_configured_one():
    law = ConstantLaw(4.0, 40.0, 25.0, 250.0)
    rig = Rig(ControllerConfig.preset("VAF"))
    rig.ctl = AdmittanceController(ControllerConfig.preset("VAF"), KIN, law=law)
    rig.ctl.tare(reading((0.0, 0.0, 0.0), rig.q), rig.q)
    rig.ctl.reset(rig.q, GOAL, 0.0)
    res = rig.run(np.array([0.0, 4.0, 0.0]), 300)
    assert rig.ctl.law is law and (res.diag.law.m_xy_kg, res.diag.law.d_xy_Ns_per_m) == (4.0, 40.0)
    np.testing.assert_allclose(res.diag.v_ref_m_s, (0.0, 0.1, 0.0), atol=2e-4)


@pytest.mark.parametrize("m_kg, d_Ns_per_m", [(0.0, 40.0), (4.0, -40.0), (math.nan, 40.0), (4.0, math.inf)])
def test_an_injected_law_with_bad_parameters_holds_instead_of_moving(m_kg, d_Ns_per_m):
    law = ConstantLaw(m_kg, d_Ns_per_m, 25.0, 250.0)
    rig = Rig(ControllerConfig.preset("VAF"))
    rig.ctl = AdmittanceController(ControllerConfig.preset("VAF"), KIN, law=law)
    rig.ctl.tare(reading((0.0, 0.0, 0.0), rig.q), rig.q)
    rig.ctl.reset(rig.q, GOAL, 0.0)
    q_ref0 = rig.ctl.q_ref_rad.copy()
    res = rig.run(np.array([0.0, 20.0, 0.0]), 50)
    assert res.diag.holding and res.diag.faults & Fault.BAD_PARAMETERS
    np.testing.assert_array_equal(res.command.q_ref_rad, q_ref0)
    np.testing.assert_array_equal(res.command.qd_ref_rad_s, np.zeros(6))


# --- the safety layer's pure functions --------------------------------------------------------

vec = st.tuples(*[st.floats(-2.0, 2.0)] * 3)
BOX_MIN, BOX_MAX = (-0.5, -0.5, 0.1), (0.5, 0.5, 1.0)


@settings(max_examples=200, deadline=None)
@given(v=vec, v_max=st.floats(0.01, 1.0))
def test_speed_cap_scales_and_keeps_direction(v, v_max):
    out, capped = cap_speed(v, v_max)
    assert math.hypot(*out) <= v_max * (1 + 1e-12) or not capped
    assert capped == (math.hypot(*v) > v_max)
    if capped:
        assert math.hypot(*out) == pytest.approx(v_max)
        np.testing.assert_allclose(np.cross(out, v), 0.0, atol=1e-12)
        assert np.dot(out, v) > 0
    else:
        assert out == v


@settings(max_examples=200, deadline=None)
@given(p=st.tuples(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(0.1, 1.0)), v=vec)
def test_box_clipping_never_lets_the_reference_out(p, v):
    out, clipped = clip_to_box(p, v, BOX_MIN, BOX_MAX, T, 5.0)
    p_next = np.array(p) + T * np.array(out)
    assert np.all(p_next >= np.array(BOX_MIN) - 1e-12) and np.all(p_next <= np.array(BOX_MAX) + 1e-12)
    for i in range(3):  # only the offending components change, and only toward zero
        assert out[i] == v[i] or (clipped and abs(out[i]) < abs(v[i]) and out[i] * v[i] >= 0)


def test_braking_toward_a_boundary_is_at_most_the_configured_deceleration():
    a, p, v = 5.0, 0.0, 0.25  # at 0.25 m/s toward a face 0.1 m away
    speeds = []
    for _ in range(400):
        v = allowed_speed(0.1 - p, T, a) if v > allowed_speed(0.1 - p, T, a) else v
        p += v * T
        speeds.append(v)
    assert p <= 0.1 + 1e-12 and p == pytest.approx(0.1, abs=1e-6)
    assert np.max(-np.diff(speeds)) <= a * T * 1.15  # decelerates at ~a, not in one period
    assert allowed_speed(-5e-4, T, a) == pytest.approx(-5e-4 / T)  # small drift beyond: back onto it
    assert allowed_speed(-5e-3, T, a) == 0.0  # far beyond: only not deeper


@settings(max_examples=200, deadline=None)
@given(angle=st.floats(-math.pi, math.pi), rho=st.floats(0.2, 1.0), v=vec)
def test_cylinder_clipping_keeps_the_reference_outside(angle, rho, v):
    p = (rho * math.cos(angle), rho * math.sin(angle), 0.5)
    out, clipped = clip_to_cylinder(p, v, (0.0, 0.0), 0.2, T, 5.0)
    p_next = np.array(p) + T * np.array(out)
    assert math.hypot(p_next[0], p_next[1]) >= 0.2 - 1e-12
    assert out[2] == v[2]  # vertical motion passes
    n = np.array([math.cos(angle), math.sin(angle), 0.0])
    tangential = np.array(v) - (np.array(v) @ n) * n
    np.testing.assert_allclose(np.array(out) - (np.array(out) @ n) * n, tangential, atol=1e-12)


def test_force_latch():
    safety = Safety(SafetyConfig(force_limit_N=150.0, force_release_N=10.0), T)
    assert [safety.force_fault(f) for f in (100.0, 151.0, 149.0, 20.0, 9.0, 100.0)] == [
        False, True, True, True, False, False,
    ]
