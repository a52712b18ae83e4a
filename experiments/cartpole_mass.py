"""Table I, Section III-A-4: the cart-pole with a lighter and lighter cart.

M in {0.1 kg without the actuator lag, 0.1, 0.2, 1, 2, 3 kg with it} at d = 1 from the upright
(z0 = 0), 100 noisy seeds each, plus the noise-free M = 0.1 kg stabilisation baseline from a few
initial states off the upright (one run each).  Writes OUT/table.csv, OUT/table.md (beside the
paper's values), OUT/runs.csv, OUT/state_evolution.png and OUT/ac1.png (the paper's figures 3
and 4); the runs are kept in OUT/runs/, so an interrupted study resumes where it stopped.
``--video-seeds K`` renders the first K seeds of each condition to renders/ (replayed, with the
live AC1 panel).

    python experiments/cartpole_mass.py --seeds 100 --jobs 2 --out results/cartpole_mass
    python experiments/cartpole_mass.py --continue-after-escape --out results/cartpole_mass_continued

``--continue-after-escape`` simulates an escaped pole on to the end of the episode, for the MAE
over the whole episode (Table I's, whose escaped rows averaged over the fallen pole too); the
escapes and every number taken to the escape are unchanged.  Its runs are other specs than the
default's, so it needs its own OUT (the store refuses to mix them).
"""

from mjcsd.cli import exit_on_interrupt
from mjcsd.cli.cartpole import mass_main


def main(argv=None):
    return mass_main(argv, description=__doc__)


if __name__ == "__main__":
    exit_on_interrupt(main)()
