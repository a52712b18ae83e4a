"""MuJoCo's `mj_step`, callable from numba-compiled code (imported by the flight kernels only).

`mj_step(model_address, data_address)` is MuJoCo's C function, declared to numba as an external
symbol: ``llvmlite.binding.load_library_permanently`` makes the process's LLVM linker resolve
``mj_step`` in the libmujoco the Python bindings loaded, so a compiled loop calls it directly
(no Python in between) and, since the call is by symbol name rather than through a ctypes
pointer baked into the code, the kernels can be cached on disk (``cache=True``).  The two
arguments are the ``_address`` of a `mujoco.MjModel` and a `mujoco.MjData` (pointers, passed as
unsigned machine integers: the same registers on x86-64 and aarch64).  `mj_step` is None (and
`MJ_STEP_ERROR` says why) where numba or the library is missing.
"""

from __future__ import annotations

import glob
import os

from mjcsd.flight._jit import NUMBA_AVAILABLE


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
mj_step = None
if NUMBA_AVAILABLE:
    try:
        import llvmlite.binding as _llvm
        from numba import types as _types

        _llvm.load_library_permanently(_mujoco_library())
        mj_step = _types.ExternalFunction("mj_step", _types.void(_types.uintp, _types.uintp))
    except Exception as error:  # pragma: no cover - a MuJoCo install without its shared library
        MJ_STEP_ERROR = f"{type(error).__name__}: {error}"
else:  # pragma: no cover
    MJ_STEP_ERROR = "numba is not available"
