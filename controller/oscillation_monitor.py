"""Online oscillation detection and adaptation inside the 4 ms loop (after Dimeas & Aspragathos, IEEE Trans.
Haptics 9(2), 2016: an instability index from the high-frequency content of the measured force, and an
adaptation of the admittance while it is above a threshold).

Voluntary arm motion lies below ~2 Hz; an admittance that goes unstable against a stiff arm shows up in the
force above it. Causally, at bounded cost per period (two biquads and one exponential average per axis):

1. hp = the preprocessed force high-passed at `band_hz` (4th-order Butterworth: two cascaded biquads from the
   bilinear transform with prewarping, Q = 1/(2 cos(π/8)) and 1/(2 cos(3π/8)));
2. index I = sqrt(exponential average of |hp|² with time constant `window_s`) [N]: the RMS force above the band
   over the last ~`window_s`;
3. tripped while I >= `threshold_N`; it clears once I < `release_ratio` x threshold_N (hysteresis);
4. while tripped, extra damping d_add grows at `rise_Ns_per_m_s` up to `d_add_max_Ns_per_m`; otherwise it
   relaxes back to 0 with time constant `relax_s`. The law's d becomes d + d_add and its m becomes
   m (d + d_add)/d: the filter keeps its time constant m/d and its gain 1/d falls (both parameters rise, as in
   the paper's adaptation of damping and inertia).

Delay (documented, tested): an oscillation at 3 Hz whose RMS above the band steps to 2 x threshold_N trips the
index within `window_s` ln(4/3) (0.07 s at 0.25 s) plus the high-pass's delay, about one period of the oscillation
(measured 0.21-0.30 s); a growing one, once its RMS has crossed threshold_N, within 2 `window_s` (0.5 s) for
growth rates of 0.5 to 2/s (measured 0.26-0.37 s). The high-pass starts at its steady state for the first force
it sees after `reset` (no start-up step); the controller's own force low-pass does start from rest, so a reset
while the handle is pushed (the campaign and the sweep reset hands off) can trip it once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from controller.errors import ConfigError, check

Vec3 = tuple[float, float, float]
_BUTTERWORTH4_Q = (1.0 / (2.0 * math.cos(math.pi / 8.0)), 1.0 / (2.0 * math.cos(3.0 * math.pi / 8.0)))


@dataclass(frozen=True)
class OscillationConfig:
    enabled: bool = False
    band_hz: float = 2.0  # voluntary motion lies below (Dimeas & Aspragathos 2016) [Hz]
    window_s: float = 0.25  # time constant of the index's RMS [s]
    # the index trips at this RMS force above the band [N]: above what voluntary force leaks through the high-pass
    # (a 60 N push oscillating at 1 Hz, or a 60 N minimum-jerk onset over 0.5 s, peaks at 3.0-3.1 N), far below
    # a felt oscillation against a stiff arm (tens of N)
    threshold_N: float = 3.5
    release_ratio: float = 0.5  # ... and clears below this share of the threshold
    rise_Ns_per_m_s: float = 1000.0  # extra damping per second while tripped [N·s/m per s]
    d_add_max_Ns_per_m: float = 400.0  # the most extra damping [N·s/m]
    relax_s: float = 2.0  # time constant with which the extra damping relaxes once cleared [s]

    def __post_init__(self) -> None:
        check.flag("enabled", self.enabled)
        for name, unit in (("band_hz", "Hz"), ("window_s", "s"), ("threshold_N", "N"), ("rise_Ns_per_m_s", "N·s/m/s"),
                           ("relax_s", "s")):
            check.positive(name, getattr(self, name), unit)
        check.non_negative("d_add_max_Ns_per_m", self.d_add_max_Ns_per_m, "N·s/m")
        check.in_range("release_ratio", self.release_ratio, 0.0, 1.0, lo_open=True)


class OscillationReport(NamedTuple):
    index_N: float  # RMS force above the band [N]
    tripped: bool
    trips: int  # threshold crossings (upward) since reset
    d_add_Ns_per_m: float  # extra damping applied this period [N·s/m]


def highpass_biquad(band_hz: float, period_s: float, q: float) -> tuple[float, float, float, float, float]:
    """(b0, b1, b2, a1, a2) of a 2nd-order high-pass at band_hz (bilinear transform, prewarped)."""
    k = math.tan(math.pi * band_hz * period_s)
    norm = 1.0 / (1.0 + k / q + k * k)
    return norm, -2.0 * norm, norm, 2.0 * (k * k - 1.0) * norm, (1.0 - k / q + k * k) * norm


class OscillationMonitor:
    """The index and the adaptation of one controller (module docstring)."""

    def __init__(self, cfg: OscillationConfig, period_s: float) -> None:
        if not cfg.band_hz < 0.5 / period_s:
            raise ConfigError(f"oscillation.band_hz={cfg.band_hz!r} must be below the Nyquist frequency {0.5 / period_s:g} Hz")
        self.cfg, self.T = cfg, period_s
        self._coeffs = [highpass_biquad(cfg.band_hz, period_s, q) for q in _BUTTERWORTH4_Q]
        self._avg = math.exp(-period_s / cfg.window_s)
        self._relax = math.exp(-period_s / cfg.relax_s)
        self._rise = cfg.rise_Ns_per_m_s * period_s
        self.reset()

    def reset(self) -> None:
        self._z = [[0.0, 0.0, 0.0, 0.0] for _ in range(3)]  # per axis: two biquads' (z1, z2)
        self._fresh = True  # the next force initialises the high-pass's state
        self._ms = 0.0  # mean square above the band [N²]
        self._tripped = False
        self._trips = 0
        self._d_add = 0.0
        self._report = OscillationReport(0.0, False, 0, 0.0)

    @property
    def report(self) -> OscillationReport:
        return self._report

    def update(self, f_world_N: Vec3) -> OscillationReport:
        """One period of the preprocessed force [N]."""
        power = 0.0
        (b0, b1, b2, a1, a2), (c0, c1, c2, e1, e2) = self._coeffs
        if self._fresh:  # the high-pass at rest for this force, as if it had always been applied (output 0)
            self._fresh = False
            for axis in range(3):
                x = f_world_N[axis]
                self._z[axis] = [(b1 + b2) * x, b2 * x, 0.0, 0.0]
        for axis in range(3):
            z = self._z[axis]
            x = f_world_N[axis]
            y = b0 * x + z[0]  # transposed direct form II, first biquad
            z[0] = b1 * x - a1 * y + z[1]
            z[1] = b2 * x - a2 * y
            w = c0 * y + z[2]  # second biquad
            z[2] = c1 * y - e1 * w + z[3]
            z[3] = c2 * y - e2 * w
            power += w * w
        self._ms = self._avg * self._ms + (1.0 - self._avg) * power
        index = math.sqrt(self._ms)
        cfg = self.cfg
        if not self._tripped and index >= cfg.threshold_N:
            self._tripped = True
            self._trips += 1
        elif self._tripped and index < cfg.release_ratio * cfg.threshold_N:
            self._tripped = False
        if self._tripped:
            self._d_add = min(self._d_add + self._rise, cfg.d_add_max_Ns_per_m)
        else:
            self._d_add *= self._relax
        self._report = OscillationReport(index, self._tripped, self._trips, self._d_add)
        return self._report

    def apply(self, m_kg: float, d_Ns_per_m: float) -> tuple[float, float]:
        """(m, d) with the extra damping: d + d_add, and m scaled to keep m/d."""
        if self._d_add == 0.0:
            return m_kg, d_Ns_per_m
        d = d_Ns_per_m + self._d_add
        return m_kg * d / d_Ns_per_m, d
