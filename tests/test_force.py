"""Force preprocessing: tare, weight compensation, rotation to W, low-pass, deadband, bad readings."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from controller.config import ForceConfig
from controller.errors import SensorError
from controller.force import G_WORLD_M_S2, ForcePreprocessor
from controller.kinematics import Kinematics
from controller.types import Fault

T = 0.004
M_HANDLE = 0.7
quaternions = st.tuples(*[st.floats(-1.0, 1.0)] * 4).filter(lambda q: math.hypot(*q) > 0.1)
force_components = st.floats(-100.0, 100.0)
world_forces = st.tuples(force_components, force_components, force_components)


def rotation(quat) -> np.ndarray:
    return Rotation.from_quat(quat).as_matrix()


def reading(f_hand_world, R_world_sensor, bias_N, torque=(0.0, 0.0, 0.0), m=M_HANDLE) -> np.ndarray:
    """The sensor convention of the sim: F = R_world_sensorᵀ (f_hand + m g) + bias."""
    F = R_world_sensor.T @ (np.asarray(f_hand_world, float) + m * G_WORLD_M_S2) + bias_N
    return np.concatenate([F, torque])


def preprocessor(**kw) -> ForcePreprocessor:
    return ForcePreprocessor(ForceConfig(**kw), T, M_HANDLE)


@settings(max_examples=100, deadline=None)
@given(q_tare=quaternions, q_other=quaternions, bias=world_forces)
def test_tare_then_weight_compensation_gives_zero_hands_off_at_any_orientation(q_tare, q_other, bias):
    pre = preprocessor()
    R_tare, R_other = rotation(q_tare), rotation(q_other)
    bias = np.array(bias)
    pre.tare(reading((0.0, 0.0, 0.0), R_tare, bias), R_tare)
    np.testing.assert_allclose(pre.bias_N, bias, atol=1e-12)
    for _ in range(50):
        sample = pre.update(reading((0.0, 0.0, 0.0), R_other, bias), R_other)
    np.testing.assert_allclose(sample.f_raw_world_N, 0.0, atol=1e-12)
    np.testing.assert_allclose(sample.f_world_N, 0.0, atol=1e-12)


def test_tare_on_the_real_robot_at_other_poses():
    kin = Kinematics()
    pre = ForcePreprocessor(ForceConfig(), T, kin.handle_mass_kg)
    bias = np.array([1.5, -2.0, 0.7])
    rng = np.random.default_rng(3)
    q0 = kin.home_q_rad
    R0 = kin.compute(q0).R_world_sensor
    pre.tare(reading((0, 0, 0), R0, bias, m=kin.handle_mass_kg), R0)
    for _ in range(10):
        q = q0 + rng.uniform(-0.8, 0.8, 6)
        R = kin.compute(q).R_world_sensor
        raw = pre.update(reading((0, 0, 0), R, bias, m=kin.handle_mass_kg), R).f_raw_world_N
        np.testing.assert_allclose(raw, 0.0, atol=1e-12)
        # without compensation the handle's weight (6.9 N) would show up
        assert np.linalg.norm(R @ (reading((0, 0, 0), R, bias, m=kin.handle_mass_kg)[:3] - bias)) > 6.0


@settings(max_examples=100, deadline=None)
@given(quat=quaternions, f=world_forces, bias=world_forces)
def test_a_known_world_force_comes_back_and_the_low_pass_follows_its_exact_step_response(quat, f, bias):
    pre = preprocessor(cutoff_hz=15.0)
    R = rotation(quat)
    pre.tare(reading((0, 0, 0), R, np.array(bias)), R)
    alpha = math.exp(-2.0 * math.pi * 15.0 * T)
    for k in range(1, 40):
        sample = pre.update(reading(f, R, np.array(bias)), R)
        np.testing.assert_allclose(sample.f_raw_world_N, f, atol=1e-11)
        y = np.array(f) * (1.0 - alpha**k)  # y(kT) = f (1 - exp(-2π fc kT))
        if np.linalg.norm(y) >= 1.0:
            np.testing.assert_allclose(sample.f_world_N, y, atol=1e-11)


def test_low_pass_attenuates_at_its_cutoff():
    """A 15 Hz sine comes out with gain ≈ 1/sqrt(2) (first order, exact discretisation)."""
    pre = preprocessor(cutoff_hz=15.0, zero_below_deadband=False)
    R = np.eye(3)
    out = []
    for k in range(2000):
        f = (20.0 * math.sin(2 * math.pi * 15.0 * k * T), 0.0, 0.0)
        out.append(pre.update(reading(f, R, np.zeros(3)), R).f_world_N[0])
    amplitude = np.max(np.abs(out[1000:]))
    assert amplitude / 20.0 == pytest.approx(1.0 / math.sqrt(2.0), rel=0.03)


@pytest.mark.parametrize("zero", [True, False])
def test_deadband(zero):
    pre = preprocessor(deadband_N=1.0, zero_below_deadband=zero, cutoff_hz=100.0)
    R = np.eye(3)
    for _ in range(100):
        small = pre.update(reading((0.6, 0.6, 0.0), R, np.zeros(3)), R)  # |f| = 0.85 N
    np.testing.assert_allclose(small.f_world_N, (0.0, 0.0, 0.0) if zero else (0.6, 0.6, 0.0), atol=1e-9)
    for _ in range(100):
        big = pre.update(reading((0.8, 0.8, 0.0), R, np.zeros(3)), R)  # |f| = 1.13 N
    np.testing.assert_allclose(big.f_world_N, (0.8, 0.8, 0.0), atol=1e-9)  # passes unchanged


def test_fault_flags_of_good_and_bad_readings():
    pre = preprocessor()
    good = np.array([299.0, -300.0, 0.0, 29.9, -30.0, 0.0])  # the range limits themselves are valid
    assert pre.check(good, 0.0) == Fault.NONE
    assert pre.check(good, 0.05) == Fault.NONE
    assert pre.check(good, 0.0501) == Fault.SENSOR_STALE
    assert pre.check(good, math.nan) == Fault.SENSOR_STALE
    for i, bad in ((0, math.nan), (2, math.inf), (4, -math.inf)):
        w = good.copy()
        w[i] = bad
        assert pre.check(w, 0.0) == Fault.SENSOR_NONFINITE
    for i, bad in ((1, 300.5), (2, -1000.0), (3, 30.01), (5, -45.0)):
        w = good.copy()
        w[i] = bad
        assert pre.check(w, 0.0) == Fault.SENSOR_RANGE
    w = good.copy()
    w[0] = math.nan
    assert pre.check(w, 1.0) == Fault.SENSOR_NONFINITE | Fault.SENSOR_STALE


@settings(max_examples=200, deadline=None)
@given(
    index=st.integers(0, 5),
    value=st.one_of(
        st.sampled_from([math.nan, math.inf, -math.inf]),
        st.floats(300.0, 1e300, exclude_min=True),
        st.floats(-1e300, -300.0, exclude_max=True),
    ),
)
def test_random_bad_readings_are_flagged(index, value):
    pre = preprocessor()
    w = np.zeros(6)
    w[index] = value
    fault = pre.check(w, 0.0)
    if not math.isfinite(value):
        assert fault == Fault.SENSOR_NONFINITE
    else:
        assert fault == Fault.SENSOR_RANGE  # forces beyond 300 N, torques beyond 30 N·m


def test_tare_refuses_a_bad_reading_and_keeps_the_old_bias():
    pre = preprocessor()
    R = np.eye(3)
    pre.tare(reading((0, 0, 0), R, np.array([1.0, 2.0, 3.0])), R)
    with pytest.raises(SensorError, match="SENSOR_NONFINITE"):
        pre.tare(np.array([math.nan, 0, 0, 0, 0, 0]), R)
    with pytest.raises(SensorError, match="SENSOR_RANGE"):
        pre.tare(np.array([0, 0, 500.0, 0, 0, 0]), R)
    np.testing.assert_allclose(pre.bias_N, (1.0, 2.0, 3.0), atol=1e-12)


def test_planar_deadband_acts_on_the_horizontal_and_vertical_force_separately():
    """Leaning on the handle (3 N down) must not let a 0.6 N horizontal residual through in the planar variant."""
    pre = ForcePreprocessor(ForceConfig(deadband_N=1.0, cutoff_hz=100.0), T, M_HANDLE, planar=True)
    R = np.eye(3)
    pre.tare(reading((0, 0, 0), R, np.zeros(3)), R)
    for f_hand, expected in (((0.6, 0.0, 3.0), (0.0, 0.0, 3.0)), ((1.5, 0.0, 0.5), (1.5, 0.0, 0.0)), ((0.6, 0.0, 0.5), (0, 0, 0))):
        for _ in range(200):  # let the low-pass settle
            out = pre.update(reading(f_hand, R, np.zeros(3)), R)
        np.testing.assert_allclose(out.f_world_N, expected, atol=1e-9)
    spatial = ForcePreprocessor(ForceConfig(deadband_N=1.0, cutoff_hz=100.0), T, M_HANDLE, planar=False)
    spatial.tare(reading((0, 0, 0), R, np.zeros(3)), R)
    for _ in range(200):
        out = spatial.update(reading((0.6, 0.0, 3.0), R, np.zeros(3)), R)
    np.testing.assert_allclose(out.f_world_N, (0.6, 0.0, 3.0), atol=1e-9)  # 3-D: |f| above the deadband passes
