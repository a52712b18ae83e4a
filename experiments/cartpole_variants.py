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

from __future__ import annotations

import argparse

from mjcsd import cli
from mjcsd.cli import cartpole as cartpole_cli
from mjcsd.studies import cartpole as study


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--variants", type=cli.choice_list(study.VARIANTS), default=list(study.VARIANTS),
                        metavar="NAMES", help=f"variants to run (default: all: {', '.join(study.VARIANTS)})")
    cartpole_cli.add_escape_argument(parser)
    cli.add_common_arguments(parser, sweep=True, seeds_default=study.SEEDS_PER_CONDITION,
                             duration_default=study.DEFAULT_DURATION_S, out_default="results/cartpole_variants",
                             duration_minimum_s=study.SHORTEST_DURATION_S)
    args = cli.parse_arguments(parser, argv)
    try:
        with cli.sweep_errors(parser):
            _, verdicts = study.run_variants(args.variants, cli.seeds_from_arguments(args), out=args.out,
                                             duration_s=args.duration, sweep_options=cli.sweep_options(args),
                                             continue_after_escape=args.continue_after_escape)
    except study.StudyError as error:
        raise SystemExit(f"{parser.prog}: error: {' '.join(str(error).split())[:2000]}") from None
    print(study.conclusions_markdown(verdicts), end="")
    print(f"wrote {args.out / 'variants.md'}, variants.csv, tables.csv and one folder per variant")


if __name__ == "__main__":
    cli.exit_on_interrupt(main)()
