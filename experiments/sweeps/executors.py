"""Where a sweep's trials run: worker processes on this machine or a Ray cluster; and the resumable sweep table.

An executor runs a list of jobs:

    executor(trial_fn, jobs, workers, finished) -> None

It runs `trial_fn(job)` for every job and calls `finished(result)` in the calling process, in completion
order. `executor("local")` is a 'spawn' process pool on this machine; `executor("ray", address)` runs every job
as a Ray task (one CPU each) on a local cluster of `workers` CPUs (`address=None`) or on the cluster at
`address` ("auto", "ray://host:10001", ...). A trial's result depends only on its job, so both give the
same results for the same seeds.

`run_sweep` runs a keyed list of jobs on either backend and appends each finished row to a CSV file at
once (`table.ResumableTable`: whole, fsynced rows); rerun with the same configuration (`table.ResultsFolder`), it
runs only the keys missing from the file, and at the end rewrites the file in job order.
"""

from __future__ import annotations

import functools
import multiprocessing
import os
import signal
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from collections.abc import Callable, Hashable, Iterator, Sequence
from pathlib import Path
from typing import Any, NamedTuple, Protocol, TypeVar

from tqdm import tqdm

from experiments.errors import ExperimentConfigError
from experiments.sweeps.table import FieldRows, ResultsFolder, ResumableTable
from experiments.sweeps.table_io import same_nan

BACKENDS = ("local", "ray")
MAX_WORKERS = 64
REPO_ROOT = Path(__file__).resolve().parent.parent
# Shipped to a remote cluster's workers with the code (Ray also honours .gitignore).
_RAY_EXCLUDES = [".venv", ".git", "results", "__pycache__", "*.egg-info", ".pytest_cache", ".hypothesis", "*.rrd"]


def default_workers() -> int:
    """One worker per core this process may use."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return min(cores, MAX_WORKERS)


class Keyed(Protocol):
    """A job or a row of a sweep: a NamedTuple with a `key` property."""

    @property
    def key(self) -> Hashable: ...

    def __iter__(self) -> Iterator[Any]: ...


J = TypeVar("J")
R = TypeVar("R")
K = TypeVar("K", bound=Keyed)
Executor = Callable[[Callable[[Any], Any], list[Any], int, Callable[[Any], None]], None]


def executor(backend: str, address: str | None = None) -> Executor:
    """The executor of a backend: "local" (worker processes) or "ray" (tasks on a Ray cluster)."""
    if backend == "local":
        if address is not None:
            raise ExperimentConfigError(f"address={address!r} needs backend 'ray' (--backend ray)")
        return run_local
    if backend == "ray":
        return functools.partial(run_on_ray, address=address)
    raise ExperimentConfigError(f"backend={backend!r} is not valid; choose one of {', '.join(map(repr, BACKENDS))}")


def run_local(trial_fn: Callable[[J], R], jobs: list[J], workers: int, finished: Callable[[R], None]) -> None:
    """In this process (one worker) or on a 'spawn' process pool."""
    if workers == 1 or len(jobs) <= 1:
        for job in jobs:
            finished(trial_fn(job))
    else:
        _run_pool(trial_fn, jobs, workers, finished)


def _ignore_sigint() -> None:
    """Workers leave Ctrl-C to the parent, which stops the pool after the running trials."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run_pool(
    trial_fn: Callable[[J], R], jobs: list[J], workers: int, finished: Callable[[R], None]
) -> None:
    """Run jobs on a 'spawn' process pool (each worker builds its own simulation), results in completion order."""
    pool = ProcessPoolExecutor(
        max_workers=min(workers, len(jobs)), mp_context=multiprocessing.get_context("spawn"), initializer=_ignore_sigint
    )
    try:
        running: set[Future[R]] = {pool.submit(trial_fn, job) for job in jobs}
        while running:
            complete, running = wait(running, return_when=FIRST_COMPLETED)
            failed = [fut for fut in complete if fut.exception() is not None]
            for fut in complete:
                if fut.exception() is None:
                    finished(fut.result())  # saved before any failure of the same batch is raised
            if failed:
                failed[0].result()  # a failed trial raises here; the finished ones are already saved
    finally:
        try:
            pool.shutdown(wait=True, cancel_futures=True)  # Ctrl-C: the running trials finish and are saved
        except KeyboardInterrupt:  # a second Ctrl-C: stop now (left alone, the pool's manager thread hangs the exit)
            _terminate(pool)
            raise


def _terminate(pool: ProcessPoolExecutor) -> None:
    """Kill a pool's workers and let it go without waiting (Python 3.14 has terminate_workers; 3.11 has not)."""
    for process in list((getattr(pool, "_processes", None) or {}).values()):
        process.terminate()
    pool.shutdown(wait=False, cancel_futures=True)


def run_on_ray(
    trial_fn: Callable[[J], R],
    jobs: list[J],
    workers: int,
    finished: Callable[[R], None],
    address: str | None = None,
) -> None:
    """Every job as a Ray task (num_cpus=1); results handed to `finished` as they complete.

    Uses the Ray session already initialised in this process if there is one. Otherwise it starts a
    local cluster of `workers` CPUs (address None) or connects to `address`, shipping this source tree
    to the cluster's workers (runtime_env working_dir), and shuts the session down at the end.
    `trial_fn` must be a module-level function (Ray pickles it by reference).
    """
    try:
        import ray
    except ModuleNotFoundError:
        raise ExperimentConfigError(
            "backend 'ray' needs the ray package: pip install 'vaf-testbed[ray]' (ray==2.60.0)"
        ) from None
    started = not ray.is_initialized()
    if started:
        if address is None:
            ray.init(num_cpus=workers, include_dashboard=False)
        else:
            _connect(ray, address)
    pending: list[Any] = []
    try:
        task = ray.remote(num_cpus=1, max_retries=0)(trial_fn)
        pending = [task.remote(job) for job in jobs]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            finished(ray.get(done[0]))  # a failed trial raises here; the finished ones are already saved
    finally:
        for ref in pending:
            ray.cancel(ref)
        if started:
            ray.shutdown()


def _connect(ray: Any, address: str) -> None:
    """ray.init at an existing cluster; ExperimentConfigError naming the address if there is none."""
    try:
        ray.init(address=address, runtime_env={"working_dir": str(REPO_ROOT), "excludes": _RAY_EXCLUDES})
    except (ConnectionError, TimeoutError, ValueError, SystemExit) as exc:  # Ray exits when the cluster never answers
        reason = " ".join(str(exc).split()) or type(exc).__name__
        raise ExperimentConfigError(
            f"--address {address!r}: no Ray cluster to connect to ({reason}); valid: the address of a running cluster "
            "(start one with `ray start --head`), or leave out --address for a local one"
        ) from None


# --- the resumable sweep table -------------------------------------------------------------------


class Batching(NamedTuple):
    """How `run_sweep` groups its jobs: `fn(jobs)` runs a tuple of jobs of one `key` and gives their rows, in
    order; a batch holds at most `size` jobs. `fn` must be a module-level function (pickled by reference)."""

    fn: Callable[[tuple[Any, ...]], Sequence[Any]]
    key: Callable[[Any], Hashable]
    size: int

    def chunks(self, jobs: Sequence[Any]) -> list[tuple[Any, ...]]:
        """The jobs in batches: by key (in the order each key first appears), then in job order, `size` at most."""
        if isinstance(self.size, bool) or not isinstance(self.size, int) or self.size < 1:
            raise ExperimentConfigError(f"batch size={self.size!r} must be an integer >= 1")
        groups: dict[Hashable, list[Any]] = {}
        for job in jobs:
            groups.setdefault(self.key(job), []).append(job)
        return [tuple(group[i:i + self.size]) for group in groups.values() for i in range(0, len(group), self.size)]


class SweepRun(NamedTuple):
    rows: tuple[Any, ...]  # one per job, in job order
    n_resumed: int  # rows found already in the file
    n_run: int  # jobs run by this call


def run_sweep(
    jobs: Sequence[Keyed],
    trial_fn: Callable[[Any], K],
    row_type: type[K],
    csv_path: Path,
    config_text: str,
    workers: int = 1,
    backend: str = "local",
    address: str | None = None,
    progress: bool = True,
    batch: Batching | None = None,
) -> SweepRun:
    """Run the jobs whose key is not yet a row of csv_path; each row is appended as it finishes.

    Jobs and rows are NamedTuples with a `key` property; a row's fields are int, float, bool or str.
    `config_text` (what determines the results) is kept next to the table as config.toml (the name every
    results folder uses; `--config` reloads it); a folder holding a different configuration is not resumed.
    `batch`: run the pending jobs in batches instead, `batch.fn(jobs)` giving their rows (e.g. trials stepped in
    lockstep); each batch's rows are appended when it finishes.
    """
    run = executor(backend, address)
    csv_path = Path(csv_path)
    ResultsFolder(csv_path.parent, config_text, [csv_path.name]).prepare()
    table = ResumableTable(csv_path, FieldRows(row_type))
    keys = [job.key for job in jobs]
    done = {row.key: row for row in table.recover(set(keys))}
    pending = [job for job in jobs if job.key not in done]
    n_resumed = len(done)
    table.rewrite([done[k] for k in keys if k in done])
    bar = tqdm(total=len(jobs), initial=n_resumed, unit="trial", disable=not progress, dynamic_ncols=True)

    def finished(row: K) -> None:
        row = same_nan(row)  # a worker's NaN is another object: rows must compare equal
        table.append(row)
        done[row.key] = row
        bar.update(1)

    try:
        if batch is None:
            run(trial_fn, pending, workers, finished)
        else:
            run(batch.fn, batch.chunks(pending), workers, lambda rows: [finished(row) for row in rows])
    finally:
        bar.close()
        table.close()
    rows = tuple(done[k] for k in keys)
    table.rewrite(rows)
    return SweepRun(rows, n_resumed, len(pending))


def read_rows(csv_path: Path, row_type: type[K]) -> list[K]:
    """The whole rows of a sweep table (a partial last line, from a crash, is dropped)."""
    return ResumableTable(Path(csv_path), FieldRows(row_type)).read()
