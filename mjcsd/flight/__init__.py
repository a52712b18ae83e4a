"""The compiled quadrotor flight loop (physics, sensing, INDI, failure checks and logging in one
numba kernel that calls MuJoCo's `mj_step`).

`fly_compiled(config, seed, ...)` flies one `mjcsd.tasks.quadrotor.FlightConfig` and returns
the same `mjcsd.episode.EpisodeRecord` as the Python path (`mjcsd.studies.quadrotor.run.fly_built`),
which stays the reference the tests compare it with; with ``chain=IndiflightProfile(...)`` it
flies the real craft's signal chain instead (`mjcsd.flight.real_craft`).  `flight_model` gives
the MuJoCo model a flight flies, for rendering its record.  With ``monitor=FlightMonitor(...)``
the loop streams the resilience indicator of the monitored rotor speeds and an alarm rule at
every monitored sample, and with ``safe_mode=SafeMode(...)`` the reference slows down along its
path after the alarm (`mjcsd.flight.monitor`), on either chain.

Modules: `_jit` (numba or its absence, `mj_step` for compiled code), `paper_sensing` (the ESC
telemetry and attitude kernels), `monitor` (the in-flight monitor, the alarm and the safe mode's
reference), `kernel` (the loop skeleton, and the paper chain's stages and loop), `real_craft`
(the real chain's stages and loop), `loop`
(`fly_compiled`: inputs in, record out).  The package imports lazily: the kernels'
modules (`paper_sensing`) are light, and importing `mjcsd.flight` does not compile anything.
"""

from __future__ import annotations

from mjcsd.flight._jit import NUMBA_AVAILABLE, compiled_loop_unavailable

__all__ = ["NUMBA_AVAILABLE", "compiled_loop_unavailable", "fly_compiled", "flight_model", "CompiledLoopUnavailable",
           "FlightMonitor", "SafeMode"]


def __getattr__(name):
    if name in ("fly_compiled", "flight_model", "CompiledLoopUnavailable"):
        from mjcsd.flight import loop

        return getattr(loop, name)
    if name in ("FlightMonitor", "SafeMode"):
        from mjcsd.flight import monitor

        return getattr(monitor, name)
    raise AttributeError(f"module 'mjcsd.flight' has no attribute {name!r}")
