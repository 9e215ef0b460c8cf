"""The constrained axis as an NLP with exact kinematics (controller/axis_nlp.py): same answer as the QP where
the zones are far, the exact zones hold where they bind, fallbacks, configuration and the closed loop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.axis_nlp import AxisNlp
from controller.axis_qp import NLP_SOLVERS, AxisQp, AxisQpConfig
from controller.config import ControllerConfig
from controller.controller import AdmittanceController
from controller.errors import ConfigError
from controller.force import G_WORLD_M_S2
from controller.kinematics import Kinematics
from controller.types import Measurement

KIN = Kinematics()
LIMITS = (KIN.q_min_rad, KIN.q_max_rad, KIN.qd_max_rad_s)
T = 0.004
NLP = {s: AxisNlp(AxisQpConfig(solver=s), *LIMITS, T) for s in NLP_SOLVERS}
QP = AxisQp(AxisQpConfig(), *LIMITS, T)


def solve(solver, q, r):
    st = KIN.compute(q)
    return solver.solve(q, st.J_grip, np.asarray(r, float), st.p_world_grip, st.p_world_shoulder)


def angle_deg(a, b) -> float:
    return math.degrees(math.acos(min(1.0, max(-1.0, float(np.dot(a, b))))))


@pytest.mark.parametrize("name", NLP_SOLVERS)
def test_far_from_every_zone_the_nlp_gives_the_qp_axis(name):
    rng = np.random.default_rng(3)
    nlp = NLP[name]
    checked = 0
    for _ in range(40):
        q = KIN.home_q_rad + rng.uniform(-0.3, 0.3, 6) * np.array([1.0, 0.3, 0.3, 0.5, 0.3, 0.5])
        st = KIN.compute(q)
        rho = math.hypot(*st.p_world_grip[:2])
        if rho < 0.35 or np.linalg.norm(st.p_world_grip - st.p_world_shoulder) > 0.6:
            continue  # a zone within reach of the 3 cm step: the two may differ there
        r = rng.normal(size=3)
        a, b = solve(QP, q, r), solve(nlp, q, r)
        if a.status != "optimal":
            continue
        assert b.status == "optimal"
        assert angle_deg(a.v1, b.v1) < 1e-4
        checked += 1
    assert checked >= 10


@pytest.mark.parametrize("name", NLP_SOLVERS)
def test_near_the_column_the_exact_zone_holds_at_the_look_ahead_step(name):
    """Pushing straight at the column from just outside it: the NLP's step keeps the exact distance >= radius."""
    cfg = AxisQpConfig(solver=name)
    nlp = AxisNlp(cfg, *LIMITS, T)
    q = KIN.inverse_kinematics(np.array([0.27, 0.0, 0.45]), np.diag([-1.0, 1.0, -1.0]), KIN.home_q_rad)
    for r in ([-1.0, 0.0, 0.0], [-1.0, 0.4, 0.0], [-1.0, -0.7, 0.0]):
        res = solve(nlp, q, r)
        assert res.status in ("optimal", "fallback_zero_step")
        p1 = KIN.grip_position(q + res.dq_rad)
        assert math.hypot(p1[0], p1[1]) >= cfg.column_radius_m - 1e-6
        assert np.all(res.dq_rad >= -KIN.qd_max_rad_s * cfg.horizon_s - 1e-9)
        assert float(np.dot(res.v1, np.array(r) / np.linalg.norm(r))) >= -1e-9  # never against r


def test_bad_input_and_injected_failures_fall_back():
    nlp = NLP["nlp-sqp"]
    q = KIN.home_q_rad.copy()
    assert solve(nlp, q, [0.0, 0.0, 0.0]).status == "fallback_bad_input"
    q_bad = q.copy()
    q_bad[2] = math.nan
    st = KIN.compute(q)
    assert nlp.solve(q_bad, st.J_grip, np.array([1.0, 0, 0]), st.p_world_grip, st.p_world_shoulder).status == "fallback_bad_input"
    nlp.fail_solves = True
    try:
        res = solve(nlp, q, [0.0, 1.0, 0.0])
        assert res.status == "fallback_solver_failed" and res.fallback and np.allclose(res.v1, [0.0, 1.0, 0.0])
    finally:
        nlp.fail_solves = False
    assert solve(nlp, q, [0.0, 1.0, 0.0]).status == "optimal"


def test_configuration_lists_the_nlp_solvers():
    assert ControllerConfig.loads('[qp]\nsolver = "nlp-ipopt"').qp.solver == "nlp-ipopt"
    with pytest.raises(ConfigError, match="'nlp-ipopt', 'nlp-sqp'"):
        ControllerConfig.loads('[qp]\nsolver = "ipopt"')


def test_the_vaf_with_the_nlp_axis_guides_within_the_cap():
    ctl = AdmittanceController(ControllerConfig.loads('[qp]\nsolver = "nlp-sqp"'), KIN)
    q = KIN.home_q_rad.copy()
    R = KIN.compute(q).R_world_sensor
    weight = KIN.handle_mass_kg * G_WORLD_M_S2
    ctl.tare(np.concatenate([R.T @ weight, np.zeros(3)]), q)
    ctl.reset(q, np.array([0.1, 0.5, 0.45]), 0.0)
    t = 0.0
    for _ in range(300):
        t += T
        R = KIN.compute(q).R_world_sensor
        w = np.concatenate([R.T @ (np.array([-5.0, 20.0, 0.0]) + weight), np.zeros(3)])
        res = ctl.step(Measurement(t, w, t, q, np.zeros(6)))
        assert not res.diag.holding and res.diag.law.qp_status == "optimal"
        assert np.linalg.norm(KIN.grip_position(res.command.q_ref_rad) - KIN.grip_position(q)) / T <= 0.25 + 1e-9
        q = res.command.q_ref_rad
    assert KIN.grip_position(q)[1] > 0.1  # it moved toward the goal side


def test_a_failed_nlp_solve_falls_back_to_the_qp_axis_and_is_counted():
    from sim.fault_tally import AXIS_NLP_FAILED

    nlp = AxisNlp(AxisQpConfig(solver="nlp-sqp"), *LIMITS, T)
    q = KIN.home_q_rad.copy()
    r = [0.3, 1.0, 0.0]
    qp_axis = solve(QP, q, r).v1

    def broken() -> None:
        raise RuntimeError("solver crashed")

    nlp._eval = broken  # a solver that errs (not the fault-injection switch, which fails the QP too)
    res = solve(nlp, q, r)
    assert res.status == AXIS_NLP_FAILED and res.fallback and angle_deg(res.v1, qp_axis) < 1e-9


def test_a_cold_start_begins_at_the_qp_answer_and_a_warm_one_at_the_last_answer():
    nlp = AxisNlp(AxisQpConfig(solver="nlp-sqp"), *LIMITS, T)
    q = KIN.inverse_kinematics(np.array([0.27, 0.05, 0.45]), np.diag([-1.0, 1.0, -1.0]), KIN.home_q_rad)
    r = np.array([-1.0, 0.2, 0.0])
    starts = []
    real_eval = nlp._eval

    def recording_eval() -> None:
        starts.append(nlp._x0.copy())
        real_eval()

    nlp._eval = recording_eval
    first = solve(nlp, q, r)
    second = solve(nlp, q, r)
    assert first.status == second.status == "optimal"
    assert np.allclose(starts[0], solve(QP, q, r).dq_rad, atol=1e-12)  # cold: the QP's step
    assert np.array_equal(starts[1], first.dq_rad)  # warm: the previous answer
    nlp.reset()
    solve(nlp, q, r)
    assert np.allclose(starts[2], starts[0], atol=1e-12)  # cold again after a reset
    ipopt = AxisNlp(AxisQpConfig(solver="nlp-ipopt"), *LIMITS, T)
    assert solve(ipopt, q, r).status == "optimal" and not ipopt._qp_start  # interior start: dq = 0
