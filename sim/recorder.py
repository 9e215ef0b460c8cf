"""Rerun recordings of trials. All of the project's rerun logging lives in this module.

`RerunRecorder` is a loop hook (sim/loop.py) writing to an explicit `rr.RecordingStream`. It logs once,
as static data:
- the robot's geometry: every MuJoCo geom of groups 0-2 (those MuJoCo's viewer shows by default) of type
  capsule, cylinder, box, sphere or ellipsoid, under its body's entity `world/robot/<body>`; the world
  body's geoms (the pedestal) under `world/scene`; planes, meshes and height fields are not drawn (the
  viewer's grid lies at the floor instead);
- the task: the goal line, the start point and the keep-out cylinder;
- the styles of the time series, and the controller's configuration as a text document;
- the multi-goal law (`admittance.law = "multi_goal"`, controller/goal_inference.py) only: its candidate goals
  (`goal_inference.goals_world_m`) as vertical lines like the goal's, in a neutral grey, labelled, under
  `world/task/candidates/g<i>` (the task's own goal line stays: it is the operator's goal, the law's is inferred);
- the stability stages (`oscillation.enabled`, `tank.enabled`; controller/oscillation_monitor.py,
  controller/energy_tank.py) only: the styles of the enabled stage's series (OSC_SERIES, TANK_SERIES); a
  recording of a controller with both stages off has none of what this module logs for them.
Every `every_k` periods, on the single timeline "sim_time" (seconds since the loop started):
- each robot body's pose (`Transform3D`), from forward kinematics of the measured joint angles;
- the handle's path (one segment per sample; the blueprint shows all segments up to the time cursor);
- the operator's hand force as an arrow at the grip, and the operator's intended hand point;
- at the grip point p_e the controller used (Diagnostics.p_world_grip, its kinematics of the measured
  q), the damping ellipse (planar law) or ellipsoid, drawn at DAMPING_SCALE_M_PER_NS_PER_M:
  the semi-axes the law reports (LawOutput.d_semi_axes_Ns_per_m: d_min, or d_back when the force points away
  from the goal, c < 0, along v1 and d_max across
  it, z semi-axis d_z (spatial law) or a thin ellipse (planar law); the constant law's is a circle
  (sphere) of radius d. The point `operating_point` lies at d_xy along the direction whose cosine with
  v1 is c: on the ellipse whenever d = h(c) (eq. 3.6, no rate limit). A damping tensor (VAF-tensor) is drawn
  as the ellipse of the damping it applies, d_along along v1 and d_across across it, and its operating point
  at the resistance the push meets, |f| / |v| = |f| / |D⁻¹ f| = 1 / sqrt(c²/d_along² + (1 - c²)/d_across²): the
  ellipse's radius in the force direction, so the point lies on it;
- v1 as an arrow, the minimum-curvature path to the goal and its look-ahead point p(s̄) (eq. 3.30)
  (multi-goal law: to the committed goal; nothing while it is free, when it has no axis);
- time series (SCALAR_SERIES, one entity per scalar), grouped by the controller's stages:
  - force preprocessing, `force/`: the raw FT wrench the controller received (`raw_sensor_N/fx..fz`,
    `raw_sensor_Nm/tx..tz`, sensor frame), the filtered force `f_world_N/x..z` (Diagnostics.f_world_N),
    the operator's true hand force `hand_world_N/x..z` and the sensor sample's age; `plots/hand_force_N`;
  - law, `law/` and `plots/`: m_xy, d_xy (`plots/`), m_z, d_z, c, s̄, v1 (x, y, z), the QP status as a
    numeric code (QP_STATUS_CODES, `plots/qp_status`), its solve time and its number of active constraints;
  - filter, `filter/`: v_ref (x, y, z), the measured grip velocity, |v_ref|; the grip speed
    (`plots/grip_speed_m_s`) and the operator's planned speed σ (`operator/v_planned_m_s`);
  - safety, `safety/`: the limit flags (LimitFlags) and `holding` as 0/1, the joint reference status as a
    code (JOINT_REFS_STATUS_CODES) and the fault flags as their integer (controller.types.Fault);
  - joint space, `joints/`: `q_rad/j1..j6`, `q_ref_rad/j1..j6` (Command.q_ref_rad), `qd_rad_s/j1..j6`,
    `qd_ref_rad_s/j1..j6`;
  - goal inference (multi-goal law only, not in SCALAR_SERIES): the belief in each candidate goal
    `law/belief/g<i>` (LawOutput.goal_belief; they sum to 1) and the committed goal's index `law/committed_goal`
    (-1 while free), in the law tab of `blueprint(multi_goal=True)`;
  - stability stages (only a stage the controller enables, not in SCALAR_SERIES; Diagnostics.stages, a
    StageReport; a hold reports none, and has no sample): the oscillation stage's index `stages/osc_index_N`, its
    threshold `stages/osc_threshold_N` (oscillation.threshold_N: a constant line beside the index), the extra
    damping `stages/d_add_Ns_per_m` (already in d_xy, d_z) and `stages/osc_tripped` (0/1) (OSC_SERIES); the energy
    tank's level `stages/tank_J` and the power of the mass increase it refused `stages/tank_refused_W` (TANK_SERIES);
    in the STABILITY_TAB of `blueprint(stages=True)`;
- the multi-goal law's belief in 3D, `world/task/belief`: one point per candidate goal at the start's height, its
  colour from grey (belief 0) to red (belief 1) and its radius growing with the belief (BELIEF_RADIUS_M), labelled
  with the belief; the committed goal's point is gold and larger;
- events, at the period they happen (every period is checked, whatever `every_k`), as text log lines
  under `log/`: `qp_status` (it changed; the first period's too), `qp_active` (the active set changed,
  with the constraints' names), `faults` (the fault set changed, with the names of controller.types.fault_names),
  `hold` (a hold started or ended), `limits` (a limit started acting, or the joint references failed),
  `operator_phase` (the operator's phase changed), `outcome` (the trial's end), `session` (`vaf
  interactive`: `set_controller` when the technique is switched, `set_goal` when the goal moves) and
  `goal_inference` (multi-goal law: "committed to goal i" and "de-committed from goal i", with the belief) and
  `stages` (the stability stages, from the periods that have a StageReport; holds are skipped): "oscillation index
  crossed the threshold (index x N >= threshold N): +damping ..." (WARN) at each period StageReport.osc_trips
  rises, "oscillation cleared ..." (INFO) when osc_tripped falls back to False, and the tank's refusals (INFO),
  rate-limited to one event per REFUSAL_EVENT_INTERVAL_S: a refusal after a quiet interval is logged at its period,
  "tank refused a mass increase (p W)"; the refusals within the interval after an event are summarised once it has
  passed, "tank refused a mass increase in n periods since t s (at most p W)", at the first period with a report
  after it (or at the last of them when the trial ends): the events' counts add up to StageReport.tank_refusals.
The poses and positions rerun stores are float32. `blueprint` lays the recording out with one tab per
controller stage beside the 3D cell (`blueprint(multi_goal=True)`, which `record_trial` uses for a multi-goal
trial, adds the belief and the committed goal to the law tab; `blueprint(stages=True)`, which it uses when a
stability stage is on (`stages_enabled`), adds the STABILITY_TAB after the law's: the stages' series and events).

Streaming: `open_stream` tees a recording to a file and/or to rerun viewers (gRPC, `viewer_url`); with
`batch_s` the recorder sends what it kept every batch_s of simulated time instead of once at the end, so a
viewer shows the trial as it runs. `merge_recordings` puts several recordings into one, each under its own
entity-path prefix, to compare them side by side on one timeline (`vaf view A.rrd B.rrd`); a merged multi-goal
recording (one with `law/belief/`, `records_belief`) gets the belief plots in its law tab, and one with a stability
stage (one with `stages/`, `records_stages`) its STABILITY_TAB.
"""

from __future__ import annotations

import math
import re
import urllib.parse
import uuid
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from rerun.chunk import RrdReader

from controller.config import ControllerConfig
from controller.ellipsoid import ellipsoid_parameter, principal_axes
from controller.min_curvature import min_curvature_path
from controller.types import Fault, fault_names
from sim.errors import SimConfigError, SimError
from sim.loop import LoopOutcome, PeriodRecord
from sim.plant import SCENE_PATH
from sim.trial import TrialResult, TrialSpec, run_trial
from sim.closed_loop import End

APPLICATION_ID = "vaf_testbed"
TIMELINE = "sim_time"

FORCE_SCALE_M_PER_N = 0.01  # hand-force arrow: 20 N is drawn 0.2 m long
DAMPING_SCALE_M_PER_NS_PER_M = 0.0005  # damping ellipse: 400 N·s/m is drawn as a 0.2 m semi-axis
V1_ARROW_M = 0.15  # length of the easy-axis arrow
PLANAR_ELLIPSE_HALF_THICKNESS_M = 0.002  # the planar law's ellipse is drawn as a flat ellipsoid
PATH_SAMPLES = 41  # points drawn along the minimum-curvature path, s in [0, 1]
GOAL_LINE_Z_M = (0.0, 0.9)  # the goal line is drawn between these heights
KEEPOUT_HEIGHT_M = 0.9  # keep-out cylinder drawn from the robot's base (z = 0) up to this height
VISIBLE_GEOM_GROUPS = (0, 1, 2)  # MuJoCo's viewer shows these groups by default (collision geoms: 3)
CANDIDATE_COLOR = (150, 150, 150)  # the multi-goal law's candidate goal lines: neutral grey
BELIEF_COLORS = ((170, 170, 170), (230, 25, 25))  # belief point colour at belief 0 and 1 (interpolated)
COMMITTED_COLOR = (255, 200, 0)  # the committed goal's belief point
BELIEF_RADIUS_M = (0.008, 0.035)  # belief point radius at belief 0 and 1 (interpolated)
COMMITTED_EXTRA_RADIUS_M = 0.01  # the committed goal's point is this much larger
BELIEF_ENTITY = "world/task/belief"
CANDIDATES_ENTITY = "world/task/candidates"

# The QP status as a number for the time series ("off": constant law or axis QP disabled).
QP_STATUS_CODES = {
    "off": 0,
    "optimal": 1,
    "at_goal": 2,
    "hold": 3,
    "fallback_bad_input": 4,
    "fallback_zero_step": 5,
    "fallback_solver_failed": 6,
}
QP_STATUS_UNKNOWN = -1

# (entity, name, unit colour): one time-series view per entity.
SERIES = (
    ("plots/m_xy_kg", "m_xy [kg]", (31, 119, 180)),
    ("plots/d_xy_Ns_per_m", "d_xy [N·s/m]", (214, 39, 40)),
    ("plots/hand_force_N", "|hand force| [N]", (44, 160, 44)),
    ("plots/grip_speed_m_s", "grip speed [m/s]", (148, 103, 189)),
    ("plots/qp_status", "QP status code", (127, 127, 127)),
)

# The joint reference generator's status (LimitFlags.joint_refs_status) as a number for the time series.
JOINT_REFS_STATUS_CODES = {"hold": 0, "ok": 1, "limited": 2, "failed": 3, "bad_input": 4}
JOINT_REFS_STATUS_UNKNOWN = -1
LIMIT_FLAGS = ("speed_capped", "workspace_clipped", "joint_limited", "speed_guarded")  # LimitFlags' booleans
N_JOINTS = 6
_AXES = "xyz"
_AXIS_COLORS = ((214, 39, 40), (44, 160, 44), (31, 119, 180))  # x, y, z
_JOINT_COLORS = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75))
_GREY = (127, 127, 127)


def _pale(color: tuple[int, int, int]) -> tuple[int, int, int]:
    """The colour of a series' companion (a reference or a measured truth), paler."""
    return tuple(round(c + (255 - c) * 0.55) for c in color)


def _xyz(entity: str, name: str, pale: bool = False) -> tuple[tuple[str, str, tuple[int, int, int]], ...]:
    """One series per world (or sensor) axis: `entity/x` ... with `name` formatted with the axis."""
    return tuple((f"{entity}/{a}", name.format(a=a), _pale(c) if pale else c) for a, c in zip(_AXES, _AXIS_COLORS))


# (entity, name, colour) of every further scalar, stage by stage (module docstring).
FORCE_SERIES = (
    *((f"force/raw_sensor_N/f{a}", f"F{a} raw [N] (sensor frame)", c) for a, c in zip(_AXES, _AXIS_COLORS)),
    *((f"force/raw_sensor_Nm/t{a}", f"T{a} raw [N·m] (sensor frame)", c) for a, c in zip(_AXES, _AXIS_COLORS)),
    *_xyz("force/f_world_N", "f_{a} filtered [N]"),
    *_xyz("force/hand_world_N", "f_{a} hand (operator) [N]", pale=True),
    ("force/sample_age_ms", "sensor sample age [ms]", _GREY),
)
LAW_SERIES = (
    ("law/m_z_kg", "m_z [kg]", _pale((31, 119, 180))),
    ("law/d_z_Ns_per_m", "d_z [N·s/m]", _pale((214, 39, 40))),
    ("law/c", "c = cos(f, v1)", (255, 127, 14)),
    ("law/s_bar", "s̄ (look-ahead)", (148, 103, 189)),
    *_xyz("law/v1", "v1_{a}"),
    ("law/qp_solve_us", "QP solve time [µs] (not timed inside the compiled period)", _GREY),
    ("law/qp_active_count", "active QP constraints", (140, 86, 75)),
)
FILTER_SERIES = (
    *_xyz("filter/v_ref_m_s", "v_ref_{a} [m/s]"),
    *_xyz("filter/v_grip_m_s", "v_{a} measured [m/s]", pale=True),
    ("filter/v_ref_speed_m_s", "|v_ref| [m/s]", (255, 127, 14)),
    ("operator/v_planned_m_s", "planned speed σ (operator) [m/s]", (23, 190, 207)),  # only with an operator
)
SAFETY_SERIES = (
    *((f"safety/{flag}", f"{flag} (0/1)", (255, 127, 14)) for flag in LIMIT_FLAGS),
    ("safety/holding", "holding (0/1)", (214, 39, 40)),
    ("safety/joint_refs_status", "joint refs status code", _GREY),
    ("safety/faults", "fault flags (Fault bits)", (214, 39, 40)),
)
JOINT_QUANTITIES = (  # (entity, name, reference?)
    ("joints/q_rad", "q [rad]", False),
    ("joints/q_ref_rad", "q_ref [rad]", True),
    ("joints/qd_rad_s", "qd [rad/s]", False),
    ("joints/qd_ref_rad_s", "qd_ref [rad/s]", True),
)
JOINT_SERIES = tuple(
    (f"{entity}/j{j + 1}", f"j{j + 1} {name}", _pale(_JOINT_COLORS[j]) if ref else _JOINT_COLORS[j])
    for entity, name, ref in JOINT_QUANTITIES
    for j in range(N_JOINTS)
)
SCALAR_SERIES = SERIES + FORCE_SERIES + LAW_SERIES + FILTER_SERIES + SAFETY_SERIES + JOINT_SERIES
_SCALAR_INDEX = {entity: i for i, (entity, _, _) in enumerate(SCALAR_SERIES)}
EVENT_ENTITIES = (
    "log/qp_status", "log/qp_active", "log/faults", "log/hold", "log/limits", "log/operator_phase", "log/session",
    "log/goal_inference", "log/stages",
)
BELIEF_SERIES_PREFIX = "law/belief"  # multi-goal law: law/belief/g<i>, one series per candidate goal
COMMITTED_SERIES = "law/committed_goal"  # multi-goal law: the committed goal's index, -1 while free


# The stability stages (controller/oscillation_monitor.py, controller/energy_tank.py; Diagnostics.stages), only for a
# stage the controller's config enables (not in SCALAR_SERIES): (entity, name, colour).
STAGE_SERIES_PREFIX = "stages"
OSC_SERIES = (
    ("stages/osc_index_N", "oscillation index [N]", (214, 39, 40)),
    ("stages/osc_threshold_N", "oscillation threshold [N] (oscillation.threshold_N)", _pale((214, 39, 40))),
    ("stages/d_add_Ns_per_m", "extra damping d_add [N·s/m]", (148, 103, 189)),
    ("stages/osc_tripped", "oscillation tripped (0/1)", (255, 127, 14)),
)
TANK_SERIES = (
    ("stages/tank_J", "tank level [J]", (44, 160, 44)),
    ("stages/tank_refused_W", "tank refused power [W]", (140, 86, 75)),
)
STAGE_EVENTS = "log/stages"
REFUSAL_EVENT_INTERVAL_S = 0.5  # at most one tank-refusal event per 0.5 s: the ones between are summarised
STABILITY_TAB = "Stability"  # the blueprint's tab of the stability stages (blueprint(stages=True)), after the law's


def stages_enabled(controller: ControllerConfig) -> bool:
    """Does `controller` run a stability stage (oscillation.enabled or tank.enabled)?"""
    return bool(controller.oscillation.enabled or controller.tank.enabled)


def belief_series(k: int) -> tuple[tuple[str, str, tuple[int, int, int]], ...]:
    """(entity, name, colour) of the belief series of k candidate goals (multi-goal law)."""
    return tuple((f"{BELIEF_SERIES_PREFIX}/g{i}", f"belief g{i}", _JOINT_COLORS[i % len(_JOINT_COLORS)]) for i in range(k))


LIVE_BATCH_S = 0.1  # streaming: the recorder sends what it kept every 0.1 s of simulated time
VIEWER_URL_SCHEMES = ("rerun", "rerun+http", "rerun+https")
VIEWER_PORT = 9876  # rerun's default viewer port
FLUSH_TIMEOUT_S = 60.0  # at the end of a recording, wait this long at most for a viewer to take the rest

PATH_ENTITY = "world/hand/path"
_GEOM_ENTITIES = {  # entity name of each drawn geom type, under its body's entity
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsules",
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinders",
    int(mujoco.mjtGeom.mjGEOM_BOX): "boxes",
    int(mujoco.mjtGeom.mjGEOM_SPHERE): "spheres",
    int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): "ellipsoids",
}


def rerun_quat(q_wxyz: np.ndarray) -> np.ndarray:
    """MuJoCo quaternion (w, x, y, z) -> rerun quaternion (x, y, z, w). The only place that converts."""
    w, x, y, z = np.asarray(q_wxyz, dtype=float)
    return np.array([x, y, z, w])


def _quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) -> MuJoCo quaternion (w, x, y, z)."""
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).ravel())
    return q


def _rotation(q_wxyz: np.ndarray) -> np.ndarray:
    """MuJoCo quaternion (w, x, y, z) -> rotation matrix (3, 3)."""
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(q_wxyz, dtype=float))
    return R.reshape(3, 3)


def _colors(model: mujoco.MjModel, geoms: list[int]) -> np.ndarray:
    return np.round(np.clip(model.geom_rgba[geoms], 0.0, 1.0) * 255).astype(np.uint8)


def log_body_geoms(stream: rr.RecordingStream, entity: str, model: mujoco.MjModel, body_id: int) -> None:
    """Log a body's visible primitive geoms, in the body's frame, as static data under `entity`."""
    by_type: dict[int, list[int]] = {}
    for g in range(model.ngeom):
        if model.geom_bodyid[g] == body_id and model.geom_group[g] in VISIBLE_GEOM_GROUPS:
            by_type.setdefault(int(model.geom_type[g]), []).append(g)
    solid = rr.components.FillMode.Solid
    for geom_type, geoms in by_type.items():
        pos, size, colors = model.geom_pos[geoms], model.geom_size[geoms], _colors(model, geoms)
        quats = np.array([rerun_quat(model.geom_quat[g]) for g in geoms])
        if geom_type == mujoco.mjtGeom.mjGEOM_CAPSULE:
            # MuJoCo: centred on pos along local z, half-length size[1]; rerun: from the translation along +z.
            axes_z = np.array([_rotation(model.geom_quat[g])[:, 2] for g in geoms])
            archetype = rr.Capsules3D(
                lengths=2 * size[:, 1],
                radii=size[:, 0],
                translations=pos - axes_z * size[:, 1:2],
                quaternions=quats,
                colors=colors,
                fill_mode=solid,
            )
        elif geom_type == mujoco.mjtGeom.mjGEOM_CYLINDER:
            archetype = rr.Cylinders3D(
                lengths=2 * size[:, 1], radii=size[:, 0], centers=pos, quaternions=quats, colors=colors, fill_mode=solid
            )
        elif geom_type == mujoco.mjtGeom.mjGEOM_BOX:
            archetype = rr.Boxes3D(half_sizes=size, centers=pos, quaternions=quats, colors=colors, fill_mode=solid)
        elif geom_type in (mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_ELLIPSOID):
            half = size if geom_type == mujoco.mjtGeom.mjGEOM_ELLIPSOID else np.repeat(size[:, :1], 3, axis=1)
            archetype = rr.Ellipsoids3D(half_sizes=half, centers=pos, quaternions=quats, colors=colors, fill_mode=solid)
        else:
            continue  # plane, mesh, height field: not drawn
        stream.log(f"{entity}/{_GEOM_ENTITIES[geom_type]}", archetype, static=True)


def robot_bodies(model: mujoco.MjModel) -> tuple[int, ...]:
    """Bodies that move with the robot: every body but the world and the mocap markers."""
    return tuple(b for b in range(1, model.nbody) if model.body_mocapid[b] < 0)


STAGES = ("Force", "Law", "Filter", "Safety", "Joints")  # the blueprint's tabs, one per controller stage
DEFAULT_STAGE = "Law"  # the tab a recording opens on


def _entity(prefix: str, entity: str) -> str:
    """`entity` under `prefix` ("" or "/name"), as a fully qualified entity path."""
    return f"{prefix}/{entity}"


def _plot(prefix: str, name: str, *entities: str, y_range: tuple[float, float] | None = None) -> rrb.TimeSeriesView:
    """A time-series view of `entities` (each with its children) under `prefix`."""
    return rrb.TimeSeriesView(
        origin=prefix or "/",
        contents=[_entity(prefix, e) + "/**" for e in entities],
        name=name,
        axis_y=rrb.ScalarAxis(range=y_range) if y_range is not None else None,
    )


def _stages(prefix: str, multi_goal: bool = False, stability: bool = False) -> list[rrb.Container]:
    """One container per controller stage (STAGES), each with that stage's time series; multi_goal: the law tab
    also shows the goal inference's belief and committed goal (a recording of the multi-goal law); stability: a
    STABILITY_TAB after the law's with the stability stages' series and events (a recording with a stage on)."""

    def plot(name: str, *entities: str, y_range: tuple[float, float] | None = None) -> rrb.TimeSeriesView:
        return _plot(prefix, name, *entities, y_range=y_range)

    flag = (-0.1, 1.1)
    force = rrb.Vertical(
        plot("raw force [N] (sensor frame)", "force/raw_sensor_N"),
        plot("raw torque [N·m] (sensor frame)", "force/raw_sensor_Nm"),
        plot("filtered force f [N] (world); hand force pale", "force/f_world_N", "force/hand_world_N"),
        plot("|hand force| [N]", "plots/hand_force_N"),
        plot("sensor sample age [ms]", "force/sample_age_ms"),
        name="Force",
    )
    inference = (
        plot("goal belief", BELIEF_SERIES_PREFIX, y_range=(-0.05, 1.05)),
        plot("committed goal (-1: free)", COMMITTED_SERIES),
    ) if multi_goal else ()
    law = rrb.Vertical(
        plot("m [kg]", "plots/m_xy_kg", "law/m_z_kg"),
        plot("d [N·s/m]", "plots/d_xy_Ns_per_m", "law/d_z_Ns_per_m"),
        plot("c, s̄", "law/c", "law/s_bar", y_range=(-1.05, 1.05)),
        plot("v1 (world)", "law/v1", y_range=(-1.05, 1.05)),
        plot("QP status code, active constraints", "plots/qp_status", "law/qp_active_count"),
        plot("QP solve time [µs]", "law/qp_solve_us"),
        *inference,
        name="Law",
    )
    stages = [rrb.Vertical(
        plot("oscillation index [N]; threshold pale", "stages/osc_index_N", "stages/osc_threshold_N"),
        plot("extra damping d_add [N·s/m]", "stages/d_add_Ns_per_m"),
        plot("oscillation tripped (0/1)", "stages/osc_tripped", y_range=flag),
        plot("tank level [J]", "stages/tank_J"),
        plot("tank refused power [W]", "stages/tank_refused_W"),
        rrb.TextLogView(origin=prefix or "/", contents=[_entity(prefix, STAGE_EVENTS)], name="Stage events"),
        name=STABILITY_TAB,
    )] if stability else []
    filt = rrb.Vertical(
        plot("v_ref [m/s] (world); measured pale", "filter/v_ref_m_s", "filter/v_grip_m_s"),
        plot("speed [m/s]: |v_ref|, grip, planned", "filter/v_ref_speed_m_s", "plots/grip_speed_m_s",
             "operator/v_planned_m_s"),
        name="Filter",
    )
    safety = rrb.Grid(
        *(plot(name, entity, y_range=flag) for entity, name, _ in SAFETY_SERIES[:len(LIMIT_FLAGS) + 1]),
        plot("joint refs status code", "safety/joint_refs_status"),
        plot("fault flags (Fault bits)", "safety/faults"),
        rrb.TextLogView(origin=prefix or "/", contents=[_entity(prefix, e) for e in ("log/faults", "log/hold", "log/limits")],
                        name="Safety events"),
        grid_columns=2,
        name="Safety",
    )
    joints = rrb.Vertical(
        rrb.Grid(*(plot(f"j{j} q, q_ref [rad]", f"joints/q_rad/j{j}", f"joints/q_ref_rad/j{j}")
                   for j in range(1, N_JOINTS + 1)), grid_columns=3, name="angles"),
        rrb.Grid(*(plot(f"j{j} qd, qd_ref [rad/s]", f"joints/qd_rad_s/j{j}", f"joints/qd_ref_rad_s/j{j}")
                   for j in range(1, N_JOINTS + 1)), grid_columns=3, name="speeds"),
        name="Joints",
    )
    return [force, law, *stages, filt, safety, joints]


def _cell(prefix: str, name: str) -> rrb.Spatial3DView:
    trail = rrb.VisibleTimeRanges(
        timeline=TIMELINE, start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.cursor_relative()
    )
    return rrb.Spatial3DView(
        origin=_entity(prefix, "world"),
        name=name,
        overrides={_entity(prefix, PATH_ENTITY): trail},  # the path so far, not only the last segment
        line_grid=rrb.LineGrid3D(spacing=0.1, plane=rr.components.Plane3D.XY.with_distance(-0.55)),  # the floor
        eye_controls=rrb.EyeControls3D(position=(1.6, -0.9, 1.1), look_target=(0.15, 0.0, 0.3), eye_up=(0, 0, 1)),
    )


def blueprint(play_state: str = "playing", prefixes: Sequence[str] = ("",), labels: Sequence[str] = (),
              multi_goal: bool | Sequence[bool] = False, stages: bool | Sequence[bool] = False) -> rrb.Blueprint:
    """The layout a recording opens on: the cell in 3D beside one tab per controller stage (STAGES: force
    preprocessing, law, filter, safety, joint references; DEFAULT_STAGE in front) and the event log.

    play_state: "playing" (from the start), "paused" or "following" (the time cursor at the end).
    prefixes: "" for a recording as the recorder writes it; several "/name" for the recordings that
    `merge_recordings` put side by side, one column each (cell, stages, events), titled by `labels`.
    multi_goal: the recording is of the multi-goal law (its law tab shows the belief and the committed goal);
    one bool for every prefix, or one per prefix.
    stages: the recording has a stability stage on (a STABILITY_TAB after the law's shows the stages' series and
    events); one bool for every prefix, or one per prefix.
    """
    if not prefixes:
        raise SimConfigError("prefixes=() must name at least one recording ('' for a plain one)")
    for prefix in prefixes:
        if prefix and not re.fullmatch(r"/[A-Za-z0-9_\-]+", prefix):
            raise SimConfigError(f"prefix {prefix!r} must be '' or '/NAME' (letters, digits, '_', '-')")
    if labels and len(labels) != len(prefixes):
        raise SimConfigError(f"labels={tuple(labels)!r} must name each of the {len(prefixes)} prefixes")
    labels = tuple(labels) or tuple(p.lstrip("/") for p in prefixes)
    multi_goal, stages = _per_prefix("multi_goal", multi_goal, prefixes), _per_prefix("stages", stages, prefixes)
    active = STAGES.index(DEFAULT_STAGE)  # the stability tab comes after the law's: the index stays
    if len(prefixes) == 1:
        prefix = prefixes[0]
        tabs = rrb.Tabs(*_stages(prefix, multi_goal[0], stages[0]), active_tab=active)
        events = rrb.TextLogView(origin=_entity(prefix, "log"), name="Events")
        name = f"Cell: {labels[0]}" if prefix else "Cell"
        layout = rrb.Horizontal(_cell(prefix, name), rrb.Vertical(tabs, events, row_shares=[4, 1]), column_shares=[3, 2])
    else:
        layout = rrb.Horizontal(*(
            rrb.Vertical(_cell(prefix, f"Cell: {label}"), rrb.Tabs(*_stages(prefix, mg, st), active_tab=active),
                         rrb.TextLogView(origin=_entity(prefix, "log"), name=f"Events: {label}"),
                         row_shares=[2, 4, 1], name=label)
            for prefix, label, mg, st in zip(prefixes, labels, multi_goal, stages)
        ))  # fmt: skip
    return rrb.Blueprint(
        layout,
        rrb.TimePanel(state="collapsed", timeline=TIMELINE, play_state=play_state),
        collapse_panels=True,
    )


def _per_prefix(name: str, value: bool | Sequence[bool], prefixes: Sequence[str]) -> tuple[bool, ...]:
    """A blueprint flag as one bool per prefix (one bool for all of them, or one per prefix)."""
    if isinstance(value, bool):
        return (value,) * len(prefixes)
    if len(value) != len(prefixes):
        raise SimConfigError(f"{name}={tuple(value)!r} must be one bool, or one per prefix ({len(prefixes)})")
    return tuple(bool(v) for v in value)


class _LawSample(NamedTuple):
    """The goal-driven law's geometry at one sample (VAF only)."""

    operating_point: np.ndarray  # (3,) d_xy read along the direction with cosine c to v1 [m]
    v1_arrow: np.ndarray  # (3,) v1 * V1_ARROW_M [m]
    path: np.ndarray | None  # (PATH_SAMPLES, 3) minimum-curvature path, None at the goal or for the goal axis
    look_ahead: np.ndarray | None  # (3,) p(s̄)


class _Sample(NamedTuple):
    """What one recorded period contributes (world frame, SI; drawn sizes in m)."""

    t_s: float  # since the loop started
    body_pos: np.ndarray  # (n_bodies, 3)
    body_quat: np.ndarray  # (n_bodies, 4) rerun's xyzw
    p_grip: np.ndarray  # (3,) the plant's grip point, where the hand pushes
    p_law: np.ndarray  # (3,) the grip point p_e the controller's law used (kinematics of the measured q)
    f_hand_N: np.ndarray  # (3,)
    p_intended: np.ndarray  # (3,)
    scalars: np.ndarray  # (len(SCALAR_SERIES),) in SCALAR_SERIES order; NaN: not available this period
    damping_half: np.ndarray  # (3,) drawn semi-axes
    damping_quat: np.ndarray  # (4,) xyzw
    law: _LawSample | None
    belief: tuple[float, ...] = ()  # the multi-goal law's belief in each candidate goal (LawOutput.goal_belief)
    committed_goal: int = -1  # its committed goal, -1 while free
    # the stability stages (OSC_SERIES, TANK_SERIES order), None: the stage is off, or no report (a hold)
    osc: tuple[float, float, float, float] | None = None  # index, threshold, d_add, tripped (0/1)
    tank: tuple[float, float] | None = None  # level, refused power


class _Event(NamedTuple):
    """A text log line at the period it happened."""

    t_s: float  # since the loop started
    entity: str  # one of EVENT_ENTITIES
    text: str
    level: str  # rerun's TextLog level: "DEBUG", "INFO", "WARN", "ERROR"


class _EventState(NamedTuple):
    """What the last period reported, to log changes (None: nothing seen yet)."""

    qp_status: str | None = None
    qp_active: tuple[str, ...] = ()
    faults: Fault = Fault.NONE
    holding: bool = False
    limits: frozenset[str] = frozenset()
    joint_refs_status: str | None = None
    phase: str | None = None
    committed_goal: int = -1  # the multi-goal law's committed goal (-1: free, or another law)


class _StageEvents:
    """What the stability stages' last report said, to log their events (STAGE_EVENTS), and the tank refusals not
    reported yet (at most one refusal event per REFUSAL_EVENT_INTERVAL_S)."""

    __slots__ = ("trips", "tripped", "refusals", "t_event_s", "pending", "pending_W", "t_pending_s")

    def __init__(self) -> None:
        self.trips, self.tripped, self.refusals = 0, False, 0  # of the last report
        self.t_event_s: float | None = None  # time of the last refusal event
        self.pending = 0  # refusal periods since then, not reported yet
        self.pending_W = 0.0  # the largest refused power among them [W]
        self.t_pending_s = math.nan  # the last of them


class RerunRecorder:
    """Loop hook recording a trial to `stream` (module docstring); every `every_k`-th period is a sample.

    The static part is logged on construction. `after_period` keeps each sample (the robot's pose comes
    from forward kinematics on the recorder's own MjData, so recording never touches the simulation) and
    the period's events; `write` sends them as columns on the "sim_time" timeline (`rr.TimeColumn`, the
    columnar form of `rr.set_time("sim_time", duration=t)`; one call per entity instead of ~20 per period,
    which made recording ten times slower than the trial itself). batch_s: None keeps everything until
    `write`; a duration [s] sends what was kept whenever that much simulated time has passed (live viewing).
    """

    def __init__(
        self,
        stream: rr.RecordingStream,
        controller: ControllerConfig,
        task: Any,
        every_k: int = 1,
        batch_s: float | None = None,
    ) -> None:
        if isinstance(every_k, bool) or not isinstance(every_k, int) or every_k < 1:
            raise SimConfigError(f"every_k={every_k!r} must be an integer >= 1")
        if batch_s is not None and (isinstance(batch_s, bool) or not isinstance(batch_s, (int, float))
                                    or not math.isfinite(batch_s) or batch_s <= 0):
            raise SimConfigError(f"batch_s={batch_s!r} must be None or a finite duration > 0 [s]")
        self.stream = stream
        self.every_k = every_k
        self.batch_s = batch_s
        self._cfg = controller
        self._goal = np.asarray(task.p_goal_world, dtype=float)
        self._belief_z_m = float(task.p_start_world[2])  # the multi-goal belief points are drawn at this height
        self._goals = self._candidate_goals(controller)  # (K, 3) the multi-goal law's candidates, None otherwise
        self._model = mujoco.MjModel.from_xml_path(str(SCENE_PATH))
        self._data = mujoco.MjData(self._model)
        self._bodies = robot_bodies(self._model)
        self._t0_s: float | None = None  # loop time of period 0 (before_period)
        self._v_ref_prev = np.zeros(3)  # the filter velocity the law saw: last period's v_ref
        self._v2_prev: tuple[float, float, float] = (1.0, 0.0, 0.0)  # hint for a vertical v1, as the law
        self._samples: list[_Sample] = []  # kept, not sent yet
        self._events: list[_Event] = []  # kept, not sent yet
        self._state = _EventState()
        self._t_sent_s = 0.0  # time of the last batch sent (batch_s)
        self._last_grip: tuple[float, np.ndarray] | None = None  # (t, p) of the last sample sent: the path goes on
        self._vaf_styles = False
        self._stage_styles: set[str] = set()  # "oscillation", "tank": the stages whose series styles were logged
        self._stage_events = _StageEvents()
        self._log_static(task)

    def body_entity(self, body_id: int) -> str:
        return f"world/robot/{self._model.body(body_id).name}"

    def _log_static(self, task: Any) -> None:
        s, model = self.stream, self._model
        for b in self._bodies:
            log_body_geoms(s, self.body_entity(b), model, b)
        log_body_geoms(s, "world/scene", model, 0)
        self._log_goal()
        s.log("world/task/start", rr.Points3D([task.p_start_world], radii=0.012, colors=(25, 200, 25)), static=True)
        if task.keepout_radius_m > 0:
            cx, cy = task.keepout_center_xy
            keepout = rr.Cylinders3D(
                lengths=[KEEPOUT_HEIGHT_M],
                radii=[task.keepout_radius_m],
                centers=[(cx, cy, KEEPOUT_HEIGHT_M / 2)],
                colors=(255, 60, 60, 40),
                fill_mode=rr.components.FillMode.TransparentFillMajorWireframe,
            )
            s.log("world/task/keepout", keepout, static=True)
        wire = rr.components.FillMode.MajorWireframe
        styles = (
            (PATH_ENTITY, rr.LineStrips3D.from_fields(radii=0.003, colors=(255, 200, 0))),
            ("world/hand/force", rr.Arrows3D.from_fields(radii=0.006, colors=(40, 200, 40))),
            ("world/hand/intended", rr.Points3D.from_fields(radii=0.01, colors=(0, 170, 255))),
            ("world/law/damping", rr.Ellipsoids3D.from_fields(colors=(214, 39, 40), fill_mode=wire)),
        )
        for entity, style in styles:
            s.log(entity, style, static=True)
        for entity, name, color in SCALAR_SERIES:
            s.log(entity, rr.SeriesLines(colors=color, names=name, widths=1.5), static=True)
        self._log_controller()

    def _log_goal(self) -> None:
        gx, gy = self._goal[:2]
        goal_line = [[(gx, gy, GOAL_LINE_Z_M[0]), (gx, gy, GOAL_LINE_Z_M[1])]]
        self.stream.log("world/task/goal_line", rr.LineStrips3D(goal_line, radii=0.004, colors=(230, 25, 25)), static=True)

    @staticmethod
    def _candidate_goals(controller: ControllerConfig) -> np.ndarray | None:
        """The multi-goal law's candidate goals (K, 3) [m], None for every other law."""
        if controller.admittance.law != "multi_goal":
            return None
        return np.array(controller.goal_inference.goals_world_m, dtype=float).reshape(-1, 3)

    def _log_candidates(self) -> None:
        """The multi-goal law's candidate goals as vertical lines, and the styles of its belief series."""
        s, goals = self.stream, self._goals
        lines = [[(g[0], g[1], GOAL_LINE_Z_M[0]), (g[0], g[1], GOAL_LINE_Z_M[1])] for g in goals]
        for i, line in enumerate(lines):
            s.log(f"{CANDIDATES_ENTITY}/g{i}", rr.LineStrips3D([line], radii=0.003, colors=CANDIDATE_COLOR, labels=[f"g{i}"]),
                  static=True)
        for entity, name, color in belief_series(len(goals)):
            s.log(entity, rr.SeriesLines(colors=color, names=name, widths=1.5), static=True)
        s.log(COMMITTED_SERIES, rr.SeriesLines(colors=COMMITTED_COLOR, names="committed goal (-1: free)", widths=1.5),
              static=True)

    def _log_controller(self) -> None:
        """The controller's configuration, the styles of the VAF's geometry the first time it is a VAF (or the
        multi-goal law, which guides with it once committed), the multi-goal law's candidate goals, and the styles
        of a stability stage's series the first time it is enabled."""
        s = self.stream
        if self._goals is not None:
            self._log_candidates()
        if self._cfg.admittance.law in ("vaf", "multi_goal") and not self._vaf_styles:
            styles = (
                ("world/law/operating_point", rr.Points3D.from_fields(radii=0.008, colors=(255, 80, 80))),
                ("world/law/v1", rr.Arrows3D.from_fields(radii=0.005, colors=(230, 120, 0))),
                ("world/law/min_curvature_path", rr.LineStrips3D.from_fields(radii=0.002, colors=(255, 140, 0))),
                ("world/law/look_ahead", rr.Points3D.from_fields(radii=0.008, colors=(255, 140, 0))),
            )
            for entity, style in styles:
                s.log(entity, style, static=True)
            self._vaf_styles = True
        for stage, on, series in (("oscillation", self._cfg.oscillation.enabled, OSC_SERIES),
                                  ("tank", self._cfg.tank.enabled, TANK_SERIES)):
            if on and stage not in self._stage_styles:
                for entity, name, color in series:
                    s.log(entity, rr.SeriesLines(colors=color, names=name, widths=1.5), static=True)
                self._stage_styles.add(stage)
        s.log("info/controller_config", rr.TextDocument(self._cfg.dumps(), media_type="text/plain"), static=True)

    def set_controller(self, controller: ControllerConfig, t_s: float, name: str = "") -> None:
        """The controller changed at loop time t_s (`vaf interactive` switches techniques): its law is drawn from
        now on, its configuration replaces the static one, and `log/session` says so."""
        self.write()  # what was kept belongs to the previous controller's geometry
        self._cfg = controller
        self._goals = self._candidate_goals(controller)
        self._log_controller()
        self._send_events([_Event(self._since_start(t_s), "log/session", f"controller: {name or controller.admittance.law}",
                                  "INFO")])

    def set_goal(self, goal_world: Sequence[float], t_s: float) -> None:
        """The goal moved at loop time t_s: the goal line (static: the latest one) and `log/session`."""
        self.write()
        self._goal = np.array(goal_world, dtype=float)
        self._log_goal()
        g = self._goal
        self._send_events([_Event(self._since_start(t_s), "log/session", f"goal moved to ({g[0]:+.3f}, {g[1]:+.3f}) m",
                                  "INFO")])

    def _since_start(self, t_s: float) -> float:
        """Loop time t_s on the recording's timeline (0 before the first period)."""
        return t_s - self._t0_s if self._t0_s is not None else 0.0

    def before_period(self, k: int, t_s: float) -> None:
        if k == 0:
            self._t0_s = t_s

    def after_period(self, rec: PeriodRecord) -> None:
        if self._t0_s is None:  # a loop that does not call before_period: its first record starts the timeline
            self._t0_s = rec.t_s
        t_s = rec.t_s - self._t0_s
        self._log_events(rec, t_s)
        if rec.k % self.every_k == 0:
            self._samples.append(self._sample(rec))
        self._v_ref_prev = np.asarray(rec.step.diag.v_ref_m_s, dtype=float)
        if self.batch_s is not None and t_s - self._t_sent_s >= self.batch_s - 1e-9:
            self.write()
            self._t_sent_s = t_s

    def _log_events(self, rec: PeriodRecord, t_s: float) -> None:
        """Compare this period's report with the last one's; keep an _Event for each change (module docstring)."""
        diag, last, ev = rec.step.diag, self._state, self._events
        law, limits = diag.law, diag.limits
        if law.qp_status != last.qp_status:
            level = "WARN" if law.qp_status.startswith("fallback") else "INFO"
            ev.append(_Event(t_s, "log/qp_status", f"QP status: {law.qp_status}", level))
        active = tuple(law.qp_active)
        if active != last.qp_active:
            ev.append(_Event(t_s, "log/qp_active", f"QP active constraints: {', '.join(active) or 'none'}", "DEBUG"))
        faults = Fault(diag.faults)
        if faults != last.faults:
            if faults:
                new = fault_names(faults & ~last.faults)
                text = f"faults: {fault_names(faults).replace('|', ', ')}" + (f" (new: {new.replace('|', ', ')})" if new else "")
                ev.append(_Event(t_s, "log/faults", text, "ERROR"))
            else:
                ev.append(_Event(t_s, "log/faults", f"faults cleared (were: {fault_names(last.faults).replace('|', ', ')})", "INFO"))
        holding = bool(diag.holding)
        if holding != last.holding:
            ev.append(_Event(t_s, "log/hold", "hold started" if holding else "hold ended", "WARN" if holding else "INFO"))
        acting = frozenset(flag for flag in LIMIT_FLAGS if getattr(limits, flag))
        for flag in sorted(acting - last.limits):
            ev.append(_Event(t_s, "log/limits", f"limit acting: {flag}", "WARN"))
        status = limits.joint_refs_status
        if status != last.joint_refs_status and status in ("failed", "bad_input"):
            ev.append(_Event(t_s, "log/limits", f"joint references: {status}", "ERROR"))
        phase = getattr(getattr(rec.operator, "diag", None), "phase", None)
        if phase is not None and phase != last.phase:
            ev.append(_Event(t_s, "log/operator_phase", f"operator phase: {phase}", "INFO"))
        committed = int(law.committed_goal) if law.goal_belief else -1  # only a law that reports a belief commits
        if committed != last.committed_goal and law.goal_belief:
            belief = law.goal_belief
            if last.committed_goal >= 0:
                j = last.committed_goal
                b = f"{belief[j]:.3f}" if j < len(belief) else "n/a"
                ev.append(_Event(t_s, "log/goal_inference", f"de-committed from goal {j} (belief {b})", "WARN"))
            if committed >= 0:
                ev.append(_Event(t_s, "log/goal_inference",
                                 f"committed to goal {committed} (belief {belief[committed]:.3f})", "INFO"))
        self._state = _EventState(law.qp_status, active, faults, holding, acting, status, phase, committed)
        stages = getattr(diag, "stages", None)
        if stages is not None:  # a hold (or both stages off) reports none: nothing to compare
            self._log_stage_events(stages, t_s)

    def _log_stage_events(self, r: Any, t_s: float) -> None:
        """The stability stages' events (module docstring) from this period's StageReport `r`."""
        st, ev = self._stage_events, self._events
        trips, refusals = int(r.osc_trips), int(r.tank_refusals)
        # a count below the last one: the controller was reset (or replaced), and counts from 0 again
        if (trips - st.trips if trips >= st.trips else trips) > 0:
            ev.append(_Event(t_s, STAGE_EVENTS, f"oscillation index crossed the threshold (index {r.osc_index_N:.2f} N "
                             f">= {self._cfg.oscillation.threshold_N:g} N): +damping (d_add {r.d_add_Ns_per_m:.1f} "
                             "N·s/m, rising)", "WARN"))
        if st.tripped and not r.osc_tripped:
            osc = self._cfg.oscillation
            ev.append(_Event(t_s, STAGE_EVENTS, f"oscillation cleared (index {r.osc_index_N:.2f} N < "
                             f"{osc.release_ratio * osc.threshold_N:g} N): d_add {r.d_add_Ns_per_m:.1f} N·s/m relaxes",
                             "INFO"))
        new = refusals - st.refusals if refusals >= st.refusals else refusals
        if new > 0:
            st.pending += new
            st.pending_W = max(st.pending_W, float(r.tank_refused_W))
            st.t_pending_s = t_s
        if st.pending and (st.t_event_s is None or t_s - st.t_event_s >= REFUSAL_EVENT_INTERVAL_S - 1e-9):
            self._refusal_event(t_s, float(r.tank_refused_W) if new > 0 else None)
        st.trips, st.tripped, st.refusals = trips, bool(r.osc_tripped), refusals

    def _refusal_event(self, t_s: float, refused_W: float | None) -> None:
        """Report the pending tank refusals at t_s: one refusal this very period (`refused_W` its power) as itself,
        otherwise as a count since the last refusal event."""
        st = self._stage_events
        if st.pending == 1 and refused_W is not None:
            text = f"tank refused a mass increase ({refused_W:.3g} W)"
        else:
            since = f" since {st.t_event_s:.3f} s" if st.t_event_s is not None else ""
            periods = f"{st.pending} period" + ("s" if st.pending != 1 else "")
            text = f"tank refused a mass increase in {periods}{since} (at most {st.pending_W:.3g} W)"
        self._events.append(_Event(t_s, STAGE_EVENTS, text, "INFO"))
        st.t_event_s, st.pending, st.pending_W = t_s, 0, 0.0

    def _sample(self, rec: PeriodRecord) -> _Sample:
        diag, out = rec.step.diag, rec.operator
        d = self._data
        d.qpos[:6] = rec.plant.q_rad
        mujoco.mj_kinematics(self._model, d)
        bodies = list(self._bodies)
        p = np.array(rec.plant.p_world_grip, dtype=float)
        f = np.array(out.force_world_N, dtype=float) if out is not None else np.zeros(3)
        scalars = self._scalars(rec, f)
        p_law = np.array(diag.p_world_grip, dtype=float)
        half, quat, law = self._law(p_law, diag)
        osc = tank = None
        r = getattr(diag, "stages", None)
        if r is not None:
            if self._cfg.oscillation.enabled:
                osc = (float(r.osc_index_N), float(self._cfg.oscillation.threshold_N), float(r.d_add_Ns_per_m),
                       float(bool(r.osc_tripped)))
            if self._cfg.tank.enabled:
                tank = (float(r.tank_J), float(r.tank_refused_W))
        return _Sample(
            rec.t_s - self._t0_s,
            d.xpos[bodies].copy(),
            np.array([rerun_quat(q) for q in d.xquat[bodies]]),
            p,
            p_law,
            f,
            np.array(getattr(getattr(out, "diag", None), "p_world_intended", (np.nan,) * 3), dtype=float),
            scalars,
            half,
            quat,
            law,
            tuple(float(b) for b in diag.law.goal_belief),
            int(diag.law.committed_goal),
            osc,
            tank,
        )

    @staticmethod
    def _scalars(rec: PeriodRecord, f_hand_world_N: np.ndarray) -> np.ndarray:
        """The period's time-series values, in SCALAR_SERIES order (NaN: not available, e.g. no operator)."""
        diag, cmd = rec.step.diag, rec.step.command
        law, limits = diag.law, diag.limits
        v_ref = np.asarray(diag.v_ref_m_s, dtype=float)
        values = {
            "plots/m_xy_kg": law.m_xy_kg,
            "plots/d_xy_Ns_per_m": law.d_xy_Ns_per_m,
            "plots/hand_force_N": float(np.linalg.norm(f_hand_world_N)),
            "plots/grip_speed_m_s": float(np.linalg.norm(rec.plant.v_world_grip)),
            "plots/qp_status": float(QP_STATUS_CODES.get(law.qp_status, QP_STATUS_UNKNOWN)),
            "force/sample_age_ms": (rec.t_s - rec.t_sample_s) * 1e3,
            "law/m_z_kg": law.m_z_kg,
            "law/d_z_Ns_per_m": law.d_z_Ns_per_m,
            "law/c": law.c,
            "law/s_bar": law.s_bar,
            "law/qp_solve_us": law.qp_solve_us,
            "law/qp_active_count": float(len(law.qp_active)),
            "filter/v_ref_speed_m_s": float(np.linalg.norm(v_ref)),
            "operator/v_planned_m_s": float(getattr(getattr(rec.operator, "diag", None), "v_planned_m_s", np.nan)),
            "safety/holding": float(bool(diag.holding)),
            "safety/joint_refs_status": float(JOINT_REFS_STATUS_CODES.get(limits.joint_refs_status, JOINT_REFS_STATUS_UNKNOWN)),
            "safety/faults": float(int(diag.faults)),
        }
        w = np.asarray(rec.w_sensor, dtype=float)
        for i, a in enumerate(_AXES):
            values[f"force/raw_sensor_N/f{a}"] = w[i]
            values[f"force/raw_sensor_Nm/t{a}"] = w[3 + i]
            values[f"force/f_world_N/{a}"] = diag.f_world_N[i]
            values[f"force/hand_world_N/{a}"] = f_hand_world_N[i]
            values[f"law/v1/{a}"] = law.v1[i]
            values[f"filter/v_ref_m_s/{a}"] = v_ref[i]
            values[f"filter/v_grip_m_s/{a}"] = rec.plant.v_world_grip[i]
        for flag in LIMIT_FLAGS:
            values[f"safety/{flag}"] = float(bool(getattr(limits, flag)))
        joint_values = (rec.plant.q_rad, cmd.q_ref_rad, rec.plant.qd_rad_s, cmd.qd_ref_rad_s)
        for (entity, _, _), x in zip(JOINT_QUANTITIES, joint_values):
            for j in range(N_JOINTS):
                values[f"{entity}/j{j + 1}"] = x[j]
        row = np.full(len(SCALAR_SERIES), np.nan)
        for entity, value in values.items():
            row[_SCALAR_INDEX[entity]] = value
        return row

    def _law(self, p: np.ndarray, diag: Any) -> tuple[np.ndarray, np.ndarray, _LawSample | None]:
        """Drawn damping semi-axes and orientation (xyzw), and the VAF's geometry."""
        cfg = self._cfg
        planar = cfg.admittance.planar
        thin = PLANAR_ELLIPSE_HALF_THICKNESS_M / DAMPING_SCALE_M_PER_NS_PER_M
        v1 = np.asarray(diag.law.v1, dtype=float)
        goal = self._goal
        if self._goals is not None:  # the multi-goal law: the VAF toward the committed goal, no axis while free
            k = int(diag.law.committed_goal)
            if 0 <= k < len(self._goals):
                goal = self._goals[k]
            else:
                v1 = np.zeros(3)
        if not np.any(v1):  # constant law (or a free multi-goal law): the same damping in every direction
            half = np.array([diag.law.d_xy_Ns_per_m, diag.law.d_xy_Ns_per_m, thin if planar else diag.law.d_z_Ns_per_m])
            return half * DAMPING_SCALE_M_PER_NS_PER_M, np.array([0.0, 0.0, 0.0, 1.0]), None
        vaf = cfg.vaf
        axes = principal_axes(v1, self._v2_prev)
        self._v2_prev = axes.v2
        Q = axes.matrix()
        d1, d2, d3 = diag.law.d_semi_axes_Ns_per_m  # what the law used this period
        half = np.array([d1, d2, thin if planar else d3])
        # d_xy read along the direction u with u·v1 = c, on the side of the force.
        side = 1.0 if float(np.asarray(diag.f_world_N) @ Q[:, 1]) >= 0.0 else -1.0
        c = min(1.0, max(-1.0, diag.law.c))
        u = c * Q[:, 0] + side * math.sqrt(1.0 - c * c) * Q[:, 1]
        path = look_ahead = None
        if vaf.axis == "min_curvature" and diag.law.qp_status != "at_goal":
            project = (lambda x: (x[0], x[1], 0.0)) if planar else tuple
            cubic = min_curvature_path(project(p.tolist()), project(self._v_ref_prev.tolist()),
                                       project(goal.tolist()), vaf.tau_s)
            lift = np.array([0.0, 0.0, p[2]]) if planar else np.zeros(3)  # the planar law works at z = 0
            path = np.array([cubic.position(si) for si in np.linspace(0.0, 1.0, PATH_SAMPLES)]) + lift
            look_ahead = np.array(cubic.position(diag.law.s_bar)) + lift
        d_u = diag.law.d_xy_Ns_per_m
        if diag.law.tensor:  # the resistance |f|/|v| the tensor gives the push: on its ellipse
            d_u = ellipsoid_parameter(c, d_u, diag.law.d_across_Ns_per_m)
        law = _LawSample(p + u * d_u * DAMPING_SCALE_M_PER_NS_PER_M, v1 * V1_ARROW_M, path, look_ahead)
        return half * DAMPING_SCALE_M_PER_NS_PER_M, rerun_quat(_quat_from_matrix(Q)), law

    def write(self, outcome: LoopOutcome | None = None) -> None:
        """Send the samples and events kept so far, and the trial's outcome if given, to the stream."""
        s, rows = self.stream, self._samples
        self._samples = []
        self._send_events(self._events)
        self._events = []
        if rows:
            t = np.array([r.t_s for r in rows])
            time = [rr.TimeColumn(TIMELINE, duration=t)]
            pos, quat = np.stack([r.body_pos for r in rows]), np.stack([r.body_quat for r in rows])
            for i, b in enumerate(self._bodies):
                pose = rr.Transform3D.columns(translation=pos[:, i], quaternion=quat[:, i])
                s.send_columns(self.body_entity(b), time, pose)
            p = np.stack([r.p_grip for r in rows])
            # one segment per sample after the first: from the sample before (the last one sent, if any)
            points, t_seg = (p, t[1:]) if self._last_grip is None else (np.vstack([self._last_grip[1], p]), t)
            if len(points) > 1:
                segments = rr.LineStrips3D.columns(strips=list(np.stack([points[:-1], points[1:]], axis=1)))
                s.send_columns(PATH_ENTITY, [rr.TimeColumn(TIMELINE, duration=t_seg)], segments)
            self._last_grip = (float(t[-1]), p[-1].copy())
            f = np.stack([r.f_hand_N for r in rows])
            s.send_columns("world/hand/force", time, rr.Arrows3D.columns(origins=p, vectors=f * FORCE_SCALE_M_PER_N))
            intended = rr.Points3D.columns(positions=np.stack([r.p_intended for r in rows]))
            s.send_columns("world/hand/intended", time, intended)
            p_law = np.stack([r.p_law for r in rows])
            damping = rr.Ellipsoids3D.columns(
                centers=p_law,
                half_sizes=np.stack([r.damping_half for r in rows]),
                quaternions=np.stack([r.damping_quat for r in rows]),
            )
            s.send_columns("world/law/damping", time, damping)
            self._write_law(rows, t, p_law)
            self._write_belief(rows, t)
            self._write_stages(rows, t)
            scalars = np.array([r.scalars for r in rows])
            for i, (entity, _, _) in enumerate(SCALAR_SERIES):
                column = scalars[:, i]
                there = np.isfinite(column)  # e.g. the operator's planned speed: only with an operator
                if there.all():
                    s.send_columns(entity, time, rr.Scalars.columns(scalars=column))
                elif there.any():
                    s.send_columns(entity, [rr.TimeColumn(TIMELINE, duration=t[there])],
                                   rr.Scalars.columns(scalars=column[there]))
        if outcome is not None:
            if self._stage_events.pending:  # tank refusals the rate limit held back: reported at the last of them
                self._refusal_event(self._stage_events.t_pending_s, None)
                self._send_events(self._events)
                self._events = []
            what = f"fault: {outcome.fault}" if outcome.end == End.FAULT else outcome.end
            s.send_columns(
                "log/outcome",
                [rr.TimeColumn(TIMELINE, duration=[outcome.t_end_s])],
                rr.TextLog.columns(text=[f"trial ended ({what}) after {outcome.periods} periods"],
                                   level=["ERROR" if outcome.end == End.FAULT else "INFO"]),
            )

    def _send_events(self, events: Sequence[_Event]) -> None:
        """Text log lines, one column per entity."""
        by_entity: dict[str, list[_Event]] = {}
        for e in events:
            by_entity.setdefault(e.entity, []).append(e)
        for entity, lines in by_entity.items():
            self.stream.send_columns(entity, [rr.TimeColumn(TIMELINE, duration=[e.t_s for e in lines])],
                                     rr.TextLog.columns(text=[e.text for e in lines], level=[e.level for e in lines]))

    def _write_stages(self, rows: Sequence[_Sample], t: np.ndarray) -> None:
        """The stability stages' series (OSC_SERIES, TANK_SERIES) at the samples that have them."""
        for field, series in (("osc", OSC_SERIES), ("tank", TANK_SERIES)):
            idx = [i for i, r in enumerate(rows) if getattr(r, field) is not None]
            if not idx:
                continue
            values = np.array([getattr(rows[i], field) for i in idx], dtype=float)
            time = [rr.TimeColumn(TIMELINE, duration=t[idx])]
            for k, (entity, _, _) in enumerate(series):
                self.stream.send_columns(entity, time, rr.Scalars.columns(scalars=values[:, k]))

    def _write_belief(self, rows: Sequence[_Sample], t: np.ndarray) -> None:
        """The multi-goal law's belief: one series per goal, the committed goal, and the goals' points coloured
        by belief (K points per sample: a partitioned column)."""
        goals = self._goals
        if goals is None:
            return
        K = len(goals)
        idx = [i for i, r in enumerate(rows) if len(r.belief) == K]
        if not idx:
            return
        s = self.stream
        b = np.array([rows[i].belief for i in idx], dtype=float)  # (n, K)
        committed = np.array([rows[i].committed_goal for i in idx], dtype=int)
        time = [rr.TimeColumn(TIMELINE, duration=t[idx])]
        for k, (entity, _, _) in enumerate(belief_series(K)):
            s.send_columns(entity, time, rr.Scalars.columns(scalars=b[:, k]))
        s.send_columns(COMMITTED_SERIES, time, rr.Scalars.columns(scalars=committed.astype(float)))
        n = len(idx)
        w = np.clip(np.nan_to_num(b, nan=0.0), 0.0, 1.0)[..., None]  # (n, K, 1)
        lo, hi = (np.array(c, dtype=float) for c in BELIEF_COLORS)
        colors = np.round(lo + (hi - lo) * w).astype(np.uint8)  # (n, K, 3)
        radii = BELIEF_RADIUS_M[0] + (BELIEF_RADIUS_M[1] - BELIEF_RADIUS_M[0]) * w[..., 0]  # (n, K)
        on = committed[:, None] == np.arange(K)[None, :]  # (n, K): the committed goal's point
        colors[on] = COMMITTED_COLOR
        radii = radii + COMMITTED_EXTRA_RADIUS_M * on
        positions = np.tile(np.column_stack([goals[:, :2], np.full(K, self._belief_z_m)]), (n, 1))  # (n K, 3)
        labels = [f"g{k} {b[j, k]:.2f}" + (" committed" if on[j, k] else "") for j in range(n) for k in range(K)]
        points = rr.Points3D.columns(positions=positions, colors=colors.reshape(-1, 3), radii=radii.ravel(),
                                     labels=labels).partition([K] * n)  # K points per sample
        s.send_columns(BELIEF_ENTITY, time, points)

    def _write_law(self, rows: Sequence[_Sample], t: np.ndarray, p: np.ndarray) -> None:
        law_rows = [(i, r.law) for i, r in enumerate(rows) if r.law is not None]
        if not law_rows:
            return
        s = self.stream
        idx = [i for i, _ in law_rows]
        time = [rr.TimeColumn(TIMELINE, duration=t[idx])]
        s.send_columns("world/law/operating_point", time,
                       rr.Points3D.columns(positions=np.stack([law.operating_point for _, law in law_rows])))
        s.send_columns("world/law/v1", time,
                       rr.Arrows3D.columns(origins=p[idx], vectors=np.stack([law.v1_arrow for _, law in law_rows])))
        path_rows = [(i, law) for i, law in law_rows if law.path is not None]
        if path_rows:
            time = [rr.TimeColumn(TIMELINE, duration=t[[i for i, _ in path_rows]])]
            s.send_columns("world/law/min_curvature_path", time,
                           rr.LineStrips3D.columns(strips=[law.path for _, law in path_rows]))
            s.send_columns("world/law/look_ahead", time,
                           rr.Points3D.columns(positions=np.stack([law.look_ahead for _, law in path_rows])))


def viewer_url(text: str) -> str:
    """A rerun viewer's (or gRPC server's) address as rerun 0.4x takes it: `rerun+http://HOST:PORT/proxy`
    (or `rerun+https://`, `rerun://`, whose port defaults to 443). A bare PORT or HOST:PORT is short for
    rerun+http://HOST:PORT/proxy (HOST 127.0.0.1). Raises SimConfigError naming the bad text."""
    text = str(text).strip()
    if re.fullmatch(r"[0-9]{1,5}", text):
        text = f"127.0.0.1:{text}"
    if re.fullmatch(r"[A-Za-z0-9.\-]+:[0-9]{1,5}", text):
        text = f"rerun+http://{text}/proxy"
    expected = f"expected rerun+http://HOST:PORT/proxy (schemes: {', '.join(VIEWER_URL_SCHEMES)}), HOST:PORT or PORT"
    try:
        parts = urllib.parse.urlsplit(text)
        port = parts.port
    except ValueError as exc:
        raise SimConfigError(f"viewer address {text!r} is not valid ({exc}); {expected}") from None
    if parts.scheme not in VIEWER_URL_SCHEMES:
        raise SimConfigError(f"viewer address {text!r} has scheme {parts.scheme!r}; {expected}")
    if not parts.hostname or parts.username or parts.password:
        raise SimConfigError(f"viewer address {text!r} names no host (or has a user name); {expected}")
    if (port is None and parts.scheme == "rerun+http") or port == 0:
        raise SimConfigError(f"viewer address {text!r} needs a port from 1 to 65535; {expected}")
    if parts.path != "/proxy" or parts.query or parts.fragment:
        raise SimConfigError(f"viewer address {text!r} must end in /proxy (path {parts.path!r}); {expected}")
    return text


def viewer_host_port(url: str) -> tuple[str, int]:
    """(host, port) of a valid `viewer_url`."""
    parts = urllib.parse.urlsplit(viewer_url(url))
    return parts.hostname or "", parts.port or 443


def open_stream(path: str | Path | None = None, urls: Sequence[str] = (), name: str = "",
                multi_goal: bool = False, stages: bool = False) -> rr.RecordingStream:
    """A new recording (its own recording id) that opens on `blueprint(multi_goal=multi_goal, stages=stages)`,
    written to `path` (.rrd) and/or streamed to the rerun viewers at `urls` (`viewer_url`); `name` is the
    recording's name in the viewer; multi_goal: a recording of the multi-goal law (the law tab shows the goal
    inference); stages: a recording with a stability stage on (`stages_enabled`: the STABILITY_TAB)."""
    urls = tuple(viewer_url(u) for u in urls)
    if path is None and not urls:
        raise SimConfigError("open_stream needs a file path or at least one viewer url")
    stream = rr.RecordingStream(APPLICATION_ID, recording_id=uuid.uuid4())
    if not urls:
        stream.save(Path(path), default_blueprint=blueprint(multi_goal=multi_goal, stages=stages))
    else:
        sinks = ([rr.FileSink(Path(path))] if path is not None else []) + [rr.GrpcSink(u) for u in urls]
        stream.set_sinks(*sinks, default_blueprint=blueprint(multi_goal=multi_goal, stages=stages))
    if name:
        stream.send_recording_name(name)
    return stream


def close_stream(stream: rr.RecordingStream, urls: Sequence[str] = ()) -> None:
    """Flush and close `stream`; a viewer that could not be reached raises SimError (the file is complete)."""
    try:
        stream.flush(timeout_sec=FLUSH_TIMEOUT_S)
    except RuntimeError as exc:  # the gRPC sink: "unable to connect", ...
        raise SimError(f"streaming to {', '.join(urls) or 'the recording sinks'} failed: {exc}") from None
    finally:
        stream.disconnect()


def record_trial(
    spec: TrialSpec, path: str | Path | None, every_k: int = 1, name: str = "", urls: Sequence[str] = (),
    hooks: tuple[Any, ...] = (),
) -> TrialResult:
    """Run one trial with a `RerunRecorder`: save the recording (with its blueprint) to `path` (.rrd; None:
    no file) and/or stream it live to the viewers at `urls` (`viewer_url`), in batches of LIVE_BATCH_S of
    simulated time. `hooks`: more sim.loop hooks to run the trial with (e.g. a per-period log)."""
    stream = open_stream(path, urls, name, multi_goal=spec.controller.admittance.law == "multi_goal",
                         stages=stages_enabled(spec.controller))
    recorder = RerunRecorder(stream, spec.controller, spec.task, every_k, batch_s=LIVE_BATCH_S if urls else None)
    outcome = None
    try:
        result = run_trial(spec, (recorder, *hooks))
        outcome = result.outcome
    finally:
        recorder.write(outcome)  # what was recorded, also when the trial raised
        close_stream(stream, urls)
    return result


def recording_label(path: str | Path) -> str:
    """The name a recording was given (`send_recording_name`; vaf record: technique, volunteer, seed), else
    the file's stem."""
    for chunk in RrdReader(path).stream():
        if chunk.entity_path == "/__properties":
            batch = chunk.to_record_batch()
            if "RecordingInfo:name" in batch.schema.names:
                names = batch.column("RecordingInfo:name").to_pylist()
                if names and names[-1]:
                    return str(names[-1][0])
    return Path(path).stem


def records_belief(path: str | Path) -> bool:
    """Does the recording at `path` hold the multi-goal law's belief series (`law/belief/`)?"""
    return _holds_belief(RrdReader(path).stream())


def _holds_belief(chunks: Any) -> bool:
    return any(c.entity_path.startswith(f"/{BELIEF_SERIES_PREFIX}/") for c in chunks)


def records_stages(path: str | Path) -> bool:
    """Does the recording at `path` hold a stability stage's series (`stages/`)? Its blueprint then needs
    `blueprint(stages=True)` (the STABILITY_TAB)."""
    return _holds_stages(RrdReader(path).stream())


def _holds_stages(chunks: Any) -> bool:
    return any(c.entity_path.startswith(f"/{STAGE_SERIES_PREFIX}/") for c in chunks)


def merge_recordings(paths: Sequence[str | Path], out: str | Path,
                     play_state: str = "playing") -> tuple[tuple[str, ...], tuple[str, ...]]:
    """Write the recordings at `paths` into one recording at `out` (.rrd), each under its own entity-path prefix
    "/<file stem>" (made unique), on their common timeline "sim_time", with a side-by-side `blueprint`.

    Returns (prefixes, labels). Raises SimConfigError naming every file that does not exist or is not a recording.
    """
    paths = [Path(p) for p in paths]
    if not paths:
        raise SimConfigError("merge_recordings needs at least one recording")
    missing = [str(p) for p in paths if not p.is_file()]
    if missing:
        raise SimConfigError(f"recording(s) {', '.join(map(repr, missing))} do not exist")
    prefixes: list[str] = []
    for p in paths:
        stem = re.sub(r"[^A-Za-z0-9_\-]", "_", p.stem) or "recording"
        prefix, n = f"/{stem}", 2
        while prefix in prefixes:
            prefix, n = f"/{stem}_{n}", n + 1
        prefixes.append(prefix)
    labels: list[str] = []
    multi_goal: list[bool] = []  # a recording of the multi-goal law: its law tab shows the belief
    stages: list[bool] = []  # a recording with a stability stage: its STABILITY_TAB
    chunks = []
    for prefix, p in zip(prefixes, paths):
        try:
            labels.append(recording_label(p))
            own = [c for c in RrdReader(p).stream()
                   if not c.entity_path.startswith("/__")]  # recording properties: one set, the merged one's
            multi_goal.append(_holds_belief(own))
            stages.append(_holds_stages(own))
            chunks.extend(c.with_entity_path(prefix + c.entity_path) for c in own)
        except (OSError, ValueError, RuntimeError) as exc:
            raise SimConfigError(f"recording {str(p)!r} cannot be read ({exc})") from None
    stream = rr.RecordingStream(APPLICATION_ID, recording_id=uuid.uuid4())
    stream.save(Path(out), default_blueprint=blueprint(play_state, prefixes, labels, multi_goal, stages))
    stream.send_recording_name(" | ".join(labels))
    stream.send_chunks(chunks)
    close_stream(stream)
    return tuple(prefixes), tuple(labels)
