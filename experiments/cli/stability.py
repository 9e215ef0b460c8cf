"""`vaf stability`: sweep (m, d), arm stiffness and plant delay with a stiff-arm operator; map the stable region.

`--method sim` simulates every grid point (DIR/stability.csv, one row per point and arm stiffness; a rerun with the
same configuration resumes: only missing points run); `--method linear` analyses the same loop linearised
(experiments/stability/linear.py: closed-loop modes, critical dampings by bisection); `both` (the default) does both
and lists where they disagree. Writes DIR/stability.json (recommended m_min, d_min with the margin per method,
per-delay results, the thesis's point, the disagreements, the arm-damping sensitivity), DIR/stability_map.png (the
simulated verdicts with the linear edge drawn over them) and DIR/summary.md.

`--laws [L[,L...]]` runs the law sweep instead (experiments/stability/law_sweep.py): the damping floor
vaf.d_min_Ns_per_m of each variable law (default all five) against the same stiff arm, beside the constant law on
the mass line (IAF-line); DIR (default results/stability/laws) gets laws.csv, laws.md, laws.json and laws.png.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import tomli_w
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from controller.config import to_dict
from experiments.cli.arguments import add_execution_arguments, add_save_logs_argument, int_in
from experiments.sweeps.executors import default_workers
from experiments.sweeps.table_io import writable_dir
from experiments.sweeps.config import load_sweep_config
from experiments.sweeps.executors import Batching, run_sweep
from experiments.faults.report import TrialEvents, count_faults, fault_table
from experiments.stability.compare import (
    ARM_DAMPING_RATIOS_S,
    Disagreement,
    LinearAnalysis,
    damping_sensitivity,
    disagreements,
    edge_delay_of,
    linear_analysis,
)
from experiments.stability.sweep import (
    PERIOD_S,
    QUICK,
    STAGES,
    Recommendation,
    StabilityConfig,
    StabilityRow,
    analyse,
    criterion_text,
    jobs,
    line_points,
    LOCKSTEP_TRIALS,
    lockstep_key,
    simulate_point,
    simulate_points,
)
from experiments.stability import law_sweep
from experiments.thesis import THESIS

HELP = "sweep virtual mass/damping, arm stiffness and plant delay with a stiff-arm operator; recommend m_min, d_min"
DEFAULT_OUT = Path("results/stability")
DEFAULT_QUICK_OUT = Path("results/stability_quick")
CSV_FILE, JSON_FILE, MAP_FILE, SUMMARY_FILE = "stability.csv", "stability.json", "stability_map.png", "summary.md"
STAGES_SUMMARY_FILE = "stages.md"
METHODS = ("linear", "sim", "both")
DEFAULT_LAWS_OUT = DEFAULT_OUT / "laws"
DEFAULT_QUICK_LAWS_OUT = DEFAULT_QUICK_OUT / "laws"
CONFIG_LAWS = ()  # `--laws` without a value: the --config file's laws, else all five


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, metavar="DIR",
                        help=f"results folder (default {DEFAULT_OUT}, with --quick {DEFAULT_QUICK_OUT}); resumed if it holds the same sweep")
    parser.add_argument("--config", type=Path, metavar="FILE",
                        help="sweep TOML (e.g. a results folder's config.toml); --quick and the flags below override it")
    parser.add_argument("--quick", action="store_true",
                        help="a coarse sweep: 6 m x 6 d x 2 arm stiffnesses x delays 3, 6 = 144 trials (a few minutes on 2 cores)")
    parser.add_argument("--delay-periods", type=int_in(0, 50), nargs="+", metavar="N",
                        help="plant reference delays to sweep, in 4 ms periods (default 3 6 10; --quick 3 6)")
    parser.add_argument("--seed", type=int_in(0, 2**63 - 1), metavar="S", help="seed of the volunteer and the trials (default 1)")
    add_save_logs_argument(parser)
    parser.add_argument("--stages", type=stage_list, metavar="S[,S...]",
                        help="run the simulated sweep once per stability-stage configuration, each in DIR/<stage>: "
                             f"{', '.join(STAGES)} (e.g. none,tank,adaptive,both); DIR/stability.json then holds the "
                             "minima per stage (simulation only: the linear model has no stages)")
    parser.add_argument("--campaign", action="store_true",
                        help="with --stages: also the known-goal campaign with the VAF at the thesis's minima and at the "
                             "recommended ones (the 'none' stage's), with each stage (DIR/campaign; "
                             "experiments/stability/stage_campaign.py)")
    parser.add_argument("--campaign-volunteers", type=int_in(1, 1000), default=10, metavar="N",
                        help="volunteers of the --campaign (default 10)")
    parser.add_argument("--campaign-reps", type=int_in(1, 100), default=5, metavar="R",
                        help="repetitions of the --campaign (default 5)")
    parser.add_argument("--laws", type=law_list, nargs="?", const=CONFIG_LAWS, metavar="L[,L...]",
                        help="run the law sweep instead: the damping floor vaf.d_min of each variable law "
                             f"({', '.join(law_sweep.DEFAULT_LAWS)}; no value: all of them, or a --config file's) against "
                             f"the stiff arm, beside the constant law on the mass line ({law_sweep.REFERENCE}); into DIR "
                             f"(default {DEFAULT_LAWS_OUT}, with --quick {DEFAULT_QUICK_LAWS_OUT}): laws.csv, laws.md, "
                             "laws.json, laws.png; --config then reads the law sweep's TOML")
    parser.add_argument("--method", choices=METHODS, default="both",
                        help="sim: simulate every grid point; linear: the linearised loop's modes (about a minute for the full grid); "
                             "both (default): both, and where they disagree")
    add_execution_arguments(parser)


def stage_list(text: str) -> tuple[str, ...]:
    """argparse type: a comma-separated list of STAGES without repeats."""
    names = tuple(part.strip() for part in text.split(","))
    bad = [n for n in names if n not in STAGES]
    if bad or not names:
        raise argparse.ArgumentTypeError(f"{text!r}: unknown stage(s) {', '.join(map(repr, bad))}; valid: {', '.join(STAGES)}")
    if len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(f"{text!r} repeats a stage")
    return names


def law_list(text: str) -> tuple[str, ...]:
    """argparse type: a comma-separated list of variable-law presets without repeats."""
    valid = law_sweep.variable_laws()
    names = tuple(part.strip() for part in text.split(","))
    bad = [n for n in names if n not in valid]
    if bad or not names:
        raise argparse.ArgumentTypeError(f"{text!r}: unknown or constant law(s) {', '.join(map(repr, bad))}; valid: "
                                         f"{', '.join(valid)} (the constant {law_sweep.REFERENCE} always runs beside them)")
    if len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(f"{text!r} repeats a law")
    return names


def law_config_from_args(args: argparse.Namespace) -> law_sweep.LawSweepConfig:
    changes: dict = dict(law_sweep.QUICK) if args.quick else {}
    if args.laws:
        changes["laws"] = tuple(args.laws)
    if args.delay_periods is not None:
        changes["delay_periods"] = tuple(sorted(set(args.delay_periods)))
    if args.seed is not None:
        changes["seed"] = args.seed
    if args.config is not None:
        return load_sweep_config(law_sweep.LawSweepConfig, args.config, changes)
    return law_sweep.LawSweepConfig(**changes)


def run_laws(args: argparse.Namespace) -> int:
    """`--laws`: the law sweep of experiments/stability/law_sweep.py into DIR."""
    from experiments.errors import ExperimentConfigError

    if getattr(args, "stages", None) or getattr(args, "campaign", False):
        raise ExperimentConfigError("--laws cannot be combined with --stages or --campaign (set stages = \"...\" in a "
                                    "--config file of the law sweep instead)")
    if getattr(args, "method", "both") == "linear":
        raise ExperimentConfigError("--laws simulates: --method linear has only the constant law (use --method sim)")
    cfg = law_config_from_args(args)
    out_dir = writable_dir(args.out or (DEFAULT_QUICK_LAWS_OUT if args.quick else DEFAULT_LAWS_OUT))
    workers = args.workers or default_workers()
    n = len(law_sweep.jobs(cfg))
    print(f"law sweep: {len(cfg.all_laws)} laws ({', '.join(cfg.all_laws)}) x {len(cfg.floor_Ns_per_m)} floors x "
          f"{len(cfg.arm_stiffness_N_per_m)} arm stiffnesses x delays {list(cfg.delay_periods)} = {n} trials of "
          f"{cfg.duration_s:g} s, {workers} worker(s), backend {args.backend} -> {out_dir}", flush=True)
    result, recs = law_sweep.run(cfg, out_dir, workers, args.backend, args.address, progress=not args.quiet,
                                 save_logs=getattr(args, "save_logs", False))
    print(f"{result.n_run} trial(s) run, {result.n_resumed} already done; {law_sweep.headline(recs)}; "
          f"see {out_dir / law_sweep.MD_FILE}", flush=True)
    return 0


def config_from_args(args: argparse.Namespace) -> StabilityConfig:
    changes: dict = dict(QUICK) if args.quick else {}
    if args.delay_periods is not None:
        changes["delay_periods"] = tuple(sorted(set(args.delay_periods)))
    if args.seed is not None:
        changes["seed"] = args.seed
    if args.config is not None:
        return load_sweep_config(StabilityConfig, args.config, changes)
    return dataclasses.replace(StabilityConfig(), **changes)


class LinearReport(NamedTuple):
    """What the linear method adds to a run: the analysis, the arm-damping sensitivity, the thesis point's delay."""

    analysis: LinearAnalysis
    sensitivity: list[tuple[float, list[float | None]]]  # (B/K [s], critical d on the mass line per delay)
    thesis_edge_delay_periods: int | None  # the smallest delay at which the thesis's (m, d) is unstable


def linear_report(cfg: StabilityConfig) -> LinearReport:
    return LinearReport(linear_analysis(cfg), damping_sensitivity(cfg, ARM_DAMPING_RATIOS_S),
                        edge_delay_of(cfg, THESIS.stability.m_min_kg, THESIS.stability.d_min_Ns_per_m))


def run(args: argparse.Namespace) -> int:
    if getattr(args, "laws", None) is not None:
        return run_laws(args)
    cfg = config_from_args(args)
    out_dir = writable_dir(args.out or (DEFAULT_QUICK_OUT if args.quick else DEFAULT_OUT))
    stages = getattr(args, "stages", None)
    if not stages:
        if cfg.stages != "none" and getattr(args, "method", "both") != "sim":
            print(f"vaf stability: note: stages={cfg.stages!r}: the linear model has no stages, simulating only",
                  file=sys.stderr)
            args.method = "sim"
        run_method(cfg, out_dir, args)
        return 0
    per_stage = {}
    for stage in stages:
        print(f"--- stages: {stage} ---", flush=True)
        args.method = "sim"
        per_stage[stage] = run_method(dataclasses.replace(cfg, stages=stage), writable_dir(out_dir / stage), args)
    write_stages(cfg, per_stage, out_dir)
    if getattr(args, "campaign", False):
        run_stage_campaign(cfg, per_stage, out_dir, args)
    print(f"minima per stage: see {out_dir / STAGES_SUMMARY_FILE}", flush=True)
    return 0


def run_stage_campaign(cfg: StabilityConfig, per_stage: dict[str, Recommendation | None], out_dir: Path,
                       args: argparse.Namespace) -> None:
    """The campaign of experiments/stability/stage_campaign.py into DIR/campaign; its table appended to stages.md."""
    from experiments.stability import stage_campaign as sc

    none = per_stage.get("none")
    d_rec = None
    longest = max(cfg.delay_periods)
    if none is not None:  # the margin on the mass line's critical point at the longest delay swept: safe at every delay
        d_crit, _ = _line_critical_d(none, longest)
        d_rec = None if d_crit is None else cfg.margin * d_crit
    if d_rec is None or not 1.0 <= d_rec <= 399.0:
        print(f"vaf stability: note: {cfg.margin:g} x the critical d at {longest} periods ({d_rec}) is not usable by the "
              "VAF (1 to 399 N·s/m); the campaign uses 200 N·s/m", file=sys.stderr)
        d_rec = 200.0
    camp = sc.StageCampaignConfig(d_min_recommended_Ns_per_m=d_rec, stages=tuple(per_stage), volunteers=args.campaign_volunteers,
                                  reps=args.campaign_reps, seed=cfg.seed,
                                  delay_periods=tuple(sorted({cfg.nominal_delay_periods, longest})))  # fmt: skip
    folder = writable_dir(out_dir / "campaign")
    todo = sc.jobs(camp)
    print(f"--- campaign: VAF at d_min {camp.d_min_thesis_Ns_per_m:g} and {d_rec:g} N·s/m x stages {list(camp.stages)} x "
          f"{camp.volunteers} volunteers x {camp.reps} reps = {len(todo)} trials -> {folder} ---", flush=True)
    result = run_sweep(todo, sc.simulate, sc.StageRow, folder / "stage_campaign.csv", tomli_w.dumps(to_dict(camp)),
                       args.workers or default_workers(), args.backend, args.address, progress=not args.quiet)
    table = sc.render(camp, result.rows)
    text = (out_dir / STAGES_SUMMARY_FILE).read_text(encoding="utf-8")
    (out_dir / STAGES_SUMMARY_FILE).write_text(text + "\n## Known-goal campaign with the stages\n\n" + "\n".join(table) + "\n",
                                                encoding="utf-8")


def run_method(cfg: StabilityConfig, out_dir: Path, args: argparse.Namespace) -> Recommendation | None:
    """One sweep (and/or the linear analysis) of `cfg` into `out_dir`; the simulated recommendation (None if linear only)."""
    method = getattr(args, "method", "both")
    rows: Sequence[StabilityRow] = ()
    rec = rec_2hz = None
    if method in ("sim", "both"):
        workers = args.workers or default_workers()
        todo = jobs(cfg)
        if getattr(args, "save_logs", False):
            from experiments.logs import LOGS_DIR

            (out_dir / LOGS_DIR).mkdir(parents=True, exist_ok=True)
            todo = tuple(job._replace(logs_dir=str(out_dir / LOGS_DIR)) for job in todo)
        print(
            f"stability sweep: {len(cfg.m_kg)} m x {len(cfg.d_Ns_per_m)} d x {len(cfg.arm_stiffness_N_per_m)} arm stiffnesses x "
            f"delays {list(cfg.delay_periods)} = {len(todo)} trials of {cfg.duration_s:g} s, {workers} worker(s), "
            f"backend {args.backend} -> {out_dir}",
            flush=True,
        )
        config_text = tomli_w.dumps(to_dict(cfg))
        result = run_sweep(todo, simulate_point, StabilityRow, out_dir / CSV_FILE, config_text, workers,
                           args.backend, args.address, progress=not args.quiet,
                           batch=Batching(simulate_points, lockstep_key, LOCKSTEP_TRIALS))
        rows = result.rows
        rec = analyse(cfg, rows)
        rec_2hz = analyse(cfg, [r._replace(stable=r.stable_2hz) for r in rows])
    lin = None
    if method in ("linear", "both"):
        if not args.quiet:
            print("linear analysis of the same loop ...", flush=True)
        lin = linear_report(cfg)
    if getattr(args, "save_logs", False) and method == "linear":
        print("vaf stability: note: --save-logs writes the simulated points' logs; --method linear simulates none",
              file=sys.stderr)
    gaps = disagreements(cfg, rows, lin.analysis) if lin is not None and rows else []
    write_json(cfg, rec, rec_2hz, out_dir / JSON_FILE, lin, gaps)
    plot_map(cfg, rows, rec, out_dir / MAP_FILE, lin.analysis if lin is not None else None)
    (out_dir / SUMMARY_FILE).write_text(render_summary(cfg, rec, rec_2hz, rows, lin, gaps), encoding="utf-8")
    done = f"{result.n_run} trial(s) run, {result.n_resumed} already done; " if rows else ""
    heads = [f"simulated: {headline(rec)}"] if rec is not None else []
    if lin is not None:
        heads.append(f"linear: {linear_headline(lin.analysis)}")
    if rows and lin is not None:
        far = sum(not g.near_edge for g in gaps)
        heads.append(f"{len(gaps)} grid point(s) disagree, {far} more than one grid step from the linear edge")
    print(f"{done}{'; '.join(heads)}; see {out_dir / SUMMARY_FILE}", flush=True)
    return rec


STAGE_LABELS = {"none": "no stage", "tank": "energy tank", "adaptive": "oscillation adaptation", "both": "both"}


def _line_critical_d(rec: Recommendation, delay: int) -> tuple[float | None, bool]:
    """(critical d on the mass line or None if the whole line is unstable, whether the line is stable down to the grid)."""
    p = next(p for p in rec.per_delay if p.delay_periods == delay)
    return (None if p.line_critical is None else p.line_critical[1]), p.line_below_grid


def write_stages(cfg: StabilityConfig, per_stage: dict[str, Recommendation | None], out_dir: Path) -> None:
    """DIR/stability.json with the minima per stage and delay, DIR/stages.md and DIR/stages.png."""
    data: dict = {"stages": {}, "mass_law": f"m = d / {cfg.bandwidth_rad_s:g} rad/s", "margin": cfg.margin,
                  "criterion": criterion_text(cfg), "config": to_dict(cfg)}
    for stage, rec in per_stage.items():
        if rec is None:
            continue
        data["stages"][stage] = {
            "recommended": {"m_min_kg": rec.m_min_kg, "d_min_Ns_per_m": rec.d_min_Ns_per_m, "delay_periods": rec.delay_periods},
            "per_delay": _per_delay(rec),
            "folder": stage,
        }
    (out_dir / JSON_FILE).write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    lines = ["# Stable minima per stability stage", "",
             f"The same grid simulated once per stage configuration (each in its folder, with its own map and summary). "
             f"Lowest stable point on the VAF's mass line m = d / {cfg.bandwidth_rad_s:g} (every line point above it "
             f"stable, for every arm stiffness swept); '< x' means the whole line is stable down to the grid's lowest "
             f"point x, 'none' that no line point is stable. Recommended minima: {cfg.margin:g} x the critical point at "
             f"{cfg.nominal_delay_periods} periods.", "",
             "| delay | " + " | ".join(STAGE_LABELS[s] for s in per_stage) + " |",
             "|---|" + "---|" * len(per_stage)]
    for delay in cfg.delay_periods:
        cells = []
        for stage, rec in per_stage.items():
            if rec is None:
                cells.append("-")
                continue
            d, below = _line_critical_d(rec, delay)
            cells.append("none" if d is None else (f"< {d:g}" if below else f"{d / cfg.bandwidth_rad_s:g} kg, {d:g} N·s/m"))
        lines.append(f"| {delay} periods ({delay * PERIOD_S * 1e3:g} ms) | " + " | ".join(cells) + " |")
    rec_cells = [("-" if r is None or r.m_min_kg is None else f"{r.m_min_kg:.3g} kg, {r.d_min_Ns_per_m:.3g} N·s/m")
                 for r in per_stage.values()]
    lines += ["| recommended | " + " | ".join(rec_cells) + " |", ""]
    (out_dir / STAGES_SUMMARY_FILE).write_text("\n".join(lines), encoding="utf-8")


def linear_headline(lin: LinearAnalysis) -> str:
    if lin.m_min_kg is None:
        return f"no stable point on the VAF's mass line at delay {lin.nominal_delay_periods}"
    nominal = next(p for p in lin.per_delay if p.delay_periods == lin.nominal_delay_periods)
    if nominal.line_below_search:
        return (f"the whole mass line is stable down to d = {nominal.line_critical_d_Ns_per_m:g} N·s/m at delay "
                f"{lin.nominal_delay_periods}: m_min, d_min at most {lin.m_min_kg:.3g} kg, {lin.d_min_Ns_per_m:.3g} N·s/m "
                f"(margin {lin.margin:g})")
    return (f"recommended m_min = {lin.m_min_kg:.3g} kg, d_min = {lin.d_min_Ns_per_m:.3g} N·s/m "
            f"(margin {lin.margin:g}, delay {lin.nominal_delay_periods} periods)")


def headline(rec: Recommendation) -> str:
    if rec.m_min_kg is None:
        return f"no stable point on the VAF's mass line at delay {rec.delay_periods}"
    return (f"recommended m_min = {rec.m_min_kg:.3g} kg, d_min = {rec.d_min_Ns_per_m:.3g} N·s/m "
            f"(margin {rec.margin:g}, delay {rec.delay_periods} periods)")


def _per_delay(rec: Recommendation) -> list[dict]:
    def point(p: tuple[float, float] | None) -> dict | None:
        return None if p is None else {"m_kg": p[0], "d_Ns_per_m": p[1]}

    return [
        {
            "delay_periods": p.delay_periods,
            "delay_ms": round(p.delay_periods * PERIOD_S * 1e3, 6),
            "line_critical": point(p.line_critical),
            "line_critical_below_grid": p.line_below_grid,
            "critical_d_at_m_10kg_Ns_per_m": p.thesis_m_critical_d_Ns_per_m,
            "critical_d_at_m_10kg_below_grid": p.thesis_m_below_grid,
            "thesis_point_stable": p.thesis_stable,
            "unstable_trials": p.n_unstable,
        }
        for p in rec.per_delay
    ]


def _linear_json(lin: LinearReport) -> dict:
    a = lin.analysis
    return {
        "recommended": {"m_min_kg": a.m_min_kg, "d_min_Ns_per_m": a.d_min_Ns_per_m, "margin": a.margin,
                        "delay_periods": a.nominal_delay_periods},
        "per_delay": [
            {
                "delay_periods": p.delay_periods,
                "delay_ms": round(p.delay_periods * PERIOD_S * 1e3, 6),
                "line_critical_d_Ns_per_m": p.line_critical_d_Ns_per_m,
                "line_critical_below_search": p.line_below_search,
                "line_binding_arm_stiffness_N_per_m": p.line_binding_stiffness_N_per_m,
                "line_mode_freq_Hz": None if math.isnan(p.line_freq_Hz) else p.line_freq_Hz,
                "critical_d_at_m_10kg_Ns_per_m": p.fixed_m_critical_d_Ns_per_m,
                "critical_d_at_m_10kg_below_search": p.fixed_m_below_search,
            }
            for p in a.per_delay
        ],
        "arm_damping_sensitivity": [
            {"arm_damping_ratio_s": ratio, "per_delay": [
                {"delay_periods": p.delay_periods, "line_critical_d_Ns_per_m": None if d is None else abs(d),
                 "stable_below_search": d is not None and d < 0, "unstable_whole_search": d is None}
                for p, d in zip(a.per_delay, row)]}
            for ratio, row in lin.sensitivity
        ],
        "thesis_point_unstable_from_delay_periods": lin.thesis_edge_delay_periods,
    }


def write_json(cfg: StabilityConfig, rec: Recommendation | None, rec_2hz: Recommendation | None, path: Path,
               lin: LinearReport | None = None, gaps: Sequence[Disagreement] = ()) -> None:
    """Both methods' minima (the simulated one under "recommended" when the sweep ran, else the linear one)."""
    data: dict = {"method": "both" if rec is not None and lin is not None else "sim" if rec is not None else "linear"}
    if rec is not None and rec_2hz is not None:
        data["recommended"] = {"m_min_kg": rec.m_min_kg, "d_min_Ns_per_m": rec.d_min_Ns_per_m, "margin": rec.margin,
                               "delay_periods": rec.delay_periods, "mass_law": f"m = d / {cfg.bandwidth_rad_s:g} rad/s",
                               "method": "sim"}
        data["per_delay"] = _per_delay(rec)
        data["with_2hz_band"] = {"m_min_kg": rec_2hz.m_min_kg, "d_min_Ns_per_m": rec_2hz.d_min_Ns_per_m,
                                 "per_delay": _per_delay(rec_2hz)}
    if lin is not None:
        data["linear"] = _linear_json(lin)
        if rec is None:
            data["recommended"] = {**data["linear"]["recommended"], "mass_law": f"m = d / {cfg.bandwidth_rad_s:g} rad/s",
                                   "method": "linear"}
    if rec is not None and lin is not None:
        data["disagreements"] = [g._asdict() for g in gaps]
        data["disagreements_far_from_edge"] = sum(not g.near_edge for g in gaps)
    data["thesis"] = {"m_min_kg": THESIS.stability.m_min_kg, "d_min_Ns_per_m": THESIS.stability.d_min_Ns_per_m}
    data["criterion"] = criterion_text(cfg)
    data["config"] = to_dict(cfg)
    path.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")


def plot_map(cfg: StabilityConfig, rows: Sequence[StabilityRow], rec: Recommendation | None, path: Path,
             lin: LinearAnalysis | None = None) -> Path:
    """One panel per delay: each simulated (m, d) coloured by the lowest arm stiffness that made it unstable, the
    linear edge (critical d against m, every arm stiffness) drawn over them; without a simulation the linear
    verdicts as markers."""
    stiffness = cfg.arm_stiffness_N_per_m
    colours = ["tab:red", "tab:orange", "gold", "tab:olive", "tab:cyan", "tab:purple"]
    n = len(cfg.delay_periods)
    fig = Figure(figsize=(4.2 * n + 1.5, 4.4), layout="constrained")
    line_m = [m for m, _ in line_points(cfg)]
    for i, delay in enumerate(cfg.delay_periods):
        ax = fig.add_subplot(1, n, i + 1)
        for m in cfg.m_kg:
            for d in cfg.d_Ns_per_m:
                if not rows and lin is not None:  # linear only: its verdicts
                    ok = lin.stable[(delay, m, d)]
                    ax.scatter(m, d, marker="o" if ok else "x", s=40, color="tab:green" if ok else "tab:red",
                               facecolors="none" if ok else None)
                    continue
                unstable = [r.arm_stiffness_N_per_m for r in rows
                            if (r.delay_periods, r.m_kg, r.d_Ns_per_m) == (delay, m, d) and not r.stable]
                if unstable:
                    c = colours[stiffness.index(min(unstable)) % len(colours)]
                    ax.scatter(m, d, marker="x", color=c, s=40)
                else:
                    ax.scatter(m, d, marker="o", facecolors="none", edgecolors="tab:green", s=40)
        ax.plot(line_m, [m * cfg.bandwidth_rad_s for m in line_m], "k--", lw=0.8)
        ax.scatter(THESIS.stability.m_min_kg, THESIS.stability.d_min_Ns_per_m, marker="*", color="tab:blue", s=160, zorder=3)
        if rec is not None and delay == rec.delay_periods and rec.m_min_kg is not None:
            ax.scatter(rec.m_min_kg, rec.d_min_Ns_per_m, marker="D", color="k", s=50, zorder=3)
        if lin is not None:
            edge = next(p for p in lin.per_delay if p.delay_periods == delay)
            ax.plot(edge.edge_m_kg, edge.edge_d_Ns_per_m, "-", color="tab:blue", lw=1.5, zorder=2)
            if delay == lin.nominal_delay_periods and lin.m_min_kg is not None:
                ax.scatter(lin.m_min_kg, lin.d_min_Ns_per_m, marker="D", color="tab:blue", s=50, zorder=3)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_ylim(min(cfg.d_Ns_per_m) / 1.3, max(cfg.d_Ns_per_m) * 1.3)
        ax.set_xlabel("virtual mass m [kg]")
        ax.set_ylabel("virtual damping d [N·s/m]")
        ax.set_title(f"delay {delay} periods ({4 * delay} ms)")
        ax.grid(alpha=0.3, which="both")
    handles = [Line2D([], [], marker="o", ls="", mfc="none", mec="tab:green",
                      label=f"stable, every arm stiffness{'' if rows else ' (linear)'}")]
    if rows:
        handles += [Line2D([], [], marker="x", ls="", color=colours[j % len(colours)], label=f"unstable from K = {k:g} N/m")
                    for j, k in enumerate(stiffness)]
    else:
        handles += [Line2D([], [], marker="x", ls="", color="tab:red", label="unstable (linear)")]
    handles += [Line2D([], [], ls="--", color="k", label=f"VAF mass law m = d/{cfg.bandwidth_rad_s:g}"),
                Line2D([], [], marker="*", ls="", color="tab:blue", ms=12, label="thesis m_min, d_min"),
                Line2D([], [], marker="D", ls="", color="k", label=f"recommended, simulated (margin {cfg.margin:g})")]
    if lin is not None:
        handles += [Line2D([], [], ls="-", color="tab:blue", label="linear edge (critical d, every K)"),
                    Line2D([], [], marker="D", ls="", color="tab:blue", label=f"recommended, linear (margin {cfg.margin:g})")]
    fig.legend(handles=handles, loc="outside right center", fontsize=8)
    fig.suptitle("stable region of the admittance against a stiff arm")
    fig.savefig(path, dpi=120)
    return path


def controller_events(cfg: StabilityConfig, rows: Sequence[StabilityRow]) -> list[str]:
    """The summary's table of controller events per plant delay, with the safety stops among the faults."""
    counts = [count_faults(f"{n} ({4 * n} ms)", [TrialEvents(r.faults, r.end, r.fault) for r in rows if r.delay_periods == n])
              for n in cfg.delay_periods]
    stops = sum(r.safety_stop for r in rows)
    return [*fault_table(counts, "delay"), "",
            f"Safety stops (the controller's latched force limit, which ends the trial as the fault force_limit): "
            f"{stops} of {len(rows)} trials; like every trial that ended as a fault or held after settle_s, they count "
            "as unstable."]


def render_summary(cfg: StabilityConfig, rec: Recommendation | None, rec_2hz: Recommendation | None,
                   rows: Sequence[StabilityRow] = (), lin: LinearReport | None = None,
                   gaps: Sequence[Disagreement] = ()) -> str:
    """summary.md: the simulated sweep's results (if it ran), then the linear analysis and the comparison."""
    if rec is None or rec_2hz is None:
        lines = ["# Minima of the virtual mass and damping for stability (linear analysis)", "",
                 f"Grid: m ∈ {list(cfg.m_kg)} kg, d ∈ {list(cfg.d_Ns_per_m)} N·s/m, co-contracted arm stiffness "
                 f"K ∈ {list(cfg.arm_stiffness_N_per_m)} N/m with damping B = {cfg.arm_damping_ratio_s:g} s · K, plant "
                 f"reference delay ∈ {list(cfg.delay_periods)} periods of 4 ms; not simulated (--method linear)."]
    else:
        lines = _simulated_summary(cfg, rec, rec_2hz, rows)
    if lin is not None:
        lines += linear_summary(cfg, rec, lin, gaps)
    lines += ["", f"Figure: {MAP_FILE}. Table: {CSV_FILE} (simulated points). Recommendations and configuration: {JSON_FILE}.", ""]
    return "\n".join(lines)


def _fmt(x: float | None, unit: str) -> str:
    return "—" if x is None else f"{x:.3g} {unit}"


def _simulated_summary(cfg: StabilityConfig, rec: Recommendation, rec_2hz: Recommendation,
                       rows: Sequence[StabilityRow]) -> list[str]:
    fmt = _fmt

    thesis_m_kg, thesis_d_Ns_per_m = THESIS.stability.m_min_kg, THESIS.stability.d_min_Ns_per_m
    lines = [
        "# Minima of the virtual mass and damping for stability",
        "",
        f"Sweep: m ∈ {list(cfg.m_kg)} kg, d ∈ {list(cfg.d_Ns_per_m)} N·s/m, co-contracted arm stiffness "
        f"K ∈ {list(cfg.arm_stiffness_N_per_m)} N/m with damping B = {cfg.arm_damping_ratio_s:g} s · K, plant reference "
        f"delay ∈ {list(cfg.delay_periods)} periods of 4 ms. Each point: {cfg.duration_s:g} s of back-and-forth "
        f"({cfg.stroke_amplitude_m:g} m, {cfg.stroke_freq_Hz:g} Hz) with the IAF controller at constant (m, d).",
        "",
        f"Criterion: {criterion_text(cfg)}",
        "",
        f"**Result: {headline(rec)}.** Thesis (real IRB140, one stiff-armed operator): m_min = {thesis_m_kg:g} kg, "
        f"d_min = {thesis_d_Ns_per_m:g} N·s/m.",
        "",
        "| delay | critical point on m = d/" + f"{cfg.bandwidth_rad_s:g}" + f" | critical d at m = {thesis_m_kg:g} kg | thesis point ({thesis_m_kg:g} kg, {thesis_d_Ns_per_m:g} N·s/m) | unstable trials |",
        "|---|---|---|---|---|",
    ]
    for p in rec.per_delay:
        crit = "none stable" if p.line_critical is None else f"{p.line_critical[0]:g} kg, {p.line_critical[1]:g} N·s/m"
        if p.line_below_grid:
            crit = f"≤ {crit} (whole line stable)"
        thesis = {None: "not in grid", True: "stable", False: "UNSTABLE"}[p.thesis_stable]
        crit_d = fmt(p.thesis_m_critical_d_Ns_per_m, "N·s/m")
        if p.thesis_m_below_grid:
            crit_d = f"≤ {crit_d} (every d stable)"
        lines.append(f"| {p.delay_periods} ({4 * p.delay_periods} ms) | {crit} | {crit_d} | {thesis} | {p.n_unstable} |")
    nominal = next(p for p in rec.per_delay if p.delay_periods == rec.delay_periods)
    lines += ["", "## Where the thesis's choice sits", ""]
    if nominal.line_critical is None:
        lines.append(f"At the nominal delay ({4 * rec.delay_periods} ms) no point of the mass line is stable.")
    else:
        at_least = " at least" if nominal.line_below_grid else ""
        lines.append(f"At the nominal delay ({4 * rec.delay_periods} ms) the thesis's ({thesis_m_kg:g} kg, {thesis_d_Ns_per_m:g} N·s/m) lies{at_least} "
                     f"{thesis_d_Ns_per_m / nominal.line_critical[1]:.3g}x above the critical point of the mass line.")
    lines.append(
        f"The thesis's procedure (m fixed at {thesis_m_kg:g} kg, d lowered until the robot oscillates) gives here a critical d of "
        + ", ".join(f"{fmt(p.thesis_m_critical_d_Ns_per_m, 'N·s/m')}{' or less' if p.thesis_m_below_grid else ''} "
                    f"at {4 * p.delay_periods} ms" for p in rec.per_delay) + "."
    )
    if len(rec.per_delay) > 1:
        lines.append("With the delay, the critical point of the mass line moves: "
                     + ", ".join(f"{'none stable' if p.line_critical is None else format(p.line_critical[1], 'g') + ' N·s/m'}"
                                 f" at {4 * p.delay_periods} ms" for p in rec.per_delay) + ".")
    lines += [
        "",
        "## With the general 2 Hz voluntary band",
        "",
        f"The same thresholds with the band at 2 Hz (Dimeas & Aspragathos 2016) instead of {cfg.thresholds.band_hz:g} Hz: "
        f"{headline(rec_2hz)}; unstable trials per delay "
        + ", ".join(f"{p.n_unstable} at {4 * p.delay_periods} ms" for p in rec_2hz.per_delay)
        + " (against " + ", ".join(str(p.n_unstable) for p in rec.per_delay) + "). Oscillations whose "
        "fundamental lies below 2 Hz, which long delays produce, are invisible to the 2 Hz band.",
    ]
    if rows:
        lines += ["", "## Controller events", "", *controller_events(cfg, rows)]
    return lines


def linear_summary(cfg: StabilityConfig, rec: Recommendation | None, lin: LinearReport,
                   gaps: Sequence[Disagreement]) -> list[str]:
    """The linear analysis beside the simulated sweep: critical points per delay, disagreements, arm damping."""
    a, bw = lin.analysis, cfg.bandwidth_rad_s
    m_fixed, d_thesis = THESIS.stability.m_min_kg, THESIS.stability.d_min_Ns_per_m
    sim = {p.delay_periods: p for p in rec.per_delay} if rec is not None else {}

    def crit(d: float | None, below: bool) -> str:
        return "none ≤ 2000 N·s/m" if d is None else (f"< {d:.3g} N·s/m" if below else f"{d:.3g} N·s/m")

    lines = ["", "## Linear analysis (experiments/stability/linear.py)", "",
             "The same loop linearised about the sweep's pose (MuJoCo plant by finite differences of one physics step, "
             "FT300 100 Hz sample-and-hold, 15 Hz low-pass, exact ZOH admittance, damped least squares, reference delay, "
             "the stiff arm's law), stable when every mode of the 20 ms monodromy matrix decays, for every arm stiffness "
             "of the sweep. Critical dampings by bisection (not limited to the grid); the simulated ones are grid values "
             "(the lowest grid point above which every point is stable).",
             "",
             f"| delay | linear: critical d on m = d/{bw:g} (mode) | simulated | linear: critical d at m = {m_fixed:g} kg | simulated |",
             "|---|---|---|---|---|"]
    for p in a.per_delay:
        s = sim.get(p.delay_periods)
        s_line = "—" if s is None else ("none stable" if s.line_critical is None else f"{s.line_critical[1]:g} N·s/m"
                                        + (" or less" if s.line_below_grid else ""))
        s_fixed = "—" if s is None else (_fmt(s.thesis_m_critical_d_Ns_per_m, "N·s/m") + (" or less" if s.thesis_m_below_grid else ""))
        mode = "" if math.isnan(p.line_freq_Hz) else f" ({p.line_freq_Hz:.1f} Hz, K = {p.line_binding_stiffness_N_per_m:g} N/m)"
        lines.append(f"| {p.delay_periods} ({4 * p.delay_periods} ms) | {crit(p.line_critical_d_Ns_per_m, p.line_below_search)}{mode} "
                     f"| {s_line} | {crit(p.fixed_m_critical_d_Ns_per_m, p.fixed_m_below_search)} | {s_fixed} |")
    lines += ["", f"**Linear: {linear_headline(a)}.**"]
    nominal = next(p for p in a.per_delay if p.delay_periods == a.nominal_delay_periods)
    if nominal.line_critical_d_Ns_per_m is not None and not nominal.line_below_search:
        lines.append(f"At {4 * a.nominal_delay_periods} ms the thesis's ({m_fixed:g} kg, {d_thesis:g} N·s/m) lies "
                     f"{d_thesis / nominal.line_critical_d_Ns_per_m:.2g}x above the linear critical point of the mass line.")
    edge = lin.thesis_edge_delay_periods
    if edge is None:
        lines.append("The thesis's point is stable against the stiffest arm up to a plant delay of 20 periods (80 ms) at least.")
    elif edge == 0:
        lines.append("The thesis's point is unstable against the stiffest arm already without a reference delay.")
    else:
        lines.append(f"The thesis's point is stable against the stiffest arm up to a plant delay of {edge - 1} periods "
                     f"({4 * (edge - 1)} ms) and unstable from {edge} ({4 * edge} ms): that is the delay that makes it the "
                     "edge of the stable region, given this plant.")
    if rec is not None:
        far = [g for g in gaps if not g.near_edge]
        lines += ["", f"Grid points where the simulated verdict differs from the linear one: {len(gaps)} "
                  f"({len(far)} more than one grid step from the linear edge)."]
        for g in gaps:
            lines.append(f"- {4 * g.delay_periods} ms, m = {g.m_kg:g} kg, d = {g.d_Ns_per_m:g} N·s/m: simulated "
                         f"{'stable' if g.simulated_stable else 'unstable'}, linear {'stable' if g.linear_stable else 'unstable'}"
                         f"{' (next to the edge)' if g.near_edge else ''}")
    lines += ["", "### Sensitivity to the operator's arm damping", "",
              f"Critical d on the mass line against the sweep's stiffest arm (K = {max(cfg.arm_stiffness_N_per_m):g} N/m), "
              "for arm damping B = ratio · K:", "",
              "| B/K [s] | " + " | ".join(f"{4 * p.delay_periods} ms" for p in a.per_delay) + " |",
              "|---|" + "---|" * len(a.per_delay)]
    for ratio, row in lin.sensitivity:
        lines.append(f"| {ratio:g}{' (sweep)' if math.isclose(ratio, cfg.arm_damping_ratio_s) else ''} | "
                     + " | ".join("none ≤ 2000" if d is None else f"< {-d:.3g}" if d < 0 else f"{d:.3g}" for d in row)
                     + " |")
    return lines
