"""How many trials met a controller event, per group (technique, condition, delay): the summaries' fault table.

A trial counts once per kind of event: it had a controller fault when the controller held on one for at least
a period, a solver failure when the axis QP or the joint-reference QP failed in at least one period, a
speed-guard event when the final speed check scaled a joint step down at least once; and it ended as a fault
when the loop stopped it (outcome end "fault": diverged physics, a joint at its stop, a sensor force beyond
range, or the controller's latched force stop "force_limit").
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Sequence
from typing import NamedTuple

from sim.fault_tally import FaultSummary


class FaultCounts(NamedTuple):
    """Trials of one group with each kind of controller event."""

    group: str
    n_trials: int
    controller_fault: int  # trials in which the controller held on a fault
    solver_failure: int  # trials with an axis-QP or a joint-QP failure
    axis_qp_failure: int
    joint_qp_failure: int
    speed_guard: int  # trials with a speed-guard event
    ended_fault: int  # trials the loop ended as a fault
    end_faults: tuple[tuple[str, int], ...]  # (loop fault, trials), most frequent first
    first_faults: tuple[tuple[str, int], ...]  # (first controller fault, trials), most frequent first


class TrialEvents(NamedTuple):
    """What the fault table needs of one trial."""

    faults: FaultSummary
    end: str  # the outcome: "released" | "timeout" | "fault"
    fault: str  # the loop's fault ('' unless end == "fault")


def count_faults(group: str, trials: Sequence[TrialEvents]) -> FaultCounts:
    """The counts of one group's trials."""
    f = [t.faults for t in trials]
    ended = [t.fault or "unnamed" for t in trials if t.end == "fault"]
    first = [s.controller_fault for s in f if s.controller_fault]
    return FaultCounts(
        group,
        len(trials),
        sum(s.fault_periods > 0 for s in f),
        sum(s.axis_qp_failures > 0 or s.joint_qp_failures > 0 for s in f),
        sum(s.axis_qp_failures > 0 for s in f),
        sum(s.joint_qp_failures > 0 for s in f),
        sum(s.speed_guard_periods > 0 for s in f),
        len(ended),
        tuple(Counter(ended).most_common()),
        tuple(Counter(first).most_common()),
    )


def _named(counts: Iterable[tuple[str, int]]) -> str:
    """'sensor_stale 2, nan\\|clock 1': a name's '|' (several flags at once) escaped for a markdown table."""
    return ", ".join(f"{name.replace('|', chr(92) + '|')} {n}" for name, n in counts)


def fault_table(counts: Sequence[FaultCounts], group_label: str) -> list[str]:
    """Markdown lines: one row per group, then one line on what the trials were."""
    lines = [
        f"| {group_label} | trials | controller fault (held) | solver failure (axis QP / joint QP) | speed guard | "
        "ended as a fault |",
        "|---|---|---|---|---|---|",
    ]
    for c in counts:
        held = f"{c.controller_fault}" + (f" ({_named(c.first_faults)})" if c.first_faults else "")
        ended = f"{c.ended_fault}" + (f" ({_named(c.end_faults)})" if c.end_faults else "")
        lines.append(f"| {c.group} | {c.n_trials} | {held} | {c.solver_failure} ({c.axis_qp_failure} / "
                     f"{c.joint_qp_failure}) | {c.speed_guard} | {ended} |")
    total = sum(c.controller_fault + c.solver_failure + c.speed_guard + c.ended_fault for c in counts)
    lines += [
        "",
        "Trials with at least one period of each event (a trial counts once per column; in brackets: the first "
        "fault the controller held on, and the loop fault that ended the trial). "
        + ("No trial had any controller event." if total == 0 else
           "Per-trial numbers are in the table's controller_fault ... speed_guard_periods columns."),
    ]
    return lines
