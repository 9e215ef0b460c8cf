"""Sweep execution: the resumable table on the local backend, and a Ray cluster giving the same table."""

from pathlib import Path
from typing import NamedTuple

import pytest

from experiments.errors import ExperimentConfigError, ResumeError
from experiments.sweeps.executors import executor, read_rows, run_sweep
from experiments.stability.sweep import StabilityConfig, StabilityRow, jobs, simulate_point


class Job(NamedTuple):
    x: int

    @property
    def key(self) -> tuple[int]:
        return (self.x,)


class Row(NamedTuple):
    x: int
    square: float
    odd: bool
    label: str

    @property
    def key(self) -> tuple[int]:
        return (self.x,)


CALLS: list[int] = []


def square(job: Job) -> Row:
    CALLS.append(job.x)
    return Row(job.x, job.x**2 / 3, job.x % 2 == 1, f"x={job.x}")


def test_rows_round_trip_and_a_resumed_sweep_runs_only_missing_keys(tmp_path: Path):
    path = tmp_path / "t.csv"
    CALLS.clear()
    first = run_sweep([Job(x) for x in (3, 1)], square, Row, path, "a = 1\n", progress=False)
    assert first.n_run == 2 and CALLS == [3, 1]
    assert read_rows(path, Row) == list(first.rows)  # floats written with repr read back exactly
    with open(path, "a", encoding="utf-8") as f:
        f.write("5,8.3")  # a partial last line, as a crash leaves it
    CALLS.clear()
    again = run_sweep([Job(x) for x in (1, 2, 3)], square, Row, path, "a = 1\n", progress=False)
    assert CALLS == [2]
    assert (again.n_resumed, again.n_run) == (2, 1)
    assert [r.x for r in again.rows] == [1, 2, 3]
    assert read_rows(path, Row) == list(again.rows)  # rewritten in job order


def test_a_resume_leaves_out_rows_of_keys_no_longer_planned(tmp_path: Path):
    path = tmp_path / "t.csv"
    run_sweep([Job(x) for x in (1, 2, 3)], square, Row, path, "a = 1\n", progress=False)
    CALLS.clear()
    again = run_sweep([Job(x) for x in (3, 4)], square, Row, path, "a = 1\n", progress=False)
    assert CALLS == [4] and (again.n_resumed, again.n_run) == (1, 1)
    assert read_rows(path, Row) == list(again.rows) and [r.x for r in again.rows] == [3, 4]


def test_a_folder_with_another_configuration_is_not_resumed(tmp_path: Path):
    path = tmp_path / "t.csv"
    run_sweep([Job(1)], square, Row, path, "a = 1\n", progress=False)
    with pytest.raises(ResumeError, match="different configuration"):
        run_sweep([Job(1)], square, Row, path, "a = 2\n", progress=False)


def test_backend_choice_is_validated():
    with pytest.raises(ExperimentConfigError, match="'local', 'ray'"):
        executor("dask")
    with pytest.raises(ExperimentConfigError, match="needs backend 'ray'"):
        executor("local", "auto")


SMALL = StabilityConfig(
    m_kg=(1.0, 2.0, 10.0), d_Ns_per_m=(10.0, 20.0, 100.0), arm_stiffness_N_per_m=(4000.0,), delay_periods=(3,),
    duration_s=4.0, settle_s=1.0,  # short runs: the table must match, whatever it says
)


def test_ray_cluster_gives_the_same_table_as_the_local_backend(tmp_path: Path):
    ray = pytest.importorskip("ray")
    todo = list(jobs(SMALL))[:6]
    local = run_sweep(todo, simulate_point, StabilityRow, tmp_path / "local.csv", "s\n", workers=1, progress=False)
    # no session yet: the backend starts a local cluster of `workers` CPUs and shuts it down afterwards
    on_ray = run_sweep(todo, simulate_point, StabilityRow, tmp_path / "ray.csv", "s\n", workers=2, backend="ray",
                       progress=False)
    assert not ray.is_initialized()
    assert on_ray.rows == local.rows
    assert (tmp_path / "ray.csv").read_text() == (tmp_path / "local.csv").read_text()
    assert any(not r.stable for r in local.rows) and any(r.stable for r in local.rows)  # a table worth comparing
