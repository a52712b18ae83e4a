"""The video flags of the experiment scripts and the command ``python -m mjcsd.cli.render``.

`add_video_arguments` adds ``--video PATH --fps --size WxH --camera --render-workers N`` and
``--no-video`` or ``--video-seeds``; `video_request` and `video_seeds` read them back.  What they drive (replay,
the panel, where a video goes, the frame-size and frame-rate limits) is `mjcsd.render`.
"""

from __future__ import annotations

import argparse
from typing import Sequence

from mjcsd import render
from mjcsd.cli.common import check_output_file, float_in, int_in, size_wh
from mjcsd.render import DEFAULT_FPS, DEFAULT_SIZE, MAX_FPS, MAX_VIDEO_SIDE

MAX_RENDER_WORKERS = 256  # more processes than any machine's cores is a typing mistake
SPECTRUM_SIGNALS = {"gyro": "body_rates", "rotor-speed": "rotor_speeds_measured"}  # --spectrum: log names


def video_size(text: str) -> tuple[int, int]:
    """``WIDTHxHEIGHT`` for a video: both even (H.264 4:2:0), at least 64x64 and at most 4096x4096 px."""
    width, height = size_wh(text)
    if width < 64 or height < 64:
        raise argparse.ArgumentTypeError(f"video size must be at least 64x64, got {text!r}")
    if width > MAX_VIDEO_SIDE or height > MAX_VIDEO_SIDE:
        raise argparse.ArgumentTypeError(f"video size must be at most {MAX_VIDEO_SIDE}x{MAX_VIDEO_SIDE}, got {text!r}")
    if width % 2 or height % 2:
        raise argparse.ArgumentTypeError(f"video width and height must be even (H.264), got {text!r}")
    return width, height


def video_file(text: str) -> str:
    """A path a video file can be written to (not a folder, not under a file, writable); kept as given."""
    try:
        check_output_file(text)
        return text
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def add_video_arguments(parser: argparse.ArgumentParser, *, default_on: bool,
                        cameras: Sequence[str] = (), default_camera: str | None = None, spectrum: bool = True) -> None:
    """Add the video flags: ``--video PATH --fps --size WxH --camera`` and ``--no-video`` or ``--video-seeds``.

    Single-run scripts (`default_on`) render unless ``--no-video``; sweeps render nothing unless
    ``--video-seeds K`` (the first K seeds of each condition).  `cameras` limits ``--camera``.
    """
    group = parser.add_argument_group("video")
    if default_on:
        group.add_argument("--no-video", action="store_true", help="do not render a video")
        group.add_argument("--video", metavar="PATH", default=None, type=video_file,
                           help="video file (default: renders/<experiment>_<parameters>_seed<k>.mp4)")
    else:
        group.add_argument("--video-seeds", metavar="K", type=int_in(0, 10_000), default=0,
                           help="render videos of the first K seeds of each condition (default 0: none)")
    group.add_argument("--fps", type=float_in(0.0, MAX_FPS, open_minimum=True), default=DEFAULT_FPS,
                       help=f"video frames per second; real time at any fps (default {DEFAULT_FPS:g})")
    group.add_argument("--size", type=video_size, default=DEFAULT_SIZE, metavar="WxH",
                       help=f"video frame size in pixels, panel included (default {DEFAULT_SIZE[0]}x{DEFAULT_SIZE[1]})")
    group.add_argument("--camera", choices=list(cameras) or None, default=default_camera,
                       help="camera to render from" + (f" (default {default_camera})" if default_camera else ""))
    add_render_workers_argument(group)
    if not spectrum:
        return
    group.add_argument("--spectrum", choices=tuple(SPECTRUM_SIGNALS), default=None,
                       help="add a spectrogram panel of this signal with the damaged rotor's 1P lines "
                            "(gyro: the body rates; rotor-speed: the measured rotor speeds; default: none)")


def spectrum_signal(args: argparse.Namespace) -> str | None:
    """The log name ``--spectrum`` asks for (None: no spectrogram)."""
    choice = getattr(args, "spectrum", None)
    return None if choice is None else SPECTRUM_SIGNALS[choice]


def add_study_video_arguments(group) -> None:
    """A study's ``--fps``, ``--size WxH`` and ``--render-workers`` (its worst-flight videos)."""
    group.add_argument("--fps", type=float_in(0.0, MAX_FPS, open_minimum=True), default=DEFAULT_FPS,
                       help=f"video frames per second (default {DEFAULT_FPS:g})")
    group.add_argument("--size", type=video_size, default=DEFAULT_SIZE, metavar="WxH",
                       help=f"video frame size (default {DEFAULT_SIZE[0]}x{DEFAULT_SIZE[1]})")
    add_render_workers_argument(group)


def add_render_workers_argument(group) -> None:
    """``--render-workers N``: processes rendering the frames (default: the usable cores)."""
    cores = render.usable_cores()
    group.add_argument("--render-workers", metavar="N", type=int_in(1, MAX_RENDER_WORKERS), default=cores,
                       help=f"processes rendering the video's frames, each with its own GL context; the file is "
                            f"the same for any N (default: the usable cores, {cores} here)")


def video_request(args: argparse.Namespace) -> bool:
    """Whether a single-run script should render (after `add_video_arguments(default_on=True)`)."""
    return not getattr(args, "no_video", False)


def video_seeds(args: argparse.Namespace, seeds: Sequence[int]) -> list[int]:
    """The seeds of a condition to render (after `add_video_arguments(default_on=False)`)."""
    return list(seeds)[: getattr(args, "video_seeds", 0)]


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m mjcsd.cli.render``: say how this machine renders; ``--clip PATH`` also writes a test video."""
    parser = argparse.ArgumentParser(prog="python -m mjcsd.cli.render", description=main.__doc__.split(":", 1)[1].strip())
    parser.add_argument("--clip", metavar="PATH", type=video_file,
                        help="write a 2-second test video of the quadrotor scene here")
    args = parser.parse_args(argv)
    available, reason = render.render_available()
    print(("renders: " if available else "cannot render: ") + reason)
    if not available:
        return 1
    if args.clip:
        path = render.write_test_clip(args.clip)
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main())
