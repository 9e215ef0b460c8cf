"""Metrics on synthetic trajectories against hand-computed values; the damping-profile features."""

from __future__ import annotations

import math

import numpy as np
import pytest

from experiments.errors import ExperimentConfigError
from experiments.known_goal.metrics import PROFILE_POINTS, MetricsConfig, compute_metrics, definitions, normalised_time_profile
from experiments.known_goal.tables import DampingProfile
from experiments.known_goal.summary import damping_shape, stats

T = 0.004  # control period [s]
CFG = MetricsConfig()  # onset 2 N, goal radius 0.03 m


def straight_line(n: int = 501, speed: float = 0.2, force: float = 10.0):
    """Grip along +x at constant speed from (0.1, 0, 0.45), pushed along +x with a constant force."""
    k = np.arange(n)
    t = k * T
    p = np.column_stack([0.1 + speed * T * k, np.zeros(n), np.full(n, 0.45)])
    f = np.tile([force, 0.0, 0.0], (n, 1))
    return t, p, f


def test_straight_line_at_constant_speed():
    t, p, f = straight_line()  # 500 periods of 4 ms: 2.0 s at 0.2 m/s = 0.4 m, to x = 0.5
    m = compute_metrics(t, p, f, t_end_s=2.004, end="released", p_goal_xy_m=(0.5, 0.02), cfg=CFG)
    assert m.completion_time_s == pytest.approx(2.004)  # onset at t = 0 (10 N >= 2 N at once)
    assert m.path_length_m == pytest.approx(0.4)
    assert m.energy_net_J == pytest.approx(10.0 * 0.4)  # F * distance
    assert m.energy_abs_J == pytest.approx(4.0)
    assert m.position_error_m == pytest.approx(0.02)
    assert m.reached is True


def test_onset_needs_horizontal_force_above_threshold():
    t, p, f = straight_line()
    before = t < 0.5 - 1e-9  # 125 periods
    f[before] = [1.5, 0.0, 30.0]  # below 2 N horizontally, however large the vertical force
    p[before] = p[0]  # and at rest
    p[~before, 0] = 0.1 + 0.2 * (t[~before] - 0.5)
    m = compute_metrics(t, p, f, t_end_s=2.004, end="released", p_goal_xy_m=(0.0, 0.0), cfg=CFG)
    assert m.completion_time_s == pytest.approx(2.004 - 0.5)
    assert m.path_length_m == pytest.approx(0.2 * (2.0 - 0.5))
    assert m.energy_net_J == pytest.approx(10.0 * 0.2 * 1.5)


def test_no_force_at_all_starts_the_clock_at_the_first_sample():
    t, p, f = straight_line()
    f[:] = 0.0
    m = compute_metrics(t, p, f, t_end_s=2.004, end="timeout", p_goal_xy_m=(0.5, 0.0), cfg=CFG)
    assert m.completion_time_s == pytest.approx(2.004)
    assert m.energy_abs_J == 0.0
    assert m.reached is False  # a timeout never counts as reached, even at the goal


def test_semicircle_around_the_column_with_tangential_force():
    R, n_seg, F = 0.3, 400, 5.0
    theta = np.linspace(-np.pi / 2, np.pi / 2, n_seg + 1)
    dth = theta[1] - theta[0]
    z = np.linspace(0.40, 0.50, n_seg + 1)  # rising 10 cm: not part of the horizontal path
    p = np.column_stack([R * np.cos(theta), R * np.sin(theta), z])
    tangent = np.column_stack([-np.sin(theta), np.cos(theta), np.zeros_like(theta)])
    f = F * tangent
    t = np.arange(n_seg + 1) * T
    m = compute_metrics(t, p, f, t_end_s=t[-1] + T, end="released", p_goal_xy_m=(0.0, R), cfg=CFG)
    chord = 2 * R * math.sin(dth / 2)
    assert m.path_length_m == pytest.approx(n_seg * chord, rel=1e-12)
    assert m.path_length_m == pytest.approx(math.pi * R, rel=1e-5)
    # work per segment: F t_k . chord_k = F |chord| cos(dth/2) = F R sin(dth); the vertical motion is across f
    assert m.energy_net_J == pytest.approx(n_seg * F * R * math.sin(dth), rel=1e-12)
    assert m.energy_abs_J == pytest.approx(m.energy_net_J, rel=1e-12)
    assert m.position_error_m == pytest.approx(0.0, abs=1e-12)


def test_back_and_forth_net_and_absolute_work_differ():
    # out 0.3 m and back at 0.3 m/s while the hand always pushes +x with 8 N (it brakes on the way back)
    k = np.arange(501)
    x = 0.3 * T * np.minimum(k, 500 - k)
    p = np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])
    f = np.tile([8.0, 0.0, 0.0], (len(k), 1))
    m = compute_metrics(k * T, p, f, t_end_s=2.004, end="released", p_goal_xy_m=(0.0, 0.0), cfg=CFG)
    assert m.path_length_m == pytest.approx(0.6)
    assert m.energy_net_J == pytest.approx(0.0, abs=1e-12)
    assert m.energy_abs_J == pytest.approx(2 * 8.0 * 0.3)


@pytest.mark.parametrize(("error_m", "end", "reached"), [(0.029, "released", True), (0.031, "released", False), (0.0, "fault", False)])
def test_reached_needs_release_within_the_goal_radius(error_m, end, reached):
    t, p, f = straight_line()
    m = compute_metrics(t, p, f, t_end_s=2.004, end=end, p_goal_xy_m=(0.5, error_m), cfg=CFG)
    assert m.position_error_m == pytest.approx(error_m)
    assert m.reached is reached


def test_profile_on_normalised_time_starts_at_onset():
    t, p, f = straight_line()
    onset = 125  # t = 0.5 s
    f[:onset] = 0.0
    d = np.full(len(t), 999.0)
    d[onset:] = np.linspace(100.0, 400.0, len(t) - onset)  # linear in time from onset to the last sample
    prof = normalised_time_profile(t, d, f, CFG)
    np.testing.assert_allclose(prof, np.linspace(100.0, 400.0, PROFILE_POINTS), rtol=1e-12)
    xy = normalised_time_profile(t, p[:, :2], f, CFG)
    assert xy.shape == (PROFILE_POINTS, 2)
    np.testing.assert_allclose(xy[[0, -1], 0], [p[onset, 0], p[-1, 0]])


def test_config_validation_and_definitions_text():
    with pytest.raises(ExperimentConfigError, match=r"metrics.goal_radius_m=-0.01"):
        MetricsConfig(goal_radius_m=-0.01)
    with pytest.raises(ExperimentConfigError, match=r"metrics.onset_force_N=nan"):
        MetricsConfig(onset_force_N=float("nan"))
    text = definitions(MetricsConfig(onset_force_N=3.0, goal_radius_m=0.02))
    assert "onset_force_N (3 N)" in text and "goal_radius_m (0.02 m)" in text and "HORIZONTAL" in text


def test_damping_shape_of_the_thesis_profile():
    # the thesis's description: high while going around (first 30 %), d_min for 55 %, braking to d_max at the end
    t = np.linspace(0.0, 1.0, PROFILE_POINTS)
    d = np.where(t < 0.295, 300.0, np.where(t < 0.845, 100.0, 400.0))
    shape = damping_shape(DampingProfile("VAF", t, d, d, d, 10), d_min=100.0, d_max=400.0)
    assert shape.t_settle == pytest.approx(0.30)
    assert shape.settled_share == pytest.approx(55 / 101)
    assert shape.share_at_min == pytest.approx(55 / 101)
    assert shape.end_peak_fraction == pytest.approx(1.0)


def test_stats_quartiles_and_nan_handling():
    s = stats([1.0, 2.0, 3.0, 4.0, 5.0, float("nan")])
    assert (s.n, s.median, s.p25, s.p75, s.mean) == (5, 3.0, 2.0, 4.0, 3.0)
    assert s.iqr == 2.0
    assert stats([]).n == 0 and math.isnan(stats([]).median)


def test_impulse_and_force_squared_integral_closed_form():
    t, p, f = straight_line(force=10.0)  # 10 N for 500 periods of 4 ms = 2.0 s, then the last sample
    m = compute_metrics(t, p, f, t_end_s=2.004, end="released", p_goal_xy_m=(0.5, 0.0), cfg=CFG)
    assert m.impulse_Ns == pytest.approx(10.0 * 2.0)
    assert m.force_sq_integral_N2s == pytest.approx(100.0 * 2.0)
    # a handle held still under a push: no work at all, but the effort of holding 10 N for 2 s is all there
    still = np.repeat(p[:1], len(p), axis=0)
    m0 = compute_metrics(t, still, f, t_end_s=2.004, end="timeout", p_goal_xy_m=(0.5, 0.0), cfg=CFG)
    assert m0.energy_abs_J == 0.0 and m0.impulse_Ns == pytest.approx(20.0)
    # 3D force: |f| counts the vertical part too
    f3 = np.tile([3.0, 0.0, 4.0], (len(t), 1))
    m3 = compute_metrics(t, p, f3, t_end_s=2.004, end="released", p_goal_xy_m=(0.5, 0.0), cfg=CFG)
    assert m3.impulse_Ns == pytest.approx(5.0 * 2.0) and m3.force_sq_integral_N2s == pytest.approx(25.0 * 2.0)
