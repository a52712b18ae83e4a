"""Speed of the cart-pole NMPC: compile time, and solve times over closed-loop episodes.

Each episode runs the NMPC (50 Hz) on the MuJoCo cart-pole plant (first-order actuator,
tau = 33.3 ms, RK4 at 100 Hz, white measurement noise of the paper's scales, Section III-A-1)
on the Table I conditions (nominal, d = 2.5, 3, M = 0.2, 0.1).
For each solver variant (initial guess, transcription, Hessian) it prints the median, p95 and
maximum solve time (the whole `solve` call from Python), iterations, unconverged solves and
escapes, and where a solve's time goes: the C call's own time (`NMPCSolve` info
``solve_time_s``), the Python around it, the C time per iteration, and the tail (the solves
over 1 ms: their iterations and how they ended).  Then IPOPT on the same problem, timed in the
same run (the ratio of the medians is the figure to quote), and the time to build the solver
from an empty cache.  ``--cap K`` also runs the default variant with at most K iterations a
solve on the same episodes and says which runs' escapes change (a safeguard against the
shifted start's long solves must not change which runs escape).

    .venv/bin/python benchmarks/bench_nmpc.py [--seconds 10] [--seeds 2] [--cap 30]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from mjcsd import cli
from mjcsd.control import _nmpc_build
from mjcsd.control.nmpc import CartPoleNMPC, NMPCConfig
from mjcsd.systems.cartpole import CartPolePlant
from mjcsd.parameters.cartpole import CONTROL_HOLD_STEPS, SIMULATION_RATE_HZ, CartPoleParameters

# The IPOPT reference solve lives with the tests (it verifies; the package does not ship it).
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from nmpc_reference import ipopt_solve  # noqa: E402

NOMINAL = CartPoleParameters()
CONDITIONS = [  # (name, parameters, z_0): Table I rows (Section III-A-3 and III-A-4)
    ("d=1.0", NOMINAL, (0.1, 0.0, 0.0, 0.0)),
    ("d=2.5", NOMINAL.replace(destabilizing_amplifier=2.5), (0.1, 0.0, 0.0, 0.0)),
    ("d=3.0", NOMINAL.replace(destabilizing_amplifier=3.0), (0.1, 0.0, 0.0, 0.0)),
    ("M=0.2", NOMINAL.replace(cart_mass=0.2), (0.0, 0.0, 0.0, 0.0)),
    ("M=0.1", NOMINAL.replace(cart_mass=0.1), (0.0, 0.0, 0.0, 0.0)),
]


def episode(controller, parameters, z0, seconds, rng):
    """Per solve (time [s], C time [s], iterations, converged, status), and the escape time (None if none)."""
    plant = CartPolePlant(parameters)
    plant.reset(rng, initial_state=z0)
    controller.reset()
    solves = []
    for sample in range(round(seconds * SIMULATION_RATE_HZ / CONTROL_HOLD_STEPS)):
        command = controller.act(plant.observe())
        solve = controller.last_solve
        c_time = float(controller._buffers["info"][_nmpc_build.INFO_FIELDS.index("solve_time_s")])
        solves.append((solve.solve_time_s, c_time, solve.iterations, solve.converged, solve.status))
        for _ in range(CONTROL_HOLD_STEPS):
            plant.step(command)
        if abs(plant.theta) >= np.pi / 2:
            return solves, (sample + 1) * CONTROL_HOLD_STEPS / SIMULATION_RATE_HZ
    return solves, None


def run_variant(config, seeds, seconds):
    """Every solve of the variant over the conditions x seeds, and each run's escape time."""
    solves, escapes = [], {}
    runs = [(c, seed) for c in CONDITIONS for seed in range(seeds)]
    for (name, parameters, z0), seed in tqdm(runs, desc=_label(config), leave=False):
        run_solves, escape = episode(CartPoleNMPC(parameters, config), parameters, z0, seconds,
                                     np.random.default_rng(seed))
        solves += run_solves
        escapes[(name, seed)] = escape
    return solves, escapes


def _label(config) -> str:
    return f"{config.initial_guess}/{config.transcription}" + (
        f"/{config.hessian}" if config.transcription == "single_shooting" else "") + (
        f"/max {config.max_iterations} iterations" if config.max_iterations != NMPCConfig().max_iterations else "")


def profile(solves) -> str:
    """Where the variant's solve time goes (medians; the tail: the solves over 1 ms)."""
    total = np.array([s[0] for s in solves]) * 1e6
    c_time = np.array([s[1] for s in solves]) * 1e6
    iterations = np.array([s[2] for s in solves])
    tail = total > 1000.0
    statuses = {}
    for solve in (s for s, slow in zip(solves, tail) if slow):
        statuses[solve[4]] = statuses.get(solve[4], 0) + 1
    return (f"    profile: C call median {np.median(c_time):.0f} us (p95 {np.percentile(c_time, 95):.0f}), Python "
            f"around it median {np.median(total - c_time):.0f} us, C per iteration median "
            f"{np.median(c_time / np.maximum(iterations, 1)):.1f} us; iterations p50/p95/p99/max "
            f"{np.percentile(iterations, 50):.0f}/{np.percentile(iterations, 95):.0f}/"
            f"{np.percentile(iterations, 99):.0f}/{iterations.max()}; solves over 1 ms: {tail.sum()} "
            f"({100 * tail.mean():.1f} %), their iterations median {np.median(iterations[tail]) if tail.any() else 0:.0f}"
            f", {statuses or 'none'}")


def time_compile() -> tuple[float, float]:
    """(code generation [s], compile + load [s]) from an empty cache."""
    previous = os.environ.get("MJCSD_CACHE")
    with tempfile.TemporaryDirectory() as cache:
        os.environ["MJCSD_CACHE"] = cache
        try:
            start = time.perf_counter()
            source = _nmpc_build.solver_source()
            generated = time.perf_counter()
            _nmpc_build.compile_library(source, _nmpc_build.library_path(source))
            _nmpc_build.load_solver()
            built = time.perf_counter()
        finally:
            if previous is None:
                del os.environ["MJCSD_CACHE"]
            else:
                os.environ["MJCSD_CACHE"] = previous
    return generated - start, built - generated


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=cli.float_in(0.0, cli.MAX_DURATION_S, open_minimum=True), default=10.0, help="episode length [s]")
    parser.add_argument(
        "--seeds", type=cli.int_in(1, cli.MAX_SEEDS, why="seeds per condition"), default=2, help="noisy episodes per condition"
    )
    parser.add_argument("--cap", type=cli.int_in(1, 1000, why="NMPC iterations a solve"), default=None,
                        help="also run the default variant with at most this many iterations a solve")
    args = parser.parse_args(argv)

    codegen_s, compile_s = time_compile()
    print(
        f"build from an empty cache: code generation {codegen_s * 1e3:.0f} ms, "
        f"gcc {' '.join(_nmpc_build.compile_flags())} + load {compile_s * 1e3:.0f} ms"
    )

    variants = [
        NMPCConfig(),
        NMPCConfig(hessian="gauss_newton"),
        NMPCConfig(initial_guess="robust"),
        NMPCConfig(transcription="multiple_shooting"),
    ]
    if args.cap:
        variants.append(NMPCConfig(max_iterations=args.cap))
    escapes_of = {}
    medians = {}
    for config in variants:
        solves, escapes = run_variant(config, args.seeds, args.seconds)
        escapes_of[_label(config)] = escapes
        micro = np.array([s[0] for s in solves]) * 1e6
        iterations = [s[2] for s in solves]
        medians[_label(config)] = np.median(micro)
        escaped = [f"{name} seed {seed} at {t:.2f} s" for (name, seed), t in escapes.items() if t is not None]
        print(
            f"{_label(config)}: {len(micro)} solves, median {np.median(micro):.0f} us, "
            f"p95 {np.percentile(micro, 95):.0f} us, max {micro.max():.0f} us; iterations "
            f"mean {np.mean(iterations):.2f}, max {max(iterations)}; not converged "
            f"{sum(not s[3] for s in solves)}; escaped: {', '.join(escaped) or 'none'}"
        )
        print(profile(solves))
    if args.cap:
        default, capped = escapes_of[_label(NMPCConfig())], escapes_of[_label(NMPCConfig(max_iterations=args.cap))]
        changed = [f"{name} seed {seed}: {default[(name, seed)]} -> {capped[(name, seed)]}" for name, seed in default
                   if (default[(name, seed)] is None) != (capped[(name, seed)] is None)]
        moved = [abs(default[key] - capped[key]) for key in default
                 if default[key] is not None and capped[key] is not None]
        print(f"at most {args.cap} iterations a solve: runs whose escape changed (of {len(default)}): "
              f"{', '.join(changed) or 'none'}; escape times moved by at most {max(moved, default=0.0):.2f} s")

    z0 = np.array([0.1, 0.0, 0.0, 0.0])
    ipopt_solve(NOMINAL, NMPCConfig(), z0)  # builds the NLP once
    durations = []
    for _ in range(20):
        start = time.perf_counter()
        ipopt_solve(NOMINAL, NMPCConfig(), z0 + np.random.default_rng(0).normal(0, 0.01, 4))
        durations.append(time.perf_counter() - start)
    ours = []
    controller = CartPoleNMPC(NOMINAL, NMPCConfig())
    for _ in range(20):
        start = time.perf_counter()
        controller.solve(z0 + np.random.default_rng(0).normal(0, 0.01, 4))
        ours.append(time.perf_counter() - start)
    print(
        f"IPOPT (exact Hessian, from Python, NLP built once) on the same problem: median "
        f"{np.median(durations) * 1e3:.1f} ms over {len(durations)} solves; this solver from zeros on the "
        f"same problem {np.median(ours) * 1e6:.0f} us: {np.median(durations) / np.median(ours):.0f}x faster; "
        f"IPOPT / the default variant's closed-loop median: {np.median(durations) * 1e6 / medians[_label(NMPCConfig())]:.0f}x"
    )
    print(f"(machine shared with other jobs; load average {os.getloadavg()[0]:.1f})")


if __name__ == "__main__":
    main()
