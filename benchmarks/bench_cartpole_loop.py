"""Cost of a cart-pole episode beside the NMPC's own solve time, compiled and in Python.

For Table I conditions that stay up and that escape (nominal d = 1 at M = 2 kg, d = 2, M = 0.2 kg,
M = 0.1 kg), each seed's 10 s episode is run through the compiled loop
(`mjcsd.cartpole_loop.run_compiled_episode`: plant substeps, noise, delay, the NMPC's C call and
the recorder in one numba kernel) and through `run_episode` (Python), alternately, after one
warm-up of each.  It prints the compiled loop's median episode wall time, the sum of its solves' C
time (the solver's own clock, `INFO` field ``solve_time_s``) and their ratio, which is what the
loop adds around the solver (1.0: nothing).  Much of that is the plant itself: each episode's
`mj_step` calls are timed again bare (`mujoco.mj_step(model, data, nstep)`, the same model and
count, from the episode's start state), so the rest is the loop's own cost (noise, delay, the
warm start, the recorder, the episode's set-up and record).  Then the Python loop's time over the
compiled one's, episode by episode, and whether both loops' outcomes agree.  The machine is shared: the ratios within one run are the figures.

    python benchmarks/bench_cartpole_loop.py [--seeds 3] [--duration 10]
"""

from __future__ import annotations

import argparse
import os
import time

import mujoco
import numpy as np

from mjcsd import cli
from mjcsd.parameters.cartpole import CONTROL_HOLD_STEPS
from mjcsd.studies.cartpole.config import destabilize_conditions, mass_conditions
from mjcsd.studies.cartpole.run import run_cartpole_episode
from mjcsd.systems.cartpole import CartPolePlant

CONDITIONS = ("d=1", "d=2", "M=0.2", "M=0.1")


def bare_steps_s(condition, steps: int) -> float:
    """Wall time [s] of `steps` bare `mj_step` calls of the condition's plant model, in C."""
    plant = CartPolePlant(condition.parameters(), initial_state=condition.initial_state)
    plant.reset(np.random.default_rng(0))
    started = time.perf_counter()
    mujoco.mj_step(plant.model, plant.data, nstep=steps)
    return time.perf_counter() - started


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=cli.int_in(1, cli.MAX_SEEDS, why="seeds per condition"), default=3)
    parser.add_argument("--duration", type=cli.float_in(0.02, cli.MAX_DURATION_S, why="at least one NMPC step"),
                        default=10.0, metavar="S")
    args = parser.parse_args(argv)
    by_name = {c.name: c for c in destabilize_conditions() + mass_conditions()}
    conditions = [by_name[name] for name in CONDITIONS]
    for compiled in (True, False):  # warm-up: numba's compilation and the solver's load
        run_cartpole_episode(conditions[0], 0, duration_s=0.2, compiled=compiled)
    rows = {True: [], False: []}
    for condition in conditions:
        for seed in range(args.seeds):
            for compiled in (True, False):
                started = time.perf_counter()
                record, solves = run_cartpole_episode(condition, seed, duration_s=args.duration, compiled=compiled)
                wall = time.perf_counter() - started
                rows[compiled].append((condition.name, seed, wall, float(np.sum(solves.solve_times_s)), len(solves.solve_times_s),
                                       record.outcome, bare_steps_s(condition, len(solves.solve_times_s) * CONTROL_HOLD_STEPS)))
    compiled_rows, python_rows = rows[True], rows[False]
    print(f"{len(compiled_rows)} episodes of up to {args.duration:g} s ({', '.join(CONDITIONS)} x {args.seeds} seeds)")
    walls = np.array([r[2] for r in compiled_rows])
    c_times = np.array([r[3] for r in compiled_rows])
    print(f"compiled loop: episode median {np.median(walls) * 1e3:.1f} ms, its solves' C time median "
          f"{np.median(c_times) * 1e3:.1f} ms; episode / C time: median {np.median(walls / c_times):.2f}x "
          f"(range {np.min(walls / c_times):.2f}-{np.max(walls / c_times):.2f}x)")
    bare = np.array([r[6] for r in compiled_rows])
    rest = walls - c_times - bare
    print(f"  of the episode (medians of the shares): the solves' C time {np.median(c_times / walls):.0%}, the "
          f"plant's mj_step (timed bare) {np.median(bare / walls):.0%}, the rest {np.median(rest / walls):.0%} "
          f"({np.median(rest / np.array([r[4] for r in compiled_rows])) * 1e6:.1f} us a control step); "
          f"episode / (C time + bare mj_step): median {np.median(walls / (c_times + bare)):.2f}x")
    python_walls = np.array([r[2] for r in python_rows])
    print(f"run_episode (Python): episode median {np.median(python_walls) * 1e3:.1f} ms; Python / compiled, "
          f"same episode: median {np.median(python_walls / walls):.2f}x")
    outcomes = {(r[0], r[1], r[5]) for r in compiled_rows}
    same = all((r[0], r[1], r[5]) in outcomes for r in python_rows)
    print(f"outcomes the same in both loops: {same}; solves per episode median "
          f"{np.median([r[4] for r in compiled_rows]):.0f}")
    print(f"(machine shared with other jobs; load average {os.getloadavg()[0]:.1f})")


if __name__ == "__main__":
    main()
