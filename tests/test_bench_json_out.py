"""`--out FILE` on `vaf bench ...` and `vaf gym-baselines`: the JSON file holds the typed result's numbers, a bad path
fails in one line with exit code 2 before anything is measured, and the file is replaced atomically."""

from __future__ import annotations

import datetime
import json
import math
import os
import time

import pytest

from experiments.bench import axis_campaign, axis_fidelity, json_out, qp, sim
from experiments.bench import controller as bench_controller
from experiments.bench.json_out import Target, check_out_file, plain, write_json_atomic
from experiments.errors import ExperimentConfigError
from experiments.learning import baselines

pytestmark = pytest.mark.usefixtures("in_tmp")  # tests/conftest.py

# (argv with the command's smallest settings, module, the function that measures: wrapped to see its result)
COMMANDS = {
    "bench controller": (["bench", "controller", "--periods", "100"], bench_controller, "measure"),
    "bench sim": (["bench", "sim", "--trials", "1", "--campaign-volunteers", "1", "--campaign-reps", "1", "--workers", "1"],
                  sim, "measure"),
    "bench qp": (["bench", "qp", "--calls", "20", "--states", "4", "--iter-sample", "2", "--solvers", "daqp,nlp-sqp"],
                 qp, "record"),
    "bench axis-fidelity": (["bench", "axis-fidelity", "--states", "1", "--solvers", "nlp-sqp"], axis_fidelity, "run"),
    "bench axis-campaign": (["bench", "axis-campaign", "--volunteers", "1", "--reps", "1", "--workers", "1"],
                            axis_campaign, "measure"),
    "gym-baselines": (["gym-baselines", "--episodes", "1"], baselines, "score_techniques"),
}


def capture(monkeypatch, module, name: str) -> list:
    """Wrap module.name so that every value it returns is kept in the list returned."""
    seen = []
    real = getattr(module, name)

    def wrapper(*args, **kwargs):
        seen.append(real(*args, **kwargs))
        return seen[-1]

    monkeypatch.setattr(module, name, wrapper)
    return seen


def run_with_out(run_cli, monkeypatch, tmp_path, command: str) -> tuple[dict, list, str]:
    argv, module, name = COMMANDS[command]
    seen = capture(monkeypatch, module, name)
    out = tmp_path / "x.json"
    code, stdout, err = run_cli([*argv, "--out", str(out)])
    assert code == 0, err
    assert os.listdir(tmp_path) == ["x.json"]  # no temporary file left behind
    report = json.loads(out.read_text())
    assert report["command"] == command
    created = datetime.datetime.fromisoformat(report["created_utc"])
    assert created.utcoffset() == datetime.timedelta(0)
    assert abs((datetime.datetime.now(datetime.timezone.utc) - created).total_seconds()) < 600
    m = report["machine"]
    assert isinstance(m["platform"], str) and m["python_version"].count(".") == 2 and m["cpu_count"] >= 1
    assert set(report) == {"command", "created_utc", "machine", "parameters", "results"}
    return report, seen, stdout


def last_json_line(stdout: str) -> dict:
    return json.loads(stdout.strip().splitlines()[-1])


def test_bench_controller_out(run_cli, monkeypatch, tmp_path):
    report, seen, stdout = run_with_out(run_cli, monkeypatch, tmp_path, "bench controller")
    (result,) = seen
    assert report["parameters"] == {"periods": 100, "seed": 0}
    r = report["results"]
    assert r["vaf_step"] == {"median_us": result.vaf_step.median_us, "p99_us": result.vaf_step.p99_us}
    assert r["iaf_step"]["p99_us"] == result.iaf_step.p99_us and r["axis_qp_solve"]["median_us"] == result.qp.median_us
    assert r["axis_qp_solve"]["solves"] == result.qp_solves > 0
    t = r["targets"]["vaf_step_median_us"]
    assert t == {"value": result.vaf_step.median_us, "comparison": "<=", "limit": 20.0,
                 "met": result.vaf_step.median_us <= 20.0}
    assert set(r["targets"]) == {"vaf_step_median_us", "vaf_step_p99_us", "axis_qp_solve_median_us"}
    assert last_json_line(stdout) == result.summary()  # the printed line, as before
    assert f"{result.vaf_step.median_us:>14.1f}" in stdout


def test_bench_sim_out(run_cli, monkeypatch, tmp_path):
    report, seen, stdout = run_with_out(run_cli, monkeypatch, tmp_path, "bench sim")
    (result,) = seen
    assert report["parameters"] == {"trials": 1, "campaign_volunteers": 1, "campaign_reps": 1, "workers": 1}
    r = report["results"]
    assert r["closed_loop"]["wall_rtf"] == [x.wall for x in result.closed_loop]
    assert r["closed_loop"]["cpu_median_rtf"] == result.spread("closed_loop", "cpu").median
    assert len(r["mujoco_only"]["wall_rtf"]) == r["mujoco_only"]["repeats"] == 3
    assert r["mujoco_only"]["wall_min_rtf"] <= r["mujoco_only"]["wall_median_rtf"] <= r["mujoco_only"]["wall_max_rtf"]
    c = r["campaign"]  # `vaf campaign` run in a fresh process, timed start to exit
    assert c == {"workers": 1, "volunteers": 1, "reps": 1, "trials": 4, "wall_s": result.campaign_wall_s,
                 "trials_per_s": pytest.approx(4 / result.campaign_wall_s)}
    assert r["full_campaign"] == {"trials": 200, "s": pytest.approx(50 * c["wall_s"]), "measured": False}
    assert "scaled from 4 trials" in stdout
    rtf = r["targets"]["closed_loop_wall_rtf_median"]
    assert rtf["value"] == r["closed_loop"]["wall_median_rtf"] and rtf["met"] == (rtf["value"] >= 100.0)
    assert r["targets"]["full_campaign_s"]["comparison"] == "<="
    assert r["mujoco_only_over_closed_loop"] == pytest.approx(r["mujoco_only"]["wall_median_rtf"]
                                                               / r["closed_loop"]["wall_median_rtf"])
    for t in ("VAF", "IAF-L"):  # the per-stage table, and its targets
        stages = r["stages_us_per_period"][t]
        key = t.lower().replace("-", "_")
        assert r["targets"][f"{key}_period_us"]["value"] == stages["all included"] > stages["period"]
        assert r["targets"][f"{key}_operator_us"] == {"value": stages["operator"], "comparison": "<=", "limit": 5.0,
                                                     "met": stages["operator"] <= 5.0}
        assert f"{stages['controller']:10.1f}" in stdout
    assert "MISSED" in stdout or "MET" in stdout
    w = r["warm_up"]  # the one-off costs, reported apart from the rates
    assert w == result.warm_up._asdict() and set(w["controller_build_s"]) == {"VAF", "IAF-L"}
    assert 0.0 < w["kinematics_build_s"] < 5.0 and 0.0 < w["plant_build_s"] < 5.0 and 0.05 < w["worker_imports_s"] < 60.0
    assert all(0.0 < s < 5.0 for s in w["controller_build_s"].values())
    assert 0.0 < w["kernels_cached_s"] < w["kernels_compile_s"] < 120.0  # numba's cache spares the compilation
    assert f"worker imports {w['worker_imports_s']:.2f} s" in stdout
    env = r["targets"]["gym_env_steps_per_s"]
    assert env["value"] == r["gym_env"]["steps_per_s"] == result.env_steps_per_s > 0 and env["comparison"] == ">="
    assert last_json_line(stdout) == result.summary()


def test_bench_qp_out(run_cli, monkeypatch, tmp_path):
    report, _, stdout = run_with_out(run_cli, monkeypatch, tmp_path, "bench qp")
    assert report["parameters"] == {"calls": 20, "states": 4, "nlp_calls": 20, "iter_sample": 2,
                                    "solvers": ["daqp", "nlp-sqp"]}
    r = dict(report["results"])
    targets = r.pop("targets")
    assert r == last_json_line(stdout)  # every statistic printed, as numbers
    sqp = r["nlp_solvers"]["nlp-sqp"]
    for label in ("trajectory", "random"):
        p99 = targets[f"nlp-sqp_{label}_p99_us"]
        assert p99["value"] == sqp[label]["us"]["p99_us"] and p99["limit"] == 4000.0
        assert p99["met"] == sqp[label]["p99_within_4ms"]
        assert targets[f"nlp-sqp_{label}_max_us"]["met"] == sqp[label]["worst_within_4ms"]
    assert r["solvers"]["daqp"]["axis_qp_us"]["median_us"] > 0.0


def test_bench_axis_fidelity_out(run_cli, monkeypatch, tmp_path):
    report, seen, _ = run_with_out(run_cli, monkeypatch, tmp_path, "bench axis-fidelity")
    (rows,) = seen
    assert report["parameters"] == {"states_per_zone": 1, "seed": 0, "solvers": ["nlp-sqp"]}
    zones = report["results"]["zones"]
    assert [z["zone"] for z in zones] == list(axis_fidelity.ZONES)
    for z, row in zip(zones, rows, strict=True):
        assert z["n"] == row.n and z["nlp_not_optimal"] == row.nlp_not_optimal
        expected = [*row.angle_deg, *row.qp_violation_mm, *row.nlp_us]
        got = [z[k] for k in ("angle_median_deg", "angle_p99_deg", "angle_max_deg", "qp_exact_violation_median_mm",
                              "qp_exact_violation_max_mm", "nlp_median_us", "nlp_p99_us", "nlp_max_us")]
        assert got == [None if math.isnan(v) else v for v in expected]


def test_bench_axis_campaign_out(run_cli, monkeypatch, tmp_path):
    report, seen, stdout = run_with_out(run_cli, monkeypatch, tmp_path, "bench axis-campaign")
    (result,) = seen
    assert report["parameters"] == {"solver": "nlp-sqp", "volunteers": 1, "reps": 1, "workers": 1}
    r = report["results"]
    assert r["released"] == result.released and r["axis_solver_failures_periods"] == result.axis_solver_failures
    assert list(r["paired"]) == ["completion_time_s", "position_error_mm", "path_length_m", "energy_abs_J"]
    for stat, key in zip(result.paired, r["paired"], strict=True):
        p = r["paired"][key]
        assert (p["median_daqp"], p["median_other"], p["median_diff"]) == (stat.median_qp, stat.median_other,
                                                                            stat.median_diff)
        assert (p["ci95_low"], p["ci95_high"], p["wilcoxon_p"], p["n_pairs"]) == (*stat.ci95, stat.wilcoxon_p, 1)
        assert f"{stat.median_qp:10.4f}" in stdout
    assert [t["solver"] for t in r["trials"]] == ["daqp", "nlp-sqp"]
    assert r["trials"][0]["completion_time_s"] == result.trials[0].completion_time_s


def test_gym_baselines_out(run_cli, monkeypatch, tmp_path):
    report, seen, stdout = run_with_out(run_cli, monkeypatch, tmp_path, "gym-baselines")
    (scores,) = seen
    assert report["parameters"] == {"env": "vaf/ManualGuidance-v0", "episodes": 1, "seed": 0, "action_every": 5,
                                    "techniques": list(baselines.TECHNIQUES)}
    techniques = report["results"]["techniques"]
    assert list(techniques) == list(baselines.TECHNIQUES)
    printed = last_json_line(stdout)["techniques"]
    for s in scores:
        t = techniques[s.technique]
        assert {k: v for k, v in t.items() if k != "per_episode"} == printed[s.technique]
        assert t["return_mean"] == s.return_mean and t["returns"] == [e.episode_return for e in s.episodes]
        (e,) = t["per_episode"]
        assert e["return"] == s.episodes[0].episode_return and e["end"] == s.episodes[0].end
        assert list(e["terms"].values()) == list(s.episodes[0].terms)


# --- bad --out: one line, exit code 2, nothing measured ---


def _bad_paths(tmp_path) -> dict[str, tuple[str, str]]:
    """name -> (--out value, words the error must hold)."""
    (tmp_path / "a_file").write_text("x")
    return {
        "folder": (str(tmp_path), "is an existing folder"),
        "missing parent": (str(tmp_path / "nope" / "x.json"), "does not exist"),
        "parent is a file": (str(tmp_path / "a_file" / "x.json"), "is not a folder"),
    }


@pytest.mark.parametrize("command", list(COMMANDS))
@pytest.mark.parametrize("bad", ["folder", "missing parent", "parent is a file"])
def test_a_bad_out_fails_fast_without_running(run_cli, monkeypatch, tmp_path, command, bad):
    argv, module, name = COMMANDS[command]

    def must_not_run(*args, **kwargs):
        raise AssertionError(f"{command} started measuring despite a bad --out")

    monkeypatch.setattr(module, name, must_not_run)
    if command == "bench qp":
        monkeypatch.setattr(qp, "Kinematics", must_not_run)  # the first thing qp builds
    out, words = _bad_paths(tmp_path)[bad]
    t0 = time.perf_counter()
    code, stdout, err = run_cli([*argv, "--out", out])
    assert time.perf_counter() - t0 < 1.0
    assert code == 2 and stdout == ""
    assert err.count("\n") == 1 and f"--out {out!r}" in err and words in err and "Traceback" not in err


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="no /proc here")
def test_a_folder_no_file_can_be_created_in_is_refused(run_cli):
    """/proc refuses new files even to root (which passes every permission check)."""
    code, _, err = run_cli(["bench", "controller", "--out", "/proc/x.json"])
    assert code == 2 and err.count("\n") == 1
    assert "--out '/proc/x.json': its folder '/proc' cannot be written in" in err


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0, reason="root may write anywhere")
def test_read_only_places_are_refused(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    ro_file = tmp_path / "ro.json"
    ro_file.write_text("{}")
    ro_file.chmod(0o444)
    try:
        with pytest.raises(ExperimentConfigError, match="cannot be written in"):
            check_out_file(ro / "x.json")
        with pytest.raises(ExperimentConfigError, match="read-only"):
            check_out_file(ro_file)
    finally:
        ro.chmod(0o755)


def test_python_m_baselines_reports_a_bad_out_in_one_line(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        baselines.main(["--episodes", "1", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and err.count("\n") == 1 and str(tmp_path) in err


# --- the file itself ---


def test_an_interrupted_run_leaves_the_previous_file_whole(run_cli, monkeypatch, tmp_path):
    out = tmp_path / "x.json"
    out.write_text('{"previous": true}\n')

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(bench_controller, "measure", interrupted)
    code, _, _ = run_cli(["bench", "controller", "--periods", "10", "--out", str(out)])
    assert code == 130 and json.loads(out.read_text()) == {"previous": True}


def test_write_json_atomic_replaces_or_keeps_the_old_file(monkeypatch, tmp_path):
    out = tmp_path / "x.json"
    write_json_atomic(out, {"a": 1})
    write_json_atomic(out, {"a": 2})
    assert json.loads(out.read_text()) == {"a": 2}

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(json_out.os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk full"):
        write_json_atomic(out, {"a": 3})
    assert os.listdir(tmp_path) == ["x.json"]  # the temporary file is removed
    assert json.loads(out.read_text())["a"] == 2


def test_plain_makes_json_data():
    t = Target(5.0, "<=", 4.0)
    data = plain({"t": t, "nan": math.nan, "tuple": (1, 2.5), "numpy": __import__("numpy").float64(0.5)})
    assert data == {"t": {"value": 5.0, "comparison": "<=", "limit": 4.0, "met": False}, "nan": None,
                    "tuple": [1, 2.5], "numpy": 0.5}
    assert type(data["numpy"]) is float
    assert Target(50.0, ">=", 50.0).met
    json.dumps(data, allow_nan=False)
