"""`vaf bench sim`: simulation speed as a multiple of real time, campaign throughput, and where a period's time goes.

Six measurements, the first three printed with their medians:
1. closed loop on one core: whole known-goal trials in this process (operator, FT sensor, controller, plant),
   simulated seconds / wall seconds, after a warm-up that builds the cached simulation objects;
2. MuJoCo only: the same scene stepped with mj_step (same substeps, servo holding the start pose);
   1 and 2 are also given per CPU second of this process, which other load on the machine does not change;
3. campaign: `vaf campaign` as a user runs it, in a fresh process with the given worker count, timed from start to
   exit (imports, the workers' start, the trials, the tables, summary and figures); by default the full campaign,
   otherwise (fewer volunteers or repetitions) scaled to it, an over-estimate (what is paid once is counted again
   for every share of the trials);
4. stages: one VAF and one IAF-L trial with each stage of the period timed (experiments/bench/stages.py), in µs
   per 4 ms period, beside the per-stage targets;
5. warm-up, not in the rates above: the imports of a fresh worker process (a subprocess importing what a campaign
   trial needs), the first call of the compiled (numba) kernels in such a process, loaded from numba's on-disk cache
   and, with an empty cache, compiled, and building the kinematics, the plant and each technique's controller (its
   CasADi Functions). A worker builds the kinematics and the plant once (cached in sim.trial), a controller per
   trial; numba's cache (`cache=True`) keeps the compiled kernels across processes.
6. the stability sweep's stiff-arm trials: its first 16 points (one lockstep batch) one after another
   (run_trial), then the same points in one lockstep (sim/lockstep.py, as `vaf stability` runs them), and from the
   lockstep's rate the full sweep's wall time on the workers (their scaling taken as perfect).
Targets (issue #14): closed loop >= 100x real time (<= 40 µs per period; also for the sweep's trials in lockstep),
MuJoCo-only / closed loop <= 2, operator <= 5 µs per period, the controller's step <= 20 µs (its median and p99 are
`vaf bench controller`'s; here its mean in the loop), the full campaign <= 40 s and the full sweep <= 90 s on 2
cores. Each is printed MET or MISSED.
The last line is JSON with closed_loop_rtf, mujoco_only_rtf and campaign_trials_per_s; --out FILE also writes
every measurement (each repetition, median, min, max) and the targets (met or not) to FILE as JSON.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import mujoco
import numpy as np

from experiments.bench.json_out import Target, add_out_argument, check_out_file, targets_json, write_json_report
from experiments.bench.stages import ALL, StageTable, depth, measure_stages
from experiments.cli.arguments import int_in
from experiments.sweeps.executors import MAX_WORKERS, default_workers
from experiments.known_goal.campaign import TrialJob, trial_spec
from experiments.known_goal.config import CampaignConfig
from experiments.known_goal.tables import TRIALS_FILE, read_trials
from experiments.known_goal.trials import trial_list
from experiments.stability.sweep import LOCKSTEP_TRIALS

TARGET_CLOSED_LOOP_RTF = 100.0  # <= 40 µs per 4 ms period, all included
TARGET_FULL_CAMPAIGN_S = 40.0  # 200 trials on 2 cores
TARGET_MUJOCO_RATIO = 2.0  # MuJoCo-only RTF / closed-loop RTF
TARGET_OPERATOR_US = 5.0  # per period
TARGET_CONTROLLER_US = 20.0  # per period
TARGET_ENV_STEPS_PER_S = 3000.0  # Gymnasium env, action_every=5, one core
TARGET_FULL_SWEEP_S = 90.0  # `vaf stability --method sim`, 1452 points of 20 s, 2 cores
SWEEP_BENCH_POINTS = LOCKSTEP_TRIALS  # one lockstep batch of the sweep
SWEEP_BENCH_S = 10.0  # each point's duration here (the full sweep's is 20 s)
ENV_STEPS = 2000  # timed env steps (episodes restart as they end)
STAGE_TECHNIQUES = ("VAF", "IAF-L")  # the stage table's techniques, on the default engine (compiled), with targets
# the stage table's columns: (label, technique, ControllerConfig.engine); the reference code shows its stages
STAGE_COLUMNS = (("VAF", "VAF", "compiled"), ("IAF-L", "IAF-L", "compiled"), ("VAF ref.", "VAF", "reference"))
MUJOCO_SIM_S = 10.0  # simulated time per MuJoCo-only repetition
# What a campaign worker imports before its first trial, then the first call of the compiled kernels (timed in a
# fresh interpreter; it prints both times).
_WARM_UP_CODE = """import time
t0 = time.perf_counter()
import sim.trial, controller.controller, human_model.operator, experiments.known_goal.campaign
t1 = time.perf_counter()
from controller.config import ControllerConfig
from controller.controller import AdmittanceController
from controller.kinematics import Kinematics
kin = Kinematics()
t2 = time.perf_counter()
# the VAF's controller: the first calls of its compiled QPs and of its compiled period happen in the constructors
ctl = AdmittanceController(ControllerConfig(), kin)
print(t1 - t0, time.perf_counter() - t2)
"""


class Rtf(NamedTuple):
    """Simulated seconds per wall second, and per CPU second of this process (robust to other load)."""

    wall: float
    cpu: float


class WarmUp(NamedTuple):
    """One-off costs before the first period [s]: not part of any rate above."""

    worker_imports_s: float  # a fresh interpreter importing what a trial needs (the interpreter's own start excluded)
    kernels_cached_s: float  # the first call of the compiled kernels in a fresh process, numba's cache filled
    kernels_compile_s: float  # the same with an empty cache: the JIT compilation
    kinematics_build_s: float
    plant_build_s: float  # MjModel from the scene's XML, MjData
    controller_build_s: dict[str, float]  # per STAGE_TECHNIQUES technique (its CasADi Functions)


class SweepSpeed(NamedTuple):
    """The stability sweep's stiff-arm trials: SWEEP_BENCH_POINTS points one after another (run_trial), then the same
    points in one lockstep (sim/lockstep.py, as the sweep runs them); and the full sweep's simulated time."""

    per_trial: Rtf
    lockstep: Rtf
    full_sweep_sim_s: float  # every point of the full sweep, its tare included [s]

    def full_sweep_s_estimated(self, workers: int) -> float:
        """The full sweep's wall time on `workers` cores at the lockstep's rate, the cores scaling perfectly (they
        do not quite: two workers on this machine's two cores each ran 5-20 % slower than one alone)."""
        return self.full_sweep_sim_s / (self.lockstep.wall * workers)


class Spread(NamedTuple):
    """Median, min and max of some repetitions (the unit is the owner's)."""

    median: float
    min: float
    max: float

    @classmethod
    def of(cls, values: Sequence[float]) -> Spread:
        return cls(statistics.median(values), min(values), max(values))


@dataclass(frozen=True)
class SimBench:
    """What `vaf bench sim` measured: the table, the JSON line and the --out file all come from it."""

    trials: int  # closed-loop trials timed
    campaign_volunteers: int
    campaign_reps: int
    workers: int  # of the throughput campaign
    closed_loop: tuple[Rtf, ...]  # one per trial
    mujoco_only: tuple[Rtf, ...]  # one per repetition of MUJOCO_SIM_S simulated seconds
    campaign_trials: int
    campaign_wall_s: float  # the `vaf campaign` command, start to exit
    full_campaign_trials: int  # trials of the default (thesis) campaign
    stages: tuple[StageTable, ...] = ()  # one per STAGE_COLUMNS
    env_steps_per_s: float = float("nan")  # vaf/ManualGuidance-v0, action_every=5, a constant IAF-L action
    warm_up: WarmUp | None = None
    sweep: SweepSpeed | None = None

    @property
    def campaign_trials_per_s(self) -> float:
        return self.campaign_trials / self.campaign_wall_s

    @property
    def full_campaign_measured(self) -> bool:
        return self.campaign_trials == self.full_campaign_trials

    @property
    def full_campaign_s(self) -> float:
        """The full campaign's wall time: measured, or scaled from the smaller one's."""
        return self.campaign_wall_s * self.full_campaign_trials / self.campaign_trials

    def spread(self, which: str, clock: str) -> Spread:
        """Spread of closed_loop or mujoco_only RTFs on the wall or the cpu clock."""
        return Spread.of([getattr(r, clock) for r in getattr(self, which)])

    @property
    def mujoco_ratio(self) -> float:
        """MuJoCo-only RTF over the closed loop's (medians): how many times MuJoCo alone is faster."""
        return self.spread("mujoco_only", "wall").median / self.spread("closed_loop", "wall").median

    @property
    def targets(self) -> dict[str, Target]:
        out = {
            "closed_loop_wall_rtf_median": Target(self.spread("closed_loop", "wall").median, ">=", TARGET_CLOSED_LOOP_RTF),
            "mujoco_only_over_closed_loop": Target(self.mujoco_ratio, "<=", TARGET_MUJOCO_RATIO),
            "full_campaign_s": Target(self.full_campaign_s, "<=", TARGET_FULL_CAMPAIGN_S),
            "gym_env_steps_per_s": Target(self.env_steps_per_s, ">=", TARGET_ENV_STEPS_PER_S),
        }
        if self.sweep is not None:
            out["sweep_trial_lockstep_rtf"] = Target(self.sweep.lockstep.wall, ">=", TARGET_CLOSED_LOOP_RTF)
            out["full_sweep_s_estimated"] = Target(self.sweep.full_sweep_s_estimated(self.workers), "<=",
                                                   TARGET_FULL_SWEEP_S)
        for table, (_, technique, engine) in zip(self.stages, STAGE_COLUMNS):
            if engine != "compiled":
                continue
            key = technique.lower().replace("-", "_")
            out[f"{key}_period_us"] = Target(table.cost(ALL), "<=", 4000.0 / TARGET_CLOSED_LOOP_RTF)
            out[f"{key}_operator_us"] = Target(table.cost("operator"), "<=", TARGET_OPERATOR_US)
            out[f"{key}_controller_us"] = Target(table.cost("controller"), "<=", TARGET_CONTROLLER_US)
        return out

    def stage_lines(self) -> list[str]:
        """The per-stage table: µs per period for each technique, the share of the period, then the targets."""
        if not self.stages:
            return []
        head = f"{'stage [µs per 4 ms period]':<40}" + "".join(f"{t:>10}{'share':>8}" for t, _, _ in STAGE_COLUMNS)
        lines = [head, "-" * len(head)]
        for i, row in enumerate(self.stages[0].stages):
            name = "  " * depth(self.stages[0], row.stage) + row.stage
            cells = "".join(f"{t.stages[i].us_per_period:10.1f}{t.stages[i].us_per_period / t.cost(ALL):8.0%}"
                            for t in self.stages)
            lines.append(f"{name:<40}{cells}")
        over = ", ".join(f"{t:s} {s.timer_overhead_us_per_period:.1f} µs" for (t, _, _), s in zip(STAGE_COLUMNS, self.stages))
        lines.append(f"(the timers themselves add {self.stages[0].timer_overhead_us_per_call:.2f} µs per timed call: "
                     f"{over} per period, included above)")
        return lines

    def warm_up_lines(self) -> list[str]:
        w = self.warm_up
        if w is None:
            return []
        builds = ", ".join(f"{t} {s * 1e3:.1f} ms" for t, s in w.controller_build_s.items())
        return [f"warm-up (once per process or trial, not in the rates above): worker imports {w.worker_imports_s:.2f} s; "
                f"compiled kernels' first call {w.kernels_cached_s:.2f} s from numba's cache ({w.kernels_compile_s:.2f} s "
                f"compiling, with an empty cache); kinematics {w.kinematics_build_s * 1e3:.1f} ms, plant "
                f"{w.plant_build_s * 1e3:.1f} ms (both once per process); controller per trial: {builds}"]

    def target_lines(self) -> list[str]:
        return [f"{name:<40} {t.value:10.2f} {t.comparison} {t.limit:g}  {'MET' if t.met else 'MISSED'}"
                for name, t in self.targets.items()]

    def rows(self) -> list[tuple[str, Spread, str]]:
        """The printed table: (measurement, spread, target)."""
        tps, full_s = self.campaign_trials_per_s, self.full_campaign_s
        how = "measured" if self.full_campaign_measured else f"scaled from {self.campaign_trials} trials"
        return [
            ("closed loop, 1 core [x real time]", self.spread("closed_loop", "wall"), f">= {TARGET_CLOSED_LOOP_RTF:g}"),
            ("closed loop, per CPU second [x real time]", self.spread("closed_loop", "cpu"), ""),
            ("MuJoCo only, 1 core [x real time]", self.spread("mujoco_only", "wall"), ""),
            ("MuJoCo only, per CPU second [x real time]", self.spread("mujoco_only", "cpu"), ""),
            (f"vaf campaign, {self.workers} worker(s), {self.campaign_trials} trials [trials/s]", Spread(tps, tps, tps), ""),
            (f"-> full {self.full_campaign_trials}-trial campaign, start to exit [s, {how}]", Spread(full_s, full_s, full_s),
             f"<= {TARGET_FULL_CAMPAIGN_S:g}"),
            ("Gymnasium env, action_every 5, 1 core [steps/s]",
             Spread(self.env_steps_per_s, self.env_steps_per_s, self.env_steps_per_s), f">= {TARGET_ENV_STEPS_PER_S:g}"),
        ] + self.sweep_rows()

    def sweep_rows(self) -> list[tuple[str, Spread, str]]:
        w = self.sweep
        if w is None:
            return []
        full_s = w.full_sweep_s_estimated(self.workers)
        one = lambda x: Spread(x, x, x)  # noqa: E731 - one value
        return [
            (f"sweep trials, {SWEEP_BENCH_POINTS} one by one, 1 core [x real time]", one(w.per_trial.wall), ""),
            (f"sweep trials, {SWEEP_BENCH_POINTS} in lockstep, 1 core [x real time]", one(w.lockstep.wall),
             f">= {TARGET_CLOSED_LOOP_RTF:g}"),
            (f"-> full sweep, {self.workers} worker(s) [s, estimated]", one(full_s), f"<= {TARGET_FULL_SWEEP_S:g}"),
        ]

    def summary(self) -> dict[str, float]:
        """The JSON line printed last (rounded)."""
        return {
            "closed_loop_rtf": round(self.spread("closed_loop", "wall").median, 2),
            "mujoco_only_rtf": round(self.spread("mujoco_only", "wall").median, 2),
            "campaign_trials_per_s": round(self.campaign_trials_per_s, 3),
        }

    def to_json(self) -> dict:
        def rtfs(which: str) -> dict:
            out: dict[str, object] = {}
            for clock in ("wall", "cpu"):
                s = self.spread(which, clock)
                out |= {f"{clock}_median_rtf": s.median, f"{clock}_min_rtf": s.min, f"{clock}_max_rtf": s.max,
                        f"{clock}_rtf": [getattr(r, clock) for r in getattr(self, which)]}
            return out

        return {
            "closed_loop": {"trials": len(self.closed_loop), **rtfs("closed_loop")},
            "mujoco_only": {"repeats": len(self.mujoco_only), "sim_s_per_repeat": MUJOCO_SIM_S, **rtfs("mujoco_only")},
            "campaign": {"workers": self.workers, "volunteers": self.campaign_volunteers, "reps": self.campaign_reps,
                         "trials": self.campaign_trials, "wall_s": self.campaign_wall_s,
                         "trials_per_s": self.campaign_trials_per_s},
            "full_campaign": {"trials": self.full_campaign_trials, "s": self.full_campaign_s,
                              "measured": self.full_campaign_measured},
            "mujoco_only_over_closed_loop": self.mujoco_ratio,
            "stages_us_per_period": {t: {s.stage: s.us_per_period for s in table.stages}
                                     for (t, _, _), table in zip(STAGE_COLUMNS, self.stages)},
            "stage_timer_overhead_us_per_call": self.stages[0].timer_overhead_us_per_call if self.stages else None,
            "gym_env": {"action_every": 5, "steps": ENV_STEPS, "steps_per_s": self.env_steps_per_s},
            "warm_up": None if self.warm_up is None else self.warm_up._asdict(),
            "sweep": None if self.sweep is None else {
                "points": SWEEP_BENCH_POINTS, "point_s": SWEEP_BENCH_S, "per_trial": self.sweep.per_trial._asdict(),
                "lockstep": self.sweep.lockstep._asdict(), "full_sweep_sim_s": self.sweep.full_sweep_sim_s,
                "full_sweep_s_estimated": self.sweep.full_sweep_s_estimated(self.workers)},
            "targets": targets_json(self.targets),
        }


def _rtf(sim_s: float, wall0: float, cpu0: float) -> Rtf:
    return Rtf(sim_s / (time.perf_counter() - wall0), sim_s / (time.process_time() - cpu0))


def closed_loop_rtf(cfg: CampaignConfig, n_trials: int) -> list[Rtf]:
    """Real-time factor of n_trials trials (first repetitions: every technique of volunteer 0, then volunteer 1...)."""
    from sim.trial import run_trial

    trials = [t for t in trial_list(cfg.experiment) if t.rep == 0][:n_trials]
    warm_up = cfg.with_experiment(time_limit_s=0.5)  # builds and caches each technique's controller
    for t in {t.technique: t for t in trials}.values():
        run_trial(trial_spec(TrialJob(t, warm_up)))
    rtf = []
    for t in trials:
        spec = trial_spec(TrialJob(t, cfg))
        wall0, cpu0 = time.perf_counter(), time.process_time()
        res = run_trial(spec)
        rtf.append(_rtf(res.outcome.t_end_s + cfg.sim.tare_s, wall0, cpu0))
    return rtf


def mujoco_only_rtf(cfg: CampaignConfig, repeats: int = 3) -> list[Rtf]:
    """Real-time factor of bare mj_step on the scene, `substeps` steps per control period, servo holding."""
    from sim.plant import Plant
    from sim.trial import start_configuration

    plant = Plant(cfg.sim.plant)
    q0 = start_configuration(np.asarray(cfg.experiment.p_start_world_m, float))
    periods = int(round(MUJOCO_SIM_S / cfg.sim.plant.period_s))
    n = cfg.sim.plant.substeps
    out = []
    for _ in range(repeats):
        plant.reset(q0)
        wall0, cpu0 = time.perf_counter(), time.process_time()
        for _ in range(periods):
            mujoco.mj_step(plant.model, plant.data, nstep=n)
        out.append(_rtf(MUJOCO_SIM_S, wall0, cpu0))
    return out


def sweep_speed() -> SweepSpeed:
    """SweepSpeed: the full sweep's first SWEEP_BENCH_POINTS points (delay 3 periods), SWEEP_BENCH_S each, one by one
    and in lockstep, after a short warm-up of both."""
    from experiments.stability import sweep
    from sim.lockstep import run_lockstep
    from sim.trial import run_trial

    full = sweep.StabilityConfig()
    cfg = dataclasses.replace(full, duration_s=SWEEP_BENCH_S)
    points = sweep.jobs(cfg)[:SWEEP_BENCH_POINTS]

    def specs(c: sweep.StabilityConfig) -> list[Any]:
        return [sweep.stiff_arm_spec(c, sweep.constant_controller(j.m_kg, j.d_Ns_per_m), c.p_start_world_m,
                                     j.delay_periods, j.arm_stiffness_N_per_m) for j in points]

    warm = specs(dataclasses.replace(full, duration_s=7.0))[:2]
    run_trial(warm[0])
    run_lockstep(warm)
    todo = specs(cfg)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    one = [run_trial(s) for s in todo]
    sim_s = sum(r.outcome.t_end_s for r in one) + len(one) * todo[0].sim.tare_s
    per_trial = _rtf(sim_s, wall0, cpu0)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    run_lockstep(todo)
    lockstep = _rtf(sim_s, wall0, cpu0)
    # counted as closed_loop_rtf counts: the trial and its tare (the hands-off check's time is in the wall time only)
    return SweepSpeed(per_trial, lockstep, len(sweep.jobs(full)) * (full.duration_s + todo[0].sim.tare_s))


def campaign_command_s(volunteers: int, reps: int, workers: int) -> tuple[int, float]:
    """(trials, wall seconds) of `vaf campaign` with these counts in a fresh process, into a temporary folder."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "bench"
        argv = [sys.executable, "-m", "experiments.cli", "campaign", "--out", str(out), "--volunteers", str(volunteers),
                "--reps", str(reps), "--workers", str(workers), "--quiet"]
        t0 = time.perf_counter()
        done = subprocess.run(argv, capture_output=True, text=True)
        wall_s = time.perf_counter() - t0
        if done.returncode != 0:
            raise RuntimeError(f"{' '.join(argv[1:])} failed ({done.returncode}): {done.stderr.strip()}")
        trials = len(read_trials(out / TRIALS_FILE).rows)
    return trials, wall_s


def measure(trials: int = 4, campaign_volunteers: int | None = None, campaign_reps: int | None = None,
            workers: int | None = None) -> SimBench:
    """The measurements (module docstring) on the default campaign configuration; the campaign's counts are the
    default's unless given."""
    cfg = CampaignConfig()
    workers = default_workers() if workers is None else workers
    volunteers = cfg.experiment.volunteers if campaign_volunteers is None else campaign_volunteers
    reps = cfg.experiment.reps if campaign_reps is None else campaign_reps
    loop = closed_loop_rtf(cfg, trials)
    bare = mujoco_only_rtf(cfg)
    n, wall_s = campaign_command_s(volunteers, reps, workers)
    return SimBench(trials, volunteers, reps, workers, tuple(loop), tuple(bare), n, wall_s, cfg.experiment.n_trials,
                    stage_tables(cfg), env_steps_per_s(), warm_up(), sweep_speed())


def warm_up() -> WarmUp:
    """The one-off costs (module docstring, 5), each the best of 3 (the imports: one fresh interpreter each)."""
    from controller.config import ControllerConfig
    from controller.controller import AdmittanceController
    from controller.kinematics import Kinematics
    from sim.plant import Plant, PlantConfig

    def best(f: Callable[[], object]) -> float:
        times = []
        for _ in range(3):
            t0 = time.perf_counter()
            f()
            times.append(time.perf_counter() - t0)
        return min(times)

    def fresh_process(env: dict[str, str]) -> tuple[float, float]:
        out = subprocess.run([sys.executable, "-c", _WARM_UP_CODE], check=True, capture_output=True, text=True,
                             env=os.environ | env).stdout.split()
        return float(out[0]), float(out[1])

    fresh_process({})  # fills numba's cache if it was empty
    cached = [fresh_process({}) for _ in range(3)]
    with tempfile.TemporaryDirectory() as empty:
        compiled = fresh_process({"NUMBA_CACHE_DIR": empty})[1]
    kin = Kinematics()
    controllers = {t: best(lambda t=t: AdmittanceController(ControllerConfig.preset(t), kin)) for t in STAGE_TECHNIQUES}
    return WarmUp(min(c[0] for c in cached), min(c[1] for c in cached), compiled, best(Kinematics),
                  best(lambda: Plant(PlantConfig())), controllers)


def env_steps_per_s(steps: int = ENV_STEPS) -> float:
    """Steps per wall second of vaf/ManualGuidance-v0 with action_every=5 and IAF-L's constant action, on this core
    (resets included, the environment's construction not)."""
    import gymnasium

    import sim

    env = gymnasium.make(sim.MANUAL_GUIDANCE_ENV_ID, action_every=5)
    try:
        action = env.unwrapped.action_for(10.0, 100.0)
        env.reset(seed=0)
        t0 = time.perf_counter()
        for i in range(steps):
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset(seed=i)
        return steps / (time.perf_counter() - t0)
    finally:
        env.close()


def stage_tables(cfg: CampaignConfig) -> tuple[StageTable, ...]:
    """Volunteer 0's first trial of each STAGE_COLUMNS technique on its engine, every stage timed (after a warm-up
    run)."""
    from sim.trial import run_trial

    first = {t.technique: t for t in trial_list(cfg.experiment) if t.rep == 0 and t.volunteer == 0}
    out = []
    for _, technique, engine in STAGE_COLUMNS:
        def on_engine(spec: Any) -> Any:
            return dataclasses.replace(spec, controller=dataclasses.replace(spec.controller, engine=engine))

        spec = on_engine(trial_spec(TrialJob(first[technique], cfg)))
        run_trial(on_engine(trial_spec(TrialJob(first[technique], cfg.with_experiment(time_limit_s=0.5)))))  # warm up
        out.append(measure_stages(spec))
    return tuple(out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="vaf bench sim", description=__doc__.splitlines()[0], allow_abbrev=False)
    parser.add_argument("--trials", type=int_in(1, 100), default=4, help="closed-loop trials on one core, one per technique first (default 4)")
    parser.add_argument("--campaign-volunteers", type=int_in(1, 100), default=None, metavar="N",
                        help="volunteers of the timed `vaf campaign` (default: the full campaign's, 10)")
    parser.add_argument("--campaign-reps", type=int_in(1, 100), default=None, metavar="R",
                        help="repetitions of the timed `vaf campaign` (default: the full campaign's, 5)")
    parser.add_argument("--workers", type=int_in(1, MAX_WORKERS), default=default_workers(),
                        help=f"workers of the throughput campaign (default {default_workers()})")
    add_out_argument(parser)
    args = parser.parse_args(argv)
    check_out_file(args.out)
    result = measure(args.trials, args.campaign_volunteers, args.campaign_reps, args.workers)
    rows = result.rows()
    width = max(len(name) for name, _, _ in rows)
    print(f"{'measurement':<{width}} {'median':>9} {'min':>9} {'max':>9}  target")
    for name, values, target in rows:
        print(f"{name:<{width}} {values.median:9.1f} {values.min:9.1f} {values.max:9.1f}  {target}")
    print()
    print("\n".join(result.stage_lines()))
    print("\n".join(result.warm_up_lines()))
    print()
    print("\n".join(result.target_lines()))
    print(json.dumps(result.summary()))
    params = {"trials": args.trials, "campaign_volunteers": result.campaign_volunteers,
              "campaign_reps": result.campaign_reps, "workers": args.workers}
    write_json_report(args.out, "bench sim", params, result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
