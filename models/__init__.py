"""The robot models, shipped as package data: `mjcf_path()` is the IRB140 alone, `scene_path()` the guidance cell.

The files are found through `importlib.resources`, so they are the same whether the project runs from its
source tree, an editable install or a wheel. Both are real files on disk: MuJoCo and Pinocchio open them
by name, and `scene.xml` includes `irb140.xml` from the same folder. Nothing here imports MuJoCo.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

__all__ = ["mjcf_path", "scene_path"]

_ROBOT_DIR = "irb140"


def _model_file(name: str) -> Path:
    resource = files(__name__) / _ROBOT_DIR / name
    if not isinstance(resource, Path):  # e.g. a zipped install: the MJCF's relative <include> needs real files
        raise FileNotFoundError(f"robot model {_ROBOT_DIR}/{name} is not a file on disk ({resource!r}); "
                                "install vaf-testbed unzipped (pip install, not a zip import)")
    if not resource.is_file():
        raise FileNotFoundError(f"robot model {_ROBOT_DIR}/{name} not found at {resource}: the package 'models' "
                                "was installed without its data files (reinstall vaf-testbed)")
    return resource


def mjcf_path() -> Path:
    """`irb140.xml`: the robot, the one file Pinocchio and MuJoCo both read."""
    return _model_file("irb140.xml")


def scene_path() -> Path:
    """`scene.xml`: the robot on its pedestal with floor, lights and markers (MuJoCo only)."""
    return _model_file("scene.xml")
