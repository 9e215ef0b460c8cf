"""Rerun recordings of trials. All of the project's rerun logging lives in this module.

`RerunRecorder` is a loop hook (sim/loop.py) writing to an explicit `rr.RecordingStream`. It logs once,
as static data:
- the robot's geometry: every MuJoCo geom of groups 0-2 (those MuJoCo's viewer shows by default) of type
  capsule, cylinder, box, sphere or ellipsoid, under its body's entity `world/robot/<body>`; the world
  body's geoms (the pedestal) under `world/scene`; planes, meshes and height fields are not drawn (the
  viewer's grid lies at the floor instead);
- the task: the goal line, the start point and the keep-out cylinder;
- the styles of the time series, and the controller's configuration as a text document.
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
  v1 is c: on the ellipse whenever d = h(c) (eq. 3.6, no rate limit);
- v1 as an arrow, the minimum-curvature path to the goal and its look-ahead point p(s̄) (eq. 3.30);
- scalars: m_xy, d_xy, |hand force|, grip speed and the QP status as a numeric code (QP_STATUS_CODES),
  plus a text log line whenever the QP status changes.
The poses and positions rerun stores are float32.
"""

from __future__ import annotations

import math
import uuid
from pathlib import Path
from typing import Any, NamedTuple

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from controller.config import ControllerConfig
from controller.ellipsoid import principal_axes
from controller.min_curvature import min_curvature_path
from sim.errors import SimConfigError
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


def blueprint(play_state: str = "playing") -> rrb.Blueprint:
    """The layout a recording opens on: the cell in 3D beside the time series and the event log.

    play_state: "playing" (from the start), "paused" or "following" (the time cursor at the end).
    """
    trail = rrb.VisibleTimeRanges(
        timeline=TIMELINE, start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.cursor_relative()
    )
    cell = rrb.Spatial3DView(
        origin="world",
        name="Cell",
        overrides={PATH_ENTITY: trail},  # the path so far, not only the last segment
        line_grid=rrb.LineGrid3D(spacing=0.1, plane=rr.components.Plane3D.XY.with_distance(-0.55)),  # the floor
        eye_controls=rrb.EyeControls3D(position=(1.6, -0.9, 1.1), look_target=(0.15, 0.0, 0.3), eye_up=(0, 0, 1)),
    )
    plots = [rrb.TimeSeriesView(origin=entity, name=name) for entity, name, _ in SERIES]
    return rrb.Blueprint(
        rrb.Horizontal(cell, rrb.Vertical(*plots, rrb.TextLogView(origin="log", name="Events")), column_shares=[3, 2]),
        rrb.TimePanel(state="collapsed", timeline=TIMELINE, play_state=play_state),
        collapse_panels=True,
    )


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
    scalars: tuple[float, ...]  # in SERIES order
    qp_status: str
    damping_half: np.ndarray  # (3,) drawn semi-axes
    damping_quat: np.ndarray  # (4,) xyzw
    law: _LawSample | None


class RerunRecorder:
    """Loop hook recording a trial to `stream` (module docstring); every `every_k`-th period is a sample.

    The static part is logged on construction. `after_period` keeps each sample (the robot's pose comes
    from forward kinematics on the recorder's own MjData, so recording never touches the simulation);
    `write` sends them as columns on the "sim_time" timeline (`rr.TimeColumn`, the columnar form of
    `rr.set_time("sim_time", duration=t)`; one call per entity instead of ~20 per period, which made
    recording ten times slower than the trial itself).
    """

    def __init__(self, stream: rr.RecordingStream, controller: ControllerConfig, task: Any, every_k: int = 1) -> None:
        if isinstance(every_k, bool) or not isinstance(every_k, int) or every_k < 1:
            raise SimConfigError(f"every_k={every_k!r} must be an integer >= 1")
        self.stream = stream
        self.every_k = every_k
        self._cfg = controller
        self._goal = np.asarray(task.p_goal_world, dtype=float)
        self._model = mujoco.MjModel.from_xml_path(str(SCENE_PATH))
        self._data = mujoco.MjData(self._model)
        self._bodies = robot_bodies(self._model)
        self._t0_s = 0.0
        self._v_ref_prev = np.zeros(3)  # the filter velocity the law saw: last period's v_ref
        self._v2_prev: tuple[float, float, float] = (1.0, 0.0, 0.0)  # hint for a vertical v1, as the law
        self._samples: list[_Sample] = []
        self._log_static(task)

    def body_entity(self, body_id: int) -> str:
        return f"world/robot/{self._model.body(body_id).name}"

    def _log_static(self, task: Any) -> None:
        s, model = self.stream, self._model
        for b in self._bodies:
            log_body_geoms(s, self.body_entity(b), model, b)
        log_body_geoms(s, "world/scene", model, 0)
        gx, gy = self._goal[:2]
        goal_line = [[(gx, gy, GOAL_LINE_Z_M[0]), (gx, gy, GOAL_LINE_Z_M[1])]]
        s.log("world/task/goal_line", rr.LineStrips3D(goal_line, radii=0.004, colors=(230, 25, 25)), static=True)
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
        if self._cfg.admittance.law == "vaf":
            styles += (
                ("world/law/operating_point", rr.Points3D.from_fields(radii=0.008, colors=(255, 80, 80))),
                ("world/law/v1", rr.Arrows3D.from_fields(radii=0.005, colors=(230, 120, 0))),
                ("world/law/min_curvature_path", rr.LineStrips3D.from_fields(radii=0.002, colors=(255, 140, 0))),
                ("world/law/look_ahead", rr.Points3D.from_fields(radii=0.008, colors=(255, 140, 0))),
            )
        for entity, style in styles:
            s.log(entity, style, static=True)
        for entity, name, color in SERIES:
            s.log(entity, rr.SeriesLines(colors=color, names=name, widths=1.5), static=True)
        s.log("info/controller_config", rr.TextDocument(self._cfg.dumps(), media_type="text/plain"), static=True)

    def before_period(self, k: int, t_s: float) -> None:
        if k == 0:
            self._t0_s = t_s

    def after_period(self, rec: PeriodRecord) -> None:
        if rec.k % self.every_k == 0:
            self._samples.append(self._sample(rec))
        self._v_ref_prev = np.asarray(rec.step.diag.v_ref_m_s, dtype=float)

    def _sample(self, rec: PeriodRecord) -> _Sample:
        diag, out = rec.step.diag, rec.operator
        d = self._data
        d.qpos[:6] = rec.plant.q_rad
        mujoco.mj_kinematics(self._model, d)
        bodies = list(self._bodies)
        p = np.array(rec.plant.p_world_grip, dtype=float)
        f = np.array(out.force_world_N, dtype=float)
        scalars = (
            diag.law.m_xy_kg,
            diag.law.d_xy_Ns_per_m,
            float(np.linalg.norm(f)),
            float(np.linalg.norm(rec.plant.v_world_grip)),
            float(QP_STATUS_CODES.get(diag.law.qp_status, QP_STATUS_UNKNOWN)),
        )
        p_law = np.array(diag.p_world_grip, dtype=float)
        half, quat, law = self._law(p_law, diag)
        return _Sample(
            rec.t_s - self._t0_s,
            d.xpos[bodies].copy(),
            np.array([rerun_quat(q) for q in d.xquat[bodies]]),
            p,
            p_law,
            f,
            np.array(getattr(getattr(out, "diag", None), "p_world_intended", (np.nan,) * 3), dtype=float),
            scalars,
            diag.law.qp_status,
            half,
            quat,
            law,
        )

    def _law(self, p: np.ndarray, diag: Any) -> tuple[np.ndarray, np.ndarray, _LawSample | None]:
        """Drawn damping semi-axes and orientation (xyzw), and the VAF's geometry."""
        cfg = self._cfg
        planar = cfg.admittance.planar
        thin = PLANAR_ELLIPSE_HALF_THICKNESS_M / DAMPING_SCALE_M_PER_NS_PER_M
        v1 = np.asarray(diag.law.v1, dtype=float)
        if not np.any(v1):  # constant law: the same damping in every direction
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
                                       project(self._goal.tolist()), vaf.tau_s)
            lift = np.array([0.0, 0.0, p[2]]) if planar else np.zeros(3)  # the planar law works at z = 0
            path = np.array([cubic.position(si) for si in np.linspace(0.0, 1.0, PATH_SAMPLES)]) + lift
            look_ahead = np.array(cubic.position(diag.law.s_bar)) + lift
        law = _LawSample(p + u * diag.law.d_xy_Ns_per_m * DAMPING_SCALE_M_PER_NS_PER_M, v1 * V1_ARROW_M, path, look_ahead)
        return half * DAMPING_SCALE_M_PER_NS_PER_M, rerun_quat(_quat_from_matrix(Q)), law

    def write(self, outcome: LoopOutcome | None = None) -> None:
        """Send the samples kept so far, and the trial's outcome if given, to the stream."""
        s, rows = self.stream, self._samples
        if rows:
            t = np.array([r.t_s for r in rows])
            time = [rr.TimeColumn(TIMELINE, duration=t)]
            pos, quat = np.stack([r.body_pos for r in rows]), np.stack([r.body_quat for r in rows])
            for i, b in enumerate(self._bodies):
                pose = rr.Transform3D.columns(translation=pos[:, i], quaternion=quat[:, i])
                s.send_columns(self.body_entity(b), time, pose)
            p = np.stack([r.p_grip for r in rows])
            if len(rows) > 1:
                segments = rr.LineStrips3D.columns(strips=list(np.stack([p[:-1], p[1:]], axis=1)))
                s.send_columns(PATH_ENTITY, [rr.TimeColumn(TIMELINE, duration=t[1:])], segments)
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
            self._write_law(t, p_law)
            scalars = np.array([r.scalars for r in rows])
            for i, (entity, _, _) in enumerate(SERIES):
                s.send_columns(entity, time, rr.Scalars.columns(scalars=scalars[:, i]))
            changes = [i for i, r in enumerate(rows) if i == 0 or r.qp_status != rows[i - 1].qp_status]
            texts = [f"QP status: {rows[i].qp_status}" for i in changes]
            levels = ["WARN" if rows[i].qp_status.startswith("fallback") else "INFO" for i in changes]
            s.send_columns("log/qp_status", [rr.TimeColumn(TIMELINE, duration=t[changes])],
                           rr.TextLog.columns(text=texts, level=levels))
        if outcome is not None:
            what = f"fault: {outcome.fault}" if outcome.end == End.FAULT else outcome.end
            s.send_columns(
                "log/outcome",
                [rr.TimeColumn(TIMELINE, duration=[outcome.t_end_s])],
                rr.TextLog.columns(text=[f"trial ended ({what}) after {outcome.periods} periods"],
                                   level=["ERROR" if outcome.end == End.FAULT else "INFO"]),
            )

    def _write_law(self, t: np.ndarray, p: np.ndarray) -> None:
        law_rows = [(i, r.law) for i, r in enumerate(self._samples) if r.law is not None]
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


def record_trial(spec: TrialSpec, path: str | Path, every_k: int = 1, name: str = "") -> TrialResult:
    """Run one trial with a `RerunRecorder` and save the recording (with its blueprint) to `path` (.rrd)."""
    path = Path(path)
    stream = rr.RecordingStream(APPLICATION_ID, recording_id=uuid.uuid4())
    stream.save(path, default_blueprint=blueprint())
    if name:
        stream.send_recording_name(name)
    recorder = RerunRecorder(stream, spec.controller, spec.task, every_k)
    outcome = None
    try:
        result = run_trial(spec, (recorder,))
        outcome = result.outcome
    finally:
        recorder.write(outcome)  # what was recorded, also when the trial raised
        stream.flush()
        stream.disconnect()
    return result
