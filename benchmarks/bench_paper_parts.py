"""CPU time of each part of the paper's reproduction (`experiments/reproduce_paper.py`), estimated
from a sample of its runs, and what the whole would take at a given seed count.

For each part it builds the part's sweep plan (`mjcsd.studies.paper.study.plan_sweep`), runs an
evenly spaced sample of ``--sample`` of its specs (after one warm-up run, so numba's and the
NMPC's one-time loads are not counted) and times each with the process's CPU clock; the part's
CPU-seconds at ``--seeds`` are its number of runs there times the sample's mean.  ``--before
DIR`` also runs the same sample from another source tree (e.g. ``git archive <commit> | tar -x
-C DIR``; that tree's ``mjcsd`` is put first on the path) in a second worker, spec by spec
alternately with this one, so each pair sees the same load.  The machine is shared: the ratios within one run are the
figures to quote.

    python benchmarks/bench_paper_parts.py [--sample 8] [--seeds 2,20,100] [--parts table1,vibration] [--before DIR]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PARTS = ("table1", "variants", "loe", "omega_max", "vibration", "factorial")
MAX_SAMPLE = 1000  # runs timed per part: each is a whole episode, and tens already settle a mean


def _sample_size(text: str) -> int:
    """--sample's type: an integer in [1, MAX_SAMPLE] (mjcsd is not imported here: the workers
    import their own tree's)."""
    value = int(text)
    if not 1 <= value <= MAX_SAMPLE:
        raise argparse.ArgumentTypeError(f"must be in [1, {MAX_SAMPLE}], got {value}")
    return value


def _plan(part: str, seeds: int):
    from mjcsd.studies.paper.config import PaperOptions
    from mjcsd.studies.paper.study import build_parts, plan_sweep

    options = PaperOptions(seeds=seeds, parts=(part,))
    with tempfile.TemporaryDirectory() as folder:
        return plan_sweep(build_parts(options, Path(folder) / "store"))


def _worker() -> None:
    """Serve ``PART INDEX SEEDS`` lines on stdin: run that spec of the part's plan at that seed
    count, print its CPU seconds (and, for ``PART -1 SEEDS``, the plan's size) on stdout."""
    from mjcsd.studies.paper.run import run_paper_spec

    import mjcsd

    print(Path(mjcsd.__file__).resolve().parent.parent, flush=True)  # the tree this worker imports
    plans = {}
    for line in sys.stdin:
        part, index, seeds = line.split()
        key = (part, int(seeds))
        if key not in plans:
            plans[key] = _plan(part, int(seeds)).specs
        if int(index) < 0:
            print(len(plans[key]), flush=True)
            continue
        started = time.process_time()
        run_paper_spec(plans[key][int(index)])
        print(time.process_time() - started, flush=True)


class _Tree:
    """A worker process whose `mjcsd` comes from `tree` (None: this checkout)."""

    def __init__(self, tree: str | None) -> None:
        environment = dict(os.environ)
        if tree:
            environment["PYTHONPATH"] = str(Path(tree).resolve()) + os.pathsep + environment.get("PYTHONPATH", "")
        code = ("import sys; sys.path.insert(0, %r); import bench_paper_parts; bench_paper_parts._worker()"
                % str(Path(__file__).parent))
        # Run from the tree itself: `python -c` puts the working folder first on the path.
        folder = Path(tree).resolve() if tree else Path(__file__).resolve().parents[1]
        self.process = subprocess.Popen([sys.executable, "-c", code], env=environment, stdin=subprocess.PIPE,
                                        stdout=subprocess.PIPE, text=True, cwd=folder)
        imported = Path(self.process.stdout.readline().strip())
        if imported != folder:
            self.close()
            raise SystemExit(f"the worker for {folder} imports mjcsd from {imported}")

    def ask(self, part: str, index: int, seeds: int) -> float:
        self.process.stdin.write(f"{part} {index} {seeds}\n")
        self.process.stdin.flush()
        return float(self.process.stdout.readline())

    def close(self) -> None:
        self.process.stdin.close()
        self.process.wait()


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sample", type=_sample_size, default=8, metavar="K")
    parser.add_argument("--seeds", default="2,20,100", metavar="N,...")
    parser.add_argument("--parts", default=",".join(PARTS), metavar="NAMES")
    parser.add_argument("--before", default=None, metavar="DIR", help="a source tree to compare with")
    args = parser.parse_args(argv)
    seed_counts = [int(v) for v in args.seeds.split(",")]
    parts = args.parts.split(",")
    if args.sample < 1 or any(n < 1 for n in seed_counts) or any(p not in PARTS for p in parts):
        parser.error("--sample and --seeds take positive integers, --parts names from " + ",".join(PARTS))
    print(f"load average before: {os.getloadavg()[0]:.1f}")
    trees = {"now": _Tree(None)}
    if args.before:
        trees = {"before": _Tree(args.before), **trees}
    totals = {label: {n: 0.0 for n in seed_counts} for label in trees}
    try:
        for part in parts:
            tree = next(iter(trees.values()))
            counts = {n: int(tree.ask(part, -1, n)) for n in seed_counts}
            runs = counts[min(seed_counts)]
            chosen = list(range(0, runs, max(1, runs // args.sample)))[: args.sample]
            for worker in trees.values():
                worker.ask(part, chosen[0], min(seed_counts))  # warm-up: numba's cache, the NMPC library, models
            cpu = {label: [] for label in trees}
            for index in chosen:  # each spec in every tree in turn: the pairs see the same load
                for label, worker in trees.items():
                    cpu[label].append(worker.ask(part, index, min(seed_counts)))
            for label in trees:
                per_run = sum(cpu[label]) / len(cpu[label])
                for n in seed_counts:
                    totals[label][n] += counts[n] * per_run
                print(f"{part:10s} {label:6s} {per_run:7.3f} CPU s a run ({len(chosen)} sampled); "
                      + "; ".join(f"--seeds {n}: {counts[n]} runs, {counts[n] * per_run:7.0f} CPU s" for n in seed_counts))
            if args.before:
                ratios = sorted(b / a for b, a in zip(cpu["before"], cpu["now"]) if a > 0)
                print(f"{part:10s} before / now: {sum(cpu['before']) / sum(cpu['now']):.2f}x (sum), median pair "
                      f"{ratios[len(ratios) // 2]:.2f}x")
    finally:
        for worker in trees.values():
            worker.close()
    for label, by_seeds in totals.items():
        print(f"all parts ({label}), CPU s: " + ", ".join(f"--seeds {n}: {v:.0f} (~{v / 2 / 60:.0f} min on 2 free cores)"
                                                          for n, v in by_seeds.items()))
    print(f"load average after: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
