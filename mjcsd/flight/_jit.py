"""numba, when it is there: `njit` for the flight kernels and MuJoCo's `mj_step` callable from them.

Without numba (or where it cannot load), `njit` returns the function unchanged, so every kernel
still runs, as plain (slow) Python on the same arrays, and `NUMBA_AVAILABLE` is False;
`mjcsd.flight.fly_compiled` then refuses with a one-line message naming the reference path
(`mjcsd.studies.quadrotor.fly_built`), and nothing else in the package changes behaviour.

`mj_step(model_address, data_address)` is MuJoCo's C function, declared to numba as an external
symbol: ``llvmlite.binding.load_library_permanently`` makes the process's LLVM linker resolve
``mj_step`` in the libmujoco the Python bindings loaded, so a compiled loop calls it directly
(no Python in between) and, since the call is by symbol name rather than through a ctypes
pointer baked into the code, the kernels can be cached on disk (``cache=True``).  The two
arguments are the ``_address`` of a `mujoco.MjModel` and a `mujoco.MjData` (pointers, passed as
unsigned machine integers: the same registers on x86-64 and aarch64).
"""

from __future__ import annotations

import glob
import os

try:  # numba is a dependency, but a broken or missing install must not break the package
    import numba
    from numba import types as _types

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


def _mujoco_library() -> str:
    import mujoco

    folder = os.path.dirname(mujoco.__file__)
    candidates = sorted(glob.glob(os.path.join(folder, f"libmujoco.so.{mujoco.__version__}"))
                        + glob.glob(os.path.join(folder, "libmujoco.so*"))
                        + glob.glob(os.path.join(folder, "libmujoco*.dylib"))
                        + glob.glob(os.path.join(folder, "mujoco.dll")))
    if not candidates:
        raise ImportError(f"no MuJoCo shared library next to {mujoco.__file__}")
    return candidates[0]


MJ_STEP_ERROR = ""
if NUMBA_AVAILABLE:
    try:
        import llvmlite.binding as _llvm

        _llvm.load_library_permanently(_mujoco_library())
        mj_step = _types.ExternalFunction("mj_step", _types.void(_types.uintp, _types.uintp))
    except Exception as error:  # pragma: no cover - a MuJoCo install without its shared library
        mj_step = None
        MJ_STEP_ERROR = f"{type(error).__name__}: {error}"
else:  # pragma: no cover
    mj_step = None
    MJ_STEP_ERROR = "numba is not available"


def compiled_loop_unavailable() -> str:
    """Why the compiled flight loop cannot run here ('' when it can)."""
    if not NUMBA_AVAILABLE:
        return f"numba could not be imported ({NUMBA_ERROR})"
    if mj_step is None:
        return f"MuJoCo's mj_step could not be bound for numba ({MJ_STEP_ERROR})"
    return ""
