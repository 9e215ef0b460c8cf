"""First ellipsoid axis from the minimum-curvature path to the goal (eqs. 3.7-3.31, ALGORITHM.md §5).

The path p(s), s in [0, 1], minimising ∫|p''|² ds with p(0) = p_e, p'(0) = τ ṗ_e, p(1) = p_G,
p'(1) = 0 is the cubic of eqs. 3.25-3.29 (a4 = 0). The thesis writes p'(0) = ṗ_e; the time
scale τ [s] (default 1 s) makes the units right and reproduces it numerically.

The axis points from p_e to the look-ahead point p(s̄), s̄ = 1 - exp(-|p_e - p_0| / |p_e - p_G|).
The chord p(s̄) - p_e = s̄ (a1 + s̄ a2 + s̄² a3) is evaluated as the bracket (no cancellation
against p_e), whose limit for s̄ -> 0 is the tangent p'(0) = τ ṗ_e: at the start v1 follows the
current velocity. Degenerate cases, none of which gives NaN:
- chord ≈ 0 (the path returns through p_e at s̄): the tangent p'(s̄);
- tangent ≈ 0 too (robot at rest at the start): the goal direction;
- at the goal (|p_G - p_e| ≈ 0): the caller's fallback (its last v1).
Vectors are 3-tuples of floats: numpy's per-call overhead dominates at this size (measured 8.5 µs
per axis with numpy arrays, 1.3 µs in floats).
"""

from __future__ import annotations

import math
from typing import NamedTuple

Vec3 = tuple[float, float, float]

EPS_M = 1e-9  # lengths below this count as zero [m]


class MinCurvaturePath(NamedTuple):
    """p(s) = a0 + a1 s + a2 s² + a3 s³ [m], s in [0, 1]."""

    a0: Vec3
    a1: Vec3
    a2: Vec3
    a3: Vec3

    def position(self, s: float) -> Vec3:
        a0, a1, a2, a3 = self
        return tuple(a0[i] + s * (a1[i] + s * (a2[i] + s * a3[i])) for i in range(3))  # eq. 3.9

    def tangent(self, s: float) -> Vec3:
        _, a1, a2, a3 = self
        return tuple(a1[i] + s * (2.0 * a2[i] + 3.0 * s * a3[i]) for i in range(3))  # eq. 3.12


class AxisChoice(NamedTuple):
    v1: Vec3  # unit axis
    s_bar: float  # look-ahead parameter, eq. 3.31
    source: str  # "chord" (eq. 3.30), "tangent", "goal" or "fallback"


def min_curvature_path(p_e: Vec3, pdot_e: Vec3, p_goal: Vec3, tau_s: float) -> MinCurvaturePath:
    """Eqs. 3.25-3.29 with p'(0) = tau_s * pdot_e."""
    ex, ey, ez = p_e
    gx, gy, gz = p_goal[0] - ex, p_goal[1] - ey, p_goal[2] - ez  # p_G - p_e
    vx, vy, vz = tau_s * pdot_e[0], tau_s * pdot_e[1], tau_s * pdot_e[2]  # eq. 3.26: a1
    return MinCurvaturePath(
        (ex, ey, ez),  # eq. 3.25: a0 = p_e
        (vx, vy, vz),
        (3.0 * gx - 2.0 * vx, 3.0 * gy - 2.0 * vy, 3.0 * gz - 2.0 * vz),  # eq. 3.27
        (-2.0 * gx + vx, -2.0 * gy + vy, -2.0 * gz + vz),  # eq. 3.28 (a4 = 0, eq. 3.29)
    )


def look_ahead(p_e: Vec3, p_start: Vec3, p_goal: Vec3) -> float:
    """Eq. 3.31: 0 at the start, -> 1 at the goal (exactly 1 at the goal)."""
    d_goal = math.dist(p_e, p_goal)
    if d_goal < EPS_M:
        return 1.0
    return -math.expm1(-math.dist(p_e, p_start) / d_goal)  # eq. 3.31


def goal_axis(p_e: Vec3, p_goal: Vec3, fallback: Vec3) -> Vec3:
    """Eq. 3.2: unit vector toward the goal; `fallback` at the goal."""
    dx, dy, dz = (g - e for g, e in zip(p_goal, p_e))
    n = math.hypot(dx, dy, dz)
    if n < EPS_M:
        return fallback
    return (dx / n, dy / n, dz / n)


def min_curvature_axis(
    p_e: Vec3, pdot_e: Vec3, p_start: Vec3, p_goal: Vec3, tau_s: float, fallback: Vec3
) -> AxisChoice:
    """Eq. 3.30 with the degenerate cases of the module docstring."""
    s = look_ahead(p_e, p_start, p_goal)
    if math.dist(p_e, p_goal) < EPS_M:
        return AxisChoice(fallback, s, "fallback")
    path = min_curvature_path(p_e, pdot_e, p_goal, tau_s)
    _, (b1x, b1y, b1z), (b2x, b2y, b2z), (b3x, b3y, b3z) = path
    cx, cy, cz = b1x + s * (b2x + s * b3x), b1y + s * (b2y + s * b3y), b1z + s * (b2z + s * b3z)  # (p(s̄)-p_e)/s̄
    n = math.hypot(cx, cy, cz)
    if n >= EPS_M:
        return AxisChoice((cx / n, cy / n, cz / n), s, "chord")  # eq. 3.30
    tangent = path.tangent(s)
    n = math.hypot(*tangent)
    if n >= EPS_M:
        return AxisChoice((tangent[0] / n, tangent[1] / n, tangent[2] / n), s, "tangent")
    return AxisChoice(goal_axis(p_e, p_goal, fallback), s, "goal")
