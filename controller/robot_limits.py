"""The joint limits of the robot model, read from the MJCF without Pinocchio or MuJoCo (cheap, cached).

The configuration checks its joint-space settings against these when it is loaded (controller/config.py),
so a margin wider than a joint's range or a braking distance the fastest joint cannot keep is refused at
load time with the key's name, not mid-campaign. `Kinematics` reads the same file.
"""

from __future__ import annotations

import functools
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import NamedTuple

import numpy as np

import models
from controller.errors import ConfigError

MJCF_PATH = models.mjcf_path()


class JointLimits(NamedTuple):
    q_min_rad: np.ndarray  # (6,)
    q_max_rad: np.ndarray  # (6,)
    qd_max_rad_s: np.ndarray  # (6,)


@functools.lru_cache(maxsize=4)
def joint_limits(mjcf_path: Path = MJCF_PATH) -> JointLimits:
    """Position ranges of the hinge joints and the `qd_max_rad_s` custom numeric of an MJCF file."""
    try:
        root = ET.parse(mjcf_path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise ConfigError(f"robot model {mjcf_path} cannot be read: {exc}") from None
    ranges = [j.get("range") for j in root.iter("joint") if j.get("range") is not None]
    numeric = {n.get("name"): n.get("data") for n in root.iter("numeric")}
    if len(ranges) != 6 or "qd_max_rad_s" not in numeric:
        raise ConfigError(f"robot model {mjcf_path}: expected 6 ranged joints and <numeric name='qd_max_rad_s'>")
    lo_hi = np.array([[float(v) for v in r.split()] for r in ranges])
    qd_max = np.array([float(v) for v in numeric["qd_max_rad_s"].split()])
    return JointLimits(lo_hi[:, 0].copy(), lo_hi[:, 1].copy(), qd_max)
