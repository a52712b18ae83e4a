"""The command ``python experiments/quad_side_by_side.py``: two of Section IV's flights, same
seed, side by side in one video on one time axis, each with its AC1 lanes and its gyro
spectrogram: healthy beside a cut blade (``--compare damage``) or the paper's signal chain
beside the real flight controller's (``--compare chain``)."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from typing import Sequence

from mjcsd import cli, render
from mjcsd.cli import render as video_flags
from mjcsd.studies.quadrotor.outputs import flight_view
from mjcsd.studies.real_craft.config import (CHAINS, DAMAGE_VARIANTS, PAPER_CHAIN, REAL_CHAIN, TASKS,
                                             RealCraftCondition)
from mjcsd.studies.real_craft.run import blade_damage, fly_condition, signal_chain
from mjcsd.systems.quadrotor import CHASE_CAMERA, WIDE_CAMERA

DEFAULT_LOE = 0.215  # the paper's larger cut (Section IV: LOE 14.6 % and 21.5 %)
DEFAULT_DURATION_S = 10.0  # [s] long enough for the AC1 window and a few seconds of spectrum
MAX_DURATION_S = 120.0  # [s] a side-by-side video of longer flights is better cut from a study


def parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="quad_side_by_side.py",
        description="Two Section IV flights side by side, same seed: healthy and cut blade (--compare damage), "
                    "or the paper's chain and the real flight controller's (--compare chain); each with its AC1 "
                    "lanes and its gyro spectrogram with the damaged rotor's 1P lines.")
    parser.add_argument("--compare", choices=("damage", "chain"), default="damage",
                        help="what differs between the two flights (default: damage)")
    parser.add_argument("--task", choices=TASKS, default="hover", help="the flight (default: hover)")
    parser.add_argument("--loe", type=cli.fraction_open, default=DEFAULT_LOE, metavar="F",
                        help=f"loss of effectiveness of the cut rotor (default {DEFAULT_LOE:g}, the paper's larger cut)")
    parser.add_argument("--damage", choices=[d for d in DAMAGE_VARIANTS if d != "none"], default="all",
                        help="the cut blade's damage terms (default: all)")
    parser.add_argument("--chain", choices=CHAINS, default=REAL_CHAIN,
                        help=f"signal chain of both flights with --compare damage (default {REAL_CHAIN})")
    parser.add_argument("--rotor", type=cli.rotor_number, default=RealCraftCondition().damaged_rotor, metavar="I",
                        help="the damaged rotor (default 3, the paper's aft-left)")
    parser.add_argument("--duration", type=cli.float_in(1.0, MAX_DURATION_S), default=DEFAULT_DURATION_S, metavar="S",
                        help=f"flight length in s (default {DEFAULT_DURATION_S:g})")
    parser.add_argument("--seed", type=cli.non_negative_int, default=0, help="seed of both flights (default 0)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    video_flags.add_video_arguments(parser, default_on=True, cameras=(CHASE_CAMERA, WIDE_CAMERA),
                                    default_camera=CHASE_CAMERA, spectrum=False)
    parser.set_defaults(size=(1280, 720))
    return parser


def conditions(args: argparse.Namespace) -> list[tuple[str, RealCraftCondition]]:
    cut = RealCraftCondition(task=args.task, loss_of_effectiveness=args.loe, damage=args.damage, chain=args.chain,
                             damaged_rotor=args.rotor, duration_s=args.duration)
    if args.compare == "damage":
        healthy = dataclasses.replace(cut, loss_of_effectiveness=0.0, damage="none")
        return [("healthy", healthy), (f"cut blade, LOE {100 * args.loe:g} % ({args.damage})", cut)]
    return [(f"{chain} chain", dataclasses.replace(cut, chain=chain)) for chain in (PAPER_CHAIN, REAL_CHAIN)]


def main(argv: Sequence[str] | None = None) -> int:
    arguments = parser()
    args = arguments.parse_args(argv)
    if args.no_video:
        arguments.error("--no-video leaves nothing to do: the comparison is a video")
    try:
        pairs = conditions(args)
    except ValueError as error:
        arguments.error(str(error))
    from mjcsd.flight import flight_model

    views = []
    for label, condition in pairs:
        record = fly_condition(condition, args.seed)
        model = flight_model(condition.flight_config(), chain=signal_chain(condition), damage=blade_damage(condition))
        # what the firmware's gyro sees before its RPM notches (the paper chain: the rates)
        signal = "gyro_averaged" if "gyro_averaged" in record.log else "body_rates"
        views.append(flight_view(record, model, camera=args.camera, spectrum=signal, label=f"{label}: {record.outcome}"))
    names = {"damage": f"healthy_vs_loe{args.loe:g}_{args.damage}_{args.chain}", "chain": f"paper_vs_real_loe{args.loe:g}"}
    target = Path(args.video) if args.video else render.renders_dir() / (
        f"side_by_side_{args.task}_{names[args.compare]}_seed{args.seed}.mp4")
    try:
        render.render_side_by_side(*views, target, fps=args.fps, size=args.size, workers=args.render_workers,
                                   progress=not args.quiet)
    except render.RenderUnavailable as error:
        print(f"no video: {error}", file=sys.stderr)
        return 1
    print(f"wrote {target}")
    return 0
