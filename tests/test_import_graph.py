"""The import graph runs one way: every import points down the layers (LAYERS), controllers never
import a plant module, plants never import the episode runner, and the indicators stand on numpy
alone.

Two checks per rule: an AST walk of every import statement in the modules' source (function-level
imports included, so a lazy import cannot hide a dependency), and a fresh interpreter that
imports the modules and lists what landed in `sys.modules` (so an indirect dependency through a
third module is caught too).
"""

from __future__ import annotations

import ast
import json
import re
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


# The layers, bottom to top.  A module may import its own layer and the layers below it, never one
# above; "import" means every import statement, in function bodies and under conditions too.
# The README's "What is here" draws the same picture.
LAYERS = (
    ("base", ("mjcsd.indicators", "mjcsd.maths", "mjcsd.io", "mjcsd._gl", "mjcsd.assets")),
    ("parameters", ("mjcsd.parameters",)),
    ("models", ("mjcsd.systems", "mjcsd.control", "mjcsd.trajectories", "mjcsd.logs")),
    ("loops", ("mjcsd.tasks", "mjcsd.episode", "mjcsd.cartpole_loop", "mjcsd.monitoring", "mjcsd.flight",
               "mjcsd.identification")),
    ("machinery", ("mjcsd.sweep", "mjcsd.report", "mjcsd.plots", "mjcsd.render", "mjcsd.indicator_command",
                   "mjcsd.envs")),
    ("studies", ("mjcsd.studies",)),
    ("command lines", ("mjcsd.cli",)),
)
# Entry points sit on top of everything: `python -m <package>` modules.  (experiments/ has its
# own rule: it imports the command lines only.)
ENTRY_POINT_FILES = ("__main__.py",)


def layer_of(module: str) -> int | None:
    """The index in LAYERS of the package holding `module` (the longest matching prefix), or None
    for a module outside mjcsd (``mjcsd`` itself, the package root, is the base layer)."""
    if module == "mjcsd":
        return 0
    best, best_length = None, -1
    for index, (_, packages) in enumerate(LAYERS):
        for package in packages:
            if _within(module, package) and len(package) > best_length:
                best, best_length = index, len(package)
    return best


def _module_name(path: Path, root: Path) -> str:
    parts = path.relative_to(root).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _is_module(path: Path, name: str) -> bool:
    """Whether ``mjcsd.<name>`` is a module or package of the tree that holds `path`."""
    root = next(parent for parent in path.parents if parent.name == "mjcsd")
    return (root / f"{name}.py").exists() or (root / name / "__init__.py").exists()


def upward_imports(path: Path, module: str) -> list[str]:
    """Every import in `path` (module `module`) that names a module of a higher layer, as
    ``"line N: name (layer)"``; an unplaced mjcsd module is reported too."""
    own = layer_of(module)
    assert own is not None, f"{module} is in no layer: add its package to LAYERS"
    found = []
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                raise AssertionError(f"{path}: relative import (the project uses absolute ones)")
            # ``from mjcsd import x`` names the module mjcsd.x where there is one (else an
            # attribute of the package root, such as __version__).
            names = [node.module] + [f"mjcsd.{alias.name}" for alias in node.names
                                     if node.module == "mjcsd" and _is_module(path, alias.name)]
        else:
            continue
        for name in names:
            if not _within(name, "mjcsd"):
                continue
            target = layer_of(name)
            if target is None or target > own:
                where = "no layer" if target is None else LAYERS[target][0]
                found.append(f"line {node.lineno}: {name} ({where})")
    return found


def _package_modules(root: Path):
    for path in sorted((root / "mjcsd").rglob("*.py")):
        if path.name in ENTRY_POINT_FILES:
            continue
        yield path, _module_name(path, root)


PACKAGE_MODULES = list(_package_modules(PACKAGE.parent))


@pytest.mark.parametrize("path,module", PACKAGE_MODULES, ids=[module for _, module in PACKAGE_MODULES])
def test_every_import_points_down_the_layers(path, module):
    offending = upward_imports(path, module)
    assert not offending, (f"{module} ({LAYERS[layer_of(module)][0]}) imports a higher layer: "
                           + "; ".join(offending))


def test_a_planted_upward_import_in_a_function_body_is_caught(tmp_path):
    # A fixture package: a flight-loop module that imports a study inside a function, under a
    # condition, as the loops once did.  The checker must name it.
    flight = tmp_path / "mjcsd" / "flight"
    flight.mkdir(parents=True)
    (tmp_path / "mjcsd" / "__init__.py").write_text("")
    (flight / "__init__.py").write_text("")
    (tmp_path / "mjcsd" / "cli").mkdir()
    (tmp_path / "mjcsd" / "cli" / "__init__.py").write_text("")
    planted = flight / "planted.py"
    planted.write_text("import numpy as np\n\nfrom mjcsd.systems import quadrotor\n\n\n"
                       "def fly(config):\n    if config:\n"
                       "        from mjcsd.studies.quadrotor.run import fly_built\n"
                       "        return fly_built\n    return quadrotor\n")
    modules = dict((module, path) for path, module in _package_modules(tmp_path))
    assert "mjcsd.flight.planted" in modules
    found = upward_imports(modules["mjcsd.flight.planted"], "mjcsd.flight.planted")
    assert found == ["line 8: mjcsd.studies.quadrotor.run (studies)"]
    # ... and a downward import alone passes.
    planted.write_text("from mjcsd.systems import quadrotor\n")
    assert upward_imports(planted, "mjcsd.flight.planted") == []
    # ... and so does `from mjcsd import cli` inside a function, which names the package root's
    # child, not the root: it is caught.
    planted.write_text("def main():\n    from mjcsd import cli\n    return cli\n")
    assert upward_imports(planted, "mjcsd.flight.planted") == ["line 2: mjcsd.cli (command lines)"]


def test_every_package_is_in_a_layer():
    packages = {_module_name(path, PACKAGE.parent) for path in PACKAGE.rglob("__init__.py")}
    packages |= {_module_name(path, PACKAGE.parent) for path in PACKAGE.glob("*.py")}
    unplaced = sorted(package for package in packages if layer_of(package) is None)
    assert not unplaced, f"packages in no layer of LAYERS: {unplaced}"


EXPERIMENTS = sorted((PACKAGE.parent / "experiments").glob("*.py"))


@pytest.mark.parametrize("path", EXPERIMENTS, ids=lambda path: path.name)
def test_the_experiment_scripts_import_only_the_command_lines(path):
    # A script is a thin door: its flags and what it runs come from mjcsd.cli.
    names = _imported_names(path)
    offending = sorted(name for name in names if _within(name, "mjcsd") and not _within(name, "mjcsd.cli")
                       and name not in ("mjcsd", "mjcsd.cli"))
    assert not offending, f"experiments/{path.name} imports {offending} (only mjcsd.cli is allowed)"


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


INDICATOR_MODULES = sorted(path for path in (PACKAGE / "indicators").glob("*.py") if path.name not in ENTRY_POINT_FILES)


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


def test_the_readmes_layer_picture_is_the_layer_table():
    """The README's "What is here" names the layers in LAYERS' order (top first) and places every
    public package and module of the tree in its layer."""
    readme = (PACKAGE.parent / "README.md").read_text(encoding="utf-8")
    picture = readme.split("## What is here", 1)[1].split("```", 2)[1]
    rows = picture.splitlines()
    starts = {}
    for index, row in enumerate(rows):
        for name, _ in LAYERS:
            if row.startswith(f" {name} "):
                starts[name] = index
    assert list(starts) == [name for name, _ in reversed(LAYERS)], f"layers in the README: {list(starts)}"
    bounds = sorted(starts.values()) + [len(rows)]
    for name, packages in LAYERS:
        begin = starts[name]
        block = "\n".join(rows[begin:bounds[bounds.index(begin) + 1]])
        for package in packages:
            relative = package.replace(".", "/")
            root = "assets" if package == "mjcsd.assets" else relative
            present = (PACKAGE.parent / f"{root}.py").exists() or (PACKAGE.parent / root).is_dir()
            leaf = package.split(".")[-1]
            if present and not leaf.startswith("_"):
                assert re.search(rf"\b{leaf}(/|\.py\b)", block), f"the README's {name!r} layer does not show {package}"
