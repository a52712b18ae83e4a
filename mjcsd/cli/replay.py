"""The command ``python experiments/replay_log.py LOG``: a blackbox log's flight replayed in the
MuJoCo scene of the logs' craft (TU Delft's 3-inch airframe, `mjcsd.parameters.airframes`) with the AC1 and spectrogram panels computed from the log
(`mjcsd.render.replay`), optionally beside a second log (``--beside``) on one time axis."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence

from mjcsd import cli, render
from mjcsd.cli import render as video_flags
from mjcsd.parameters.airframes import AIRFRAMES, TUDELFT_3INCH
from mjcsd.render.replay import ReplaySettings, log_record, replay_view

MAX_LOG_INDEX = 1000  # a blackbox file holds one log per arming; more is a typing mistake
MAX_LOG_TIME_S = 1e6  # [s] a blackbox clock runs from power-on: days of it is a typing mistake


def _existing_file(text: str) -> Path:
    path = Path(text).expanduser()
    if not path.is_file():
        raise argparse.ArgumentTypeError(f"no log file {text!r}")
    return path


def parser() -> argparse.ArgumentParser:
    settings = ReplaySettings()
    parser = argparse.ArgumentParser(
        prog="replay_log.py",
        description="Replay a real blackbox log's flight in the quadrotor scene: pose from the log's motion "
                    "capture (or estimate), rotor discs from its rotor speeds, the AC1 of a rotor-speed field "
                    f"(resampled to {settings.rate_hz:g} Hz, D={settings.detrend_window}, W={settings.window}, as the "
                    "paper's real-craft section) and the gyro's spectrogram, in the log's seconds, gaps shaded.")
    parser.add_argument("log", type=_existing_file, metavar="LOG", help="blackbox log file (.BFL, .BBL)")
    parser.add_argument("--index", type=cli.int_in(0, MAX_LOG_INDEX), default=None, metavar="K",
                        help="which log of the file (default: the longest)")
    parser.add_argument("--beside", type=_existing_file, default=None, metavar="LOG2",
                        help="a second log replayed beside the first, same settings, one time axis from each log's start")
    parser.add_argument("--rotor-speeds", default=settings.rotor_speeds, metavar="FIELD",
                        help=f"rotor-speed field whose AC1 is shown (default {settings.rotor_speeds}; "
                             "omegaUnfiltered: the raw telemetry)")
    parser.add_argument("--position", choices=("extPos", "pos"), default=settings.position,
                        help=f"position field: extPos (motion capture) or pos (estimate); default {settings.position}")
    parser.add_argument("--spectrum", default=settings.spectrum, metavar="FIELD",
                        help=f"field of the spectrogram panel (default {settings.spectrum}; 'none': no panel)")
    parser.add_argument("--airframe", choices=tuple(AIRFRAMES), default=TUDELFT_3INCH.name,
                        help=f"the craft drawn in the scene (default {TUDELFT_3INCH.name}, the logs' craft; "
                             "only the picture: every panel comes from the log)")
    parser.add_argument("--rotor", type=cli.rotor_number, default=3, metavar="I",
                        help="rotor drawn bold and whose 1P lines the spectrogram shows (default 3, the paper's aft-left)")
    parser.add_argument("--alarm-threshold", type=cli.float_in(-1.0, 1.0), default=None, metavar="AC1",
                        help="alarm when the largest rotor's AC1 exceeds this (default: no alarm)")
    parser.add_argument("--from", dest="start_s", type=cli.float_in(0.0, MAX_LOG_TIME_S), default=None, metavar="S",
                        help="replay from this log time in s (default: the first row)")
    parser.add_argument("--to", dest="end_s", type=cli.float_in(0.0, MAX_LOG_TIME_S), default=None, metavar="S",
                        help="replay up to this log time in s (default: the last row)")
    video_flags.add_video_arguments(parser, default_on=True, cameras=("chase", "wide"), default_camera="chase",
                                   spectrum=False)
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    return parser


def _record(path: Path, index: int | None, settings: ReplaySettings):
    from mjcsd.logs import read_log

    logs = read_log(path)
    if index is None:
        log = max(logs, key=len)
    elif index < len(logs):
        log = logs[index]
    else:
        raise ValueError(f"{path} holds {len(logs)} log(s); --index {index} is out of range")
    return log_record(log, settings)


def main(argv: Sequence[str] | None = None) -> int:
    arguments = parser()
    args = arguments.parse_args(argv)
    if args.no_video:
        arguments.error("--no-video leaves nothing to do: the replay is a video")
    try:
        settings = ReplaySettings(rotor_speeds=args.rotor_speeds, position=args.position,
                                  spectrum=None if args.spectrum == "none" else args.spectrum,
                                  alarm_threshold=args.alarm_threshold, start_s=args.start_s, end_s=args.end_s)
    except ValueError as error:
        arguments.error(str(error))
    from mjcsd.systems.quadrotor import load_model

    model = load_model(AIRFRAMES[args.airframe], damage_actuators=False)
    try:
        records = [_record(path, args.index, settings) for path in [args.log] + ([args.beside] if args.beside else [])]
    except ValueError as error:  # includes mjcsd.logs.LogError
        arguments.error(str(error))
    views = [replay_view(record, model, camera=args.camera, rotor=args.rotor, label=path.name if args.beside else None)
             for record, path in zip(records, [args.log, args.beside])]
    if args.beside:  # one time axis: each log from its own start
        for view in views:
            start = view.record.metadata["start_time_s"]
            view.record = _shifted(view.record, -start)
    stem = "_".join(Path(p).stem for p in [args.log] + ([args.beside] if args.beside else []))
    target = Path(args.video) if args.video else render.renders_dir() / f"replay_{stem}.mp4"
    try:
        render.render_views(views, target, fps=args.fps, size=args.size, workers=args.render_workers,
                            progress=not args.quiet)
    except render.RenderUnavailable as error:
        print(f"no video: {error}", file=sys.stderr)
        return 1
    print(f"wrote {target}")
    return 0


def _shifted(record, offset_s: float):
    """The record with its clock moved by `offset_s` [s] (its gaps, alarm and start with it)."""
    import dataclasses

    metadata = dict(record.metadata)
    metadata["start_time_s"] = metadata["start_time_s"] + offset_s
    metadata["gaps_s"] = [(a + offset_s, b + offset_s) for a, b in metadata.get("gaps_s", [])]
    if "alarm_time_s" in metadata:
        metadata["alarm_time_s"] += offset_s
    metadata["time_offset_s"] = offset_s
    return dataclasses.replace(record, time=record.time + offset_s, duration_s=record.duration_s + offset_s,
                               metadata=metadata)
