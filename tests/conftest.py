"""Fixtures shared by the command-line tests."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from experiments import cli


@pytest.fixture
def in_tmp(tmp_path, monkeypatch):
    """Run from a temporary folder: a command that starts by mistake writes nothing into the repository."""
    monkeypatch.chdir(tmp_path)
    return tmp_path


@pytest.fixture
def run_cli(capsys) -> Callable[[list[str]], tuple[int, str, str]]:
    """`run_cli(argv)` -> (exit code, stdout, stderr) of `vaf argv` run in this process."""

    def run(argv: list[str]) -> tuple[int, str, str]:
        try:
            code = cli.main(argv)
        except SystemExit as exc:
            code = exc.code
        out = capsys.readouterr()
        return code, out.out, out.err

    return run


def write_config(tmp_path, text: str) -> str:
    """A TOML file `text` in tmp_path; its path (for --config)."""
    path = tmp_path / "c.toml"
    path.write_text(text)
    return str(path)
