"""The stability sweep: stiff-arm trials on the simulated plant, and the analysis of the stable region."""

import dataclasses

import pytest

from experiments.errors import ExperimentConfigError
from experiments.stability.sweep import (
    StabilityConfig,
    StabilityJob,
    StabilityRow,
    analyse,
    line_points,
    simulate_point,
    stable_points,
)

SHORT = StabilityConfig(duration_s=7.0, settle_s=4.0)  # the defaults, spelled out


def point(m_kg: float, d_Ns_per_m: float, k_N_per_m: float, delay: int = 3) -> StabilityRow:
    return simulate_point(StabilityJob(delay, m_kg, d_Ns_per_m, k_N_per_m, SHORT))


def test_very_low_mass_and_damping_oscillate_against_a_stiff_arm():
    row = point(1.0, 10.0, 4000.0)
    assert not row.stable
    assert row.index > 0.3 and row.hf_rms_N > 1.0


def test_iaf_h_is_stable_with_the_stiffest_arm_and_the_longest_delay():
    for k in (4000.0, 8000.0):
        row = point(40.0, 400.0, k, delay=10)
        assert row.stable, row
        assert row.index < 0.1


def _rows(cfg: StabilityConfig, unstable: set[tuple[int, float, float, float]]) -> list[StabilityRow]:
    return [
        StabilityRow(n, m, d, k, 0.03 * k, ok, 0.0, 0.0, 1.0, 0.0, ok, False, "released", "", 1)
        for n in cfg.delay_periods
        for m in cfg.m_kg
        for d in cfg.d_Ns_per_m
        for k in cfg.arm_stiffness_N_per_m
        for ok in [(n, m, d, k) not in unstable]
    ]


def test_analysis_finds_the_critical_point_on_the_mass_line_and_applies_the_margin():
    cfg = StabilityConfig(
        m_kg=(1.0, 2.0, 5.0, 10.0), d_Ns_per_m=(10.0, 20.0, 50.0, 100.0),
        arm_stiffness_N_per_m=(1000.0, 4000.0), delay_periods=(3, 6), margin=2.0,
    )
    # delay 3: only the stiff arm destabilises (1, 10) and (2, 20); delay 6 also (5, 50) and (10, 10)
    unstable = {(3, 1.0, 10.0, 4000.0), (3, 2.0, 20.0, 4000.0), (6, 1.0, 10.0, 4000.0), (6, 2.0, 20.0, 1000.0),
                (6, 5.0, 50.0, 4000.0), (6, 10.0, 10.0, 4000.0)}
    rec = analyse(cfg, _rows(cfg, unstable))
    assert line_points(cfg) == ((1.0, 10.0), (2.0, 20.0), (5.0, 50.0), (10.0, 100.0))
    d3, d6 = rec.per_delay
    assert d3.line_critical == (5.0, 50.0) and not d3.line_below_grid
    assert d6.line_critical == (10.0, 100.0)
    assert d3.thesis_m_critical_d_Ns_per_m == 10.0 and d3.thesis_m_below_grid
    assert d6.thesis_m_critical_d_Ns_per_m == 20.0 and not d6.thesis_m_below_grid
    assert d3.thesis_stable and d6.thesis_stable
    assert (d3.n_unstable, d6.n_unstable) == (2, 4)
    assert rec.delay_periods == 3
    assert (rec.m_min_kg, rec.d_min_Ns_per_m) == (10.0, 100.0)  # margin 2 x (5 kg, 50 N·s/m)
    assert stable_points(_rows(cfg, unstable), 6)[(2.0, 20.0)] is False  # one arm stiffness is enough


def test_an_unstable_top_of_the_line_gives_no_recommendation():
    cfg = StabilityConfig(m_kg=(1.0, 2.0), d_Ns_per_m=(10.0, 20.0), arm_stiffness_N_per_m=(4000.0,), delay_periods=(3,))
    rec = analyse(cfg, _rows(cfg, {(3, 2.0, 20.0, 4000.0)}))
    assert rec.per_delay[0].line_critical is None
    assert rec.m_min_kg is None and rec.d_min_Ns_per_m is None


def test_config_is_validated():
    with pytest.raises(ExperimentConfigError, match="m = d / 10"):
        StabilityConfig(m_kg=(1.0, 3.0), d_Ns_per_m=(20.0, 40.0))
    with pytest.raises(ExperimentConfigError, match="increasing"):
        StabilityConfig(d_Ns_per_m=(100.0, 50.0))
    with pytest.raises(ExperimentConfigError, match="delay_periods"):
        StabilityConfig(delay_periods=(3, 60))
    with pytest.raises(ExperimentConfigError, match="margin"):
        dataclasses.replace(SHORT, margin=0.5)
