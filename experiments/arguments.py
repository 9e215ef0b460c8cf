"""Command-line argument types and the execution flags every sweep command shares."""

from __future__ import annotations

import argparse
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

from experiments.errors import ExperimentConfigError
from experiments.executors import BACKENDS

MAX_WORKERS = 64


def default_workers() -> int:
    """One worker per core this process may use."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return min(cores, MAX_WORKERS)


def int_in(lo: int, hi: int) -> Callable[[str], int]:
    """argparse type: an integer in [lo, hi]; the error names the bad value and the range."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"{value} is out of range; valid: {lo} to {hi}")
        return value

    return parse


def add_execution_arguments(parser: argparse.ArgumentParser) -> None:
    """--workers, --backend, --address, --quiet: where and how a sweep's trials run."""
    parser.add_argument("--workers", type=int_in(1, MAX_WORKERS), metavar="W",
                        help=f"parallel trials (default {default_workers()}: one per core)")
    parser.add_argument("--backend", choices=BACKENDS, default="local",
                        help="where trials run: local worker processes, or Ray tasks (pip install -e .[ray])")
    parser.add_argument("--address", metavar="ADDR",
                        help="with --backend ray: an existing cluster (e.g. auto); default: a local one")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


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
