"""Benchmark: the wall time of the whole of Table I and the NMPC solve times recorded in its runs.

Runs both cart-pole experiments of Table I (Section III-A-3: 6 d values; Section III-A-4: 6 cart
mass rows, plus the 3 noise-free baseline runs), 100 seeds and 10 s each by default, into a fresh
store (nothing is resumed), with ``--jobs 2``; prints the wall time, episodes per second, the
median and 95th percentile of the NMPC solve time over every solve of every run, and the
reproduced table beside the paper's.  On a shared machine the wall time is pessimistic.

    python benchmarks/bench_cartpole_table.py            # the whole table, --jobs 2
    python benchmarks/bench_cartpole_table.py --seeds 10 # a quicker look
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from mjcsd import cli
from mjcsd.studies.cartpole.analysis import markdown_table
from mjcsd.studies.cartpole.config import (DEFAULT_DURATION_S, SEEDS_PER_CONDITION, destabilize_conditions,
                                           mass_conditions)
from mjcsd.studies.cartpole.study import run_study


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=cli.int_in(1, cli.MAX_SEEDS, why="seeds per condition"), default=SEEDS_PER_CONDITION, metavar="N")
    parser.add_argument("--duration", type=cli.float_in(0.0, cli.MAX_DURATION_S, open_minimum=True), default=DEFAULT_DURATION_S, metavar="S")
    parser.add_argument("--jobs", type=cli.int_in(1, cli.MAX_JOBS), default=2, metavar="K")
    parser.add_argument("--out", type=cli.out_folder, default=None, metavar="DIR",
                        help="where to write (must not hold earlier runs; default: a new temp folder)")
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args(argv)
    out = Path(tempfile.mkdtemp(prefix="bench_cartpole_")) if args.out is None else args.out
    if any(out.glob("*/runs/runs/*.json")):
        parser.error(f"--out {out} holds runs already; the benchmark needs a fresh folder")
    seeds = list(range(args.seeds))
    options = {"jobs": args.jobs, "backend": "process", "progress": not args.quiet}
    experiments = {"destabilize": destabilize_conditions(), "mass": mass_conditions()}

    started = time.perf_counter()
    tables, results = {}, []
    for name, conditions in experiments.items():
        tables[name], frame = run_study(conditions, seeds, out=out / name, duration_s=args.duration,
                                        sweep_options=options, title=f"Table I ({name})")
        results.append(frame)
    wall = time.perf_counter() - started

    episodes = sum(len(frame) for frame in results)
    simulated = sum(float(frame["simulated_s"].sum()) for frame in results)
    solves = np.concatenate([np.concatenate([np.asarray(v, dtype=float) for v in frame["solve_times_us"]])
                             for frame in results]) / 1000.0
    episode_wall = np.concatenate([frame["wall_time_s"].to_numpy(dtype=float) for frame in results])
    print(f"machine: {platform.node()} {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} at the end (shared machine)")
    print(f"Table I: {episodes} episodes of up to {args.duration:g} s ({simulated:.0f} s simulated), "
          f"--jobs {args.jobs}")
    print(f"wall time: {wall:.1f} s ({wall / 60:.2f} min); {episodes / wall:.2f} episodes/s; "
          f"target <= 300 s for 100 seeds")
    print(f"episode wall time per worker: median {np.median(episode_wall):.3f} s, "
          f"p95 {np.percentile(episode_wall, 95):.3f} s")
    print(f"NMPC solve time over {len(solves)} solves: median {np.median(solves):.3f} ms, "
          f"p95 {np.percentile(solves, 95):.3f} ms, max {solves.max():.2f} ms")
    not_converged = sum(int(frame["solves_not_converged"].sum()) for frame in results)
    print(f"solves that did not converge: {not_converged} of {len(solves)}")
    for name, conditions in experiments.items():
        print()
        print(markdown_table(tables[name], conditions, title=f"Table I ({name})"), end="")
    print(f"\noutputs in {out}")


if __name__ == "__main__":
    main()
