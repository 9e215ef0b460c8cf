"""The oscillation index on closed-form force signals."""

import math

import numpy as np
import pytest

from experiments.errors import ExperimentConfigError
from experiments.stability.oscillation import OscillationThresholds, oscillation_index

DT_S = 0.004
T_S = np.arange(0.0, 5.0, DT_S)


def voluntary(t: np.ndarray) -> np.ndarray:
    """A 20 N push with a 2 N, 0.5 Hz voluntary variation."""
    return 20.0 + 2.0 * np.sin(2 * np.pi * 0.5 * t)


def test_growing_8hz_oscillation_is_detected_and_voluntary_force_is_not():
    growing = 0.5 * np.exp(0.5 * T_S) * np.sin(2 * np.pi * 8.0 * T_S)  # 0.5 N -> 6 N in 5 s
    osc = oscillation_index(voluntary(T_S) + growing, DT_S)
    calm = oscillation_index(voluntary(T_S), DT_S)
    assert osc.oscillating and not calm.oscillating
    assert osc.hf_share > 0.3 and calm.hf_share < 0.01
    # growth = RMS over the last third / first third of exp(0.5 t): about exp(0.5 * 2 * 5/3) = 5.3
    assert osc.growth == pytest.approx(math.exp(0.5 * 5.0 * 2 / 3), rel=0.15)


def test_share_and_rms_of_a_pure_tone_above_the_band():
    a_N = 3.0
    idx = oscillation_index(a_N * np.sin(2 * np.pi * 6.0 * T_S), DT_S)
    assert idx.hf_share == pytest.approx(1.0, abs=1e-3)
    assert idx.hf_rms_N == pytest.approx(a_N / math.sqrt(2), rel=0.02)
    assert idx.growth == pytest.approx(1.0, abs=0.05)
    assert idx.oscillating


def test_decaying_ringing_is_not_sustained():
    ringing = 6.0 * np.exp(-2.0 * T_S) * np.sin(2 * np.pi * 8.0 * T_S)
    idx = oscillation_index(voluntary(T_S) + ringing, DT_S)
    assert idx.growth < 0.05
    assert not idx.oscillating


def test_bursts_recurring_at_every_stroke_count_as_oscillation():
    t = np.arange(0.0, 4.0, DT_S)  # a 4 s window, as the stability sweep analyses
    bursts = 4.0 * np.abs(np.sin(2 * np.pi * 0.4 * t)) ** 4 * np.sin(2 * np.pi * 8.0 * t)  # twice per 0.4 Hz stroke
    idx = oscillation_index(voluntary(t) + bursts, DT_S)
    assert idx.growth > 0.25
    assert idx.oscillating


def test_sensor_noise_alone_is_below_the_amplitude_floor():
    rng = np.random.default_rng(0)
    f = np.stack([voluntary(T_S), np.zeros_like(T_S), np.zeros_like(T_S)], axis=1) + rng.normal(0, 0.1, (T_S.size, 3))
    idx = oscillation_index(f, DT_S)
    assert idx.hf_rms_N < 0.3
    assert not idx.oscillating


def test_axes_add_in_power():
    tone = 2.0 * np.sin(2 * np.pi * 5.0 * T_S)
    one = oscillation_index(tone, DT_S)
    two = oscillation_index(np.stack([tone, tone], axis=1), DT_S)
    assert two.hf_rms_N == pytest.approx(math.sqrt(2) * one.hf_rms_N, rel=1e-9)


def test_bad_inputs_are_rejected():
    with pytest.raises(ExperimentConfigError, match="Nyquist"):
        oscillation_index(np.zeros(1000), DT_S, OscillationThresholds(band_hz=200.0))
    with pytest.raises(ExperimentConfigError, match="at least"):
        oscillation_index(np.zeros(10), DT_S)
    with pytest.raises(ExperimentConfigError, match="share_min"):
        OscillationThresholds(share_min=1.5)
