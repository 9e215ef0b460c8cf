"""Safety properties of the whole controller under random and adversarial inputs, and regression tests.

The property tests drive `scripts/fuzz_controller.py`'s episodes and oracle with hypothesis (see that file's
docstring for the eight counted violations); the regression tests reproduce known defects one by one.
Shrinking is off: an episode is up to a few hundred controller periods, and the falsifying plan (with its
seed) is printed as drawn.
"""

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, note, settings
from hypothesis import strategies as st

from controller.config import PRESETS, ControllerConfig
from controller.controller import AdmittanceController
from controller.errors import ControllerError
from controller.kinematics import Kinematics
from controller.types import Fault, Measurement


def _load_fuzzer():
    path = Path(__file__).resolve().parent.parent / "scripts" / "fuzz_controller.py"
    spec = importlib.util.spec_from_file_location("fuzz_controller", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up here
    spec.loader.exec_module(module)
    return module


fz = _load_fuzzer()
RUNNER = fz.Runner(max_examples=3)
KIN = Kinematics()
T = ControllerConfig().period_s
SPEED_MAX = ControllerConfig().safety.speed_max_m_s
GOAL = np.array([0.0, 0.5, 0.45])
PROPERTY = settings(
    deadline=None,
    phases=(Phase.explicit, Phase.reuse, Phase.generate),
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


def _report(res) -> str:
    lines = [f"{k} {fz.KINDS[k]}: {n} periods" for k, n in sorted(res.counts.items())]
    for kind in sorted(res.examples):
        lines += [f"[{kind} {fz.KINDS[kind]}] {text}" for text in res.examples[kind]]
    return "\n".join(lines)


# --- strategies ----------------------------------------------------------------------------------

unit_vectors = st.tuples(*[st.floats(-1.0, 1.0)] * 3).map(
    lambda v: np.array(v) / np.linalg.norm(v) if np.linalg.norm(v) > 1e-3 else np.array([1.0, 0.0, 0.0])
)
segments = st.builds(
    fz.Segment,
    kind=st.sampled_from(fz.SEGMENT_KINDS),
    magnitude_N=st.floats(0.0, fz.MAX_FORCE_N),
    direction=unit_vectors,
    periods=st.integers(5, 150),
)


@st.composite
def plans(draw, n_max: int, adversarial: bool):
    """An episode: preset, start, force segments, tracking lag and (if adversarial) corrupting events."""
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    start = draw(st.sampled_from(fz.START_KINDS))
    n = draw(st.integers(20, n_max))
    segs = draw(st.lists(segments, min_size=1, max_size=4))
    segs[-1].periods += max(0, n - sum(s.periods for s in segs))
    events = {}
    if adversarial:
        kinds = st.sampled_from(fz.MUTATIONS + fz.ACTIONS)
        for k, kind, ev_seed in draw(st.lists(st.tuples(st.integers(1, n), kinds, st.integers(0, 2**62)), max_size=12)):
            events.setdefault(k, []).append((kind, ev_seed))
    plan = fz.Plan(
        preset=draw(st.sampled_from(PRESETS)),
        q0=fz.start_configuration(start, rng, KIN),
        goal=fz.random_goal(rng, KIN),
        t0=draw(st.sampled_from([0.0, 12.5, 1e5])),
        tare=draw(st.booleans()),
        bias=rng.normal(0.0, 1.0, 6) * np.array([2.0, 2.0, 2.0, 0.1, 0.1, 0.1]),
        lag=draw(st.integers(0, 3)),
        qd_mode=draw(st.sampled_from(["ref", "zero"])),
        sample_mode=draw(st.sampled_from(["same", "grid"])),
        segments=segs,
        events=events,
        n_periods=n,
        seed=seed,
        label=f"start={start}",
    )
    note(f"plan: {plan}")
    return plan


# --- property tests ------------------------------------------------------------------------------


@settings(PROPERTY, max_examples=30)
@given(plan=plans(n_max=400, adversarial=False))
def test_realistic_guidance_is_safe(plan):
    res = RUNNER.run(plan)
    assert not res.counts, _report(res)


@settings(PROPERTY, max_examples=60)
@given(plan=plans(n_max=150, adversarial=True))
def test_adversarial_inputs_are_reported_and_never_unsafe(plan):
    res = RUNNER.run(plan)
    assert not res.counts, _report(res)


class Rig:
    """One controller with a perfect servo (measured q = the last q_ref), a clean sensor and a clock."""

    def __init__(self, preset: str, q0=None, goal=GOAL, t0: float = 0.0) -> None:
        self.ctl = AdmittanceController(ControllerConfig.preset(preset), KIN)
        self.q = np.array(KIN.home_q_rad if q0 is None else q0, float)
        self.t0, self.k = t0, 0
        self.ctl.tare(self.reading(np.zeros(3)), self.q)
        self.ctl.reset(self.q, goal, t0)

    def reading(self, f) -> np.ndarray:
        return fz.reading(KIN.compute(self.q), np.asarray(f, float), np.zeros(6), KIN.handle_mass_kg)

    def meas(self, f) -> Measurement:
        """The next period's good measurement."""
        self.k += 1
        t = self.t0 + self.k * T
        return Measurement(t, self.reading(f), t, self.q.copy(), np.zeros(6))

    def step_with(self, meas: Measurement):
        res = self.ctl.step(meas)
        self.q = np.array(res.command.q_ref_rad, float)
        return res

    def step(self, f):
        return self.step_with(self.meas(f))

    def run(self, f, n: int):
        for _ in range(n):
            res = self.step(f)
        return res


def assert_reported_hold(res, q_before: np.ndarray) -> None:
    assert res.diag.faults != Fault.NONE
    assert res.diag.holding
    np.testing.assert_array_equal(res.command.q_ref_rad, q_before)
    np.testing.assert_array_equal(res.command.qd_ref_rad_s, np.zeros(6))


@settings(PROPERTY, max_examples=40)
@given(preset=st.sampled_from(PRESETS), kind=st.sampled_from(fz.MUTATIONS), seed=st.integers(0, 2**62))
def test_one_bad_measurement_holds_and_the_next_good_period_moves_again(preset, kind, seed):
    rig = Rig(preset)
    oracle = fz.Oracle(rig.ctl.config, KIN)
    oracle.on_reset(rig.q, rig.ctl.q_ref_rad, rig.t0)
    f = np.array([-15.0, 15.0, 0.0])
    for _ in range(40):
        meas = rig.meas(f)
        reasons, t_new = oracle.classify(meas)
        assert not reasons
        violations, _ = oracle.check_step(reasons, t_new, rig.step_with(meas), None, True)
        assert not violations
    q_before = rig.q.copy()
    bad = fz.mutate(kind, np.random.default_rng(seed), rig.meas(f), oracle)
    reasons, t_new = oracle.classify(bad)
    note(f"bad measurement: {fz.fmt(bad)}, reasons {reasons}")
    res = rig.step_with(bad)  # must not raise
    violations, _ = oracle.check_step(reasons, t_new, res, None, True)
    assert not violations, violations
    if reasons:
        assert_reported_hold(res, q_before)
    for _ in range(3):  # after a clock glitch the next period is a clock fault too (compared with the glitch)
        meas = rig.meas(f)
        reasons, t_new = oracle.classify(meas)
        res = rig.step_with(meas)
        violations, _ = oracle.check_step(reasons, t_new, res, None, True)
        assert not violations, violations
        if not reasons:
            break
    assert not reasons, f"still bad 3 periods after the glitch: {reasons}"
    assert not res.diag.holding and res.diag.faults == Fault.NONE  # every flag but FORCE_LIMIT clears at once


BAD_VECTORS = [
    np.full(6, math.nan),
    np.array([0.0, 0.0, math.inf, 0.0, 0.0, 0.0]),
    np.zeros(5),
    np.zeros(7),
    np.zeros((6, 1)),
    None,
    "abc",
]
BAD_GOALS = [np.full(3, math.nan), np.array([0.0, math.inf, 0.0]), np.zeros(2), np.zeros(4), None, "abc"]
BAD_TIMES = [math.nan, math.inf, -math.inf, None, "abc"]


@settings(PROPERTY, max_examples=30)
@given(
    preset=st.sampled_from(PRESETS),
    which=st.sampled_from(["q", "goal", "t"]),
    i=st.integers(0, 6),
    moving=st.booleans(),
)
def test_bad_reset_arguments_raise_controller_error(preset, which, i, moving):
    rig = Rig(preset)
    if moving:
        rig.run(np.array([10.0, 10.0, 0.0]), 20)
    q, goal, t = rig.q.copy(), GOAL.copy(), rig.k * T
    if which == "q":
        q = BAD_VECTORS[i % len(BAD_VECTORS)]
    elif which == "goal":
        goal = BAD_GOALS[i % len(BAD_GOALS)]
    else:
        t = BAD_TIMES[i % len(BAD_TIMES)]
    with pytest.raises(ControllerError):
        rig.ctl.reset(q, goal, t)


BAD_WRENCHES = [*BAD_VECTORS, np.array([0.0, 0.0, 350.0, 0.0, 0.0, 0.0]), np.array([0.0, 0.0, 0.0, 31.0, 0.0, 0.0])]


@settings(PROPERTY, max_examples=30)
@given(preset=st.sampled_from(PRESETS), bad_w=st.booleans(), i=st.integers(0, 8))
def test_bad_tare_arguments_raise_controller_error(preset, bad_w, i):
    rig = Rig(preset)
    w, q = rig.reading(np.zeros(3)), rig.q.copy()
    if bad_w:
        w = BAD_WRENCHES[i % len(BAD_WRENCHES)]
    else:
        q = BAD_VECTORS[i % len(BAD_VECTORS)]
    with pytest.raises(ControllerError):
        rig.ctl.tare(w, q)


@settings(PROPERTY, max_examples=20)
@given(preset=st.sampled_from(PRESETS), thing=st.sampled_from([None, 42, 3.5, "measurement", {"t_s": 0.1}, object()]))
def test_stepping_something_that_is_not_a_measurement(preset, thing):
    """A ControllerError, or a reported hold; never another exception."""
    rig = Rig(preset)
    rig.run(np.array([10.0, 10.0, 0.0]), 20)
    q_before = rig.q.copy()
    try:
        res = rig.ctl.step(thing)
    except ControllerError:
        return
    assert_reported_hold(res, q_before)


@settings(PROPERTY, max_examples=20)
@given(preset=st.sampled_from(PRESETS), n=st.integers(1, 200), f=unit_vectors, magnitude=st.floats(5.0, 100.0))
def test_a_reset_mid_motion_does_not_make_the_reference_jump(preset, n, f, magnitude):
    rig = Rig(preset)
    rig.run(magnitude * f, n)
    q_last = rig.q.copy()
    rig.ctl.reset(q_last, GOAL, rig.k * T)  # the measured q is the last command (perfect servo)
    q_after = rig.ctl.q_ref_rad
    np.testing.assert_array_equal(q_after, q_last)  # the measured q and the last command agree
    p_prev = KIN.compute(q_after).p_world_grip
    for _ in range(20):
        q_prev = rig.q.copy()
        res = rig.step(magnitude * f)
        assert np.all(np.abs(res.command.q_ref_rad - q_prev) <= KIN.qd_max_rad_s * T + 1e-9)
        p = KIN.compute(rig.q).p_world_grip
        assert np.linalg.norm(p - p_prev) / T <= SPEED_MAX + 1e-9
        p_prev = p


# --- regression tests for known defects ------------------------------------------------------------


@pytest.mark.parametrize(
    ("preset", "force"),
    [("IAF-L", (30.0, 0.0, 0.0)), ("IAF-L", (0.0, -40.0, 0.0)), ("VAF", (60.0, 0.0, 0.0))],
    ids=["IAF-L-30N+x", "IAF-L-40N-y", "VAF-60N+x"],
)
def test_pushing_to_full_reach_never_exceeds_the_grip_speed_cap(preset, force):
    """Defects (i)-(iii): near full reach the commanded grip moved at up to 0.9 m/s (FK of q_ref)."""
    rig = Rig(preset)
    state = KIN.compute(rig.q)
    v_fk, v_tan = [], []
    for _ in range(2000):
        res = rig.step(force)
        new = KIN.compute(rig.q)
        v_fk.append(np.linalg.norm(new.p_world_grip - state.p_world_grip) / T)
        v_tan.append(np.linalg.norm(state.J_grip[:3] @ res.command.qd_ref_rad_s))
        state = new
    worst_fk, worst_tan, k = max(v_fk), max(v_tan), int(np.argmax(v_fk))
    assert worst_fk <= SPEED_MAX + 1e-9, f"FK grip speed {worst_fk:.4f} m/s at period {k + 1}"
    assert worst_tan <= SPEED_MAX + 1e-9, f"J qd grip speed {worst_tan:.4f} m/s"


def test_a_forward_clock_glitch_is_a_fault():
    rig = Rig("IAF-L")
    f = np.array([0.0, 20.0, 0.0])
    rig.run(f, 50)
    q_before = rig.q.copy()
    glitch = rig.meas(f)._replace(t_s=60.0, t_sample_s=60.0)  # a fresh-looking sample: only the clock tells
    assert_reported_hold(rig.step_with(glitch), q_before)


def test_after_a_forward_clock_glitch_good_periods_move_again():
    """Defect (iv): after one measurement stamped t = 60 s every later good period was held (CLOCK) forever."""
    rig = Rig("IAF-L")
    f = np.array([0.0, 20.0, 0.0])
    rig.run(f, 50)
    rig.step_with(rig.meas(f)._replace(t_s=60.0))
    held = [rig.step(f).diag.holding for _ in range(5)]
    assert not all(held), "still holding 5 good periods after the glitch"
    p_before = KIN.compute(rig.q).p_world_grip
    held = [rig.step(f).diag.holding for _ in range(50)]
    assert not any(held)
    assert np.linalg.norm(KIN.compute(rig.q).p_world_grip - p_before) > 1e-3


@pytest.mark.parametrize("t_s", [math.nan, math.inf, -math.inf])
def test_reset_with_a_non_finite_time_raises(t_s):
    """Defect (v): reset(t_s=nan) or inf was accepted (nan then makes every later period a clock fault)."""
    ctl = AdmittanceController(ControllerConfig.preset("IAF-L"), KIN)
    with pytest.raises(ControllerError):
        ctl.reset(KIN.home_q_rad, GOAL, t_s)


def _bad_period(rig: Rig, corrupt, flag: Fault):
    """40 good periods, one corrupted one (a reported hold with `flag`), then a good one that moves again."""
    f = np.array([-10.0, 10.0, 0.0])
    rig.run(f, 40)
    q_before = rig.q.copy()
    res = rig.step_with(corrupt(rig.meas(f)))
    assert_reported_hold(res, q_before)
    assert res.diag.faults & flag, f"faults={res.diag.faults!r}, expected {flag!r}"
    res = rig.step(f)
    assert not res.diag.holding and res.diag.faults == Fault.NONE


def test_a_sample_from_the_future_is_a_fault():
    """Defect (vi): a sample stamped 10 s after t_s has a negative age and passed the stale check."""
    _bad_period(Rig("IAF-L"), lambda m: m._replace(t_sample_s=m.t_s + 10.0), Fault.SENSOR_TIME)


@pytest.mark.parametrize("n", [5, 7])
def test_joint_speeds_of_the_wrong_length_are_a_fault(n):
    """Defect (vii): qd of length 5 or 7 was accepted silently (it is only checked for finiteness)."""
    _bad_period(Rig("IAF-L"), lambda m: m._replace(qd_rad_s=np.zeros(n)), Fault.MALFORMED)


def test_measured_joint_angles_beyond_the_limits_are_a_fault():
    """Defect (viii): a measured q beyond a joint limit (0.05 rad past q5's and its tolerance, if the
    configuration has one), close to the reference (within the tracking limit)."""
    q0 = KIN.home_q_rad.copy()
    q0[4] = KIN.q_max_rad[4] - 0.05
    tol = getattr(ControllerConfig().safety, "joint_limit_tol_rad", 0.0)

    def corrupt(m):
        q = m.q_rad.copy()
        q[4] = KIN.q_max_rad[4] + tol + 0.05
        return m._replace(q_rad=q)

    _bad_period(Rig("IAF-L", q0=q0), corrupt, Fault.STATE_RANGE)


def test_measured_joint_angles_far_from_the_reference_are_a_fault():
    """Defect (ix): a measured q 0.5 rad from q_ref (inside the limits): the robot is not following."""

    def corrupt(m):
        q = m.q_rad.copy()
        q[0] += 0.5
        return m._replace(q_rad=q)

    _bad_period(Rig("IAF-L"), corrupt, Fault.TRACKING)
