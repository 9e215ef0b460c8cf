"""Hand-guiding admittance controller for the ABB IRB140: runs on a real robot (numpy, pinocchio, casadi;
never mujoco). One concept per module:

- config.py       ControllerConfig and its sections (TOML in and out, presets IAF-L/M/H and VAF)
- types.py        Measurement, Command, Diagnostics, StepResult, Fault
- force.py        tare, weight compensation, rotation to the world frame, low-pass, deadband
- admittance.py   m dv/dt + d v = f, exact discretisation (eqs. 2.8, 2.15)
- ellipsoid.py    principal axes and direction-dependent parameters (eqs. 3.1-3.6, sec. 3.3)
- min_curvature.py  minimum-curvature path and look-ahead axis (eqs. 3.7-3.31)
- axis_qp.py      first axis that respects the robot's limits (sec. 3.5)
- vaf.py          parameter laws: constant (IAF) and goal-driven variable (VAF)
- goal_inference.py  several candidate goals: Bayesian belief, commit rule, the multi-goal law (thesis sec. 5.1)
- safety.py       workspace boundaries, speed cap, force limit
- joint_refs.py   joint position/speed references from the Cartesian velocity
- kinematics.py   Pinocchio model of the arm, sensor and handle
- controller.py   AdmittanceController: one `step` per 4 ms period
- plugins.py      plug-in laws named in a configuration ("module:function")
- egm_guide.py    the PC side of ABB EGM: the controller against a robot controller (extra [robot])
- ft_source.py    force/torque readings from outside the process (a UDP stream)

The public names are importable from the package itself (`from controller import AdmittanceController`);
they load on first use, so `import controller.types` stays cheap.
"""

import importlib
from typing import Any

_EXPORTS = {
    "AdmittanceController": "controller.controller",
    "ControllerConfig": "controller.config",
    "PRESETS": "controller.config",
    "Kinematics": "controller.kinematics",
    "KinematicState": "controller.kinematics",
    "Measurement": "controller.types",
    "Command": "controller.types",
    "Diagnostics": "controller.types",
    "StepResult": "controller.types",
    "Fault": "controller.types",
    "fault_names": "controller.types",
    "LawOutput": "controller.types",
    "LimitFlags": "controller.types",
    "ParameterLaw": "controller.vaf",
    "ConstantLaw": "controller.vaf",
    "VariableAdmittanceLaw": "controller.vaf",
    "GoalBelief": "controller.goal_inference",
    "GoalInferenceConfig": "controller.goal_inference",
    "MultiGoalLaw": "controller.goal_inference",
    "ControllerError": "controller.errors",
    "ConfigError": "controller.errors",
    "SensorError": "controller.errors",
    "StateError": "controller.errors",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:  # PEP 562: a public name is imported on first use, then kept
    if name not in _EXPORTS:
        raise AttributeError(f"module 'controller' has no attribute {name!r}")
    globals()[name] = getattr(importlib.import_module(_EXPORTS[name]), name)
    return globals()[name]
