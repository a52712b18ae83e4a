"""Overhead of mjcsd.sweep per run: serial vs the process pool (vs a local Dask cluster), runs/s.

A trivial run function (returns a two-field summary in microseconds) makes the sweep's own cost
visible: the serial figure is the store's cost per run (one atomic JSON write with fsync, the
record and the table); the process figures add pickling, the pool's queues and the workers'
start-up (spawned interpreters), reported separately as the time of a one-run sweep.  A second
pass with runs that sleep (no CPU) shows how much of the parallelism the pool delivers when
the runs are long enough to matter.  Every figure is the median of --repeats sweeps into a fresh
store.  Run: ``.venv/bin/python benchmarks/bench_sweep.py [--runs N] [--repeats R] [--dask]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

from mjcsd import cli
from mjcsd.sweep import RunSpec, grid, run_sweep


def trivial(spec: RunSpec) -> dict:
    return {"outcome": "stable", "value": spec.seed}


def sleeper(spec: RunSpec) -> dict:
    time.sleep(spec.params["sleep_s"])
    return {"outcome": "stable", "value": spec.seed}


def median_sweep_seconds(run_fn, specs, repeats: int, **options) -> float:
    times = []
    for _ in range(repeats):
        with tempfile.TemporaryDirectory(prefix="bench_sweep_") as folder:
            start = time.perf_counter()
            run_sweep(run_fn, specs, Path(folder) / "store", progress=False, **options)
            times.append(time.perf_counter() - start)
    return statistics.median(times)


def median_resume_seconds(specs, repeats: int) -> float:
    with tempfile.TemporaryDirectory(prefix="bench_sweep_") as folder:
        store = Path(folder) / "store"
        run_sweep(trivial, specs, store, backend="serial", progress=False)
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            run_sweep(trivial, specs, store, backend="serial", progress=False)
            times.append(time.perf_counter() - start)
    return statistics.median(times)


def report(label: str, runs: int, seconds: float) -> None:
    print(f"{label:<34} {runs / seconds:8.1f} runs/s  {1e3 * seconds / runs:8.2f} ms/run  ({seconds:6.2f} s)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=cli.int_in(1, 10**6, why="runs per sweep"), default=400, help="runs per sweep (default: 400)")
    parser.add_argument("--repeats", type=cli.int_in(1, cli.MAX_REPEATS, why="repeats of a measurement"), default=3, help="sweeps per figure (default: 3)")
    parser.add_argument("--sleep-runs", type=cli.int_in(1, 10**5, why="runs per sweep"), default=40,
                        help="runs in the sleeping pass (default: 40)")
    parser.add_argument("--sleep-ms", type=cli.float_in(0.0, 60_000.0, open_minimum=True, why="a minute at most"), default=50.0,
                        help="how long each run of the sleeping pass sleeps (default: 50 ms)")
    parser.add_argument("--dask", action="store_true", help="also time a local Dask cluster (processes)")
    args = parser.parse_args()
    cores = cli.default_jobs()
    print(f"python {platform.python_version()}, {cores} cores available, "
          f"load average {os.getloadavg()[0]:.2f} (shared machine); median of {args.repeats} sweeps\n")

    specs = grid({"trivial": {}}, args.runs)
    print(f"trivial run function, {args.runs} runs per sweep:")
    report("serial", args.runs, median_sweep_seconds(trivial, specs, args.repeats, backend="serial"))
    job_counts = sorted({1, 2, cores})
    for jobs in job_counts:
        report(f"process, {jobs} job(s)", args.runs,
               median_sweep_seconds(trivial, specs, args.repeats, backend="process", jobs=jobs))
    if args.dask:
        for jobs in sorted({1, 2}):
            report(f"dask local cluster, {jobs} worker(s)", args.runs,
                   median_sweep_seconds(trivial, specs, args.repeats, backend="dask", jobs=jobs))
    one = grid({"trivial": {}}, 1)
    for jobs in job_counts:
        seconds = median_sweep_seconds(trivial, one, args.repeats, backend="process", jobs=jobs)
        print(f"{'one-run sweep, process, ' + str(jobs) + ' job(s)':<34} {seconds:8.2f} s (pool start-up and close)")
    report("resume: every run already stored", args.runs, median_resume_seconds(specs, args.repeats))

    sleeping = grid({"sleep": {"sleep_s": args.sleep_ms / 1e3}}, args.sleep_runs)
    ideal = args.sleep_runs * args.sleep_ms / 1e3
    print(f"\nruns that sleep {args.sleep_ms:g} ms each (no CPU), {args.sleep_runs} runs; "
          f"serial ideal {ideal:.2f} s:")
    serial = median_sweep_seconds(sleeper, sleeping, args.repeats, backend="serial")
    report("serial", args.sleep_runs, serial)
    for jobs in sorted({2, 4}):
        seconds = median_sweep_seconds(sleeper, sleeping, args.repeats, backend="process", jobs=jobs)
        report(f"process, {jobs} jobs", args.sleep_runs, seconds)
        print(f"{'':<34} speed-up over serial {serial / seconds:4.2f} (ideal {jobs})")


if __name__ == "__main__":
    main()
