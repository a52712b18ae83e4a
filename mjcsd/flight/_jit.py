"""numba, when it is there: `njit` for the flight kernels and MuJoCo's `mj_step` callable from them.

Without numba (or where it cannot load), `njit` returns the function unchanged, so every kernel
still runs, as plain (slow) Python on the same arrays, and `NUMBA_AVAILABLE` is False;
`mjcsd.flight.fly_compiled` then refuses with a one-line message naming the reference path
(`mjcsd.studies.quadrotor.fly_built`), and nothing else in the package changes behaviour.

MuJoCo's `mj_step` for compiled code is bound in `mjcsd.flight._mujoco` (imported by the flight
kernels only, so that this shim, which the sensing kernels import, does not load MuJoCo).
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


def compiled_loop_unavailable() -> str:
    """Why the compiled flight loop cannot run here ('' when it can)."""
    if not NUMBA_AVAILABLE:
        return f"numba could not be imported ({NUMBA_ERROR})"
    from mjcsd.flight import _mujoco

    if _mujoco.mj_step is None:
        return f"MuJoCo's mj_step could not be bound for numba ({_mujoco.MJ_STEP_ERROR})"
    return ""
