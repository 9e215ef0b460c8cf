"""The admittance filter m dv/dt + d v = f against its closed-form solution (eqs. 2.8, 2.15)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.admittance import AdmittanceFilter
from controller.errors import ConfigError

T = 0.004
masses = st.floats(0.5, 200.0)
dampings = st.floats(5.0, 2000.0)
forces = st.floats(-300.0, 300.0)


@settings(max_examples=100, deadline=None)
@given(m=masses, d=dampings, f=forces, m_z=masses, d_z=dampings, f_z=forces)
def test_step_response_equals_the_analytic_first_order_response_at_every_sample(m, d, f, m_z, d_z, f_z):
    filt = AdmittanceFilter(T)
    force = np.array([f, -0.5 * f, f_z])
    for k in range(1, 301):
        v = np.array(filt.step(force, m, d, m_z, d_z))
        t = k * T
        v_xy = f / d * (1.0 - math.exp(-t * d / m))  # v(t) = f/d (1 - exp(-t d/m))
        v_z = f_z / d_z * (1.0 - math.exp(-t * d_z / m_z))
        expected = np.array([v_xy, -0.5 * v_xy, v_z])
        np.testing.assert_allclose(v, expected, rtol=1e-12, atol=1e-14)


def test_steady_speed_is_f_over_d_and_the_time_constant_is_m_over_d():
    m, d, f = 10.0, 100.0, 20.0  # IAF-L, tau = m/d = 0.1 s = 25 periods
    filt = AdmittanceFilter(T)
    force = np.array([f, 0.0, 0.0])
    v = [filt.step(force, m, d, 25.0, 250.0)[0] for _ in range(2000)]
    assert v[24] == pytest.approx(f / d * (1.0 - math.exp(-1.0)), rel=1e-12)  # t = tau: 63.2 %
    assert v[-1] == pytest.approx(f / d, rel=1e-12)


def test_not_forward_euler_at_low_mass():
    # Forward Euler would give v[1] = T f / m = 0.004 f; the exact step gives (1 - e^-0.4) f / d.
    filt = AdmittanceFilter(T)
    v1 = filt.step(np.array([100.0, 0.0, 0.0]), 1.0, 100.0, 1.0, 100.0)[0]
    assert v1 == pytest.approx((1.0 - math.exp(-0.4)), rel=1e-12)
    assert abs(v1 - T * 100.0 / 1.0) > 0.05


@settings(max_examples=100, deadline=None)
@given(m1=masses, d1=dampings, m2=masses, d2=dampings, f=forces, n=st.integers(1, 200))
def test_velocity_is_continuous_when_m_and_d_change(m1, d1, m2, d2, f, n):
    filt = AdmittanceFilter(T)
    force = np.array([f, 0.0, 0.0])
    for _ in range(n):
        v_before = filt.step(force, m1, d1, m1, d1)[0]
    v_after = filt.step(force, m2, d2, m2, d2)[0]
    a2 = math.exp(-d2 * T / m2)
    # the state carries over unchanged: the new step starts from v_before, not from m1 v_before / m2
    assert v_after == pytest.approx(a2 * v_before + (1.0 - a2) * f / d2, rel=1e-12, abs=1e-15)
    # and moves by at most the fraction (1 - a2) of the distance to the new steady speed
    assert abs(v_after - v_before) <= -math.expm1(-d2 * T / m2) * abs(f / d2 - v_before) * (1 + 1e-9) + 1e-14


@settings(max_examples=100, deadline=None)
@given(m=st.floats(1e-3, 1e4), d=st.floats(1e-2, 1e5), v0=st.floats(-5.0, 5.0), f=forces)
def test_stable_and_monotone_for_every_positive_m_and_d(m, d, v0, f):
    filt = AdmittanceFilter(T)
    filt.set_velocity((v0, v0, v0))
    v_ss = f / d
    prev = v0
    for _ in range(50):
        v = filt.step(np.array([f, f, f]), m, d, m, d)[0]
        assert math.isfinite(v)
        assert min(prev, v_ss) - 1e-12 <= v <= max(prev, v_ss) + 1e-12  # first order: no overshoot
        prev = v


def test_xy_and_z_have_their_own_parameters():
    filt = AdmittanceFilter(T)
    for _ in range(5000):
        v = filt.step(np.array([10.0, 10.0, 10.0]), 10.0, 100.0, 25.0, 250.0)
    assert v == pytest.approx((0.1, 0.1, 0.04), rel=1e-12)


def test_set_velocity_overwrites_the_state():
    filt = AdmittanceFilter(T)
    filt.set_velocity(np.array([0.1, -0.2, 0.3]))
    assert filt.velocity == (0.1, -0.2, 0.3)
    a = math.exp(-100.0 * T / 10.0)
    assert filt.step(np.zeros(3), 10.0, 100.0, 10.0, 100.0) == pytest.approx((0.1 * a, -0.2 * a, 0.3 * a))


@pytest.mark.parametrize("period", [0.0, -0.004, math.nan, math.inf])
def test_bad_period_is_rejected(period):
    with pytest.raises(ConfigError, match="period_s"):
        AdmittanceFilter(period)
