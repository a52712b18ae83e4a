"""`mjcsd.envs` sits beside the simulations in the layering: it imports the plants, controllers,
trajectories, parameters, indicators, the episode runner and the maths below it, never the
studies or the command line, and nothing below it imports it.

As tests/test_import_graph.py does: an AST walk of every import statement (function-level ones
included) and a fresh interpreter listing what importing the package loads.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "mjcsd"
ALLOWED = ("mjcsd.envs", "mjcsd.systems", "mjcsd.control", "mjcsd.trajectories", "mjcsd.parameters",
           "mjcsd.indicators", "mjcsd.flight", "mjcsd.episode", "mjcsd.maths", "mjcsd.assets", "mjcsd._gl")
ENV_MODULES = sorted((PACKAGE / "envs").glob("*.py"))
# Everything but the envs and the layers above them (studies, cli, and the top-level scripts' helpers).
BELOW = sorted(path for path in PACKAGE.rglob("*.py")
               if not {"envs", "studies", "cli"} & set(path.relative_to(PACKAGE).parts))


def _within(name: str, package: str) -> bool:
    return name == package or name.startswith(package + ".")


def _imported(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


@pytest.mark.parametrize("path", ENV_MODULES, ids=lambda path: path.name)
def test_envs_import_only_the_layers_below(path):
    package_names = {name for name in _imported(path) if _within(name, "mjcsd")}
    offending = sorted(name for name in package_names if not any(_within(name, allowed) for allowed in ALLOWED))
    assert not offending, f"mjcsd/envs/{path.name} imports {offending}"


@pytest.mark.parametrize("path", BELOW, ids=lambda path: str(path.relative_to(PACKAGE)))
def test_nothing_below_imports_the_envs(path):
    assert not [name for name in _imported(path) if _within(name, "mjcsd.envs")]


def test_importing_the_envs_loads_no_study_and_no_command_line():
    script = ("import json, sys\nimport mjcsd.envs, mjcsd.envs.suite\n"
              "print(json.dumps(sorted(sys.modules)))\n")
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True, timeout=300)
    loaded = json.loads(result.stdout.strip().splitlines()[-1])
    assert "mjcsd.envs.suite" in loaded and "gymnasium" in loaded
    assert not [name for name in loaded if _within(name, "mjcsd.studies") or _within(name, "mjcsd.cli")]
