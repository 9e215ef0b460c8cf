"""What the operator is asked to do: reach a goal, find an unknown one, or move with a stiff arm."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from human_model.errors import HumanModelError, check

MODES = ("reach", "unknown_goal", "stiff_arm")
_RANGES = (  # (field, lo, hi, unit): the valid range of each scalar setting
    ("keepout_radius_m", 0.0, 2.0, "m"),
    ("time_limit_s", 0.1, 3600.0, "s"),
    ("workspace_radius_m", 0.05, 5.0, "m"),
    ("stiff_arm_amplitude_m", 0.0, 0.3, "m"),
    ("stiff_arm_freq_Hz", 0.05, 2.0, "Hz"),
)


@dataclass(frozen=True)
class Task:
    """One trial's instructions, world frame W (z up), SI units. Vectors are stored as float tuples.

    The goal is the vertical line through `p_goal_world`'s xy (its z is ignored for errors). In
    "stiff_arm" mode the goal is ignored: the operator moves the handle back and forth along
    `stiff_arm_axis` (amplitude 0: it holds the handle) with a co-contracted arm.
    """

    p_start_world: tuple[float, float, float]  # (3,) grip at the start [m]
    p_goal_world: tuple[float, float, float]  # (3,) a point of the goal line [m]
    goal_known: bool = True  # False only with mode "unknown_goal"
    keepout_center_xy: tuple[float, float] = (0.0, 0.0)  # (2,) axis of the robot's column [m]
    keepout_radius_m: float = 0.25  # 0: no keep-out zone [m]
    time_limit_s: float = 40.0  # the operator lets go at this time [s]
    mode: str = "reach"  # "reach" | "unknown_goal" | "stiff_arm"
    workspace_radius_m: float = 0.9  # horizontal radius around the column holding start and goal [m]
    stiff_arm_amplitude_m: float = 0.10  # back-and-forth half-stroke [m]
    stiff_arm_freq_Hz: float = 0.4  # back-and-forth rate [Hz]
    stiff_arm_axis: tuple[float, float, float] = (1.0, 0.0, 0.0)  # (3,) stroke direction, normalised here
    # stiff arm: also correct what is seen (delayed); off by default so that a stability sweep measures the
    # robot against a stiff arm, not the operator's own delayed visual loop
    stiff_arm_visual_correction: bool = False

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "p_start_world", check.vector("p_start_world", self.p_start_world, 3, "m"))
        set_(self, "p_goal_world", check.vector("p_goal_world", self.p_goal_world, 3, "m"))
        set_(self, "keepout_center_xy", check.vector("keepout_center_xy", self.keepout_center_xy, 2, "m"))
        check.choice("mode", self.mode, MODES)
        if not isinstance(self.goal_known, (bool, np.bool_)):
            raise HumanModelError(f"goal_known={self.goal_known!r} must be a bool")
        set_(self, "goal_known", bool(self.goal_known))
        if self.mode == "unknown_goal" and self.goal_known:
            raise HumanModelError("mode='unknown_goal' needs goal_known=False")
        if self.mode == "reach" and not self.goal_known:
            raise HumanModelError("goal_known=False needs mode='unknown_goal'")
        for name, lo, hi, unit in _RANGES:
            set_(self, name, check.in_range(name, getattr(self, name), lo, hi, unit))
        axis = check.vector("stiff_arm_axis", self.stiff_arm_axis, 3)
        norm = math.sqrt(sum(a * a for a in axis))
        if norm < 1e-9:
            raise HumanModelError(f"stiff_arm_axis={self.stiff_arm_axis!r} must be a non-zero direction")
        set_(self, "stiff_arm_axis", tuple(a / norm for a in axis))
        check.greater("workspace_radius_m", self.workspace_radius_m, "keepout_radius_m", self.keepout_radius_m)
        points = [("p_start_world", self.p_start_world)]
        if self.mode == "stiff_arm":
            a = self.stiff_arm_amplitude_m
            for sign, label in ((1.0, "+"), (-1.0, "-")):
                end = tuple(p + sign * a * u for p, u in zip(self.p_start_world, self.stiff_arm_axis))
                points.append((f"stroke end p_start_world {label} amplitude·axis", end))
        else:
            points.append(("p_goal_world", self.p_goal_world))
        for name, p in points:
            r = self.horizontal_distance_to_keepout_center_m(p)
            if r <= self.keepout_radius_m:
                raise HumanModelError(
                    f"{name}={tuple(p)!r} lies inside the keep-out cylinder (horizontal distance {r:.3f} m "
                    f"<= keepout_radius_m={self.keepout_radius_m} around {self.keepout_center_xy})"
                )
            if r > self.workspace_radius_m:
                raise HumanModelError(
                    f"{name}={tuple(p)!r} lies outside the workspace (horizontal distance {r:.3f} m "
                    f"> workspace_radius_m={self.workspace_radius_m})"
                )

    def horizontal_distance_to_keepout_center_m(self, p_world: tuple[float, ...]) -> float:
        """Horizontal distance from a point to the column's axis [m]."""
        return math.hypot(p_world[0] - self.keepout_center_xy[0], p_world[1] - self.keepout_center_xy[1])
