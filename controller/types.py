"""Values exchanged with the controller once per control period (world frame W, SI units)."""

from __future__ import annotations

import enum
import math
from typing import NamedTuple

import numpy as np


class Fault(enum.IntFlag):
    """Why the controller holds (zero speed at the current reference). Every flag but FORCE_LIMIT and SENSOR_BIAS
    clears by itself on the next good period; FORCE_LIMIT is latched until the force is released or `reset` is
    called, SENSOR_BIAS until the sensor is tared again (`AdmittanceController.tare`)."""

    NONE = 0
    SENSOR_NONFINITE = enum.auto()  # NaN or inf in the wrench
    SENSOR_RANGE = enum.auto()  # wrench outside the sensor's range
    SENSOR_STALE = enum.auto()  # no new sensor sample for too long
    STATE_NONFINITE = enum.auto()  # NaN or inf in the measured joint state
    CLOCK = enum.auto()  # the measurement's time did not advance past the previous one
    FORCE_LIMIT = enum.auto()  # the human force exceeded the safety limit (latched)
    BAD_PARAMETERS = enum.auto()  # the parameter law gave a mass or damping that is not finite and > 0
    MALFORMED = enum.auto()  # a measurement field has the wrong shape or type (e.g. a (5,) wrench)
    STATE_RANGE = enum.auto()  # the measured joint angles are beyond the joint limits (or speeds beyond theirs)
    TRACKING = enum.auto()  # the measured joint angles are far from the reference: the robot is not following
    SENSOR_TIME = enum.auto()  # the sensor sample is stamped after the measurement's time (a future sample)
    SENSOR_BIAS = enum.auto()  # hands off (enabling switch released) the reading is not zero: latched until `tare`


def fault_names(faults: Fault) -> str:
    """The flags set in `faults`, lower case and joined by '|' (e.g. 'sensor_stale|clock'); '' for none."""
    return "|".join(f.name.lower() for f in Fault if f and f in faults and f.name)


class Measurement(NamedTuple):
    """What the robot and the sensor report at the start of a period."""

    t_s: float  # controller time of this period [s]
    w_sensor: np.ndarray  # (6,) raw wrench [F; T] in the ft_sensor site frame [N, N·m]
    t_sample_s: float  # time stamp of the sensor sample in w_sensor (sample-and-hold) [s]
    q_rad: np.ndarray  # (6,) measured joint angles [rad]
    qd_rad_s: np.ndarray  # (6,) measured joint speeds [rad/s]
    # the handle's enabling switch (three-position, ISO 10218-1 hand guiding) is held in its middle position;
    # released, the robot holds and the reading is checked for a bias (controller.py, "Enabling switch")
    enabled: bool = True


class Command(NamedTuple):
    """Joint references for the robot's own axis controllers, valid for the next period."""

    q_ref_rad: np.ndarray  # (6,) [rad]
    qd_ref_rad_s: np.ndarray  # (6,) [rad/s]


class LawOutput(NamedTuple):
    """A law's parameters for one period, and what the VAF reports about its axis (defaults: no axis)."""

    m_xy_kg: float
    d_xy_Ns_per_m: float
    m_z_kg: float
    d_z_Ns_per_m: float
    v1: tuple[float, float, float] = (0.0, 0.0, 0.0)  # unit easy axis; zeros for a law without one
    s_bar: float = 0.0  # eq. 3.31 look-ahead (1.0 for the goal axis)
    c: float = 0.0  # cosine between force and v1
    qp_status: str = "off"  # the QP's status, or "off" / "at_goal"
    qp_solve_us: float = 0.0  # the QP call's wall time; nan where the compiled period ran it (not timed there)
    qp_active: tuple[str, ...] = ()
    # the ellipsoid's damping semi-axes along v1, v2, v3 this period (eq. 3.6; d_back along v1 behind the goal
    # half-space) [N·s/m]; zeros for a law without an ellipsoid
    d_semi_axes_Ns_per_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    # the multi-goal law (controller/goal_inference.py): the belief in each candidate goal, the committed goal's
    # index (-1 while free) and when that commitment was made: the law's updates since its reset x the period [s]
    # (periods the controller held are not counted; nan while free);
    # () / -1 / nan for every other law
    goal_belief: tuple[float, ...] = ()
    committed_goal: int = -1
    commit_time_s: float = math.nan
    # a damping tensor (VAF-tensor, controller/vaf.py) if `tensor`: m_xy, d_xy act along v1 and m_across,
    # d_across across it, in the horizontal plane if the law is planar (else in every direction normal to v1);
    # a scalar law leaves tensor False and the across values nan
    tensor: bool = False
    m_across_kg: float = math.nan
    d_across_Ns_per_m: float = math.nan

    @classmethod
    def constant(
        cls, m_xy_kg: float, d_xy_Ns_per_m: float, m_z_kg: float | None = None, d_z_Ns_per_m: float | None = None
    ) -> LawOutput:
        """Parameters without an axis; the vertical ones default to the horizontal ones (isotropic)."""
        return cls(
            m_xy_kg, d_xy_Ns_per_m, m_xy_kg if m_z_kg is None else m_z_kg, d_xy_Ns_per_m if d_z_Ns_per_m is None else d_z_Ns_per_m
        )



class LimitFlags(NamedTuple):
    """Which limits acted on the commanded motion in one period."""

    speed_capped: bool = False  # the Cartesian speed cap scaled the velocity down
    workspace_clipped: bool = False  # a workspace boundary removed a velocity component
    joint_limited: bool = False  # the joint reference generator could not deliver the velocity
    joint_refs_status: str = "hold"  # "ok" | "limited" (a bound acted) | "failed" (solver) | "bad_input" | "hold"
    speed_guarded: bool = False  # the final check scaled the joint step down: the grip speed cap won over joint braking


HELD = LimitFlags()  # a hold: no limit acted, the joint references did not run


class StageReport(NamedTuple):
    """The stability stages of one period (controller/oscillation_monitor.py, controller/energy_tank.py); a stage
    that is off reports nan / False / 0."""

    osc_index_N: float  # RMS force above the band [N]
    osc_tripped: bool
    osc_trips: int  # threshold crossings since reset
    d_add_Ns_per_m: float  # extra damping of the adaptation [N·s/m]
    tank_J: float  # the tank's level [J]
    tank_refused_W: float  # the power of the mass increase the tank refused this period [W]
    tank_refusals: int  # periods with a refusal since reset


class Diagnostics(NamedTuple):
    """What the controller did in one period (cheap to build; log it every period)."""

    t_s: float
    f_world_N: np.ndarray  # (3,) human force after preprocessing (zero below the deadband) [N]
    v_ref_m_s: np.ndarray  # (3,) commanded grip velocity after safety and joint limits [m/s]
    p_world_grip: np.ndarray  # (3,) measured grip position [m]
    law: LawOutput  # m and d of this period, the VAF's axis and the axis QP's report (the last good ones in a hold)
    faults: Fault
    holding: bool  # True: zero-velocity hold at the current reference
    limits: LimitFlags
    stages: StageReport | None = None  # the stability stages' report (None: a hold, or both stages off)


class StepResult(NamedTuple):
    command: Command
    diag: Diagnostics
