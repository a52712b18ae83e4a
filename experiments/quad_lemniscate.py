"""One quadrotor flight on the lemniscate trajectory with a loss of effectiveness on one rotor (paper Section III-B).

Prints the outcome, the tracking error and the median AC1 per rotor, and writes
DIR/summary.json, DIR/timeseries.csv, figures and (unless --no-video) a video in renders/.
Example: `python experiments/quad_lemniscate.py --loe 0.2 --seed 1 --out results/quad_lemniscate`.
"""

if __name__ == "__main__":  # first, before the heavy imports: a Ctrl-C while importing is one line, exit 130
    import _interrupt

    _interrupt.install()

from mjcsd.cli import exit_on_interrupt  # noqa: E402
from mjcsd.cli.quadrotor import single_flight_main  # noqa: E402

if __name__ == "__main__":
    exit_on_interrupt(single_flight_main)("lemniscate")
