"""`vaf bench qp` with the NLP solvers: the rows, the JSON keys and the argument checks, on a short run."""

from __future__ import annotations

import json

import pytest

from experiments.bench import qp as bench_qp


def test_a_short_run_prints_qp_and_nlp_rows_and_the_json_keys(capsys):
    bench_qp.main(["--calls", "40", "--states", "12", "--iter-sample", "5", "--solvers", "daqp,nlp-sqp,nlp-ipopt"])
    out = capsys.readouterr().out.splitlines()
    summary = json.loads(out[-1])
    assert summary["calls"] == 40 and summary["random_states"] == 12 and summary["nlp_calls"] == 40
    assert summary["nlp_budget_us"] == 4000.0
    assert summary["solvers"]["daqp"]["random_axis_qp_status"]
    for name in ("nlp-sqp", "nlp-ipopt"):
        nlp = summary["nlp_solvers"][name]
        for key, n in (("trajectory", 40), ("random", 12)):
            row = nlp[key]
            assert row["n"] == n and sum(row["status"].values()) == n
            assert row["non_optimal"] == n - row["status"].get("optimal", 0)
            assert 0.0 <= row["share_within_1ms"] <= row["share_within_4ms"] <= 1.0
            assert row["us"]["median_us"] <= row["us"]["p99_us"] <= row["us"]["max_us"]
            assert row["p99_within_4ms"] == (row["us"]["p99_us"] <= 4000.0)
            it = row["iterations"]
            assert it["n"] == 5 and 1 <= it["max"] and it["replay_max_dq_diff_rad"] < 1e-9  # the same solve
            worst = row["worst_solve"]
            assert worst["us"] == row["us"]["max_us"] and worst["iter_count"] >= 0 and worst["replay_us"] > 0.0
        angles = nlp["angle_to_daqp_deg"]
        assert angles["near_column"]["n"] + angles["uniform_outside_zones"]["n"] + angles["uniform_inside_a_zone"]["n"] \
            == angles["all"]["n"]
        assert angles["near_column"]["max"] < 1.0  # the exact and the linearised column agree closely just outside it
        assert sum(line.startswith(name) for line in out) == 3  # trajectory, random, angles
    assert "_results" not in out[-1] and "_random_results" not in out[-1]


def test_only_nlp_solvers_without_random_states(capsys):
    bench_qp.main(["--calls", "10", "--states", "0", "--iter-sample", "0", "--solvers", "nlp-sqp"])
    summary = json.loads(capsys.readouterr().out.splitlines()[-1])
    assert summary["solvers"] == {} and set(summary["nlp_solvers"]["nlp-sqp"]) == {"trajectory"}


@pytest.mark.parametrize(
    "argv",
    [["--solvers", "ipopt"], ["--calls", "10", "--nlp-calls", "20"], ["--states", "-1"], ["--iter-sample", "-1"]],
)
def test_bad_arguments_are_usage_errors(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        bench_qp.main(argv)
    assert exc.value.code == 2 and "nlp-ipopt" in capsys.readouterr().err
