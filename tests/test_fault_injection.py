"""Fault injection: each kind changes exactly what it should, in exactly its window; specs are validated and
round-trip through a campaign TOML; in closed loop the controller (or the loop) detects and reports them;
`vaf faults` writes its table."""

from __future__ import annotations

import csv
import dataclasses
import math
from fractions import Fraction

import numpy as np
import pytest

from controller.config import SafetyConfig
from controller.types import Measurement
from experiments import cli
from experiments.known_goal.config import CampaignConfig
from experiments.errors import ExperimentConfigError
from experiments.faults.campaign import (
    CSV_FILE,
    MD_FILE,
    FaultCampaignConfig,
    FaultJob,
    FaultProbe,
    ProbeLog,
    assess,
    simulate_fault,
    trial_spec,
)
from sim.errors import SimConfigError, SimError
from sim.fault_injection import FOREVER, KINDS, FaultInjector, FaultSpec, check_fault_specs
from sim.fault_tally import NO_FAULTS
from sim.loop import LoopLimits, LoopOutcome, plant_fault
from sim.plant import Plant
from sim.trial import SimConfig, run_trial

T = 0.004
K0 = 500  # start_s = 2.0 s at 4 ms
W_TRUE = np.array([1.5, -2.5, 3.5, 0.1, -0.2, 0.3])


def true_meas(k: int) -> Measurement:
    """A fresh measurement of period k: a new sample every period, values that change with k."""
    t = 100.0 + k * T
    w = W_TRUE + 0.01 * k
    return Measurement(t, w, t - 0.001, np.full(6, 0.1 * k), np.full(6, -0.2))


def run(spec: FaultSpec, ks) -> dict[int, tuple[Measurement, Measurement]]:
    """(input, output) of the injector for consecutive periods `ks` (started at k = 0 as the loop does)."""
    inj = FaultInjector((spec,), T)
    out = {}
    for k in range(max(ks) + 1):
        m = true_meas(k)
        out[k] = (m, inj.measurement(k, m))
    return {k: out[k] for k in ks}


def same(a: Measurement, b: Measurement) -> bool:
    return (
        a.t_s == b.t_s
        and a.t_sample_s == b.t_sample_s
        and np.array_equal(a.w_sensor, b.w_sensor, equal_nan=True)
        and np.array_equal(a.q_rad, b.q_rad)
        and np.array_equal(a.qd_rad_s, b.qd_rad_s)
    )


# --- each kind, in the measurement ---------------------------------------------------------------

EDGES = (K0 - 1, K0, K0 + 1, K0 + 24, K0 + 25, K0 + 60)  # default window: 0.1 s = periods 500..524


def test_nan_makes_every_channel_nan_only_in_its_window():
    for k, (m, out) in run(FaultSpec("nan"), EDGES).items():
        if K0 <= k < K0 + 25:
            assert np.isnan(out.w_sensor).all()
            assert (out.t_s, out.t_sample_s) == (m.t_s, m.t_sample_s)
            assert np.array_equal(out.q_rad, m.q_rad) and np.array_equal(out.qd_rad_s, m.qd_rad_s)
        else:
            assert out is m


def test_nan_channel_makes_only_that_channel_nan():
    for k, (m, out) in run(FaultSpec("nan_channel", channel=4), (K0 - 1, K0, K0 + 24, K0 + 25)).items():
        if K0 <= k < K0 + 25:
            assert np.isnan(out.w_sensor[4])
            others = [0, 1, 2, 3, 5]
            assert np.array_equal(out.w_sensor[others], m.w_sensor[others])
            assert out.t_sample_s == m.t_sample_s
        else:
            assert same(out, m)


def test_dropout_repeats_the_last_sample_before_the_fault_with_its_stamp():
    res = run(FaultSpec("dropout"), (K0 - 1, K0, K0 + 20, K0 + 49, K0 + 50))  # default 0.2 s: 50 periods
    before, _ = res[K0 - 1]
    for k in (K0, K0 + 20, K0 + 49):
        m, out = res[k]
        assert np.array_equal(out.w_sensor, before.w_sensor) and not np.array_equal(out.w_sensor, m.w_sensor)
        assert out.t_sample_s == before.t_sample_s
        assert out.t_s == m.t_s and np.array_equal(out.q_rad, m.q_rad)  # only the sensor stopped
    assert same(res[K0 + 50][1], res[K0 + 50][0])


def test_stale_keeps_fresh_values_but_freezes_the_stamp_at_the_fault_start():
    res = run(FaultSpec("stale"), (K0 - 1, K0, K0 + 10, K0 + 24, K0 + 25))
    stamp = res[K0][0].t_sample_s
    for k in (K0, K0 + 10, K0 + 24):
        m, out = res[k]
        assert np.array_equal(out.w_sensor, m.w_sensor)
        assert out.t_sample_s == stamp
        assert out.t_s == m.t_s
    assert res[K0 + 10][1].t_s - res[K0 + 10][1].t_sample_s == pytest.approx(10 * T + 0.001)
    assert same(*res[K0 + 25]) and same(*res[K0 - 1])


@pytest.mark.parametrize(("magnitude", "added"), [(0.0, 250.0), (-40.0, -40.0)])
def test_spike_adds_its_magnitude_to_one_force_channel(magnitude, added):
    for k, (m, out) in run(FaultSpec("spike", channel=1, magnitude=magnitude), (K0 - 1, K0, K0 + 24, K0 + 25)).items():
        expected = m.w_sensor.copy()
        if K0 <= k < K0 + 25:
            expected[1] += added
        assert np.array_equal(out.w_sensor, expected)
        assert out.t_sample_s == m.t_sample_s


@pytest.mark.parametrize(("channel", "value", "expected"), [(2, -7.0, -450.0), (0, 3.0, 450.0), (4, 0.2, 45.0), (5, -0.3, -45.0)])
def test_overrange_sets_the_channel_to_one_and_a_half_ranges_with_the_reading_sign(channel, value, expected):
    inj = FaultInjector((FaultSpec("overrange", start_s=0.0, channel=channel),), T)
    w = W_TRUE.copy()
    w[channel] = value
    out = inj.measurement(0, Measurement(1.0, w, 1.0, np.zeros(6), np.zeros(6)))
    assert out.w_sensor[channel] == expected
    mask = np.arange(6) != channel
    assert np.array_equal(out.w_sensor[mask], w[mask])


def test_bias_step_lasts_to_the_end_of_the_trial():
    spec = FaultSpec("bias_step", channel=2)
    assert spec.window(T) == (K0, FOREVER)
    for k, (m, out) in run(spec, (K0 - 1, K0, K0 + 25, K0 + 2000)).items():
        expected = m.w_sensor.copy()
        if k >= K0:
            expected[2] += 20.0
        assert np.array_equal(out.w_sensor, expected)


def test_clock_glitch_shifts_the_time_of_one_period_by_default():
    res = run(FaultSpec("clock_glitch"), (K0 - 1, K0, K0 + 1))
    m, out = res[K0]
    assert out.t_s == m.t_s + 60.0
    assert out.t_sample_s == m.t_sample_s and np.array_equal(out.w_sensor, m.w_sensor)
    assert same(*res[K0 - 1]) and same(*res[K0 + 1])
    m, out = run(FaultSpec("clock_glitch", duration_s=0.02, magnitude=-1.0), (K0 + 4,))[K0 + 4]
    assert out.t_s == m.t_s - 1.0


@pytest.mark.parametrize("kind", ["axis_qp_failure", "joint_qp_failure", "plant_divergence"])
def test_non_sensor_kinds_leave_the_measurement_alone(kind):
    for m, out in run(FaultSpec(kind), (K0, K0 + 1)).values():
        assert out is m


@pytest.mark.parametrize("kind", KINDS)
def test_no_kind_mutates_the_measurement_it_is_given(kind):
    spec = FaultSpec(kind, start_s=0.0, duration_s=1.0, channel=1)
    inj = FaultInjector((spec,), T)
    for k in range(5):
        m = true_meas(k)
        copies = [np.copy(a) for a in (m.w_sensor, m.q_rad, m.qd_rad_s)]
        out = inj.measurement(k, m)
        for original, copy in zip((m.w_sensor, m.q_rad, m.qd_rad_s), copies):
            assert np.array_equal(original, copy)
        if not np.array_equal(out.w_sensor, m.w_sensor, equal_nan=True):
            assert out.w_sensor is not m.w_sensor
            out.w_sensor[:] = 0.0  # the copy belongs to the controller: changing it changes nothing upstream
            assert np.array_equal(m.w_sensor, copies[0])


@pytest.mark.parametrize(
    ("start", "duration"), [("2.0", "0.1"), ("0.01", "0.01"), ("0.003", "0.005"), ("1.1", "0.3"), ("0", "0.004"), ("7.77", "0.123")]
)
def test_window_boundaries_are_exactly_start_le_kT_lt_start_plus_duration(start, duration):
    spec = FaultSpec("nan", start_s=float(start), duration_s=float(duration))
    inj = FaultInjector((spec,), T)
    s, d, t = Fraction(start), Fraction(duration), Fraction("0.004")
    for k in range(int((s + d) / t) + 5):
        assert (spec in inj.active(k)) == (s <= k * t < s + d), k


def test_solver_failures_are_switched_on_in_the_window_off_after_and_cleared_by_finish():
    class FakeController:
        def __init__(self):
            self.calls = []

        def inject_solver_failure(self, axis_qp=False, joint_refs=False):
            self.calls.append((axis_qp, joint_refs))

    ctl = FakeController()
    inj = FaultInjector((FaultSpec("joint_qp_failure", start_s=0.02, duration_s=0.02),
                         FaultSpec("axis_qp_failure", start_s=0.032, duration_s=0.02)), T)  # fmt: skip
    log = []
    for k in range(20):
        inj.before_step(k, k * T, ctl)
        log.append((k, list(ctl.calls)))
        ctl.calls.clear()
    changes = {k: c for k, c in log if c}
    assert changes == {5: [(False, True)], 8: [(True, True)], 10: [(True, False)], 13: [(False, False)]}
    inj.finish(ctl)
    assert ctl.calls == [(False, False)]


def test_a_solver_failure_needs_the_controller_method():
    inj = FaultInjector((FaultSpec("axis_qp_failure", start_s=0.0),), T)
    with pytest.raises(SimError, match="inject_solver_failure"):
        inj.before_step(0, 0.0, object())


def test_plant_divergence_makes_mujoco_flag_the_state_in_the_first_window_period():
    plant = Plant()
    q0 = np.array([0.0, 0.2, 0.1, 0.0, 0.5, 0.0])
    plant.reset(q0)
    inj = FaultInjector((FaultSpec("plant_divergence", start_s=0.012),), T)
    w_ok = np.zeros(6)
    for k in range(3):
        plant.advance(q0, np.zeros(6), np.zeros(3))
        inj.after_step(k, k * T, plant)
        assert plant.is_finite() and plant_fault(plant, w_ok, LoopLimits()) == ""
    plant.advance(q0, np.zeros(6), np.zeros(3))
    inj.after_step(3, 3 * T, plant)
    assert not plant.is_finite()
    assert plant_fault(plant, w_ok, LoopLimits()) == "nonfinite_state"
    assert np.all(plant.data.qfrc_applied == 0.0)  # the divergence force is not left behind
    plant.reset(q0)
    assert plant.is_finite()


# --- validation and TOML -------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"kind": "blackout"}, r"kind='blackout' is not valid; choose one of 'nan', 'nan_channel', 'dropout'"),
        ({"kind": "nan", "start_s": -1.0}, r"start_s=-1.0 must be a finite number >= 0 \[s\]"),
        ({"kind": "nan", "start_s": math.inf}, r"start_s=inf must be a finite number >= 0"),
        ({"kind": "stale", "duration_s": math.nan}, r"duration_s=nan must be a finite number >= 0"),
        ({"kind": "nan_channel", "channel": 6}, r"channel=6 must be an integer in \[0, 5\] \(a wrench channel\)"),
        ({"kind": "spike", "channel": 3}, r"channel=3 must be an integer in \[0, 2\] \(a force channel\) for kind 'spike'"),
        ({"kind": "bias_step", "channel": -1}, r"channel=-1 must be an integer in \[0, 2\]"),
        ({"kind": "spike", "magnitude": math.inf}, r"magnitude=inf must be a finite number"),
        ({"kind": "nan", "magnitude": 3.0}, r"magnitude=3.0 has no meaning for kind 'nan'; leave it 0"),
    ],
)
def test_fault_spec_validation_names_the_key_and_the_valid_range(kwargs, message):
    with pytest.raises(SimConfigError, match=message):
        FaultSpec(**kwargs)


def test_fault_lists_must_be_tuples_of_specs():
    with pytest.raises(SimConfigError, match="must be a list of fault tables"):
        check_fault_specs([FaultSpec("nan")])
    with pytest.raises(SimConfigError, match="must be a list of fault tables"):
        SimConfig(faults=({"kind": "nan"},))
    assert SimConfig().faults == ()


FAULTS_TOML = """
[[sim.faults]]
kind = "spike"
start_s = 1.5
channel = 1
magnitude = 120.0

[[sim.faults]]
kind = "joint_qp_failure"
start_s = 3
duration_s = 0.05
"""


def test_a_faults_table_round_trips_through_the_campaign_toml():
    cfg = CampaignConfig.loads(FAULTS_TOML)
    assert cfg.sim.faults == (
        FaultSpec("spike", start_s=1.5, channel=1, magnitude=120.0),
        FaultSpec("joint_qp_failure", start_s=3.0, duration_s=0.05),
    )
    text = cfg.dumps()  # tomli_w writes the list inline under [sim]: same TOML value
    assert 'kind = "spike"' in text and 'kind = "joint_qp_failure"' in text
    assert CampaignConfig.loads(text) == cfg
    assert CampaignConfig.loads(CampaignConfig().dumps()).sim.faults == ()


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ('kind = "nan"\nchanel = 1', r"sim.faults\[0\]: unknown key\(s\) 'chanel'; valid keys: kind, start_s, duration_s, channel, magnitude"),
        ('kind = "nan_channel"\nchannel = 9', r"sim.faults\[0\].*channel=9 must be an integer in \[0, 5\]"),
        ('kind = "nan"\nstart_s = "soon"', r"sim.faults\[0\].start_s='soon' must be a number"),
        ('kind = "tremor"', r"sim.faults\[0\].*kind='tremor' is not valid"),
    ],
)
def test_a_bad_faults_table_is_an_error_naming_the_key(table, message):
    with pytest.raises(ExperimentConfigError, match=message):
        CampaignConfig.loads("[[sim.faults]]\n" + table)


# --- assessment on a made-up log ------------------------------------------------------------------


def test_assess_counts_the_delay_from_the_fault_start_and_finds_the_recovery():
    from controller.config import ControllerConfig

    n, k0 = 60, 10
    faults = np.zeros(n, int)
    faults[13:20] = 1  # detected 3 periods after the start, held to the window's end (k = 20)
    holding = faults.astype(bool)
    v_ref = np.where(holding, 0.0, 0.1)
    v_ref[20:23] = 0.0  # moves again 3 periods after the window
    p = np.zeros((n, 3))
    p[:, 0] = np.cumsum(np.where(v_ref > 0.0, 0.1 * T, 0.0))  # the reference advances at v_ref
    q_ref = np.zeros((n, 6))
    q_ref[:, 0] = p[:, 0]
    log = ProbeLog(faults, holding, ("optimal",) * n, ("ok",) * n, p, np.zeros((n, 3)), q_ref, q_ref, v_ref)
    spec = FaultSpec("nan", start_s=k0 * T, duration_s=10 * T)
    row = assess(spec, "IAF-L", ControllerConfig.preset("IAF-L"), LoopOutcome("released", "", n * T, n), NO_FAULTS,
                 log, T, lambda q: np.array([q[0], 0.0, 0.0]))  # fmt: skip
    assert (row.detected, row.delay_periods, row.held) == (True, 3, True)
    assert (row.recovered, row.recovery_periods) == ("yes", 3)
    assert row.ref_disp_mm == pytest.approx(1e3 * 3 * 0.1 * T)  # it moved for the 3 undetected periods
    assert row.ref_peak_speed_m_s == pytest.approx(0.1)
    assert row.within_cap and not row.reported and not row.ok  # NO_FAULTS: nothing reported


# --- closed loop -----------------------------------------------------------------------------------

LOOP = FaultCampaignConfig(techniques=("IAF-L",), time_limit_s=6.0)


def closed_loop(kind: str):
    job = FaultJob(kind, "IAF-L", LOOP)
    spec = trial_spec(job)
    probe = FaultProbe()
    res = run_trial(spec, hooks=(probe,))
    return spec, res, probe.log()


def test_closed_loop_sensor_nan_is_held_for_exactly_the_window_and_reported():
    _, res, log = closed_loop("nan")
    assert res.faults.controller_fault == "sensor_nonfinite"
    assert res.faults.controller_fault_t_s == pytest.approx(2.0)
    assert res.faults.fault_periods == 25
    assert log.holding[K0 : K0 + 25].all() and not log.holding[K0 - 1] and not log.holding[K0 + 25]
    assert (log.v_ref_m_s[K0 : K0 + 25] == 0.0).all() and log.v_ref_m_s[K0 - 1] > 0.05  # it was moving
    assert res.outcome.fault == ""


def test_closed_loop_stale_stamp_is_detected_after_the_timeout():
    _, res, log = closed_loop("stale")
    assert res.faults.controller_fault == "sensor_stale"
    delay_s = res.faults.controller_fault_t_s - 2.0
    assert 0.04 <= delay_s <= 0.056  # 50 ms after a stamp at most one 10 ms sample old
    k_det = K0 + round(delay_s / T)
    assert not log.holding[k_det - 1] and log.holding[k_det : K0 + 25].all()


def test_closed_loop_clock_glitch_is_detected_in_its_period():
    _, res, log = closed_loop("clock_glitch")
    assert res.faults.controller_fault != ""
    assert res.faults.controller_fault_t_s == pytest.approx(2.0)
    assert log.faults[K0] != 0 and log.holding[K0] and log.faults[K0 - 1] == 0


def test_closed_loop_joint_qp_failure_brakes_and_is_counted():
    _, res, log = closed_loop("joint_qp_failure")
    assert res.faults.joint_qp_failures == 25
    assert set(log.joint_refs_status[K0 : K0 + 25]) == {"failed"}
    assert log.joint_refs_status[K0 - 1] != "failed" and log.joint_refs_status[K0 + 25] != "failed"
    dq = np.linalg.norm(np.diff(log.q_ref_rad[K0 - 1 : K0 + 25], axis=0), axis=1)
    assert dq[0] > 0 and dq[-1] < 0.05 * dq[0]  # the joints braked (to rest within the 0.1 s accel time)
    assert res.faults.controller_fault == ""  # a solver failure is not a hold
    # the cached controller must not keep the failure: the next trial solves normally
    res2 = run_trial(trial_spec(FaultJob("nan", "IAF-L", LOOP)))
    assert res2.faults.joint_qp_failures == 0


def test_closed_loop_plant_divergence_ends_the_trial_as_nonfinite_state():
    spec, res, log = closed_loop("plant_divergence")
    assert res.outcome.end == "fault" and res.outcome.fault == "nonfinite_state"
    assert res.outcome.periods == K0 + 1 and len(log.holding) == K0 + 1
    row = simulate_fault(FaultJob("plant_divergence", "IAF-L", LOOP))
    assert (row.detected, row.delay_periods, row.held, row.reported) == (True, 0, True, True)


def test_closed_loop_bias_step_is_found_by_the_hands_off_check_after_the_trial():
    spec, res, log = closed_loop("bias_step")
    n_trial = res.outcome.periods
    assert res.outcome.end == "fault" and res.outcome.fault == "sensor_bias"
    assert res.faults.controller_fault == "sensor_bias"
    assert not log.faults[:n_trial].any()  # while guided, the bias is a push: no fault
    n_check = round(LoopLimits().hands_off_check_s / T)
    assert len(log.holding) == n_trial + n_check and log.holding[n_trial:].all()  # released: it holds
    k_det = int(np.flatnonzero(log.faults)[0])
    delay = SafetyConfig().hands_off_check_delay_s / T
    assert delay <= k_det - n_trial <= delay + 2
    assert res.faults.controller_fault_t_s == pytest.approx(k_det * T)
    row = simulate_fault(FaultJob("bias_step", "IAF-L", LOOP))
    assert row.detected and row.held and row.reported and row.within_cap


def test_a_clean_trial_passes_the_hands_off_check_and_keeps_its_end():
    spec = trial_spec(FaultJob("nan", "IAF-L", LOOP))
    probe = FaultProbe()
    res = run_trial(dataclasses.replace(spec, sim=dataclasses.replace(spec.sim, faults=())), hooks=(probe,))
    assert res.outcome.fault == "" and res.faults.controller_fault == "" and res.faults.fault_periods == 0
    n_check = round(LoopLimits().hands_off_check_s / T)
    log = probe.log()
    assert len(log.holding) == res.outcome.periods + n_check and log.holding[-n_check:].all()


# --- the command -----------------------------------------------------------------------------------


@pytest.mark.slow
def test_vaf_faults_writes_the_table_and_a_verdict(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "tmp"
    code = cli.main(["faults", "--out", str(out), "--quiet"])
    printed = capsys.readouterr().out.strip().splitlines()
    with open(out / CSV_FILE, encoding="utf-8", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [(r["kind"], r["technique"]) for r in rows] == [(k, t) for k in KINDS for t in ("VAF", "IAF-L")]
    by = {(r["kind"], r["technique"]): r for r in rows}
    for t in ("VAF", "IAF-L"):
        assert by[("nan", t)]["detected"] == "true" and by[("nan", t)]["controller_fault"] == "sensor_nonfinite"
        assert by[("plant_divergence", t)]["end"] == "fault:nonfinite_state"
    assert by[("axis_qp_failure", "IAF-L")]["applicable"] == "false"  # an IAF has no axis QP
    assert by[("axis_qp_failure", "VAF")]["axis_qp_failures"] != "0"
    all_ok = all(r["ok"] == "true" for r in rows if r["applicable"] == "true")
    assert code == (0 if all_ok else 1)
    assert printed[-1].startswith("every fault kind" if all_ok else "NOT every fault kind")
    md = (out / MD_FILE).read_text(encoding="utf-8")
    assert md.count("\n| ") == 23 and "| plant_divergence | IAF-L | yes | 0 |" in md
