"""`vaf multi-goal`: the goal sets drawn, the pairing of techniques, the inference summary, and an end-to-end run."""

import csv
import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.goal_inference import GoalInferenceConfig
from experiments.cli import main
from experiments.errors import ExperimentConfigError
from experiments.multi_goal.experiment import (
    BELIEF_POINTS,
    MultiGoalExperimentConfig,
    MultiGoalJob,
    controller_config,
    draw_goal_set,
    inference_summary,
    simulate_trial,
    trial_list,
)


@given(seed=st.integers(0, 2**32), k=st.sampled_from([2, 3, 5, 8]), volunteer=st.integers(0, 50), rep=st.integers(0, 5))
@settings(max_examples=25, deadline=None)
def test_goal_sets_lie_in_the_area_apart_and_reproducible(seed, k, volunteer, rep):
    cfg = MultiGoalExperimentConfig(seed=seed)
    goals, true = draw_goal_set(cfg, k, volunteer, rep)
    assert len(goals) == k and 0 <= true < k
    for i, g in enumerate(goals):
        r = math.hypot(*g)
        assert cfg.goal_radius_range_m[0] <= r <= cfg.goal_radius_range_m[1]
        assert cfg.goal_angle_deg[0] <= math.degrees(math.atan2(g[1], g[0])) <= cfg.goal_angle_deg[1]
        assert cfg.goal_distance_range_m[0] <= math.dist(g, cfg.p_start_world_m[:2]) <= cfg.goal_distance_range_m[1]
        assert all(math.dist(g, h) >= cfg.min_separation_m for h in goals[:i])
    assert draw_goal_set(MultiGoalExperimentConfig(seed=seed, volunteers=3), k, volunteer, rep) == (goals, true)


def test_every_technique_of_a_goal_set_shares_goals_goal_and_seed():
    cfg = MultiGoalExperimentConfig(goals=(2, 3), volunteers=2, reps=2)
    trials = trial_list(cfg)
    assert len(trials) == 2 * 2 * 2 * 3 and len({t.key for t in trials}) == len(trials)
    for block in zip(trials[::3], trials[1::3], trials[2::3]):
        assert [t.technique for t in block] == ["MG-VAF", "VAF", "IAF-L"]
        assert len({(t.goal_set_xy_m, t.true_goal, t.seed) for t in block}) == 1
    seeds = [t.seed for t in trials[::3]]
    assert len(set(seeds)) == len(seeds)  # goal sets do not share seeds


def test_only_the_multi_goal_technique_gets_the_candidates_and_never_the_answer():
    cfg = MultiGoalExperimentConfig(goals=(3,), volunteers=1, reps=1, inference=GoalInferenceConfig(commit_threshold=0.8))
    mg, vaf, iaf = trial_list(cfg)
    c = controller_config(cfg, mg)
    assert c.admittance.law == "multi_goal" and c.goal_inference.commit_threshold == 0.8
    assert [g[:2] for g in c.goal_inference.goals_world_m] == list(mg.goal_set_xy_m)
    assert c.goal_inference.prior == ()  # uniform: the true goal is not favoured
    assert controller_config(cfg, vaf).admittance.law == "vaf" and controller_config(cfg, iaf).admittance.law == "constant"


@pytest.mark.parametrize(
    "bad, match",
    [
        ({"goals": (1,)}, r"goals\[0\]"),
        ({"goals": (2, 2)}, "distinct"),
        ({"goals": ()}, "non-empty"),
        ({"techniques": ("VAF", "IAF-M")}, "subset"),
        ({"min_separation_m": 0.0}, "min_separation_m"),
        ({"inference": GoalInferenceConfig(goals_world_m=((0.5, 0.0, 0.4),))}, "inference.goals_world_m"),
        ({"goal_radius_range_m": (0.2, 0.6)}, "keep-out"),
    ],
)
def test_bad_configuration_is_named(bad, match):
    with pytest.raises(ExperimentConfigError, match=match):
        MultiGoalExperimentConfig(**bad)


def test_impossible_goal_sets_are_reported():
    cfg = MultiGoalExperimentConfig(goals=(8,), min_separation_m=0.5)
    with pytest.raises(ExperimentConfigError, match="lower min_separation_m"):
        draw_goal_set(cfg, 8, 0, 0)


def test_inference_summary_of_a_committed_goal_sequence():
    t = np.arange(10) * 0.5
    # free, committed to 2 at t = 1.5, de-committed at 2.5, committed to 0 at 3.5 until the end
    committed = [-1, -1, -1, 2, 2, -1, -1, 0, 0, 0]
    first, t_first, decommits, final = inference_summary(committed, t, 1, 0)
    assert (first, decommits, final) == (2, 1, 0)
    assert t_first == pytest.approx(1.5 - 0.5)  # since the onset sample
    assert inference_summary([-1] * 4, t[:4], 0, 0)[:2] == (-1, pytest.approx(math.nan, nan_ok=True))
    assert inference_summary([], t[:0], 0, 0) == (-1, pytest.approx(math.nan, nan_ok=True), 0, -1)


def test_a_multi_goal_trial_reports_a_probability_profile_starting_at_the_prior():
    cfg = MultiGoalExperimentConfig(goals=(2,), volunteers=1, reps=1, within_person_variation=False)
    mg, vaf, _ = trial_list(cfg)
    row = simulate_trial(MultiGoalJob(mg, cfg))
    profile = row.belief_profile
    assert profile.shape == (BELIEF_POINTS,) and np.all((profile >= 0) & (profile <= 1))
    assert profile[0] == pytest.approx(0.5, abs=0.05)  # little evidence before the force onset
    assert row.end == "released" and row.rejected == 0
    if row.first_commit_goal >= 0:
        assert 0 < row.commit_time_s < row.completion_time_s and row.commit_fraction == pytest.approx(
            row.commit_time_s / row.completion_time_s)
    told = simulate_trial(MultiGoalJob(vaf, cfg))
    assert np.all(np.isnan(told.belief_profile)) and told.first_commit_goal == -1 and told.decommits == 0
    assert math.hypot(row.goal_x - told.goal_x, row.goal_y - told.goal_y) == 0.0


def test_cli_runs_writes_the_issue_columns_and_resumes(tmp_path, capsys):
    out = tmp_path / "mg"
    args = ["multi-goal", "--goals", "2", "--volunteers", "1", "--reps", "1", "--workers", "1", "--quiet", "--out", str(out)]
    assert main(args) == 0
    with open(out / "multi_goal.csv", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 3 and {r["technique"] for r in rows} == {"MG-VAF", "VAF", "IAF-L"}
    for column in ("technique", "goals", "first_commit_correct", "commit_time_s", "decommits", "completion_time_s",
                   "position_error_m"):
        assert column in rows[0]
    summary = (out / "summary.md").read_text(encoding="utf-8")
    assert "right first commitment" in summary and "| 2 |" in summary
    assert (out / "multi_goal.png").stat().st_size > 10_000
    capsys.readouterr()
    assert main(args) == 0
    assert "0 trial(s) run, 3 already done" in capsys.readouterr().out


@pytest.mark.parametrize("flag, value", [("--goals", "1"), ("--goals", "2,2"), ("--goals", "9"), ("--reps", "0")])
def test_cli_rejects_bad_flags_naming_them(flag, value, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["multi-goal", flag, value])
    assert exc.value.code == 2
    assert flag in capsys.readouterr().err


def test_cli_records_one_multi_goal_trial(tmp_path, capsys):
    path = tmp_path / "mg.rrd"
    assert main(["multi-goal", "--goals", "2", "--record", str(path)]) == 0
    assert path.stat().st_size > 10_000 and "MG-VAF, K=2" in capsys.readouterr().out
    from sim.recorder import records_belief

    assert records_belief(path)  # `vaf view --screenshot` then shows the belief plots in the law tab
    assert main(["multi-goal", "--record", str(tmp_path / "mg.txt")]) == 2


def test_config_file_round_trip(tmp_path):
    from controller.config import to_dict
    import tomli_w

    from experiments.sweeps.config import load_sweep_config

    cfg = MultiGoalExperimentConfig(goals=(3, 5), inference=GoalInferenceConfig(rationality_per_m=80.0))
    path = tmp_path / "c.toml"
    path.write_text(tomli_w.dumps(to_dict(cfg)), encoding="utf-8")
    assert load_sweep_config(MultiGoalExperimentConfig, path) == cfg
    assert load_sweep_config(MultiGoalExperimentConfig, path, {"reps": 1}) == dataclasses.replace(cfg, reps=1)
