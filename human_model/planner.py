"""Layer 2: motor planning. A route around the robot's column, a minimum-jerk pace, an effort limit.

Route. The operator heads for the goal along the shortest horizontal path that keeps a personal
margin from the keep-out cylinder: a straight line if it clears the circle of radius
R = keepout_radius + safety_margin, otherwise tangent - arc - tangent around that circle. The route
is re-planned every period from the operator's intended point (`route_step`), so a deviation (a felt
easier direction) is not fought back but folded into a new route. The side (clockwise or not) is
chosen once, the shorter one, and kept.

Pace. Minimum jerk (Flash & Hogan 1985): x = x0 + A(10τ³ - 15τ⁴ + 6τ⁵), speed (A/T)·30τ²(1-τ)².
The first half of the bell runs on time (τ̇ = κ/T), the second half on the remaining distance (the
speed the minimum-jerk profile has at that remaining share of the way), so the plan stops at the goal
even when the route changed on the way. κ ∈ [κ_min, 1] is the effort limit (`EffortPace`).

Plain floats: `route_step`, the pace and the minimum-jerk shapes run every 4 ms (there a min(a, b) is written
`b if b < a else a` and a max(a, b) `b if b > a else a`, the same values without the builtins' calls).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

MIN_JERK_PEAK_SPEED = 1.875  # max of 30τ²(1-τ)², at τ = 1/2
PACE_MIN = 0.02  # κ never drops below this: the operator always creeps on
FORCE_FILTER_S = 0.1  # the felt force is smoothed over this time before it sets the pace [s]
_LOG_PACE_MIN = math.log(PACE_MIN)
_TWO_PI = 2.0 * math.pi


def min_jerk_position(tau: float) -> float:
    """Share of the way covered at phase τ ∈ [0, 1]."""
    t = 0.0 if 0.0 > tau else tau
    t = 1.0 if 1.0 < t else t
    return t * t * t * (10.0 + t * (-15.0 + 6.0 * t))


def min_jerk_speed(tau: float) -> float:
    """d/dτ of `min_jerk_position`: 30τ²(1-τ)², zero outside [0, 1]."""
    if not 0.0 < tau < 1.0:
        return 0.0
    return 30.0 * tau * tau * (1.0 - tau) * (1.0 - tau)


def _speed_at_share_table(n: int) -> tuple[float, list[float]]:
    """Table of the minimum-jerk speed at a covered share x ∈ [0, 1/2], on a uniform grid of x^(1/3).

    Near the ends x ≈ 10τ³, so the speed is smooth in x^(1/3) and linear interpolation is accurate.
    """
    u = np.linspace(0.0, 0.5 ** (1.0 / 3.0), n)
    x = u**3
    tau = np.cbrt(x / 10.0)  # start of Newton at the small-τ approximation
    for _ in range(30):
        f = tau**3 * (10.0 + tau * (-15.0 + 6.0 * tau)) - x
        df = 30.0 * tau**2 * (1.0 - tau) ** 2
        tau = np.clip(tau - f / np.where(df > 0, df, 1.0), 0.0, 0.5)
    speed = 30.0 * tau**2 * (1.0 - tau) ** 2
    return float(u[1] - u[0]), speed.tolist()


_SHARE_DU, _SHARE_SPEED = _speed_at_share_table(1025)


def min_jerk_speed_at_share(x: float) -> float:
    """Minimum-jerk speed (per A/T) when a share x of the way is covered (or left): symmetric in x ↔ 1-x."""
    left = 1.0 - x
    x = left if left < x else x
    if x <= 0.0:
        return 0.0
    f = x ** (1.0 / 3.0) / _SHARE_DU
    i = int(f)
    if i >= len(_SHARE_SPEED) - 1:
        return MIN_JERK_PEAK_SPEED
    w = f - i
    return _SHARE_SPEED[i] + w * (_SHARE_SPEED[i + 1] - _SHARE_SPEED[i])


class EffortPace:
    """κ: the plan's pace factor, adapted so the felt force settles at the preferred force.

    d(ln κ)/dt = rate · (1 - F/F_pref), ln κ ∈ [ln κ_min, 0], F the felt force magnitude smoothed over
    `FORCE_FILTER_S`. People do not push ever harder when the load resists; they slow down.
    """

    def __init__(self, preferred_force_N: float, rate_per_s: float) -> None:
        self.preferred_force_N = preferred_force_N
        self.rate_per_s = rate_per_s
        self.log_pace = 0.0
        self.force_N = 0.0  # smoothed felt force

    def update(self, dt_s: float, felt_force_N: float) -> float:
        """Advance by dt with the felt force magnitude; return κ."""
        w = dt_s / FORCE_FILTER_S
        self.force_N += (felt_force_N - self.force_N) * (1.0 if 1.0 < w else w)
        log_pace = self.log_pace + dt_s * self.rate_per_s * (1.0 - self.force_N / self.preferred_force_N)
        log_pace = _LOG_PACE_MIN if _LOG_PACE_MIN > log_pace else log_pace
        self.log_pace = log_pace = 0.0 if 0.0 < log_pace else log_pace
        return math.exp(log_pace)


# --- route around the keep-out circle -----------------------------------------------------------


def _around(dpx: float, dpy: float, dp: float, dgx: float, dgy: float, dg: float, r: float, side: int
            ) -> tuple[float, float, float, float]:
    """Tangent - arc - tangent from P to G around the circle of radius r, counter-clockwise if side=+1;
    (dpx, dpy) and (dgx, dgy): P and G from the circle's center, dp and dg their lengths.

    Returns (heading x, heading y, length [m], arc angle [rad]). P and G must lie outside the circle.
    """
    cos_p, cos_g = r / dp, r / dg
    th1 = math.atan2(dpy, dpx) + side * math.acos(1.0 if 1.0 < cos_p else cos_p)  # leaves P's tangent here
    th2 = math.atan2(dgy, dgx) - side * math.acos(1.0 if 1.0 < cos_g else cos_g)  # joins G's tangent here
    arc = (side * (th2 - th1)) % _TWO_PI
    tangent_p, tangent_g = dp * dp - r * r, dg * dg - r * r  # squared tangent lengths
    length = (math.sqrt(0.0 if 0.0 > tangent_p else tangent_p) + r * arc
              + math.sqrt(0.0 if 0.0 > tangent_g else tangent_g))
    return -side * math.sin(th1), side * math.cos(th1), length, arc


def _effective_radius(dp: float, dg: float, r: float) -> float:
    """The route's radius, shrunk just inside P or G if one of them is closer to the column than r
    (dp, dg: their distances from the column's axis)."""
    rp, rg = (1.0 - 1e-9) * dp, (1.0 - 1e-9) * dg
    r = rp if rp < r else r
    return rg if rg < r else r


def route_step(px: float, py: float, gx: float, gy: float, cx: float, cy: float, radius_m: float, side: int
               ) -> tuple[float, float, float, int]:
    """Heading and remaining length of the route re-planned from P, keeping `side` once it is chosen.

    Returns (heading x, heading y, remaining length [m], side): side 0 while the straight line is
    clear, else +1 (counter-clockwise) or -1, chosen once as the shorter way round. At the goal the
    heading is (0, 0).
    """
    if radius_m > 0.0:
        dpx, dpy, dgx, dgy = px - cx, py - cy, gx - cx, gy - cy  # P and G from the column
        dp, dg = math.hypot(dpx, dpy), math.hypot(dgx, dgy)
        # _effective_radius(dp, dg, radius_m), inlined (this runs every period): the radius shrunk just inside P or G
        rp, rg = (1.0 - 1e-9) * dp, (1.0 - 1e-9) * dg
        r = rp if rp < radius_m else radius_m
        r = rg if rg < r else r
        # does the segment P→G pass strictly inside the circle (c, r)? Its point nearest to c, at share s
        dx, dy = gx - px, gy - py
        l2 = dx * dx + dy * dy
        if l2 == 0.0:
            s = 0.0
        else:
            s = ((cx - px) * dx + (cy - py) * dy) / l2
            s = 0.0 if 0.0 > s else s
            s = 1.0 if 1.0 < s else s
        ex, ey = px + s * dx - cx, py + s * dy - cy
        blocked = ex * ex + ey * ey < r * r * (1.0 - 1e-9)
    else:
        blocked = False
    if not blocked:
        dx, dy = gx - px, gy - py
        dist = math.hypot(dx, dy)
        if dist == 0.0:
            return 0.0, 0.0, 0.0, side
        return dx / dist, dy / dist, dist, side
    if side == 0:
        ccw, cw = _around(dpx, dpy, dp, dgx, dgy, dg, r, 1), _around(dpx, dpy, dp, dgx, dgy, dg, r, -1)
        side = 1 if ccw[2] <= cw[2] else -1
    hx, hy, length, _ = _around(dpx, dpy, dp, dgx, dgy, dg, r, side)
    return hx, hy, length, side


class Route(NamedTuple):
    """The route planned at the start (for the pace's length scale, figures and tests)."""

    start_xy: tuple[float, float]
    goal_xy: tuple[float, float]
    center_xy: tuple[float, float]
    radius_m: float  # radius of the arc actually used [m]
    side: int  # 0 straight, +1 counter-clockwise, -1 clockwise
    length_m: float

    def points(self, spacing_m: float = 0.005) -> np.ndarray:
        """Points along the route, about `spacing_m` apart, start and goal included: (n, 2) [m]."""

        def line(a: tuple[float, float], b: tuple[float, float]) -> np.ndarray:
            return np.linspace(a, b, max(int(math.ceil(math.dist(a, b) / spacing_m)), 1) + 1)

        if self.side == 0:
            return line(self.start_xy, self.goal_xy)
        (sx, sy), (gx, gy), (cx, cy) = self.start_xy, self.goal_xy, self.center_xy
        r, side = self.radius_m, self.side
        th1 = math.atan2(sy - cy, sx - cx) + side * math.acos(min(r / math.hypot(sx - cx, sy - cy), 1.0))
        th2 = math.atan2(gy - cy, gx - cx) - side * math.acos(min(r / math.hypot(gx - cx, gy - cy), 1.0))
        arc = (side * (th2 - th1)) % _TWO_PI
        t1 = (cx + r * math.cos(th1), cy + r * math.sin(th1))
        t2 = (cx + r * math.cos(th2), cy + r * math.sin(th2))
        th = th1 + side * np.linspace(0.0, arc, max(int(math.ceil(r * arc / spacing_m)), 1) + 1)
        arc_pts = np.column_stack((cx + r * np.cos(th), cy + r * np.sin(th)))
        return np.vstack((line(self.start_xy, t1), arc_pts[1:], line(t2, self.goal_xy)[1:]))


def plan_route(start_xy: tuple[float, float], goal_xy: tuple[float, float], center_xy: tuple[float, float],
               radius_m: float) -> Route:
    """The shortest route from start to goal that stays outside the circle (center, radius_m)."""
    (sx, sy), (gx, gy), (cx, cy) = start_xy, goal_xy, center_xy
    _, _, length, side = route_step(sx, sy, gx, gy, cx, cy, radius_m, 0)
    r = _effective_radius(math.hypot(sx - cx, sy - cy), math.hypot(gx - cx, gy - cy), radius_m) if side else radius_m
    return Route((sx, sy), (gx, gy), (cx, cy), r, side, length)
