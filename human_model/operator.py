"""The synthetic operator: the five layers put together, stepped once per control period.

Per period, from the TRUE handle state (p, v):
  1. perception: sight gets (p, own plan) `visual_delay_s` late, touch gets (own force, v, dither)
     `haptic_delay_s` late (`DelayLine`s);
  2. touch: felt resistance R̂ (smoothed |f|/|v|), the extremum seeker's gradient, the effort pace κ;
  3. plan: the intended point p_plan moves at planned speed σ along heading h
       reach        route re-planned around the column, minimum-jerk pace, effort limit, haptic steering;
       unknown_goal the plan re-anchored to the felt handle; probe a fan of directions (search.py), follow the
                    easiest by extremum seeking, probe again after a stall (a wall) or a heavy feeling, stop
                    when the fan says every way is heavy or the easy way turned back;
       stiff_arm    back-and-forth along the task's axis with the co-contraction stiffness (layer 2, touch, is
                    not stepped: nothing felt changes a co-contracted stroke);
     σ never exceeds what the preferred force buys against the felt load (F_pref / R̂), nor a speed that
     would reach the column in less than `CONTACT_TIME_S`;
  4. neural target: v_d = σh + g_vis·e_seen  (e_seen: the plan as it was, minus the handle as seen,
     both `visual_delay_s` ago, an efference-copy comparison; across the path only while moving, plus
     a push away from the column if the handle is seen inside half the margin),
     x_d = p_plan + R̂ v_d / K_h + tremor (the push the felt load needs, as a lead of the equilibrium point);
  5. the arm: f = sat(K_h(x_d - x) + B_h(v_d - v)) - m_hand a, plus force noise.
Release: reach, at rest with the seen goal error within tolerance (held `REST_DWELL_S`); unknown
goal, at rest after the felt arrival; any mode, at the task's time limit.

Plain floats: `step` runs every 4 ms. Per period, what several stages need is worked out once (the felt
speed and force, R̂, the plan's and the seen handle's offset from the column), a min(a, b) is written
`b if b < a else a` (the same value without the builtin's call) and the phases are compared with
module-level aliases of the `Phase` members (a member looked up on the enum class costs ~0.07 µs).
"""

from __future__ import annotations

import math
import numbers
from enum import StrEnum
from math import atan2, cos, exp, hypot, isfinite, log, sin, sqrt
from typing import NamedTuple

import numpy as np

from human_model.arm import ArmImpedance
from human_model.errors import HumanModelError
from human_model.feedback import REST_SPEED_M_PER_S, DelayLine, ReleaseMonitor
from human_model.haptics import (
    MIN_FELT_FORCE_N,
    MOVING_SPEED_M_PER_S,
    RESISTANCE_FILTER_S,
    SPEED_FILTER_S,
    STEADY_HOLD_S,
    STEADY_RATE_PER_S,
    ArrivalFeeler,
    ExtremumSeeker,
    FeltResistance,
    SteadyPace,
)
from human_model.params import VolunteerParams
from human_model.search import (
    PROBE_DURATION_S,
    PROBE_HOLD_S,
    PROBE_RAMP_S,
    ProbeSweep,
    StallDetector,
    Walls,
    probe_shape,
)
from human_model.planner import (
    FORCE_FILTER_S,
    MIN_JERK_PEAK_SPEED,
    PACE_MIN,
    EffortPace,
    min_jerk_position,
    min_jerk_speed,
    min_jerk_speed_at_share,
    plan_route,
    route_step,
)
from human_model.task import Task
from human_model.tremor import ForceNoise, NormalStream, Tremor, step_both

MIN_MOVE_DURATION_S = 0.6  # the unloaded plan never takes less than this [s]
HAPTIC_MAX_DEVIATION_RAD = math.radians(60.0)  # reach: largest felt-easier deviation from the route
HAPTIC_RETURN_S = 2.0  # reach: without a felt gradient the deviation fades back over this time [s]
STEER_FADE_M = 0.10  # reach: dither and deviation fade out over the last this-much of the route [m]
GOAL_REACHED_M = 1e-4  # the plan point snaps onto the goal this close to it [m]
CONTACT_TIME_S = 1.0  # heading at the column, the plan keeps at least this time to contact [s]
EXPLORE_RAMP_S = 1.0  # unknown goal: the plan speeds up over this time [s]
STOP_RAMP_S = 0.5  # unknown goal: and stops over this time once it feels arrived [s]
EAGER_MAX = 3.0  # unknown goal: turning gain multiplier when it feels heavy (felt R / easiest R, capped)
# The felt resistance starts from the load the volunteers got used to before the trials: they first
# guided the robot with IAF-M (250 N·s/m), then IAF-L (100 N·s/m) (thesis §4.3); about their geometric mean.
RESISTANCE_PRIOR_NS_PER_M = 150.0
TURNED_BACK_RAD = 0.5 * math.pi + 1e-6  # unknown goal: the easy way points back: more than a quarter turn away
_CHOICE_STREAM = 0xC401  # the operator's random choices among probes that feel the same (own stream)
_HALF_WAY_SPEED = min_jerk_speed_at_share(0.5)  # braking shape while half the stroke or more is left
_LOG_PACE_MIN = math.log(PACE_MIN)  # (planner.EffortPace, inlined in `step`)
_PROBE_LISTEN_END_S = PROBE_RAMP_S + PROBE_HOLD_S  # (search.probe_listening, inlined)


class Phase(StrEnum):
    TRANSPORT = "transport"  # reach: moving along the route
    CORRECT = "correct"  # reach: plan at the goal, correcting what is seen
    PROBE = "probe"  # unknown goal: pushing a fan of directions to feel which is easiest
    EXPLORE = "explore"  # unknown goal: following what feels easiest
    STOP = "stop"  # unknown goal: it feels arrived, braking
    STIFF = "stiff"  # stiff-arm back-and-forth
    RELEASED = "released"  # let go: done
    TIMEOUT = "timeout"  # let go at the time limit


_CORRECT, _PROBE, _EXPLORE, _STOP = Phase.CORRECT, Phase.PROBE, Phase.EXPLORE, Phase.STOP  # for the period's checks


def stiff_arm_stroke(task: Task, t_rel_s: float) -> tuple[float, float]:
    """The stiff-arm plan's (offset along the task's axis [m], its rate [m/s]) at t_rel_s: back-and-forth of the
    task's amplitude and rate, the amplitude faded in over the first cycle (minimum jerk)."""
    w = 2.0 * math.pi * task.stiff_arm_freq_Hz
    ramp_s = 1.0 / task.stiff_arm_freq_Hz
    x = t_rel_s / ramp_s
    if x < 1.0:  # the first cycle: the amplitude ramps up (minimum jerk)
        amp = task.stiff_arm_amplitude_m * min_jerk_position(x)
        amp_rate = task.stiff_arm_amplitude_m * min_jerk_speed(x) / ramp_s
    else:
        amp, amp_rate = task.stiff_arm_amplitude_m, 0.0
    wave = sin(w * t_rel_s)
    return amp * wave, amp_rate * wave + amp * w * cos(w * t_rel_s)


class OperatorDiagnostics(NamedTuple):
    p_world_intended: np.ndarray  # (3,) neural target x_d [m]
    v_planned_m_s: float  # planned speed σ [m/s]
    resistance_Ns_per_m: float  # felt force per unit speed R̂ [N·s/m]
    heading: np.ndarray  # (3,) unit planned push/motion direction
    phase: str  # a `Phase` value


class OperatorOutput(NamedTuple):
    force_world_N: np.ndarray  # (3,) force the hand applies at the grip [N]
    released: bool  # the hand let go: the trial is over
    diag: OperatorDiagnostics


class Operator:
    """One synthetic volunteer doing one task; `step` once per control period with the true handle state."""

    def __init__(self, params: VolunteerParams, task: Task, seed: int) -> None:
        if not isinstance(params, VolunteerParams):
            raise HumanModelError(f"params must be a VolunteerParams, got {type(params).__name__}")
        if not isinstance(task, Task):
            raise HumanModelError(f"task must be a Task, got {type(task).__name__}")
        if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
            raise HumanModelError(f"seed={seed!r} must be an integer >= 0")
        self.params, self.task, self.seed = params, task, int(seed)
        rng = np.random.default_rng(self.seed)
        err_angle, dither_phase, heading0 = (2.0 * math.pi * u for u in rng.random(3).tolist())
        normals = NormalStream(rng)

        pp = params
        stiff = task.mode == "stiff_arm"
        k = pp.cocontraction_stiffness_N_per_m if stiff else pp.arm_stiffness_N_per_m
        b = pp.stiff_arm_damping_Ns_per_m if stiff else pp.arm_damping_Ns_per_m
        self.arm = ArmImpedance(k, b, pp.hand_mass_kg, pp.peak_force_N)
        e = pp.goal_perception_error_m
        self.goal_seen_xy = (task.p_goal_world[0] + e * math.cos(err_angle),
                             task.p_goal_world[1] + e * math.sin(err_angle))
        self.route_radius_m = task.keepout_radius_m + pp.safety_margin_m if task.keepout_radius_m > 0 else 0.0
        self.safe_radius_m = task.keepout_radius_m + 0.5 * pp.safety_margin_m
        self._stiff, self._reach = stiff, task.mode == "reach"
        self._has_column = task.keepout_radius_m > 0.0
        # `_clear_heading` has something to do only nearer the column than this, or (outer) farther than that; the
        # plan's calls check it first (elsewhere it returns the heading as it is and forgets the slide side)
        self._clear_below_m = self.safe_radius_m if self._has_column else -math.inf
        self._clear_above_m = task.workspace_radius_m
        self.visual = DelayLine(pp.visual_delay_s)
        self.haptic = DelayLine(pp.haptic_delay_s)
        self.felt = FeltResistance(RESISTANCE_PRIOR_NS_PER_M)
        self.seeker = ExtremumSeeker(0.0 if stiff else pp.haptic_dither_amp_rad, pp.haptic_dither_freq_Hz,
                                     dither_phase)
        self.pace = EffortPace(pp.preferred_force_N, pp.effort_adapt_rate_per_s)
        self.steady = SteadyPace()
        self._listening = False  # the extremum seeker uses the felt resistance (steady pace)
        self.release = ReleaseMonitor()
        self.arrival = ArrivalFeeler(pp.arrival_resistance_ratio)
        self.tremor = Tremor(pp.tremor_freq_Hz, pp.tremor_amp_m, normals)
        self.noise = ForceNoise(pp.force_noise_N, normals)
        self._choices = np.random.default_rng(np.random.SeedSequence([self.seed, _CHOICE_STREAM]))
        self.walls = Walls()  # unknown goal: where the handle was blocked
        self.stall = StallDetector()
        self.sweep: ProbeSweep | None = None  # unknown goal: the fan of probes under way
        self._probe: tuple[int, float, float] | None = None  # (index, heading [rad], start [s]) of the probe on
        self._probe_tag = -1  # index of the probe whose felt samples the current force makes (-1: none)
        self.t_explore_s = 0.0  # unknown goal: when the current explore phase began [s]
        self.sweeps = 0  # unknown goal: fans probed so far (the first, then one after each stall or heavy feeling)
        # a probe lasts until its last listened-to sample has been felt (longer than PROBE_DURATION_S only for
        # haptic delays above PROBE_DURATION_S - PROBE_RAMP_S - PROBE_HOLD_S, i.e. 0.25 s)
        self._probe_span_s = max(PROBE_DURATION_S, PROBE_RAMP_S + PROBE_HOLD_S + pp.haptic_delay_s)
        self._came_rad: float | None = None  # the heading that felt heavy before the current fan [rad]

        self.phase = Phase.STIFF if stiff else Phase.TRANSPORT if task.mode == "reach" else Phase.PROBE
        self.heading_rad = heading0  # unknown goal: heading of the search (the first fan starts here) [rad]
        self.deviation_rad = 0.0  # reach: felt-easier deviation from the route [rad]
        self.side = 0
        self._slide_side = 0  # at a wall: +1 sliding counter-clockwise around the column, -1 clockwise
        self.tau = 0.0  # minimum-jerk phase of the accelerating half
        self.length0_m = 0.0
        self.duration_s = MIN_MOVE_DURATION_S
        self.sigma_m_s = 0.0
        self.stop_from_m_s = 0.0
        self.t_stop_s = 0.0
        self.h = (1.0, 0.0, 0.0)  # planned push direction, dither included
        self.h_path = (1.0, 0.0, 0.0)  # the same without the dither: the direction the plan travels
        self._t0: float | None = None
        self._t_prev = 0.0
        self._v_prev = (0.0, 0.0, 0.0)
        self._p0 = (0.0, 0.0, 0.0)
        self._plan = [0.0, 0.0, 0.0]
        self._released_output: OperatorOutput | None = None

    # --- the period ----------------------------------------------------------------------------

    def step(self, t_s: float, p_world_handle: np.ndarray, v_world_handle: np.ndarray) -> OperatorOutput:
        """Force the hand applies now, from the true handle position [m] and velocity [m/s], (3,) each."""
        if self._released_output is not None:
            return self._released_output
        if isinstance(p_world_handle, np.ndarray):
            p_world_handle = p_world_handle.tolist()
        if isinstance(v_world_handle, np.ndarray):
            v_world_handle = v_world_handle.tolist()
        px, py, pz = p_world_handle
        vx, vy, vz = v_world_handle
        t = float(t_s)
        if not (isfinite(t) and isfinite(px) and isfinite(py) and isfinite(pz)
                and isfinite(vx) and isfinite(vy) and isfinite(vz)):
            raise HumanModelError(f"non-finite operator input at t_s={t_s!r}: p={p_world_handle!r}, "
                                  f"v={v_world_handle!r}")
        if self._t0 is None:
            self._start(t, (px, py, pz), (vx, vy, vz))
            dt = 0.0
        else:
            dt = t - self._t_prev
            if not dt > 0.0:
                raise HumanModelError(f"t_s={t_s!r} must increase from step to step (previous {self._t_prev!r})")
        t_rel = t - self._t0  # type: ignore[operator]
        task, pp = self.task, self.params
        if t_rel >= task.time_limit_s:
            return self._let_go(Phase.TIMEOUT)
        if dt > 0.0:
            v_prev = self._v_prev
            ax, ay, az = (vx - v_prev[0]) / dt, (vy - v_prev[1]) / dt, (vz - v_prev[2]) / dt
        else:
            ax = ay = az = 0.0
        self._t_prev, self._v_prev = t, (vx, vy, vz)
        stiff = self._stiff
        k_h, b_h, m_hand, peak_N = self.arm

        # 1. perception
        plan = self._plan
        sx, sy, sz, qx, qy, qz = self.visual.push_read(t, (px, py, pz, plan[0], plan[1], plan[2]))  # seen handle, own plan then
        if stiff:
            # A co-contracted arm drives the stroke by its impedance: nothing it feels changes what it does (no
            # effort pacing, no haptic steering, no release by feel), so the touch layer is not stepped; and
            # (unless the task asks for it) no delayed visual correction, so that what oscillates in the
            # stability sweep is the robot coupled to a stiff arm, not the operator's own delayed loops.
            dither = 0.0
            self._plan_stiff(t_rel)
            r_hat = RESISTANCE_PRIOR_NS_PER_M
        else:
            fhx, fhy, fhz, vhx, vhy, vhz, dither_felt, tag_felt, phx, phy = self.haptic.read(t)
            felt_speed = sqrt(vhx * vhx + vhy * vhy + vhz * vhz)
            felt_force = sqrt(fhx * fhx + fhy * fhy + fhz * fhz)
            # 2. touch: FeltResistance.feel, ExtremumSeeker.update (haptics.py) and EffortPace.update (planner.py)
            # inlined, the same arithmetic in the same order on those objects' state (three calls fewer per period)
            felt, seeker, pace = self.felt, self.seeker, self.pace
            if not (felt_speed < MOVING_SPEED_M_PER_S or felt_force < MIN_FELT_FORCE_N):  # moving and pushing: felt
                log_r = log(felt_force / felt_speed)  # ln R, R = |f|/|v|
                w = dt / RESISTANCE_FILTER_S  # R̂: smoothed in log
                felt.log_value += (log_r - felt.log_value) * (1.0 if 1.0 < w else w)
                # extremum seeking: ln R washed out (τ = 1/f), times the dither the felt force was pushed with
                # (efference copy), averaged over one dither period: ĝ ≈ d ln R/dθ; unsteady samples only reset the washout
                if seeker.log_r_slow is None or not self._listening:
                    seeker.log_r_slow = log_r
                else:
                    high_pass = log_r - seeker.log_r_slow
                    w = dt / seeker.washout_s
                    seeker.log_r_slow += high_pass * (1.0 if 1.0 < w else w)
                    amp = seeker.amp_rad
                    if amp > 0.0:
                        demod = high_pass * dither_felt * 2.0 / (amp * amp)
                        w = dt / seeker.average_s
                        seeker.gradient += (demod - seeker.gradient) * (1.0 if 1.0 < w else w)
                if tag_felt >= 0 and self.sweep is not None:
                    self.sweep.feel(int(tag_felt), log_r)
            # the pace: d ln κ/dt = rate·(1 − F/F_pref), F the felt force smoothed over FORCE_FILTER_S, κ ∈ [κ_min, 1]
            w = dt / FORCE_FILTER_S
            pace.force_N += (felt_force - pace.force_N) * (1.0 if 1.0 < w else w)
            log_pace = pace.log_pace + dt * pace.rate_per_s * (1.0 - pace.force_N / pace.preferred_force_N)
            log_pace = _LOG_PACE_MIN if _LOG_PACE_MIN > log_pace else log_pace
            pace.log_pace = log_pace = 0.0 if 0.0 < log_pace else log_pace
            kappa = exp(log_pace)
            r_felt = exp(felt.log_value)  # R̂ [N·s/m]
            # 3. plan; the intent waits for a handle that lags beyond what the arm can pull (peak force / K_h)
            dither = seeker.amp_rad * sin(seeker.omega_rad_s * t_rel + seeker.phase_rad)  # ExtremumSeeker.dither_rad
            h_path = self.h_path
            lag = (qx - sx) * h_path[0] + (qy - sy) * h_path[1]
            pull = 1.0 - lag * k_h / peak_N
            pull = 0.0 if 0.0 > pull else pull
            kappa *= 1.0 if 1.0 < pull else pull
            effort_speed = pp.preferred_force_N / r_felt  # what the preferred force buys: the plan never asks more
            if self._reach:
                dither = self._plan_reach(dt, kappa, dither, effort_speed)
            else:
                # no visual target: the plan starts from where the hand feels the handle is now (the felt position
                # extrapolated over the haptic delay, a forward model), never pulling it back onto an earlier
                # plan (minimal intervention, Todorov & Jordan 2002)
                tau = pp.haptic_delay_s
                plan[0], plan[1] = phx + vhx * tau, phy + vhy * tau
                dither = self._plan_unknown(dt, t_rel, kappa, dither, effort_speed, sx, sy, felt_speed)
            r_hat = r_felt
        sigma, (hx, hy, hz) = self.sigma_m_s, self.h
        if not stiff:
            # SteadyPace.update (haptics.py) inlined: the seeker listens once |dσ/dt| < 1.5 σ/s has held 0.5 s
            steady = self.steady
            if dt > 0.0:
                w = dt / SPEED_FILTER_S
                w = 1.0 if 1.0 < w else w
                steady.rate_m_s2 += ((sigma - steady.speed_m_s) / dt - steady.rate_m_s2) * w
                steady.speed_m_s = sigma
            is_steady = sigma > MOVING_SPEED_M_PER_S and abs(steady.rate_m_s2) < STEADY_RATE_PER_S * sigma
            steady.steady_for_s = steady.steady_for_s + dt if is_steady else 0.0
            self._listening = steady.steady_for_s >= STEADY_HOLD_S
        # 4. neural target
        g = pp.visual_gain_per_s
        ex, ey, ez = qx - sx, qy - sy, qz - sz
        phase = self.phase
        if not stiff and phase is not _CORRECT:  # transport, probe, explore, stop
            ux, uy = self.h_path[0], self.h_path[1]
            along = ex * ux + ey * uy  # no hurrying to catch up with the plan: correct across its path only
            ex, ey = ex - along * ux, ey - along * uy
        if self._has_column:
            cx, cy = task.keepout_center_xy
            dx, dy = sx - cx, sy - cy
            dist = hypot(dx, dy)
            if dist < self.safe_radius_m:  # the handle is seen inside the half margin
                ex, ey = self._keep_clear(dx, dy, dist, ex, ey, outer=False)  # nor correcting through the column
                ex, ey = self._push_off(dx, dy, dist, ex, ey)
        if stiff and not task.stiff_arm_visual_correction:
            g = 0.0
        vdx, vdy, vdz = sigma * hx + g * ex, sigma * hy + g * ey, sigma * hz + g * ez
        lead = r_hat / k_h
        tx, ty, tz, nx, ny, nz = step_both(self.tremor, self.noise, dt)  # tremor (into x_d), force noise
        xdx, xdy, xdz = plan[0] + lead * vdx + tx, plan[1] + lead * vdy + ty, plan[2] + lead * vdz + tz
        # 5. the arm (arm.py's ArmImpedance.force inlined): f = sat_peak(K_h(x_d - x) + B_h(v_d - v)) - m_hand a,
        # plus the force noise
        fx = k_h * (xdx - px) + b_h * (vdx - vx)
        fy = k_h * (xdy - py) + b_h * (vdy - vy)
        fz = k_h * (xdz - pz) + b_h * (vdz - vz)
        norm = sqrt(fx * fx + fy * fy + fz * fz)
        if norm > peak_N:  # the muscle force saturates; the hand-mass reaction does not
            s = peak_N / norm
            fx, fy, fz = fx * s, fy * s, fz * s
        fx, fy, fz = fx - m_hand * ax + nx, fy - m_hand * ay + ny, fz - m_hand * az + nz
        if not stiff:
            self.haptic.push(t, (fx, fy, fz, vx, vy, vz, dither, self._probe_tag, px, py))
        if dt > 0.0:
            plan[0] += sigma * hx * dt
            plan[1] += sigma * hy * dt
            plan[2] += sigma * hz * dt
        if (phase is _CORRECT or phase is _STOP) and self._release_due(dt, sx, sy, felt_speed):
            return self._let_go(Phase.RELEASED)
        diag = OperatorDiagnostics(np.array((xdx, xdy, xdz)), sigma, r_hat, np.array(self.h), phase.value)
        return OperatorOutput(np.array((fx, fy, fz)), False, diag)

    # --- helpers -------------------------------------------------------------------------------

    def _start(self, t: float, p: tuple[float, float, float], v: tuple[float, float, float]) -> None:
        """First period: the operator sees where the handle is and plans from there."""
        self._t0 = self._t_prev = t
        self._v_prev = v
        self._p0 = p
        self._plan = list(p)
        self.haptic.push(t, (0.0, 0.0, 0.0, v[0], v[1], v[2], 0.0, -1, p[0], p[1]))
        task = self.task
        if task.mode == "reach":
            route = plan_route(p[:2], self.goal_seen_xy, task.keepout_center_xy, self.route_radius_m)
            self.side = route.side
            self.length0_m = route.length_m
            self.duration_s = max(MIN_JERK_PEAK_SPEED * route.length_m / self.params.preferred_peak_speed_m_per_s,
                                  MIN_MOVE_DURATION_S)
            if route.length_m <= GOAL_REACHED_M:
                self.phase = Phase.CORRECT
                self._plan[:2] = self.goal_seen_xy
        elif task.mode == "stiff_arm":
            self.h = self.h_path = task.stiff_arm_axis
        else:
            self._start_sweep(self.heading_rad, came_rad=None)

    def _plan_reach(self, dt: float, kappa: float, dither: float, effort_speed_m_s: float) -> float:
        """Move the plan along the re-planned route; returns the dither actually applied [rad].
        `effort_speed_m_s`: the speed the preferred force buys against the felt resistance."""
        if self.phase is _CORRECT:
            self.sigma_m_s = 0.0
            return 0.0
        plan, (gx, gy), (cx, cy) = self._plan, self.goal_seen_xy, self.task.keepout_center_xy
        x, y = plan[0], plan[1]
        hx, hy, remaining, self.side = route_step(x, y, gx, gy, cx, cy, self.route_radius_m, self.side)
        if remaining <= GOAL_REACHED_M:
            self.phase = Phase.CORRECT
            plan[0], plan[1] = gx, gy
            self.sigma_m_s = 0.0
            return 0.0
        pp = self.params
        dev = self.deviation_rad + dt * (-pp.haptic_gain_rad_per_s * self.seeker.gradient
                                         - self.deviation_rad / HAPTIC_RETURN_S)
        dev = -HAPTIC_MAX_DEVIATION_RAD if -HAPTIC_MAX_DEVIATION_RAD > dev else dev
        self.deviation_rad = dev = HAPTIC_MAX_DEVIATION_RAD if HAPTIC_MAX_DEVIATION_RAD < dev else dev
        fade = remaining / STEER_FADE_M
        fade = 1.0 if 1.0 < fade else fade
        dither *= fade
        dx, dy = x - cx, y - cy  # the plan point from the column
        dist = hypot(dx, dy)
        near = dist < self._clear_below_m  # kept clear of the column (a NaN heading takes that path too, as before)
        turn = pp.haptic_weight * dev * fade  # the route's heading turned by the felt-easier deviation
        c, s = cos(turn), sin(turn)
        hx, hy = c * hx - s * hy, s * hx + c * hy
        if near or not (isfinite(hx) and isfinite(hy)):
            hx, hy = self._clear_heading(dx, dy, dist, hx, hy, outer=False)
        else:
            self._slide_side = 0
        self.h_path = (hx, hy, 0.0)
        c, s = cos(dither), sin(dither)  # and the push by the dither
        hx, hy = c * hx - s * hy, s * hx + c * hy
        if near or not (isfinite(hx) and isfinite(hy)):
            hx, hy = self._clear_heading(dx, dy, dist, hx, hy, outer=False)
        else:
            self._slide_side = 0
        # cruise: the unloaded bell's peak, slowed by the pace, never above what the preferred force buys
        cruise = kappa * MIN_JERK_PEAK_SPEED * self.length0_m / self.duration_s
        cruise = effort_speed_m_s if effort_speed_m_s < cruise else cruise
        # braking: the second half of a minimum-jerk bell of duration T0 peaking at the cruise speed
        stroke_m = cruise * self.duration_s / MIN_JERK_PEAK_SPEED
        shape_t = min_jerk_speed(self.tau) if self.tau < 0.5 else MIN_JERK_PEAK_SPEED
        if stroke_m > 0.0:
            share = remaining / stroke_m
            shape_d = _HALF_WAY_SPEED if share >= 0.5 else min_jerk_speed_at_share(share)
        else:
            shape_d = 0.0
        shape = shape_d if shape_d < shape_t else shape_t
        sigma = self._approach_limit(dx, dy, dist, hx, hy, cruise / MIN_JERK_PEAK_SPEED * shape)
        if dt > 0.0:
            step_max = remaining / dt  # never step past the goal
            sigma = step_max if step_max < sigma else sigma
        self.tau += kappa * dt / self.duration_s
        self.sigma_m_s, self.h = sigma, (hx, hy, 0.0)
        return dither

    def _plan_unknown(self, dt: float, t_rel: float, kappa: float, dither: float, effort_speed_m_s: float,
                      seen_x: float, seen_y: float, felt_speed_m_s: float) -> float:
        """Probe a fan of directions, follow what feels easiest, stop once every way feels heavy; a stall is a
        wall: turn away and probe again. Returns the dither actually applied [rad]. `effort_speed_m_s`: the
        speed the preferred force buys against the felt resistance; (seen_x, seen_y): the handle as seen."""
        if self.phase is _PROBE:
            self._plan_probe(t_rel, kappa, effort_speed_m_s)
            if self.phase is _PROBE:
                return 0.0
        self._probe_tag = -1
        pp = self.params
        if self.phase is _EXPLORE:
            # the heavier it feels compared with the easiest felt so far, the more eagerly it turns
            best = self.arrival.log_best
            if best is None:
                eager = 1.0
            else:
                eager = exp(self.felt.log_value - best)
                eager = EAGER_MAX if EAGER_MAX < eager else eager
            self.heading_rad -= dt * eager * pp.haptic_gain_rad_per_s * self.seeker.gradient
            plan, th = self._plan, self.heading_rad
            cx, cy = self.task.keepout_center_xy
            dx, dy = plan[0] - cx, plan[1] - cy  # the plan point from the column
            dist = hypot(dx, dy)
            near = dist < self._clear_below_m or dist > self._clear_above_m  # the column or the workspace edge
            cos_th, sin_th = cos(th), sin(th)
            if near or cos_th != cos_th or sin_th != sin_th:  # (a NaN heading takes that path too, as before)
                ux, uy = self._clear_heading(dx, dy, dist, cos_th, sin_th, outer=True)
            else:
                ux, uy = cos_th, sin_th
                self._slide_side = 0
            at_wall = ux != cos_th or uy != sin_th
            if at_wall:  # sliding along the column or the workspace edge: that is the heading now
                self.heading_rad = atan2(uy, ux)
            self.h_path = (ux, uy, 0.0)
            c, s = cos(dither), sin(dither)  # the push: the path's heading turned by the dither
            hx, hy = c * ux - s * uy, s * ux + c * uy
            if near or not (isfinite(hx) and isfinite(hy)):
                hx, hy = self._clear_heading(dx, dy, dist, hx, hy, outer=True)
            else:
                self._slide_side = 0
            self.h = (hx, hy, 0.0)
            cruise = kappa * pp.explore_speed_m_per_s
            cruise = effort_speed_m_s if effort_speed_m_s < cruise else cruise
            sigma = cruise * min_jerk_position((t_rel - self.t_explore_s) / EXPLORE_RAMP_S)  # 0→1 ramp
            self.sigma_m_s = self._approach_limit(dx, dy, dist, hx, hy, sigma)
            ramped = t_rel - self.t_explore_s >= EXPLORE_RAMP_S
            pushing = ramped and self.sigma_m_s > 2.0 * REST_SPEED_M_PER_S
            if self.stall.update(dt, pushing, felt_speed_m_s, REST_SPEED_M_PER_S):
                self.walls.add(plan[0], plan[1], self.heading_rad)
                self._start_sweep(self.heading_rad + 0.5 * math.pi, came_rad=None)
                self.sigma_m_s = 0.0
                return 0.0
            travelled_m = hypot(seen_x - self._p0[0], seen_y - self._p0[1])
            if self.arrival.update(dt, self.felt.log_value, travelled_m, ramped and not at_wall):
                # it suddenly feels heavy: stop and probe around; the fan decides whether this is the goal
                self._start_sweep(self.heading_rad + 0.5 * math.pi, came_rad=self.heading_rad)
                self.sigma_m_s = 0.0
                return 0.0
            return dither
        self.sigma_m_s = self.stop_from_m_s * (1.0 - min_jerk_position((t_rel - self.t_stop_s) / STOP_RAMP_S))
        return 0.0

    def _start_sweep(self, start_rad: float, came_rad: float | None) -> None:
        """Begin a fan of probes from `start_rad` (a quarter turn apart, refined while the resolution allows).
        `came_rad`: the heading that began to feel heavy (None for the first fan and after a stall)."""
        pp = self.params
        self._came_rad = came_rad
        self.phase = Phase.PROBE
        self.sweeps += 1
        self.sweep = ProbeSweep(start_rad, pp.direction_resolution_rad, pp.resistance_weber_fraction,
                                self._may_probe, lambda: float(self._choices.random()),
                                use_touch=pp.haptic_gain_rad_per_s > 0.0)
        self._probe = None
        self.stall.reset()
        self.arrival.restart()

    def _may_probe(self, heading_rad: float) -> bool:
        """A direction may be probed unless it points into the column, out of the workspace or at a wall."""
        x, y = self._plan[0], self._plan[1]
        cx, cy = self.task.keepout_center_xy
        dx, dy = x - cx, y - cy
        ux, uy = cos(heading_rad), sin(heading_rad)
        return (self._keep_clear(dx, dy, hypot(dx, dy), ux, uy, outer=True) == (ux, uy)
                and not self.walls.blocks(x, y, heading_rad))

    def _plan_probe(self, t_rel: float, kappa: float, effort_speed_m_s: float) -> None:
        """Push the current probe's direction with its speed profile; at its end, take the next or decide."""
        sweep = self.sweep
        assert sweep is not None
        probe = self._probe
        if probe is None or t_rel - probe[2] >= self._probe_span_s:
            nxt = sweep.next_heading()
            if nxt is None:
                self._end_sweep(t_rel)
                return
            probe = self._probe = (nxt[0], nxt[1], t_rel)
        index, heading, t0 = probe
        plan, (cx, cy) = self._plan, self.task.keepout_center_xy
        dx, dy = plan[0] - cx, plan[1] - cy  # the plan point from the column
        dist = hypot(dx, dy)
        ux, uy = cos(heading), sin(heading)
        if dist < self._clear_below_m or dist > self._clear_above_m or ux != ux or uy != uy:  # (as in _plan_unknown)
            ux, uy = self._clear_heading(dx, dy, dist, ux, uy, outer=True)
        else:
            self._slide_side = 0
        self.h = self.h_path = (ux, uy, 0.0)
        cruise = kappa * self.params.explore_speed_m_per_s
        cruise = effort_speed_m_s if effort_speed_m_s < cruise else cruise
        t_in = t_rel - t0  # time into the probe
        self.sigma_m_s = self._approach_limit(dx, dy, dist, ux, uy, cruise * probe_shape(t_in))
        self._probe_tag = index if PROBE_RAMP_S <= t_in < _PROBE_LISTEN_END_S else -1  # search.probe_listening(t_in)

    def _end_sweep(self, t_rel: float) -> None:
        """The fan is felt: explore the chosen direction, or stop if even the easiest feels heavy (arrived)."""
        result = self.sweep.result  # type: ignore[union-attr]
        assert result is not None
        self._probe, self._probe_tag = None, -1
        best = self.arrival.log_best
        nowhere = result.best_log_r == math.inf
        heavy = best is not None and result.best_log_r - best > self.arrival.log_ratio
        # the way that felt easy became heavy and the easy way now points back: the goal was just passed
        came = self._came_rad
        turned_back = came is not None and abs(math.remainder(result.heading_rad - came, 2.0 * math.pi)) > TURNED_BACK_RAD
        if nowhere or heavy or turned_back:
            self.phase, self.stop_from_m_s, self.t_stop_s = Phase.STOP, 0.0, t_rel
            return
        self.phase = Phase.EXPLORE
        self.heading_rad = result.heading_rad
        self.t_explore_s = t_rel
        self.seeker.reset()
        self.stall.reset()

    def _approach_limit(self, dx: float, dy: float, dist: float, hx: float, hy: float, sigma: float) -> float:
        """Speed capped so that heading (hx, hy) at the column, contact stays at least `CONTACT_TIME_S` away;
        (dx, dy): the plan point's offset from the column's axis, dist its length."""
        if not self._has_column:
            return sigma
        closing = -(hx * dx + hy * dy) / dist  # share of the heading that points at the column
        if closing <= 0.0:
            return sigma
        gap = dist - self.task.keepout_radius_m
        cap = (0.0 if 0.0 > gap else gap) / (CONTACT_TIME_S * closing)
        return cap if cap < sigma else sigma

    def _plan_stiff(self, t_rel: float) -> None:
        """Back-and-forth of the task's amplitude and rate, faded in over one cycle; the plan is set directly."""
        offset, rate = stiff_arm_stroke(self.task, t_rel)
        ux, uy, uz = self.task.stiff_arm_axis
        p0 = self._p0
        self._plan[:] = (p0[0] + offset * ux, p0[1] + offset * uy, p0[2] + offset * uz)
        self.sigma_m_s = abs(rate)
        sign = 1.0 if rate >= 0.0 else -1.0
        self.h = self.h_path = (sign * ux, sign * uy, sign * uz)

    def _keep_clear(self, dx: float, dy: float, dist: float, ux: float, uy: float, outer: bool
                    ) -> tuple[float, float]:
        """Vector (ux, uy) at a point without its part into the column (inside the half margin) or, if `outer`,
        out of the workspace; (dx, dy): the point's offset from the column's axis, dist its length."""
        if dist == 0.0:
            return ux, uy
        nx, ny = dx / dist, dy / dist
        radial = ux * nx + uy * ny
        inward = self._has_column and dist < self.safe_radius_m and radial < 0.0
        outward = outer and dist > self.task.workspace_radius_m and radial > 0.0
        if inward or outward:
            return ux - radial * nx, uy - radial * ny
        return ux, uy

    def _push_off(self, dx: float, dy: float, dist: float, ex: float, ey: float) -> tuple[float, float]:
        """Seen handle inside the half margin (the caller checks that): add the outward error back to it (a
        correction away from the column); (dx, dy): the seen handle's offset from the column's axis, dist its length."""
        if dist == 0.0:
            return ex, ey
        depth = (self.safe_radius_m - dist) / dist
        return ex + depth * dx, ey + depth * dy

    def _clear_heading(self, dx: float, dy: float, dist: float, hx: float, hy: float, outer: bool
                       ) -> tuple[float, float]:
        """Unit heading at a point kept clear (`_keep_clear`). At a wall it slides along it, keeping the
        side it first slid to while it stays there (heading straight at the wall gives no side)."""
        if (self._has_column and dist < self.safe_radius_m) or (outer and dist > self.task.workspace_radius_m):
            ux, uy = self._keep_clear(dx, dy, dist, hx, hy, outer)
        else:  # nothing to keep clear of here
            ux, uy = hx, hy
        if ux == hx and uy == hy:
            self._slide_side = 0
            return hx, hy
        tx, ty = -dy / dist, dx / dist  # counter-clockwise tangent of the wall
        along = ux * tx + uy * ty
        if self._slide_side == 0:
            self._slide_side = 1 if along >= 0.0 else -1
        if along * self._slide_side < 0.2:  # (nearly) head-on: keep sliding the same way
            return self._slide_side * tx, self._slide_side * ty
        norm = hypot(ux, uy)
        return ux / norm, uy / norm

    def _release_due(self, dt: float, seen_x: float, seen_y: float, felt_speed: float) -> bool:
        """In the CORRECT and STOP phases only (the caller checks): let go once at rest with the seen goal error
        within tolerance (reach), or at rest with the plan stopped (unknown goal), held `REST_DWELL_S`."""
        if self.phase is _CORRECT:
            gx, gy = self.goal_seen_xy
            close = hypot(gx - seen_x, gy - seen_y) <= self.params.tolerance_m
            return self.release.update(dt, close and felt_speed < REST_SPEED_M_PER_S)
        return self.release.update(dt, self.sigma_m_s == 0.0 and felt_speed < REST_SPEED_M_PER_S)

    def _let_go(self, phase: Phase) -> OperatorOutput:
        self.phase = phase
        r_hat = RESISTANCE_PRIOR_NS_PER_M if self._stiff else self.felt.value_Ns_per_m  # as `step` reports it
        diag = OperatorDiagnostics(np.array(self._plan), 0.0, r_hat, np.array(self.h), phase.value)
        self._released_output = OperatorOutput(np.zeros(3), True, diag)
        return self._released_output
