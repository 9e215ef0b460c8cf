"""The campaign configuration and its TOML file (DIR/config.toml, reloadable with `vaf campaign --config`).

Sections: [experiment] (KnownGoalConfig), [metrics] (MetricsConfig), [controllers.<technique>]
(controller.config.ControllerConfig; a preset technique's table overrides only the keys it names) and
[sim] (sim.trial.SimConfig). Missing sections and keys take their defaults; unknown keys are errors.
Errors name the dotted key (e.g. controllers.VAF.joint_refs.margin_rad). The start and the goal (at the
start's height) must be above the floor, inside every controller's safety limits and within the robot's
reach (experiments/geometry.py). A results folder's own config.toml is held to more: `missing_keys`.
"""

from __future__ import annotations

import copy
import functools
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, TypeVar

import tomli_w

from controller.config import PRESETS, ControllerConfig, from_dict, to_dict
from controller.errors import ConfigError
from experiments.errors import ExperimentConfigError
from experiments.geometry import check_grip_point, check_safety_limits
from experiments.known_goal.trials import KnownGoalConfig
from experiments.known_goal.metrics import MetricsConfig
from experiments.sweeps.config import dotted, flatten
from sim.trial import SimConfig

SECTIONS = ("experiment", "metrics", "controllers", "sim")
T = TypeVar("T")
_HEADER = "# Configuration of a `vaf campaign` run; rerun it with `vaf campaign --config config.toml`.\n\n"


def preset_controllers(techniques: tuple[str, ...]) -> tuple[tuple[str, ControllerConfig], ...]:
    unknown = [t for t in techniques if t not in PRESETS]
    if unknown:
        raise ExperimentConfigError(
            f"technique(s) {', '.join(map(repr, unknown))} have no preset; add a [controllers.<name>] table "
            f"or use one of {', '.join(PRESETS)}"
        )
    return tuple((t, ControllerConfig.preset(t)) for t in techniques)


@dataclass(frozen=True)
class CampaignConfig:
    """Everything that determines a campaign's results (the worker count does not)."""

    experiment: KnownGoalConfig = field(default_factory=KnownGoalConfig)
    metrics: MetricsConfig = field(default_factory=MetricsConfig)
    controllers: tuple[tuple[str, ControllerConfig], ...] = field(default_factory=lambda: preset_controllers(KnownGoalConfig().techniques))
    sim: SimConfig = field(default_factory=SimConfig)

    def __post_init__(self) -> None:
        names = tuple(name for name, _ in self.controllers)
        if names != self.experiment.techniques:
            raise ExperimentConfigError(
                f"controllers are given for {list(names)} but experiment.techniques={list(self.experiment.techniques)}"
            )
        for name, ctrl in self.controllers:
            if ctrl.period_s != self.sim.plant.period_s:
                raise ExperimentConfigError(
                    f"controllers.{name}.period_s={ctrl.period_s} must equal sim.plant.period_s={self.sim.plant.period_s}"
                )
        exp = self.experiment
        points = (
            ("experiment.p_start_world_m", exp.p_start_world_m, exp.p_start_world_m, ""),
            ("experiment.p_goal_xy_m", exp.p_goal_xy_m, exp.p_goal_world_m, "at the start's height"),
        )
        for key, shown, p, where in points:
            for name, ctrl in self.controllers:
                check_safety_limits(key, list(shown), p, ctrl.safety, f"controllers.{name}.safety", where)
            check_grip_point(key, list(shown), p, where)

    def check_controllers(self) -> None:
        """Build every technique's controller once, as a trial would: ExperimentConfigError naming the dotted key
        for anything the controller refuses that loading did not catch (call before writing a results folder).
        They are built on the reference engine: the compiled one refuses nothing of a configuration (it leaves the
        periods it does not run to the reference), and loading its kernels here would cost this process, which runs
        no trial, ~0.75 s before the workers start."""
        from controller.controller import AdmittanceController
        from controller.errors import ControllerError

        kinematics = _kinematics()
        for name, ctrl in self.controllers:
            try:
                AdmittanceController(replace(ctrl, engine="reference"), kinematics)
            except (ControllerError, ValueError) as exc:
                raise ExperimentConfigError(dotted(f"controllers.{name}: {exc}")) from None
        if self.experiment.operator:
            from sim.errors import SimError
            from sim.trial import operator_factory

            try:
                operator_factory(self.experiment.operator)
            except SimError as exc:
                raise ExperimentConfigError(f"experiment.{exc}") from None

    def controller(self, technique: str) -> ControllerConfig:
        return dict(self.controllers)[technique]

    def with_experiment(self, **changes: Any) -> CampaignConfig:
        """A copy with some experiment settings changed (the controllers follow a change of techniques)."""
        experiment = replace(self.experiment, **changes)
        known = dict(self.controllers)
        controllers = tuple((t, known[t]) if t in known else preset_controllers((t,))[0] for t in experiment.techniques)
        return replace(self, experiment=experiment, controllers=controllers)

    def to_dict(self) -> dict[str, Any]:
        return {
            "experiment": to_dict(self.experiment),
            "metrics": to_dict(self.metrics),
            "controllers": {name: c.to_dict() for name, c in self.controllers},
            "sim": to_dict(self.sim),
        }

    def dumps(self) -> str:
        return _HEADER + tomli_w.dumps(self.to_dict())

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> CampaignConfig:
        unknown = [k for k in data if k not in SECTIONS]
        if unknown:
            raise ExperimentConfigError(f"unknown section(s) {', '.join(map(repr, unknown))}; valid: {', '.join(SECTIONS)}")
        try:
            experiment = from_dict(KnownGoalConfig, data.get("experiment", {}), "experiment")
            metrics = from_dict(MetricsConfig, data.get("metrics", {}), "metrics")
            sim = from_dict(SimConfig, data.get("sim", {}), "sim")
            controllers = _controllers(data.get("controllers", {}), experiment.techniques)
        except ConfigError as exc:
            raise ExperimentConfigError(dotted(str(exc))) from None
        return cls(experiment, metrics, controllers, sim)

    @classmethod
    def loads(cls, text: str, source: str = "<string>") -> CampaignConfig:
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ExperimentConfigError(f"{source}: invalid TOML: {exc}") from None
        try:
            return cls.from_dict(data)
        except ExperimentConfigError as exc:
            raise ExperimentConfigError(f"{source}: {exc}") from None

    @classmethod
    def load(cls, path: str | Path) -> CampaignConfig:
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise ExperimentConfigError(f"config file {str(path)!r} does not exist") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise ExperimentConfigError(f"config file {str(path)!r} cannot be read: {exc}") from None
        return cls.loads(text, str(path))




@functools.lru_cache(maxsize=1)
def _kinematics() -> Any:
    from controller.kinematics import Kinematics

    return Kinematics()


def _controllers(tables: Any, techniques: tuple[str, ...]) -> tuple[tuple[str, ControllerConfig], ...]:
    if not isinstance(tables, Mapping):
        raise ExperimentConfigError(f"controllers={tables!r} must be a table of [controllers.<technique>] tables")
    extra = [t for t in tables if t not in techniques]
    if extra:
        raise ExperimentConfigError(
            f"[controllers.{extra[0]}] is not one of experiment.techniques ({', '.join(techniques)})"
        )
    out = []
    for t in techniques:
        table = tables.get(t)
        if table is None:
            out.extend(preset_controllers((t,)))
            continue
        base = ControllerConfig.preset(t).to_dict() if t in PRESETS else {}
        out.append((t, from_dict(ControllerConfig, _merged(base, table, f"controllers.{t}"), f"controllers.{t}")))
    return tuple(out)


def _merged(base: dict[str, Any], override: Any, where: str) -> dict[str, Any]:
    """`base` with the keys of `override` replaced, recursively into tables."""
    if not isinstance(override, Mapping):
        raise ExperimentConfigError(f"{where}={override!r} must be a table")
    out = copy.deepcopy(base)
    for k, v in override.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), dict):
            out[k] = _merged(out[k], v, f"{where}.{k}")
        else:
            out[k] = v
    return out






def missing_keys(data: Mapping[str, Any], cfg: CampaignConfig) -> list[str]:
    """Dotted keys of the resolved configuration `cfg` that the parsed file `data` does not hold (sorted)."""
    return sorted(flatten(cfg.to_dict()).keys() - flatten(data).keys())






