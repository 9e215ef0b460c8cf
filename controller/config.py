"""Controller configuration: frozen dataclasses validated on construction, strict TOML/dict loading.

Every number is checked where it is defined, with the validation vocabulary of settings/ (`check`, raising
ConfigError); `from_dict` builds any dataclass of this project from a nested mapping (a parsed TOML file),
rejecting unknown keys and wrong types with the offending key's path. `to_dict` is its inverse, so
`from_dict(type(c), to_dict(c)) == c`. Both live in settings/tables.py; they are re-exported here.
"""

from __future__ import annotations

import math
import tomllib
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal, TypeVar

import numpy as np
import tomli_w

import settings
from controller import plugins
from controller.axis_qp import AxisQpConfig
from controller.errors import ConfigError, check
from controller.energy_tank import EnergyTankConfig
from controller.goal_inference import GoalInferenceConfig
from controller.intent import IntentConfig
from controller.oscillation_monitor import OscillationConfig
from controller.joint_refs import JointRefConfig
from controller.robot_limits import joint_limits

T = TypeVar("T")

ENGINES = ("compiled", "reference")  # ControllerConfig.engine
THESIS_PRESETS = ("IAF-L", "IAF-M", "IAF-H", "VAF")  # the thesis's campaign (sec. 4.3)
# beyond the thesis (controller/vaf.py, controller/intent_laws.py): its sec. 5.1 merge, a damping tensor, and the
# intent-based laws of its related work (refs. [19] and [8])
NEW_LAW_PRESETS = ("VAF-tensor", "VAF-intent", "VA-accel", "VA-dforce")
PRESETS = THESIS_PRESETS + NEW_LAW_PRESETS
BUILT_IN_LAWS = ("constant", "vaf", "multi_goal", "vaf_tensor", "vaf_intent", "va_accel", "va_dforce")
_NEW_LAWS = dict(zip(NEW_LAW_PRESETS, ("vaf_tensor", "vaf_intent", "va_accel", "va_dforce")))
SPEED_HAND_GUIDING_M_S = 0.25  # ISO/TS 15066 hand guiding: the project's default speed cap [m/s]
SPEED_CAP_MAX_M_S = 1.0  # the largest speed cap the configuration accepts [m/s]
_IAF_PRESETS = {"IAF-L": (10.0, 100.0), "IAF-M": (25.0, 250.0), "IAF-H": (40.0, 400.0)}  # (m [kg], d [N·s/m])


# --- sections (checked with `check`: the validation vocabulary of settings/, raising ConfigError) ---


@dataclass(frozen=True)
class ForceConfig:
    """Force preprocessing (controller/force.py)."""

    cutoff_hz: float = 15.0  # first-order low-pass cutoff [Hz]
    deadband_N: float = 1.0  # |f| below this: parameters held (and force zeroed, see below) [N]
    zero_below_deadband: bool = True  # feed f = 0 to the filter below the deadband: no creep hands-off
    range_force_N: float = 300.0  # Robotiq FT300 range, per axis [N]
    range_torque_Nm: float = 30.0  # Robotiq FT300 range, per axis [N·m]
    stale_timeout_s: float = 0.05  # oldest acceptable sensor sample [s]

    def __post_init__(self) -> None:
        for name in ("cutoff_hz", "deadband_N", "range_force_N", "range_torque_Nm", "stale_timeout_s"):
            check.positive(name, getattr(self, name))
        check.less("deadband_N", self.deadband_N, "range_force_N", self.range_force_N)


@dataclass(frozen=True)
class AdmittanceConfig:
    """Which parameter law drives the filter m dv/dt + d v = f, and the constant values it may use."""

    # "constant" (IAF), "vaf", "multi_goal" (the VAF toward a goal inferred among goal_inference.goals_world_m,
    # controller/goal_inference.py), "vaf_tensor" / "vaf_intent" (controller/vaf.py), "va_accel" / "va_dforce"
    # (controller/intent_laws.py: bounded by vaf.d_min/d_max, settings in [intent]), or a plug-in "package.module:function" / "file.py:function" (controller/plugins.py):
    # function(config: ControllerConfig) -> a controller.vaf.ParameterLaw
    law: str = "vaf"
    m_kg: float = 10.0  # mass of the constant law (xy when planar) [kg]
    d_Ns_per_m: float = 100.0  # damping of the constant law (xy when planar) [N·s/m]
    planar: bool = True  # ALGORITHM.md §7: law acts in xy, z gets m_z/d_z
    m_z_kg: float = 25.0  # [kg]
    d_z_Ns_per_m: float = 250.0  # [N·s/m]

    def __post_init__(self) -> None:
        if plugins.is_reference(self.law):
            object.__setattr__(self, "law", plugins.checked("law", self.law))  # absolute: workers start elsewhere
        else:
            check.choice("law", self.law, BUILT_IN_LAWS)
        for name in ("m_kg", "d_Ns_per_m", "m_z_kg", "d_z_Ns_per_m"):
            check.positive(name, getattr(self, name))


@dataclass(frozen=True)
class VafConfig:
    """Goal-driven variable admittance law (controller/vaf.py); each stage can be switched off."""

    axis: Literal["goal", "min_curvature"] = "min_curvature"  # eq. 3.2 or eq. 3.30
    constraint_qp: bool = True  # sec. 3.5: v1 from the axis QP
    asymmetric_damping: bool = True  # sec. 3.3: d_back behind the goal half-space
    mass_mode: Literal["bandwidth", "ellipsoid"] = "bandwidth"
    d_min_Ns_per_m: float = 100.0
    d_max_Ns_per_m: float = 400.0
    d_back_Ns_per_m: float = 400.0
    bandwidth_rad_s: float = 10.0  # bandwidth mode: m = d / bandwidth
    m_min_kg: float = 10.0  # ellipsoid mode
    m_max_kg: float = 40.0  # ellipsoid mode
    tau_s: float = 1.0  # time scale of p'(0) = tau * pdot_e (ALGORITHM.md §5)
    goal_radius_m: float = 0.01  # closer than this to the goal: v1 frozen
    d_rate_max_Ns_per_m_s: float = math.inf  # rate limit on d; inf = off [N·s/m per s]
    m_rate_max_kg_s: float = math.inf  # rate limit on m in ellipsoid mode; inf = off [kg/s]

    def __post_init__(self) -> None:
        check.choice("axis", self.axis, ("goal", "min_curvature"))
        check.choice("mass_mode", self.mass_mode, ("bandwidth", "ellipsoid"))
        for name in (
            "d_min_Ns_per_m",
            "d_max_Ns_per_m",
            "d_back_Ns_per_m",
            "bandwidth_rad_s",
            "m_min_kg",
            "m_max_kg",
            "tau_s",
            "goal_radius_m",
        ):
            check.positive(name, getattr(self, name))
        check.positive("d_rate_max_Ns_per_m_s", self.d_rate_max_Ns_per_m_s, allow_inf=True)
        check.positive("m_rate_max_kg_s", self.m_rate_max_kg_s, allow_inf=True)
        check.less("d_min_Ns_per_m", self.d_min_Ns_per_m, "d_max_Ns_per_m", self.d_max_Ns_per_m)
        check.less("d_max_Ns_per_m", self.d_max_Ns_per_m, "d_back_Ns_per_m", self.d_back_Ns_per_m, strict=False)
        check.less("m_min_kg", self.m_min_kg, "m_max_kg", self.m_max_kg)


@dataclass(frozen=True)
class SafetyConfig:
    """Limits on the reference (controller/safety.py)."""

    speed_max_m_s: float = SPEED_HAND_GUIDING_M_S  # cap on the commanded grip speed, (0, 1] [m/s]
    speed_approach_s: float = 0.05  # time constant with which the commanded speed may approach the cap [s]
    force_limit_N: float = 150.0  # |f| above this stops motion (latched) [N]
    force_release_N: float = 10.0  # the latch clears once |f| drops below this [N]
    boundary_decel_m_s2: float = 5.0  # braking toward a workspace boundary (0.25 m/s stops in 6 mm) [m/s²]
    box: bool = True  # keep the grip reference inside an axis-aligned box
    box_min_m: tuple[float, float, float] = (-0.9, -0.9, 0.05)
    box_max_m: tuple[float, float, float] = (0.9, 0.9, 1.2)
    keepout_cylinder: bool = True  # keep the grip reference out of a vertical cylinder (the column)
    cylinder_center_xy_m: tuple[float, float] = (0.0, 0.0)
    cylinder_radius_m: float = 0.15
    reach_sphere: bool = True  # keep the wrist centre within reach_radius_m of the shoulder (J2): off the stretched arm
    reach_radius_m: float = 0.72  # the IRB140's wrist centre stretches out at 0.74-0.77 m [m]
    # braking toward the reach sphere [m/s²]: gentler than the faces (0.25 m/s stops in 16 mm), since near
    # full reach the joints need large accelerations for a quick stop and the servos then overshoot the cap
    reach_decel_m_s2: float = 2.0
    joint_limit_tol_rad: float = 0.01  # a measured joint this far beyond its range is a STATE_RANGE fault [rad]
    joint_speed_tol: float = 1.5  # a measured joint speed above this times its limit is a STATE_RANGE fault
    # measured q this far from the reference (any joint) is a TRACKING fault [rad]; the campaign's trials lag by
    # at most 0.017 rad at 12 ms of plant delay, 0.043 at 40 ms, 0.094 at 100 ms: raise it for longer delays
    tracking_error_max_rad: float = 0.2
    clock_max_gap_s: float = 0.05  # a measurement time more than this after the previous one: CLOCK fault [s]
    # the enabling switch released this long, a force above the deadband is a SENSOR_BIAS fault [s]: time for the
    # hand to come off the handle and for the low-pass filter to settle
    hands_off_check_delay_s: float = 0.1

    def __post_init__(self) -> None:
        for name in ("speed_max_m_s", "force_limit_N", "force_release_N", "boundary_decel_m_s2", "cylinder_radius_m",
                     "reach_radius_m", "reach_decel_m_s2", "speed_approach_s", "joint_limit_tol_rad", "tracking_error_max_rad", "clock_max_gap_s", "hands_off_check_delay_s"):
            check.positive(name, getattr(self, name))
        check.in_range("speed_max_m_s", self.speed_max_m_s, 0, SPEED_CAP_MAX_M_S, "m/s", lo_open=True)
        if self.speed_max_m_s > SPEED_HAND_GUIDING_M_S:
            warnings.warn(
                f"safety.speed_max_m_s={self.speed_max_m_s} is above {SPEED_HAND_GUIDING_M_S} m/s, the hand-guiding "
                "speed this project assumes (ISO/TS 15066); check your risk assessment",
                stacklevel=2,
            )
        check.at_least("joint_speed_tol", self.joint_speed_tol, 1)
        check.less("force_release_N", self.force_release_N, "force_limit_N", self.force_limit_N)
        for name, n in (("box_min_m", 3), ("box_max_m", 3), ("cylinder_center_xy_m", 2)):
            check.vector(name, getattr(self, name), n, "m")
        for i, (lo, hi) in enumerate(zip(self.box_min_m, self.box_max_m)):
            check.less(f"box_min_m[{i}]", lo, f"box_max_m[{i}]", hi)


@dataclass(frozen=True)
class ControllerConfig:
    """Everything the controller needs; `ControllerConfig.preset(name)` gives the campaign's techniques."""

    period_s: float = 0.004  # control period T (250 Hz, the IRC5 interface) [s]
    # "compiled": each period runs as one compiled call (controller/compiled_step.py) where it supports the
    # configuration, the reference code otherwise and in every hold; "reference": always the reference code
    engine: str = "compiled"
    force: ForceConfig = field(default_factory=ForceConfig)
    admittance: AdmittanceConfig = field(default_factory=AdmittanceConfig)
    vaf: VafConfig = field(default_factory=VafConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    qp: AxisQpConfig = field(default_factory=AxisQpConfig)
    joint_refs: JointRefConfig = field(default_factory=JointRefConfig)
    goal_inference: GoalInferenceConfig = field(default_factory=GoalInferenceConfig)  # law "multi_goal" only
    intent: IntentConfig = field(default_factory=IntentConfig)  # laws "va_accel", "va_dforce", "vaf_intent" only
    # stability stages between the law and the filter (both off by default): the online oscillation adaptation,
    # then the energy tank that refuses the mass increases it cannot pay for
    oscillation: OscillationConfig = field(default_factory=OscillationConfig)
    tank: EnergyTankConfig = field(default_factory=EnergyTankConfig)

    def __post_init__(self) -> None:
        check.positive("period_s", self.period_s)
        check.choice("engine", self.engine, ENGINES)
        if self.admittance.law == "multi_goal":
            radius = self.safety.cylinder_radius_m if self.safety.keepout_cylinder else 0.0
            self.goal_inference.check_goals(self.safety.cylinder_center_xy_m, radius, self.vaf.goal_radius_m)
        nyquist_hz = 0.5 / self.period_s
        if not self.force.cutoff_hz < nyquist_hz:
            raise ConfigError(
                f"force.cutoff_hz={self.force.cutoff_hz!r} must be < the Nyquist frequency {nyquist_hz:g} Hz "
                f"of period_s={self.period_s!r}"
            )
        check.less("safety.force_limit_N", self.safety.force_limit_N, "force.range_force_N", self.force.range_force_N)
        if self.admittance.law in ("va_accel", "va_dforce", "vaf_intent"):
            v = self.vaf
            check.in_range("intent.d_0_Ns_per_m", self.intent.d_0_Ns_per_m, v.d_min_Ns_per_m, v.d_max_Ns_per_m, "N·s/m",
                           note="(the law works between vaf.d_min_Ns_per_m and vaf.d_max_Ns_per_m)")
            for name in ("accel_cutoff_hz", "force_rate_cutoff_hz"):
                if not getattr(self.intent, name) < nyquist_hz:
                    raise ConfigError(f"intent.{name}={getattr(self.intent, name)!r} must be < the Nyquist frequency "
                                      f"{nyquist_hz:g} Hz of period_s={self.period_s!r}")
        if self.admittance.law == "vaf_tensor":
            if self.vaf.mass_mode != "bandwidth":
                raise ConfigError(f"vaf.mass_mode={self.vaf.mass_mode!r}: admittance.law='vaf_tensor' needs "
                                  "'bandwidth' (M = D / ω_b)")
            if self.tank.enabled:
                raise ConfigError("tank.enabled=true with admittance.law='vaf_tensor': the energy tank accounts for a "
                                  "scalar horizontal mass; switch the tank off or use a scalar law")
        if not self.oscillation.band_hz < nyquist_hz:
            raise ConfigError(f"oscillation.band_hz={self.oscillation.band_hz!r} must be < the Nyquist frequency "
                              f"{nyquist_hz:g} Hz of period_s={self.period_s!r}")
        if self.qp.planar != self.admittance.planar:  # the axis QP works in the law's plane: one setting
            object.__setattr__(self, "qp", replace(self.qp, planar=self.admittance.planar))
        for name, value in (("qp.horizon_s", self.qp.horizon_s), ("safety.clock_max_gap_s", self.safety.clock_max_gap_s)):
            check.greater(name, value, "period_s", self.period_s, "s", strict=False)
        self._check_joint_settings()

    def _check_joint_settings(self) -> None:
        """Joint-space settings against the robot model's limits (what the solvers would refuse later)."""
        lim = joint_limits()
        half_range = float(np.min(lim.q_max_rad - lim.q_min_rad)) / 2.0
        for name, value in (("joint_refs.margin_rad", self.joint_refs.margin_rad), ("qp.margin_rad", self.qp.margin_rad)):
            if not value < half_range:
                raise ConfigError(f"{name}={value!r} must be in [0, {half_range:.4f}) rad: half the narrowest joint range")
        jr = self.joint_refs
        b_min = float(np.max(jr.speed_scale**2 * lim.qd_max_rad_s * jr.accel_time_s / 2.0))
        if not jr.brake_distance_rad >= b_min:
            raise ConfigError(
                f"joint_refs.brake_distance_rad={jr.brake_distance_rad!r} must be >= {b_min:.4f} rad: the fastest joint "
                f"cannot stop within it (joint_refs.accel_time_s={jr.accel_time_s}, speed_scale={jr.speed_scale})"
            )

    @classmethod
    def preset(cls, name: str) -> ControllerConfig:
        """The thesis's techniques: 'IAF-L', 'IAF-M', 'IAF-H' (constant m, d) or 'VAF' (all stages on); and the
        laws beyond it, each with the VAF's settings otherwise: 'VAF-tensor', 'VAF-intent', 'VA-accel', 'VA-dforce'."""
        if name == "VAF":
            return cls()
        if name in _NEW_LAWS:
            return cls(admittance=AdmittanceConfig(law=_NEW_LAWS[name]))
        if name not in _IAF_PRESETS:
            raise ConfigError(f"unknown preset {name!r}; available: {', '.join(PRESETS)}")
        m_kg, d_Ns_per_m = _IAF_PRESETS[name]
        return cls(admittance=AdmittanceConfig(law="constant", m_kg=m_kg, d_Ns_per_m=d_Ns_per_m))

    @classmethod
    def multi_goal(cls, goals_world_m: Any, base: ControllerConfig | None = None, **inference: Any) -> ControllerConfig:
        """`base` (default: the VAF preset) with the multi-goal law over the candidate goals `goals_world_m`
        ((K, 3) points [m]); `inference`: other GoalInferenceConfig settings (e.g. commit_threshold=0.95)."""
        base = cls() if base is None else base
        goals = tuple(tuple(float(v) for v in g) for g in goals_world_m)
        return replace(base, admittance=replace(base.admittance, law="multi_goal"),
                       goal_inference=replace(base.goal_inference, goals_world_m=goals, **inference))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ControllerConfig:
        return from_dict(cls, data)

    @classmethod
    def loads(cls, text: str) -> ControllerConfig:
        """From TOML text."""
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"invalid TOML: {exc}") from None
        return from_dict(cls, data)

    @classmethod
    def load(cls, path: str | Path) -> ControllerConfig:
        """From a TOML file."""
        return cls.loads(Path(path).read_text(encoding="utf-8"))

    def to_dict(self) -> dict[str, Any]:
        return to_dict(self)

    def dumps(self) -> str:
        """As TOML text that `loads` turns back into an equal config."""
        return tomli_w.dumps(to_dict(self))


# --- generic strict (de)serialisation ---------------------------------------------------------


def from_dict(cls: type[T], data: Mapping[str, Any], where: str = "") -> T:
    """settings.from_dict raising ConfigError: the dataclass `cls` from a nested mapping, unknown keys and
    wrong types refused with the key's dotted path (`where`: the path of `data`, "" at the top)."""
    return settings.from_dict(cls, data, where, error=ConfigError)


to_dict = settings.to_dict  # a dataclass as nested dicts of TOML-writable values (tuples become lists)
