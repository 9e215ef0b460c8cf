"""Layer 5: noise. Physiological tremor (narrow-band, 8–12 Hz) and low-frequency force noise.

Tremor: per axis an AR(2) process with poles r·e^{±iθ}, r = exp(-ζω0T) (a discretised lightly damped
resonator driven by white noise, ζ = `TREMOR_DAMPING_RATIO`), θ set so that the spectrum peaks exactly
at the volunteer's frequency ω0, scaled to the volunteer's RMS displacement. It is added to the neural
target x_d, so the arm's stiffness turns it into force.
Force noise: per axis a first-order (Ornstein–Uhlenbeck) process with corner `FORCE_NOISE_CORNER_HZ`
and the volunteer's RMS. The random numbers come in blocks, drawn the same way whatever the inputs,
so a seed fixes the whole noise trace.
Both follow the control period dt; a period's float jitter changes dt in its last bits from step to step, so
the coefficients are kept per dt value instead of being worked out again at each change. `step_both` is the
two processes' steps in one call, for the operator's period.
"""

from __future__ import annotations

import math

import numpy as np

TREMOR_DAMPING_RATIO = 0.1  # half-power bandwidth ≈ 2ζ f0 ≈ 2 Hz at 10 Hz: a narrow peak
FORCE_NOISE_CORNER_HZ = 3.0  # force fluctuations are mostly slow (< 5 Hz) [Hz]
_BLOCK = 4096
_MAX_PERIODS = 256  # distinct dt values whose coefficients are kept (then the table starts again)


class NormalStream:
    """Standard normal numbers, drawn from `rng` in blocks (cheap one at a time)."""

    def __init__(self, rng: np.random.Generator) -> None:
        self._rng = rng
        self._block: list[float] = []
        self._i = _BLOCK * 3  # next index into the block (at its end: the first take draws a block)

    def take3(self) -> tuple[float, float, float]:
        i = self._i
        if i + 3 > _BLOCK * 3:
            self._block = self._rng.standard_normal(_BLOCK * 3).tolist()
            i = 0
        b = self._block
        self._i = i + 3
        return b[i], b[i + 1], b[i + 2]


class Tremor:
    """Narrow-band tremor displacement (3,) [m], RMS `amp_m` per axis, peak near `freq_Hz`."""

    def __init__(self, freq_Hz: float, amp_m: float, normals: NormalStream) -> None:
        self.freq_Hz = freq_Hz
        self.amp_m = amp_m
        self._normals = normals
        self._dt_s = 0.0
        self._a1 = self._a2 = self._b = 0.0
        self._by_dt: dict[float, tuple[float, float, float]] = {}  # dt -> (a1, a2, b)
        self._x1: tuple[float, ...] = (0.0, 0.0, 0.0)  # x[k-1]
        self._x2: tuple[float, ...] = (0.0, 0.0, 0.0)  # x[k-2]

    def _coefficients(self, dt_s: float) -> tuple[float, float, float]:
        """(a1, a2, b) of x[k] = a1 x[k-1] + a2 x[k-2] + b e[k] at period dt_s."""
        w0 = 2.0 * math.pi * self.freq_Hz * dt_s
        r = math.exp(-TREMOR_DAMPING_RATIO * w0)
        # pole angle that puts the spectral peak exactly at freq_Hz: for AR(2), cos ω_peak = cos θ (1 + r²)/(2r)
        theta = math.acos(math.cos(w0) * 2.0 * r / (1.0 + r * r))
        a1, a2 = 2.0 * r * math.cos(theta), -r * r
        var_per_unit_b2 = (1.0 - a2) / ((1.0 + a2) * ((1.0 - a2) ** 2 - a1 * a1))  # stationary AR(2) variance
        return a1, a2, self.amp_m / math.sqrt(var_per_unit_b2)

    def _set_period(self, dt_s: float) -> None:
        coefficients = self._by_dt.get(dt_s)
        if coefficients is None:
            coefficients = self._coefficients(dt_s)
            if len(self._by_dt) >= _MAX_PERIODS:
                self._by_dt.clear()
            self._by_dt[dt_s] = coefficients
        self._a1, self._a2, self._b = coefficients
        if self._dt_s == 0.0:  # start in the stationary state
            s = self.amp_m
            self._x1 = tuple(s * e for e in self._normals.take3())
            self._x2 = tuple(s * e for e in self._normals.take3())
        self._dt_s = dt_s

    def step(self, dt_s: float) -> tuple[float, float, float]:
        if dt_s != self._dt_s:
            self._set_period(dt_s)
        e = self._normals.take3()
        a1, a2, b, x1, x2 = self._a1, self._a2, self._b, self._x1, self._x2
        x = (a1 * x1[0] + a2 * x2[0] + b * e[0], a1 * x1[1] + a2 * x2[1] + b * e[1], a1 * x1[2] + a2 * x2[2] + b * e[2])
        self._x2, self._x1 = x1, x
        return x


class ForceNoise:
    """Low-pass force noise (3,) [N], RMS `rms_N` per axis."""

    def __init__(self, rms_N: float, normals: NormalStream) -> None:
        self.rms_N = rms_N
        self._normals = normals
        self._dt_s = 0.0
        self._alpha = self._gain = 0.0
        self._by_dt: dict[float, tuple[float, float]] = {}  # dt -> (alpha, gain)
        self._n: tuple[float, ...] = tuple(rms_N * e for e in normals.take3())  # stationary start

    def _set_period(self, dt_s: float) -> None:
        coefficients = self._by_dt.get(dt_s)
        if coefficients is None:
            alpha = math.exp(-2.0 * math.pi * FORCE_NOISE_CORNER_HZ * dt_s)
            coefficients = (alpha, self.rms_N * math.sqrt(1.0 - alpha * alpha))
            if len(self._by_dt) >= _MAX_PERIODS:
                self._by_dt.clear()
            self._by_dt[dt_s] = coefficients
        self._alpha, self._gain = coefficients
        self._dt_s = dt_s

    def step(self, dt_s: float) -> tuple[float, float, float]:
        if dt_s != self._dt_s:
            self._set_period(dt_s)
        e = self._normals.take3()
        a, g, n = self._alpha, self._gain, self._n
        out = (a * n[0] + g * e[0], a * n[1] + g * e[1], a * n[2] + g * e[2])
        self._n = out
        return out


def step_both(tremor: Tremor, noise: ForceNoise, dt_s: float) -> tuple[float, float, float, float, float, float]:
    """`(*tremor.step(dt_s), *noise.step(dt_s))` in one call (the operator's period): the same numbers, drawn in
    the same order from the stream the two share, with one block check for both draws and no inner calls."""
    if dt_s != tremor._dt_s:
        tremor._set_period(dt_s)  # first, as in `Tremor.step`: it may draw the stationary start
    if dt_s != noise._dt_s:
        noise._set_period(dt_s)  # draws nothing
    normals = tremor._normals
    i = normals._i
    if i + 6 <= _BLOCK * 3 and noise._normals is normals:  # both draws inside the current block
        block = normals._block
        normals._i = i + 6
        e0, e1, e2, n0, n1, n2 = block[i], block[i + 1], block[i + 2], block[i + 3], block[i + 4], block[i + 5]
    else:  # a block boundary (or two streams): one take at a time
        e0, e1, e2 = normals.take3()
        n0, n1, n2 = noise._normals.take3()
    a1, a2, b, x1, x2 = tremor._a1, tremor._a2, tremor._b, tremor._x1, tremor._x2
    x = (a1 * x1[0] + a2 * x2[0] + b * e0, a1 * x1[1] + a2 * x2[1] + b * e1, a1 * x1[2] + a2 * x2[2] + b * e2)
    tremor._x2, tremor._x1 = x1, x
    a, g, n = noise._alpha, noise._gain, noise._n
    out = (a * n[0] + g * n0, a * n[1] + g * n1, a * n[2] + g * n2)
    noise._n = out
    return x[0], x[1], x[2], out[0], out[1], out[2]
