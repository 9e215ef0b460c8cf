"""Where an experiment may put the grip: above the floor, inside the controller's safety limits, within reach.

Checked when a configuration is made, so a bad start or goal is a one-line ExperimentConfigError naming the
setting before anything runs or is written. Reach is the robot's own inverse kinematics with the handle
pointing down (sim.trial.start_configuration, as every trial starts).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from experiments.errors import ExperimentConfigError

FLOOR_CLEARANCE_M = 0.05  # the grip must be higher than this: the handle hangs below it [m]
REACH_SCAN_M = tuple(0.02 * i for i in range(51))  # radii from the base axis tried for the error message [m]


def _point(p_world_m: Sequence[float]) -> tuple[float, float, float]:
    """As plain floats, rounded to a micrometre for the messages."""
    x, y, z = (round(float(v), 6) for v in p_world_m)
    return (x, y, z)


def reachable(p_world_m: Sequence[float]) -> bool:
    """Can the grip be placed at p with the handle pointing down?"""
    from controller.kinematics import KinematicsError
    from sim.trial import start_configuration

    try:
        start_configuration(np.asarray(p_world_m, float))
    except KinematicsError:
        return False
    return True


def reach_text(p_world_m: Sequence[float]) -> str:
    """The reachable radii from the base axis at p's height and azimuth, as text for an error message."""
    x, y, z = (float(v) for v in p_world_m)
    azimuth = math.atan2(y, x)
    ok = [r for r in REACH_SCAN_M if reachable((r * math.cos(azimuth), r * math.sin(azimuth), z))]
    if not ok:
        return f"no grip position at z = {z:g} m is reachable with the handle pointing down"
    return (f"at z = {z:g} m in this direction the grip reaches {min(ok):.2f} to {max(ok):.2f} m from the "
            f"base axis (here {math.hypot(x, y):.2f} m)")


def check_grip_point(name: str, shown: Any, p_world_m: Sequence[float], where: str = "") -> None:
    """ExperimentConfigError naming `name`=`shown` unless the grip can be put at p: above the floor, reachable.

    `where` says how p was made from the setting (e.g. "at the start's height")."""
    p = _point(p_world_m)
    at = f" ({where}: {p})" if where else ""
    if not p[2] > FLOOR_CLEARANCE_M:
        raise ExperimentConfigError(
            f"{name}={shown!r}{at} is at z = {p[2]:g} m: the grip must be above the floor, z > {FLOOR_CLEARANCE_M} m"
        )
    if not reachable(p):
        raise ExperimentConfigError(
            f"{name}={shown!r}{at} is out of the IRB140's reach with the handle pointing down; valid: {reach_text(p)}"
        )


def check_safety_limits(name: str, shown: Any, p_world_m: Sequence[float], safety: Any, section: str, where: str = "") -> None:
    """ExperimentConfigError unless p lies inside the safety box and outside the keep-out cylinder of a
    controller's safety section (controller.config.SafetyConfig, named `section`, e.g. controllers.VAF.safety)."""
    p = _point(p_world_m)
    at = f" ({where}: {p})" if where else ""
    if safety.box and not all(lo < v < hi for lo, v, hi in zip(safety.box_min_m, p, safety.box_max_m)):
        box = ", ".join(f"{axis} in ({lo:g}, {hi:g})" for axis, lo, hi in zip("xyz", safety.box_min_m, safety.box_max_m))
        raise ExperimentConfigError(f"{name}={shown!r}{at} lies outside the safety box of {section}; valid: {box} m")
    if safety.keepout_cylinder:
        r = math.dist(p[:2], safety.cylinder_center_xy_m)
        if r <= safety.cylinder_radius_m:
            raise ExperimentConfigError(
                f"{name}={shown!r}{at} lies inside the keep-out cylinder of {section} ({r:.3f} m from its axis); "
                f"valid: more than {safety.cylinder_radius_m:g} m from {tuple(safety.cylinder_center_xy_m)}"
            )


def check_goal_area(cfg: Any) -> None:
    """ExperimentConfigError unless an experiment's goal area is well formed: `goal_radius_range_m` (from the column
    axis, outside `keepout_radius_m`), `goal_angle_deg` (from +x) and `goal_distance_range_m` (from the start), each
    an increasing pair."""
    from experiments.errors import check

    for name, unit in (("goal_radius_range_m", "m"), ("goal_angle_deg", "deg"), ("goal_distance_range_m", "m")):
        lo, hi = check.vector(name, getattr(cfg, name), 2, unit)
        check.less(f"{name}[0]", lo, f"{name}[1]", hi, unit)
    if not cfg.goal_radius_range_m[0] > cfg.keepout_radius_m >= 0:
        raise ExperimentConfigError(
            f"goal_radius_range_m starts at {cfg.goal_radius_range_m[0]!r}: it must lie outside the keep-out "
            f"radius {cfg.keepout_radius_m!r} m"
        )
    check.positive("goal_distance_range_m[0]", cfg.goal_distance_range_m[0], "m")


def draw_area_point(rng: np.random.Generator, cfg: Any) -> tuple[float, float] | None:
    """One draw of a goal, uniform over the area of `check_goal_area` (annulus sector around
    `keepout_center_xy_m`); None if it falls outside the distance range from `p_start_world_m` (reject, draw again).
    Reachability is the caller's check."""
    (cx, cy), start = cfg.keepout_center_xy_m, cfg.p_start_world_m
    r_lo, r_hi = cfg.goal_radius_range_m
    a_lo, a_hi = (math.radians(a) for a in cfg.goal_angle_deg)
    u_r, u_a = rng.random(2).tolist()
    r = math.sqrt(r_lo**2 + u_r * (r_hi**2 - r_lo**2))  # uniform over the annulus' area
    a = a_lo + u_a * (a_hi - a_lo)
    g = (cx + r * math.cos(a), cy + r * math.sin(a))
    d_lo, d_hi = cfg.goal_distance_range_m
    return g if d_lo <= math.dist(g, start[:2]) <= d_hi else None
