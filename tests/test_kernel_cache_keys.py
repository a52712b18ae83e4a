"""Every cached numba kernel of the package is keyed on every file it compiles in.

numba keys a cached kernel (``cache=True``) on its own file (a hash of its text), its bytecode and
the values of its closure's cells, not on the kernels it calls: a cached kernel that calls another
file's kernel (or compiles in another file's constants) keeps its old copy of them when that file
changes, and every caller compiled anew links that old copy in (`mjcsd.control.indi_kernel`,
"Caching").  The package's answer is a closure over `mjcsd.maths._jit.source_digest` of those
files.  The scan below imports every module of the package in a fresh process (where
`source_digest` records which files each digest covers), finds every cached kernel, follows the
names its code reads (module globals, attributes of the package's modules, closure cells) through
the kernels, intrinsics and constants it compiles in, callees' callees included, and checks that
the kernel's closure holds a digest covering every such file but its own.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

from _package_copy import script_runner

ROOT = Path(__file__).resolve().parent.parent

SCAN = textwrap.dedent('''
    import ast, gc, importlib, inspect, json, pkgutil, sys, types
    from pathlib import Path

    import numpy as np
    from numba.core.dispatcher import Dispatcher

    import mjcsd
    from mjcsd.maths import _jit

    PACKAGE = Path(mjcsd.__file__).resolve().parent
    covers = {}  # digest -> the files it is the hash of (every `source_digest` call of the package)
    _source_digest = _jit.source_digest


    def recording_source_digest(*modules):
        digest = _source_digest(*modules)
        covers[digest] = {str(Path(module.__file__).resolve()) for module in modules}
        return digest


    _jit.source_digest = recording_source_digest  # before any other module of the package imports it
    for info in pkgutil.walk_packages(mjcsd.__path__, "mjcsd."):
        if not info.name.endswith(".__main__"):
            importlib.import_module(info.name)


    def relative(path):
        return Path(path).resolve().relative_to(PACKAGE.parent).as_posix()


    def in_package(path):
        return Path(path).resolve().is_relative_to(PACKAGE)


    _statements = {}


    def statements_of(module_name):
        """A module's top-level names (under `if` and `try` too): name -> ("import", module, name)
        for ``from mjcsd... import`` and ``import mjcsd... as``, or ("value", [(root, attribute)])
        for an assignment, with the names (and their first attributes) its value reads."""
        if module_name not in _statements:
            found = {}

            def reads(expression):
                names = []
                for node in ast.walk(expression):
                    if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
                        names.append((node.value.id, node.attr))
                    elif isinstance(node, ast.Name):
                        names.append((node.id, None))
                return names

            def visit(statements):
                for node in statements:
                    if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module.startswith("mjcsd"):
                        for alias in node.names:
                            found[alias.asname or alias.name] = ("import", node.module, alias.name)
                    elif isinstance(node, ast.Import):
                        for alias in node.names:
                            if alias.asname and alias.name.startswith("mjcsd."):
                                found[alias.asname] = ("module", alias.name, None)
                    elif isinstance(node, (ast.Assign, ast.AnnAssign)) and node.value is not None:
                        targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                        for target in targets:
                            for name in ast.walk(target):
                                if isinstance(name, ast.Name):
                                    found[name.id] = ("value", reads(node.value), None)
                    if isinstance(node, (ast.If, ast.Try, ast.ExceptHandler)):
                        for field in ("body", "orelse", "finalbody", "handlers"):
                            visit(getattr(node, field, []))

            visit(ast.parse(Path(sys.modules[module_name].__file__).read_text()).body)
            _statements[module_name] = found
        return _statements[module_name]


    def origins(module_name, name, seen=None):
        """The files whose text decides the value of module `module_name`'s global `name`: the file
        that defines it (through ``from mjcsd... import`` re-exports), and those of the package's
        names its defining expression reads (``X_LAMBDAS = fk.N_SETTINGS``)."""
        seen = set() if seen is None else seen
        if (module_name, name) in seen or module_name not in sys.modules:
            return set()
        seen.add((module_name, name))
        module = sys.modules[module_name]
        statement = statements_of(module_name).get(name) if name is not None else None
        if statement is None:
            return {module.__file__}
        kind, source, source_name = statement
        if kind == "module":
            return set()
        if kind == "import":
            if isinstance(getattr(sys.modules.get(source), source_name, None), types.ModuleType):
                return set()  # a module: its attributes are followed where they are read
            return origins(source, source_name, seen)
        files = {module.__file__}
        for root, attribute in source:
            value = vars(module).get(root)
            if isinstance(value, types.ModuleType):
                if value.__name__.startswith("mjcsd") and attribute is not None:
                    files |= origins(value.__name__, attribute, seen)
            elif root in statements_of(module_name):
                files |= origins(module_name, root, seen)
        return files


    def code_objects(code):
        yield code
        for constant in code.co_consts:
            if isinstance(constant, types.CodeType):
                yield from code_objects(constant)


    def compiled_in(function):
        """The package's files whose kernels, intrinsics or constants numba compiles into `function`."""
        files, seen, stack = set(), set(), [function]
        while stack:
            function = stack.pop()
            if function in seen:
                continue
            seen.add(function)
            files.add(function.__code__.co_filename)
            names = {name for code in code_objects(function.__code__) for name in code.co_names}
            module_name = function.__globals__.get("__name__")
            values = [(function.__globals__[name], module_name, name) for name in names if name in function.__globals__]
            values += [(cell.cell_contents, None, None) for cell in function.__closure__ or ()]
            modules = set()
            for value, owner, name in values:  # (grows while it runs: a module's attributes)
                if isinstance(value, types.ModuleType):
                    if value.__name__.startswith("mjcsd.") and value.__name__ not in modules:
                        modules.add(value.__name__)
                        values += [(getattr(value, attribute), value.__name__, attribute) for attribute in names
                                   if hasattr(value, attribute)]
                elif isinstance(value, Dispatcher):
                    stack.append(value.py_func)
                elif isinstance(value, types.FunctionType):  # a plain function: numba compiles it too
                    if in_package(value.__code__.co_filename):
                        stack.append(value)
                elif type(value).__name__ == "_Intrinsic":
                    files.add(inspect.getfile(value._defn))
                elif isinstance(value, (bool, int, float, complex, str, bytes, tuple, np.ndarray, np.generic)):
                    if owner is not None and owner.startswith("mjcsd"):
                        files |= origins(owner, name)
        return {str(Path(path).resolve()) for path in files if in_package(path)}


    kernels, needs, gaps, dispatcher_cells = 0, {}, {}, []
    for kernel in [value for value in gc.get_objects() if isinstance(value, Dispatcher)]:
        function = kernel.py_func
        own = str(Path(function.__code__.co_filename).resolve())
        if not in_package(own) or type(kernel._cache).__name__ == "NullCache":
            continue
        kernels += 1
        key = f"{function.__module__}.{function.__name__}"
        needed = compiled_in(function) - {own}
        needs[key] = sorted(set(needs.get(key, [])) | {relative(path) for path in needed})
        cells = [cell.cell_contents for cell in function.__closure__ or ()]
        if any(isinstance(cell, Dispatcher) for cell in cells):
            dispatcher_cells.append(key)  # (pickled with a fresh uuid: a key no later process finds)
        covered = set().union(*(covers[cell] for cell in cells if isinstance(cell, str) and cell in covers))
        missing = needed - covered
        if missing:
            gaps[key] = sorted(relative(path) for path in missing)
    print(json.dumps({"kernels": kernels, "needs": needs, "gaps": gaps, "dispatcher_cells": dispatcher_cells}))
''')


def _scan() -> dict:
    result = subprocess.run([sys.executable, "-c", SCAN], cwd=ROOT, check=True, capture_output=True, text=True)
    return json.loads(result.stdout.strip().splitlines()[-1])


def test_every_cached_kernel_closes_over_the_digest_of_every_file_it_compiles_in():
    """The scan (module docstring) finds no cached kernel that compiles in a file its closure's
    digests do not cover, and none that closes over a kernel (numba pickles a dispatcher with a
    fresh id: a cache key that no later process would find)."""
    scan = _scan()
    assert scan["gaps"] == {}, "\n".join(f"{kernel} -> {', '.join(files)}" for kernel, files in scan["gaps"].items())
    assert scan["dispatcher_cells"] == []
    # ... and the scan sees what it must: every module's cached kernels and their callees' files
    needs = scan["needs"]
    assert scan["kernels"] > 100
    assert "mjcsd/systems/quadrotor_faults.py" in needs["mjcsd.flight.plant_step.ramp_gears"]
    assert "mjcsd/systems/blade_loads.py" in needs["mjcsd.flight.plant_step._apply_damage"]
    assert {"mjcsd/control/indi_numerics.py", "mjcsd/maths/rotations.py", "mjcsd/systems/quadrotor_faults.py",
            "mjcsd/maths/dshot.py", "mjcsd/flight/plant_step.py"} <= set(needs["mjcsd.flight.kernel.run_flight"])
    assert {"mjcsd/systems/sensing.py", "mjcsd/maths/filters.py", "mjcsd/flight/real_craft.py"} <= set(
        needs["mjcsd.flight.kernel.run_real_craft_flight"])
    assert needs["mjcsd.logs._blackbox_kernel.decode_frames"] == []  # (one file on purpose)


def _copy_with_warm_cache(destination: Path) -> None:
    """The package copied to `destination` / "mjcsd" with the numba cache files of its kernels as
    they are now (in-tree beside the sources, or under NUMBA_CACHE_DIR), placed where numba looks
    for the copy's with NUMBA_CACHE_DIR unset: its __pycache__ folders.  numba's source stamp is
    a hash of the file's text, so the copy's kernels load them."""
    import os
    import shutil

    from numba.core.caching import _CacheLocator

    import mjcsd

    package = Path(mjcsd.__file__).parent  # (as imported: numba names the cache folders by this path)
    shutil.copytree(package, destination / "mjcsd", ignore=shutil.ignore_patterns("__pycache__"))
    cache_dir = os.environ.get("NUMBA_CACHE_DIR")
    for folder in [package, *(path for path in package.rglob("*") if path.is_dir() and path.name != "__pycache__")]:
        source = (Path(cache_dir) / _CacheLocator.get_suitable_cache_subpath(str(folder / "x.py")) if cache_dir
                  else folder / "__pycache__")
        target = destination / "mjcsd" / folder.relative_to(package) / "__pycache__"
        for entry in (source.glob("*.nb[ic]") if source.is_dir() else ()):
            target.mkdir(exist_ok=True)
            shutil.copy2(entry, target / entry.name)


def test_a_change_to_the_fault_ramp_reaches_the_compiled_flight(tmp_path):
    """The defect this file's scan closes, end to end: on a copy of the package with a warm cache,
    `ramped_effectiveness` (`mjcsd.systems.quadrotor_faults`, which `plant_step.ramp_gears`
    compiles in, two calls below `run_flight`) is changed; in the next process the compiled flight
    is the changed Python path's (before the fix it stayed the old flight: `ramp_gears` and
    `start_plant_step`, keyed on plant_step.py, kept their old copy and the recompiled loop linked
    it in)."""
    import os

    import numpy as np

    from mjcsd.flight import fly_compiled
    from mjcsd.tasks.quadrotor import FlightConfig

    options = dict(trajectory="hover", loss_of_effectiveness=0.6, fault_start_s=0.1, fault_ramp_s=0.3,
                   duration_s=0.5)
    fly_compiled(FlightConfig(**options), 0)  # the kernels compiled (or loaded) here, so their cache is warm
    _copy_with_warm_cache(tmp_path)
    script = textwrap.dedent(f"""
        import json
        import numpy as np
        from mjcsd.flight import fly_compiled, kernel
        from mjcsd.studies.quadrotor.run import build_flight, fly_built
        from mjcsd.tasks.quadrotor import FlightConfig
        config = FlightConfig(**{options!r})
        compiled = fly_compiled(config, 0)
        python = fly_built(build_flight(config), 0)
        stats = kernel.run_flight.stats
        print(json.dumps({{
            "position": compiled.log["position_ned"].tolist(), "speeds": compiled.log["rotor_speeds"].tolist(),
            "same": bool(np.array_equal(compiled.log["position_ned"], python.log["position_ned"])
                         and np.array_equal(compiled.log["rotor_speeds"], python.log["rotor_speeds"])),
            "hits": sum(stats.cache_hits.values()), "misses": sum(stats.cache_misses.values())}}))
    """)
    run = script_runner(tmp_path, script)

    before = run()
    assert before["same"] and (before["hits"], before["misses"]) == (1, 0)  # the copy's cache is warm
    faults = tmp_path / "mjcsd" / "systems" / "quadrotor_faults.py"
    text = faults.read_text()
    assert text.count("    return 1.0 + s * (effectiveness - 1.0)\n") == 1
    faults.write_text(text.replace("    return 1.0 + s * (effectiveness - 1.0)\n",
                                   "    return 1.0 + s * s * (effectiveness - 1.0)\n"))  # a quadratic ramp
    after = run()
    assert after["misses"] == 1  # the loop recompiled ...
    assert after["same"]  # ... with the changed ramp: the compiled flight is the changed Python path's
    assert not np.array_equal(after["speeds"], before["speeds"])  # ... which the change did change
