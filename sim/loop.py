"""The 4 ms closed loop: operator -> hand force -> plant -> FT sensor -> controller -> delayed servo.

One period k, at t = k T:
  1. `before_period` hooks;
  2. the operator perceives the true grip position and velocity (it applies its own delays) and returns
     the force its hand applies at the grip;
  3. the FT sensor is read (100 Hz sample-and-hold of the wrench after the previous period's physics);
  4. a fault injector, if any, corrupts what the controller receives (sim/fault_injection.py);
  5. the controller turns the measurement into joint references;
  6. the plant queues them (servo dead time), applies the hand force and steps the physics;
  7. `after_period` hooks get a `PeriodRecord`; the loop checks for faults and for the end of the trial.
Hooks attach recorders and metrics without touching this loop (dm_control's vocabulary).

After the trial, whether the operator let go or the time ran out, the loop runs `limits.hands_off_check_s`
more periods hands off, with the handle's enabling switch released (`Measurement.enabled = False`): the robot
must hold and the controller checks that the sensor reads zero (a bias that appeared during the trial is found
here). Hooks see these periods only through an optional `after_hands_off(rec)` (the fault tally does; a
trajectory log, whose trial is over, does not). A controller fault in them ends the trial as that fault
(e.g. "sensor_bias"), with the trial's own end time.

The trial ends as a fault when the physics diverged, a joint hit its stop, the physical sensor reading is
beyond the sensor's range or not finite (one rule: `not |F_i| <= range`, so NaN and inf alike), or the
controller latched its force stop (the operator pushed beyond the safety limit: the task is over).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol

import numpy as np

from sim.errors import SimConfigError
from sim.ft_sensor import FtSensor
from sim.plant import Plant, PlantState


@dataclass(frozen=True)
class LoopLimits:
    """When the loop declares a fault or gives up."""

    max_sensor_force_N: float = 300.0  # FT300 range, per axis: beyond it the sensor saturates
    joint_limit_tol_rad: float = 0.005  # a joint this far beyond its range has hit the stop
    timeout_margin_s: float = 5.0  # hard stop after the operator's own time limit
    hands_off_check_s: float = 0.2  # hands off after the trial, enabling switch released (0: no check) [s]

    def __post_init__(self) -> None:
        for name in ("max_sensor_force_N", "joint_limit_tol_rad", "timeout_margin_s"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise SimConfigError(f"limits.{name}={value!r} must be a finite number > 0")
        if not (np.isfinite(self.hands_off_check_s) and 0.0 <= self.hands_off_check_s <= 5.0):
            raise SimConfigError(f"limits.hands_off_check_s={self.hands_off_check_s!r} must be in [0, 5] s")


class PeriodRecord(NamedTuple):
    k: int
    t_s: float
    plant: PlantState  # state at the start of the period (what the operator and controller saw)
    operator: Any  # human_model OperatorOutput (None in the hands-off check after the trial)
    w_sensor: np.ndarray  # (6,) sensor reading given to the controller
    t_sample_s: float
    step: Any  # controller StepResult (command + diagnostics)


class LoopOutcome(NamedTuple):
    end: str  # "released" | "timeout" (time limit reached, operator let go or not) | "fault"
    # "" unless end == "fault": "nonfinite_state" | "joint_limit" | "excessive_force" | "force_limit", or the
    # controller's fault names from the hands-off check (e.g. "sensor_bias")
    fault: str
    t_end_s: float
    periods: int


class Hook(Protocol):
    def before_period(self, k: int, t_s: float) -> None: ...

    def after_period(self, rec: PeriodRecord) -> None: ...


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


def plant_fault(plant: Plant, w_sensor: np.ndarray, limits: LoopLimits) -> str:
    """The fault after a period, or "": diverged physics, a joint at its stop, a sensor force beyond the sensor's
    range or not finite (`not <=` is true for NaN as for inf)."""
    if not plant.is_finite():
        return "nonfinite_state"
    if plant.joint_limit_violation_rad() > limits.joint_limit_tol_rad:
        return "joint_limit"
    f_max = limits.max_sensor_force_N
    if not (abs(w_sensor[0]) <= f_max and abs(w_sensor[1]) <= f_max and abs(w_sensor[2]) <= f_max):
        return "excessive_force"
    return ""


def run_loop(
    plant: Plant,
    sensor: FtSensor,
    controller: Any,
    operator: Any,
    time_limit_s: float,
    hooks: tuple[Hook, ...] = (),
    limits: LoopLimits = LoopLimits(),
    injector: Injector | None = None,
) -> LoopOutcome:
    """Run one trial from the plant's current state until release, fault or timeout."""
    # Lazy import keeps sim/ importable for tools that only need the plant.
    from controller.types import Fault, Measurement

    T = plant.cfg.period_s
    n_max = int(np.ceil((time_limit_s + limits.timeout_margin_s) / T - 1e-9))
    t0 = plant.data.time
    state = plant.state()
    for k in range(n_max):
        t = t0 + k * T
        for h in hooks:
            h.before_period(k, t)
        out = operator.step(t - t0, state.p_world_grip, state.v_world_grip)
        w, t_sample = sensor.read(plant.data, t)
        meas = Measurement(t, w, t_sample, state.q_rad, state.qd_rad_s)
        if injector is not None:
            meas = injector.measurement(k, meas)
            injector.before_step(k, t, controller)
        step = controller.step(meas)
        rec = PeriodRecord(k, t, state, out, meas.w_sensor, meas.t_sample_s, step)
        state = plant.advance(step.command.q_ref_rad, step.command.qd_ref_rad_s, out.force_world_N)
        if injector is not None:
            injector.after_step(k, t, plant)
            state = plant.state()
        for h in hooks:
            h.after_period(rec)
        fault = plant_fault(plant, w, limits)  # the physical reading, not what an injector made of it
        if not fault and getattr(getattr(step, "diag", None), "faults", Fault.NONE) & Fault.FORCE_LIMIT:
            fault = "force_limit"  # (a controller of one's own may report no diagnostics)
        if fault:
            return LoopOutcome("fault", fault, t + T - t0, k + 1)
        if out.released:
            # letting go at the task's time limit is giving up, not finishing
            end = "timeout" if t - t0 >= time_limit_s - 1e-9 else "released"
            outcome = LoopOutcome(end, "", t + T - t0, k + 1)
            break
    else:
        outcome = LoopOutcome("timeout", "", n_max * T, n_max)
    fault = _hands_off_check(plant, sensor, controller, hooks, injector, outcome.periods, limits.hands_off_check_s)
    return outcome._replace(end="fault", fault=fault) if fault else outcome


def _hands_off_check(
    plant: Plant,
    sensor: FtSensor,
    controller: Any,
    hooks: tuple[Hook, ...],
    injector: Injector | None,
    k0: int,
    duration_s: float,
) -> str:
    """Periods k0, k0+1, ... hands off with the enabling switch released; the names of the first controller fault
    seen ('' if none, or if the controller reports no diagnostics)."""
    from controller.types import Fault, Measurement, fault_names

    T = plant.cfg.period_s
    watchers = [h.after_hands_off for h in hooks if hasattr(h, "after_hands_off")]
    state, zeros3 = plant.state(), np.zeros(3)
    first = ""
    for k in range(k0, k0 + int(round(duration_s / T))):
        t = plant.data.time
        w, t_sample = sensor.read(plant.data, t)
        meas = Measurement(t, w, t_sample, state.q_rad, state.qd_rad_s, False)
        if injector is not None:
            meas = injector.measurement(k, meas)
            injector.before_step(k, t, controller)
        step = controller.step(meas)
        rec = PeriodRecord(k, t, state, None, meas.w_sensor, meas.t_sample_s, step)  # no operator: hands off
        state = plant.advance(step.command.q_ref_rad, step.command.qd_ref_rad_s, zeros3)
        if injector is not None:
            injector.after_step(k, t, plant)
            state = plant.state()
        for watch in watchers:
            watch(rec)
        faults = getattr(getattr(step, "diag", None), "faults", Fault.NONE)
        if faults and not first:
            first = fault_names(faults)
    return first
