"""Plug-ins: the README's custom law + operator example runs as written, through run_trial and `vaf campaign`;
plug-in references are validated with the key named."""

from __future__ import annotations

import csv
import re
import subprocess
import sys
from pathlib import Path

import pytest

from controller import plugins
from controller.config import ControllerConfig
from controller.errors import ConfigError
from experiments.errors import ExperimentConfigError
from experiments.known_goal.config import CampaignConfig

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text(encoding="utf-8")


def _block(marker: str, lang: str) -> str:
    m = re.search(re.escape(marker) + r".*?\n```" + lang + r"\n(.*?)\n```", README, re.S)
    assert m, f"README has no {lang} block after {marker!r}"
    return m.group(1)


PYTHON = _block("<!-- plug-in example", "python")
TOML = _block("<!-- plug-in campaign", "toml")


def test_the_readme_example_is_at_most_25_lines():
    assert len(PYTHON.splitlines()) <= 25


def test_the_readme_example_runs_from_another_directory_and_prints_what_the_readme_says(tmp_path):
    (tmp_path / "example.py").write_text(PYTHON + "\n", encoding="utf-8")
    out = subprocess.run([sys.executable, "example.py"], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    printed = out.stdout.strip()
    m = re.search(r"It prints `([^`]*)`", README)
    assert m and printed == m.group(1), (printed, m and m.group(1))
    end, t, err = printed.split(" s ")[0].split()[0], float(printed.split()[1]), float(printed.split()[3])
    assert end == "released" and 0 < t < 20.0 and err < 10.0  # it let go within 1 cm, before the time limit


@pytest.mark.slow
def test_the_readme_plugins_run_through_vaf_campaign(tmp_path):
    lines = PYTHON.splitlines()
    n = int(re.search(r"With the first (\d+) lines above saved", README).group(1))
    (tmp_path / "my_plugins.py").write_text("\n".join(lines[:n]) + "\n", encoding="utf-8")
    (tmp_path / "camp.toml").write_text(TOML + "\n", encoding="utf-8")
    vaf = Path(sys.executable).parent / "vaf"
    out = subprocess.run([str(vaf), "campaign", "--config", "camp.toml", "--out", "out", "--quiet"], cwd=tmp_path,
                         capture_output=True, text=True, timeout=600)  # fmt: skip
    assert out.returncode == 0, out.stderr
    with open(tmp_path / "out" / "trials.csv", encoding="utf-8", newline="") as f:
        rows = {r["technique"]: r for r in csv.DictReader(f)}
    assert set(rows) == {"IAF-L", "HEAVY"}
    assert all(r["end"] == "released" for r in rows.values())
    # the heavy law near the goal slows the same push down: the plug-in law really ran
    assert float(rows["HEAVY"]["completion_time_s"]) > float(rows["IAF-L"]["completion_time_s"]) + 0.3
    saved = (tmp_path / "out" / "config.toml").read_text(encoding="utf-8")
    assert str(tmp_path / "my_plugins.py") + ":HeavyNearGoal" in saved  # absolute: workers find it anywhere


@pytest.mark.parametrize(
    "value",
    ["no_colon", "mod:", ":func", "bad module:f", "mod:1f", "a..b:f", "mod:f g", 3, None],
)
def test_a_malformed_reference_is_refused_with_the_key(value):
    with pytest.raises(ConfigError, match=r"^law=.*must be a plug-in reference"):
        plugins.check_reference("law", value)


def test_a_law_reference_in_the_controller_config_is_checked_at_load_time():
    with pytest.raises(ConfigError, match=r"admittance\W+law='mod:1f'"):
        ControllerConfig.loads('[admittance]\nlaw = "mod:1f"\n')
    with pytest.raises(ConfigError, match=r"admittance\W+law='simplex'.*choose one of"):
        ControllerConfig.loads('[admittance]\nlaw = "simplex"\n')


def test_loading_names_what_is_missing(tmp_path):
    with pytest.raises(ConfigError, match="cannot import 'no_such_module_xyz'"):
        plugins.load("law", "no_such_module_xyz:f")
    with pytest.raises(ConfigError, match="has no attribute 'nothing'"):
        plugins.load("law", "math:nothing")
    with pytest.raises(ConfigError, match="'pi' is a float, not a callable"):
        plugins.load("law", "math:pi")
    with pytest.raises(ConfigError, match="does not exist"):
        plugins.load("law", str(tmp_path / "absent.py") + ":f")
    (tmp_path / "broken.py").write_text("raise RuntimeError('boom')\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="RuntimeError: boom"):
        plugins.load("law", str(tmp_path / "broken.py") + ":f")
    assert plugins.load("law", "math:hypot")(3, 4) == 5


def test_a_campaign_refuses_a_plugin_that_does_not_load_before_writing_results(tmp_path):
    cfg = CampaignConfig.loads(
        '[experiment]\ntechniques = ["X"]\noperator = "no_such_module_xyz:Op"\n[controllers.X.admittance]\nlaw = "math:hypot"\n'
    )
    with pytest.raises(ExperimentConfigError):
        cfg.check_controllers()


@pytest.mark.slow
def test_the_readme_plugins_run_through_vaf_unknown_goal_and_a_bad_one_is_refused_first(tmp_path):
    lines = PYTHON.splitlines()
    n = int(re.search(r"With the first (\d+) lines above saved", README).group(1))
    (tmp_path / "my_plugins.py").write_text("\n".join(lines[:n]) + "\n", encoding="utf-8")
    (tmp_path / "ug.toml").write_text('volunteers = 1\ngoals = 1\ntime_limit_s = 20.0\nlaw = "my_plugins.py:HeavyNearGoal"\n'
                                      'operator = "my_plugins.py:SteadyPush"\n', encoding="utf-8")  # fmt: skip
    vaf = str(Path(sys.executable).parent / "vaf")
    out = subprocess.run([vaf, "unknown-goal", "--config", "ug.toml", "--out", "ug", "--quiet"], cwd=tmp_path,
                         capture_output=True, text=True, timeout=600)  # fmt: skip
    assert out.returncode == 0, out.stderr
    with open(tmp_path / "ug" / "unknown_goal.csv", encoding="utf-8", newline="") as f:
        rows = list(csv.DictReader(f))
    # the steady push knows the goal: it lets go within 1 cm in both conditions (the operator plug-in ran)
    assert len(rows) == 2 and all(r["end"] == "released" and float(r["error_m"]) < 0.011 for r in rows)
    assert 'law = "' + str(tmp_path / "my_plugins.py") + ':HeavyNearGoal"' in (tmp_path / "ug" / "config.toml").read_text()
    (tmp_path / "bad.toml").write_text('volunteers = 1\ngoals = 1\nlaw = "my_plugins.py:NoSuchLaw"\n', encoding="utf-8")
    bad = subprocess.run([vaf, "unknown-goal", "--config", "bad.toml", "--out", "bad", "--quiet"], cwd=tmp_path,
                         capture_output=True, text=True, timeout=120)  # fmt: skip
    assert bad.returncode == 2 and "has no attribute 'NoSuchLaw'" in bad.stderr and not (tmp_path / "bad").exists()
