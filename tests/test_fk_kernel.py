"""Tests of the compiled forward kinematics (controller/fk_kernel.py).

Judges: the CasADi Function it mirrors (KinematicStateFunction, 1e-14 per entry), Pinocchio (1e-12), central finite
differences of its own grip position (the linear Jacobian rows) and rotation (the angular rows), and orthonormality.
Joint states: hypothesis, uniform within the joint limits and up to 2 pi beyond them. Also: what chain_constants
refuses, a representable but different chain (hinge anchors, two hinges on one body, a rotated body), calls from
inside another numba function. The worst disagreements and the timing are printed, not asserted (pytest -s).
"""

from __future__ import annotations

import math
import timeit
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numba import njit

from controller import fk_kernel as F
from controller.casadi_kinematics import CasadiKinematicsError, KinematicStateFunction
from controller.kinematics import MJCF_PATH, Kinematics, KinematicsError

KIN = Kinematics(engine="pinocchio")
Q_MIN, Q_MAX = KIN.limits.q_min_rad, KIN.limits.q_max_rad
FK = F.FkKernel()
REF = KinematicStateFunction()
CHAIN = FK.chain
TOL_CASADI = 1e-14
TOL_PINOCCHIO = 1e-12
TOL_FD = 1e-7
H_FD = 1e-6  # [rad] central-difference step: truncation ~h² ~1e-12, rounding ~eps / h ~1e-10
MXML = MJCF_PATH.read_text()


def joint_states(lo: np.ndarray, hi: np.ndarray) -> st.SearchStrategy[np.ndarray]:
    return st.tuples(*(st.floats(float(a), float(b), allow_nan=False) for a, b in zip(lo, hi))).map(
        lambda t: np.array(t, dtype=float))


WITHIN = joint_states(Q_MIN, Q_MAX)
BEYOND = joint_states(Q_MIN - 2 * math.pi, Q_MAX + 2 * math.pi)


def flat(state) -> np.ndarray:
    return np.concatenate([np.ravel(x) for x in state])


def kernel_state(q: np.ndarray, chain: np.ndarray = CHAIN) -> np.ndarray:
    out = np.full(F.N_STATE, np.nan)
    F.state_into(q, chain, out)
    return out


def kernel_grip(q: np.ndarray) -> np.ndarray:
    out = np.full(3, np.nan)
    F.grip_into(q, CHAIN, out)
    return out


def tmp_mjcf(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "robot.xml"
    path.write_text(text)
    return path


def replace_once(text: str, old: str, new: str) -> str:
    assert text.count(old) == 1, old
    return text.replace(old, new)


# --- against CasADi and Pinocchio ---


@pytest.mark.parametrize("region", ["within", "beyond"])
def test_matches_casadi(region):
    worst = {"state": 0.0, "grip": 0.0}

    @settings(max_examples=400, deadline=None)
    @given(q=WITHIN if region == "within" else BEYOND)
    def check(q):
        s = kernel_state(q)
        err = float(np.max(np.abs(s - flat(REF.state(q)))))
        err_grip = float(np.max(np.abs(kernel_grip(q) - REF.grip_position(q))))
        worst["state"], worst["grip"] = max(worst["state"], err), max(worst["grip"], err_grip)
        assert err <= TOL_CASADI
        assert err_grip <= TOL_CASADI

    check()
    print(f"\nvs CasADi ({region} the limits): worst |state_into - state| = {worst['state']:.3g}, "
          f"worst |grip_into - grip_position| = {worst['grip']:.3g}")


def test_matches_pinocchio():
    worst = [0.0]

    @settings(max_examples=300, deadline=None)
    @given(q=st.one_of(WITHIN, BEYOND))
    def check(q):
        err = float(np.max(np.abs(kernel_state(q) - flat(KIN.compute(q)))))
        worst[0] = max(worst[0], err)
        assert err <= TOL_PINOCCHIO
        assert np.max(np.abs(kernel_grip(q) - KIN.grip_position(q))) <= TOL_PINOCCHIO

    check()
    print(f"\nvs Pinocchio: worst |state_into - compute| = {worst[0]:.3g}")


def test_home_pose_and_wrapper():
    q = KIN.home_q_rad
    s, ref = FK.state(q), REF.state(q)
    for a, b in zip(s, ref):
        assert a.shape == b.shape
        np.testing.assert_allclose(a, b, rtol=0, atol=TOL_CASADI)
    np.testing.assert_allclose(s.p_world_grip, [0.50, 0.0, 0.45], atol=1e-5)  # the keyframe's comment
    np.testing.assert_array_equal(FK.grip_position(list(q)), kernel_grip(q))
    s2 = FK.state(q)
    assert not np.shares_memory(s.J_grip, s2.J_grip)  # fresh arrays on each call
    with pytest.raises(KinematicsError, match="6 joint angles"):
        FK.state(np.zeros(5))


# --- internal consistency ---


@settings(max_examples=150, deadline=None)
@given(q=st.one_of(WITHIN, BEYOND))
def test_jacobian_by_finite_differences(q):
    s = kernel_state(q)
    J = s[F.OUT_J:F.OUT_J + 36].reshape(6, 6)
    R = s[F.OUT_R_GRIP:F.OUT_R_GRIP + 9].reshape(3, 3)
    for i in range(6):
        e = np.zeros(6)
        e[i] = H_FD
        dp = (kernel_grip(q + e) - kernel_grip(q - e)) / (2 * H_FD)
        np.testing.assert_allclose(J[:3, i], dp, rtol=0, atol=TOL_FD)
        # angular: [w]x = dR/dq_i Rᵀ
        Rp = kernel_state(q + e)[F.OUT_R_GRIP:F.OUT_R_GRIP + 9].reshape(3, 3)
        Rm = kernel_state(q - e)[F.OUT_R_GRIP:F.OUT_R_GRIP + 9].reshape(3, 3)
        W = (Rp - Rm) / (2 * H_FD) @ R.T
        np.testing.assert_allclose([W[2, 1], W[0, 2], W[1, 0]], J[3:, i], rtol=0, atol=TOL_FD)
    np.testing.assert_allclose(np.linalg.norm(J[3:], axis=0), 1.0, rtol=0, atol=1e-14)


@settings(max_examples=200, deadline=None)
@given(q=st.one_of(WITHIN, BEYOND))
def test_rotations_orthonormal(q):
    s = kernel_state(q)
    for k in (F.OUT_R_GRIP, F.OUT_R_SENSOR):
        R = s[k:k + 9].reshape(3, 3)
        np.testing.assert_allclose(R.T @ R, np.eye(3), rtol=0, atol=1e-14)
        assert abs(np.linalg.det(R) - 1.0) <= 1e-14


def test_chain_constants_layout():
    c = CHAIN
    assert c.dtype == np.float64 and c.flags.c_contiguous and c.shape[1] == F.ROW
    n_ops = int(c[0, F.HEAD_N_OPS])
    assert c.shape[0] == 1 + n_ops
    ops = c[1:, F.COL_OP]
    assert np.count_nonzero(ops == F.OP_BODY) == 9  # base, link1..link6, ft300, handle
    hinges = c[1:][ops == F.OP_HINGE]
    np.testing.assert_array_equal(hinges[:, F.COL_INDEX], np.arange(6))
    np.testing.assert_allclose(np.linalg.norm(hinges[:, F.COL_VEC:F.COL_VEC + 3], axis=1), 1.0, atol=1e-15)
    assert sorted(c[1:][ops == F.OP_SITE][:, F.COL_INDEX]) == [F.OUT_P_GRIP, F.OUT_P_SENSOR]
    assert (c[0, F.HEAD_NQ], c[0, F.HEAD_SHOULDER], c[0, F.HEAD_WRIST]) == (6, 1, 4)


# --- other MJCF files ---


@pytest.mark.parametrize("old, new, message", [
    ('<body name="link3" pos="0 0 0.36"', '<body name="link3" pos="0 0 0.36" euler="0 0 0.1"', "euler"),
    ('<site name="grip" pos="0 0 0.09"', '<joint name="j7" axis="0 0 1"/><site name="grip" pos="0 0 0.09"',
     "7 hinges"),
    ('<site name="ft_sensor" pos="0 0 0.0415" size="0.006" rgba="0 0.6 1 1"/>', "", "site 'ft_sensor'"),
    ('<joint name="j5"', '<joint name="j5b"', "'j5'"),
    ('<joint name="j4" axis="1 0 0"', '<joint name="j4" type="slide" axis="1 0 0"', "slide"),
])
def test_refuses_what_it_cannot_represent(tmp_path, old, new, message):
    path = tmp_mjcf(tmp_path, replace_once(MXML, old, new))
    with pytest.raises(CasadiKinematicsError, match=message):
        F.chain_constants(path)
    with pytest.raises(CasadiKinematicsError):
        F.FkKernel(path)


def test_a_different_chain_matches_casadi(tmp_path):
    """Hinge anchors off the body origin, a non-unit axis, two hinges on one body, a rotated body: still CasADi's."""
    j6_line = ('<joint name="j6" axis="1 0 0" range="-6.98132 6.98132" armature="0.05" actuatorfrcrange="-30 30" '
               'actuatorgravcomp="true"/>')
    j5_line = ('<joint name="j5" axis="0 1 0" range="-2.00713 2.00713" armature="0.1" actuatorfrcrange="-60 60" '
               'actuatorgravcomp="true"/>')
    text = replace_once(MXML, '<joint name="j3" axis="0 1 0"', '<joint name="j3" axis="0 1 0" pos="0.01 -0.02 0.03"')
    text = replace_once(text, '<joint name="j4" axis="1 0 0"', '<joint name="j4" axis="1 0.2 -0.1" pos="0 0.01 0"')
    text = replace_once(text, j6_line, "")  # j6 moves to link5, after j5, with another axis and an anchor
    text = replace_once(text, j5_line, j5_line + '<joint name="j6" axis="0 0 1" pos="0.02 0 0"/>')
    text = replace_once(text, '<body name="link6" pos="0.065 0 0"',
                        '<body name="link6" pos="0.065 0 0" quat="0.9 0.1 -0.2 0.3"')
    path = tmp_mjcf(tmp_path, text)
    chain = F.chain_constants(path)
    ops = chain[1:, F.COL_OP]
    body_rows = np.flatnonzero(ops == F.OP_BODY)
    assert any(b + 2 < len(ops) and ops[b + 1] == ops[b + 2] == F.OP_HINGE for b in body_rows)  # two on link5
    ref = KinematicStateFunction(path)
    rng = np.random.default_rng(7)
    worst = 0.0
    for q in rng.uniform(-2 * math.pi, 2 * math.pi, size=(300, 6)):
        err = float(np.max(np.abs(kernel_state(q, chain) - flat(ref.state(q)))))
        worst = max(worst, err)
        assert err <= TOL_CASADI
    print(f"\nmodified chain vs CasADi: worst {worst:.3g}")


# --- from numba code ---


@njit
def _twice_and_grip(q1, q2, chain, out1, out2, grip):
    F.state_into(q1, chain, out1)
    F.state_into(q2, chain, out2)
    F.grip_into(q1, chain, grip)
    return out1[0] + out2[0] + grip[0]


@njit
def _state_loop(q, chain, out, n):
    for k in range(n):
        q[0] = 1e-9 * k  # (a changing input: nothing to hoist out of the loop)
        F.state_into(q, chain, out)
    return out[0]


def test_callable_from_numba():
    q1, q2 = KIN.home_q_rad, np.linspace(-1.0, 1.0, 6)
    out1, out2, grip = np.zeros(F.N_STATE), np.zeros(F.N_STATE), np.zeros(3)
    total = _twice_and_grip(q1, q2, CHAIN, out1, out2, grip)
    np.testing.assert_array_equal(out1, kernel_state(q1))
    np.testing.assert_array_equal(out2, kernel_state(q2))
    np.testing.assert_array_equal(grip, kernel_state(q1)[:3])
    assert total == out1[0] + out2[0] + grip[0]


# --- timing (printed) ---


def test_timing_report():
    q, out, grip = KIN.home_q_rad.copy(), np.zeros(F.N_STATE), np.zeros(3)
    n = 20000
    rows = {
        "state_into (direct)": lambda: F.state_into(q, CHAIN, out),
        "FkKernel.state": lambda: FK.state(q),
        "KinematicStateFunction.state": lambda: REF.state(q),
        "grip_into (direct)": lambda: F.grip_into(q, CHAIN, grip),
        "FkKernel.grip_position": lambda: FK.grip_position(q),
        "KinematicStateFunction.grip_position": lambda: REF.grip_position(q),
    }
    print()
    for name, fn in rows.items():
        t = min(timeit.repeat(fn, number=n, repeat=3)) / n
        print(f"{name:40s} {t * 1e6:6.2f} µs per call")
    loop = _twice_and_grip
    loop(q, q, CHAIN, out, out.copy(), grip)
    out2 = out.copy()
    t = min(timeit.repeat(lambda: loop(q, q, CHAIN, out, out2, grip), number=n, repeat=3)) / n
    print(f"{'njit: 2 state_into + 1 grip_into':40s} {t * 1e6:6.2f} µs per call (one dispatch)")
    _state_loop(q.copy(), CHAIN, out, 1)
    t = min(timeit.repeat(lambda: _state_loop(q.copy(), CHAIN, out, n), number=1, repeat=3)) / n
    print(f"{'state_into inside numba (no dispatch)':40s} {t * 1e6:6.2f} µs per call")
