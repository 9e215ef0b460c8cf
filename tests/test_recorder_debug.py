"""What a controller engineer debugs from, read back from the recordings with rerun's own reader.

Per period: the raw FT wrench, the filtered force, m, d, c, s̄, v1, the QP, v_ref, the limit flags and
faults, and the joint angles, references and speeds, each equal to what the closed loop's PeriodRecord
held; events (faults, limits, QP active set) as text log lines at the periods they happened; a blueprint
with one tab per controller stage whose views show every series. Live: `vaf record --connect` against a
rerun gRPC server started here (`rerun --port P --save FILE`: it saves what it receives, no window), and
`--spawn` under a virtual display when Xvfb is installed. Side by side: `vaf view A.rrd B.rrd` merges the
recordings under their own prefixes.

The short trial is tests/test_recorder.py's: VAF, start 0.3 m from the goal in front of the column.
"""

from __future__ import annotations

import dataclasses
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
import rerun as rr
from rerun.chunk import RrdReader

from controller.config import ControllerConfig
from controller.types import Fault, fault_names
from experiments.cli.view import rerun_binary
from human_model.population import Population
from human_model.task import Task
from sim.errors import SimConfigError
from sim.fault_injection import FaultSpec
from sim.interactive import InteractiveSession, session_recorder
from sim.loop import PeriodRecord
from sim.recorder import (
    APPLICATION_ID,
    FORCE_SCALE_M_PER_N,
    JOINT_REFS_STATUS_CODES,
    LIMIT_FLAGS,
    QP_STATUS_CODES,
    SCALAR_SERIES,
    STAGES,
    RerunRecorder,
    blueprint,
    close_stream,
    merge_recordings,
    open_stream,
    record_trial,
    viewer_url,
)
from sim.trial import SimConfig, TrialSpec, run_trial

TASK = Task(p_start_world=(0.45, -0.25, 0.45), p_goal_world=(0.45, 0.05, 0.45), keepout_radius_m=0.25, time_limit_s=8.0)
# a NaN wrench (sensor_nonfinite), then a dropout (sensor_stale after 50 ms), then an axis-QP failure
FAULTS = (FaultSpec("nan", start_s=0.4, duration_s=0.06), FaultSpec("dropout", start_s=0.8, duration_s=0.12),
          FaultSpec("axis_qp_failure", start_s=1.2, duration_s=0.05))
RERUN = Path(rerun_binary() or "rerun")  # the native viewer: a signal to this process reaches the server itself
T_S = 0.004
# a file the server saved has no footer (it streams); RrdReader.stream() reads it and says so
pytestmark = pytest.mark.filterwarnings("ignore:RRD file has no footer")


class Recording:
    """The rows of an .rrd, per entity and component: temporal ones sorted by "sim_time", static ones.

    Reads with `RrdReader.stream()`, which also takes a file without a footer (what a server saves)."""

    def __init__(self, path) -> None:
        self.rows: dict[tuple[str, str], list[tuple[int, object]]] = defaultdict(list)
        self.static: dict[tuple[str, str], object] = {}
        for chunk in RrdReader(path).stream():
            batch = chunk.to_record_batch()
            entity = chunk.entity_path.lstrip("/")
            components = [n for n in batch.schema.names if ":" in n]
            if chunk.is_static:
                for name in components:
                    self.static[(entity, name)] = batch.column(name).to_pylist()[-1]
                continue
            if "sim_time" not in batch.schema.names:
                continue
            t_ns = batch.column("sim_time").cast(pa.int64()).to_numpy()
            for name in components:
                self.rows[(entity, name)].extend(zip(t_ns.tolist(), batch.column(name).to_pylist()))
        for rows in self.rows.values():
            rows.sort(key=lambda r: r[0])

    def entities(self) -> set[str]:
        return {e for e, _ in self.rows} | {e for e, _ in self.static}

    def times_s(self, entity: str, component: str = "Scalars:scalars") -> np.ndarray:
        return np.array([t for t, _ in self.rows[(entity, component)]]) * 1e-9

    def values(self, entity: str, component: str) -> list:
        return [v for _, v in self.rows[(entity, component)]]

    def scalar(self, entity: str) -> np.ndarray:
        values = self.values(entity, "Scalars:scalars")
        assert all(len(v) == 1 for v in values), entity
        return np.array([v[0] for v in values], dtype=float)

    def texts(self, entity: str) -> list[tuple[float, str, str]]:
        """(t [s], text, level) of a text log."""
        texts = self.rows[(entity, "TextLog:text")]
        levels = [v for _, v in self.rows[(entity, "TextLog:level")]]
        return [(t * 1e-9, v[0], lv[0]) for (t, v), lv in zip(texts, levels)]


class Periods:
    """Hook keeping every PeriodRecord of the trial (not the hands-off check's)."""

    def __init__(self) -> None:
        self.recs: list[PeriodRecord] = []

    def before_period(self, k: int, t_s: float) -> None:
        pass

    def after_period(self, rec: PeriodRecord) -> None:
        self.recs.append(rec)


def _record(spec: TrialSpec, path: Path, every_k: int = 1) -> tuple:
    stream = rr.RecordingStream(APPLICATION_ID)
    stream.save(path, default_blueprint=blueprint())
    recorder, periods = RerunRecorder(stream, spec.controller, spec.task, every_k), Periods()
    result = run_trial(spec, (recorder, periods))
    recorder.write(result.outcome)
    stream.flush()
    stream.disconnect()
    return result, periods.recs, Recording(path)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_listening(port: int, proc: subprocess.Popen, timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.5):
                return
        except OSError:
            assert proc.poll() is None, f"the server exited with {proc.returncode}"
            assert time.monotonic() < deadline, f"nothing listened on port {port} within {timeout_s} s"
            time.sleep(0.1)


def _stop(proc: subprocess.Popen, sig: int = signal.SIGINT) -> None:
    """End a process this test started, by its id; a SIGINT lets `rerun --save` finish its file."""
    if proc.poll() is None:
        os.kill(proc.pid, sig)
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait(timeout=15)


@pytest.fixture
def grpc_server(tmp_path):
    """A headless rerun gRPC server on a free local port saving what it receives: (url, saved file, stop)."""
    if not RERUN.is_file():
        pytest.skip("the rerun executable of rerun-sdk is not installed")
    port, saved = _free_port(), tmp_path / "received.rrd"
    proc = subprocess.Popen([str(RERUN), "--port", str(port), "--bind", "127.0.0.1", "--save", str(saved)],
                            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        _wait_listening(port, proc)
        yield f"rerun+http://127.0.0.1:{port}/proxy", saved, lambda: _stop(proc)
    finally:
        _stop(proc)


@pytest.fixture(scope="module")
def volunteer():
    return Population(1, 1).volunteers[0]


@pytest.fixture(scope="module")
def vaf_spec(volunteer):
    return TrialSpec(ControllerConfig.preset("VAF"), volunteer, TASK, seed=7)


@pytest.fixture(scope="module")
def vaf(vaf_spec, tmp_path_factory):
    """(TrialResult, PeriodRecords, Recording) of the short VAF trial recorded every period."""
    return _record(vaf_spec, tmp_path_factory.mktemp("rrd") / "vaf.rrd")


@pytest.fixture(scope="module")
def faulty(volunteer, tmp_path_factory):
    """The same trial with FAULTS injected, the speed cap lowered to 0.1 m/s and the axis QP's column widened to
    0.46 m (the path passes 0.45 m from the axis), recorded every 3rd period."""
    cfg = ControllerConfig.preset("VAF")
    cfg = dataclasses.replace(cfg, safety=dataclasses.replace(cfg.safety, speed_max_m_s=0.1),
                              qp=dataclasses.replace(cfg.qp, column_radius_m=0.46))
    spec = TrialSpec(cfg, volunteer, TASK, seed=7, sim=SimConfig(faults=FAULTS))
    return _record(spec, tmp_path_factory.mktemp("rrd") / "faulty.rrd", every_k=3)


# --- 1. every quantity, every period, equal to the loop's -------------------------------------------------


# the axis QP's solve time is nan (not logged) where the compiled period solved it: it does not time the QP inside
QP_TIME = "law/qp_solve_us"


def test_every_series_has_one_sample_per_period_on_the_loops_clock(vaf):
    result, recs, rec = vaf
    assert result.outcome.end == "released" and len(recs) == result.outcome.periods
    timed = np.array([math.isfinite(r.step.diag.law.qp_solve_us) for r in recs])
    for entity, _, _ in SCALAR_SERIES:
        where = timed if entity == QP_TIME else np.ones(len(recs), bool)
        assert len(rec.scalar(entity)) == where.sum(), entity
        np.testing.assert_allclose(rec.times_s(entity), result.log.t_s[where], atol=1e-9, err_msg=entity)
        style = rec.static[(entity, "SeriesLines:names")]
        assert style and style[0], entity  # named in the legend


def test_force_preprocessing_raw_wrench_and_filtered_force(vaf):
    _, recs, rec = vaf
    w = np.array([r.w_sensor for r in recs])
    for i, a in enumerate("xyz"):
        np.testing.assert_array_equal(rec.scalar(f"force/raw_sensor_N/f{a}"), w[:, i])
        np.testing.assert_array_equal(rec.scalar(f"force/raw_sensor_Nm/t{a}"), w[:, 3 + i])
        np.testing.assert_array_equal(rec.scalar(f"force/f_world_N/{a}"), [r.step.diag.f_world_N[i] for r in recs])
        np.testing.assert_array_equal(rec.scalar(f"force/hand_world_N/{a}"), [r.operator.force_world_N[i] for r in recs])
    age_ms = rec.scalar("force/sample_age_ms")
    np.testing.assert_allclose(age_ms, [(r.t_s - r.t_sample_s) * 1e3 for r in recs], atol=1e-9)
    assert 0.0 <= age_ms.min() and age_ms.max() < 10.0  # the FT300 samples faster than the 4 ms period
    # plausible: the filtered force follows the operator's push (the raw one carries the handle's weight too)
    f_filtered = np.array([r.step.diag.f_world_N for r in recs])
    f_hand = np.array([r.operator.force_world_N for r in recs])
    pushing = np.linalg.norm(f_hand, axis=1) > 5.0
    assert pushing.sum() > 100
    err = np.linalg.norm(f_filtered[pushing] - f_hand[pushing], axis=1) / np.linalg.norm(f_hand[pushing], axis=1)
    assert np.median(err) < 0.15
    assert np.ptp(w[:, :3], axis=0).max() > 5.0  # the raw wrench moves with the push


def test_law_series_are_the_laws_report(vaf):
    _, recs, rec = vaf
    laws = [r.step.diag.law for r in recs]
    np.testing.assert_array_equal(rec.scalar("plots/m_xy_kg"), [law.m_xy_kg for law in laws])
    np.testing.assert_array_equal(rec.scalar("plots/d_xy_Ns_per_m"), [law.d_xy_Ns_per_m for law in laws])
    np.testing.assert_array_equal(rec.scalar("law/m_z_kg"), [law.m_z_kg for law in laws])
    np.testing.assert_array_equal(rec.scalar("law/d_z_Ns_per_m"), [law.d_z_Ns_per_m for law in laws])
    np.testing.assert_array_equal(rec.scalar("law/c"), [law.c for law in laws])
    np.testing.assert_array_equal(rec.scalar("law/s_bar"), [law.s_bar for law in laws])
    v1 = np.array([rec.scalar(f"law/v1/{a}") for a in "xyz"]).T
    np.testing.assert_array_equal(v1, [law.v1 for law in laws])
    np.testing.assert_allclose(np.linalg.norm(v1, axis=1), 1.0, atol=1e-9)  # a unit axis
    np.testing.assert_array_equal(rec.scalar("plots/qp_status"), [QP_STATUS_CODES[law.qp_status] for law in laws])
    np.testing.assert_array_equal(rec.scalar(QP_TIME), [law.qp_solve_us for law in laws if math.isfinite(law.qp_solve_us)])
    np.testing.assert_array_equal(rec.scalar("law/qp_active_count"), [len(law.qp_active) for law in laws])
    assert np.all(rec.scalar("law/c") <= 1.0 + 1e-12) and np.all(rec.scalar("law/c") >= -1.0 - 1e-12)
    solve = rec.scalar(QP_TIME)
    assert not (solve > 0).any() or np.median(solve[solve > 0]) < 5000.0  # microseconds, not seconds


def test_filter_and_operator_series(vaf):
    _, recs, rec = vaf
    v_ref = np.array([r.step.diag.v_ref_m_s for r in recs])
    for i, a in enumerate("xyz"):
        np.testing.assert_array_equal(rec.scalar(f"filter/v_ref_m_s/{a}"), v_ref[:, i])
        np.testing.assert_array_equal(rec.scalar(f"filter/v_grip_m_s/{a}"), [r.plant.v_world_grip[i] for r in recs])
    np.testing.assert_allclose(rec.scalar("filter/v_ref_speed_m_s"), np.linalg.norm(v_ref, axis=1), atol=1e-12)
    np.testing.assert_array_equal(rec.scalar("operator/v_planned_m_s"), [r.operator.diag.v_planned_m_s for r in recs])
    speed = rec.scalar("plots/grip_speed_m_s")
    assert 0.05 < speed.max() < 1.0  # plausible hand-guiding speeds [m/s]


def test_joint_space_series_are_the_plants_state_and_the_commands(vaf):
    _, recs, rec = vaf
    for j in range(6):
        name = f"j{j + 1}"
        np.testing.assert_array_equal(rec.scalar(f"joints/q_rad/{name}"), [r.plant.q_rad[j] for r in recs])
        np.testing.assert_array_equal(rec.scalar(f"joints/qd_rad_s/{name}"), [r.plant.qd_rad_s[j] for r in recs])
        np.testing.assert_array_equal(rec.scalar(f"joints/q_ref_rad/{name}"), [r.step.command.q_ref_rad[j] for r in recs])
        np.testing.assert_array_equal(rec.scalar(f"joints/qd_ref_rad_s/{name}"),
                                      [r.step.command.qd_ref_rad_s[j] for r in recs])
    q = np.array([rec.scalar(f"joints/q_rad/j{j}") for j in range(1, 7)]).T
    q_ref = np.array([rec.scalar(f"joints/q_ref_rad/j{j}") for j in range(1, 7)]).T
    assert np.abs(q).max() < math.pi  # radians
    assert np.abs(q_ref - q).max() < 0.05  # the axes follow their references
    assert np.ptp(q, axis=0).max() > 0.1  # the arm moved


def test_safety_flags_and_events_of_a_clean_trial(vaf):
    _, recs, rec = vaf
    for flag in LIMIT_FLAGS:
        np.testing.assert_array_equal(rec.scalar(f"safety/{flag}"), [float(getattr(r.step.diag.limits, flag)) for r in recs])
    np.testing.assert_array_equal(rec.scalar("safety/holding"), [float(r.step.diag.holding) for r in recs])
    np.testing.assert_array_equal(rec.scalar("safety/faults"), [int(r.step.diag.faults) for r in recs])
    np.testing.assert_array_equal(rec.scalar("safety/joint_refs_status"),
                                  [JOINT_REFS_STATUS_CODES[r.step.diag.limits.joint_refs_status] for r in recs])
    assert not rec.rows[("log/faults", "TextLog:text")]  # no fault in a clean trial
    _check_qp_active_lines(recs, rec)
    phases = [text for _, text, _ in rec.texts("log/operator_phase")]
    assert phases[0] == "operator phase: transport" and phases[-1] == "operator phase: released"


def _check_qp_active_lines(recs: list[PeriodRecord], rec: Recording) -> int:
    """The QP's active set as text at each period it changed; returns the number of changes."""
    active = [(round(r.t_s - recs[0].t_s, 6), tuple(r.step.diag.law.qp_active))
              for prev, r in zip([None, *recs], recs)
              if tuple(r.step.diag.law.qp_active) != (tuple(prev.step.diag.law.qp_active) if prev else ())]
    lines = rec.texts("log/qp_active")
    assert len(lines) == len(active)
    for (t, text, level), (t_change, names) in zip(lines, active):
        assert round(t, 6) == t_change
        assert text == f"QP active constraints: {', '.join(names) or 'none'}" and level == "DEBUG"
    return len(active)


def test_fault_events_name_the_faults_at_the_periods_they_change(faulty):
    result, recs, rec = faulty
    n = len(recs)
    assert len(rec.scalar("safety/faults")) == math.ceil(n / 3)  # decimated series ...
    np.testing.assert_array_equal(rec.scalar("safety/faults"), [int(r.step.diag.faults) for r in recs[::3]])
    t0 = recs[0].t_s
    expected = []  # ... but every period's events
    for prev, r in zip([None, *recs], recs):
        before = prev.step.diag.faults if prev is not None else Fault.NONE
        if r.step.diag.faults != before:
            expected.append((round(r.t_s - t0, 6), fault_names(r.step.diag.faults), fault_names(before)))
    lines = rec.texts("log/faults")
    assert len(lines) == len(expected) >= 4  # two faults, each raised and cleared
    seen = set()
    for (t, text, level), (t_change, names, before) in zip(lines, expected):
        assert round(t, 6) == t_change
        if names:
            assert level == "ERROR" and text.startswith(f"faults: {names.replace('|', ', ')}")
            seen |= set(names.split("|"))
        else:
            assert level == "INFO" and text == f"faults cleared (were: {before.replace('|', ', ')})"
    assert {"sensor_nonfinite", "sensor_stale"} <= seen
    holds = [text for _, text, _ in rec.texts("log/hold")]
    assert holds[:2] == ["hold started", "hold ended"]
    statuses = [(text, level) for _, text, level in rec.texts("log/qp_status")]
    assert ("QP status: fallback_solver_failed", "WARN") in statuses
    assert rec.texts("log/outcome")[0][1].startswith("trial ended")
    # a limit-start line at each period where a flag went from off to on (the lowered speed cap acts)
    starts = [(round(r.t_s - t0, 6), f"limit acting: {flag}") for flag in LIMIT_FLAGS
              for prev, r in zip([None, *recs], recs)
              if getattr(r.step.diag.limits, flag) and not (prev is not None and getattr(prev.step.diag.limits, flag))]
    assert any(text == "limit acting: speed_capped" for _, text in starts)
    assert sorted((round(t, 6), text) for t, text, _ in rec.texts("log/limits")) == sorted(starts)
    assert _check_qp_active_lines(recs, rec) >= 2  # the widened column becomes active, then not
    np.testing.assert_array_equal(rec.scalar("law/qp_active_count"), [len(r.step.diag.law.qp_active) for r in recs[::3]])
    capped = rec.scalar("safety/speed_capped")
    np.testing.assert_array_equal(capped, [float(r.step.diag.limits.speed_capped) for r in recs[::3]])
    assert capped.any()


# --- the blueprint: one tab per stage, every series shown ------------------------------------------------------


def _blueprint_views(path) -> tuple[set[str], list[list[str]]]:
    """(display names of views and containers, each view's contents queries) of the file's one blueprint."""
    reader = RrdReader(path)
    (store,) = reader.blueprints()
    names, queries = set(), []
    for chunk in reader.stream(store=store):
        batch = chunk.to_record_batch()
        for column in ("ContainerBlueprint:display_name", "ViewBlueprint:display_name"):
            if column in batch.schema.names:
                names |= {v[0] for v in batch.column(column).to_pylist() if v}
        if "ViewContents:query" in batch.schema.names:
            queries.extend(batch.column("ViewContents:query").to_pylist()[-1:])
    return names, queries


def _shown(entity: str, queries: list[list[str]]) -> bool:
    path = "/" + entity
    return any(q == path or (q.endswith("/**") and (path + "/").startswith(q[:-2])) for view in queries for q in view)


def test_blueprint_has_a_tab_per_stage_and_shows_every_series(tmp_path, vaf_spec):
    path = tmp_path / "r.rrd"
    record_trial(vaf_spec, path, every_k=10)
    names, queries = _blueprint_views(path)
    assert set(STAGES) <= names and "Cell" in names and "Events" in names
    for entity, _, _ in SCALAR_SERIES:
        assert _shown(entity, queries), entity
    recorded = Recording(path).entities()
    for view in queries:
        for q in view:
            if q.startswith("/") and not q.startswith("/log/"):  # every query shows something recorded (events: if any)
                stem = q.removesuffix("/**").lstrip("/")
                assert any(e == stem or e.startswith(stem + "/") for e in recorded), q


def test_batch_s_must_be_a_positive_duration(vaf_spec):
    stream = rr.RecordingStream(APPLICATION_ID)
    for bad in (0, -0.1, math.inf, math.nan, True, "0.1"):
        with pytest.raises(SimConfigError, match="batch_s"):
            RerunRecorder(stream, vaf_spec.controller, vaf_spec.task, batch_s=bad)


def test_blueprint_refuses_bad_prefixes():
    with pytest.raises(SimConfigError, match="'a b'"):
        blueprint(prefixes=("a b",))
    with pytest.raises(SimConfigError, match="labels"):
        blueprint(prefixes=("/a", "/b"), labels=("only one",))


# --- 2. live streaming ---------------------------------------------------------------------------------------


def test_viewer_url_takes_rerun_addresses_and_names_bad_ones():
    assert viewer_url("rerun+http://127.0.0.1:9876/proxy") == "rerun+http://127.0.0.1:9876/proxy"
    assert viewer_url("9877") == "rerun+http://127.0.0.1:9877/proxy"
    assert viewer_url("viewer.local:9000") == "rerun+http://viewer.local:9000/proxy"
    assert viewer_url("rerun+https://example.org/proxy") == "rerun+https://example.org/proxy"
    for bad, why in [("http://127.0.0.1:9876/proxy", "scheme 'http'"), ("rerun+http://127.0.0.1/proxy", "needs a port"),
                     ("rerun+http://127.0.0.1:9876/", "must end in /proxy"), ("rerun+http://h:99999/proxy", "not valid"),
                     ("nonsense", "scheme ''")]:
        with pytest.raises(SimConfigError, match=why) as exc:
            viewer_url(bad)
        assert repr(bad) in str(exc.value)


def test_record_trial_streams_to_a_server_with_the_same_data_as_the_file(grpc_server, vaf_spec, tmp_path):
    url, saved, stop = grpc_server
    path = tmp_path / "also.rrd"
    result = record_trial(vaf_spec, path, every_k=2, name="live test", urls=[url])
    stop()  # the server finishes its file
    got, ref = Recording(saved), Recording(path)
    n = math.ceil(result.outcome.periods / 2)
    for entity, _, _ in SCALAR_SERIES:
        assert len(got.scalar(entity)) == (n if entity != QP_TIME else len(ref.scalar(entity))), entity
        np.testing.assert_array_equal(got.scalar(entity), ref.scalar(entity), err_msg=entity)
    assert len(got.rows[("world/hand/path", "LineStrips3D:strips")]) == n - 1  # one path across the batches
    assert got.texts("log/outcome")[0][1].startswith("trial ended (released)")
    assert got.entities() == ref.entities()


def test_vaf_record_connect_streams_a_campaign_trial_to_the_server(grpc_server, run_cli, tmp_path):
    url, saved, stop = grpc_server
    code, out, err = run_cli(["record", "--technique", "IAF-L", "--every-k", "25", "--connect", url])
    assert code == 0, err
    assert url in out and "open it with" not in out  # no file
    stop()
    got = Recording(saved)
    periods = int(out.split(" periods)")[0].rsplit("(", 1)[1])
    assert len(got.scalar("joints/q_ref_rad/j3")) == math.ceil(periods / 25)
    assert len(got.scalar("force/f_world_N/y")) == math.ceil(periods / 25)
    (store,) = RrdReader(saved).recordings()
    assert store.application_id == APPLICATION_ID


@pytest.mark.parametrize(("argv", "names"), [
    (["--connect", "http://127.0.0.1:9876/proxy"], ["--connect", "'http://127.0.0.1:9876/proxy'", "scheme 'http'"]),
    (["--connect", "rerun+http://127.0.0.1:9876/viewer"], ["'rerun+http://127.0.0.1:9876/viewer'", "/proxy"]),
    (["--spawn", "80"], ["--spawn", "80", "1024 to 65535"]),
    ([], ["--out FILE.rrd", "--spawn", "--connect"]),
])
def test_record_refuses_bad_live_arguments_in_one_line(run_cli, in_tmp, argv, names):
    code, _, err = run_cli(["record", "--technique", "VAF", *argv])
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    for name in names:
        assert name in err, (name, err)


def test_record_connect_to_nothing_says_so_before_running(run_cli, in_tmp):
    url = f"rerun+http://127.0.0.1:{_free_port()}/proxy"
    started = time.monotonic()
    code, _, err = run_cli(["record", "--technique", "VAF", "--connect", url, "--out", "r.rrd"])
    assert code == 2 and url in err and "nothing accepts connections" in err, err
    assert time.monotonic() - started < 10.0
    assert not (in_tmp / "r.rrd").exists()


def test_spawn_without_a_display_is_refused(run_cli, in_tmp, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    port = _free_port()
    code, _, err = run_cli(["record", "--technique", "VAF", "--spawn", str(port)])
    assert code == 2 and f"--spawn {port}: no display" in err and "--connect" in err, err


@pytest.fixture
def xvfb():
    """A virtual X display started here (Xvfb picks the number): the DISPLAY value."""
    xvfb = shutil.which("Xvfb")
    if xvfb is None:
        pytest.skip("Xvfb is not installed (apt install xvfb mesa-vulkan-drivers libgl1-mesa-dri)")
    read, write = os.pipe()
    proc = subprocess.Popen([xvfb, "-displayfd", str(write), "-screen", "0", "1600x1000x24", "-nolisten", "tcp"],
                            pass_fds=(write,), stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(write)
    try:
        with os.fdopen(read) as f:
            number = f.readline().strip()
        assert number.isdigit(), "Xvfb did not report its display"
        yield f":{number}"
    finally:
        _stop(proc, signal.SIGTERM)


def test_spawn_starts_a_viewer_that_takes_the_stream(xvfb, tmp_path):
    """Under a virtual display: `vaf record --spawn PORT` starts the rerun viewer (it stays after vaf exits)
    and streams the trial to it; a second one reuses that viewer."""
    port = _free_port()
    env = {**os.environ, "DISPLAY": xvfb, "LIBGL_ALWAYS_SOFTWARE": "1"}
    argv = [str(Path(sys.executable).parent / "vaf"), "record", "--technique", "IAF-L", "--every-k", "25", "--spawn", str(port)]
    done = subprocess.run([*argv, "--out", str(tmp_path / "r.rrd")], env=env, capture_output=True, text=True, timeout=180)
    pid = None
    try:
        assert done.returncode == 0, done.stderr
        line = next(x for x in done.stdout.splitlines() if x.startswith("streaming to the rerun viewer"))
        assert "started it: pid" in line, done.stdout
        pid = int(line.rsplit("pid ", 1)[1].rstrip(")"))
        assert (tmp_path / "r.rrd").is_file()  # --out still writes the file
        with socket.create_connection(("127.0.0.1", port), timeout=2):
            pass  # the viewer is still there
        again = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=180)
        assert again.returncode == 0 and "(already running)" in again.stdout, again.stderr
    finally:
        if pid is not None:
            try:
                os.kill(pid, signal.SIGTERM)
            except ProcessLookupError:
                pass


# --- 3. side by side ---------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def two_recordings(volunteer, tmp_path_factory):
    folder = tmp_path_factory.mktemp("pair")
    paths = []
    for technique in ("VAF", "IAF-L"):
        path = folder / f"{technique}_v0.rrd"
        spec = TrialSpec(ControllerConfig.preset(technique), volunteer, TASK, seed=7)
        record_trial(spec, path, every_k=4, name=f"{technique}, short")
        paths.append(path)
    return paths


def test_merged_recordings_keep_each_one_under_its_prefix(two_recordings, tmp_path):
    merged = tmp_path / "both.rrd"
    prefixes, labels = merge_recordings(two_recordings, merged)
    assert prefixes == ("/VAF_v0", "/IAF-L_v0") and labels == ("VAF, short", "IAF-L, short")
    got = Recording(merged)
    for prefix, path in zip(prefixes, two_recordings):
        one = Recording(path)
        for entity in ("joints/q_rad/j2", "force/f_world_N/x", "plots/d_xy_Ns_per_m", "safety/faults"):
            np.testing.assert_array_equal(got.scalar(prefix[1:] + "/" + entity), one.scalar(entity))
            np.testing.assert_array_equal(got.times_s(prefix[1:] + "/" + entity), one.times_s(entity))
        assert (prefix[1:] + "/world/robot/link1/capsules", "Capsules3D:lengths") in got.static
    names, queries = _blueprint_views(merged)
    assert {"Cell: VAF, short", "Cell: IAF-L, short"} <= names
    for prefix in prefixes:
        assert _shown(prefix[1:] + "/joints/q_ref_rad/j6", queries)
    same = merge_recordings([two_recordings[0], two_recordings[0]], tmp_path / "same.rrd")[0]
    assert same == ("/VAF_v0", "/VAF_v0_2")


def test_view_names_every_missing_file(run_cli, two_recordings, in_tmp):
    code, _, err = run_cli(["view", str(two_recordings[0]), "gone_a.rrd", "gone_b.rrd"])
    assert code == 2 and "'gone_a.rrd', 'gone_b.rrd'" in err and str(two_recordings[0]) not in err, err


def test_view_screenshot_of_two_recordings_side_by_side(xvfb, two_recordings, tmp_path):
    png = tmp_path / "side.png"
    env = {**os.environ, "DISPLAY": xvfb}
    done = subprocess.run([str(Path(sys.executable).parent / "vaf"), "view", *map(str, two_recordings),
                           "--screenshot", str(png), "--window-size", "1200x800"],
                          env=env, capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000


# --- vaf interactive ----------------------------------------------------------------------------------------


def test_interactive_session_records_push_switches_and_goal_moves(tmp_path):
    path = tmp_path / "session.rrd"
    stream = open_stream(path, name="session")
    recorder = session_recorder(stream, "IAF-L", every_k=2, batch_s=0.1)
    session = InteractiveSession("IAF-L", hooks=(recorder,))
    push = np.array([0.0, 15.0, 0.0])
    q = []
    for k in range(100):
        session.step(push)
        if k % 2 == 0:
            q.append(session.last.command.q_ref_rad.copy())
    session.set_technique("VAF")
    session.move_goal((0.04, 0.0))
    for _ in range(50):
        session.step(push)
    recorder.write()
    close_stream(stream)
    rec = Recording(path)
    q_ref = np.array([rec.scalar(f"joints/q_ref_rad/j{j}") for j in range(1, 7)]).T
    assert len(q_ref) == 75
    np.testing.assert_array_equal(q_ref[:50], q)
    np.testing.assert_allclose(rec.times_s("joints/q_ref_rad/j1")[:3], [0.0, 2 * T_S, 4 * T_S], atol=1e-9)
    vectors = np.array([v[0] for _, v in rec.rows[("world/hand/force", "Arrows3D:vectors")]])
    np.testing.assert_allclose(vectors, np.tile(push * FORCE_SCALE_M_PER_N, (75, 1)), atol=1e-6)  # the push, drawn
    session_log = [text for _, text, _ in rec.texts("log/session")]
    assert session_log[0] == "controller: VAF" and session_log[1].startswith("goal moved to (")
    assert "world/law/v1" in rec.entities()  # the VAF's geometry once it is the VAF
    assert not rec.rows[("operator/v_planned_m_s", "Scalars:scalars")]  # no operator, no planned speed
    d = rec.scalar("plots/d_xy_Ns_per_m")
    assert d[0] == 100.0 and d[-1] < 200.0  # IAF-L, then the VAF pushed toward the goal


@pytest.mark.parametrize(("argv", "names"), [
    (["--connect", "rerun+http://127.0.0.1/proxy"], ["--connect", "'rerun+http://127.0.0.1/proxy'", "needs a port"]),
    (["--out", "session.txt"], ["--out 'session.txt'", ".rrd"]),
])
def test_interactive_refuses_bad_recording_arguments(run_cli, in_tmp, argv, names):
    code, _, err = run_cli(["interactive", *argv])
    assert code == 2 and err.count("\n") == 1, err
    for name in names:
        assert name in err, (name, err)
