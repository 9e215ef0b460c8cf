"""A trial's loop: `sim.closed_loop.ClosedLoop` period after period, with hooks, until release, fault or timeout.

Per period: `before_period` hooks; the closed loop's period (operator -> FT sensor -> fault injector ->
controller -> plant, sim/closed_loop.py); `after_period` hooks get the `PeriodRecord`; then the loop checks
for a fault and for the end of the trial. Hooks attach recorders and metrics without touching the loop
(dm_control's vocabulary).

After the trial, whether the operator let go or the time ran out, the loop runs `limits.hands_off_check_s`
more periods hands off, with the handle's enabling switch released (`Measurement.enabled = False`): the robot
must hold and the controller checks that the sensor reads zero (a bias that appeared during the trial is found
here). Hooks see these periods only through an optional `after_hands_off(rec)` (the fault tally does; a
trajectory log, whose trial is over, does not). A controller fault in them ends the trial as that fault
(e.g. "sensor_bias"), with the trial's own end time.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple, Protocol

from sim.closed_loop import (  # noqa: F401 - the loop's vocabulary, re-exported
    ClosedLoop,
    Controller,
    End,
    Injector,
    LoopFault,
    LoopLimits,
    Operator,
    PeriodRecord,
    plant_fault,
)
from sim.ft_sensor import FtSensor
from sim.plant import Plant


class LoopOutcome(NamedTuple):
    end: End  # RELEASED | TIMEOUT (time limit reached, operator let go or not) | FAULT
    # NONE unless end is FAULT: a LoopFault, or the controller's fault names from the hands-off check
    # (e.g. "sensor_bias")
    fault: str
    t_end_s: float
    periods: int


class Hook(Protocol):
    def before_period(self, k: int, t_s: float) -> None: ...

    def after_period(self, rec: PeriodRecord) -> None: ...


def run(loop: ClosedLoop, hooks: tuple[Hook, ...] = (), stop: Callable[[], str] | None = None) -> LoopOutcome:
    """Run a set-up closed loop until release, fault or timeout, then the hands-off check. `stop`, called after
    every period, may end the trial as a fault by returning its reason (e.g. the virtual IRC5's "no_reference":
    the controller on the far side of the link stopped answering); "" goes on."""
    # The bound methods, looked up once for the whole trial rather than on every period
    period, status = loop.period, loop.status
    before = tuple(h.before_period for h in hooks)
    after = tuple(h.after_period for h in hooks)
    while True:
        k, t_s = loop.k, loop.t_next_s
        for f in before:
            f(k, t_s)
        rec = period()
        for f in after:
            f(rec)
        end, fault = status(rec)
        if not end and stop is not None:
            reason = stop()
            if reason:
                end, fault = End.FAULT, reason
        if end:
            break
    return finish(loop, rec, end, fault, hooks, stop)


def finish(loop: ClosedLoop, rec: PeriodRecord, end: End, fault: str, hooks: tuple[Hook, ...] = (),
           stop: Callable[[], str] | None = None) -> LoopOutcome:
    """A trial's outcome once its last period `rec` ended it (`end`, `fault`): its end time and, unless it ended
    as a fault, the hands-off check (the hooks' optional `after_hands_off` see its periods; `stop` as in `run`)."""
    T = loop.plant.cfg.period_s
    released = rec.operator is not None and bool(rec.operator.released)
    t_end_s = loop.k * T if end == End.TIMEOUT and not released else rec.t_s + T - loop.t0_s  # the hard stop: n T
    outcome = LoopOutcome(end, fault, t_end_s, loop.k)
    if end == End.FAULT:
        return outcome
    watchers = [h.after_hands_off for h in hooks if hasattr(h, "after_hands_off")]
    tail_fault = loop.hands_off_check(loop.limits.hands_off_check_s, watchers)
    if not tail_fault and stop is not None:
        tail_fault = stop()  # e.g. the link stalled during the hands-off check
    return outcome._replace(end=End.FAULT, fault=tail_fault) if tail_fault else outcome


def run_loop(
    plant: Plant,
    sensor: FtSensor,
    controller: Controller,
    operator: Operator,
    time_limit_s: float,
    hooks: tuple[Hook, ...] = (),
    limits: LoopLimits = LoopLimits(),
    injector: Injector | None = None,
) -> LoopOutcome:
    """Run one trial from the plant's current state (the controller already reset and tared)."""
    return run(ClosedLoop(plant, sensor, controller, operator, time_limit_s, limits, injector), hooks)
