"""Bad input reaches no traceback: every case below is one line naming the bad value, exit code 2, nothing left behind."""

from __future__ import annotations

import argparse
import tomllib
from pathlib import Path

import pytest
import tomli_w

from controller.config import to_dict
from controller.errors import ConfigError
from experiments.cli import campaign
from conftest import write_config
from experiments import cli
from experiments.cli import stability as cmd_stability
from experiments.cli.campaign import config_from_args
from experiments.known_goal.campaign import CONFIG_FILE, prepare_dir
from experiments.known_goal.config import CampaignConfig, missing_keys
from experiments.known_goal.tables import SERIES_FILE, TRIALS_FILE
from experiments.unknown_goal.experiment import UnknownGoalConfig

GARBAGE = b"\x00\xff\xfe\x89PNG\r\n\x1a\n\xc3\x28 not text \xa0\xa1"
NOT_UTF8 = "volunteer,technique\n0,VAF\xe9\n".encode("latin-1")  # text, but Latin-1
WITH_NUL = b"volunteer,technique\n0,\x00VAF\n"  # UTF-8, but a NUL byte


pytestmark = pytest.mark.usefixtures("in_tmp")  # tests/conftest.py



def assert_one_line_error(code: int, err: str, command: str, *names: str) -> None:
    assert code == 2, err
    assert err.startswith(f"vaf {command}: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err
    for name in names:
        assert name in err, (name, err)


# --- 1. unreachable start and goal -----------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "names"),
    [
        ("[experiment]\np_start_world_m = [2.0, 2.0, 2.0]\n",
         ["experiment.p_start_world_m=[2.0, 2.0, 2.0]", "safety box", "valid: x in (-0.9, 0.9)", "z in (0.05, 1.2)"]),
        ("[experiment]\np_goal_xy_m = [5.0, 5.0]\n", ["experiment.p_goal_xy_m=[5.0, 5.0]", "(5.0, 5.0, 0.45)", "valid:"]),
        ("[experiment]\np_start_world_m = [0.1, -0.5, 0.03]\n",
         ["experiment.p_start_world_m=[0.1, -0.5, 0.03]", "z in (0.05, 1.2)"]),
        ("[experiment]\ntechniques = ['VAF']\np_start_world_m = [0.3, -0.5, 0.02]\n[controllers.VAF.safety]\nbox = false\n",
         ["experiment.p_start_world_m=[0.3, -0.5, 0.02]", "above the floor, z > 0.05 m"]),
        ("[controllers.IAF-L.safety]\nbox_min_m = [-0.9, -0.4, 0.05]\n",
         ["experiment.p_start_world_m=[0.1, -0.5, 0.45]", "controllers.IAF-L.safety", "y in (-0.4, 0.9)"]),
        ("[experiment]\np_start_world_m = [0.1, -0.5, 0.95]\n",
         ["experiment.p_start_world_m=[0.1, -0.5, 0.95]", "out of the IRB140's reach", "no grip position at z = 0.95 m"]),
        ("[experiment]\np_goal_xy_m = [0.1, 0.75]\n",
         ["experiment.p_goal_xy_m=[0.1, 0.75]", "out of the IRB140's reach", "reaches 0.", "(here 0.76 m)"]),
    ],
)
def test_unreachable_geometry_is_refused_before_anything_is_written(run_cli, tmp_path, capsys, text, names):
    path = write_config(tmp_path, text)
    code, _, err = run_cli(["campaign", "--config", path, "--out", str(tmp_path / "out"), "--quiet"])
    assert_one_line_error(code, err, "campaign", path, *names)
    assert not (tmp_path / "out").exists()


def test_the_record_command_checks_the_same_geometry(run_cli, tmp_path, capsys):
    path = write_config(tmp_path, "[experiment]\np_goal_xy_m = [5.0, 5.0]\n")
    code, _, err = run_cli(["record", "--technique", "VAF", "--config", path, "--out", str(tmp_path / "r.rrd")])
    assert_one_line_error(code, err, "record", "experiment.p_goal_xy_m=[5.0, 5.0]")
    assert not (tmp_path / "r.rrd").exists()


def test_an_unreachable_unknown_goal_start_is_refused():
    from experiments.errors import ExperimentConfigError

    with pytest.raises(ExperimentConfigError, match=r"p_start_world_m=\[0.1, -0.5, 0.95\] is out of the IRB140's reach"):
        UnknownGoalConfig(p_start_world_m=(0.1, -0.5, 0.95))
    with pytest.raises(ExperimentConfigError, match=r"p_start_world_m=\[0.1, -0.5, 0.01\] lies outside the safety box"):
        UnknownGoalConfig(p_start_world_m=(0.1, -0.5, 0.01))


# --- 2. --out: an existing file, an unwritable place ------------------------------------------------

SWEEPS = {
    "campaign": ["campaign", "--quiet"],
    "unknown-goal": ["unknown-goal", "--volunteers", "1", "--goals", "1", "--quiet"],
    "stability": ["stability", "--quick", "--quiet"],
    "faults": ["faults", "--quiet"],
}


@pytest.mark.parametrize("command", list(SWEEPS))
@pytest.mark.parametrize("where", ["a file", "under a file", "under /proc"])
def test_out_must_be_a_folder_that_can_be_written(run_cli, tmp_path, capsys, command, where):
    a_file = tmp_path / "taken"
    a_file.write_text("not a folder\n")
    out = {"a file": a_file, "under a file": a_file / "results", "under /proc": Path("/proc/vaf-results")}[where]
    code, _, err = run_cli([*SWEEPS[command], "--out", str(out)])
    reason = "is an existing file" if where == "a file" else "is not a folder that can be written"
    assert_one_line_error(code, err, command, f"--out {str(out)!r} {reason}", "valid: a folder")
    assert a_file.read_text() == "not a folder\n"


@pytest.mark.parametrize(
    ("out", "message"),
    [
        ("folder.rrd", "is an existing folder; valid: a file name"),
        ("taken/x.rrd", "its folder '{tmp}/taken' is an existing file"),
        ("/proc/vaf/x.rrd", "its folder '/proc/vaf' is not a folder that can be written"),
    ],
)
def test_record_out_must_be_a_file_that_can_be_written(run_cli, tmp_path, capsys, out, message):
    (tmp_path / "folder.rrd").mkdir()
    (tmp_path / "taken").write_text("")
    out = out if out.startswith("/") else str(tmp_path / out)
    code, _, err = run_cli(["record", "--technique", "VAF", "--out", out])
    assert_one_line_error(code, err, "record", f"--out {out!r}", message.format(tmp=tmp_path))


# --- 3. garbage where a results file should be, on resume ---------------------------------------------

CAMPAIGN = ["campaign", "--volunteers", "1", "--reps", "1", "--quiet"]


def _campaign_dir(tmp_path: Path) -> Path:
    out = tmp_path / "run"
    prepare_dir(config_from_args(cli.build_parser().parse_args(CAMPAIGN)), out)
    return out


@pytest.mark.parametrize("content", [GARBAGE, NOT_UTF8, WITH_NUL], ids=["binary", "latin-1", "nul"])
@pytest.mark.parametrize("name", [TRIALS_FILE, SERIES_FILE])
def test_garbage_campaign_files_are_a_results_format_error(run_cli, tmp_path, capsys, name, content):
    out = _campaign_dir(tmp_path)
    (out / name).write_bytes(content)
    code, _, err = run_cli([*CAMPAIGN, "--out", str(out)])
    assert_one_line_error(code, err, "campaign", str(out / name), "not a results file written by this code")
    assert (out / name).read_bytes() == content  # left as it was


def test_a_garbage_config_toml_is_not_resumed(run_cli, tmp_path, capsys):
    out = _campaign_dir(tmp_path)
    (out / CONFIG_FILE).write_bytes(GARBAGE)
    code, _, err = run_cli([*CAMPAIGN, "--out", str(out)])
    assert_one_line_error(code, err, "campaign", f"cannot resume into {out}", "config.toml is not usable")


def _unknown_goal_dir(tmp_path: Path) -> Path:
    out = tmp_path / "ug"
    out.mkdir()
    text = tomli_w.dumps(to_dict(UnknownGoalConfig(volunteers=1, goals=1, seed=1)))  # what the command writes
    (out / "config.toml").write_text(text, encoding="utf-8")
    return out


def _stability_dir(tmp_path: Path) -> Path:
    out = tmp_path / "st"
    out.mkdir()
    args = argparse.Namespace(quick=True, delay_periods=None, seed=None, config=None)
    (out / "config.toml").write_text(tomli_w.dumps(to_dict(cmd_stability.config_from_args(args))), encoding="utf-8")
    return out


@pytest.mark.parametrize("content", [GARBAGE, NOT_UTF8, WITH_NUL], ids=["binary", "latin-1", "nul"])
@pytest.mark.parametrize("command", ["unknown-goal", "stability"])
def test_garbage_sweep_tables_are_a_results_format_error(run_cli, tmp_path, capsys, command, content):
    out = _unknown_goal_dir(tmp_path) if command == "unknown-goal" else _stability_dir(tmp_path)
    table = out / ("unknown_goal.csv" if command == "unknown-goal" else "stability.csv")
    table.write_bytes(content)
    code, _, err = run_cli([*SWEEPS[command], "--out", str(out)])
    assert_one_line_error(code, err, command, str(table), "not a results file written by this code")
    assert table.read_bytes() == content


@pytest.mark.parametrize("command", ["unknown-goal", "stability"])
def test_a_garbage_sweep_config_is_not_resumed(run_cli, tmp_path, capsys, command):
    out = _unknown_goal_dir(tmp_path) if command == "unknown-goal" else _stability_dir(tmp_path)
    config = out / "config.toml"
    config.write_bytes(GARBAGE)
    code, _, err = run_cli([*SWEEPS[command], "--out", str(out)])
    assert_one_line_error(code, err, command, f"cannot resume into {out}", str(config))


# --- 4. a Ray address with no cluster --------------------------------------------------------------


def test_a_ray_address_without_a_cluster_is_named(run_cli, tmp_path, capsys, monkeypatch):
    pytest.importorskip("ray")
    import ray._private.services as services

    def no_running_cluster() -> list:  # the processes of other tests' local clusters do not count
        return []

    no_running_cluster.cache_clear = lambda: None  # ray.init clears the real function's cache
    monkeypatch.setattr(services, "find_gcs_addresses", no_running_cluster)
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    monkeypatch.setenv("RAY_TMPDIR", str(tmp_path / "ray"))  # no ray_current_cluster file from an earlier `ray start`
    code, _, err = run_cli([*CAMPAIGN, "--backend", "ray", "--address", "auto", "--workers", "1",
                            "--out", str(tmp_path / "out")])
    assert_one_line_error(code, err, "campaign", "--address 'auto': no Ray cluster to connect to",
                          "Could not find any running Ray instance", "valid: the address of a running cluster")
    import ray

    assert not ray.is_initialized()


# --- 5. no released trial ------------------------------------------------------------------------------


@pytest.mark.slow
def test_a_campaign_without_a_released_trial_reports_it_and_resumes_from_a_partial_user_config(run_cli, tmp_path, capsys):
    """Every trial ends at a 0.3 s time limit; the user's --config is partial, the folder's config.toml is complete."""
    path = write_config(tmp_path, "[experiment]\nvolunteers = 1\nreps = 1\ntime_limit_s = 0.3\n")
    argv = ["campaign", "--config", path, "--out", str(tmp_path / "out"), "--quiet", "--workers", "1"]
    code, out, err = run_cli(argv)
    assert code == 0, err
    text = (tmp_path / "out" / "summary.md").read_text()
    assert "No trial was released" in text and "## Controller events" in text
    assert len(list((tmp_path / "out" / "figures").glob("*.png"))) == 7
    written = tmp_path / "out" / CONFIG_FILE
    assert missing_keys(tomllib.loads(written.read_text()), CampaignConfig.load(written)) == []
    code, out, err = run_cli(argv)
    assert code == 0 and "0 trial(s) run, 4 already done" in out, err


# --- 6. a truncated config.toml in a results folder -----------------------------------------------


def _truncate(path: Path, keep: float) -> list[str]:
    """Cut the file at a line boundary (still valid TOML); the keys of the lines cut."""
    lines = path.read_text().splitlines(keepends=True)
    n = int(len(lines) * keep)
    while not _valid_toml("".join(lines[:n])):  # not inside a multi-line list
        n -= 1
    path.write_text("".join(lines[:n]))
    return [line.split("=")[0].strip() for line in lines[n:] if " = " in line]


def _valid_toml(text: str) -> bool:
    try:
        tomllib.loads(text)
    except tomllib.TOMLDecodeError:
        return False
    return True


def _assert_lists_the_lost_keys(err: str, lost: list[str]) -> None:
    assert f"missing {len(lost)} key(s): " in err
    listed = err.split("key(s): ", 1)[1].split("; choose", 1)[0].split(", ")
    assert listed[0] and all(name.rsplit(".", 1)[-1] in lost for name in listed if not name.startswith("..."))


@pytest.mark.parametrize("keep", [0.3, 0.9])
def test_a_truncated_campaign_config_is_not_resumed(run_cli, tmp_path, capsys, keep):
    out = _campaign_dir(tmp_path)
    lost = _truncate(out / CONFIG_FILE, keep)
    code, _, err = run_cli([*CAMPAIGN, "--out", str(out)])
    assert_one_line_error(code, err, "campaign", f"cannot resume into {out}", "config.toml is incomplete, missing")
    _assert_lists_the_lost_keys(err, lost)


def test_a_config_missing_only_its_last_line_is_not_resumed(run_cli, tmp_path, capsys):
    out = _campaign_dir(tmp_path)
    lines = (out / CONFIG_FILE).read_text().splitlines(keepends=True)
    (out / CONFIG_FILE).write_text("".join(lines[:-1]))
    key = lines[-1].split("=")[0].strip()
    code, _, err = run_cli([*CAMPAIGN, "--out", str(out)])
    assert_one_line_error(code, err, "campaign", "missing 1 key(s): ", f".{key}; choose another --out")


@pytest.mark.parametrize("command", ["unknown-goal", "stability"])
def test_a_truncated_sweep_config_is_not_resumed(run_cli, tmp_path, capsys, command):
    out = _unknown_goal_dir(tmp_path) if command == "unknown-goal" else _stability_dir(tmp_path)
    config = out / "config.toml"
    lost = _truncate(config, 0.6)
    code, _, err = run_cli([*SWEEPS[command], "--out", str(out)])
    assert_one_line_error(code, err, command, f"its {config.name} is incomplete, missing")
    _assert_lists_the_lost_keys(err, lost)


# --- 7. controller configuration errors ---------------------------------------------------------------


def test_a_controller_section_error_names_the_dotted_key(run_cli, tmp_path, capsys):
    path = write_config(tmp_path, "[controllers.VAF.joint_refs]\nmargin_rad = 3.0\n")
    code, _, err = run_cli(["campaign", "--config", path, "--out", str(tmp_path / "out")])
    assert_one_line_error(code, err, "campaign", "controllers.VAF.joint_refs.margin_rad=3.0 must be in [0, ")
    assert not (tmp_path / "out").exists()


def test_a_config_error_found_only_by_building_the_controller_leaves_no_config_behind(run_cli, tmp_path, capsys, monkeypatch):
    from controller import controller as controller_module

    real_init = controller_module.AdmittanceController.__init__

    def picky_init(self, config, kinematics, law=None):
        if config.admittance.d_Ns_per_m == 400.0 and config.admittance.law == "constant":  # IAF-H only
            raise ConfigError("joint_refs.margin_rad=0.2 leaves no room near joint 5")
        real_init(self, config, kinematics, law)

    monkeypatch.setattr(controller_module.AdmittanceController, "__init__", picky_init)
    code, _, err = run_cli([*CAMPAIGN, "--out", str(tmp_path / "out")])
    assert_one_line_error(code, err, "campaign", "controllers.IAF-H.joint_refs.margin_rad=0.2 leaves no room")
    assert not (tmp_path / "out").exists()
    code, _, err = run_cli(["record", "--technique", "VAF", "--out", str(tmp_path / "r.rrd")])
    assert_one_line_error(code, err, "record", "controllers.IAF-H.joint_refs.margin_rad=0.2")


def test_any_config_error_reaching_main_is_one_line(run_cli, capsys, monkeypatch):
    def run(args):
        raise ConfigError("joint_refs.margin_rad=0.5 must be below\nhalf the narrowest joint range")

    monkeypatch.setattr(campaign, "run", run)
    code, _, err = run_cli(["campaign"])
    assert_one_line_error(code, err, "campaign", "joint_refs.margin_rad=0.5 must be below half the narrowest")


def test_a_partial_user_config_still_takes_defaults(tmp_path):
    path = write_config(tmp_path, "[experiment]\nvolunteers = 2\n[controllers.IAF-L.admittance]\nm_kg = 12.0\n")
    cfg = config_from_args(cli.build_parser().parse_args(["campaign", "--config", path]))
    assert cfg.experiment.volunteers == 2 and cfg.controller("IAF-L").admittance.m_kg == 12.0
    prepare_dir(cfg, tmp_path / "out")  # the folder's own file is written complete
    prepare_dir(cfg, tmp_path / "out")  # and resumes
    assert CampaignConfig.load(tmp_path / "out" / CONFIG_FILE) == cfg



# --- 8. every sweep reruns from its own saved config.toml ---------------------------------------------


def test_unknown_goal_reruns_from_its_own_config(run_cli, tmp_path, capsys):
    own = tmp_path / "mine.toml"
    own.write_text('volunteers = 1\ngoals = 1\ntime_limit_s = 1.0\ntechnique = "IAF-L"\n', encoding="utf-8")
    out = tmp_path / "ug"
    code, printed, err = run_cli(["unknown-goal", "--config", str(own), "--out", str(out), "--quiet"])
    assert code == 0, err
    saved = (out / "config.toml").read_text(encoding="utf-8")
    assert 'technique = "IAF-L"' in saved and "time_limit_s = 1.0" in saved
    code, printed, err = run_cli(["unknown-goal", "--config", str(out / "config.toml"), "--out", str(out), "--quiet"])
    assert code == 0, err
    assert "0 trial(s) run, 2 already done" in printed
    code, printed, err = run_cli(["unknown-goal", "--config", str(out / "config.toml"), "--seed", "2", "--out", str(out), "--quiet"])
    assert_one_line_error(code, err, "unknown-goal", "different configuration", "seed")  # a flag overrides the file


def test_stability_reruns_from_its_own_config(run_cli, tmp_path, capsys):
    own = tmp_path / "mine.toml"
    own.write_text("m_kg = [10.0, 20.0]\nd_Ns_per_m = [100.0, 200.0]\narm_stiffness_N_per_m = [1000.0]\ndelay_periods = [3]\n"
                   "duration_s = 6.0\nsettle_s = 3.0\n",
                   encoding="utf-8")  # fmt: skip
    out = tmp_path / "st"
    code, printed, err = run_cli(["stability", "--config", str(own), "--out", str(out), "--quiet"])
    assert code == 0, err
    code, printed, err = run_cli(["stability", "--config", str(out / "config.toml"), "--out", str(out), "--quiet"])
    assert code == 0, err
    assert "0 trial(s) run, 4 already done" in printed


@pytest.mark.parametrize("command", ["unknown-goal", "stability"])
def test_a_bad_sweep_config_file_names_the_key(run_cli, tmp_path, capsys, command):
    own = tmp_path / "bad.toml"
    own.write_text("no_such_key = 1\n", encoding="utf-8")
    code, _, err = run_cli([command, "--config", str(own), "--out", str(tmp_path / "o"), "--quiet"])
    assert_one_line_error(code, err, command, str(own), "no_such_key")
    code, _, err = run_cli([command, "--config", str(tmp_path / "absent.toml"), "--out", str(tmp_path / "o"), "--quiet"])
    assert_one_line_error(code, err, command, "does not exist")


@pytest.mark.slow
def test_a_second_ctrl_c_stops_a_campaign_at_once_and_it_resumes(tmp_path):
    """The first SIGINT lets the running trials finish; a second one must not leave the process hanging on its
    pool (it did: the pool's manager thread blocked the interpreter's exit)."""
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "c"
    # 96 trials (~10 s): the campaign must still be running when the signals come (16 took ~2 s)
    n_trials = 6 * 4 * 4
    cmd = [str(Path(sys.executable).parent / "vaf"), "campaign", "--volunteers", "6", "--reps", "4", "--workers", "2",
           "--out", str(out), "--quiet"]  # fmt: skip

    def like_a_terminal() -> None:  # Ctrl-C's default handling, whatever this test process inherited or changed
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, [signal.SIGINT])

    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=like_a_terminal)
    deadline = time.monotonic() + 120
    saved = 0
    while time.monotonic() < deadline and saved < 1 and proc.poll() is None:
        time.sleep(0.1)  # until a trial is saved: the pool is running
        saved = len((out / TRIALS_FILE).read_text().splitlines()) - 1 if (out / TRIALS_FILE).exists() else 0
    assert proc.poll() is None, f"the campaign ended (code {proc.returncode}) before the signal, {saved} trials saved"
    proc.send_signal(signal.SIGINT)
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    t0 = time.monotonic()
    try:
        _, err = proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        pytest.fail("the campaign hung after a second Ctrl-C")
    assert proc.returncode == 130 and time.monotonic() - t0 < 10, err
    assert "finished trials are saved" in err
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert len((out / TRIALS_FILE).read_text().splitlines()) == 1 + n_trials


def test_an_interrupted_command_says_resume_only_where_finished_trials_are_kept(monkeypatch, capsys):
    from experiments import cli

    def interrupted(args):
        raise KeyboardInterrupt

    build = cli.build_parser
    for command, resumable in (("campaign", True), ("record", False)):
        args = build().parse_args([command] if command != "record" else [command, "--technique", "VAF", "--out", "x.rrd"])
        monkeypatch.setattr(cli, "build_parser", lambda command=None, a=args: _Fixed(a))
        args.run = interrupted
        assert cli.main([]) == cli.EXIT_INTERRUPTED
        err = capsys.readouterr().err
        assert ("rerun the same command to resume" in err) == resumable, err


class _Fixed:
    """A parser stand-in that returns the given arguments."""

    def __init__(self, args):
        self.args = args

    def parse_args(self, argv):
        return self.args
