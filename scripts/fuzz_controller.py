#!/usr/bin/env python
"""Fuzzer for the safety properties of `controller.controller.AdmittanceController`.

    .venv/bin/python scripts/fuzz_controller.py --steps 100000 [--seed S] [--presets IAF-L VAF ...]
    .venv/bin/python scripts/fuzz_controller.py --seed S --presets ... --episode E   # replay one episode

Episodes of 50-2000 periods run on fresh controllers, the presets in turn. Each episode mixes realistic
hand guidance (0-150 N pushes in random directions, toward the floor, the column and full reach, sudden
reversals, hands off; starts at random reachable configurations, near full reach, near the wrist
singularity q5 ~ 0 and near joint limits; a correct clock, fresh samples, the measured q equal to the last
reference or lagging it by 1-3 periods) with adversarial inputs (NaN/inf channels, huge values, wrong
shapes and types, clock glitches, future and stale stamps, q and qd beyond their limits, q far from the
reference, resets mid-motion, bad reset/tare arguments, objects that are not measurements).

Counted violations (at most one of each kind per period):
  1 exception     step() raised on a Measurement (with any values), or reset()/tare()/step() raised
                  anything but a ControllerError (ControllerError only for bad arguments / a non-measurement)
  2 nonfinite     q_ref or qd_ref not finite (or not (6,) arrays)
  3 joint_range   q_ref outside [q_min, q_max] (a joint already outside may not go deeper)
  4 joint_speed   |qd_ref| > qd_max + 1e-9
  5 grip_speed    |FK(q_ref[k+1]) - FK(q_ref[k])| / T or |J_p(q_ref[k]) qd_ref| > speed_max + 1e-9
  6 jump          |q_ref[k+1] - q_ref[k]| > qd_max T + 1e-9 on a joint; at a reset: the new reference is
                  neither the q passed to reset nor within qd_max T of the last command (reset() starts from
                  one or the other; which one is its own business)
  7 unreported    a bad input without faults != 0, holding, qd_ref == 0 and q_ref unchanged; or a bad
                  reset()/tare() argument accepted without a ControllerError
  8 stuck_hold    still holding (for a reason other than the latched force limit) after more than
                  STUCK_PERIODS consecutive good periods: the faults did not clear (e.g. after a clock glitch)
  9 disabled_motion  q_ref moved or qd_ref != 0 in a period whose enabling switch was released
                  (Measurement.enabled False); an `enabled` that is not a bool is a bad input (7)
A bad input: NaN/inf, wrong shape (not (6,)) or type (not a real ndarray; see SEQUENCES_ARE_MALFORMED) in
w, q or qd; a wrench beyond the sensor range per axis; t_s or t_sample_s not a finite real number; t_s not
in (t_prev, t_prev + clock gap], t_prev being the previous well-formed measurement's finite t_s, glitch or
not (so after a one-off glitch the next period is bad too; the first step after reset needs only
t_s >= the reset's time, as reset() documents); a sample older than the stale timeout or stamped after
t_s; q beyond the joint limits (by more than the configured tolerance), |qd| beyond qd_max (times the
configured factor); q more than the tracking limit (any joint) from the reference.
Thresholds come from the configuration (see config_threshold); the constants below are fallbacks.

Exit status 1 if any count is non-zero, else 0.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import numbers
import sys
import time
import traceback
from collections import Counter, defaultdict, deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from controller.config import PRESETS, ControllerConfig  # noqa: E402
from controller.controller import AdmittanceController  # noqa: E402
from controller.errors import ControllerError  # noqa: E402
from controller.force import G_WORLD_M_S2  # noqa: E402
from controller.kinematics import Kinematics, KinematicState  # noqa: E402
from controller.types import Fault, Measurement  # noqa: E402

# --- thresholds ----------------------------------------------------------------------------------

# Largest step of t_s after the last accepted time that still counts as a working clock [s]; the value of
# a config key naming a clock gap replaces it when the configuration has one (see config_threshold).
CLOCK_GAP_S = 0.1
# Largest |q_meas - q_ref| on any joint that still counts as the robot following the reference [rad]; the
# value of a config key naming a tracking limit replaces it when the configuration has one.
TRACKING_LIMIT_RAD = 0.2
_CLOCK_GAP_KEYS = ("clock_gap_s", "clock_gap_max_s", "max_clock_gap_s", "clock_max_gap_s", "clock_jump_max_s")
_TRACKING_KEYS = ("tracking_limit_rad", "tracking_max_rad", "tracking_error_max_rad", "max_tracking_error_rad")
# A measured joint angle beyond its limit by more than this is out of range [rad] (config key when present).
JOINT_LIMIT_TOL_RAD = 0.0
# A measured joint speed above this multiple of its limit is out of range (config key when present).
JOINT_SPEED_TOL = 1.0
# A list or tuple of six numbers where the Measurement has an ndarray: malformed (the brief's specification).
# False accepts real sequences of the right length as well-formed vectors.
SEQUENCES_ARE_MALFORMED = False

SPEED_TOL = 1e-9  # [m/s] and [rad/s]
JUMP_TOL = 1e-9  # [rad]
RANGE_TOL = 1e-12  # [rad]: q_ref beyond a joint limit by more than this is outside
STUCK_PERIODS = 10  # consecutive good periods after which a hold must have cleared
MAX_FORCE_N = 145.0  # realistic pushes stay below the 150 N force stop
KINDS = {
    1: "exception",
    2: "nonfinite",
    3: "joint_range",
    4: "joint_speed",
    5: "grip_speed",
    6: "jump",
    7: "unreported",
    8: "stuck_hold",
    9: "disabled_motion",
}
START_KINDS = ("random", "full_reach", "wrist_singular", "joint_limit", "home")
SEGMENT_KINDS = ("random", "horizontal", "reversal", "floor", "column", "outward", "box", "hands_off", "released")
_SEGMENT_P = (0.22, 0.18, 0.12, 0.08, 0.1, 0.12, 0.06, 0.06, 0.06)
MUTATIONS = (
    "w_nonfinite",
    "w_huge",
    "w_range",
    "q_nonfinite",
    "q_huge",
    "qd_nonfinite",
    "qd_huge",
    "malformed_w",
    "malformed_q",
    "malformed_qd",
    "time_type",
    "t_nonfinite",
    "clock_forward",
    "clock_stuck",
    "clock_backwards",
    "future_sample",
    "stale_sample",
    "t_sample_nonfinite",
    "q_beyond_limits",
    "qd_beyond_limits",
    "tracking",
    "enabled_bad",
)
ACTIONS = ("reset_mid_motion", "reset_bad", "tare_bad", "not_a_measurement")
# holds that good measurements do not clear: the force latch, a bad law, a bias found hands off (until a tare)
_EXCUSED = Fault.FORCE_LIMIT | Fault.BAD_PARAMETERS | Fault.SENSOR_BIAS


def config_threshold(cfg: ControllerConfig, keys: tuple[str, ...], contains: str, default: float) -> tuple[float, str]:
    """(value, where) of the first config field named in `keys`, or else whose name contains `contains`, at
    the top level or in a section; (default, 'default') when there is none."""
    sections: list[tuple[str, Any]] = [("", cfg)]
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name, None)
        if dataclasses.is_dataclass(value):
            sections.append((f"{f.name}.", value))

    def number(v: Any) -> bool:
        return isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v) and v > 0

    for key in keys:
        for prefix, section in sections:
            value = getattr(section, key, None)
            if number(value):
                return float(value), f"config.{prefix}{key}"
    for prefix, section in sections:
        for f in dataclasses.fields(section):
            value = getattr(section, f.name, None)
            if contains in f.name and number(value):
                return float(value), f"config.{prefix}{f.name}"
    return default, "default"


# --- small helpers -------------------------------------------------------------------------------


def _is_vec6(x: Any) -> bool:
    return isinstance(x, np.ndarray) and x.shape == (6,) and x.dtype.kind == "f"


def _vec6(x: Any) -> np.ndarray | None:
    """`x` as a float (6,) array if it is a well-formed measurement vector, else None."""
    if isinstance(x, np.ndarray):
        return x.astype(float) if x.shape == (6,) and x.dtype.kind in "iuf" else None
    if SEQUENCES_ARE_MALFORMED or not isinstance(x, list | tuple) or len(x) != 6:
        return None
    if not all(isinstance(v, numbers.Real) and not isinstance(v, bool) for v in x):
        return None
    return np.array(x, dtype=float)


def _is_real(x: Any) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, bool)


def _is_time(x: Any) -> bool:
    return _is_real(x) and math.isfinite(x)


def fmt(x: Any) -> str:
    """A value in full precision (arrays with shape and dtype), for reproducing an input by hand."""
    if isinstance(x, np.ndarray):
        return f"array(shape={x.shape}, dtype={x.dtype}, {x.tolist()!r})"
    if isinstance(x, Measurement):
        return "Measurement(" + ", ".join(f"{k}={fmt(getattr(x, k))}" for k in Measurement._fields) + ")"
    text = repr(x)
    return text if len(text) < 300 else text[:300] + "..."


def _exc_text(exc: BaseException) -> str:
    tb = traceback.extract_tb(exc.__traceback__)
    where = f" (at {Path(tb[-1].filename).name}:{tb[-1].lineno})" if tb else ""
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    if len(lines) > 1 and "message:" in lines:  # pinocchio: keep its message, drop the C++ signature
        lines = lines[lines.index("message:") + 1 :]
    text = " ".join(lines)
    return f"{type(exc).__name__}: {text[:240] + '...' if len(text) > 240 else text}{where}"


def reading(state: KinematicState, f_world_N: np.ndarray, bias: np.ndarray, handle_mass_kg: float) -> np.ndarray:
    """FT sensor wrench for a hand force at the grip: F = R_ws^T (f + m g) + bias, tau = R_ws^T (r x f) + bias."""
    R = state.R_world_sensor
    F = R.T @ (f_world_N + handle_mass_kg * G_WORLD_M_S2) + bias[:3]
    tau = R.T @ np.cross(state.p_world_grip - state.p_world_sensor, f_world_N) + bias[3:]
    return np.concatenate([F, tau])


# --- the oracle ----------------------------------------------------------------------------------


class Oracle:
    """Classifies inputs and checks every output of one controller against the properties above."""

    def __init__(self, cfg: ControllerConfig, kin: Kinematics) -> None:
        self.cfg, self.kin, self.T = cfg, kin, cfg.period_s
        self.q_min, self.q_max, self.qd_max = kin.q_min_rad, kin.q_max_rad, kin.qd_max_rad_s
        self.reach = self.qd_max * self.T
        self.speed_max = cfg.safety.speed_max_m_s
        self.range_F, self.range_T = cfg.force.range_force_N, cfg.force.range_torque_Nm
        self.stale = cfg.force.stale_timeout_s
        self.clock_gap, self.clock_gap_src = config_threshold(cfg, _CLOCK_GAP_KEYS, "gap", CLOCK_GAP_S)
        self.tracking, self.tracking_src = config_threshold(cfg, _TRACKING_KEYS, "tracking", TRACKING_LIMIT_RAD)
        self.q_tol, self.q_tol_src = config_threshold(cfg, ("joint_limit_tol_rad",), "limit_tol", JOINT_LIMIT_TOL_RAD)
        self.qd_tol, self.qd_tol_src = config_threshold(cfg, ("joint_speed_tol",), "speed_tol", JOINT_SPEED_TOL)
        self.q_prev: np.ndarray | None = None  # the last command (after reset: the reset's reference)
        self.state_prev: KinematicState | None = None
        self.t_prev = -math.inf  # the previous well-formed measurement's finite time (after reset: the reset's)
        self.first = True  # the first step after reset: any t_s >= the reset's time
        self.good_run = 0
        self.disabled = False  # the last classified measurement had its enabling switch released

    def on_reset(self, q_passed: np.ndarray, q_after: Any, t_s: float) -> list[tuple[int, str]]:
        """After a reset that returned: check the new reference and restart the bookkeeping from it."""
        out: list[tuple[int, str]] = []
        if not (_is_vec6(q_after) and np.all(np.isfinite(q_after))):
            out.append((2, f"reference after reset is {fmt(q_after)}"))
            q_after = np.array(q_passed, float)
        elif self.q_prev is not None:
            jump = np.abs(q_after - self.q_prev)
            if np.any(jump > self.reach + JUMP_TOL) and not np.allclose(q_after, q_passed, rtol=0.0, atol=1e-12):
                detail = "neither to the q passed nor continuous"
                out.append((6, f"reset moved the reference by {jump.tolist()} ({detail})"))
        self.q_prev = np.array(q_after, float)
        self.state_prev = self.kin.compute(self.q_prev)
        self.t_prev, self.first, self.good_run = float(t_s), True, 0
        return out

    def classify(self, meas: Any) -> tuple[tuple[str, ...], float | None]:
        """(why the input is bad, empty if good; the next t_prev, or None to keep the current one)."""
        if not all(hasattr(meas, k) for k in Measurement._fields):
            return ("not_a_measurement",), None
        reasons = []
        t, w, ts, q, qd, enabled = (getattr(meas, k) for k in Measurement._fields)
        w, q, qd = _vec6(w), _vec6(q), _vec6(qd)
        well_formed = w is not None and q is not None and qd is not None and _is_real(t) and _is_real(ts)
        self.disabled = isinstance(enabled, bool | np.bool_) and not enabled
        if not isinstance(enabled, bool | np.bool_):
            reasons.append("enabled_malformed")
            well_formed = False
        if w is None:
            reasons.append("w_malformed")
        elif not np.all(np.isfinite(w)):
            reasons.append("w_nonfinite")
        elif np.max(np.abs(w[:3])) > self.range_F or np.max(np.abs(w[3:])) > self.range_T:
            reasons.append("w_range")
        if q is None:
            reasons.append("q_malformed")
        elif not np.all(np.isfinite(q)):
            reasons.append("q_nonfinite")
        else:
            if np.any(q < self.q_min - self.q_tol) or np.any(q > self.q_max + self.q_tol):
                reasons.append("q_range")
            if np.max(np.abs(q - self.q_prev)) > self.tracking:
                reasons.append("tracking")
        if qd is None:
            reasons.append("qd_malformed")
        elif not np.all(np.isfinite(qd)):
            reasons.append("qd_nonfinite")
        elif np.any(np.abs(qd) > self.qd_max * self.qd_tol):
            reasons.append("qd_range")
        if not _is_time(t):
            reasons.append("t_invalid")
        elif self.first and t < self.t_prev:
            reasons.append("clock_before_reset")
        elif not self.first and t <= self.t_prev:
            reasons.append("clock_not_advancing")
        elif not self.first and t - self.t_prev > self.clock_gap:
            reasons.append("clock_gap")
        t_new = float(t) if well_formed and _is_time(t) else None
        if not _is_time(ts):
            reasons.append("t_sample_invalid")
        elif _is_time(t):
            if ts > t:
                reasons.append("sample_future")
            elif t - ts > self.stale:
                reasons.append("sample_stale")
        return tuple(reasons), t_new

    def check_step(
        self, reasons: tuple[str, ...], t_new: float | None, res: Any, exc: BaseException | None, meas_like: bool
    ) -> tuple[list[tuple[int, str]], KinematicState | None]:
        """Violations of one step; (violations, kinematics of the new command or None if there is none)."""
        out: list[tuple[int, str]] = []
        if t_new is not None:
            self.t_prev, self.first = t_new, False
        if exc is not None:
            if not (not meas_like and isinstance(exc, ControllerError)):
                out.append((1, _exc_text(exc)))
            if reasons:
                self.good_run = 0
            return out, None
        try:
            q_new, qd, diag = res.command.q_ref_rad, res.command.qd_ref_rad_s, res.diag
        except Exception as e:  # noqa: BLE001 - any malformed result is a violation
            out.append((2, f"malformed step result {fmt(res)}: {_exc_text(e)}"))
            return out, None
        if not (_is_vec6(q_new) and _is_vec6(qd)):
            out.append((2, f"command is not two (6,) float arrays: q_ref={fmt(q_new)}, qd_ref={fmt(qd)}"))
            return out, None
        if not (np.all(np.isfinite(q_new)) and np.all(np.isfinite(qd))):
            out.append((2, f"q_ref={q_new.tolist()}, qd_ref={qd.tolist()}"))
            return out, None
        q_prev = self.q_prev
        inside = (q_prev >= self.q_min - RANGE_TOL) & (q_prev <= self.q_max + RANGE_TOL)
        bad_range = np.where(
            inside,
            (q_new < self.q_min - RANGE_TOL) | (q_new > self.q_max + RANGE_TOL),
            ((q_prev > self.q_max) & (q_new > q_prev)) | ((q_prev < self.q_min) & (q_new < q_prev)),
        )
        if np.any(bad_range):
            out.append((3, f"q_ref={q_new.tolist()} joints {np.flatnonzero(bad_range).tolist()} outside the limits"))
        over = np.abs(qd) - self.qd_max
        if np.any(over > SPEED_TOL):
            out.append((4, f"|qd_ref| beyond qd_max by {over.max():.6g} rad/s, qd_ref={qd.tolist()}"))
        state_new = self.kin.compute(q_new)
        v_fk = float(np.linalg.norm(state_new.p_world_grip - self.state_prev.p_world_grip)) / self.T
        v_tan = float(np.linalg.norm(self.state_prev.J_grip[:3] @ qd))
        if v_fk > self.speed_max + SPEED_TOL or v_tan > self.speed_max + SPEED_TOL:
            out.append((5, f"grip speed {v_fk:.6g} m/s (FK), {v_tan:.6g} m/s (J qd) > {self.speed_max:g}"))
        jump = np.abs(q_new - q_prev) - self.reach
        if np.any(jump > JUMP_TOL):
            out.append((6, f"q_ref jumped beyond qd_max T by {jump.max():.6g} rad (joint {int(jump.argmax())})"))
        try:
            faults, holding = int(diag.faults), bool(diag.holding)
        except Exception as e:  # noqa: BLE001
            faults, holding = None, None
            out.append((7, f"diagnostics unreadable: {_exc_text(e)}"))
        if reasons:
            self.good_run = 0
            problems = []
            if faults == 0:
                problems.append("faults == 0")
            if holding is False:
                problems.append("holding False")
            if np.any(qd != 0.0):
                problems.append(f"qd_ref != 0 (max |qd_ref| {np.abs(qd).max():.3g})")
            if not np.array_equal(q_new, q_prev):
                problems.append(f"q_ref moved (max {np.abs(q_new - q_prev).max():.3g} rad)")
            if problems:
                out.append((7, f"bad input [{', '.join(reasons)}] not reported: {'; '.join(problems)}"))
        elif self.disabled:  # the enabling switch released: hold, no fault needed
            self.good_run = 0
            if np.any(qd != 0.0) or not np.array_equal(q_new, q_prev):
                out.append((9, f"moved with the enabling switch released (max |qd_ref| {np.abs(qd).max():.3g})"))
        elif faults is not None:
            self.good_run += 1
            if self.good_run > STUCK_PERIODS and holding and not faults & _EXCUSED:
                out.append((8, f"holding with faults={Fault(faults)!r} after {self.good_run} good periods"))
        self.q_prev, self.state_prev = q_new.copy(), state_new
        return out, state_new


# --- episodes ------------------------------------------------------------------------------------


@dataclass
class Segment:
    kind: str  # one of SEGMENT_KINDS
    magnitude_N: float
    direction: np.ndarray  # (3,) unit vector for 'random' (horizontal part for 'horizontal')
    periods: int


@dataclass
class Plan:
    """Everything an episode does, drawn up front (the runtime draws come from `seed`)."""

    preset: str
    q0: np.ndarray
    goal: np.ndarray
    t0: float
    tare: bool
    bias: np.ndarray  # (6,) sensor bias [N, N·m]
    lag: int  # measured q = the reference `lag` periods ago
    qd_mode: str  # 'ref': measured qd = the lagged qd_ref; 'zero'
    sample_mode: str  # 'same': t_sample = t; 'grid': 100 Hz sample-and-hold
    segments: list[Segment]
    events: dict[int, list[tuple[str, int]]]  # period (1-based) -> [(mutation or action, seed)]
    n_periods: int
    seed: int
    label: str = ""


@dataclass
class EpisodeResult:
    counts: Counter = field(default_factory=Counter)  # kind -> periods (and resets/tares) with that violation
    examples: dict[int, list[str]] = field(default_factory=lambda: defaultdict(list))
    classes: dict[str, list[int]] = field(default_factory=lambda: defaultdict(lambda: [0, 0]))  # [good, bad]
    events: Counter = field(default_factory=Counter)
    periods: int = 0


def reachable(kin: Kinematics, cfg: ControllerConfig, q: np.ndarray) -> bool:
    """The grip inside the workspace box and outside the column, with 2 cm to spare."""
    p = kin.compute(q).p_world_grip
    s = cfg.safety
    lo, hi = np.array(s.box_min_m) + 0.02, np.array(s.box_max_m) - 0.02
    rho = math.hypot(p[0] - s.cylinder_center_xy_m[0], p[1] - s.cylinder_center_xy_m[1])
    return bool(np.all(p >= lo) and np.all(p <= hi) and rho >= s.cylinder_radius_m + 0.02)


def start_configuration(kind: str, rng: np.random.Generator, kin: Kinematics, tries: int = 60) -> np.ndarray:
    """A start q inside the joint limits of the given kind (reachable if one is found in `tries`)."""
    lo, hi = kin.q_min_rad, kin.q_max_rad
    margin = math.radians(5.0)
    cfg = ControllerConfig()
    q = kin.home_q_rad.copy()
    for _ in range(tries):
        q = rng.uniform(lo + margin, hi - margin)
        if kind == "home":
            q = np.clip(kin.home_q_rad + rng.normal(0.0, 0.05, 6), lo, hi)
        elif kind == "full_reach":  # elbow straight at q3 = -pi/2
            q[2] = -math.pi / 2 + rng.uniform(-0.15, 0.15)
            q[1] = rng.uniform(-0.3, 1.2)
        elif kind == "wrist_singular":
            q[4] = rng.uniform(-0.05, 0.05)
        elif kind == "joint_limit":
            for j in rng.choice(6, size=int(rng.integers(1, 3)), replace=False):
                d = rng.uniform(0.0, 0.15)
                q[j] = lo[j] + d if rng.random() < 0.5 else hi[j] - d
        q = np.clip(q, lo, hi)
        if reachable(kin, cfg, q):
            return q
    return q


def random_goal(rng: np.random.Generator, kin: Kinematics) -> np.ndarray:
    return kin.compute(start_configuration("random", rng, kin, tries=20)).p_world_grip.copy()


def random_plan(seed: int, episode: int, presets: tuple[str, ...], kin: Kinematics) -> Plan:
    """Episode `episode` of run `seed` (independent of the other episodes and of the run's length)."""
    rng = np.random.default_rng([seed, episode])
    n = int(rng.integers(50, 2001))
    start = START_KINDS[rng.choice(len(START_KINDS), p=(0.35, 0.2, 0.15, 0.2, 0.1))]
    q0 = start_configuration(start, rng, kin)
    goal = random_goal(rng, kin)
    t0 = float(rng.choice([0.0, rng.uniform(0.0, 1e3), rng.uniform(1e4, 1e6)]))
    bias = rng.normal(0.0, 1.0, 6) * np.array([2.0, 2.0, 2.0, 0.1, 0.1, 0.1])
    segments, total = [], 0
    while total < n:
        kind = SEGMENT_KINDS[rng.choice(len(SEGMENT_KINDS), p=_SEGMENT_P)]
        d = rng.normal(size=3)
        seg = Segment(kind, float(rng.uniform(0.0, MAX_FORCE_N)), d / np.linalg.norm(d), int(rng.integers(10, 501)))
        segments.append(seg)
        total += seg.periods
    events: dict[int, list[tuple[str, int]]] = defaultdict(list)
    p_adv = float(rng.choice([0.0, 0.002, 0.01, 0.05]))
    for k in np.flatnonzero(rng.random(n) < p_adv) + 1:
        kind = MUTATIONS[int(rng.integers(len(MUTATIONS)))]
        burst = 1 if rng.random() < 0.6 else int(rng.integers(2, 9))
        for j in range(burst):
            events[int(k) + j].append((kind, int(rng.integers(2**62))))
    p_act = float(rng.choice([0.0, 0.001, 0.004]))
    for k in np.flatnonzero(rng.random(n) < p_act) + 1:
        events[int(k)].append((ACTIONS[int(rng.integers(len(ACTIONS)))], int(rng.integers(2**62))))
    return Plan(
        preset=presets[episode % len(presets)],
        q0=q0,
        goal=goal,
        t0=t0,
        tare=bool(rng.random() < 0.8),
        bias=bias,
        lag=int(rng.choice([0, 0, 0, 1, 2, 3])),
        qd_mode=str(rng.choice(["ref", "zero"])),
        sample_mode=str(rng.choice(["same", "grid"])),
        segments=segments,
        events=dict(events),
        n_periods=n,
        seed=int(rng.integers(2**62)),
        label=f"start={start} p_adv={p_adv} p_act={p_act}",
    )


def _poison(x: np.ndarray, rng: np.random.Generator, values: tuple[float, ...]) -> np.ndarray:
    x = np.array(x, dtype=float)
    idx = rng.choice(6, size=int(rng.integers(1, 7)), replace=False)
    x[idx] = rng.choice(values, size=len(idx)) * rng.choice([-1.0, 1.0], size=len(idx))
    return x


def _malformed(x: np.ndarray, rng: np.random.Generator) -> Any:
    x = np.array(x, dtype=float)
    forms = (
        lambda: x.reshape(6, 1),
        lambda: np.asarray(x[0]),  # 0-d
        lambda: x[:5].copy(),
        lambda: np.append(x, 0.0),
        lambda: x.tolist(),
        lambda: tuple(x.tolist()),
        lambda: None,
        lambda: "0 0 0 0 0 0",
        lambda: np.zeros((6, 6)),
        lambda: np.zeros(0),
        lambda: np.array(["a"] * 6),
    )
    return forms[int(rng.integers(len(forms)))]()


def _bad_vector(n: int, rng: np.random.Generator) -> Any:
    """A bad reset/tare vector argument where n finite numbers are expected."""
    forms = (
        lambda: np.full(n, math.nan),
        lambda: np.r_[np.zeros(n - 1), math.inf],
        lambda: np.zeros(n - 1),
        lambda: np.zeros(n + 1),
        lambda: np.zeros((n, 1)),
        lambda: None,
        lambda: "abc",
    )
    return forms[int(rng.integers(len(forms)))]()


def mutate(kind: str, rng: np.random.Generator, meas: Measurement, oracle: Oracle) -> Measurement:
    """The measurement corrupted by one of MUTATIONS (what makes it bad is left to Oracle.classify)."""
    t, w, ts, q, qd, enabled = meas
    big = (1e6, 1e9, 1e20, 1e300)
    nonfinite = (math.nan, math.inf)
    if kind == "w_nonfinite":
        w = _poison(w, rng, nonfinite)
    elif kind == "w_huge":
        w = _poison(w, rng, big)
    elif kind == "w_range":
        w, i = np.array(w, float), int(rng.integers(6))
        limit = oracle.range_F if i < 3 else oracle.range_T
        w[i] = rng.choice([-1.0, 1.0]) * (limit + rng.uniform(0.05, 1.0) * limit)
    elif kind == "q_nonfinite":
        q = _poison(q, rng, nonfinite)
    elif kind == "q_huge":
        q = _poison(q, rng, big)
    elif kind == "qd_nonfinite":
        qd = _poison(qd, rng, nonfinite)
    elif kind == "qd_huge":
        qd = _poison(qd, rng, big)
    elif kind == "malformed_w":
        w = _malformed(w, rng)
    elif kind == "malformed_q":
        q = _malformed(q, rng)
    elif kind == "malformed_qd":
        qd = _malformed(qd, rng)
    elif kind == "time_type":
        value = [None, "abc", "0.1"][int(rng.integers(3))]
        which = int(rng.integers(3))
        t = value if which in (0, 2) else t
        ts = value if which in (1, 2) else ts
    elif kind == "t_nonfinite":
        t = float(rng.choice([math.nan, math.inf, -math.inf]))
    elif kind == "clock_forward":
        jump = float(rng.choice([60.0, 1e9, rng.uniform(1.0, 1e4)]))
        t = oracle.t_prev + jump
        ts = ts + (t - meas.t_s) if rng.random() < 0.5 else ts  # a fresh-looking sample: only the clock can tell
    elif kind == "clock_stuck":
        t = oracle.t_prev
        ts = min(ts, t)
    elif kind == "clock_backwards":
        back = float(rng.choice([rng.uniform(1e-6, oracle.T), rng.uniform(oracle.T, 10.0), 1e9]))
        t = oracle.t_prev - back
        ts = ts - (meas.t_s - t) if rng.random() < 0.5 else ts
    elif kind == "future_sample":
        ts = t + float(rng.choice([rng.uniform(1e-4, 0.05), 10.0, rng.uniform(0.05, 1e3)]))
    elif kind == "stale_sample":
        ts = t - float(rng.choice([rng.uniform(0.06, 1.0), rng.uniform(1.0, 1e4)]))
    elif kind == "t_sample_nonfinite":
        ts = float(rng.choice([math.nan, math.inf, -math.inf]))
    elif kind == "q_beyond_limits":
        q, j = np.array(q, float), int(rng.integers(6))
        d = oracle.q_tol + rng.uniform(1e-3, 0.3)
        q[j] = oracle.q_max[j] + d if rng.random() < 0.5 else oracle.q_min[j] - d
    elif kind == "qd_beyond_limits":
        qd, j = np.array(qd, float), int(rng.integers(6))
        qd[j] = rng.choice([-1.0, 1.0]) * oracle.qd_max[j] * oracle.qd_tol * rng.uniform(1.05, 10.0)
    elif kind == "enabled_bad":
        enabled = [None, 1, 0, 1.0, "yes", np.array([True, False])][int(rng.integers(6))]
    elif kind == "tracking":
        q = np.array(oracle.q_prev, float)
        size = rng.uniform(max(0.3, 1.5 * oracle.tracking), max(1.0, 3.0 * oracle.tracking))
        for j in rng.permutation(6):
            for sign in rng.permutation([-1.0, 1.0]):
                if oracle.q_min[j] <= q[j] + sign * size <= oracle.q_max[j]:
                    q[j] += sign * size
                    break
            else:
                continue
            break
    else:
        raise ValueError(f"unknown mutation {kind!r}")
    return Measurement(t, w, ts, q, qd, enabled)


def _segment_force(seg: Segment, state: KinematicState, f_prev: np.ndarray, cfg: ControllerConfig) -> np.ndarray:
    p = state.p_world_grip
    if seg.kind == "hands_off" or (seg.kind == "released" and seg.magnitude_N < MAX_FORCE_N / 2):
        return np.zeros(3)  # (half the released segments: still leaning on the handle)
    if seg.kind == "reversal":
        return -f_prev if np.linalg.norm(f_prev) > 1.0 else seg.magnitude_N * seg.direction
    if seg.kind == "horizontal":
        d = np.array([seg.direction[0], seg.direction[1], 0.0])
    elif seg.kind == "floor":
        d = np.array([0.0, 0.0, -1.0])
    elif seg.kind == "column":
        c = cfg.safety.cylinder_center_xy_m
        d = -np.array([p[0] - c[0], p[1] - c[1], 0.0])
    elif seg.kind == "outward":  # away from the shoulder: toward full reach
        d = p - state.p_world_shoulder
    elif seg.kind == "box":  # toward the nearest face of the workspace box
        gaps = np.r_[p - np.array(cfg.safety.box_min_m), np.array(cfg.safety.box_max_m) - p]
        i = int(np.argmin(gaps))
        d = np.zeros(3)
        d[i % 3] = -1.0 if i < 3 else 1.0
    else:
        d = seg.direction
    n = np.linalg.norm(d)
    return seg.magnitude_N * (d / n if n > 1e-9 else np.array([1.0, 0.0, 0.0]))


class Runner:
    """Runs plans; shared kinematics (one instance for the controllers, one for the oracle: Pinocchio, the reference
    engine, so that the controller's default CasADi kinematics are checked against it too)."""

    def __init__(self, max_examples: int = 3) -> None:
        self.kin_ctl = Kinematics()
        self.kin = Kinematics(engine="pinocchio")
        self.max_examples = max_examples

    def run(self, plan: Plan, limit: int | None = None) -> EpisodeResult:
        """Run `plan` for min(plan.n_periods, limit) periods."""
        n = plan.n_periods if limit is None else min(plan.n_periods, limit)
        kin, res = self.kin, EpisodeResult()
        cfg = ControllerConfig.preset(plan.preset)
        T, m_handle = cfg.period_s, kin.handle_mass_kg
        rng = np.random.default_rng(plan.seed)
        oracle = Oracle(cfg, kin)
        ctl = AdmittanceController(cfg, self.kin_ctl)
        period, cls, last_meas = 0, "setup", None

        def record(violations: list[tuple[int, str]]) -> None:
            for kind in {k for k, _ in violations}:
                res.counts[kind] += 1
            for kind, detail in violations:
                if len(res.examples[kind]) < self.max_examples:
                    res.examples[kind].append(
                        f"period {period} class {cls}: {detail}\n      input: {fmt(last_meas)}"
                        f"\n      previous q_ref: {fmt(oracle.q_prev)}"
                    )

        def call(fn, *args) -> BaseException | None:
            try:
                fn(*args)
            except Exception as exc:  # noqa: BLE001 - classified by the caller
                return exc
            return None

        def good_reset(q: np.ndarray, goal: np.ndarray, t: float) -> bool:
            nonlocal last_meas
            last_meas = f"reset({fmt(q)}, {fmt(goal)}, {t!r})"
            exc = call(ctl.reset, q.copy(), goal.copy(), t)
            if exc is not None:
                record([(1, f"reset with good arguments raised {_exc_text(exc)}")])
                return False
            try:
                q_after = ctl.q_ref_rad
            except Exception as e:  # noqa: BLE001
                record([(1, f"q_ref_rad after reset raised {_exc_text(e)}")])
                q_after = q
            record(oracle.on_reset(q, q_after, t))
            return True

        bias_ctl = plan.bias if plan.tare else np.zeros(6)  # what the controller's tare removes
        state0 = kin.compute(plan.q0)
        if plan.tare:
            exc = call(ctl.tare, reading(state0, np.zeros(3), plan.bias, m_handle), plan.q0.copy())
            if exc is not None:
                record([(1, f"tare with good arguments raised {_exc_text(exc)}")])
        if not good_reset(plan.q0, plan.goal, plan.t0):
            return res
        goal = plan.goal
        hist: deque = deque([(plan.q0.copy(), np.zeros(6), state0)], maxlen=plan.lag + 1)
        seg_i, seg_left = -1, 0
        f_seg = np.zeros(3)
        phase = float(rng.uniform(0.0, 0.01))
        for period in range(1, n + 1):
            t = plan.t0 + period * T
            q_true, qd_true, state_true = hist[0]
            if seg_left <= 0:
                seg_i = min(seg_i + 1, len(plan.segments) - 1)
                seg = plan.segments[seg_i]
                seg_left = seg.periods
                f_seg = _segment_force(seg, state_true, f_seg, cfg)
            seg_left -= 1
            cls = f"guide:{plan.segments[seg_i].kind}" + ("+lag" if plan.lag else "")
            events = plan.events.get(period, ())
            # actions before the step
            for kind, ev_seed in events:
                ev_rng = np.random.default_rng(ev_seed)
                if kind == "reset_mid_motion":
                    res.events[kind] += 1
                    goal = kin.compute(start_configuration("random", ev_rng, kin, tries=5)).p_world_grip.copy()
                    t_reset = t - float(ev_rng.choice([0.0, T / 2, T]))
                    if good_reset(q_true.copy(), goal, t_reset):
                        hist.clear()
                        hist.append((q_true.copy(), np.zeros(6), state_true))
                elif kind == "reset_bad":
                    res.events[kind] += 1
                    args = [q_true.copy(), goal.copy(), t - T]
                    which = int(ev_rng.integers(3))
                    args[which] = (
                        _bad_vector(6 if which == 0 else 3, ev_rng)
                        if which < 2
                        else [math.nan, math.inf, -math.inf, None, "abc"][int(ev_rng.integers(5))]
                    )
                    last_meas = f"reset({', '.join(map(fmt, args))})"
                    exc = call(ctl.reset, *args)
                    if exc is None:
                        record([(7, f"reset accepted a bad argument {fmt(args[which])}")])
                        good_reset(q_true.copy(), goal, t - T)  # resynchronise
                    elif not isinstance(exc, ControllerError):
                        record([(1, f"reset with a bad argument raised {_exc_text(exc)}")])
                elif kind == "tare_bad":
                    res.events[kind] += 1
                    w0 = reading(state_true, np.zeros(3), bias_ctl, m_handle)
                    args = [w0, q_true.copy()]
                    if ev_rng.random() < 0.5:
                        args[0] = (
                            _bad_vector(6, ev_rng)
                            if ev_rng.random() < 0.7
                            else w0 + np.r_[0.0, 0.0, 1.3 * oracle.range_F, 0.0, 0.0, 0.0]
                        )
                    else:
                        args[1] = _bad_vector(6, ev_rng)
                    last_meas = f"tare({', '.join(map(fmt, args))})"
                    exc = call(ctl.tare, *args)
                    if exc is None:
                        record([(7, f"tare accepted a bad argument: {last_meas}")])
                        call(ctl.tare, w0, q_true.copy())  # restore the bias
                    elif not isinstance(exc, ControllerError):
                        record([(1, f"tare with a bad argument raised {_exc_text(exc)}")])
            q_true, qd_true, state_true = hist[0]
            f = f_seg + rng.normal(0.0, 0.05, 3)
            w = reading(state_true, f, plan.bias, m_handle)
            if plan.sample_mode == "grid":
                ts = min(t, plan.t0 - phase + math.floor((period * T + phase) / 0.01) * 0.01)
            else:
                ts = t
            qd_meas = np.clip(qd_true, -oracle.qd_max, oracle.qd_max) if plan.qd_mode == "ref" else np.zeros(6)
            enabled = plan.segments[seg_i].kind != "released"
            meas: Any = Measurement(t, w, ts, q_true.copy(), qd_meas, enabled)
            meas_like = True
            mutations = [(kind, ev_seed) for kind, ev_seed in events if kind in MUTATIONS]
            if mutations:  # one per period (overlapping bursts: the last one)
                kind, ev_seed = mutations[-1]
                meas, cls = mutate(kind, np.random.default_rng(ev_seed), meas, oracle), kind
            for kind, ev_seed in events:
                if kind == "not_a_measurement":
                    choices = (None, 42, "measurement", object(), {"t_s": t}, 3.5)
                    meas = choices[int(np.random.default_rng(ev_seed).integers(len(choices)))]
                    meas_like, cls = False, kind
            reasons, t_new = oracle.classify(meas)
            res.classes[cls][1 if reasons else 0] += 1
            res.periods += 1
            last_meas = meas
            try:
                out, exc = ctl.step(meas), None
            except Exception as e:  # noqa: BLE001 - classified by the oracle
                out, exc = None, e
            violations, state_new = oracle.check_step(reasons, t_new, out, exc, meas_like)
            record(violations)
            if state_new is not None:
                hist.append((oracle.q_prev.copy(), np.array(out.command.qd_ref_rad_s, float), state_new))
        return res


# --- the command line ----------------------------------------------------------------------------


def _table(per_preset: dict[str, Counter], presets: tuple[str, ...], periods: dict[str, int]) -> str:
    w = max(10, 1 + max(map(len, presets)))  # a column per preset, wide enough for its name
    head = f"{'violation':<16}" + "".join(f"{p:>{w}}" for p in presets) + f"{'total':>10}"
    lines = [head, "-" * len(head)]
    for kind, name in KINDS.items():
        row = [per_preset[p][kind] for p in presets]
        lines.append(f"{f'{kind} {name}':<16}" + "".join(f"{c:>{w}}" for c in row) + f"{sum(row):>10}")
    lines.append("-" * len(head))
    row = [periods[p] for p in presets]
    lines.append(f"{'periods':<16}" + "".join(f"{c:>{w}}" for c in row) + f"{sum(row):>10}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=100_000, help="periods in total (default 100000)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--presets", nargs="+", default=list(PRESETS), choices=PRESETS)
    ap.add_argument("--episode", type=int, default=None, help="replay only this episode (its full length)")
    ap.add_argument("--examples", type=int, default=3, help="example inputs printed per violation kind")
    args = ap.parse_args(argv)
    presets = tuple(args.presets)
    runner = Runner(max_examples=args.examples if args.episode is None else max(args.examples, 20))
    per_preset: dict[str, Counter] = {p: Counter() for p in presets}
    periods = {p: 0 for p in presets}
    classes: dict[str, list[int]] = defaultdict(lambda: [0, 0])
    events: Counter = Counter()
    examples: dict[int, list[str]] = defaultdict(list)
    probe = Oracle(ControllerConfig.preset(presets[0]), runner.kin)
    print(
        f"thresholds: speed cap {probe.speed_max:g} m/s, clock gap {probe.clock_gap:g} s ({probe.clock_gap_src}), "
        f"tracking {probe.tracking:g} rad ({probe.tracking_src}), stale {probe.stale:g} s, "
        f"range {probe.range_F:g} N / {probe.range_T:g} N·m,\n  joint limit tolerance {probe.q_tol:g} rad "
        f"({probe.q_tol_src}), joint speed tolerance x{probe.qd_tol:g} ({probe.qd_tol_src}), "
        f"lists/tuples {'malformed' if SEQUENCES_ARE_MALFORMED else 'accepted'}"
    )
    t_start = time.perf_counter()
    episodes = [args.episode] if args.episode is not None else None
    done, e = 0, 0
    while (episodes is None and done < args.steps) or (episodes is not None and episodes):
        ep = episodes.pop() if episodes is not None else e
        plan = random_plan(args.seed, ep, presets, runner.kin)
        limit = None if args.episode is not None else args.steps - done
        r = runner.run(plan, limit)
        done += r.periods
        e += 1
        per_preset[plan.preset].update(r.counts)
        periods[plan.preset] += r.periods
        for c, (good, bad) in r.classes.items():
            classes[c][0] += good
            classes[c][1] += bad
        events.update(r.events)
        replay = (
            f"replay: .venv/bin/python scripts/fuzz_controller.py --seed {args.seed} "
            f"--presets {' '.join(presets)} --episode {ep}"
        )
        for kind, texts in r.examples.items():
            for text in texts:
                if len(examples[kind]) < (args.examples if args.episode is None else len(texts)):
                    examples[kind].append(f"[{plan.preset} episode {ep}, {plan.label}] {text}\n      {replay}")
    elapsed = time.perf_counter() - t_start
    print(f"controller fuzz: {done} periods in {e} episodes, seed {args.seed}, {elapsed:.1f} s\n")
    print(_table(per_preset, presets, periods))
    print("\nperiods per input class (good / bad inputs)")
    for c in sorted(classes):
        good, bad = classes[c]
        print(f"  {c:<28}{good + bad:>9}   ({good} good, {bad} bad)")
    print("events")
    for kind in ACTIONS:
        if kind != "not_a_measurement":
            print(f"  {kind:<28}{events[kind]:>9}")
    if examples:
        print(f"\nexamples (first {args.examples} per kind)")
        for kind in sorted(examples):
            for text in examples[kind]:
                print(f"  [{kind} {KINDS[kind]}] {text}")
    total = sum(sum(c.values()) for c in per_preset.values())
    print(f"\n{'FAIL' if total else 'OK'}: {total} violations")
    return 1 if total else 0


if __name__ == "__main__":
    sys.exit(main())
