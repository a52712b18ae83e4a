"""One quadrotor flight on the hover trajectory with a loss of effectiveness on one rotor (paper Section III-B).

Prints the outcome, the tracking error and the median AC1 per rotor, and writes
DIR/summary.json, DIR/timeseries.csv, figures and (unless --no-video) a video in renders/.
Example: `python experiments/quad_hover.py --loe 0.2 --seed 1 --out results/quad_hover`.
"""

from mjcsd.cli import exit_on_interrupt
from mjcsd.cli.quadrotor import single_flight_main

if __name__ == "__main__":
    exit_on_interrupt(single_flight_main)("hover")
