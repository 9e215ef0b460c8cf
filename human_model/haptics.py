"""Layer 4: haptic perception. The operator feels resistance and steers toward what feels easier.

Felt resistance R = |f| / |v| [N·s/m], from the own applied force and the hand's velocity, both as
felt (haptically delayed). Extremum seeking on it: the push direction carries a small dither
δ(t) = a sin(2π f t + φ0); the washed-out ln R is correlated with the dither the felt force was
pushed with (an efference copy, so the haptic delay is matched), which estimates g = d ln R / dθ.
Turning at θ̇ = -k g moves the push toward lower resistance. When every direction feels the same,
g averages to zero and the layer does nothing (statistically).
Plain floats: this runs every 4 ms (a per-period min(a, b) is written `b if b < a else a`, the same value
without the builtin's call). `Operator.step` runs `FeltResistance.feel`, `ExtremumSeeker.update` and
`SteadyPace.update` inlined (the same arithmetic in the same order, on these objects' state): change both.
"""

from __future__ import annotations

import math

RESISTANCE_FILTER_S = 0.3  # smoothing of the felt resistance [s]
MOVING_SPEED_M_PER_S = 0.005  # below this the hand feels no reliable resistance [m/s]
MIN_FELT_FORCE_N = 0.5  # nor below this force [N]
SPEED_FILTER_S = 0.1  # smoothing of the planned speed's rate of change [s]
STEADY_RATE_PER_S = 1.5  # the pace is steady while |dσ/dt| < this · σ [1/s]
STEADY_HOLD_S = 0.5  # and has been for this long [s]
ARRIVAL_DWELL_S = 0.5  # unknown goal: resistance high this long (beyond its 0.3 s smoothing) calls for a probe [s]
ARRIVAL_MIN_TRAVEL_M = 0.10  # unknown goal: no arrival before having moved this far [m]
_TWO_PI = 2.0 * math.pi


class FeltResistance:
    """Smoothed ln of the felt force per unit speed; starts from a prior."""

    def __init__(self, prior_Ns_per_m: float) -> None:
        self.log_value = math.log(prior_Ns_per_m)

    @property
    def value_Ns_per_m(self) -> float:
        return math.exp(self.log_value)

    def update(self, dt_s: float, f: tuple[float, ...], v: tuple[float, ...]) -> float | None:
        """Feel one sample (force f [N], velocity v [m/s], (3,)); return its ln R, or None if not moving."""
        return self.feel(dt_s, math.sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]),
                         math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]))

    def feel(self, dt_s: float, force_N: float, speed_m_s: float) -> float | None:
        """`update` from the magnitudes |f| [N] and |v| [m/s] (a caller that has them already)."""
        if speed_m_s < MOVING_SPEED_M_PER_S or force_N < MIN_FELT_FORCE_N:
            return None
        log_r = math.log(force_N / speed_m_s)
        w = dt_s / RESISTANCE_FILTER_S
        self.log_value += (log_r - self.log_value) * (1.0 if 1.0 < w else w)
        return log_r


class SteadyPace:
    """Whether the own planned speed has been steady long enough for the felt resistance to mean direction.

    While the operator speeds up or slows down, |f|/|v| mostly measures inertia (f = m a + d v); the
    extremum seeker listens only after the planned speed has changed by less than `STEADY_RATE_PER_S`
    of itself per second for `STEADY_HOLD_S` (longer than the haptic delay and the handle's lag).
    """

    def __init__(self) -> None:
        self.steady_for_s = 0.0
        # the filter's state (public: Operator.step runs this update inlined, see operator.py)
        self.speed_m_s = 0.0  # the planned speed last period [m/s]
        self.rate_m_s2 = 0.0  # its smoothed rate of change [m/s²]

    def update(self, dt_s: float, planned_speed_m_s: float) -> bool:
        if dt_s > 0.0:
            w = dt_s / SPEED_FILTER_S
            w = 1.0 if 1.0 < w else w
            self.rate_m_s2 += ((planned_speed_m_s - self.speed_m_s) / dt_s - self.rate_m_s2) * w
            self.speed_m_s = planned_speed_m_s
        steady = planned_speed_m_s > MOVING_SPEED_M_PER_S and abs(self.rate_m_s2) < STEADY_RATE_PER_S * planned_speed_m_s
        self.steady_for_s = self.steady_for_s + dt_s if steady else 0.0
        return self.steady_for_s >= STEADY_HOLD_S


class ExtremumSeeker:
    """Heading dither and the estimate of d ln R / dθ [1/rad] from correlating the two."""

    def __init__(self, amp_rad: float, freq_Hz: float, phase_rad: float) -> None:
        self.amp_rad = amp_rad
        self.omega_rad_s = _TWO_PI * freq_Hz
        self.phase_rad = phase_rad
        self.washout_s = 1.0 / freq_Hz  # high-pass corner well below the dither frequency
        self.average_s = 1.0 / freq_Hz  # the correlation is averaged over about one dither period
        self.gradient = 0.0  # estimate of d ln R / dθ
        self.log_r_slow: float | None = None  # the washout's low-pass of ln R (Operator.step runs `update` inlined)

    def reset(self) -> None:
        """Forget the gradient: a new heading starts without one (after a probing sweep)."""
        self.gradient = 0.0
        self.log_r_slow = None

    def dither_rad(self, t_s: float) -> float:
        return self.amp_rad * math.sin(self.omega_rad_s * t_s + self.phase_rad)

    def update(self, dt_s: float, log_r: float, dither_felt_rad: float, steady: bool) -> float:
        """One felt sample: ln R and the dither its force was pushed with. Returns the gradient estimate.

        Unsteady samples only reset the washout, so a speed transient never reads as a gradient.
        """
        if self.log_r_slow is None or not steady:
            self.log_r_slow = log_r
            return self.gradient
        high_pass = log_r - self.log_r_slow
        w = dt_s / self.washout_s
        self.log_r_slow += high_pass * (1.0 if 1.0 < w else w)
        if self.amp_rad > 0.0:
            demod = high_pass * dither_felt_rad * 2.0 / (self.amp_rad * self.amp_rad)
            w = dt_s / self.average_s
            self.gradient += (demod - self.gradient) * (1.0 if 1.0 < w else w)
        return self.gradient


class ArrivalFeeler:
    """Unknown goal: 'arrived' once the felt resistance has stayed `ratio` times above the easiest felt.

    The easiest (lowest smoothed) resistance counts only after `ARRIVAL_MIN_TRAVEL_M` of travel; then,
    when pushing feels `ratio` times heavier for `ARRIVAL_DWELL_S` while the heading search goes on
    (so other directions were tried), the operator takes it that the goal is here (with a goal-driven
    filter, leaving the goal feels heavy every way).
    """

    def __init__(self, ratio: float) -> None:
        self.log_ratio = math.log(ratio)
        self.log_best: float | None = None
        self.high_s = 0.0

    def restart(self) -> None:
        """A new fan of probes: the heavy feeling has to build up again (the easiest felt so far is kept)."""
        self.high_s = 0.0

    def update(self, dt_s: float, log_resistance: float, travelled_m: float, searching: bool) -> bool:
        """Smoothed ln R, distance from the start [m], and whether the heading search is on (steady pace,
        no wall steering the push: sliding along a wall feels heavy without meaning anything)."""
        if travelled_m < ARRIVAL_MIN_TRAVEL_M:
            return False
        if self.log_best is None or log_resistance < self.log_best:
            self.log_best = log_resistance
        high = searching and log_resistance - self.log_best > self.log_ratio
        self.high_s = self.high_s + dt_s if high else 0.0
        return self.high_s >= ARRIVAL_DWELL_S
