"""From the raw FT-sensor wrench to the human force on the handle in the world frame (ALGORITHM.md §0).

Sensor convention (statically): F_sensor = R_world_sensorᵀ (f_hand_world + m_handle g_world) + bias, so

    f_world = R_world_sensor (F_sensor - bias) - m_handle g_world

then a first-order low-pass (exact discretisation) and a deadband. Below the deadband the force fed
to the filter is zero (`zero_below_deadband`, default on): with hands off the robot stands still
instead of creeping on the residual bias and sensor drift (a 1 N residual would move it at
1 cm/s with d = 100 N·s/m). Above the deadband the force passes unchanged, so the felt
admittance is exactly the filter's; the step of at most `deadband_N` at the threshold reaches the
velocity only through the first-order admittance, so the reference stays continuous.

Torques are only checked against the sensor range: the admittance is translational.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from controller.config import ForceConfig
from controller.errors import SensorError
from controller.types import Fault

G_WORLD_M_S2 = np.array([0.0, 0.0, -9.81])  # gravity in W, the sim's convention [m/s²]
_NONFINITE, _RANGE = int(Fault.SENSOR_NONFINITE), int(Fault.SENSOR_RANGE)
_STALE, _TIME = int(Fault.SENSOR_STALE), int(Fault.SENSOR_TIME)
_FUTURE_TOL_S = 1e-9  # a sample stamped later than the measurement by more than this is a fault [s]


class ForceSample(NamedTuple):
    f_world_N: np.ndarray  # (3,) filtered human force, zero below the deadband if configured [N]
    f_raw_world_N: np.ndarray  # (3,) compensated but unfiltered human force [N]


class ForcePreprocessor:
    """Tare, weight compensation, rotation to W, low-pass filter and deadband for one FT sensor."""

    def __init__(self, cfg: ForceConfig, period_s: float, handle_mass_kg: float, planar: bool = False) -> None:
        self.cfg = cfg
        self.planar = planar  # deadband on the horizontal and the vertical force separately (ALGORITHM.md §7)
        self.handle_mass_kg = handle_mass_kg
        self._weight_world_N = handle_mass_kg * G_WORLD_M_S2  # (3,) m_handle g_world
        self._alpha = math.exp(-2.0 * math.pi * cfg.cutoff_hz * period_s)  # exact first-order discretisation
        self._bias_N = np.zeros(3)
        self._f_lp_N = np.zeros(3)

    @property
    def bias_N(self) -> np.ndarray:
        """(3,) force bias in the sensor frame [N]."""
        return self._bias_N.copy()

    def reset(self) -> None:
        """Empty the low-pass filter (the bias is kept)."""
        self._f_lp_N = np.zeros(3)

    def tare(self, w_sensor: np.ndarray, R_world_sensor: np.ndarray) -> None:
        """Take the bias from a hands-off reading: bias = F - R_world_sensorᵀ m_handle g_world."""
        try:
            w = np.asarray(w_sensor, dtype=float)
        except (TypeError, ValueError):
            raise SensorError(f"cannot tare on {w_sensor!r}: expected 6 numbers [N, N·m]") from None
        if w.shape != (6,):
            raise SensorError(f"cannot tare on a wrench of shape {w.shape}: expected (6,) [N, N·m]")
        fault = self.check(w, age_s=0.0)
        if fault:
            raise SensorError(f"cannot tare on a bad reading ({fault.name}): w_sensor={w.tolist()}")
        self._bias_N = w[:3] - R_world_sensor.T @ self._weight_world_N
        self.reset()

    def check(self, w_sensor: np.ndarray, age_s: float) -> Fault:
        """Fault flags of one (6,) reading of age `age_s` = t - t_sample: non-finite values, outside the sensor
        range, too old (or a NaN age), or from the future (age < -1 ns: the sensor's clock or stamp is wrong)."""
        fault = 0  # a plain int until the end (IntFlag's `|` is slow Python code)
        values = w_sensor.tolist()
        if len(values) != 6 or not all(map(math.isfinite, values)):
            fault |= _NONFINITE
        else:
            fx, fy, fz, tx, ty, tz = values
            if max(abs(fx), abs(fy), abs(fz)) > self.cfg.range_force_N or max(
                abs(tx), abs(ty), abs(tz)
            ) > self.cfg.range_torque_Nm:
                fault |= _RANGE
        if not age_s <= self.cfg.stale_timeout_s:  # also catches a NaN time stamp
            fault |= _STALE
        elif age_s < -_FUTURE_TOL_S:
            fault |= _TIME
        return Fault(fault) if fault else Fault.NONE

    def update(self, w_sensor: np.ndarray, R_world_sensor: np.ndarray) -> ForceSample:
        """One period with a reading that passed `check`."""
        f_raw = R_world_sensor @ (w_sensor[:3] - self._bias_N) - self._weight_world_N
        a = self._alpha
        self._f_lp_N = a * self._f_lp_N + (1.0 - a) * f_raw  # y[k] = a y[k-1] + (1-a) x[k]
        f = self._f_lp_N
        if self.cfg.zero_below_deadband:
            fx, fy, fz = f.tolist()
            dead = self.cfg.deadband_N
            if not self.planar:
                if math.sqrt(fx * fx + fy * fy + fz * fz) < dead:
                    f = np.zeros(3)
            else:  # leaning on the handle must not let a horizontal residual creep through
                f = np.array([0.0 if math.hypot(fx, fy) < dead else fx, 0.0 if math.hypot(fx, fy) < dead else fy,
                              0.0 if abs(fz) < dead else fz])
        return ForceSample(f, f_raw)
