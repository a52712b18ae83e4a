"""The early-warning study's command line (`experiments/early_warning.py`): it parses and checks
the flags, then calls `mjcsd.studies.early_warning.study.run_study` with an `EarlyWarningStudy`.

Bad input (a threshold that is not finite, k < 1, a floor outside (0, 1], a false-alarm target
<= 0, ...) ends with one line and exit code 2 before anything is written."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Sequence

import pandas as pd

from mjcsd import cli
from mjcsd.cli import render as video_flags
from mjcsd.report import markdown_table
from mjcsd.studies.early_warning.analysis import SkillOptions
from mjcsd.studies.early_warning.config import (DEFAULT_CALIBRATION_SEEDS, DEFAULT_CONSECUTIVE, DEFAULT_DURATION_S,
                                                DEFAULT_FALSE_ALARMS_PER_HOUR, DEFAULT_FLOORS, DEFAULT_MIN_LEAD_S,
                                                DEFAULT_OMEGA_MAX, DEFAULT_RAMP_S, DEFAULT_RAMP_START_S,
                                                DEFAULT_SAFE_MONITOR, DEFAULT_SAFE_SPEED_FRACTION,
                                                DEFAULT_SAFE_TRANSITION_S, DEFAULT_SEEDS, DEFAULT_SPEED_READING,
                                                DEFAULT_STEP_WINDOW_S, QUAD_TASKS, SAFE_MODE_TASKS, QuadWarningFlight,
                                                CARTPOLE_ACTIONS, DEFAULT_CARTPOLE_ACTION, DEFAULT_CARTPOLE_DRIFT_S,
                                                DEFAULT_CARTPOLE_DRIFT_START_S, DEFAULT_CARTPOLE_DURATION_S,
                                                DEFAULT_CARTPOLE_FINAL, DEFAULT_HEALTHY_SEEDS, DEFAULT_K_VALUES,
                                                CartPoleWarningEpisode)
from mjcsd.studies.early_warning.study import SYSTEMS, EarlyWarningStudy, monitor_channel, run_study
from mjcsd.studies.quadrotor.outputs import VideoOptions
from mjcsd.sweep import run_sweep

MONITOR_SCORES = ("ac1_max", "ac1_ch1", "ac1_ch2", "ac1_ch3", "ac1_ch4")
MAX_CONSECUTIVE = 10_000


def floor_value(text: str) -> float:
    """lambda after a fault, in (0, 1]."""
    try:
        value = float(str(text).strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not (math.isfinite(value) and 0.0 < value <= 1.0):
        raise argparse.ArgumentTypeError(f"a floor (lambda after the fault) must be in (0, 1], got {text!r}")
    return value


def threshold_value(text: str) -> float:
    try:
        value = float(str(text).strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"the threshold must be a finite number, got {text!r}")
    return value


def parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        description="Early-warning study: does AC1 of the actuator signals warn of a loss of control in time? "
                    "Faults that grow (a ramp and a step of rotor 3's loss of effectiveness) on hover, lemniscate and "
                    "spiral; healthy flights set each score's alarm threshold for a target false-alarm rate (seeds "
                    "disjoint from the evaluated ones); detection rate, lead time, false alarms per flight-hour and "
                    "ROC/AUC of AC1 against the classic baselines; loss of control with and without a safe mode "
                    "that slows the reference on alarm.  Writes DIR/table.csv, DIR/report.md, DIR/roc.png, "
                    "DIR/lead_times.png, DIR/ac1_traces.png, videos, and the resumable store DIR/runs.")
    parser.add_argument("--systems", type=cli.choice_list(SYSTEMS), default=list(SYSTEMS), metavar="NAMES",
                        help=f"comma-separated of {','.join(SYSTEMS)} (default: both)")
    _add_quadrotor_arguments(parser)
    _add_cartpole_arguments(parser)
    _add_alarm_arguments(parser)
    _add_safe_mode_arguments(parser)
    cli.add_common_arguments(parser, sweep=True, seeds_default=DEFAULT_SEEDS, duration_default=DEFAULT_DURATION_S,
                             out_default=Path("results") / "early_warning", duration_minimum_s=0.1,
                             experiment="early_warning")
    _add_video_arguments(parser)
    return parser


def _add_quadrotor_arguments(parser: argparse.ArgumentParser) -> None:
    """The quadrotor's tasks, faults and airframe."""
    quad = parser.add_argument_group("quadrotor")
    quad.add_argument("--tasks", type=cli.choice_list(QUAD_TASKS), default=list(QUAD_TASKS), metavar="NAMES",
                      help=f"comma-separated of {','.join(QUAD_TASKS)} (default: all)")
    quad.add_argument("--faults", type=cli.choice_list(("ramp", "step")), default=["ramp", "step"], metavar="NAMES",
                      help="faults to evaluate, comma-separated of ramp,step (default: both)")
    quad.add_argument("--floors", type=cli.comma_list(floor_value), default=list(DEFAULT_FLOORS), metavar="LAMBDAS",
                      help="lambda of rotor 3 after the fault, each in (0, 1] (default: "
                           + ",".join(f"{v:g}" for v in DEFAULT_FLOORS) + ", the paper's 80 and 90 %% LOE)")
    quad.add_argument("--ramp-start", type=cli.non_negative_float, default=DEFAULT_RAMP_START_S, metavar="S",
                      help=f"when the ramp starts [s] (default {DEFAULT_RAMP_START_S:g})")
    quad.add_argument("--ramp", type=cli.non_negative_float, default=DEFAULT_RAMP_S, metavar="S",
                      help=f"how long lambda takes from 1 to the floor [s] (default {DEFAULT_RAMP_S:g}; 0: a step "
                           "at --ramp-start)")
    quad.add_argument("--step-window", type=cli.comma_list(cli.non_negative_float, allow_duplicates=True),
                      default=list(DEFAULT_STEP_WINDOW_S), metavar="A,B",
                      help="the step fault's time is drawn uniformly in [A, B] s by each seed (default "
                           + ",".join(f"{v:g}" for v in DEFAULT_STEP_WINDOW_S) + ")")
    quad.add_argument("--omega-max", type=cli.positive_float, default=DEFAULT_OMEGA_MAX, metavar="RAD_S",
                      help=f"the airframe's top rotor speed [rad/s] (default {DEFAULT_OMEGA_MAX:g}: the regime where "
                           "the paper's losses of control occur; the project's default airframe, 2200, never loses "
                           "control)")
    quad.add_argument("--speed-reading", choices=("peak", "mean"), default=DEFAULT_SPEED_READING,
                      help=f"the lemniscate's 5 m/s as its peak or mean path speed (default {DEFAULT_SPEED_READING})")
    quad.add_argument("--esc-telemetry", action="store_true",
                      help="measure rotor speeds through the DShot ESC telemetry model (default: exactly, as the "
                           "paper's simulation)")


def _add_cartpole_arguments(parser: argparse.ArgumentParser) -> None:
    """The cart-pole's drift, episode and action on alarm."""
    cart = parser.add_argument_group("cart-pole")
    final_d = DEFAULT_CARTPOLE_FINAL["destabilizing_amplifier"]
    cart.add_argument("--cartpole-d", type=_optional_positive, default=final_d, metavar="D",
                      help=f"d drifts from 1 to D (default {final_d:g}: the pole escapes past ~5.3; "
                           "'none': no d drift)")
    cart.add_argument("--cartpole-mass", type=_optional_positive, default=DEFAULT_CARTPOLE_FINAL["cart_mass"],
                      metavar="KG", help="the cart's mass drifts from 2 kg to KG (default "
                      f"{DEFAULT_CARTPOLE_FINAL['cart_mass']:g}; 'none': no mass drift)")
    cart.add_argument("--cartpole-drift", type=cli.comma_list(cli.non_negative_float, allow_duplicates=True),
                      default=[DEFAULT_CARTPOLE_DRIFT_START_S, DEFAULT_CARTPOLE_DRIFT_S], metavar="START,LENGTH",
                      help="the drift's start and length [s] (default "
                           f"{DEFAULT_CARTPOLE_DRIFT_START_S:g},{DEFAULT_CARTPOLE_DRIFT_S:g})")
    cart.add_argument("--cartpole-duration", type=cli.float_in(0.0, cli.MAX_DURATION_S, open_minimum=True),
                      default=DEFAULT_CARTPOLE_DURATION_S, metavar="S",
                      help=f"episode length [s] (default {DEFAULT_CARTPOLE_DURATION_S:g})")
    cart.add_argument("--cartpole-action", choices=(*CARTPOLE_ACTIONS, "none"), default=DEFAULT_CARTPOLE_ACTION,
                      help="what the NMPC does on alarm: firm (R, S a tenth), gentle (R, S ten times), none: no "
                           f"safe-mode episodes (default {DEFAULT_CARTPOLE_ACTION})")


def _add_alarm_arguments(parser: argparse.ArgumentParser) -> None:
    """The alarm rule, its calibration and the skill's settings."""
    alarm = parser.add_argument_group("alarm and skill")
    alarm.add_argument("--consecutive", type=cli.int_in(1, MAX_CONSECUTIVE), default=DEFAULT_CONSECUTIVE, metavar="K",
                       help=f"samples in a row above the threshold for an alarm (default {DEFAULT_CONSECUTIVE})")
    alarm.add_argument("--false-alarms-per-hour", type=cli.positive_float, default=DEFAULT_FALSE_ALARMS_PER_HOUR,
                       metavar="R", help="target false-alarm rate of the calibrated thresholds, > 0 (default "
                                         f"{DEFAULT_FALSE_ALARMS_PER_HOUR:g} per flight-hour)")
    alarm.add_argument("--calibration-seeds", type=per_system_count, default=dict(DEFAULT_CALIBRATION_SEEDS),
                       metavar="N|SYSTEM=N,...", help="healthy calibration runs per task, seeds before the evaluation "
                       "ones: one count for both systems or e.g. quadrotor=120,cartpole=540 (default "
                       + _counts_text(DEFAULT_CALIBRATION_SEEDS) + ": 3 h of healthy operation per system, so that "
                       "1 false alarm per hour is resolvable)")
    alarm.add_argument("--healthy-seeds", type=per_system_count, default=dict(DEFAULT_HEALTHY_SEEDS),
                       metavar="N|SYSTEM=N,...", help="healthy evaluation runs per task (they measure the false-alarm "
                       "rate), as --calibration-seeds (default " + _counts_text(DEFAULT_HEALTHY_SEEDS) + ")")
    alarm.add_argument("--k-values", type=cli.comma_list(cli.int_in(1, MAX_CONSECUTIVE)),
                       default=list(DEFAULT_K_VALUES), metavar="K,...",
                       help="the offline sweep over k: each k gets its own thresholds from the same healthy runs "
                            "(default " + ",".join(map(str, DEFAULT_K_VALUES)) + "); the in-loop monitor keeps "
                            "--consecutive")
    alarm.add_argument("--calibration", choices=("pooled", "per_task"), default="pooled",
                       help="one threshold per score for every task (pooled, default) or one per task")
    alarm.add_argument("--min-lead", type=cli.non_negative_float, default=DEFAULT_MIN_LEAD_S, metavar="S",
                       help=f"a warning with less lead than this is not useful (default {DEFAULT_MIN_LEAD_S:g} s)")


def _add_safe_mode_arguments(parser: argparse.ArgumentParser) -> None:
    """The safe mode and its in-loop monitor."""
    safe = parser.add_argument_group("safe mode")
    safe.add_argument("--safe-tasks", type=_safe_tasks, default=list(SAFE_MODE_TASKS), metavar="NAMES",
                      help="tasks flown with and without the safe mode (default "
                           + ",".join(SAFE_MODE_TASKS) + "; 'none': no safe-mode runs)")
    safe.add_argument("--safe-speed", type=cli.float_in(0.0, 1.0), default=DEFAULT_SAFE_SPEED_FRACTION, metavar="F",
                      help="after the alarm the reference runs at this fraction of its speed, in [0, 1) "
                           f"(default {DEFAULT_SAFE_SPEED_FRACTION:g}; 0: stop on the path)")
    safe.add_argument("--safe-transition", type=cli.non_negative_float, default=DEFAULT_SAFE_TRANSITION_S, metavar="S",
                      help=f"seconds over which the reference slows (default {DEFAULT_SAFE_TRANSITION_S:g})")
    safe.add_argument("--safe-monitor", choices=MONITOR_SCORES, default=DEFAULT_SAFE_MONITOR,
                      help=f"the AC1 score the in-loop monitor watches (default {DEFAULT_SAFE_MONITOR}: the largest "
                           "rotor's; ac1_ch3: the damaged rotor's)")
    safe.add_argument("--threshold", type=threshold_value, default=None, metavar="H",
                      help="the in-loop monitor's threshold instead of the calibrated one (a finite number)")


def _add_video_arguments(parser: argparse.ArgumentParser) -> None:
    """The videos of the first safe-mode pair."""
    group = parser.add_argument_group("video")
    group.add_argument("--no-video", action="store_true",
                       help="no videos (default: the first safe-mode pair, without and with the safe mode)")
    video_flags.add_study_video_arguments(group)


def _counts_text(counts) -> str:
    return ",".join(f"{system}={count}" for system, count in counts.items())


def per_system_count(text: str) -> int | dict[str, int]:
    """One count for every system ("60") or one per system ("quadrotor=120,cartpole=540")."""
    text = str(text).strip()
    if "=" not in text:
        return cli.int_in(1, cli.MAX_SEEDS)(text)
    counts: dict[str, int] = {}
    for item in text.split(","):
        name, _, value = item.partition("=")
        name = name.strip()
        if name not in SYSTEMS:
            raise argparse.ArgumentTypeError(f"unknown system {name!r}; choose of {', '.join(SYSTEMS)}")
        if name in counts:
            raise argparse.ArgumentTypeError(f"{name} is given twice")
        counts[name] = cli.int_in(1, cli.MAX_SEEDS)(value)
    return counts


def _optional_positive(text: str) -> float | None:
    if str(text).strip() == "none":
        return None
    return cli.positive_float(text)


def _safe_tasks(text: str) -> list[str]:
    if str(text).strip() == "none":
        return []
    return cli.choice_list(SAFE_MODE_TASKS + ("hover",))(text)


def study_from_arguments(args: argparse.Namespace) -> EarlyWarningStudy:
    """The study the flags of `parser` ask for; `ValueError` (one line) for settings that do not fit together."""
    if len(args.step_window) != 2 or args.step_window[0] > args.step_window[1]:
        raise ValueError(f"--step-window takes two times A,B with A <= B, got {','.join(map(str, args.step_window))}")
    if args.safe_speed >= 1.0:
        raise ValueError(f"--safe-speed must be below 1 (1 is no safe mode), got {args.safe_speed:g}")
    missing = [task for task in args.safe_tasks if task not in args.tasks]
    if missing:
        raise ValueError(f"--safe-tasks {','.join(missing)} not among --tasks {','.join(args.tasks)}")
    base = QuadWarningFlight(ramp_start_s=args.ramp_start, ramp_s=args.ramp, step_window_s=tuple(args.step_window),
                             omega_max=args.omega_max, speed_reading=args.speed_reading,
                             exact_rotor_speeds=not args.esc_telemetry, duration_s=args.duration)
    monitor_channel(args.safe_monitor)
    if len(args.cartpole_drift) != 2:
        raise ValueError(f"--cartpole-drift takes START,LENGTH, got {len(args.cartpole_drift)} numbers")
    if args.cartpole_drift[0] >= args.cartpole_duration:
        raise ValueError(f"--cartpole-drift starts at {args.cartpole_drift[0]:g} s, after the "
                         f"{args.cartpole_duration:g} s episode")
    drifts = {name: value for name, value in (("destabilizing_amplifier", args.cartpole_d),
                                               ("cart_mass", args.cartpole_mass)) if value is not None}
    if "cartpole" in args.systems and not drifts:
        raise ValueError("the cart-pole needs a drift: give --cartpole-d or --cartpole-mass a value")
    for flag, counts in (("--calibration-seeds", args.calibration_seeds), ("--healthy-seeds", args.healthy_seeds)):
        missing = [system for system in args.systems if isinstance(counts, dict) and system not in counts]
        if missing:
            raise ValueError(f"{flag} has no count for {', '.join(missing)}")
    cart_base = CartPoleWarningEpisode(drift_start_s=args.cartpole_drift[0], drift_s=args.cartpole_drift[1],
                                       duration_s=args.cartpole_duration)
    return EarlyWarningStudy(
        out=Path(args.out), systems=tuple(args.systems), seeds=args.seeds, calibration_seeds=args.calibration_seeds,
        healthy_seeds=args.healthy_seeds, k_values=tuple(args.k_values),
        first_seed=args.first_seed,
        quad_tasks=tuple(args.tasks), floors=tuple(args.floors), faults=tuple(args.faults), quad_base=base,
        skill=SkillOptions(consecutive=args.consecutive, false_alarms_per_hour=args.false_alarms_per_hour,
                           min_lead_s=args.min_lead, calibration=args.calibration),
        safe_tasks=tuple(args.safe_tasks), safe_speed_fraction=args.safe_speed,
        safe_transition_s=args.safe_transition, safe_monitor=args.safe_monitor, safe_threshold=args.threshold,
        cartpole_drifts=drifts, cartpole_base=cart_base,
        cartpole_action=None if args.cartpole_action == "none" else args.cartpole_action,
        videos=0 if args.no_video else 2,
        video=VideoOptions(fps=args.fps, size=args.size, progress=not args.quiet, workers=args.render_workers),
        sweep=cli.sweep_options(args))


def main(argv: Sequence[str] | None = None) -> pd.DataFrame:
    arguments = parser()
    args = cli.parse_arguments(arguments, argv)
    try:
        study = study_from_arguments(args)
        study.specs()  # every flight's settings checked before anything runs
    except ValueError as error:
        arguments.error(str(error))
    with cli.sweep_errors(arguments):
        paths, table = run_study(study, sweep_runner=run_sweep)
    if not table.empty:
        pooled = table[(table["task"] == "all") & (table["fault"] == "all")].sort_values(["system", "auc"],
                                                                                          ascending=[True, False])
        print(markdown_table(pooled, ["system", "score", "threshold", "n_loss", "detected_pct", "useful_pct",
                                      "lead_median_s", "false_alarms_per_hour", "false_alarms_per_hour_low",
                                      "false_alarms_per_hour_high", "healthy_hours", "auc"]))
    for name, path in paths.items():
        print(f"{name}: {path}")
    return table
