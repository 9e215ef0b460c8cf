"""An energy tank that keeps a time-varying admittance passive (Ferraguti, Secchi & Fantuzzi, ICRA 2013;
Ferraguti et al. 2015).

The filter m dv/dt + d v = f (controller/admittance.py) stores H = ½ m_xy |v_xy|² + ½ m_z v_z². Over one period
with m, d frozen, the balance is exact:

    H[k+1] - H'[k] = W_f - D,     W_f = f · ∫v dt  (the force's work),   D = ∫ d |v|² dt >= 0  (dissipated)

where H'[k] is the energy after the period's parameters were set. Varying d stores nothing; varying m at the
state v changes the stored energy by ½ Δm |v|² (the state is v, so a heavier mass at the same speed holds more
energy): a mass increase injects energy the operator never put in, the passivity-violating power of a variable
admittance. The tank:
- is filled with the dissipated energy D every period (all of it: `fill_fraction` 1), up to `capacity_J`;
- pays for every mass increase from its level; when the level would fall below `floor_J` the increase is
  refused: the mass moves only as far as the tank can pay (m = m_old + 2 (level - floor) / |v|², per axis group
  in proportion), possibly not at all, while a decrease (dissipative) is always allowed.
So at every period  H + tank <= H[0] + tank[0] + sum W_f  (the filter with its tank is passive), and the tank never
goes below its floor. ∫v dt is the exact integral of the ZOH solution, so the balance has no discretisation error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from controller.errors import check

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class EnergyTankConfig:
    enabled: bool = False
    initial_J: float = 0.5  # tank level at reset [J]
    floor_J: float = 0.05  # the level never goes below this (a small reserve against numerical dust) [J]
    capacity_J: float = 2.0  # the level never goes above this: a full tank cannot fund a large burst [J]
    fill_fraction: float = 1.0  # share of the dissipated energy that flows into the tank, (0, 1]

    def __post_init__(self) -> None:
        check.flag("enabled", self.enabled)
        check.non_negative("floor_J", self.floor_J, "J")
        check.less("floor_J", self.floor_J, "capacity_J", self.capacity_J, "J")
        check.in_range("initial_J", self.initial_J, self.floor_J, self.capacity_J, "J")
        check.in_range("fill_fraction", self.fill_fraction, 0.0, 1.0, lo_open=True)


class TankReport(NamedTuple):
    level_J: float  # after this period
    refused_W: float  # the power of the mass increase refused this period (0: none) [W]
    refusals: int  # periods with a refusal since reset


def integral_of_velocity(v0: float, f: float, m: float, d: float, T: float) -> float:
    """∫_0^T v dt of m v' + d v = f from v(0) = v0 with f constant (the ZOH solution)."""
    lam_T = d * T / m
    return (f / d) * T + (v0 - f / d) * (-math.expm1(-lam_T)) * m / d


class EnergyTank:
    """The tank of one admittance filter (module docstring)."""

    def __init__(self, cfg: EnergyTankConfig, period_s: float) -> None:
        self.cfg, self.T = cfg, period_s
        self.reset()

    def reset(self) -> None:
        self.level_J = self.cfg.initial_J
        self.refusals = 0
        self._refused_W = 0.0  # this period's
        self._m: tuple[float, float] | None = None  # (m_xy, m_z) the filter ran with last period

    @property
    def report(self) -> TankReport:
        return TankReport(self.level_J, self._refused_W, self.refusals)

    def admit(self, v: Vec3, m_xy: float, m_z: float) -> tuple[float, float]:
        """The masses the filter may use this period, at its state v: (m_xy, m_z) as asked, or less if the tank
        cannot pay for the increase."""
        self._refused_W = 0.0
        if self._m is None:  # the first period after reset: nothing stored yet to compare with
            self._m = (m_xy, m_z)
            return m_xy, m_z
        m_xy0, m_z0 = self._m
        s_xy = v[0] * v[0] + v[1] * v[1]
        s_z = v[2] * v[2]
        cost = 0.5 * max(m_xy - m_xy0, 0.0) * s_xy + 0.5 * max(m_z - m_z0, 0.0) * s_z  # energy injected [J]
        available = self.level_J - self.cfg.floor_J
        if cost > available:
            scale = max(available, 0.0) / cost  # the share of the increase the tank can pay
            new_xy = m_xy0 + scale * (m_xy - m_xy0) if m_xy > m_xy0 else m_xy
            new_z = m_z0 + scale * (m_z - m_z0) if m_z > m_z0 else m_z
            self._refused_W = (cost - max(available, 0.0)) / self.T
            self.refusals += 1
            m_xy, m_z = new_xy, new_z
            cost = 0.5 * max(m_xy - m_xy0, 0.0) * s_xy + 0.5 * max(m_z - m_z0, 0.0) * s_z
        self.level_J = max(self.level_J - cost, self.cfg.floor_J) if cost > 0.0 else self.level_J
        self._m = (m_xy, m_z)
        return m_xy, m_z

    def fill(self, f: Vec3, v_before: Vec3, v_after: Vec3, m_xy: float, d_xy: float, m_z: float, d_z: float) -> float:
        """After the filter's period: the dissipated energy D = W_f - (H_after - H_before) flows into the tank;
        returns W_f [J]."""
        T = self.T
        w_f = (f[0] * integral_of_velocity(v_before[0], f[0], m_xy, d_xy, T)
               + f[1] * integral_of_velocity(v_before[1], f[1], m_xy, d_xy, T)
               + f[2] * integral_of_velocity(v_before[2], f[2], m_z, d_z, T))  # fmt: skip
        dh = (0.5 * m_xy * (v_after[0] ** 2 + v_after[1] ** 2 - v_before[0] ** 2 - v_before[1] ** 2)
              + 0.5 * m_z * (v_after[2] ** 2 - v_before[2] ** 2))  # fmt: skip
        dissipated = max(w_f - dh, 0.0)
        self.level_J = min(self.level_J + self.cfg.fill_fraction * dissipated, self.cfg.capacity_J)
        return w_f
