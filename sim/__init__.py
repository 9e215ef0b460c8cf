"""MuJoCo plant, FT sensor, the 4 ms loop, trials, and the Gymnasium environment `vaf/ManualGuidance-v0`.

Importing the package only registers the environment (by string entry point: nothing heavy is imported
until `gymnasium.make`). The public names below are importable from the package (`from sim import run_trial`);
they load on first use.
"""

import importlib
from typing import Any

import gymnasium

_EXPORTS = {
    "ClosedLoop": "sim.closed_loop",
    "Controller": "sim.closed_loop",
    "Operator": "sim.closed_loop",
    "OperatorFactory": "sim.closed_loop",
    "PeriodRecord": "sim.closed_loop",
    "LoopLimits": "sim.closed_loop",
    "End": "sim.closed_loop",
    "LoopFault": "sim.closed_loop",
    "LoopOutcome": "sim.loop",
    "Hook": "sim.loop",
    "run_loop": "sim.loop",
    "TrialSpec": "sim.trial",
    "TrialResult": "sim.trial",
    "TrialLog": "sim.trial",
    "SimConfig": "sim.trial",
    "run_trial": "sim.trial",
    "start_configuration": "sim.trial",
    "Plant": "sim.plant",
    "PlantConfig": "sim.plant",
    "PlantState": "sim.plant",
    "FtSensor": "sim.ft_sensor",
    "FtSensorConfig": "sim.ft_sensor",
    "FaultSpec": "sim.fault_injection",
    "FaultSummary": "sim.fault_tally",
    "ManualGuidanceEnv": "sim.gym_env",
    "SimError": "sim.errors",
    "SimConfigError": "sim.errors",
}
__all__ = sorted([*_EXPORTS, "MANUAL_GUIDANCE_ENV_ID", "MANUAL_GUIDANCE_MAX_EPISODE_STEPS"])


def __getattr__(name: str) -> Any:  # PEP 562: a public name is imported on first use, then kept
    if name not in _EXPORTS:
        raise AttributeError(f"module 'sim' has no attribute {name!r}")
    globals()[name] = getattr(importlib.import_module(_EXPORTS[name]), name)
    return globals()[name]


MANUAL_GUIDANCE_ENV_ID = "vaf/ManualGuidance-v0"

# gymnasium's TimeLimit: the step on which the default env's own timeout has ended an episode at the latest
# (sim.gym_env.steps_to_timeout): the task's time limit, 60 s, plus the loop's hard-stop margin, 5 s, in steps of
# action_every = 5 periods of 4 ms, i.e. ceil(65 000 ms / 20 ms). Plain numbers keep `import sim` light;
# tests/test_gym_render.py checks them against the defaults in code.
MANUAL_GUIDANCE_MAX_EPISODE_STEPS = -(-(60_000 + 5_000) // (5 * 4))  # 3250

if MANUAL_GUIDANCE_ENV_ID not in gymnasium.registry:
    gymnasium.register(
        id=MANUAL_GUIDANCE_ENV_ID,
        entry_point="sim.gym_env:ManualGuidanceEnv",
        max_episode_steps=MANUAL_GUIDANCE_MAX_EPISODE_STEPS,
    )
