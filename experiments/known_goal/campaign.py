"""Run a known-goal campaign: trials in worker processes, each result made durable at once, resumable.

The parent process is the only writer. For every finished trial it appends the trial's series to
series.csv, then its row to trials.csv (flushed and fsynced): a row in trials.csv means the trial is
complete. On start, the folder's files are read back, a partial last line or series without a row is
dropped, and only the missing trials run (both files are `sweeps.table.ResumableTable`s, series.csv
the companion of trials.csv: `CampaignTables`). When every trial is done both files are rewritten in
trial-list order, so the result does not depend on the worker count or on interruptions.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

from tqdm import tqdm

from experiments.known_goal.config import CampaignConfig
from experiments.errors import ExperimentConfigError, ResultsFormatError
from experiments.sweeps.executors import MAX_WORKERS, executor
from experiments.known_goal.trials import Trial, TrialKey, make_task, population_seed, trial_list, trial_volunteer
from experiments.known_goal.metrics import compute_metrics, normalised_time_profile
from experiments.sweeps.config import flatten
from experiments.sweeps.table import CONFIG_FILE, ResultsFolder, ResumableTable
from experiments.sweeps.table_io import same_nan, writable_dir
from experiments.known_goal.tables import (
    SERIES_FILE,
    SERIES_FORMAT,
    TRIALS_FILE,
    TRIALS_FORMAT,
    SeriesRow,
    TrialRow,
    TrialSeries,
    flatten_params,
    join_series,
    read_trials,
)

RECORDINGS_DIR = "recordings"


class TrialJob(NamedTuple):
    """What a worker needs to run one trial (small: it is pickled to the worker)."""

    trial: Trial
    config: CampaignConfig
    record_dir: str = ""  # if set, the trial is also recorded to a rerun file there
    record_every_k: int = 5  # keep every k-th 4 ms period in the recording
    logs_dir: str = ""  # if set, the trial's per-period log is written there (experiments/logs.py)


class TrialOutput(NamedTuple):
    """What a worker sends back: the table row and the per-trial series for the figures."""

    row: TrialRow
    series: TrialSeries


TrialFunction = Callable[[TrialJob], TrialOutput]  # must be picklable (a module-level function)


class CampaignRun(NamedTuple):
    out_dir: Path
    rows: tuple[TrialRow, ...]  # every trial, in trial-list order
    series: tuple[TrialSeries, ...]  # same order
    n_resumed: int  # trials found already done in out_dir
    n_run: int  # trials run by this call
    wall_s: float  # wall time of this call


# --- the per-trial function ----------------------------------------------------------------------


@functools.lru_cache(maxsize=4)
def _volunteers(n: int, seed: int) -> tuple[Any, ...]:
    from human_model.population import Population

    return tuple(Population(n, seed).volunteers)


def trial_spec(job: TrialJob) -> Any:
    """The simulation's sim.trial.TrialSpec of a campaign trial."""
    from sim.trial import TrialSpec

    cfg, trial = job.config, job.trial
    exp = cfg.experiment
    volunteer = trial_volunteer(exp, _volunteers(exp.volunteers, population_seed(exp))[trial.volunteer], trial.seed)
    return TrialSpec(cfg.controller(trial.technique), volunteer, make_task(exp), trial.seed, cfg.sim, exp.operator)


def log_name(trial: Trial) -> str:
    """File name of a trial's per-period log, e.g. v003_IAF-L_r1.parquet."""
    return f"v{trial.volunteer:03d}_{trial.technique}_r{trial.rep}.parquet"


def recording_name(trial: Trial) -> str:
    """File name of a trial's rerun recording, e.g. v003_IAF-L_r1.rrd."""
    return f"v{trial.volunteer:03d}_{trial.technique}_r{trial.rep}.rrd"


def simulate_trial(job: TrialJob) -> TrialOutput:
    """Run one trial in the closed-loop simulation and reduce its log to a row and series."""
    from sim.trial import run_trial

    cfg, trial = job.config, job.trial
    spec = trial_spec(job)
    hooks = ()
    if job.logs_dir:
        from experiments.logs import LogRecorder

        hooks = (LogRecorder(),)
    if job.record_dir:
        from sim.recorder import record_trial

        res = record_trial(spec, Path(job.record_dir) / recording_name(trial), job.record_every_k, name=recording_name(trial),
                           hooks=hooks)
    else:
        res = run_trial(spec, hooks)
    log, outcome = res.log, res.outcome
    if job.logs_dir:
        from experiments import logs

        meta = {"experiment": "known_goal", "volunteer": trial.volunteer, "technique": trial.technique, "rep": trial.rep,
                "order": trial.order, "seed": trial.seed, "end": outcome.end, "fault": outcome.fault,
                "t_end_s": outcome.t_end_s, "goal_xy_m": list(cfg.experiment.p_goal_xy_m),
                "volunteer_params": spec.volunteer.to_dict()}
        logs.write(Path(job.logs_dir) / log_name(trial), hooks[0], meta)
    end = outcome.end
    m = compute_metrics(log.t_s, log.p_grip, log.f_hand, outcome.t_end_s, end, cfg.experiment.p_goal_xy_m, cfg.metrics)
    row = TrialRow(
        trial.volunteer, trial.technique, trial.rep, trial.order, trial.seed, m.completion_time_s, m.position_error_m,
        m.path_length_m, m.energy_abs_J, m.energy_net_J, m.reached, end, outcome.fault,
        flatten_params(spec.volunteer.to_dict()), res.faults, m.impulse_Ns, m.force_sq_integral_N2s,
    )  # fmt: skip
    series = TrialSeries(
        trial.key,
        normalised_time_profile(log.t_s, log.d_xy, log.f_hand, cfg.metrics),
        normalised_time_profile(log.t_s, log.p_grip[:, :2], log.f_hand, cfg.metrics),
    )
    return TrialOutput(row, series)


# --- the results folder --------------------------------------------------------------------------


class CampaignFolder(ResultsFolder):
    """A campaign's results folder: its config.toml read back as a CampaignConfig (defaults filled in), refusals in
    the campaign's words."""

    def __init__(self, cfg: CampaignConfig, out_dir: Path) -> None:
        super().__init__(out_dir, cfg.dumps(), [TRIALS_FILE])
        self.cfg = cfg

    def resolve(self, data: dict[str, Any]) -> dict[str, Any]:
        return flatten(CampaignConfig.from_dict(data).to_dict())

    def requested(self) -> dict[str, Any]:
        return flatten(self.cfg.to_dict())

    def unreadable_message(self, exc: Exception) -> str:
        return f"cannot resume into {self.folder}: its {CONFIG_FILE} is not usable ({exc})"

    invalid_message = unreadable_message

    def different_message(self, diffs: list[str]) -> str:
        shown = "; ".join(diffs[:4]) + ("; ..." if len(diffs) > 4 else "")
        return (f"{self.folder} holds a campaign with a different configuration (requested vs existing: {shown}); "
                f"choose another --out, or resume it with --config {self.config_path}")

    def orphan_message(self, table: str) -> str:
        return f"{self.folder} has a {table} but no {CONFIG_FILE}: choose another --out"


def prepare_dir(cfg: CampaignConfig, out_dir: Path) -> None:
    """Create out_dir with config.toml, or check that the one there matches `cfg` (for a resume)."""
    CampaignFolder(cfg, Path(out_dir)).prepare()


class CampaignTables(NamedTuple):
    """trials.csv, one row per trial, and its companion series.csv, one row per point of t/T (101 per trial), appended first."""

    trials: ResumableTable[TrialRow]
    series: ResumableTable[SeriesRow]

    @classmethod
    def of(cls, out_dir: Path) -> CampaignTables:
        return cls(ResumableTable(out_dir / TRIALS_FILE, TRIALS_FORMAT),
                   ResumableTable(out_dir / SERIES_FILE, SERIES_FORMAT))

    def recover(self, trials: Sequence[Trial]) -> dict[TrialKey, TrialOutput]:
        """The complete trials already there (a row and all its series lines); rewrites both files to hold just those."""
        planned = {t.key: t for t in trials}
        rows = read_trials(self.trials.path).rows
        for row in rows:
            if row.key not in planned or row.seed != planned[row.key].seed:
                raise ResultsFormatError(f"{self.trials.path}: trial {tuple(row.key)} is not part of this campaign")
        series = join_series(self.series.recover({row.key for row in rows}))
        done = {row.key: TrialOutput(row, series[row.key]) for row in rows if row.key in series}
        self.rewrite([done[t.key] for t in trials if t.key in done])
        return done

    def append(self, out: TrialOutput) -> None:
        """A finished trial: its series first, then the row that marks it complete."""
        self.series.extend(out.series.rows())
        self.trials.append(out.row)

    def rewrite(self, outputs: Sequence[TrialOutput]) -> None:
        """Both files holding exactly these trials, in this order. Each rewrite is atomic, and series.csv always
        covers trials.csv: safe to kill anywhere."""
        self.series.rewrite([row for out in outputs for row in out.series.rows()])
        self.trials.rewrite([out.row for out in outputs])

    def close(self) -> None:
        self.series.close()
        self.trials.close()


# --- the runner ----------------------------------------------------------------------------------


def run_campaign(
    cfg: CampaignConfig,
    out_dir: Path,
    workers: int = 1,
    trial_fn: TrialFunction = simulate_trial,
    progress: bool = True,
    record_every_k: int = 0,
    backend: str = "local",
    address: str | None = None,
    save_logs: bool = False,
) -> CampaignRun:
    """Run (or resume) the campaign `cfg` into out_dir with `workers` processes (1: in this process).

    record_every_k > 0: each trial run now is also recorded to out_dir/recordings/*.rrd (every k-th period).
    save_logs: each trial run now also writes its per-period log to out_dir/logs/*.parquet (experiments/logs.py).
    backend "ray" runs the trials as Ray tasks (a local cluster of `workers` CPUs, or the one at `address`)."""
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= MAX_WORKERS:
        raise ExperimentConfigError(f"workers={workers!r} must be an integer in [1, {MAX_WORKERS}]")
    t0 = time.perf_counter()
    out_dir = Path(out_dir)
    executor(backend, address)  # a bad backend or address, before anything is written
    cfg.check_controllers()  # what only building a controller finds, before config.toml is written
    writable_dir(out_dir)
    prepare_dir(cfg, out_dir)
    trials = trial_list(cfg.experiment)
    tables = CampaignTables.of(out_dir)
    done = tables.recover(trials)
    pending = [t for t in trials if t.key not in done]
    record_dir = ""
    if record_every_k:
        (out_dir / RECORDINGS_DIR).mkdir(exist_ok=True)
        record_dir = str(out_dir / RECORDINGS_DIR)
    logs_dir = ""
    if save_logs:
        from experiments.logs import LOGS_DIR

        (out_dir / LOGS_DIR).mkdir(exist_ok=True)
        logs_dir = str(out_dir / LOGS_DIR)
    jobs = [TrialJob(t, cfg, record_dir, record_every_k or 5, logs_dir) for t in pending]
    n_resumed = len(done)
    bar = tqdm(total=len(trials), initial=n_resumed, desc="trials", unit="trial", disable=not progress, dynamic_ncols=True)

    def finished(out: TrialOutput) -> None:
        out = out._replace(row=same_nan(out.row))  # a worker's NaN is another object: rows must compare equal
        tables.append(out)
        done[out.row.key] = out
        bar.update(1)

    try:
        executor(backend, address)(trial_fn, jobs, workers, finished)
    finally:
        bar.close()
        tables.close()
    outputs = [done[t.key] for t in trials]
    if pending:  # put the files in trial-list order
        tables.rewrite(outputs)
    return CampaignRun(
        out_dir,
        tuple(o.row for o in outputs),
        tuple(o.series for o in outputs),
        n_resumed,
        len(pending),
        time.perf_counter() - t0,
    )


# --- the `vaf campaign` command ------------------------------------------------------------------







