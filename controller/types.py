"""Values exchanged with the controller once per control period (world frame W, SI units)."""

from __future__ import annotations

import enum
from typing import NamedTuple

import numpy as np


class Fault(enum.IntFlag):
    """Why the controller holds. Sensor and state faults clear by themselves once readings are good
    again; FORCE_LIMIT is latched until the force is released or `reset` is called."""

    NONE = 0
    SENSOR_NONFINITE = enum.auto()  # NaN or inf in the wrench
    SENSOR_RANGE = enum.auto()  # wrench outside the sensor's range
    SENSOR_STALE = enum.auto()  # no new sensor sample for too long
    STATE_NONFINITE = enum.auto()  # NaN or inf in the measured joint state
    CLOCK = enum.auto()  # the measurement's time did not advance past the previous one
    FORCE_LIMIT = enum.auto()  # the human force exceeded the safety limit (latched)
    BAD_PARAMETERS = enum.auto()  # the parameter law gave a mass or damping that is not finite and > 0


class Measurement(NamedTuple):
    """What the robot and the sensor report at the start of a period."""

    t_s: float  # controller time of this period [s]
    w_sensor: np.ndarray  # (6,) raw wrench [F; T] in the ft_sensor site frame [N, N·m]
    t_sample_s: float  # time stamp of the sensor sample in w_sensor (sample-and-hold) [s]
    q_rad: np.ndarray  # (6,) measured joint angles [rad]
    qd_rad_s: np.ndarray  # (6,) measured joint speeds [rad/s]


class Command(NamedTuple):
    """Joint references for the robot's own axis controllers, valid for the next period."""

    q_ref_rad: np.ndarray  # (6,) [rad]
    qd_ref_rad_s: np.ndarray  # (6,) [rad/s]


class Diagnostics(NamedTuple):
    """What the controller did in one period (cheap to build; log it every period)."""

    t_s: float
    f_world_N: np.ndarray  # (3,) human force after preprocessing (zero below the deadband) [N]
    v_ref_m_s: np.ndarray  # (3,) commanded grip velocity after safety and joint limits [m/s]
    p_world_grip: np.ndarray  # (3,) measured grip position [m]
    m_xy_kg: float
    d_xy_Ns_per_m: float
    m_z_kg: float
    d_z_Ns_per_m: float
    v1: np.ndarray  # (3,) unit easy axis of the ellipsoid; zeros for a constant-parameter law
    s_bar: float  # look-ahead on the minimum-curvature path, eq. 3.31 (1.0 for the goal axis)
    c: float  # cosine between the (horizontal, if planar) force and v1; held in the deadband
    qp_status: str  # solver status, or "off" / "at_goal" / "hold" when the QP did not run
    qp_solve_us: float
    qp_active: tuple[str, ...]  # active constraints reported by the axis QP
    faults: Fault
    holding: bool  # True: zero-velocity hold at the current reference
    speed_capped: bool  # the Cartesian speed cap scaled the velocity down
    workspace_clipped: bool  # a workspace boundary removed a velocity component
    joint_limited: bool  # the joint reference generator could not deliver the velocity


class StepResult(NamedTuple):
    command: Command
    diag: Diagnostics
