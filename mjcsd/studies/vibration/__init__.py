"""The blade-vibration study: does the unmodeled shaking of a damaged propeller change the
resilience indicator and the loss-of-control rate of the quadrotor at the same loss of effectiveness?

A package in the shape every study has: `config` (the grid's constants, `VibrationCondition`,
the specs), `run` (one flight, and `run_vibration_spec`, what a sweep worker runs: no pandas,
no matplotlib), `analysis` (the table and the Markdown summary) and `study` (the whole study as
one call with typed options, `VibrationStudy`).  The command line is `mjcsd.cli.vibration`.
Each name is imported from the module that defines it; the package itself imports none of its
modules.

The paper (Section IV) found the real damaged quadrotor less resilient than its simulation
"due to the vibrations that emanate from the damaged blades, which are unmodeled in the
simulator".  This study flies the simulated quadrotor with one damaged rotor over a grid of
loss of effectiveness (LOE) x blade-imbalance scale x trajectory x gyro anti-alias filter (on
or off) x seeds, and tabulates, per condition, the loss-of-control rate and the median AC1 of
every rotor's measured speed (D = 3, W = 24, the paper's Section III-B-3 indicator).

It composes the quadrotor study's pieces rather than forking them: a `VibrationCondition`
fills in a `FlightConfig` whose plant options are the blade imbalance (a `BladeImbalance` on
the damaged rotor), the gyro filter and the physics rate; `build_flight` builds the flight
(plant, INDI controller, task) and `fly_built` flies it through the Python path (`fly_vibration`);
the study itself flies every condition through the compiled loop (`fly_condition`,
`mjcsd.flight.fly_compiled`), which gives the same record.  Choices, stated once:

- The imbalance scale multiplies the plant's documented default imbalance mass m_u (20 mg at
  r_u = 35 mm, `BladeImbalance`); scale 0 is no imbalance at all (``vibration=None``).
- Every flight of the study, scale 0 included, steps the physics at `PHYSICS_RATE_HZ` = 4 kHz
  (`PHYSICS_RATE_WITH_VIBRATION_HZ`), so that "with" and "without vibration" differ by the
  imbalance force only, not by the integration step (the plain sweep's 250 Hz step differs
  from 4 kHz by ~0.2 mm over 3 s; a test checks that at 250 Hz with no imbalance and no filter
  a study flight is bit-identical to the quadrotor study's own).
- The imbalance turns on with the LOE (the plant starts both at `fault_start_s`, here 0: the
  blade is cut before take-off, as in the paper's flights).
- Trajectories: "hover"; "lemniscate_flight", the paper's real flights (Section IV:
  lemniscate of Gerono of amplitude 2 m at 2.5 m/s, read as the peak speed like the quadrotor
  study's lemniscate); and the simulation study's "lemniscate" (5 m at 5 m/s) and "spiral".
- The table's median AC1 per rotor is the median, over the runs that kept control, of each
  run's median AC1 (as the LOE sweep's table); ``loc_pct`` is over the runs that did not
  diverge.
"""
