"""The plant, the FT sensor model and the loop's mechanics, with stand-in controllers and operators."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pytest

from controller.kinematics import Kinematics
from controller.types import Command
from sim.errors import SimConfigError
from sim.ft_sensor import FtSensor, FtSensorConfig
from sim.loop import LoopLimits, run_loop
from sim.plant import Plant, PlantConfig
from sim.trial import R_WORLD_GRIP_DOWN, start_configuration

G_WORLD = np.array([0.0, 0.0, -9.81])


@pytest.fixture(scope="module")
def kin() -> Kinematics:
    return Kinematics()


@pytest.fixture()
def plant() -> Plant:
    return Plant(PlantConfig(delay_periods=3))


class _Diag(NamedTuple):
    p_world_intended: np.ndarray


class _OpOut(NamedTuple):
    force_world_N: np.ndarray
    released: bool
    diag: _Diag


class ConstantPush:
    """Stand-in operator: a constant force, letting go after `release_s`."""

    def __init__(self, f: np.ndarray, release_s: float) -> None:
        self.f, self.release_s = np.asarray(f, float), release_s

    def step(self, t_s, p, v):
        return _OpOut(self.f, t_s >= self.release_s, _Diag(p))


class _Step(NamedTuple):
    command: Command
    diag: object


class Hold:
    """Stand-in controller: holds a joint reference."""

    def __init__(self, q: np.ndarray) -> None:
        self.q = q
        self.measurements = []

    def step(self, meas):
        self.measurements.append(meas)
        return _Step(Command(self.q, np.zeros(6)), None)


def test_plant_config_is_validated():
    with pytest.raises(SimConfigError, match="physics_dt_s=0.003"):
        PlantConfig(physics_dt_s=0.003)
    with pytest.raises(SimConfigError, match="whole multiple"):
        PlantConfig(period_s=0.004, physics_dt_s=0.0015)
    with pytest.raises(SimConfigError, match="delay_periods=-1"):
        PlantConfig(delay_periods=-1)
    with pytest.raises(SimConfigError, match="force_noise_N=-0.1"):
        FtSensorConfig(force_noise_N=-0.1)


def test_reference_reaches_the_servo_after_the_delay(plant, kin):
    q0 = kin.home_q_rad
    plant.reset(q0)
    q_step = q0.copy()
    q_step[0] += 0.05
    moved_at = None
    for k in range(12):
        st = plant.advance(q_step, np.zeros(6), np.zeros(3))
        if moved_at is None and abs(st.q_rad[0] - q0[0]) > 1e-6:
            moved_at = k
    # the new reference is queued behind 3 periods of the old one: J1 starts moving in period index 3
    assert moved_at == 3


def test_grip_velocity_is_the_time_derivative_of_its_position(plant, kin):
    plant.reset(kin.home_q_rad)
    q_ref = kin.home_q_rad.copy()
    qd = np.array([0.2, -0.1, 0.15, 0.0, 0.1, 0.0])
    prev = plant.state()
    for k in range(80):
        q_ref = q_ref + qd * plant.cfg.period_s
        st = plant.advance(q_ref, qd, np.zeros(3))
        v_fd = (st.p_world_grip - prev.p_world_grip) / plant.cfg.period_s
        v_mid = 0.5 * (st.v_world_grip + prev.v_world_grip)
        if k >= 40:  # once the servo has caught up with the ramp
            np.testing.assert_allclose(v_fd, v_mid, atol=5e-4)
        prev = st


def test_servo_tracks_a_moving_reference_with_bounded_lag(plant, kin):
    plant.reset(kin.home_q_rad)
    q_ref = kin.home_q_rad.copy()
    qd = np.full(6, 0.3)
    for _ in range(250):  # 1 s
        q_ref = q_ref + qd * plant.cfg.period_s
        st = plant.advance(q_ref, qd, np.zeros(3))
    # the servo sees the reference 3 periods late; beyond that it tracks within a fraction of a degree
    lag = q_ref - qd * 3 * plant.cfg.period_s - st.q_rad
    assert np.max(np.abs(lag)) < np.deg2rad(0.5)


def test_ft_sensor_convention_noise_quantisation_and_sample_and_hold(plant, kin):
    plant.reset(kin.home_q_rad)
    cfg = FtSensorConfig(bias_force_N=0.0, bias_torque_Nm=0.0)
    sensor = FtSensor(plant.model, cfg, np.random.default_rng(0))
    f_hand = np.array([8.0, -3.0, 2.0])
    readings, stamps = [], []
    for k in range(500):
        t = k * plant.cfg.period_s
        w, ts = sensor.read(plant.data, t)
        readings.append(w.copy())
        stamps.append(ts)
        plant.advance(kin.home_q_rad, np.zeros(6), f_hand)
    readings, stamps = np.array(readings), np.array(stamps)
    # 100 Hz: a new sample every 10 ms on average (every 2 or 3 periods of 4 ms), held in between
    new = np.flatnonzero(np.diff(stamps) > 0)
    gaps = np.diff(stamps[new + 1])
    assert set(np.round(gaps * 1000).astype(int)) == {8, 12}
    assert len(new) + 1 == 200  # 500 periods = 2 s: 200 samples
    same = np.flatnonzero(np.diff(stamps) == 0)
    np.testing.assert_array_equal(readings[same], readings[same + 1])
    # quantised to 0.01 N
    np.testing.assert_allclose(np.round(readings[:, :3] / 0.01) * 0.01, readings[:, :3], atol=1e-9)
    # FT convention: R (F) = f_hand + m g (the force applied to the tool side), noise ~0.1 N
    _, R = kin.frame_pose(plant.state().q_rad, "ft_sensor")
    settled = readings[200:][np.r_[True, np.diff(stamps[200:]) > 0]]
    f_world = settled[:, :3] @ R.T
    expected = f_hand + kin.handle_mass_kg * G_WORLD
    np.testing.assert_allclose(f_world.mean(axis=0), expected, atol=0.06)
    assert 0.05 < f_world.std(axis=0).mean() < 0.2


def test_loop_ends_on_release_and_hands_every_period_to_the_controller(plant, kin):
    q0 = start_configuration([0.10, -0.50, 0.45])
    plant.reset(q0)
    sensor = FtSensor(plant.model, FtSensorConfig(), np.random.default_rng(1))
    ctrl = Hold(q0)
    out = run_loop(plant, sensor, ctrl, ConstantPush([5.0, 0, 0], release_s=0.4), time_limit_s=10.0)
    assert out.end == "released" and out.fault == ""
    assert out.periods == 101  # t = 0.000 ... 0.400 s in steps of 4 ms
    t = np.array([m.t_s for m in ctrl.measurements])
    np.testing.assert_allclose(np.diff(t), 0.004, atol=1e-12)


def test_loop_times_out(plant, kin):
    q0 = kin.home_q_rad
    plant.reset(q0)
    sensor = FtSensor(plant.model, FtSensorConfig(), np.random.default_rng(2))
    out = run_loop(plant, sensor, Hold(q0), ConstantPush([0, 0, 0], 1e9), time_limit_s=0.2, limits=LoopLimits(timeout_margin_s=0.1))
    assert out.end == "timeout" and out.periods == 75


def test_loop_faults_on_excessive_force(plant, kin):
    q0 = kin.home_q_rad
    plant.reset(q0)
    sensor = FtSensor(plant.model, FtSensorConfig(), np.random.default_rng(3))
    out = run_loop(plant, sensor, Hold(q0), ConstantPush([400.0, 0, 0], 1e9), time_limit_s=2.0)
    assert out.end == "fault" and out.fault == "excessive_force"


def test_joint_limit_violation_is_measured(plant, kin):
    plant.reset(kin.home_q_rad)
    assert plant.joint_limit_violation_rad() == 0.0
    plant.data.qpos[2] = plant.q_max_rad[2] + 0.02
    assert plant.joint_limit_violation_rad() == pytest.approx(0.02)


def test_start_configuration_places_the_grip(kin):
    q = start_configuration([0.10, -0.50, 0.45])
    p, R = kin.frame_pose(q, "grip")
    np.testing.assert_allclose(p, [0.10, -0.50, 0.45], atol=1e-8)
    np.testing.assert_allclose(R, R_WORLD_GRIP_DOWN, atol=1e-8)


def test_a_diverging_simulation_is_detected(plant, kin):
    """MuJoCo resets a diverged state by itself (with a warning): the plant must still report it."""
    plant.reset(kin.home_q_rad)
    assert plant.is_finite()
    plant.advance(kin.home_q_rad, np.zeros(6), np.array([np.nan, 0.0, 0.0]))
    assert not plant.is_finite()
    plant.reset(kin.home_q_rad)  # a fresh trial starts clean
    assert plant.is_finite()


def test_hand_force_moment_is_applied_about_the_handle_com(plant, kin):
    plant.reset(kin.home_q_rad)
    f = np.array([3.0, -4.0, 5.0])
    d = plant.data
    r = d.site_xpos[plant._grip] - d.xipos[plant._handle]
    plant.advance(kin.home_q_rad, np.zeros(6), f)
    np.testing.assert_allclose(d.xfrc_applied[plant._handle], np.r_[f, np.cross(r, f)], atol=1e-12)


def test_state_grip_position_is_that_of_the_current_joint_angles(plant, kin):
    plant.reset(kin.home_q_rad)
    q_ref = kin.home_q_rad.copy()
    qd = np.array([0.5, 0.3, -0.2, 0.0, 0.2, 0.0])
    for _ in range(30):
        q_ref = q_ref + qd * plant.cfg.period_s
        st = plant.advance(q_ref, qd, np.zeros(3))
    p, _ = kin.frame_pose(st.q_rad, "grip")
    np.testing.assert_allclose(st.p_world_grip, p, atol=1e-12)
    np.testing.assert_allclose(st.v_world_grip, kin.jacobian(st.q_rad, "grip")[:3] @ st.qd_rad_s, atol=1e-12)


def test_letting_go_at_the_time_limit_is_a_timeout(plant, kin):
    q0 = kin.home_q_rad
    plant.reset(q0)
    sensor = FtSensor(plant.model, FtSensorConfig(), np.random.default_rng(4))
    out = run_loop(plant, sensor, Hold(q0), ConstantPush([1.0, 0, 0], release_s=0.2), time_limit_s=0.2)
    assert out.end == "timeout"
    plant.reset(q0)
    out = run_loop(plant, sensor, Hold(q0), ConstantPush([1.0, 0, 0], release_s=0.196), time_limit_s=0.2)
    assert out.end == "released"


def test_a_controller_period_other_than_the_plants_is_refused(kin):
    from controller.config import ControllerConfig
    from human_model.population import Population
    from human_model.task import Task
    from sim.trial import SimConfig, TrialSpec, run_trial

    task = Task((0.10, -0.50, 0.45), (0.10, 0.50, 0.45), time_limit_s=1.0)
    spec = TrialSpec(ControllerConfig(period_s=0.002), Population(1, 0).volunteers[0], task, 0)
    with pytest.raises(SimConfigError, match="period_s=0.002 must equal sim.plant.period_s=0.004"):
        run_trial(spec)
    with pytest.raises(SimConfigError, match="tare_s=0.001"):
        SimConfig(tare_s=0.001)


def test_excessive_force_is_judged_per_axis_like_the_sensor_range(plant, kin):
    from sim.loop import plant_fault

    plant.reset(kin.home_q_rad)
    limits = LoopLimits()
    assert plant_fault(plant, np.array([200.0, 0.0, 230.0, 0, 0, 0]), limits) == ""  # |f| = 305 N, axes in range
    assert plant_fault(plant, np.array([0.0, -301.0, 0.0, 0, 0, 0]), limits) == "excessive_force"
