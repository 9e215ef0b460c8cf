"""`vaf bench axis-campaign`: paired statistics on identical trials with two axis solvers."""

from __future__ import annotations

import pytest

from experiments.bench.axis_campaign import AxisTrial, main, paired


def test_paired_statistics_of_known_differences():
    rows = []
    for v in range(6):
        rows.append(AxisTrial(v, 0, "daqp", "released", 10.0 + v, 0.003, 1.1, 18.0, 0))
        rows.append(AxisTrial(v, 0, "nlp-sqp", "released", 10.5 + v, 0.003, 1.1, 18.0, 0))
    stats = {s.metric: s for s in paired(rows, "nlp-sqp")}
    t = stats["completion time [s]"]
    assert t.median_diff == pytest.approx(0.5) and t.ci95 == pytest.approx((0.5, 0.5)) and t.n == 6
    assert t.wilcoxon_p < 0.05 and t.max_abs_diff == pytest.approx(0.5)
    e = stats["position error [mm]"]
    assert e.median_diff == 0.0 and e.wilcoxon_p == 1.0 and e.median_qp == pytest.approx(3.0)


@pytest.mark.slow
def test_one_volunteer_runs_end_to_end(capsys):
    assert main(["--volunteers", "1", "--reps", "1", "--workers", "1"]) == 0
    out = capsys.readouterr().out
    assert "released {'daqp': 1, 'nlp-sqp': 1}" in out and "completion time" in out


def test_bad_counts_are_usage_errors():
    with pytest.raises(SystemExit) as exc:
        main(["--volunteers", "0"])
    assert exc.value.code == 2
