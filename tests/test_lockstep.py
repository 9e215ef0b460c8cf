"""Trials in lockstep (sim/lockstep.py) give exactly what run_trial gives each of them, and the stability sweep's
batches (experiments.stability.sweep.simulate_points) exactly simulate_point's rows.

The trials differ in their controller (mass, damping, the energy tank on the reference engine, a force stop low
enough to end one trial early as a fault), their arm stiffness and their plant delay, so they leave the lockstep at
different periods and take different controller paths. Every field of every log, the outcome and the fault
summary are compared for equality.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from experiments.stability.sweep import (
    StabilityConfig,
    StabilityJob,
    constant_controller,
    lockstep_key,
    simulate_point,
    simulate_points,
    stiff_arm_spec,
)
from experiments.sweeps.executors import Batching
from experiments.errors import ExperimentConfigError
from sim.errors import SimConfigError
from sim.fault_injection import FaultSpec
from sim.lockstep import run_lockstep, unsupported
from sim.plant import Plant, PlantConfig
from sim.trial import run_trial

CFG = StabilityConfig(duration_s=7.0, settle_s=4.0)


def _low_force_stop(cfg):
    return dataclasses.replace(cfg, safety=dataclasses.replace(cfg.safety, force_limit_N=6.0, force_release_N=2.0))


def _specs():
    points = [  # (controller, delay, arm stiffness)
        (constant_controller(10.0, 100.0), 3, 4000.0),
        (constant_controller(1.0, 10.0), 6, 8000.0),  # oscillates
        (constant_controller(40.0, 400.0), 3, 1000.0),
        (_low_force_stop(constant_controller(10.0, 100.0)), 3, 4000.0),  # its force stop ends it early
        (constant_controller(5.0, 50.0, "tank"), 10, 2000.0),  # the energy tank: the reference engine
    ]
    return [stiff_arm_spec(CFG, c, CFG.p_start_world_m, n, k) for c, n, k in points]


def _same(a, b) -> None:
    assert a.outcome == b.outcome
    assert a.faults == b.faults
    for name, x, y in zip(a.log._fields, a.log, b.log):
        assert x.shape == y.shape and np.array_equal(x, y, equal_nan=True), f"log.{name} differs"
    assert np.array_equal(a.p_goal_world, b.p_goal_world)


def test_every_trial_equals_its_run_trial() -> None:
    specs = _specs()
    assert unsupported(specs) == ""
    ref = [run_trial(s) for s in specs]
    ends = {(r.outcome.end, r.outcome.fault) for r in ref}
    assert ("fault", "force_limit") in ends and ("timeout", "") in ends  # both ways of leaving the lockstep
    assert len({r.outcome.periods for r in ref}) > 1
    for a, b in zip(ref, run_lockstep(specs)):
        _same(a, b)


def test_one_trial_alone_and_the_order_of_the_trials_change_nothing() -> None:
    specs = _specs()[:3]
    alone = run_lockstep(specs[1:2])[0]
    reversed_ = run_lockstep(specs[::-1])
    _same(alone, reversed_[1])
    _same(run_trial(specs[0]), reversed_[2])


def test_what_cannot_run_in_lockstep_is_named() -> None:
    specs = _specs()[:2]
    noisy = CFG.__class__(duration_s=7.0, tremor=True)
    assert "tremor" in unsupported([stiff_arm_spec(noisy, constant_controller(10.0, 100.0), CFG.p_start_world_m, 3, 1000.0)])
    assert "task" in unsupported([specs[0], dataclasses.replace(specs[1], task=dataclasses.replace(specs[1].task, time_limit_s=9.0))])
    assert "plug-in" in unsupported([dataclasses.replace(specs[0], operator="human_model.follower:Follower")])
    injected = dataclasses.replace(specs[0].sim, faults=(FaultSpec(kind="dropout", start_s=1.0),))
    assert "fault injection" in unsupported([dataclasses.replace(specs[0], sim=injected)])
    assert unsupported([]) == "no trials"
    with pytest.raises(SimConfigError, match="tremor"):
        run_lockstep([stiff_arm_spec(noisy, constant_controller(10.0, 100.0), CFG.p_start_world_m, 3, 1000.0)])


def test_sibling_plants_share_the_model_not_the_data() -> None:
    base = Plant(PlantConfig())
    other = base.sibling(PlantConfig(delay_periods=7))
    assert other.model is base.model and other.data is not base.data and other.cfg.delay_periods == 7
    q = np.array([0.1, 0.2, 0.3, 0.0, 0.5, 0.0])
    base.reset(q)
    other.reset(np.zeros(6))
    mujoco.mj_step(base.model, base.data, 4)
    assert np.array_equal(other.data.qpos[:6], np.zeros(6))
    with pytest.raises(SimConfigError, match="physics_dt_s"):
        base.sibling(PlantConfig(physics_dt_s=0.0005))


def test_the_sweeps_batches_give_simulate_points_rows() -> None:
    jobs = [StabilityJob(3, m, d, k, CFG) for m, d, k in ((10.0, 100.0, 4000.0), (1.0, 10.0, 8000.0), (2.0, 300.0, 1000.0))]
    assert simulate_points(tuple(jobs)) == tuple(simulate_point(j) for j in jobs)


def test_batches_group_by_key_in_job_order_and_refuse_a_bad_size() -> None:
    jobs = [StabilityJob(n, m, 100.0, 1000.0, CFG) for n in (3, 6) for m in (1.0, 2.0, 3.0)]
    jobs = jobs[::2] + jobs[1::2]  # delays interleaved
    chunks = Batching(simulate_points, lockstep_key, 2).chunks(jobs)
    assert [len(c) for c in chunks] == [2, 1, 2, 1]
    assert all(len({j.delay_periods for j in c}) == 1 for c in chunks)
    by_delay = [j for j in jobs if j.delay_periods == jobs[0].delay_periods] + [j for j in jobs if j.delay_periods != jobs[0].delay_periods]
    assert [j for c in chunks for j in c] == by_delay  # the first key's jobs first, each key's in job order
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ExperimentConfigError, match="batch size"):
            Batching(simulate_points, lockstep_key, bad).chunks(jobs)


def test_a_trial_whose_physics_diverge_leaves_and_the_others_go_on(monkeypatch) -> None:
    """One plant's state goes non-finite mid-trial (its delay marks it): that trial ends as the loop fault
    nonfinite_state, as in run_trial, and the operators of the others never see its NaN state."""
    advance = Plant.advance

    def diverging(self, q_ref, qd_ref, f):
        state = advance(self, q_ref, qd_ref, f)
        if self.cfg.delay_periods == 7 and self.data.time > 1.5:
            self.data.qpos[0] = np.nan
            return self.state()
        return state

    monkeypatch.setattr(Plant, "advance", diverging)
    specs = [stiff_arm_spec(CFG, constant_controller(10.0, 100.0), CFG.p_start_world_m, n, 4000.0) for n in (3, 7, 6)]
    ref = [run_trial(s) for s in specs]
    assert (ref[1].outcome.end, ref[1].outcome.fault) == ("fault", "nonfinite_state")
    assert ref[0].outcome.end == ref[2].outcome.end == "timeout"
    for a, b in zip(ref, run_lockstep(specs)):
        _same(a, b)


def test_the_law_sweeps_batches_give_its_simulate_points_rows() -> None:
    from experiments.stability import law_sweep as ls

    cfg = ls.LawSweepConfig(duration_s=7.0)
    jobs = tuple(ls.LawJob(law, floor, 3, k, cfg) for law, floor, k in
                 ((ls.REFERENCE, 50.0, 8000.0), ("VAF", 30.0, 4000.0), ("VAF", 100.0, 1000.0)))
    batched, alone = ls.simulate_points(jobs), tuple(ls.simulate_point(j) for j in jobs)
    for a, b in zip(batched, alone):  # field by field: NaN (an unused law statistic) equals NaN
        assert all(x == y or (x != x and y != y) for x, y in zip(a, b)), (a, b)
