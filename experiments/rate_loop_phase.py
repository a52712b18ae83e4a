"""Phase lag each stage of the rate loop's feedback path adds, real craft's chain beside the paper's.

For each frequency it prints the phase [deg] (negative = lag) of every stage of
`mjcsd.systems.sensing.rate_loop_stages`: soft mount (when `--soft-mount FN,ZETA` is given), the
gyro's 8 kHz -> 2 kHz averaging, the RPM notches at hover (the paper airframe's 1104 rad/s,
176 Hz, on all four motors unless `--motor-hz`), the PT1 100 Hz gyro low-pass, INDI's backward
difference and 15 Hz synchronous low-pass, the inner loop's 250 us offset and the 2 kHz output
hold; then the two Indiflight paths (rate error, INDI angular-acceleration feedback) and the paper
chain's 250 Hz path (this project's `CascadedINDI`: backward difference, 20 Hz Butterworth,
output hold).  `--check` also runs the compiled kernels on a sine at each frequency and prints
the measured phase of both gyro paths beside the sum of the designs' phases.
Example: `python experiments/rate_loop_phase.py --check --figure rate_loop_phase.png`.
"""

import sys

from mjcsd.cli import exit_on_interrupt
from mjcsd.cli.rate_loop_phase import main

if __name__ == "__main__":
    sys.exit(exit_on_interrupt(main)())
