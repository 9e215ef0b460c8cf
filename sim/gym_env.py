"""Gymnasium environment: choose the admittance a person guiding the IRB140 feels, while they guide it.

One episode is one known-goal trial (experiments/known_goal.py by default): the grip starts at the task's
start, a synthetic volunteer drawn from the env's `np_random` (human_model.population.sample_volunteer)
pushes it around the robot's column to the goal and lets go. Every `action_every` control periods (4 ms
each) the agent sets the horizontal virtual damping and bandwidth of the admittance filter; in between,
the real loop pieces run one period at a time, in sim.loop.run_loop's order: operator -> FT sensor ->
AdmittanceController (with an `ExternalLaw` holding the agent's m, d) -> Plant.

Action, Box([-1, 1]^2), float: a list, tuple or array of 2 real, finite numbers (ints accepted), clipped
to [-1, 1] (Gymnasium's convention: the env may clip; `ACTION_SPACE_TEXT`). Anything else (another shape,
None, a string, a dict, a bool or complex number, NaN or inf) raises sim.errors.SimActionError, naming the
action and the valid space, also when `agent_sets_parameters=False` ignores the action. Log scales over the
constructor's ranges:
    a[0] -> d_xy = d_lo (d_hi / d_lo)^((a[0] + 1) / 2)                      [N·s/m]
    a[1] -> ω_b  = ω_lo (ω_hi / ω_lo)^((a[1] + 1) / 2),  m_xy = d_xy / ω_b   [rad/s], [kg]
    The vertical axis keeps the controller config's m_z_kg, d_z_Ns_per_m. `action_for(m, d)` inverts this.
    With `agent_sets_parameters=False` the action is ignored and the controller config's own law (an IAF
    preset or the VAF) sets m and d: the reference returns of the baselines.

Observation, Box float32 (13,), each entry clipped to its bounds (`OBS_LOW`, `OBS_HIGH`):
    [0:3]   force the controller used last period (tared, weight-compensated, low-passed, zero in the
            deadband), world frame [N], ±300 (the FT300's range)
    [3:6]   grip position, world frame [m], ±2
    [6:9]   grip velocity, world frame [m/s], ±2
    [9:11]  goal minus grip, horizontal [m], ±4 (the goal is a vertical line)
    [11]    m_xy used last period [kg], [0, 1000]
    [12]    d_xy used last period [N·s/m], [0, 5000]

Reward per step: the sum of the `info["reward_*"]` terms (weights: `RewardWeights`), summed over the
step's periods k (T = 4 ms, f_k the operator's hand force, p_k the grip position):
    reward_time         -time_per_s · T per period
    reward_effort       -effort_per_J · |f_k · (p_k+1 - p_k)|, the absolute work of experiments/metrics.py
    reward_oscillation  -oscillation_per_N2s · |HP(f)|² T, with f the controller's force and HP a causal
                        2nd-order Butterworth high-pass at `oscillation_band_hz`: the force's content
                        above the voluntary band (EXPERIMENTS.md §4)
    reward_final_error  -final_error_per_m · horizontal grip-to-goal distance, on the episode's last step
    reward_fault        -fault, on a fault
Episode end (checked after every period, as sim.loop.run_loop does):
    terminated, info["end"] == "fault": non-finite state, a joint beyond its range, a sensor force
        above the range (sim.loop.LoopLimits) or the controller's latched force stop; info["fault"] names it; after a non-finite state the
        observation and the final error are those of the last finite one;
    terminated, info["end"] == "released": the operator let go at the goal;
    truncated,  info["end"] == "timeout": the operator let go at the task's time limit (or the loop's
        hard stop `timeout_margin_s` later).
info: at reset, t_s, position_error_m and the episode's volunteer (VolunteerParams.to_dict()); at each
step, the reward terms, end ("" while running), fault, t_s (since the start), position_error_m, m_xy_kg
and d_xy_Ns_per_m (used last period). Rendering: none (sim/recorder.py records trials for rerun).
"""

from __future__ import annotations

import math
import reprlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from scipy import signal

from controller.config import ControllerConfig
from controller.controller import AdmittanceController
from controller.kinematics import Kinematics, KinematicState
from controller.min_curvature import Vec3
from controller.types import Diagnostics, Fault, Measurement
from controller.vaf import LawOutput
from human_model.operator import Operator, OperatorOutput
from human_model.params import VolunteerParams
from human_model.population import sample_volunteer
from human_model.task import Task
from sim.errors import SimActionError, SimConfigError, SimError
from sim.ft_sensor import FtSensor
from sim.cell import KEEPOUT_CENTER_XY_M, KEEPOUT_RADIUS_M, P_GOAL_XY_M, P_START_WORLD_M
from sim.loop import plant_fault
from sim.plant import Plant, PlantState
from sim.trial import SimConfig, hands_off_tare, start_configuration

#        f_world_N (3)          p_world_grip (3)     v_world_grip (3)     goal - grip xy (2)  m_xy   d_xy
OBS_LOW = np.array([-300.0] * 3 + [-2.0] * 3 + [-2.0] * 3 + [-4.0] * 2 + [0.0, 0.0], dtype=np.float32)
OBS_HIGH = np.array([300.0] * 3 + [2.0] * 3 + [2.0] * 3 + [4.0] * 2 + [1000.0, 5000.0], dtype=np.float32)
ACTION_SPACE_TEXT = "Box([-1, 1]^2), float: 2 real, finite numbers (beyond ±1 clipped)"
REWARD_TERMS = ("reward_time", "reward_effort", "reward_oscillation", "reward_final_error", "reward_fault")

# The known-goal trial of the campaign (experiments/known_goal.py uses the same cell layout).
DEFAULT_TASK = Task(
    p_start_world=P_START_WORLD_M,
    p_goal_world=(*P_GOAL_XY_M, P_START_WORLD_M[2]),
    keepout_center_xy=KEEPOUT_CENTER_XY_M,
    keepout_radius_m=KEEPOUT_RADIUS_M,
    time_limit_s=60.0,
)


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the reward terms (all >= 0; each term is minus its weight times a cost)."""

    time_per_s: float = 1.0  # per second of trial
    effort_per_J: float = 0.2  # per joule of absolute operator work
    oscillation_per_N2s: float = 0.1  # per N²·s of force above the voluntary band
    final_error_per_m: float = 100.0  # per metre of final horizontal error (1 cm costs 1)
    fault: float = 100.0  # once, on a fault
    oscillation_band_hz: float = 2.0  # upper edge of the voluntary band (Dimeas & Aspragathos 2016) [Hz]

    def __post_init__(self) -> None:
        for name in ("time_per_s", "effort_per_J", "oscillation_per_N2s", "final_error_per_m", "fault"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise SimConfigError(f"reward.{name}={value!r} must be a finite number >= 0")
        if not (math.isfinite(self.oscillation_band_hz) and self.oscillation_band_hz > 0):
            raise SimConfigError(f"reward.oscillation_band_hz={self.oscillation_band_hz!r} must be a finite number > 0")


class ExternalLaw:
    """Parameter law (controller.vaf.ParameterLaw) whose horizontal m, d are set from outside.

    The vertical axis keeps constant m_z, d_z. `reset` and `set_goal` keep the parameters: whoever
    sets them (the agent) owns them.
    """

    def __init__(self, m_xy_kg: float, d_xy_Ns_per_m: float, m_z_kg: float, d_z_Ns_per_m: float) -> None:
        self._m_z_kg = m_z_kg
        self._d_z_Ns_per_m = d_z_Ns_per_m
        self.set_parameters(m_xy_kg, d_xy_Ns_per_m)

    @property
    def last(self) -> LawOutput:
        return self._out

    def set_parameters(self, m_xy_kg: float, d_xy_Ns_per_m: float) -> None:
        """The horizontal mass [kg] and damping [N·s/m] of every following period."""
        for name, value in (("m_xy_kg", m_xy_kg), ("d_xy_Ns_per_m", d_xy_Ns_per_m)):
            if not (math.isfinite(value) and value > 0):
                raise SimConfigError(f"{name}={value!r} must be a finite number > 0")
        m, d = float(m_xy_kg), float(d_xy_Ns_per_m)
        self._out = LawOutput(m, d, self._m_z_kg, self._d_z_Ns_per_m, (0.0, 0.0, 0.0), 0.0, 0.0, "off", 0.0, ())

    def reset(self, p_world_grip: np.ndarray, goal_world: np.ndarray) -> None:
        """Keeps the parameters."""

    def set_goal(self, p_world_grip: np.ndarray, goal_world: np.ndarray) -> None:
        """Keeps the parameters."""

    def update(self, f_world_N: np.ndarray, v_ref_m_s: Vec3, q_rad: np.ndarray, kin: KinematicState) -> LawOutput:
        return self._out


OperatorFactory = Callable[[VolunteerParams, Task, int], Any]  # -> an object with Operator's `step`


class ManualGuidanceEnv(gym.Env[np.ndarray, np.ndarray]):
    """One known-goal hand-guiding trial per episode; the agent sets the admittance (module docstring)."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        action_every: int = 5,
        d_range_Ns_per_m: tuple[float, float] = (50.0, 600.0),
        bandwidth_range_rad_s: tuple[float, float] = (2.0, 20.0),
        task: Task = DEFAULT_TASK,
        controller: ControllerConfig = ControllerConfig(),
        agent_sets_parameters: bool = True,
        sim: SimConfig = SimConfig(),
        reward: RewardWeights = RewardWeights(),
        operator_factory: OperatorFactory = Operator,
        render_mode: str | None = None,
    ) -> None:
        if isinstance(action_every, bool) or not isinstance(action_every, int) or not 1 <= action_every <= 250:
            raise SimConfigError(f"action_every={action_every!r} must be an integer in [1, 250] control periods")
        ranges = (("d_range_Ns_per_m", d_range_Ns_per_m), ("bandwidth_range_rad_s", bandwidth_range_rad_s))
        for name, (lo, hi) in ranges:
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
                raise SimConfigError(f"{name}={(lo, hi)!r} must be two finite numbers with 0 < low < high")
        if not isinstance(task, Task) or task.mode != "reach":
            raise SimConfigError(f"task must be a human_model Task with mode 'reach', got {task!r}")
        if abs(controller.period_s - sim.plant.period_s) > 1e-12:
            raise SimConfigError(
                f"controller.period_s={controller.period_s!r} must equal sim.plant.period_s={sim.plant.period_s!r}"
            )
        if render_mode is not None:
            raise SimConfigError(f"render_mode={render_mode!r} is not supported; this environment does not render")
        self.action_every = action_every
        self.d_range_Ns_per_m = (float(d_range_Ns_per_m[0]), float(d_range_Ns_per_m[1]))
        self.bandwidth_range_rad_s = (float(bandwidth_range_rad_s[0]), float(bandwidth_range_rad_s[1]))
        self.task = task
        self.agent_sets_parameters = agent_sets_parameters
        self.sim = sim
        self.reward_weights = reward
        self.render_mode = render_mode
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = gym.spaces.Box(OBS_LOW, OBS_HIGH, dtype=np.float32)

        adm = controller.admittance
        self._law: ExternalLaw | None = None
        if agent_sets_parameters:
            self._law = ExternalLaw(adm.m_kg, adm.d_Ns_per_m, adm.m_z_kg, adm.d_z_Ns_per_m)
            self._controller = AdmittanceController(controller, Kinematics(), law=self._law)
        else:
            self._controller = AdmittanceController(controller, Kinematics())
        self._make_operator = operator_factory
        self._plant = Plant(sim.plant)
        self._q_start = start_configuration(np.asarray(task.p_start_world))
        self._goal_world = np.asarray(task.p_goal_world, dtype=float)
        T = sim.plant.period_s
        if not reward.oscillation_band_hz < 0.5 / T:
            raise SimConfigError(
                f"reward.oscillation_band_hz={reward.oscillation_band_hz!r} must be below the Nyquist frequency "
                f"{0.5 / T:g} Hz of the control period"
            )
        self._hp_sos = signal.butter(2, reward.oscillation_band_hz, btype="highpass", fs=1.0 / T, output="sos")[0]
        self._n_max = int(np.ceil((task.time_limit_s + sim.limits.timeout_margin_s) / T - 1e-9))
        self._ended = True

    # --- action mapping ----------------------------------------------------------------------

    def parameters_of(self, action: np.ndarray) -> tuple[float, float]:
        """(m_xy [kg], d_xy [N·s/m]) an action sets; the action is clipped to [-1, 1] (`check_action`)."""
        a = check_action(action)
        d = _log_scale(float(a[0]), *self.d_range_Ns_per_m)
        omega = _log_scale(float(a[1]), *self.bandwidth_range_rad_s)
        return d / omega, d

    def action_for(self, m_xy_kg: float, d_xy_Ns_per_m: float) -> np.ndarray:
        """The action that sets m_xy, d_xy (inverse of `parameters_of`); raises if they are out of range."""
        omega = d_xy_Ns_per_m / m_xy_kg
        for name, value, (lo, hi) in (
            ("d_xy_Ns_per_m", d_xy_Ns_per_m, self.d_range_Ns_per_m),
            ("bandwidth d/m [rad/s]", omega, self.bandwidth_range_rad_s),
        ):
            if not lo <= value <= hi:
                raise SimConfigError(f"{name}={value!r} is outside the action's range [{lo}, {hi}]")
        a = (_unit_of(d_xy_Ns_per_m, *self.d_range_Ns_per_m), _unit_of(omega, *self.bandwidth_range_rad_s))
        return np.array(a, dtype=np.float32)

    # --- gymnasium API -----------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """New volunteer and sensor bias from np_random; robot at the start, tared hands-off (as sim.trial)."""
        super().reset(seed=seed)
        rng = self.np_random
        volunteer = sample_volunteer(rng, "gym")
        operator_seed = int(rng.integers(2**63))
        plant = self._plant
        task = self.task
        plant.reset(self._q_start, goal_xy=self._goal_world[:2], start_xy=np.asarray(task.p_start_world)[:2])
        self._sensor = FtSensor(plant.model, self.sim.ft_sensor, rng)
        w_tare = hands_off_tare(plant, self._sensor, self._q_start, self.sim.tare_s)
        self._state: PlantState = plant.state()
        if self._law is not None:  # before the first action: the config's constant m, d
            adm = self._controller.config.admittance
            self._law.set_parameters(adm.m_kg, adm.d_Ns_per_m)
        self._controller.reset(self._state.q_rad, self._goal_world, plant.data.time, fresh=True)
        self._controller.tare(w_tare, self._state.q_rad)
        self._operator = self._make_operator(volunteer, task, operator_seed)
        self._t0 = plant.data.time
        self._k = 0
        self._f_world = np.zeros(3)
        self._hp_state = np.zeros((2, 3))  # the biquad's two delay states, per axis
        self._params = (self._controller.law.last.m_xy_kg, self._controller.law.last.d_xy_Ns_per_m)
        self._ended = False
        info = {"t_s": 0.0, "position_error_m": self._position_error_m(), "volunteer": volunteer.to_dict()}
        return self._observation(), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._ended:
            raise SimError("the episode has ended: call reset() before step()")
        check_action(action)  # also when the action is ignored: a bad one is the agent's bug either way
        if self._law is not None:
            self._law.set_parameters(*self.parameters_of(action))
        w_rew = self.reward_weights
        plant, T = self._plant, self._plant.cfg.period_s
        periods, effort_J, osc_N2s = 0, 0.0, 0.0
        end, fault = "", ""
        for _ in range(self.action_every):
            state = self._state
            t = self._t0 + self._k * T
            out: OperatorOutput = self._operator.step(t - self._t0, state.p_world_grip, state.v_world_grip)
            w, t_sample = self._sensor.read(plant.data, t)
            res = self._controller.step(Measurement(t, w, t_sample, state.q_rad, state.qd_rad_s))
            nxt = plant.advance(res.command.q_ref_rad, res.command.qd_ref_rad_s, out.force_world_N)
            self._k += 1
            periods += 1
            end, fault = self._end_of_period(out, w, res.diag.faults)
            if fault == "nonfinite_state":
                break  # unusable state: the observation and the final error keep the last finite one
            diag: Diagnostics = res.diag
            self._state = nxt
            self._params = (diag.m_xy_kg, diag.d_xy_Ns_per_m)
            self._f_world = diag.f_world_N
            f_high = self._high_pass(diag.f_world_N)
            effort_J += abs(float(out.force_world_N @ (nxt.p_world_grip - state.p_world_grip)))
            osc_N2s += float(f_high @ f_high) * T
            if end:
                break
        error_m = self._position_error_m()
        terms = {
            "reward_time": -w_rew.time_per_s * periods * T,
            "reward_effort": -w_rew.effort_per_J * effort_J,
            "reward_oscillation": -w_rew.oscillation_per_N2s * osc_N2s,
            "reward_final_error": -w_rew.final_error_per_m * error_m if end else 0.0,
            "reward_fault": -w_rew.fault if end == "fault" else 0.0,
        }
        self._ended = bool(end)
        info = {
            **terms,
            "end": end,
            "fault": fault,
            "t_s": self._k * T,
            "position_error_m": error_m,
            "m_xy_kg": float(self._params[0]),
            "d_xy_Ns_per_m": float(self._params[1]),
        }
        reward = math.fsum(terms.values())
        return self._observation(), reward, end in ("released", "fault"), end == "timeout", info

    # --- helpers -----------------------------------------------------------------------------

    def _end_of_period(self, out: OperatorOutput, w_sensor: np.ndarray, faults: Fault) -> tuple[str, str]:
        """(end, fault) after a period: sim.loop.run_loop's checks, in its order."""
        fault = plant_fault(self._plant, w_sensor, self.sim.limits)
        if not fault and faults & Fault.FORCE_LIMIT:
            fault = "force_limit"  # the latched force stop ends the episode, as it ends a trial
        if fault:
            return "fault", fault
        if out.released:
            # as sim.loop.run_loop: letting go at the task's time limit is giving up
            t_rel_s = (self._k - 1) * self._plant.cfg.period_s
            return ("timeout" if t_rel_s >= self.task.time_limit_s - 1e-9 else "released"), ""
        if self._k >= self._n_max:
            return "timeout", ""
        return "", ""

    def _high_pass(self, x: np.ndarray) -> np.ndarray:
        """One sample of the oscillation high-pass (biquad, transposed direct form II)."""
        b0, b1, b2, _, a1, a2 = self._hp_sos
        z = self._hp_state
        y = b0 * x + z[0]
        z[0] = b1 * x - a1 * y + z[1]
        z[1] = b2 * x - a2 * y
        return y

    def _position_error_m(self) -> float:
        p = self._state.p_world_grip
        return math.hypot(p[0] - self._goal_world[0], p[1] - self._goal_world[1])

    def _observation(self) -> np.ndarray:
        s = self._state
        goal_rel = self._goal_world[:2] - s.p_world_grip[:2]
        obs = np.concatenate([self._f_world, s.p_world_grip, s.v_world_grip, goal_rel, self._params])
        return np.clip(obs, OBS_LOW, OBS_HIGH).astype(np.float32)


_ACTION_REPR = reprlib.Repr()  # Python 3.11's Repr takes no keyword arguments
_ACTION_REPR.maxother, _ACTION_REPR.maxstring, _ACTION_REPR.maxlist, _ACTION_REPR.maxtuple = 80, 40, 4, 4


def check_action(action: Any) -> np.ndarray:
    """The action as a float (2,) array clipped to [-1, 1]; SimActionError unless it holds 2 real, finite numbers."""
    a = None
    if isinstance(action, list | tuple | np.ndarray):
        try:
            a = np.asarray(action)
        except (ValueError, TypeError, OverflowError):  # ragged lists, items numpy cannot read
            pass
    if not isinstance(action, list | tuple | np.ndarray):
        reason = f"is a {type(action).__name__}, not a list, tuple or array"
    elif a is None:
        reason = "is not an array of numbers"
    elif not isinstance(action, np.ndarray) and any(isinstance(x, bool | np.bool_) for x in action):
        reason = "holds a bool, not a real number"  # numpy would read True as 1
    elif a.shape != (2,):
        reason = f"has shape {a.shape}, not (2,)"
    elif a.dtype.kind not in "iuf":  # b, c, O, U, S, V, M, m: not real numbers
        reason = f"holds {a.dtype} values, not real numbers"
    else:
        with np.errstate(over="ignore"):  # a float128 beyond float's range becomes inf: refused below
            f = a.astype(float)
        if np.all(np.isfinite(f)):
            return np.clip(f, -1.0, 1.0)
        reason = "is not finite"
    raise SimActionError(f"action={_action_text(action)} {reason}; valid: {ACTION_SPACE_TEXT}")


def _action_text(action: Any) -> str:
    """A short, one-line repr of an action."""
    return " ".join(_ACTION_REPR.repr(action).split())


def _log_scale(u: float, lo: float, hi: float) -> float:
    """u in [-1, 1] -> [lo, hi], geometrically."""
    return lo * (hi / lo) ** (0.5 * (u + 1.0))


def _unit_of(x: float, lo: float, hi: float) -> float:
    """Inverse of `_log_scale`."""
    return 2.0 * math.log(x / lo) / math.log(hi / lo) - 1.0
