"""The closed loop, once: plant, FT sensor, controller and operator coupled one 4 ms period at a time.

`ClosedLoop.start` sets a trial up (robot placed at rest, hands-off tare, controller reset); `period` runs
one period in this order:
  1. the operator perceives the true grip position and velocity (it applies its own delays) and returns
     the force its hand applies at the grip (or an external push replaces it: the interactive session);
  2. the FT sensor is read (100 Hz sample-and-hold of the wrench after the previous period's physics);
  3. a fault injector, if any, corrupts what the controller receives (sim/fault_injection.py);
  4. the controller turns the measurement into joint references;
  5. the plant queues them (servo dead time), applies the hand force and steps the physics.
`control` runs steps 2-4 and `actuate` step 5: the halves a lockstep of trials calls phase by phase
(sim/lockstep.py, its operators stepped as one batch).
`status` judges the period that just ran (fault, release, timeout); `hands_off_check` runs the periods
after a trial with the operator's hand off and the handle's enabling switch released.

`sim.loop.run_loop` (trials, with hooks), the lockstep, the Gymnasium environment and the interactive session
are thin layers over this class; none of them repeats the period.

A trial ends as a fault when the physics diverged, a joint hit its stop, the physical sensor reading is
beyond the sensor's range or not finite (one rule: `not |F_i| <= range`, so NaN and inf alike), or the
controller latched its force stop (the operator pushed beyond the safety limit: the task is over).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol

import numpy as np

from controller.types import Fault, Measurement, fault_names  # numpy only: no pinocchio, no casadi
from sim.errors import check
from sim.ft_sensor import FtSensor, FtSensorConfig
from sim.plant import Plant, PlantState


_FORCE_LIMIT = int(Fault.FORCE_LIMIT)


class End(enum.StrEnum):
    """How a trial ended (RUNNING while it goes on)."""

    RUNNING = ""
    RELEASED = "released"  # the operator let go before the task's time limit
    TIMEOUT = "timeout"  # the time limit was reached (operator let go then, or the loop's hard stop)
    FAULT = "fault"


class LoopFault(enum.StrEnum):
    """Why the loop stopped a trial as a fault (the hands-off check may add the controller's fault names)."""

    NONE = ""
    NONFINITE_STATE = "nonfinite_state"
    JOINT_LIMIT = "joint_limit"
    EXCESSIVE_FORCE = "excessive_force"
    FORCE_LIMIT = "force_limit"


@dataclass(frozen=True)
class LoopLimits:
    """When the loop declares a fault or gives up."""

    max_sensor_force_N: float = 300.0  # FT300 range, per axis: beyond it the sensor saturates
    joint_limit_tol_rad: float = 0.005  # a joint this far beyond its range has hit the stop
    timeout_margin_s: float = 5.0  # hard stop after the operator's own time limit
    hands_off_check_s: float = 0.2  # hands off after the trial, enabling switch released (0: no check) [s]

    def __post_init__(self) -> None:
        for name in ("max_sensor_force_N", "joint_limit_tol_rad", "timeout_margin_s"):
            check.positive(f"limits.{name}", getattr(self, name))
        check.in_range("limits.hands_off_check_s", self.hands_off_check_s, 0, 5, "s")


class PeriodRecord(NamedTuple):
    k: int
    t_s: float
    plant: PlantState  # state at the start of the period (what the operator and controller saw)
    operator: Any  # what the operator's step returned (None when an external push or nobody moved the handle)
    w_sensor: np.ndarray  # (6,) sensor reading given to the controller
    t_sample_s: float
    step: Any  # controller StepResult (command + diagnostics)


class Controller(Protocol):
    """What the loop needs of a controller (controller.AdmittanceController is one)."""

    def reset(self, q_rad: np.ndarray, goal_world: np.ndarray, t_s: float, fresh: bool = False) -> None: ...

    def tare(self, w_sensor: np.ndarray, q_rad: np.ndarray) -> None: ...

    def step(self, meas: Any) -> Any:
        """A controller Measurement in; an object with `command.q_ref_rad`, `command.qd_ref_rad_s` out (and
        `diag.faults` if it reports faults)."""
        ...


class Operator(Protocol):
    """What the loop needs of an operator (human_model.Operator is one)."""

    def step(self, t_s: float, p_world_grip: np.ndarray, v_world_grip: np.ndarray) -> Any:
        """An object with `force_world_N` ((3,) hand force at the grip [N]) and `released` (bool)."""
        ...


OperatorFactory = Callable[[Any, Any, int], Operator]  # (VolunteerParams, Task, seed) -> Operator


class Injector(Protocol):
    """Corrupts one trial on purpose (sim/fault_injection.py); every method is called once per period."""

    def measurement(self, k: int, meas: Any) -> Any:
        """What the controller receives instead of the true measurement `meas` (a controller Measurement)."""
        ...

    def before_step(self, k: int, t_s: float, controller: Any) -> None:
        """Just before the controller's step (e.g. switch a solver failure on or off)."""
        ...

    def after_step(self, k: int, t_s: float, plant: Plant) -> None:
        """After the plant advanced (e.g. make the physics diverge)."""
        ...


# `status`'s answers for the periods that go on, built once (it runs every period)
_GOES_ON = (End.RUNNING, LoopFault.NONE)
_TIMED_OUT = (End.TIMEOUT, LoopFault.NONE)
_RELEASED = (End.RELEASED, LoopFault.NONE)


def plant_fault(plant: Plant, w_sensor: np.ndarray, limits: LoopLimits) -> LoopFault:
    """The fault after a period, or NONE: diverged physics, a joint at its stop, a sensor force beyond the
    sensor's range or not finite (`not <=` is true for NaN as for inf)."""
    if not plant.is_finite():
        return LoopFault.NONFINITE_STATE
    if plant.joint_limit_violation_rad() > limits.joint_limit_tol_rad:
        return LoopFault.JOINT_LIMIT
    f_max = limits.max_sensor_force_N
    fx, fy, fz = w_sensor[:3].tolist()  # plain floats: the same comparisons without numpy scalars
    if not (abs(fx) <= f_max and abs(fy) <= f_max and abs(fz) <= f_max):
        return LoopFault.EXCESSIVE_FORCE
    return LoopFault.NONE


def hands_off_tare(plant: Plant, sensor: FtSensor, q_rad: np.ndarray, tare_s: float) -> np.ndarray:
    """Hold the robot at q_rad with hands off for tare_s and return the mean sensor reading (6,) to tare with,
    as an operator pressing "tare" before gripping the handle."""
    zeros6, zeros3 = np.zeros(6), np.zeros(3)
    samples = []
    for _ in range(int(round(tare_s / plant.cfg.period_s))):
        plant.advance(q_rad, zeros6, zeros3)
        samples.append(sensor.read(plant.data, plant.data.time)[0])
    return np.mean(samples, axis=0)


class ClosedLoop:
    """Plant + FT sensor + controller (+ operator), one period at a time (module docstring)."""

    def __init__(
        self,
        plant: Plant,
        sensor: FtSensor,
        controller: Controller,
        operator: Operator | None = None,
        time_limit_s: float = math.inf,
        limits: LoopLimits = LoopLimits(),
        injector: Injector | None = None,
    ) -> None:
        """Couple pieces that are already set up (the controller reset and tared): time starts now."""
        self.plant, self.sensor, self.controller, self.operator = plant, sensor, controller, operator
        self.limits, self.injector = limits, injector
        self.time_limit_s = time_limit_s
        T = self._period_s = plant.cfg.period_s
        self._n_max = int(np.ceil((time_limit_s + limits.timeout_margin_s) / T - 1e-9)) if math.isfinite(time_limit_s) else -1
        self.t0_s = plant.data.time
        self.k = 0  # periods run
        self.state = plant.state()  # the plant's state at the start of the next period
        self._w_physical = np.zeros(6)  # the last physical sensor reading (before any injection)
        self.w_tare: np.ndarray | None = None  # the hands-off reading `start` tared with

    @classmethod
    def start(
        cls,
        plant: Plant,
        sensor_cfg: FtSensorConfig,
        rng: np.random.Generator,
        controller: Controller,
        q0_rad: np.ndarray,
        goal_world: np.ndarray,
        tare_s: float,
        make_operator: Callable[[], Operator] | None = None,
        time_limit_s: float = math.inf,
        limits: LoopLimits = LoopLimits(),
        injector: Injector | None = None,
        start_xy: Sequence[float] | None = None,
        fresh: bool = True,
    ) -> ClosedLoop:
        """Set a trial up: the robot at rest at q0 (goal and start markers placed), a new sensor (its bias and
        noise from `rng`), a hands-off tare for tare_s, the controller reset there (fresh: the robot was placed)
        and tared; then `make_operator()` makes the operator (None: no operator, pushes come from `period`)."""
        goal = np.asarray(goal_world, dtype=float)
        plant.reset(q0_rad, goal_xy=goal[:2], start_xy=None if start_xy is None else np.asarray(start_xy, float))
        sensor = FtSensor(plant.model, sensor_cfg, rng)
        w_tare = hands_off_tare(plant, sensor, q0_rad, tare_s)
        state = plant.state()
        controller.reset(state.q_rad, goal, plant.data.time, fresh=fresh)
        controller.tare(w_tare, state.q_rad)
        operator = make_operator() if make_operator is not None else None
        loop = cls(plant, sensor, controller, operator, time_limit_s, limits, injector)
        loop.w_tare = w_tare
        return loop

    @property
    def t_next_s(self) -> float:
        """The time of the next period."""
        return self.t0_s + self.k * self._period_s

    def period(self, f_hand_world_N: np.ndarray | None = None, enabled: bool = True) -> PeriodRecord:
        """One period. The operator's force, or `f_hand_world_N` when given (an external push; the operator is
        not stepped); `enabled` is the handle's enabling switch."""
        state, t0 = self.state, self.t0_s
        out = None
        if f_hand_world_N is None:
            operator = self.operator
            if operator is not None:
                t = t0 + self.k * self._period_s  # t_next_s, as `control` computes it
                out = operator.step(t - t0, state.p_world_grip, state.v_world_grip)
                f_hand_world_N = out.force_world_N
            else:
                f_hand_world_N = np.zeros(3)
        rec = self.control(out, enabled)
        self.actuate(rec, f_hand_world_N)
        return rec

    def control(self, operator_output: Any = None, enabled: bool = True) -> PeriodRecord:
        """The next period's first half: the sensor read (a fault injector, if any, then corrupts what the controller
        receives) and the controller's step. `operator_output`: what the operator gave for this period, recorded as
        such (a lockstep steps its operators elsewhere, sim/lockstep.py). `actuate` ends the period."""
        k, state, plant = self.k, self.state, self.plant
        t = self.t0_s + k * self._period_s  # t_next_s
        w, t_sample = self.sensor.read(plant.data, t)
        self._w_physical = w
        meas = Measurement(t, w, t_sample, state.q_rad, state.qd_rad_s, enabled)
        injector = self.injector
        if injector is not None:
            meas = injector.measurement(k, meas)
            injector.before_step(k, t, self.controller)
        step = self.controller.step(meas)
        return PeriodRecord(k, t, state, operator_output, meas.w_sensor, meas.t_sample_s, step)

    def actuate(self, rec: PeriodRecord, f_hand_world_N: np.ndarray) -> None:
        """The period's second half, after `control` gave `rec`: the plant advances on its command, with the hand's
        force held over the period."""
        command = rec.step.command
        plant = self.plant
        self.state = plant.advance(command.q_ref_rad, command.qd_ref_rad_s, f_hand_world_N)
        injector = self.injector
        if injector is not None:
            injector.after_step(rec.k, rec.t_s, plant)
            self.state = plant.state()
        self.k = rec.k + 1

    def status(self, rec: PeriodRecord) -> tuple[End, LoopFault]:
        """After the period `rec`: (FAULT, why), (RELEASED | TIMEOUT, NONE) or (RUNNING, NONE)."""
        fault = plant_fault(self.plant, self._w_physical, self.limits)  # the physical reading, not an injected one
        # (a controller of one's own may report no diagnostics); int: an IntFlag `&` runs Python code, ~0.7 µs
        if not fault and int(getattr(getattr(rec.step, "diag", None), "faults", 0)) & _FORCE_LIMIT:
            fault = LoopFault.FORCE_LIMIT
        if fault:
            return End.FAULT, fault
        out = rec.operator
        if out is not None and out.released:
            # letting go at the task's time limit is giving up, not finishing
            gave_up = rec.t_s - self.t0_s >= self.time_limit_s - 1e-9
            return _TIMED_OUT if gave_up else _RELEASED
        if self.k == self._n_max:
            return _TIMED_OUT
        return _GOES_ON

    def hands_off_check(self, duration_s: float, watch: Sequence[Callable[[PeriodRecord], None]] = ()) -> str:
        """`duration_s` more periods with no hand on the handle and the enabling switch released; each record
        goes to `watch`. The names of the first controller fault seen ('' if none, or if the controller reports
        no diagnostics)."""
        first = ""
        zeros3 = np.zeros(3)
        for _ in range(int(round(duration_s / self.plant.cfg.period_s))):
            rec = self.period(zeros3, enabled=False)
            for w in watch:
                w(rec)
            faults = getattr(getattr(rec.step, "diag", None), "faults", Fault.NONE)
            if faults and not first:
                first = fault_names(faults)
        return first
