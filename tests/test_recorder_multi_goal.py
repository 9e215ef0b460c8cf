"""The multi-goal law (controller/goal_inference.py) in the rerun recordings and the per-period Parquet logs.

One short multi-goal trial (two candidate goals; the operator heads to the first, the law does not know which) is
recorded with `record_trial`, with a per-period `LogRecorder` and a hook keeping every PeriodRecord beside it, and
read back with rerun's own reader (`RrdReader`): the candidate goals, the belief series, the belief points, the
commit events and the VAF's geometry toward the committed goal. A VAF trial on the same task is the control: its
recording and log hold none of it (and a log's `committed_goal` is -1 throughout).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import rerun as rr
from rerun.chunk import RrdReader

from controller.config import ControllerConfig
from experiments import logs
from human_model.population import Population
from human_model.task import Task
from sim.loop import PeriodRecord
from sim.recorder import (
    APPLICATION_ID,
    BELIEF_COLORS,
    BELIEF_ENTITY,
    BELIEF_RADIUS_M,
    BELIEF_SERIES_PREFIX,
    CANDIDATES_ENTITY,
    COMMITTED_COLOR,
    COMMITTED_EXTRA_RADIUS_M,
    COMMITTED_SERIES,
    GOAL_LINE_Z_M,
    PATH_SAMPLES,
    RerunRecorder,
    blueprint,
    merge_recordings,
    record_trial,
)
from sim.trial import TrialSpec
from test_recorder_debug import Periods, Recording  # the .rrd reader and the period hook of the recorder tests

GOALS = ((0.55, -0.05, 0.45), (0.25, 0.45, 0.45))
START = (0.10, -0.50, 0.45)
TASK = Task(p_start_world=START, p_goal_world=GOALS[0], time_limit_s=8.0)
SEED = 7
K = len(GOALS)


def _rgba(color: tuple[int, int, int]) -> int:
    """rerun's packed colour 0xRRGGBBAA of an opaque RGB."""
    r, g, b = color
    return (r << 24) | (g << 16) | (b << 8) | 0xFF


def _blueprint_queries(path) -> list[str]:
    """Every view's contents queries in the file's one blueprint."""
    reader = RrdReader(path)
    (store,) = reader.blueprints()
    queries: list[str] = []
    for chunk in reader.stream(store=store):
        batch = chunk.to_record_batch()
        if "ViewContents:query" in batch.schema.names:
            for q in batch.column("ViewContents:query").to_pylist()[-1:]:
                queries.extend(q or ())
    return queries


@pytest.fixture(scope="module")
def volunteer():
    return Population(1, 7).volunteers[0]


@pytest.fixture(scope="module")
def mg(volunteer, tmp_path_factory):
    """(TrialResult, PeriodRecords, Recording, TrialLog, .rrd path) of the multi-goal trial, recorded every period."""
    out = tmp_path_factory.mktemp("mg")
    spec = TrialSpec(ControllerConfig.multi_goal(GOALS), volunteer, TASK, SEED)
    periods, log = Periods(), logs.LogRecorder()
    result = record_trial(spec, out / "mg.rrd", hooks=(periods, log))
    logs.write(out / "mg.parquet", log, {"technique": "MG-VAF", "seed": SEED, "end": result.outcome.end})
    return result, periods.recs, Recording(out / "mg.rrd"), logs.read(out / "mg.parquet"), out / "mg.rrd"


@pytest.fixture(scope="module")
def vaf(volunteer, tmp_path_factory):
    """(TrialResult, Recording, TrialLog, .rrd path) of the VAF trial on the same task, recorded every 5th period."""
    out = tmp_path_factory.mktemp("vaf")
    spec = TrialSpec(ControllerConfig.preset("VAF"), volunteer, TASK, SEED)
    log = logs.LogRecorder()
    result = record_trial(spec, out / "vaf.rrd", every_k=5, hooks=(log,))
    logs.write(out / "vaf.parquet", log, {"technique": "VAF", "seed": SEED, "end": result.outcome.end})
    return result, Recording(out / "vaf.rrd"), logs.read(out / "vaf.parquet"), out / "vaf.rrd"


# --- the recording ---------------------------------------------------------------------------------------------


def test_the_candidate_goals_are_static_vertical_lines(mg):
    rec = mg[2]
    for i, g in enumerate(GOALS):
        entity = f"{CANDIDATES_ENTITY}/g{i}"
        (strip,) = rec.static[(entity, "LineStrips3D:strips")]
        np.testing.assert_allclose(strip, [(g[0], g[1], GOAL_LINE_Z_M[0]), (g[0], g[1], GOAL_LINE_Z_M[1])], atol=1e-6)
        assert rec.static[(entity, "LineStrips3D:labels")] == [f"g{i}"]
        assert not rec.rows[(entity, "LineStrips3D:strips")]  # static only
    assert f"{CANDIDATES_ENTITY}/g{K}" not in rec.entities()


def test_the_belief_series_are_the_laws_belief_and_sum_to_one(mg):
    result, recs, rec, log, _ = mg
    n = result.outcome.periods
    belief = np.column_stack([rec.scalar(f"{BELIEF_SERIES_PREFIX}/g{i}") for i in range(K)])
    assert belief.shape == (n, K)
    for i in range(K):
        np.testing.assert_allclose(rec.times_s(f"{BELIEF_SERIES_PREFIX}/g{i}"), log.column("t_s"), atol=1e-9)
    assert np.all((belief >= 0.0) & (belief <= 1.0))
    np.testing.assert_allclose(belief.sum(axis=1), 1.0, atol=1e-9)
    np.testing.assert_allclose(belief, [r.step.diag.law.goal_belief for r in recs], rtol=0, atol=1e-12)
    np.testing.assert_allclose(belief, log.belief(), rtol=0, atol=1e-12)  # the recording and the log agree
    committed = rec.scalar(COMMITTED_SERIES)
    np.testing.assert_array_equal(committed, log.column("committed_goal"))
    assert committed[0] == -1.0 and committed[-1] == 0.0  # free at first, then committed to the operator's goal
    assert (f"{BELIEF_SERIES_PREFIX}/g0", "SeriesLines:names") in rec.static


def test_a_commit_event_at_the_period_the_log_shows_the_commitment(mg):
    _, _, rec, log, _ = mg
    committed, t = log.column("committed_goal"), log.column("t_s")
    assert committed.dtype.kind == "i" and (committed >= 0).any()
    expected = []
    for k in range(len(committed)):
        before = committed[k - 1] if k else -1
        if committed[k] != before:
            if before >= 0:
                expected.append((t[k], f"de-committed from goal {before}"))
            if committed[k] >= 0:
                expected.append((t[k], f"committed to goal {committed[k]}"))
    events = rec.texts("log/goal_inference")
    assert len(events) == len(expected) >= 1
    for (t_ev, text, _), (t_k, start) in zip(events, expected):
        assert t_ev == pytest.approx(t_k, abs=1e-9) and text.startswith(start), (t_ev, text)
    k = int(np.argmax(committed >= 0))
    assert events[0][1] == f"committed to goal 0 (belief {log.column('belief_g0')[k]:.3f})" and events[0][2] == "INFO"


def test_the_belief_points_are_coloured_and_sized_by_belief_with_the_committed_goal_highlighted(mg):
    _, _, rec, log, _ = mg
    positions = rec.values(BELIEF_ENTITY, "Points3D:positions")
    colors = rec.values(BELIEF_ENTITY, "Points3D:colors")
    radii = rec.values(BELIEF_ENTITY, "Points3D:radii")
    belief, committed = log.belief(), log.column("committed_goal")
    assert len(positions) == len(colors) == len(radii) == len(log)
    np.testing.assert_allclose(rec.times_s(BELIEF_ENTITY, "Points3D:positions"), log.column("t_s"), atol=1e-9)
    at = np.array([(g[0], g[1], START[2]) for g in GOALS])
    for k in range(0, len(log), 25):
        np.testing.assert_allclose(positions[k], at, atol=1e-6)  # K points per row, at the goals, at the start's height
        on = np.arange(K) == committed[k]
        r = BELIEF_RADIUS_M[0] + (BELIEF_RADIUS_M[1] - BELIEF_RADIUS_M[0]) * belief[k] + COMMITTED_EXTRA_RADIUS_M * on
        np.testing.assert_allclose(radii[k], r, rtol=1e-6)
        for i in range(K):  # grey at belief 0 to red at belief 1; the committed goal gold
            lo, hi = np.array(BELIEF_COLORS[0]), np.array(BELIEF_COLORS[1])
            expected = COMMITTED_COLOR if on[i] else tuple(int(c) for c in np.round(lo + (hi - lo) * belief[k][i]))
            assert colors[k][i] == _rgba(expected), (k, i)


def test_the_vaf_geometry_goes_to_the_committed_goal_and_is_absent_while_free(mg):
    _, recs, rec, log, _ = mg
    t, committed = log.column("t_s"), log.column("committed_goal")
    t_v1 = rec.times_s("world/law/v1", "Arrows3D:vectors")
    np.testing.assert_allclose(t_v1, t[committed >= 0], atol=1e-9)  # no axis while free
    paths = rec.values("world/law/min_curvature_path", "LineStrips3D:strips")
    on_way = [(r, int(c)) for r, c in zip(recs, committed) if c >= 0 and r.step.diag.law.qp_status != "at_goal"]
    assert 0 < len(paths) == len(on_way)
    for strips, (r, c) in zip(paths, on_way):
        pts = np.array(strips[0])
        assert pts.shape == (PATH_SAMPLES, 3)
        p = r.step.diag.p_world_grip
        np.testing.assert_allclose(pts[0], p, atol=2e-6)
        np.testing.assert_allclose(pts[-1], (GOALS[c][0], GOALS[c][1], p[2]), atol=2e-6)
    assert ("world/law/min_curvature_path", "LineStrips3D:radii") in rec.static  # the VAF's styles


def test_a_de_commitment_is_an_event_too(mg, tmp_path):
    """The trial's periods replayed into a new recorder, with the law free again for a while after committing."""
    _, recs, _, log, _ = mg
    committed = log.column("committed_goal")
    k0 = int(np.argmax(committed >= 0))
    k1, k2 = k0 + 50, k0 + 100
    assert committed[k2] >= 0

    def free(r: PeriodRecord) -> PeriodRecord:
        law = r.step.diag.law._replace(committed_goal=-1, commit_time_s=math.nan)
        return r._replace(step=r.step._replace(diag=r.step.diag._replace(law=law)))

    path = tmp_path / "replay.rrd"
    stream = rr.RecordingStream(APPLICATION_ID)
    stream.save(path, default_blueprint=blueprint(multi_goal=True))
    recorder = RerunRecorder(stream, ControllerConfig.multi_goal(GOALS), TASK)
    for k, r in enumerate(recs[: k2 + 10]):
        recorder.before_period(k, r.t_s)
        recorder.after_period(free(r) if k1 <= k < k2 else r)
    recorder.write()
    stream.flush()
    stream.disconnect()
    events = Recording(path).texts("log/goal_inference")
    t = log.column("t_s")
    assert [(round(e[0], 6), e[1].split(" (")[0], e[2]) for e in events] == [
        (round(t[k0], 6), "committed to goal 0", "INFO"),
        (round(t[k1], 6), "de-committed from goal 0", "WARN"),
        (round(t[k2], 6), "committed to goal 0", "INFO"),
    ]


def test_the_blueprint_shows_the_belief_only_for_a_multi_goal_recording(mg, vaf, tmp_path):
    queries = _blueprint_queries(mg[4])
    assert f"/{BELIEF_SERIES_PREFIX}/**" in queries and f"/{COMMITTED_SERIES}/**" in queries
    plain = _blueprint_queries(vaf[3])
    assert not any(q.startswith(f"/{BELIEF_SERIES_PREFIX}") or q.startswith(f"/{COMMITTED_SERIES}") for q in plain)
    merged = tmp_path / "both.rrd"
    prefixes, _ = merge_recordings([mg[4], vaf[3]], merged)
    both = _blueprint_queries(merged)
    assert f"{prefixes[0]}/{BELIEF_SERIES_PREFIX}/**" in both
    assert not any(q.startswith(f"{prefixes[1]}/law/belief") for q in both)


def test_a_vaf_recording_has_no_goal_inference(vaf):
    rec = vaf[1]
    for entity in rec.entities():
        assert not entity.startswith((CANDIDATES_ENTITY, BELIEF_ENTITY, BELIEF_SERIES_PREFIX, COMMITTED_SERIES,
                                      "log/goal_inference")), entity
    assert "world/task/goal_line" in rec.entities() and "world/law/min_curvature_path" in rec.entities()


# --- the Parquet log -----------------------------------------------------------------------------------------------


def test_a_multi_goal_log_has_belief_columns_summing_to_one_and_the_committed_goal(mg):
    result, recs, _, log, _ = mg
    names = tuple(log.table.schema.names)
    assert names == (*logs.COLUMNS, *logs.belief_columns(K)) == (*logs.COLUMNS, "belief_g0", "belief_g1")
    assert len(log) == result.outcome.periods
    b = np.column_stack([log.column(f"belief_g{i}") for i in range(K)])
    np.testing.assert_array_equal(b, log.belief())
    assert np.all((b >= 0.0) & (b <= 1.0))
    np.testing.assert_allclose(b.sum(axis=1), 1.0, atol=1e-9)
    committed = log.column("committed_goal")
    assert committed.dtype.kind == "i" and set(committed.tolist()) <= {-1, 0, 1} and committed[-1] == 0
    np.testing.assert_array_equal(committed, [r.step.diag.law.committed_goal for r in recs])
    field = log.table.schema.field("belief_g1")
    assert field.metadata[b"unit"] == b"-" and b"goal 1 of 2" in field.metadata[b"meaning"]


def test_a_vaf_log_has_committed_goal_minus_one_and_no_belief_columns(vaf):
    log = vaf[2]
    assert tuple(log.table.schema.names) == logs.COLUMNS
    assert not any(c.startswith(logs.BELIEF_PREFIX) for c in log.table.column_names)
    assert np.all(log.column("committed_goal") == -1) and log.column("committed_goal").dtype.kind == "i"
    assert log.belief().shape == (len(log), 0)


def test_the_schema_documents_the_committed_goal_and_the_belief_group():
    assert "committed_goal" in logs.COLUMNS and not any("belief" in c for c in logs.COLUMNS)
    text = logs.schema_markdown()
    assert "| `committed_goal` | - |" in text and "| `belief_g<i>` | - |" in text
