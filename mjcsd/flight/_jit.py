"""numba, when it is there: `njit` for the flight kernels and MuJoCo's `mj_step` callable from them.

Without numba (or where it cannot load), `njit` returns the function unchanged, so every kernel
still runs, as plain (slow) Python on the same arrays, and `NUMBA_AVAILABLE` is False;
`mjcsd.flight.fly_compiled` then refuses with a one-line message naming the reference path
(`mjcsd.studies.quadrotor.run.fly_built`), and nothing else in the package changes behaviour.

MuJoCo's `mj_step` for compiled code is bound in `mjcsd.flight._mujoco` (imported by the flight
kernels only, so that this shim, which the sensing kernels import, does not load MuJoCo).
"""

from __future__ import annotations

# numba or its absence, and `njit`, written once at the bottom layer (re-exported here for the
# flight kernels).
from mjcsd.maths._jit import NUMBA_AVAILABLE, NUMBA_ERROR, njit, numba  # noqa: F401


def stage(function):
    """A chain's stage of the flight loop, called every step (`mjcsd.flight.kernel`, "One loop"):
    ``numba.njit(_nrt=False)``, compiled without numba's reference counts, or the function itself
    without numba.  A stage allocates nothing (its working arrays come from the chain's start
    stage) and only borrows the loop's arrays, which the loop holds for the whole flight; with
    counts, a stage's call pays an atomic increment and decrement per array argument (the real
    chain's every physics step: measured +5 to +10 % CPU per flight), without them it costs what
    the same code written in the loop costs.

    Not cached on its own: a stage is compiled only inside its chain's loop, whose cache entry
    holds its machine code and whose closure's digest covers every file the stage compiles in.
    Cached on its own, keyed on its own file only, a stage would keep its old copy of the plant
    step's and the sensing kernels' code when their files change, and a loop compiled anew would
    link that copy in (`mjcsd.flight.kernel`, "Caching")."""
    if not NUMBA_AVAILABLE:
        return function
    return numba.njit(_nrt=False)(function)


def loop_part(function):
    """A kernel compiled only inside a chain's loop, with numba's reference counts (a chain's start
    stage, which allocates the working arrays; a stage's helper): ``numba.njit``, not cached on its
    own for `stage`'s reason, or the function itself without numba."""
    if not NUMBA_AVAILABLE:
        return function
    return numba.njit(function)


def compiled_loop_unavailable() -> str:
    """Why the compiled flight loop cannot run here ('' when it can)."""
    if not NUMBA_AVAILABLE:
        return f"numba could not be imported ({NUMBA_ERROR})"
    from mjcsd.flight import _mujoco

    if _mujoco.mj_step is None:
        return f"MuJoCo's mj_step could not be bound for numba ({_mujoco.MJ_STEP_ERROR})"
    return ""
