"""Frames per second of offscreen rendering of the quadrotor scene, with and without the speed settings.

Prints, for 640x480 (or ``--size``) frames of `assets/quadrotor/scene.xml` from the chase and wide cameras:
MuJoCo's renderer with the model's own visual settings (4x multisampling, 4096 shadow map,
shadows and reflections on) against `mjcsd.render`'s fast settings; the same with the scene
decorations (reference path, trail); and the whole video pipeline (`render_episode`: scene,
indicator panel, H.264 encoding).  Each figure is the median of ``--repeats`` timed runs, as
wall-clock frames/s and as frames per CPU second of this process (the encoder, ffmpeg in its own
process, is reported apart), since the machine may be shared: on one free core, frames per CPU
second is the wall-clock rate.  Mesa's llvmpipe renders in one thread (``LP_NUM_THREADS=0``,
set by `mjcsd._gl` unless already set).  The flight is replayed, not
simulated: a lemniscate of Gerono path with a level attitude.

With ``--workers-only`` it times just the whole video, serial (1 worker) against ``--workers`` processes, on
the same flight in the same run (alternating, median of ``--repeats``): wall-clock time and CPU time of
this process and its children (the workers and the encoder), and checks the two files are the same bytes.

    python benchmarks/bench_render.py [--frames 90] [--repeats 3] [--size 640x480] [--workers-only] [--workers N]
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

import mjcsd  # noqa: F401  (chooses the GL backend before mujoco is imported)
from mjcsd import cli
from mjcsd import render
from mjcsd.cli import render as video_flags
from mjcsd.assets import model_path
from mjcsd.episode import EpisodeRecord, IndicatorSettings

SCENE = model_path("quadrotor")
CONTROL_DT = 1 / 250  # [s] the quadrotor's control period (paper Section III-B-2)


def lemniscate_record(duration_s: float) -> EpisodeRecord:
    """A replayable record: the craft flies a 5 m lemniscate of Gerono at 2 m altitude, level."""
    t = CONTROL_DT * np.arange(1, int(round(duration_s / CONTROL_DT)) + 1)
    phase = 2 * np.pi * t / 8.0
    qpos = np.zeros((len(t), 7))
    qpos[:, 0] = 5 * np.cos(phase)
    qpos[:, 1] = 5 * np.sin(phase) * np.cos(phase)
    qpos[:, 2] = 2.0
    qpos[:, 3] = 1.0
    rng = np.random.default_rng(0)
    ac1 = np.clip(0.6 + 0.1 * rng.standard_normal((len(t), 4)), -1, 1)
    ac1[:26] = np.nan
    return EpisodeRecord(
        outcome="tracked", nominal_outcome="tracked", failure_time_s=None, failure_reason=None, time=t,
        log={"qpos": qpos}, monitored=np.zeros((len(t), 4)), ac1=ac1,
        indicator=IndicatorSettings(3, 24, ("rotor1", "rotor2", "rotor3", "rotor4")), seed=0,
        duration_s=duration_s, wall_time_s=0.0)


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)  # finished children: the encoder
    return usage.ru_utime + usage.ru_stime


def timed(function, repeats: int) -> tuple[float, float, float]:
    """Median (wall, this process's CPU, encoder CPU) seconds of `function()` over `repeats` runs after one warm-up."""
    function()
    walls, cpus, encoder = [], [], []
    for _ in range(repeats):
        wall, cpu, children = time.perf_counter(), time.process_time(), _children_cpu()
        function()
        walls.append(time.perf_counter() - wall)
        cpus.append(time.process_time() - cpu)
        encoder.append(_children_cpu() - children)
    return statistics.median(walls), statistics.median(cpus), statistics.median(encoder)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=cli.int_in(1, 10**5, why="frames per timed run"), default=90, help="frames per timed run (default 90)")
    parser.add_argument("--repeats", type=cli.int_in(1, cli.MAX_REPEATS, why="repeats of a measurement"), default=3, help="timed runs per figure (default 3)")
    parser.add_argument("--size", type=video_flags.video_size, default=render.DEFAULT_SIZE, metavar="WxH")
    parser.add_argument("--workers", type=cli.int_in(1, cli.MAX_JOBS, why="render processes"), default=render.usable_cores(),
                        help="processes of the parallel render (default: the usable cores)")
    parser.add_argument("--workers-only", action="store_true", help="time only serial against parallel video")
    args = parser.parse_args()
    available, reason = render.render_available()
    if not available:
        parser.exit(1, f"cannot benchmark rendering: {reason}\n")
    if args.workers_only:
        serial_against_parallel(args)
        return

    import mujoco

    model = mujoco.MjModel.from_xml_path(str(SCENE))
    width, height = args.size
    record = lemniscate_record(duration_s=args.frames / render.DEFAULT_FPS)
    times = render.frame_times(record, render.DEFAULT_FPS)[: args.frames]
    world_path = record.log["qpos"][:, :3]
    decorations = render.SceneDecorations(reference_path=world_path, trail=world_path,
                                          geom_rgba={"rotor3_prop": render.effectiveness_rgba(0.2)})
    print(f"{reason}; {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}; "
          f"{args.frames} frames per run, median of {args.repeats}")

    slow_times = times[: max(10, len(times) // 4)]  # the model's own settings are slow: fewer frames

    def model_defaults(camera: str, size: tuple[int, int]):
        def run():
            big = model.__copy__()
            big.vis.global_.offwidth, big.vis.global_.offheight = max(size[0], 1280), max(size[1], 720)
            data = mujoco.MjData(big)
            with mujoco.Renderer(big, height=size[1], width=size[0]) as renderer:
                for k in render.step_at(record, slow_times):
                    data.qpos[:] = record.log["qpos"][k]
                    mujoco.mj_forward(big, data)
                    renderer.update_scene(data, camera)
                    renderer.render()
        return run

    def fast(camera: str, size: tuple[int, int], decorated: bool):
        def run():
            for _ in render.render_frames(record, model, camera=camera, times=times, size=size,
                                          decorations=decorations if decorated else None):
                pass
        return run

    def video(camera: str, overlay: bool):
        def run():
            with tempfile.TemporaryDirectory() as folder:
                render.render_episode(record, model, Path(folder) / "bench.mp4", camera=camera, size=args.size,
                                      overlay=overlay, decorations=decorations, hold_s=0.0, progress=False,
                                      fault="LOE 80 % on rotor 3")
        return run

    scene_height = height - (render._layout(width, height, True)[1])
    cases = []
    for camera in ("chase", "wide"):
        cases += [
            (f"{camera:5s} scene {width}x{height}, model's visual settings", model_defaults(camera, (width, height))),
            (f"{camera:5s} scene {width}x{height}, fast settings", fast(camera, (width, height), False)),
            (f"{camera:5s} scene {width}x{height}, fast + decorations", fast(camera, (width, height), True)),
            (f"{camera:5s} scene {width}x{scene_height} (above the panel), fast + decorations",
             fast(camera, (width, scene_height), True)),
            (f"{camera:5s} video {width}x{height}, no panel (scene, encoding)", video(camera, False)),
            (f"{camera:5s} video {width}x{height} with panel (scene {width}x{scene_height}, panel, encoding)",
             video(camera, True)),
        ]
    panel = render.IndicatorPanel(record, width, height - scene_height, fault="LOE 80 % on rotor 3")
    cases.append((f"panel alone {width}x{height - scene_height}", lambda: [panel.draw(float(t)) for t in times]))
    for label, run in cases:
        frames = len(slow_times) if "model's visual settings" in label else len(times)
        wall, cpu, encoder = timed(run, args.repeats)
        line = f"  {label:80s} {frames / wall:6.1f} frames/s wall, {frames / max(cpu, 1e-9):6.1f} per CPU s"
        if encoder > 0:
            line += f" (the encoder process: {frames / encoder:6.1f} per CPU s)"
        print(line)


def serial_against_parallel(args) -> None:
    """Wall and CPU time of the whole video (scene, AC1 and spectrogram panels, encoding) with one
    worker and with `args.workers`, alternating, on the same flight."""
    import hashlib

    import mujoco

    model = mujoco.MjModel.from_xml_path(str(SCENE))
    record = lemniscate_record(duration_s=args.frames / render.DEFAULT_FPS)
    world_path = record.log["qpos"][:, :3]
    decorations = render.SceneDecorations(reference_path=world_path, trail=world_path)
    print(f"{render.render_available()[1]}; {render.usable_cores()} usable cores, load average "
          f"{os.getloadavg()[0]:.2f} (shared machine); {args.frames} frames of {args.size[0]}x{args.size[1]}, "
          f"median of {args.repeats}")
    results: dict[int, list[tuple[float, float]]] = {1: [], args.workers: []}
    digests = {}
    with tempfile.TemporaryDirectory() as folder:
        for repeat in range(args.repeats + 1):  # the first round warms caches and is not counted
            for workers in (1, args.workers):
                target = Path(folder) / f"bench{workers}.mp4"
                wall, cpu, children = time.perf_counter(), time.process_time(), _children_cpu()
                render.render_episode(record, model, target, camera="chase", size=args.size, hold_s=0.0,
                                      progress=False, decorations=decorations, workers=workers,
                                      fault="LOE 80 % on rotor 3")
                if repeat:
                    results[workers].append((time.perf_counter() - wall,
                                             time.process_time() - cpu + _children_cpu() - children))
                digests[workers] = hashlib.sha256(target.read_bytes()).hexdigest()
    (serial_wall, serial_cpu), (parallel_wall, parallel_cpu) = (
        tuple(statistics.median(v) for v in zip(*results[w])) for w in (1, args.workers))
    print(f"  serial:     {serial_wall:6.2f} s wall, {serial_cpu:6.2f} s CPU ({args.frames / serial_wall:5.1f} frames/s)")
    print(f"  {args.workers} workers: {parallel_wall:6.2f} s wall, {parallel_cpu:6.2f} s CPU "
          f"({args.frames / parallel_wall:5.1f} frames/s)")
    print(f"  parallel / serial: {parallel_wall / serial_wall:.2f}x wall, {parallel_cpu / serial_cpu:.2f}x CPU; "
          f"files {'identical' if digests[1] == digests[args.workers] else 'DIFFERENT'}; "
          f"load average now {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
