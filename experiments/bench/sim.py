"""`vaf bench sim`: simulation speed as a multiple of real time, and campaign throughput.

Three measurements, each printed with its median:
1. closed loop on one core: whole known-goal trials in this process (operator, FT sensor, controller, plant),
   simulated seconds / wall seconds, after a warm-up that builds the cached simulation objects;
2. MuJoCo only: the same scene stepped with mj_step (same substeps, servo holding the start pose);
   1 and 2 are also given per CPU second of this process, which other load on the machine does not change;
3. campaign: trials per second of a small campaign with the given worker count (process start included).
The last line is JSON with closed_loop_rtf, mujoco_only_rtf and campaign_trials_per_s.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path
from typing import NamedTuple

import mujoco
import numpy as np

from experiments.sweeps.executors import MAX_WORKERS, default_workers
from experiments.cli.arguments import int_in
from experiments.known_goal.campaign import TrialJob, run_campaign, trial_spec
from experiments.known_goal.config import CampaignConfig
from experiments.known_goal.trials import trial_list

TARGET_CLOSED_LOOP_RTF = 50.0
TARGET_FULL_CAMPAIGN_S = 180.0
MUJOCO_SIM_S = 10.0  # simulated time per MuJoCo-only repetition


class Rtf(NamedTuple):
    """Simulated seconds per wall second, and per CPU second of this process (robust to other load)."""

    wall: float
    cpu: float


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


def campaign_trials_per_s(cfg: CampaignConfig, workers: int) -> tuple[int, float]:
    """(trials, trials per second) of a campaign with `cfg`'s counts, into a temporary folder."""
    with tempfile.TemporaryDirectory() as tmp:
        run = run_campaign(cfg, Path(tmp) / "bench", workers, progress=False)
    return len(run.rows), len(run.rows) / run.wall_s


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="vaf bench sim", description=__doc__.splitlines()[0], allow_abbrev=False)
    parser.add_argument("--trials", type=int_in(1, 100), default=4, help="closed-loop trials on one core, one per technique first (default 4)")
    parser.add_argument("--campaign-volunteers", type=int_in(1, 100), default=2, metavar="N",
                        help="volunteers of the throughput campaign (x 4 techniques x 1 rep; default 2)")
    parser.add_argument("--workers", type=int_in(1, MAX_WORKERS), default=default_workers(),
                        help=f"workers of the throughput campaign (default {default_workers()})")
    args = parser.parse_args(argv)

    cfg = CampaignConfig()
    loop = closed_loop_rtf(cfg, args.trials)
    bare = mujoco_only_rtf(cfg)
    small = cfg.with_experiment(volunteers=args.campaign_volunteers, reps=1)
    n, tps = campaign_trials_per_s(small, args.workers)
    full_s = cfg.experiment.n_trials / tps

    rows = [
        ("closed loop, 1 core [x real time]", [r.wall for r in loop], f">= {TARGET_CLOSED_LOOP_RTF:g}"),
        ("closed loop, per CPU second [x real time]", [r.cpu for r in loop], ""),
        ("MuJoCo only, 1 core [x real time]", [r.wall for r in bare], ""),
        ("MuJoCo only, per CPU second [x real time]", [r.cpu for r in bare], ""),
        (f"campaign, {args.workers} worker(s), {n} trials [trials/s]", [tps], ""),
        (f"-> full {cfg.experiment.n_trials}-trial campaign [s, estimated]", [full_s], f"<= {TARGET_FULL_CAMPAIGN_S:g}"),
    ]
    print(f"{'measurement':<52} {'median':>9} {'min':>9} {'max':>9}  target")
    for name, values, target in rows:
        print(f"{name:<52} {statistics.median(values):9.1f} {min(values):9.1f} {max(values):9.1f}  {target}")
    print(json.dumps({
        "closed_loop_rtf": round(statistics.median(r.wall for r in loop), 2),
        "mujoco_only_rtf": round(statistics.median(r.wall for r in bare), 2),
        "campaign_trials_per_s": round(tps, 3),
    }))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
