"""MuJoCo plant, FT sensor, the 4 ms loop, trials, and the Gymnasium environment `vaf/ManualGuidance-v0`.

Importing the package only registers the environment (by string entry point: nothing heavy is imported
until `gymnasium.make`).
"""

import gymnasium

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
