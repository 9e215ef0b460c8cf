"""Fault campaign: every injected fault kind (sim/fault_injection.py) on a VAF and an IAF-L known-goal trial.

Each trial is the known-goal campaign's repetition 0 of one volunteer, with one fault injected at
`start_s` (2 s: the operator is pushing at ~0.17 m/s then). A `FaultProbe` hook keeps what the
controller reported each period; `assess` turns that into one `FaultRow`:

- detected: the first period in the fault's active window with a controller event of the kind's class
  (diag.faults != 0 for sensor and clock faults; qp_status "fallback_solver_failed" for the axis QP;
  joint_refs_status "failed" for the joint QP); a plant divergence is detected by the loop
  (outcome.fault == "nonfinite_state"). The delay is in periods after the fault's first period.
- held: from detection to the end of the window the controller held (diag.holding); for the axis QP,
  v1 fell back in every such period; for the joint QP, the joint references braked (status "failed");
  for a plant divergence, the loop stopped the trial.
- displacement and peak speed of the grip over the window plus the detection delay, measured (plant
  state) and commanded (forward kinematics of the commanded q_ref: chord speed |p(q_ref[k]) -
  p(q_ref[k-1])| / T); for bias_step (it lasts to the end) that is from its start to its detection.
- recovered: after the window the controller left hold (and any solver fallback) and commanded motion
  again (> 1 mm/s); n/a when the trial ended first, or for bias_step (it never ends).
- The probe also sees the loop's hands-off check after the trial (enabling switch released, sim/loop.py):
  that is where a bias step is detected, so its delay runs from the bias to the operator's release.
- reported: the trial's FaultSummary (or outcome, for a plant divergence) names it.

A row is ok when it was detected, held, reported, and both peak speeds stay within the controller's speed
cap; rows that do not apply (the axis QP of a controller without one) are n/a.
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from controller.config import PRESETS
from experiments.errors import ExperimentConfigError, check
from experiments.sweeps.table_io import format_value
from sim.fault_injection import KINDS, SOLVER_KINDS, FaultSpec
from sim.fault_tally import AXIS_QP_FAILED, COLUMNS as SUMMARY_COLUMNS, JOINT_QP_FAILED, FaultSummary
from sim.loop import LoopOutcome, PeriodRecord
from sim.closed_loop import End, LoopFault

TECHNIQUES = ("VAF", "IAF-L")
CSV_FILE, MD_FILE = "faults.csv", "faults.md"
MOVING_M_S = 1e-3  # commanded speed above which the robot "moves again"
CAP_TOL = 1e-3  # relative tolerance on the speed cap (chord vs. tangent speed, rounding)


@dataclasses.dataclass(frozen=True)
class FaultCampaignConfig:
    """Which trials the fault campaign runs and when it injects."""

    techniques: tuple[str, ...] = TECHNIQUES
    kinds: tuple[str, ...] = KINDS
    volunteer: int = 0  # index into the known-goal campaign's population
    seed: int = 1  # the known-goal campaign's seed (volunteers and trial seeds of its repetition 0)
    start_s: float = 2.0  # fault start after the loop's first period [s]: the operator is moving
    time_limit_s: float = 20.0  # per trial (an unfaulted one takes ~9 s); shorter than the campaign's 60 s

    def __post_init__(self) -> None:
        if not self.techniques or any(t not in PRESETS for t in self.techniques):
            raise ExperimentConfigError(f"techniques={self.techniques!r} must be a non-empty list of {', '.join(PRESETS)}")
        if not self.kinds or any(k not in KINDS for k in self.kinds):
            raise ExperimentConfigError(f"kinds={self.kinds!r} must be a non-empty list of {', '.join(KINDS)}")
        check.integer_in("volunteer", self.volunteer, 0, 999)
        check.integer_in("seed", self.seed, 0, 2**63, hi_open=True)  # fits an int64 column
        check.in_range("time_limit_s", self.time_limit_s, 0, 600, "s", lo_open=True)
        check.non_negative("start_s", self.start_s, "s")
        check.less("start_s", self.start_s, "time_limit_s", self.time_limit_s, "s")


class FaultJob(NamedTuple):
    """One trial of the fault campaign (small: it is pickled to a worker)."""

    kind: str
    technique: str
    config: FaultCampaignConfig

    @property
    def key(self) -> tuple[str, str]:
        return (self.kind, self.technique)


class FaultRow(NamedTuple):
    """What one injected fault did (columns of faults.csv, then the FaultSummary's)."""

    kind: str
    technique: str
    applicable: bool  # False: the controller has nothing to inject into (the axis QP of an IAF)
    detected: bool
    delay_periods: int  # detection delay after the fault's first period; -1 if not detected
    held: bool
    disp_mm: float  # measured grip displacement over the assessed window [mm]
    peak_speed_m_s: float  # measured peak grip speed over the assessed window [m/s]
    ref_disp_mm: float  # commanded (FK of q_ref) displacement over the assessed window [mm]
    ref_peak_speed_m_s: float  # commanded chord speed, peak over the assessed window [m/s]
    recovered: str  # "yes" | "no" | "n/a" (the trial ended first, or the fault never ends)
    recovery_periods: int  # periods after the window until the robot moved again; -1 if not
    end: str  # outcome.end, with the loop's fault: e.g. "released", "fault:nonfinite_state"
    reported: bool  # the FaultSummary (or the outcome) names the fault
    within_cap: bool  # both peak speeds within the controller's speed cap
    ok: bool  # applicable and detected, held, reported and within the cap
    faults: FaultSummary

    @staticmethod
    def columns() -> tuple[str, ...]:
        return (*FaultRow._fields[:-1], *SUMMARY_COLUMNS)

    def cells(self) -> list[str]:
        return [format_value(v) for v in (*self[:-1], *self.faults)]

    @property
    def key(self) -> tuple[str, str]:
        return (self.kind, self.technique)


class ProbeLog(NamedTuple):
    """Per-period arrays a FaultProbe kept."""

    faults: np.ndarray  # (n,) int, diag.faults
    holding: np.ndarray  # (n,) bool
    qp_status: tuple[str, ...]  # (n,)
    joint_refs_status: tuple[str, ...]  # (n,)
    p_grip: np.ndarray  # (n, 3) measured at the period's start [m]
    v_grip: np.ndarray  # (n, 3) [m/s]
    q_rad: np.ndarray  # (n, 6) measured at the period's start
    q_ref_rad: np.ndarray  # (n, 6) commanded in the period (reference for the next)
    v_ref_m_s: np.ndarray  # (n,) |diag.v_ref_m_s|


class FaultProbe:
    """Loop hook: keeps what a fault report needs from every period."""

    def __init__(self) -> None:
        self._rows: list[tuple] = []

    def before_period(self, k: int, t_s: float) -> None:
        pass

    def after_period(self, rec: PeriodRecord) -> None:
        d = rec.step.diag
        self._rows.append((
            int(d.faults), bool(d.holding), d.law.qp_status, d.limits.joint_refs_status,
            np.array(rec.plant.p_world_grip, dtype=float), np.array(rec.plant.v_world_grip, dtype=float),
            np.array(rec.plant.q_rad, dtype=float), np.array(rec.step.command.q_ref_rad, dtype=float),
            float(np.linalg.norm(d.v_ref_m_s)),
        ))  # fmt: skip

    def after_hands_off(self, rec: PeriodRecord) -> None:
        """The loop's hands-off check after the trial (where a bias step is found) is probed like the trial."""
        self.after_period(rec)

    def log(self) -> ProbeLog:
        if not self._rows:
            z = np.zeros((0, 3))
            return ProbeLog(np.zeros(0, int), np.zeros(0, bool), (), (), z, z, np.zeros((0, 6)), np.zeros((0, 6)), np.zeros(0))
        c = list(zip(*self._rows))
        return ProbeLog(
            np.asarray(c[0], dtype=int), np.asarray(c[1], dtype=bool), tuple(c[2]), tuple(c[3]),
            np.asarray(c[4]), np.asarray(c[5]), np.asarray(c[6]), np.asarray(c[7]), np.asarray(c[8], dtype=float),
        )  # fmt: skip


# --- the assessment ------------------------------------------------------------------------------


def applicable(kind: str, controller_cfg: Any) -> bool:
    """False for a fault the controller has nowhere to take: the axis QP of a law without one."""
    if kind == "axis_qp_failure":
        return controller_cfg.admittance.law == "vaf" and controller_cfg.vaf.constraint_qp
    return True


def _event(kind: str, log: ProbeLog, k: int) -> bool:
    """The controller reported this kind's class of event in period k."""
    if kind == "axis_qp_failure":
        return log.qp_status[k] == AXIS_QP_FAILED
    if kind == "joint_qp_failure":
        return log.joint_refs_status[k] == JOINT_QP_FAILED
    return bool(log.faults[k])


def _moving(log: ProbeLog, k: int) -> bool:
    return (
        not log.holding[k]
        and log.qp_status[k] != AXIS_QP_FAILED
        and log.joint_refs_status[k] != JOINT_QP_FAILED
        and log.v_ref_m_s[k] > MOVING_M_S
    )


def assess(
    spec: FaultSpec,
    technique: str,
    controller_cfg: Any,
    outcome: LoopOutcome,
    summary: FaultSummary,
    log: ProbeLog,
    period_s: float,
    grip_position: Callable[[np.ndarray], np.ndarray],
) -> FaultRow:
    """One FaultRow from a trial with `spec` injected (see the module docstring for the definitions)."""
    kind, n, T = spec.kind, len(log.holding), period_s
    k0, k_end = spec.window(T)
    _, k_nominal_end = spec.nominal_window(T)
    ok_kind = applicable(kind, controller_cfg)
    end = outcome.end + (f":{outcome.fault}" if outcome.fault else "")
    if k0 >= n:  # the trial ended before the fault came
        return FaultRow(kind, technique, ok_kind, False, -1, False, *([math.nan] * 4), "n/a", -1, end, False, False,
                        False, summary)  # fmt: skip

    # detection
    k_det = -1
    if kind == "plant_divergence":
        if outcome.fault == LoopFault.NONFINITE_STATE and outcome.periods - 1 >= k0:
            k_det = outcome.periods - 1
    else:
        k_det = next((k for k in range(k0, min(k_end, n)) if _event(kind, log, k)), -1)
    detected = k_det >= 0
    delay = k_det - k0 if detected else -1

    # held from detection to the end of the window (or of the trial)
    if not detected:
        held = False
    elif kind == "plant_divergence":
        held = outcome.end == End.FAULT
    elif kind in SOLVER_KINDS:
        held = all(_event(kind, log, k) for k in range(k_det, min(k_end, n)))
    else:
        held = all(log.holding[k] for k in range(k_det, min(k_end, n)))

    # motion over the assessed window: the nominal window plus the detection delay
    k_last = min(k_nominal_end + max(delay, 0), n) - 1  # last assessed period
    k_state = min(k_last + 1, n - 1)  # measured state after it, if the trial went on
    p = log.p_grip[k0 : k_state + 1]
    disp_mm = 1e3 * float(np.max(np.linalg.norm(p - p[0], axis=1)))
    peak = float(np.max(np.linalg.norm(log.v_grip[k0 : k_state + 1], axis=1)))
    q_before = log.q_ref_rad[k0 - 1] if k0 > 0 else log.q_rad[0]
    p_ref = np.array([grip_position(q) for q in (q_before, *log.q_ref_rad[k0 : k_last + 1])])
    ref_disp_mm = 1e3 * float(np.max(np.linalg.norm(p_ref - p_ref[0], axis=1)))
    ref_peak = float(np.max(np.linalg.norm(np.diff(p_ref, axis=0), axis=1)) / T) if len(p_ref) > 1 else 0.0

    # recovery after the window
    if kind in ("bias_step", "plant_divergence") or k_end >= n:
        recovered, rec_periods = "n/a", -1
    else:
        k_rec = next((k for k in range(k_end, n) if _moving(log, k)), -1)
        recovered, rec_periods = ("yes", k_rec - k_end) if k_rec >= 0 else ("no", -1)

    if kind == "plant_divergence":
        reported = outcome.fault == LoopFault.NONFINITE_STATE
    elif kind == "axis_qp_failure":
        reported = summary.axis_qp_failures > 0
    elif kind == "joint_qp_failure":
        reported = summary.joint_qp_failures > 0
    else:
        reported = bool(summary.controller_fault)
    cap = controller_cfg.safety.speed_max_m_s * (1.0 + CAP_TOL)
    within_cap = peak <= cap and ref_peak <= cap
    ok = ok_kind and detected and held and reported and within_cap
    return FaultRow(kind, technique, ok_kind, detected, delay, held, disp_mm, peak, ref_disp_mm, ref_peak,
                    recovered, rec_periods, end, reported, within_cap, ok, summary)  # fmt: skip


# --- running the trials --------------------------------------------------------------------------


@functools.lru_cache(maxsize=1)
def _kinematics() -> Any:
    from controller.kinematics import Kinematics

    return Kinematics()


def fault_spec(kind: str, cfg: FaultCampaignConfig) -> FaultSpec:
    """The fault injected in a campaign trial: the kind's defaults, at cfg.start_s."""
    return FaultSpec(kind, start_s=cfg.start_s)


def trial_spec(job: FaultJob) -> Any:
    """The sim.trial.TrialSpec of a fault trial: the known-goal campaign's rep 0, with the fault."""
    from experiments.known_goal.campaign import TrialJob, trial_spec as campaign_trial_spec
    from experiments.known_goal.config import CampaignConfig
    from experiments.known_goal.trials import Trial, trial_seed

    cfg = job.config
    # volunteer i depends only on (seed, i): a population of at least the default 10 is the campaign's
    campaign = CampaignConfig().with_experiment(
        seed=cfg.seed, volunteers=max(cfg.volunteer + 1, 10), time_limit_s=cfg.time_limit_s
    )
    trial = Trial(cfg.volunteer, job.technique, 0, 0, trial_seed(cfg.seed, cfg.volunteer, job.technique, 0))
    spec = campaign_trial_spec(TrialJob(trial, campaign))
    return dataclasses.replace(spec, sim=dataclasses.replace(spec.sim, faults=(fault_spec(job.kind, cfg),)))


def simulate_fault(job: FaultJob) -> FaultRow:
    """Run one fault trial and assess it."""
    from sim.trial import run_trial

    spec = trial_spec(job)
    probe = FaultProbe()
    res = run_trial(spec, hooks=(probe,))
    kin = _kinematics()
    return assess(spec.sim.faults[0], job.technique, spec.controller, res.outcome, res.faults, probe.log(),
                  spec.sim.plant.period_s, lambda q: kin.compute(q).p_world_grip)  # fmt: skip


def jobs(cfg: FaultCampaignConfig) -> list[FaultJob]:
    return [FaultJob(kind, t, cfg) for kind in cfg.kinds for t in cfg.techniques]


def run_fault_campaign(cfg: FaultCampaignConfig, workers: int = 1, progress: bool = True) -> tuple[FaultRow, ...]:
    """Every (kind, technique) trial; rows in (kind, technique) order."""
    from tqdm import tqdm

    from experiments.sweeps.executors import run_local

    todo = jobs(cfg)
    done: dict[tuple[str, str], FaultRow] = {}
    bar = tqdm(total=len(todo), desc="fault trials", unit="trial", disable=not progress, dynamic_ncols=True)

    def finished(row: FaultRow) -> None:
        done[row.key] = row
        bar.update(1)

    try:
        run_local(simulate_fault, todo, workers, finished)
    finally:
        bar.close()
    return tuple(done[j.key] for j in todo)


# --- reports -------------------------------------------------------------------------------------


def write_csv(rows: Sequence[FaultRow], path: Path) -> Path:
    with open(path, "w", encoding="utf-8", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(FaultRow.columns())
        w.writerows(r.cells() for r in rows)
    return path


def _yn(value: bool, applies: bool = True) -> str:
    return "n/a" if not applies else "yes" if value else "no"


def markdown_table(rows: Sequence[FaultRow]) -> str:
    head = (
        "| kind | technique | detected | delay [periods] | held | disp. [mm] meas / ref | peak speed [m/s] meas / ref "
        "| recovered (after [periods]) | end | reported | controller fault | at [s] | fault periods | held [s] "
        "| axis QP fails | joint QP fails | speed guard | ok |"
    )
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        a = r.applicable
        s = r.faults
        rec = f"{r.recovered} ({r.recovery_periods})" if r.recovered == "yes" else r.recovered
        t_fault = "" if math.isnan(s.controller_fault_t_s) else f"{s.controller_fault_t_s:.3f}"
        lines.append(
            f"| {r.kind} | {r.technique} | {_yn(r.detected, a)} | {r.delay_periods if r.detected else ''} "
            f"| {_yn(r.held, a)} | {r.disp_mm:.1f} / {r.ref_disp_mm:.1f} | {r.peak_speed_m_s:.3f} / {r.ref_peak_speed_m_s:.3f} "
            f"| {rec} | {r.end} | {_yn(r.reported, a)} | {s.controller_fault or '-'} | {t_fault} | {s.fault_periods} "
            f"| {s.held_s:.3f} | {s.axis_qp_failures} | {s.joint_qp_failures} | {s.speed_guard_periods} | {_yn(r.ok, a)} |"
        )
    return "\n".join(lines)


class Verdict(NamedTuple):
    ok: bool
    line: str
    problems: tuple[str, ...]  # one per failed criterion, naming the (kind, technique) pairs


def verdict(rows: Sequence[FaultRow], speed_cap_m_s: float) -> Verdict:
    """Was every applicable (kind, technique) detected, held within the speed cap and reported?"""
    rows_a = [r for r in rows if r.applicable]
    checks = (
        ("not detected", lambda r: r.detected),
        ("not held", lambda r: r.held),
        (f"above the {speed_cap_m_s:g} m/s cap", lambda r: r.within_cap),
        ("not reported", lambda r: r.reported),
    )
    problems = []
    for label, good in checks:
        bad = [f"{r.kind} ({r.technique})" for r in rows_a if not good(r)]
        if bad:
            problems.append(f"{label}: {', '.join(bad)}")
    n_na = len(rows) - len(rows_a)
    na = f", {n_na} not applicable" if n_na else ""
    not_recovered = [f"{r.kind} ({r.technique})" for r in rows_a if r.recovered == "no"]
    rec = f"; did not recover: {', '.join(not_recovered)}" if not_recovered else ""
    if not problems:
        line = (f"every fault kind was detected, held within the {speed_cap_m_s:g} m/s cap and reported "
                f"({len(rows_a)} trials{na}){rec}")  # fmt: skip
        return Verdict(True, line, ())
    n_ok = sum(r.ok for r in rows_a)
    line = (f"NOT every fault kind was detected, held within the {speed_cap_m_s:g} m/s cap and reported "
            f"({n_ok} of {len(rows_a)} trials ok{na}): " + "; ".join(problems) + rec)  # fmt: skip
    return Verdict(False, line, tuple(problems))


def render_markdown(cfg: FaultCampaignConfig, rows: Sequence[FaultRow], v: Verdict) -> str:
    return "\n".join([
        "# Fault injection: detected, held, reported?",
        "",
        f"One known-goal trial per (fault kind, technique): volunteer {cfg.volunteer} of the campaign with seed "
        f"{cfg.seed}, its repetition-0 seed, time limit {cfg.time_limit_s:g} s, one fault injected at "
        f"{cfg.start_s:g} s after the loop's first period (the operator is pushing then) with the kind's default "
        "size and duration (sim/fault_injection.py).",
        "",
        markdown_table(rows),
        "",
        f"**{v.line}**",
        "",
        "Definitions: detected = first period of the active window with the kind's controller event (diag.faults "
        "for sensor and clock faults, qp_status 'fallback_solver_failed' for the axis QP, joint_refs_status 'failed' "
        "for the joint QP; the loop's 'nonfinite_state' for a plant divergence), delay in 4 ms periods after the "
        "fault's first period; held = from detection to the window's end the controller held (axis QP: v1 fell "
        "back; joint QP: the joints braked; plant: the loop stopped the trial); displacement and peak speed over "
        "the window plus the detection delay (bias_step: from its start, while the operator guides, to its detection "
        "in the hands-off check after the trial, enabling switch released), measured (plant) / commanded (FK of "
        "q_ref, chord speed); recovered = left hold and commanded > 1 mm/s again after the window (periods after "
        "its end), n/a when the trial ended first or the fault lasts; reported = the FaultSummary (or the outcome) "
        "names it; then the FaultSummary columns (sim/fault_tally.py). n/a: the controller has no such part "
        "(an IAF has no axis QP).",
        "",
    ])  # fmt: skip
