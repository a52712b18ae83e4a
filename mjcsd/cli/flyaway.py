"""The flyaway study's command line (`experiments/quad_flyaway.py`): it parses and checks the flags,
then calls `mjcsd.studies.flyaway.study.run_study` with a `FlyawayStudy`."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence

import pandas as pd

from mjcsd import cli
from mjcsd.cli import render as video_flags
from mjcsd.report import markdown_table
from mjcsd.studies.flyaway.config import FLIGHTS_PER_CELL, VARIANTS, cells, condition_of
from mjcsd.studies.flyaway.run import run_spec
from mjcsd.studies.flyaway.study import FlyawayStudy, run_study
from mjcsd.studies.quadrotor.outputs import VideoOptions
from mjcsd.studies.real_craft.config import TASKS
from mjcsd.studies.real_craft.run import blade_damage, signal_chain
from mjcsd.studies.vibration.config import FLIGHT_LOSS_OF_EFFECTIVENESS
from mjcsd.sweep import run_sweep


def _variant_list(text: str) -> list[str]:
    names = [name.strip() for name in text.split(",") if name.strip()]
    unknown = [name for name in names if name not in VARIANTS]
    if not names or unknown:
        raise argparse.ArgumentTypeError(f"unknown variant {unknown[0] if unknown else text!r}; "
                                         f"choose from {', '.join(VARIANTS)}")
    if len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(f"a variant is named twice in {text!r}")
    return names


def parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        description="Flyaway study: Section IV's flights (hover and the 2 m / 2.5 m/s lemniscate, LOE 0 / 14.6 / "
                    "21.5 %% by a cut blade on rotor 3) on the real chain and TU Delft's 3-inch airframe, with each "
                    "path of the firmware from the vibration to the position switched one at a time: INDI's thrust "
                    "feedback, the position estimate, the ESC command path, the IMU's mount, the accelerometer's "
                    "clipping.  Writes DIR/table.csv, DIR/runs.csv, DIR/report.md, DIR/findings.json, DIR/rates.png, "
                    "DIR/mechanism.png, a video of the flight with the largest climb, and the resumable store in DIR.")
    parser.add_argument("--variants", type=_variant_list, default=list(VARIANTS), metavar="NAMES",
                        help="chain variants, comma-separated of: " + ", ".join(VARIANTS) + " (default: all)")
    parser.add_argument("--tasks", type=cli.choice_list(TASKS), default=list(TASKS), metavar="NAMES",
                        help=f"comma-separated of {','.join(TASKS)} (default: both)")
    parser.add_argument("--loe", type=cli.comma_list(cli.loss_percent),
                        default=[100 * v for v in FLIGHT_LOSS_OF_EFFECTIVENESS], metavar="PCT",
                        help="LOE of rotor 3 by a cut blade, percent, comma-separated (default: "
                             + ",".join(f"{100 * v:g}" for v in FLIGHT_LOSS_OF_EFFECTIVENESS) + ")")
    cli.add_common_arguments(parser, sweep=True, seeds_default=FLIGHTS_PER_CELL, duration_default=20.0,
                             out_default=Path("results") / "quad_flyaway", experiment="quad_flyaway")
    parser.add_argument("--publish", type=cli.out_folder, default=None, metavar="DOCS",
                        help="also write the report as DOCS/flyaway.md (its figures in DOCS/flyaway/), stamped with "
                             "the commit, the machine and this command (e.g. --publish docs)")
    group = parser.add_argument_group("video")
    group.add_argument("--no-video", action="store_true", help="no video of the flight with the largest climb")
    video_flags.add_study_video_arguments(group)
    return parser


def main(argv: Sequence[str] | None = None) -> pd.DataFrame:
    arguments = parser()
    args = cli.parse_arguments(arguments, argv)
    try:
        grid = cells(args.variants, args.tasks, [v / 100.0 for v in args.loe])
        study = FlyawayStudy(out=Path(args.out), seeds=cli.seeds_from_arguments(args), cells=grid,
                             duration_s=args.duration, worst_video=not args.no_video, sweep=cli.sweep_options(args),
                             video=VideoOptions(fps=args.fps, size=args.size, progress=not args.quiet,
                                                workers=args.render_workers),
                             publish=args.publish, command=["python", "experiments/quad_flyaway.py", *(
                                 sys.argv[1:] if argv is None else argv)])
        for spec in study.specs()[::len(study.seeds)]:  # every cell's chain and damage, checked before flying
            condition = condition_of(spec)
            signal_chain(condition)
            blade_damage(condition)
    except ValueError as error:
        arguments.error(str(error))
    with cli.sweep_errors(arguments):
        paths, table = run_study(study, run_spec=run_spec, sweep_runner=run_sweep)
    print(markdown_table(table, ["variant", "task", "loe_pct", "n_runs", "n_loc", "n_flyaway", "largest_climb_m",
                                 "ac1_500hz_damaged"]))
    for name, path in paths.items():
        print(f"{name}: {path}")
    return table
