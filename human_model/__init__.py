"""Synthetic human operator for hand-guiding experiments (numpy and the stdlib-only settings/ vocabulary; no controller, sim or mujoco).

    from human_model import Operator, Population, Task
    volunteer = Population(n=10, seed=1).volunteers[0]
    op = Operator(volunteer, Task(p_start_world=(0.1, -0.5, 0.45), p_goal_world=(0.1, 0.5, 0.45)), seed=7)
    out = op.step(t_s, p_world_handle, v_world_handle)   # every 4 ms, true handle state
"""

from human_model.errors import HumanModelError
from human_model.operator import Operator, OperatorDiagnostics, OperatorOutput, Phase
from human_model.params import PARAM_SPECS, ParamSpec, VolunteerParams
from human_model.population import Population, sample_volunteer
from human_model.task import MODES, Task

__all__ = [
    "MODES",
    "PARAM_SPECS",
    "HumanModelError",
    "Operator",
    "OperatorDiagnostics",
    "OperatorOutput",
    "ParamSpec",
    "Phase",
    "Population",
    "Task",
    "VolunteerParams",
    "sample_volunteer",
]
