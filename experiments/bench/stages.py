"""Where one closed-loop period's time goes: each stage's wall time per 4 ms period, in one campaign trial.

The trial runs as `sim.trial.run_trial` runs it (its hooks: the trajectory log and the fault tally), with each
stage's entry point wrapped in a timer on this run's objects only (restored after): the loop's period, its
checks after the period (faults, end of trial) and the hooks; inside the period the operator's step, the FT
sensor's read, the controller's step and, inside it, the compiled period (controller/compiled_step.py, the
default engine: one call for every stage that follows, which then run only in the periods it refuses, the holds),
force preprocessing, kinematics, the parameter law (and its axis QP), the admittance filter, the safety layer, the
joint references (their QP) and the speed guard; the plant's advance and, inside it, MuJoCo's mj_step. Times are
inclusive (a stage contains the ones listed under it); "other" rows are the parent's time outside its children.
Each timed call costs the timer itself (`TimerOverhead`, measured on an empty call and reported beside the
table, not subtracted).
"""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, NamedTuple

import mujoco

ALL = "all included"
# (stage, parent): the table's rows in order, under ALL (their sum)
STAGES: tuple[tuple[str, str], ...] = (
    ("period", ALL),
    ("operator", "period"),
    ("FT sensor", "period"),
    ("controller", "period"),
    ("compiled period", "controller"),  # ControllerConfig.engine = "compiled": every stage below in one call
    ("force preprocessing", "controller"),
    ("kinematics", "controller"),
    ("parameter law", "controller"),
    ("axis QP", "parameter law"),
    ("admittance filter", "controller"),
    ("safety", "controller"),
    ("joint references (QP)", "controller"),
    ("speed guard", "controller"),
    ("plant", "period"),
    ("MuJoCo mj_step", "plant"),
    ("loop checks (faults, end)", ALL),
    ("hooks (log, fault tally)", ALL),
)


class StageCost(NamedTuple):
    stage: str
    parent: str
    us_per_period: float  # inclusive wall time per period [µs]
    calls_per_period: float


class StageTable(NamedTuple):
    technique: str
    periods: int
    stages: tuple[StageCost, ...]  # in STAGES order, with "<parent>: other" rows after each parent's children
    timer_overhead_us_per_call: float  # what one timed call adds [µs]

    def cost(self, stage: str) -> float:
        return next(s.us_per_period for s in self.stages if s.stage == stage)

    @property
    def timer_overhead_us_per_period(self) -> float:
        calls = sum(s.calls_per_period for s in self.stages if not s.stage.endswith(": other"))
        return calls * self.timer_overhead_us_per_call


class _Timer:
    def __init__(self) -> None:
        self.ns: dict[str, int] = defaultdict(int)
        self.calls: dict[str, int] = defaultdict(int)

    def timed(self, name: str, f: Callable[..., Any]) -> Callable[..., Any]:
        ns, calls, clock = self.ns, self.calls, time.perf_counter_ns

        def wrapper(*args: Any, **kwargs: Any) -> Any:
            t0 = clock()
            try:
                return f(*args, **kwargs)
            finally:
                ns[name] += clock() - t0
                calls[name] += 1

        return wrapper


@contextmanager
def _patched(targets: list[tuple[Any, str, str]], timer: _Timer) -> Iterator[None]:
    """Each (object, attribute, stage) wrapped for the duration; the originals put back after."""
    saved = []
    try:
        for obj, attr, name in targets:
            had = attr in vars(obj)  # False: a class's method, shadowed by the instance attribute set here
            original = getattr(obj, attr)
            saved.append((obj, attr, original, had))
            setattr(obj, attr, timer.timed(name, original))
        yield
    finally:
        for obj, attr, original, had in reversed(saved):
            if had:
                setattr(obj, attr, original)
            else:
                delattr(obj, attr)


def timer_overhead_us() -> float:
    """What wrapping adds to one call [µs]: the fastest of 7 runs of 20 000 timed empty calls minus the fastest of
    7 untimed (minima: other load on the machine only adds); 0 if noise hides it."""
    timer = _Timer()

    def empty() -> None:
        return None

    wrapped = timer.timed("x", empty)

    def run_ns(f: Callable[[], None]) -> int:
        t0 = time.perf_counter_ns()
        for _ in range(20_000):
            f()
        return time.perf_counter_ns() - t0

    plain = min(run_ns(empty) for _ in range(7))
    timed = min(run_ns(wrapped) for _ in range(7))
    return max(0.0, (timed - plain) / 20_000 / 1e3)


def measure_stages(spec: Any) -> StageTable:
    """One trial of `spec` (a sim.trial.TrialSpec) with every stage timed (module docstring)."""
    from controller.controller import AdmittanceController
    from sim.fault_tally import FaultTally
    from sim.loop import run
    from sim.trial import TrajectoryLog, _kinematics, start_loop

    controller = AdmittanceController(spec.controller, _kinematics())
    loop = start_loop(spec, controller)
    hooks = (TrajectoryLog(), FaultTally(loop.plant.cfg.period_s))
    c = controller
    targets = [(loop, "period", "period"), (loop.sensor, "read", "FT sensor"), (c, "step", "controller"),
               (c._force, "update", "force preprocessing"), (c.kin, "compute", "kinematics"),
               (c.kin, "grip_position", "kinematics"), (c._law, "update", "parameter law"),
               (c._filter, "step", "admittance filter"), (c._filter, "step_tensor", "admittance filter"),
               (c._safety, "limit_velocity", "safety"), (c._joint_refs, "step", "joint references (QP)"),
               (c, "_speed_guard", "speed guard"), (loop.plant, "advance", "plant"),
               (mujoco, "mj_step", "MuJoCo mj_step"), (loop, "status", "loop checks (faults, end)"),
               *((h, "after_period", "hooks (log, fault tally)") for h in hooks)]  # fmt: skip
    if loop.operator is not None:
        targets.append((loop.operator, "step", "operator"))
    if c._axis_qp is not None:
        targets.append((c._axis_qp, "solve", "axis QP"))
    if c._compiled is not None:  # the stages below it then run only in the periods it refuses (holds)
        targets.append((c._compiled, "step", "compiled period"))
    timer = _Timer()
    with _patched(targets, timer):
        run(loop, hooks)
    periods = timer.calls["period"]
    rows = [StageCost(stage, parent, timer.ns[stage] / periods / 1e3, timer.calls[stage] / periods)
            for stage, parent in STAGES]
    for stage, _ in STAGES:  # each parent's time outside its children
        children = [r for r in rows if r.parent == stage]
        if children:
            parent = next(r for r in rows if r.stage == stage)
            rows.append(StageCost(f"{stage}: other", stage, parent.us_per_period - sum(r.us_per_period for r in children),
                                  0.0))
    rows.insert(0, StageCost(ALL, "", sum(r.us_per_period for r in rows if r.parent == ALL), 0.0))
    return StageTable(spec.controller.admittance.law, periods, _nested_order(rows), timer_overhead_us())


def _nested_order(rows: list[StageCost]) -> tuple[StageCost, ...]:
    """Parents before children, each parent's 'other' row right after its last child (depth first)."""
    by_parent: dict[str, list[StageCost]] = defaultdict(list)
    for r in rows:
        by_parent[r.parent].append(r)
    ordered: list[StageCost] = []

    def visit(parent: str) -> None:
        for r in by_parent[parent]:
            ordered.append(r)
            if not r.stage.endswith(": other"):
                visit(r.stage)

    visit("")
    return tuple(ordered)


def depth(table: StageTable, stage: str) -> int:
    """How deep a row is nested (0: the period)."""
    parents = {s.stage: s.parent for s in table.stages}
    n, p = 0, parents.get(stage, "")
    while p:
        n, p = n + 1, parents.get(p, "")
    return n
