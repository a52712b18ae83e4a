"""What a sweep worker imports to run one spec stays light: no pandas, no matplotlib, no argparse.

A worker process imports the run function's module (pickled by reference); the tables,
figures and command lines belong to the parent.  Checked in a fresh interpreter each, through
`sys.modules`."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

HEAVY = ("pandas", "matplotlib", "argparse")
RUN_FUNCTIONS = [
    ("mjcsd.studies.quadrotor.run", "run_flight_spec"),
    ("mjcsd.studies.cartpole.run", "run_spec"),
    ("mjcsd.studies.vibration.run", "run_vibration_spec"),
    ("mjcsd.studies.real_craft.run", "run_spec"),
    ("mjcsd.studies.early_warning.run", "run_spec"),
]


@pytest.mark.parametrize(("module", "name"), RUN_FUNCTIONS)
def test_run_function_imports_no_tables_figures_or_command_line(module, name):
    code = (f"import importlib, json, sys; getattr(importlib.import_module({module!r}), {name!r}); "
            f"print(json.dumps(sorted(m for m in {HEAVY!r} if m in sys.modules)))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert json.loads(result.stdout.strip().splitlines()[-1]) == []


@pytest.mark.parametrize("package", ["mjcsd.studies.cartpole", "mjcsd.studies.early_warning", "mjcsd.studies.paper",
                                     "mjcsd.studies.quadrotor", "mjcsd.studies.real_craft", "mjcsd.studies.twin",
                                     "mjcsd.studies.vibration"])
def test_package_import_alone_imports_no_study_module(package):
    code = (f"import json, sys; import {package}; "
            f"print(json.dumps(sorted(m for m in sys.modules if m.startswith({package + '.'!r}))))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert json.loads(result.stdout.strip().splitlines()[-1]) == []


def test_sweep_imports_no_command_line():
    code = ("import json, sys; import mjcsd.sweep; "
            "print(json.dumps(sorted(m for m in ('argparse', 'mjcsd.cli', 'pandas', 'matplotlib') if m in sys.modules)))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert json.loads(result.stdout.strip().splitlines()[-1]) == []


def test_argparse_is_imported_by_the_command_line_only():
    """Only mjcsd/cli/ imports argparse (not the indicator computation, not mjcsd.render)."""
    import ast
    from pathlib import Path

    import mjcsd

    root = Path(mjcsd.__file__).parent
    importers = set()
    for path in root.rglob("*.py"):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            names = ([alias.name for alias in node.names] if isinstance(node, ast.Import)
                     else [node.module] if isinstance(node, ast.ImportFrom) else [])
            if "argparse" in names:
                importers.add(path.relative_to(root).as_posix())
    assert {name for name in importers if not name.startswith("cli/")} == set()
    assert {"cli/indicators.py", "cli/render.py"} <= importers


def test_render_and_the_indicator_computation_import_no_command_line():
    """Importing the renderer and the indicator computation loads neither argparse nor mjcsd.cli;
    the video flags live in mjcsd.cli.render only (no second name on mjcsd.render)."""
    code = ("import json, sys; import mjcsd.render as r, mjcsd.indicator_command; "
            "before = sorted(m for m in ('argparse', 'mjcsd.cli') if m in sys.modules); "
            "from mjcsd.cli import render as c; "
            "print(json.dumps([before, hasattr(r, 'add_video_arguments'), callable(c.add_video_arguments)]))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert json.loads(result.stdout.strip().splitlines()[-1]) == [[], False, True]
