"""Per-trial performance metrics of the known-goal experiment (thesis figs. 4.6-4.9), defined precisely.

`DEFINITIONS` is the text stored with every campaign's results; the functions below implement it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from experiments.errors import check

PROFILE_POINTS = 101  # samples of a per-trial series on normalised time t/T in [0, 1]


@dataclass(frozen=True)
class MetricsConfig:
    onset_force_N: float = 2.0  # the trial's clock starts when the operator's horizontal force first reaches this
    goal_radius_m: float = 0.03  # a released trial with a smaller final error has reached the goal

    def __post_init__(self) -> None:
        for name in ("onset_force_N", "goal_radius_m"):
            check.positive(f"metrics.{name}", getattr(self, name))


DEFINITIONS = """\
All quantities come from the per-period (4 ms) log of the trial: t_k, the grip position p_k (the point
the operator holds, world frame, measured), and f_k, the force the operator's hand applies to the handle
during period k (held constant over the period). The goal is the vertical line through (x_G, y_G).

- onset: the first sample k0 at which the horizontal operator force |(f_x, f_y)| reaches
  onset_force_N ({onset_force_N:g} N); if it never does, k0 = 0.
- end: "released" when the operator let go satisfied that it was at the goal; "timeout" when it let go
  because the time limit had passed (or the loop stopped it later); "fault" when the loop stopped on a
  fault. t_end is the time at which the trial ended; the last logged sample k1 is the period it ended in.
- completion_time_s = t_end - t_k0.
- position_error_m = horizontal distance from the grip to the goal line at the end:
  sqrt((x_k1 - x_G)^2 + (y_k1 - y_G)^2). Height is ignored (the goal is a line).
- path_length_m = sum over k0 <= k < k1 of |(p_k+1 - p_k)_xy|: HORIZONTAL length of the grip's path
  between onset and end.
- energy_net_J = sum over k0 <= k < k1 of f_k . (p_k+1 - p_k) (3D): the net work the operator does on the
  handle, integral of f.v dt. With f constant over each period this sum is the integral exactly.
- energy_abs_J = sum over k0 <= k < k1 of |f_k . (p_k+1 - p_k)|: the absolute work, integral of |f.v| dt
  (equal to it whenever f.v keeps its sign within a 4 ms period). Braking work (f against v) adds to
  energy_abs_J and subtracts from energy_net_J.
- impulse_Ns = sum over k0 <= k < k1 of |f_k| (t_k+1 - t_k): the force-time integral of the operator's push,
  integral of |f| dt (3D). Effort as force held over time: unlike the work it does not vanish when the
  handle moves slowly (thesis sec. 4.3.1 compares "energy" without defining it; see summary.md).
- force_sq_integral_N2s = sum over k0 <= k < k1 of |f_k|^2 (t_k+1 - t_k): integral of |f|^2 dt, which weighs
  large forces more (a common effort cost in motor control).
- reached = the operator released the handle at the goal before the time limit (end == "released") AND
  position_error_m <= goal_radius_m ({goal_radius_m:g} m).
- damping profile: d_xy (the horizontal virtual damping the controller used) resampled by linear
  interpolation at {points} points of normalised time t/T = (t - t_k0)/(t_k1 - t_k0) in [0, 1].
- Summaries (medians, quartiles, box plots, damping percentiles) use the released trials only; timeouts
  and faults are counted separately.
"""


def definitions(cfg: MetricsConfig) -> str:
    """The metric definitions with this configuration's thresholds filled in."""
    return DEFINITIONS.format(onset_force_N=cfg.onset_force_N, goal_radius_m=cfg.goal_radius_m, points=PROFILE_POINTS)


class TrialMetrics(NamedTuple):
    completion_time_s: float
    position_error_m: float
    path_length_m: float
    energy_abs_J: float
    energy_net_J: float
    reached: bool
    impulse_Ns: float  # ∫|f| dt
    force_sq_integral_N2s: float  # ∫|f|² dt


def onset_index(f_hand_N: np.ndarray, onset_force_N: float) -> int:
    """First sample whose horizontal force reaches the threshold (0 if none does)."""
    above = np.flatnonzero(np.hypot(f_hand_N[:, 0], f_hand_N[:, 1]) >= onset_force_N)
    return int(above[0]) if above.size else 0


def compute_metrics(
    t_s: np.ndarray,  # (n,)
    p_grip_m: np.ndarray,  # (n, 3)
    f_hand_N: np.ndarray,  # (n, 3)
    t_end_s: float,
    end: str,
    p_goal_xy_m: tuple[float, float],
    cfg: MetricsConfig,
) -> TrialMetrics:
    """The metrics of one trial as defined in `DEFINITIONS`."""
    if len(t_s) == 0:
        raise ValueError("cannot compute metrics of an empty log")
    k0 = onset_index(f_hand_N, cfg.onset_force_N)
    dp = np.diff(p_grip_m[k0:], axis=0)  # (k1 - k0, 3)
    work_J = np.einsum("ij,ij->i", f_hand_N[k0:-1], dp)
    dt_s = np.diff(t_s[k0:])
    f_norm_N = np.linalg.norm(f_hand_N[k0:-1], axis=1)
    error_m = float(math.dist(p_grip_m[-1, :2], p_goal_xy_m))
    return TrialMetrics(
        completion_time_s=float(t_end_s - t_s[k0]),
        position_error_m=error_m,
        path_length_m=float(np.sum(np.hypot(dp[:, 0], dp[:, 1]))),
        energy_abs_J=float(np.sum(np.abs(work_J))),
        energy_net_J=float(np.sum(work_J)),
        reached=bool(end == "released" and error_m <= cfg.goal_radius_m),
        impulse_Ns=float(np.sum(f_norm_N * dt_s)),
        force_sq_integral_N2s=float(np.sum(f_norm_N**2 * dt_s)),
    )


def normalised_time_profile(t_s: np.ndarray, values: np.ndarray, f_hand_N: np.ndarray, cfg: MetricsConfig) -> np.ndarray:
    """`values` (n,) or (n, m) resampled at PROFILE_POINTS points of t/T between onset and the last sample."""
    k0 = onset_index(f_hand_N, cfg.onset_force_N)
    t = t_s[k0:]
    v = np.asarray(values[k0:], float)
    span = t[-1] - t[0]
    if span <= 0:  # a single sample after onset: a flat profile
        return np.repeat(v[-1:], PROFILE_POINTS, axis=0)
    tn = (t - t[0]) / span
    grid = np.linspace(0.0, 1.0, PROFILE_POINTS)
    if v.ndim == 1:
        return np.interp(grid, tn, v)
    return np.column_stack([np.interp(grid, tn, v[:, j]) for j in range(v.shape[1])])
