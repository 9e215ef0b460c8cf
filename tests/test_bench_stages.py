"""The per-stage timing of a closed-loop period (experiments/bench/stages.py): the table adds up, every wrapped
entry point is restored, and the counts match what the controller does each period."""

from __future__ import annotations

import dataclasses

import mujoco
import pytest

from controller.controller import AdmittanceController
from experiments.bench import stages
from experiments.known_goal.campaign import TrialJob, trial_spec
from experiments.known_goal.config import CampaignConfig
from experiments.known_goal.trials import trial_list
from sim.ft_sensor import FtSensor
from sim.plant import Plant


def _spec(technique: str, time_limit_s: float = 2.0, engine: str = "reference"):
    """The trial's spec on the controller `engine` (the reference code: every stage is a call of its own)."""
    cfg = CampaignConfig().with_experiment(time_limit_s=time_limit_s)
    trial = next(t for t in trial_list(cfg.experiment) if t.technique == technique and t.rep == 0)
    spec = trial_spec(TrialJob(trial, cfg))
    return dataclasses.replace(spec, controller=dataclasses.replace(spec.controller, engine=engine))


@pytest.fixture(scope="module")
def vaf_table():
    return stages.measure_stages(_spec("VAF"))


def test_the_compiled_engine_runs_the_stages_in_one_call():
    rows = {s.stage: s for s in stages.measure_stages(_spec("VAF", engine="compiled")).stages}
    assert rows["compiled period"].calls_per_period == 1.0  # it is tried every period
    assert rows["compiled period"].us_per_period > 0.0
    # the reference's stages run only in the periods it refuses (the holds around the trial)
    assert rows["axis QP"].calls_per_period < 0.1 and rows["joint references (QP)"].calls_per_period < 0.1


def test_each_parent_is_its_children_plus_other_and_every_row_is_timed(vaf_table):
    rows = {s.stage: s for s in vaf_table.stages}
    assert [stages.ALL, *(s for s, _ in stages.STAGES)] == [r.stage for r in vaf_table.stages
                                                              if not r.stage.endswith(": other")]
    for stage in (stages.ALL, *(s for s, _ in stages.STAGES)):
        children = [r for r in vaf_table.stages if r.parent == stage]
        if children:
            assert sum(r.us_per_period for r in children) == pytest.approx(rows[stage].us_per_period, rel=1e-9)
            if stage != stages.ALL:
                assert rows[f"{stage}: other"].us_per_period >= -1.0  # a parent holds its children (jitter aside)
    assert stages.ALL + ": other" not in rows  # the whole is the sum of its parts
    assert rows["compiled period"].us_per_period == 0.0  # the reference engine
    for stage in ("operator", "controller", "axis QP", "joint references (QP)", "MuJoCo mj_step",
                  "loop checks (faults, end)", "hooks (log, fault tally)"):
        assert rows[stage].us_per_period > 0.0
    assert rows["period"].calls_per_period == 1.0 and rows["controller"].calls_per_period == 1.0
    # kinematics at the measured q and at q_ref every moving period (and the speed guard's chord)
    assert rows["kinematics"].calls_per_period >= 1.9
    # the axis QP runs in the periods the VAF solves (not at the goal, not while held)
    assert 0.5 < rows["axis QP"].calls_per_period <= rows["parameter law"].calls_per_period <= 1.0
    assert 0.0 <= vaf_table.timer_overhead_us_per_call < 5.0  # 0: hidden by other load (minima of 7 runs)
    assert vaf_table.periods > 100


def test_a_constant_law_has_no_axis_qp_and_the_same_row_layout():
    table = stages.measure_stages(_spec("IAF-L", 1.0))
    rows = {s.stage: s for s in table.stages}
    assert rows["axis QP"].us_per_period == 0.0 and rows["axis QP"].calls_per_period == 0.0
    assert [r.stage for r in table.stages] == [r.stage for r in stages.measure_stages(_spec("VAF", 1.0)).stages]


def test_the_timers_are_removed_after_the_trial(vaf_table):
    """Class methods shadowed by instance attributes are unshadowed; module functions put back."""
    spec = _spec("VAF", 0.5)
    before = mujoco.mj_step
    stages.measure_stages(spec)
    assert mujoco.mj_step is before
    from sim.trial import _kinematics

    kin = _kinematics()
    assert "compute" not in vars(kin) and "grip_position" not in vars(kin)
    ctl = AdmittanceController(dataclasses.replace(spec.controller), kin)
    assert "step" not in vars(ctl)
    assert Plant.advance is Plant.__dict__["advance"] and FtSensor.read is FtSensor.__dict__["read"]


def test_depth_follows_the_nesting(vaf_table):
    assert stages.depth(vaf_table, stages.ALL) == 0
    assert stages.depth(vaf_table, "period") == 1
    assert stages.depth(vaf_table, "controller") == 2
    assert stages.depth(vaf_table, "axis QP") == 4
    assert stages.depth(vaf_table, "plant: other") == 3
