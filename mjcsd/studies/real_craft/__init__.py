"""The real-craft study: can a damaged blade's vibration explain why the paper's real quadrotor
was less resilient than its simulation?

The paper's real 3-inch craft (Section IV), flown by Indiflight with cut propellers, showed
higher AC1 and flyaways in the 2 m / 2.5 m/s lemniscate at 21.5 % LOE, which its simulation
(Section III-B) did not; the paper blames the damaged blades' unmodelled vibration.  This study
flies the Section IV conditions on both signal chains (the paper's simulated chain and the real
flight controller's) with the cut blade's damage terms one at a time and together, and answers,
with numbers, how much the chain alone explains, which damage term raises AC1 or causes loss of
control, and whether the paper's hover finding holds.

Layout: `config` (conditions and the grid), `run` (one flight -> its summary; what a sweep
worker imports: no pandas, no matplotlib), `analysis` (table, report), `study` (the whole study as one
call with typed options, `RealCraftStudy`); the command line is `mjcsd.cli.real_craft`.  Each
name is imported from the module that defines it; the package itself imports none of its modules.
"""
