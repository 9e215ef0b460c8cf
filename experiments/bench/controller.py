"""Time the controller's step on a realistic guidance trajectory (no physics: a perfect servo).

A scripted operator pulls the handle around the robot's column, back and forth between two goals
at ±70° about the base axis (the straight line between them cuts through the column's keep-out
zone): its hand follows a minimum-jerk arc and pushes with a spring-damper toward it (force
limited, with sensor noise and tremor), read by a 100 Hz sample-and-hold sensor in the sim's
convention. The measured q is the previous period's q_ref (a perfect servo), on the real
Kinematics. Each step is timed with perf_counter_ns; the QP time is the axis QP's own
measurement of its solve call. The last line printed is a JSON object. The garbage collector stays
on and nothing is pinned, so p99 includes whatever else the machine is doing (on 2 shared cores,
being preempted for one scheduler slice shows up as ~4 ms).

    python -m experiments.bench.controller [--periods N] [--seed S]
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import time
from typing import NamedTuple

import numpy as np

from controller.config import ControllerConfig
from controller.controller import AdmittanceController
from controller.force import G_WORLD_M_S2
from controller.kinematics import Kinematics
from controller.types import Measurement

T_S = 0.004
SENSOR_PERIOD_S = 0.01  # FT300: 100 Hz
ARC_DEG = 70.0  # goals at ±ARC_DEG about the base axis
MOVE_S = 10.0  # duration of the planned arc (1.2 m, peak 0.23 m/s: under the 0.25 m/s cap)
DWELL_S = 1.0  # rest at a goal before heading back
K_HAND_N_PER_M = 400.0
B_HAND_NS_PER_M = 20.0
F_MAX_N = 50.0
NOISE_N = 0.1
TREMOR_N = 0.3
TREMOR_HZ = 10.0
BIAS_N = np.array([1.2, -0.8, 2.0])


class Timings(NamedTuple):
    step_ns: np.ndarray  # (periods,)
    qp_us: np.ndarray  # (n,) axis-QP solve times of the periods where it ran


class ScriptedOperator:
    """A hand that tracks a minimum-jerk arc around the base axis with a spring-damper grip."""

    def __init__(self, radius_m: float, z_m: float, rng: np.random.Generator) -> None:
        self.radius_m, self.z_m, self.rng = radius_m, z_m, rng
        self.theta_from = self.theta_to = 0.0
        self.t_start_s = 0.0

    def plan(self, theta_from: float, theta_to: float, t_start_s: float) -> None:
        self.theta_from, self.theta_to, self.t_start_s = theta_from, theta_to, t_start_s

    def target(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Hand target position and velocity on the arc (minimum jerk in the angle)."""
        tau = min(max((t_s - self.t_start_s) / MOVE_S, 0.0), 1.0)
        s = tau**3 * (10 - 15 * tau + 6 * tau * tau)
        s_dot = 30 * tau**2 * (1 - tau) ** 2 / MOVE_S
        theta = self.theta_from + (self.theta_to - self.theta_from) * s
        theta_dot = (self.theta_to - self.theta_from) * s_dot
        r = self.radius_m
        p = np.array([r * math.cos(theta), r * math.sin(theta), self.z_m])
        v = np.array([-r * math.sin(theta), r * math.cos(theta), 0.0]) * theta_dot
        return p, v

    def force(self, t_s: float, p_grip: np.ndarray, v_grip: np.ndarray) -> np.ndarray:
        p_d, v_d = self.target(t_s)
        f = K_HAND_N_PER_M * (p_d - p_grip) + B_HAND_NS_PER_M * (v_d - v_grip)
        n = float(np.linalg.norm(f))
        if n > F_MAX_N:
            f *= F_MAX_N / n
        tremor = TREMOR_N * math.sin(2 * math.pi * TREMOR_HZ * t_s)
        return f + self.rng.normal(0.0, NOISE_N, 3) + np.array([tremor, tremor, 0.0])


def _replay(preset: str, periods: int, seed: int, kin: Kinematics) -> Timings:
    rng = np.random.default_rng(seed)
    ctl = AdmittanceController(ControllerConfig.preset(preset), kin)
    theta = math.radians(ARC_DEG)
    q = kin.home_q_rad.copy()
    q[0] -= theta  # start: the home grip turned by -ARC_DEG about the base axis
    st = kin.compute(q)
    radius = float(np.hypot(*st.p_world_grip[:2]))
    z = float(st.p_world_grip[2])
    goals = [np.array([radius * math.cos(a), radius * math.sin(a), z]) for a in (theta, -theta)]
    m_g = kin.handle_mass_kg * G_WORLD_M_S2

    def reading(f_hand: np.ndarray, R_world_sensor: np.ndarray) -> np.ndarray:
        F = R_world_sensor.T @ (f_hand + m_g) + BIAS_N
        return np.concatenate([F, np.zeros(3)])

    ctl.tare(reading(np.zeros(3), st.R_world_sensor), q)
    ctl.reset(q, goals[0], 0.0)
    op = ScriptedOperator(radius, z, rng)
    op.plan(-theta, theta, 0.0)
    leg, t_leg_end = 0, MOVE_S + DWELL_S
    v_grip = np.zeros(3)
    w, t_sample = reading(np.zeros(3), st.R_world_sensor), 0.0
    step_ns = np.zeros(periods, dtype=np.int64)
    qp_us = []
    gc.collect()
    for k in range(periods):
        t = (k + 1) * T_S
        if t >= t_leg_end:  # head back to the other goal
            leg += 1
            ctl.set_goal(goals[leg % 2])
            sign = 1.0 if leg % 2 == 0 else -1.0
            op.plan(-sign * theta, sign * theta, t)
            t_leg_end = t + MOVE_S + DWELL_S
        st = kin.compute(q)
        if t - t_sample >= SENSOR_PERIOD_S - 1e-9:  # 100 Hz sample-and-hold
            w, t_sample = reading(op.force(t, st.p_world_grip, v_grip), st.R_world_sensor), t
        meas = Measurement(t, w, t_sample, q, np.zeros(6))
        t0 = time.perf_counter_ns()
        res = ctl.step(meas)
        step_ns[k] = time.perf_counter_ns() - t0
        q, v_grip = res.command.q_ref_rad, res.diag.v_ref_m_s
        if res.diag.law.qp_solve_us > 0.0:
            qp_us.append(res.diag.law.qp_solve_us)
        if res.diag.holding:
            raise RuntimeError(f"the benchmark trajectory faulted at t={t:.3f} s: {res.diag.faults!r}")
    return Timings(step_ns, np.array(qp_us))


def run(periods: int = 10_000, seed: int = 0) -> dict:
    """Median and p99 of one controller step (IAF-L and VAF with every stage on) and of the QP [µs]."""
    if periods < 1:
        raise ValueError(f"periods={periods} must be >= 1")
    kin = Kinematics()
    iaf = _replay("IAF-L", periods, seed, kin)
    vaf = _replay("VAF", periods, seed, kin)
    if vaf.qp_us.size == 0:
        raise RuntimeError("the axis QP never ran: check the VAF preset")

    def us(ns: np.ndarray, q: float) -> float:
        return round(float(np.percentile(ns, q)) * 1e-3, 2)

    return {
        "iaf_step_us_median": us(iaf.step_ns, 50),
        "iaf_step_us_p99": us(iaf.step_ns, 99),
        "vaf_step_us_median": us(vaf.step_ns, 50),
        "vaf_step_us_p99": us(vaf.step_ns, 99),
        "qp_us_median": round(float(np.percentile(vaf.qp_us, 50)), 2),
        "qp_us_p99": round(float(np.percentile(vaf.qp_us, 99)), 2),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="vaf bench controller", description=__doc__.splitlines()[0], allow_abbrev=False)
    parser.add_argument("--periods", type=int, default=10_000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    result = run(args.periods, args.seed)
    print(f"controller step timing over {args.periods} periods of 4 ms (seed {args.seed})")
    print(f"{'':24s}{'median [us]':>14s}{'p99 [us]':>12s}   target [us]")
    rows = (
        ("IAF-L step", "iaf_step", ""),
        ("VAF step (all stages)", "vaf_step", "median <= 100, p99 <= 500"),
        ("axis QP solve", "qp", "median <= 30"),
    )
    for label, key, target in rows:
        print(f"{label:24s}{result[key + '_us_median']:>14.1f}{result[key + '_us_p99']:>12.1f}   {target}")
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
