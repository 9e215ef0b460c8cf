"""The `vaf` command line: commands listed, bad arguments and configuration rejected in one line with exit code 2."""

from __future__ import annotations

import os
import subprocess
import sys
import types
from pathlib import Path

import pytest

from conftest import write_config
from experiments import cli
from experiments.cli.campaign import config_from_args
from experiments.known_goal.campaign import prepare_dir
from experiments.known_goal.config import CampaignConfig

REPO = Path(__file__).resolve().parents[1]


pytestmark = pytest.mark.usefixtures("in_tmp")  # tests/conftest.py



def test_help_lists_the_commands(run_cli, capsys):
    code, out, _ = run_cli(["--help"])
    assert code == 0
    assert "campaign" in out and "bench" in out
    code, out, _ = run_cli(["campaign", "--help"])
    assert code == 0
    for flag in ("--out", "--volunteers", "--reps", "--seed", "--workers", "--quick", "--config"):
        assert flag in out
    code, out, _ = run_cli(["bench", "--help"])
    assert code == 0 and "{sim,controller,qp,axis-fidelity,axis-campaign}" in out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["campaign", "--volunteers", "-3"], "argument --volunteers: -3 is out of range; valid: 1 to 1000"),
        (["campaign", "--reps", "0"], "argument --reps: 0 is out of range; valid: 1 to 100"),
        (["campaign", "--workers", "65"], "argument --workers: 65 is out of range; valid: 1 to 64"),
        (["campaign", "--workers", "0"], "argument --workers: 0 is out of range; valid: 1 to 64"),
        (["campaign", "--seed", "abc"], "argument --seed: 'abc' is not an integer"),
        (["campaign", "--volunteer", "3"], "unrecognized arguments: --volunteer 3"),
        (["bench", "fast"], "argument benchmark: invalid choice: 'fast'"),
        (["simulate"], "argument COMMAND: invalid choice: 'simulate'"),
    ],
)
def test_bad_arguments_one_line_exit_2(run_cli, capsys, argv, message):
    code, out, err = run_cli(argv)
    assert code == 2
    assert message in err
    assert err.count("\n") == 1 and "Traceback" not in err and out == ""


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[experiment]\nrepetitions = 2\n", "unknown key(s) 'repetitions'"),
        ("[experiment]\nreps = 0\n", "reps=0 must be an integer in [1, 100]"),
        ("[controllers.VAF.vaf]\nd_min_Ns_per_m = 500.0\n", "d_min_Ns_per_m=500.0 must be < d_max_Ns_per_m=400.0"),
        ("[sim]\ntare_s = 'long'\n", "sim.tare_s='long' must be a number"),
    ],
)
def test_bad_config_file_one_line_exit_2(run_cli, tmp_path, capsys, text, message):
    path = write_config(tmp_path, text)
    code, _, err = run_cli(["campaign", "--config", path, "--out", str(tmp_path / "out"), "--quiet"])
    assert code == 2
    assert message in err and path in err
    assert err.count("\n") == 1
    assert not (tmp_path / "out").exists()  # nothing was started


def test_missing_config_file(run_cli, tmp_path, capsys):
    missing = str(tmp_path / "nope.toml")
    code, _, err = run_cli(["campaign", "--config", missing])
    assert code == 2 and err == f"vaf campaign: error: config file {missing!r} does not exist\n"


def test_resume_into_a_different_campaign_is_refused(run_cli, tmp_path, capsys):
    out = tmp_path / "run"
    prepare_dir(CampaignConfig().with_experiment(volunteers=2), out)
    code, _, err = run_cli(["campaign", "--out", str(out), "--volunteers", "3", "--quiet"])
    assert code == 2
    assert "different configuration" in err and "experiment.volunteers: 3 vs 2" in err


def test_config_then_quick_then_flags(tmp_path):
    path = write_config(tmp_path, "[experiment]\nvolunteers = 7\nreps = 4\nseed = 9\n")
    parse = cli.build_parser().parse_args
    assert config_from_args(parse(["campaign", "--config", path])).experiment.volunteers == 7
    exp = config_from_args(parse(["campaign", "--config", path, "--quick", "--reps", "3"])).experiment
    assert (exp.volunteers, exp.reps, exp.seed) == (5, 3, 9)  # --quick over the file, --reps over --quick
    assert config_from_args(parse(["campaign"])).experiment.n_trials == 200


def test_bench_passes_its_arguments_on(run_cli, monkeypatch, capsys):
    seen = []
    fake = types.ModuleType("fake_bench")
    fake.main = lambda argv: seen.append(argv) or 3
    monkeypatch.setitem(sys.modules, "fake_bench", fake)
    monkeypatch.setattr(cli, "BENCHMARKS", (*cli.BENCHMARKS, ("fake", "fake_bench")))
    code, _, _ = run_cli(["bench", "fake", "--periods", "10", "-v"])
    assert code == 3 and seen == [["--periods", "10", "-v"]]


def test_a_real_process_exits_2_without_traceback():
    proc = subprocess.run([sys.executable, "-m", "experiments.cli", "campaign", "--workers", "100"], cwd=REPO,
                          env={**os.environ, "PYTHONPATH": str(REPO)}, capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr == "vaf campaign: error: argument --workers: 100 is out of range; valid: 1 to 64 (see vaf campaign --help)\n"


def test_a_command_builds_only_its_own_parser_and_parses_as_the_whole_one():
    """`vaf campaign ...` imports the campaign's module only (not the env's scipy.signal, nor rerun), with the same
    arguments."""
    from experiments import cli

    argv = ["campaign", "--quick", "--workers", "1"]
    assert vars(cli.build_parser("campaign").parse_args(argv)) == vars(cli.build_parser().parse_args(argv))
    code = ("import sys; from experiments import cli; cli.build_parser('campaign').parse_args(['campaign', '--quick']); "
            "print(' '.join(m for m in ('sim.gym_env', 'scipy.signal', 'rerun', 'experiments.cli.record') if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == ""
    with pytest.raises(SystemExit):  # an unknown name still gets the whole parser, and its error
        cli.build_parser("campain").parse_args(["campain"])
