"""The real-craft study's command line (`experiments/quad_real_craft.py`): it parses and checks
the flags, then calls `mjcsd.studies.real_craft.study.run_study` with a `RealCraftStudy`."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Sequence

import pandas as pd

from mjcsd import cli
from mjcsd.cli import render as video_flags
from mjcsd.report import markdown_table
from mjcsd.studies.quadrotor.outputs import VideoOptions
from mjcsd.studies.real_craft.config import (AIRFRAMES, CHAINS, DAMAGE_VARIANTS, DEFAULT_DURATION_S,
                                             FLIGHT_LOSS_OF_EFFECTIVENESS, FLIGHTS_PER_CONDITION,
                                             HARMONIC_FRACTIONS, RESAMPLINGS, TASKS, RealCraftCondition,
                                             study_conditions)
from mjcsd.studies.real_craft.run import blade_damage, run_spec, signal_chain
from mjcsd.studies.real_craft.study import RealCraftStudy, run_study
from mjcsd.systems.indiflight import THRUST_FEEDBACKS
from mjcsd.sweep import run_sweep

DEFAULT_WORST_VIDEOS = 2
MAX_WORST_VIDEOS = 100  # each is a flight flown again and a minute of rendering


def parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        description="Real-craft study: the paper's Section IV flights (hover and the 2 m / 2.5 m/s lemniscate at "
                    "LOE 0 / 14.6 / 21.5 % on the aft-left rotor) on the paper's simulation chain and on the real "
                    "flight controller's chain, on the paper's airframe and on TU Delft's 3-inch craft, with a cut "
                    "blade's damage terms one at a time and together.  Writes "
                    "DIR/table.csv, DIR/runs.csv, DIR/report.md, DIR/ac1_vs_loe.png, DIR/spectra.png, videos of the "
                    "worst flights, and the resumable per-run store in DIR.")
    parser.add_argument("--tasks", type=cli.choice_list(TASKS), default=list(TASKS), metavar="NAMES",
                        help=f"comma-separated of {','.join(TASKS)} (default: both)")
    parser.add_argument("--loe", type=cli.comma_list(cli.loss_percent), default=[100 * v for v in FLIGHT_LOSS_OF_EFFECTIVENESS],
                        metavar="PCT", help="LOE of the damaged rotor in percent, comma-separated (default: the paper's "
                        "real flights, " + ",".join(f"{100 * v:g}" for v in FLIGHT_LOSS_OF_EFFECTIVENESS) + ")")
    parser.add_argument("--chains", type=cli.choice_list(CHAINS), default=list(CHAINS), metavar="NAMES",
                        help=f"signal chains, comma-separated of {','.join(CHAINS)} (default: both)")
    parser.add_argument("--airframes", type=cli.choice_list(AIRFRAMES), default=list(AIRFRAMES), metavar="NAMES",
                        help=f"airframes, comma-separated of {','.join(AIRFRAMES)} (default: both; tudelft-3inch is "
                             "TU Delft's 3-inch craft, mjcsd.parameters.airframes)")
    parser.add_argument("--damage", type=cli.choice_list(DAMAGE_VARIANTS), default=list(DAMAGE_VARIANTS),
                        metavar="NAMES", help=f"damage variants, comma-separated of {','.join(DAMAGE_VARIANTS)} "
                        "(default: all of them; at 0 %% LOE only 'none' is flown)")
    parser.add_argument("--resampling", choices=RESAMPLINGS, default=RESAMPLINGS[0],
                        help="how the real chain's 1 kHz log becomes the 500 Hz (and 250 Hz) indicator signal "
                             f"(default: {RESAMPLINGS[0]}; the paper does not say)")
    chain = parser.add_argument_group("the real chain's profile (default: as published; see docs/real-craft-chain.md)")
    chain.add_argument("--soft-mount", type=cli.comma_list(cli.positive_float, allow_duplicates=True), default=None,
                       metavar="HZ,ZETA", help="an IMU soft mount: natural frequency [Hz] and damping ratio "
                       "(typical 80-400 Hz, 0.05-0.2; default: none)")
    chain.add_argument("--gyro-lpf", type=cli.non_negative_float, default=None, metavar="HZ",
                       help="gyro low-pass cut-off in Hz, 0: off (default: the profile's 100)")
    chain.add_argument("--rpm-harmonics", type=cli.non_negative_int, default=None, metavar="N",
                       help="RPM notch harmonics per motor, 0-3, 0: no RPM filter (default: the profile's 3)")
    chain.add_argument("--rpm-q", type=cli.positive_float, default=None, metavar="Q",
                       help="Q of the RPM notches (default: the profile's 5)")
    chain.add_argument("--logged-rotor-speed", choices=("omega", "omega_unfiltered"), default=None,
                       help="which blackbox rotor speed the indicator reads (default: the profile's omega; the "
                            "other one is reported beside it)")
    chain.add_argument("--thrust-feedback", choices=THRUST_FEEDBACKS, default=None,
                       help="where INDI's thrust loop takes its measured specific force: the filtered velocity "
                            "derivative (the profile's default, velocity) or the accelerometer, as Indiflight does")
    parser.add_argument("--harmonics", type=cli.comma_list(cli.non_negative_float, allow_duplicates=True),
                        default=list(HARMONIC_FRACTIONS), metavar="H2,H3",
                        help="2P and 3P lines as fractions of 1P in the 'harmonics' and 'all' variants (default: "
                             + ",".join(f"{v:g}" for v in HARMONIC_FRACTIONS) + ")")
    parser.add_argument("--rotor", type=cli.rotor_number, default=RealCraftCondition().damaged_rotor, metavar="I",
                        help="damaged rotor 1-4 (default: 3, the paper's aft-left rotor)")
    cli.add_common_arguments(parser, sweep=True, seeds_default=FLIGHTS_PER_CONDITION,
                             duration_default=DEFAULT_DURATION_S, out_default=Path("results") / "quad_real_craft",
                             experiment="quad_real_craft")
    group = parser.add_argument_group("video")
    group.add_argument("--worst-videos", type=cli.int_in(0, MAX_WORST_VIDEOS), default=DEFAULT_WORST_VIDEOS, metavar="K",
                       help=f"render the K worst flights (losses of control first; default {DEFAULT_WORST_VIDEOS}, "
                            "0: none)")
    video_flags.add_study_video_arguments(group)
    return parser


def _chain_options(args: argparse.Namespace) -> tuple[tuple[str, object], ...]:
    if args.soft_mount is not None and len(args.soft_mount) != 2:
        raise ValueError(f"--soft-mount takes two numbers, HZ,ZETA; got {len(args.soft_mount)}")
    given = {"soft_mount": None if args.soft_mount is None else tuple(args.soft_mount),
             "gyro_lpf1_hz": args.gyro_lpf, "rpm_filter_harmonics": args.rpm_harmonics,
             "rpm_filter_q": args.rpm_q, "logged_rotor_speed": args.logged_rotor_speed,
             "thrust_feedback": args.thrust_feedback}
    return tuple((name, value) for name, value in given.items() if value is not None)


def _conditions(args: argparse.Namespace) -> list[RealCraftCondition]:
    if len(args.harmonics) != 2:
        raise ValueError(f"--harmonics takes two fractions, H2,H3; got {len(args.harmonics)}")
    base = RealCraftCondition(damaged_rotor=args.rotor, duration_s=args.duration, resampling=args.resampling,
                              harmonic_fractions=tuple(args.harmonics), chain_options=_chain_options(args))
    return study_conditions(args.tasks, [v / 100.0 for v in args.loe], args.chains, args.damage, base=base,
                            airframes=args.airframes)


def study_from_arguments(args: argparse.Namespace, conditions: Sequence[RealCraftCondition]) -> RealCraftStudy:
    """The study the flags of `parser` ask for, over `conditions` (`_conditions(args)`)."""
    return RealCraftStudy(out=Path(args.out), seeds=cli.seeds_from_arguments(args), conditions=list(conditions),
                          damaged_rotor=args.rotor, duration_s=args.duration, worst_videos=args.worst_videos,
                          sweep=cli.sweep_options(args),
                          video=VideoOptions(fps=args.fps, size=args.size, progress=not args.quiet,
                                             workers=args.render_workers))


def main(argv: Sequence[str] | None = None) -> pd.DataFrame:
    arguments = parser()
    args = cli.parse_arguments(arguments, argv)
    try:
        conditions = _conditions(args)
        for condition in conditions:
            signal_chain(condition)
            blade_damage(condition)
    except ValueError as error:
        arguments.error(str(error))
    with cli.sweep_errors(arguments):
        paths, table = run_study(study_from_arguments(args, conditions), run_spec=run_spec,
                                 sweep_runner=run_sweep)
    columns = ["task", "airframe", "chain", "loe_pct", "damage", "n_runs", "n_loc", "n_flyaway",
               "median_rotor_speed_rad_s", "ac1_250hz_damaged", "ac1_500hz_damaged"]
    print(markdown_table(table, columns))
    for name, path in paths.items():
        print(f"{name}: {path}")
    return table
