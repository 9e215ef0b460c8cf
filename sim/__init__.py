"""MuJoCo plant, FT sensor, the 4 ms loop, trials, and the Gymnasium environment `vaf/ManualGuidance-v0`.

Importing the package only registers the environment (by string entry point: nothing heavy is imported
until `gymnasium.make`).
"""

import gymnasium

MANUAL_GUIDANCE_ENV_ID = "vaf/ManualGuidance-v0"

if MANUAL_GUIDANCE_ENV_ID not in gymnasium.registry:
    gymnasium.register(id=MANUAL_GUIDANCE_ENV_ID, entry_point="sim.gym_env:ManualGuidanceEnv")
