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

from __future__ import annotations

import argparse

from mjcsd import cli
from mjcsd.cli import cartpole as cartpole_cli
from mjcsd.studies import cartpole as study


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--amplifiers", type=cli.comma_list(cartpole_cli.amplifier_value),
                        default=list(study.DESTABILIZE_AMPLIFIERS), metavar="D,..",
                        help="destabilising amplifiers d, each in (0, 1e4] (default: 0.5,1,1.5,2,2.5,3)")
    cartpole_cli.add_experiment_arguments(parser)
    cli.add_common_arguments(parser, sweep=True, seeds_default=study.SEEDS_PER_CONDITION,
                             duration_default=study.DEFAULT_DURATION_S,
                             out_default="results/cartpole_destabilize")
    args = cli.parse_arguments(parser, argv)
    conditions = study.destabilize_conditions(args.amplifiers)
    cartpole_cli.run_experiment(parser, conditions, args, title="Table I, Section III-A-3 (destabilising amplifier d)",
                         experiment="cartpole_destabilize")


if __name__ == "__main__":
    cli.exit_on_interrupt(main)()
