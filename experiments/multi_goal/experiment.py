"""Several possible goals (thesis sec. 5.1): the operator sees its own goal among K; the controller must infer it.

For each number of goals K in `goals`, each volunteer and each repetition, K goals are drawn (uniform over the
unknown-goal experiment's area: an annulus around the column, in front of and beside the robot, a range of
distances from the start, reachable with the handle down, at least `min_separation_m` apart) and one of them is
the operator's, drawn uniformly. The operator reaches it as in the known-goal campaign (it sees it). The same
goal set, goal and trial seed are run with each technique:

- "MG-VAF": the multi-goal law (controller/goal_inference.py) over the K candidates: free (the VAF's d_min in
  every direction) until the belief commits, then the VAF toward the inferred goal;
- "VAF": the VAF told the operator's goal (the upper bound of inference: it commits correctly at t = 0);
- "IAF-L": the constant light filter (what "free" would feel like all the way).

Trial seeds depend only on (seed, K, volunteer, repetition), never on the technique or the worker.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from controller.goal_inference import GoalInferenceConfig
from experiments import geometry
from experiments.errors import ExperimentConfigError, check
from sim.cell import KEEPOUT_CENTER_XY_M, KEEPOUT_RADIUS_M, P_START_WORLD_M
from sim.fault_tally import COLUMNS as FAULT_COLUMNS
from sim.fault_tally import FaultSummary

TECHNIQUES = ("MG-VAF", "VAF", "IAF-L")
MAX_VOLUNTEERS = 1000
MAX_REPS = 100
MAX_K = 8
BELIEF_POINTS = 11  # belief in the operator's goal at t/T = 0, 0.1, ..., 1 (columns belief_true_t0..t10)
_POPULATION_STREAM, _GOAL_STREAM, _TRIAL_STREAM = 2, 7, 8
_MAX_DRAWS = 20_000


@dataclass(frozen=True)
class MultiGoalExperimentConfig:
    """Counts, seed, geometry and the inference settings of `vaf multi-goal`."""

    goals: tuple[int, ...] = (2, 3, 5)  # numbers of candidate goals K, one block of trials each
    volunteers: int = 10
    reps: int = 3  # goal sets per volunteer and K
    seed: int = 1
    techniques: tuple[str, ...] = TECHNIQUES
    p_start_world_m: tuple[float, float, float] = P_START_WORLD_M  # the known-goal start [m]
    keepout_center_xy_m: tuple[float, float] = KEEPOUT_CENTER_XY_M
    keepout_radius_m: float = KEEPOUT_RADIUS_M
    goal_radius_range_m: tuple[float, float] = (0.35, 0.65)  # from the column axis [m]
    goal_angle_deg: tuple[float, float] = (-120.0, 120.0)  # from +x [deg]
    goal_distance_range_m: tuple[float, float] = (0.20, 0.70)  # from the start [m]
    min_separation_m: float = 0.15  # between any two goals of a set [m]
    time_limit_s: float = 40.0
    within_person_variation: bool = True
    # the belief's settings (goals_world_m must stay empty: each trial's goal set fills it)
    inference: GoalInferenceConfig = field(default_factory=GoalInferenceConfig)

    def __post_init__(self) -> None:
        if not isinstance(self.within_person_variation, bool):
            raise ExperimentConfigError(f"within_person_variation={self.within_person_variation!r} must be true or false")
        ks = self.goals
        if not isinstance(ks, tuple) or not ks or len(set(ks)) != len(ks):
            raise ExperimentConfigError(f"goals={ks!r} must be a non-empty list of distinct goal counts in 2 to {MAX_K}")
        for i, k in enumerate(ks):
            check.integer_in(f"goals[{i}]", k, 2, MAX_K)
        check.integer_in("volunteers", self.volunteers, 1, MAX_VOLUNTEERS)
        check.integer_in("reps", self.reps, 1, MAX_REPS)
        check.integer_in("seed", self.seed, 0, 2**63, hi_open=True)
        t = self.techniques
        if not t or len(set(t)) != len(t) or not set(t) <= set(TECHNIQUES):
            raise ExperimentConfigError(f"techniques={t!r} must be a non-empty subset of {', '.join(TECHNIQUES)}")
        for name, n in (("p_start_world_m", 3), ("keepout_center_xy_m", 2)):
            check.vector(name, getattr(self, name), n, "m")
        geometry.check_goal_area(self)
        check.positive("min_separation_m", self.min_separation_m, "m")
        check.in_range("time_limit_s", self.time_limit_s, 1, 600, "s")
        if self.inference.goals_world_m:
            raise ExperimentConfigError("inference.goals_world_m must be empty: every trial draws its own goal set")
        from controller.config import ControllerConfig

        vaf_cfg = ControllerConfig()
        disc_m = vaf_cfg.safety.cylinder_radius_m + self.inference.column_clearance_m
        if not self.goal_radius_range_m[0] > disc_m:
            raise ExperimentConfigError(
                f"goal_radius_range_m starts at {self.goal_radius_range_m[0]!r} m: it must lie outside the column the "
                f"inference avoids, safety.cylinder_radius_m + inference.column_clearance_m = {disc_m:g} m")
        if not self.min_separation_m > 2.0 * vaf_cfg.vaf.goal_radius_m:
            raise ExperimentConfigError(f"min_separation_m={self.min_separation_m!r} must be more than 2 vaf.goal_radius_m "
                                        f"= {2.0 * vaf_cfg.vaf.goal_radius_m:g} m: closer goals cannot be told apart")

        start = self.p_start_world_m
        geometry.check_safety_limits("p_start_world_m", list(start), start, ControllerConfig().safety, "the VAF preset")
        geometry.check_grip_point("p_start_world_m", list(start), start)


class MultiGoalTrial(NamedTuple):
    goals: int  # K
    volunteer: int
    rep: int
    technique: str
    goal_set_xy_m: tuple[tuple[float, float], ...]  # the K candidates
    true_goal: int  # index of the operator's goal in goal_set_xy_m
    seed: int

    @property
    def key(self) -> tuple[int, int, int, str]:
        return (self.goals, self.volunteer, self.rep, self.technique)


class MultiGoalJob(NamedTuple):
    trial: MultiGoalTrial
    config: MultiGoalExperimentConfig
    logs_dir: str = ""

    @property
    def key(self) -> tuple[int, int, int, str]:
        return self.trial.key


class MultiGoalRow(NamedTuple):
    """One line of multi_goal.csv."""

    technique: str
    goals: int  # K
    volunteer: int
    rep: int
    true_goal: int
    goal_x: float  # the operator's goal [m]
    goal_y: float
    # the multi-goal law's inference (MG-VAF; -1 / false / nan / 0 for the other techniques)
    first_commit_goal: int  # the goal of the first commitment, -1 if it never committed
    first_commit_correct: bool
    commit_time_s: float  # first commitment, since the operator's force onset [s] (nan: never)
    commit_fraction: float  # commit_time_s over the completion time (nan: never)
    decommits: int
    final_goal: int  # the goal committed to at the end, -1 if free
    rejected: int  # observations the belief did not use
    # outcome and effort (experiments/known_goal/metrics.py definitions)
    completion_time_s: float
    position_error_m: float
    reached: bool
    path_length_m: float
    energy_abs_J: float
    impulse_Ns: float
    force_sq_integral_N2s: float
    end: str
    fault: str
    seed: int
    belief_true_t0: float  # belief in the operator's goal at normalised time 0 ... 1 (nan for other techniques)
    belief_true_t1: float
    belief_true_t2: float
    belief_true_t3: float
    belief_true_t4: float
    belief_true_t5: float
    belief_true_t6: float
    belief_true_t7: float
    belief_true_t8: float
    belief_true_t9: float
    belief_true_t10: float
    controller_fault: str = ""
    controller_fault_t_s: float = math.nan
    fault_periods: int = 0
    held_s: float = 0.0
    axis_qp_failures: int = 0
    joint_qp_failures: int = 0
    speed_guard_periods: int = 0

    @property
    def key(self) -> tuple[int, int, int, str]:
        return (self.goals, self.volunteer, self.rep, self.technique)

    @property
    def faults(self) -> FaultSummary:
        return FaultSummary(*(getattr(self, name) for name in FAULT_COLUMNS))

    @property
    def belief_profile(self) -> np.ndarray:
        return np.array([getattr(self, f"belief_true_t{i}") for i in range(BELIEF_POINTS)])


def population_seed(cfg: MultiGoalExperimentConfig) -> int:
    return int(np.random.SeedSequence([cfg.seed, _POPULATION_STREAM]).generate_state(1, dtype=np.uint32)[0])


def trial_seed(seed: int, k: int, volunteer: int, rep: int) -> int:
    ss = np.random.SeedSequence([seed, _TRIAL_STREAM, k, volunteer, rep])
    return int(ss.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))


def draw_goal_set(cfg: MultiGoalExperimentConfig, k: int, volunteer: int, rep: int) -> tuple[tuple[tuple[float, float], ...], int]:
    """(K goals, the operator's index): uniform over the area, pairwise min_separation_m apart, by rejection."""
    rng = np.random.default_rng(np.random.SeedSequence([cfg.seed, _GOAL_STREAM, k, volunteer, rep]))
    z = cfg.p_start_world_m[2]
    goals: list[tuple[float, float]] = []
    for _ in range(_MAX_DRAWS):
        g = geometry.draw_area_point(rng, cfg)
        if (g is not None and all(math.dist(g, h) >= cfg.min_separation_m for h in goals)
                and _reachable((round(g[0], 9), round(g[1], 9), z))):
            goals.append(g)
            if len(goals) == k:
                return tuple(goals), int(rng.integers(k))
    raise ExperimentConfigError(f"found only {len(goals)} of {k} goals {cfg.min_separation_m:g} m apart in {_MAX_DRAWS} "
                                "draws: widen goal_radius_range_m, goal_angle_deg or goal_distance_range_m, or lower "
                                "min_separation_m")


@functools.lru_cache(maxsize=4096)
def _reachable(p: tuple[float, float, float]) -> bool:
    return geometry.reachable(p)


def trial_list(cfg: MultiGoalExperimentConfig) -> tuple[MultiGoalTrial, ...]:
    """K by K, volunteer by volunteer, repetition by repetition, every technique of a goal set in a row."""
    out = []
    for k in cfg.goals:
        for v in range(cfg.volunteers):
            for r in range(cfg.reps):
                goal_set, true = draw_goal_set(cfg, k, v, r)
                seed = trial_seed(cfg.seed, k, v, r)
                out.extend(MultiGoalTrial(k, v, r, t, goal_set, true, seed) for t in cfg.techniques)
    return tuple(out)


@functools.lru_cache(maxsize=4)
def volunteers(n: int, seed: int) -> tuple[Any, ...]:
    from human_model.population import Population

    return tuple(Population(n, seed).volunteers)


def volunteer_for(cfg: MultiGoalExperimentConfig, volunteer: int, seed: int) -> Any:
    params = volunteers(cfg.volunteers, population_seed(cfg))[volunteer]
    if not cfg.within_person_variation:
        return params
    from human_model.variation import TrialVariation, trial_seed_stream

    return TrialVariation().draw(params, trial_seed_stream(seed))


def controller_config(cfg: MultiGoalExperimentConfig, trial: MultiGoalTrial) -> Any:
    from controller.config import ControllerConfig

    if trial.technique == "MG-VAF":
        z = cfg.p_start_world_m[2]
        goals = tuple((x, y, z) for x, y in trial.goal_set_xy_m)
        settings = {f.name: getattr(cfg.inference, f.name) for f in dataclasses.fields(cfg.inference) if f.name != "goals_world_m"}
        return ControllerConfig.multi_goal(goals, **settings)  # checked once, with the experiment's own settings
    return ControllerConfig.preset(trial.technique)


def make_task(cfg: MultiGoalExperimentConfig, goal_xy_m: tuple[float, float]) -> Any:
    from human_model.task import Task

    return Task(
        p_start_world=cfg.p_start_world_m,
        p_goal_world=(goal_xy_m[0], goal_xy_m[1], cfg.p_start_world_m[2]),
        keepout_center_xy=cfg.keepout_center_xy_m,
        keepout_radius_m=cfg.keepout_radius_m,
        time_limit_s=cfg.time_limit_s,
        mode="reach",
    )


class BeliefLog:
    """Loop hook keeping, per period, the law's belief vector and committed goal."""

    def __init__(self) -> None:
        self.belief: list[tuple[float, ...]] = []
        self.committed: list[int] = []

    def before_period(self, k: int, t_s: float) -> None:
        pass

    def after_period(self, rec: Any) -> None:
        law = rec.step.diag.law
        self.belief.append(law.goal_belief)
        self.committed.append(law.committed_goal)


@functools.lru_cache(maxsize=1)
def _kinematics() -> Any:
    from controller.kinematics import Kinematics

    return Kinematics()


def log_name(trial: MultiGoalTrial) -> str:
    return f"k{trial.goals}_v{trial.volunteer:03d}_r{trial.rep}_{trial.technique}.parquet"


def inference_summary(committed: Sequence[int], t_s: np.ndarray, k0: int, true_goal: int) -> tuple[int, float, int, int]:
    """(first committed goal or -1, its time since t[k0] or nan, de-commitments, final goal or -1) from the
    per-period committed goal (-1 free)."""
    c = np.asarray(committed, dtype=int)
    if c.size == 0:
        return -1, math.nan, 0, -1
    on = np.flatnonzero(c >= 0)
    first, t_first = (int(c[on[0]]), float(t_s[on[0]] - t_s[k0])) if on.size else (-1, math.nan)
    decommits = int(np.sum((c[:-1] >= 0) & (c[1:] < 0)))
    return first, t_first, decommits, int(c[-1])


def simulate_trial(job: MultiGoalJob) -> MultiGoalRow:
    from experiments.known_goal.metrics import MetricsConfig, compute_metrics, normalised_time_profile, onset_index
    from sim.trial import TrialSpec, run_trial

    cfg, trial = job.config, job.trial
    goal = trial.goal_set_xy_m[trial.true_goal]
    spec = TrialSpec(controller_config(cfg, trial), volunteer_for(cfg, trial.volunteer, trial.seed), make_task(cfg, goal),
                     trial.seed)  # fmt: skip
    beliefs = BeliefLog()
    hooks: tuple[Any, ...] = (beliefs,)
    if job.logs_dir:
        from experiments.logs import LogRecorder

        hooks = (beliefs, LogRecorder())
    from controller.controller import AdmittanceController

    controller = AdmittanceController(spec.controller, _kinematics())
    res = run_trial(spec, hooks, controller=controller)
    log, out = res.log, res.outcome
    mcfg = MetricsConfig()
    m = compute_metrics(log.t_s, log.p_grip, log.f_hand, out.t_end_s, out.end, goal, mcfg)
    k0 = onset_index(log.f_hand, mcfg.onset_force_N)
    profile = [math.nan] * BELIEF_POINTS
    first, t_first, decommits, final = -1, math.nan, 0, -1
    rejected = 0
    if trial.technique == "MG-VAF":
        first, t_first, decommits, final = inference_summary(beliefs.committed, log.t_s, k0, trial.true_goal)
        b_true = np.array([b[trial.true_goal] for b in beliefs.belief])
        grid = normalised_time_profile(log.t_s, b_true, log.f_hand, mcfg)
        profile = [float(grid[round(i * (len(grid) - 1) / (BELIEF_POINTS - 1))]) for i in range(BELIEF_POINTS)]
        rejected = controller.law.belief.rejected
    if job.logs_dir:
        from pathlib import Path

        from experiments import logs

        meta = {"experiment": "multi_goal", "goals": trial.goals, "volunteer": trial.volunteer, "rep": trial.rep,
                "technique": trial.technique, "seed": trial.seed, "end": out.end, "fault": out.fault,
                "t_end_s": out.t_end_s, "goal_xy_m": list(goal), "goal_set_xy_m": [list(g) for g in trial.goal_set_xy_m],
                "true_goal": trial.true_goal, "volunteer_params": spec.volunteer.to_dict()}
        logs.write(Path(job.logs_dir) / log_name(trial), hooks[1], meta)
    fraction = t_first / m.completion_time_s if m.completion_time_s > 0 else math.nan
    return MultiGoalRow(
        trial.technique, trial.goals, trial.volunteer, trial.rep, trial.true_goal, goal[0], goal[1],
        first, first == trial.true_goal, t_first, fraction, decommits, final, rejected,
        m.completion_time_s, m.position_error_m, m.reached, m.path_length_m, m.energy_abs_J, m.impulse_Ns,
        m.force_sq_integral_N2s, out.end, out.fault, trial.seed, *profile, *res.faults,
    )  # fmt: skip
