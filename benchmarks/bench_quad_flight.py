"""Speed of a quadrotor flight: the compiled loop against a bare mj_step loop, the Python path, and the LOE sweep.

Printed in one run, as medians of `--repeats` interleaved repeats (so a busy machine slows all
of them alike), for 20 s flights at 250 Hz (hover and lemniscate, LOE 0):

- the floor: a bare Python loop of `mujoco.mj_step` over the same model the compiled flight flies
  (the scene without hub-load actuators, 250 Hz RK4, from the hover keyframe), 5,000 steps, at
  rest and with the craft in motion (MuJoCo's step costs more for a moving body: measured
  ~1 us of ~9 us here);
- the compiled flight (`mjcsd.flight.fly_compiled`, everything from building the model to the
  record with its AC1) and its ratio to the floor (target <= 1.25x), and its real-time factor;
- the Python path (`fly_built(build_flight(...))`) for comparison;
- a 20 s flight with blade vibration (`BladeImbalance` on rotor 3, 20 % LOE, 4 kHz physics):
  real-time factor (target >= 20x) and its ratio to a bare 4 kHz loop on its model;
- the real craft's chain (`chain=IndiflightProfile()`: 8 kHz physics, 2 kHz INDI), hover and a
  lemniscate with a 21.5 % LOE cut blade: real-time factor (target >= 10x);
- once, the compile cost of a first run: a fresh process with an empty numba cache
  (`NUMBA_CACHE_DIR`) flies one short flight, against a second process that loads the cache
  (target < 30 s);
- with `--sweep-seeds N` (default 4), `experiments/quad_loe_sweep.py --seeds N --jobs J` into
  a fresh folder, scaled linearly to the 1,500-flight sweep (`--sweep-seeds 100` is the real one;
  target <= 2 min).

    python benchmarks/bench_quad_flight.py [--repeats 5] [--python-repeats 2] [--sweep-seeds 4] [--jobs 2]
"""

from __future__ import annotations

import argparse
import copy
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import mujoco

from mjcsd import cli
from mjcsd.flight import fly_compiled
from mjcsd.flight.loop import _base_model
from mjcsd.studies.quadrotor.run import build_flight, fly_built
from mjcsd.tasks.quadrotor import FlightConfig
from mjcsd.systems.quadrotor import PHYSICS_RATE_HZ, PHYSICS_RATE_WITH_VIBRATION_HZ, BladeImbalance
from mjcsd.parameters.quadrotor import QuadrotorParameters

ROOT = Path(__file__).resolve().parents[1]
FLIGHT_S = 20.0
SWEEP_FLIGHTS = 1500  # 3 trajectories x 5 LOE x 100 seeds


def bare_loop(physics_rate_hz: float, damage_actuators: tuple, moving: bool = False) -> float:
    """Wall seconds of a Python loop of mj_step over FLIGHT_S simulated seconds, from the hover
    keyframe at rest, or (`moving`) with the craft drifting and turning slowly (1 m/s, 0.1 rad/s):
    MuJoCo's step costs measurably less for a body at rest than for one in motion, as in a flight."""
    model = copy.copy(_base_model(QuadrotorParameters(), physics_rate_hz, damage_actuators))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    if moving:
        data.qvel[:] = (1.0, 0.5, 0.0, 0.1, 0.05, 0.02)
    steps = int(round(FLIGHT_S * physics_rate_hz))
    step = mujoco.mj_step
    started = time.perf_counter()
    for _ in range(steps):
        step(model, data)
    return time.perf_counter() - started


def timed(function) -> float:
    started = time.perf_counter()
    function()
    return time.perf_counter() - started


def compile_cost() -> None:
    """One short flight in a fresh process with an empty numba cache, then again with that cache."""
    script = ("import time; t = time.perf_counter()\n"
              "from mjcsd.flight import fly_compiled\n"
              "from mjcsd.tasks.quadrotor import FlightConfig\n"
              "from mjcsd.systems.indiflight import IndiflightProfile\n"
              "fly_compiled(FlightConfig(duration_s=0.1), 0)\n"
              "first = time.perf_counter() - t; t = time.perf_counter()\n"
              "fly_compiled(FlightConfig(duration_s=0.1), 0)\n"
              "warm = time.perf_counter() - t; t = time.perf_counter()\n"
              "fly_compiled(FlightConfig(duration_s=0.1), 0, chain=IndiflightProfile())\n"
              "print(first, warm, time.perf_counter() - t)\n")
    with tempfile.TemporaryDirectory(prefix="bench_numba_cache_") as cache:
        environment = dict(os.environ, NUMBA_CACHE_DIR=cache)
        runs = []
        for _ in range(2):
            output = subprocess.run([sys.executable, "-c", script], cwd=ROOT, env=environment, check=True,
                                    capture_output=True, text=True).stdout.split()
            runs.append([float(value) for value in output])
    (fresh, warm, real), (cached, _, real_cached) = runs
    print(f"first run after install (empty numba cache): imports + compile + a 0.1 s flight {fresh:.1f} s "
          f"(target < 30 s), then the real-craft chain's kernels {real:.1f} s; with the cache: {cached:.2f} s "
          f"and {real_cached:.2f} s; a warm 0.1 s flight {warm * 1e3:.1f} ms")


def bench_flights(repeats: int, python_repeats: int) -> None:
    print(f"20 s flights, one process, medians of {repeats} interleaved repeats; "
          f"load average {os.getloadavg()[0]:.1f}")
    fly_compiled(FlightConfig(duration_s=0.1), 0)  # loads (or compiles) the kernels
    bare, bare_moving = [], []
    compiled = {"hover": [], "lemniscate": []}
    for seed in range(repeats):
        bare.append(bare_loop(PHYSICS_RATE_HZ, ()))
        bare_moving.append(bare_loop(PHYSICS_RATE_HZ, (), moving=True))
        for trajectory in compiled:
            config = FlightConfig(trajectory=trajectory, duration_s=FLIGHT_S)
            compiled[trajectory].append(timed(lambda: fly_compiled(config, seed)))
    floor = statistics.median(bare)
    print(f"{'':<34}{'wall [ms]':>10}{'x bare loop':>13}{'x real time':>13}")
    moving = statistics.median(bare_moving)
    print(f"{'bare Python mj_step loop, 250 Hz':<34}{floor * 1e3:>10.1f}{1.0:>13.2f}{FLIGHT_S / floor:>13.0f}")
    print(f"{'  the same, craft in motion':<34}{moving * 1e3:>10.1f}{moving / floor:>13.2f}{FLIGHT_S / moving:>13.0f}")
    for trajectory, times in compiled.items():
        wall = statistics.median(times)
        print(f"{'compiled flight, ' + trajectory:<34}{wall * 1e3:>10.1f}{wall / floor:>13.2f}{FLIGHT_S / wall:>13.0f}"
              f"   ({wall / moving:.2f}x the loop in motion)")
    for trajectory in compiled if python_repeats else ():
        config = FlightConfig(trajectory=trajectory, duration_s=FLIGHT_S)
        times = [timed(lambda: fly_built(build_flight(config), seed)) for seed in range(python_repeats)]
        wall = statistics.median(times)
        print(f"{'Python path, ' + trajectory:<34}{wall * 1e3:>10.1f}{wall / floor:>13.2f}{FLIGHT_S / wall:>13.0f}")
    print("  (target: compiled flight <= 1.25x the bare loop)")

    vibration = FlightConfig(trajectory="hover", loss_of_effectiveness=0.2, duration_s=FLIGHT_S)
    imbalance = BladeImbalance(rotor=3)
    bare_fast, shaken = [], []
    for seed in range(max(1, repeats // 2)):
        bare_fast.append(bare_loop(PHYSICS_RATE_WITH_VIBRATION_HZ, (imbalance.rotor,)))
        shaken.append(timed(lambda: fly_compiled(vibration, seed, damage=imbalance)))
    floor_fast, wall = statistics.median(bare_fast), statistics.median(shaken)
    print(f"blade vibration, 4 kHz physics, 20 % LOE hover: {wall:.2f} s, {FLIGHT_S / wall:.0f}x real time "
          f"(target >= 20x); {wall / floor_fast:.2f}x a bare 4 kHz mj_step loop on its model ({floor_fast:.2f} s)")


def bench_real_craft(repeats: int) -> None:
    """The real craft's chain (8 kHz physics, 2 kHz INDI, gyro chain every physics step)."""
    from mjcsd.systems.blade_damage import BladeDamage
    from mjcsd.systems.indiflight import IndiflightProfile

    profile = IndiflightProfile()
    damage = BladeDamage.from_loss_of_effectiveness(0.215)
    cases = {"hover, no damage": (FlightConfig(trajectory="hover", duration_s=FLIGHT_S), None),
             "lemniscate, 21.5 % LOE cut blade": (FlightConfig(
                 trajectory="lemniscate", loss_of_effectiveness=0.215, duration_s=FLIGHT_S), damage)}
    fly_compiled(FlightConfig(duration_s=0.1), 0, chain=profile, damage=damage)
    for label, (config, case_damage) in cases.items():
        wall = statistics.median(timed(lambda: fly_compiled(config, seed, chain=profile, damage=case_damage))
                                 for seed in range(max(1, repeats // 2)))
        print(f"real-craft chain, {label}: {wall:.2f} s, {FLIGHT_S / wall:.0f}x real time (target >= 10x)")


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
    print(f"  scaled to {SWEEP_FLIGHTS} flights: {scaled / 60:.1f} min (target <= 2 min)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=cli.int_in(1, cli.MAX_REPEATS, why="repeats of a measurement"), default=5, help="compiled flights and bare loops (default 5)")
    parser.add_argument("--python-repeats", type=cli.int_in(0, cli.MAX_REPEATS, why="repeats of a measurement"), default=2,
                        help="Python-path flights per trajectory (default 2)")
    parser.add_argument("--sweep-seeds", type=cli.int_in(0, cli.MAX_SEEDS, why="seeds per condition"), default=4,
                        help="seeds per condition of the timed sweep (default 4: 60 flights; 0 skips it)")
    parser.add_argument("--jobs", type=cli.int_in(1, cli.MAX_JOBS), default=2, help="sweep jobs (default 2)")
    parser.add_argument("--no-compile-cost", action="store_true", help="skip the fresh-cache compile measurement")
    args = parser.parse_args()
    if not args.no_compile_cost:
        compile_cost()
    bench_flights(args.repeats, args.python_repeats)
    bench_real_craft(args.repeats)
    if args.sweep_seeds:
        bench_sweep(args.sweep_seeds, args.jobs)


if __name__ == "__main__":
    main()
