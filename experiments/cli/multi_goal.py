"""`vaf multi-goal`: several possible goals; the multi-goal VAF infers the operator's, against the VAF told the goal
and IAF-L (thesis sec. 5.1, future work; experiments/multi_goal/experiment.py).

Writes DIR/multi_goal.csv (one row per trial), DIR/multi_goal.png (belief in the operator's goal against
normalised time, and completion times) and DIR/summary.md. A rerun with the same configuration resumes.
`--record FILE.rrd` instead records one multi-goal trial (the first goal set of the first K) for `vaf view`.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import tomli_w
from matplotlib.figure import Figure

from controller.config import to_dict
from experiments import paired_stats
from experiments.cli.arguments import add_execution_arguments, add_save_logs_argument, int_in
from experiments.errors import ExperimentConfigError
from experiments.faults.report import TrialEvents, count_faults, fault_table
from experiments.logs import LOGS_DIR
from experiments.multi_goal.experiment import (
    BELIEF_POINTS,
    MAX_K,
    MAX_REPS,
    MAX_VOLUNTEERS,
    MultiGoalExperimentConfig,
    MultiGoalJob,
    MultiGoalRow,
    controller_config,
    make_task,
    simulate_trial,
    trial_list,
    volunteer_for,
)
from experiments.sweeps.config import load_sweep_config
from experiments.sweeps.executors import default_workers, run_sweep
from experiments.sweeps.table import CONFIG_FILE
from experiments.sweeps.table_io import writable_dir, writable_file

HELP = "several possible goals: the VAF infers the operator's goal, against the VAF told it and IAF-L (thesis sec. 5.1)"
DEFAULT_OUT = Path("results/multi_goal")
CSV_FILE, FIGURE_FILE, SUMMARY_FILE = "multi_goal.csv", "multi_goal.png", "summary.md"
COLOURS = {"MG-VAF": "tab:purple", "VAF": "tab:blue", "IAF-L": "tab:gray"}
LABELS = {"MG-VAF": "MG-VAF (infers the goal)", "VAF": "VAF told the goal", "IAF-L": "IAF-L"}
QUICK = {"volunteers": 3, "reps": 1}
_SIDES = {"below": "interval below zero", "above": "interval above zero", "inconclusive": "interval includes zero"}


def goal_counts(text: str) -> tuple[int, ...]:
    """argparse type: 'K' or 'K1,K2,...', each in 2 to MAX_K, no repeats."""
    parse = int_in(2, MAX_K)
    ks = tuple(parse(part.strip()) for part in text.split(","))
    if len(set(ks)) != len(ks):
        raise argparse.ArgumentTypeError(f"{text!r} repeats a goal count")
    return ks


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, metavar="DIR",
                        help=f"results folder (default {DEFAULT_OUT}); resumed if it holds the same experiment")
    parser.add_argument("--config", type=Path, metavar="FILE",
                        help="experiment TOML (e.g. a results folder's config.toml); the flags below override it")
    parser.add_argument("--goals", type=goal_counts, metavar="K[,K...]",
                        help=f"numbers of candidate goals, each 2 to {MAX_K} (default 2,3,5)")
    parser.add_argument("--volunteers", type=int_in(1, MAX_VOLUNTEERS), metavar="N", help="synthetic volunteers (default 10)")
    parser.add_argument("--reps", type=int_in(1, MAX_REPS), metavar="R", help="goal sets per volunteer and K (default 3)")
    parser.add_argument("--seed", type=int_in(0, 2**63 - 1), metavar="S", help="seed of volunteers, goals and trials (default 1)")
    parser.add_argument("--quick", action="store_true",
                        help=f"a short run: {QUICK['volunteers']} volunteers, {QUICK['reps']} repetition (flags override)")
    parser.add_argument("--record", type=Path, metavar="FILE.rrd",
                        help="record one multi-goal trial (first K, volunteer 0, repetition 0) to a rerun file and stop")
    add_execution_arguments(parser)
    add_save_logs_argument(parser)


def config_from_args(args: argparse.Namespace) -> MultiGoalExperimentConfig:
    flags = dict(QUICK) if args.quick else {}
    flags.update({k: getattr(args, k) for k in ("goals", "volunteers", "reps", "seed") if getattr(args, k) is not None})
    if args.config is not None:
        return load_sweep_config(MultiGoalExperimentConfig, args.config, flags)
    return MultiGoalExperimentConfig(**flags)


def run(args: argparse.Namespace) -> int:
    cfg = config_from_args(args)
    if args.record is not None:
        return record(cfg, args.record)
    workers = args.workers or default_workers()
    trials = trial_list(cfg)
    writable_dir(args.out)
    print(f"multi-goal experiment: K in {list(cfg.goals)} x {cfg.volunteers} volunteers x {cfg.reps} goal sets x "
          f"{len(cfg.techniques)} techniques = {len(trials)} trials of up to {cfg.time_limit_s:g} s, seed {cfg.seed}, "
          f"{workers} worker(s), backend {args.backend} -> {args.out}", flush=True)
    logs_dir = ""
    if args.save_logs:
        (args.out / LOGS_DIR).mkdir(parents=True, exist_ok=True)
        logs_dir = str(args.out / LOGS_DIR)
    result = run_sweep([MultiGoalJob(t, cfg, logs_dir) for t in trials], simulate_trial, MultiGoalRow, args.out / CSV_FILE,
                       tomli_w.dumps(to_dict(cfg)), workers, args.backend, args.address, progress=not args.quiet)
    rows = result.rows
    plot(rows, args.out / FIGURE_FILE)
    (args.out / SUMMARY_FILE).write_text(render_summary(cfg, rows), encoding="utf-8")
    mg = [r for r in rows if r.technique == "MG-VAF"]
    print(f"{result.n_run} trial(s) run, {result.n_resumed} already done; right first commitments: "
          + ", ".join(f"K={k} {100 * np.mean([r.first_commit_correct for r in mg if r.goals == k]):.0f} %"
                      for k in cfg.goals if any(r.goals == k for r in mg))
          + f"; see {args.out / SUMMARY_FILE}", flush=True)
    return 0


def record(cfg: MultiGoalExperimentConfig, path: Path) -> int:
    """One MG-VAF trial to a rerun recording: the candidate goals coloured by belief over time."""
    from sim.recorder import record_trial
    from sim.trial import TrialSpec

    if path.suffix != ".rrd":
        raise ExperimentConfigError(f"--record {str(path)!r} must end in .rrd")
    writable_file(path)
    trial = next((t for t in trial_list(dataclasses.replace(cfg, volunteers=1, reps=1)) if t.technique == "MG-VAF"), None)
    if trial is None:
        raise ExperimentConfigError("--record needs MG-VAF among the techniques")
    goal = trial.goal_set_xy_m[trial.true_goal]
    spec = TrialSpec(controller_config(cfg, trial), volunteer_for(cfg, trial.volunteer, trial.seed), make_task(cfg, goal),
                     trial.seed)  # fmt: skip
    name = f"MG-VAF, K={trial.goals}, volunteer 0, goal {trial.true_goal}, seed {trial.seed}"
    result = record_trial(spec, path, name=name)
    print(f"{name}: {result.outcome.end} after {result.outcome.t_end_s:.2f} s -> {path}; open it with: vaf view {path}")
    return 0


def _by(rows: Sequence[MultiGoalRow], technique: str, k: int) -> list[MultiGoalRow]:
    return [r for r in rows if r.technique == technique and r.goals == k]


def plot(rows: Sequence[MultiGoalRow], path: Path) -> Path:
    """Left: belief in the operator's goal against normalised time (MG-VAF; median and quartiles per K).
    Right: completion time per technique and K (released trials)."""
    ks = sorted({r.goals for r in rows})
    techniques = [t for t in COLOURS if any(r.technique == t for r in rows)]
    fig = Figure(figsize=(12, 4.4), layout="constrained")
    ax, bx = fig.subplots(1, 2)
    grid = np.linspace(0.0, 1.0, BELIEF_POINTS)
    cmap = {k: c for k, c in zip(ks, ("tab:orange", "tab:green", "tab:red", "tab:brown", "tab:pink", "tab:olive", "tab:cyan"))}
    for k in ks:
        prof = np.array([r.belief_profile for r in _by(rows, "MG-VAF", k)])
        if prof.size == 0:
            continue
        q1, med, q3 = np.nanpercentile(prof, [25, 50, 75], axis=0)
        ax.plot(grid, med, color=cmap.get(k, "k"), label=f"K = {k} (n = {len(prof)})")
        ax.fill_between(grid, q1, q3, color=cmap.get(k, "k"), alpha=0.2)
        ax.axhline(1.0 / k, color=cmap.get(k, "k"), ls=":", lw=0.8)
    ax.set_xlabel("normalised time t/T (force onset to end)")
    ax.set_ylabel("belief in the operator's goal")
    ax.set_ylim(0, 1.02)
    ax.set_title("MG-VAF: belief in the true goal (median, quartiles; dotted: prior 1/K)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    width = 0.8 / max(1, len(techniques))
    for j, t in enumerate(techniques):
        data = [[r.completion_time_s for r in _by(rows, t, k) if r.end == "released"] or [math.nan] for k in ks]
        pos = [i + (j - (len(techniques) - 1) / 2) * width for i in range(len(ks))]
        bp = bx.boxplot(data, positions=pos, widths=0.9 * width, patch_artist=True, showmeans=True)
        for patch in bp["boxes"]:
            patch.set_facecolor(COLOURS[t])
            patch.set_alpha(0.45)
    bx.set_xticks(range(len(ks)), [f"K = {k}" for k in ks])
    bx.set_ylabel("completion time [s] (released trials)")
    bx.grid(axis="y", alpha=0.3)
    from matplotlib.patches import Patch

    bx.legend(handles=[Patch(facecolor=COLOURS[t], alpha=0.45, label=LABELS[t]) for t in techniques], fontsize=8)
    bx.set_title("completion time (triangles = means)")
    fig.savefig(path, dpi=120)
    return path


_median_ci = paired_stats.median_text


def _share_ci(x: Sequence[bool]) -> str:
    if not x:
        return "-"
    lo, hi = paired_stats.interval([float(a) for a in x], np.mean)
    return f"{100 * np.mean(x):.0f} % [{100 * lo:.0f}, {100 * hi:.0f}]"


def _volunteer_means(rows: Sequence[MultiGoalRow], metric: str) -> dict[int, float]:
    by: dict[int, list[float]] = {}
    for r in rows:
        value = float(getattr(r, metric))
        if math.isfinite(value):
            by.setdefault(r.volunteer, []).append(value)
    return {v: float(np.mean(x)) for v, x in by.items()}


def _paired(rows: Sequence[MultiGoalRow], k: int, a: str, b: str, metric: str, unit: str, scale: float = 1.0) -> str:
    """'a - b: mean diff [CI], Wilcoxon p, r (n volunteers)' over volunteer means of released trials."""
    ma = _volunteer_means([r for r in _by(rows, a, k) if r.end == "released"], metric)
    mb = _volunteer_means([r for r in _by(rows, b, k) if r.end == "released"], metric)
    vols = sorted(set(ma) & set(mb))
    if len(vols) < 2:
        return f"{a} - {b}: fewer than 2 volunteers with released trials in both"
    d = paired_stats.paired_difference([scale * ma[v] for v in vols], [scale * mb[v] for v in vols])
    return (f"{a} - {b}: {d.mean_difference:+.2f} {unit} [{d.mean_ci[0]:+.2f}, {d.mean_ci[1]:+.2f}], Wilcoxon p = "
            f"{d.p:.2g}, r = {d.effect_r:+.2f}, n = {d.n} volunteers ({_SIDES[paired_stats.side_of(d.mean_ci, 0.0)]})")


def render_summary(cfg: MultiGoalExperimentConfig, rows: Sequence[MultiGoalRow]) -> str:
    inf = cfg.inference
    lines = [
        "# Several possible goals: infer, then guide (thesis sec. 5.1)", "",
        f"K candidate goals in {list(cfg.goals)}, {cfg.volunteers} synthetic volunteers x {cfg.reps} goal sets each, one "
        f"trial of up to {cfg.time_limit_s:g} s per technique and goal set, start {cfg.p_start_world_m[:2]} m. Goals: "
        f"uniform over {cfg.goal_radius_range_m[0]:g}-{cfg.goal_radius_range_m[1]:g} m from the column axis, "
        f"{cfg.goal_angle_deg[0]:g}° to {cfg.goal_angle_deg[1]:g}° from +x, {cfg.goal_distance_range_m[0]:g}-"
        f"{cfg.goal_distance_range_m[1]:g} m from the start, at least {cfg.min_separation_m:g} m apart; the operator's "
        "goal is one of them at random, and the operator sees it (the known-goal reach).", "",
        "- **MG-VAF**: the multi-goal law (controller/goal_inference.py): a Bayesian belief over the K goals from the "
        f"grip's progress toward each (Boltzmann rationality β = {inf.rationality_per_m:g} /m on the shortest path "
        f"around the column) and the push direction (κ = {inf.force_rate_per_s:g} /s), goal-change hazard "
        f"{inf.switch_rate_per_s:g} /s; free (VAF d_min in every direction) until the belief in one goal has been "
        f"≥ {inf.commit_threshold:g} for {inf.commit_hold_s:g} s, then the VAF toward it; de-commits when that belief "
        f"stays below {inf.decommit_threshold:g} for {inf.decommit_hold_s:g} s.",
        "- **VAF**: told the operator's goal (the upper bound: a right commitment at t = 0).",
        "- **IAF-L**: the constant light filter (what staying free all the way feels like).", "",
        "Times are from the operator's force onset (experiments/known_goal/metrics.py). Intervals: 95 % percentile "
        "bootstrap over trials; technique differences: paired by volunteer (means of each volunteer's released "
        "trials), bootstrap interval of the mean difference, Wilcoxon signed-rank, rank-biserial r.", "",
        "## Inference (MG-VAF)", "",
        "| K | trials | right first commitment [95 % CI] | never committed | median time to commit [s] [95 % CI] | "
        "median commit time / completion time | trials with a de-commitment | committed to the right goal at the end |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for k in cfg.goals:
        mg = _by(rows, "MG-VAF", k)
        if not mg:
            continue
        lines.append(
            f"| {k} | {len(mg)} | {_share_ci([r.first_commit_correct for r in mg])} | {sum(r.first_commit_goal < 0 for r in mg)} | "
            f"{_median_ci([r.commit_time_s for r in mg])} | {_median_ci([r.commit_fraction for r in mg])} | "
            f"{sum(r.decommits > 0 for r in mg)} | {sum(r.final_goal == r.true_goal for r in mg)} of {len(mg)} |")
    lines += ["", "## Outcome per technique", "",
              "| K | technique | trials | reached | median completion time [s] [95 % CI] | median error [cm] | "
              "median path [m] | median impulse [N·s] | timeouts | faults |", "|---|---|---|---|---|---|---|---|---|---|"]
    for k in cfg.goals:
        for t in cfg.techniques:
            sel = _by(rows, t, k)
            if not sel:
                continue
            rel = [r for r in sel if r.end == "released"]
            lines.append(
                f"| {k} | {LABELS[t]} | {len(sel)} | {_share_ci([r.reached for r in sel])} | "
                f"{_median_ci([r.completion_time_s for r in rel])} | {100 * np.median([r.position_error_m for r in sel]):.1f} | "
                f"{np.median([r.path_length_m for r in sel]):.3f} | {np.median([r.impulse_Ns for r in sel]):.1f} | "
                f"{sum(r.end == 'timeout' for r in sel)} | {sum(r.end == 'fault' for r in sel)} |")
    lines += ["", "## Paired comparisons (released trials)", ""]
    for k in cfg.goals:
        for b in ("VAF", "IAF-L"):
            if "MG-VAF" in cfg.techniques and b in cfg.techniques:
                lines.append(f"- K = {k}, completion time, " + _paired(rows, k, "MG-VAF", b, "completion_time_s", "s"))
                lines.append(f"- K = {k}, impulse, " + _paired(rows, k, "MG-VAF", b, "impulse_Ns", "N·s"))
    lines += ["", "## Controller events", "",
              *fault_table([count_faults(LABELS[t], [TrialEvents(r.faults, r.end, r.fault) for r in rows if r.technique == t])
                            for t in cfg.techniques], "technique"),
              "", "## Reading it", "",
              "- The belief depends on the progress made toward each goal, so a goal that lies on the way to another "
              "one cannot be told from it until the grip stops: such a trial never commits (the operator is then "
              "guided as by IAF-L, free all the way). A first commitment is wrong when the early motion heads toward "
              "another goal; the belief keeps updating, and a push elsewhere for decommit_hold_s de-commits.",
              "- The thesis proposes the scheme but did not test it: there is no thesis number to compare with.",
              "", f"Files: {CSV_FILE} (trials), {FIGURE_FILE}, {CONFIG_FILE} (`vaf multi-goal --config {CONFIG_FILE}` "
              "reruns it).", ""]
    return "\n".join(lines)
