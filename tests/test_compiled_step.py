"""The compiled period (controller/compiled_step.py) against the reference controller code, period by period.

Two controllers of the same configuration, one with engine "compiled" and one with "reference", each in its own
closed loop with a perfect servo (measured q = last q_ref) and the same scripted operator: pushes in every
direction, toward the column, the box, the reach limit and a joint limit (limits, the speed cap and the speed
guard act), and a fault schedule (non-finite and out-of-range readings, stale and future samples, clock glitches,
a force over the limit, a released enabling switch with a bias, tracking and range faults, malformed
measurements, set_goal, tare and reset mid-run). Every output of every period must agree: floats to 1e-9 (the
compiled code computes three-value norms with sqrt(x² + y² + z²), Python's math.hypot differs by ~1 ulp), every
flag, status and name exactly. The compiled code must also have handled most periods itself.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controller import compiled_step
from controller.compiled_step import CompiledPeriod, supports
from controller.config import AdmittanceConfig, ControllerConfig, VafConfig
from controller.controller import AdmittanceController
from controller.force import G_WORLD_M_S2
from controller.kinematics import Kinematics
from controller.types import Measurement, StepResult
from controller.vaf import ConstantLaw

T = 0.004
KIN = Kinematics()
Q0 = KIN.home_q_rad.copy()
P0 = KIN.compute(Q0).p_world_grip
GOAL = np.array([0.0, 0.5, P0[2]])
BIAS = np.array([1.5, -2.0, 0.8])
TOL = 1e-9


def _vaf(**vaf) -> ControllerConfig:
    return ControllerConfig(vaf=VafConfig(**vaf))


CONFIGS = {
    "VAF": ControllerConfig.preset("VAF"),
    "IAF-L": ControllerConfig.preset("IAF-L"),
    "IAF-H": ControllerConfig.preset("IAF-H"),
    "VAF goal axis, no QP, symmetric": _vaf(axis="goal", constraint_qp=False, asymmetric_damping=False),
    "VAF mass ellipsoid, rate limits": _vaf(mass_mode="ellipsoid", d_rate_max_Ns_per_m_s=2000.0,
                                            m_rate_max_kg_s=200.0),
    "VAF spatial": ControllerConfig(admittance=AdmittanceConfig(planar=False)),
    "IAF spatial": ControllerConfig(admittance=AdmittanceConfig(law="constant", planar=False)),
}


def reading(f_hand_world, q, bias=BIAS) -> np.ndarray:
    """F = R_world_sensorᵀ (f_hand + m g) + bias, zero torque (the sim's sensor convention)."""
    R = KIN.compute(q).R_world_sensor
    F = R.T @ (np.asarray(f_hand_world, float) + KIN.handle_mass_kg * G_WORLD_M_S2) + bias
    return np.concatenate([F, np.zeros(3)])


class Loop:
    """A controller with a perfect servo."""

    def __init__(self, cfg: ControllerConfig, engine: str) -> None:
        self.ctl = AdmittanceController(dataclasses.replace(cfg, engine=engine), KIN)
        self.q = Q0.copy()
        self.ctl.tare(reading((0.0, 0.0, 0.0), self.q), self.q)
        self.ctl.reset(self.q, GOAL, 0.0)

    def step(self, meas: object) -> StepResult:
        res = self.ctl.step(meas)
        self.q = res.command.q_ref_rad
        return res


def script(rng: np.random.Generator, n: int, longest: int = 100) -> list[dict]:
    """Per period: the push [N] (piecewise constant, segments of 10 to `longest` periods, up to 80 N, some toward
    the column), and at random periods (2 %) one event of the fault schedule."""
    events = ["nan", "range", "stale", "future", "clock_back", "clock_jump", "force_limit", "released", "tracking",
              "q_range", "malformed", "set_goal", "tare", "reset", "bias_released"]
    out, k = [], 0
    while k < n:
        length = int(rng.integers(10, longest))
        kind = rng.random()
        if kind < 0.3:
            f = rng.normal(0.0, 30.0, 3)
        elif kind < 0.6:  # toward the column and down (the box's floor), three times as long
            f = -P0 / np.linalg.norm(P0) * rng.uniform(40.0, 80.0)
            length *= 3
        elif kind < 0.65:  # outward: the reach limit
            f = P0 / np.linalg.norm(P0) * rng.uniform(40.0, 80.0)
            length *= 3
        elif kind < 0.75:
            f = np.zeros(3)
        else:
            f = rng.uniform(-80.0, 80.0, 3)
        for _ in range(min(length, n - k)):
            event = events[int(rng.integers(len(events)))] if rng.random() < 0.02 else None
            out.append({"f": f, "event": event})
            k += 1
    return out


def measurement(loop: Loop, k: int, step: dict, t_prev: float) -> tuple[object, float]:
    """The period-k measurement of `step` for this loop, and the clock's time."""
    t = k * T
    f, event = step["f"], step["event"]
    q, qd = loop.q.copy(), np.zeros(6)
    w = reading(f, loop.q)
    t_sample, enabled = t, True
    if event == "nan":
        w[1] = math.nan
    elif event == "range":
        w[0] = 1e4
    elif event == "stale":
        t_sample = t - 1.0
    elif event == "future":
        t_sample = t + 1.0
    elif event == "clock_back":
        t = t_prev - T
    elif event == "clock_jump":
        t = t_prev + 1.0
    elif event == "force_limit":
        w = reading(np.array([400.0, 0.0, 0.0]), loop.q)
    elif event in ("released", "bias_released"):
        enabled = False
        if event == "bias_released":
            w = reading((0.0, 0.0, 0.0), loop.q, bias=BIAS + 5.0)
    elif event == "tracking":
        q[0] += 0.5
    elif event == "q_range":
        q[1] = KIN.q_max_rad[1] + 0.1
    elif event == "malformed":
        return Measurement(t, w[:5], t_sample, q, qd), t
    return Measurement(t, w, t_sample, q, qd, enabled), t


def assert_same(a: StepResult, b: StepResult, where: str) -> None:
    for name, x, y in (("q_ref", a.command.q_ref_rad, b.command.q_ref_rad),
                       ("qd_ref", a.command.qd_ref_rad_s, b.command.qd_ref_rad_s),
                       ("f", a.diag.f_world_N, b.diag.f_world_N), ("v_ref", a.diag.v_ref_m_s, b.diag.v_ref_m_s),
                       ("p_grip", a.diag.p_world_grip, b.diag.p_world_grip)):
        assert type(x) is np.ndarray and type(y) is np.ndarray and x.shape == y.shape, f"{where}: {name}"
        assert np.allclose(x, y, rtol=TOL, atol=TOL), f"{where}: {name} {x} != {y}"
    da, db = a.diag, b.diag
    assert (da.t_s, da.faults, da.holding, da.limits, da.stages) == (db.t_s, db.faults, db.holding, db.limits,
                                                                      db.stages), where
    la, lb = da.law, db.law
    for field in la._fields:
        x, y = getattr(la, field), getattr(lb, field)
        if field == "d_semi_axes_Ns_per_m" and abs(la.c) <= 1e-12 and abs(lb.c) <= 1e-12:
            # a push exactly across v1 (c = 0 to rounding): the semi-axis along v1 is d_min or d_back by the sign
            # of c's last bits, which the engines' 1-ulp norms may flip; d itself is continuous there (checked above)
            assert np.allclose(x[1:], y[1:], rtol=TOL, atol=TOL), f"{where}: law.{field} {x} != {y}"
        elif field == "qp_solve_us":  # the compiled period does not time the QP inside it (nan)
            assert (x > 0.0 or math.isnan(x)) == (y > 0.0 or math.isnan(y)), f"{where}: {field} {x} {y}"
        elif isinstance(x, float):
            assert math.isclose(x, y, rel_tol=TOL, abs_tol=TOL) or (math.isnan(x) and math.isnan(y)), \
                f"{where}: law.{field} {x} != {y}"
        elif isinstance(x, tuple) and x and isinstance(x[0], float):
            assert np.allclose(x, y, rtol=TOL, atol=TOL), f"{where}: law.{field} {x} != {y}"
        else:
            assert x == y, f"{where}: law.{field} {x!r} != {y!r}"


def run_pair(cfg: ControllerConfig, seed: int, n: int, longest: int = 100) -> tuple[int, int]:
    """Both engines through one script; (periods, periods the compiled code refused)."""
    rng = np.random.default_rng(seed)
    ref, fast = Loop(cfg, "reference"), Loop(cfg, "compiled")
    assert fast.ctl.compiled and not ref.ctl.compiled
    refused = 0
    original = fast.ctl._step

    def counting(parsed):
        nonlocal refused
        refused += 1
        return original(parsed)

    fast.ctl._step = counting
    t_prev = {id(ref): 0.0, id(fast): 0.0}
    for k, step in enumerate(script(rng, n, longest), start=1):
        if step["event"] in ("set_goal", "tare", "reset"):
            for loop in (ref, fast):
                if step["event"] == "set_goal":
                    loop.ctl.set_goal(np.array([0.45, -0.35, P0[2]]))
                elif step["event"] == "tare":
                    loop.ctl.tare(reading((0.0, 0.0, 0.0), loop.q), loop.q)
                else:
                    loop.ctl.reset(loop.q, GOAL, t_prev[id(loop)])
            assert np.allclose(ref.ctl.q_ref_rad, fast.ctl.q_ref_rad, rtol=TOL, atol=TOL)
            continue
        results = []
        for loop in (ref, fast):
            meas, t_prev[id(loop)] = measurement(loop, k, step, t_prev[id(loop)])
            results.append(loop.step(meas))
        assert_same(*results, f"seed {seed} period {k} ({step['event']})")
        assert ref.ctl.bias_latched == fast.ctl.bias_latched
    return n, refused


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_the_compiled_period_gives_the_reference_outputs(name: str) -> None:
    n, refused = run_pair(CONFIGS[name], seed=sorted(CONFIGS).index(name), n=2500, longest=400)
    assert refused < 0.35 * n  # holds, faults and the events around them; the rest ran compiled


@given(st.integers(0, 2**31 - 1), st.sampled_from(["VAF", "IAF-L", "VAF spatial"]))
@settings(max_examples=12, deadline=None)
def test_random_scripts_agree(seed: int, name: str) -> None:
    run_pair(CONFIGS[name], seed, 400)


def test_limits_act_in_the_scripts() -> None:
    """The scripts reach the speed cap, the workspace limits and the joint limits in the compiled code itself
    (else the agreement above would not cover those branches)."""
    rng = np.random.default_rng(5)
    loop = Loop(CONFIGS["VAF"], "compiled")
    seen = {"capped": 0, "clipped": 0, "limited": 0, "guarded": 0, "qp_active": 0}
    for k, step in enumerate(script(rng, 2500, longest=400), start=1):
        if step["event"] is not None:
            continue
        meas, _ = measurement(loop, k, step, 0.0)
        lim = loop.step(meas).diag.limits
        law = loop.ctl.law.last
        seen["capped"] += lim.speed_capped
        seen["clipped"] += lim.workspace_clipped
        seen["limited"] += lim.joint_limited
        seen["guarded"] += lim.speed_guarded
        seen["qp_active"] += bool(law.qp_active)
    assert all(seen[key] > 0 for key in ("capped", "clipped", "limited", "qp_active")), seen


def test_supported_configurations() -> None:
    ok = [ControllerConfig.preset(p) for p in ("VAF", "IAF-L", "IAF-M", "IAF-H")] + list(CONFIGS.values())
    for cfg in ok:
        assert AdmittanceController(cfg, KIN).compiled
    # a given constant law, whatever the configured one (the Gymnasium env's agent sets its m and d)
    assert AdmittanceController(ControllerConfig(), KIN, law=ConstantLaw(10.0, 100.0, 25.0, 250.0)).compiled
    not_ok = [ControllerConfig.preset(p) for p in ("VAF-tensor", "VAF-intent", "VA-accel", "VA-dforce")]
    base = ControllerConfig()
    not_ok += [
        dataclasses.replace(base, engine="reference"),
        dataclasses.replace(base, qp=dataclasses.replace(base.qp, solver="daqp")),
        dataclasses.replace(base, joint_refs=dataclasses.replace(base.joint_refs, solver="daqp")),
        dataclasses.replace(base, oscillation=dataclasses.replace(base.oscillation, enabled=True)),
        dataclasses.replace(base, tank=dataclasses.replace(base.tank, enabled=True)),
        ControllerConfig.multi_goal([(0.0, 0.5, 0.45), (0.5, -0.3, 0.45)]),
    ]
    for cfg in not_ok:
        assert not AdmittanceController(cfg, KIN).compiled, cfg


def test_a_constant_law_set_between_periods_is_used() -> None:
    """A learning agent sets the constant law's parameters between periods (sim/gym_env.py)."""
    law = ConstantLaw(10.0, 100.0, 25.0, 250.0)
    loops = [Loop(ControllerConfig.preset("IAF-L"), engine) for engine in ("reference", "compiled")]
    for loop in loops:
        loop.ctl = AdmittanceController(dataclasses.replace(ControllerConfig.preset("IAF-L"), engine=loop.ctl.config.engine),
                                        KIN, law=ConstantLaw(10.0, 100.0, 25.0, 250.0))
        loop.ctl.tare(reading((0.0, 0.0, 0.0), loop.q), loop.q)
        loop.ctl.reset(loop.q, GOAL, 0.0)
    assert loops[1].ctl.compiled and law is not None
    for k in range(1, 400):
        if k == 200:
            for loop in loops:
                loop.ctl.law.set_parameters(40.0, 400.0)
        results = [loop.step(measurement(loop, k, {"f": np.array([20.0, 5.0, 0.0]), "event": None}, 0.0)[0])
                   for loop in loops]
        assert_same(*results, f"period {k}")
    assert results[1].diag.law.d_xy_Ns_per_m == 400.0


def test_the_fault_injection_runs_the_reference_code() -> None:
    loops = [Loop(CONFIGS["VAF"], engine) for engine in ("reference", "compiled")]
    for loop in loops:
        loop.ctl.inject_solver_failure(axis_qp=True, joint_refs=True)
    for k in range(1, 60):
        results = [loop.step(measurement(loop, k, {"f": np.array([20.0, 5.0, 0.0]), "event": None}, 0.0)[0])
                   for loop in loops]
        assert_same(*results, f"period {k}")
        assert results[1].diag.law.qp_status == "fallback_solver_failed"
        assert results[1].diag.limits.joint_refs_status == "failed"


def test_layout_constants_are_consistent() -> None:
    assert compiled_step.GUARD_ITERATIONS >= 1 and 0.0 < compiled_step.GUARD_SHRINK < 1e-3
    # every state field the kernel reads is written by pack (a zero-width or overlapping layout would not be)
    starts = sorted(v for k, v in vars(compiled_step).items() if k.startswith("S_") and isinstance(v, int))
    assert starts[0] == 0 and starts[-1] < compiled_step.N_S
    assert compiled_step.N_K > compiled_step.K_QD_MAX + 5 and compiled_step.N_O == compiled_step.O_FLAGS + 23
    assert CompiledPeriod is not None and supports is not None


def test_the_speed_guard_agrees() -> None:
    """Reach sphere and box off, pushed into the stretched arm: joint braking would exceed the cap, the speed
    guard scales the step down (test_controller_safety.py's case), in both engines alike."""
    cfg = ControllerConfig.from_dict({"admittance": {"law": "constant"}, "safety": {"reach_sphere": False, "box": False}})
    loops = [Loop(cfg, engine) for engine in ("reference", "compiled")]
    guarded = 0
    for k in range(1, 1500):
        results = [loop.step(measurement(loop, k, {"f": np.array([30.0, 0.0, 0.0]), "event": None}, 0.0)[0])
                   for loop in loops]
        assert_same(*results, f"period {k}")
        guarded += results[1].diag.limits.speed_guarded
    assert guarded > 0
