"""`vaf bench axis-fidelity` runs, and its samplers put states where they say they do."""

from __future__ import annotations

import math

import numpy as np

from controller.axis_qp import AxisQpConfig
from controller.kinematics import Kinematics
from experiments.bench.axis_fidelity import BAND_M, ZONES, _exact_violation_m, _sampler, main, run


def test_sampled_states_lie_in_their_zone_band():
    kin = Kinematics()
    rng = np.random.default_rng(1)
    cfg = AxisQpConfig()
    found = 0
    draw = _sampler("column", cfg, kin, rng)
    for _ in range(20000):
        s = draw()
        if s is None:
            continue
        q, r = s
        p = kin.compute(q).p_world_grip
        assert 0.0 <= math.hypot(p[0], p[1]) - cfg.column_radius_m <= BAND_M
        assert r[2] == 0.0  # planar
        found += 1
        if found == 5:
            break
    assert found == 5


def test_exact_violation_is_zero_for_no_step_and_positive_for_a_step_into_the_column():
    kin = Kinematics()
    cfg = AxisQpConfig()
    q = kin.inverse_kinematics(np.array([0.26, 0.0, 0.45]), np.diag([-1.0, 1.0, -1.0]), kin.home_q_rad)
    assert _exact_violation_m("column", cfg, kin, q, np.zeros(6)) == 0.0
    J = kin.compute(q).J_grip
    dq = np.linalg.lstsq(J, np.array([-0.03, 0.0, 0.0, 0.0, 0.0, 0.0]), rcond=None)[0]  # 3 cm toward the axis
    assert _exact_violation_m("column", cfg, kin, q, dq) > 0.015


def test_the_bench_reports_every_zone(capsys):
    rows = run(3, 0, ["nlp-sqp"])
    assert [r.zone for r in rows] == list(ZONES) and all(r.n >= 1 for r in rows)
    assert main(["--states", "2", "--solvers", "nlp-sqp"]) == 0
    out = capsys.readouterr().out
    assert all(z in out for z in ZONES)
