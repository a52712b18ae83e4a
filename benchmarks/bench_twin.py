"""Benchmark: real-time factor of the twin's flight (8 kHz physics, 2 kHz INDI, the real chain).

Flies a healthy hover and the Section IV lemniscate through `mjcsd.flight.fly_compiled` with the
twin's profile (`mjcsd.studies.twin.study.TWIN_PROFILE`) on TU Delft's 3-inch airframe and, in
the same run, on the paper's airframe; prints the median over repeats of simulated seconds per
wall second (the issue's goal for the twin: >= 40x) and per second of this process's CPU time
(what the loop reaches with a core to itself, on a shared machine), and the cost of writing the
flight as a blackbox log.  The first flight (compile or cache load) is not timed.  Ratios are within this run.

    python benchmarks/bench_twin.py
    python benchmarks/bench_twin.py --seconds 20 --repeats 5
"""

from __future__ import annotations

import argparse
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from mjcsd import cli
from mjcsd.flight import fly_compiled
from mjcsd.flight.blackbox import blackbox_fields, write_blackbox
from mjcsd.parameters.airframes import airframe
from mjcsd.studies.real_craft.config import RealCraftCondition
from mjcsd.studies.twin.study import TWIN_PROFILE


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=cli.float_in(0.0, cli.MAX_DURATION_S, open_minimum=True), default=10.0, help="simulated seconds per flight")
    parser.add_argument("--repeats", type=cli.int_in(1, cli.MAX_REPEATS, why="repeats of a measurement"), default=3)
    args = parser.parse_args(argv)
    print(f"{platform.processor() or platform.machine()}, {args.seconds:g} s flights, median of {args.repeats}")
    for task in ("hover", "lemniscate_flight"):
        condition = RealCraftCondition(task=task, duration_s=args.seconds, chain="indiflight-3inch")
        for name in ("tudelft-3inch", "paper"):
            parameters = airframe(name)
            fly = lambda seed: fly_compiled(condition.flight_config(), seed, chain=TWIN_PROFILE,  # noqa: E731
                                            parameters=parameters, trajectory=condition.trajectory())
            fly(0)  # compile or load the cache
            factors, cpu_factors = [], []
            for seed in range(1, args.repeats + 1):
                start, cpu = time.perf_counter(), time.process_time()
                record = fly(seed)
                factors.append(args.seconds / (time.perf_counter() - start))
                cpu_factors.append(args.seconds / (time.process_time() - cpu))
            line = (f"{task:18s} {name:14s} {np.median(factors):6.1f}x real time (wall), "
                    f"{np.median(cpu_factors):6.1f}x per CPU second")
            if parameters.esc_nonlinearity is not None:
                with tempfile.TemporaryDirectory() as folder:
                    start = time.perf_counter()
                    write_blackbox(Path(folder) / "twin.BFL", blackbox_fields(record, parameters, TWIN_PROFILE))
                    line += f", blackbox written in {1e3 * (time.perf_counter() - start):.0f} ms"
            print(line)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
