"""The hand-guiding controller: one `step` per 4 ms period, measurement in, joint references out.

Per period:
1. check the reading (finite, in range, fresh), the joint state (finite) and the clock;
2. kinematics at the measured q (sensor orientation, grip position p_e, Jacobian for the QP);
3. force preprocessing (force.py) and the latched force limit (safety.py);
4. any fault: hold (q_ref unchanged, zero joint speed, filter velocity zeroed), report it;
5. parameter law (vaf.py: constant for the IAF presets, or the VAF) -> m, d;
6. admittance filter (admittance.py) -> Cartesian velocity of the grip;
7. workspace boundaries and speed cap at the reference pose p_ref = FK(q_ref) (safety.py);
8. joint references (joint_refs.py) integrate q_ref. Whenever a limit acted (speed cap, workspace,
   joint limits), the filter's state becomes the velocity actually commanded, so no limit winds
   the filter up (releasing the handle stops the robot at once). Otherwise the state is left
   alone: the joint references' damped least squares realise v only to ~1e-3 (relative), and
   feeding that back every period would slow the steady speed f/d by ~2 % (measured, IAF-L).
The controller keeps its own q_ref (initialised from the measured q at reset) and integrates it,
as a position-controlled industrial robot expects; the VAF sees the measured p_e.
"""

from __future__ import annotations

import math

import numpy as np

from controller.admittance import AdmittanceFilter
from controller.axis_qp import AxisQp
from controller.config import ControllerConfig
from controller.errors import ControllerError, StateError
from controller.force import ForcePreprocessor
from controller.joint_refs import JointReferenceGenerator
from controller.kinematics import Kinematics
from controller.safety import Safety
from controller.types import Command, Diagnostics, Fault, Measurement, StepResult
from controller.vaf import ConstantLaw, LawOutput, ParameterLaw, VariableAdmittanceLaw

_SENSOR_FAULTS = Fault.SENSOR_NONFINITE | Fault.SENSOR_RANGE | Fault.SENSOR_STALE


class AdmittanceController:
    """Admittance control of the grip point with a constant (IAF) or goal-driven variable (VAF) law."""

    def __init__(self, config: ControllerConfig, kinematics: Kinematics, law: ParameterLaw | None = None) -> None:
        """`law` replaces the one `config.admittance.law` names (e.g. parameters set by a learning agent)."""
        self.config = config
        self.kin = kinematics
        T = config.period_s
        limits = (kinematics.q_min_rad, kinematics.q_max_rad, kinematics.qd_max_rad_s)
        self._force = ForcePreprocessor(config.force, T, kinematics.handle_mass_kg, config.admittance.planar)
        self._filter = AdmittanceFilter(T)
        self._safety = Safety(config.safety, T)
        self._joint_refs = JointReferenceGenerator(config.joint_refs, *limits, T)
        adm = config.admittance
        self._law: ParameterLaw
        if law is not None:
            self._law = law
        elif adm.law == "constant":
            if adm.planar:
                self._law = ConstantLaw(adm.m_kg, adm.d_Ns_per_m, adm.m_z_kg, adm.d_z_Ns_per_m)
            else:
                self._law = ConstantLaw(adm.m_kg, adm.d_Ns_per_m, adm.m_kg, adm.d_Ns_per_m)
        else:
            qp = AxisQp(config.qp, *limits, T) if config.vaf.constraint_qp else None
            self._law = VariableAdmittanceLaw(
                config.vaf, adm.planar, adm.m_z_kg, adm.d_z_Ns_per_m, config.force.deadband_N, T, qp
            )
        self._q_ref: np.ndarray | None = None
        self._goal = np.zeros(3)
        self._t_prev_s = -math.inf
        self._p_e = np.zeros(3)
        self._f = np.zeros(3)
        self._law_out: LawOutput = self._law.last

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

    def reset(self, q_rad: np.ndarray, goal_world: np.ndarray, t_s: float) -> None:
        """Start a task at the measured q toward goal_world; clears the filter and latched faults."""
        q = _finite_vector("q_rad", q_rad, 6)
        goal = _finite_vector("goal_world", goal_world, 3)
        kin = self.kin.compute(q)
        self._q_ref = q
        self._goal = goal
        self._t_prev_s = math.nextafter(float(t_s), -math.inf)  # the first step may carry the reset's time
        self._p_e = kin.p_world_grip
        self._f = np.zeros(3)
        self._filter.set_velocity((0.0, 0.0, 0.0))
        self._force.reset()
        self._safety.reset()
        self._joint_refs.reset()
        self._law.reset(kin.p_world_grip, goal)
        self._law_out = self._law.last

    def set_goal(self, goal_world: np.ndarray) -> None:
        """A new goal; the new task starts at the current grip position."""
        if self._q_ref is None:
            raise StateError("call reset(q_rad, goal_world, t_s) before set_goal()")
        self._goal = _finite_vector("goal_world", goal_world, 3)
        self._law.set_goal(self._p_e, self._goal)

    def tare(self, w_sensor: np.ndarray, q_rad: np.ndarray) -> None:
        """Remove the sensor bias from a hands-off reading taken at joint angles q_rad."""
        kin = self.kin.compute(_finite_vector("q_rad", q_rad, 6))
        self._force.tare(np.asarray(w_sensor, dtype=float), kin.R_world_sensor)

    def step(self, meas: Measurement) -> StepResult:
        """One control period."""
        if self._q_ref is None:
            raise StateError("call reset(q_rad, goal_world, t_s) before step()")
        faults = self._force.check(meas.w_sensor, meas.t_s - meas.t_sample_s)
        if not all(map(math.isfinite, meas.q_rad.tolist() + meas.qd_rad_s.tolist())):
            faults |= Fault.STATE_NONFINITE
        if meas.t_s > self._t_prev_s:
            self._t_prev_s = meas.t_s
        else:
            faults |= Fault.CLOCK

        kin = None
        if not faults & Fault.STATE_NONFINITE:
            kin = self.kin.compute(meas.q_rad)
            self._p_e = kin.p_world_grip
        if kin is not None and not faults & _SENSOR_FAULTS:
            sample = self._force.update(meas.w_sensor, kin.R_world_sensor)
            self._f = sample.f_world_N
            if self._safety.force_fault(math.hypot(*sample.f_raw_world_N.tolist())):
                faults |= Fault.FORCE_LIMIT
        elif self._safety.force_latched:
            faults |= Fault.FORCE_LIMIT
        if faults or kin is None:
            return self._hold(meas.t_s, faults)

        law = self._law.update(self._f, self._filter.velocity, meas.q_rad, kin)
        if not (0.0 < law.m_xy_kg < math.inf and 0.0 < law.d_xy_Ns_per_m < math.inf
                and 0.0 < law.m_z_kg < math.inf and 0.0 < law.d_z_Ns_per_m < math.inf):  # e.g. an injected law
            return self._hold(meas.t_s, Fault.BAD_PARAMETERS)
        self._law_out = law
        v = self._filter.step(self._f, law.m_xy_kg, law.d_xy_Ns_per_m, law.m_z_kg, law.d_z_Ns_per_m)
        kin_ref = self.kin.compute(self._q_ref)
        safe = self._safety.limit_velocity(tuple(kin_ref.p_world_grip.tolist()), v)
        out = self._joint_refs.step(self._q_ref, kin_ref.J_grip, np.array(safe.v_m_s))
        if out.limited:
            self._filter.set_velocity(out.v_achieved_m_s)
        elif safe.speed_capped or safe.workspace_clipped:
            self._filter.set_velocity(safe.v_m_s)
        self._q_ref = out.q_ref_next_rad
        diag = self._diagnostics(
            meas.t_s, out.v_achieved_m_s, law, faults, False, safe.speed_capped, safe.workspace_clipped, out.limited
        )
        return StepResult(Command(out.q_ref_next_rad, out.qd_ref_rad_s), diag)

    def _diagnostics(
        self,
        t_s: float,
        v_ref_m_s: np.ndarray,
        law: LawOutput,
        faults: Fault,
        holding: bool,
        speed_capped: bool,
        workspace_clipped: bool,
        joint_limited: bool,
    ) -> Diagnostics:
        return Diagnostics(
            t_s, self._f, v_ref_m_s, self._p_e, law.m_xy_kg, law.d_xy_Ns_per_m, law.m_z_kg, law.d_z_Ns_per_m,
            np.array(law.v1), law.s_bar, law.c, law.qp_status, law.qp_solve_us, law.qp_active, faults, holding,
            speed_capped, workspace_clipped, joint_limited,
        )  # fmt: skip

    def _hold(self, t_s: float, faults: Fault) -> StepResult:
        """Zero-velocity hold at the current reference; the last good force and parameters are reported."""
        self._filter.set_velocity((0.0, 0.0, 0.0))
        self._joint_refs.reset()  # restart from rest
        law = self._law_out._replace(qp_status="hold", qp_solve_us=0.0, qp_active=())
        diag = self._diagnostics(t_s, np.zeros(3), law, faults, True, False, False, False)
        return StepResult(Command(self._q_ref.copy(), np.zeros(6)), diag)


def _finite_vector(name: str, value: np.ndarray, n: int) -> np.ndarray:
    array = np.array(value, dtype=float)
    if array.shape != (n,) or not np.all(np.isfinite(array)):
        raise ControllerError(f"{name} must be {n} finite numbers, got {value!r}")
    return array
