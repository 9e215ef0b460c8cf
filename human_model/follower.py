"""A hand that does not search: it yields to wherever the handle goes (the control of "is the operator led?").

The searching operator (operator.py, search.py) finds an unseen goal by comparing what pushes feel like; a law
that only makes some directions lighter needs that search. A law that deflects the motion (a damping tensor,
controller/vaf.py's VAF-tensor; guidance virtual fixtures, Marayong et al. 2003) could lead even a hand that
does not search. `Follower` is such a hand, with nothing of the searching operator's perception or planning:

- it pushes with the volunteer's preferred force, ramped up over `FORCE_RAMP_S` (minimum jerk), then held;
- the push starts along a random heading (the unknown goal gives it none) and then turns toward the direction it
  feels the handle move, as felt `haptic_delay_s` late, with the time constant `YIELD_S` (a compliant hand's
  yielding to the motion; a model choice, a few haptic delays, so the turn is smooth and stays delay-stable);
- it lets go when pushing has felt `arrival_resistance_ratio` times heavier than the easiest felt for
  `haptics.ARRIVAL_DWELL_S` after `haptics.ARRIVAL_MIN_TRAVEL_M` of travel (the searching operator's own
  arrival cue, `haptics.ArrivalFeeler`), or when the handle has not moved for `STALL_S` while pushing (it is
  stuck: a wall), or at the task's time limit.
With a scalar law (motion parallel to the push) it goes straight along its first heading; with a tensor the
motion turns toward the tensor's easy axis, and the hand with it.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from human_model.feedback import DelayLine
from human_model.haptics import MOVING_SPEED_M_PER_S, ArrivalFeeler, FeltResistance
from human_model.planner import min_jerk_position

FORCE_RAMP_S = 0.5  # the push builds up over this time [s]
YIELD_S = 0.3  # time constant of the turn toward the felt motion [s]
STALL_S = 1.0  # pushing with no felt motion this long: stuck, let go [s]


class FollowerDiagnostics(NamedTuple):
    heading_rad: float  # push direction about z
    resistance_Ns_per_m: float  # smoothed felt |f| / |v|
    phase: str  # "pushing" | "released"


class FollowerOutput(NamedTuple):
    force_world_N: np.ndarray  # (3,) [N]
    released: bool
    diag: FollowerDiagnostics


class Follower:
    """One trial of the non-searching hand (module docstring); `step` as the synthetic operator's."""

    def __init__(self, volunteer: Any, task: Any, seed: int) -> None:
        self._force_N = float(volunteer.preferred_force_N)
        self._felt = DelayLine(float(volunteer.haptic_delay_s))
        self._arrival = ArrivalFeeler(float(volunteer.arrival_resistance_ratio))
        self._resistance = FeltResistance(400.0)  # prior: the heaviest the laws give [N·s/m]
        self._heading = float(np.random.default_rng(seed).uniform(-math.pi, math.pi))
        self._time_limit_s = float(task.time_limit_s)
        self._start: tuple[float, float] | None = None
        self._t0_s: float | None = None
        self._t_prev_s: float | None = None
        self._still_s = 0.0
        self._released = False

    def step(self, t_s: float, p_world_grip: np.ndarray, v_world_grip: np.ndarray) -> FollowerOutput:
        if self._t0_s is None:
            self._t0_s = self._t_prev_s = t_s
            self._start = (float(p_world_grip[0]), float(p_world_grip[1]))
        dt = t_s - self._t_prev_s
        self._t_prev_s = t_s
        if self._released or t_s - self._t0_s >= self._time_limit_s:
            return self._release()
        ramp = (t_s - self._t0_s) / FORCE_RAMP_S
        f = self._force_N * min_jerk_position(1.0 if 1.0 < ramp else ramp)
        fx, fy = f * math.cos(self._heading), f * math.sin(self._heading)
        if isinstance(p_world_grip, np.ndarray):
            p_world_grip = p_world_grip.tolist()
        if isinstance(v_world_grip, np.ndarray):
            v_world_grip = v_world_grip.tolist()
        vx, vy = float(v_world_grip[0]), float(v_world_grip[1])
        self._felt.push(t_s, (fx, fy, vx, vy))
        ffx, ffy, fvx, fvy = self._felt.read(t_s)  # the own push and the motion, as felt
        speed = math.hypot(fvx, fvy)
        if speed >= MOVING_SPEED_M_PER_S:
            turn = math.remainder(math.atan2(fvy, fvx) - self._heading, 2.0 * math.pi)
            w = dt / YIELD_S
            self._heading += turn * (1.0 if 1.0 < w else w)  # yield toward the felt motion
            self._still_s = 0.0
        elif t_s - self._t0_s > FORCE_RAMP_S + self._felt.delay_s:
            self._still_s += dt
        # the felt |f| and |v| of the horizontal push and motion
        self._resistance.feel(dt, math.sqrt(ffx * ffx + ffy * ffy), math.sqrt(fvx * fvx + fvy * fvy))
        travelled = math.dist(self._start, (float(p_world_grip[0]), float(p_world_grip[1])))
        if self._arrival.update(dt, self._resistance.log_value, travelled, True) or self._still_s >= STALL_S:
            return self._release()
        heading = self._heading
        force = np.array((math.cos(heading) * f, math.sin(heading) * f, 0.0 * f))
        diag = FollowerDiagnostics(heading, self._resistance.value_Ns_per_m, "pushing")
        return FollowerOutput(force, False, diag)

    def _release(self) -> FollowerOutput:
        self._released = True
        return FollowerOutput(np.zeros(3), True, FollowerDiagnostics(self._heading, self._resistance.value_Ns_per_m,
                                                                     "released"))  # fmt: skip
