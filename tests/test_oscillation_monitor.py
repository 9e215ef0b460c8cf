"""The online oscillation monitor (controller/oscillation_monitor.py): its 4th-order Butterworth high-pass, the
index's delay, voluntary motion, the hysteresis and the extra damping in closed form, and its wiring in the
controller."""

import cmath
import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.config import ControllerConfig
from controller.controller import AdmittanceController
from controller.errors import ConfigError
from controller.force import G_WORLD_M_S2
from controller.kinematics import Kinematics
from controller.oscillation_monitor import OscillationConfig, OscillationMonitor, highpass_biquad
from controller.types import Measurement

T = 0.004
FS = 1.0 / T
CFG = OscillationConfig(enabled=True)  # band 2 Hz, window 0.25 s, threshold 3 N, release 0.5, rise 1000, max 400, relax 2 s


def butterworth_hp_gain(f_hz: float, band_hz: float) -> float:
    """|H| of the analog 4th-order Butterworth high-pass."""
    return 1.0 / math.sqrt(1.0 + (band_hz / f_hz) ** 8)


def minimum_jerk(s):
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s * s)


def run(forces: np.ndarray, cfg: OscillationConfig = CFG):
    """Feed (n, 3) forces one period at a time; the reports."""
    monitor = OscillationMonitor(cfg, T)
    return [monitor.update(f) for f in map(tuple, forces.tolist())]


def times(duration_s: float) -> np.ndarray:
    return np.arange(1, int(round(duration_s / T)) + 1) * T


def on_x(x: np.ndarray) -> np.ndarray:
    return np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])


def first_trip_s(reports, t: np.ndarray) -> float:
    for r, tk in zip(reports, t):
        if r.tripped:
            return float(tk)
    return math.nan


# --- 1. the high-pass ----------------------------------------------------------------------------------------------


def test_the_biquad_cascade_is_the_prewarped_bilinear_4th_order_butterworth_high_pass():
    band = CFG.band_hz
    qs = (1.0 / (2.0 * math.cos(math.pi / 8.0)), 1.0 / (2.0 * math.cos(3.0 * math.pi / 8.0)))  # 4th-order Butterworth
    sections = [highpass_biquad(band, T, q) for q in qs]

    def response(f_hz: float) -> complex:
        z_inv = cmath.exp(-2j * math.pi * f_hz * T)
        h = 1.0
        for b0, b1, b2, a1, a2 in sections:
            h *= (b0 + b1 * z_inv + b2 * z_inv**2) / (1.0 + a1 * z_inv + a2 * z_inv**2)
        return h

    k_band = math.tan(math.pi * band * T)
    for f in np.geomspace(0.05, 120.0, 60):
        warped = 1.0 / math.sqrt(1.0 + (k_band / math.tan(math.pi * f * T)) ** 8)  # exact after the bilinear map
        assert abs(response(f)) == pytest.approx(warped, rel=1e-9, abs=1e-15)
    assert abs(response(band)) == pytest.approx(1.0 / math.sqrt(2.0), rel=1e-12)  # -3 dB exactly at the band
    assert abs(response(1e-9)) < 1e-20 and abs(response(FS / 2.0)) == pytest.approx(1.0, rel=1e-12)
    for b0, b1, b2, a1, a2 in sections:  # each section stable
        assert all(abs(p) < 1.0 for p in np.roots([1.0, a1, a2]))


@pytest.mark.parametrize(
    ("f_over_band", "gain"),
    [(1.0, 1.0 / math.sqrt(2.0)), (0.5, 1.0 / math.sqrt(1.0 + 2.0**8)), (5.0, 1.0), (1.5, butterworth_hp_gain(3.0, 2.0))],
)
def test_the_settled_index_of_a_sinusoid_is_its_rms_times_the_butterworth_gain(f_over_band, gain):
    amplitude = 40.0
    f = f_over_band * CFG.band_hz
    cfg = dataclasses.replace(CFG, threshold_N=1e6)  # the index does not depend on tripping
    t = times(12.0)
    reports = run(on_x(amplitude * np.sin(2.0 * math.pi * f * t + 0.3)), cfg)
    settled = np.array([r.index_N for r in reports])[t > 6.0]  # 6 s: an integer number of periods at every f
    # the exponential average passes the mean of |hp|² unchanged: average the square over whole periods
    rms = math.sqrt(float(np.mean(settled**2)))
    assert rms == pytest.approx(amplitude / math.sqrt(2.0) * gain, rel=0.02)
    assert abs(rms - amplitude / math.sqrt(2.0) * butterworth_hp_gain(f, CFG.band_hz)) < 0.01 * rms
    if f_over_band == 5.0:
        assert settled.min() > 0.9 * rms  # the 2f ripple of the 0.25 s average is small well above the band


def test_the_index_sums_the_power_of_the_three_axes():
    t = times(8.0)
    x = 10.0 * np.sin(2.0 * math.pi * 6.0 * t)
    three = np.column_stack([x, 0.5 * np.sin(2.0 * math.pi * 9.0 * t) * 10.0, -x])
    single = np.array([r.index_N for r in run(on_x(x))])[t > 4.0]
    both = np.array([r.index_N for r in run(three)])[t > 4.0]
    g6, g9 = butterworth_hp_gain(6.0, 2.0), butterworth_hp_gain(9.0, 2.0)
    assert math.sqrt(np.mean(single**2)) == pytest.approx(10.0 / math.sqrt(2) * g6, rel=0.01)
    expected = math.sqrt(2 * (10.0 * g6) ** 2 / 2 + (5.0 * g9) ** 2 / 2)
    assert math.sqrt(np.mean(both**2)) == pytest.approx(expected, rel=0.01)


# --- 2. a growing oscillation ----------------------------------------------------------------------------------------

GROWTH_PER_S = (0.5, 0.8, 1.0, 1.5, 2.0)
PHASES = (0.0, 1.0, 2.0)


def slow_voluntary(t: np.ndarray) -> np.ndarray:
    """A 20 N push taken up over 2 s, with a 0.3 Hz, 5 N variation, in x and y."""
    push = minimum_jerk(t / 2.0) * (20.0 + 5.0 * np.sin(2.0 * math.pi * 0.3 * t))
    return np.column_stack([push, 0.5 * push, np.zeros_like(t)])


def growing_trip_delay(growth_per_s: float, phase: float, a0_N: float = 0.2):
    """(crossing time of the 3 Hz component's RMS a0 e^{σt}/√2 through threshold_N, trip time, reports)."""
    t_cross = math.log(CFG.threshold_N * math.sqrt(2.0) / a0_N) / growth_per_s
    t = times(t_cross + 2.0)
    forces = slow_voluntary(t)
    forces[:, 0] += a0_N * np.exp(growth_per_s * t) * np.sin(2.0 * math.pi * 3.0 * t + phase)
    reports = run(forces)
    return t_cross, first_trip_s(reports, t), reports


def test_a_growing_3hz_oscillation_on_a_voluntary_push_trips_the_monitor():
    t_cross, t_trip, reports = growing_trip_delay(0.8, 0.0)  # 0.2 N e^{0.8 t}: crosses 3 N RMS at t = 3.82 s
    assert not math.isnan(t_trip)
    k = int(round(t_trip / T)) - 1
    assert reports[k].index_N >= CFG.threshold_N and reports[k].trips == 1
    assert all(not r.tripped and r.d_add_Ns_per_m == 0.0 for r in reports[:k])
    assert t_trip > t_cross  # the average lags; it never trips before the oscillation reaches the threshold


@pytest.mark.parametrize("growth", GROWTH_PER_S)
def test_a_growing_oscillation_trips_after_its_rms_crosses_the_threshold_within_two_windows(growth):
    # the documented bound: within 2 window_s (measured 0.19-0.38 s at the default 0.25 s window)
    for phase in PHASES:
        t_cross, t_trip, _ = growing_trip_delay(growth, phase)
        assert t_cross < t_trip <= t_cross + 2.0 * CFG.window_s, (growth, phase, t_trip - t_cross)


# --- 3. a step of the oscillation's RMS -------------------------------------------------------------------------------


@pytest.mark.parametrize("cfg", [CFG, dataclasses.replace(CFG, window_s=1.0, threshold_N=10.0)])
def test_a_step_of_the_3hz_rms_to_twice_the_threshold_trips_within_window_ln_4_3_plus_a_period(cfg):
    t0 = 3.0  # the voluntary push has settled
    bound = cfg.window_s * math.log(4.0 / 3.0) + 1.0 / 3.0  # the average's delay + one period at 3 Hz
    amplitude = 2.0 * cfg.threshold_N * math.sqrt(2.0)  # RMS 2 x threshold
    for phase in np.linspace(0.0, 2.0 * math.pi, 12, endpoint=False):
        t = times(t0 + 2.0)
        forces = slow_voluntary(t)
        forces[:, 2] += np.where(t > t0, amplitude * np.sin(2.0 * math.pi * 3.0 * (t - t0) + phase), 0.0)
        t_trip = first_trip_s(run(forces, cfg), t)
        assert t0 + cfg.window_s * math.log(4.0 / 3.0) <= t_trip <= t0 + bound, (phase, t_trip - t0)


def test_the_average_alone_reaches_the_threshold_at_window_ln_4_3():
    # well above the band the biquads pass a switched-on sinusoid almost at once: the delay is the average's own
    t0 = 1.0
    amplitude = 2.0 * CFG.threshold_N * math.sqrt(2.0) / butterworth_hp_gain(60.0, CFG.band_hz)
    t = times(t0 + 1.0)
    forces = on_x(np.where(t > t0, amplitude * np.sin(2.0 * math.pi * 60.0 * (t - t0)), 0.0))
    delay = first_trip_s(run(forces), t) - t0
    assert delay == pytest.approx(CFG.window_s * math.log(4.0 / 3.0), abs=3 * T)  # 0.072 s


# --- 4. voluntary motion never trips ------------------------------------------------------------------------------------


@st.composite
def voluntary_signals(draw, amplitude_sum_N: float):
    n = draw(st.integers(1, 4))
    freqs = draw(st.lists(st.floats(0.05, 1.0), min_size=n, max_size=n))
    weights = draw(st.lists(st.floats(0.0, 1.0), min_size=n, max_size=n))
    total = draw(st.floats(0.0, amplitude_sum_N))
    amps = [total * w / sum(weights) if sum(weights) > 0 else 0.0 for w in weights]
    phases = draw(st.lists(st.floats(0.0, 2.0 * math.pi), min_size=n, max_size=n))
    directions = draw(st.lists(st.tuples(*[st.floats(-1.0, 1.0)] * 3).filter(lambda u: math.hypot(*u) > 0.1),
                               min_size=n, max_size=n))
    offset = draw(st.tuples(*[st.floats(-60.0, 60.0)] * 3))
    return freqs, amps, phases, directions, offset


FADE_IN_S = 3.0  # the operator takes the force up over 3 s (minimum jerk): the monitor starts at rest


def voluntary_force(signal, duration_s: float = 20.0):
    freqs, amps, phases, directions, offset = signal
    t = times(duration_s)
    forces = np.tile(np.asarray(offset, float), (len(t), 1))
    for f, a, ph, u in zip(freqs, amps, phases, directions):
        u = np.asarray(u) / math.hypot(*u)
        forces += a * np.sin(2.0 * math.pi * f * t + ph)[:, None] * u[None, :]
    return t, forces * minimum_jerk(t / FADE_IN_S)[:, None]


def assert_never_trips(reports):
    peak = max(r.index_N for r in reports)
    assert peak < CFG.threshold_N, f"peak index {peak:.4f} N"
    assert all(not r.tripped and r.trips == 0 and r.d_add_Ns_per_m == 0.0 for r in reports)


@settings(max_examples=60, deadline=None)
@given(signal=voluntary_signals(amplitude_sum_N=60.0))
def test_voluntary_sinusoids_below_1hz_never_trip(signal):
    # amplitudes summing to at most the strategy's bound (the 60 N corner has its own test below)
    _, forces = voluntary_force(signal)
    assert_never_trips(run(forces))


def test_a_60N_1hz_voluntary_oscillation_never_trips():
    t, forces = voluntary_force(([1.0], [60.0], [0.0], [(1.0, 0.0, 0.0)], (0.0, 0.0, 0.0)))
    reports = run(forces)
    assert max(r.index_N for r, tk in zip(reports, t) if tk > 8.0) < CFG.threshold_N  # steady state, after the fade
    assert_never_trips(reports)


def minimum_jerk_ramp(F_N: float, duration_s: float, direction=(1.0, 0.0, 0.0), start_s: float = 0.5,
                      down_after_s: float | None = None) -> np.ndarray:
    t = times(12.0)
    level = F_N * minimum_jerk((t - start_s) / duration_s)
    if down_after_s is not None:
        level -= F_N * minimum_jerk((t - start_s - down_after_s) / duration_s)
    u = np.asarray(direction, float) / math.hypot(*direction)
    return level[:, None] * u[None, :]


@pytest.mark.parametrize(("F_N", "duration_s"), [(60.0, 0.6), (60.0, 1.0), (60.0, 3.0), (58.0, 0.5), (30.0, 0.5)])
def test_minimum_jerk_force_ramps_never_trip(F_N, duration_s):
    assert_never_trips(run(minimum_jerk_ramp(F_N, duration_s, down_after_s=4.0)))  # up, hold, and back down


@settings(max_examples=60, deadline=None)
@given(F_N=st.floats(0.0, 55.0), duration_s=st.floats(0.5, 5.0), start_s=st.floats(0.0, 2.0),
       direction=st.tuples(*[st.floats(-1.0, 1.0)] * 3).filter(lambda u: math.hypot(*u) > 0.1))
def test_minimum_jerk_ramps_up_to_55N_over_at_least_half_a_second_never_trip(F_N, duration_s, start_s, direction):
    assert_never_trips(run(minimum_jerk_ramp(F_N, duration_s, direction, start_s, down_after_s=duration_s + 1.0)))


def test_a_60N_minimum_jerk_ramp_over_half_a_second_never_trips():
    assert_never_trips(run(minimum_jerk_ramp(60.0, 0.5)))


# --- 5. hysteresis, rise and relaxation of the extra damping -----------------------------------------------------------


@pytest.mark.parametrize(
    "cfg",
    [CFG, dataclasses.replace(CFG, release_ratio=0.8, rise_Ns_per_m_s=250.0, d_add_max_Ns_per_m=100.0, relax_s=0.5)],
)
def test_hysteresis_rise_cap_and_relaxation_in_closed_form(cfg):
    t = times(8.0)
    burst = (t > 0.5) & (t <= 1.5)  # 1 s of a 3 Hz oscillation at RMS ≈ 2.8 x threshold, then nothing
    reports = run(on_x(np.where(burst, 12.0 * np.sin(2.0 * math.pi * 3.0 * (t - 0.5)), 0.0)), cfg)
    index = np.array([r.index_N for r in reports])
    tripped = np.array([r.tripped for r in reports])
    d_add = np.array([r.d_add_Ns_per_m for r in reports])
    k_trip = int(np.argmax(tripped))
    k_clear = k_trip + int(np.argmax(~tripped[k_trip:]))
    assert tripped[k_trip] and not tripped[k_clear] and k_clear > k_trip
    # trips once, at the threshold; stays tripped down to release_ratio x threshold, clears below it
    assert index[k_trip] >= cfg.threshold_N and np.all(index[:k_trip] < cfg.threshold_N)
    assert np.all(index[k_trip:k_clear] >= cfg.release_ratio * cfg.threshold_N)
    assert index[k_clear] < cfg.release_ratio * cfg.threshold_N
    assert np.any(index[k_trip:k_clear] < cfg.threshold_N)  # the hysteresis band was crossed while tripped
    assert not tripped[k_clear:].any() and reports[-1].trips == 1
    assert np.all(d_add[:k_trip] == 0.0)
    # while tripped: d_add = min(n rise T, d_add_max) for the n-th tripped period
    n = np.arange(1, k_clear - k_trip + 1)
    np.testing.assert_allclose(d_add[k_trip:k_clear], np.minimum(n * cfg.rise_Ns_per_m_s * T, cfg.d_add_max_Ns_per_m),
                               rtol=1e-12)
    assert d_add[k_clear - 1] == cfg.d_add_max_Ns_per_m  # tripped long enough to reach the cap, never above
    # once cleared: d_add = d_add_max exp(-j T / relax_s) for the j-th period after
    j = np.arange(1, len(t) - k_clear + 1)
    np.testing.assert_allclose(d_add[k_clear:], cfg.d_add_max_Ns_per_m * np.exp(-j * T / cfg.relax_s), rtol=1e-9)


def test_reset_clears_the_index_the_trip_and_the_extra_damping():
    monitor = OscillationMonitor(CFG, T)
    for f in on_x(12.0 * np.sin(2.0 * math.pi * 3.0 * times(1.0))).tolist():
        monitor.update(tuple(f))
    assert monitor.report.tripped and monitor.report.d_add_Ns_per_m > 0.0
    monitor.reset()
    assert monitor.report == (0.0, False, 0, 0.0)
    assert monitor.apply(10.0, 100.0) == (10.0, 100.0)
    assert monitor.update((0.0, 0.0, 0.0)) == (0.0, False, 0, 0.0)  # the filters' state is gone too


# --- 6. apply and the configuration -------------------------------------------------------------------------------------


@settings(max_examples=100, deadline=None)
@given(m=st.floats(0.5, 80.0), d=st.floats(5.0, 600.0), periods=st.integers(1, 150))
def test_apply_adds_exactly_d_add_and_keeps_m_over_d(m, d, periods):
    monitor = OscillationMonitor(CFG, T)
    assert monitor.apply(m, d) == (m, d)  # nothing added yet: unchanged
    for f in on_x(12.0 * np.sin(2.0 * math.pi * 3.0 * times(0.3 + periods * T))).tolist():
        report = monitor.update(tuple(f))
    assert report.d_add_Ns_per_m > 0.0
    m_new, d_new = monitor.apply(m, d)
    assert d_new - d == pytest.approx(report.d_add_Ns_per_m, rel=1e-12)
    assert m_new / d_new == pytest.approx(m / d, rel=1e-12)  # the time constant m/d is kept
    assert m_new > m


@pytest.mark.parametrize("band_hz", [125.0, 200.0, 1e6])
def test_a_band_at_or_above_nyquist_is_refused_naming_oscillation_band_hz(band_hz):
    with pytest.raises(ConfigError, match=r"oscillation\.band_hz"):
        ControllerConfig(oscillation=OscillationConfig(enabled=True, band_hz=band_hz))
    with pytest.raises(ConfigError, match=r"oscillation\.band_hz"):
        ControllerConfig(oscillation=OscillationConfig(band_hz=band_hz))  # even while the stage is off
    with pytest.raises(ConfigError, match=r"oscillation\.band_hz"):
        OscillationMonitor(OscillationConfig(band_hz=band_hz), T)
    with pytest.raises(ConfigError, match=r"oscillation\.band_hz"):
        ControllerConfig.from_dict({"oscillation": {"band_hz": band_hz}})


def test_the_nyquist_limit_follows_the_period():
    ControllerConfig(oscillation=OscillationConfig(band_hz=124.0))  # below 125 Hz at 4 ms
    with pytest.raises(ConfigError, match=r"oscillation\.band_hz"):
        ControllerConfig(period_s=0.01, force=dataclasses.replace(ControllerConfig().force, cutoff_hz=15.0),
                         oscillation=OscillationConfig(band_hz=60.0))  # above 50 Hz at 10 ms


@pytest.mark.parametrize("key", ["band_hz", "window_s", "threshold_N", "rise_Ns_per_m_s", "relax_s"])
@pytest.mark.parametrize("value", [-1.0, 0.0, math.nan, math.inf])
def test_non_positive_values_name_their_key(key, value):
    with pytest.raises(ConfigError, match=key):
        OscillationConfig(**{key: value})
    with pytest.raises(ConfigError, match=rf"oscillation.*{key}"):
        ControllerConfig.from_dict({"oscillation": {key: value}})


@pytest.mark.parametrize(
    ("kwargs", "key"),
    [
        ({"d_add_max_Ns_per_m": -1.0}, "d_add_max_Ns_per_m"),
        ({"release_ratio": 0.0}, "release_ratio"),
        ({"release_ratio": -0.5}, "release_ratio"),
        ({"release_ratio": 1.5}, "release_ratio"),
        ({"enabled": "yes"}, "enabled"),
    ],
)
def test_other_invalid_values_name_their_key(kwargs, key):
    with pytest.raises(ConfigError, match=key):
        OscillationConfig(**kwargs)


def test_a_zero_cap_and_a_release_ratio_of_one_are_accepted():
    cfg = OscillationConfig(enabled=True, d_add_max_Ns_per_m=0.0, release_ratio=1.0)
    monitor = OscillationMonitor(cfg, T)
    for f in on_x(12.0 * np.sin(2.0 * math.pi * 3.0 * times(1.0))).tolist():
        report = monitor.update(tuple(f))
    assert report.tripped and report.d_add_Ns_per_m == 0.0
    assert monitor.apply(10.0, 100.0) == (10.0, 100.0)


# --- 7. in the controller -----------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def kin():
    return Kinematics()


def test_in_the_controller_a_growing_3hz_force_trips_the_monitor_and_adds_damping(kin):
    cfg = dataclasses.replace(ControllerConfig.preset("IAF-L"), oscillation=OscillationConfig(enabled=True))
    ctl = AdmittanceController(cfg, kin)
    q = kin.home_q_rad.copy()

    def reading(f_hand_world):
        R = kin.compute(q).R_world_sensor
        return np.concatenate([R.T @ (np.asarray(f_hand_world, float) + kin.handle_mass_kg * G_WORLD_M_S2), np.zeros(3)])

    ctl.tare(reading((0.0, 0.0, 0.0)), q)
    p0 = kin.compute(q).p_world_grip
    ctl.reset(q, np.array([0.0, 0.5, p0[2]]), 0.0)
    shadow = OscillationMonitor(cfg.oscillation, T)  # fed the controller's preprocessed force
    tripped_at, after = None, 0
    for k in range(1, 1000):
        t = k * T
        f = (0.5 * math.exp(1.5 * t) * math.sin(2.0 * math.pi * 3.0 * t), 5.0 * float(minimum_jerk(t / 1.0)), 0.0)
        res = ctl.step(Measurement(t, reading(f), t, q, np.zeros(6)))
        q = res.command.q_ref_rad
        diag = res.diag
        assert not diag.holding
        stages, law = diag.stages, diag.law
        assert stages is not None and math.isnan(stages.tank_J) and stages.tank_refusals == 0
        expected = shadow.update(tuple(diag.f_world_N.tolist()))
        assert (stages.osc_index_N, stages.osc_tripped, stages.osc_trips, stages.d_add_Ns_per_m) == expected
        d_add = stages.d_add_Ns_per_m
        assert law.d_xy_Ns_per_m == pytest.approx(100.0 + d_add, rel=1e-12)  # IAF-L's d + the extra damping
        assert law.m_xy_kg == pytest.approx(10.0 * (100.0 + d_add) / 100.0, rel=1e-12)  # m/d kept
        assert law.d_z_Ns_per_m == pytest.approx(250.0 + d_add, rel=1e-12)
        assert law.m_z_kg == pytest.approx(25.0 * (250.0 + d_add) / 250.0, rel=1e-12)
        if stages.osc_tripped:
            tripped_at = t if tripped_at is None else tripped_at
            after += 1
        else:
            assert tripped_at is None and d_add == 0.0 and law.d_xy_Ns_per_m == 100.0
        if after == 150:
            break
    assert tripped_at is not None, "the growing oscillation never tripped the monitor"
    assert stages.osc_trips == 1
    assert stages.d_add_Ns_per_m == cfg.oscillation.d_add_max_Ns_per_m  # 150 periods x 4 N·s/m > the 400 cap
    assert law.d_xy_Ns_per_m == pytest.approx(500.0) and law.d_xy_Ns_per_m > 100.0 + 0.0
