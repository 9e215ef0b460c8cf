"""The stability sweep's minima for each variable law: the damping floor d_min each law needs against a stiff arm.

`vaf stability` (experiments/stability/sweep.py) finds the minima of a constant (m, d). The variable laws
(controller.config.PRESETS: VAF, VAF-tensor, VAF-intent, VA-accel, VA-dforce) move m and d during a stroke, each
in its own way, between a floor `vaf.d_min_Ns_per_m` and `vaf.d_max_Ns_per_m` (400 N·s/m), with m = d / 10 rad/s
(VA-dforce: a constant 25 kg). So each may become unstable at a different floor. Here every point of a grid
(law) x (floor) x (plant delay) x (arm stiffness K) is one trial of the constant sweep's stiff-arm task
(`sweep.stiff_arm_trial`: the same volunteer, stroke, seed and classification, 1 Hz index and 2 Hz index, safety
stops, holds and faults) with the law's preset and `vaf.d_min_Ns_per_m` = the floor (d_max stays 400: every
floor is below it). The controller's goal lies `goal_distance_m` (0.3 m) from the start along the stroke axis, so
the VAF family's easy axis v1 lies along the stroke and the forward strokes meet d_min: the worst case (the
stiff-arm operator ignores the goal; the intent laws too). Beside the laws, the constant law on the VAF's mass
line, "IAF-line" (m = floor / 10, d = floor: `sweep.constant_controller`), runs in the same sweep, so its
critical floor is the constant sweep's critical point on the mass line for exactly this grid, seed and task.

Analysis per law and delay (`analyse`), with the constant sweep's semantics (`sweep.lowest_stable_run`): a
floor is stable when stable for every arm stiffness swept; the critical floor is the lowest grid floor from which
every higher grid floor is stable (None: the highest is not); the recommended floor is `margin` x the critical
floor at the nominal delay (3 periods if swept). Also: whether the thesis's floor (100 N·s/m) is stable, the
number of unstable points, and from the rows how the law used its range (the smallest and mean d over the judged
window, the share of periods at the floor, the largest one-period step of d).

Outputs (`write_outputs`): laws.csv (one row per point), laws.md (the table and a few sentences from the
numbers), laws.json, laws.png (stable/unstable per floor, one row per law, a panel per delay).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from experiments.errors import ExperimentConfigError, check
from experiments.stability import sweep
from experiments.stability.oscillation import OscillationThresholds, envelope
from experiments.stability.sweep import (
    FULL_ARM_STIFFNESS_N_PER_M,
    FULL_D_NS_PER_M,
    FULL_DELAY_PERIODS,
    NOMINAL_DELAY_PERIODS,
    PERIOD_S,
    QUICK as CONSTANT_QUICK,
    TASK_BAND_HZ,
    StabilityConfig,
)
from experiments.thesis import THESIS
from sim.fault_tally import COLUMNS as FAULT_COLUMNS
from sim.fault_tally import FaultSummary

DEFAULT_LAWS = ("VAF", "VAF-tensor", "VAF-intent", "VA-accel", "VA-dforce")
REFERENCE = "IAF-line"  # the constant law on the VAF's mass line, run beside the laws
D_MAX_NS_PER_M = 400.0  # controller.config.VafConfig's d_max_Ns_per_m (a test checks they agree)
BANDWIDTH_RAD_S = 10.0  # the VAF's mass law m = d / bandwidth (VafConfig.bandwidth_rad_s; a test checks)
# d counts as at the floor within this share of the range above it (the VAF's ellipsoid gives d_min only at c = 1)
AT_FLOOR_TOL = 0.01
# a step of d: a change by at least this share of the law's range in one period
STEP_SHARE = 0.25
# an unstable point of a law that steps d, quiet (the force above the band below the felt floor) at least this share
# of the time: bursts at the law's steps, not a continuous oscillation
QUIET_SHARE_BURSTS = 0.5
FULL_FLOOR_NS_PER_M = tuple(d for d in FULL_D_NS_PER_M if d < D_MAX_NS_PER_M)
QUICK = {
    "floor_Ns_per_m": tuple(d for d in CONSTANT_QUICK["d_Ns_per_m"] if d < D_MAX_NS_PER_M),
    "arm_stiffness_N_per_m": CONSTANT_QUICK["arm_stiffness_N_per_m"],
    "delay_periods": CONSTANT_QUICK["delay_periods"],
}
CSV_FILE, MD_FILE, JSON_FILE, MAP_FILE = "laws.csv", "laws.md", "laws.json", "laws.png"
# the fields a LawSweepConfig shares with StabilityConfig (the stiff-arm task and the classification)
SHARED = ("arm_stiffness_N_per_m", "delay_periods", "arm_damping_ratio_s", "duration_s", "settle_s", "p_start_world_m",
          "stroke_axis", "stroke_amplitude_m", "stroke_freq_Hz", "margin", "seed", "tremor", "stages", "thresholds")


@functools.lru_cache(maxsize=1)
def variable_laws() -> tuple[str, ...]:
    """The presets whose law is not constant (controller.config.PRESETS without the IAF ones)."""
    from controller.config import PRESETS, ControllerConfig

    return tuple(p for p in PRESETS if ControllerConfig.preset(p).admittance.law != "constant")


@dataclass(frozen=True)
class LawSweepConfig:
    """The laws, the floor grid, and the stiff-arm task and classification shared with StabilityConfig (same names,
    same defaults, validated by it: `stability`)."""

    laws: tuple[str, ...] = DEFAULT_LAWS  # variable-law presets (controller.config.PRESETS); IAF-line always runs too
    floor_Ns_per_m: tuple[float, ...] = FULL_FLOOR_NS_PER_M  # vaf.d_min_Ns_per_m, each < d_max (400) [N·s/m]
    goal_distance_m: float = 0.3  # the controller's goal: this far from the start along the stroke axis [m]
    arm_stiffness_N_per_m: tuple[float, ...] = FULL_ARM_STIFFNESS_N_PER_M  # co-contracted arm [N/m]
    delay_periods: tuple[int, ...] = FULL_DELAY_PERIODS  # plant reference delay [4 ms periods]
    arm_damping_ratio_s: float = 0.03  # B = ratio·K
    duration_s: float = 20.0  # stiff-arm interaction per point [s]
    settle_s: float = 4.0  # the index looks at the force after this [s]
    p_start_world_m: tuple[float, float, float] = (0.50, 0.0, 0.45)
    stroke_axis: tuple[float, float, float] = (1.0, 0.0, 0.0)
    stroke_amplitude_m: float = 0.05  # half-stroke [m]
    stroke_freq_Hz: float = 0.25
    margin: float = 2.0  # recommended floor = margin x the critical floor at the nominal delay
    seed: int = 1
    tremor: bool = False  # keep the volunteer's tremor and force noise
    stages: str = "none"  # the controller's stability stages (sweep.STAGES)
    thresholds: OscillationThresholds = field(default_factory=lambda: OscillationThresholds(band_hz=TASK_BAND_HZ))

    def __post_init__(self) -> None:
        if not isinstance(self.laws, tuple) or not self.laws or len(set(self.laws)) != len(self.laws):
            raise ExperimentConfigError(f"laws={self.laws!r} must be a non-empty list without repeats")
        valid = variable_laws()
        for i, law in enumerate(self.laws):
            check.choice(f"laws[{i}]", law, valid,
                         note=f"(a variable law of controller.config.PRESETS; the constant IAF presets are not, and "
                              f"the constant law {REFERENCE} always runs beside the laws)")
        for i, value in enumerate(self.floor_Ns_per_m):
            check.in_range(f"floor_Ns_per_m[{i}]", value, 0, D_MAX_NS_PER_M, "N·s/m", lo_open=True, hi_open=True,
                           note="(the floor vaf.d_min_Ns_per_m must stay below the laws' d_max)")
        floors = self.floor_Ns_per_m
        if not floors or list(floors) != sorted(set(floors)):
            raise ExperimentConfigError(f"floor_Ns_per_m={floors!r} must be a non-empty list, increasing, without repeats")
        self.stability()  # the shared fields, validated as the constant sweep validates them
        from controller.config import ControllerConfig

        goal_radius_m = ControllerConfig.preset("VAF").vaf.goal_radius_m
        lo = round(self.stroke_amplitude_m + goal_radius_m, 9)
        check.in_range("goal_distance_m", self.goal_distance_m, lo, 1.0, "m", lo_open=True,
                       note=f"(beyond the stroke's end and the VAF's goal radius {goal_radius_m:g} m: the grip never reaches it)")
        from controller.errors import ConfigError

        for i, law in enumerate(self.laws):  # e.g. VAF-tensor refuses the energy tank
            try:
                law_controller(law, floors[0], self.stages)
            except ConfigError as exc:
                raise ExperimentConfigError(f"laws[{i}]={law!r} with stages={self.stages!r}: {exc}") from None

    def stability(self) -> StabilityConfig:
        """The constant sweep's configuration of the same stiff-arm task and classification."""
        return StabilityConfig(**{name: getattr(self, name) for name in SHARED})

    @property
    def all_laws(self) -> tuple[str, ...]:
        """The reference IAF-line, then the laws."""
        return (REFERENCE, *self.laws)

    @property
    def nominal_delay_periods(self) -> int:
        return NOMINAL_DELAY_PERIODS if NOMINAL_DELAY_PERIODS in self.delay_periods else self.delay_periods[0]

    @property
    def goal_world_m(self) -> tuple[float, float, float]:
        """The controller's goal: `goal_distance_m` from the start along the stroke axis."""
        axis = np.asarray(self.stroke_axis, float)
        goal = np.asarray(self.p_start_world_m, float) + self.goal_distance_m * axis / np.linalg.norm(axis)
        return tuple(float(x) for x in goal)  # type: ignore[return-value]


def law_controller(law: str, floor_Ns_per_m: float, stages: str = "none") -> Any:
    """The ControllerConfig of a point: the law's preset with vaf.d_min_Ns_per_m = the floor (d_max unchanged; an
    intent law's nominal d_0 raised to the floor if below it), or for IAF-line the constant law (floor / 10 kg,
    floor N·s/m); with the stability stages `stages` on."""
    if law == REFERENCE:
        return sweep.constant_controller(floor_Ns_per_m / BANDWIDTH_RAD_S, floor_Ns_per_m, stages)
    from controller.config import ControllerConfig

    base = ControllerConfig.preset(law)
    intent = dataclasses.replace(base.intent, d_0_Ns_per_m=max(base.intent.d_0_Ns_per_m, floor_Ns_per_m))
    cfg = dataclasses.replace(base, vaf=dataclasses.replace(base.vaf, d_min_Ns_per_m=floor_Ns_per_m), intent=intent)
    return sweep.with_stages(cfg, stages)


class LawJob(NamedTuple):
    law: str
    floor_Ns_per_m: float
    delay_periods: int
    arm_stiffness_N_per_m: float
    config: LawSweepConfig
    logs_dir: str = ""  # if set, the trial's per-period log is written there (experiments/logs.py)

    @property
    def key(self) -> tuple[str, float, int, float]:
        return (self.law, self.floor_Ns_per_m, self.delay_periods, self.arm_stiffness_N_per_m)


class LawRow(NamedTuple):
    """One line of laws.csv: the point, the constant sweep's verdict columns, how the law used its range, the events."""

    law: str
    floor_Ns_per_m: float
    delay_periods: int
    arm_stiffness_N_per_m: float
    # sweep.Verdict (StabilityRow's columns of the same names)
    arm_damping_Ns_per_m: float
    stable: bool
    index: float
    hf_rms_N: float
    growth: float
    growth_rate_per_s: float
    index_2hz: float
    stable_2hz: bool
    safety_stop: bool
    end: str
    fault: str
    seed: int
    # the horizontal m and d over the judged window (after settle_s; nan if it is empty)
    d_min_seen_Ns_per_m: float
    d_mean_Ns_per_m: float
    d_max_seen_Ns_per_m: float
    m_min_seen_kg: float
    m_max_seen_kg: float
    at_floor_share: float  # share of the window's periods with d at the floor (within AT_FLOOR_TOL of the range)
    d_step_max_Ns_per_m: float  # the largest change of d from one period to the next
    # share of the judged window's envelope (0.5 s RMS of the force above the band) below the felt floor (`quiet_share`)
    quiet_share: float
    # the controller's events (sim.fault_tally.FaultSummary)
    controller_fault: str = ""
    controller_fault_t_s: float = math.nan
    fault_periods: int = 0
    held_s: float = 0.0
    axis_qp_failures: int = 0
    joint_qp_failures: int = 0
    speed_guard_periods: int = 0

    @property
    def key(self) -> tuple[str, float, int, float]:
        return (self.law, self.floor_Ns_per_m, self.delay_periods, self.arm_stiffness_N_per_m)

    @property
    def faults(self) -> FaultSummary:
        return FaultSummary(*(getattr(self, name) for name in FAULT_COLUMNS))


def jobs(cfg: LawSweepConfig) -> tuple[LawJob, ...]:
    return tuple(
        LawJob(law, floor, n, k, cfg)
        for law in cfg.all_laws
        for n in cfg.delay_periods
        for floor in cfg.floor_Ns_per_m
        for k in cfg.arm_stiffness_N_per_m
    )


def log_name(job: LawJob) -> str:
    """File name of a point's per-period log, e.g. VAF_floor100.0_delay3_k8000.0.parquet."""
    return f"{job.law}_floor{job.floor_Ns_per_m!r}_delay{job.delay_periods}_k{job.arm_stiffness_N_per_m!r}.parquet"


def simulate_point(job: LawJob) -> LawRow:
    """One stiff-arm trial of a law at a floor, classified as the constant sweep classifies its points."""
    cfg = job.config
    meta = {"experiment": "stability_laws", "law": job.law, "floor_Ns_per_m": job.floor_Ns_per_m,
            "delay_periods": job.delay_periods, "arm_stiffness_N_per_m": job.arm_stiffness_N_per_m}
    log_path = str(Path(job.logs_dir) / log_name(job)) if job.logs_dir else ""
    trial = sweep.stiff_arm_trial(cfg.stability(), law_controller(job.law, job.floor_Ns_per_m, cfg.stages),
                                  cfg.goal_world_m, job.delay_periods, job.arm_stiffness_N_per_m, log_path, meta)
    return _row(job, trial)


def simulate_points(batch: tuple[LawJob, ...]) -> tuple[LawRow, ...]:
    """The points of one `sweep.lockstep_key` stepped together where sim.lockstep can (sweep.simulate_points), else one
    after another; the rows are `simulate_point`'s either way."""
    from sim.lockstep import run_lockstep, unsupported

    cfg = batch[0].config
    stability = cfg.stability()
    specs = [sweep.stiff_arm_spec(stability, law_controller(j.law, j.floor_Ns_per_m, cfg.stages), cfg.goal_world_m,
                                  j.delay_periods, j.arm_stiffness_N_per_m) for j in batch]
    if len(batch) == 1 or batch[0].logs_dir or unsupported(specs):
        return tuple(simulate_point(job) for job in batch)
    results = run_lockstep(specs)
    return tuple(_row(job, sweep.classify(stability, spec, res)) for job, spec, res in zip(batch, specs, results))


def _row(job: LawJob, trial: sweep.StiffArmTrial) -> LawRow:
    """A point's row from its classified trial: the verdict, what the law did with d and m after settling, faults."""
    cfg = job.config
    d, m = trial.log.d_xy[trial.window], trial.log.m_xy[trial.window]
    if d.size:
        span = D_MAX_NS_PER_M - job.floor_Ns_per_m
        quiet = quiet_share(trial.log.f_meas[trial.window], sweep.PERIOD_S, cfg.thresholds, felt_floor_N(cfg, job))
        used = (float(d.min()), float(d.mean()), float(d.max()), float(m.min()), float(m.max()),
                float(np.mean(d <= job.floor_Ns_per_m + AT_FLOOR_TOL * span)),
                float(np.max(np.abs(np.diff(d)))) if d.size > 1 else 0.0, quiet)
    else:
        used = (math.nan,) * 8
    return LawRow(job.law, job.floor_Ns_per_m, job.delay_periods, job.arm_stiffness_N_per_m, *trial.verdict, *used,
                  *trial.faults)


def felt_floor_N(cfg: LawSweepConfig, job: LawJob) -> float:
    """The criterion's felt floor of a sustained oscillation at this point (OscillationThresholds)."""
    th = cfg.thresholds
    noise = sweep.noise_floor_N(sweep.stiff_volunteer(cfg.stability(), job.arm_stiffness_N_per_m)) if cfg.tremor else 0.0
    return max(th.rms_min_N, th.tremor_factor * noise)


def quiet_share(f_N: np.ndarray, dt_s: float, thresholds: OscillationThresholds, floor_N: float) -> float:
    """Share of the envelope (the sliding RMS of the force above thresholds.band_hz, oscillation.envelope) below
    floor_N: 0 for an oscillation that never stops, near 1 for a force that is quiet but for short bursts."""
    from scipy import signal

    f = np.asarray(f_N, dtype=float)
    f = f[:, None] if f.ndim == 1 else f
    if len(f) < 64:
        return math.nan
    sos = signal.butter(4, thresholds.band_hz, btype="highpass", fs=1.0 / dt_s, output="sos")
    hf_sq = np.sum(signal.sosfiltfilt(sos, f, axis=0) ** 2, axis=1)
    _, env = envelope(hf_sq, dt_s, thresholds)
    return float(np.mean(env < floor_N)) if env.size else math.nan


# --- the analysis -----------------------------------------------------------------------------------


class LawDelayResult(NamedTuple):
    """One law at one plant delay."""

    law: str
    delay_periods: int
    critical_floor_Ns_per_m: float | None  # lowest grid floor from which every higher one is stable; None: none is
    below_grid: bool  # every floor is stable: the true critical floor lies below the grid
    thesis_floor_stable: bool | None  # the thesis's 100 N·s/m (None: not in the grid)
    n_unstable: int  # unstable points (floors x arm stiffnesses)
    n_points: int


class LawRecommendation(NamedTuple):
    law: str
    delay_periods: int  # the nominal delay it is made at
    margin: float
    floor_Ns_per_m: float | None  # margin x the critical floor (None: no stable floor at the nominal delay)
    usable: bool  # below d_max: a floor the law can take
    per_delay: tuple[LawDelayResult, ...]


def stable_floors(rows: Sequence[LawRow], law: str, delay_periods: int) -> dict[float, bool]:
    """floor -> stable for every arm stiffness swept, for one law at one delay."""
    out: dict[float, bool] = {}
    for r in rows:
        if r.law == law and r.delay_periods == delay_periods:
            out[r.floor_Ns_per_m] = out.get(r.floor_Ns_per_m, True) and r.stable
    return out


def analyse(cfg: LawSweepConfig, rows: Sequence[LawRow]) -> tuple[LawRecommendation, ...]:
    """Per law (IAF-line first): the critical floor per delay and the recommended floor at the nominal delay."""
    floors = cfg.floor_Ns_per_m
    points = [(f, f) for f in floors]  # lowest_stable_run walks (m, d) keys by increasing d: here a floor keys itself
    thesis_d = THESIS.stability.d_min_Ns_per_m
    out = []
    for law in cfg.all_laws:
        per_delay = []
        for n in cfg.delay_periods:
            by_floor = stable_floors(rows, law, n)
            stable = {(f, f): by_floor[f] for f in floors}
            i = sweep.lowest_stable_run(points, stable)
            mine = [r for r in rows if r.law == law and r.delay_periods == n]
            per_delay.append(LawDelayResult(law, n, None if i is None else floors[i], i == 0, by_floor.get(thesis_d),
                                            sum(not r.stable for r in mine), len(mine)))
        nominal = next(p for p in per_delay if p.delay_periods == cfg.nominal_delay_periods)
        rec = None if nominal.critical_floor_Ns_per_m is None else cfg.margin * nominal.critical_floor_Ns_per_m
        usable = rec is not None and (law == REFERENCE or rec < D_MAX_NS_PER_M)
        out.append(LawRecommendation(law, cfg.nominal_delay_periods, cfg.margin, rec, usable, tuple(per_delay)))
    return tuple(out)


def bursts(r: LawRow) -> bool:
    """An unstable point whose force above the band comes in bursts: the law stepped d (by STEP_SHARE of its range
    or more in one period) and the force was quiet at least QUIET_SHARE_BURSTS of the time; the loop did not break."""
    return (r.law != REFERENCE and not r.stable and r.end != "fault" and not r.safety_stop and r.fault_periods == 0
            and stepped(r) and r.quiet_share >= QUIET_SHARE_BURSTS)


def stepped(r: LawRow) -> bool:
    """The law changed d by STEP_SHARE of its range (d_max - floor) or more in one period."""
    return r.d_step_max_Ns_per_m >= STEP_SHARE * (D_MAX_NS_PER_M - r.floor_Ns_per_m)


def bursts_excused(rows: Sequence[LawRow]) -> list[LawRow]:
    """The rows with the bursts at the law's own steps (`bursts`) counted as stable: what stays unstable oscillates
    continuously (or the loop broke). The constant reference's verdicts stay (its d steps only with a stage on)."""
    return [r._replace(stable=True) if bursts(r) else r for r in rows]


def with_2hz_band(rows: Sequence[LawRow]) -> list[LawRow]:
    """The rows with the 2 Hz band's verdict as theirs (the literature criterion's analysis)."""
    return [r._replace(stable=r.stable_2hz) for r in rows]


class LawUse(NamedTuple):
    """How a law used its range at one delay, over every floor and arm stiffness (medians of the rows)."""

    at_floor_share: float
    d_mean_Ns_per_m: float
    d_step_max_Ns_per_m: float


def law_use(rows: Sequence[LawRow], law: str, delay_periods: int | None = None) -> LawUse:
    mine = [r for r in rows if r.law == law and (delay_periods is None or r.delay_periods == delay_periods)]

    def median(name: str) -> float:
        values = [getattr(r, name) for r in mine if not math.isnan(getattr(r, name))]
        return float(np.median(values)) if values else math.nan

    return LawUse(median("at_floor_share"), median("d_mean_Ns_per_m"), median("d_step_max_Ns_per_m"))


# --- outputs ----------------------------------------------------------------------------------------


def _ms(n: int) -> str:
    return f"{n * PERIOD_S * 1e3:g} ms"


def _critical(p: LawDelayResult) -> str:
    if p.critical_floor_Ns_per_m is None:
        return "none stable"
    return f"≤ {p.critical_floor_Ns_per_m:g} (all stable)" if p.below_grid else f"{p.critical_floor_Ns_per_m:g}"


def _recommended(cfg: LawSweepConfig, p: LawDelayResult) -> str:
    if p.critical_floor_Ns_per_m is None:
        return "—"
    r = cfg.margin * p.critical_floor_Ns_per_m
    text = f"≤ {r:g}" if p.below_grid else f"{r:g}"
    return text + (" (≥ d_max)" if p.law != REFERENCE and r >= D_MAX_NS_PER_M else "")


def render(cfg: LawSweepConfig, rows: Sequence[LawRow], recs: Sequence[LawRecommendation],
           recs_2hz: Sequence[LawRecommendation]) -> str:
    """laws.md: the table law x delay, how each law used its range, and sentences generated from the numbers."""
    thesis_d = THESIS.stability.d_min_Ns_per_m
    lines = [
        "# Damping floors for stability, per variable law",
        "",
        f"Stiff-arm sweep (experiments/stability/law_sweep.py): laws {', '.join(cfg.all_laws)} x floor vaf.d_min "
        f"∈ {list(cfg.floor_Ns_per_m)} N·s/m (d_max {D_MAX_NS_PER_M:g}) x arm stiffness K ∈ "
        f"{list(cfg.arm_stiffness_N_per_m)} N/m (B = {cfg.arm_damping_ratio_s:g} s · K) x plant delay ∈ "
        f"{list(cfg.delay_periods)} periods of 4 ms = {len(rows)} trials of {cfg.duration_s:g} s "
        f"({cfg.stroke_amplitude_m:g} m strokes at {cfg.stroke_freq_Hz:g} Hz along {list(cfg.stroke_axis)}; the "
        f"controller's goal {cfg.goal_distance_m:g} m ahead along the stroke). {REFERENCE} is the constant law "
        f"m = floor / {BANDWIDTH_RAD_S:g}, d = floor (the constant sweep's mass line).",
        "",
        f"Critical floor: the lowest grid floor from which every higher grid floor is stable for every arm stiffness "
        f"('≤ x (all stable)': the whole grid is stable; 'none stable': not even the highest floor). Recommended: "
        f"{cfg.margin:g} x the critical floor ('≥ d_max': not a floor the law can take). Criterion: the constant "
        f"sweep's ({cfg.thresholds.band_hz:g} Hz band; see laws.json). The last three columns describe how the law "
        "used its range over the judged window (after settle_s): medians over the floors and arm stiffnesses.",
        "",
        f"| law | delay | critical floor [N·s/m] | recommended ({cfg.margin:g}x) [N·s/m] | thesis floor {thesis_d:g} stable? "
        f"| unstable points | share of periods at the floor | mean d [N·s/m] | largest step of d in a period [N·s/m] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for rec in recs:
        for p in rec.per_delay:
            use = law_use(rows, rec.law, p.delay_periods)
            thesis = {None: "not in grid", True: "stable", False: "UNSTABLE"}[p.thesis_floor_stable]
            nominal = " (nominal)" if p.delay_periods == rec.delay_periods else ""
            top = math.inf if p.critical_floor_Ns_per_m is None else p.critical_floor_Ns_per_m
            reached = rec.law == REFERENCE or any(
                r.at_floor_share > 0.0 for r in rows
                if (r.law, r.delay_periods) == (rec.law, p.delay_periods) and r.floor_Ns_per_m <= top)
            untested = "" if reached else " (floor never reached: untested)"
            lines.append(f"| {rec.law} | {p.delay_periods} ({_ms(p.delay_periods)}){nominal} | {_critical(p)}{untested} | "
                         f"{_recommended(cfg, p)}{untested} | {thesis} | {p.n_unstable} / {p.n_points} | "
                         f"{use.at_floor_share:.0%} | {use.d_mean_Ns_per_m:.0f} | {use.d_step_max_Ns_per_m:.0f} |")
    lines += ["", "## What the numbers say", "", *sentences(cfg, rows, recs, recs_2hz), ""]
    lines += ["## With the 2 Hz band", "",
              "The same rows judged with the 2 Hz band (the general edge of voluntary motion) instead of "
              f"{cfg.thresholds.band_hz:g} Hz: critical floor per delay",
              "", "| law | " + " | ".join(_ms(n) for n in cfg.delay_periods) + " |",
              "|---|" + "---|" * len(cfg.delay_periods)]
    for rec in recs_2hz:
        lines.append(f"| {rec.law} | " + " | ".join(_critical(p) for p in rec.per_delay) + " |")
    recs_bursts = analyse(cfg, bursts_excused(rows))
    lines += ["", "## Bursts at the law's own steps, or a continuous oscillation?", "",
              "A variable law may step d (the VAF family at the stroke's reversals: v1 follows the motion, so d jumps "
              "between d_back and the floor), and a step of the admittance against a stiff arm rings. quiet_share is "
              "the share of the judged window in which the force above the band (its 0.5 s RMS) stays below the felt "
              f"floor: a law that stepped d and was quiet at least {QUIET_SHARE_BURSTS:.0%} of the time rang in bursts "
              "at its steps; a loop oscillating on its own is never quiet. The same rows with such bursts counted as "
              "stable (a constant law never steps d: its verdicts stay):", "",
              "| law | " + " | ".join(_ms(n) for n in cfg.delay_periods)
              + " | unstable points that are bursts | median quiet share of the unstable points |",
              "|---|" + "---|" * (len(cfg.delay_periods) + 2)]
    for rec in recs_bursts:
        bad = [r for r in rows if r.law == rec.law and not r.stable]
        quiet = [r.quiet_share for r in bad if not math.isnan(r.quiet_share)]
        lines.append(f"| {rec.law} | " + " | ".join(_critical(p) for p in rec.per_delay)
                     + f" | {sum(map(bursts, bad))} / {len(bad)} | " + (f"{float(np.median(quiet)):.0%}" if quiet else "–") + " |")
    lines += ["", f"Figure: {MAP_FILE}. Table: {CSV_FILE}. Numbers and configuration: {JSON_FILE}.", ""]
    return "\n".join(lines)


def sentences(cfg: LawSweepConfig, rows: Sequence[LawRow], recs: Sequence[LawRecommendation],
              recs_2hz: Sequence[LawRecommendation]) -> list[str]:
    """A few sentences generated from the numbers: each law against IAF-line, the thesis's floor, the delay's
    effect, laws that never reach their floor, and where the 2 Hz band disagrees."""
    n0 = cfg.nominal_delay_periods
    thesis_d = THESIS.stability.d_min_Ns_per_m
    ref = next(r for r in recs if r.law == REFERENCE)

    def crit(rec: LawRecommendation, n: int) -> LawDelayResult:
        return next(p for p in rec.per_delay if p.delay_periods == n)

    def value(p: LawDelayResult) -> float:  # for ordering: 'none stable' above every floor, 'all stable' below
        return math.inf if p.critical_floor_Ns_per_m is None else p.critical_floor_Ns_per_m - (0.5 if p.below_grid else 0.0)

    def said(p: LawDelayResult) -> str:
        if p.critical_floor_Ns_per_m is None:
            return "none stable"
        return f"≤ {p.critical_floor_Ns_per_m:g} N·s/m (all stable)" if p.below_grid else f"{p.critical_floor_Ns_per_m:g} N·s/m"

    out = []
    r0 = crit(ref, n0)
    higher = [r.law for r in recs if r.law != REFERENCE and value(crit(r, n0)) > value(r0)]
    same = [r.law for r in recs if r.law != REFERENCE and value(crit(r, n0)) == value(r0)]
    lower = [r.law for r in recs if r.law != REFERENCE and value(crit(r, n0)) < value(r0)]
    parts = []
    if higher:
        parts.append(f"higher for {', '.join(f'{law} ({said(crit(_rec(recs, law), n0))})' for law in higher)}")
    if same:
        parts.append(f"the same for {', '.join(same)}")
    if lower:
        parts.append(f"lower for {', '.join(f'{law} ({said(crit(_rec(recs, law), n0))})' for law in lower)}")
    out.append(f"- At the nominal delay ({_ms(n0)}) the constant {REFERENCE}'s critical floor is {said(r0)}; "
               f"the variable laws' is {'; '.join(parts) or 'not compared (no variable law swept)'}.")
    if thesis_d in cfg.floor_Ns_per_m:
        for n in cfg.delay_periods:
            bad = [r.law for r in recs if crit(r, n).thesis_floor_stable is False]
            out.append(f"- The thesis's floor {thesis_d:g} N·s/m at {_ms(n)}: "
                       + (f"unstable for {', '.join(bad)}" if bad else "stable for every law") + ".")
    if len(cfg.delay_periods) > 1:
        moved = [r for r in recs if len({value(p) for p in r.per_delay}) > 1]
        for rec in moved:
            out.append(f"- {rec.law}: the critical floor moves with the delay: "
                       + ", ".join(f"{said(p)} at {_ms(p.delay_periods)}" for p in rec.per_delay) + ".")
        still = [r.law for r in recs if r not in moved]
        if still:
            out.append(f"- The delays swept ({', '.join(_ms(n) for n in cfg.delay_periods)}) do not move the critical "
                       f"floor of {', '.join(still)}.")
    line = {(r.floor_Ns_per_m, r.delay_periods, r.arm_stiffness_N_per_m): r for r in rows if r.law == REFERENCE}
    for rec in recs:
        if rec.law == REFERENCE:
            continue
        pairs = [(r, line[(r.floor_Ns_per_m, r.delay_periods, r.arm_stiffness_N_per_m)]) for r in rows
                 if r.law == rec.law and not r.stable and (r.floor_Ns_per_m, r.delay_periods, r.arm_stiffness_N_per_m) in line]
        pairs = [(r, c) for r, c in pairs if c.stable and not math.isnan(r.hf_rms_N) and c.hf_rms_N > 0]
        if pairs:
            law_rms = float(np.median([r.hf_rms_N for r, _ in pairs]))
            line_rms = float(np.median([c.hf_rms_N for _, c in pairs]))
            ratio = float(np.median([r.hf_rms_N / c.hf_rms_N for r, c in pairs]))
            out.append(f"- Where {REFERENCE} is stable but {rec.law} is not ({len(pairs)} points), {rec.law}'s force above "
                       f"the band is a median {ratio:.2g}x {REFERENCE}'s at the same floor, delay and arm stiffness "
                       f"({law_rms:.2g} N against {line_rms:.2g} N): what rings there is the law's own variation of m "
                       "and d, not the damping of the floor.")
    unusable = [r.law for r in recs if r.law != REFERENCE and r.floor_Ns_per_m is not None and not r.usable]
    none = [r.law for r in recs if r.floor_Ns_per_m is None]
    if unusable:
        out.append(f"- {', '.join(unusable)}: {cfg.margin:g} x the critical floor is at or above d_max "
                   f"({D_MAX_NS_PER_M:g} N·s/m): no floor gives that margin.")
    if none:
        out.append(f"- {', '.join(none)}: no floor of the grid is stable at {_ms(n0)}: no recommendation.")
    for rec in recs:
        if rec.law == REFERENCE:
            continue
        mine = [r for r in rows if r.law == rec.law]
        never = [f for f in cfg.floor_Ns_per_m
                 if all(r.at_floor_share == 0.0 for r in mine if r.floor_Ns_per_m == f)]
        if never and never[0] == cfg.floor_Ns_per_m[0]:
            top = next((f for f in cfg.floor_Ns_per_m if f not in never), None)
            run_end = never[-1] if top is None else max(f for f in never if f < top)
            lowest_d = min((r.d_min_seen_Ns_per_m for r in mine if r.floor_Ns_per_m <= run_end
                            and not math.isnan(r.d_min_seen_Ns_per_m)), default=math.nan)
            out.append(f"- {rec.law} never reaches floors up to {run_end:g} N·s/m in any trial (its d stays at or above "
                       f"{lowest_d:.0f} N·s/m there): for those floors its verdict tests the law's own excursions, "
                       "not the floor.")
    steppy = [r.law for r in recs if r.law != REFERENCE
              and np.mean([stepped(x) for x in rows if x.law == r.law] or [0.0]) > 0.5]
    if steppy:
        out.append(f"- d jumps by {STEP_SHARE:.0%} of its range (d_max - floor) or more from one period to the next with "
                   + ", ".join(f"{law} (median largest step {law_use(rows, law).d_step_max_Ns_per_m:.0f} N·s/m)"
                               for law in steppy)
                   + ": a step of the admittance against a stiff arm rings the force above the band, which the "
                   f"criterion counts as an oscillation once it is sustained at ≥ {cfg.thresholds.rms_min_N:g} N "
                   "(compare hf_rms_N and d_step_max_Ns_per_m in the table).")
    differ = [r.law for r, r2 in zip(recs, recs_2hz)
              if [value(p) for p in r.per_delay] != [value(p) for p in r2.per_delay]]
    if differ:
        out.append(f"- With the 2 Hz band the critical floors differ for {', '.join(differ)} (table below).")
    return out


def _rec(recs: Sequence[LawRecommendation], law: str) -> LawRecommendation:
    return next(r for r in recs if r.law == law)


def _per_delay_json(rec: LawRecommendation) -> list[dict]:
    return [{"delay_periods": p.delay_periods, "delay_ms": round(p.delay_periods * PERIOD_S * 1e3, 6),
             "critical_floor_Ns_per_m": p.critical_floor_Ns_per_m, "critical_floor_below_grid": p.below_grid,
             "thesis_floor_stable": p.thesis_floor_stable, "unstable_points": p.n_unstable, "points": p.n_points}
            for p in rec.per_delay]


def write_json(cfg: LawSweepConfig, rows: Sequence[LawRow], recs: Sequence[LawRecommendation],
               recs_2hz: Sequence[LawRecommendation], path: Path) -> None:
    from controller.config import to_dict

    data: dict = {"laws": {}, "reference": REFERENCE, "margin": cfg.margin, "nominal_delay_periods": cfg.nominal_delay_periods,
                  "d_max_Ns_per_m": D_MAX_NS_PER_M, "thesis_floor_Ns_per_m": THESIS.stability.d_min_Ns_per_m,
                  "goal_world_m": list(cfg.goal_world_m)}
    recs_bursts = analyse(cfg, bursts_excused(rows))
    for rec, rec2, rec_g in zip(recs, recs_2hz, recs_bursts):
        use = law_use(rows, rec.law)
        data["laws"][rec.law] = {
            "recommended_floor_Ns_per_m": rec.floor_Ns_per_m,
            "recommended_usable": rec.usable,
            "per_delay": _per_delay_json(rec),
            "with_2hz_band": {"recommended_floor_Ns_per_m": rec2.floor_Ns_per_m, "per_delay": _per_delay_json(rec2)},
            "bursts_excused": {"recommended_floor_Ns_per_m": rec_g.floor_Ns_per_m, "per_delay": _per_delay_json(rec_g)},
            "use": {"median_at_floor_share": use.at_floor_share, "median_d_mean_Ns_per_m": use.d_mean_Ns_per_m,
                    "median_d_step_max_Ns_per_m": use.d_step_max_Ns_per_m},
        }
    data["criterion"] = sweep.criterion_text(cfg.stability()).replace(
        "(m, d) is stable at a delay", "A law's floor is stable at a delay")
    data["config"] = to_dict(cfg)
    path.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")


def plot_map(cfg: LawSweepConfig, rows: Sequence[LawRow], recs: Sequence[LawRecommendation], path: Path) -> Path:
    """A panel per delay: floors on x, a row per law; each (law, floor) coloured by the lowest arm stiffness that
    made it unstable (open green circle: stable for every K); the critical floor marked with a bar."""
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    stiffness = cfg.arm_stiffness_N_per_m
    colours = ["tab:red", "tab:orange", "gold", "tab:olive", "tab:cyan", "tab:purple"]
    laws = cfg.all_laws
    n = len(cfg.delay_periods)
    fig = Figure(figsize=(4.0 * n + 2.0, 0.45 * len(laws) + 1.8), layout="constrained")
    axes = [fig.add_subplot(1, n, i + 1) for i in range(n)]
    for ax, delay in zip(axes, cfg.delay_periods):
        for y, law in enumerate(laws):
            for floor in cfg.floor_Ns_per_m:
                unstable = [r.arm_stiffness_N_per_m for r in rows
                            if (r.law, r.delay_periods, r.floor_Ns_per_m) == (law, delay, floor) and not r.stable]
                if unstable:
                    ax.scatter(floor, y, marker="x", s=40, color=colours[stiffness.index(min(unstable)) % len(colours)])
                else:
                    ax.scatter(floor, y, marker="o", s=40, facecolors="none", edgecolors="tab:green")
            p = next(p for p in _rec(recs, law).per_delay if p.delay_periods == delay)
            if p.critical_floor_Ns_per_m is not None:  # dashed: the whole grid is stable (the edge lies below it)
                ax.plot([p.critical_floor_Ns_per_m] * 2, [y - 0.35, y + 0.35], "k--" if p.below_grid else "k-", lw=1.5)
        ax.axvline(THESIS.stability.d_min_Ns_per_m, color="tab:blue", ls=":", lw=1)
        ax.set_xscale("log")
        ax.set_xlim(min(cfg.floor_Ns_per_m) / 1.3, max(cfg.floor_Ns_per_m) * 1.3)
        ax.set_xticks(cfg.floor_Ns_per_m, [f"{f:g}" for f in cfg.floor_Ns_per_m], fontsize=7)
        ax.set_xticks([], minor=True)
        ax.set_ylim(len(laws) - 0.5, -0.5)
        ax.set_yticks(range(len(laws)), laws if ax is axes[0] else [""] * len(laws))
        ax.set_xlabel("damping floor vaf.d_min [N·s/m]")
        ax.set_title(f"delay {delay} periods ({_ms(delay)})")
        ax.grid(alpha=0.3, which="both", axis="x")
    handles = [Line2D([], [], marker="o", ls="", mfc="none", mec="tab:green", label="stable, every arm stiffness")]
    handles += [Line2D([], [], marker="x", ls="", color=colours[j % len(colours)], label=f"unstable from K = {k:g} N/m")
                for j, k in enumerate(stiffness)]
    handles += [Line2D([], [], ls="-", color="k", label="critical floor (dashed: all floors stable)"),
                Line2D([], [], ls=":", color="tab:blue", label=f"thesis floor {THESIS.stability.d_min_Ns_per_m:g} N·s/m")]
    fig.legend(handles=handles, loc="outside right center", fontsize=8)
    fig.suptitle("stable damping floors per law against a stiff arm")
    fig.savefig(path, dpi=120)
    return path


def write_outputs(cfg: LawSweepConfig, rows: Sequence[LawRow], out_dir: Path) -> tuple[LawRecommendation, ...]:
    """laws.md, laws.json and laws.png from the rows (laws.csv is the sweep's table); the analysis."""
    recs = analyse(cfg, rows)
    recs_2hz = analyse(cfg, with_2hz_band(rows))
    (out_dir / MD_FILE).write_text(render(cfg, rows, recs, recs_2hz), encoding="utf-8")
    write_json(cfg, rows, recs, recs_2hz, out_dir / JSON_FILE)
    plot_map(cfg, rows, recs, out_dir / MAP_FILE)
    return recs


def headline(recs: Sequence[LawRecommendation]) -> str:
    def one(r: LawRecommendation) -> str:
        if r.floor_Ns_per_m is None:
            return f"{r.law} none stable"
        p = next(p for p in r.per_delay if p.delay_periods == r.delay_periods)
        return f"{r.law} {'≤ ' if p.below_grid else ''}{r.floor_Ns_per_m:g}{'' if r.usable else ' (≥ d_max)'}"

    return (f"recommended floors ({recs[0].margin:g} x critical, delay {recs[0].delay_periods} periods) [N·s/m]: "
            + ", ".join(one(r) for r in recs))


def run(cfg: LawSweepConfig, out_dir: Path, workers: int = 1, backend: str = "local", address: str | None = None,
        progress: bool = True, save_logs: bool = False) -> tuple[Any, tuple[LawRecommendation, ...]]:
    """The sweep into out_dir (resumed if it holds the same configuration) and its outputs: (SweepRun, analysis)."""
    import tomli_w

    from controller.config import to_dict
    from experiments.sweeps.executors import Batching, run_sweep

    todo = jobs(cfg)
    if save_logs:
        from experiments.logs import LOGS_DIR

        (out_dir / LOGS_DIR).mkdir(parents=True, exist_ok=True)
        todo = tuple(job._replace(logs_dir=str(out_dir / LOGS_DIR)) for job in todo)
    result = run_sweep(todo, simulate_point, LawRow, out_dir / CSV_FILE, tomli_w.dumps(to_dict(cfg)), workers,
                       backend, address, progress=progress,
                       batch=Batching(simulate_points, sweep.lockstep_key, sweep.LOCKSTEP_TRIALS))
    return result, write_outputs(cfg, result.rows, out_dir)

