"""Rerun recordings read back with rerun's own reader: entities, sample counts, geometry and law state.

One short VAF trial (start 0.3 m from the goal, in front of the column) is run three ways: plain,
with a RerunRecorder (plus a hook keeping the controller's Diagnostics), and an IAF-L one through
record_trial with every_k = 3.
"""

from __future__ import annotations

import math
from collections import defaultdict

import mujoco
import numpy as np
import pyarrow as pa
import pytest
import rerun as rr
from rerun.chunk import RrdReader

from controller.config import ControllerConfig
from controller.min_curvature import EPS_M
from human_model.population import Population
from human_model.task import Task
from sim.errors import SimConfigError
from sim.loop import PeriodRecord
from sim.plant import SCENE_PATH
from sim.recorder import (
    APPLICATION_ID,
    DAMPING_SCALE_M_PER_NS_PER_M,
    FORCE_SCALE_M_PER_N,
    PATH_SAMPLES,
    PLANAR_ELLIPSE_HALF_THICKNESS_M,
    QP_STATUS_CODES,
    SERIES,
    V1_ARROW_M,
    VISIBLE_GEOM_GROUPS,
    RerunRecorder,
    blueprint,
    record_trial,
    rerun_quat,
    robot_bodies,
)
from sim.trial import TrialSpec, run_trial

TASK = Task(p_start_world=(0.45, -0.25, 0.45), p_goal_world=(0.45, 0.05, 0.45), keepout_radius_m=0.25, time_limit_s=8.0)


class Recording:
    """The temporal and static rows of an .rrd, per entity and component, via rerun.chunk.RrdReader."""

    def __init__(self, path) -> None:
        self.rows: dict[tuple[str, str], list[tuple[int, object]]] = defaultdict(list)
        self.static: dict[tuple[str, str], object] = {}
        for chunk in RrdReader(path).store().stream():
            batch = chunk.to_record_batch()
            entity = chunk.entity_path.lstrip("/")
            components = [n for n in batch.schema.names if ":" in n]
            if chunk.is_static:
                for name in components:
                    self.static[(entity, name)] = batch.column(name).to_pylist()[-1]
                continue
            t_ns = batch.column("sim_time").cast(pa.int64()).to_numpy()
            for name in components:
                self.rows[(entity, name)].extend(zip(t_ns.tolist(), batch.column(name).to_pylist()))
        for rows in self.rows.values():
            rows.sort(key=lambda r: r[0])

    def entities(self) -> set[str]:
        return {e for e, _ in self.rows} | {e for e, _ in self.static}

    def times_s(self, entity: str, component: str) -> np.ndarray:
        return np.array([t for t, _ in self.rows[(entity, component)]]) * 1e-9

    def values(self, entity: str, component: str) -> list:
        return [v for _, v in self.rows[(entity, component)]]

    def single(self, entity: str, component: str) -> np.ndarray:
        """One instance per row, as an array (n, ...)."""
        vals = self.values(entity, component)
        assert all(len(v) == 1 for v in vals)
        return np.array([v[0] for v in vals], dtype=float)


class DiagLog:
    """Hook keeping every period's controller Diagnostics and measured joint angles."""

    def __init__(self) -> None:
        self.diags: list = []
        self.q: list = []

    def before_period(self, k: int, t_s: float) -> None:
        pass

    def after_period(self, rec: PeriodRecord) -> None:
        self.diags.append(rec.step.diag)
        self.q.append(rec.plant.q_rad)


def _rotation(q_xyzw: np.ndarray) -> np.ndarray:
    x, y, z, w = q_xyzw
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.array([w, x, y, z]) / np.linalg.norm(q_xyzw))
    return R.reshape(3, 3)


@pytest.fixture(scope="module")
def volunteer():
    return Population(1, 1).volunteers[0]


@pytest.fixture(scope="module")
def vaf_spec(volunteer):
    return TrialSpec(ControllerConfig.preset("VAF"), volunteer, TASK, seed=7)


@pytest.fixture(scope="module")
def vaf_plain(vaf_spec):
    return run_trial(vaf_spec)


@pytest.fixture(scope="module")
def vaf_recorded(vaf_spec, tmp_path_factory):
    """(TrialResult, DiagLog, Recording) of the VAF trial recorded every period."""
    path = tmp_path_factory.mktemp("rrd") / "vaf.rrd"
    stream = rr.RecordingStream(APPLICATION_ID)
    stream.save(path, default_blueprint=blueprint())
    recorder, diags = RerunRecorder(stream, vaf_spec.controller, vaf_spec.task), DiagLog()
    result = run_trial(vaf_spec, (recorder, diags))
    recorder.write(result.outcome)
    stream.flush()
    stream.disconnect()
    return result, diags, Recording(path)


def test_recording_changes_no_result(vaf_plain, vaf_recorded):
    result = vaf_recorded[0]
    assert result.outcome == vaf_plain.outcome
    assert result.outcome.end == "released"
    for name, a, b in zip(result.log._fields, result.log, vaf_plain.log):
        assert np.array_equal(a, b), name


def test_every_body_pose_every_period_and_geoms_once(vaf_recorded):
    result, _, rec = vaf_recorded
    model = mujoco.MjModel.from_xml_path(str(SCENE_PATH))
    n = result.outcome.periods
    for b in robot_bodies(model):
        entity = f"world/robot/{model.body(b).name}"
        assert len(rec.values(entity, "Transform3D:translation")) == n
        np.testing.assert_allclose(rec.times_s(entity, "Transform3D:translation"), result.log.t_s, atol=1e-9)
        drawn = {mujoco.mjtGeom.mjGEOM_CAPSULE: "capsules", mujoco.mjtGeom.mjGEOM_CYLINDER: "cylinders"}
        for geom_type, name in drawn.items():
            expected = sum(
                1 for g in range(model.ngeom)
                if model.geom_bodyid[g] == b and model.geom_type[g] == geom_type and model.geom_group[g] in VISIBLE_GEOM_GROUPS
            )
            component = "Capsules3D:lengths" if name == "capsules" else "Cylinders3D:lengths"
            assert len(rec.static.get((f"{entity}/{name}", component), [])) == expected, (entity, name)
    assert len(rec.static[("world/scene/boxes", "Boxes3D:half_sizes")]) == 1  # the pedestal
    for static in ("world/task/goal_line", "world/task/start", "world/task/keepout", "info/controller_config"):
        assert static in rec.entities()
    for entity, _, _ in SERIES:
        assert len(rec.values(entity, "Scalars:scalars")) == n
    assert len(rec.values("world/hand/path", "LineStrips3D:strips")) == n - 1
    assert rec.values("log/outcome", "TextLog:text")[0][0].startswith("trial ended (released)")


def test_handle_pose_places_the_grip_where_mujoco_does(vaf_recorded):
    """The logged handle pose carries the grip site to MuJoCo's forward kinematics of the measured q
    (this checks the wxyz -> xyzw conversion); the force arrow starts at the logged grip position and
    is the hand force at scale."""
    result, log, rec = vaf_recorded
    model = mujoco.MjModel.from_xml_path(str(SCENE_PATH))
    data = mujoco.MjData(model)
    grip_id = model.site("grip").id
    expected = []
    for q in log.q:
        data.qpos[:6] = q
        mujoco.mj_kinematics(model, data)
        expected.append(data.site_xpos[grip_id].copy())
    t = rec.single("world/robot/handle", "Transform3D:translation")
    quat = rec.single("world/robot/handle", "Transform3D:quaternion")
    grip = np.array([ti + _rotation(qi) @ model.site_pos[grip_id] for ti, qi in zip(t, quat)])
    np.testing.assert_allclose(grip, expected, atol=2e-6)
    np.testing.assert_allclose(rec.single("world/hand/force", "Arrows3D:origins"), result.log.p_grip, atol=2e-6)
    vectors = rec.single("world/hand/force", "Arrows3D:vectors")
    np.testing.assert_allclose(vectors, result.log.f_hand * FORCE_SCALE_M_PER_N, atol=1e-6)
    np.testing.assert_allclose(rec.single("world/hand/intended", "Points3D:positions"), result.log.p_intended, atol=2e-6)


def test_damping_ellipse_has_the_controllers_axes(vaf_recorded, vaf_spec):
    """x axis of the logged ellipse = v1 of the Diagnostics; semi-axes d_min (d_back when c < 0) and
    d_max; and the operating point at d_xy lies on it (eq. 3.6: d = h(c))."""
    _, log, rec = vaf_recorded
    diags = log.diags
    vaf = vaf_spec.controller.vaf
    quats = rec.single("world/law/damping", "Ellipsoids3D:quaternions")
    half = rec.single("world/law/damping", "Ellipsoids3D:half_sizes")
    centers = rec.single("world/law/damping", "Ellipsoids3D:centers")
    points = rec.single("world/law/operating_point", "Points3D:positions")
    assert len(quats) == len(diags)
    np.testing.assert_allclose(centers, [d.p_world_grip for d in diags], atol=2e-6)
    assert any(d.law.c < 0 for d in diags) and any(d.law.c > 0.9 for d in diags)  # both half-ellipses are shown
    for q, h, c, p, d in zip(quats, half, centers, points, diags):
        R = _rotation(q)
        np.testing.assert_allclose(R[:, 0], d.law.v1, atol=2e-6)
        np.testing.assert_allclose(R[:, 2], (0, 0, 1), atol=2e-6)  # planar law: the ellipse is horizontal
        d_v1 = vaf.d_back_Ns_per_m if d.law.c < 0 else vaf.d_min_Ns_per_m
        scale = DAMPING_SCALE_M_PER_NS_PER_M
        np.testing.assert_allclose(h, (d_v1 * scale, vaf.d_max_Ns_per_m * scale, PLANAR_ELLIPSE_HALF_THICKNESS_M), rtol=1e-6)
        x = R.T @ (p - c)
        np.testing.assert_allclose(np.hypot(x[0] / h[0], x[1] / h[1]), 1.0, atol=1e-4)
    v1 = np.array([d.law.v1 for d in diags])
    np.testing.assert_allclose(rec.single("world/law/v1", "Arrows3D:vectors"), v1 * V1_ARROW_M, atol=1e-6)
    np.testing.assert_allclose(rec.single("plots/d_xy_Ns_per_m", "Scalars:scalars"), [d.law.d_xy_Ns_per_m for d in diags])
    codes = rec.single("plots/qp_status", "Scalars:scalars")
    np.testing.assert_array_equal(codes, [QP_STATUS_CODES[d.law.qp_status] for d in diags])


def test_min_curvature_path_runs_from_the_grip_to_the_goal(vaf_recorded):
    _, log, rec = vaf_recorded
    diags = log.diags
    paths = rec.values("world/law/min_curvature_path", "LineStrips3D:strips")
    away = [d for d in diags if d.law.qp_status != "at_goal"]
    assert 0 < len(paths) == len(away) < len(diags)  # none once v1 is frozen at the goal
    for strips, d in zip(paths, away):
        pts = np.array(strips[0])
        assert pts.shape == (PATH_SAMPLES, 3)
        np.testing.assert_allclose(pts[0], d.p_world_grip, atol=2e-6)
        np.testing.assert_allclose(pts[-1], (*TASK.p_goal_world[:2], d.p_world_grip[2]), atol=2e-6)
        assert math.dist(pts[0], pts[-1]) > EPS_M


def test_record_trial_every_k_constant_law(volunteer, tmp_path):
    spec = TrialSpec(ControllerConfig.preset("IAF-L"), volunteer, TASK, seed=3)
    path = tmp_path / "iaf.rrd"
    result = record_trial(spec, path, every_k=3)
    rec = Recording(path)
    n = math.ceil(result.outcome.periods / 3)
    t = rec.times_s("world/robot/link1", "Transform3D:translation")
    assert len(t) == n
    np.testing.assert_allclose(t, result.log.t_s[::3], atol=1e-9)
    np.testing.assert_allclose(rec.single("world/hand/force", "Arrows3D:origins"), result.log.p_grip[::3], atol=2e-6)
    half = rec.single("world/law/damping", "Ellipsoids3D:half_sizes")  # a circle of radius d = 100 N·s/m
    np.testing.assert_allclose(half[:, :2], 100.0 * DAMPING_SCALE_M_PER_NS_PER_M, rtol=1e-6)
    assert "world/law/v1" not in rec.entities()  # the constant law has no easy axis
    assert len(RrdReader(path).blueprints()) == 1  # opens on the recorder's layout


def test_every_k_must_be_a_positive_integer(vaf_spec):
    stream = rr.RecordingStream(APPLICATION_ID)
    for bad in (0, -1, 1.5, True):
        with pytest.raises(SimConfigError, match="every_k"):
            RerunRecorder(stream, vaf_spec.controller, vaf_spec.task, every_k=bad)


def test_rerun_quat_is_xyzw():
    np.testing.assert_array_equal(rerun_quat(np.array([1.0, 2.0, 3.0, 4.0])), [2.0, 3.0, 4.0, 1.0])
