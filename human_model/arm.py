"""Layer 1: the arm's endpoint impedance at the grip (passive, instantaneous).

    f = sat(K_h (x_d - x) + B_h (v_d - v)) - m_hand a

x, v, a are the handle's TRUE position, velocity and acceleration (the hand holds the handle, so
its muscles and mass feel them without a neural delay); x_d, v_d are the neural target the planner
sets. The voluntary (muscle) part saturates at the peak force; the hand-mass reaction does not.
a is the backward difference of the handle velocity over one control period (a lag of half a period).
Plain floats: this runs every 4 ms.
"""

from __future__ import annotations

import math
from typing import NamedTuple

Vec3 = tuple[float, float, float]


class ArmImpedance(NamedTuple):
    """Endpoint impedance of one arm posture (isotropic, world frame)."""

    stiffness_N_per_m: float  # K_h
    damping_Ns_per_m: float  # B_h
    hand_mass_kg: float  # m_hand
    peak_force_N: float  # the muscle force saturates here

    def force(self, x_d: Vec3, v_d: Vec3, x: Vec3, v: Vec3, a: Vec3) -> Vec3:
        """Force the hand applies at the grip [N], (3,)."""
        k, b = self.stiffness_N_per_m, self.damping_Ns_per_m
        fx = k * (x_d[0] - x[0]) + b * (v_d[0] - v[0])
        fy = k * (x_d[1] - x[1]) + b * (v_d[1] - v[1])
        fz = k * (x_d[2] - x[2]) + b * (v_d[2] - v[2])
        norm = math.sqrt(fx * fx + fy * fy + fz * fz)
        if norm > self.peak_force_N:
            s = self.peak_force_N / norm
            fx, fy, fz = fx * s, fy * s, fz * s
        m = self.hand_mass_kg
        return (fx - m * a[0], fy - m * a[1], fz - m * a[2])
