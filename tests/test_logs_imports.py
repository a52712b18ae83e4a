"""mjcsd.logs stands on numpy (and numba for the compiled decoder) alone: no other part of mjcsd,
no MuJoCo, no studies, no command line; pyulog and pandas only inside the functions that need
them.  Checked on every import statement (function bodies too) and in a fresh interpreter."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from test_import_graph import _imported_names, _modules_after_import, _within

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
