"""Replay a real blackbox log's flight in the quadrotor's MuJoCo scene, with the AC1 of its rotor
speeds (paper Section IV settings) and the gyro's spectrogram computed from the log.
Example: `python experiments/replay_log.py ../shared/real-logs/LOG00262.BFL --video renders/LOG00262.mp4`.
"""

import sys

from mjcsd.cli import exit_on_interrupt
from mjcsd.cli.replay import main

if __name__ == "__main__":
    sys.exit(exit_on_interrupt(main)())
