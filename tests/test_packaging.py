"""The package ships what it needs: every subpackage and every model, found without source paths."""

from __future__ import annotations

import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import mujoco
import pytest
from setuptools import find_packages

from mjcsd.assets import ROBOTS, model_path

ROOT = Path(__file__).resolve().parents[1]


def _setuptools_table() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]


def test_the_package_list_is_every_package_of_the_source_tree():
    listed = set(_setuptools_table()["packages"])
    found = {name for name in find_packages(str(ROOT), include=["mjcsd*"])} | {"mjcsd.assets"}
    assert listed == found


def test_every_model_is_matched_by_the_package_data():
    patterns = _setuptools_table()["package-data"]["mjcsd.assets"]
    shipped = {path for pattern in patterns for path in (ROOT / "assets").glob(pattern)}
    assert shipped == set((ROOT / "assets").rglob("*.xml")) and shipped


@pytest.mark.parametrize("robot", ROBOTS)
def test_each_robot_has_its_model_beside_the_scene_that_includes_it(robot):
    scene = model_path(robot)
    assert scene.name == "scene.xml" and model_path(robot, f"{robot}.xml").parent == scene.parent
    assert f'<include file="{robot}.xml"/>' in scene.read_text()
    mujoco.MjModel.from_xml_path(str(scene))  # the include resolves


def test_model_path_refuses_unknown_names():
    with pytest.raises(ValueError, match="unknown robot"):
        model_path("hexacopter")
    with pytest.raises(ValueError, match="not 'floor.xml'"):
        model_path("quadrotor", "floor.xml")


@pytest.mark.slow
def test_the_wheel_carries_the_models(tmp_path):
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q",
                    "-w", str(tmp_path), str(ROOT)], check=True)
    (wheel,) = tmp_path.glob("mjcsd-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for robot in ROBOTS:
        assert {f"mjcsd/assets/{robot}/scene.xml", f"mjcsd/assets/{robot}/{robot}.xml"} <= names
