"""Table I under each choice the paper leaves open, and which of its conclusions hold under which.

Runs both Table I experiments (and the noise-free baseline) once per variant: the paper's reading
(shifted NMPC initial guess, no measurement delay, Q/P in the paper's state order, Pearson AC1),
then each with one choice changed (robust initial guess; a one-sample measurement delay; the Q/P
diagonals in the order [x, theta, xdot, thetadot]; the acf AC1 estimator, recomputed from the
paper variant's runs), and the robust initial guess together with the one-sample delay.  Writes OUT/<variant>/ (each as the experiment scripts write it),
OUT/tables.csv (every variant's Table I), OUT/variants.csv and OUT/variants.md (conclusion x
variant, with the evidence).

    python experiments/cartpole_variants.py --seeds 100 --jobs 2 --out results/cartpole_variants
"""

from mjcsd.cli import exit_on_interrupt
from mjcsd.cli.cartpole import variants_main


def main(argv=None):
    return variants_main(argv, description=__doc__)


if __name__ == "__main__":
    exit_on_interrupt(main)()
