"""Tuning the minima of the virtual mass and damping for stability (thesis sec. 4.2; EXPERIMENTS.md §4).

The thesis fixed m_min = 10 kg from the literature, then lowered d with m at that minimum while an
operator moved the robot with a very stiff arm, until the robot oscillated: d_min = 100 N·s/m. Here every
point of a grid (plant delay) x (m) x (d) x (operator arm stiffness K) is one stiff-arm trial on the
simulated plant (servo, reference delay, FT-sensor sampling and the controller's force filter included):
the constant-parameter controller (the IAF preset with (m, d) replaced) and the operator in "stiff_arm"
mode, moving the handle back and forth along x (0.05 m at 0.25 Hz: a peak intended speed of 0.08 m/s, a
third of the controller's 0.25 m/s speed cap, so the cap does not shape the interaction; the arm's impedance
alone drives the stroke: the operator's effort pacing and delayed visual correction are off in this mode) with a co-contracted arm of
stiffness K and damping B = arm_damping_ratio_s · K (default 0.03 s, the least damped arm of the
population: the worst case). Every point uses the same volunteer and the same trial seed (common random
numbers), so points differ only by their parameters.

By default (`tremor = false`) the volunteer's tremor and force noise are off, so only the stroke and the FT
sensor's own noise excite the loop: tremor against a stiff arm is stationary force noise of K x tremor RMS
(~2 N above 1 Hz against 8 kN/m), which a stability test must not take for an oscillation, and which would
only hide the loop's own growth. With `tremor = true` the volunteer's tremor and force noise are kept, and
the felt floor of a sustained oscillation rises with what they give against a still handle
(`noise_floor_N`: sqrt(3) x sqrt((K x tremor RMS)² + force noise²), three axes in quadrature).

A point is unstable when, after `settle_s`, the measured force oscillates (`experiments.stability.oscillation`:
the envelope of the force above the band grows at >= 0.1/s, or a sustained oscillation above the band
exceeds the felt floor max(1 N, 3 x noise_floor_N) without decaying), or the
controller made a safety stop (its latched force limit, which ends the trial as the loop fault
"force_limit"), or held on another fault after `settle_s`, or the loop faulted. Each point runs 20 s
(`duration_s`) and is judged after `settle_s` = 4 s: a growth rate needs a long window, since over the
16 s left a growth of 0.1/s multiplies the oscillation by 5 while the slope of stationary noise scatters by
~0.01/s (over the 3 s a 7 s run left, by ~0.4/s: a slow true instability, m = 10 kg, d = 150 N·s/m at
40 ms, growing at 0.39/s, passed for stable). The band is this task's voluntary band,
1 Hz (4x the 0.25 Hz stroke, above its third harmonic), not the 2 Hz that bounds voluntary motion in general (Dimeas & Aspragathos
2016): with 40 ms of delay the plant oscillates at 1.5-2 Hz (e.g. m = 10 kg, d = 10 N·s/m, K = 4000 N/m:
±50 N at ~1.7 Hz), which a 2 Hz edge cannot see. Each row also carries the 2 Hz index and verdict, so the
literature criterion's map can be compared. (m, d) is stable at a delay when stable for every arm
stiffness swept.

Recommendation, at the nominal delay (the plant's default, 3 periods = 12 ms, if swept; else the smallest
swept): on the VAF's mass law m = d / bandwidth (10 rad/s: the thesis's m = d/10), the critical point is
the lowest grid point of that line above which every line point is stable; the recommended minima are
`margin` times it (default 2: a gain margin of 6 dB on the admittance). The thesis's own procedure is
reported too: with m fixed at 10 kg, the lowest d above which every d is stable.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import zlib
from collections.abc import Hashable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from experiments import geometry
from experiments.errors import ExperimentConfigError, check
from experiments.stability.oscillation import (
    VOLUNTARY_BAND_HZ,
    OscillationIndex,
    OscillationThresholds,
    oscillation_index,
    tremor_force_rms_N,
)
from experiments.thesis import THESIS
from sim.fault_tally import COLUMNS as FAULT_COLUMNS
from sim.fault_tally import FaultSummary

FULL_M_KG = (1.0, 1.5, 2.0, 3.0, 5.0, 7.0, 10.0, 15.0, 20.0, 30.0, 40.0)
FULL_D_NS_PER_M = (10.0, 15.0, 20.0, 30.0, 50.0, 70.0, 100.0, 150.0, 200.0, 300.0, 400.0)
FULL_ARM_STIFFNESS_N_PER_M = (1000.0, 2000.0, 4000.0, 8000.0)
FULL_DELAY_PERIODS = (3, 6, 10)
QUICK = {
    "m_kg": (1.0, 2.0, 5.0, 10.0, 20.0, 40.0),
    "d_Ns_per_m": (10.0, 20.0, 50.0, 100.0, 200.0, 400.0),
    "arm_stiffness_N_per_m": (1000.0, 4000.0),
    "delay_periods": (3, 6),
}
NOMINAL_DELAY_PERIODS = 3  # sim.plant.PlantConfig's default (12 ms)
# the controller's stability stages a sweep can run with (controller/energy_tank.py, controller/oscillation_monitor.py)
STAGES = ("none", "tank", "adaptive", "both")
PERIOD_S = 0.004  # the sweep's control period: sim.plant.PlantConfig's default (a test checks they agree) [s]
TASK_BAND_HZ = 1.0  # voluntary band of the 0.25 Hz stroke (see the module docstring) [Hz]
_POPULATION_STREAM = 2
_TRIAL_STREAM = 4


@dataclass(frozen=True)
class StabilityConfig:
    """The sweep's grid, the stiff-arm task and the classification (defaults: the full run)."""

    m_kg: tuple[float, ...] = FULL_M_KG
    d_Ns_per_m: tuple[float, ...] = FULL_D_NS_PER_M
    arm_stiffness_N_per_m: tuple[float, ...] = FULL_ARM_STIFFNESS_N_PER_M  # co-contracted arm [N/m]
    delay_periods: tuple[int, ...] = FULL_DELAY_PERIODS  # plant reference delay [4 ms periods]
    arm_damping_ratio_s: float = 0.03  # B = ratio·K; population range 0.03-0.07 s (human_model/params.py)
    duration_s: float = 20.0  # stiff-arm interaction per point; >= 20 s resolves a growth of 0.1/s [s]
    settle_s: float = 4.0  # after the stroke's one-cycle fade-in; the index looks at the force after this [s]
    p_start_world_m: tuple[float, float, float] = (0.50, 0.0, 0.45)  # the home grip position
    stroke_axis: tuple[float, float, float] = (1.0, 0.0, 0.0)
    stroke_amplitude_m: float = 0.05  # half-stroke [m]
    stroke_freq_Hz: float = 0.25
    bandwidth_rad_s: float = 10.0  # the VAF's mass law m = d / bandwidth (VafConfig.bandwidth_rad_s)
    margin: float = 2.0  # recommended minima = margin x the critical point
    seed: int = 1
    tremor: bool = False  # keep the volunteer's tremor and force noise (default: off, see the module docstring)
    # the controller's stability stages: "none", "tank" (energy tank), "adaptive" (online oscillation adaptation)
    # or "both", with their default settings
    stages: str = "none"
    thresholds: OscillationThresholds = field(default_factory=lambda: OscillationThresholds(band_hz=TASK_BAND_HZ))

    def __post_init__(self) -> None:
        for name, unit in (("m_kg", "kg"), ("d_Ns_per_m", "N·s/m")):
            for i, value in enumerate(getattr(self, name)):
                check.positive(f"{name}[{i}]", value, unit)
        for i, value in enumerate(self.arm_stiffness_N_per_m):
            check.in_range(f"arm_stiffness_N_per_m[{i}]", value, 0, 10000, "N/m", lo_open=True)
        for i, value in enumerate(self.delay_periods):
            check.integer_in(f"delay_periods[{i}]", value, 0, 50)
        for name in ("m_kg", "d_Ns_per_m", "arm_stiffness_N_per_m", "delay_periods"):  # the grid's axes
            values = getattr(self, name)
            if not values or list(values) != sorted(set(values)):
                raise ExperimentConfigError(f"{name}={values!r} must be a non-empty list, increasing, without repeats")
        check.in_range("arm_damping_ratio_s", self.arm_damping_ratio_s, 0, 0.1, "s")
        check.in_range("duration_s", self.duration_s, 2, 60, "s")
        window_s = max(self.thresholds.min_window_s,  # the index's shortest window, at both bands
                       dataclasses.replace(self.thresholds, band_hz=VOLUNTARY_BAND_HZ).min_window_s)
        if not (math.isfinite(self.settle_s) and 0.0 <= self.settle_s <= self.duration_s - window_s):
            raise ExperimentConfigError(
                f"settle_s={self.settle_s!r} must be in [0, duration_s - {window_s:g}] s (duration_s={self.duration_s!r})"
            )
        check.positive("bandwidth_rad_s", self.bandwidth_rad_s, "rad/s")
        check.positive("stroke_freq_Hz", self.stroke_freq_Hz, "Hz")
        check.in_range("stroke_amplitude_m", self.stroke_amplitude_m, 0, 0.3, "m", lo_open=True)
        check.at_least("margin", self.margin, 1)
        check.integer_in("seed", self.seed, 0, 2**63, hi_open=True)  # fits an int64 column
        check.flag("tremor", self.tremor)
        check.choice("stages", self.stages, STAGES)
        from controller.config import ControllerConfig

        start = self.p_start_world_m
        check.vector("p_start_world_m", start, 3, "m")
        geometry.check_safety_limits("p_start_world_m", list(start), start, ControllerConfig.preset("IAF-L").safety, "the IAF presets")
        geometry.check_grip_point("p_start_world_m", list(start), start)
        if len(line_points(self)) < 2:
            raise ExperimentConfigError(
                f"the m and d grids must share at least 2 points on the line m = d / {self.bandwidth_rad_s:g} rad/s"
            )

    @property
    def nominal_delay_periods(self) -> int:
        """The delay the recommendation is made at."""
        return NOMINAL_DELAY_PERIODS if NOMINAL_DELAY_PERIODS in self.delay_periods else self.delay_periods[0]


def line_points(cfg: StabilityConfig) -> tuple[tuple[float, float], ...]:
    """The grid's (m, d) pairs on the VAF's mass law m = d / bandwidth, by increasing d."""
    return tuple(
        (m, d) for d in cfg.d_Ns_per_m for m in cfg.m_kg if math.isclose(m * cfg.bandwidth_rad_s, d, rel_tol=1e-9)
    )


class StabilityJob(NamedTuple):
    """One point of the sweep (what a worker needs)."""

    delay_periods: int
    m_kg: float
    d_Ns_per_m: float
    arm_stiffness_N_per_m: float
    config: StabilityConfig
    logs_dir: str = ""  # if set, the trial's per-period log is written there (experiments/logs.py)

    @property
    def key(self) -> tuple[int, float, float, float]:
        return (self.delay_periods, self.m_kg, self.d_Ns_per_m, self.arm_stiffness_N_per_m)


class StabilityRow(NamedTuple):
    """One line of stability.csv."""

    delay_periods: int
    m_kg: float
    d_Ns_per_m: float
    arm_stiffness_N_per_m: float
    arm_damping_Ns_per_m: float
    stable: bool
    index: float  # share of the force power above the task's band (OscillationIndex.hf_share; reported only)
    hf_rms_N: float
    growth: float  # RMS above the band, last third / first third of the window
    growth_rate_per_s: float  # slope of ln(envelope above the band) against time (OscillationIndex) [1/s]
    index_2hz: float  # the same share above 2 Hz (the general voluntary band)
    stable_2hz: bool  # the verdict with the 2 Hz band
    safety_stop: bool  # the controller's force stop (latched force limit) ended the trial
    end: str  # "released" | "timeout" | "fault"
    fault: str
    seed: int
    # the controller's events (sim.fault_tally.FaultSummary, same names and order: `faults`)
    controller_fault: str = ""  # the first fault the controller held on ('' if none)
    controller_fault_t_s: float = math.nan  # when it came, since the loop started [s] (nan if none)
    fault_periods: int = 0  # periods the controller held on a fault
    held_s: float = 0.0  # time held on a fault [s]
    axis_qp_failures: int = 0  # periods whose axis QP solve failed
    joint_qp_failures: int = 0  # periods whose joint-reference QP failed
    speed_guard_periods: int = 0  # periods whose joint step the final speed check scaled down

    @property
    def key(self) -> tuple[int, float, float, float]:
        return (self.delay_periods, self.m_kg, self.d_Ns_per_m, self.arm_stiffness_N_per_m)

    @property
    def faults(self) -> FaultSummary:
        return FaultSummary(*(getattr(self, name) for name in FAULT_COLUMNS))


def jobs(cfg: StabilityConfig) -> tuple[StabilityJob, ...]:
    return tuple(
        StabilityJob(n, m, d, k, cfg)
        for n in cfg.delay_periods
        for m in cfg.m_kg
        for d in cfg.d_Ns_per_m
        for k in cfg.arm_stiffness_N_per_m
    )


def trial_seed(cfg: StabilityConfig) -> int:
    """The one trial seed of every point (common random numbers)."""
    ss = np.random.SeedSequence([cfg.seed, _TRIAL_STREAM, zlib.crc32(b"stability")])
    return int(ss.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))


@functools.lru_cache(maxsize=4)
def _volunteer(seed: int) -> Any:
    from human_model.population import Population

    pop_seed = int(np.random.SeedSequence([seed, _POPULATION_STREAM]).generate_state(1, dtype=np.uint32)[0])
    return Population(1, pop_seed).volunteers[0]


def stiff_volunteer(cfg: StabilityConfig, arm_stiffness_N_per_m: float) -> Any:
    """The sweep's volunteer with a co-contracted arm of stiffness K and damping ratio·K; without tremor and
    force noise unless cfg.tremor (they would only add stationary noise to the loop the sweep tests)."""
    k = arm_stiffness_N_per_m
    noise = {} if cfg.tremor else {"tremor_amp_m": 0.0, "force_noise_N": 0.0}
    return dataclasses.replace(
        _volunteer(cfg.seed),
        arm_stiffness_N_per_m=k,
        cocontraction_stiffness_N_per_m=k,
        arm_damping_Ns_per_m=cfg.arm_damping_ratio_s * k,
        **noise,
    )


def noise_floor_N(volunteer: Any) -> float:
    """The RMS force the volunteer's stationary noise gives against a still handle (0 without tremor and noise)."""
    return tremor_force_rms_N(volunteer.cocontraction_stiffness_N_per_m, volunteer.tremor_amp_m, volunteer.force_noise_N)


def constant_controller(m_kg: float, d_Ns_per_m: float, stages: str = "none") -> Any:
    """The IAF preset's controller with the constant admittance (m, d) in the horizontal plane, and the stability
    stages `stages` (STAGES) switched on."""
    from controller.config import ControllerConfig

    base = ControllerConfig.preset("IAF-L")
    cfg = dataclasses.replace(base, admittance=dataclasses.replace(base.admittance, m_kg=m_kg, d_Ns_per_m=d_Ns_per_m))
    return with_stages(cfg, stages)


def with_stages(cfg: Any, stages: str) -> Any:
    """`cfg` (a ControllerConfig) with the tank and/or the oscillation adaptation on, as `stages` names."""
    tank = stages in ("tank", "both")
    adaptive = stages in ("adaptive", "both")
    return dataclasses.replace(cfg, tank=dataclasses.replace(cfg.tank, enabled=tank),
                               oscillation=dataclasses.replace(cfg.oscillation, enabled=adaptive))


def log_name(job: StabilityJob) -> str:
    """File name of a point's per-period log, e.g. delay3_m10.0_d100.0_k8000.0.parquet (exact values: no two grid
    points share a name)."""
    return f"delay{job.delay_periods}_m{job.m_kg!r}_d{job.d_Ns_per_m!r}_k{job.arm_stiffness_N_per_m!r}.parquet"


def simulate_point(job: StabilityJob) -> StabilityRow:
    """One stiff-arm trial and its classification."""
    cfg = job.config
    meta = {"experiment": "stability", "delay_periods": job.delay_periods, "m_kg": job.m_kg,
            "d_Ns_per_m": job.d_Ns_per_m, "arm_stiffness_N_per_m": job.arm_stiffness_N_per_m}
    log_path = str(Path(job.logs_dir) / log_name(job)) if job.logs_dir else ""
    trial = stiff_arm_trial(cfg, constant_controller(job.m_kg, job.d_Ns_per_m, cfg.stages), cfg.p_start_world_m,
                            job.delay_periods, job.arm_stiffness_N_per_m, log_path, meta)
    return StabilityRow(job.delay_periods, job.m_kg, job.d_Ns_per_m, job.arm_stiffness_N_per_m, *trial.verdict,
                        *trial.faults)


LOCKSTEP_TRIALS = 16  # points stepped together (sim/lockstep.py): their MjData stay in a core's L2 cache


def lockstep_key(job: Any) -> Hashable:
    """What the points of one lockstep share: the sweep (task, seed, volunteer) and the plant delay (a StabilityJob's,
    or any job with their `config`, `delay_periods` and `logs_dir`: the law sweep's)."""
    return (job.config, job.delay_periods, job.logs_dir)


def simulate_points(batch: tuple[StabilityJob, ...]) -> tuple[StabilityRow, ...]:
    """The points of one `lockstep_key`, stepped together where sim.lockstep can (the sweep's quiet stiff arm,
    no trial logs to write), else one after another; the rows are `simulate_point`'s either way."""
    from sim.lockstep import run_lockstep, unsupported

    cfg = batch[0].config
    specs = [stiff_arm_spec(cfg, constant_controller(j.m_kg, j.d_Ns_per_m, cfg.stages), cfg.p_start_world_m,
                            j.delay_periods, j.arm_stiffness_N_per_m) for j in batch]
    if len(batch) == 1 or batch[0].logs_dir or unsupported(specs):
        return tuple(simulate_point(job) for job in batch)
    rows = []
    for job, spec, res in zip(batch, specs, run_lockstep(specs)):
        trial = classify(cfg, spec, res)
        rows.append(StabilityRow(job.delay_periods, job.m_kg, job.d_Ns_per_m, job.arm_stiffness_N_per_m,
                                 *trial.verdict, *trial.faults))
    return tuple(rows)


class Verdict(NamedTuple):
    """A stiff-arm trial's classification: the StabilityRow's columns after the point's key, before the faults."""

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


class StiffArmTrial(NamedTuple):
    """What `stiff_arm_trial` gives: the verdict, the controller's events and the trial's log (sim.trial.TrialLog)."""

    verdict: Verdict
    faults: FaultSummary
    log: Any
    window: np.ndarray  # (n,) bool: the log's periods after settle_s, the ones the index judges


def stiff_arm_spec(cfg: StabilityConfig, controller: Any, goal_world_m: Sequence[float], delay_periods: int,
                   arm_stiffness_N_per_m: float) -> Any:
    """The sim.trial.TrialSpec of one stiff-arm trial of `cfg`'s task with any controller configuration (a
    ControllerConfig) and goal (the controller's; the stiff-arm operator ignores it)."""
    from human_model.task import Task
    from sim.plant import PlantConfig
    from sim.trial import SimConfig, TrialSpec

    task = Task(
        p_start_world=cfg.p_start_world_m,
        p_goal_world=tuple(goal_world_m),
        time_limit_s=cfg.duration_s,
        mode="stiff_arm",
        stiff_arm_amplitude_m=cfg.stroke_amplitude_m,
        stiff_arm_freq_Hz=cfg.stroke_freq_Hz,
        stiff_arm_axis=cfg.stroke_axis,
    )
    sim = SimConfig(plant=PlantConfig(delay_periods=delay_periods))
    return TrialSpec(controller, stiff_volunteer(cfg, arm_stiffness_N_per_m), task, trial_seed(cfg), sim)


def stiff_arm_trial(cfg: StabilityConfig, controller: Any, goal_world_m: Sequence[float], delay_periods: int,
                    arm_stiffness_N_per_m: float, log_path: str = "", log_meta: dict | None = None) -> StiffArmTrial:
    """One stiff-arm trial (`stiff_arm_spec`), classified as the sweep classifies its points. If `log_path` is
    set, the trial's per-period log is written there with `log_meta` (then its seed and how it ended) as its
    metadata (experiments/logs.py)."""
    from sim.trial import run_trial

    spec = stiff_arm_spec(cfg, controller, goal_world_m, delay_periods, arm_stiffness_N_per_m)
    hooks = ()
    if log_path:
        from experiments.logs import LogRecorder

        hooks = (LogRecorder(),)
    res = run_trial(spec, hooks)
    if log_path:
        from experiments import logs

        outcome = res.outcome
        meta = {**(log_meta or {}), "seed": spec.seed, "end": outcome.end, "fault": outcome.fault,
                "t_end_s": outcome.t_end_s}
        logs.write(Path(log_path), hooks[0], meta)
    return classify(cfg, spec, res)


def classify(cfg: StabilityConfig, spec: Any, res: Any) -> StiffArmTrial:
    """A stiff-arm trial's verdict from its sim.trial.TrialResult `res` (module docstring)."""
    log, outcome, volunteer = res.log, res.outcome, spec.volunteer
    window = log.t_s >= cfg.settle_s
    dt_s = spec.sim.plant.period_s
    # The controller's force stop is latched and ends the trial as the loop fault "force_limit", at any time
    # (also before settle_s, where the window would see nothing). A hold on any other fault after settle_s
    # leaves a force record the index cannot judge. Both, like every loop fault, count as unstable.
    safety_stop = outcome.end == "fault" and outcome.fault == "force_limit"
    held = bool(np.any(log.holding[window]))
    broke = outcome.end == "fault" or held
    if outcome.end == "fault":  # the loop stopped early: nothing to analyse, and unstable anyway
        idx = idx_2hz = OscillationIndex(math.nan, math.nan, math.nan, math.nan, False)
    else:
        floor_N = noise_floor_N(volunteer)
        idx = oscillation_index(log.f_meas[window], dt_s, cfg.thresholds, floor_N)
        thresholds_2hz = dataclasses.replace(cfg.thresholds, band_hz=VOLUNTARY_BAND_HZ)
        idx_2hz = oscillation_index(log.f_meas[window], dt_s, thresholds_2hz, floor_N)
    verdict = Verdict(
        cfg.arm_damping_ratio_s * volunteer.cocontraction_stiffness_N_per_m,  # B = ratio·K (stiff_volunteer)
        not (idx.oscillating or broke),
        idx.hf_share,
        idx.hf_rms_N,
        idx.growth,
        idx.growth_rate_per_s,
        idx_2hz.hf_share,
        not (idx_2hz.oscillating or broke),
        safety_stop,
        outcome.end,
        outcome.fault,
        spec.seed,
    )
    return StiffArmTrial(verdict, res.faults, log, window)


# --- the stable region and the recommendation ---------------------------------------------------


class DelayResult(NamedTuple):
    """The stable region at one plant delay."""

    delay_periods: int
    line_critical: tuple[float, float] | None  # (m, d) on m = d/bandwidth; None: the whole line is unstable
    line_below_grid: bool  # every line point is stable: the true critical point lies below the grid
    thesis_m_critical_d_Ns_per_m: float | None  # thesis procedure at m = 10 kg (None: not in the grid, or never stable)
    thesis_m_below_grid: bool  # every d at m = 10 kg is stable: the true critical d lies below the grid
    thesis_stable: bool | None  # (10 kg, 100 N·s/m), None if not in the grid
    n_unstable: int  # unstable rows (points x arm stiffnesses)


class Recommendation(NamedTuple):
    delay_periods: int  # the nominal delay it is made at
    margin: float
    m_min_kg: float | None  # None: no stable point on the line
    d_min_Ns_per_m: float | None
    per_delay: tuple[DelayResult, ...]


def stable_points(rows: Sequence[StabilityRow], delay_periods: int) -> dict[tuple[float, float], bool]:
    """(m, d) -> stable for every arm stiffness swept, at one delay."""
    out: dict[tuple[float, float], bool] = {}
    for r in rows:
        if r.delay_periods == delay_periods:
            out[(r.m_kg, r.d_Ns_per_m)] = out.get((r.m_kg, r.d_Ns_per_m), True) and r.stable
    return out


def lowest_stable_run(points: Sequence[tuple[float, float]], stable: dict[tuple[float, float], bool]) -> int | None:
    """Index of the first of `points` (ordered by increasing d) from which all are stable; None if the last is not."""
    first = None
    for i in range(len(points) - 1, -1, -1):
        if not stable[points[i]]:
            break
        first = i
    return first


def analyse(cfg: StabilityConfig, rows: Sequence[StabilityRow]) -> Recommendation:
    """The stable region per delay and the recommended minima at the nominal delay."""
    line = line_points(cfg)
    column = [(THESIS.stability.m_min_kg, d) for d in cfg.d_Ns_per_m] if THESIS.stability.m_min_kg in cfg.m_kg else []
    per_delay = []
    for n in cfg.delay_periods:
        stable = stable_points(rows, n)
        i = lowest_stable_run(line, stable)
        j = lowest_stable_run(column, stable) if column else None
        per_delay.append(
            DelayResult(
                n,
                None if i is None else line[i],
                i == 0,
                None if j is None else column[j][1],
                j == 0,
                stable.get((THESIS.stability.m_min_kg, THESIS.stability.d_min_Ns_per_m)),
                sum(not r.stable for r in rows if r.delay_periods == n),
            )
        )
    nominal = next(p for p in per_delay if p.delay_periods == cfg.nominal_delay_periods)
    if nominal.line_critical is None:
        m_min = d_min = None
    else:
        m_min, d_min = (cfg.margin * x for x in nominal.line_critical)
    return Recommendation(cfg.nominal_delay_periods, cfg.margin, m_min, d_min, tuple(per_delay))


CRITERION = (
    "unstable = after settle_s the measured force (the controller's filtered force in the world frame, 3 axes), "
    "high-passed at {band:g} Hz (4th-order Butterworth, zero phase), either grows: the least-squares slope of "
    "ln(its RMS envelope over {window:g} s windows every {hop:g} s, 1/band left out at each end) >= {rate:g}/s "
    "with the envelope ending above {floor:g} N; or oscillates sustainedly: its RMS >= max({rms:g} N, "
    "{factor:g} x the RMS force the operator's stationary tremor and force noise give against a still handle) AND "
    "its RMS over the last third / first third >= {growth:g}; or the controller made a safety stop (its latched "
    "force limit ends the trial as a loop fault) or held on another fault after settle_s; or the loop faulted. "
    "The share of force power above the band (column index) is reported but does not decide. {tremor} "
    "(m, d) is stable at a delay when stable for every arm stiffness swept. The columns index_2hz and stable_2hz "
    "apply the same thresholds with the band at 2 Hz."
)


def criterion_text(cfg: StabilityConfig) -> str:
    t = cfg.thresholds
    tremor = ("The volunteer's tremor and force noise are on." if cfg.tremor else
              "The volunteer's tremor and force noise are off (only the stroke and the FT sensor's noise excite the "
              "loop), so the floor is the first term.")
    return CRITERION.format(band=t.band_hz, window=t.envelope_window_s, hop=t.envelope_hop_s,
                            rate=t.growth_rate_min_per_s, floor=t.growth_floor_N, rms=t.rms_min_N,
                            factor=t.tremor_factor, growth=t.growth_min, tremor=tremor)
