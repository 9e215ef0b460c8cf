"""Direction-dependent admittance parameters from an ellipsoid (eqs. 3.1-3.6, sec. 3.3).

The ellipsoid's principal axes are Q = [v1 v2 v3] with v1 the easy direction. With bounds
h_min < h_max on the semi-axes (h_min along v1, h_max across it), eq. 3.6 h = 1/sqrt(uᵀ A_h u) with
A_h = Q diag(1/h_min², 1/h_max², 1/h_max²) Qᵀ reduces, with c = u·v1, to

    h(c) = 1 / sqrt(c²/h_min² + (1 - c²)/h_max²)

which is what runs every period (plain floats: no 3x3 products on the hot path).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from controller.errors import ControllerError

Vec3 = tuple[float, float, float]

_VERTICAL_EPS = 1e-9  # |z × v1| below this: v1 counts as vertical and v2 comes from the hint


class Axes(NamedTuple):
    """Unit principal axes of the ellipsoid, a right-handed orthonormal frame."""

    v1: Vec3
    v2: Vec3
    v3: Vec3

    def matrix(self) -> np.ndarray:
        """Q = [v1 v2 v3] (3, 3), eq. 3.3."""
        return np.array([self.v1, self.v2, self.v3]).T


def principal_axes(v1: Sequence[float], v2_hint: Sequence[float] = (1.0, 0.0, 0.0)) -> Axes:
    """Eq. 3.2: v2 = (z × v1)/|z × v1| (horizontal), v3 = v1 × v2.

    If v1 is (nearly) vertical, z × v1 vanishes: v2 is then v2_hint (pass the previous period's v2)
    made orthogonal to v1, or world x, or world y, whichever is first not parallel to v1.
    """
    x, y, z = (float(a) for a in v1)
    n = math.hypot(x, y, z)
    if not n > 0 or not math.isfinite(n):
        raise ControllerError(f"v1 must be a finite non-zero vector, got {list(v1)}")
    x, y, z = x / n, y / n, z / n
    h = math.hypot(x, y)  # |z × v1|
    if h > _VERTICAL_EPS:
        v2 = (-y / h, x / h, 0.0)  # eq. 3.2
    else:
        for hx, hy, hz in (tuple(float(a) for a in v2_hint), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)):
            k = hx * x + hy * y + hz * z
            ox, oy, oz = hx - k * x, hy - k * y, hz - k * z
            m = math.hypot(ox, oy, oz)
            if m > 1e-6:
                v2 = (ox / m, oy / m, oz / m)
                break
    a, b, c = v2
    v3 = (y * c - z * b, z * a - x * c, x * b - y * a)  # eq. 3.2: v3 = v1 × v2
    return Axes((x, y, z), v2, v3)


def ellipsoid_parameter(c: float, h_min: float, h_max: float) -> float:
    """Eq. 3.6 along a unit force direction u with c = u·v1: h_min along v1, h_max across it."""
    c2 = min(c * c, 1.0)
    return 1.0 / math.sqrt(c2 / (h_min * h_min) + (1.0 - c2) / (h_max * h_max))  # eq. 3.6


def asymmetric_damping(c: float, d_min: float, d_max: float, d_back: float) -> float:
    """Sec. 3.3: two half-ellipsoids, first semi-axis d_min toward the goal (c >= 0), d_back >= d_max
    behind it (c < 0); both equal d_max at c = 0, so d is continuous."""
    return ellipsoid_parameter(c, d_min if c >= 0.0 else d_back, d_max)
