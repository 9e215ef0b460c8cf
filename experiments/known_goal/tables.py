"""The campaign's files: trials.csv and series.csv (append-only, crash-safe), damping_profile.csv.

How cells and rows are written and read back (exactly, durably, atomically): experiments/sweeps/table_io.py.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from experiments.errors import ResultsFormatError
from experiments.known_goal.trials import TrialKey
from experiments.known_goal.metrics import PROFILE_POINTS
from sim.fault_tally import COLUMNS as FAULT_COLUMNS
from sim.fault_tally import NO_FAULTS, FaultSummary
from experiments.sweeps.table_io import (
    fault_summary_from,
    format_value,
    parse_bool,
    parse_float,
    read_csv_rows,
    write_rows_atomic,
)

TRIALS_FILE = "trials.csv"
SERIES_FILE = "series.csv"
DAMPING_PROFILE_FILE = "damping_profile.csv"
VOLUNTEER_PREFIX = "vol."  # volunteer parameter columns: vol.<name> (nested names joined by '.')

TRIAL_COLUMNS = (
    "volunteer",
    "technique",
    "rep",
    "order",
    "seed",
    "completion_time_s",
    "position_error_m",
    "path_length_m",
    "energy_abs_J",
    "energy_net_J",
    "reached",
    "end",
    "fault",
    *FAULT_COLUMNS,  # the controller's events (sim.fault_tally.FaultSummary)
)
SERIES_NAMES = ("d_xy_Ns_per_m", "x_m", "y_m")  # per trial: damping and horizontal path on t/T
SERIES_COLUMNS = ("volunteer", "technique", "rep", "series", *(f"p{i:03d}" for i in range(PROFILE_POINTS)))


class TrialRow(NamedTuple):
    """One line of trials.csv."""

    volunteer: int
    technique: str
    rep: int
    order: int
    seed: int
    completion_time_s: float
    position_error_m: float
    path_length_m: float
    energy_abs_J: float
    energy_net_J: float
    reached: bool
    end: str  # "released" | "timeout" | "fault"
    fault: str  # "" unless end == "fault"
    volunteer_params: tuple[tuple[str, str], ...]  # (column name, value as written)
    faults: FaultSummary = NO_FAULTS  # controller faults, solver failures, speed-guard events

    @property
    def key(self) -> TrialKey:
        return TrialKey(self.volunteer, self.technique, self.rep)

    def columns(self) -> tuple[str, ...]:
        return TRIAL_COLUMNS + tuple(name for name, _ in self.volunteer_params)

    def cells(self) -> list[str]:
        fields = {**self._asdict(), **self.faults._asdict()}
        return [format_value(fields[c]) for c in TRIAL_COLUMNS] + [v for _, v in self.volunteer_params]

    @classmethod
    def from_cells(cls, header: Sequence[str], cells: Sequence[str]) -> TrialRow:
        rec = dict(zip(header, cells))
        try:
            return cls(
                volunteer=int(rec["volunteer"]),
                technique=rec["technique"],
                rep=int(rec["rep"]),
                order=int(rec["order"]),
                seed=int(rec["seed"]),
                completion_time_s=parse_float(rec["completion_time_s"]),
                position_error_m=parse_float(rec["position_error_m"]),
                path_length_m=parse_float(rec["path_length_m"]),
                energy_abs_J=parse_float(rec["energy_abs_J"]),
                energy_net_J=parse_float(rec["energy_net_J"]),
                reached=parse_bool(rec["reached"]),
                end=rec["end"],
                fault=rec["fault"],
                volunteer_params=tuple((c, rec[c]) for c in header[len(TRIAL_COLUMNS) :]),
                faults=fault_summary_from(rec),
            )
        except (KeyError, ValueError) as exc:
            raise ResultsFormatError(f"bad trials.csv row {list(cells)!r}: {exc}") from None


class TrialSeries(NamedTuple):
    """What the figures need of one trial's log, on PROFILE_POINTS points of normalised time t/T."""

    key: TrialKey
    d_xy_Ns_per_m: np.ndarray  # (PROFILE_POINTS,)
    path_xy_m: np.ndarray  # (PROFILE_POINTS, 2)

    def rows(self) -> list[list[str]]:
        head = [str(self.key.volunteer), self.key.technique, str(self.key.rep)]
        data = (self.d_xy_Ns_per_m, self.path_xy_m[:, 0], self.path_xy_m[:, 1])
        return [head + [name] + [format_value(float(x)) for x in values] for name, values in zip(SERIES_NAMES, data)]


class DampingProfile(NamedTuple):
    """Damping statistics of one technique across its released trials, against t/T."""

    technique: str
    t_norm: np.ndarray  # (PROFILE_POINTS,)
    d_mean: np.ndarray
    d_p25: np.ndarray
    d_p75: np.ndarray
    n_trials: int












def flatten_params(params: Mapping[str, Any], prefix: str = VOLUNTEER_PREFIX) -> tuple[tuple[str, str], ...]:
    """Nested parameters as (column, text) pairs: {'arm': {'k': 1.0}} -> (('vol.arm.k', '1.0'),)."""
    out: list[tuple[str, str]] = []
    for name, value in params.items():
        if isinstance(value, Mapping):
            out.extend(flatten_params(value, f"{prefix}{name}."))
        elif isinstance(value, list | tuple | np.ndarray):
            out.append((f"{prefix}{name}", " ".join(format_value(x) for x in value)))
        else:
            out.append((f"{prefix}{name}", format_value(value)))
    return tuple(out)


# --- append-only files ---------------------------------------------------------------------------












# --- trials.csv ----------------------------------------------------------------------------------


class TrialsTable(NamedTuple):
    header: tuple[str, ...]
    rows: tuple[TrialRow, ...]


def read_trials(path: Path) -> TrialsTable:
    """trials.csv (missing file: empty). Raises ResultsFormatError on duplicates or malformed rows."""
    if not path.exists():
        return TrialsTable(TRIAL_COLUMNS, ())
    records = read_csv_rows(path)
    if not records:
        return TrialsTable(TRIAL_COLUMNS, ())
    header = tuple(records[0])
    if header[: len(TRIAL_COLUMNS)] != TRIAL_COLUMNS:
        raise ResultsFormatError(f"{path}: header does not start with {', '.join(TRIAL_COLUMNS)}")
    rows = []
    for cells in records[1:]:
        if len(cells) != len(header):
            raise ResultsFormatError(f"{path}: row {cells!r} has {len(cells)} cells, the header {len(header)}")
        try:
            rows.append(TrialRow.from_cells(header, cells))
        except ResultsFormatError as exc:
            raise ResultsFormatError(f"{path}: {exc}") from None
    keys = [r.key for r in rows]
    if len(set(keys)) != len(keys):
        twice = next(k for k in keys if keys.count(k) > 1)
        raise ResultsFormatError(f"{path}: trial {tuple(twice)} appears twice")
    return TrialsTable(header, tuple(rows))


def write_trials(path: Path, rows: Sequence[TrialRow]) -> None:
    """Replace trials.csv with these rows (atomically)."""
    if not rows:
        raise ValueError("no rows to write")
    write_rows_atomic(path, [rows[0].columns(), *(r.cells() for r in rows)])


# --- series.csv ----------------------------------------------------------------------------------


def read_series(path: Path) -> dict[TrialKey, TrialSeries]:
    """series.csv as complete trials (a trial whose three rows are not all there is left out)."""
    if not path.exists():
        return {}
    records = read_csv_rows(path)
    if records and tuple(records[0]) != SERIES_COLUMNS:
        raise ResultsFormatError(f"{path}: unexpected header {records[0]!r}; expected {list(SERIES_COLUMNS)}")
    parts: dict[TrialKey, dict[str, np.ndarray]] = {}
    for cells in records[1:]:
        if len(cells) != len(SERIES_COLUMNS) or cells[3] not in SERIES_NAMES:
            raise ResultsFormatError(f"{path}: malformed row starting {cells[:4]!r}")
        try:
            key = TrialKey(int(cells[0]), cells[1], int(cells[2]))
            parts.setdefault(key, {})[cells[3]] = np.array([float(x) for x in cells[4:]])
        except ValueError as exc:
            raise ResultsFormatError(f"{path}: malformed row starting {cells[:4]!r}: {exc}") from None
    return {
        key: TrialSeries(key, p["d_xy_Ns_per_m"], np.column_stack([p["x_m"], p["y_m"]]))
        for key, p in parts.items()
        if len(p) == len(SERIES_NAMES)
    }


def write_series(path: Path, series: Iterable[TrialSeries]) -> None:
    write_rows_atomic(path, [SERIES_COLUMNS, *(row for s in series for row in s.rows())])


# --- damping_profile.csv -------------------------------------------------------------------------


def write_damping_profiles(path: Path, profiles: Sequence[DampingProfile]) -> None:
    rows: list[Sequence[str]] = [("technique", "t_norm", "d_mean", "d_p25", "d_p75", "n_trials")]
    for p in profiles:
        for i in range(len(p.t_norm)):
            vals = (p.t_norm[i], p.d_mean[i], p.d_p25[i], p.d_p75[i])
            rows.append([p.technique, *(f"{v:.6g}" for v in vals), str(p.n_trials)])
    write_rows_atomic(path, rows)
