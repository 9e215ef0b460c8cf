"""Tremor: a narrow spectral peak at the volunteer's frequency with the set RMS; force noise RMS and band."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from human_model.tremor import FORCE_NOISE_CORNER_HZ, ForceNoise, NormalStream, Tremor

DT = 0.004


def _psd(x: np.ndarray, dt: float, seg: int = 2048) -> tuple[np.ndarray, np.ndarray]:
    """Averaged periodogram (Hann windows, half overlap) of a 1-D signal."""
    w = np.hanning(seg)
    starts = range(0, len(x) - seg + 1, seg // 2)
    p = np.mean([np.abs(np.fft.rfft(w * (x[s:s + seg] - x[s:s + seg].mean()))) ** 2 for s in starts], axis=0)
    return np.fft.rfftfreq(seg, dt), p


@settings(max_examples=15, deadline=None)
@given(st.floats(8.0, 12.0), st.floats(2e-5, 2e-4), st.integers(0, 2**32 - 1))
def test_tremor_peaks_at_its_frequency_with_its_rms(freq: float, amp: float, seed: int) -> None:
    tremor = Tremor(freq, amp, NormalStream(np.random.default_rng(seed)))
    x = np.array([tremor.step(DT) for _ in range(40_000)])  # 160 s, (n, 3)
    spectra = [_psd(x[:, axis], DT) for axis in range(3)]
    f, p = spectra[0][0], np.mean([s[1] for s in spectra], axis=0)
    smooth = np.convolve(p, np.ones(9) / 9, mode="same")  # ±0.5 Hz: tames the periodogram's scatter
    peak = f[np.argmax(smooth)]
    assert abs(peak - freq) < 0.05 * freq  # the peak's width is ±ζ·freq = ±0.1·freq
    band = (f > freq - 2.0) & (f < freq + 2.0)
    assert p[band].sum() / p.sum() > 0.6  # narrow band: most power within ±2 Hz of the peak
    assert np.sqrt(np.mean(x**2)) == pytest.approx(amp, rel=0.1)


def test_force_noise_has_its_rms_and_a_low_frequency_band() -> None:
    noise = ForceNoise(0.4, NormalStream(np.random.default_rng(3)))
    x = np.array([noise.step(DT) for _ in range(50_000)])
    assert np.sqrt(np.mean(x**2, axis=0)) == pytest.approx([0.4] * 3, rel=0.1)
    f, p = _psd(x[:, 0], DT)
    corner = f[np.argmin(np.abs(p - p[1:4].mean() / 2.0))]  # first-order: half power at the corner
    assert corner == pytest.approx(FORCE_NOISE_CORNER_HZ, rel=0.35)


def test_noise_is_fixed_by_the_seed() -> None:
    def trace(seed: int) -> np.ndarray:
        normals = NormalStream(np.random.default_rng(seed))
        tremor, noise = Tremor(10.0, 1e-4, normals), ForceNoise(0.3, normals)
        return np.array([tremor.step(DT) + noise.step(DT) for _ in range(5000)])

    assert np.array_equal(trace(1), trace(1))
    assert not np.array_equal(trace(1), trace(2))
