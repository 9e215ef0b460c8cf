"""Many stiff-arm operators of one task, stepped together: the stability sweep's operators in lockstep.

A stiff-arm `Operator` (operator.py, mode "stiff_arm") strokes the handle back and forth by its arm's impedance
alone: touch is not stepped, and without visual correction, tremor and force noise nothing it perceives or draws
changes its force. What is left is, per period,

    x_d = p_plan(t) + (R_prior / K_h) v_d(t),   v_d = σ(t) h(t),   f = sat_peak(K_h (x_d - x) + B_h (v_d - v)) - m_hand a,

with the plan p_plan = p0 + offset(t) u (operator.stiff_arm_stroke) from where each hand first felt the handle, and
a the backward difference of the handle velocity. `StiffArmBatch` computes that for N volunteers at once in numpy,
the same operations in the same order as `Operator.step`, so that each row equals what that volunteer's Operator
returns (tests/test_stiff_arm_batch.py holds them equal). The stroke is the same for every row (one task, one
clock). `unsupported` says why a set of volunteers and a task need the per-operator path instead.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from human_model.errors import HumanModelError
from human_model.operator import RESISTANCE_PRIOR_NS_PER_M, Phase, stiff_arm_stroke
from human_model.params import VolunteerParams
from human_model.task import Task


class BatchOutput(NamedTuple):
    force_world_N: np.ndarray  # (N, 3) force each hand applies at its grip [N] (zeros once released)
    released: bool  # every hand let go (at the task's time limit): the trials are over
    p_world_intended: np.ndarray  # (N, 3) each neural target x_d [m]
    v_planned_m_s: float  # planned speed σ, the same for every row [m/s]
    heading: tuple[float, float, float]  # planned direction h, the same for every row
    phase: str  # a `Phase` value: "stiff", or "timeout" once released


def unsupported(params: Sequence[VolunteerParams], task: Task) -> str:
    """Why these volunteers doing `task` cannot be stepped as one batch ('' when they can)."""
    if task.mode != "stiff_arm":
        return f"mode {task.mode!r} is not 'stiff_arm'"
    if task.stiff_arm_visual_correction:
        return "the stiff arm corrects what it sees (stiff_arm_visual_correction)"
    noisy = [i for i, p in enumerate(params) if p.tremor_amp_m != 0.0 or p.force_noise_N != 0.0]
    if noisy:
        return f"volunteer {noisy[0]} has tremor or force noise"
    return ""


class StiffArmBatch:
    """N stiff-arm volunteers doing one task, `step` once per control period with the N true handle states."""

    def __init__(self, params: Sequence[VolunteerParams], task: Task) -> None:
        if not params or not all(isinstance(p, VolunteerParams) for p in params):
            raise HumanModelError("params must be a non-empty sequence of VolunteerParams")
        if not isinstance(task, Task):
            raise HumanModelError(f"task must be a Task, got {type(task).__name__}")
        reason = unsupported(params, task)
        if reason:
            raise HumanModelError(f"these operators cannot be stepped as one batch: {reason}")
        self.task, self.n = task, len(params)
        # the co-contracted arm of each (Operator.__init__'s "stiff_arm" impedance), as (N, 1) columns
        self._k = np.array([[p.cocontraction_stiffness_N_per_m] for p in params])
        self._b = np.array([[p.stiff_arm_damping_Ns_per_m] for p in params])
        self._m = np.array([[p.hand_mass_kg] for p in params])
        self._peak = np.array([p.peak_force_N for p in params])
        self._lead = RESISTANCE_PRIOR_NS_PER_M / self._k  # R̂ / K_h: the stiff arm's lead uses the prior
        self._u = np.array(task.stiff_arm_axis)
        self._p0: np.ndarray | None = None  # (N, 3) where each hand first felt the handle
        self._t0 = self._t_prev = 0.0
        self._v_prev = np.zeros((self.n, 3))
        self._plan: np.ndarray | None = None  # (N, 3) the plan after the last step (what a release reports)
        self._h = tuple(task.stiff_arm_axis)  # the last planned direction
        self._released: BatchOutput | None = None

    def step(self, t_s: float, p_world_handle: np.ndarray, v_world_handle: np.ndarray) -> BatchOutput:
        """Forces now, from the true handle positions [m] and velocities [m/s], (N, 3) each."""
        if self._released is not None:
            return self._released
        P = np.asarray(p_world_handle, dtype=float)
        V = np.asarray(v_world_handle, dtype=float)
        if P.shape != (self.n, 3) or V.shape != (self.n, 3):
            raise HumanModelError(f"handle states must be ({self.n}, 3) arrays, got {P.shape} and {V.shape}")
        t = float(t_s)
        if not (math.isfinite(t) and np.isfinite(P).all() and np.isfinite(V).all()):
            rows = sorted(set(np.flatnonzero(~(np.isfinite(P).all(1) & np.isfinite(V).all(1))).tolist()))
            raise HumanModelError(f"non-finite operator input at t_s={t_s!r} (rows {rows[:5]})")
        if self._p0 is None:
            self._p0, self._t0, self._t_prev, self._v_prev = P.copy(), t, t, V.copy()
            dt = 0.0
        else:
            dt = t - self._t_prev
            if not dt > 0.0:
                raise HumanModelError(f"t_s={t_s!r} must increase from step to step (previous {self._t_prev!r})")
        t_rel = t - self._t0
        if t_rel >= self.task.time_limit_s:
            return self._let_go()
        A = (V - self._v_prev) / dt if dt > 0.0 else np.zeros_like(V)
        self._t_prev, self._v_prev = t, V.copy()
        offset, rate = stiff_arm_stroke(self.task, t_rel)  # as Operator._plan_stiff
        sigma = abs(rate)
        sign = 1.0 if rate >= 0.0 else -1.0
        h = sign * self._u
        plan = self._p0 + offset * self._u
        v_d = sigma * h  # no visual correction: g = 0
        x_d = plan + self._lead * v_d
        f = self._k * (x_d - P) + self._b * (v_d - V)
        norm = np.sqrt(f[:, 0] * f[:, 0] + f[:, 1] * f[:, 1] + f[:, 2] * f[:, 2])
        over = norm > self._peak  # the muscle force saturates; the hand-mass reaction does not
        if over.any():
            f[over] *= (self._peak[over] / norm[over])[:, None]
        f -= self._m * A
        self._h = heading = (h[0].item(), h[1].item(), h[2].item())
        self._plan = plan + sigma * h * dt if dt > 0.0 else plan  # as Operator.step moves its plan on
        return BatchOutput(f, False, x_d, sigma, heading, Phase.STIFF.value)

    def _let_go(self) -> BatchOutput:
        plan = self._plan if self._plan is not None else self._p0
        self._released = BatchOutput(np.zeros((self.n, 3)), True, plan.copy(), 0.0, self._h, Phase.TIMEOUT.value)
        return self._released
