"""Where a solve of the default NMPC spends its time, and the floor that leaves: the parts of an
iteration timed in C, and the iterations' path from the shifted start.

It records the default variant's closed-loop solves of `bench_nmpc.py`'s episodes (the Table I
conditions), compiles the solver's own translation unit with a timing harness appended
(`benchmarks/nmpc_parts.c`, so the driver's internal functions are called as a solve calls them,
with the same compiler flags), and times at every 10th recorded solve's inputs (fastest of 3
means of 50 repetitions): an evaluation with the Gauss-Newton system (an accepted iteration), the
cost alone (a start, a rejected step, the final states), the horizon's 80 RK4 steps with
Jacobians and without, chained as a simulation and from independent states.  Then, for the
solves that take the median number of iterations, the distance of each iterate from the
converged moves (the solver stopped after 1, 2, ... iterations): the path that sets the count.
The last line is the resulting floor: (iterations + 1) evaluations at the measured costs.

    python benchmarks/bench_nmpc_parts.py [--seconds 10] [--seeds 2]
"""

from __future__ import annotations

import argparse
import ctypes
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from mjcsd import cli
from mjcsd.control import _nmpc_build
from mjcsd.control.nmpc import NMPCConfig

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_nmpc_replay import INPUTS, record, replay  # noqa: E402

HARNESS = Path(__file__).resolve().with_name("nmpc_parts.c")
PARTS = (
    "evaluate with the Gauss-Newton system",
    "evaluate, the cost only",
    "80 RK4 steps with Jacobians, chained, composed (model_step)",
    "80 RK4 steps with Jacobians, independent states",
    "80 RK4 steps without Jacobians, chained",
    "80 RK4 steps without Jacobians, independent states",
)


def build_harness(folder: str) -> ctypes.CDLL:
    """The solver's source with the timing harness appended, compiled as the solver is."""
    source = Path(folder) / "nmpc_parts.c"
    source.write_text(_nmpc_build.solver_source() + HARNESS.read_text(encoding="utf-8"), encoding="utf-8")
    library = Path(folder) / "nmpc_parts.so"
    subprocess.run(["gcc", *_nmpc_build.compile_flags(), "-o", str(library), str(source), "-lm"], check=True)
    harness = _nmpc_build._bind(ctypes.CDLL(str(library)))
    harness.mjcsd_bench_part.restype = ctypes.c_double
    harness.mjcsd_bench_part.argtypes = [ctypes.POINTER(_nmpc_build.SolveArguments), ctypes.c_int, ctypes.c_int]
    return harness


def part_times(harness: ctypes.CDLL, solves: list[dict]) -> np.ndarray:
    """(parts, solves) fastest-of-3 mean time [s] of each part at each solve's inputs."""
    times = np.zeros((len(PARTS), len(solves)))
    for column, solve in enumerate(solves):
        arrays = {name: solve[name].copy() for name in INPUTS}
        arrays.update(u_out=np.zeros_like(solve["u_init"]), states_out=np.zeros_like(solve["nodes_init"]),
                      nodes_out=np.zeros_like(solve["nodes_init"]), info=np.zeros(len(_nmpc_build.INFO_FIELDS)))
        prepared = _nmpc_build.PreparedSolve(harness, **{k: v for k, v in solve.items() if k not in INPUTS}, **arrays)
        for part in range(len(PARTS)):
            times[part, column] = min(harness.mjcsd_bench_part(ctypes.byref(prepared.arguments), 50, part)
                                      for _ in range(3))
    return times


def iterate_path(library: ctypes.CDLL, solve: dict, iterations: int) -> list[float]:
    """Largest |move - converged move| [N] at the start and after each of `iterations` iterations."""
    converged = np.frombuffer(replay(library, solve, repeats=1)[0][:8 * len(solve["u_init"])])
    path = [float(np.abs(solve["u_init"] - converged).max())]
    for limit in range(1, iterations + 1):
        moves = np.frombuffer(replay(library, {**solve, "max_iterations": limit}, repeats=1)[0][:8 * len(solve["u_init"])])
        path.append(float(np.abs(moves - converged).max()))
    return path


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=cli.float_in(0.0, cli.MAX_DURATION_S, open_minimum=True), default=10.0,
                        help="episode length [s]")
    parser.add_argument("--seeds", type=cli.int_in(1, cli.MAX_SEEDS, why="seeds per condition"), default=2,
                        help="noisy episodes per condition")
    args = parser.parse_args(argv)

    solves, _ = record(args.seeds, args.seconds, variants=(NMPCConfig(),))
    library = _nmpc_build.load_solver()
    iterations = np.array([np.frombuffer(replay(library, s, repeats=1)[0][-8 * len(_nmpc_build.INFO_FIELDS):])[0]
                           for s in solves]).astype(int)
    with tempfile.TemporaryDirectory() as folder:
        times = part_times(build_harness(folder), solves[::10])
    medians = np.median(times, axis=1) * 1e6
    print(f"{len(solves)} closed-loop solves of the default variant; parts timed at {times.shape[1]} of them "
          f"(gcc {' '.join(_nmpc_build.compile_flags())}), median over those solves:")
    for name, value in zip(PARTS, medians):
        print(f"  {name:62s} {value:6.1f} us")
    median_iterations = int(np.median(iterations))
    print(f"iterations per solve: median {median_iterations}, p95 {np.percentile(iterations, 95):.0f}, "
          f"max {iterations.max()}")
    typical = [s for s, n in zip(solves, iterations) if n == median_iterations][::25][:8]
    print(f"largest |move - converged move| [N] from the shifted start, then after each iteration "
          f"({len(typical)} solves of {median_iterations} iterations):")
    for solve in typical:
        print("  " + "  ".join(f"{d:8.1e}" for d in iterate_path(library, solve, median_iterations)))
    accepted, cost_only = medians[0], medians[1]
    print(f"floor at the median: {median_iterations} iterations x {accepted:.1f} us + the final states "
          f"{cost_only:.1f} us = {median_iterations * accepted + cost_only:.0f} us of C; with the Jacobians free "
          f"(the simulation alone, {medians[4]:.1f} us a pass) {(median_iterations + 1) * medians[4]:.0f} us")
    print(f"(machine shared with other jobs; load average {os.getloadavg()[0]:.1f})")


if __name__ == "__main__":
    main()
