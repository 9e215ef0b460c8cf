"""Which of several goals is the operator heading to? A recursive Bayesian belief, a commit rule, and the law
that leaves the operator free until it commits, then guides with the VAF (thesis sec. 5.1, future work).

The thesis proposes, for a cell with several possible goals, to leave the operator free at first (low resistance
in every direction), then, "setting probabilistic thresholds", identify the goal and switch the ellipsoid's first
axis to it. This module is that proposal, made concrete:

Observation model (goal inference for shared autonomy: Dragan & Srinivasa, RSS 2012 / IJRR 2013; Javdani,
Srinivasa & Bagnell, RSS 2015). A Boltzmann-rational operator heading to goal g prefers motions of low cost,
P(ξ_{S→Q} | g) ∝ exp(−β C(ξ_{S→Q}) − β V_g(Q)) / exp(−β V_g(S)), with the cost C the path length and V_g the
length of the shortest path to g (around the robot's column: `geodesic`). The path-length term is the
same for every goal, so one period's grip displacement p → p' multiplies the belief in g by

    exp(β (V_g(p) − V_g(p')))                       (progress toward g, times β [1/m])

A push that barely moves the handle (a heavy direction) still says where the operator wants to go, so the
push direction is a second observation, with its own rate κ [1/s], over the period T:

    exp(κ T (cos φ_g − 1))                          (φ_g: angle between the force and the way to g)

Both act in the horizontal plane (a goal is a vertical line, as in the experiments). Between periods the goal
may change (the operator changes its mind) at a hazard rate h [1/s]: b ← (1 − hT) b + hT/K before each
observation (a K-state Markov chain of goals): every observation starts from a prior that gives each goal at
least hT/K, so a goal the evidence has all but ruled out can come back (the posterior itself may fall below hT/K
after strong evidence against a goal).

Commit rule, with hysteresis: the law commits to the most probable goal once its belief has been at least
`commit_threshold` (> 1/2, so at most one goal can pass it) for `commit_hold_s`; it de-commits when the
committed goal's belief has stayed below `decommit_threshold` for `decommit_hold_s` (a sustained push
elsewhere), and is free again until the next commitment.

Bad observations hold the belief: a non-finite position or force (or one so large that its distances or norm
overflow), or a displacement faster than `max_speed_m_s` (a measurement glitch, not a motion), is counted in
`rejected` and not used; a glitch re-anchors the progress terms at the new position (the next displacement is
measured from there).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from controller.errors import ConfigError, check
from controller.kinematics import KinematicState
from controller.min_curvature import Vec3
from controller.types import LawOutput

MAX_GOALS = 32
_XY = tuple[float, float]


@dataclass(frozen=True)
class GoalInferenceConfig:
    """The candidate goals and the belief's settings (used by `admittance.law = "multi_goal"`)."""

    # candidate goals: points of vertical goal lines (the cell's fixtures), world frame [m]; only xy is used
    goals_world_m: tuple[tuple[float, float, float], ...] = ()
    prior: tuple[float, ...] = ()  # prior belief, one positive weight per goal (normalised); () = uniform
    rationality_per_m: float = 40.0  # β: belief gained per metre of progress toward a goal [1/m] (docstring)
    force_rate_per_s: float = 1.0  # κ: belief gained per second of pushing straight at a goal [1/s]
    switch_rate_per_s: float = 0.05  # h: hazard rate of a change of goal [1/s]
    commit_threshold: float = 0.9  # commit once the most probable goal's belief is at least this, in (0.5, 1)
    commit_hold_s: float = 0.1  # ... for this long [s]
    decommit_threshold: float = 0.5  # de-commit once the committed goal's belief is below this, (0, commit_threshold)
    decommit_hold_s: float = 0.5  # ... for this long [s]
    max_speed_m_s: float = 2.0  # a grip displacement faster than this is a glitch, not evidence [m/s]
    column_clearance_m: float = 0.10  # paths to a goal keep this far outside the safety cylinder [m]

    def __post_init__(self) -> None:
        goals = self.goals_world_m
        if isinstance(goals, list):
            goals = tuple(goals)
        if not isinstance(goals, tuple) or len(goals) > MAX_GOALS:
            raise ConfigError(f"goals_world_m={goals!r} must be a list of at most {MAX_GOALS} points [m]")
        object.__setattr__(self, "goals_world_m",
                           tuple(check.vector(f"goals_world_m[{i}]", g, 3, "m") for i, g in enumerate(goals)))  # fmt: skip
        prior = tuple(self.prior) if isinstance(self.prior, list) else self.prior
        object.__setattr__(self, "prior", prior)
        if prior:
            if not isinstance(prior, tuple) or len(prior) != len(goals):
                raise ConfigError(f"prior={prior!r} must have one weight per goal ({len(goals)}), or be empty (uniform)")
            for i, w in enumerate(prior):
                check.positive(f"prior[{i}]", w)
            if not math.isfinite(math.fsum(prior)):
                raise ConfigError(f"prior={prior!r}: the weights must have a finite sum")
        for name in ("rationality_per_m", "force_rate_per_s", "switch_rate_per_s", "commit_hold_s", "decommit_hold_s",
                     "column_clearance_m"):
            check.non_negative(name, getattr(self, name))
        check.positive("max_speed_m_s", self.max_speed_m_s, "m/s")
        check.in_range("commit_threshold", self.commit_threshold, 0.5, 1.0, lo_open=True, hi_open=True)
        check.in_range("decommit_threshold", self.decommit_threshold, 0.0, self.commit_threshold, lo_open=True,
                       hi_open=True, note="below commit_threshold: the hysteresis band")  # fmt: skip

    def check_goals(self, center_xy_m: _XY, radius_m: float, goal_radius_m: float) -> None:
        """ConfigError unless there is at least one goal, every goal lies outside the column's disc (the safety
        cylinder plus the clearance) and no two goals are within 2 goal_radius_m of each other (the VAF's
        "at the goal" radius: inside it the goals could not be told apart)."""
        goals = self.goals_world_m
        if not goals:
            raise ConfigError("admittance.law='multi_goal' needs goal_inference.goals_world_m: at least one goal")
        r_disc = radius_m + self.column_clearance_m if radius_m > 0.0 else 0.0  # no cylinder: no column to avoid
        for i, g in enumerate(goals):
            r = math.dist(g[:2], center_xy_m)
            if r <= r_disc:
                raise ConfigError(
                    f"goal_inference.goals_world_m[{i}]={g!r} is {r:.3f} m from the column's axis {tuple(center_xy_m)}: "
                    f"it must be more than safety.cylinder_radius_m + column_clearance_m = {r_disc:g} m away"
                )
        for i in range(len(goals)):
            for j in range(i):
                if math.dist(goals[i][:2], goals[j][:2]) <= 2.0 * goal_radius_m:
                    raise ConfigError(f"goal_inference.goals_world_m[{i}] and [{j}] are within 2 vaf.goal_radius_m = "
                                      f"{2.0 * goal_radius_m:g} m of each other: they cannot be told apart")


def geodesic(p_xy: _XY, g_xy: _XY, center_xy: _XY, radius_m: float) -> tuple[float, _XY]:
    """(length [m], unit first direction) of the shortest planar path from p to g that stays out of the open disc
    (center, radius): the straight segment if it misses the disc, else tangent, arc, tangent (the shorter way
    round). A point inside the disc (the grip may go where the disc's clearance is) first leaves it radially: the
    length adds its depth, continuous at the rim, and the direction is the outward radius. Direction (0, 0) if p
    is at g."""
    extra, radial = 0.0, None
    if radius_m > 0.0:
        p_xy, depth_p, radial = _onto_rim(p_xy, g_xy, center_xy, radius_m)
        g_xy, depth_g, _ = _onto_rim(g_xy, p_xy, center_xy, radius_m)
        extra = depth_p + depth_g
    length, direction = _geodesic_outside(p_xy, g_xy, center_xy, radius_m)
    if radial is not None:
        return length + extra, radial
    return length + extra, direction


def _onto_rim(p_xy: _XY, toward_xy: _XY, center_xy: _XY, r: float) -> tuple[_XY, float, _XY | None]:
    """(p, 0, None) for a p outside the open disc; else (p moved radially onto the rim, the depth it moved, the
    outward unit radius); at the very centre the radius toward `toward_xy`."""
    px, py = p_xy[0] - center_xy[0], p_xy[1] - center_xy[1]
    rho = math.hypot(px, py)
    if rho >= r:
        return p_xy, 0.0, None
    if rho < 1e-12:
        tx, ty = toward_xy[0] - center_xy[0], toward_xy[1] - center_xy[1]
        n = math.hypot(tx, ty)
        ux, uy = (tx / n, ty / n) if n > 1e-12 else (1.0, 0.0)
    else:
        ux, uy = px / rho, py / rho
    return (center_xy[0] + r * ux, center_xy[1] + r * uy), r - rho, (ux, uy)


def _geodesic_outside(p_xy: _XY, g_xy: _XY, center_xy: _XY, radius_m: float) -> tuple[float, _XY]:
    """`geodesic` for p and g on or outside the disc."""
    px, py = p_xy[0] - center_xy[0], p_xy[1] - center_xy[1]
    gx, gy = g_xy[0] - center_xy[0], g_xy[1] - center_xy[1]
    dx, dy = gx - px, gy - py
    length = math.hypot(dx, dy)
    if length < 1e-12:  # p is at g (a picometre: no direction, and length² would underflow)
        return length, (0.0, 0.0)
    r = radius_m
    if r <= 0.0 or not _segment_hits_disc(px, py, dx, dy, length, r):
        return length, (dx / length, dy / length)
    rp, rg = max(math.hypot(px, py), r), max(math.hypot(gx, gy), r)
    tp, tg = math.sqrt(max(rp * rp - r * r, 0.0)), math.sqrt(max(rg * rg - r * r, 0.0))  # tangent lengths
    ap, ag = math.atan2(py, px), math.atan2(gy, gx)
    alpha_p, alpha_g = math.acos(min(1.0, r / rp)), math.acos(min(1.0, r / rg))  # tangent points' angles from p, g
    sweep = (ag - ap) % (2.0 * math.pi)  # counter-clockwise angle from p to g about the centre
    best = (math.inf, (0.0, 0.0))
    for s, turn in ((1.0, sweep), (-1.0, 2.0 * math.pi - sweep)):  # counter-clockwise, clockwise
        arc = turn - alpha_p - alpha_g
        if arc < 0.0:  # the tangents cross: the straight segment was clear after all (numerically at the rim)
            return length, (dx / length, dy / length)
        total = tp + tg + r * arc
        if total < best[0]:
            a_t = ap + s * alpha_p  # the tangent point on the disc seen from p
            tx, ty = r * math.cos(a_t) - px, r * math.sin(a_t) - py
            n = math.hypot(tx, ty)
            direction = (tx / n, ty / n) if n > 1e-12 else (-s * math.sin(ap), s * math.cos(ap))  # on the rim: along it
            best = (total, direction)
    return best


def _segment_hits_disc(px: float, py: float, dx: float, dy: float, length: float, r: float) -> bool:
    """Does the segment p + t d, t in [0, 1], pass through the open disc of radius r about the origin?"""
    t = max(0.0, min(1.0, -(px * dx + py * dy) / (length * length)))
    return math.hypot(px + t * dx, py + t * dy) < r * (1.0 - 1e-12)


class BeliefState(NamedTuple):
    """The belief after one observation."""

    belief: tuple[float, ...]  # probability of each goal (sums to 1)
    committed: int  # the committed goal's index, -1 while free
    commit_time_s: float  # when the current commitment was made (since reset), nan while free [s]
    event: str  # "" | "commit" | "decommit" | "rejected" (this period's observation was not used)


class GoalBelief:
    """Recursive belief over K goals from the grip's horizontal motion and push (module docstring)."""

    def __init__(self, cfg: GoalInferenceConfig, period_s: float, center_xy_m: _XY = (0.0, 0.0),
                 column_radius_m: float = 0.0, deadband_N: float = 1.0) -> None:
        self.cfg = cfg
        self.goals_xy: tuple[_XY, ...] = tuple((float(g[0]), float(g[1])) for g in cfg.goals_world_m)
        if not self.goals_xy:
            raise ConfigError("GoalBelief needs at least one goal (goal_inference.goals_world_m)")
        K = len(self.goals_xy)
        self.period_s = check.positive("period_s", period_s, "s")
        self._center = (float(center_xy_m[0]), float(center_xy_m[1]))
        self._radius = column_radius_m + cfg.column_clearance_m if column_radius_m > 0.0 else 0.0
        self._deadband_N = deadband_N
        weights = cfg.prior or (1.0,) * K
        total = math.fsum(weights)
        self._prior = [w / total for w in weights]
        self._mix = min(1.0, cfg.switch_rate_per_s * period_s)  # hT per period
        self._kappa_T = cfg.force_rate_per_s * period_s
        self._step_max_m = cfg.max_speed_m_s * period_s
        self._commit_n = max(1, round(cfg.commit_hold_s / period_s))
        self._decommit_n = max(1, round(cfg.decommit_hold_s / period_s))
        self.reset((0.0, 0.0))

    @property
    def state(self) -> BeliefState:
        return self._state

    @property
    def rejected(self) -> int:
        """Observations not used since reset (non-finite, or a displacement faster than max_speed_m_s)."""
        return self._rejected

    @property
    def decommits(self) -> int:
        """De-commitments since reset."""
        return self._decommits

    def reset(self, p_xy: _XY) -> None:
        """A new task starting at p: the prior, free."""
        self._b = list(self._prior)
        self._p = (float(p_xy[0]), float(p_xy[1]))
        self._V = self._distances(self._p) if all(map(math.isfinite, self._p)) else None
        self._n = 0  # periods since reset
        self._above = 0  # consecutive periods the leading goal was at least commit_threshold
        self._below = 0  # consecutive periods the committed goal was below decommit_threshold
        self._committed, self._commit_time_s = -1, math.nan
        self._rejected = self._decommits = 0
        self._state = BeliefState(tuple(self._b), -1, math.nan, "")

    def _distances(self, p: _XY) -> list[tuple[float, _XY]]:
        return [geodesic(p, g, self._center, self._radius) for g in self.goals_xy]

    def update(self, p_xy: tuple[float, float], f_xy_N: tuple[float, float]) -> BeliefState:
        """One period's observation: the grip at p_xy [m], the operator's horizontal force f_xy [N]."""
        self._n += 1
        px, py = p_xy
        fx, fy = f_xy_N
        if not (math.isfinite(px) and math.isfinite(py) and math.isfinite(fx) and math.isfinite(fy)):
            return self._reject()
        p = (float(px), float(py))
        V_new = self._distances(p)
        f_norm = math.hypot(fx, fy)
        if not (math.isfinite(f_norm) and all(math.isfinite(v) for v, _ in V_new)):  # overflowed: not a measurement
            return self._reject()
        if self._V is None or not math.dist(p, self._p) <= self._step_max_m:
            self._p, self._V = p, V_new  # re-anchor: the next displacement is measured from here
            return self._reject()
        beta, kappa_T = self.cfg.rationality_per_m, self._kappa_T
        push = f_norm >= self._deadband_N and kappa_T > 0.0
        logs = []
        for (v_old, _), (v_new, (ux, uy)) in zip(self._V, V_new):
            x = beta * (v_old - v_new)  # progress toward the goal
            if push and (ux or uy):
                x += kappa_T * ((fx * ux + fy * uy) / f_norm - 1.0)  # the push's direction against the way there
            logs.append(x)
        self._p, self._V = p, V_new
        top = max(logs)
        mix, K = self._mix, len(self._b)
        b = [(1.0 - mix) * bi + mix / K for bi in self._b]  # the goal may have changed since the last period
        b = [bi * math.exp(x - top) for bi, x in zip(b, logs)]
        total = math.fsum(b)
        self._b = [bi / total for bi in b]
        return self._decide()

    def _reject(self) -> BeliefState:
        self._rejected += 1
        self._state = self._state._replace(event="rejected")
        return self._state

    def _decide(self) -> BeliefState:
        """Commit, de-commit or neither (module docstring: hysteresis on threshold and time)."""
        b, cfg, event = self._b, self.cfg, ""
        lead = max(range(len(b)), key=b.__getitem__)
        if self._committed < 0:
            self._above = self._above + 1 if b[lead] >= cfg.commit_threshold else 0
            if self._above >= self._commit_n:
                self._committed, self._commit_time_s, event = lead, self._n * self.period_s, "commit"
                self._above = self._below = 0
        else:
            self._below = self._below + 1 if b[self._committed] < cfg.decommit_threshold else 0
            if self._below >= self._decommit_n:
                self._committed, self._commit_time_s, event = -1, math.nan, "decommit"
                self._decommits += 1
                self._above = self._below = 0
        self._state = BeliefState(tuple(b), self._committed, self._commit_time_s, event)
        return self._state


class MultiGoalLaw:
    """Free until the belief commits to a goal, then the VAF toward it (`admittance.law = "multi_goal"`).

    Free: the VAF's easy-axis damping d_min in every horizontal direction (mass d_min/ω_b in bandwidth mode, else
    m_min), the VAF's vertical parameters: the operator feels the lightest the VAF would ever be, with no
    preferred direction. Committed: `vaf` (a VariableAdmittanceLaw) with its task restarted where the grip is
    at the commitment, toward the committed goal. The goal the controller is reset with is NOT used: the law
    knows only the candidate goals of its configuration (the true goal would be a told-goal VAF).
    """

    def __init__(self, belief: GoalBelief, vaf: Any, m_free_kg: float, d_free_Ns_per_m: float,
                 m_z_kg: float, d_z_Ns_per_m: float, planar: bool) -> None:
        self.belief = belief
        self.vaf = vaf
        self.goals_world = np.array([[*g, 0.0][:3] for g in belief.cfg.goals_world_m], dtype=float)
        self._m_free, self._d_free = m_free_kg, d_free_Ns_per_m
        self._z = (m_z_kg, d_z_Ns_per_m) if planar else None
        self._dd_max = vaf.cfg.d_rate_max_Ns_per_m_s * belief.period_s  # the VAF's rate limit holds when free too
        self._d = d_free_Ns_per_m  # the free damping now (it ramps down to d_free after a de-commitment)
        self._free = self._free_output()
        self._last = self._with_belief(self._free, belief.state)

    def _free_output(self) -> LawOutput:
        """The free parameters at the current free damping: isotropic, m following d (m_free / d_free)."""
        d = self._d
        m = self._m_free * d / self._d_free
        z = self._z if self._z is not None else (m, d)
        return LawOutput(m, d, *z, d_semi_axes_Ns_per_m=(d,) * 3)

    @property
    def last(self) -> LawOutput:
        return self._last

    def reset(self, p_world_grip: np.ndarray, goal_world: np.ndarray) -> None:
        """A new task at the grip's position; `goal_world` is ignored (class docstring)."""
        p = p_world_grip.tolist()
        self.belief.reset((p[0], p[1]))
        self.vaf.reset(p_world_grip, self.goals_world[0])
        self._d = self._d_free
        self._free = self._free_output()
        self._last = self._with_belief(self._free, self.belief.state)

    def set_goal(self, p_world_grip: np.ndarray, goal_world: np.ndarray) -> None:
        """Ignored: the goal is inferred among the configured candidates."""

    def update(self, f_world_N: np.ndarray, v_ref_m_s: Vec3, q_rad: np.ndarray, kin: KinematicState) -> LawOutput:
        p = kin.p_world_grip.tolist()
        f = f_world_N.tolist()
        st = self.belief.update((p[0], p[1]), (f[0], f[1]))
        if st.event == "commit":  # the VAF takes over from the free parameters (its rate limits start there)
            last = self._last
            self.vaf.restart(kin.p_world_grip, self.goals_world[st.committed], last.d_xy_Ns_per_m, last.m_xy_kg)
        elif st.event == "decommit":  # free again, from the damping the VAF had (ramping down at its rate limit)
            self._d = self._last.d_xy_Ns_per_m
        if st.committed >= 0:
            out = self.vaf.update(f_world_N, v_ref_m_s, q_rad, kin)
        else:
            if self._d != self._d_free:
                self._d = max(self._d_free, self._d - self._dd_max) if self._d > self._d_free else self._d_free
                self._free = self._free_output()
            out = self._free
        self._last = self._with_belief(out, st)
        return self._last

    @staticmethod
    def _with_belief(out: LawOutput, st: BeliefState) -> LawOutput:
        return out._replace(goal_belief=st.belief, committed_goal=st.committed, commit_time_s=st.commit_time_s)
