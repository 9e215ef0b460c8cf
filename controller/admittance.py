"""The admittance filter m dv/dt + d v = f (eqs. 2.8, 2.15), discretised exactly (ALGORITHM.md §1).

Zero-order hold on f, parameters frozen over one period T:

    a = exp(-d T / m),   v[k+1] = a v[k] + (1 - a) f[k] / d

stable for every m, d > 0. The state is v (not m v), so v is continuous when m or d change.
xy and z have their own parameters (the planar variant of §7 gives z a constant admittance).
"""

from __future__ import annotations

import math

import numpy as np

from controller.errors import ConfigError

Vec3 = tuple[float, float, float]


class AdmittanceFilter:
    """Reference velocity of the grip point [m/s] driven by the human force [N]."""

    def __init__(self, period_s: float) -> None:
        if not period_s > 0 or not math.isfinite(period_s):
            raise ConfigError(f"period_s={period_s!r} must be > 0 and finite")
        self.period_s = period_s
        self._v: Vec3 = (0.0, 0.0, 0.0)

    @property
    def velocity(self) -> Vec3:
        """Current reference velocity [m/s]."""
        return self._v

    def set_velocity(self, v_m_s: np.ndarray | Vec3) -> None:
        """Overwrite the state, e.g. with what the safety layer and joint limits let through."""
        vx, vy, vz = v_m_s.tolist() if isinstance(v_m_s, np.ndarray) else v_m_s
        self._v = (float(vx), float(vy), float(vz))

    def step(
        self, f_N: np.ndarray, m_xy_kg: float, d_xy_Ns_per_m: float, m_z_kg: float, d_z_Ns_per_m: float
    ) -> Vec3:
        """Advance one period under force f_N (3,) in W; returns v[k+1] [m/s]."""
        T = self.period_s
        fx, fy, fz = f_N.tolist()
        vx, vy, vz = self._v
        a_xy = math.exp(-d_xy_Ns_per_m * T / m_xy_kg)  # eq. 2.15, exact ZOH
        b_xy = -math.expm1(-d_xy_Ns_per_m * T / m_xy_kg) / d_xy_Ns_per_m  # (1 - a)/d without cancellation
        a_z = math.exp(-d_z_Ns_per_m * T / m_z_kg)
        b_z = -math.expm1(-d_z_Ns_per_m * T / m_z_kg) / d_z_Ns_per_m
        self._v = (a_xy * vx + b_xy * fx, a_xy * vy + b_xy * fy, a_z * vz + b_z * fz)
        return self._v
