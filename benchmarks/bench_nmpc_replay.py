"""A change to the compiled NMPC against the library before it: the same answers to the bit, and its time.

It records the closed-loop solves of `bench_nmpc.py`'s episodes (the Table I conditions, every
solver variant: shifted / robust start, Gauss-Newton / structured secant, single / multiple
shooting) as they reach the C solver, then replays each recorded solve through this tree's
library and through the library of another source tree (``--before DIR``, e.g. ``git worktree
add DIR <commit>``; that tree builds its own library from its own sources), one solve on each in
turn, three times each, keeping the fastest (the machine is shared: interleaving makes both see
the same load).  It prints how many solves differ in any output bit (moves, predicted states,
nodes, iterations, status, cost; the solve's own clock excluded) and the times, the solver's own C
time per call (``info["solve_time_s"]``): the default variant's median and p95, and the ratio of
the totals over every variant.

    python benchmarks/bench_nmpc_replay.py --before DIR [--seconds 10] [--seeds 2]
"""

from __future__ import annotations

import argparse
import ctypes
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

from mjcsd import cli
from mjcsd.control import _nmpc_build
from mjcsd.control.nmpc import NMPCConfig

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_nmpc  # noqa: E402

INPUTS = ("params", "q", "p", "z0", "ref", "u_init", "nodes_init")  # what a solve reads
VARIANTS = (NMPCConfig(), NMPCConfig(hessian="gauss_newton"), NMPCConfig(initial_guess="robust"),
            NMPCConfig(transcription="multiple_shooting"))
_SOLVE_TIME = _nmpc_build.INFO_FIELDS.index("solve_time_s")


def record(seeds: int, seconds: float, variants=VARIANTS) -> tuple[list[dict], int]:
    """Every solve of `bench_nmpc`'s episodes for each of `variants`, as its scalar fields and
    input arrays (copied when the C solver is called); and how many belong to the first variant."""
    solves = []
    call = _nmpc_build.PreparedSolve.__call__

    def recording(prepared):
        fields = {name: getattr(prepared.arguments, name) for name, kind in _nmpc_build.ARGUMENT_FIELDS
                  if not kind.endswith("*")}
        solves.append({**fields, **{name: prepared.arrays[name].copy() for name in INPUTS}})
        return call(prepared)

    _nmpc_build.PreparedSolve.__call__ = recording
    try:
        default_count = None
        for config in variants:
            bench_nmpc.run_variant(config, seeds, seconds)
            default_count = len(solves) if default_count is None else default_count
    finally:
        _nmpc_build.PreparedSolve.__call__ = call
    return solves, default_count


def library_of(tree: str) -> str:
    """The path of the solver library that the source tree `tree` builds (built if missing)."""
    environment = dict(os.environ, PYTHONPATH=str(Path(tree).resolve()))
    code = "from mjcsd.control import _nmpc_build as b; b.load_solver(); print(b.library_path())"
    result = subprocess.run([sys.executable, "-c", code], env=environment, capture_output=True, text=True,
                            check=False, cwd=tree)
    if result.returncode != 0:
        raise SystemExit(f"the tree {tree} could not build its NMPC library:\n{result.stderr.strip()}")
    return result.stdout.strip().splitlines()[-1]


def replay(library: ctypes.CDLL, solve: dict, repeats: int = 3) -> tuple[bytes, float]:
    """One recorded solve through `library`: its outputs as bytes (the clock excluded) and the
    fastest of `repeats` C times [s]."""
    arrays = {name: solve[name].copy() for name in INPUTS}
    arrays.update(u_out=np.zeros_like(solve["u_init"]), states_out=np.zeros_like(solve["nodes_init"]),
                  nodes_out=np.zeros_like(solve["nodes_init"]), info=np.zeros(len(_nmpc_build.INFO_FIELDS)))
    prepared = _nmpc_build.PreparedSolve(library, **{k: v for k, v in solve.items() if k not in INPUTS}, **arrays)
    fastest = np.inf
    for _ in range(repeats):
        prepared()
        fastest = min(fastest, arrays["info"][_SOLVE_TIME])
    info = arrays["info"].copy()
    info[_SOLVE_TIME] = 0.0
    outputs = b"".join(arrays[name].tobytes() for name in ("u_out", "states_out", "nodes_out")) + info.tobytes()
    return outputs, fastest


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", required=True, metavar="DIR", help="the source tree to compare with")
    parser.add_argument("--seconds", type=cli.float_in(0.0, cli.MAX_DURATION_S, open_minimum=True), default=10.0,
                        help="episode length [s]")
    parser.add_argument("--seeds", type=cli.int_in(1, cli.MAX_SEEDS, why="seeds per condition"), default=2,
                        help="noisy episodes per condition")
    args = parser.parse_args(argv)
    if not (Path(args.before) / "mjcsd" / "control" / "nmpc_driver.c").is_file():
        parser.error(f"--before {args.before}: not a source tree of mjcsd (no mjcsd/control/nmpc_driver.c)")

    paths = {"before": library_of(args.before), "now": str(_nmpc_build.load_solver()._name)}
    libraries = {name: _nmpc_build._bind(ctypes.CDLL(path)) for name, path in paths.items()}
    solves, default_count = record(args.seeds, args.seconds)
    times = {name: np.zeros(len(solves)) for name in libraries}
    differing = 0
    for index, solve in enumerate(tqdm(solves, desc="replaying", leave=False)):
        outputs = {}
        for name, library in libraries.items():
            outputs[name], times[name][index] = replay(library, solve)
        differing += outputs["now"] != outputs["before"]
    print(f"{len(solves)} recorded closed-loop solves ({default_count} of the default variant); "
          f"solves whose outputs differ in any bit: {differing}")
    for name, path in paths.items():
        default = times[name][:default_count] * 1e6
        print(f"{name:6s} {Path(path).name}: default variant C time median {np.median(default):.1f} us, "
              f"p95 {np.percentile(default, 95):.0f} us; every variant's total {times[name].sum():.3f} s")
    print(f"now / before: total {times['now'].sum() / times['before'].sum():.3f}, median per solve "
          f"{np.median(times['now'] / times['before']):.3f}, default variant's median "
          f"{np.median(times['now'][:default_count]) / np.median(times['before'][:default_count]):.3f}")
    print(f"(machine shared with other jobs; load average {os.getloadavg()[0]:.1f})")


if __name__ == "__main__":
    main()
