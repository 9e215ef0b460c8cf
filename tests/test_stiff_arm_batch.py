"""StiffArmBatch gives, row by row, what each volunteer's own stiff-arm Operator gives, and refuses what it cannot.

Each row drives its own small plant (an admittance m dv/dt + d v = f with its own m and d, plain floats), so that
the rows' handle states, and with them the forces, differ and depend on the operators' earlier outputs. Forces,
neural targets, planned speed, heading, phase and the release are compared every period, for exact equality of
value (a zero's sign aside: the Operator adds the tremor, the force noise and the visual term, all exactly zero
here, where the batch does not).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import human_model as hm
from human_model.stiff_arm_batch import StiffArmBatch, unsupported

T_S = 0.004


def _quiet(v: hm.VolunteerParams, **changes) -> hm.VolunteerParams:
    return dataclasses.replace(v, tremor_amp_m=0.0, force_noise_N=0.0, **changes)


def _task(axis=(1.0, 0.0, 0.0), amplitude=0.05, freq=0.25, time_limit=3.0, **kw) -> hm.Task:
    return hm.Task(p_start_world=(0.5, 0.0, 0.45), p_goal_world=(0.5, 0.0, 0.45), mode="stiff_arm",
                   stiff_arm_axis=axis, stiff_arm_amplitude_m=amplitude, stiff_arm_freq_Hz=freq,
                   time_limit_s=time_limit, **kw)


def _compare(vols, task, plants, periods, starts) -> int:
    """Step N Operators and one batch side by side on the plants [(m, d)], from the starts; the periods run."""
    n = len(vols)
    ops = [hm.Operator(v, task, seed=100 + i) for i, v in enumerate(vols)]
    batch = StiffArmBatch(vols, task)
    P = np.array(starts, dtype=float)
    V = np.zeros((n, 3))
    for k in range(periods):
        t = 1.25 + k * T_S  # the clock needs not start at 0
        outs = [op.step(t, P[i].copy(), V[i].copy()) for i, op in enumerate(ops)]
        b = batch.step(t, P, V)
        F = np.array([o.force_world_N for o in outs])
        assert np.array_equal(b.force_world_N, F), f"period {k}: forces differ by {np.abs(b.force_world_N - F).max()}"
        assert np.array_equal(b.p_world_intended, np.array([o.diag.p_world_intended for o in outs])), f"period {k}"
        assert {o.released for o in outs} == {b.released}, f"period {k}"
        assert {o.diag.phase for o in outs} == {b.phase}
        assert all(o.diag.v_planned_m_s == b.v_planned_m_s for o in outs)
        assert all(np.array_equal(o.diag.heading, b.heading) for o in outs)
        if b.released:
            return k + 1
        for i, (m, d) in enumerate(plants):  # implicit Euler of the admittance
            V[i] = (V[i] + T_S / m * F[i]) / (1.0 + T_S * d / m)
            P[i] = P[i] + T_S * V[i]
    return periods


def test_rows_equal_the_operators_through_the_stroke_saturation_and_the_release() -> None:
    vols = hm.Population(5, seed=3).volunteers
    stiff = [_quiet(v, cocontraction_stiffness_N_per_m=k) for v, k in zip(vols, (1000.0, 2500.0, 4000.0, 8000.0, 9000.0))]
    stiff[4] = dataclasses.replace(stiff[4], peak_force_N=25.0)  # saturates against the heavy plant below
    plants = [(10.0, 100.0), (2.0, 20.0), (40.0, 400.0), (5.0, 30.0), (80.0, 2000.0)]
    starts = [(0.5, 0.0, 0.45), (0.45, 0.1, 0.40), (0.55, -0.05, 0.5), (0.5, 0.0, 0.45), (0.6, 0.2, 0.3)]
    task = _task(axis=(0.3, 0.8, 0.1), time_limit=6.0)
    n = _compare(stiff, task, plants, 2000, starts)
    assert n == 1501  # released at the time limit: 6 s / 4 ms, then the release period


def test_saturation_happens_in_the_comparison() -> None:
    """The saturated branch is exercised, not only the linear one (the first test's volunteer 4)."""
    v = _quiet(hm.Population(1, seed=3).volunteers[0], cocontraction_stiffness_N_per_m=9000.0, peak_force_N=25.0)
    batch = StiffArmBatch([v], _task(amplitude=0.2, freq=1.0))
    P, V = np.array([[0.5, 0.0, 0.45]]), np.zeros((1, 3))
    batch.step(0.0, P, V)
    out = batch.step(T_S, P + [[-0.05, 0.0, 0.0]], V)  # the handle lags the plan by 5 cm: K x 5 cm >> 25 N
    assert math.isclose(np.linalg.norm(out.force_world_N[0]), 25.0, rel_tol=1e-12)


@settings(max_examples=25, deadline=None)
@given(
    k=st.lists(st.floats(500.0, 10000.0), min_size=1, max_size=4),
    axis=st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)).filter(lambda a: math.hypot(*a) > 0.1),
    amplitude=st.floats(0.0, 0.3),
    freq=st.floats(0.05, 2.0),
    m=st.floats(1.0, 50.0),
    d=st.floats(10.0, 500.0),
)
def test_random_volunteers_tasks_and_plants(k, axis, amplitude, freq, m, d) -> None:
    vols = hm.Population(len(k), seed=7).volunteers
    stiff = [_quiet(v, cocontraction_stiffness_N_per_m=ki) for v, ki in zip(vols, k)]
    plants = [(m * (1 + i), d / (1 + i)) for i in range(len(k))]
    starts = [(0.5 + 0.01 * i, -0.02 * i, 0.45) for i in range(len(k))]
    task = _task(axis=axis, amplitude=amplitude, freq=freq, time_limit=0.6, keepout_radius_m=0.0)  # any stroke
    _compare(stiff, task, plants, 200, starts)


def test_what_it_cannot_step_is_refused_by_name() -> None:
    v = hm.Population(1, seed=1).volunteers[0]
    quiet = _quiet(v)
    assert unsupported([quiet], _task()) == ""
    assert "tremor" in unsupported([quiet, v], _task())  # the default volunteer trembles
    assert "stiff_arm_visual_correction" in unsupported([quiet], _task(stiff_arm_visual_correction=True))
    reach = hm.Task(p_start_world=(0.5, 0.0, 0.45), p_goal_world=(0.1, 0.5, 0.45))
    assert "reach" in unsupported([quiet], reach)
    with pytest.raises(hm.HumanModelError, match="tremor"):
        StiffArmBatch([v], _task())
    with pytest.raises(hm.HumanModelError, match="non-empty"):
        StiffArmBatch([], _task())


def test_bad_inputs_are_errors_naming_them() -> None:
    batch = StiffArmBatch([_quiet(hm.Population(1, seed=1).volunteers[0])] * 2, _task())
    good = np.array([[0.5, 0.0, 0.45], [0.5, 0.1, 0.45]])
    with pytest.raises(hm.HumanModelError, match=r"\(2, 3\)"):
        batch.step(0.0, good[:1], np.zeros((1, 3)))
    bad = good.copy()
    bad[1, 2] = math.nan
    with pytest.raises(hm.HumanModelError, match=r"rows \[1\]"):
        batch.step(0.0, bad, np.zeros((2, 3)))
    batch.step(0.0, good, np.zeros((2, 3)))
    with pytest.raises(hm.HumanModelError, match="must increase"):
        batch.step(0.0, good, np.zeros((2, 3)))
