"""Layer 4, unknown goal: how a person searches by touch — probe a fan of directions, and treat a stall as a wall.

Without a visual target, people first explore: they push briefly in several directions and compare what
each feels like before committing to one (exploratory procedures, Lederman & Klatzky 1987). Two limits of
perception bound what a probe can tell:

- direction: two push directions closer than the force-direction discrimination threshold feel the same
  (18–33°, Barbagli et al. 2006), so the fan is refined coarse to fine (90°, 45°, 22.5°, ...) only while
  its spacing is at least the operator's `direction_resolution_rad`;
- magnitude: two resistances whose ratio is below 1 + the Weber fraction for viscosity (≈ 0.34 for the
  hand, Jones & Hunter 1993) feel the same; among the directions that feel as easy as the easiest, the
  choice is a coin toss.

`ProbeSweep` is one such sweep: it says which direction to push next, collects the felt ln R of each probe
(samples are attributed to a probe through the efference copy: the probe's index travels with the force
through the haptic delay line) and, when done, the chosen heading. A probe that never moved (every sample
below the felt-motion threshold) counts as a wall.

`StallDetector`: a hand that pushes but feels no motion for `STALL_DWELL_S` is blocked (the robot's reach
limit, a safety boundary, or a direction so heavy it barely moves). A person takes that as a wall: they turn
away and probe again (`Walls` remembers where, so the next fan leaves the blocked directions out).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

from human_model.errors import HumanModelError

COARSE_SPACING_RAD = math.pi / 2.0  # the first fan: four directions, a quarter turn apart
PROBE_RAMP_S = 0.25  # a probe speeds up (and slows down) over this time [s]
# and holds its speed this long, listening: several times the admittance's own time constant (m/d ≈ 0.1 s)
# and longer than the haptic delay, so the felt |f|/|v| is the damping, not the inertia
PROBE_HOLD_S = 0.5
PROBE_DURATION_S = 2.0 * PROBE_RAMP_S + PROBE_HOLD_S
STALL_DWELL_S = 0.5  # pushing with no felt motion this long means blocked (haptic delay + a decision) [s]
WALL_CONE_COS = 0.5  # a remembered wall excludes directions within 60° of the blocked push
WALL_MEMORY_M = 0.10  # a wall is remembered while the handle is this close to where it was met [m]


def probe_shape(t_s: float) -> float:
    """Planned-speed profile of one probe, 0..1: a minimum-jerk ramp up, a hold, a ramp down."""
    if t_s <= 0.0 or t_s >= PROBE_DURATION_S:
        return 0.0
    rest_s = PROBE_DURATION_S - t_s
    x = (rest_s if rest_s < t_s else t_s) / PROBE_RAMP_S  # min(t_s, rest_s), without the call
    # min_jerk_position(x) (planner.py), inlined: every period of a probe
    x = 0.0 if 0.0 > x else x
    x = 1.0 if 1.0 < x else x
    return x * x * x * (10.0 + x * (-15.0 + 6.0 * x))


def probe_listening(t_s: float) -> bool:
    """Is a probe's force at time t_s into it pushed at its held speed (its felt samples count)?"""
    return PROBE_RAMP_S <= t_s < PROBE_RAMP_S + PROBE_HOLD_S


class SweepResult(NamedTuple):
    heading_rad: float  # the chosen push direction (world, about z)
    best_log_r: float  # mean felt ln R of the easiest probe [ln(N·s/m)]; inf if every probe was blocked
    probes: int  # how many directions were pushed


class ProbeSweep:
    """A coarse-to-fine fan of probes; `next_heading()` → push that way for `PROBE_DURATION_S`, then `feel`.

    `allowed(heading_rad)` says whether a direction may be probed (not into the column, the workspace edge
    or a remembered wall). `uniform()` draws from [0, 1) (the operator's own random stream). With
    `use_touch` False the probes are made the same way but the choice ignores what they felt (a control
    condition without haptic steering): a uniform pick among the fan.
    """

    def __init__(self, start_rad: float, resolution_rad: float, weber_fraction: float,
                 allowed: Callable[[float], bool], uniform: Callable[[], float], use_touch: bool = True) -> None:
        if not 0.0 < resolution_rad <= COARSE_SPACING_RAD:
            raise HumanModelError(f"resolution_rad={resolution_rad!r} must be in (0, {COARSE_SPACING_RAD:.4f}] rad")
        if not weber_fraction >= 0.0:
            raise HumanModelError(f"weber_fraction={weber_fraction!r} must be >= 0")
        self.resolution_rad = resolution_rad
        self.log_jnd = math.log1p(weber_fraction)
        self.allowed, self.uniform, self.use_touch = allowed, uniform, use_touch
        self.spacing_rad = COARSE_SPACING_RAD
        self.felt: dict[float, float] = {}  # heading -> mean felt ln R (inf: never moved)
        self._sums: dict[int, list[float]] = {}  # probe index -> [sum ln R, samples]
        self._headings: list[float] = []  # probe index -> heading
        self._queue = [_wrap(start_rad + k * COARSE_SPACING_RAD) for k in range(4)]
        self._best: float | None = None
        self.result: SweepResult | None = None

    def next_heading(self) -> tuple[int, float] | None:
        """(probe index, heading) of the next probe, or None when the sweep is over (see `result`)."""
        while True:
            while self._queue:
                heading = self._queue.pop(0)
                if self.allowed(heading):
                    self._headings.append(heading)
                    self._sums[len(self._headings) - 1] = [0.0, 0.0]
                    return len(self._headings) - 1, heading
            if not self._refine():
                return None

    def feel(self, probe: int, log_r: float) -> None:
        """One felt sample (ln R) of a probe, matched to it by the index its force carried."""
        acc = self._sums.get(probe)
        if acc is not None:
            acc[0] += log_r
            acc[1] += 1.0

    def _refine(self) -> bool:
        """Close the current fan: pick its easiest; queue a finer fan around it while the spacing allows."""
        for i, heading in enumerate(self._headings):
            if heading not in self.felt:
                total, n = self._sums[i]
                self.felt[heading] = total / n if n > 0 else math.inf
        self._best = self._choose()
        half = 0.5 * self.spacing_rad
        if self._best is None or self.felt[self._best] == math.inf or half < self.resolution_rad:
            best = self._best
            self.result = SweepResult(math.nan if best is None else best,
                                      math.inf if best is None else self.felt[best], len(self._headings))
            return False
        self.spacing_rad = half
        self._queue = [h for h in (_wrap(self._best - half), _wrap(self._best + half)) if h not in self.felt]
        return True

    def _choose(self) -> float | None:
        """The easiest felt direction; a uniform pick among those that feel as easy (within one JND)."""
        if not self.felt:
            return None
        lowest = min(self.felt.values())
        if self.use_touch:
            if lowest == math.inf:
                return next(iter(self.felt))
            pool = sorted(h for h, v in self.felt.items() if v - lowest <= self.log_jnd)
        elif self._best is not None:
            pool = [self._best]  # the first pick stands: the finer probes are made but not used
        else:
            pool = sorted(h for h, v in self.felt.items() if v < math.inf) or sorted(self.felt)
        return pool[min(int(self.uniform() * len(pool)), len(pool) - 1)]


class StallDetector:
    """True once the hand has pushed (planned speed above rest) without felt motion for `STALL_DWELL_S`."""

    def __init__(self) -> None:
        self.stalled_s = 0.0

    def update(self, dt_s: float, pushing: bool, felt_speed_m_s: float, rest_speed_m_s: float) -> bool:
        self.stalled_s = self.stalled_s + dt_s if pushing and felt_speed_m_s < rest_speed_m_s else 0.0
        return self.stalled_s >= STALL_DWELL_S

    def reset(self) -> None:
        self.stalled_s = 0.0


class Walls:
    """Where the hand was blocked, and which way it pushed: directions into a nearby wall are not probed."""

    def __init__(self) -> None:
        self._walls: list[tuple[float, float, float, float]] = []  # (x, y, ux, uy)

    def add(self, x: float, y: float, heading_rad: float) -> None:
        self._walls.append((x, y, math.cos(heading_rad), math.sin(heading_rad)))

    def blocks(self, x: float, y: float, heading_rad: float) -> bool:
        hx, hy = math.cos(heading_rad), math.sin(heading_rad)
        return any(math.hypot(x - wx, y - wy) <= WALL_MEMORY_M and hx * ux + hy * uy > WALL_CONE_COS
                   for wx, wy, ux, uy in self._walls)

    def __len__(self) -> int:
        return len(self._walls)


def _wrap(angle_rad: float) -> float:
    """Angle in [-π, π), rounded to 1e-12 rad so that the same direction reached twice is the same key."""
    a = math.remainder(angle_rad, 2.0 * math.pi)
    return round(a if a < math.pi else a - 2.0 * math.pi, 12)
