"""The hand-guiding controller: one `step` per 4 ms period, measurement in, joint references out.

Per period:
1. check the measurement: every field the right shape and type (else MALFORMED), the clock (CLOCK), the
   reading (finite, in range, fresh, not from the future), the joint state (finite, within the joint
   limits and speeds, close to the reference: STATE_NONFINITE, STATE_RANGE, TRACKING);
2. kinematics at the measured q (sensor orientation, grip position p_e, Jacobian for the QP);
3. force preprocessing (force.py) and the latched force limit (safety.py);
4. any fault: hold (q_ref unchanged, zero joint speed, filter velocity zeroed), report it;
5. parameter law (vaf.py: constant for the IAF presets, the VAF and its variants VAF-intent and VAF-tensor;
   intent_laws.py: VA-accel, VA-dforce; goal_inference.py: the multi-goal law) -> m, d (or a damping tensor);
6. admittance filter (admittance.py; per principal direction for a tensor) -> Cartesian velocity of the grip;
7. workspace boundaries (box, column, reach) and speed cap at the reference pose p_ref = FK(q_ref) (safety.py);
8. joint references (joint_refs.py) integrate q_ref;
9. the speed guard: the commanded grip motion itself, chord |FK(q_ref_next) - FK(q_ref)| / T and tangent
   |J_p(q_ref) qd_ref|, may not exceed the speed cap. The joint references' acceleration bounds (braking
   at a joint limit, near full reach or a singularity) can force joint motion the Cartesian cap of step 7
   never saw; then the whole joint step is scaled down until both speeds are within the cap (the cap wins
   over joint braking) and `Diagnostics.speed_guarded` reports it.
Whenever a limit acted (speed cap, workspace, joint limits, speed guard), the filter's state becomes the
velocity actually commanded, so no limit winds the filter up (releasing the handle stops the robot at
once). Otherwise the state is left alone: the joint references' damped least squares realise v only to
~1e-3 (relative), and feeding that back every period would slow the steady speed f/d by ~2 % (measured,
IAF-L). The controller keeps its own q_ref (initialised from the measured q at reset) and integrates it,
as a position-controlled industrial robot expects; the VAF sees the measured p_e.

Clock policy: each period's time is compared with the previous period's. A step outside
(0, safety.clock_max_gap_s] (backwards, repeated, a jump forward, NaN or inf) is a CLOCK fault for that
period only: the next period compares with this one (finite times only), so after a one-off glitch the
controller re-synchronises within two periods, and a clock that really jumped is followed after one.
The admittance filter always integrates over the configured period T, never over the measured time step.

Enabling switch and the hands-off check (`Measurement.enabled`): a hand-guiding device has a three-position
enabling switch (ISO 10218-1, hand guiding); while it is released the controller holds (no fault: nobody is
guiding) and still reads the sensor. One force sensor cannot tell a bias that appears while the operator
pushes (a shifted zero, a loose connector, a cable pulling on the flange) from the push itself; hands off it
can: `safety.hands_off_check_delay_s` after the release (the hand comes off, the 15 Hz low-pass settles), a
preprocessed force that is not zero (above the deadband, so it would move the robot with nobody on the
handle) is a SENSOR_BIAS fault, latched until the sensor is tared again. The bias is found at the next release,
not when it appears; while the operator holds the handle it acts as a push the operator feels (and
counters), within every limit of this controller.

`step` never raises for a bad measurement: whatever is wrong with it is a fault flag and a hold.

Engines (`ControllerConfig.engine`): this module is the reference. With "compiled" (the default), a period of a
configuration that compiled_step.py supports (the IAF and VAF laws, the compiled QP solvers, no stability stages)
runs as one compiled call with the same arithmetic; every hold, and every period it cannot certify, runs here.
"""

from __future__ import annotations

import math

import numpy as np

from controller import plugins
from controller.admittance import AdmittanceFilter
from controller.axis_nlp import AxisNlp
from controller.axis_qp import NLP_SOLVERS, AxisQp
from controller.compiled_step import GUARD_ITERATIONS, GUARD_SHRINK, CompiledPeriod, supports
from controller.config import ControllerConfig
from controller.errors import ControllerError, StateError
from controller.force import ForcePreprocessor
from controller.energy_tank import EnergyTank
from controller.goal_inference import GoalBelief, MultiGoalLaw
from controller.intent_laws import AccelerationIntentLaw, ForceRateIntentLaw
from controller.oscillation_monitor import OscillationMonitor
from controller.joint_refs import JointReferenceGenerator, JointRefResult
from controller.kinematics import Kinematics, KinematicState
from controller.safety import Safety
from controller.types import HELD, Command, Diagnostics, Fault, LawOutput, LimitFlags, Measurement, StageReport, StepResult
from controller.vaf import ConstantLaw, ParameterLaw, VariableAdmittanceLaw

_SENSOR_FAULTS = int(Fault.SENSOR_NONFINITE | Fault.SENSOR_RANGE | Fault.SENSOR_STALE | Fault.SENSOR_TIME)
_STATE_NONFINITE, _STATE_RANGE, _TRACKING = int(Fault.STATE_NONFINITE), int(Fault.STATE_RANGE), int(Fault.TRACKING)
_STATE_UNUSABLE = _STATE_NONFINITE | _STATE_RANGE  # no kinematics at such a q
_CLOCK, _FORCE_LIMIT, _SENSOR_BIAS = int(Fault.CLOCK), int(Fault.FORCE_LIMIT), int(Fault.SENSOR_BIAS)
_F64 = np.dtype(np.float64)
_REAL_KINDS = "iuf"  # numpy dtype kinds a measurement array may have (not bool, complex, object, str)


class AdmittanceController:
    """Admittance control of the grip point with a constant (IAF) or goal-driven variable (VAF) law."""

    def __init__(self, config: ControllerConfig, kinematics: Kinematics, law: ParameterLaw | None = None) -> None:
        """`law` replaces the one `config.admittance.law` names (e.g. parameters set by a learning agent). A plug-in
        law (`admittance.law = "module:function"`) is made by calling function(config)."""
        self.config = config
        self.kin = kinematics
        T = config.period_s
        limits = kinematics.limits
        self._force = ForcePreprocessor(config.force, T, kinematics.handle_mass_kg, config.admittance.planar)
        self._filter = AdmittanceFilter(T)
        self._safety = Safety(config.safety, T)
        self._joint_refs = JointReferenceGenerator(config.joint_refs, *limits, T)
        adm = config.admittance
        self._law: ParameterLaw
        self._axis_qp: AxisQp | AxisNlp | None = None
        if law is not None:
            self._law = law
        elif plugins.is_reference(adm.law):
            self._law = plugins.build("admittance.law", adm.law, config)
        elif adm.law in ("va_accel", "va_dforce"):
            self._law = _intent_law(config)
        elif adm.law == "constant":
            if adm.planar:
                self._law = ConstantLaw(adm.m_kg, adm.d_Ns_per_m, adm.m_z_kg, adm.d_z_Ns_per_m)
            else:
                self._law = ConstantLaw(adm.m_kg, adm.d_Ns_per_m, adm.m_kg, adm.d_Ns_per_m)
        else:
            qp: AxisQp | AxisNlp | None = None
            if config.vaf.constraint_qp:
                axis_solver = AxisNlp if config.qp.solver in NLP_SOLVERS else AxisQp
                qp = axis_solver(config.qp, *limits, T)
            self._axis_qp = qp
            self._law = VariableAdmittanceLaw(
                config.vaf, adm.planar, adm.m_z_kg, adm.d_z_Ns_per_m, config.force.deadband_N, T, qp,
                tensor=adm.law == "vaf_tensor", intent=config.intent if adm.law == "vaf_intent" else None,
            )
            if adm.law == "multi_goal":
                self._law = _multi_goal_law(config, self._law)
        self._monitor = OscillationMonitor(config.oscillation, T) if config.oscillation.enabled else None
        self._tank = EnergyTank(config.tank, T) if config.tank.enabled else None
        self._q_ref: np.ndarray | None = None
        self._goal = np.zeros(3)
        self._t_prev_s = -math.inf
        self._first_step = True  # the next step is the first after reset
        self._t_last_step_s = -math.inf  # time of the last step that commanded motion or held
        sc = config.safety
        self._q_lo_tol = (kinematics.q_min_rad - sc.joint_limit_tol_rad).tolist()
        self._q_hi_tol = (kinematics.q_max_rad + sc.joint_limit_tol_rad).tolist()
        self._qd_tol = (kinematics.qd_max_rad_s * sc.joint_speed_tol).tolist()
        self._tracking_max_rad = sc.tracking_error_max_rad
        self._clock_gap_s = sc.clock_max_gap_s
        self._released_at_s = math.nan  # when the enabling switch was released (nan: it is held)
        self._bias_latched = False  # the hands-off check found a bias: hold until tare()
        self._p_e = np.zeros(3)
        self._f = np.zeros(3)
        self._law_out: LawOutput = self._law.last
        self._law_hold = getattr(self._law, "hold", None)  # optional (vaf.ParameterLaw)
        self._compiled = CompiledPeriod(self) if config.engine == "compiled" and supports(self) else None
        self._injected = False  # inject_solver_failure is on: the reference code runs every period

    @property
    def q_ref_rad(self) -> np.ndarray:
        """(6,) current joint position reference [rad]."""
        if self._q_ref is None:
            raise StateError("the controller has no reference yet: call reset(q_rad, goal_world, t_s)")
        return self._q_ref.copy()

    @property
    def goal_world(self) -> np.ndarray:
        return self._goal.copy()

    @property
    def law(self) -> ParameterLaw:
        """The parameter law (e.g. for the VAF's ellipsoid axes)."""
        return self._law

    def reset(self, q_rad: np.ndarray, goal_world: np.ndarray, t_s: float, fresh: bool = False) -> None:
        """Start a task toward goal_world at time t_s; clears the filter and the force limit's latch (a SENSOR_BIAS
        latch stays until `tare`: a new task does not fix the sensor).

        The reference never jumps: if the controller is live (it stepped within safety.clock_max_gap_s before
        t_s and the measured q is within the tracking limit of its reference), the task starts from the last
        commanded reference and the joints brake from their last speeds (at the acceleration limit, within
        the speed cap). Otherwise, or with `fresh=True` (the robot was placed there, e.g. a simulation that
        reset its plant), it starts at the measured q_rad. Raises ControllerError for non-finite arguments."""
        q = _finite_vector("q_rad", q_rad, 6)
        goal = _finite_vector("goal_world", goal_world, 3)
        if not (isinstance(t_s, int | float | np.floating) and not isinstance(t_s, bool) and math.isfinite(t_s)):
            raise ControllerError(f"t_s={t_s!r} must be a finite time [s]")
        t_s = float(t_s)
        self._unpack()
        live = (
            not fresh
            and self._q_ref is not None
            and 0.0 <= t_s - self._t_last_step_s <= self.config.safety.clock_max_gap_s
            and float(np.max(np.abs(q - self._q_ref))) <= self.config.safety.tracking_error_max_rad
        )
        if not live:
            self._q_ref = q
            self._joint_refs.reset()
        kin = self.kin.compute(q)
        self._goal = goal
        self._t_prev_s = math.nextafter(t_s, -math.inf)  # the first step may carry the reset's time
        self._first_step = True
        self._p_e = kin.p_world_grip
        self._f = np.zeros(3)
        self._filter.set_velocity((0.0, 0.0, 0.0))
        self._force.reset()
        self._safety.reset()
        self._law.reset(kin.p_world_grip, goal)
        self._law_out = self._law.last
        if self._monitor is not None:
            self._monitor.reset()
        if self._tank is not None:
            self._tank.reset()
        self._pack()

    def set_goal(self, goal_world: np.ndarray) -> None:
        """A new goal; the new task starts at the current grip position."""
        if self._q_ref is None:
            raise StateError("call reset(q_rad, goal_world, t_s) before set_goal()")
        goal = _finite_vector("goal_world", goal_world, 3)
        self._unpack()
        self._goal = goal
        self._law.set_goal(self._p_e, self._goal)
        self._pack()

    def tare(self, w_sensor: np.ndarray, q_rad: np.ndarray) -> None:
        """Remove the sensor bias from a hands-off reading taken at joint angles q_rad."""
        kin = self.kin.compute(_finite_vector("q_rad", q_rad, 6))
        w = _finite_vector("w_sensor", w_sensor, 6)
        self._unpack()
        self._force.tare(w, kin.R_world_sensor)
        self._bias_latched = False
        self._pack()

    def _unpack(self) -> None:
        """Before the reference code runs: its objects up to date with the compiled periods' state."""
        if self._compiled is not None:
            self._compiled.unpack()

    def _pack(self) -> None:
        """After the reference code ran: the compiled periods' state from its objects."""
        if self._compiled is not None:
            self._compiled.pack()

    @property
    def bias_latched(self) -> bool:
        """The hands-off check found a bias (SENSOR_BIAS): the controller holds until `tare` is called."""
        return self._bias_latched

    @property
    def compiled(self) -> bool:
        """Whether periods run compiled (ControllerConfig.engine, compiled_step.py) where they can."""
        return self._compiled is not None

    def step(self, meas: Measurement) -> StepResult:
        """One control period."""
        if self._q_ref is None:
            raise StateError("call reset(q_rad, goal_world, t_s) before step()")
        parsed = _parse(meas)
        compiled = self._compiled
        if compiled is None:
            return self._step(parsed)
        if parsed is not None and not self._injected:
            res = compiled.step(*parsed)
            if res is not None:
                return res
        compiled.unpack()  # the period the compiled code refused (a hold, a retry...) runs here, on the same state
        res = self._step(parsed)
        compiled.pack()
        return res

    def _step(self, parsed: tuple[float, np.ndarray, float, np.ndarray, np.ndarray, bool] | None) -> StepResult:
        """One control period of the reference code."""
        if parsed is None:
            return self._hold(self._t_prev_s, Fault.MALFORMED)
        t_s, w, t_sample_s, q, qd, enabled = parsed
        # Flags as plain ints on the 4 ms path (an IntFlag `|` runs Python code in enum.py); Fault() once, at the end.
        faults = self._clock(t_s) | self._force.check_flags(w, t_s - t_sample_s) | self._check_state(q, qd)
        if enabled:
            self._released_at_s = math.nan
        elif not self._released_at_s <= t_s:  # just released (or a clock that went back): the check restarts
            self._released_at_s = t_s

        kin = None
        if not faults & _STATE_UNUSABLE:
            kin = self.kin.compute(q)
            self._p_e = kin.p_world_grip
        if kin is not None and not faults & _SENSOR_FAULTS:
            sample = self._force.update(w, kin.R_world_sensor)
            self._f = sample.f_world_N
            if self._safety.force_fault(math.hypot(*sample.f_raw_world_N.tolist())):
                faults |= _FORCE_LIMIT
            if (not enabled and t_s - self._released_at_s >= self.config.safety.hands_off_check_delay_s
                    and sample.f_world_N.any()):  # hands off, yet a force that would move the robot
                self._bias_latched = True
        elif self._safety.force_latched:
            faults |= _FORCE_LIMIT
        if self._bias_latched:
            faults |= _SENSOR_BIAS
        if faults or kin is None:
            return self._hold(t_s, Fault(faults))
        if not enabled:
            return self._hold(t_s, Fault.NONE, "disabled")

        law = self._law.update(self._f, self._filter.velocity, q, kin)
        if not (0.0 < law.m_xy_kg < math.inf and 0.0 < law.d_xy_Ns_per_m < math.inf
                and 0.0 < law.m_z_kg < math.inf and 0.0 < law.d_z_Ns_per_m < math.inf):  # e.g. an injected law
            return self._hold(t_s, Fault.BAD_PARAMETERS)
        tensor = law.tensor
        if tensor and not (0.0 < law.m_across_kg < math.inf and 0.0 < law.d_across_Ns_per_m < math.inf
                           and self._tank is None):  # the tank accounts for a scalar mass only
            return self._hold(t_s, Fault.BAD_PARAMETERS)
        staged = self._monitor is not None or self._tank is not None
        if staged:
            f = tuple(self._f.tolist())
            law = self._apply_stages(law, f)
        self._law_out = law
        v_before = self._filter.velocity
        if tensor:
            v = self._filter.step_tensor(self._f, law.v1, law.m_xy_kg, law.d_xy_Ns_per_m, law.m_across_kg,
                                         law.d_across_Ns_per_m, law.m_z_kg, law.d_z_Ns_per_m, self.config.admittance.planar)
        else:
            v = self._filter.step(self._f, law.m_xy_kg, law.d_xy_Ns_per_m, law.m_z_kg, law.d_z_Ns_per_m)
        stages = self._stage_report(f, v_before, v, law) if staged else None
        kin_ref = self.kin.compute(self._q_ref)
        safe = self._safety.limit_velocity(
            kin_ref.p_world_grip.tolist(), v, kin_ref.p_world_wrist.tolist(), kin_ref.p_world_shoulder.tolist()
        )
        out = self._joint_refs.step(self._q_ref, kin_ref.J_grip, np.array(safe.v_m_s))
        out, guarded = self._speed_guard(kin_ref, out)
        if out.limited:
            self._filter.set_velocity(out.v_achieved_m_s)
        elif safe.speed_capped or safe.workspace_clipped:
            self._filter.set_velocity(safe.v_m_s)
        self._q_ref = out.q_ref_next_rad
        self._t_last_step_s = t_s
        limits = LimitFlags(safe.speed_capped, safe.workspace_clipped, out.limited, out.status, guarded)
        diag = Diagnostics(t_s, self._f, out.v_achieved_m_s, self._p_e, law, Fault.NONE, False, limits, stages)
        return StepResult(Command(out.q_ref_next_rad, out.qd_ref_rad_s), diag)

    def _apply_stages(self, law: LawOutput, f: tuple[float, float, float]) -> LawOutput:
        """The oscillation adaptation (extra damping, m/d kept), then the tank (mass increases it can pay for)."""
        m_xy, d_xy, m_z, d_z = law.m_xy_kg, law.d_xy_Ns_per_m, law.m_z_kg, law.d_z_Ns_per_m
        if self._monitor is not None:
            self._monitor.update(f)
            m_xy, d_xy = self._monitor.apply(m_xy, d_xy)
            m_z, d_z = self._monitor.apply(m_z, d_z)
            if law.tensor:  # the extra damping in every direction: across v1 too
                m_across, d_across = self._monitor.apply(law.m_across_kg, law.d_across_Ns_per_m)
                law = law._replace(m_across_kg=m_across, d_across_Ns_per_m=d_across)
        if self._tank is not None:
            m_xy, m_z = self._tank.admit(self._filter.velocity, m_xy, m_z)
        if (m_xy, d_xy, m_z, d_z) != (law.m_xy_kg, law.d_xy_Ns_per_m, law.m_z_kg, law.d_z_Ns_per_m):
            law = law._replace(m_xy_kg=m_xy, d_xy_Ns_per_m=d_xy, m_z_kg=m_z, d_z_Ns_per_m=d_z)
        return law

    def _stage_report(self, f: tuple[float, float, float], v_before: tuple[float, float, float],
                      v: tuple[float, float, float], law: LawOutput) -> StageReport:
        """After the filter's period: the tank takes what it dissipated; both stages' report (a stage that is off:
        nan / False / 0)."""
        osc: tuple[float, bool, int, float] = (math.nan, False, 0, 0.0)
        if self._monitor is not None:
            r = self._monitor.report
            osc = (r.index_N, r.tripped, r.trips, r.d_add_Ns_per_m)
        tank: tuple[float, float, int] = (math.nan, 0.0, 0)
        if self._tank is not None:
            self._tank.fill(f, v_before, v, law.m_xy_kg, law.d_xy_Ns_per_m, law.m_z_kg, law.d_z_Ns_per_m)
            t = self._tank.report
            tank = (t.level_J, t.refused_W, t.refusals)
        return StageReport(*osc, *tank)

    def inject_solver_failure(self, axis_qp: bool = False, joint_refs: bool = False) -> None:
        """Fault injection (tests, `vaf faults`): until called again, every axis-QP and/or joint-reference solve
        counts as failed, exactly as a real solver failure would (fallback axis; joints brake)."""
        if self._axis_qp is not None:
            self._axis_qp.fail_solves = bool(axis_qp)
        self._joint_refs.fail_solves = bool(joint_refs)
        self._injected = bool(axis_qp) or bool(joint_refs)

    def _clock(self, t_s: float) -> int:
        """CLOCK unless 0 < t - t_prev <= clock_max_gap_s (the first step after reset: any t >= the reset's)."""
        dt = t_s - self._t_prev_s
        ok = dt > 0.0 and (dt <= self._clock_gap_s or self._first_step)
        if math.isfinite(t_s):
            self._t_prev_s = t_s
            self._first_step = False
            return 0 if ok else _CLOCK
        return _CLOCK

    def _check_state(self, q: np.ndarray, qd: np.ndarray) -> int:
        """STATE_NONFINITE, STATE_RANGE (beyond a joint limit or speed), TRACKING (far from the reference).
        One plain-float loop: at six joints it costs a fraction of the numpy calls."""
        qs, qds = q.tolist(), qd.tolist()
        if not all(map(math.isfinite, qs + qds)):
            return _STATE_NONFINITE
        faults = 0
        tracking_max = self._tracking_max_rad
        for x, v, lo, hi, v_max, r in zip(qs, qds, self._q_lo_tol, self._q_hi_tol, self._qd_tol, self._q_ref.tolist()):
            if x < lo or x > hi or v > v_max or v < -v_max:
                faults |= _STATE_RANGE
            if x - r > tracking_max or r - x > tracking_max:
                faults |= _TRACKING
        return faults

    def _speed_guard(self, kin_ref: KinematicState, out: JointRefResult) -> tuple[JointRefResult, bool]:
        """Scale the joint step down until the grip's chord and tangent speeds are within the cap."""
        step_max_m = self.config.safety.speed_max_m_s * self.config.period_s  # largest grip motion per period
        p_ref = kin_ref.p_world_grip.tolist()
        tangent_m = math.hypot(*out.v_achieved_m_s.tolist()) * self.config.period_s  # |J_p qd| T, linear in alpha
        chord_m = math.dist(self.kin.grip_position(out.q_ref_next_rad).tolist(), p_ref)
        if tangent_m <= step_max_m and chord_m <= step_max_m:
            return out, False
        tangent_unit_m = tangent_m  # the tangent step at alpha = 1 (it is linear in alpha)
        alpha, step_m = 1.0, max(tangent_m, chord_m)
        for _ in range(GUARD_ITERATIONS):  # rescaling attempts before it gives up and stands still
            alpha *= step_max_m / step_m * (1.0 - GUARD_SHRINK)  # just below the cap (the chord is ~linear in alpha)
            q_try = self._q_ref + alpha * (out.q_ref_next_rad - self._q_ref)
            chord_m = math.dist(self.kin.grip_position(q_try).tolist(), p_ref)
            step_m = max(alpha * tangent_unit_m, chord_m)
            if step_m <= step_max_m:
                break
        else:
            alpha = 0.0  # no scaled step met the cap (never seen): do not move
        return self._joint_refs.rescale(alpha), True

    def _hold(self, t_s: float, faults: Fault, qp_status: str = "hold") -> StepResult:
        """Zero-velocity hold at the current reference; the last good force and parameters are reported."""
        self._filter.set_velocity((0.0, 0.0, 0.0))
        self._joint_refs.reset()  # restart from rest
        self._safety.stop()
        if self._law_hold is not None:
            self._law_hold()
        if math.isfinite(t_s):
            self._t_last_step_s = t_s
        law = self._law_out._replace(qp_status=qp_status, qp_solve_us=0.0, qp_active=())
        diag = Diagnostics(t_s=t_s, f_world_N=self._f, v_ref_m_s=np.zeros(3), p_world_grip=self._p_e, law=law,
                           faults=faults, holding=True, limits=HELD)  # fmt: skip
        return StepResult(Command(self._q_ref.copy(), np.zeros(6)), diag)


def _multi_goal_law(config: ControllerConfig, vaf: VariableAdmittanceLaw) -> MultiGoalLaw:
    """The multi-goal law around the VAF `vaf`: free with the VAF's easy-axis parameters in every direction."""
    sc, v, adm = config.safety, config.vaf, config.admittance
    radius = sc.cylinder_radius_m if sc.keepout_cylinder else 0.0
    belief = GoalBelief(config.goal_inference, config.period_s, sc.cylinder_center_xy_m, radius, config.force.deadband_N)
    m_free = v.d_min_Ns_per_m / v.bandwidth_rad_s if v.mass_mode == "bandwidth" else v.m_min_kg
    return MultiGoalLaw(belief, vaf, m_free, v.d_min_Ns_per_m, adm.m_z_kg, adm.d_z_Ns_per_m, adm.planar)


def _intent_law(config: ControllerConfig) -> AccelerationIntentLaw | ForceRateIntentLaw:
    """VA-accel or VA-dforce, bounded by the VAF's d_min and d_max."""
    v, adm, T = config.vaf, config.admittance, config.period_s
    if adm.law == "va_accel":
        return AccelerationIntentLaw(config.intent, v.d_min_Ns_per_m, v.d_max_Ns_per_m, v.bandwidth_rad_s,
                                     adm.planar, adm.m_z_kg, adm.d_z_Ns_per_m, T)
    return ForceRateIntentLaw(config.intent, v.d_min_Ns_per_m, v.d_max_Ns_per_m, adm.planar, adm.m_z_kg,
                              adm.d_z_Ns_per_m, T)


def _finite_vector(name: str, value: np.ndarray, n: int) -> np.ndarray:
    """A float (n,) copy of `value` (the caller may keep it: reset stores q as the reference)."""
    array = _real_vector(value, n)
    if array is None or not np.all(np.isfinite(array)):
        raise ControllerError(f"{name} must be {n} finite real numbers, got {value!r}")
    return array.copy()


def _real_vector(value: object, n: int) -> np.ndarray | None:
    """`value` as a float (n,) array (itself when it already is one: step only reads it within the period),
    or None if it is not an array or sequence of n real numbers."""
    if type(value) is np.ndarray and value.dtype is _F64:  # the fast path: what the loop sends
        return value if value.shape == (n,) else None
    try:
        array = np.asarray(value)
    except (TypeError, ValueError):  # e.g. ragged sequences
        return None
    if array.shape != (n,) or array.dtype.kind not in _REAL_KINDS:
        return None
    return array.astype(float)


def _real_time(value: object) -> float | None:
    """`value` as a float if it is a real number (NaN and inf included: the clock check judges them)."""
    if type(value) is float:  # the fast path
        return value
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        return None
    return float(value)


def _parse(meas: object) -> tuple[float, np.ndarray, float, np.ndarray, np.ndarray, bool] | None:
    """(t_s, w (6,), t_sample_s, q (6,), qd (6,), enabled) as floats and a bool, or None if any field is missing
    or malformed (`enabled` must be a bool; a measurement type without the field counts as enabled)."""
    try:
        t_s, w, t_sample_s, q, qd = meas.t_s, meas.w_sensor, meas.t_sample_s, meas.q_rad, meas.qd_rad_s  # type: ignore[attr-defined]
    except AttributeError:
        return None
    enabled = getattr(meas, "enabled", True)
    if type(enabled) is not bool:
        if not isinstance(enabled, np.bool_):
            return None
        enabled = bool(enabled)
    t, t_sample = _real_time(t_s), _real_time(t_sample_s)
    w6, q6, qd6 = _real_vector(w, 6), _real_vector(q, 6), _real_vector(qd, 6)
    if t is None or t_sample is None or w6 is None or q6 is None or qd6 is None:
        return None
    return t, w6, t_sample, q6, qd6, enabled
