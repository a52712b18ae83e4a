"""The early-warning study: does the indicator warn of a loss of control in time, how often does it
cry wolf on a healthy flight, and can acting on its alarm prevent the loss?

Faults that grow during a run (a ramp and a step of one rotor's loss of effectiveness on the
quadrotor) approach instability and may cross it; healthy runs set each score's alarm threshold
for a target false-alarm rate; the analysis measures detection rate, lead time, false alarms per
flight-hour and the ROC of AC1 against the classic critical-slowing-down indicators and what a
flight controller already knows (saturation, tracking error); a safe mode that slows the
reference on alarm is flown against the same faults without it.

Layout (the shape of `mjcsd.studies.protocol`): `config` (runs and their codec), `scores` (the
causal score series), `run` (one run -> summary and score series; what a sweep worker imports:
no pandas, no matplotlib), `analysis` (thresholds, skill, ROC), `report` (its Markdown) and `study`
(`EarlyWarningStudy`, `run_study`); the command line is `mjcsd.cli.early_warning`.  Each name is
imported from the module that defines it; the package itself imports none of its modules.
"""
