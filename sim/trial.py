"""One trial, assembled: plant, FT sensor, controller, operator, hooks; and the trajectory log it leaves."""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from controller.config import ControllerConfig
from controller.errors import ConfigError
from controller.plugins import checked, load
from human_model.params import VolunteerParams
from human_model.task import Task
from sim.closed_loop import ClosedLoop, Controller, Operator, OperatorFactory
from sim.errors import SimConfigError
from sim.ft_sensor import FtSensorConfig
from sim.fault_injection import FaultInjector, FaultSpec, check_fault_specs
from sim.fault_tally import FaultSummary, FaultTally
from sim.loop import Hook, LoopLimits, LoopOutcome, PeriodRecord, run
from sim.plant import Plant, PlantConfig

R_WORLD_GRIP_DOWN = np.diag([-1.0, 1.0, -1.0])
_NO_POINT = np.full(3, np.nan)  # handle pointing down, as at the home pose


@dataclass(frozen=True)
class SimConfig:
    plant: PlantConfig = field(default_factory=PlantConfig)
    ft_sensor: FtSensorConfig = field(default_factory=FtSensorConfig)
    limits: LoopLimits = field(default_factory=LoopLimits)
    tare_s: float = 0.1  # hands off: the controller averages this much sensor data to tare
    faults: tuple[FaultSpec, ...] = ()  # injected faults ([[sim.faults]] tables); none by default

    def __post_init__(self) -> None:
        if not (np.isfinite(self.tare_s) and self.plant.period_s <= self.tare_s <= 2.0):
            raise SimConfigError(f"sim.tare_s={self.tare_s!r} must be in [{self.plant.period_s}, 2] s (at least one period)")
        check_fault_specs(self.faults)


@dataclass(frozen=True)
class TrialSpec:
    """Everything that determines a trial (with the seed, it is reproducible)."""

    controller: ControllerConfig  # its admittance.law may name a plug-in law
    volunteer: VolunteerParams
    task: Task
    seed: int
    sim: SimConfig = field(default_factory=SimConfig)
    # "" for the synthetic human (human_model.Operator), or a plug-in "module:function" / "file.py:function":
    # function(volunteer, task, seed) -> an operator (sim.closed_loop.Operator)
    operator: str = ""

    def __post_init__(self) -> None:
        if self.operator:
            object.__setattr__(self, "operator", checked("operator", self.operator, SimConfigError))


class TrialLog(NamedTuple):
    """Per-period arrays of one trial (world frame, SI)."""

    t_s: np.ndarray  # (n,)
    p_grip: np.ndarray  # (n, 3) measured grip position
    v_grip: np.ndarray  # (n, 3) measured grip velocity
    f_hand: np.ndarray  # (n, 3) force the operator applied
    f_meas: np.ndarray  # (n, 3) force the controller used (after preprocessing)
    m_xy: np.ndarray  # (n,) virtual mass in the horizontal plane
    d_xy: np.ndarray  # (n,) virtual damping in the horizontal plane
    v1: np.ndarray  # (n, 3) ellipsoid easy axis
    p_intended: np.ndarray  # (n, 3) operator's intended hand point
    holding: np.ndarray  # (n,) bool, controller hold


class TrialResult(NamedTuple):
    outcome: LoopOutcome
    log: TrialLog
    p_goal_world: np.ndarray
    faults: FaultSummary  # what the controller held on, solver failures, speed-guard events


class TrajectoryLog:
    """Hook that keeps what the metrics and figures need."""

    def __init__(self) -> None:
        self._rows: list[tuple] = []
        self._append = self._rows.append  # bound once: after_period runs every period

    def before_period(self, k: int, t_s: float) -> None:
        pass

    def after_period(self, rec: PeriodRecord) -> None:
        plant, out = rec.plant, rec.operator
        p_intended = getattr(getattr(out, "diag", None), "p_world_intended", _NO_POINT)  # a plug-in may not say
        self.add(rec.t_s, plant.p_world_grip, plant.v_world_grip, out.force_world_N, rec.step.diag, p_intended)

    def add(self, t_s: float, p_grip: np.ndarray, v_grip: np.ndarray, f_hand: np.ndarray, diag: Any,
            p_intended: np.ndarray) -> None:
        """One period's row from its parts (a lockstep of trials, sim/lockstep.py, has no operator output):
        the period's time, the plant's grip state at its start, the hand force, the controller's Diagnostics and
        the operator's intended point."""
        law = diag.law
        self._append((t_s, p_grip, v_grip, f_hand, diag.f_world_N, law.m_xy_kg, law.d_xy_Ns_per_m, law.v1, p_intended,
                      diag.holding))

    def result(self, t0_s: float) -> TrialLog:
        if not self._rows:
            z3 = np.zeros((0, 3))
            return TrialLog(np.zeros(0), z3, z3, z3, z3, np.zeros(0), np.zeros(0), z3, z3, np.zeros(0, bool))
        cols = list(zip(*self._rows))
        t = np.asarray(cols[0], dtype=float) - t0_s
        arr = [np.asarray(c, dtype=float) for c in cols[1:9]]
        return TrialLog(t, *arr, np.asarray(cols[9], dtype=bool))


@functools.lru_cache(maxsize=1)
def _kinematics() -> Any:
    from controller.kinematics import Kinematics

    return Kinematics()


@functools.lru_cache(maxsize=4)
def _plant(cfg: PlantConfig) -> Plant:
    return Plant(cfg)


def start_configuration(p_world_grip: np.ndarray) -> np.ndarray:
    """Joint angles with the grip at a point and the handle pointing down."""
    kin = _kinematics()
    return kin.inverse_kinematics(np.asarray(p_world_grip, float), R_WORLD_GRIP_DOWN, kin.home_q_rad)


def run_trial(
    spec: TrialSpec,
    hooks: tuple[Hook, ...] = (),
    controller: Controller | None = None,
    operator: Operator | OperatorFactory | None = None,
    law: Any = None,
) -> TrialResult:
    """Run one trial: place the robot at the task's start, tare hands-off, then close the loop.

    `controller`: any object with AdmittanceController's reset/tare/step (sim.closed_loop.Controller); by default
    a new AdmittanceController of spec.controller, with `law` (a controller.vaf.ParameterLaw) in place of the
    one the configuration names if given. `operator`: an operator object (sim.closed_loop.Operator) or a
    factory (volunteer, task, seed) -> operator; by default spec.operator's plug-in, or the synthetic human."""
    if controller is not None and law is not None:
        raise SimConfigError("give run_trial a controller or a law for the default controller, not both")
    if controller is None:
        from controller.controller import AdmittanceController

        controller = AdmittanceController(spec.controller, _kinematics(), law=law)
    loop = start_loop(spec, controller, operator)
    log = TrajectoryLog()
    tally = FaultTally(loop.plant.cfg.period_s)
    outcome = run(loop, (log, tally, *hooks))
    if loop.injector is not None:
        loop.injector.finish(controller)  # the controller may be used again: it must not keep an injected failure
    return TrialResult(outcome, log.result(loop.t0_s), np.asarray(spec.task.p_goal_world, float), tally.summary())


def start_loop(spec: TrialSpec, controller: Controller, operator: Operator | OperatorFactory | None = None,
               plant: Plant | None = None) -> ClosedLoop:
    """The trial of `spec` set up with `controller` (the robot placed at the task's start, the hands-off tare,
    the controller reset and tared, the operator made): what `run_trial` runs, for a loop driven elsewhere (the
    virtual IRC5 of sim/virtual_irc5.py runs it with a controller on the far side of an EGM link). `plant`: the
    plant to run it on (default: this process's plant of spec.sim.plant, reused trial after trial)."""
    if spec.controller.period_s != spec.sim.plant.period_s:
        raise SimConfigError(
            f"controller period_s={spec.controller.period_s} must equal sim.plant.period_s={spec.sim.plant.period_s}"
        )
    rng = np.random.default_rng(np.random.SeedSequence([spec.seed, 0x5E5]))
    if plant is None:
        plant = _plant(spec.sim.plant)
    elif plant.cfg != spec.sim.plant:
        raise SimConfigError(f"the plant given runs {plant.cfg}, the trial asks for {spec.sim.plant}")
    task = spec.task
    if operator is None:
        operator = operator_factory(spec.operator)
    if isinstance(operator, type) or not hasattr(operator, "step"):  # a factory: made after the tare
        make_operator = functools.partial(operator, spec.volunteer, task, spec.seed)
    else:
        make_operator = lambda: operator  # noqa: E731 - the object itself
    injector = FaultInjector(spec.sim.faults, plant.cfg.period_s) if spec.sim.faults else None
    return ClosedLoop.start(
        plant, spec.sim.ft_sensor, rng, controller, start_configuration(task.p_start_world), task.p_goal_world,
        spec.sim.tare_s, make_operator, task.time_limit_s, spec.sim.limits, injector, task.p_start_world[:2],
    )  # fmt: skip


def operator_factory(reference: str) -> OperatorFactory:
    """The synthetic human for "", else the plug-in `reference` names (SimConfigError if it cannot be loaded)."""
    if not reference:
        from human_model.operator import Operator

        return Operator
    try:
        return load("operator", reference)
    except ConfigError as exc:
        raise SimConfigError(str(exc)) from None
