"""Two Section IV flights side by side in one video (healthy and a cut blade, or the paper's chain
and the real flight controller's), each with its AC1 lanes and gyro spectrogram.
Example: `python experiments/quad_side_by_side.py --loe 0.215 --duration 10`.
"""

import sys

from mjcsd.cli import exit_on_interrupt
from mjcsd.cli.side_by_side import main

if __name__ == "__main__":
    sys.exit(exit_on_interrupt(main)())
