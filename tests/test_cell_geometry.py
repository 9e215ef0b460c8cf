"""One cell: the layout in sim/cell.py is what scene.xml draws, what the tasks and experiments default to, and
what the controller's own zones (its keep-out cylinder, the axis QP's column) are set against."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from controller.axis_qp import AxisQpConfig
from controller.config import SafetyConfig
from experiments.known_goal.trials import KnownGoalConfig
from experiments.stability.sweep import PERIOD_S
from experiments.unknown_goal.experiment import UnknownGoalConfig
from human_model.task import Task
from sim import cell
from sim.gym_env import DEFAULT_TASK
from sim.plant import SCENE_PATH, PlantConfig


@pytest.fixture(scope="module")
def scene() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(SCENE_PATH))


def test_scene_draws_the_keepout_zone_of_the_cell(scene):
    body = scene.body("keepout_marker")
    geoms = [g for g in range(scene.ngeom) if scene.geom_bodyid[g] == body.id]
    assert len(geoms) == 1
    radius = scene.geom_size[geoms[0]][0]
    assert radius == pytest.approx(cell.KEEPOUT_RADIUS_M)
    assert tuple(scene.body_pos[body.id][:2]) == pytest.approx(cell.KEEPOUT_CENTER_XY_M)


def test_tasks_and_experiments_default_to_the_cell():
    task = Task(p_start_world=cell.P_START_WORLD_M, p_goal_world=(*cell.P_GOAL_XY_M, cell.P_START_WORLD_M[2]))
    for keepout_xy, radius in (
        (task.keepout_center_xy, task.keepout_radius_m),
        (DEFAULT_TASK.keepout_center_xy, DEFAULT_TASK.keepout_radius_m),
        (KnownGoalConfig().keepout_center_xy_m, KnownGoalConfig().keepout_radius_m),
        (UnknownGoalConfig().keepout_center_xy_m, UnknownGoalConfig().keepout_radius_m),
    ):
        assert tuple(keepout_xy) == pytest.approx(cell.KEEPOUT_CENTER_XY_M) and radius == pytest.approx(cell.KEEPOUT_RADIUS_M)
    assert KnownGoalConfig().p_start_world_m == cell.P_START_WORLD_M and KnownGoalConfig().p_goal_xy_m == cell.P_GOAL_XY_M


def test_the_controllers_own_zones_sit_on_the_cells_column():
    safety = SafetyConfig()
    assert tuple(safety.cylinder_center_xy_m) == pytest.approx(cell.KEEPOUT_CENTER_XY_M)
    # the reference's hard keep-out lies inside the operator's zone: the operator never has to push into it
    assert 0 < safety.cylinder_radius_m < cell.KEEPOUT_RADIUS_M
    # the axis QP's column (around the world z axis) is the cell's keep-out zone
    assert np.allclose(cell.KEEPOUT_CENTER_XY_M, (0.0, 0.0))
    assert AxisQpConfig().column_radius_m == pytest.approx(cell.KEEPOUT_RADIUS_M)


def test_the_stability_sweep_runs_the_plants_default_period():
    assert PERIOD_S == PlantConfig().period_s
