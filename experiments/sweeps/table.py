"""The resumable keyed results table, and the results folder's config.toml, for every sweep and the campaign.

A sweep keeps its results in a folder: config.toml (what determines the results) and one or more CSV tables.
Each finished row is appended at once (`ResumableTable.append`: one write, flushed and fsynced; a trial's
companion rows in one write, `extend`), so after a crash a table holds whole rows plus at most one partial last
line. A rerun checks that the folder holds the same configuration (`ResultsFolder.prepare`), reads back the whole
rows of the keys it plans (`recover`), rewrites the table with them (`rewrite`, atomic: a temporary file, fsynced,
then renamed over it) and runs only the missing keys; at the end the table is rewritten in job order, so it does
not depend on worker counts or interruptions.

A table may have a companion that is appended first, e.g. the campaign's series.csv (101 rows per trial)
before trials.csv (one row per trial, the row that marks a trial complete): the companion is recovered with
the keys of the main table's recovered rows, which drops companion rows of a trial that has no row.
"""

from __future__ import annotations

import os
import tomllib
import typing
from collections.abc import Callable, Collection, Hashable, Sequence
from pathlib import Path
from typing import IO, Any, Generic, Protocol, TypeVar

from experiments.errors import ExperimentConfigError, ResultsFormatError, ResumeError
from experiments.sweeps.config import flatten
from experiments.sweeps.table_io import (
    csv_line,
    format_value,
    parse_bool,
    parse_float,
    read_csv_rows,
    read_text,
    write_rows_atomic,
    write_text_atomic,
)

CONFIG_FILE = "config.toml"  # a results folder's configuration, for every sweep and the campaign

R = TypeVar("R")


class RowFormat(Protocol[R]):
    """How the rows of one table are CSV lines (a row is one line; its cells hold no line break)."""

    header: tuple[str, ...] | None  # the columns of every row; None: the rows bring their own (`columns`)

    def columns(self, row: R) -> tuple[str, ...]:
        """The header the row is written under."""
        ...

    def check_header(self, header: list[str]) -> None:
        """ValueError unless rows of this format can be read under a file's header."""
        ...

    def parse(self, header: tuple[str, ...], cells: list[str]) -> R:
        """The row of a line's cells (ValueError or ResultsFormatError if malformed)."""
        ...

    def cells(self, row: R) -> Sequence[str]: ...

    def key(self, row: R) -> Hashable: ...


class ResumableTable(Generic[R]):
    """A CSV file of keyed rows under one header that only grows by whole, durable rows, read back after a crash.

    One writer (the sweep's parent process). Several rows may share a key (a companion's rows of one trial).
    """

    def __init__(self, path: Path, row_format: RowFormat[R]) -> None:
        self.path = Path(path)
        self.format = row_format
        self.header = row_format.header  # the file's, once read or written
        self._file: IO[str] | None = None

    def read(self) -> list[R]:
        """Every whole row, in file order (a partial last line, from a crash, is dropped); [] without a file."""
        if not self.path.exists():
            return []
        records = read_csv_rows(self.path)
        if not records:
            return []
        try:
            self.format.check_header(records[0])
            header = tuple(records[0])
            rows = [self.format.parse(header, cells) for cells in records[1:]]
        except (ValueError, ResultsFormatError) as exc:
            raise ResultsFormatError(f"{self.path}: {exc}") from None
        self.header = header
        return rows

    def recover(self, planned: Collection[Hashable]) -> list[R]:
        """The whole rows whose key is planned, in file order; rows of other keys are left out.

        A companion table is recovered with the keys of its main table's recovered rows."""
        return [row for row in self.read() if self.format.key(row) in planned]

    def append(self, row: R) -> None:
        """Add a row at the end: one write (with the header, if the file is new), flushed and fsynced.

        On a file that was there, call `rewrite` with its recovered rows first (it drops a partial last line)."""
        self.extend((row,))

    def extend(self, rows: Sequence[R]) -> None:
        """Add rows at the end, as `append` does but in one write and one fsync for all of them (a trial's companion
        rows: a crash leaves whole rows and at most one partial last line, as after single appends)."""
        if not rows:
            return
        lines = []
        for row in rows:
            line = csv_line(self.format.cells(row))
            if line.count("\n") != 1 or "\r" in line:  # a row is one line (a reader would cut it at a partial one)
                raise ResultsFormatError(f"{self.path.name}: a cell of {line!r} holds a line break")
            lines.append(line)
        columns = {tuple(self.format.columns(row)) for row in rows}
        head = self._open(next(iter(columns))) if self._file is None and len(columns) == 1 else ""
        if columns != {self.header}:
            raise ResultsFormatError(f"{self.path}: its columns differ from this run's ({', '.join(map(str, columns))})")
        self._file.write(head + "".join(lines))
        self._file.flush()
        os.fsync(self._file.fileno())

    def _open(self, columns: tuple[str, ...]) -> str:
        """Open the file to append to; the header line to write first ('' if the file has one)."""
        if self.path.exists() and self.path.stat().st_size > 0:
            with open(self.path, "rb") as f:
                f.seek(-1, os.SEEK_END)
                if f.read(1) != b"\n":
                    raise ResultsFormatError(f"{self.path}: ends in a partial line; rewrite it before appending")
            if self.header is None:
                self.read()
            head = ""
        else:
            self.header, head = columns, csv_line(columns)
        self._file = open(self.path, "a", encoding="utf-8", newline="")
        return head

    def rewrite(self, rows: Sequence[R]) -> None:
        """Replace the file by these rows (in job order), atomically. No rows and no fixed header: no file."""
        self.close()
        if not rows and self.format.header is None:
            self.path.unlink(missing_ok=True)
            self.header = None
            return
        self.header = tuple(self.format.columns(rows[0])) if rows else self.format.header
        write_rows_atomic(self.path, [self.header, *(self.format.cells(row) for row in rows)])

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


_PARSERS: dict[Any, Callable[[str], Any]] = {int: int, float: parse_float, bool: parse_bool, str: str}

K = TypeVar("K", bound=tuple)


class FieldRows(Generic[K]):
    """The RowFormat of a sweep's rows: NamedTuples of int, float, bool and str fields with a `key` property,
    a column per field."""

    def __init__(self, row_type: type[K]) -> None:
        self.row_type = row_type
        self.header: tuple[str, ...] = tuple(row_type._fields)  # type: ignore[attr-defined]
        hints = typing.get_type_hints(row_type)
        self._parsers = [_PARSERS[hints[name]] for name in self.header]

    def columns(self, row: K) -> tuple[str, ...]:
        return self.header

    def check_header(self, header: list[str]) -> None:
        if tuple(header) != self.header:
            raise ValueError(f"header {header} is not {list(self.header)}")

    def parse(self, header: tuple[str, ...], cells: list[str]) -> K:
        try:
            return self.row_type(*(p(c) for p, c in zip(self._parsers, cells)))
        except (ValueError, TypeError) as exc:
            raise ValueError(f"malformed row: {exc}") from None

    def cells(self, row: K) -> list[str]:
        return [format_value(v) for v in row]

    def key(self, row: K) -> Hashable:
        return row.key  # type: ignore[attr-defined]


# --- the results folder --------------------------------------------------------------------------


class ResultsFolder:
    """A results folder's config.toml: written when the folder is new; a resume needs the one there complete (every
    key of the configuration it stands for written out: a truncated file would otherwise resume with defaults for
    what it lost) and equal to the requested configuration. ResumeError otherwise, naming the folder.

    The wording is a sweep's (its table named); the campaign words its own (experiments/known_goal/campaign.py).
    """

    def __init__(self, folder: Path, config_text: str, tables: Sequence[str]) -> None:
        self.folder = Path(folder)
        self.config_text = config_text  # what this run writes
        self.tables = tuple(tables)  # the folder's tables, the first the one errors name
        self.config_path = self.folder / CONFIG_FILE

    def prepare(self) -> None:
        """Create the folder with its config.toml, or check the one there (for a resume)."""
        if self.config_path.exists():
            self.check()
            return
        for name in self.tables:
            if (self.folder / name).exists():
                raise ResumeError(self.orphan_message(name))
        self.folder.mkdir(parents=True, exist_ok=True)
        write_text_atomic(self.config_path, self.config_text)

    def check(self) -> None:
        """ResumeError unless the folder's config.toml is complete and equals the requested configuration."""
        try:
            existing = read_text(self.config_path)
        except ResultsFormatError as exc:
            raise ResumeError(self.unreadable_message(exc)) from None
        if existing == self.config_text:
            return
        try:
            data = tomllib.loads(existing)
            found = self.resolve(data)
        except (tomllib.TOMLDecodeError, ExperimentConfigError) as exc:
            raise ResumeError(self.invalid_message(exc)) from None
        missing = sorted(found.keys() - flatten(data).keys())
        if missing:
            raise ResumeError(f"cannot resume into {self.folder}: its {CONFIG_FILE} is incomplete, missing "
                              f"{len(missing)} key(s): {shown_keys(missing)}; choose another --out")
        requested = self.requested()
        diffs = [f"{k}: {requested.get(k, '<absent>')!r} vs {found.get(k, '<absent>')!r}"
                 for k in sorted(requested.keys() | found.keys()) if requested.get(k) != found.get(k)]
        if diffs:  # else the same settings, only written differently
            raise ResumeError(self.different_message(diffs))

    def resolve(self, data: dict[str, Any]) -> dict[str, Any]:
        """The flat configuration {dotted key: value} a parsed config.toml stands for, defaults filled in.
        A sweep's: its own keys, the requested ones where it has none (which then count as missing)."""
        return {**self.requested(), **flatten(data)}

    def requested(self) -> dict[str, Any]:
        """The flat configuration this run requests."""
        return flatten(tomllib.loads(self.config_text))

    def unreadable_message(self, exc: ResultsFormatError) -> str:
        return f"cannot resume into {self.folder}: {exc}"

    def invalid_message(self, exc: Exception) -> str:
        return f"cannot resume into {self.folder}: its {CONFIG_FILE} is not valid TOML ({exc}); choose another --out"

    def different_message(self, diffs: list[str]) -> str:
        return (f"{self.folder} holds a {self.tables[0]} of a different configuration ({CONFIG_FILE}: requested vs "
                f"existing: {shown_keys(diffs, 4, '; ')}); choose another --out")

    def orphan_message(self, table: str) -> str:
        return f"{self.folder / table} exists without its {CONFIG_FILE}: choose another --out"


def shown_keys(keys: Sequence[str], n: int = 10, sep: str = ", ") -> str:
    """The first n items joined, with how many more there are."""
    return sep.join(keys[:n]) + (f"{sep}... ({len(keys) - n} more)" if len(keys) > n else "")
