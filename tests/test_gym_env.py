"""The Gymnasium environment vaf/ManualGuidance-v0 (sim/gym_env.py) and its baselines script."""

from __future__ import annotations

import importlib
import json
import math
import subprocess
import sys
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from scipy import signal

import sim
from controller.config import ControllerConfig
from experiments.learning import baselines as gym_baselines
from human_model.operator import Operator
from human_model.task import Task
from sim.errors import SimConfigError, SimError
from controller.errors import ConfigError
from controller.vaf import ConstantLaw
from sim.gym_env import REWARD_TERMS, ManualGuidanceEnv, RewardWeights

T = 0.004
START = (0.10, -0.50, 0.45)
SHORT_TASK = Task(START, (0.10, -0.40, 0.45), time_limit_s=20.0)  # 10 cm, clear of the column


def run_episode(env, action, seed):
    """Steps of one episode with a constant action: [(obs, reward, terminated, truncated, info)]."""
    env.reset(seed=seed)
    steps = []
    while True:
        steps.append(env.step(action))
        if steps[-1][2] or steps[-1][3]:
            return steps


def reward_sum(info):
    return math.fsum(v for k, v in info.items() if k.startswith("reward_"))


def test_import_registers_lazily_and_once():
    code = (
        "import sys, gymnasium, sim; "
        "assert 'mujoco' not in sys.modules and 'sim.gym_env' not in sys.modules, sorted(sys.modules); "
        "print(gymnasium.spec('vaf/ManualGuidance-v0').entry_point)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "sim.gym_env:ManualGuidanceEnv"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        importlib.reload(sim)  # a second registration would warn "Overriding environment"
    assert [str(w.message) for w in caught] == []


def test_check_env_passes_without_warnings():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gymnasium.make(sim.MANUAL_GUIDANCE_ENV_ID)
        check_env(env.unwrapped, skip_render_check=not _renders_here())  # else render() raises: test_gym_render.py
        env.close()
    assert [str(w.message) for w in caught] == []


def test_action_maps_log_scale_onto_damping_and_bandwidth():
    env = ManualGuidanceEnv(d_range_Ns_per_m=(50.0, 600.0), bandwidth_range_rad_s=(2.0, 20.0))
    assert env.parameters_of(np.array([-1.0, -1.0])) == pytest.approx((25.0, 50.0))  # m = 50 / 2
    assert env.parameters_of(np.array([1.0, 1.0])) == pytest.approx((30.0, 600.0))  # m = 600 / 20
    d_mid, omega_mid = math.sqrt(50 * 600), math.sqrt(2 * 20)  # geometric means
    assert env.parameters_of(np.array([0.0, 0.0])) == pytest.approx((d_mid / omega_mid, d_mid))
    assert env.parameters_of(np.array([7.0, -3.0])) == env.parameters_of(np.array([1.0, -1.0]))  # clipped
    for m, d in ((10.0, 100.0), (25.0, 250.0), (40.0, 400.0), (2.5, 50.0)):
        a = env.action_for(m, d)
        assert a in env.action_space
        assert env.parameters_of(a) == pytest.approx((m, d), rel=1e-6)
    with pytest.raises(SimConfigError, match=r"bandwidth.*\[2.0, 20.0\]"):
        env.action_for(100.0, 100.0)  # 1 rad/s
    with pytest.raises(SimConfigError, match=r"action_every=0 must be an integer in \[1, 250\]"):
        ManualGuidanceEnv(action_every=0)


def test_constant_law_returns_what_was_set_and_keeps_it():
    law = ConstantLaw(10.0, 100.0, 25.0, 250.0)
    law.set_parameters(3.0, 70.0)
    law.reset(np.zeros(3), np.ones(3))
    law.set_goal(np.zeros(3), np.ones(3))
    out = law.update(np.array([5.0, 0.0, 0.0]), (0.0, 0.0, 0.0), np.zeros(6), None)
    assert (out.m_xy_kg, out.d_xy_Ns_per_m, out.m_z_kg, out.d_z_Ns_per_m) == (3.0, 70.0, 25.0, 250.0)
    assert law.last == out
    with pytest.raises(ConfigError, match="d_xy_Ns_per_m=nan"):
        law.set_parameters(3.0, float("nan"))


def test_reach_terminates_and_reward_terms_add_up():
    env = ManualGuidanceEnv(task=SHORT_TASK, controller=ControllerConfig.preset("IAF-L"))
    action = env.action_for(10.0, 100.0)
    m, d = env.parameters_of(action)
    steps = run_episode(env, action, seed=0)
    for _, reward, _, _, info in steps:
        assert [k for k in info if k.startswith("reward_")] == list(REWARD_TERMS)
        assert reward == reward_sum(info)
        assert (info["m_xy_kg"], info["d_xy_Ns_per_m"]) == (m, d)  # the controller used the agent's law
    *middle, (obs, _, terminated, truncated, info) = steps
    assert all(not (s[2] or s[3]) and s[4]["end"] == "" and s[4]["reward_final_error"] == 0.0 for s in middle)
    assert terminated and not truncated and info["end"] == "released" and info["fault"] == ""
    assert info["position_error_m"] < 0.02  # operator tolerance <= 10 mm, perception <= 5 mm
    assert info["reward_final_error"] == pytest.approx(-RewardWeights().final_error_per_m * info["position_error_m"])
    assert math.fsum(s[4]["reward_time"] for s in steps) == pytest.approx(-info["t_s"])
    assert np.allclose(obs[9:11], np.array(SHORT_TASK.p_goal_world[:2]) - obs[3:5], atol=1e-6)


def test_constant_action_reproduces_the_preset_law():
    cfg = ControllerConfig.preset("IAF-L")
    agent = ManualGuidanceEnv(task=SHORT_TASK, controller=cfg)
    preset = ManualGuidanceEnv(task=SHORT_TASK, controller=cfg, agent_sets_parameters=False)
    ours = run_episode(agent, agent.action_for(10.0, 100.0), seed=1)
    theirs = run_episode(preset, np.zeros(2, dtype=np.float32), seed=1)  # action ignored
    assert len(ours) == len(theirs)
    for a, b in zip(ours, theirs):
        np.testing.assert_allclose(a[0], b[0], rtol=1e-6, atol=1e-6)  # the action's d is 100 to 1e-8
        assert a[1] == pytest.approx(b[1], rel=1e-6)
        assert a[2:4] == b[2:4]


def test_oscillation_term_is_the_high_passed_force_energy():
    env = ManualGuidanceEnv(task=SHORT_TASK, action_every=1)
    obs0, _ = env.reset(seed=2)
    action = env.action_for(5.0, 60.0)
    forces, osc = [], 0.0
    while True:
        obs, _, terminated, truncated, info = env.step(action)
        forces.append(obs[:3])
        osc += info["reward_oscillation"]
        if terminated or truncated:
            break
    sos = signal.butter(2, RewardWeights().oscillation_band_hz, btype="highpass", fs=1 / T, output="sos")
    high = signal.sosfilt(sos, np.array(forces, dtype=float), axis=0)
    assert osc < 0
    assert osc == pytest.approx(-RewardWeights().oscillation_per_N2s * np.sum(high**2) * T, rel=1e-4)


def test_same_seed_same_episode():
    actions = np.random.default_rng(0).uniform(-1, 1, (40, 2)).astype(np.float32)

    def rollout(env, seed):
        obs, info = env.reset(seed=seed)
        out = [obs]
        for a in actions:
            obs, reward, terminated, truncated, _ = env.step(a)
            out.append(np.append(obs, reward))
            if terminated or truncated:
                break
        return info["volunteer"], np.concatenate(out)

    env = ManualGuidanceEnv()
    first = rollout(env, 3)
    again = rollout(env, 3)
    fresh = rollout(ManualGuidanceEnv(), 3)
    other = rollout(env, 4)
    assert first[0] == again[0] == fresh[0]
    assert np.array_equal(first[1], again[1]) and np.array_equal(first[1], fresh[1])
    assert other[0] != first[0] and not np.array_equal(other[1][: len(first[1])], first[1][: len(other[1])])


def test_time_limit_truncates():
    task = Task(START, (0.10, 0.50, 0.45), time_limit_s=0.2)
    env = ManualGuidanceEnv(task=task)
    steps = run_episode(env, env.action_for(10.0, 100.0), seed=0)
    _, reward, terminated, truncated, info = steps[-1]
    assert truncated and not terminated and info["end"] == "timeout"
    assert 0.2 <= info["t_s"] <= 0.2 + env.action_every * T
    assert info["reward_final_error"] < 0 and reward == reward_sum(info)


class _Shove:
    """Operator test double: the real operator's output with a push beyond the FT300's 300 N range."""

    def __init__(self, params, task, seed):
        self._operator = Operator(params, task, seed)

    def step(self, t_s, p_world_handle, v_world_handle):
        out = self._operator.step(t_s, p_world_handle, v_world_handle)
        return out._replace(force_world_N=np.array([0.0, 400.0, 0.0]))


def test_excessive_force_terminates_with_a_fault():
    env = ManualGuidanceEnv(operator_factory=_Shove)
    steps = run_episode(env, env.action_for(10.0, 100.0), seed=0)
    _, reward, terminated, truncated, info = steps[-1]
    assert terminated and not truncated
    assert (info["end"], info["fault"]) == ("fault", "excessive_force")
    assert info["reward_fault"] == -RewardWeights().fault and reward == reward_sum(info)
    assert info["t_s"] < 0.1  # the first sensor samples after the push
    with pytest.raises(SimError, match="call reset"):
        env.step(env.action_space.sample())


def test_baselines_script_prints_a_table_and_a_json_line(capsys):
    assert gym_baselines.main(["--episodes", "1", "--seed", "5"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    record = json.loads(lines[-1])
    assert list(record["techniques"]) == list(gym_baselines.TECHNIQUES)
    for name, score in record["techniques"].items():
        assert any(line.startswith(name) for line in lines[:-1])
        assert score["return_mean"] == pytest.approx(math.fsum(score["terms_mean"].values()))
        assert sum(score["ends"].values()) == 1
    with pytest.raises(SystemExit) as exc:
        gym_baselines.main(["--episodes", "0"])
    assert exc.value.code == 2
    assert "--episodes: 0 is out of range; valid: 1 to 1000" in capsys.readouterr().err


def _renders_here() -> bool:
    """Whether this process can render a frame (mujoco's OpenGL backend, MUJOCO_GL): found by trying."""
    env = ManualGuidanceEnv(render_mode="rgb_array")
    env.reset(seed=0)
    try:
        env.render()
        return True
    except SimError:
        return False
    finally:
        env.close()
