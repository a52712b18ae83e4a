"""Closed-loop twin: the real flight controller's chain on TU Delft's 3-inch airframe, written as
Indiflight blackbox logs and compared with the craft's public flights, then Section IV on both
airframes.

Example: `python experiments/twin.py --jobs 2 --out results/twin --docs docs/twin.md`
(the real logs from ../shared/real-logs or $MJCSD_REAL_LOGS).
"""

from mjcsd.cli import exit_on_interrupt
from mjcsd.cli.twin import main

if __name__ == "__main__":
    exit_on_interrupt(main)()
