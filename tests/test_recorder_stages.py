"""The stability stages (controller/oscillation_monitor.py, controller/energy_tank.py) in the rerun recordings and the
per-period Parquet logs.

One short stiff-arm trial of the stability sweep (experiments/stability/sweep.py) on the slow plant (10 periods of
reference delay) with a light, barely damped admittance (m = 2 kg, d = 20 N·s/m) against a 4000 N/m arm: it
oscillates, the oscillation stage trips and adds damping (raising m with d), and a tiny energy tank (empty at the
start, 10 µJ capacity) refuses most of those mass increases, every period for ~0.8 s. It is recorded with
`record_trial`, with a per-period `LogRecorder` and a hook keeping every PeriodRecord beside it, and read back with
rerun's own reader: the stage series equal Diagnostics.stages period by period, the threshold line is the config's,
the trip / clear events are at the periods the report says, and the tank's refusals are events, rate-limited, whose
counts add up. A VAF trial without stages is the control: its recording holds none of it, and its log's stage
columns say "no report".
"""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest
import rerun as rr

from controller.config import ControllerConfig
from experiments import logs
from experiments.stability.sweep import StabilityConfig, constant_controller, stiff_volunteer, trial_seed
from human_model.population import Population
from human_model.task import Task
from sim.loop import PeriodRecord
from sim.plant import PlantConfig
from sim.recorder import (
    APPLICATION_ID,
    OSC_SERIES,
    REFUSAL_EVENT_INTERVAL_S,
    STABILITY_TAB,
    STAGE_EVENTS,
    STAGE_SERIES_PREFIX,
    STAGES,
    TANK_SERIES,
    RerunRecorder,
    blueprint,
    merge_recordings,
    record_trial,
    records_stages,
    stages_enabled,
)
from sim.trial import SimConfig, TrialSpec
from test_recorder_debug import TASK as VAF_TASK  # the short VAF trial of the recorder tests
from test_recorder_debug import Periods, Recording, _blueprint_views

SWEEP = StabilityConfig()
STIFF_TASK = Task(p_start_world=SWEEP.p_start_world_m, p_goal_world=SWEEP.p_start_world_m, time_limit_s=3.0,
                  mode="stiff_arm", stiff_arm_amplitude_m=SWEEP.stroke_amplitude_m,
                  stiff_arm_freq_Hz=SWEEP.stroke_freq_Hz, stiff_arm_axis=SWEEP.stroke_axis)
STAGE_COLUMNS = ("osc_index_N", "osc_tripped", "osc_trips", "d_add_Ns_per_m", "tank_J", "tank_refused_W",
                 "tank_refusals")
SINGLE = re.compile(r"tank refused a mass increase \((?P<W>[^ ]+) W\)")
SUMMARY = re.compile(r"tank refused a mass increase in (?P<n>\d+) periods?(?: since (?P<since>[0-9.]+) s)? "
                     r"\(at most (?P<W>[^ ]+) W\)")


def _stages_controller() -> ControllerConfig:
    """The sweep's constant controller at m = 2 kg, d = 20 N·s/m with both stages on and a tiny, empty tank."""
    cfg = constant_controller(2.0, 20.0)
    return dataclasses.replace(cfg, oscillation=dataclasses.replace(cfg.oscillation, enabled=True),
                               tank=dataclasses.replace(cfg.tank, enabled=True, floor_J=0.0, initial_J=0.0,
                                                        capacity_J=1e-5))


def _replay(path, cfg: ControllerConfig, task, recs: list[PeriodRecord], outcome=None,
            stages: bool = True) -> Recording:
    """The periods `recs` replayed into a new recorder of `cfg` (written with `outcome`), read back."""
    stream = rr.RecordingStream(APPLICATION_ID)
    stream.save(path, default_blueprint=blueprint(stages=stages))
    recorder = RerunRecorder(stream, cfg, task)
    for k, r in enumerate(recs):
        recorder.before_period(k, r.t_s)
        recorder.after_period(r)
    recorder.write(outcome)
    stream.flush()
    stream.disconnect()
    return Recording(path)


def _held(r: PeriodRecord) -> PeriodRecord:
    """`r` as a hold reports it: no stage report."""
    return r._replace(step=r.step._replace(diag=r.step.diag._replace(stages=None, holding=True)))


def _refusal_count(text: str) -> int:
    if SINGLE.fullmatch(text):
        return 1
    m = SUMMARY.fullmatch(text)
    assert m, text
    return int(m["n"])


@pytest.fixture(scope="module")
def stiff(tmp_path_factory):
    """(TrialResult, PeriodRecords, Recording, TrialLog, .rrd path, config) of the stiff-arm trial with both stages."""
    out = tmp_path_factory.mktemp("stages")
    cfg = _stages_controller()
    spec = TrialSpec(cfg, stiff_volunteer(SWEEP, 4000.0), STIFF_TASK, trial_seed(SWEEP),
                     SimConfig(plant=PlantConfig(delay_periods=10)))
    periods, log = Periods(), logs.LogRecorder()
    result = record_trial(spec, out / "stiff.rrd", hooks=(periods, log))
    logs.write(out / "stiff.parquet", log, {"experiment": "stages", "end": result.outcome.end})
    return result, periods.recs, Recording(out / "stiff.rrd"), logs.read(out / "stiff.parquet"), out / "stiff.rrd", cfg


@pytest.fixture(scope="module")
def vaf(tmp_path_factory):
    """(TrialResult, Recording, TrialLog, .rrd path) of the VAF trial without stages, recorded every 5th period."""
    out = tmp_path_factory.mktemp("vaf")
    spec = TrialSpec(ControllerConfig.preset("VAF"), Population(1, 1).volunteers[0], VAF_TASK, seed=7)
    log = logs.LogRecorder()
    result = record_trial(spec, out / "vaf.rrd", every_k=5, hooks=(log,))
    logs.write(out / "vaf.parquet", log, {"technique": "VAF", "end": result.outcome.end})
    return result, Recording(out / "vaf.rrd"), logs.read(out / "vaf.parquet"), out / "vaf.rrd"


def test_the_trial_trips_the_oscillation_stage_and_the_tank_refuses(stiff):
    result, recs, *_ = stiff
    assert len(recs) == result.outcome.periods
    stages = [r.step.diag.stages for r in recs]
    assert all(s is not None for s in stages)  # no hold in this trial
    assert stages[-1].osc_trips >= 1 and max(s.d_add_Ns_per_m for s in stages) > 100.0
    assert any(s.osc_tripped for s in stages) and not stages[-1].osc_tripped  # tripped, then cleared
    assert stages[-1].tank_refusals > 1.5 * REFUSAL_EVENT_INTERVAL_S / 0.004  # refusing for over 1.5 intervals


# --- the recording ---------------------------------------------------------------------------------------------


def test_the_stage_series_are_the_diagnostics_of_every_period(stiff):
    _, recs, rec, log, _, cfg = stiff
    stages = [r.step.diag.stages for r in recs]
    expected = {
        "stages/osc_index_N": [s.osc_index_N for s in stages],
        "stages/osc_threshold_N": [cfg.oscillation.threshold_N] * len(stages),
        "stages/d_add_Ns_per_m": [s.d_add_Ns_per_m for s in stages],
        "stages/osc_tripped": [float(s.osc_tripped) for s in stages],
        "stages/tank_J": [s.tank_J for s in stages],
        "stages/tank_refused_W": [s.tank_refused_W for s in stages],
    }
    assert set(expected) == {e for e, _, _ in OSC_SERIES + TANK_SERIES}
    for entity, values in expected.items():
        np.testing.assert_array_equal(rec.scalar(entity), values, err_msg=entity)
        np.testing.assert_allclose(rec.times_s(entity), log.column("t_s"), atol=1e-9, err_msg=entity)
        assert rec.static[(entity, "SeriesLines:names")][0], entity  # named in the legend
    assert np.all(rec.scalar("stages/osc_threshold_N") == cfg.oscillation.threshold_N)  # the config's, a constant line
    assert rec.scalar("stages/tank_J").max() <= cfg.tank.capacity_J


def test_trip_and_clear_events_at_the_periods_the_report_says(stiff):
    _, recs, rec, log, _, cfg = stiff
    t = log.column("t_s")
    stages = [r.step.diag.stages for r in recs]
    expected = []
    for k, s in enumerate(stages):
        before = stages[k - 1] if k else None
        if s.osc_trips > (before.osc_trips if before else 0):
            thr = cfg.oscillation.threshold_N
            expected.append((t[k], f"oscillation index crossed the threshold (index {s.osc_index_N:.2f} N >= {thr:g} N): "
                                   "+damping", "WARN"))
        if before is not None and before.osc_tripped and not s.osc_tripped:
            release = cfg.oscillation.release_ratio * cfg.oscillation.threshold_N
            expected.append((t[k], f"oscillation cleared (index {s.osc_index_N:.2f} N < {release:g} N)", "INFO"))
    got = [e for e in rec.texts(STAGE_EVENTS) if e[1].startswith("oscillation")]
    assert len(got) == len(expected) >= 2
    for (t_ev, text, level), (t_k, start, lv) in zip(got, expected):
        assert t_ev == pytest.approx(t_k, abs=1e-9) and text.startswith(start) and level == lv, (t_ev, text)


def test_tank_refusals_are_events_rate_limited_whose_counts_add_up(stiff):
    _, recs, rec, log, _, _ = stiff
    t = log.column("t_s")
    refusals = log.column("tank_refusals")
    refused_at = t[np.diff(refusals, prepend=0) > 0]  # the periods with a refusal
    events = [e for e in rec.texts(STAGE_EVENTS) if e[1].startswith("tank")]
    assert len(events) >= 3 and all(level == "INFO" for _, _, level in events)
    t_ev = np.array([e[0] for e in events])
    # the first refusal at its period, with its power
    k0 = int(np.searchsorted(t, refused_at[0] - 1e-9))
    assert t_ev[0] == pytest.approx(refused_at[0], abs=1e-9)
    assert events[0][1] == f"tank refused a mass increase ({recs[k0].step.diag.stages.tank_refused_W:.3g} W)"
    assert np.all(np.diff(t_ev) >= REFUSAL_EVENT_INTERVAL_S - 1e-9)  # at most one event per interval
    assert len(events) <= math.ceil((refused_at[-1] - refused_at[0]) / REFUSAL_EVENT_INTERVAL_S) + 1
    # each event counts the refusals since the one before it (the first: its own), and they add up
    counts = [_refusal_count(text) for _, text, _ in events]
    previous = [-math.inf, *t_ev[:-1]]
    for (t_e, text, _), n, t_before in zip(events, counts, previous):
        assert n == np.count_nonzero((refused_at > t_before + 1e-9) & (refused_at <= t_e + 1e-9)), text
        m = SUMMARY.fullmatch(text)
        if m:
            assert float(m["since"]) == pytest.approx(t_before, abs=1e-3)
            window = (t > t_before + 1e-9) & (t <= t_e + 1e-9)
            w_max = max(s.tank_refused_W for s, on in zip((r.step.diag.stages for r in recs), window) if on)
            assert m["W"] == f"{w_max:.3g}"
    assert sum(counts) == refusals[-1] == recs[-1].step.diag.stages.tank_refusals


def test_refusals_held_back_when_the_trial_ends_are_reported_at_the_last_of_them(stiff, tmp_path):
    result, recs, rec, log, _, cfg = stiff
    refusals = log.column("tank_refusals")
    first_summary = next(e[0] for e in rec.texts(STAGE_EVENTS) if SUMMARY.fullmatch(e[1]))
    k_end = int(np.searchsorted(log.column("t_s"), first_summary + 0.2))  # within the next interval, still refusing
    assert refusals[k_end] > refusals[k_end - 50]
    end = result.outcome._replace(t_end_s=recs[k_end - 1].t_s - recs[0].t_s, periods=k_end)
    replay = _replay(tmp_path / "cut.rrd", cfg, STIFF_TASK, recs[:k_end], end)
    events = [e for e in replay.texts(STAGE_EVENTS) if e[1].startswith("tank")]
    k_last = int(np.flatnonzero(np.diff(refusals[:k_end], prepend=0) > 0)[-1])
    assert events[-1][0] == pytest.approx(log.column("t_s")[k_last], abs=1e-9)
    assert sum(_refusal_count(text) for _, text, _ in events) == refusals[k_end - 1]


def test_holds_have_no_stage_samples_and_no_stage_events(stiff, tmp_path):
    """The trial replayed with a stretch of holds (stages=None) across the trip and the first refusal: skipped; the
    trip and the refusals the counts show risen are reported at the first period with a report again."""
    _, recs, rec, log, _, cfg = stiff
    t = log.column("t_s")
    trips = log.column("osc_trips")
    k_trip = int(np.argmax(trips > 0))
    lo, hi = k_trip - 20, k_trip + 20
    held = [_held(r) if lo <= k < hi else r for k, r in enumerate(recs)]
    replay = _replay(tmp_path / "holds.rrd", cfg, STIFF_TASK, held)
    keep = np.ones(len(recs), bool)
    keep[lo:hi] = False
    for entity, _, _ in OSC_SERIES + TANK_SERIES:
        np.testing.assert_allclose(replay.times_s(entity), t[keep], atol=1e-9, err_msg=entity)
        np.testing.assert_array_equal(replay.scalar(entity), rec.scalar(entity)[keep], err_msg=entity)
    (trip,) = [e for e in replay.texts(STAGE_EVENTS) if e[1].startswith("oscillation index")]
    assert trip[0] == pytest.approx(t[hi], abs=1e-9)
    tank = [e for e in replay.texts(STAGE_EVENTS) if e[1].startswith("tank")]
    refusals = log.column("tank_refusals")
    assert refusals[lo - 1] == 0 and refusals[hi] > 1
    assert tank[0][0] == pytest.approx(t[hi], abs=1e-9)
    assert tank[0][1].startswith(f"tank refused a mass increase in {refusals[hi]} periods (at most ")
    assert sum(_refusal_count(text) for _, text, _ in tank) == refusals[-1]


def test_only_the_enabled_stage_is_recorded(stiff, tmp_path):
    _, recs, rec, _, _, cfg = stiff
    tank_only = dataclasses.replace(cfg, oscillation=dataclasses.replace(cfg.oscillation, enabled=False))
    replay = _replay(tmp_path / "tank.rrd", tank_only, STIFF_TASK, recs)
    stage_entities = {e for e in replay.entities() if e.startswith(STAGE_SERIES_PREFIX + "/")}
    assert stage_entities == {e for e, _, _ in TANK_SERIES}
    np.testing.assert_array_equal(replay.scalar("stages/tank_J"), rec.scalar("stages/tank_J"))


def test_the_blueprint_has_a_stability_tab_only_for_a_recording_with_stages(stiff, vaf, tmp_path):
    path, plain = stiff[4], vaf[3]
    assert records_stages(path) and not records_stages(plain)
    assert stages_enabled(stiff[5]) and not stages_enabled(ControllerConfig.preset("VAF"))
    names, queries = _blueprint_views(path)
    flat = [q for view in queries for q in view]
    assert STABILITY_TAB in names and set(STAGES) <= names
    for entity, _, _ in OSC_SERIES + TANK_SERIES:
        assert f"/{entity}/**" in flat, entity
    assert f"/{STAGE_EVENTS}" in flat
    names, queries = _blueprint_views(plain)
    assert STABILITY_TAB not in names and set(STAGES) <= names
    assert not any(q.startswith(f"/{STAGE_SERIES_PREFIX}") or q == f"/{STAGE_EVENTS}" for view in queries for q in view)
    merged = tmp_path / "both.rrd"
    prefixes, _ = merge_recordings([path, plain], merged)
    flat = [q for view in _blueprint_views(merged)[1] for q in view]
    assert f"{prefixes[0]}/stages/tank_J/**" in flat
    assert not any(q.startswith(f"{prefixes[1]}/stages") for q in flat)


def test_a_recording_without_stages_has_none_of_their_entities(vaf):
    rec = vaf[1]
    for entity in rec.entities():
        assert not entity.startswith((f"{STAGE_SERIES_PREFIX}/", STAGE_EVENTS)), entity
    assert "plots/d_xy_Ns_per_m" in rec.entities() and "world/law/v1" in rec.entities()


# --- the Parquet log -----------------------------------------------------------------------------------------------


def test_the_log_has_the_stage_columns_of_the_diagnostics(stiff):
    result, recs, rec, log, _, _ = stiff
    assert tuple(log.table.schema.names) == logs.COLUMNS and set(STAGE_COLUMNS) <= set(logs.COLUMNS)
    assert len(log) == result.outcome.periods
    stages = [r.step.diag.stages for r in recs]
    for name in STAGE_COLUMNS:
        np.testing.assert_array_equal(log.column(name), [getattr(s, name) for s in stages], err_msg=name)
    assert log.column("osc_tripped").dtype == bool
    assert log.column("osc_trips").dtype.kind == log.column("tank_refusals").dtype.kind == "i"
    np.testing.assert_array_equal(log.column("tank_J"), rec.scalar("stages/tank_J"))  # the recording and the log agree
    for name, unit in (("osc_index_N", "N"), ("d_add_Ns_per_m", "N·s/m"), ("tank_J", "J"), ("tank_refused_W", "W")):
        assert log.table.schema.field(name).metadata[b"unit"].decode() == unit


def test_a_period_without_a_report_logs_nan_false_and_keeps_the_counts(stiff):
    _, recs, _, log, _, _ = stiff
    k = int(np.argmax(log.column("tank_refusals") > 10))
    recorder = logs.LogRecorder()
    for i, r in enumerate(recs[: k + 3]):
        recorder.after_period(_held(r) if i in (k, k + 1) else r)
    table = recorder.table()
    col = {name: table.column(name).to_numpy(zero_copy_only=False) for name in STAGE_COLUMNS}
    for name in ("osc_index_N", "d_add_Ns_per_m", "tank_J", "tank_refused_W"):
        assert np.all(np.isnan(col[name][k:k + 2])) and np.isfinite(col[name][k + 2]), name
    assert not col["osc_tripped"][k:k + 2].any()
    for name in ("osc_trips", "tank_refusals"):  # a hold keeps the last report's count
        np.testing.assert_array_equal(col[name][k:k + 2], [log.column(name)[k - 1]] * 2, err_msg=name)
        assert col[name][k + 2] == log.column(name)[k + 2]


def test_a_log_without_stages_says_no_report(vaf):
    log = vaf[2]
    assert tuple(log.table.schema.names) == logs.COLUMNS
    for name in ("osc_index_N", "d_add_Ns_per_m", "tank_J", "tank_refused_W"):
        assert np.all(np.isnan(log.column(name))), name
    assert not log.column("osc_tripped").any() and log.column("osc_tripped").dtype == bool
    assert np.all(log.column("osc_trips") == 0) and np.all(log.column("tank_refusals") == 0)


def test_the_schema_documents_the_stage_columns():
    text = logs.schema_markdown()
    for name in STAGE_COLUMNS:
        assert f"| `{name}` |" in text, name
    units = {name: unit for name, unit, _ in logs.SCHEMA}
    assert (units["osc_index_N"], units["tank_J"], units["tank_refused_W"], units["osc_trips"]) == ("N", "J", "W", "-")
