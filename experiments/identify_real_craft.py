"""Identify the real craft's airframe from its blackbox logs and compare the MuJoCo airframes with them.

Identifies the thrust coefficient, each motor's time constant and input nonlinearity, and INDI's
G1 / G2 on the named logs, validates them on the rest, replays every log through the paper's and
TU Delft's airframe (teacher-forced), and writes DIR/report.md with its tables and figures.
Example: `python experiments/identify_real_craft.py --logs ../shared/real-logs --doc docs/identification.md`.
"""

from mjcsd.cli import exit_on_interrupt
from mjcsd.cli.identify import main

if __name__ == "__main__":
    exit_on_interrupt(main)()
