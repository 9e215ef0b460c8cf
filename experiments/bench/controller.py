"""Time the controller's step on a realistic guidance trajectory (no physics: a perfect servo).

A scripted operator pulls the handle around the robot's column, back and forth between two goals
at ±70° about the base axis (the straight line between them cuts through the column's keep-out
zone): its hand follows a minimum-jerk arc and pushes with a spring-damper toward it (force
limited, with sensor noise and tremor), read by a 100 Hz sample-and-hold sensor in the sim's
convention. The measured q is the previous period's q_ref (a perfect servo), on the real
Kinematics. Each step is timed with perf_counter_ns, with the controller's default engine (the compiled
period, controller/compiled_step.py) and with the reference code (ControllerConfig.engine = "reference");
the QP time is the axis QP's own measurement of its solve call in the reference run (the compiled period
does not time the QP inside it). The last line printed is a JSON object; --out FILE also writes the
parameters, the statistics and the targets (met or not) to FILE as JSON. The garbage collector stays
on and nothing is pinned, so p99 includes whatever else the machine is doing (on 2 shared cores,
being preempted for one scheduler slice shows up as ~4 ms).

    python -m experiments.bench.controller [--periods N] [--seed S] [--out FILE]
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
import json
import math
import time
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from controller.config import ControllerConfig
from controller.controller import AdmittanceController
from controller.force import G_WORLD_M_S2
from controller.kinematics import Kinematics
from controller.types import Measurement
from experiments.bench.json_out import Target, add_out_argument, check_out_file, targets_json, write_json_report
from experiments.cli.arguments import int_in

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
TARGET_VAF_STEP_MEDIAN_US = 20.0  # issue #14 (was 100 before it)
TARGET_VAF_STEP_P99_US = 60.0  # issue #14 (was 500)
TARGET_QP_MEDIAN_US = 30.0


class Timings(NamedTuple):
    step_ns: np.ndarray  # (periods,)
    qp_us: np.ndarray  # (n,) axis-QP solve times of the periods where it ran


class StepStats(NamedTuple):
    median_us: float
    p99_us: float


@dataclass(frozen=True)
class ControllerBench:
    """What `vaf bench controller` measured: the table, the JSON line and the --out file all come from it."""

    periods: int
    seed: int
    iaf_step: StepStats  # IAF-L controller step (the default engine: compiled)
    vaf_step: StepStats  # VAF controller step, every stage on (compiled)
    qp: StepStats  # the axis QP's own measurement of its solve call, in the VAF run of the reference code
    qp_solves: int  # periods of that run in which the axis QP ran
    iaf_reference_step: StepStats  # the same steps by the reference code
    vaf_reference_step: StepStats

    @property
    def targets(self) -> dict[str, Target]:
        return {
            "vaf_step_median_us": Target(self.vaf_step.median_us, "<=", TARGET_VAF_STEP_MEDIAN_US),
            "vaf_step_p99_us": Target(self.vaf_step.p99_us, "<=", TARGET_VAF_STEP_P99_US),
            "axis_qp_solve_median_us": Target(self.qp.median_us, "<=", TARGET_QP_MEDIAN_US),
        }

    def summary(self) -> dict[str, float]:
        """The flat JSON line printed last."""
        return {
            "iaf_step_us_median": self.iaf_step.median_us,
            "iaf_step_us_p99": self.iaf_step.p99_us,
            "vaf_step_us_median": self.vaf_step.median_us,
            "vaf_step_us_p99": self.vaf_step.p99_us,
            "qp_us_median": self.qp.median_us,
            "qp_us_p99": self.qp.p99_us,
            "iaf_reference_step_us_median": self.iaf_reference_step.median_us,
            "vaf_reference_step_us_median": self.vaf_reference_step.median_us,
        }

    def to_json(self) -> dict:
        return {
            "iaf_step": self.iaf_step._asdict(),
            "vaf_step": self.vaf_step._asdict(),
            "axis_qp_solve": {**self.qp._asdict(), "solves": self.qp_solves},
            "iaf_reference_step": self.iaf_reference_step._asdict(),
            "vaf_reference_step": self.vaf_reference_step._asdict(),
            "targets": targets_json(self.targets),
        }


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


def _replay(preset: str, periods: int, seed: int, kin: Kinematics, engine: str = "compiled") -> Timings:
    rng = np.random.default_rng(seed)
    ctl = AdmittanceController(dataclasses.replace(ControllerConfig.preset(preset), engine=engine), kin)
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


def measure(periods: int = 10_000, seed: int = 0) -> ControllerBench:
    """Median and p99 of one controller step (IAF-L and VAF with every stage on) and of the QP [µs, to 0.01]."""
    if periods < 1:
        raise ValueError(f"periods={periods} must be >= 1")
    kin = Kinematics()
    iaf = _replay("IAF-L", periods, seed, kin)
    vaf = _replay("VAF", periods, seed, kin)
    iaf_ref = _replay("IAF-L", periods, seed, kin, "reference")
    vaf_ref = _replay("VAF", periods, seed, kin, "reference")
    if vaf_ref.qp_us.size == 0:
        raise RuntimeError("the axis QP never ran: check the VAF preset")

    def stats(us: np.ndarray) -> StepStats:
        return StepStats(round(float(np.percentile(us, 50)), 2), round(float(np.percentile(us, 99)), 2))

    return ControllerBench(periods, seed, stats(iaf.step_ns * 1e-3), stats(vaf.step_ns * 1e-3), stats(vaf_ref.qp_us),
                           int(vaf_ref.qp_us.size), stats(iaf_ref.step_ns * 1e-3), stats(vaf_ref.step_ns * 1e-3))


def run(periods: int = 10_000, seed: int = 0) -> dict:
    """measure()'s numbers as the flat JSON line the bench prints."""
    return measure(periods, seed).summary()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="vaf bench controller", description=__doc__.splitlines()[0], allow_abbrev=False)
    parser.add_argument("--periods", type=int_in(1, 10_000_000), default=10_000, help="4 ms periods per preset (default 10000)")
    parser.add_argument("--seed", type=int_in(0, 2**63 - 1), default=0, help="the operator's noise (default 0)")
    add_out_argument(parser)
    args = parser.parse_args(argv)
    check_out_file(args.out)
    result = measure(args.periods, args.seed)
    print(f"controller step timing over {result.periods} periods of 4 ms (seed {result.seed})")
    print(f"{'':24s}{'median [us]':>14s}{'p99 [us]':>12s}   target [us]")
    rows = (
        ("IAF-L step", result.iaf_step, ""),
        ("VAF step (all stages)", result.vaf_step,
         f"median <= {TARGET_VAF_STEP_MEDIAN_US:g}, p99 <= {TARGET_VAF_STEP_P99_US:g}"),
        ("IAF-L step, reference", result.iaf_reference_step, ""),
        ("VAF step, reference", result.vaf_reference_step, ""),
        ("axis QP solve, reference", result.qp, f"median <= {TARGET_QP_MEDIAN_US:g}"),
    )
    for label, stats, target in rows:
        print(f"{label:26s}{stats.median_us:>12.1f}{stats.p99_us:>12.1f}   {target}")
    for name, t in result.targets.items():
        print(f"{name:26s}{t.value:>12.1f} {t.comparison} {t.limit:g}  {'MET' if t.met else 'MISSED'}")
    print(json.dumps(result.summary()))
    write_json_report(args.out, "bench controller", {"periods": args.periods, "seed": args.seed}, result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
