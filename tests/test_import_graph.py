"""The import graph runs one way: controllers never import a plant module, plants never import
the episode runner, and the indicators stand on numpy alone.

Two checks per rule: an AST walk of every import statement in the modules' source (function-level
imports included, so a lazy import cannot hide a dependency), and a fresh interpreter that
imports the modules and lists what landed in `sys.modules` (so an indirect dependency through a
third module is caught too).
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "mjcsd"


def _imported_names(path: Path, *, module_level_only: bool = False) -> set[str]:
    """Every module name an import statement in `path` names (``from a.b import c`` gives
    ``a.b`` and ``a.b.c``: the latter may be a submodule)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    nodes = tree.body if module_level_only else ast.walk(tree)
    names: set[str] = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                raise AssertionError(f"{path.name}: relative import (the project uses absolute ones)")
            names.add(node.module)
            names.update(f"{node.module}.{alias.name}" for alias in node.names)
    return names


def _modules_after_import(code: str) -> list[str]:
    """`sys.modules` of a fresh interpreter after running `code`, minus what was there before."""
    script = ("import json, sys\nbefore = set(sys.modules)\n" + code
              + "\nprint(json.dumps(sorted(set(sys.modules) - before)))\n")
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                            check=True, timeout=300)
    return json.loads(result.stdout.strip().splitlines()[-1])


def _within(name: str, package: str) -> bool:
    return name == package or name.startswith(package + ".")


CONTROL_MODULES = sorted(path for path in (PACKAGE / "control").glob("*.py"))
SYSTEM_MODULES = sorted(path for path in (PACKAGE / "systems").glob("*.py"))


@pytest.mark.parametrize("path", CONTROL_MODULES, ids=lambda path: path.name)
def test_controllers_name_no_plant_module(path):
    offending = sorted(name for name in _imported_names(path) if _within(name, "mjcsd.systems"))
    assert not offending, f"mjcsd/control/{path.name} imports {offending}"


def test_importing_the_controllers_loads_no_plant_module():
    names = ["mjcsd.control." + path.stem for path in CONTROL_MODULES if path.stem != "__init__"]
    loaded = _modules_after_import("\n".join(f"import {name}" for name in names))
    assert set(names) <= set(loaded)
    assert not [name for name in loaded if _within(name, "mjcsd.systems")]


@pytest.mark.parametrize("path", SYSTEM_MODULES, ids=lambda path: path.name)
def test_plants_name_not_the_episode_runner(path):
    offending = sorted(name for name in _imported_names(path)
                       if _within(name, "mjcsd.episode") or _within(name, "mjcsd.studies"))
    assert not offending, f"mjcsd/systems/{path.name} imports {offending}"


def test_importing_the_plants_loads_not_the_episode_runner():
    loaded = _modules_after_import("import mjcsd.systems.cartpole, mjcsd.systems.quadrotor")
    assert "mjcsd.systems.quadrotor" in loaded
    assert "mjcsd.episode" not in loaded
    assert not [name for name in loaded if _within(name, "mjcsd.studies")]


INDICATOR_MODULES = sorted((PACKAGE / "indicators").glob("*.py"))


@pytest.mark.parametrize("path", INDICATOR_MODULES, ids=lambda path: path.name)
def test_the_indicators_import_nothing_but_numpy(path):
    # Module level: the standard library, numpy and the package's own modules.  (`main` imports
    # the command line lazily; the command line is not part of what a user of the statistics needs.)
    names = _imported_names(path, module_level_only=True)
    outside = sorted(name for name in names
                     if name.split(".")[0] not in sys.stdlib_module_names and name != "numpy"
                     and not name.startswith("numpy.") and not _within(name, "mjcsd.indicators"))
    assert not outside, f"mjcsd/indicators/{path.name} imports {outside}"


def test_a_copy_of_the_indicator_folder_pulls_in_nothing_but_numpy(tmp_path):
    # Copied elsewhere (as a user copying it beside a log would: the folder, under an empty
    # mjcsd/__init__.py), it loads nothing beyond the standard library and numpy.
    import shutil

    shutil.copytree(PACKAGE / "indicators", tmp_path / "mjcsd" / "indicators",
                    ignore=shutil.ignore_patterns("__pycache__"))
    (tmp_path / "mjcsd" / "__init__.py").write_text("")
    loaded = _modules_after_import(
        f"sys.path.insert(0, {str(tmp_path)!r})\n"
        "import mjcsd.indicators as module\n"
        f"assert module.__file__.startswith({str(tmp_path)!r}), module.__file__\n"
        "module.IndicatorSettings(3, 24, ('x',))\n"
        "module.AlarmRule(0.5).first_alarm(module.rolling_ac1(list(range(30)) * 2, 10))\n")
    foreign = sorted({name.split(".")[0] for name in loaded} - set(sys.stdlib_module_names)
                     - {"numpy", "mjcsd"})
    assert not foreign, f"mjcsd.indicators pulls in {foreign}"
