"""numba, when it is there: `njit` for the package's compiled kernels (plain loops on arrays).

Without numba (or where it cannot load), `njit` returns the function unchanged, so every kernel
still runs, as plain (slow) Python on the same arrays, and `NUMBA_AVAILABLE` is False.  It lives
at the bottom layer so that any kernel (the DShot encoding, the flight loop's stages) can use it
without importing the layers above; `mjcsd.flight._jit` adds what the flight loop needs on top.

`source_digest(*modules)` is the SHA-256 of modules' source files, for the kernels that must close
over it: numba keys a cached kernel on its own file only, so a cached kernel that calls another
file's kernel (or reads another file's constants) keeps its old copy of them when that file changes,
unless the digest of that file is part of its cache key (`mjcsd.control.indi_kernel`, "Caching").
"""

from __future__ import annotations

import hashlib
from pathlib import Path

try:  # numba is a dependency, but a broken or missing install must not break the package
    import numba

    NUMBA_AVAILABLE = True
    NUMBA_ERROR = ""
except Exception as error:  # pragma: no cover - exercised only without numba
    numba = None
    NUMBA_AVAILABLE = False
    NUMBA_ERROR = f"{type(error).__name__}: {error}"


def njit(function):
    """``numba.njit(cache=True)`` (no fastmath), or the function itself without numba."""
    if not NUMBA_AVAILABLE:
        return function
    return numba.njit(cache=True)(function)


def source_digest(*modules) -> str:
    """SHA-256 over the source files of `modules`, in order (the module docstring)."""
    hasher = hashlib.sha256()
    for module in modules:
        hasher.update(Path(module.__file__).read_bytes())
    return hasher.hexdigest()
