"""Time AxisQp.solve and JointReferenceGenerator.step, per QP solver, and AxisNlp.solve, per NLP solver.

The compiled solvers are benchmarked as a pair: "active_set" times the compiled axis QP (axis_qp_kernel.py) with
the joint references' compiled box QP ("box"); every CasADi plugin times both QPs.

The grip is driven around the robot's column in the horizontal plane (z held), at up to 0.3 m/s:
it sweeps +-70 deg about the base axis while its distance from the column axis swings between
0.27 and 0.59 m, moved by the joint reference generator itself on the real Kinematics (a perfect
servo). The axis reference r points at a goal on the far side of the column, so near the keep-out
cylinder the column constraint acts. Every solver then replays the same recorded states; each
public call is timed with perf_counter_ns (garbage collection off).

Random states (--states, seeded): half uniform in the joint ranges (5-95 %) with a uniform random r
(many of them start inside a zone: relaxed constraints), half with the grip within 3 cm of the column
(tool down, any azimuth within +-150 deg, z 0.3-0.6 m) and r pushing into it with a random sideways
part. Every solver is reset (cold start) before each random state; the trajectory is replayed warm.

The NLP rows (controller/axis_nlp.py: the zones at exact kinematics) are judged against the 4 ms
control period, not against the QP's microseconds: the share of solves within 4 ms and within 1 ms, and
MET/MISSED for p99 <= 4 ms and for the worst solve <= 4 ms. Iteration counts: the buffered call keeps no
nlpsol stats, so an evenly spaced subsample (--iter-sample per set) is replayed on the side through the
same nlpsol, called plainly with the same parameters, bounds and warm start, whose stats() then give
iter_count; the slowest solve of each set is replayed too (its iterations, and its time again: a count at
the cap, or a busy machine). Each NLP solver's v1 is compared with the DAQP QP's v1 over the random states
(both "optimal"), in groups: near the column, uniform starting outside every zone, uniform starting inside
one. The last line printed is a JSON object; --out FILE also writes it, with the parameters and the NLP solvers'
4 ms targets (met or not), to FILE as JSON.

    python -m experiments.bench.qp [--calls N] [--states N] [--nlp-calls N] [--solvers daqp,nlp-sqp,...] [--out FILE]
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import casadi as ca
import numpy as np

from controller.axis_nlp import AxisNlp
from controller.axis_qp import AXIS_SOLVERS, NLP_SOLVERS, AxisQp, AxisQpConfig, AxisQpResult
from controller.casadi_kinematics import CasadiKinematics
from controller.joint_refs import JointRefConfig, JointReferenceGenerator
from controller.kinematics import Kinematics, KinematicsError
from experiments.bench.json_out import Target, add_out_argument, check_out_file, plain, targets_json, write_json_report

T_S = 0.004
RADIUS_M = 0.43  # mean distance from the column axis, +-RADIUS_SWING_M
RADIUS_SWING_M = 0.16
HEIGHT_M = 0.45
SWEEP_RAD = math.radians(70.0)  # about the base axis, one round trip per SWEEP_PERIOD_S
SWEEP_PERIOD_S = 20.0

STATES_SEED = 2024
NEAR_COLUMN_M = 0.03  # near-column random states: grip within this of the keep-out cylinder
NLP_BUDGET_US = T_S * 1e6  # an NLP solve must fit in the control period
NLP_FAST_US = 1000.0  # the second share reported: solves within 1 ms
ITER_SAMPLE = 200  # solves per set replayed on the side for iteration counts


class Sample(NamedTuple):
    """One period's inputs to both calls."""

    q_rad: np.ndarray
    J_grip: np.ndarray
    p_world_grip: np.ndarray
    p_world_shoulder: np.ndarray
    r: np.ndarray
    v_m_s: np.ndarray


class State(NamedTuple):
    """One random axis problem: AxisQp.solve's arguments, and which family it was drawn from."""

    q_rad: np.ndarray
    J_grip: np.ndarray
    p_world_grip: np.ndarray
    p_world_shoulder: np.ndarray
    r: np.ndarray
    near_column: bool
    inside_zone: bool  # the grip starts inside the column or beyond the reach sphere (floor too if not planar)


class Timing(NamedTuple):
    median_us: float
    p99_us: float
    max_us: float


def record(kin: Kinematics, n: int) -> list[Sample]:
    """Drive the grip around the column with the joint reference generator; record every period."""
    R_down = np.diag([1.0, -1.0, -1.0])  # a tool-down orientation; the generator then holds it
    q = kin.inverse_kinematics(np.array([RADIUS_M, 0.0, HEIGHT_M]), R_down, kin.home_q_rad)
    gen = JointReferenceGenerator(JointRefConfig(), *kin.limits, T_S)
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


def random_states(kin: Kinematics, n: int, cfg: AxisQpConfig, seed: int = STATES_SEED) -> list[State]:
    """n seeded random axis problems: the first n - n//2 uniform in the joint ranges, the rest near the column."""
    column_radius_m = cfg.column_radius_m
    rng = np.random.default_rng(seed)
    span = kin.q_max_rad - kin.q_min_rad
    states = []

    def add(q: np.ndarray, r: np.ndarray, near_column: bool) -> None:
        st = kin.compute(q)
        p, p_s = st.p_world_grip, st.p_world_shoulder
        inside = (math.hypot(p[0], p[1]) < cfg.column_radius_m or float(np.linalg.norm(p - p_s)) > cfg.reach_radius_m
                  or (not cfg.planar and p[2] < cfg.z_min_m))
        states.append(State(q, st.J_grip.copy(), p.copy(), p_s.copy(), r / np.linalg.norm(r), near_column, inside))

    for _ in range(n - n // 2):
        add(kin.q_min_rad + rng.uniform(0.05, 0.95, 6) * span, rng.normal(size=3), False)
    while len(states) < n:
        azimuth = rng.uniform(-1.0, 1.0) * math.radians(150.0)
        rho = column_radius_m + rng.uniform(0.0, NEAR_COLUMN_M)
        radial = np.array([math.cos(azimuth), math.sin(azimuth), 0.0])
        tangent = np.array([-radial[1], radial[0], 0.0])
        p = rho * radial + np.array([0.0, 0.0, rng.uniform(0.3, 0.6)])
        c, s = radial[0], radial[1]
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ np.diag([-1.0, 1.0, -1.0])  # tool down
        seed_q = kin.home_q_rad.copy()
        seed_q[0] = azimuth
        try:
            q = kin.inverse_kinematics(p, R, seed_q)
        except KinematicsError:
            continue  # an unreachable draw: draw again
        add(q, -radial + rng.uniform(-1.0, 1.0) * tangent, True)
    return states


def timing(ns: Sequence[int]) -> Timing:
    us = np.array(ns) * 1e-3
    return Timing(float(np.median(us)), float(np.percentile(us, 99)), float(us.max()))


class QpSolverResult(NamedTuple):
    """One QP solver: the trajectory through both calls (warm), then AxisQp.solve on the random states (cold)."""

    axis_qp_us: Timing
    joint_refs_us: Timing
    axis_qp_status: dict[str, int]
    axis_qp_active: dict[str, int]  # periods each constraint was active
    joint_refs_limited: int  # periods the joint reference generator limited the step
    random_axis_qp_us: Timing | None  # None without random states
    random_axis_qp_status: dict[str, int]


def _without_none(t: tuple) -> dict:
    return {k: v for k, v in t._asdict().items() if v is not None}


class Iterations(NamedTuple):
    """Iteration counts of the solves replayed on the side (only `n`, and maybe `skipped`, when none were)."""

    n: int
    median: float | None = None
    p99: float | None = None
    max: int | None = None
    return_status: dict[str, int] | None = None
    replay_max_dq_diff_rad: float | None = None  # ~0: the replay is the same solve as the timed one
    replay_max_us: float | None = None  # a plain call (numpy <-> DM conversions included)
    skipped: str | None = None  # why no solve was replayed

    def to_json(self) -> dict:
        return _without_none(self)


class WorstSolve(NamedTuple):
    """The slowest solve of a set, and (when replayed alone) its iterations and its time again."""

    index: int
    us: float
    status: str
    iter_count: int | None = None
    return_status: str | None = None
    replay_us: float | None = None

    def to_json(self) -> dict:
        return _without_none(self)


class NlpRun(NamedTuple):
    """AxisNlp.solve over one set of problems (the trajectory, warm, or the random states, cold)."""

    n: int
    us: Timing
    share_within_4ms: float
    share_within_1ms: float
    p99_within_4ms: bool
    worst_within_4ms: bool
    status: dict[str, int]
    non_optimal: int
    iterations: Iterations
    worst_solve: WorstSolve  # replayed alone: an iteration count at the cap, or a slow machine


class AngleGroup(NamedTuple):
    """Angle [deg] between the NLP's and the QP's v1 over a group of random states (no statistics when n = 0)."""

    n: int
    median: float | None = None
    p99: float | None = None
    max: float | None = None

    def to_json(self) -> dict:
        return _without_none(self)


class NlpSolverResult(NamedTuple):
    trajectory: NlpRun
    random: NlpRun | None = None  # None without random states
    angle_to_daqp_deg: dict[str, AngleGroup] | None = None  # None without random states

    def to_json(self) -> dict:
        return _without_none(self)


@dataclass(frozen=True)
class QpBench:
    """What `vaf bench qp` measured: the rows, the JSON line and the --out file all come from it."""

    calls: int
    random_states: int
    random_states_near_column: int
    nlp_calls: int
    iter_sample: int
    solvers: dict[str, QpSolverResult]
    nlp_solvers: dict[str, NlpSolverResult]

    @property
    def targets(self) -> dict[str, Target]:
        """Each NLP solver's p99 and worst solve per set, against the control period."""
        out = {}
        for solver, res in self.nlp_solvers.items():
            for label, row in (("trajectory", res.trajectory), ("random", res.random)):
                if row is not None:
                    out[f"{solver}_{label}_p99_us"] = Target(row.us.p99_us, "<=", NLP_BUDGET_US)
                    out[f"{solver}_{label}_max_us"] = Target(row.us.max_us, "<=", NLP_BUDGET_US)
        return out

    def summary(self) -> dict:
        """The JSON line printed last."""
        return plain({
            "calls": self.calls, "period_s": T_S, "random_states": self.random_states,
            "random_states_near_column": self.random_states_near_column, "solvers": self.solvers,
            "nlp_calls": self.nlp_calls, "nlp_budget_us": NLP_BUDGET_US, "nlp_solvers": self.nlp_solvers,
        })  # fmt: skip

    def to_json(self) -> dict:
        return {**self.summary(), "targets": targets_json(self.targets)}


def bench_solver(
    solver: str, kin: Kinematics, samples: list[Sample], states: list[State]
) -> tuple[QpSolverResult, list[AxisQpResult]]:
    """Replay the samples through both calls with this solver, then AxisQp.solve on the random states (whose
    results come second, for the angle comparison)."""
    limits = (*kin.limits, T_S)
    qp = AxisQp(AxisQpConfig(solver=solver), *limits)
    compiled = solver == "active_set"  # the compiled axis solver is paired with the compiled box QP
    gen = JointReferenceGenerator(JointRefConfig(solver="box" if compiled else solver), *limits)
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
    random_ns, random_results = replay_states(qp, states)
    result = QpSolverResult(timing(qp_ns), timing(ref_ns), statuses, active, int(n_limited),
                            timing(random_ns) if states else None, count_statuses(random_results))
    return result, random_results


def replay_states(solver: AxisQp | AxisNlp, states: list[State]) -> tuple[list[int], list[AxisQpResult]]:
    """Each random state solved from a cold start (reset() before it, outside the timed call)."""
    ns, results = [], []
    gc.disable()
    try:
        for s in states:
            solver.reset()
            t0 = time.perf_counter_ns()
            res = solver.solve(s.q_rad, s.J_grip, s.r, s.p_world_grip, s.p_world_shoulder)
            ns.append(time.perf_counter_ns() - t0)
            results.append(res)
    finally:
        gc.enable()
    return ns, results


def count_statuses(results: Sequence[AxisQpResult]) -> dict[str, int]:
    out: dict[str, int] = {}
    for res in results:
        out[res.status] = out.get(res.status, 0) + 1
    return out


# --- NLP rows ---


class _WarmStart(NamedTuple):
    """What one AxisNlp.solve started from, to replay it on the side."""

    index: int
    q_rad: np.ndarray
    r: np.ndarray
    x0: np.ndarray
    lam_x0: np.ndarray
    lam_g0: np.ndarray


def _inner_functions(nlp: AxisNlp) -> tuple[ca.Function, ca.Function] | None:
    """(nlpsol, bounds) called inside AxisNlp's step Function, found among its MX call instructions (None if
    AxisNlp's graph no longer has that shape: then the iterations are skipped, the timings are unaffected)."""
    step = getattr(nlp, "_function", None)  # the Function behind AxisNlp's buffer (private: a bench may peek)
    if not isinstance(step, ca.Function) or not step.is_a("MXFunction"):
        return None
    solver = bounds = None
    for k in range(step.n_instructions()):
        if step.instruction_id(k) == ca.OP_CALL:
            f = step.instruction_MX(k).which_function()
            if f.is_a("Nlpsol"):
                solver = f
            elif f.name() == "axis_nlp_bounds":
                bounds = f
    return None if solver is None or bounds is None else (solver, bounds)


def _iterations(nlp: AxisNlp, starts: list[_WarmStart], results: Sequence[AxisQpResult]) -> Iterations:
    """Replay each recorded start through the plain nlpsol; its stats() give the iteration count."""
    if not starts:
        return Iterations(0)
    inner = _inner_functions(nlp)
    if inner is None:
        return Iterations(0, skipped="AxisNlp's nlpsol or bounds Function not found")
    solver, bounds = inner
    iters, returns, dq_diff, replay_ns = [], {}, 0.0, 0
    for w in starts:
        P = np.concatenate([w.q_rad, w.r])
        lbx, ubx, lbg, ubg = bounds(P)
        x0 = np.clip(w.x0, np.array(lbx).ravel(), np.array(ubx).ravel())
        t0 = time.perf_counter_ns()
        sol = solver(x0=x0, p=P, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, lam_x0=w.lam_x0, lam_g0=w.lam_g0)
        replay_ns = max(replay_ns, time.perf_counter_ns() - t0)
        stats = solver.stats()
        iters.append(int(stats["iter_count"]))
        returns[stats["return_status"]] = returns.get(stats["return_status"], 0) + 1
        res = results[w.index]
        if res.status in ("optimal", "fallback_zero_step"):  # the bench's answer is this solve's x
            dq_diff = max(dq_diff, float(np.abs(np.array(sol["x"]).ravel() - res.dq_rad).max()))
    it = np.array(iters)
    return Iterations(len(iters), float(np.median(it)), float(np.percentile(it, 99)), int(it.max()), returns,
                      dq_diff, replay_ns * 1e-3)


def run_nlp(
    nlp: AxisNlp, problems: Sequence[Sample | State], cold: bool, n_iter_sample: int
) -> tuple[NlpRun, list[AxisQpResult]]:
    """Time AxisNlp.solve over the problems (warm-started in sequence, or reset before each if cold); the row and
    the solves' results."""
    keep_starts = all(hasattr(nlp, a) for a in ("_x0", "_lam_x0", "_lam_g0"))
    ns, results, starts = [], [], []
    gc.disable()
    try:
        for s in problems:
            if cold:
                nlp.reset()
            if keep_starts:  # AxisNlp's warm-start arrays (private: read, never written), outside the timed call
                starts.append((nlp._x0.copy(), nlp._lam_x0.copy(), nlp._lam_g0.copy()))
            t0 = time.perf_counter_ns()
            res = nlp.solve(s.q_rad, s.J_grip, s.r, s.p_world_grip, s.p_world_shoulder)
            ns.append(time.perf_counter_ns() - t0)
            results.append(res)
    finally:
        gc.enable()
    n_sample = min(n_iter_sample, len(problems)) if keep_starts else 0
    sample_at = sorted(set(np.linspace(0, len(problems) - 1, n_sample).round().astype(int).tolist()))
    worst = int(np.argmax(ns))

    def start(i: int) -> _WarmStart:
        return _WarmStart(i, problems[i].q_rad, problems[i].r, *starts[i])

    iterations = _iterations(nlp, [start(i) for i in sample_at], results)
    worst_solve = WorstSolve(worst, ns[worst] * 1e-3, results[worst].status)
    if keep_starts and (replay := _iterations(nlp, [start(worst)], results)).n:
        worst_solve = worst_solve._replace(iter_count=replay.max, return_status=next(iter(replay.return_status)),
                                           replay_us=replay.replay_max_us)
    us = np.array(ns) * 1e-3
    statuses = count_statuses(results)
    t = timing(ns)
    row = NlpRun(
        n=len(ns),
        us=t,
        share_within_4ms=float(np.mean(us <= NLP_BUDGET_US)),
        share_within_1ms=float(np.mean(us <= NLP_FAST_US)),
        p99_within_4ms=t.p99_us <= NLP_BUDGET_US,
        worst_within_4ms=t.max_us <= NLP_BUDGET_US,
        status=statuses,
        non_optimal=len(results) - statuses.get("optimal", 0),
        iterations=iterations,
        worst_solve=worst_solve,
    )
    return row, results


def angle_stats(
    nlp_results: Sequence[AxisQpResult], qp_results: Sequence[AxisQpResult], states: list[State]
) -> dict[str, AngleGroup]:
    """Angle [deg] between the NLP's and the QP's v1 where both are optimal: all states, the uniform ones that start
    outside every zone, those that start inside one (there the exact and the linearised "no deeper" differ most),
    and those near the column."""
    out = {}
    groups = {
        "all": lambda s: True,
        "uniform_outside_zones": lambda s: not s.near_column and not s.inside_zone,
        "uniform_inside_a_zone": lambda s: not s.near_column and s.inside_zone,
        "near_column": lambda s: s.near_column,
    }
    for key, keep in groups.items():
        deg = [
            math.degrees(math.acos(min(1.0, max(-1.0, float(np.dot(a.v1, b.v1))))))
            for a, b, s in zip(nlp_results, qp_results, states, strict=True)
            if keep(s) and a.status == "optimal" and b.status == "optimal"
        ]
        d = np.array(deg)
        out[key] = AngleGroup(len(deg), float(np.median(d)), float(np.percentile(d, 99)), float(d.max())) if deg \
            else AngleGroup(0)
    return out


def bench_nlp(solver: str, kin: Kinematics, casadi_kin: CasadiKinematics, samples: list[Sample],
              states: list[State], qp_random: Sequence[AxisQpResult] | None, n_iter_sample: int) -> NlpSolverResult:
    """AxisNlp.solve over the trajectory (warm) and the random states (cold), with the angle to DAQP's v1."""
    nlp = AxisNlp(AxisQpConfig(solver=solver), *kin.limits, T_S, casadi_kin)
    trajectory, _ = run_nlp(nlp, samples, False, n_iter_sample)
    if not states:
        return NlpSolverResult(trajectory)
    random, random_results = run_nlp(nlp, states, True, n_iter_sample)
    angles = angle_stats(random_results, qp_random, states) if qp_random is not None else None
    return NlpSolverResult(trajectory, random, angles)


def _verdict(ok: bool) -> str:
    return "MET" if ok else "MISSED"


def _print_qp_rows(solver: str, res: QpSolverResult) -> None:
    a, j = res.axis_qp_us, res.joint_refs_us
    print(
        f"{solver:8s} AxisQp.solve {a.median_us:6.1f} / {a.p99_us:6.1f} / {a.max_us:7.1f}   "
        f"JointReferenceGenerator.step {j.median_us:6.1f} / {j.p99_us:6.1f} / {j.max_us:7.1f}   "
        f"status {res.axis_qp_status}  active {res.axis_qp_active}  limited {res.joint_refs_limited}"
    )
    if (ra := res.random_axis_qp_us) is not None:
        print(f"{'':8s} random states: AxisQp.solve {ra.median_us:6.1f} / {ra.p99_us:6.1f} / {ra.max_us:7.1f}   "
              f"status {res.random_axis_qp_status}")


def _print_nlp_row(solver: str, label: str, row: NlpRun) -> None:
    u, it = row.us, row.iterations
    if it.n:
        unsuccessful = {k: v for k, v in it.return_status.items() if k != "Solve_Succeeded"}
        iters = (f"iter median {it.median:.0f} p99 {it.p99:.0f} max {it.max} "
                 f"(of {it.n} replayed; unsuccessful {unsuccessful})")
    else:
        iters = f"iter - ({it.skipped})" if it.skipped is not None else "iter -"
    w = row.worst_solve
    if w.iter_count is not None:
        iters += (f"; worst solve: {w.iter_count} iter, {w.return_status}, {w.status}, "
                  f"{w.replay_us:.0f} µs replayed")
    print(
        f"{solver:9s} {label:10s} {row.n:6d} solves  {u.median_us:7.1f} / {u.p99_us:7.1f} / {u.max_us:8.1f}   "
        f"<=4ms {100 * row.share_within_4ms:6.2f} %  <=1ms {100 * row.share_within_1ms:6.2f} %   "
        f"p99 vs 4 ms {_verdict(row.p99_within_4ms):6s} worst vs 4 ms {_verdict(row.worst_within_4ms):6s}  "
        f"non-optimal {row.non_optimal} {row.status}  {iters}"
    )


def _print_nlp_rows(solver: str, res: NlpSolverResult) -> None:
    _print_nlp_row(solver, "trajectory", res.trajectory)
    if res.random is not None:
        _print_nlp_row(solver, "random", res.random)
    if res.angle_to_daqp_deg is not None:
        line = "   ".join(
            f"{key.replace('_', ' ')} (n {g.n}) {g.median:.3f} / {g.p99:.3f} / {g.max:.3f}"
            if g.n else f"{key.replace('_', ' ')} (n 0) -"
            for key, g in res.angle_to_daqp_deg.items()
        )
        print(f"{solver:9s} v1 vs DAQP QP v1, random states both optimal [deg, median / p99 / max]: {line}")


def main(argv: list[str] | None = None) -> int:
    all_solvers = AXIS_SOLVERS + NLP_SOLVERS
    parser = argparse.ArgumentParser(prog="vaf bench qp", description=__doc__.splitlines()[0], allow_abbrev=False)
    parser.add_argument("--calls", type=int, default=10_000, help="periods to record and replay (>= 1)")
    parser.add_argument("--states", type=int, default=1_000, help="random states, half near the column (>= 0)")
    parser.add_argument("--nlp-calls", type=int, default=None,
                        help="NLP solvers replay only the first N periods of the trajectory (default: all --calls)")
    parser.add_argument("--iter-sample", type=int, default=ITER_SAMPLE,
                        help="NLP solves per set replayed on the side for iteration counts (>= 0)")
    parser.add_argument("--solvers", default=",".join(all_solvers), help=f"comma-separated subset of {','.join(all_solvers)}")
    add_out_argument(parser)
    args = parser.parse_args(argv)
    solvers = [s for s in args.solvers.split(",") if s]
    unknown = [s for s in solvers if s not in all_solvers]
    nlp_calls = args.calls if args.nlp_calls is None else args.nlp_calls
    if unknown or args.calls < 1 or args.states < 0 or not 1 <= nlp_calls <= args.calls or args.iter_sample < 0:
        parser.error(
            f"need --calls >= 1, --states >= 0, 1 <= --nlp-calls <= --calls, --iter-sample >= 0 and solvers among "
            f"{', '.join(all_solvers)}; got {args.calls}, {args.states}, {nlp_calls}, {args.iter_sample}, {unknown}"
        )
    check_out_file(args.out)
    qp_solvers = [s for s in solvers if s in AXIS_SOLVERS]
    nlp_solvers = [s for s in solvers if s in NLP_SOLVERS]
    kin = Kinematics()
    samples = record(kin, args.calls)
    states = random_states(kin, args.states, AxisQpConfig())
    n_near = sum(s.near_column for s in states)
    print(f"trajectory: {args.calls} periods; random states: {len(states)} ({len(states) - n_near} uniform in the joint "
          f"ranges, {n_near} within {100 * NEAR_COLUMN_M:g} cm of the column pushing into it), each solved cold")
    results: dict[str, QpSolverResult] = {}
    random_results: dict[str, list[AxisQpResult]] = {}
    if qp_solvers:
        print(f"QP: {args.calls} calls per solver on the trajectory, {len(states)} random states (median / p99 / max, µs)")
    for solver in qp_solvers:
        results[solver], random_results[solver] = bench_solver(solver, kin, samples, states)
        _print_qp_rows(solver, results[solver])
    nlp_results: dict[str, NlpSolverResult] = {}
    if nlp_solvers:
        qp_random = None
        if states:  # the reference for the angles: DAQP's v1, solved here if daqp was not benchmarked
            qp_random = random_results["daqp"] if "daqp" in random_results else replay_states(
                AxisQp(AxisQpConfig(solver="daqp"), *kin.limits, T_S), states)[1]
        casadi_kin = CasadiKinematics()
        print(f"NLP: AxisNlp.solve, judged against the {NLP_BUDGET_US:g} µs control period "
              f"(trajectory: first {nlp_calls} periods, warm; random: cold; median / p99 / max, µs; share of solves "
              f"within 4 ms and 1 ms; iterations from a side replay of {args.iter_sample} evenly spaced solves per set)")
        for solver in nlp_solvers:
            nlp_results[solver] = bench_nlp(solver, kin, casadi_kin, samples[:nlp_calls], states, qp_random,
                                            args.iter_sample)
            _print_nlp_rows(solver, nlp_results[solver])
    result = QpBench(args.calls, len(states), n_near, nlp_calls, args.iter_sample, results, nlp_results)
    print(json.dumps(result.summary()))
    params = {"calls": args.calls, "states": args.states, "nlp_calls": nlp_calls, "iter_sample": args.iter_sample,
              "solvers": solvers}
    write_json_report(args.out, "bench qp", params, result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
