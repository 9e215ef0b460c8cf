"""Tests of the joint reference generator (controller/joint_refs.py, ALGORITHM.md §9).

Jacobians come from a small DH model of the IRB140 (MODEL.md table), geometric form, checked
against finite differences here; no dependency on controller/kinematics.py.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import lsq_linear

from controller.errors import ConfigError, ControllerError
from controller.joint_refs import JOINT_REF_SOLVERS, JointRefConfig, JointReferenceGenerator, JointRefResult

Q_MIN = np.radians([-180.0, -90.0, -230.0, -200.0, -115.0, -400.0])
Q_MAX = np.radians([180.0, 110.0, 50.0, 200.0, 115.0, 400.0])
QD_MAX = np.radians([200.0, 200.0, 260.0, 360.0, 360.0, 450.0])
T = 0.004
Q_WORK = np.radians([0.0, 9.106, 1.887, 0.0, 79.007, 0.0])  # grip at (0.5, 0, 0.45), tool down

DH = ((0.070, 0.352, -math.pi / 2, 0.0), (0.360, 0.0, 0.0, -math.pi / 2), (0.0, 0.0, math.pi / 2, math.pi),
      (0.0, 0.380, -math.pi / 2, 0.0), (0.0, 0.0, math.pi / 2, 0.0), (0.0, 0.065, math.pi / 2, -math.pi / 2))
TOOL_M = 0.12  # grip point beyond the flange, along the flange normal


def dh_frames(q: np.ndarray) -> list[np.ndarray]:
    T_, frames = np.eye(4), [np.eye(4)]
    for (a, d, alpha, offset), qi in zip(DH, q):
        ct, stt, ca, sa = math.cos(qi + offset), math.sin(qi + offset), math.cos(alpha), math.sin(alpha)
        T_ = T_ @ np.array([[ct, -stt * ca, stt * sa, a * ct], [stt, ct * ca, -ct * sa, a * stt], [0, sa, ca, d], [0, 0, 0, 1]])
        frames.append(T_)
    return frames


def grip(q: np.ndarray) -> np.ndarray:
    frames = dh_frames(q)
    return frames[6][:3, 3] + TOOL_M * frames[5][:3, 2]


def jacobian(q: np.ndarray) -> np.ndarray:
    """(6, 6) geometric grip Jacobian [linear; angular]: column i = [z_{i-1} x (p - o_{i-1}); z_{i-1}]."""
    frames = dh_frames(q)
    p = frames[6][:3, 3] + TOOL_M * frames[5][:3, 2]
    J = np.zeros((6, 6))
    for i in range(6):
        z, o = frames[i][:3, 2], frames[i][:3, 3]
        J[:3, i] = np.cross(z, p - o)
        J[3:, i] = z
    return J


CFG = JointRefConfig()
ACCEL_STEP = QD_MAX / CFG.accel_time_s * T  # largest speed change per period [rad/s]
_GENS: dict[tuple, JointReferenceGenerator] = {}


def make_gen(**kwargs: object) -> JointReferenceGenerator:
    """A reset generator for JointRefConfig(**kwargs), built once per configuration."""
    key = tuple(sorted(kwargs.items()))
    if key not in _GENS:
        _GENS[key] = JointReferenceGenerator(JointRefConfig(**kwargs), Q_MIN, Q_MAX, QD_MAX, T)
    _GENS[key].reset()
    return _GENS[key]


def damped_solution(J: np.ndarray, v: np.ndarray, cfg: JointRefConfig) -> np.ndarray:
    """argmin |J qd - [v; 0]|²_W + lambda |qd|², without bounds (normal equations)."""
    W = np.diag([1.0, 1.0, 1.0] + [cfg.orientation_weight_m2] * 3)
    return np.linalg.solve(J.T @ W @ J + cfg.damping_m2 * np.eye(6), J.T @ W @ np.r_[v, 0.0, 0.0, 0.0])


def test_geometric_jacobian_matches_finite_differences() -> None:
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = rng.uniform(Q_MIN, Q_MAX)
        J_fd = np.column_stack([(grip(q + h) - grip(q - h)) / 2e-6 for h in np.eye(6) * 1e-6])
        assert np.allclose(jacobian(q)[:3], J_fd, atol=1e-8)


# --- configuration ---


@pytest.mark.parametrize(
    "kwargs",
    [
        {"solver": "cplex"},
        {"damping_m2": 0.0},
        {"margin_rad": -0.01},
        {"speed_scale": 0.0},
        {"speed_scale": 1.5},
        {"brake_distance_rad": math.nan},
        {"accel_time_s": -0.1},
        {"orientation_weight_m2": math.inf},
    ],
)
def test_config_rejects_bad_values_naming_them(kwargs: dict) -> None:
    name = next(iter(kwargs))
    with pytest.raises(ConfigError, match=name):
        JointRefConfig(**kwargs)


@given(st.floats(allow_nan=True, allow_infinity=True))
@settings(max_examples=100, deadline=None)
def test_speed_scale_accepted_iff_in_unit_interval(s: float) -> None:
    if 0.0 < s <= 1.0:
        assert JointRefConfig(speed_scale=s).speed_scale == s
    else:
        with pytest.raises(ConfigError, match=r"speed_scale=.* must be in \(0, 1\]"):
            JointRefConfig(speed_scale=s)


def test_constructor_and_step_reject_bad_shapes() -> None:
    with pytest.raises(ConfigError, match="q_max_rad"):
        JointReferenceGenerator(CFG, Q_MIN, Q_MAX[:3], QD_MAX, T)
    with pytest.raises(ConfigError, match="period_s"):
        JointReferenceGenerator(CFG, Q_MIN, Q_MAX, QD_MAX, 0.0)
    # Joint 6 at 450 deg/s needs 0.39 rad to stop at the default acceleration limit.
    with pytest.raises(ConfigError, match=r"brake_distance_rad=0.3 must be >= 0.392"):
        JointReferenceGenerator(JointRefConfig(brake_distance_rad=0.3), Q_MIN, Q_MAX, QD_MAX, T)
    JointReferenceGenerator(JointRefConfig(brake_distance_rad=0.3, speed_scale=0.8), Q_MIN, Q_MAX, QD_MAX, T)
    gen = make_gen()
    with pytest.raises(ControllerError, match="J"):
        gen.step(Q_WORK, jacobian(Q_WORK)[:3], np.zeros(3))


# --- tracking in the free interior ---


@given(st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3), st.floats(1e-4, 0.04))  # 0.048 m/s binds from rest
@settings(max_examples=100, deadline=None)
def test_interior_small_velocity_is_tracked_with_orientation_held(direction: list[float], speed: float) -> None:
    d = np.array(direction)
    if np.linalg.norm(d) < 1e-3:
        d = np.array([1.0, 0.0, 0.0])
    v = speed * d / np.linalg.norm(d)
    J = jacobian(Q_WORK)
    res = make_gen().step(Q_WORK, J, v)
    assert isinstance(res, JointRefResult) and not res.limited
    assert np.allclose(res.qd_ref_rad_s, damped_solution(J, v, CFG), atol=1e-9)
    assert np.allclose(res.v_achieved_m_s, J[:3] @ res.qd_ref_rad_s)
    assert np.linalg.norm(res.v_achieved_m_s - v) <= 3e-3 * speed  # damping costs < 0.3 % here
    assert np.linalg.norm(J[3:] @ res.qd_ref_rad_s) <= 1e-4 * speed  # [rad/s]
    assert np.allclose(res.q_ref_next_rad, Q_WORK + T * res.qd_ref_rad_s, atol=1e-15)


def test_from_rest_speed_ramps_at_the_acceleration_limit() -> None:
    gen, q = make_gen(), Q_WORK.copy()
    v = np.array([0.0, 0.5, 0.0])  # needs ~1 rad/s of joint 1: more than one period's change
    qd_prev = np.zeros(6)
    for k in range(60):
        res = gen.step(q, jacobian(q), v)
        assert np.all(np.abs(res.qd_ref_rad_s - qd_prev) <= ACCEL_STEP + 1e-9)
        qd_prev, q = res.qd_ref_rad_s, res.q_ref_next_rad
        if k == 0:
            assert res.limited
    assert not res.limited and np.linalg.norm(res.v_achieved_m_s - v) <= 5e-3 * np.linalg.norm(v)


# --- limits ---


def test_approaching_a_limit_brakes_smoothly_and_stops_at_the_margin() -> None:
    gen = make_gen()
    q = Q_WORK.copy()
    q[0] = Q_MAX[0] - CFG.margin_rad - 0.6  # 0.6 rad before the margin, driven by joint 1
    speeds = []
    for _ in range(600):
        p = grip(q)
        v = 0.8 * np.cross([0.0, 0.0, 1.0], p) / np.hypot(p[0], p[1])  # 0.8 m/s counter-clockwise
        res = gen.step(q, jacobian(q), v)
        assert res.q_ref_next_rad[0] <= Q_MAX[0] - CFG.margin_rad + 1e-12
        speeds.append(res.qd_ref_rad_s[0])
        q = res.q_ref_next_rad
    speeds = np.array(speeds)
    peak = int(np.argmax(speeds))
    assert speeds[peak] > 1.0
    drops = -np.diff(speeds[peak:])
    brake_step = QD_MAX[0] ** 2 / (2 * CFG.brake_distance_rad) * T  # a_b T [rad/s]
    assert np.all(drops >= -1e-12) and np.all(drops <= brake_step + 1e-9)  # monotone, at most a_b T
    assert np.sum(np.abs(drops - brake_step) < 1e-9) >= 0.9 * speeds[peak] / brake_step - 2  # riding the cap
    assert np.all(np.abs(np.diff(speeds)) <= ACCEL_STEP[0] + 1e-9)  # never a jump
    assert q[0] == pytest.approx(Q_MAX[0] - CFG.margin_rad, abs=1e-12) and speeds[-1] == 0.0  # stops on it
    assert res.limited


def test_inside_the_margin_it_cannot_go_deeper_but_can_leave() -> None:
    q = Q_WORK.copy()
    q[0] = Q_MAX[0] - 0.5 * CFG.margin_rad
    p = grip(q)
    ccw = np.cross([0.0, 0.0, 1.0], p) / np.hypot(p[0], p[1])
    deeper = make_gen().step(q, jacobian(q), 0.1 * ccw)
    assert deeper.qd_ref_rad_s[0] <= 0.0 and deeper.limited
    back = make_gen().step(q, jacobian(q), -0.05 * ccw)
    assert back.qd_ref_rad_s[0] < -0.05 and not back.limited


def test_speed_scale_caps_every_joint() -> None:
    gen = make_gen(speed_scale=0.25)
    q = Q_WORK.copy()
    for _ in range(100):
        res = gen.step(q, jacobian(q), np.array([0.0, 2.0, 0.0]))
        assert np.all(np.abs(res.qd_ref_rad_s) <= 0.25 * QD_MAX * (1 + 1e-12))
        q = res.q_ref_next_rad
    assert res.limited and abs(res.qd_ref_rad_s[0]) == pytest.approx(0.25 * QD_MAX[0])


@pytest.mark.parametrize("pose", ["wrist", "stretched"])
def test_near_a_singularity_speeds_stay_bounded(pose: str) -> None:
    q = Q_WORK.copy()
    if pose == "wrist":
        q[4] = 1e-4  # q5 ~ 0: joints 4 and 6 aligned
        direction = np.cross(jacobian(q)[3:, 3], [0.0, 0.0, 1.0])  # needs the lost wrist direction
    else:
        q[2] = -math.pi / 2 + 1e-3  # forearm in line with the upper arm
        p, shoulder = grip(q), dh_frames(q)[1][:3, 3]
        direction = p - shoulder  # straight out of the reach
    v = 0.5 * direction / np.linalg.norm(direction)
    gen, qd_prev = make_gen(), np.zeros(6)
    for _ in range(100):
        res = gen.step(q, jacobian(q), v)
        qd = res.qd_ref_rad_s
        assert np.all(np.isfinite(qd)) and np.all(np.abs(qd) <= QD_MAX * (1 + 1e-12))
        assert np.all(np.abs(qd - qd_prev) <= ACCEL_STEP + 1e-9)  # no jump
        qd_prev, q = qd, res.q_ref_next_rad
    assert np.linalg.norm(res.v_achieved_m_s) < 0.5  # it slows down instead


# --- bad input and safety net ---


def test_non_finite_velocity_or_jacobian_brakes_to_a_stop() -> None:
    for bad in ("v", "J"):
        gen, q = make_gen(), Q_WORK.copy()
        for _ in range(30):  # get moving
            res = gen.step(q, jacobian(q), np.array([0.0, 0.3, 0.0]))
            q = res.q_ref_next_rad
        qd_prev = res.qd_ref_rad_s
        assert np.abs(qd_prev).max() > 0.3
        for _ in range(60):
            J = jacobian(q)
            v = np.array([0.0, 0.3, 0.0])
            if bad == "v":
                v[1] = math.nan
            else:
                J[2, 3] = math.inf
            res = gen.step(q, J, v)
            assert res.limited and np.all(np.isfinite(res.q_ref_next_rad)) and np.all(np.isfinite(res.v_achieved_m_s))
            assert np.all(np.abs(res.qd_ref_rad_s - qd_prev) <= ACCEL_STEP + 1e-9)
            if bad == "J":  # nothing known about the motion: every joint brakes on its own
                assert np.all(np.abs(res.qd_ref_rad_s) <= np.abs(qd_prev) + 1e-12)
                assert not res.v_achieved_m_s.any()
            qd_prev, q = res.qd_ref_rad_s, res.q_ref_next_rad
        assert np.allclose(qd_prev, 0.0, atol=1e-12)  # at rest


def test_non_finite_q_ref_holds_the_last_reference() -> None:
    gen = JointReferenceGenerator(CFG, Q_MIN, Q_MAX, QD_MAX, T)
    bad = Q_WORK.copy()
    bad[2] = math.nan
    with pytest.raises(ControllerError, match="no previous reference"):
        gen.step(bad, jacobian(Q_WORK), np.zeros(3))
    last = gen.step(Q_WORK, jacobian(Q_WORK), np.array([0.0, 0.01, 0.0]))
    held = gen.step(bad, jacobian(Q_WORK), np.array([0.0, 0.01, 0.0]))
    assert held.limited and np.array_equal(held.q_ref_next_rad, last.q_ref_next_rad) and not held.qd_ref_rad_s.any()


def test_reset_restarts_from_rest() -> None:
    gen, q = make_gen(), Q_WORK.copy()
    for _ in range(40):
        q = gen.step(q, jacobian(q), np.array([0.0, 0.4, 0.0])).q_ref_next_rad
    gen.reset()
    res = gen.step(q, jacobian(q), np.array([0.0, -0.4, 0.0]))
    assert np.all(np.abs(res.qd_ref_rad_s) <= ACCEL_STEP + 1e-9)


@pytest.mark.parametrize("solver", ["box", "daqp"])
def test_a_wild_or_crashing_solver_brakes_within_every_limit(monkeypatch: pytest.MonkeyPatch, solver: str) -> None:
    """A solver answer far outside the bounds (as its own check reports it) is rejected like a crash: the joints
    brake at the acceleration limit, and every limit holds."""
    gen = JointReferenceGenerator(JointRefConfig(solver=solver), Q_MIN, Q_MAX, QD_MAX, T)
    real_solve = gen._solve

    def wild() -> bool:
        ok = real_solve()
        gen._qd[:] = gen._q_next[:] = gen._qd_next[:] = 1e3  # far outside every bound...
        gen._info[1] = 1e3 - float(gen._hi.max())  # ...as the check after the solve measures it
        return ok

    def crash() -> bool:
        raise RuntimeError("solver crashed")

    for fake in (wild, crash):
        q = Q_WORK.copy()
        q[0] = Q_MAX[0] - CFG.margin_rad - 0.4  # toward the limit of joint 1
        gen.reset()
        for _ in range(30):  # get moving toward the limit
            res = gen.step(q, jacobian(q), 0.3 * np.cross([0.0, 0.0, 1.0], grip(q)) / 0.5)
            q = res.q_ref_next_rad
        qd_prev = res.qd_ref_rad_s
        assert qd_prev[0] > 0.3
        monkeypatch.setattr(gen, "_solve", fake)
        for _ in range(200):
            res = gen.step(q, jacobian(q), np.array([0.0, 0.1, 0.0]))
            assert res.limited and res.status == "failed"
            assert np.all(res.q_ref_next_rad <= Q_MAX) and np.all(res.q_ref_next_rad >= Q_MIN)
            assert np.all(np.abs(res.qd_ref_rad_s - qd_prev) <= ACCEL_STEP + 1e-9)
            assert np.all(np.abs(res.qd_ref_rad_s) <= QD_MAX * (1 + 1e-12))
            assert res.q_ref_next_rad[0] <= Q_MAX[0] - CFG.margin_rad + 1e-12  # the caps still hold
            assert np.all(np.abs(res.qd_ref_rad_s) <= np.abs(qd_prev) + 1e-12)  # braking
            qd_prev, q = res.qd_ref_rad_s, res.q_ref_next_rad
        assert not qd_prev.any()
        monkeypatch.undo()


# --- random states and velocity sequences ---


finite_v = st.lists(st.floats(-1.5, 1.5), min_size=3, max_size=3).map(np.array)
odd_v = st.sampled_from([np.full(3, math.nan), np.array([math.inf, 0.0, 0.0]), np.array([0.0, -1e9, 1e9]), np.zeros(3)])
joint_states = st.lists(
    st.one_of(st.floats(0.0, 1.0), st.sampled_from([0.0, 1.0])), min_size=6, max_size=6
).map(lambda u: Q_MIN + np.array(u) * (Q_MAX - Q_MIN))


@given(joint_states, st.lists(st.one_of(finite_v, odd_v), min_size=1, max_size=12))
@settings(max_examples=120, deadline=None)
def test_random_sequences_respect_every_limit(q0: np.ndarray, velocities: list[np.ndarray]) -> None:
    gen, q, qd_prev = make_gen(), q0, np.zeros(6)
    for v in velocities:
        res = gen.step(q, jacobian(q), v)
        q_next, qd = res.q_ref_next_rad, res.qd_ref_rad_s
        assert np.all(np.isfinite(q_next)) and np.all(np.isfinite(qd)) and np.all(np.isfinite(res.v_achieved_m_s))
        assert np.all(q_next >= Q_MIN) and np.all(q_next <= Q_MAX)
        assert np.all(np.abs(qd) <= QD_MAX * (1 + 1e-12))
        assert np.allclose(q_next, q + T * qd, atol=1e-12)
        assert np.all(np.abs(qd - qd_prev) <= ACCEL_STEP + 1e-9)  # never a jump, braking included
        if not np.all(np.isfinite(v)):
            assert res.limited
        qd_prev, q = qd, q_next


@pytest.mark.parametrize("solver", JOINT_REF_SOLVERS)
def test_qp_matches_bounded_least_squares(solver: str) -> None:
    """Against scipy's BVLS on the same bounds; a solver answer outside them is caught (braking)."""
    rng = np.random.default_rng(5)
    tol = 1e-6 if solver == "osqp" else 1e-9  # OSQP is a first-order method
    W = np.sqrt([1.0, 1.0, 1.0] + [CFG.orientation_weight_m2] * 3)
    n_match = 0
    for _ in range(30):
        q = rng.uniform(Q_MIN + 0.1, Q_MAX - 0.1)
        J, v = jacobian(q), rng.normal(scale=0.3, size=3)
        gen = make_gen(solver=solver)
        res = gen.step(q, J, v)  # from rest: bounds are +-one period's acceleration
        lo, hi = -ACCEL_STEP, ACCEL_STEP
        A = np.vstack([W[:, None] * J, math.sqrt(CFG.damping_m2) * np.eye(6)])
        b = np.r_[W * np.r_[v, 0.0, 0.0, 0.0], np.zeros(6)]
        ref = lsq_linear(A, b, bounds=(lo, hi), method="bvls", tol=1e-15).x
        if solver == "qrqp" and not np.allclose(res.qd_ref_rad_s, ref, atol=tol):
            assert res.limited and not res.qd_ref_rad_s.any()  # qrqp failed: caught, braking from rest
            continue
        assert np.allclose(res.qd_ref_rad_s, ref, atol=tol)
        n_match += 1
    assert n_match >= 20


def test_a_reference_beyond_a_limit_is_not_snapped_back():
    """Starting past a joint limit (e.g. a model limit tighter than the hardware's) must not make q_ref jump."""
    q_min = np.deg2rad([-180, -90, -230, -200, -115, -400.0])
    q_max = np.deg2rad([180, 110, 50, 200, 115, 400.0])
    qd_max = np.deg2rad([200, 200, 260, 360, 360, 450.0])
    gen = JointReferenceGenerator(JointRefConfig(), q_min, q_max, qd_max, 0.004)
    q = np.array([0.0, 0.3, -0.2, 0.0, q_max[4] + 0.05, 0.0])
    J = np.vstack([np.eye(3, 6), np.eye(3, 6, 3)])
    for _ in range(5):
        out = gen.step(q, J, np.zeros(3))
        assert np.all(np.abs(out.qd_ref_rad_s) <= qd_max + 1e-12)
        assert out.q_ref_next_rad[4] <= q[4] + 1e-12  # no deeper
        assert abs(out.q_ref_next_rad[4] - q[4]) <= qd_max[4] * 0.004 + 1e-12  # and no jump
        q = out.q_ref_next_rad
