"""Blade-vibration study: the damaged quadrotor flown with and without its cut blade's rotating imbalance.

Grid: LOE (default the paper's real flights, 0, 14.6, 21.5 %) x imbalance scale (0, 0.5, 1, 2 x the
plant's default) x trajectory (hover and Section IV's 2 m / 2.5 m/s lemniscate) x gyro anti-alias
filter off/on x seeds.  Writes DIR/table.csv, DIR/summary.md, DIR/ac1_vs_imbalance.png and the
resumable per-run store in DIR.
Example: `python experiments/quad_vibration.py --jobs 2 --out results/quad_vibration`.
"""

if __name__ == "__main__":  # first, before the heavy imports: a Ctrl-C while importing is one line, exit 130
    import _interrupt

    _interrupt.install()

from mjcsd.cli import exit_on_interrupt  # noqa: E402
from mjcsd.cli.vibration import main  # noqa: E402

if __name__ == "__main__":
    exit_on_interrupt(main)()
