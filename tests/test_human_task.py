"""Task: every field validated, vectors stored as float tuples, geometry checked against the keep-out zone."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from human_model import HumanModelError, Task

START, GOAL = (0.10, -0.50, 0.45), (0.10, 0.50, 0.45)


def test_defaults_and_storage() -> None:
    task = Task(p_start_world=np.array(START), p_goal_world=np.array(GOAL))
    assert task.p_start_world == START and isinstance(task.p_start_world, tuple)
    assert task.mode == "reach" and task.goal_known and task.keepout_radius_m == 0.25
    assert task.horizontal_distance_to_keepout_center_m(START) == pytest.approx(math.hypot(0.1, 0.5))
    stiff = Task((0.5, 0.0, 0.45), GOAL, mode="stiff_arm", stiff_arm_axis=(0.0, 3.0, 4.0))
    assert stiff.stiff_arm_axis == pytest.approx((0.0, 0.6, 0.8))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"p_start_world": (0.1, -0.5)}, "p_start_world"),
        ({"p_goal_world": (0.1, math.nan, 0.4)}, "p_goal_world"),
        ({"keepout_center_xy": (0.0, 0.0, 0.0)}, "keepout_center_xy"),
        ({"keepout_radius_m": -0.1}, "keepout_radius_m"),
        ({"time_limit_s": 0.0}, "time_limit_s"),
        ({"time_limit_s": math.inf}, "time_limit_s"),
        ({"mode": "walk"}, "mode='walk' is not valid; choose one of 'reach', 'unknown_goal', 'stiff_arm'"),
        ({"mode": "unknown_goal"}, "needs goal_known=False"),
        ({"goal_known": False}, "needs mode='unknown_goal'"),
        ({"goal_known": "yes"}, "goal_known"),
        ({"p_start_world": (0.1, -0.2, 0.45)}, "p_start_world.*inside the keep-out cylinder"),
        ({"p_goal_world": (0.0, 0.1, 0.45)}, "p_goal_world.*inside the keep-out cylinder"),
        ({"p_goal_world": (1.5, 0.0, 0.45)}, "p_goal_world.*outside the workspace"),
        ({"workspace_radius_m": 0.2}, "workspace_radius_m=0.2 must be > keepout_radius_m"),
        ({"stiff_arm_amplitude_m": 0.5}, "stiff_arm_amplitude_m"),
        ({"stiff_arm_freq_Hz": 5.0}, "stiff_arm_freq_Hz"),
        ({"stiff_arm_axis": (0.0, 0.0, 0.0)}, "stiff_arm_axis"),
    ],
)
def test_invalid_fields_are_rejected(kwargs: dict, match: str) -> None:
    base = {"p_start_world": START, "p_goal_world": GOAL}
    with pytest.raises(HumanModelError, match=match):
        Task(**(base | kwargs))


def test_stiff_arm_stroke_must_stay_out_of_the_keep_out_zone_but_ignores_the_goal() -> None:
    Task((0.5, 0.0, 0.45), (0.0, 0.0, 0.45), mode="stiff_arm")  # goal inside the column: ignored
    with pytest.raises(HumanModelError, match="stroke end"):
        Task((0.34, 0.0, 0.45), GOAL, mode="stiff_arm", stiff_arm_amplitude_m=0.10)


def test_unknown_goal_and_no_keep_out_zone() -> None:
    task = Task(START, (0.4, 0.3, 0.45), goal_known=False, mode="unknown_goal", keepout_radius_m=0.0)
    assert not task.goal_known and task.keepout_radius_m == 0.0


@settings(max_examples=80, deadline=None)
@given(
    st.lists(st.floats(allow_nan=True, allow_infinity=True, width=32), min_size=0, max_size=4),
    st.floats(allow_nan=True, allow_infinity=True),
)
def test_random_inputs_either_build_a_consistent_task_or_raise_human_model_error(start: list, radius: float) -> None:
    try:
        task = Task(p_start_world=start, p_goal_world=GOAL, keepout_radius_m=radius)
    except HumanModelError:
        return
    assert len(task.p_start_world) == 3 and all(math.isfinite(x) for x in task.p_start_world)
    assert task.keepout_radius_m < task.horizontal_distance_to_keepout_center_m(task.p_start_world)
    assert task.horizontal_distance_to_keepout_center_m(task.p_start_world) <= task.workspace_radius_m
