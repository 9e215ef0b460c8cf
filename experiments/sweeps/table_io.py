"""Results tables on disk, for every sweep: cells written so that they read back exactly, files that only
grow by whole durable rows, and atomic rewrites.

A row is written with one `write`, then flushed and fsynced, so after a crash a file holds whole rows
plus at most one partial last line, which the readers drop. Floats are written with `repr`, which reads
back to the same float: a resumed sweep's table equals an uninterrupted one. NaN (e.g. "no fault
time") is read back as the one `math.nan` object and `same_nan` gives rows from worker processes the
same object, so rows holding NaN still compare equal (tuple equality checks identity first).
A file that is not UTF-8 text or not CSV is a ResultsFormatError naming the file.
"""

from __future__ import annotations

import codecs
import csv
import io
import math
import os
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from experiments.errors import ExperimentConfigError, ResultsFormatError
from sim.fault_tally import COLUMNS as FAULT_COLUMNS
from sim.fault_tally import FaultSummary


def format_value(value: Any) -> str:
    """A cell's text: true/false, floats by repr (exact round trip), numpy scalars as Python ones."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def parse_bool(text: str) -> bool:
    """A bool cell: 'true' or 'false' (ValueError otherwise)."""
    if text not in ("true", "false"):
        raise ValueError(f"{text!r} is not true/false")
    return text == "true"


def parse_float(text: str) -> float:
    """A float cell; NaN as the one `math.nan` object (see the module docstring)."""
    value = float(text)
    return math.nan if math.isnan(value) else value


def same_nan(row: Any) -> Any:
    """A NamedTuple row (nested ones too) with every NaN field replaced by the one `math.nan` object."""
    if not isinstance(row, tuple) or not hasattr(row, "_fields"):
        return row
    changes = {}
    for name, value in zip(row._fields, row):
        if isinstance(value, float) and math.isnan(value) and value is not math.nan:
            changes[name] = math.nan
        elif isinstance(value, tuple) and hasattr(value, "_fields"):
            fixed = same_nan(value)
            if fixed is not value:
                changes[name] = fixed
    return row._replace(**changes) if changes else row


def fault_summary_from(cells: Mapping[str, str]) -> FaultSummary:
    """The FaultSummary of a table row, from its FAULT_COLUMNS cells (ValueError/KeyError if malformed)."""
    types = {"controller_fault": str, "controller_fault_t_s": parse_float, "held_s": parse_float}
    values = {}
    for name in FAULT_COLUMNS:
        parse = types.get(name, int)
        values[name] = parse(cells[name])
        if parse is int and values[name] < 0:
            raise ValueError(f"{name}={values[name]} must be a count >= 0")
    return FaultSummary(**values)


def csv_line(cells: Iterable[str]) -> str:
    """One CSV line, newline included."""
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(cells)
    return buf.getvalue()


def read_text(path: Path, torn_end: bool = False) -> str:
    """A results file's text; ResultsFormatError naming the file if it is not UTF-8 text (e.g. binary garbage).

    torn_end: the file may end in a partial line (a table after a crash), so an incomplete UTF-8 character at its
    very end is left out rather than refused."""
    try:
        text = codecs.getincrementaldecoder("utf-8")().decode(path.read_bytes(), final=not torn_end)
        text = text.replace("\r\n", "\n").replace("\r", "\n")  # universal newlines, as reading in text mode
    except UnicodeDecodeError as exc:
        raise ResultsFormatError(
            f"{path}: not a results file written by this code (not UTF-8 text: byte {exc.object[exc.start]:#04x} "
            f"at offset {exc.start}); move it away or choose another --out"
        ) from None
    except OSError as exc:
        raise ResultsFormatError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    if "\x00" in text:
        raise ResultsFormatError(f"{path}: not a results file written by this code (it holds NUL bytes); "
                                 "move it away or choose another --out")
    return text


def read_csv_rows(path: Path) -> list[list[str]]:
    """All complete rows of a CSV file written by `table.ResumableTable` (a partial last line is dropped)."""
    text = read_text(path, torn_end=True)
    if not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    try:
        return list(csv.reader(io.StringIO(text)))
    except csv.Error as exc:
        raise ResultsFormatError(f"{path}: not a CSV file written by this code ({exc})") from None


def write_rows_atomic(path: Path, rows: Iterable[Sequence[str]]) -> None:
    """Replace the CSV file at path with these rows, atomically (a temporary file, fsynced, then renamed)."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8", newline="") as f:
        f.writelines(csv_line(r) for r in rows)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def write_text_atomic(path: Path, text: str) -> None:
    """Replace the file at path with `text`, atomically (a temporary file, fsynced, then renamed)."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8", newline="") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def writable_dir(path: Path, flag: str = "--out") -> Path:
    """Create the results folder `path` if needed; ExperimentConfigError unless it is a folder this process can
    write in (an existing file, a place under /proc or a read-only folder is refused, naming the path)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ExperimentConfigError(f"{flag} {str(path)!r} is an existing file; valid: a folder (new, or one to resume)")
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=path):  # the only sure test: root passes every permission check
            pass
    except OSError as exc:
        raise ExperimentConfigError(
            f"{flag} {str(path)!r} is not a folder that can be written ({exc.strerror or type(exc).__name__}); "
            "valid: a folder you can create and write in"
        ) from None
    return path


def writable_file(path: Path, flag: str = "--out") -> Path:
    """Check that the file `path` can be written (its folder is created if needed; an existing file is replaced);
    ExperimentConfigError naming the path if it is a folder or cannot be written."""
    path = Path(path)
    if path.is_dir():
        raise ExperimentConfigError(f"{flag} {str(path)!r} is an existing folder; valid: a file name")
    writable_dir(path.parent, f"{flag} {str(path)!r}: its folder")
    if path.exists() and not os.access(path, os.W_OK):
        raise ExperimentConfigError(f"{flag} {str(path)!r} is a file that cannot be written (read-only)")
    return path
