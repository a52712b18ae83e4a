"""The compiled quadrotor flight loop (physics, sensing, INDI, failure checks and logging in one
numba kernel that calls MuJoCo's `mj_step`).

`fly_compiled(config, seed, ...)` flies one `mjcsd.studies.quadrotor.FlightConfig` and returns
the same `mjcsd.episode.EpisodeRecord` as the Python path (`mjcsd.studies.quadrotor.fly_built`),
which stays the reference the tests compare it with.  The package imports lazily: the kernels'
modules (`paper_sensing`) are light, and importing `mjcsd.flight` does not compile anything.
"""

from __future__ import annotations

from mjcsd.flight._jit import NUMBA_AVAILABLE, compiled_loop_unavailable

__all__ = ["NUMBA_AVAILABLE", "compiled_loop_unavailable", "fly_compiled", "CompiledLoopUnavailable"]


def __getattr__(name):
    if name in ("fly_compiled", "CompiledLoopUnavailable"):
        from mjcsd.flight import loop

        return getattr(loop, name)
    raise AttributeError(f"module 'mjcsd.flight' has no attribute {name!r}")
