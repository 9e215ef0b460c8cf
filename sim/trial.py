"""One trial, assembled: plant, FT sensor, controller, operator, hooks; and the trajectory log it leaves."""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from sim.errors import SimConfigError
from sim.ft_sensor import FtSensor, FtSensorConfig
from sim.fault_injection import FaultInjector, FaultSpec, check_fault_specs
from sim.fault_tally import FaultSummary, FaultTally
from sim.loop import Hook, LoopLimits, LoopOutcome, PeriodRecord, run_loop
from sim.plant import Plant, PlantConfig

R_WORLD_GRIP_DOWN = np.diag([-1.0, 1.0, -1.0])  # handle pointing down, as at the home pose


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

    controller: Any  # controller.config.ControllerConfig
    volunteer: Any  # human_model VolunteerParams
    task: Any  # human_model Task
    seed: int
    sim: SimConfig = field(default_factory=SimConfig)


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

    def before_period(self, k: int, t_s: float) -> None:
        pass

    def after_period(self, rec: PeriodRecord) -> None:
        d = rec.step.diag
        self._rows.append(
            (
                rec.t_s,
                rec.plant.p_world_grip,
                rec.plant.v_world_grip,
                rec.operator.force_world_N,
                d.f_world_N,
                d.m_xy_kg,
                d.d_xy_Ns_per_m,
                d.v1,
                rec.operator.diag.p_world_intended,
                d.holding,
            )
        )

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


@functools.lru_cache(maxsize=8)
def _controller(cfg: Any) -> Any:
    from controller.controller import AdmittanceController

    return AdmittanceController(cfg, _kinematics())


def start_configuration(p_world_grip: np.ndarray) -> np.ndarray:
    """Joint angles with the grip at a point and the handle pointing down."""
    kin = _kinematics()
    return kin.inverse_kinematics(np.asarray(p_world_grip, float), R_WORLD_GRIP_DOWN, kin.home_q_rad)


def hands_off_tare(plant: Plant, sensor: FtSensor, q_rad: np.ndarray, tare_s: float) -> np.ndarray:
    """Hold the robot at q_rad with hands off for tare_s and return the mean sensor reading (6,) to tare with,
    as an operator pressing "tare" before gripping the handle."""
    zeros6, zeros3 = np.zeros(6), np.zeros(3)
    samples = []
    for _ in range(int(round(tare_s / plant.cfg.period_s))):
        plant.advance(q_rad, zeros6, zeros3)
        samples.append(sensor.read(plant.data, plant.data.time)[0])
    return np.mean(samples, axis=0)


def run_trial(spec: TrialSpec, hooks: tuple[Hook, ...] = ()) -> TrialResult:
    """Run one trial: place the robot at the task's start, tare hands-off, then close the loop."""
    from human_model.operator import Operator

    if spec.controller.period_s != spec.sim.plant.period_s:
        raise SimConfigError(
            f"controller period_s={spec.controller.period_s} must equal sim.plant.period_s={spec.sim.plant.period_s}"
        )
    rng = np.random.default_rng(np.random.SeedSequence([spec.seed, 0x5E5]))
    plant = _plant(spec.sim.plant)
    task = spec.task
    q0 = start_configuration(task.p_start_world)
    plant.reset(q0, goal_xy=np.asarray(task.p_goal_world)[:2], start_xy=np.asarray(task.p_start_world)[:2])
    sensor = FtSensor(plant.model, spec.sim.ft_sensor, rng)
    controller = _controller(spec.controller)

    w_tare = hands_off_tare(plant, sensor, q0, spec.sim.tare_s)
    state = plant.state()
    controller.reset(state.q_rad, np.asarray(task.p_goal_world, float), plant.data.time, fresh=True)
    controller.tare(w_tare, state.q_rad)

    operator = Operator(spec.volunteer, task, spec.seed)
    log = TrajectoryLog()
    tally = FaultTally(plant.cfg.period_s)
    injector = FaultInjector(spec.sim.faults, plant.cfg.period_s) if spec.sim.faults else None
    t0 = plant.data.time
    outcome = run_loop(
        plant, sensor, controller, operator, task.time_limit_s, (log, tally, *hooks), spec.sim.limits, injector
    )
    if injector is not None:
        injector.finish(controller)  # a cached controller must not keep an injected solver failure
    return TrialResult(outcome, log.result(t0), np.asarray(task.p_goal_world, float), tally.summary())
