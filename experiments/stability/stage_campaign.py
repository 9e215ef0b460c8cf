"""The price and the gain of the stability stages in use: the known-goal campaign with the VAF at two minima
(the thesis's, and the ones the sweep recommends), with and without each stage.

Every configuration (plant delay x minima x stage) runs the known-goal campaign's trials (its geometry, volunteers and trial-to-trial variation;
the trial seeds of the VAF, so every configuration meets the same operators in the same trials: paired). The VAF's
minima set d_min (and m_min = d_min / bandwidth through its mass law); the stages are the controller's
(`experiments.stability.sweep.with_stages`). Per trial: the campaign's metrics, whether the operator's force
oscillated (the sweep's criterion, experiments/stability/oscillation.py, at the 2 Hz voluntary band, over the
trial after the force onset), the share of periods the oscillation stage was tripped, its extra damping, and the
tank's refusals.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from experiments.errors import ExperimentConfigError, check
from experiments.stability.sweep import STAGES, with_stages
from experiments.thesis import THESIS
from sim.fault_tally import COLUMNS as FAULT_COLUMNS
from sim.fault_tally import FaultSummary

MINIMA_THESIS = "thesis"
MINIMA_RECOMMENDED = "recommended"


@dataclass(frozen=True)
class StageCampaignConfig:
    d_min_thesis_Ns_per_m: float = THESIS.stability.d_min_Ns_per_m  # the thesis's d_min (m_min through m = d / 10)
    # the sweep's: its margin times the critical point on the mass line at the longest delay swept (`vaf stability`)
    d_min_recommended_Ns_per_m: float = 200.0
    stages: tuple[str, ...] = STAGES
    delay_periods: tuple[int, ...] = (3, 10)  # plant reference delays [4 ms periods]: the default 12 ms, and 40 ms
    volunteers: int = 10
    reps: int = 5
    seed: int = 1

    def __post_init__(self) -> None:
        for name in ("d_min_thesis_Ns_per_m", "d_min_recommended_Ns_per_m"):
            check.in_range(name, getattr(self, name), 1.0, 399.0, "N·s/m", note="below the VAF's d_max (400)")
        if not self.stages or len(set(self.stages)) != len(self.stages) or not set(self.stages) <= set(STAGES):
            raise ExperimentConfigError(f"stages={self.stages!r} must be a non-empty subset of {', '.join(STAGES)}")
        if not self.delay_periods or len(set(self.delay_periods)) != len(self.delay_periods):
            raise ExperimentConfigError(f"delay_periods={self.delay_periods!r} must be a non-empty list without repeats")
        for i, n in enumerate(self.delay_periods):
            check.integer_in(f"delay_periods[{i}]", n, 0, 50)
        check.integer_in("volunteers", self.volunteers, 1, 1000)
        check.integer_in("reps", self.reps, 1, 100)
        check.integer_in("seed", self.seed, 0, 2**63, hi_open=True)

    def configurations(self) -> tuple[tuple[int, str, str], ...]:
        """(delay, minima, stage) triples, delay first, then minima."""
        return tuple((n, minima, s) for n in self.delay_periods for minima in (MINIMA_THESIS, MINIMA_RECOMMENDED)
                     for s in self.stages)

    def d_min(self, minima: str) -> float:
        return self.d_min_thesis_Ns_per_m if minima == MINIMA_THESIS else self.d_min_recommended_Ns_per_m


class StageJob(NamedTuple):
    delay_periods: int
    minima: str
    stage: str
    volunteer: int
    rep: int
    seed: int
    config: StageCampaignConfig

    @property
    def key(self) -> tuple[int, str, str, int, int]:
        return (self.delay_periods, self.minima, self.stage, self.volunteer, self.rep)


class StageRow(NamedTuple):
    """One line of stage_campaign.csv."""

    delay_periods: int  # plant reference delay [4 ms periods]
    minima: str  # "thesis" | "recommended"
    stage: str
    volunteer: int
    rep: int
    d_min_Ns_per_m: float
    m_min_kg: float
    completion_time_s: float
    position_error_m: float
    reached: bool
    path_length_m: float
    energy_abs_J: float
    impulse_Ns: float
    oscillating: bool  # the operator's force oscillated (the sweep's criterion at the 2 Hz band)
    hf_rms_N: float  # its RMS above 2 Hz after the onset [N]
    tripped_share: float  # share of the trial's periods the oscillation stage was tripped (0 without it)
    d_add_mean_Ns_per_m: float  # mean extra damping of the stage [N·s/m]
    tank_refusals: int  # periods the tank refused a mass increase
    end: str
    fault: str
    seed: int
    controller_fault: str = ""
    controller_fault_t_s: float = math.nan
    fault_periods: int = 0
    held_s: float = 0.0
    axis_qp_failures: int = 0
    joint_qp_failures: int = 0
    speed_guard_periods: int = 0

    @property
    def key(self) -> tuple[int, str, str, int, int]:
        return (self.delay_periods, self.minima, self.stage, self.volunteer, self.rep)

    @property
    def faults(self) -> FaultSummary:
        return FaultSummary(*(getattr(self, name) for name in FAULT_COLUMNS))


def campaign_experiment(cfg: StageCampaignConfig) -> Any:
    from experiments.known_goal.trials import KnownGoalConfig

    return KnownGoalConfig(volunteers=cfg.volunteers, reps=cfg.reps, seed=cfg.seed, techniques=("VAF",))


def jobs(cfg: StageCampaignConfig) -> tuple[StageJob, ...]:
    from experiments.known_goal.trials import trial_seed

    return tuple(StageJob(n, minima, stage, v, r, trial_seed(cfg.seed, v, "VAF", r), cfg)
                 for n, minima, stage in cfg.configurations() for v in range(cfg.volunteers) for r in range(cfg.reps))


def controller_for(cfg: StageCampaignConfig, minima: str, stage: str) -> Any:
    from controller.config import ControllerConfig

    base = ControllerConfig.preset("VAF")
    vaf = dataclasses.replace(base.vaf, d_min_Ns_per_m=cfg.d_min(minima))
    return with_stages(dataclasses.replace(base, vaf=vaf), stage)


class StageLog:
    """Loop hook: the stage reports of every stepping period."""

    def __init__(self) -> None:
        self.tripped = 0
        self.d_add = 0.0
        self.periods = 0
        self.refusals = 0

    def before_period(self, k: int, t_s: float) -> None:
        pass

    def after_period(self, rec: Any) -> None:
        self.periods += 1
        s = rec.step.diag.stages
        if s is not None:
            self.tripped += bool(s.osc_tripped)
            self.d_add += s.d_add_Ns_per_m
            self.refusals = s.tank_refusals


def simulate(job: StageJob) -> StageRow:
    from experiments.known_goal.metrics import MetricsConfig, compute_metrics, onset_index
    from experiments.known_goal.trials import make_task, population_seed, trial_volunteer
    from experiments.stability.oscillation import VOLUNTARY_BAND_HZ, OscillationThresholds, oscillation_index
    from sim.plant import PlantConfig
    from sim.trial import SimConfig, TrialSpec, run_trial

    cfg = job.config
    exp = campaign_experiment(cfg)
    person = trial_volunteer(exp, _population(exp.volunteers, population_seed(exp))[job.volunteer], job.seed)
    controller = controller_for(cfg, job.minima, job.stage)
    stage_log = StageLog()
    sim = SimConfig(plant=PlantConfig(delay_periods=job.delay_periods))
    res = run_trial(TrialSpec(controller, person, make_task(exp), job.seed, sim), (stage_log,))
    log, out = res.log, res.outcome
    mcfg = MetricsConfig()
    m = compute_metrics(log.t_s, log.p_grip, log.f_hand, out.t_end_s, out.end, exp.p_goal_xy_m, mcfg)
    k0 = onset_index(log.f_hand, mcfg.onset_force_N)
    thresholds = OscillationThresholds(band_hz=VOLUNTARY_BAND_HZ)
    f = log.f_meas[k0:]
    if out.end == "fault" or len(f) * 0.004 < thresholds.min_window_s:
        osc, hf = out.end == "fault", math.nan
    else:
        idx = oscillation_index(f, 0.004, thresholds, 0.0)
        osc, hf = bool(idx.oscillating), float(idx.hf_rms_N)
    n = max(stage_log.periods, 1)
    vaf = controller.vaf
    return StageRow(job.delay_periods, job.minima, job.stage, job.volunteer, job.rep, vaf.d_min_Ns_per_m,
                    vaf.d_min_Ns_per_m / vaf.bandwidth_rad_s, m.completion_time_s, m.position_error_m, m.reached,
                    m.path_length_m, m.energy_abs_J, m.impulse_Ns, osc, hf, stage_log.tripped / n, stage_log.d_add / n,
                    stage_log.refusals, out.end, out.fault, job.seed, *res.faults)  # fmt: skip


@functools.lru_cache(maxsize=4)
def _population(n: int, seed: int) -> Any:
    from human_model.population import Population

    return Population(n, seed).volunteers


LABELS = {"none": "no stage", "tank": "tank", "adaptive": "adaptation", "both": "both"}


def render(cfg: StageCampaignConfig, rows: Sequence[StageRow]) -> list[str]:
    """The campaign table (medians with 95 % bootstrap intervals over trials, shares) and the paired differences
    of each stage against no stage at the same minima (volunteer means)."""
    from experiments import paired_stats

    med = paired_stats.median_text

    lines = ["| delay | minima | stage | trials | reached | completion time [s] | final error [cm] | impulse [N·s] | "
             "|work| [J] | force oscillates | periods tripped | mean extra d [N·s/m] | tank refusals (trials) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for n, minima, stage in cfg.configurations():
        sel = [r for r in rows if (r.delay_periods, r.minima, r.stage) == (n, minima, stage)]
        if not sel:
            continue
        rel = [r for r in sel if r.end == "released"]
        label = f"{minima} ({sel[0].m_min_kg:g} kg, {sel[0].d_min_Ns_per_m:g} N·s/m)"
        lines.append(
            f"| {4 * n} ms | {label} | {LABELS[stage]} | {len(sel)} | {100 * np.mean([r.reached for r in sel]):.0f} % | "
            f"{med([r.completion_time_s for r in rel])} | {med([100 * r.position_error_m for r in sel])} | "
            f"{med([r.impulse_Ns for r in rel])} | {med([r.energy_abs_J for r in rel])} | "
            f"{100 * np.mean([r.oscillating for r in sel]):.0f} % | {100 * np.mean([r.tripped_share for r in sel]):.2f} % | "
            f"{np.mean([r.d_add_mean_Ns_per_m for r in sel]):.2f} | {sum(r.tank_refusals > 0 for r in sel)} |")
    lines += ["", "Each stage against no stage at the same minima, paired by volunteer (means of each volunteer's released "
              "trials; bootstrap interval of the mean difference, Wilcoxon):", ""]
    for n in cfg.delay_periods:
        for minima in (MINIMA_THESIS, MINIMA_RECOMMENDED):
            for stage in cfg.stages:
                if stage == "none" or "none" not in cfg.stages:
                    continue
                for metric, unit in (("completion_time_s", "s"), ("impulse_Ns", "N·s")):
                    key_a, key_b = (n, minima, stage), (n, minima, "none")
                    a = _vol_means([r for r in rows if (r.delay_periods, r.minima, r.stage) == key_a and r.end == "released"], metric)
                    b = _vol_means([r for r in rows if (r.delay_periods, r.minima, r.stage) == key_b and r.end == "released"], metric)
                    vols = sorted(set(a) & set(b))
                    if len(vols) < 2:
                        continue
                    d = paired_stats.paired_difference([a[v] for v in vols], [b[v] for v in vols])
                    lines.append(f"- {4 * n} ms, {minima} minima, {LABELS[stage]} − no stage, {metric}: "
                                 f"{d.mean_difference:+.3f} {unit} [{d.mean_ci[0]:+.3f}, {d.mean_ci[1]:+.3f}], "
                                 f"p = {d.p:.2g} (n {d.n})")
    return lines


def _vol_means(rows: Sequence[StageRow], metric: str) -> dict[int, float]:
    by: dict[int, list[float]] = {}
    for r in rows:
        by.setdefault(r.volunteer, []).append(float(getattr(r, metric)))
    return {v: float(np.mean(x)) for v, x in by.items()}
