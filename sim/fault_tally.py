"""What went wrong in the controller during one trial, reduced to a few numbers for the results tables.

A `FaultTally` hook reads every period's controller diagnostics. Its `FaultSummary` counts the periods in
which the controller held on a fault (and the time held), names the first fault and when it came, and
counts the periods in which either QP solver failed and in which the final speed check had to slow the
joint step down (the grip speed cap won over joint braking). A trial with no controller event has
`FaultSummary.NONE`'s values.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from controller.types import fault_names
from sim.loop import PeriodRecord

AXIS_QP_FAILED = "fallback_solver_failed"  # controller.axis_qp's status of a failed solve
AXIS_NLP_FAILED = "fallback_qp"  # controller.axis_nlp's: the NLP failed and the linearised QP stood in
JOINT_QP_FAILED = "failed"  # controller Diagnostics.joint_refs_status of a failed solve
_AXIS_FAILED = (AXIS_QP_FAILED, AXIS_NLP_FAILED)  # either axis status is a failed axis solve (built once)


class FaultSummary(NamedTuple):
    """Controller events of one trial (the columns the results tables carry, in this order)."""

    controller_fault: str  # the first fault the controller held on, e.g. "sensor_stale" ('' if none)
    controller_fault_t_s: float  # when it came, since the loop started [s] (nan if none)
    fault_periods: int  # periods the controller held on a fault
    held_s: float  # time held on a fault [s]
    axis_qp_failures: int  # periods whose axis solve failed (v1 fell back; for an NLP axis: to the QP's)
    joint_qp_failures: int  # periods whose joint-reference QP failed (the joints braked)
    speed_guard_periods: int  # periods whose joint step the final speed check scaled down


NO_FAULTS = FaultSummary("", math.nan, 0, 0.0, 0, 0, 0)
COLUMNS = FaultSummary._fields


class FaultTally:
    """Loop hook that builds a trial's FaultSummary."""

    def __init__(self, period_s: float) -> None:
        self._period_s = period_s
        self._t0_s: float | None = None
        self._first = ""
        self._first_t_s = math.nan
        self._fault_periods = 0
        self._axis_failures = 0
        self._joint_failures = 0
        self._guarded = 0

    def before_period(self, k: int, t_s: float) -> None:
        if self._t0_s is None:
            self._t0_s = t_s

    def after_period(self, rec: PeriodRecord) -> None:
        d = rec.step.diag
        if d.faults:
            self._fault_periods += 1
            if not self._first:
                self._first = fault_names(d.faults)
                self._first_t_s = rec.t_s - (self._t0_s if self._t0_s is not None else rec.t_s)
        if d.law.qp_status in _AXIS_FAILED:
            self._axis_failures += 1
        limits = d.limits
        if limits.joint_refs_status == JOINT_QP_FAILED:
            self._joint_failures += 1
        if limits.speed_guarded:
            self._guarded += 1

    def after_hands_off(self, rec: PeriodRecord) -> None:
        """The hands-off check after the trial (sim/loop.py) counts like any period."""
        self.after_period(rec)

    def summary(self) -> FaultSummary:
        return FaultSummary(
            self._first,
            self._first_t_s,
            self._fault_periods,
            self._fault_periods * self._period_s,
            self._axis_failures,
            self._joint_failures,
            self._guarded,
        )
