"""Flyaway study: why does a cut-blade craft fly away?  Section IV's flights on the real chain and TU
Delft's 3-inch airframe, each firmware path from the vibration to the position switched on and off.

Grid (defaults): 8 chain variants x hover and the 2 m / 2.5 m/s lemniscate x LOE 0, 14.6, 21.5 % by a
cut blade on rotor 3 x 10 flights of 20 s.  Writes DIR/table.csv, DIR/runs.csv, DIR/report.md,
DIR/findings.json, DIR/rates.png, DIR/mechanism.png, a video of the flight with the largest climb under
renders/, and the resumable store in DIR.
Example: `python experiments/quad_flyaway.py --jobs 2 --out results/quad_flyaway`.
"""

if __name__ == "__main__":  # first, before the heavy imports: a Ctrl-C while importing is one line, exit 130
    import _interrupt

    _interrupt.install()

from mjcsd.cli import exit_on_interrupt  # noqa: E402
from mjcsd.cli.flyaway import main  # noqa: E402

if __name__ == "__main__":
    exit_on_interrupt(main)()
