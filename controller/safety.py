"""Limits on the Cartesian reference: workspace boundaries, a speed cap and a force limit.

- Workspace: the grip's position reference p_ref may not leave an axis-aligned box nor enter a
  vertical keep-out cylinder (the robot's column). The velocity component toward a boundary
  is limited so that the reference brakes at `boundary_decel_m_s2` and stops on it (then slides
  along it). The joint references realise v only approximately, so a reference that has drifted
  beyond a boundary by at most RECOVER_M is sent back onto it; from further out, motion back
  toward the allowed region is allowed, deeper motion is not. The box is applied last, so it
  wins where it cuts into the cylinder's neighbourhood (the defaults are far apart).
- Reach: the wrist centre (where the wrist axes meet) may not leave a sphere of `reach_radius_m` around
  the shoulder (a point on the J2 axis). Near full reach the arm stretches into its elbow singularity,
  where a small grip speed needs large joint speeds that the joints cannot brake in time; the handle's
  orientation is held (zero angular velocity), so the wrist centre moves with the grip's velocity and the
  outward radial part of v is limited like a box face's.
- Speed cap: |v| <= speed_max, scaling the whole vector (direction kept), applied after the
  boundaries: scaling by a factor in [0, 1] never makes a velocity cross a boundary it did
  not cross before. The cap is approached smoothly: speeding up from the speed allowed last period s_prev,
  |v| may grow to at most s_prev + (speed_max - s_prev) T / speed_approach_s, a first-order approach
  with time constant speed_approach_s. A reference that hits the cap at full acceleration (60 N on
  10 kg is 6 m/s²) makes the robot's servos overshoot it (measured: 0.29 m/s at the grip for a 0.25 m/s
  cap on the simulated IRB140); approached with a vanishing acceleration, the robot stays under it.
  Below half the cap the approach allows at least speed_max T / (2 speed_approach_s) per period
  (2.5 m/s² at the defaults), more than a hand-guiding admittance asks for there.
- Force limit: |f| > force_limit stops motion; the fault is latched until |f| drops below
  force_release (the operator lets go) or the controller is reset.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

from controller.config import SafetyConfig
from controller.min_curvature import Vec3

_SPHERE_MIN_HORIZONTAL = 0.2  # |n_xy| below this: the reach sphere's excess is removed along n itself
RECOVER_M = 1e-3  # a reference at most this far beyond a boundary is sent back onto it [m]


class SafeVelocity(NamedTuple):
    v_m_s: Vec3
    speed_capped: bool
    workspace_clipped: bool


def approach_limit(speed_prev_m_s: float, speed_max_m_s: float, period_s: float, approach_s: float) -> float:
    """Largest speed this period when the last commanded speed was speed_prev (first-order approach to the cap)."""
    s_prev = min(max(speed_prev_m_s, 0.0), speed_max_m_s)
    return min(speed_max_m_s, s_prev + (speed_max_m_s - s_prev) * min(period_s / approach_s, 1.0))


def cap_speed(v: Vec3, speed_max_m_s: float) -> tuple[Vec3, bool]:
    """Scale v down to |v| <= speed_max (direction kept); (v, whether it was scaled)."""
    n = math.hypot(*v)
    if n <= speed_max_m_s:
        return v, False
    k = speed_max_m_s / n
    return (v[0] * k, v[1] * k, v[2] * k), True


def allowed_speed(gap_m: float, period_s: float, decel_m_s2: float) -> float:
    """Largest speed toward a boundary `gap_m` away (negative: beyond it).

    In front of it: the speed from which slowing by a T per period covers exactly the gap,
    a T (sqrt(1/4 + 2 gap/(a T²)) - 1/2) (≈ sqrt(2 a gap) far away), and at most gap/T: the
    reference brakes at a = `decel_m_s2` and stops on the boundary (the joint references are
    acceleration-limited: a stop within one period would overshoot). Beyond it by at most
    RECOVER_M: gap/T < 0, back onto the boundary (this removes the drift of joint references
    that realise v only approximately). Further out: 0, never deeper, and no large motion
    nobody asked for.
    """
    if gap_m >= 0.0:
        aT = decel_m_s2 * period_s
        return min(gap_m / period_s, aT * (math.sqrt(0.25 + 2.0 * gap_m / (aT * period_s)) - 0.5))
    if gap_m >= -RECOVER_M:
        return gap_m / period_s
    return 0.0


def clip_to_box(
    p: Sequence[float], v: Vec3, box_min: Vec3, box_max: Vec3, period_s: float, decel_m_s2: float
) -> tuple[Vec3, bool]:
    """Per axis -allowed(p_i - min_i) <= v_i <= allowed(max_i - p_i): the reference slides along the faces.
    Inside the box both limits are >= 0, so only the one v_i moves toward can act: the other is not computed."""
    out = [0.0, 0.0, 0.0]
    for i in range(3):
        vi, up, down = v[i], box_max[i] - p[i], p[i] - box_min[i]
        if not (up >= 0.0 and down >= 0.0):  # beyond a face (or a NaN): both limits
            out[i] = max(min(vi, allowed_speed(up, period_s, decel_m_s2)), -allowed_speed(down, period_s, decel_m_s2))
        elif vi > 0.0:
            out[i] = min(vi, allowed_speed(up, period_s, decel_m_s2))
        elif vi < 0.0:
            out[i] = max(vi, -allowed_speed(down, period_s, decel_m_s2))
        else:  # 0 (or NaN): no limit acts on it
            out[i] = vi
    clipped = out[0] != v[0] or out[1] != v[1] or out[2] != v[2]
    return (out[0], out[1], out[2]), clipped


def clip_to_cylinder(
    p: Sequence[float], v: Vec3, center_xy: tuple[float, float], radius_m: float, period_s: float, decel_m_s2: float
) -> tuple[Vec3, bool]:
    """Keep the horizontal distance to the cylinder's axis >= radius: the inward radial speed is
    at most allowed(distance - radius); tangential and vertical parts pass."""
    dx, dy = p[0] - center_xy[0], p[1] - center_xy[1]
    rho = math.hypot(dx, dy)
    if rho < 1e-9:  # on the axis: no radial direction, stop horizontal motion
        return (0.0, 0.0, v[2]), v[0] != 0.0 or v[1] != 0.0
    nx, ny = dx / rho, dy / rho
    v_radial = v[0] * nx + v[1] * ny
    v_radial_min = -allowed_speed(rho - radius_m, period_s, decel_m_s2)
    if v_radial >= v_radial_min:
        return v, False
    k = v_radial_min - v_radial
    return (v[0] + k * nx, v[1] + k * ny, v[2]), True


def clip_to_sphere(
    p: Sequence[float], v: Vec3, center: Sequence[float], radius_m: float, period_s: float, decel_m_s2: float
) -> tuple[Vec3, bool]:
    """Keep |p - center| <= radius: the outward radial speed v.n is at most allowed(radius - distance).

    The excess is removed along the HORIZONTAL part n_xy of the normal, v' = v - (v.n - allowed) n_xy/|n_xy|²
    (then v'.n = allowed exactly), so the reference slides along the boundary horizontally: removing it
    along n itself would turn a horizontal push into a dive, since n is tilted wherever the wrist is above
    or below the shoulder. Where n is nearly vertical (|n_xy| < 0.2) the excess is removed along n."""
    dx, dy, dz = p[0] - center[0], p[1] - center[1], p[2] - center[2]
    dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    if dist < 1e-9:
        return v, False
    nx, ny, nz = dx / dist, dy / dist, dz / dist
    v_radial = v[0] * nx + v[1] * ny + v[2] * nz
    v_radial_max = allowed_speed(radius_m - dist, period_s, decel_m_s2)
    if v_radial <= v_radial_max:
        return v, False
    excess = v_radial - v_radial_max
    h2 = nx * nx + ny * ny
    if h2 >= _SPHERE_MIN_HORIZONTAL**2:
        return (v[0] - excess * nx / h2, v[1] - excess * ny / h2, v[2]), True
    return (v[0] - excess * nx, v[1] - excess * ny, v[2] - excess * nz), True


class Safety:
    """The workspace, speed and force limits of one controller."""

    def __init__(self, cfg: SafetyConfig, period_s: float) -> None:
        self.cfg = cfg
        self.period_s = period_s
        self._force_latched = False
        self._speed_prev_m_s = 0.0  # the speed limit_velocity allowed last period [m/s]

    @property
    def force_latched(self) -> bool:
        return self._force_latched

    def reset(self) -> None:
        self._force_latched = False
        self._speed_prev_m_s = 0.0

    def stop(self) -> None:
        """The reference stopped (a hold): the cap is approached from rest again."""
        self._speed_prev_m_s = 0.0

    def force_fault(self, f_norm_N: float) -> bool:
        """Update the latch with the current |f|; True while motion must stop."""
        if f_norm_N > self.cfg.force_limit_N:
            self._force_latched = True
        elif f_norm_N < self.cfg.force_release_N:
            self._force_latched = False
        return self._force_latched

    def limit_velocity(
        self,
        p_ref: Sequence[float],
        v: Vec3,
        p_wrist: Sequence[float] | None = None,
        p_shoulder: Sequence[float] | None = None,
    ) -> SafeVelocity:
        """The velocity the reference at p_ref (wrist centre p_wrist, shoulder p_shoulder) may take this period;
        the cap is approached from the speed this method allowed last period (see `stop`)."""
        cfg, T = self.cfg, self.period_s
        a = cfg.boundary_decel_m_s2
        box = cyl = reach = False
        if cfg.reach_sphere and p_wrist is not None and p_shoulder is not None:
            v, reach = clip_to_sphere(p_wrist, v, p_shoulder, cfg.reach_radius_m, T, cfg.reach_decel_m_s2)
        if cfg.box:
            v, box = clip_to_box(p_ref, v, cfg.box_min_m, cfg.box_max_m, T, a)
        if cfg.keepout_cylinder:
            v, cyl = clip_to_cylinder(p_ref, v, cfg.cylinder_center_xy_m, cfg.cylinder_radius_m, T, a)
            if cyl and cfg.box:  # the cylinder's outward push may cross a face: the box has the last word
                v, _ = clip_to_box(p_ref, v, cfg.box_min_m, cfg.box_max_m, T, a)
        speed_max = approach_limit(self._speed_prev_m_s, cfg.speed_max_m_s, T, cfg.speed_approach_s)
        v, capped = cap_speed(v, speed_max)
        self._speed_prev_m_s = math.hypot(*v)
        return SafeVelocity(v, capped, box or cyl or reach)
