"""The operator's per-period fast paths change no output bit: closed-loop runs against stored digests.

`Operator.step` runs several small steps inlined (the felt resistance, the extremum seeker, the pace, the steady-pace
check, the arm, the tremor and force noise in one call, the probe's speed shape, the route's blocked-segment test)
for speed. `tests/data/human_fast_paths_reference.json` holds what the readable implementation before those fast
paths gave in the runs below: per run, a SHA-256 digest of every output bit (force, released, every diagnostics
field) over each chunk of `CHUNK` periods, the periods at which the phase changed, and the number of periods run.
Each run couples the operator to a small admittance plant (m dv/dt + d v = f, plain floats), so its inputs depend on
its own earlier outputs: one changed bit anywhere shows up as a different digest from that chunk on. The runs cover
every mode: reach around the column (with a direction-dependent plant, so the haptic layer steers), reach without a
column, the unknown goal on a goal-driven plant (probing, exploring, arrival, release), against a wall (stall),
without haptic steering, the stiff arm with visual correction, and the non-searching follower.

The other human-model tests check the behaviour within tolerances; this one checks that a speed-up changed none of
it. If a change is meant to alter the operator's behaviour, this test fails by design: check the change is intended,
then regenerate the file with `python -m tests.test_human_fast_paths --write` and say so in the commit.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import struct
import sys
from pathlib import Path

import numpy as np
import pytest

REFERENCE = Path(__file__).parent / "data" / "human_fast_paths_reference.json"
CHUNK = 250  # periods per digest
RUN_NAMES = ("reach, direction-dependent plant", "reach, no column, lists", "unknown goal, goal-driven plant",
             "unknown goal, a wall", "unknown goal, no haptic steering", "stiff arm, visual correction", "follower")
T_S = 0.004  # control period [s]


def _damping(kind: str, goal_xy: tuple[float, float], p: list[float], v: list[float]) -> float:
    """The plant's damping [N·s/m] for the handle at p moving at v."""
    speed = math.hypot(v[0], v[1])
    if kind == "const" or speed < 1e-9:
        return 250.0
    if kind == "aniso":  # lowest 45° off the route (+y)
        c = (v[0] + v[1]) * math.sqrt(0.5) / speed
        return 50.0 + 200.0 * (1.0 - c * c)
    # "goal": easy toward the goal, heavy away from it (what the VAF does, roughly)
    dx, dy = goal_xy[0] - p[0], goal_xy[1] - p[1]
    d = math.hypot(dx, dy)
    if d < 1e-9:
        return 400.0
    c = (dx * v[0] + dy * v[1]) / (d * speed)
    return 100.0 + 150.0 * (1.0 - c) if c >= 0.0 else 400.0 - 200.0 * c


def _bits(out) -> bytes:
    """Every bit of one output (force, released, each diagnostics field)."""
    parts = [np.asarray(out.force_world_N, dtype=float).tobytes(), b"1" if out.released else b"0"]
    for value in out.diag:
        if isinstance(value, np.ndarray):
            parts.append(value.dtype.str.encode() + value.tobytes())
        elif isinstance(value, str):
            parts.append(value.encode())
        else:
            parts.append(struct.pack("<d", value))
    return b"|".join(parts)


def _closed_loop(op, task, plant: str, periods: int, wall_m: float | None = None, as_lists: bool = False) -> dict:
    p, v = list(task.p_start_world), [0.0, 0.0, 0.0]
    goal_xy = task.p_goal_world[:2]
    digests, phases, digest = [], [], hashlib.sha256()
    last_phase, n = None, 0
    for i in range(periods):
        t = i * T_S
        out = op.step(t, list(p) if as_lists else np.array(p), list(v) if as_lists else np.array(v))
        digest.update(_bits(out))
        n = i + 1
        phase = out.diag.phase
        if phase != last_phase:
            phases.append([i, phase])
            last_phase = phase
        if n % CHUNK == 0:
            digests.append(digest.hexdigest()[:16])
            digest = hashlib.sha256()
        if out.released:
            break
        f = out.force_world_N.tolist()
        d = _damping(plant, goal_xy, p, v)
        m = d / 10.0
        v = [(v[k] + T_S / m * f[k]) / (1.0 + T_S * d / m) for k in range(3)]
        v[2] *= 0.2  # the robot's vertical axis is stiff
        p = [p[k] + T_S * v[k] for k in range(3)]
        if wall_m is not None:  # a hard wall this far from the start: the handle stops there
            ox, oy = p[0] - task.p_start_world[0], p[1] - task.p_start_world[1]
            r = math.hypot(ox, oy)
            if r > wall_m:
                p[0], p[1] = task.p_start_world[0] + ox * wall_m / r, task.p_start_world[1] + oy * wall_m / r
                v = [0.0, 0.0, 0.0]
    if n % CHUNK:
        digests.append(digest.hexdigest()[:16])
    return {"periods": n, "phases": phases, "digests": digests}


def run_all(hm) -> dict[str, dict]:
    """Every reference run with the package `hm` (human_model, or a copy of an earlier version of it)."""
    from importlib import import_module

    follower = import_module(hm.__name__ + ".follower").Follower
    vols = hm.Population(6, seed=1).volunteers
    start, goal, unknown_goal = (0.10, -0.50, 0.45), (0.10, 0.50, 0.45), (0.45, -0.10, 0.45)
    reach = hm.Task(p_start_world=start, p_goal_world=goal, time_limit_s=20.0)
    no_column = hm.Task(p_start_world=(0.30, -0.40, 0.45), p_goal_world=(-0.20, 0.55, 0.40), keepout_radius_m=0.0,
                        time_limit_s=8.0)
    unknown = hm.Task(p_start_world=start, p_goal_world=unknown_goal, goal_known=False, mode="unknown_goal",
                      time_limit_s=25.0)
    stiff = hm.Task(p_start_world=start, p_goal_world=goal, mode="stiff_arm", stiff_arm_axis=(0.3, 0.8, 0.1),
                    stiff_arm_visual_correction=True, time_limit_s=3.0)
    no_haptic = dataclasses.replace(vols[4], haptic_gain_rad_per_s=0.0, haptic_weight=0.0)
    runs = (
        _closed_loop(hm.Operator(vols[0], reach, 11), reach, "aniso", 3700),
        _closed_loop(hm.Operator(vols[1], no_column, 12), no_column, "const", 2100, as_lists=True),
        _closed_loop(hm.Operator(vols[2], unknown, 13), unknown, "goal", 6300),
        _closed_loop(hm.Operator(vols[3], unknown, 14), unknown, "goal", 3000, wall_m=0.15),
        _closed_loop(hm.Operator(no_haptic, unknown, 15), unknown, "goal", 3000),
        _closed_loop(hm.Operator(vols[5], stiff, 16), stiff, "const", 800),
        _closed_loop(follower(vols[0], unknown, 17), unknown, "goal", 1500),
    )
    return dict(zip(RUN_NAMES, runs))


@pytest.fixture(scope="module")
def runs() -> dict[str, dict]:
    import human_model

    return run_all(human_model)


def test_the_reference_covers_every_mode_and_phase() -> None:
    ref = json.loads(REFERENCE.read_text())
    seen = {phase for run in ref.values() for _, phase in run["phases"]}
    assert {"transport", "correct", "probe", "explore", "stop", "stiff", "released", "timeout", "pushing"} <= seen


@pytest.mark.parametrize("name", RUN_NAMES)
def test_every_output_bit_is_the_reference_implementations(runs, name: str) -> None:
    ref, new = json.loads(REFERENCE.read_text())[name], runs[name]
    assert new["phases"] == ref["phases"], "phase sequence changed"
    assert new["periods"] == ref["periods"]
    first = next((i for i, (a, b) in enumerate(zip(ref["digests"], new["digests"])) if a != b), None)
    assert first is None, f"outputs differ from period {first * CHUNK} on (chunk {first})"
    assert new["digests"] == ref["digests"]


if __name__ == "__main__" and "--write" in sys.argv:
    import human_model

    REFERENCE.write_text(json.dumps(run_all(human_model), indent=1) + "\n")
    print(f"wrote {REFERENCE}")
