"""The quadrotor loss-of-control studies (paper Section III-B): task, flights, LOE sweep, table.

A package in the shape every study has: `config` (the conditions, `FlightConfig`, and their
codec to the sweep's `RunSpec`), `run` (one flight, and `run_flight_spec`, what a sweep worker
runs: no pandas, no matplotlib), `analysis` (tables and Markdown), `outputs` (files, figures,
videos) and `sweep` (the LOE sweep as one call with typed options, `LoeSweep`).  The command
lines are `mjcsd.cli.quadrotor`; the task, its criteria and `FlightConfig` are
`mjcsd.tasks.quadrotor`.  Each name is imported from the module that defines it (``from
mjcsd.studies.quadrotor.run import fly``); the package itself imports none of its modules.

This module is the glue between the MuJoCo quadrotor (`mjcsd.systems.quadrotor`), the cascaded
INDI flight controller (`mjcsd.control.indi`), the reference trajectories (`mjcsd.trajectories`)
and the shared closed-loop loop (`mjcsd.episode.run_episode`); the scripts in `experiments/`
only parse flags (`mjcsd.cli.quadrotor`) and call it.  A flight ends in one of three outcomes: ``"tracked"`` (the
nominal outcome), ``"loss_of_control"`` (the paper's criteria, `QuadrotorTask`) or
``"diverged"`` (the simulation's numerics failed; counted apart, never as a loss of control).

Choices the paper leaves open, stated here once:

- LOE is given as the fraction of thrust lost, ``loss_of_effectiveness`` = 1 - lambda (so
  ``--loe 0.2`` is lambda = 0.8, eq. loe); it scales one rotor's kappa only (eq. loe; nu is left alone), from
  `fault_start_s` on (default 0: the paper's LOE is a fixed condition of the flight).
- Flights are `DEFAULT_DURATION_S` = 20 s long: the paper gives no length; 20 s holds the 3 s
  ramp-in and two periods of the lemniscate (8.9 s with the peak-speed reading) and three turns
  of the spiral (4.7 s each).  Outcomes depend on it, because a weakened rotor's yaw-torque
  deficit spins the craft up over time (the yaw torque the weak rotor can no longer balance
  accumulates into yaw rate), so it is a flag everywhere.
- "Position error" is the distance between the true position and the reference position at the
  same instant.  The attitude criterion uses the ZYX Euler angles: with pitch in [-90, 90] deg,
  "|roll| > 90 or |pitch| > 90 deg" is the same as the body z axis pointing above the horizon
  (tilt > 90 deg), since the body z axis' down component is cos(pitch) cos(roll).
- Median AC1 of a flight is per rotor, over the finite part of its AC1 trace (after the warm-up
  of D - 1 + W - 1 samples, up to the end of the flight or its loss of control).  The sweep
  table's ``median_ac1`` is the damaged rotor's: the median, over the runs that kept control,
  of the per-run medians (as the cart-pole table counts only runs that did not escape);
  ``median_ac1_rotor1..4`` are the same for every rotor and ``median_ac1_with_loc`` takes in
  every run that did not diverge.
- Not a choice but the paper's setting: the monitored rotor speeds are measured exactly by
  default, as in the paper's simulation (Section III-B-2 adds noise to attitude, velocity and
  body rates only).  `esc_telemetry=True` (``--esc-telemetry``) measures them through the
  plant's ESC telemetry model instead (DShot period quantisation and jitter,
  `mjcsd.parameters.quadrotor.EscTelemetry`), the reading a real craft has; its noise grows
  as omega^2, so it lowers the AC1 of a fast-spinning (damaged) rotor most.  Every summary and
  table records the setting (``esc_telemetry``).  Sweep stores keep the encoding of before
  the default changed (`config._flight_params`), so their runs resume, and the condition
  names of exact runs still end in ``_exact``.
"""
