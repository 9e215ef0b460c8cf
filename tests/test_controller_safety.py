"""Safety of the controller's inputs and outputs: malformed measurements, joint state, clock policy, resets,
the reach sphere, the smooth approach to the speed cap, the speed guard and load-time configuration checks."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from controller.config import ControllerConfig, SafetyConfig
from controller.controller import AdmittanceController
from controller.errors import ConfigError, ControllerError, SensorError
from controller.force import G_WORLD_M_S2
from controller.kinematics import Kinematics
from controller.safety import Safety, allowed_speed, approach_limit, clip_to_sphere
from controller.types import Fault, Measurement, fault_names

T = 0.004
KIN = Kinematics()
Q0 = KIN.home_q_rad.copy()
GOAL = np.array([0.0, 0.5, 0.45])
CAP = 0.25


def reading(f_hand_world, q) -> np.ndarray:
    R = KIN.compute(q).R_world_sensor
    return np.concatenate([R.T @ (np.asarray(f_hand_world, float) + KIN.handle_mass_kg * G_WORLD_M_S2), np.zeros(3)])


class Rig:
    """A controller with a perfect servo (q_meas = the last q_ref) and its own clock."""

    def __init__(self, preset: str = "IAF-L", q0=Q0, cfg: ControllerConfig | None = None) -> None:
        self.ctl = AdmittanceController(cfg or ControllerConfig.preset(preset), KIN)
        self.q = np.array(q0, float)
        self.t = 0.0
        self.ctl.tare(reading((0, 0, 0), self.q), self.q)
        self.ctl.reset(self.q, GOAL, 0.0)

    def meas(self, f=(0.0, 0.0, 0.0), **over) -> Measurement:
        self.t += T
        m = Measurement(self.t, reading(f, self.q), self.t, self.q.copy(), np.zeros(6))
        return m._replace(**over)

    def step(self, f=(0.0, 0.0, 0.0), **over):
        q_prev = self.q.copy()
        res = self.ctl.step(self.meas(f, **over))
        self.q = res.command.q_ref_rad
        return res, q_prev

    def run(self, f, n):
        for _ in range(n):
            res, _ = self.step(f)
        return res


def grip_chord_speed(q_prev, q_next) -> float:
    return float(np.linalg.norm(KIN.compute(q_next).p_world_grip - KIN.compute(q_prev).p_world_grip)) / T


def assert_held(res, q_prev, flag: Fault) -> None:
    assert res.diag.holding and flag in res.diag.faults, fault_names(res.diag.faults)
    assert np.array_equal(res.command.q_ref_rad, q_prev) and not np.any(res.command.qd_ref_rad_s)


# --- malformed and out-of-range measurements -----------------------------------------------------------


@pytest.mark.parametrize("field", ["w_sensor", "q_rad", "qd_rad_s"])
@pytest.mark.parametrize(
    "bad",
    [np.zeros((6, 1)), np.array(0.0), np.zeros(5), np.zeros(7), None, "abc", np.zeros(6, complex), np.zeros(6, bool),
     [1.0, 2.0], [[0.0] * 6]],
    ids=["6x1", "0d", "5", "7", "None", "str", "complex", "bool", "short-list", "nested-list"],
)
def test_malformed_fields_hold_with_malformed_and_never_raise(field, bad):
    rig = Rig()
    rig.run((20.0, 0.0, 0.0), 20)
    res, q_prev = rig.step((20.0, 0.0, 0.0), **{field: bad})
    assert_held(res, q_prev, Fault.MALFORMED)
    res, _ = rig.step((20.0, 0.0, 0.0))  # the next good period moves again
    assert not res.diag.holding


def test_python_lists_of_the_right_length_are_accepted():
    rig = Rig()
    m = rig.meas((20.0, 0.0, 0.0))
    res = rig.ctl.step(m._replace(w_sensor=m.w_sensor.tolist(), q_rad=m.q_rad.tolist(), qd_rad_s=[0] * 6))
    assert not res.diag.faults


@pytest.mark.parametrize("bad_time", ["1.0", None, True, 1j])
def test_non_numeric_times_are_malformed(bad_time):
    rig = Rig()
    res, q_prev = rig.step(t_s=bad_time)
    assert_held(res, q_prev, Fault.MALFORMED)
    res, q_prev = rig.step(t_sample_s=bad_time)
    assert_held(res, q_prev, Fault.MALFORMED)


def test_an_object_that_is_no_measurement_holds():
    rig = Rig()
    res = rig.ctl.step(None)  # type: ignore[arg-type]
    assert res.diag.holding and res.diag.faults == Fault.MALFORMED


def test_joint_state_beyond_limits_or_speeds_is_state_range():
    rig = Rig()
    q = Q0.copy()
    q[4] = KIN.q_max_rad[4] + 0.02
    res, q_prev = rig.step(q_rad=q)
    assert_held(res, q_prev, Fault.STATE_RANGE)
    qd = np.zeros(6)
    qd[0] = 1.6 * KIN.qd_max_rad_s[0]
    res, q_prev = rig.step(qd_rad_s=qd)
    assert_held(res, q_prev, Fault.STATE_RANGE)
    qd[0] = 1.4 * KIN.qd_max_rad_s[0]  # within the 1.5 tolerance: a measurement, not a fault
    res, _ = rig.step(qd_rad_s=qd)
    assert not res.diag.faults


def test_measured_q_far_from_the_reference_is_a_tracking_fault():
    rig = Rig()
    q = rig.q.copy()
    q[1] += 0.21
    res, q_prev = rig.step(q_rad=q)
    assert_held(res, q_prev, Fault.TRACKING)
    q[1] = rig.q[1] + 0.19  # within 0.2 rad
    res, _ = rig.step(q_rad=q)
    assert not res.diag.faults & Fault.TRACKING


def test_a_sample_stamped_in_the_future_is_a_sensor_time_fault():
    rig = Rig()
    res, q_prev = rig.step(t_sample_s=rig.t + T + 10.0)
    assert_held(res, q_prev, Fault.SENSOR_TIME)
    res, q_prev = rig.step(t_sample_s=rig.t + T + 1e-12)  # within 1 ns: rounding, not a fault
    assert not res.diag.faults


def test_tare_refuses_malformed_readings():
    ctl = AdmittanceController(ControllerConfig.preset("IAF-L"), KIN)
    for bad in (np.zeros((6, 1)), np.zeros(5), None, "x", np.full(6, np.nan)):
        with pytest.raises(ControllerError):
            ctl.tare(bad, Q0)  # type: ignore[arg-type]
    with pytest.raises(SensorError):
        ctl.tare(np.array([400.0, 0, 0, 0, 0, 0]), Q0)  # beyond the sensor's range


# --- clock ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("glitch", [60.0, 1e9, math.inf, math.nan, -1.0])
def test_a_clock_glitch_holds_at_most_two_periods_then_resynchronises(glitch):
    rig = Rig()
    rig.run((20.0, 0.0, 0.0), 50)
    t_good = rig.t
    res, q_prev = rig.step((20.0, 0.0, 0.0), t_s=t_good + glitch if glitch != -1.0 else t_good - 1.0)
    assert_held(res, q_prev, Fault.CLOCK)
    held = 1
    for k in range(1, 10):
        rig.t = t_good + k * T
        res, _ = rig.step((20.0, 0.0, 0.0), t_s=rig.t, t_sample_s=rig.t)
        if not res.diag.holding:
            break
        held += 1
    assert held <= 2 and not res.diag.holding
    assert np.linalg.norm(res.diag.v_ref_m_s) > 0.0


def test_a_repeated_or_late_time_is_a_fault_and_the_next_period_is_good():
    rig = Rig()
    rig.run((20.0, 0.0, 0.0), 10)
    res2 = rig.ctl.step(Measurement(rig.t, reading((20, 0, 0), rig.q), rig.t, rig.q, np.zeros(6)))  # repeated
    assert res2.diag.faults & Fault.CLOCK
    rig.t += T
    assert not rig.ctl.step(Measurement(rig.t, reading((20, 0, 0), rig.q), rig.t, rig.q, np.zeros(6))).diag.faults
    gap = SafetyConfig().clock_max_gap_s
    rig.t += gap + T
    res3 = rig.ctl.step(Measurement(rig.t, reading((20, 0, 0), rig.q), rig.t, rig.q, np.zeros(6)))
    assert res3.diag.faults & Fault.CLOCK  # a jump beyond the gap
    rig.t += T
    res4 = rig.ctl.step(Measurement(rig.t, reading((20, 0, 0), rig.q), rig.t, rig.q, np.zeros(6)))
    assert not res4.diag.faults


@pytest.mark.parametrize("t_bad", [math.nan, math.inf, -math.inf, "0", None])
def test_reset_refuses_a_non_finite_time(t_bad):
    ctl = AdmittanceController(ControllerConfig.preset("IAF-L"), KIN)
    with pytest.raises(ControllerError, match="t_s"):
        ctl.reset(Q0, GOAL, t_bad)  # type: ignore[arg-type]


# --- resets --------------------------------------------------------------------------------------------


def test_a_live_reset_continues_from_the_reference_and_brakes_within_the_cap():
    rig = Rig()
    rig.run((0.0, 60.0, 0.0), 150)  # moving at the cap, far from every boundary
    assert np.linalg.norm(rig.ctl.step(rig.meas((0.0, 60.0, 0.0))).diag.v_ref_m_s) > 0.2
    rig.q = rig.ctl.q_ref_rad
    q_cmd = rig.q.copy()
    q_meas = q_cmd - 0.01  # the robot lags its reference
    rig.ctl.reset(q_meas, GOAL, rig.t + T)
    assert np.array_equal(rig.ctl.q_ref_rad, q_cmd)  # no jump back to the measured q
    q_prev = q_cmd
    for k in range(100):
        rig.t += T
        res = rig.ctl.step(Measurement(rig.t, reading((0, 0, 0), q_prev), rig.t, q_prev, np.zeros(6)))
        assert grip_chord_speed(q_prev, res.command.q_ref_rad) <= CAP + 1e-9
        assert np.all(np.abs(res.command.q_ref_rad - q_prev) <= KIN.qd_max_rad_s * T + 1e-12)
        q_prev = res.command.q_ref_rad
    assert np.linalg.norm(res.diag.v_ref_m_s) < 1e-3  # stopped (to the joint QP's tolerance)


def test_a_fresh_or_stale_reset_starts_at_the_measured_q():
    rig = Rig()
    rig.run((60.0, 0.0, 0.0), 50)
    q_meas = rig.q - 0.01
    rig.ctl.reset(q_meas, GOAL, rig.t + T, fresh=True)
    assert np.array_equal(rig.ctl.q_ref_rad, q_meas)
    rig2 = Rig()
    rig2.run((60.0, 0.0, 0.0), 50)
    rig2.ctl.reset(rig2.q - 0.01, GOAL, rig2.t + 1.0)  # long after the last step: not live
    assert np.array_equal(rig2.ctl.q_ref_rad, rig2.q - 0.01)


# --- reach sphere, approach to the cap, guard -----------------------------------------------------------


def test_clip_to_sphere_removes_the_excess_horizontally():
    center = (0.0, 0.0, 0.0)
    v = (0.2, 0.1, 0.0)
    out, clipped = clip_to_sphere((0.5, 0.0, 0.0), v, center, 0.7, T, 2.0)
    assert not clipped and out == v  # far inside: allowed(0.2 m) is well above 0.2 m/s
    allowed = allowed_speed(0.001, T, 2.0)
    out, clipped = clip_to_sphere((0.699, 0.0, 0.0), v, center, 0.7, T, 2.0)
    assert clipped and out[0] == pytest.approx(allowed) and out[1:] == (0.1, 0.0)  # slides along the boundary
    out, _ = clip_to_sphere((0.699, 0.0, 0.0), (-0.2, 0.1, 0.0), center, 0.7, T, 2.0)
    assert out == (-0.2, 0.1, 0.0)  # inward motion passes
    # a tilted normal (wrist above the shoulder): a horizontal push stays horizontal, radial speed = allowed
    p = (0.6 * math.cos(0.5), 0.0, 0.6 * math.sin(0.5))
    n = np.array(p) / 0.6
    out, clipped = clip_to_sphere(p, (0.25, 0.05, 0.0), center, 0.6005, T, 2.0)
    assert clipped and out[2] == 0.0 and out[1] == 0.05
    assert float(np.dot(out, n)) == pytest.approx(allowed_speed(0.0005, T, 2.0), abs=1e-12)
    # beyond it: back onto it
    out, clipped = clip_to_sphere((0.7005, 0.0, 0.0), (0.0, 0.1, 0.0), center, 0.7, T, 2.0)
    assert clipped and out[0] == pytest.approx(-0.0005 / T) and out[1] == pytest.approx(0.1)
    # a nearly vertical normal: removed along n itself
    out, clipped = clip_to_sphere((0.0, 0.0, 0.7005), (0.0, 0.0, 0.1), center, 0.7, T, 2.0)
    assert clipped and out[2] == pytest.approx(-0.0005 / T)


def test_approach_limit_is_a_first_order_approach_to_the_cap():
    assert approach_limit(0.0, CAP, T, 0.05) == pytest.approx(CAP * T / 0.05)
    assert approach_limit(0.2, CAP, T, 0.05) == pytest.approx(0.2 + 0.05 * T / 0.05)
    assert approach_limit(CAP, CAP, T, 0.05) == CAP
    assert approach_limit(10.0, CAP, T, 0.05) == CAP
    s = 0.0
    for _ in range(250):  # 1 s: e^-20 of the gap left
        s = approach_limit(s, CAP, T, 0.05)
    assert s == pytest.approx(CAP, abs=1e-9)


def test_safety_approaches_the_cap_and_restarts_from_rest_after_stop():
    safety = Safety(SafetyConfig(box=False, keepout_cylinder=False, reach_sphere=False), T)
    speeds = [math.hypot(*safety.limit_velocity((0.5, 0, 0.4), (2.0, 0.0, 0.0)).v_m_s) for _ in range(100)]
    assert speeds[0] == pytest.approx(CAP * T / 0.05)
    assert np.all(np.diff(speeds) >= 0.0) and np.all(np.diff(np.diff(speeds)) <= 1e-15)  # concave rise
    assert speeds[-1] <= CAP
    safety.stop()
    assert math.hypot(*safety.limit_velocity((0.5, 0, 0.4), (2.0, 0.0, 0.0)).v_m_s) == pytest.approx(speeds[0])


@pytest.mark.parametrize(
    ("preset", "f"), [("IAF-L", (30.0, 0, 0)), ("IAF-L", (0, -40.0, 0)), ("VAF", (60.0, 0, 0)), ("IAF-L", (100.0, 100.0, -50.0))]
)
def test_commanded_grip_speed_never_exceeds_the_cap_near_full_reach(preset, f):
    """The defect: near full reach, joint braking forced grip references of 0.6-0.9 m/s."""
    rig = Rig(preset)
    worst = 0.0
    for _ in range(1500):
        res, q_prev = rig.step(f)
        worst = max(worst, grip_chord_speed(q_prev, res.command.q_ref_rad))
        assert np.linalg.norm(KIN.compute(q_prev).J_grip[:3] @ res.command.qd_ref_rad_s) <= CAP + 1e-9
    assert worst <= CAP + 1e-9


def test_the_speed_guard_wins_over_joint_braking_and_reports_it():
    """Reach sphere and box off: the arm is driven into its stretched singularity, where only the guard helps."""
    cfg = ControllerConfig.from_dict({"admittance": {"law": "constant"}, "safety": {"reach_sphere": False, "box": False}})
    rig = Rig(cfg=cfg)
    guarded = 0
    for _ in range(1500):
        res, q_prev = rig.step((30.0, 0.0, 0.0))
        assert grip_chord_speed(q_prev, res.command.q_ref_rad) <= CAP + 1e-9
        guarded += res.diag.limits.speed_guarded
        assert res.diag.limits.joint_refs_status in ("ok", "limited", "failed", "bad_input")
    assert guarded > 0


def test_injected_solver_failures_are_reported_and_cleared():
    rig = Rig("VAF")
    rig.run((20.0, 0.0, 0.0), 20)
    rig.ctl.inject_solver_failure(axis_qp=True, joint_refs=True)
    res, q_prev = rig.step((20.0, 0.0, 0.0))
    assert res.diag.law.qp_status == "fallback_solver_failed" and res.diag.limits.joint_refs_status == "failed"
    assert grip_chord_speed(q_prev, res.command.q_ref_rad) <= CAP + 1e-9
    rig.ctl.inject_solver_failure()
    res, _ = rig.step((20.0, 0.0, 0.0))
    assert res.diag.law.qp_status == "optimal" and res.diag.limits.joint_refs_status in ("ok", "limited")


# --- configuration checked when loaded ----------------------------------------------------------------


@pytest.mark.parametrize(
    ("toml", "key"),
    [
        ("[joint_refs]\nbrake_distance_rad = 0.01", "joint_refs.brake_distance_rad"),
        ("[joint_refs]\nmargin_rad = 3.0", "joint_refs.margin_rad"),
        ("[qp]\nhorizon_s = 0.001", "qp.horizon_s"),
        ("[qp]\nmargin_rad = 3.0", "qp.margin_rad"),
        ("[safety]\nspeed_max_m_s = 1.5", "speed_max_m_s"),
        ("[safety]\nclock_max_gap_s = 0.001", "safety.clock_max_gap_s"),
        ("[safety]\ntracking_error_max_rad = 0.0", "tracking_error_max_rad"),
        ("[safety]\njoint_speed_tol = 0.5", "joint_speed_tol"),
    ],
)
def test_bad_settings_are_refused_at_load_time_naming_the_key(toml, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        ControllerConfig.loads(toml)


def test_a_speed_cap_above_hand_guiding_speed_warns():
    with pytest.warns(UserWarning, match="ISO/TS 15066"):
        ControllerConfig.loads("[safety]\nspeed_max_m_s = 0.5")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ControllerConfig.loads("[safety]\nspeed_max_m_s = 0.25")


def test_fault_names_lists_every_flag():
    assert fault_names(Fault.NONE) == ""
    assert fault_names(Fault.SENSOR_STALE | Fault.CLOCK) == "sensor_stale|clock"


# --- the enabling switch and the hands-off bias check --------------------------------------------------


def _bias_reading(rig: Rig, f_world, bias_sensor_N) -> np.ndarray:
    w = reading(f_world, rig.q)
    w[:3] += np.asarray(bias_sensor_N, float)
    return w


def test_released_enabling_switch_holds_without_a_fault_even_when_pushed() -> None:
    rig = Rig()
    rig.run((20.0, 0.0, 0.0), 50)  # moving at ~0.2 m/s
    n_delay = int(round(rig.ctl.config.safety.hands_off_check_delay_s / T))
    for k in range(100):  # switch released, the push goes on
        res, q_prev = rig.step((20.0, 0.0, 0.0), enabled=False)
        assert res.diag.holding
        if k < n_delay:
            assert res.diag.law.qp_status == "disabled" and not res.diag.faults, k
        elif k > n_delay:
            assert res.diag.faults == Fault.SENSOR_BIAS, k
        assert np.array_equal(res.command.q_ref_rad, q_prev) and not np.any(res.command.qd_ref_rad_s)
    # with the switch released a push cannot be told from a sensor bias: a force above the deadband that long
    # after the release latches SENSOR_BIAS, which only a tare clears
    assert Fault.SENSOR_BIAS in res.diag.faults and rig.ctl.bias_latched
    res, _ = rig.step((20.0, 0.0, 0.0))
    assert Fault.SENSOR_BIAS in res.diag.faults and res.diag.holding
    rig.ctl.reset(rig.q, GOAL, rig.t)  # a new task does not fix the sensor
    res, _ = rig.step((0.0, 0.0, 0.0))
    assert Fault.SENSOR_BIAS in res.diag.faults
    rig.ctl.tare(reading((0, 0, 0), rig.q), rig.q)
    res, _ = rig.step((0.0, 0.0, 0.0))
    assert not res.diag.faults and not rig.ctl.bias_latched


def test_hands_off_check_waits_for_the_delay_and_passes_a_clean_release() -> None:
    rig = Rig()
    rig.run((20.0, 0.0, 0.0), 50)
    delay = rig.ctl.config.safety.hands_off_check_delay_s
    n_delay = int(round(delay / T))
    # released while the hand stays on for most of the delay, then hands off: no fault (the 15 Hz low-pass takes
    # ~8 periods to bring 20 N below the 1 N deadband)
    for k in range(n_delay - 10):
        res, _ = rig.step((20.0, 0.0, 0.0), enabled=False)
        assert not res.diag.faults, k
    for _ in range(100):
        res, _ = rig.step((0.0, 0.0, 0.0), enabled=False)
        assert not res.diag.faults
    res = rig.run((20.0, 0.0, 0.0), 30)  # enabled again: it moves
    assert not res.diag.holding and np.linalg.norm(res.diag.v_ref_m_s) > 0.05


@pytest.mark.parametrize("bias_N", [(3.0, 0.0, 0.0), (0.0, -20.0, 0.0), (0.0, 0.0, 2.0)])
def test_a_bias_that_appears_while_guiding_is_found_at_the_next_release(bias_N) -> None:
    rig = Rig()
    rig.run((15.0, 0.0, 0.0), 100)
    for _ in range(200):  # the bias appears while the operator guides: it acts as a push, within the cap
        q_prev = rig.q.copy()
        res = rig.ctl.step(rig.meas()._replace(w_sensor=_bias_reading(rig, (15.0, 0.0, 0.0), bias_N)))
        rig.q = res.command.q_ref_rad
        assert not res.diag.faults and grip_chord_speed(q_prev, rig.q) <= CAP + 1e-9
    first = None
    for k in range(200):  # hands off, switch released
        res = rig.ctl.step(rig.meas(enabled=False)._replace(w_sensor=_bias_reading(rig, (0, 0, 0), bias_N)))
        if res.diag.faults and first is None:
            first = k
    delay_periods = rig.ctl.config.safety.hands_off_check_delay_s / T
    assert first is not None and delay_periods - 1 <= first <= delay_periods + 2, first
    assert res.diag.faults == Fault.SENSOR_BIAS


def test_a_bias_below_the_deadband_is_not_a_fault() -> None:
    rig = Rig()
    dead = rig.ctl.config.force.deadband_N
    for _ in range(100):
        res = rig.ctl.step(rig.meas(enabled=False)._replace(w_sensor=_bias_reading(rig, (0, 0, 0), (0.5 * dead, 0, 0))))
        assert not res.diag.faults


@pytest.mark.parametrize("bad", [None, 1, 0, 1.0, "yes", np.array([True, False]), [True]])
def test_enabled_must_be_a_bool(bad) -> None:
    rig = Rig()
    rig.run((20.0, 0.0, 0.0), 20)
    res, q_prev = rig.step((20.0, 0.0, 0.0), enabled=bad)
    assert_held(res, q_prev, Fault.MALFORMED)
    res, _ = rig.step((20.0, 0.0, 0.0), enabled=np.bool_(True))  # numpy's bool is a bool
    assert not res.diag.faults


def test_hands_off_delay_is_checked_at_load_time() -> None:
    with pytest.raises(ConfigError, match="hands_off_check_delay_s"):
        ControllerConfig.loads("[safety]\nhands_off_check_delay_s = -0.1\n")
