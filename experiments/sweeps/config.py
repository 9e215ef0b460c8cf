"""A sweep's configuration on disk: a frozen, validated dataclass read from TOML (unknown keys are errors,
missing keys take their defaults), errors with the dotted key, and the flat view resumes compare.
"""

from __future__ import annotations

import re
import tomllib
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any, TypeVar

from controller.config import from_dict
from controller.errors import ConfigError
from experiments.errors import ExperimentConfigError

T = TypeVar("T")


def load_sweep_config(cls: type[T], path: str | Path, overrides: Mapping[str, Any] | None = None) -> T:
    """A sweep's configuration dataclass from a TOML file (a results folder's config.toml or one's own: missing
    keys take their defaults, unknown keys are errors), with `overrides` (e.g. command-line flags) applied."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ExperimentConfigError(f"config file {str(path)!r} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ExperimentConfigError(f"config file {str(path)!r} cannot be read: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ExperimentConfigError(f"{path}: invalid TOML: {exc}") from None
    try:
        return replace(from_dict(cls, data), **(overrides or {}))
    except (ConfigError, ExperimentConfigError) as exc:
        raise ExperimentConfigError(f"{path}: {dotted(str(exc))}") from None


_WHERE_KEY = re.compile(r"^(?P<where>[A-Za-z_][\w.\-\[\]]*): (?P<key>[A-Za-z_][\w.\[\]]*)=")


def dotted(message: str) -> str:
    """'controllers.VAF: joint_refs.margin_rad=3.0 must ...' -> 'controllers.VAF.joint_refs.margin_rad=3.0 must ...'.

    A key that already repeats the end of its section ('sim.plant: plant.delay_periods=') is joined once."""
    m = _WHERE_KEY.match(message)
    if m is None:
        return message
    where, key = m["where"].split("."), m["key"].split(".")
    overlap = next((n for n in range(min(len(where), len(key)), 0, -1) if where[-n:] == key[:n]), 0)
    return ".".join(where + key[overlap:]) + "=" + message[m.end():]


def flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested tables as {dotted key: value}; an array of tables by index (sim.faults[0].kind) with its length."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, Mapping):
            out.update(flatten(v, f"{prefix}{k}."))
        elif isinstance(v, list) and v and all(isinstance(x, Mapping) for x in v):
            out[f"{prefix}{k}"] = f"<{len(v)} tables>"
            for i, x in enumerate(v):
                out.update(flatten(x, f"{prefix}{k}[{i}]."))
        else:
            out[f"{prefix}{k}"] = v
    return out


_flat = flatten
