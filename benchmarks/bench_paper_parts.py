"""CPU time of each part of the paper's reproduction (`experiments/reproduce_paper.py`), estimated
from a sample of its runs, and what the whole would take at a given seed count.

For each part it builds the part's sweep plan (`mjcsd.studies.paper.study.plan_sweep`), runs an
evenly spaced sample of ``--sample`` of its specs (after one warm-up run, so numba's and the
NMPC's one-time loads are not counted) and times each with the process's CPU clock; the part's
CPU-seconds at ``--seeds`` are its number of runs there times the sample's mean.  ``--before
DIR`` also runs the same sample from another source tree (e.g. ``git archive <commit> | tar -x
-C DIR``; that tree's ``mjcsd`` is put first on the path), part by part alternately with this
one, so both see the same load.  The machine is shared: the ratios within one run are the
figures to quote.

    python benchmarks/bench_paper_parts.py [--sample 8] [--seeds 2,20,100] [--parts table1,vibration] [--before DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PARTS = ("table1", "variants", "loe", "omega_max", "vibration", "factorial")


def _plan(part: str, seeds: int):
    from mjcsd.studies.paper.config import PaperOptions
    from mjcsd.studies.paper.study import build_parts, plan_sweep

    options = PaperOptions(seeds=seeds, parts=(part,))
    with tempfile.TemporaryDirectory() as folder:
        return plan_sweep(build_parts(options, Path(folder) / "store"))


def measure(part: str, sample: int, seed_counts: list[int]) -> dict:
    """The part's run counts at each seed count, and its sample's CPU seconds per run."""
    from mjcsd.studies.paper.run import run_paper_spec

    counts = {str(n): len(_plan(part, n).specs) for n in seed_counts}
    specs = _plan(part, min(seed_counts)).specs
    step = max(1, len(specs) // sample)
    chosen = specs[::step][:sample]
    run_paper_spec(chosen[0])  # warm-up: numba's cached kernels, the NMPC library, the models
    cpu = []
    for spec in chosen:
        started = time.process_time()
        run_paper_spec(spec)
        cpu.append(time.process_time() - started)
    return {"part": part, "runs": counts, "sampled": len(cpu), "cpu_s_per_run": sum(cpu) / len(cpu)}


def _in_tree(tree: str | None, part: str, sample: int, seed_counts: list[int]) -> dict:
    """`measure` in a fresh interpreter whose `mjcsd` comes from `tree` (None: this checkout)."""
    environment = dict(os.environ)
    if tree:
        environment["PYTHONPATH"] = str(Path(tree).resolve()) + os.pathsep + environment.get("PYTHONPATH", "")
    code = ("import json, sys; sys.path.insert(0, %r); from bench_paper_parts import measure; "
            "print(json.dumps(measure(%r, %d, %r)))" % (str(Path(__file__).parent), part, sample, seed_counts))
    result = subprocess.run([sys.executable, "-c", code], env=environment, capture_output=True, text=True, check=True)
    return json.loads(result.stdout.strip().splitlines()[-1])


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sample", type=int, default=8, metavar="K")
    parser.add_argument("--seeds", default="2,20,100", metavar="N,...")
    parser.add_argument("--parts", default=",".join(PARTS), metavar="NAMES")
    parser.add_argument("--before", default=None, metavar="DIR", help="a source tree to compare with")
    args = parser.parse_args(argv)
    seed_counts = [int(v) for v in args.seeds.split(",")]
    parts = args.parts.split(",")
    if args.sample < 1 or any(n < 1 for n in seed_counts) or any(p not in PARTS for p in parts):
        parser.error("--sample and --seeds take positive integers, --parts names from " + ",".join(PARTS))
    print(f"load average before: {os.getloadavg()[0]:.1f}")
    totals = {"now": {str(n): 0.0 for n in seed_counts}, "before": {str(n): 0.0 for n in seed_counts}}
    for part in parts:
        trees = [("before", args.before), ("now", None)] if args.before else [("now", None)]
        results = {label: _in_tree(tree, part, args.sample, seed_counts) for label, tree in trees}
        for label, result in results.items():
            estimate = {n: result["runs"][n] * result["cpu_s_per_run"] for n in result["runs"]}
            for n, value in estimate.items():
                totals[label][n] += value
            print(f"{part:10s} {label:6s} {result['cpu_s_per_run']:7.3f} CPU s a run ({result['sampled']} sampled); "
                  + "; ".join(f"--seeds {n}: {result['runs'][n]} runs, {estimate[n]:8.0f} CPU s" for n in result["runs"]))
        if args.before:
            print(f"{part:10s} before / now per run: {results['before']['cpu_s_per_run'] / results['now']['cpu_s_per_run']:.2f}x")
    for label, by_seeds in totals.items():
        if label == "before" and not args.before:
            continue
        print(f"all parts ({label}), CPU s: " + ", ".join(f"--seeds {n}: {v:.0f} (~{v / 2 / 60:.0f} min on 2 free cores)"
                                                          for n, v in by_seeds.items()))
    print(f"load average after: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
