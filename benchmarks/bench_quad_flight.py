"""Speed of the quadrotor study: a 20 s flight's real-time factor, and the LOE sweep's wall time.

The flight is timed on one core; the sweep with ``--jobs 2``.

Targets (the issue): at least 100x real time per flight; the 1,500-flight sweep in at most 10
minutes.  The flight figure is the median of `--repeats` flights per trajectory (LOE 0), split
into the plant's step, the controller's act and the rest of the loop (task, logging, AC1).  The
sweep figure times `experiments/quad_loe_sweep.py` with `--seeds N` into a fresh temp folder and
scales it linearly to 1,500 flights (`--sweep-seeds 100` times the real thing).  Timings on a
shared machine are pessimistic; the load average is printed beside them.

    python benchmarks/bench_quad_flight.py [--repeats 3] [--sweep-seeds 4] [--jobs 2]     (--sweep-seeds 0: flights only)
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

from mjcsd.cli import non_negative_int, positive_int
from mjcsd.studies import quadrotor as study

ROOT = Path(__file__).resolve().parents[1]
FLIGHT_S = 20.0
SWEEP_FLIGHTS = 1500  # 3 trajectories x 5 LOE x 100 seeds


class _Timed:
    """Wraps a method and adds up its wall time."""

    def __init__(self, method):
        self.method, self.seconds = method, 0.0

    def __call__(self, *args, **kwargs):
        started = time.perf_counter()
        try:
            return self.method(*args, **kwargs)
        finally:
            self.seconds += time.perf_counter() - started


def time_flight(trajectory: str, seed: int) -> dict[str, float]:
    flight = study.build_flight(study.FlightConfig(trajectory=trajectory, duration_s=FLIGHT_S))
    step = flight.plant.step = _Timed(flight.plant.step)
    act = flight.controller.act = _Timed(flight.controller.act)
    started = time.perf_counter()
    record = study.fly_built(flight, seed)
    wall = time.perf_counter() - started
    simulated = float(record.time[-1])
    return {"wall_s": wall, "real_time_factor": simulated / wall, "plant_s": step.seconds,
            "controller_s": act.seconds, "rest_s": wall - step.seconds - act.seconds, "outcome": record.outcome}


def bench_flights(repeats: int) -> None:
    print(f"one {FLIGHT_S:g} s flight, one process (median of {repeats}); load average {os.getloadavg()[0]:.1f}")
    print(f"{'trajectory':<12}{'wall [s]':>10}{'x real time':>13}{'plant [s]':>11}{'INDI [s]':>10}{'rest [s]':>10}")
    for trajectory in ("hover", "lemniscate", "spiral"):
        runs = [time_flight(trajectory, seed) for seed in range(repeats)]
        median = {key: statistics.median(run[key] for run in runs)
                  for key in ("wall_s", "real_time_factor", "plant_s", "controller_s", "rest_s")}
        print(f"{trajectory:<12}{median['wall_s']:>10.3f}{median['real_time_factor']:>13.1f}"
              f"{median['plant_s']:>11.3f}{median['controller_s']:>10.3f}{median['rest_s']:>10.3f}")


def bench_sweep(seeds: int, jobs: int) -> None:
    flights = 15 * seeds
    with tempfile.TemporaryDirectory(prefix="bench_quad_sweep_") as folder:
        command = [sys.executable, str(ROOT / "experiments" / "quad_loe_sweep.py"), "--seeds", str(seeds),
                   "--jobs", str(jobs), "--quiet", "--out", folder]
        load = os.getloadavg()[0]
        started = time.perf_counter()
        subprocess.run(command, check=True, cwd=ROOT, stdout=subprocess.DEVNULL)
        wall = time.perf_counter() - started
    scaled = wall * SWEEP_FLIGHTS / flights
    print(f"LOE sweep, {flights} flights of {FLIGHT_S:g} s with --jobs {jobs}: {wall:.1f} s "
          f"({flights / wall:.2f} flights/s; load average {load:.1f} at the start)")
    print(f"  scaled to {SWEEP_FLIGHTS} flights: {scaled / 60:.1f} min (target <= 10 min)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=positive_int, default=3, help="flights per trajectory (default 3)")
    parser.add_argument("--sweep-seeds", type=non_negative_int, default=4,
                        help="seeds per condition of the timed sweep (default 4: 60 flights; 0 skips it)")
    parser.add_argument("--jobs", type=positive_int, default=2, help="sweep jobs (default 2)")
    args = parser.parse_args()
    bench_flights(args.repeats)
    if args.sweep_seeds:
        bench_sweep(args.sweep_seeds, args.jobs)


if __name__ == "__main__":
    main()
