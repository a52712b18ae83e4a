"""Table I, Section III-A-3: the cart-pole under a growing destabilising amplifier d.

d in {0.5, 1, 1.5, 2, 2.5, 3} at M = 2 kg with the actuator lag, from z0 = [0.1, 0, 0, 0], 100
noisy seeds each.  Writes OUT/table.csv, OUT/table.md (beside the paper's values), OUT/runs.csv,
OUT/state_evolution.png and OUT/ac1.png (the paper's figures 1 and 2); the runs are kept in
OUT/runs/, so an interrupted study resumes where it stopped.  ``--video-seeds K`` renders the
first K seeds of each condition to renders/ (replayed, with the live AC1 panel).

    python experiments/cartpole_destabilize.py --seeds 100 --jobs 2 --out results/cartpole_destabilize
    python experiments/cartpole_destabilize.py --continue-after-escape --out results/cartpole_destabilize_continued

``--continue-after-escape`` simulates an escaped pole on to the end of the episode, for the MAE
over the whole episode (Table I's, whose escaped rows averaged over the fallen pole too); the
escapes and every number taken to the escape are unchanged.  Its runs are other specs than the
default's, so it needs its own OUT (the store refuses to mix them).
"""

from mjcsd.cli import exit_on_interrupt
from mjcsd.cli.cartpole import destabilize_main


def main(argv=None):
    return destabilize_main(argv, description=__doc__)


if __name__ == "__main__":
    exit_on_interrupt(main)()
