"""The quadrotor scripts' command lines: one flight (`experiments/quad_hover.py`, ``quad_lemniscate``,
``quad_spiral``) and the LOE sweep (`experiments/quad_loe_sweep.py`).  They parse and check the
flags, then call `mjcsd.studies.quadrotor` with typed options."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, Sequence

from mjcsd import cli, render
from mjcsd.cli import render as video_flags
from mjcsd.control.indi import ALLOCATIONS, INDIConfig
from mjcsd.flight import flight_model
from mjcsd.report import markdown_table
from mjcsd.studies.quadrotor.config import (DAMAGED_ROTOR, DEFAULT_DURATION_S, EFFECTIVENESS_GRID,
                                            OMEGA_MAX_STUDY_DEFAULT, OMEGA_MAX_STUDY_LAMBDAS, SEEDS_PER_CONDITION,
                                            FlightConfig, _video_parameters)
from mjcsd.studies.quadrotor.outputs import VideoOptions, format_flight_report, render_flight, write_flight_outputs
from mjcsd.studies.quadrotor.run import fly, json_summary, run_flight_spec
from mjcsd.studies.quadrotor.sweep import LoeSweep, run_loe_sweep
from mjcsd.sweep import run_sweep
from mjcsd.systems.quadrotor import CHASE_CAMERA, WIDE_CAMERA
from mjcsd.parameters.quadrotor import CONTROL_RATE_HZ, RotorLimits
from mjcsd.trajectories import TRAJECTORY_NAMES, make_trajectory



# Range of --omega-max [rad/s]: above the idle speed `RotorLimits.omega_min` (the plant needs
# omega_min < omega_max) and at most 10x the default top speed (100x its thrust: no 3-inch motor).
OMEGA_MAX_LIMIT = 10.0 * RotorLimits().omega_max
CLIMB_RATE_LIMIT_M_S = 100.0  # [m/s] a cap on --climb-rate, ~5x what a 3-inch racer climbs


def _omega_max_value(text: str) -> float:
    value = cli.positive_float(text)
    if not RotorLimits().omega_min < value <= OMEGA_MAX_LIMIT:
        raise argparse.ArgumentTypeError(
            f"must be a top rotor speed above the idle speed {RotorLimits().omega_min:g} and at most "
            f"{OMEGA_MAX_LIMIT:g} rad/s, got {text!r}")
    return value


def add_flight_arguments(parser: argparse.ArgumentParser, *, trajectories: Sequence[str]) -> None:
    """The flags that shape a flight, shared by the single-flight scripts and the sweep."""
    group = parser.add_argument_group("flight")
    group.add_argument("--rotor", type=cli.rotor_number, default=DAMAGED_ROTOR, metavar="I",
                       help=f"damaged rotor, 1 rear-right, 2 front-right, 3 rear-left, 4 front-left "
                            f"(default: {DAMAGED_ROTOR}, the paper's aft-left rotor)")
    group.add_argument("--fault-start", type=cli.non_negative_float, default=0.0, metavar="S",
                       help="time the LOE starts, in s (default: 0, a fixed condition of the whole flight, "
                            "as in the paper; a later time makes it a step fault)")
    group.add_argument("--omega-max", type=_omega_max_value, default=None, metavar="RAD_S",
                       help=f"top rotor speed in rad/s (default: {RotorLimits().omega_max:g}, "
                            f"RotorLimits' thrust-to-weight {RotorLimits().thrust_to_weight():.2f})")
    cli.add_rotor_speed_arguments(group)
    group.add_argument("--allocation", choices=ALLOCATIONS, default=None,
                       help=f"INDI control allocation (default: {INDIConfig().allocation})")
    if "lemniscate" in trajectories:
        group.add_argument("--speed-reading", choices=("peak", "mean"), default="peak",
                           help="what the lemniscate's 5 m/s means: peak or mean path speed (default: peak)")
    if "spiral" in trajectories:
        default_climb = make_trajectory("spiral").describe()["climb_rate_m_s"]
        group.add_argument("--climb-rate", type=cli.float_in(0.0, CLIMB_RATE_LIMIT_M_S), default=None, metavar="M_S",
                           help=f"the spiral's climb rate in m/s (default: {default_climb:g}; not in the paper)")


def config_from_arguments(args: argparse.Namespace, trajectory: str, loss_of_effectiveness: float) -> FlightConfig:
    return FlightConfig(
        trajectory=trajectory,
        loss_of_effectiveness=loss_of_effectiveness,
        damaged_rotor=args.rotor,
        duration_s=args.duration,
        fault_start_s=args.fault_start,
        omega_max=args.omega_max,
        allocation=args.allocation,
        speed_reading=getattr(args, "speed_reading", "peak"),
        climb_rate_m_s=getattr(args, "climb_rate", None),
        esc_telemetry=args.esc_telemetry,
    )


def single_flight_parser(trajectory: str) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        description=f"One quadrotor flight on the {trajectory} trajectory under cascaded INDI, with a "
                    f"loss of effectiveness (LOE) on one rotor (paper Section III-B).  Prints the outcome, "
                    f"the tracking error and the median AC1 per rotor; writes DIR/summary.json, "
                    f"DIR/timeseries.csv and figures, and a video in renders/ unless --no-video.")
    parser.add_argument("--loe", type=cli.fraction_open, default=0.0, metavar="F",
                        help="fraction of the damaged rotor's thrust lost, in [0, 1): 0.2 is lambda = 0.8 "
                             "(default: 0, healthy)")
    add_flight_arguments(parser, trajectories=(trajectory,))
    cli.add_common_arguments(parser, sweep=False, duration_default=DEFAULT_DURATION_S,
                             out_default=Path("results") / f"quad_{trajectory}",
                             duration_minimum_s=1.0 / CONTROL_RATE_HZ)
    video_flags.add_video_arguments(parser, default_on=True, cameras=(CHASE_CAMERA, WIDE_CAMERA),
                               default_camera=CHASE_CAMERA)
    return parser


def single_flight_main(trajectory: str, argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Parse flags, fly once, print the report and write the files; returns the summary."""
    parser = single_flight_parser(trajectory)
    args = cli.parse_arguments(parser, argv)
    try:
        config = config_from_arguments(args, trajectory, args.loe)
    except ValueError as error:
        parser.error(str(error))
    # The compiled loop (`fly`): once numba has cached its kernels (a one-time ~20 s compile that
    # every quadrotor study shares), a 20 s flight takes less than through the Python path.
    record = fly(config, args.seed)
    paths = write_flight_outputs(record, args.out)
    summary = json_summary(record)
    print(format_flight_report(summary))
    if video_flags.video_request(args) and len(record.time):
        target = render.video_path(f"quad_{trajectory}", _video_parameters(config), args.seed, args.video)
        try:
            paths["video"] = render_flight(record, flight_model(config), target, camera=args.camera, fps=args.fps,
                                           size=args.size, progress=not args.quiet,
                                           workers=args.render_workers, spectrum=video_flags.spectrum_signal(args))
        except render.RenderUnavailable as error:
            print(f"  no video: {error}")
    for name, path in paths.items():
        print(f"  {name.replace('_', ' ')}: {path}")
    return summary


def _effectiveness_value(text: str) -> float:
    value = cli.positive_float(text)
    if value > 1.0:
        raise argparse.ArgumentTypeError(f"lambda must be in (0, 1], got {text!r}")
    return value


def sweep_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        description="The paper's quadrotor LOE study (Section III-B-4): trajectories x lambda x seeds under "
                    "cascaded INDI.  Writes DIR/table.csv, DIR/comparison.md (the paper's statements beside "
                    "ours), the paper's figures 5 and 6 as PNG, and the per-run store DIR/runs/ (resumable).")
    parser.add_argument("--trajectories", type=cli.choice_list(TRAJECTORY_NAMES), default=list(TRAJECTORY_NAMES),
                        metavar="NAMES", help=f"comma-separated, or 'all' (default: {','.join(TRAJECTORY_NAMES)})")
    parser.add_argument("--lambdas", type=cli.comma_list(_effectiveness_value), default=list(EFFECTIVENESS_GRID),
                        metavar="L", help="thrust effectiveness lambda of the damaged rotor, in (0, 1] "
                                          f"(default: the paper's {','.join(f'{v:g}' for v in EFFECTIVENESS_GRID)})")
    add_flight_arguments(parser, trajectories=TRAJECTORY_NAMES)
    parser.add_argument("--timeseries-seeds", type=cli.int_in(0, cli.MAX_SEEDS), default=5, metavar="K",
                        help="keep the time series of the first K seeds of each condition (figure 5; default: 5)")
    parser.add_argument("--omega-max-study", type=cli.comma_list(_omega_max_value), nargs="?", default=None,
                        const=list(OMEGA_MAX_STUDY_DEFAULT), metavar="RAD_S",
                        help="also sweep the top rotor speed over these values (default values when given "
                             f"without: {','.join(f'{v:g}' for v in OMEGA_MAX_STUDY_DEFAULT)}) with "
                             "--omega-max-seeds seeds, and plot the loss-of-control rate against it")
    parser.add_argument("--omega-max-seeds", type=cli.int_in(1, cli.MAX_SEEDS), default=10, metavar="N",
                        help="seeds per condition of the --omega-max-study (default: 10)")
    parser.add_argument("--omega-max-lambdas", type=cli.comma_list(_effectiveness_value),
                        default=list(OMEGA_MAX_STUDY_LAMBDAS), metavar="L",
                        help="lambdas of the --omega-max-study (default: "
                             f"{','.join(f'{v:g}' for v in OMEGA_MAX_STUDY_LAMBDAS)}, where the limit matters)")
    cli.add_common_arguments(parser, sweep=True, seeds_default=SEEDS_PER_CONDITION,
                             duration_default=DEFAULT_DURATION_S, out_default=Path("results") / "quad_loe_sweep",
                             duration_minimum_s=1.0 / CONTROL_RATE_HZ, experiment="quad_loe_sweep")
    video_flags.add_video_arguments(parser, default_on=False, cameras=(CHASE_CAMERA, WIDE_CAMERA),
                               default_camera=CHASE_CAMERA)
    return parser


def _base_config(args: argparse.Namespace) -> FlightConfig:
    return config_from_arguments(args, "hover", 0.0)


def video_from_arguments(args: argparse.Namespace) -> VideoOptions:
    """The sweep's video flags (`video_flags.add_video_arguments(default_on=False)`) as `VideoOptions`."""
    return VideoOptions(seeds=getattr(args, "video_seeds", 0), camera=args.camera, fps=args.fps, size=args.size,
                        progress=not args.quiet, workers=args.render_workers,
                        spectrum=video_flags.spectrum_signal(args))


def sweep_from_arguments(args: argparse.Namespace) -> LoeSweep:
    """The LOE sweep the flags of `sweep_parser` ask for."""
    return LoeSweep(out=Path(args.out), seeds=cli.seeds_from_arguments(args), trajectories=args.trajectories,
                    lambdas=args.lambdas, base=_base_config(args), timeseries_seeds=args.timeseries_seeds,
                    omega_max_study=args.omega_max_study, omega_max_seeds=args.omega_max_seeds,
                    omega_max_lambdas=args.omega_max_lambdas, sweep=cli.sweep_options(args),
                    video=video_from_arguments(args))


def sweep_main(argv: Sequence[str] | None = None):
    parser = sweep_parser()
    args = cli.parse_arguments(parser, argv)
    try:
        _base_config(args)
    except ValueError as error:
        parser.error(str(error))
    with cli.sweep_errors(parser):
        paths, table = run_loe_sweep(sweep_from_arguments(args), run_spec=run_flight_spec,
                                     sweep_runner=run_sweep)
    columns = ["trajectory", "lambda", "loe_pct", "n_runs", "n_diverged", "loc_pct", "median_ac1"]
    print(markdown_table(table, columns))
    for name, path in paths.items():
        print(f"{name.replace('_', ' ')}: {path}")
    return table
