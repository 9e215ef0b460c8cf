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
        self._weight = tuple(self._weight_world_N.tolist())
        self._alpha = math.exp(-2.0 * math.pi * cfg.cutoff_hz * period_s)  # exact first-order discretisation
        # The per-period state in plain floats: at 3 components numpy's per-call overhead is most of the cost.
        self._bias: tuple[float, float, float] = (0.0, 0.0, 0.0)  # sensor frame [N]
        self._f_lp: tuple[float, float, float] = (0.0, 0.0, 0.0)  # low-passed force, world frame [N]

    @property
    def bias_N(self) -> np.ndarray:
        """(3,) force bias in the sensor frame [N]."""
        return np.array(self._bias)

    def reset(self) -> None:
        """Empty the low-pass filter (the bias is kept)."""
        self._f_lp = (0.0, 0.0, 0.0)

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
        self._bias = tuple((w[:3] - R_world_sensor.T @ self._weight_world_N).tolist())
        self.reset()

    def check(self, w_sensor: np.ndarray, age_s: float) -> Fault:
        """Fault flags of one (6,) reading of age `age_s` = t - t_sample: non-finite values, outside the sensor
        range, too old (or a NaN age), or from the future (age < -1 ns: the sensor's clock or stamp is wrong)."""
        fault = self.check_flags(w_sensor, age_s)
        return Fault(fault) if fault else Fault.NONE

    def check_flags(self, w_sensor: np.ndarray, age_s: float) -> int:
        """`check` as a plain int (the controller's 4 ms path: an IntFlag's `|` and `int()` run Python code)."""
        fault = 0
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
        return fault

    def update(self, w_sensor: np.ndarray, R_world_sensor: np.ndarray) -> ForceSample:
        """One period with a reading that passed `check`."""
        bx, by, bz = self._bias
        fx, fy, fz = w_sensor[:3].tolist()
        x, y, z = fx - bx, fy - by, fz - bz
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R_world_sensor.tolist()
        wx, wy, wz = self._weight
        raw = (r00 * x + r01 * y + r02 * z - wx, r10 * x + r11 * y + r12 * z - wy, r20 * x + r21 * y + r22 * z - wz)
        a, b = self._alpha, 1.0 - self._alpha
        lx, ly, lz = self._f_lp
        # y[k] = a y[k-1] + (1-a) x[k]
        fx, fy, fz = self._f_lp = (a * lx + b * raw[0], a * ly + b * raw[1], a * lz + b * raw[2])
        if self.cfg.zero_below_deadband:
            dead = self.cfg.deadband_N
            if not self.planar:
                if math.sqrt(fx * fx + fy * fy + fz * fz) < dead:
                    fx = fy = fz = 0.0
            else:  # leaning on the handle must not let a horizontal residual creep through
                if math.hypot(fx, fy) < dead:
                    fx = fy = 0.0
                if abs(fz) < dead:
                    fz = 0.0
        return ForceSample(np.array((fx, fy, fz)), np.array(raw))
