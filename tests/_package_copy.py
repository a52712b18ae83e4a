"""A script run in a fresh interpreter against a copy of the mjcsd package: the tests that edit a
kernel's source in the copy (with a warm numba cache) and check that the compiled code follows."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Callable


def script_runner(folder: Path, script: str) -> Callable[[], dict]:
    """A function that runs `script` with ``python -c`` in `folder` (the copy, first on the path;
    numba's cache beside the sources: ``NUMBA_CACHE_DIR`` unset) and returns its last line of
    output as JSON."""
    env = dict(os.environ, PYTHONPATH=str(folder))
    env.pop("NUMBA_CACHE_DIR", None)

    def run() -> dict:
        result = subprocess.run([sys.executable, "-c", script], env=env, cwd=folder, check=True,
                                capture_output=True, text=True)
        return json.loads(result.stdout.strip().splitlines()[-1])

    return run
