"""The cart-pole studies of the paper's Section III-A: the conditions of Table I, one run, the table.

A package in the shape every study has: `config` (the paper's constants and Table I,
`Condition`, `Variant`, the flags' ranges, and their codec to the sweep's `RunSpec`), `run` (one
episode, and `run_spec`, what a sweep worker runs: no pandas, no matplotlib), `analysis` (tables
and Markdown, the paper's conclusions) and `study` (`CartPoleStudy`, `run_study`,
`run_variants`, `render_video`).  The command-line pieces are `mjcsd.cli.cartpole`.  Each name
is imported from the module that defines it (``from mjcsd.studies.cartpole.study import
run_study``); the package itself imports none of its modules.

This is the glue between the MuJoCo cart-pole (`mjcsd.systems.cartpole`), the NMPC
(`mjcsd.control.nmpc`) and the shared loop (`mjcsd.episode.run_episode`, which the runs take
through its compiled equal, `mjcsd.cartpole_loop.run_compiled_episode`); the scripts in
`experiments/` only parse flags and call `run_study`.  Two experiments make Table I:
Section III-A-3 raises the destabilising amplifier d at M = 2 kg from z0 = [0.1, 0, 0, 0];
Section III-A-4 lightens the cart at d = 1 from the upright (z0 = 0), once without the actuator
lag, and adds the noise-free M = 0.1 kg stabilisation baseline of the paper's figure 3.
A run ends "stable", "escaped" (|theta| >= 90 deg, Table I footnote) or "diverged" (numerics).

Choices the paper leaves open, stated once here:

- Episodes last `DEFAULT_DURATION_S` = 10 s (the paper gives no length; a flag); the NMPC acts
  every second 100 Hz step.
- MAE in theta of a run is the mean of |theta| (true, not measured) over the run's samples, up to
  the end or up to the escape (``mae_theta_rad``): by default our episodes stop at |theta| =
  90 deg, so an escaped run's MAE is at most pi/2 and is not comparable with the paper's escaped
  rows (0.5-2.8 rad), which evidently kept averaging while the pole lay fallen.
  ``continue_after_escape`` (``--continue-after-escape``) simulates an escaped pole on to the end
  of the episode (free to swing: no contacts, unlimited hinge; the NMPC keeps acting) and gives
  ``mae_theta_episode_rad``, the mean |theta| over the whole episode, the paper's reading; the
  escape and its time, and every number taken to the escape, are unchanged by it.  theta is the
  hinge angle, not wrapped (a pole that goes round adds 2 pi a turn; the paper does not say);
  ``mae_theta_episode_wrapped_rad`` wraps it to [-pi, pi).  The table's MAEs are means over the
  runs that did not diverge (the whole-episode one NaN unless each of them reached the end).
- Median AC1 of a run is the median over the finite part of its AC1 trace (after the warm-up of
  D - 1 + W - 1 samples); the table's median AC1 is the median of those per-run medians over the
  runs that neither escaped nor diverged (an escaped pole's AC1 reads the fall, not the
  resilience), NaN when every run escaped.
- The noise-free baseline (the paper's "states initialized outside the upright equilibrium")
  starts from each of `NOISE_FREE_INITIAL_STATES`, our choice; one run each (no noise, no seed).
- The variants the paper leaves open (`Variant`): the NMPC's initial guess and Q/P state order
  (`mjcsd.control.nmpc.NMPCConfig`), a measurement delay in 100 Hz samples (the plant's sensing)
  and the AC1 estimator (recomputed from the same runs, so it needs no new simulations).
"""
