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

from __future__ import annotations

import argparse

from mjcsd import cli
from mjcsd.cli import cartpole as cartpole_cli
from mjcsd.studies import cartpole as study


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--masses", type=cli.comma_list(cartpole_cli.cart_mass_value), default=list(study.MASS_VALUES),
                        metavar="KG,..", help="cart masses M with the actuator lag, each in [1e-3, 1e4] kg "
                                              "(default: 0.1,0.2,1,2,3)")
    parser.add_argument("--masses-without-actuator", type=cli.comma_list(cartpole_cli.cart_mass_value),
                        default=list(study.MASS_VALUES_WITHOUT_ACTUATOR), metavar="KG,..",
                        help="cart masses M without the actuator lag (default: 0.1)")
    parser.add_argument("--no-baseline", action="store_true",
                        help="leave out the noise-free M = 0.1 kg stabilisation baseline")
    cartpole_cli.add_experiment_arguments(parser)
    cli.add_common_arguments(parser, sweep=True, seeds_default=study.SEEDS_PER_CONDITION,
                             duration_default=study.DEFAULT_DURATION_S, out_default="results/cartpole_mass")
    args = cli.parse_arguments(parser, argv)
    conditions = study.mass_conditions(args.masses, args.masses_without_actuator,
                                       noise_free_baseline=not args.no_baseline)
    cartpole_cli.run_experiment(parser, conditions, args, title="Table I, Section III-A-4 (cart mass M)",
                         experiment="cartpole_mass")


if __name__ == "__main__":
    cli.exit_on_interrupt(main)()
