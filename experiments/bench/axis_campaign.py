"""`vaf bench axis-campaign`: the known-goal campaign's VAF trials with the QP axis and with an NLP axis, paired.

Every VAF trial of the campaign (same volunteers, seeds and noise: common random numbers) runs twice, once
with the default axis QP (`qp.solver = "daqp"`) and once with `--solver` (an NLP with exact kinematics),
and the per-trial differences are tested: median paired difference with a 95 % bootstrap interval
(scipy.stats.bootstrap, percentile) and the Wilcoxon signed-rank p-value (scipy.stats.wilcoxon). The
controller and everything else are the same, so any difference comes from the axis.
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import NamedTuple

import numpy as np

METRICS = (("completion_time_s", "completion time [s]", 1.0), ("position_error_m", "position error [mm]", 1e3),
           ("path_length_m", "path length [m]", 1.0), ("energy_abs_J", "absolute work [J]", 1.0))  # fmt: skip


class AxisTrial(NamedTuple):
    volunteer: int
    rep: int
    solver: str
    end: str
    completion_time_s: float
    position_error_m: float
    path_length_m: float
    energy_abs_J: float
    axis_qp_failures: int


class PairedStat(NamedTuple):
    metric: str
    median_qp: float
    median_other: float
    median_diff: float
    ci95: tuple[float, float]
    wilcoxon_p: float
    max_abs_diff: float
    n: int


def simulate(args: tuple[object, str]) -> AxisTrial:
    """One campaign trial with the axis solver `solver` (module level: picklable for the worker pool)."""
    from controller.config import ControllerConfig
    from experiments.known_goal.campaign import TrialJob, trial_spec
    from experiments.known_goal.config import CampaignConfig
    from experiments.known_goal.metrics import compute_metrics
    from sim.trial import run_trial

    trial, solver = args
    cfg = CampaignConfig()
    spec = trial_spec(TrialJob(trial, cfg))  # type: ignore[arg-type]
    ctrl = spec.controller.to_dict()
    ctrl["qp"] = {**ctrl["qp"], "solver": solver}
    spec = dataclasses.replace(spec, controller=ControllerConfig.from_dict(ctrl))
    res = run_trial(spec)
    m = compute_metrics(res.log.t_s, res.log.p_grip, res.log.f_hand, res.outcome.t_end_s, res.outcome.end,
                        cfg.experiment.p_goal_xy_m, cfg.metrics)  # fmt: skip
    return AxisTrial(trial.volunteer, trial.rep, solver, res.outcome.end, m.completion_time_s,  # type: ignore[attr-defined]
                     m.position_error_m, m.path_length_m, m.energy_abs_J, res.faults.axis_qp_failures)  # fmt: skip


def paired(rows: Sequence[AxisTrial], other: str) -> list[PairedStat]:
    from scipy import stats

    by = {(r.volunteer, r.rep, r.solver): r for r in rows}
    keys = sorted({(r.volunteer, r.rep) for r in rows})
    out = []
    for field, label, scale in METRICS:
        a = np.array([getattr(by[(v, k, "daqp")], field) for v, k in keys]) * scale
        b = np.array([getattr(by[(v, k, other)], field) for v, k in keys]) * scale
        d = b - a
        if len(d) >= 2 and np.any(d != 0.0):
            boot = stats.bootstrap((d,), np.median, confidence_level=0.95, random_state=0, method="percentile")
            ci = (float(boot.confidence_interval.low), float(boot.confidence_interval.high))
            p = float(stats.wilcoxon(b, a, zero_method="zsplit").pvalue)
        else:
            ci, p = (0.0, 0.0), 1.0
        out.append(PairedStat(label, float(np.median(a)), float(np.median(b)), float(np.median(d)), ci, p,
                              float(np.max(np.abs(d))), len(d)))  # fmt: skip
    return out


def main(argv: Sequence[str] | None = None) -> int:
    from experiments.known_goal.config import CampaignConfig
    from experiments.known_goal.trials import trial_list

    parser = argparse.ArgumentParser(prog="vaf bench axis-campaign", description=__doc__.split("\n")[0])
    parser.add_argument("--solver", default="nlp-sqp", choices=["nlp-sqp", "nlp-ipopt", "qrqp", "qpoases", "osqp"])
    parser.add_argument("--volunteers", type=int, default=10, help="campaign volunteers (default 10: the thesis's)")
    parser.add_argument("--reps", type=int, default=5)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    for name in ("volunteers", "reps", "workers"):
        if not 1 <= getattr(args, name) <= 1000:
            parser.error(f"--{name} {getattr(args, name)}: valid: 1 to 1000")
    cfg = CampaignConfig().with_experiment(volunteers=args.volunteers, reps=args.reps)
    trials = [t for t in trial_list(cfg.experiment) if t.technique == "VAF"]
    jobs = [(t, s) for t in trials for s in ("daqp", args.solver)]
    if args.workers == 1:
        rows = [simulate(j) for j in jobs]
    else:
        with ProcessPoolExecutor(args.workers) as pool:
            rows = list(pool.map(simulate, jobs, chunksize=2))
    released = {s: sum(r.end == "released" for r in rows if r.solver == s) for s in ("daqp", args.solver)}
    failures = {s: sum(r.axis_qp_failures for r in rows if r.solver == s) for s in ("daqp", args.solver)}
    print(f"VAF campaign trials ({args.volunteers} volunteers x {args.reps} reps), axis daqp vs {args.solver}, "
          f"same seeds: released {released}, axis solver failures (periods) {failures}")
    print(f"{'metric':22s} {'QP median':>10s} {args.solver + ' median':>18s} {'paired diff median [95% CI]':>36s}"
          f" {'Wilcoxon p':>10s} {'max |diff|':>10s}")
    for s in paired(rows, args.solver):
        print(f"{s.metric:22s} {s.median_qp:10.4f} {s.median_other:18.4f} {s.median_diff:+12.2e} "
              f"[{s.ci95[0]:+.2e}, {s.ci95[1]:+.2e}] {s.wilcoxon_p:10.3g} {s.max_abs_diff:10.2e}")
    return 0
