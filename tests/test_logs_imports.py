"""mjcsd.logs stands on numpy (and numba for the compiled decoder) alone: no other part of mjcsd,
no MuJoCo, no studies, no command line; pyulog and pandas only inside the functions that need
them.  Checked on every import statement (function bodies too) and in a fresh interpreter."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

import ast
import json
import subprocess


def _imported_names(path: Path, *, module_level_only: bool = False) -> set[str]:
    """Every module an import statement in `path` names (function bodies too, unless told)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    names: set[str] = set()
    for node in tree.body if module_level_only else ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            assert not node.level, f"{path.name}: relative import"
            names.add(node.module)
            names.update(f"{node.module}.{alias.name}" for alias in node.names)
    return names


def _modules_after_import(code: str) -> list[str]:
    script = ("import json, sys\nbefore = set(sys.modules)\n" + code
              + "\nprint(json.dumps(sorted(set(sys.modules) - before)))\n")
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True, timeout=300)
    return json.loads(result.stdout.strip().splitlines()[-1])


def _within(name: str, package: str) -> bool:
    return name == package or name.startswith(package + ".")

LOG_MODULES = sorted((Path(__file__).resolve().parents[1] / "mjcsd" / "logs").glob("*.py"))
LAZY = {"pyulog", "pandas"}  # imported inside the functions that read a ULog / build a DataFrame


@pytest.mark.parametrize("path", LOG_MODULES, ids=lambda path: path.name)
def test_the_log_readers_import_numpy_numba_and_themselves(path):
    names = _imported_names(path)
    outside = sorted(name for name in names
                     if name.split(".")[0] not in sys.stdlib_module_names
                     and name.split(".")[0] not in {"numpy", "numba"} | LAZY
                     and not _within(name, "mjcsd.logs"))
    assert not outside, f"mjcsd/logs/{path.name} imports {outside}"
    module_level = _imported_names(path, module_level_only=True)
    assert not [name for name in module_level if name.split(".")[0] in LAZY]


def test_importing_the_log_readers_loads_no_other_part_of_mjcsd():
    loaded = _modules_after_import("import mjcsd.logs, mjcsd.logs.blackbox, mjcsd.logs.ulog")
    assert "mjcsd.logs.blackbox" in loaded
    foreign = [name for name in loaded if name.startswith("mjcsd.") and not _within(name, "mjcsd.logs")
               and name != "mjcsd._gl"]  # the package's __init__ (it only sets MUJOCO_GL)
    assert not foreign, foreign
    assert not [name for name in loaded if name.split(".")[0] in {"mujoco", "pandas", "pyulog", "matplotlib"}]
