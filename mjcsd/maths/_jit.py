"""numba, when it is there: `njit` for the package's compiled kernels (plain loops on arrays).

Without numba (or where it cannot load), `njit` returns the function unchanged, so every kernel
still runs, as plain (slow) Python on the same arrays, and `NUMBA_AVAILABLE` is False.  It lives
at the bottom layer so that any kernel (the DShot encoding, the flight loop's stages) can use it
without importing the layers above; `mjcsd.flight._jit` adds what the flight loop needs on top.
"""

from __future__ import annotations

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
