"""An objective index of sustained oscillation in a measured interaction force.

Voluntary human motion lies below ~2 Hz; a robot that oscillates against a stiff arm shows up in the
force at higher frequencies (Dimeas & Aspragathos 2016, IEEE Trans. Haptics 9(2)). Over an analysis window
of the force f (n samples, one or more axes):

1. `hf_share`: the share of the force's power above `band_hz`, from the periodogram of the linearly
   detrended, Hann-windowed signal, summed over axes (the DC bin excluded):
       hf_share = sum_{f_k >= band_hz} P_k / sum_{f_k > 0} P_k          in [0, 1]
2. `hf_rms_N`: RMS of the force above `band_hz` (zero-phase 4th-order Butterworth high-pass), summed over
   axes in quadrature: how large the oscillation is.
3. `growth`: RMS of that high-passed force over the window's last third divided by its RMS over the first
   third: > 1 a growing oscillation, ~1 a sustained one (a limit cycle), << 1 a decaying transient.

The force oscillates (the coupled system is unstable) when all three hold (`OscillationThresholds`):
  hf_share >= 0.3   a large part of the force variation is not voluntary;
  hf_rms_N >= 1.0   it is large enough to be felt, well above the FT300 noise (0.1 N) and tremor forces;
  growth >= 0.25    it does not die out within the window: a ringing transient (envelope time constant
                    below ~2 s over a 4 s window) falls far below this, while an oscillation that comes
                    back at every stroke of a back-and-forth motion stays above it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy import signal

from experiments.errors import ExperimentConfigError, check


VOLUNTARY_BAND_HZ = 2.0  # voluntary arm motion lies below this (Dimeas & Aspragathos 2016) [Hz]


@dataclass(frozen=True)
class OscillationThresholds:
    band_hz: float = VOLUNTARY_BAND_HZ  # upper edge of the voluntary band [Hz]
    share_min: float = 0.3  # hf_share at or above this: much of the force variation is not voluntary
    rms_min_N: float = 1.0  # hf_rms_N at or above this: a felt oscillation, not sensor noise or tremor [N]
    growth_min: float = 0.25  # growth at or above this: the oscillation is sustained, recurring or growing

    def __post_init__(self) -> None:
        for name in ("band_hz", "rms_min_N", "growth_min"):
            check.positive(name, getattr(self, name))
        check.in_range("share_min", self.share_min, 0, 1, lo_open=True, hi_open=True)


class OscillationIndex(NamedTuple):
    hf_share: float  # share of the force power above the voluntary band, in [0, 1]
    hf_rms_N: float  # RMS of the force above the voluntary band [N]
    growth: float  # RMS of the high band, last third / first third of the window
    oscillating: bool  # all three thresholds met


def oscillation_index(
    f_N: np.ndarray, dt_s: float, thresholds: OscillationThresholds = OscillationThresholds()
) -> OscillationIndex:
    """Index of a force sampled every dt_s: f_N (n,) or (n, axes) [N] over the analysis window."""
    f = np.asarray(f_N, dtype=float)
    if f.ndim == 1:
        f = f[:, None]
    if f.ndim != 2 or not np.all(np.isfinite(f)):
        raise ExperimentConfigError(f"f_N must be a finite (n,) or (n, axes) array, got shape {np.shape(f_N)}")
    nyquist_hz = 0.5 / dt_s
    if not 0 < thresholds.band_hz < nyquist_hz:
        raise ExperimentConfigError(
            f"band_hz={thresholds.band_hz!r} must be below the Nyquist frequency {nyquist_hz:g} Hz of dt_s={dt_s!r}"
        )
    n = f.shape[0]
    min_n = int(math.ceil(3.0 / (thresholds.band_hz * dt_s)))  # three periods of the band edge
    if n < min_n:
        raise ExperimentConfigError(f"the window holds {n} samples; at least {min_n} are needed (dt_s={dt_s!r})")

    x = signal.detrend(f, axis=0, type="linear") * np.hanning(n)[:, None]
    power = np.sum(np.abs(np.fft.rfft(x, axis=0)) ** 2, axis=1)
    freq_hz = np.fft.rfftfreq(n, dt_s)
    total = float(np.sum(power[1:]))
    hf_share = float(np.sum(power[freq_hz >= thresholds.band_hz]) / total) if total > 0 else 0.0

    sos = signal.butter(4, thresholds.band_hz, btype="highpass", fs=1.0 / dt_s, output="sos")
    hf = signal.sosfiltfilt(sos, f, axis=0)
    hf_sq = np.sum(hf**2, axis=1)
    hf_rms_N = float(math.sqrt(np.mean(hf_sq)))
    third = n // 3
    rms_first = math.sqrt(float(np.mean(hf_sq[:third])))
    rms_last = math.sqrt(float(np.mean(hf_sq[-third:])))
    growth = rms_last / rms_first if rms_first > 0 else (math.inf if rms_last > 0 else 0.0)

    oscillating = (
        hf_share >= thresholds.share_min and hf_rms_N >= thresholds.rms_min_N and growth >= thresholds.growth_min
    )
    return OscillationIndex(hf_share, hf_rms_N, growth, oscillating)
