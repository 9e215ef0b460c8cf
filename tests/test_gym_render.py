"""vaf/ManualGuidance-v0 with standard tooling: render_mode "rgb_array" (as Stable-Baselines3's make_vec_env asks
for it), the registered time limit, the frame rate, and gymnasium's env checker.

Whether this machine can render depends on the OpenGL backend mujoco found when it was imported (MUJOCO_GL):
the tests find out by trying and hold the env to the contract of whichever case applies (a frame, or a SimError
naming MUJOCO_GL); subprocesses try MUJOCO_GL=egl and a run with OpenGL switched off.
"""

from __future__ import annotations

import functools
import inspect
import json
import math
import os
import subprocess
import sys
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sim
from human_model.operator import Operator
from human_model.task import Task
from sim.closed_loop import LoopLimits
from sim.errors import SimConfigError, SimError
from sim.gym_env import (
    DEFAULT_TASK,
    RENDER_HEIGHT_PX,
    RENDER_WIDTH_PX,
    ManualGuidanceEnv,
    render_fps,
    steps_to_timeout,
)
from sim.plant import PlantConfig
from sim.trial import SimConfig

ENV_ID = sim.MANUAL_GUIDANCE_ENV_ID
T = 0.004
START = (0.10, -0.50, 0.45)
SHORT_TASK = Task(START, (0.10, -0.40, 0.45), time_limit_s=20.0)  # 10 cm, clear of the column


@functools.cache
def rendering_here() -> tuple[bool, str]:
    """(True, "") if this process can render a frame, else (False, the SimError's message): found by trying."""
    env = ManualGuidanceEnv(render_mode="rgb_array")
    env.reset(seed=0)
    try:
        env.render()
    except SimError as e:
        return False, str(e)
    finally:
        env.close()
    return True, ""


def assert_frame(frame) -> None:
    """The rgb_array contract: an (H, W, 3) uint8 picture of something, not a blank."""
    assert isinstance(frame, np.ndarray)
    assert frame.dtype == np.uint8 and frame.shape == (RENDER_HEIGHT_PX, RENDER_WIDTH_PX, 3)
    assert frame.std() > 5.0  # sky, floor, robot: not one colour
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 100


def assert_no_gl_error(message: str) -> None:
    """The no-OpenGL contract: an honest message naming MUJOCO_GL, its backends and the system packages."""
    assert "MUJOCO_GL" in message
    for backend in ("MUJOCO_GL=egl", "MUJOCO_GL=osmesa", "MUJOCO_GL=glfw"):
        assert backend in message
    assert "libegl1" in message and "libosmesa6" in message


# --- a fake of Stable-Baselines3's make_vec_env: its calls, in its order ---------------------------------------


class _Monitor(gymnasium.Wrapper):
    """As SB3's Monitor: refuses a step before reset or after the episode's end; adds info["episode"] at the end."""

    def __init__(self, env: gymnasium.Env) -> None:
        super().__init__(env)
        self.needs_reset = True

    def reset(self, **kwargs):
        self.needs_reset, self._rewards = False, []
        return self.env.reset(**kwargs)

    def step(self, action):
        if self.needs_reset:
            raise RuntimeError("Tried to step environment that needs reset")
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._rewards.append(float(reward))
        if terminated or truncated:
            self.needs_reset = True
            info = {**info, "episode": {"r": math.fsum(self._rewards), "l": len(self._rewards)}}
        return obs, reward, terminated, truncated, info


class _VecEnv:
    """As SB3's DummyVecEnv: envs stepped in turn, reset with seed + rank once after `seed`, auto-reset at the end."""

    def __init__(self, env_fns) -> None:
        self.envs = [fn() for fn in env_fns]
        self._seeds: list[int | None] = [None] * len(self.envs)
        self.render_mode = self.envs[0].render_mode
        self.metadata = self.envs[0].metadata

    def seed(self, seed: int | None) -> None:
        self._seeds = [None if seed is None else seed + rank for rank in range(len(self.envs))]

    def reset(self):
        obs = [env.reset(seed=seed)[0] for env, seed in zip(self.envs, self._seeds)]
        self._seeds = [None] * len(self.envs)
        return np.stack(obs)

    def step(self, actions):
        obs, rewards, dones, infos = [], [], [], []
        for env, action in zip(self.envs, actions):
            o, r, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                info = {**info, "terminal_observation": o}
                o, _ = env.reset()
            obs.append(o), rewards.append(r), dones.append(terminated or truncated), infos.append(info)
        return np.stack(obs), np.array(rewards), np.array(dones), infos

    def get_images(self):
        return [env.render() for env in self.envs]

    def close(self) -> None:
        for env in self.envs:
            env.close()


def fake_make_vec_env(env_id: str, n_envs: int = 1, seed: int | None = None, env_kwargs: dict | None = None):
    """SB3's pattern: gym.make(env_id, render_mode="rgb_array" unless env_kwargs say otherwise) (retried without it
    on TypeError), the action space seeded with seed + rank, a Monitor, a vec env seeded for its first reset."""
    env_kwargs = env_kwargs or {}
    made_without_render_mode = []

    def make_env(rank: int):
        def _init():
            kwargs = {"render_mode": "rgb_array", **env_kwargs}
            try:
                env = gymnasium.make(env_id, **kwargs)
            except TypeError:
                made_without_render_mode.append(rank)
                env = gymnasium.make(env_id, **env_kwargs)
            if seed is not None:
                env.action_space.seed(seed + rank)
            return _Monitor(env)

        return _init

    vec_env = _VecEnv([make_env(rank) for rank in range(n_envs)])
    vec_env.seed(seed)
    vec_env.made_without_render_mode = made_without_render_mode
    return vec_env


def test_make_vec_env_pattern_makes_rendering_envs_that_step():
    vec = fake_make_vec_env(ENV_ID, n_envs=2, seed=3, env_kwargs={"task": SHORT_TASK})
    assert vec.made_without_render_mode == []  # gym.make took render_mode="rgb_array"
    assert vec.render_mode == "rgb_array" and [env.render_mode for env in vec.envs] == ["rgb_array"] * 2
    assert vec.metadata["render_modes"] == ["rgb_array"] and vec.metadata["render_fps"] == 50
    assert [env.spec.max_episode_steps for env in vec.envs] == [sim.MANUAL_GUIDANCE_MAX_EPISODE_STEPS] * 2
    obs = vec.reset()
    assert obs.shape == (2, 13) and obs.dtype == np.float32
    assert [env.unwrapped.np_random_seed for env in vec.envs] == [3, 4]  # reset with seed + rank
    for _ in range(5):
        obs, rewards, dones, infos = vec.step(np.stack([env.action_space.sample() for env in vec.envs]))
        assert obs.shape == (2, 13) and rewards.shape == (2,) and not dones.any()
        assert all(info["end"] == "" for info in infos)
    renders, message = rendering_here()
    if renders:
        for frame in vec.get_images():
            assert_frame(frame)
    else:
        with pytest.raises(SimError) as exc:
            vec.get_images()
        assert_no_gl_error(str(exc.value))
    # to the end of an episode: the monitor's record, then the auto-reset
    action = vec.envs[0].unwrapped.action_for(10.0, 100.0)
    for k in range(1, steps_to_timeout(task=SHORT_TASK) + 1):
        _, _, dones, infos = vec.step(np.stack([action, action]))
        if dones[0]:
            break
    assert dones[0] and infos[0]["end"] in ("released", "timeout") and infos[0]["episode"]["l"] == k + 5
    assert "terminal_observation" in infos[0]
    vec.close()
    vec.close()  # closing twice is allowed

    # env_kwargs may override the render mode, as SB3 lets them
    vec = fake_make_vec_env(ENV_ID, env_kwargs={"render_mode": None, "task": SHORT_TASK})
    assert vec.render_mode is None and vec.envs[0].unwrapped._renderer is None
    vec.close()


# --- the registered time limit -------------------------------------------------------------------------------


def test_registered_time_limit_is_the_default_env_own_timeout():
    action_every = inspect.signature(ManualGuidanceEnv).parameters["action_every"].default
    period_s = PlantConfig().period_s
    assert (action_every, period_s, SimConfig().limits) == (5, T, LoopLimits())
    periods = math.ceil((DEFAULT_TASK.time_limit_s + LoopLimits().timeout_margin_s) / period_s - 1e-9)
    formula = math.ceil(periods / action_every)
    assert formula == 3250
    env = gymnasium.make(ENV_ID)
    assert env.spec.max_episode_steps == sim.MANUAL_GUIDANCE_MAX_EPISODE_STEPS == formula
    assert env.unwrapped.steps_to_timeout == steps_to_timeout() == formula
    env.close()


class _Clinger:
    """Operator test double: never lets go, so only a timeout can end the episode."""

    def __init__(self, params, task, seed):
        self._operator = Operator(params, task, seed)

    def step(self, t_s, p_world_handle, v_world_handle):
        return self._operator.step(t_s, p_world_handle, v_world_handle)._replace(released=False)


def test_env_timeout_ends_the_episode_on_the_step_the_time_limit_allows():
    task = Task(START, (0.10, 0.50, 0.45), time_limit_s=0.2)
    sim_cfg = SimConfig(limits=LoopLimits(timeout_margin_s=0.1))
    kwargs = {"task": task, "sim": sim_cfg, "operator_factory": _Clinger, "action_every": 7}
    n = steps_to_timeout(7, task, sim_cfg)
    assert n == math.ceil(math.ceil(0.3 / T - 1e-9) / 7) == 11  # 75 periods, the last step 5 of them

    def run(max_episode_steps):
        env = gymnasium.make(ENV_ID, max_episode_steps=max_episode_steps, **kwargs)
        assert env.unwrapped.steps_to_timeout == n
        env.reset(seed=0)
        for k in range(1, 10 * n):
            _, _, terminated, truncated, info = env.step(env.action_space.sample())
            if terminated or truncated:
                env.close()
                return k, terminated, truncated, info

    k, terminated, truncated, info = run(n)  # the env's own timeout and the TimeLimit on the same step
    assert (k, terminated, truncated, info["end"]) == (n, False, True, "timeout")
    assert info["t_s"] == pytest.approx(0.3)
    k, _, truncated, info = run(-1)  # no TimeLimit: the env ends it by itself, on that step
    assert (k, truncated, info["end"]) == (n, True, "timeout")
    k, _, truncated, info = run(n - 1)  # one step less and the TimeLimit would cut the trial short
    assert (k, truncated, info["end"]) == (n - 1, True, "")


# --- render_mode, render_fps, render() --------------------------------------------------------------------------


@pytest.mark.parametrize("action_every", [1, 3, 5, 250])
def test_render_fps_is_one_frame_per_step(action_every):
    env = ManualGuidanceEnv(action_every=action_every, render_mode="rgb_array")
    assert env.dt == pytest.approx(action_every * T)
    fps = env.metadata["render_fps"]
    assert isinstance(fps, int) and fps == max(1, round(1.0 / (action_every * T))) == render_fps(env.dt)
    assert abs(fps - 1.0 / env.dt) <= 0.5
    assert env.metadata["render_modes"] == ["rgb_array"]
    assert ManualGuidanceEnv.metadata["render_fps"] == 50  # the class's: the default action_every


def test_render_modes_and_render_without_a_trial():
    for mode in ("human", "ansi", "rgb_array_list", "depth_array"):
        with pytest.raises(SimConfigError, match=rf"render_mode='{mode}' is not supported; valid: None, 'rgb_array'"):
            ManualGuidanceEnv(render_mode=mode)
    env = ManualGuidanceEnv(render_mode="rgb_array")
    with pytest.raises(SimError, match=r"call reset\(\) before render\(\)"):
        env.render()
    quiet = ManualGuidanceEnv()
    quiet.reset(seed=0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert quiet.render() is None
    assert any("render_mode=None" in str(w.message) for w in caught)
    assert quiet._renderer is None


def test_render_returns_a_frame_or_a_simerror_naming_mujoco_gl():
    env = ManualGuidanceEnv(task=SHORT_TASK, render_mode="rgb_array")  # making it needs no OpenGL
    env.reset(seed=4)
    assert env._renderer is None  # made lazily, by the first render()
    renders, message = rendering_here()
    if renders:
        first = env.render()
        assert_frame(first)
        for _ in range(50):
            env.step(env.action_for(10.0, 100.0))
        moved = env.render()
        assert_frame(moved)
        assert not np.array_equal(first, moved)  # the robot and the handle moved
        env.close()
        assert env._renderer is None
        env.reset(seed=4)
        np.testing.assert_array_equal(env.render(), first)  # a new renderer after close(): the same picture
    else:
        assert_no_gl_error(message)
        for _ in range(2):  # the failure is kept: the same message, no second attempt
            with pytest.raises(SimError) as exc:
                env.render()
            assert str(exc.value) == message
        env.step(env.action_space.sample())  # the env still steps
    env.close()


def test_rendering_does_not_change_the_simulation():
    actions = np.random.default_rng(1).uniform(-1, 1, (30, 2)).astype(np.float32)

    def rollout(render_mode):
        env = ManualGuidanceEnv(task=SHORT_TASK, render_mode=render_mode)
        out = [env.reset(seed=9)[0]]
        for k, a in enumerate(actions):
            if render_mode is not None and k % 10 == 0:
                try:
                    env.render()
                except SimError:
                    pass  # no OpenGL here: the attempt must not change anything either
            obs, reward, _, _, _ = env.step(a)
            out.append(np.append(obs, reward))
        env.close()
        return np.concatenate(out)

    np.testing.assert_array_equal(rollout("rgb_array"), rollout(None))


def test_check_env_passes_with_rgb_array():
    renders, _ = rendering_here()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gymnasium.make(ENV_ID, render_mode="rgb_array")
        # where nothing can render, render() raising SimError is its contract (tested above): skip that part only
        check_env(env.unwrapped, skip_render_check=not renders)
        env.close()
    assert [str(w.message) for w in caught] == []


_SUBPROCESS = """
import json
try:
    import mujoco
except Exception as e:  # mujoco picks its backend on import (osmesa without libOSMesa fails here, for one)
    print(json.dumps({"import_error": f"{type(e).__name__}: {e}"}))
    raise SystemExit(0)
import gymnasium, numpy as np, sim
from sim.errors import SimError
env = gymnasium.make(sim.MANUAL_GUIDANCE_ENV_ID, render_mode="rgb_array")
env.reset(seed=0)
env.step(env.action_space.sample())
try:
    frame = env.render()
    out = {"ok": True, "shape": list(frame.shape), "dtype": str(frame.dtype), "std": float(frame.std())}
except SimError as e:
    out = {"ok": False, "message": str(e)}
env.close()
print(json.dumps(out))
"""


@pytest.mark.parametrize("mujoco_gl", ["egl", "disable"])
def test_render_in_a_fresh_process_with_mujoco_gl(mujoco_gl):
    env = {**os.environ, "MUJOCO_GL": mujoco_gl}
    env.pop("PYOPENGL_PLATFORM", None)  # mujoco's egl backend sets it; a stale value would refuse egl
    proc = subprocess.run([sys.executable, "-c", _SUBPROCESS], capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    if "import_error" in out:  # before the env exists: nothing it could catch
        pytest.skip(f"MUJOCO_GL={mujoco_gl}: importing mujoco fails on this machine ({out['import_error']})")
    if mujoco_gl == "disable":  # no OpenGL at all: making and stepping work, render() says what to do
        assert not out["ok"]
        assert "MUJOCO_GL='disable'" in out["message"]
        assert_no_gl_error(out["message"])
    elif out["ok"]:
        assert out["shape"] == [RENDER_HEIGHT_PX, RENDER_WIDTH_PX, 3] and out["dtype"] == "uint8" and out["std"] > 5
    else:
        assert "MUJOCO_GL='egl'" in out["message"]
        assert_no_gl_error(out["message"])
