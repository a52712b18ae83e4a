"""Speed of the blade-vibration study: wall time of one 20 s flight per kind of plant, through the
compiled loop the study flies (`fly_condition`) and the Python path (`fly_vibration`), alternated
flight by flight so that both see the same load, and of the default study on the cores given.

Kinds: the quadrotor study's plain plant (250 Hz physics), the study's scale-0 plant (4 kHz
physics, no imbalance), with the default imbalance, and with the imbalance and the gyro filter
(the filter steps MuJoCo one substep per call).  Each figure is the median of `--repeats`
flights (hover, LOE 21.5 %) after one warm-up flight of each.  `--study` also times `experiments/quad_vibration.py` with its
default grid and `--seeds N` into a fresh temp folder.  The machine is shared: the load average
is printed beside the figures.

    python benchmarks/bench_vibration.py [--repeats 3] [--duration 20] [--study] [--seeds 1] [--jobs 2]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from mjcsd import cli
from mjcsd.studies.quadrotor.run import build_flight, fly, fly_built
from mjcsd.tasks.quadrotor import FlightConfig
from mjcsd.studies.vibration.config import VibrationCondition
from mjcsd.studies.vibration.run import fly_condition, fly_vibration

ROOT = Path(__file__).resolve().parents[1]
LOSS = 0.215


def _time_pair(python, compiled, repeats: int) -> tuple[float, float]:
    """Median wall time [s] of each, flown alternately with the same seeds (one warm-up each)."""
    python(0), compiled(0)
    times = {python: [], compiled: []}
    for seed in range(repeats):
        for fly_one in (python, compiled):
            started = time.perf_counter()
            fly_one(seed)
            times[fly_one].append(time.perf_counter() - started)
    return statistics.median(times[python]), statistics.median(times[compiled])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=cli.int_in(1, cli.MAX_REPEATS, why="repeats of a measurement"), default=3)
    parser.add_argument("--duration", type=cli.float_in(0.0, cli.MAX_DURATION_S, open_minimum=True), default=20.0)
    parser.add_argument("--study", action="store_true", help="also time the default study")
    parser.add_argument("--seeds", type=cli.int_in(1, cli.MAX_SEEDS, why="seeds per condition"), default=1, help="seeds of the timed study (default: 1)")
    parser.add_argument("--jobs", type=cli.int_in(1, cli.MAX_JOBS), default=2)
    args = parser.parse_args()
    print(f"load average before: {os.getloadavg()[0]:.2f}")
    plain = FlightConfig(loss_of_effectiveness=LOSS, duration_s=args.duration)
    kinds = {
        "plain plant, 250 Hz (quadrotor study)": (lambda seed: fly_built(build_flight(plain), seed),
                                                  lambda seed: fly(plain, seed)),
    }
    for label, scale, filtered in (("scale 0, 4 kHz", 0.0, False), ("imbalance x1, 4 kHz", 1.0, False),
                                   ("imbalance x1 + gyro filter, 4 kHz", 1.0, True)):
        condition = VibrationCondition(loss_of_effectiveness=LOSS, imbalance_scale=scale, gyro_filter=filtered,
                                       duration_s=args.duration)
        kinds[label] = (lambda seed, condition=condition: fly_vibration(condition, seed),
                        lambda seed, condition=condition: fly_condition(condition, seed))
    for label, (python, compiled) in kinds.items():
        python_s, compiled_s = _time_pair(python, compiled, args.repeats)
        print(f"{label:36s} per {args.duration:g} s flight: Python {python_s:6.2f} s, compiled {compiled_s:6.3f} s "
              f"({python_s / compiled_s:5.1f}x faster; {args.duration / compiled_s:5.0f}x real time)")
    if args.study:
        with tempfile.TemporaryDirectory() as folder:
            started = time.perf_counter()
            subprocess.run([sys.executable, str(ROOT / "experiments" / "quad_vibration.py"), "--seeds", str(args.seeds),
                            "--jobs", str(args.jobs), "--duration", str(args.duration), "--quiet", "--out", folder],
                           check=True, stdout=subprocess.DEVNULL)
            seconds = time.perf_counter() - started
        print(f"default study, {args.seeds} seed(s), --jobs {args.jobs}: {seconds:.0f} s "
              f"({seconds / args.seeds:.0f} s per seed)")
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
