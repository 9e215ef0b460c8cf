"""Fault injection: corrupt a trial on purpose to show that the controller detects, holds and reports.

`FaultSpec` is one injected fault ([[sim.faults]] in a campaign's TOML), `FaultInjector` is the loop's
`Injector` (sim/loop.py). Time in a spec is counted from the loop's first period: period k is at
t - t0 = k T, and a fault is active in the periods with start_s <= k T < start_s + duration_s (both
boundaries snapped to whole periods within 1e-6 T, so 2.0 s at 4 ms is period 500 despite rounding).
`bias_step` ignores `duration_s`: it stays for the rest of the trial.

What each kind does (`magnitude` 0 and `duration_s` 0 mean the kind's default, `KIND_DEFAULTS`):

| kind | effect |
|---|---|
| nan | the controller's wrench is all NaN |
| nan_channel | wrench[channel] is NaN |
| dropout | no new sensor sample: the last wrench and stamp before the fault are repeated (stale after 50 ms) |
| stale | fresh values, but the stamp stays at the one of the fault's first period |
| spike | + magnitude N on force channel `channel` (0..2) |
| overrange | wrench[channel] = 1.5 x the FT300 range (300 N, 30 N·m) with the reading's sign (or = magnitude) |
| bias_step | + magnitude N on force channel `channel` from start_s to the end of the trial |
| axis_qp_failure | controller.inject_solver_failure(axis_qp=True) while active |
| joint_qp_failure | controller.inject_solver_failure(joint_refs=True) while active |
| clock_glitch | the measurement's t_s jumps by + magnitude s while active (default one period) |
| plant_divergence | after the first active period's physics: a huge generalised force for one MuJoCo step, so MuJoCo's acceleration check fails (mjWARN_BADQACC, it resets the state) and the loop ends the trial ("nonfinite_state") |

The measurement the loop passes in is never changed in place (its arrays are the plant's and the
sensor's); a faulty one is a copy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from sim.errors import SimConfigError, SimError, check

KINDS = (
    "nan",  # every wrench channel NaN
    "nan_channel",  # one wrench channel NaN (`channel`)
    "dropout",  # no new sensor sample: the last one is repeated with its old stamp
    "stale",  # new values, frozen stamp
    "spike",  # `magnitude` N added to one force channel
    "overrange",  # one channel beyond the sensor's range
    "bias_step",  # `magnitude` N added to one force channel for the rest of the trial
    "axis_qp_failure",  # the axis QP reports a solver failure
    "joint_qp_failure",  # the joint-reference QP reports a solver failure
    "clock_glitch",  # the measurement's time jumps forward by `magnitude` s
    "plant_divergence",  # the physics diverges (MuJoCo's bad-qacc warning)
)
SENSOR_KINDS = ("nan", "nan_channel", "dropout", "stale", "spike", "overrange", "bias_step")
SOLVER_KINDS = ("axis_qp_failure", "joint_qp_failure")
FT300_RANGE_FORCE_N = 300.0  # Robotiq FT300 range per axis
FT300_RANGE_TORQUE_NM = 30.0
OVERRANGE_FACTOR = 1.5  # overrange: this many times the range
DIVERGENCE_FORCE = 1e30  # plant_divergence: generalised force for one physics step [N or N·m]
_SNAP = 1e-6  # window boundaries within this many periods of a whole period snap to it
FOREVER = 2**62  # k_end of a fault that lasts to the end of the trial


class KindDefaults(NamedTuple):
    """What `magnitude` 0 and `duration_s` 0 mean for a kind."""

    magnitude: float  # N, N·m or s; nan: the kind has no magnitude
    duration_s: float  # s; 0: one period


KIND_DEFAULTS = {
    "nan": KindDefaults(math.nan, 0.1),
    "nan_channel": KindDefaults(math.nan, 0.1),
    "dropout": KindDefaults(math.nan, 0.2),  # long enough to pass the controller's 50 ms stale timeout
    "stale": KindDefaults(math.nan, 0.1),
    "spike": KindDefaults(250.0, 0.1),
    "overrange": KindDefaults(math.nan, 0.1),  # magnitude 0: 1.5 x range with the reading's sign
    "bias_step": KindDefaults(20.0, 0.1),  # duration ignored: to the end of the trial
    "axis_qp_failure": KindDefaults(math.nan, 0.1),
    "joint_qp_failure": KindDefaults(math.nan, 0.1),
    "clock_glitch": KindDefaults(60.0, 0.0),
    "plant_divergence": KindDefaults(math.nan, 0.0),
}
_FORCE_CHANNEL_KINDS = ("spike", "bias_step")


@dataclass(frozen=True)
class FaultSpec:
    """One injected fault: what, when (since the loop started) and for how long."""

    kind: str
    start_s: float = 2.0
    duration_s: float = 0.0  # 0: the kind's default (KIND_DEFAULTS; one period for clock_glitch)
    channel: int = 0  # wrench channel 0..5 for the single-channel kinds (0..2 for spike, bias_step)
    magnitude: float = 0.0  # kind-specific size (N, or s for clock_glitch); 0: the kind's default

    def __post_init__(self) -> None:
        check.choice("kind", self.kind, KINDS)
        check.non_negative("start_s", self.start_s, "s")
        check.non_negative("duration_s", self.duration_s, "s", note="(0: the kind's default)")
        hi = 2 if self.kind in _FORCE_CHANNEL_KINDS else 5
        what = "a force channel" if hi == 2 else "a wrench channel"
        check.integer_in("channel", self.channel, 0, hi, note=f"({what}) for kind {self.kind!r}")
        check.finite("magnitude", self.magnitude)
        if self.magnitude != 0.0 and math.isnan(KIND_DEFAULTS[self.kind].magnitude) and self.kind != "overrange":
            raise SimConfigError(f"magnitude={self.magnitude!r} has no meaning for kind {self.kind!r}; leave it 0")

    @property
    def size(self) -> float:
        """The magnitude in effect (the kind's default for 0; nan for kinds without one)."""
        return self.magnitude if self.magnitude != 0.0 else KIND_DEFAULTS[self.kind].magnitude

    @property
    def nominal_duration_s(self) -> float:
        """The duration in effect (the kind's default for 0; 0 means one period). bias_step ignores it."""
        return self.duration_s if self.duration_s > 0.0 else KIND_DEFAULTS[self.kind].duration_s

    def nominal_window(self, period_s: float) -> tuple[int, int]:
        """Periods [k_first, k_end) with start_s <= k T < start_s + nominal_duration_s."""
        k_first = math.ceil(self.start_s / period_s - _SNAP)
        if self.nominal_duration_s == 0.0:
            return k_first, k_first + 1
        return k_first, max(k_first, math.ceil((self.start_s + self.nominal_duration_s) / period_s - _SNAP))

    def window(self, period_s: float) -> tuple[int, int]:
        """Active periods [k_first, k_end): the nominal window, or to the end of the trial for bias_step."""
        k_first, k_end = self.nominal_window(period_s)
        return (k_first, FOREVER) if self.kind == "bias_step" else (k_first, k_end)


def check_fault_specs(specs: tuple[FaultSpec, ...]) -> None:
    """A tuple of FaultSpecs (SimConfig.faults)."""
    if not isinstance(specs, tuple) or not all(isinstance(s, FaultSpec) for s in specs):
        raise SimConfigError(f"sim.faults={specs!r} must be a list of fault tables")


class _Window(NamedTuple):
    index: int  # position in the spec list
    spec: FaultSpec
    k_first: int
    k_end: int


class FaultInjector:
    """The loop's Injector for a list of FaultSpecs (applied in list order)."""

    def __init__(self, specs: tuple[FaultSpec, ...], period_s: float) -> None:
        check_fault_specs(specs)
        check.positive("period_s", period_s, "s")
        self._specs = specs
        self._period_s = period_s
        windows = tuple(_Window(i, s, *s.window(period_s)) for i, s in enumerate(specs))
        self._windows = windows
        self._measurement = tuple(w for w in windows if w.spec.kind in (*SENSOR_KINDS, "clock_glitch"))
        self._solver = tuple(w for w in windows if w.spec.kind in SOLVER_KINDS)
        self._plant = tuple(w for w in windows if w.spec.kind == "plant_divergence")
        self._keep_previous = any(w.spec.kind == "dropout" for w in windows)
        self._previous: tuple[np.ndarray, float] | None = None  # the last true (wrench, stamp), for dropout
        self._held_sample: dict[int, tuple[np.ndarray, float]] = {}  # dropout: the sample it repeats, per spec
        self._frozen_stamp_s: dict[int, float] = {}  # stale: the stamp it keeps, per spec
        self._solver_on = (False, False)  # (axis_qp, joint_refs) as last set in the controller

    @property
    def specs(self) -> tuple[FaultSpec, ...]:
        return self._specs

    def active(self, k: int) -> tuple[FaultSpec, ...]:
        """The specs active in period k."""
        return tuple(w.spec for w in self._windows if w.k_first <= k < w.k_end)

    def measurement(self, k: int, meas: Any) -> Any:
        """The measurement with every active sensor or clock fault applied (a copy; `meas` is untouched)."""
        previous = self._previous
        if self._keep_previous:
            self._previous = (np.array(meas.w_sensor, dtype=float), float(meas.t_sample_s))
        out = meas
        for w in self._measurement:
            if w.k_first <= k < w.k_end:
                out = self._apply(w.index, w.spec, out, previous)
        return out

    def _apply(self, i: int, spec: FaultSpec, meas: Any, previous: tuple[np.ndarray, float] | None) -> Any:
        kind, c = spec.kind, spec.channel
        if kind == "clock_glitch":
            return meas._replace(t_s=meas.t_s + spec.size)
        if kind == "stale":
            stamp_s = self._frozen_stamp_s.setdefault(i, float(meas.t_sample_s))  # the fault's first period
            return meas._replace(t_sample_s=stamp_s)
        if kind == "dropout":
            if i not in self._held_sample:  # the fault's first period: repeat the sample before it
                self._held_sample[i] = previous or (np.array(meas.w_sensor, dtype=float), float(meas.t_sample_s))
            w0, t0 = self._held_sample[i]
            return meas._replace(w_sensor=w0.copy(), t_sample_s=t0)
        w = np.array(meas.w_sensor, dtype=float)  # a copy: the sensor's array is never touched
        if kind == "nan":
            w[:] = math.nan
        elif kind == "nan_channel":
            w[c] = math.nan
        elif kind in ("spike", "bias_step"):
            w[c] += spec.size
        elif kind == "overrange":
            if spec.magnitude != 0.0:
                w[c] = spec.magnitude
            else:
                size = OVERRANGE_FACTOR * (FT300_RANGE_FORCE_N if c < 3 else FT300_RANGE_TORQUE_NM)
                w[c] = math.copysign(size, w[c]) if math.isfinite(w[c]) else size
        return meas._replace(w_sensor=w)

    def before_step(self, k: int, t_s: float, controller: Any) -> None:
        """Switch the controller's injected solver failures on while a solver fault is active, off after."""
        if not self._solver:
            return
        active = [w.spec.kind for w in self._solver if w.k_first <= k < w.k_end]
        wanted = ("axis_qp_failure" in active, "joint_qp_failure" in active)
        if wanted != self._solver_on:
            _inject(controller, *wanted)
            self._solver_on = wanted

    def after_step(self, k: int, t_s: float, plant: Any) -> None:
        """plant_divergence: one MuJoCo step under a huge generalised force in the fault's first period."""
        if any(w.k_first == k for w in self._plant):
            diverge(plant)

    def finish(self, controller: Any) -> None:
        """Clear anything the injector switched on in the controller."""
        if self._solver or hasattr(controller, "inject_solver_failure"):
            _inject(controller, False, False)
        self._solver_on = (False, False)


def _inject(controller: Any, axis_qp: bool, joint_refs: bool) -> None:
    inject = getattr(controller, "inject_solver_failure", None)
    if inject is None:
        raise SimError(
            f"{type(controller).__name__} has no inject_solver_failure(axis_qp, joint_refs): "
            "the solver-failure faults need it"
        )
    inject(axis_qp=axis_qp, joint_refs=joint_refs)


def diverge(plant: Any) -> None:
    """Make the plant's physics diverge: one MuJoCo step with a huge generalised force on every joint.

    MuJoCo's acceleration check then fails (mjWARN_BADQACC) and it resets the state itself, which is
    what `Plant.is_finite` reads. The applied force is restored afterwards."""
    import mujoco

    d = plant.data
    saved = d.qfrc_applied.copy()
    d.qfrc_applied[:] = DIVERGENCE_FORCE
    try:
        mujoco.mj_step(plant.model, d)
    finally:
        d.qfrc_applied[:] = saved
