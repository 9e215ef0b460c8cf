"""Packaging: `vaf --version`, the robot model found as package data, and the wheel shipping it.

scripts/check_wheel.sh installs that wheel into a fresh venv and runs the environment and `vaf record`
from outside the repository; these tests are the quick, in-process part of the same check.
"""

from __future__ import annotations

import importlib.metadata
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import mujoco
import pytest
from packaging.requirements import Requirement

import models
from experiments import cli

REPO = Path(__file__).resolve().parents[1]
# What the wheel must carry for MuJoCo and Pinocchio to find the robot once installed.
MODEL_FILES = ("models/__init__.py", "models/irb140/irb140.xml", "models/irb140/scene.xml")
# Left out of the copy the wheel is built from: stale build/ output would end up in the wheel.
NOT_SOURCE = (".git", ".venv", "build", "dist", "results", "__pycache__", ".pytest_cache", ".hypothesis", "*.egg-info", "*.rrd")


def test_version_prints_the_installed_version(run_cli):
    try:
        expected = importlib.metadata.version("vaf-testbed")
    except importlib.metadata.PackageNotFoundError:
        expected = "unknown"
    code, out, err = run_cli(["--version"])
    assert (code, out, err) == (0, f"vaf {expected}\n", "")


def test_version_is_unknown_when_not_installed(run_cli, monkeypatch):
    def not_installed(name: str) -> str:
        raise importlib.metadata.PackageNotFoundError(name)

    monkeypatch.setattr(cli.importlib.metadata, "version", not_installed)
    code, out, _ = run_cli(["--version"])
    assert (code, out) == (0, "vaf unknown\n")


def test_model_paths_are_files_beside_each_other():
    mjcf, scene = models.mjcf_path(), models.scene_path()
    assert isinstance(mjcf, Path) and isinstance(scene, Path)
    assert mjcf.is_file() and scene.is_file()
    assert (mjcf.name, scene.name) == ("irb140.xml", "scene.xml")
    assert mjcf.parent == scene.parent  # scene.xml includes irb140.xml by a relative name


def test_the_modules_use_the_package_paths():
    from controller import kinematics, robot_limits
    from sim import plant

    assert kinematics.MJCF_PATH == robot_limits.MJCF_PATH == models.mjcf_path()
    assert plant.SCENE_PATH == models.scene_path()


def test_scene_loads_in_mujoco():
    m = mujoco.MjModel.from_xml_path(str(models.scene_path()))
    assert m.njnt >= 6 and m.nu >= 6
    assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "grip") >= 0


def test_mjcf_builds_in_pinocchio():
    from controller.kinematics import Kinematics

    kin = Kinematics()
    assert kin.model.nq == 6
    assert kin.grip_position(kin.home_q_rad).shape == (3,)


def test_missing_model_file_is_named(monkeypatch, tmp_path):
    monkeypatch.setattr(models, "files", lambda package: tmp_path)  # a package installed without its data
    with pytest.raises(FileNotFoundError, match=r"irb140/irb140\.xml"):
        models.mjcf_path()
    with pytest.raises(FileNotFoundError, match=r"irb140/scene\.xml"):
        models.scene_path()


def test_controller_imports_neither_mujoco_nor_sim():
    code = ("import sys, controller.kinematics, controller.robot_limits, controller.casadi_kinematics, models; "
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('mujoco', 'sim')); "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], cwd=REPO, check=True, timeout=120)


def _missing_build_requirements() -> list[str]:
    """The pyproject's build requirements that this interpreter lacks (a build without isolation needs them all)."""
    requires = tomllib.loads((REPO / "pyproject.toml").read_text())["build-system"]["requires"]
    missing = []
    for text in requires:
        req = Requirement(text)
        try:
            version = importlib.metadata.version(req.name)
        except importlib.metadata.PackageNotFoundError:
            missing.append(f"{text} (not installed)")
            continue
        if not req.specifier.contains(version, prereleases=True):
            missing.append(f"{text} (installed: {version})")
    return missing


@pytest.mark.slow
def test_wheel_ships_the_model(tmp_path):
    missing = _missing_build_requirements()
    if missing:
        pytest.skip(f"build backend unavailable for an offline build (--no-build-isolation): missing {', '.join(missing)}; "
                    "scripts/check_wheel.sh builds and installs the wheel instead")
    src, out = tmp_path / "src", tmp_path / "wheels"
    shutil.copytree(REPO, src, ignore=shutil.ignore_patterns(*NOT_SOURCE))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index", "--quiet",
                    "-w", str(out), str(src)], check=True, timeout=300)
    (wheel,) = out.glob("vaf_testbed-*.whl")
    with zipfile.ZipFile(wheel) as zf:
        names = set(zf.namelist())
        for name in MODEL_FILES:
            assert name in names, f"{name} is not in {wheel.name}"
        assert zf.read("models/irb140/irb140.xml") == models.mjcf_path().read_bytes()
        assert zf.read("models/irb140/scene.xml") == models.scene_path().read_bytes()


def test_the_packages_export_their_public_names_lazily():
    import subprocess
    import sys

    code = (
        "import sys, controller, sim\n"
        "assert 'pinocchio' not in sys.modules and 'mujoco' not in sys.modules, 'exports load on first use'\n"
        "for pkg in (controller, sim):\n"
        "    for name in pkg.__all__:\n"
        "        assert getattr(pkg, name) is not None, name\n"
        "from controller import AdmittanceController, ControllerConfig, Kinematics\n"
        "from sim import run_trial, TrialSpec\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr
    import controller

    with pytest.raises(AttributeError, match="no attribute 'Nope'"):
        controller.Nope  # noqa: B018
