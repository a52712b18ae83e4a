"""The MJCF models mjcsd simulates, shipped inside the package as `mjcsd.assets`.

One folder per robot, laid out as MuJoCo Menagerie does: ``<robot>/<robot>.xml`` holds the robot
alone and ``<robot>/scene.xml`` includes it and adds the floor, lights and cameras.  In the
source tree this is the top-level ``assets/`` folder; the build maps it to the package
``mjcsd.assets`` (pyproject.toml), so a wheel or a plain ``pip install .`` carries the models and
code finds them through `importlib.resources`, never through a path relative to a source file.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

ROBOTS = ("cartpole", "quadrotor")


def model_path(robot: str, file: str = "scene.xml") -> Path:
    """The file `file` of `robot`'s model folder, as a path MuJoCo can open (its includes resolve
    beside it).  Raises ValueError for an unknown robot or file, FileNotFoundError when the
    installed package lacks the model (a broken install)."""
    if robot not in ROBOTS:
        raise ValueError(f"unknown robot {robot!r}; choose one of {', '.join(ROBOTS)}")
    if file not in ("scene.xml", f"{robot}.xml"):
        raise ValueError(f"{robot} has scene.xml and {robot}.xml, not {file!r}")
    resource = resources.files(__name__) / robot / file
    # Installed from a wheel or a source tree the package is a folder on disk; MuJoCo needs one
    # (a zipped install could not resolve the scene's includes).
    path = Path(str(resource))
    if not path.is_file():
        raise FileNotFoundError(f"the mjcsd install has no {robot}/{file} (looked in {path.parent}); reinstall mjcsd")
    return path
