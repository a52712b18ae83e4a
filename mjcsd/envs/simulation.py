"""The control period both simulations share (`CartPoleSimulation`, `QuadrotorSimulation`).

`advance_plant` is `mjcsd.episode.run_episode`'s step in the environments' terms: the
command for the agent's action, the plant stepped with it, a divergence (a non-finite command,
a `NumericalDivergence` or `FloatingPointError`, the plant's numerics failing) recorded as the
episode's end, and otherwise the indicator pushed and the next observation sensed.  What each
task then checks (the pole's escape, the quadrotor's loss-of-control limits) stays with it.
"""

from __future__ import annotations

from collections.abc import Callable

from mjcsd.episode import DIVERGED, NumericalDivergence


def advance_plant(simulation, action, command_finite: Callable[[object], bool]) -> float | None:
    """One control period of `simulation` with `action` (already clipped and checked).

    `simulation` provides ``plant``, ``steps``, ``time``, ``control_dt``, ``command(action)``,
    ``indicators`` and ``_sense_plant()`` (the next
    observation: ``_seen = _sense(plant.observe())``, or its lazy equivalent); `command_finite(command)` says whether a command may go to the
    plant.  Advances ``steps`` and ``time``; returns the new time, or None where the step
    diverged (``outcome`` is then DIVERGED, with ``failure_reason`` and ``failure_time_s``).
    """
    plant = simulation.plant
    t_next = (simulation.steps + 1) * simulation.control_dt
    try:
        command = simulation.command(action)
        if not command_finite(command):
            raise NumericalDivergence(f"controller returned a non-finite command at t={simulation.time:.3f} s")
        plant.step(command)
    except (NumericalDivergence, FloatingPointError) as error:
        divergence = str(error) or type(error).__name__
    else:
        divergence = None if plant.numerics_ok() else "plant numerics failed (NaN or simulator warning)"
    simulation.steps += 1
    simulation.time = t_next
    if divergence is not None:
        simulation.outcome, simulation.failure_reason, simulation.failure_time_s = DIVERGED, divergence, t_next
        return None
    simulation.last_command = command
    simulation.indicators.push(plant.monitored(), t_next)
    simulation._sense_plant()
    return t_next
