"""`vaf stability --stages`: the sweep with the controller's stability stages, the minima per stage, and the
known-goal campaign with the stages (experiments/stability/stage_campaign.py)."""

import argparse
import dataclasses
import json
import math

import pytest

from experiments.cli.stability import stage_list, write_stages
from experiments.errors import ExperimentConfigError
from experiments.stability import stage_campaign as sc
from experiments.stability.sweep import (
    STAGES,
    StabilityConfig,
    StabilityJob,
    StabilityRow,
    analyse,
    constant_controller,
    simulate_point,
    with_stages,
)

SMALL = StabilityConfig(m_kg=(1.0, 2.0, 5.0, 10.0), d_Ns_per_m=(10.0, 20.0, 50.0, 100.0),
                        arm_stiffness_N_per_m=(1000.0, 4000.0), delay_periods=(3, 6))


def rows(cfg, unstable):
    return [StabilityRow(n, m, d, k, 0.03 * k, ok, 0.0, 0.0, 1.0, 0.0, 0.0, ok, False, "released", "", 1)
            for n in cfg.delay_periods for m in cfg.m_kg for d in cfg.d_Ns_per_m for k in cfg.arm_stiffness_N_per_m
            for ok in [(n, m, d, k) not in unstable]]


def test_stage_names_parse_and_bad_ones_are_named():
    assert stage_list("none,tank,adaptive,both") == STAGES
    assert stage_list(" both ") == ("both",)
    for bad, match in (("none,none", "repeats"), ("tank,passive", "'passive'"), ("", "unknown")):
        with pytest.raises(argparse.ArgumentTypeError, match=match):
            stage_list(bad)
    with pytest.raises(ExperimentConfigError, match="stages"):
        StabilityConfig(stages="tanks")


@pytest.mark.parametrize("stage, tank, adaptive", [("none", False, False), ("tank", True, False),
                                                   ("adaptive", False, True), ("both", True, True)])
def test_each_stage_name_switches_its_stages(stage, tank, adaptive):
    c = constant_controller(5.0, 50.0, stage)
    assert (c.tank.enabled, c.oscillation.enabled) == (tank, adaptive)
    assert (c.admittance.m_kg, c.admittance.d_Ns_per_m, c.admittance.law) == (5.0, 50.0, "constant")
    assert with_stages(c, "none") == constant_controller(5.0, 50.0)


def test_the_tank_changes_nothing_for_a_constant_admittance():
    """The sweep's controller keeps m and d constant, so the tank never pays for a mass increase and never refuses:
    the tank's rows are the no-stage rows (why the tank alone cannot move the sweep's minima)."""
    cfg = dataclasses.replace(SMALL, duration_s=8.0, settle_s=2.0)
    none = simulate_point(StabilityJob(6, 2.0, 20.0, 4000.0, cfg))
    tank = simulate_point(StabilityJob(6, 2.0, 20.0, 4000.0, dataclasses.replace(cfg, stages="tank")))
    # the tank runs on the reference code, the row without it on the compiled period: equal but for rounding
    for field, a, b in zip(none._fields, none, tank):
        if isinstance(a, float):
            assert math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12) or (math.isnan(a) and math.isnan(b)), field
        else:
            assert a == b, field


def test_the_adaptation_damps_an_oscillating_point():
    cfg = dataclasses.replace(SMALL, duration_s=12.0, settle_s=4.0)
    none = simulate_point(StabilityJob(10, 2.0, 20.0, 4000.0, dataclasses.replace(cfg, delay_periods=(10,))))
    adaptive = simulate_point(StabilityJob(10, 2.0, 20.0, 4000.0, dataclasses.replace(cfg, delay_periods=(10,), stages="adaptive")))
    assert not none.stable and none.hf_rms_N > 10.0
    assert adaptive.hf_rms_N < none.hf_rms_N / 3  # the extra damping holds the oscillation far smaller


def test_the_minima_per_stage_are_written_per_delay(tmp_path):
    cfg = SMALL
    none = analyse(cfg, rows(cfg, {(3, 1.0, 10.0, 4000.0), (3, 2.0, 20.0, 4000.0), (6, 5.0, 50.0, 4000.0)}))
    both = analyse(cfg, rows(cfg, {(6, 1.0, 10.0, 1000.0)}))
    write_stages(cfg, {"none": none, "both": both}, tmp_path)
    data = json.loads((tmp_path / "stability.json").read_text())
    assert set(data["stages"]) == {"none", "both"}
    d3 = data["stages"]["none"]["per_delay"][0]
    assert d3["delay_ms"] == 12.0 and d3["line_critical"] == {"m_kg": 5.0, "d_Ns_per_m": 50.0}
    assert data["stages"]["none"]["recommended"] == {"m_min_kg": 10.0, "d_min_Ns_per_m": 100.0, "delay_periods": 3}
    assert data["stages"]["both"]["per_delay"][0]["line_critical_below_grid"] is True
    table = (tmp_path / "stages.md").read_text()
    assert "| 3 periods (12 ms) | 5 kg, 50 N·s/m | < 10 |" in table
    assert "| 6 periods (24 ms) | 10 kg, 100 N·s/m | 2 kg, 20 N·s/m |" in table


def test_the_stage_campaign_pairs_every_configuration_on_the_same_trials():
    cfg = sc.StageCampaignConfig(volunteers=2, reps=2, stages=("none", "adaptive"), delay_periods=(3,))
    js = sc.jobs(cfg)
    assert len(js) == 2 * 2 * 2 * 2 and len({j.key for j in js}) == len(js)
    seeds = {}
    for j in js:
        seeds.setdefault((j.volunteer, j.rep), set()).add(j.seed)
    assert all(len(s) == 1 for s in seeds.values()) and len({next(iter(s)) for s in seeds.values()}) == 4
    thesis = sc.controller_for(cfg, sc.MINIMA_THESIS, "none")
    rec = sc.controller_for(cfg, sc.MINIMA_RECOMMENDED, "adaptive")
    assert thesis.vaf.d_min_Ns_per_m == 100.0 and rec.vaf.d_min_Ns_per_m == 200.0
    assert rec.oscillation.enabled and not rec.tank.enabled and thesis.admittance.law == "vaf"


@pytest.mark.parametrize("bad, match", [({"d_min_recommended_Ns_per_m": 400.0}, "d_min_recommended"),
                                        ({"stages": ("tank", "tank")}, "stages"), ({"reps": 0}, "reps")])
def test_stage_campaign_config_is_validated(bad, match):
    with pytest.raises(ExperimentConfigError, match=match):
        sc.StageCampaignConfig(**bad)


def test_a_stage_campaign_trial_reports_its_metrics_and_stages():
    cfg = sc.StageCampaignConfig(volunteers=1, reps=1, stages=("both",), delay_periods=(3,))
    job = sc.jobs(cfg)[0]
    row = sc.simulate(job)
    assert row.end == "released" and row.reached and 0.0 <= row.tripped_share <= 1.0
    assert row.m_min_kg == pytest.approx(row.d_min_Ns_per_m / 10.0) and math.isfinite(row.hf_rms_N)
    assert row.completion_time_s > 0 and row.impulse_Ns > 0
    table = "\n".join(sc.render(cfg, [row]))
    assert "| 12 ms | thesis (10 kg, 100 N·s/m) | both | 1 |" in table
