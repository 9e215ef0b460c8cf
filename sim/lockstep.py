"""Trials stepped together, one 4 ms period at a time: stiff-arm trials of one task in lockstep.

`run_trial` runs one trial's period after period (sim/closed_loop.py, sim/loop.py). `run_lockstep` runs N trials
that share a task, and so a clock and a time limit (the stability sweep's points), side by side: every period,
phase by phase over the trials still running,
  1. the operators: one `StiffArmBatch` step for all (human_model/stiff_arm_batch.py, numpy over the N rows, in
     place of N `Operator.step` calls);
  2. each trial's FT sensor read and controller step;
  3. each trial's plant advance (its own MjData on one shared MjModel: `Plant.sibling`);
  4. each trial's log row, fault tally and end check (`ClosedLoop.status`).
Within a trial these are the calls of `ClosedLoop.period` (its halves `control` and `actuate`) and of
`sim.loop.run`, in their order; what differs is that N operators are one numpy step and that each phase's code
runs N times in a row. A trial that ended leaves the lockstep and runs its hands-off check alone (`sim.loop.finish`).
Each trial's result is run_trial's (tests/test_lockstep.py holds them equal).

`unsupported(specs)` says why a set of trials needs run_trial instead: another operator than the synthetic human's
stiff arm (or one it cannot batch: tremor, force noise, visual correction), fault injection, or tasks, limits,
tare or sensor settings that differ between the trials.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from human_model.stiff_arm_batch import StiffArmBatch
from human_model.stiff_arm_batch import unsupported as batch_unsupported
from sim.errors import SimConfigError
from sim.fault_tally import FaultTally
from sim.loop import finish
from sim.trial import TrajectoryLog, TrialResult, TrialSpec, _plant, start_loop


class _Hand(NamedTuple):
    """What a lockstep period's record says of the operator (ClosedLoop.status and sim.loop.finish read it)."""

    released: bool


_HOLDING, _LET_GO = _Hand(False), _Hand(True)


def _no_operator(volunteer: Any, task: Any, seed: int) -> None:
    """The operator factory of a lockstep's loops: the operators are stepped outside them, as one batch."""
    return None


def unsupported(specs: Sequence[TrialSpec]) -> str:
    """Why these trials cannot run in one lockstep ('' when they can)."""
    if not specs:
        return "no trials"
    first = specs[0]
    if any(s.operator for s in specs):
        return "a plug-in operator"
    if any(s.sim.faults for s in specs):
        return "fault injection"
    for name in ("task", "sim.limits", "sim.tare_s", "sim.ft_sensor", "sim.plant.physics_dt_s",
                 "sim.plant.period_s", "controller.period_s"):
        if any(_attr(s, name) != _attr(first, name) for s in specs):
            return f"the trials' {name} differ"
    return batch_unsupported([s.volunteer for s in specs], first.task)


def _attr(obj: Any, name: str) -> Any:
    for part in name.split("."):
        obj = getattr(obj, part)
    return obj


def run_lockstep(specs: Sequence[TrialSpec]) -> list[TrialResult]:
    """Run the trials of `specs` side by side (module docstring); their results, in order. SimConfigError if
    they cannot run together (`unsupported`)."""
    reason = unsupported(specs)
    if reason:
        raise SimConfigError(f"these {len(specs)} trials cannot run in lockstep: {reason}; run them with run_trial")
    from controller.controller import AdmittanceController
    from sim.trial import _kinematics

    base = _plant(specs[0].sim.plant)  # this process's plant: its model is shared, its data is not used here
    loops = [start_loop(s, AdmittanceController(s.controller, _kinematics()), _no_operator, base.sibling(s.sim.plant))
             for s in specs]
    t0_s = loops[0].t0_s
    if any(loop.t0_s != t0_s for loop in loops):  # one tare for all: the clocks agree
        raise SimConfigError("the lockstep's trials did not start at the same time")
    operators = StiffArmBatch([s.volunteer for s in specs], specs[0].task)
    P = np.array([loop.state.p_world_grip for loop in loops])
    V = np.array([loop.state.v_world_grip for loop in loops])
    logs = [TrajectoryLog() for _ in specs]
    tallies = [FaultTally(s.sim.plant.period_s) for s in specs]
    for tally in tallies:
        tally.before_period(0, t0_s)  # all a tally's before_period does: note when the trial began
    outcomes: list[Any] = [None] * len(specs)
    records: list[Any] = [None] * len(specs)
    running = list(range(len(specs)))
    while running:
        t = loops[running[0]].t_next_s  # every running loop's
        out = operators.step(t - t0_s, P, V)
        F, x_d = out.force_world_N, out.p_world_intended
        hand = _LET_GO if out.released else _HOLDING
        for i in running:  # 2. sensors and controllers
            records[i] = loops[i].control(hand)
        for i in running:  # 3. plants
            loops[i].actuate(records[i], F[i])
        still = []
        for i in running:  # 4. the log, the tally and the end
            loop, rec = loops[i], records[i]
            logs[i].add(t, rec.plant.p_world_grip, rec.plant.v_world_grip, F[i], rec.step.diag, x_d[i])
            tallies[i].after_period(rec)
            end, fault = loop.status(rec)
            if end:
                outcomes[i] = finish(loop, rec, end, fault, (tallies[i],))
            else:  # the operators see the states of the trials that go on (an ended one's may be non-finite)
                P[i], V[i] = loop.state.p_world_grip, loop.state.v_world_grip
                still.append(i)
        running = still
    goal = np.asarray(specs[0].task.p_goal_world, float)
    return [TrialResult(outcome, log.result(t0_s), goal.copy(), tally.summary())
            for outcome, log, tally in zip(outcomes, logs, tallies)]

