"""The vibration study's command line (`experiments/quad_vibration.py`): it parses and checks
the flags, then calls `mjcsd.studies.vibration.study.run_study` with a `VibrationStudy`."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Sequence

import pandas as pd

from mjcsd import cli
from mjcsd.cli import render as video_flags
from mjcsd.report import markdown_table
from mjcsd.studies.quadrotor.config import DAMAGED_ROTOR
from mjcsd.studies.quadrotor.outputs import VideoOptions
from mjcsd.studies.vibration.config import (DEFAULT_DURATION_S, DEFAULT_SEEDS, DEFAULT_TRAJECTORIES,
                                            FLIGHT_LOSS_OF_EFFECTIVENESS, GYRO_FILTER_MODES, IMBALANCE_SCALES,
                                            PHYSICS_RATE_HZ, STUDY_TRAJECTORIES, VibrationCondition,
                                            diagonal_rotor)
from mjcsd.studies.vibration.run import run_vibration_spec
from mjcsd.studies.vibration.study import VibrationStudy, run_study
from mjcsd.sweep import run_sweep
from mjcsd.systems.quadrotor import CHASE_CAMERA, WIDE_CAMERA, BladeImbalance, GyroFilter
from mjcsd.parameters.quadrotor import CONTROL_RATE_HZ

# At most 100x the default blade imbalance (0.85 N at hover, `BladeImbalance`): 85 N, ~20x the
# craft's weight, far past any prop that still turns.
MAX_IMBALANCE_SCALE = 100.0


def _gyro_cutoff(text: str) -> float:
    """A gyro low-pass cut-off [Hz] below the Nyquist rate of the study's physics rate (where it runs)."""
    value = cli.positive_float(text)
    if value >= PHYSICS_RATE_HZ / 2:
        raise argparse.ArgumentTypeError(f"must be below the Nyquist rate {PHYSICS_RATE_HZ / 2:g} Hz of the "
                                         f"{PHYSICS_RATE_HZ:g} Hz physics, got {text!r}")
    return value




def parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        description="Blade-vibration study: the quadrotor with one damaged rotor, flown with and without the "
                    "damaged blade's rotating imbalance, over LOE x imbalance scale x trajectory x gyro filter x "
                    "seeds.  Writes DIR/table.csv, DIR/summary.md, DIR/ac1_vs_imbalance.png and the resumable "
                    "per-run store in DIR.")
    parser.add_argument("--loe", type=cli.comma_list(cli.loss_percent), default=[100 * v for v in FLIGHT_LOSS_OF_EFFECTIVENESS],
                        metavar="PCT", help="LOE of the damaged rotor in percent, comma-separated (default: the paper's "
                        "real flights, " + ",".join(f"{100 * v:g}" for v in FLIGHT_LOSS_OF_EFFECTIVENESS) + ")")
    parser.add_argument("--imbalance-scale", type=cli.comma_list(cli.float_in(0.0, MAX_IMBALANCE_SCALE)),
                        default=list(IMBALANCE_SCALES),
                        metavar="S", help="blade imbalance as multiples of the plant's default m_u r_u = "
                        f"{BladeImbalance().imbalance:.2g} kg m (0: none; default: "
                        + ",".join(f"{v:g}" for v in IMBALANCE_SCALES) + ")")
    parser.add_argument("--trajectories", type=cli.choice_list(STUDY_TRAJECTORIES), default=list(DEFAULT_TRAJECTORIES),
                        metavar="NAMES", help=f"comma-separated of {','.join(STUDY_TRAJECTORIES)} "
                        "(lemniscate_flight: Section IV's 2 m at 2.5 m/s; lemniscate: Section III-B's 5 m at 5 m/s; "
                        f"default: {','.join(DEFAULT_TRAJECTORIES)})")
    parser.add_argument("--gyro-filter", choices=tuple(GYRO_FILTER_MODES), default="both",
                        help="the plant's anti-alias gyro low-pass: off, on, or both (default: both)")
    parser.add_argument("--gyro-cutoff", type=_gyro_cutoff, default=GyroFilter().cutoff_hz, metavar="HZ",
                        help=f"gyro filter cut-off in Hz (default: {GyroFilter().cutoff_hz:g})")
    parser.add_argument("--rotor", type=cli.rotor_number, default=DAMAGED_ROTOR, metavar="I",
                        help=f"damaged rotor 1-4 (default: {DAMAGED_ROTOR}, the paper's aft-left rotor)")
    cli.add_rotor_speed_arguments(parser)
    cli.add_common_arguments(parser, sweep=True, seeds_default=DEFAULT_SEEDS, duration_default=DEFAULT_DURATION_S,
                             out_default=Path("results") / "quad_vibration",
                             duration_minimum_s=1.0 / CONTROL_RATE_HZ, experiment="quad_vibration")
    video_flags.add_video_arguments(parser, default_on=False, cameras=(CHASE_CAMERA, WIDE_CAMERA),
                               default_camera=CHASE_CAMERA)
    return parser


def _base_condition(args: argparse.Namespace) -> VibrationCondition:
    return VibrationCondition(damaged_rotor=args.rotor, duration_s=args.duration, gyro_cutoff_hz=args.gyro_cutoff,
                              esc_telemetry=args.esc_telemetry, gyro_filter=args.gyro_filter != "off")


def study_from_arguments(args: argparse.Namespace) -> VibrationStudy:
    """The study the flags of `parser` ask for."""
    video = VideoOptions(seeds=getattr(args, "video_seeds", 0), camera=args.camera, fps=args.fps, size=args.size,
                         progress=not args.quiet, workers=args.render_workers,
                         spectrum=video_flags.spectrum_signal(args))
    return VibrationStudy(out=Path(args.out), seeds=cli.seeds_from_arguments(args), trajectories=args.trajectories,
                          losses=[v / 100.0 for v in args.loe], scales=args.imbalance_scale,
                          gyro_filters=GYRO_FILTER_MODES[args.gyro_filter], base=_base_condition(args),
                          sweep=cli.sweep_options(args), video=video)


def main(argv: Sequence[str] | None = None) -> pd.DataFrame:
    arguments = parser()
    args = cli.parse_arguments(arguments, argv)
    try:
        study = study_from_arguments(args)
        study.specs([0])
    except ValueError as error:
        arguments.error(str(error))
    with cli.sweep_errors(arguments):
        paths, table = run_study(study, run_spec=run_vibration_spec, sweep_runner=run_sweep)
    columns = ["trajectory", "gyro_filter", "loe_pct", "imbalance_scale", "n_runs", "n_diverged", "loc_pct",
               "median_ac1_damaged", f"median_ac1_rotor{diagonal_rotor(args.rotor)}"]
    print(markdown_table(table, columns))
    for name, path in paths.items():
        print(f"{name}: {path}")
    return table
