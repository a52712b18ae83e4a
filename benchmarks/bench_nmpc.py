"""Speed of the cart-pole NMPC: compile time, and solve times over closed-loop episodes.

Each episode runs the NMPC (50 Hz) on the MuJoCo cart-pole plant (first-order actuator,
tau = 33.3 ms, RK4 at 100 Hz, white measurement noise of the paper's scales, Section III-A-1)
on the Table I conditions (nominal, d = 2.5, 3, M = 0.2, 0.1).
For each solver variant (initial guess, transcription, Hessian) it prints the median, p95 and
maximum solve time (the whole `solve` call from Python), iterations, unconverged solves and
escapes; then a few IPOPT solves of the same problem for comparison, and the time to build the
solver from an empty cache.

    .venv/bin/python benchmarks/bench_nmpc.py [--seconds 10] [--seeds 2]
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
    """Solve times [s], iterations, converged flags, and the escape time (None if none)."""
    plant = CartPolePlant(parameters)
    plant.reset(rng, initial_state=z0)
    controller.reset()
    times, iterations, converged = [], [], []
    for sample in range(round(seconds * SIMULATION_RATE_HZ / CONTROL_HOLD_STEPS)):
        command = controller.act(plant.observe())
        solve = controller.last_solve
        times.append(solve.solve_time_s)
        iterations.append(solve.iterations)
        converged.append(solve.converged)
        for _ in range(CONTROL_HOLD_STEPS):
            plant.step(command)
        if abs(plant.theta) >= np.pi / 2:
            return times, iterations, converged, (sample + 1) * CONTROL_HOLD_STEPS / SIMULATION_RATE_HZ
    return times, iterations, converged, None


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
    args = parser.parse_args(argv)

    codegen_s, compile_s = time_compile()
    print(
        f"build from an empty cache: code generation {codegen_s * 1e3:.0f} ms, "
        f"gcc {' '.join(_nmpc_build.COMPILE_FLAGS)} + load {compile_s * 1e3:.0f} ms"
    )

    variants = [
        NMPCConfig(),
        NMPCConfig(hessian="gauss_newton"),
        NMPCConfig(initial_guess="robust"),
        NMPCConfig(transcription="multiple_shooting"),
    ]
    for config in variants:
        label = f"{config.initial_guess}/{config.transcription}" + (
            f"/{config.hessian}" if config.transcription == "single_shooting" else ""
        )
        times, iterations, converged, escapes = [], [], [], []
        runs = [(c, seed) for c in CONDITIONS for seed in range(args.seeds)]
        for (name, parameters, z0), seed in tqdm(runs, desc=label, leave=False):
            controller = CartPoleNMPC(parameters, config)
            t, it, ok, escape = episode(
                controller, parameters, z0, args.seconds, np.random.default_rng(seed)
            )
            times += t
            iterations += it
            converged += ok
            if escape is not None:
                escapes.append(f"{name} seed {seed} at {escape:.2f} s")
        micro = np.array(times) * 1e6
        print(
            f"{label}: {len(micro)} solves, median {np.median(micro):.0f} us, "
            f"p95 {np.percentile(micro, 95):.0f} us, max {micro.max():.0f} us; iterations "
            f"mean {np.mean(iterations):.2f}, max {max(iterations)}; not converged "
            f"{len(converged) - sum(converged)}; escaped: {', '.join(escapes) or 'none'}"
        )

    z0 = np.array([0.1, 0.0, 0.0, 0.0])
    ipopt_solve(NOMINAL, NMPCConfig(), z0)  # builds the NLP once
    durations = []
    for _ in range(20):
        start = time.perf_counter()
        ipopt_solve(NOMINAL, NMPCConfig(), z0 + np.random.default_rng(0).normal(0, 0.01, 4))
        durations.append(time.perf_counter() - start)
    print(
        f"IPOPT (exact Hessian, from Python, NLP built once) on the same problem: median "
        f"{np.median(durations) * 1e3:.1f} ms over {len(durations)} solves"
    )
    print(f"(machine shared with other jobs; load average {os.getloadavg()[0]:.1f})")


if __name__ == "__main__":
    main()
