"""Benchmark: the sweep engine's overhead in the paper's reproduction (`reproduce_paper.py`).

Runs a reduced reproduction from scratch (a fresh store each time; by default Table I, the LOE
study and the rotor-limit study at 5 seeds, full-length runs) ``--repeats`` times on the process
backend, and prints for each: the sweep's wall time, the sum of the runs' own wall times (each
run function's time in its worker, as the store records it), the overhead
1 - sum / (jobs x sweep wall) (worker start-up and imports, pickling, store writes, idle workers
at the end), the time the tables, figures and report take after the sweep, and the median
overhead over the repeats.  The target is an overhead of at most 5 % of the run's time.

On a shared machine the run times carry waiting for a core too; the ratio is measured within
one run, both sides under the same load.

    python benchmarks/bench_reproduce.py                     # 3 repeats, 5 seeds, --jobs 2
    python benchmarks/bench_reproduce.py --seeds 20 --parts table1,variants,loe,omega_max
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
from pathlib import Path

from mjcsd import cli
from mjcsd.studies.paper.config import PARTS, PaperOptions
from mjcsd.studies.paper.study import run_paper


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=cli.int_in(1, cli.MAX_SEEDS, why="seeds per condition"), default=5, metavar="N")
    parser.add_argument("--parts", type=cli.choice_list(PARTS), default=["table1", "loe", "omega_max"], metavar="NAMES")
    parser.add_argument("--jobs", type=cli.int_in(1, cli.MAX_JOBS), default=2, metavar="K")
    parser.add_argument("--repeats", type=cli.int_in(1, cli.MAX_REPEATS, why="repeats of a measurement"), default=3, metavar="R")
    args = parser.parse_args(argv)
    options = PaperOptions(seeds=args.seeds, omega_max_seeds=min(args.seeds, 10), vibration_seeds=1,
                           factorial_seeds=1, parts=tuple(args.parts))
    overheads = []
    print(f"parts {','.join(options.parts)}, {args.seeds} seeds, --jobs {args.jobs}, {args.repeats} repeats")
    print("repeat  runs  sweep wall s  sum run wall s  overhead  report s")
    for repeat in range(args.repeats):
        with tempfile.TemporaryDirectory(prefix="bench_reproduce_") as folder:
            run_paper(options, Path(folder) / "paper", sweep_options={"jobs": args.jobs, "progress": False})
            timing = json.loads((Path(folder) / "paper" / "timing.json").read_text())
        overheads.append(timing["sweep_overhead_fraction"])
        print(f"{repeat + 1:6d}  {timing['runs_ran']:4d}  {timing['sweep_wall_s']:12.1f}  {timing['sum_run_wall_s']:14.1f}"
              f"  {100 * timing['sweep_overhead_fraction']:7.1f} %  {timing['analysis_and_report_s']:8.1f}")
    print(f"median overhead {100 * statistics.median(overheads):.1f} % of jobs x sweep wall (target <= 5 %)")


if __name__ == "__main__":
    main()
