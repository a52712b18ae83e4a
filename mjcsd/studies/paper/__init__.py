"""The paper reproduced in one sweep: every study of the paper (Table I, the LOE study, the rotor
limit, the cart-pole variants, the vibration study) and the full factorial over the open choices,
run as one resumable `mjcsd.sweep.run_sweep` call into one store, then one report.

A package in the shape every study has: `config` (the parts, `PaperOptions`, and the codec that
tags each part's run specs with the run function they need), `run` (`run_paper_spec`, the one
dispatcher a sweep worker runs: no pandas, no matplotlib), `analysis` (each part's table from the
studies' own table code, the scatter over seeds, the report's Markdown, with its summary in
`summary` and its settings in `settings`) and `study` (`run_paper`, the whole as one call).
`factorial` (the combinations of the open choices) and `claims` (the paper's claims evaluated on
the tables) complete it.  The command line is
`mjcsd.cli.paper`; the script `experiments/reproduce_paper.py`.  Each name is imported from the
module that defines it; the package itself imports none of its modules.

Why one sweep and not five scripts: one progress bar with an ETA for the whole, one store that a
kill and a rerun resume, and runs that two parts need (Table I is the variants' "paper" row and
one column of the factorial) are run once.  A run's spec is the study's own spec with one
parameter added, ``run_kind`` (which run function: cartpole, flight or vibration), under the
condition name ``<kind>/<readable name>/<digest of the kind and parameters>``, so identical runs
of two parts share one record and different ones never collide (`config.wrap_spec`).
"""
