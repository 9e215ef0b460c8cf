"""Time AxisQp.solve and JointReferenceGenerator.step, per QP solver, on a realistic trajectory.

The grip is driven around the robot's column in the horizontal plane (z held), at up to 0.3 m/s:
it sweeps +-70 deg about the base axis while its distance from the column axis swings between
0.27 and 0.59 m, moved by the joint reference generator itself on the real Kinematics (a perfect
servo). The axis reference r points at a goal on the far side of the column, so near the keep-out
cylinder the column constraint acts. Every solver then replays the same recorded states; each
public call is timed with perf_counter_ns (garbage collection off). The last line printed is a
JSON object.

    python -m experiments.bench_qp [--calls N] [--solvers daqp,qrqp,...]
"""

import argparse
import gc
import json
import math
import time
from typing import NamedTuple

import numpy as np

from controller.axis_qp import SOLVERS, AxisQp, AxisQpConfig
from controller.joint_refs import JointRefConfig, JointReferenceGenerator
from controller.kinematics import Kinematics

T_S = 0.004
RADIUS_M = 0.43  # mean distance from the column axis, +-RADIUS_SWING_M
RADIUS_SWING_M = 0.16
HEIGHT_M = 0.45
SWEEP_RAD = math.radians(70.0)  # about the base axis, one round trip per SWEEP_PERIOD_S
SWEEP_PERIOD_S = 20.0


class Sample(NamedTuple):
    """One period's inputs to both calls."""

    q_rad: np.ndarray
    J_grip: np.ndarray
    p_world_grip: np.ndarray
    p_world_shoulder: np.ndarray
    r: np.ndarray
    v_m_s: np.ndarray


class Timing(NamedTuple):
    median_us: float
    p99_us: float
    max_us: float


def record(kin: Kinematics, n: int) -> list[Sample]:
    """Drive the grip around the column with the joint reference generator; record every period."""
    R_down = np.diag([1.0, -1.0, -1.0])  # a tool-down orientation; the generator then holds it
    q = kin.inverse_kinematics(np.array([RADIUS_M, 0.0, HEIGHT_M]), R_down, kin.home_q_rad)
    gen = JointReferenceGenerator(JointRefConfig(), kin.q_min_rad, kin.q_max_rad, kin.qd_max_rad_s, T_S)
    samples = []
    for k in range(n):
        t = k * T_S
        state = kin.compute(q)
        p = state.p_world_grip
        rho = math.hypot(p[0], p[1])
        radial = np.array([p[0], p[1], 0.0]) / rho
        tangent = np.array([-radial[1], radial[0], 0.0])
        w_sweep = 2 * math.pi / SWEEP_PERIOD_S
        sweep = SWEEP_RAD * w_sweep * math.cos(w_sweep * t)  # d/dt of the azimuth [rad/s]
        w = 2 * math.pi / 7.0
        rho_ref = RADIUS_M + RADIUS_SWING_M * math.sin(w * t)
        radial_speed = RADIUS_SWING_M * w * math.cos(w * t) + 5.0 * (rho_ref - rho)
        v = sweep * rho * tangent + radial_speed * radial - 5.0 * (p[2] - HEIGHT_M) * np.array([0.0, 0.0, 1.0])
        goal = RADIUS_M * np.array([-radial[0] - 0.3 * math.copysign(1.0, sweep) * tangent[0],
                                    -radial[1] - 0.3 * math.copysign(1.0, sweep) * tangent[1], 0.0])
        r = goal - p
        r[2] = 0.0
        samples.append(Sample(q.copy(), state.J_grip.copy(), p.copy(), state.p_world_shoulder.copy(), r / np.linalg.norm(r), v))
        q = gen.step(q, state.J_grip, v).q_ref_next_rad
    return samples


def timing(ns: list[int]) -> Timing:
    us = np.array(ns) * 1e-3
    return Timing(float(np.median(us)), float(np.percentile(us, 99)), float(us.max()))


def bench_solver(solver: str, kin: Kinematics, samples: list[Sample]) -> dict:
    """Replay the samples through both calls with this solver."""
    limits = (kin.q_min_rad, kin.q_max_rad, kin.qd_max_rad_s, T_S)
    qp = AxisQp(AxisQpConfig(solver=solver), *limits)
    gen = JointReferenceGenerator(JointRefConfig(solver=solver), *limits)
    statuses: dict[str, int] = {}
    active: dict[str, int] = {}
    qp_ns, ref_ns, n_limited = [], [], 0
    gc.disable()
    try:
        for s in samples:
            t0 = time.perf_counter_ns()
            res = qp.solve(s.q_rad, s.J_grip, s.r, s.p_world_grip, s.p_world_shoulder)
            t1 = time.perf_counter_ns()
            out = gen.step(s.q_rad, s.J_grip, s.v_m_s)
            t2 = time.perf_counter_ns()
            qp_ns.append(t1 - t0)
            ref_ns.append(t2 - t1)
            statuses[res.status] = statuses.get(res.status, 0) + 1
            for name in res.active:
                active[name] = active.get(name, 0) + 1
            n_limited += out.limited
    finally:
        gc.enable()
    return {
        "axis_qp_us": timing(qp_ns)._asdict(),
        "joint_refs_us": timing(ref_ns)._asdict(),
        "axis_qp_status": statuses,
        "axis_qp_active": active,
        "joint_refs_limited": n_limited,
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="vaf bench qp", description=__doc__.splitlines()[0], allow_abbrev=False)
    parser.add_argument("--calls", type=int, default=10_000, help="periods to record and replay (>= 1)")
    parser.add_argument("--solvers", default=",".join(SOLVERS), help=f"comma-separated subset of {','.join(SOLVERS)}")
    args = parser.parse_args(argv)
    solvers = [s for s in args.solvers.split(",") if s]
    unknown = [s for s in solvers if s not in SOLVERS]
    if unknown or args.calls < 1:
        parser.error(f"need --calls >= 1 and solvers among {', '.join(SOLVERS)}; got {args.calls}, {unknown}")
    kin = Kinematics()
    samples = record(kin, args.calls)
    results = {}
    print(f"{args.calls} calls per solver (median / p99 / max, µs)")
    for solver in solvers:
        res = bench_solver(solver, kin, samples)
        results[solver] = res
        a, j = res["axis_qp_us"], res["joint_refs_us"]
        print(
            f"{solver:8s} AxisQp.solve {a['median_us']:6.1f} / {a['p99_us']:6.1f} / {a['max_us']:7.1f}   "
            f"JointReferenceGenerator.step {j['median_us']:6.1f} / {j['p99_us']:6.1f} / {j['max_us']:7.1f}   "
            f"status {res['axis_qp_status']}  active {res['axis_qp_active']}  limited {res['joint_refs_limited']}"
        )
    summary = {"calls": args.calls, "period_s": T_S, "solvers": results}
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
