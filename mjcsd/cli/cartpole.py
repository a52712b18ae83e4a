"""The cart-pole scripts' command lines (`experiments/cartpole_destabilize.py`, ``cartpole_mass.py``,
``cartpole_variants.py``): their parsers and mains (`destabilize_main`, `mass_main`, `variants_main`),
the flag types, the variant and condition flags, and `run_experiment`, which checks the flags
against each other and calls `mjcsd.studies.cartpole.study.run_study`."""

from __future__ import annotations

import argparse
from typing import Sequence

from mjcsd import cli, indicators, render
from mjcsd.cli import render as video_flags
from mjcsd.control.nmpc import INITIAL_GUESSES, WEIGHT_ORDERS
from mjcsd.studies.cartpole.analysis import conclusions_markdown, markdown_table
from mjcsd.studies.cartpole.config import (CART_MASS_RANGE_KG, CARTPOLE_CONTROL_DT_S, DEFAULT_DURATION_S,
                                           DESTABILIZE_AMPLIFIERS, MASS_VALUES, MASS_VALUES_WITHOUT_ACTUATOR,
                                           MAX_AMPLIFIER, MAX_MEASUREMENT_DELAY, SEEDS_PER_CONDITION,
                                           SHORTEST_DURATION_S, VARIANTS, Condition, StudyError, Variant,
                                           destabilize_conditions, mass_conditions)
from mjcsd.studies.cartpole.study import render_video, run_study, run_variants
from mjcsd.systems.cartpole import CAMERAS


def cart_mass_value(text: str) -> float:
    """A cart mass M [kg] in `CART_MASS_RANGE_KG` (the type of ``--masses``)."""
    low, high = CART_MASS_RANGE_KG
    return cli.float_in(low, high, why="cart masses a run was tested at")(text)


def amplifier_value(text: str) -> float:
    """A destabilising amplifier d in (0, `MAX_AMPLIFIER`] (the type of ``--amplifiers``)."""
    return cli.float_in(0.0, MAX_AMPLIFIER, open_minimum=True, why="d scales gravity")(text)


def add_variant_arguments(parser) -> None:
    """``--initial-guess``, ``--measurement-delay``, ``--weight-order``, ``--estimator`` (see `Variant`)."""
    group = parser.add_argument_group("variants (choices the paper leaves open)")
    group.add_argument("--initial-guess", choices=INITIAL_GUESSES, default=Variant.initial_guess,
                       help="NMPC start: the shifted previous solution, or the cheaper of that and the "
                            "linear-MPC solution (default: %(default)s)")
    group.add_argument("--measurement-delay", type=cli.int_in(0, MAX_MEASUREMENT_DELAY), default=Variant.measurement_delay,
                       metavar="SAMPLES", help="the controller sees the measurement this many 100 Hz samples "
                                               f"old, at most {MAX_MEASUREMENT_DELAY} and fewer than the run's "
                                               "samples (default: %(default)s)")
    group.add_argument("--weight-order", choices=WEIGHT_ORDERS, default=Variant.weight_order,
                       help="state order of the Q and P diagonals: the paper's z = [x, xdot, theta, thetadot] "
                            "or [x, theta, xdot, thetadot] (default: %(default)s)")
    group.add_argument("--estimator", choices=indicators.ESTIMATORS, default=Variant.estimator,
                       help="AC1 estimator (default: %(default)s)")


def variant_from_arguments(args) -> Variant:
    return Variant(initial_guess=args.initial_guess, measurement_delay=args.measurement_delay,
                   weight_order=args.weight_order, estimator=args.estimator)


def add_escape_argument(parser) -> None:
    """``--continue-after-escape``: simulate an escaped pole on to the end of the episode."""
    parser.add_argument("--continue-after-escape", action="store_true",
                        help="keep simulating a run whose pole escaped (|theta| >= 90 deg) to the end of the "
                             "episode, the pole swinging freely, for the MAE over the whole episode as the "
                             "paper's escaped rows evidently have it; the escape and its time are unchanged "
                             "(default: stop at the escape; its runs are other specs, so use another --out)")


def add_condition_selection(parser) -> None:
    parser.add_argument("--conditions", default=None, metavar="NAMES",
                        help="comma-separated condition names to run (default: all); see --list-conditions")
    parser.add_argument("--list-conditions", action="store_true", help="print the condition names and exit")


def select_conditions(parser, conditions: Sequence[Condition], args) -> list[Condition]:
    """The conditions named by ``--conditions`` (all by default); unknown names: ``parser.error``."""
    if args.list_conditions:
        print("\n".join(c.name for c in conditions))
        raise SystemExit(0)
    if args.conditions is None:
        return list(conditions)
    by_name = {c.name: c for c in conditions}
    names = [name.strip() for name in args.conditions.split(",")]
    unknown = [name for name in names if name not in by_name]
    if unknown or not names or "" in names:
        parser.error(f"--conditions: unknown condition name(s) {', '.join(map(repr, unknown)) or repr('')} "
                     f"(choose from {', '.join(by_name)})")
    return [by_name[name] for name in dict.fromkeys(names)]


def add_experiment_arguments(parser) -> None:
    """Condition selection, the variants and the video flags (``--video-seeds K``, ``--camera``, ..)."""
    add_condition_selection(parser)
    add_escape_argument(parser)
    add_variant_arguments(parser)
    video_flags.add_video_arguments(parser, default_on=False, cameras=CAMERAS, default_camera=CAMERAS[0])


def run_experiment(parser, conditions: Sequence[Condition], args, *, title: str, experiment: str):
    """What every experiment script does after parsing: run, write, print the table, render videos."""
    conditions = select_conditions(parser, conditions, args)
    variant = variant_from_arguments(args)
    samples = int(round(args.duration / CARTPOLE_CONTROL_DT_S))
    if args.duration < SHORTEST_DURATION_S:
        parser.error(f"argument --duration: must be at least one NMPC step, {SHORTEST_DURATION_S:g} s, "
                     f"got {args.duration:g}")
    if variant.measurement_delay >= samples:
        parser.error(f"argument --measurement-delay: {variant.measurement_delay} samples is not shorter than the "
                     f"{samples} samples of a {args.duration:g} s run")
    seeds = cli.seeds_from_arguments(args)
    try:
        with cli.sweep_errors(parser):
            table, _ = run_study(conditions, seeds, out=args.out, duration_s=args.duration,
                                 variant=variant, sweep_options=cli.sweep_options(args), title=title,
                                 continue_after_escape=args.continue_after_escape)
    except StudyError as error:
        raise SystemExit(f"{parser.prog}: error: {' '.join(str(error).split())[:2000]}") from None
    print(markdown_table(table, conditions, title=title), end="")
    print(f"wrote {args.out / 'table.csv'}, table.md, runs.csv, state_evolution.png, ac1.png")
    video_seeds = video_flags.video_seeds(args, seeds)
    for condition in conditions if video_seeds else ():
        for seed in video_seeds if condition.noise else video_seeds[:1]:
            try:
                path = render_video(condition, seed, duration_s=args.duration, variant=variant,
                                    experiment=experiment, camera=args.camera, fps=args.fps, size=args.size,
                                    progress=not args.quiet, continue_after_escape=args.continue_after_escape,
                                    workers=args.render_workers)
            except render.RenderUnavailable as error:
                print(f"no videos: {error}")
                return table
            print(f"wrote {path}")
    return table


def _parser(description: str | None) -> argparse.ArgumentParser:
    return argparse.ArgumentParser(description=description, formatter_class=argparse.RawDescriptionHelpFormatter)


def destabilize_main(argv: Sequence[str] | None = None, *, description: str | None = None):
    """Table I, Section III-A-3: the destabilising amplifier d (``experiments/cartpole_destabilize.py``)."""
    parser = _parser(description)
    parser.add_argument("--amplifiers", type=cli.comma_list(amplifier_value),
                        default=list(DESTABILIZE_AMPLIFIERS), metavar="D,..",
                        help="destabilising amplifiers d, each in (0, 1e4] (default: 0.5,1,1.5,2,2.5,3)")
    add_experiment_arguments(parser)
    cli.add_common_arguments(parser, sweep=True, seeds_default=SEEDS_PER_CONDITION,
                             duration_default=DEFAULT_DURATION_S,
                             out_default="results/cartpole_destabilize", experiment="cartpole_destabilize")
    args = cli.parse_arguments(parser, argv)
    conditions = destabilize_conditions(args.amplifiers)
    return run_experiment(parser, conditions, args, title="Table I, Section III-A-3 (destabilising amplifier d)",
                          experiment="cartpole_destabilize")


def mass_main(argv: Sequence[str] | None = None, *, description: str | None = None):
    """Table I, Section III-A-4: the cart mass M (``experiments/cartpole_mass.py``)."""
    parser = _parser(description)
    parser.add_argument("--masses", type=cli.comma_list(cart_mass_value), default=list(MASS_VALUES),
                        metavar="KG,..", help="cart masses M with the actuator lag, each in [1e-3, 1e4] kg "
                                              "(default: 0.1,0.2,1,2,3)")
    parser.add_argument("--masses-without-actuator", type=cli.comma_list(cart_mass_value),
                        default=list(MASS_VALUES_WITHOUT_ACTUATOR), metavar="KG,..",
                        help="cart masses M without the actuator lag (default: 0.1)")
    parser.add_argument("--no-baseline", action="store_true",
                        help="leave out the noise-free M = 0.1 kg stabilisation baseline")
    add_experiment_arguments(parser)
    cli.add_common_arguments(parser, sweep=True, seeds_default=SEEDS_PER_CONDITION,
                             duration_default=DEFAULT_DURATION_S, out_default="results/cartpole_mass",
                             experiment="cartpole_mass")
    args = cli.parse_arguments(parser, argv)
    conditions = mass_conditions(args.masses, args.masses_without_actuator,
                                 noise_free_baseline=not args.no_baseline)
    return run_experiment(parser, conditions, args, title="Table I, Section III-A-4 (cart mass M)",
                          experiment="cartpole_mass")


def variants_main(argv: Sequence[str] | None = None, *, description: str | None = None):
    """Table I under each open choice, and which conclusions hold under which (``experiments/cartpole_variants.py``)."""
    parser = _parser(description)
    parser.add_argument("--variants", type=cli.choice_list(VARIANTS), default=list(VARIANTS),
                        metavar="NAMES", help=f"variants to run (default: all: {', '.join(VARIANTS)})")
    add_escape_argument(parser)
    cli.add_common_arguments(parser, sweep=True, seeds_default=SEEDS_PER_CONDITION,
                             duration_default=DEFAULT_DURATION_S, out_default="results/cartpole_variants",
                             duration_minimum_s=SHORTEST_DURATION_S, experiment="cartpole_variants")
    args = cli.parse_arguments(parser, argv)
    try:
        with cli.sweep_errors(parser):
            _, verdicts = run_variants(args.variants, cli.seeds_from_arguments(args), out=args.out,
                                       duration_s=args.duration, sweep_options=cli.sweep_options(args),
                                       continue_after_escape=args.continue_after_escape)
    except StudyError as error:
        raise SystemExit(f"{parser.prog}: error: {' '.join(str(error).split())[:2000]}") from None
    print(conclusions_markdown(verdicts), end="")
    print(f"wrote {args.out / 'variants.md'}, variants.csv, tables.csv and one folder per variant")
    return verdicts
