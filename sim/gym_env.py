"""Gymnasium environment: choose the admittance a person guiding the IRB140 feels, while they guide it.

One episode is one known-goal trial (experiments/known_goal/trials.py by default): the grip starts at the task's
start, a synthetic volunteer drawn from the env's `np_random` (human_model.population.sample_volunteer)
pushes it around the robot's column to the goal and lets go. Every `action_every` control periods (4 ms
each) the agent sets the horizontal virtual damping and bandwidth of the admittance filter; in between,
the closed loop runs one period at a time: operator -> FT sensor ->
AdmittanceController (with a `ConstantLaw` holding the agent's m, d) -> Plant, as sim.closed_loop.ClosedLoop
runs them.

Action, Box([-1, 1]^2), float: a list, tuple or array of 2 real, finite numbers (ints accepted), clipped
to [-1, 1] (Gymnasium's convention: the env may clip; `ACTION_SPACE_TEXT`). Anything else (another shape,
None, a string, a dict, a bool or complex number, NaN or inf) raises sim.errors.SimActionError, naming the
action and the valid space, also when `agent_sets_parameters=False` ignores the action. Log scales over the
constructor's ranges:
    a[0] -> d_xy = d_lo (d_hi / d_lo)^((a[0] + 1) / 2)                      [N·s/m]
    a[1] -> ω_b  = ω_lo (ω_hi / ω_lo)^((a[1] + 1) / 2),  m_xy = d_xy / ω_b   [rad/s], [kg]
    The vertical axis keeps the controller config's m_z_kg, d_z_Ns_per_m. `action_for(m, d)` inverts this.
    With `agent_sets_parameters=False` the action is ignored and the controller config's own law (an IAF
    preset, the VAF or any other preset) sets m and d: the reference returns of the baselines.

Observation, Box float32 (13,), each entry clipped to its bounds (`OBS_LOW`, `OBS_HIGH`):
    [0:3]   force the controller used last period (tared, weight-compensated, low-passed, zero in the
            deadband), world frame [N], ±300 (the FT300's range)
    [3:6]   grip position, world frame [m], ±2
    [6:9]   grip velocity, world frame [m/s], ±2
    [9:11]  goal minus grip, horizontal [m], ±4 (the goal is a vertical line)
    [11]    m_xy used last period [kg], [0, 1000] (a damping-tensor law's: along its v1)
    [12]    d_xy used last period [N·s/m], [0, 5000] (a damping-tensor law's: along its v1)

Reward per step: the sum of the `info["reward_*"]` terms (weights: `RewardWeights`), summed over the
step's periods k (T = 4 ms, f_k the operator's hand force, p_k the grip position):
    reward_time         -time_per_s · T per period
    reward_effort       -effort_per_J · |f_k · (p_k+1 - p_k)|, the absolute work of experiments/known_goal/metrics.py
    reward_oscillation  -oscillation_per_N2s · |HP(f)|² T, with f the controller's force and HP a causal
                        2nd-order Butterworth high-pass at `oscillation_band_hz`: the force's content
                        above the voluntary band (EXPERIMENTS.md §4)
    reward_final_error  -final_error_per_m · horizontal grip-to-goal distance, on the episode's last step
    reward_fault        -fault, on a fault
Episode end (checked after every period by ClosedLoop.status, as for a trial):
    terminated, info["end"] == "fault": non-finite state, a joint beyond its range, a sensor force
        above the range (sim.loop.LoopLimits) or the controller's latched force stop; info["fault"] names it; after a non-finite state the
        observation and the final error are those of the last finite one;
    terminated, info["end"] == "released": the operator let go at the goal;
    truncated,  info["end"] == "timeout": the operator let go at the task's time limit (or the loop's
        hard stop `timeout_margin_s` later).
info: at reset, t_s, position_error_m and the episode's volunteer (VolunteerParams.to_dict()); at each
step, the reward terms, end ("" while running), fault, t_s (since the start), position_error_m, m_xy_kg
and d_xy_Ns_per_m (used last period).

Time limit: `steps_to_timeout` is the step on which the env's own timeout has ended an episode at the latest
(the loop's hard stop, time limit + `timeout_margin_s`, in steps of `action_every` periods: 3250 for the
defaults). sim/__init__.py registers the env with that many `max_episode_steps`, so gymnasium's TimeLimit
never truncates before the env's own timeout (at most on the same step). Env kwargs that lengthen the
episode in steps (a smaller action_every, a longer time limit or margin) need a matching limit: pass
`max_episode_steps=steps_to_timeout(...)` (or -1) to `gymnasium.make` (with Stable-Baselines3's
make_vec_env, in env_kwargs: gymnasium.make takes it from there).

Rendering: render_mode None (the default) or "rgb_array"; `metadata["render_fps"]` is one frame per step,
1 / (action_every · period_s) rounded to an integer (50 for the defaults). `render()` returns the scene as a
(480, 640, 3) uint8 frame from MuJoCo's offscreen renderer (mujoco.Renderer, made on the first call, freed
by `close()`), seen by a free camera in front of the robot (scene.xml defines no camera: `RENDER_CAMERA`)
that shows the robot, the handle, the start (green) and goal (red) markers and the column's keep-out zone;
rendering reads the simulation and never changes it. Making the env needs no OpenGL; `render()` needs a
backend chosen by the MUJOCO_GL environment variable, which mujoco reads when it is imported: glfw (the
default, needs a display), egl (headless; Mesa's software renderer does) or osmesa. Without a working
one `render()` raises sim.errors.SimError saying what to set and install; that is decided once per process
(mujoco cannot retry a failed GL context). sim/recorder.py records whole trials for rerun instead.
"""

from __future__ import annotations

import functools
import math
import os
import reprlib
import sys
import warnings
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from scipy import signal

from controller.config import ControllerConfig
from controller.controller import AdmittanceController
from controller.kinematics import Kinematics
from controller.types import Diagnostics
from controller.vaf import ConstantLaw
from human_model.operator import Operator
from human_model.population import sample_volunteer
from human_model.task import Task
from sim.cell import KEEPOUT_CENTER_XY_M, KEEPOUT_RADIUS_M, P_GOAL_XY_M, P_START_WORLD_M
from sim.closed_loop import ClosedLoop, End, LoopFault, OperatorFactory
from sim.errors import SimActionError, SimConfigError, SimError
from sim.plant import Plant, PlantConfig, PlantState
from sim.trial import SimConfig, start_configuration

#        f_world_N (3)          p_world_grip (3)     v_world_grip (3)     goal - grip xy (2)  m_xy   d_xy
OBS_LOW = np.array([-300.0] * 3 + [-2.0] * 3 + [-2.0] * 3 + [-4.0] * 2 + [0.0, 0.0], dtype=np.float32)
OBS_HIGH = np.array([300.0] * 3 + [2.0] * 3 + [2.0] * 3 + [4.0] * 2 + [1000.0, 5000.0], dtype=np.float32)
ACTION_SPACE_TEXT = "Box([-1, 1]^2), float: 2 real, finite numbers (beyond ±1 clipped)"
REWARD_TERMS = ("reward_time", "reward_effort", "reward_oscillation", "reward_final_error", "reward_fault")
RENDER_HEIGHT_PX, RENDER_WIDTH_PX = 480, 640  # within scene.xml's offscreen buffer (MuJoCo's default, 640 x 480)
# The free camera of `render()`: in front of the robot (+x), a little to the start's side, looking down on the
# column, so that the start (y = -0.5 m), the goal (y = +0.5 m) and the handle's way around the column are in view.
RENDER_CAMERA = {"lookat": (0.15, 0.0, 0.1), "distance": 2.5, "azimuth": 165.0, "elevation": -28.0}
_NO_RENDERER: str | None = None  # why this process cannot render (`ManualGuidanceEnv._make_renderer`)

# The known-goal trial of the campaign (experiments/known_goal/trials.py uses the same cell layout).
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


DEFAULT_ACTION_EVERY = 5  # control periods per step


def steps_to_timeout(
    action_every: int = DEFAULT_ACTION_EVERY, task: Task = DEFAULT_TASK, sim: SimConfig = SimConfig()
) -> int:
    """The step on which the env's own timeout has ended an episode at the latest: sim.closed_loop.ClosedLoop's
    hard stop, ceil((time limit + timeout margin) / period) periods, in steps of `action_every` periods (the last
    step may be shorter). A TimeLimit of at least this many steps never truncates before the env does."""
    n_periods = math.ceil((task.time_limit_s + sim.limits.timeout_margin_s) / sim.plant.period_s - 1e-9)
    return -(-n_periods // action_every)


def render_fps(step_s: float) -> int:
    """Frame rate of one frame per step of `step_s` seconds: 1 / step_s rounded to an integer (at least 1)."""
    return max(1, round(1.0 / step_s))


class ManualGuidanceEnv(gym.Env[np.ndarray, np.ndarray]):
    """One known-goal hand-guiding trial per episode; the agent sets the admittance (module docstring)."""

    # the defaults' frame rate; each env sets its own in `self.metadata` (its action_every and period)
    metadata = {"render_modes": ["rgb_array"], "render_fps": render_fps(DEFAULT_ACTION_EVERY * PlantConfig().period_s)}

    def __init__(
        self,
        action_every: int = DEFAULT_ACTION_EVERY,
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
        render_modes = type(self).metadata["render_modes"]
        if render_mode is not None and render_mode not in render_modes:
            valid = ", ".join(repr(mode) for mode in (None, *render_modes))
            raise SimConfigError(f"render_mode={render_mode!r} is not supported; valid: {valid}")
        self.action_every = action_every
        self.d_range_Ns_per_m = (float(d_range_Ns_per_m[0]), float(d_range_Ns_per_m[1]))
        self.bandwidth_range_rad_s = (float(bandwidth_range_rad_s[0]), float(bandwidth_range_rad_s[1]))
        self.task = task
        self.agent_sets_parameters = agent_sets_parameters
        self.sim = sim
        self.reward_weights = reward
        self.render_mode = render_mode
        self.dt = action_every * sim.plant.period_s  # one step [s]
        self.metadata = {**type(self).metadata, "render_fps": render_fps(self.dt)}
        self.steps_to_timeout = steps_to_timeout(action_every, task, sim)
        self._renderer: mujoco.Renderer | None = None  # made by the first render()
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = gym.spaces.Box(OBS_LOW, OBS_HIGH, dtype=np.float32)

        adm = controller.admittance
        self._law: ConstantLaw | None = None
        if agent_sets_parameters:
            self._law = ConstantLaw(adm.m_kg, adm.d_Ns_per_m, adm.m_z_kg, adm.d_z_Ns_per_m)
            self._controller = AdmittanceController(controller, Kinematics(), law=self._law)
        else:
            self._controller = AdmittanceController(controller, Kinematics())
        self._make_operator = operator_factory
        self._plant = Plant(sim.plant)
        self._q_start = start_configuration(np.asarray(task.p_start_world))
        self._goal_world = np.asarray(task.p_goal_world, dtype=float)
        self._goal_xy = (float(self._goal_world[0]), float(self._goal_world[1]))
        T = sim.plant.period_s
        if not reward.oscillation_band_hz < 0.5 / T:
            raise SimConfigError(
                f"reward.oscillation_band_hz={reward.oscillation_band_hz!r} must be below the Nyquist frequency "
                f"{0.5 / T:g} Hz of the control period"
            )
        b0, b1, b2, _, a1, a2 = signal.butter(2, reward.oscillation_band_hz, btype="highpass", fs=1.0 / T, output="sos")[0]
        self._hp_coefficients = (float(b0), float(b1), float(b2), float(a1), float(a2))
        self._ended = True

    # --- action mapping ----------------------------------------------------------------------

    def parameters_of(self, action: np.ndarray) -> tuple[float, float]:
        """(m_xy [kg], d_xy [N·s/m]) an action sets; the action is clipped to [-1, 1] (`check_action`)."""
        return self._parameters(check_action(action))

    def _parameters(self, a: np.ndarray) -> tuple[float, float]:
        """`parameters_of` for an action `check_action` returned."""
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
        if self._law is not None:  # before the first action: the config's constant m, d
            adm = self._controller.config.admittance
            self._law.set_parameters(adm.m_kg, adm.d_Ns_per_m)
        task = self.task
        self._loop = ClosedLoop.start(
            self._plant, self.sim.ft_sensor, rng, self._controller, self._q_start, self._goal_world, self.sim.tare_s,
            functools.partial(self._make_operator, volunteer, task, operator_seed), task.time_limit_s,
            self.sim.limits, start_xy=task.p_start_world[:2],
        )  # fmt: skip
        self._state: PlantState = self._loop.state
        self._f_world = np.zeros(3)
        self._hp_state = [(0.0, 0.0)] * 3  # the biquad's two delay states, per axis
        self._params = (self._controller.law.last.m_xy_kg, self._controller.law.last.d_xy_Ns_per_m)
        self._ended = False
        info = {"t_s": 0.0, "position_error_m": self._position_error_m(), "volunteer": volunteer.to_dict()}
        return self._observation(), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._ended:
            raise SimError("the episode has ended: call reset() before step()")
        a = check_action(action)  # also when the action is ignored: a bad one is the agent's bug either way
        if self._law is not None:
            self._law.set_parameters(*self._parameters(a))
        w_rew = self.reward_weights
        loop, T = self._loop, self._plant.cfg.period_s
        periods, effort_J, osc_N2s = 0, 0.0, 0.0
        end, fault = End.RUNNING, LoopFault.NONE
        for _ in range(self.action_every):
            rec = loop.period()
            periods += 1
            end, fault = loop.status(rec)
            if fault == LoopFault.NONFINITE_STATE:
                break  # unusable state: the observation and the final error keep the last finite one
            diag: Diagnostics = rec.step.diag
            state, nxt = rec.plant, loop.state
            self._state = nxt
            self._params = (diag.law.m_xy_kg, diag.law.d_xy_Ns_per_m)
            self._f_world = diag.f_world_N
            hx, hy, hz = self._high_pass(diag.f_world_N.tolist())
            (fx, fy, fz), (px, py, pz), (qx, qy, qz) = (rec.operator.force_world_N.tolist(), nxt.p_world_grip.tolist(),
                                                        state.p_world_grip.tolist())
            effort_J += abs(fx * (px - qx) + fy * (py - qy) + fz * (pz - qz))
            osc_N2s += (hx * hx + hy * hy + hz * hz) * T
            if end:
                break
        error_m = self._position_error_m()
        terms = {
            "reward_time": -w_rew.time_per_s * periods * T,
            "reward_effort": -w_rew.effort_per_J * effort_J,
            "reward_oscillation": -w_rew.oscillation_per_N2s * osc_N2s,
            "reward_final_error": -w_rew.final_error_per_m * error_m if end else 0.0,
            "reward_fault": -w_rew.fault if end == End.FAULT else 0.0,
        }
        self._ended = bool(end)
        info = {
            **terms,
            "end": str(end),
            "fault": str(fault),
            "t_s": loop.k * T,
            "position_error_m": error_m,
            "m_xy_kg": float(self._params[0]),
            "d_xy_Ns_per_m": float(self._params[1]),
        }
        reward = math.fsum(terms.values())
        return self._observation(), reward, end in (End.RELEASED, End.FAULT), end == End.TIMEOUT, info

    def render(self) -> np.ndarray | None:
        """The scene now as a (480, 640, 3) uint8 RGB frame (render_mode "rgb_array"); None for render_mode None.
        Raises SimError before the first reset() and where no OpenGL backend works (module docstring)."""
        if self.render_mode is None:
            gym.logger.warn("render() does nothing with render_mode=None; make the env with render_mode='rgb_array'")
            return None
        if not hasattr(self, "_loop"):
            raise SimError("call reset() before render(): there is no trial to show yet")
        if self._renderer is None:
            self._renderer = self._make_renderer()
        camera = mujoco.MjvCamera()
        camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        camera.lookat[:] = RENDER_CAMERA["lookat"]
        camera.distance = RENDER_CAMERA["distance"]
        camera.azimuth = RENDER_CAMERA["azimuth"]
        camera.elevation = RENDER_CAMERA["elevation"]
        # reads the kinematics the plant refreshed after its last step; the simulation is not touched
        self._renderer.update_scene(self._plant.data, camera)
        return self._renderer.render()

    def close(self) -> None:
        """Frees the renderer, if render() made one; the env can still reset and step (and render again)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        super().close()

    # --- helpers -----------------------------------------------------------------------------

    def _make_renderer(self) -> mujoco.Renderer:
        """MuJoCo's offscreen renderer, or SimError saying how to get an OpenGL backend."""
        global _NO_RENDERER
        if _NO_RENDERER is None:
            gl = os.environ.get("MUJOCO_GL")
            backend = (gl or "").lower().strip()
            glfw = backend not in ("egl", "osmesa", "disable", "disabled", "off", "false", "0")  # mujoco's choice
            notes = ""
            display = os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
            if glfw and sys.platform.startswith("linux") and not display:
                why = "glfw needs a display, and neither DISPLAY nor WAYLAND_DISPLAY is set"  # not tried: see below
            else:
                with warnings.catch_warnings(record=True) as caught:  # glfw reports its failures as warnings
                    warnings.simplefilter("always")
                    try:
                        return mujoco.Renderer(self._plant.model, RENDER_HEIGHT_PX, RENDER_WIDTH_PX)
                    except Exception as e:  # noqa: BLE001 - backends fail as ImportError, FatalError, AttributeError...
                        why = " ".join(f"{type(e).__name__}: {e}".split())
                notes = "; ".join(dict.fromkeys(" ".join(str(w.message).split()) for w in caught))
            # Kept for the whole process: mujoco reads MUJOCO_GL once, on import, and after one failed GL context a
            # second attempt in the same process aborts it (libc++ "recursive initialization").
            _NO_RENDERER = (
                f"render() found no working OpenGL backend for MuJoCo's offscreen renderer with "
                f"{'MUJOCO_GL=' + repr(gl) if gl is not None else 'MUJOCO_GL unset (glfw)'}: {why}"
                f"{' (' + notes + ')' if notes else ''}. Set the MUJOCO_GL environment variable before Python starts "
                "(mujoco reads it on import): MUJOCO_GL=egl for headless rendering on a GPU or on Mesa's software "
                "renderer (Debian/Ubuntu packages libegl1 and libgl1-mesa-dri), MUJOCO_GL=osmesa for software "
                "rendering (package libosmesa6; without it importing mujoco fails), or MUJOCO_GL=glfw (the default) "
                "with a display (DISPLAY set, e.g. by xvfb-run; package libgl1). The Python packages PyOpenGL and glfw "
                "come with mujoco. render_mode=None needs no OpenGL."
            )
        raise SimError(_NO_RENDERER)


    def _high_pass(self, x: list[float]) -> tuple[float, float, float]:
        """One sample (per axis) of the oscillation high-pass (biquad, transposed direct form II), in plain floats:
        at 3 components numpy's per-call overhead was most of its cost."""
        b0, b1, b2, a1, a2 = self._hp_coefficients
        (z0x, z1x), (z0y, z1y), (z0z, z1z) = self._hp_state
        x_x, x_y, x_z = x
        y_x, y_y, y_z = b0 * x_x + z0x, b0 * x_y + z0y, b0 * x_z + z0z
        self._hp_state = [(b1 * x_x - a1 * y_x + z1x, b2 * x_x - a2 * y_x), (b1 * x_y - a1 * y_y + z1y, b2 * x_y - a2 * y_y),
                          (b1 * x_z - a1 * y_z + z1z, b2 * x_z - a2 * y_z)]
        return y_x, y_y, y_z

    def _position_error_m(self) -> float:
        p = self._state.p_world_grip
        return math.hypot(p[0] - self._goal_world[0], p[1] - self._goal_world[1])

    def _observation(self) -> np.ndarray:
        s = self._state
        p = s.p_world_grip.tolist()
        gx, gy = self._goal_xy
        # one array from plain floats (the same subtractions), clipped in float64, then float32: ~2x fewer numpy calls
        obs = np.array([*self._f_world.tolist(), *p, *s.v_world_grip.tolist(), gx - p[0], gy - p[1], *self._params])
        return np.clip(obs, OBS_LOW, OBS_HIGH, out=obs).astype(np.float32)


_ACTION_REPR = reprlib.Repr()  # Python 3.11's Repr takes no keyword arguments
_ACTION_REPR.maxother, _ACTION_REPR.maxstring, _ACTION_REPR.maxlist, _ACTION_REPR.maxtuple = 80, 40, 4, 4


def check_action(action: Any) -> np.ndarray:
    """The action as a float (2,) array clipped to [-1, 1]; SimActionError unless it holds 2 real, finite numbers."""
    if type(action) is np.ndarray and action.shape == (2,) and action.dtype.char in "fd":  # what agents send
        u, v = action.tolist()  # plain floats: the same values, without numpy's per-call cost (6.4 -> 0.6 µs a step)
        if math.isfinite(u) and math.isfinite(v):
            return np.array((-1.0 if u < -1.0 else 1.0 if u > 1.0 else u, -1.0 if v < -1.0 else 1.0 if v > 1.0 else v))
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
