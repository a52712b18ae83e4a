"""Real-craft study: the paper's Section IV flights on the paper's simulation chain and on the real
flight controller's chain, with a cut blade's damage terms one at a time and together.

Grid (defaults): hover and the 2 m / 2.5 m/s lemniscate x LOE 0, 14.6, 21.5 % on the aft-left rotor
x chain (paper, indiflight-3inch) x damage (none, mass, aero, harmonics, ripple, all) x 5 flights.
Writes DIR/table.csv, DIR/runs.csv, DIR/report.md (the three answers), DIR/ac1_vs_loe.png,
DIR/spectra.png, videos of the worst flights under renders/, and the resumable store in DIR.
Example: `python experiments/quad_real_craft.py --jobs 2 --out results/quad_real_craft`.
"""

if __name__ == "__main__":  # first, before the heavy imports: a Ctrl-C while importing is one line, exit 130
    import _interrupt

    _interrupt.install()

from mjcsd.cli import exit_on_interrupt  # noqa: E402
from mjcsd.cli.real_craft import main  # noqa: E402

if __name__ == "__main__":
    exit_on_interrupt(main)()
