"""Speed and accuracy of the MuJoCo quadrotor plant, per physics rate, with and without vibration.

Speed: control steps per second of CPU time (`time.process_time`, so that other jobs on a shared
machine do not count; wall-clock figures are printed beside it), the CPU microseconds per step
and the real-time factor of the plant's share of the episode loop's work per step (`step`,
`observe`, `log_row`, `monitored`, `numerics_ok`, and the `position_ned` and `euler` that the
quadrotor task reads), with no controller, under rotor commands near hover; the median of
several repeats is printed.  Configurations: physics rates, blade-imbalance vibration, and the
optional gyro filter (`GyroFilter`, sampled and filtered at every physics substep).
`--flights N` adds the real-time factor of N whole closed-loop flights (20 s lemniscate with
20 % LOE on rotor 3), per CPU second, by the compiled loop (`mjcsd.studies.quadrotor.run.fly`) and
by the Python path through this plant (`fly_built`).
Accuracy: the largest position, attitude and body-rate errors against the paper's rotor-local
model (tests/rotor_local_model.py, RK4 at 4 kHz) over 3 s of white-noise rotor commands
(+-200 rad/s about hover).

    .venv/bin/python benchmarks/bench_quadrotor_plant.py [--steps 5000] [--repeats 5] [--flights 3]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import rotor_local_model as reference  # noqa: E402
from mjcsd import cli
from mjcsd.systems.quadrotor import BladeImbalance, GyroFilter, QuadrotorPlant  # noqa: E402
from mjcsd.parameters.quadrotor import QuadrotorParameters, QuadrotorSensing  # noqa: E402

PARAMETERS = QuadrotorParameters()
HOVER = PARAMETERS.hover_rotor_speed()


def steps_per_second(plant: QuadrotorPlant, steps: int, rng: np.random.Generator) -> tuple[float, float]:
    """(per CPU second, per wall-clock second)."""
    commands = HOVER + rng.normal(0.0, 20.0, (steps, 4))
    plant.reset(np.random.default_rng(0))
    cpu, wall = time.process_time(), time.perf_counter()
    for command in commands:
        plant.step(command)
        plant.observe()
        plant.log_row()
        plant.monitored()
        plant.numerics_ok()
        _ = plant.position_ned, plant.euler  # what the quadrotor task reads
    return steps / (time.process_time() - cpu), steps / (time.perf_counter() - wall)


def accuracy(physics_rate_hz: float) -> tuple[float, float, float]:
    rng = np.random.default_rng(11)
    steps = 750
    commands = HOVER + rng.uniform(-200.0, 200.0, (steps, 4))
    quiet = QuadrotorSensing(sigma_attitude=0.0, sigma_velocity=0.0, sigma_rate=0.0)
    plant = QuadrotorPlant(sensing=quiet, rotor_limits=None, rotor_speed_noise=None, physics_rate_hz=physics_rate_hz)
    plant.reset(np.random.default_rng(0))
    states = reference.simulate(PARAMETERS, reference.hover_state(PARAMETERS), commands,
                                plant.control_dt, steps, substeps=16)[1:]
    position, attitude, rates = 0.0, 0.0, 0.0
    for k, command in enumerate(commands):
        plant.step(command)
        position = max(position, np.abs(plant.position_ned - states[k, reference.POSITION]).max())
        dot = min(1.0, abs(float(np.dot(plant.quaternion, states[k, reference.QUATERNION]))))
        attitude = max(attitude, 2.0 * np.arccos(dot))
        rates = max(rates, np.abs(plant.body_rates - states[k, reference.BODY_RATES]).max())
    return position, attitude, rates


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=cli.int_in(1, 10**8, why="control steps per timing"), default=5000, help="control steps per timing (5000 = 20 s)")
    parser.add_argument("--repeats", type=cli.int_in(1, cli.MAX_REPEATS, why="repeats of a measurement"), default=5, help="timings per configuration (median printed)")
    parser.add_argument("--flights", type=cli.int_in(0, 10**4, why="closed-loop flights"), default=0, help="also time this many closed-loop flights (0: none)")
    args = parser.parse_args()
    if args.steps < 1 or args.repeats < 1 or args.flights < 0:
        parser.error("--steps and --repeats must be positive, --flights non-negative")

    configurations = [
        ("no vibration, 250 Hz physics (default)", dict()),
        ("no vibration, 500 Hz physics", dict(physics_rate_hz=500.0)),
        ("no vibration, 1 kHz physics", dict(physics_rate_hz=1000.0)),
        ("blade imbalance, 4 kHz physics (default)", dict(vibration=BladeImbalance())),
        ("blade imbalance, 2 kHz physics", dict(vibration=BladeImbalance(), physics_rate_hz=2000.0)),
        ("blade imbalance + gyro filter, 4 kHz", dict(vibration=BladeImbalance(), gyro_filter=GyroFilter())),
        ("blade imbalance + gyro + velocity filter", dict(vibration=BladeImbalance(),
                                                          gyro_filter=GyroFilter(filter_velocity=True))),
        ("no vibration, gyro filter, 4 kHz", dict(gyro_filter=GyroFilter())),
    ]
    rng = np.random.default_rng(0)
    print(f"{'configuration':44s} {'steps/cpu-s':>11s} {'us/step':>8s} {'x real time':>11s} "
          f"{'wall: steps/s':>13s} {'x real time':>11s}")
    for name, options in configurations:
        plant = QuadrotorPlant(**options)
        # The slow (4 kHz) configurations get a fifth of the steps: the same error, less waiting.
        steps = args.steps if plant.substeps < 8 else max(1, args.steps // 5)
        timings = [steps_per_second(plant, steps, rng) for _ in range(args.repeats)]
        cpu = statistics.median(t[0] for t in timings)
        wall = statistics.median(t[1] for t in timings)
        print(f"{name:44s} {cpu:11.0f} {1e6 / cpu:8.1f} {cpu * plant.control_dt:11.1f} "
              f"{wall:13.0f} {wall * plant.control_dt:11.1f}")

    if args.flights:
        from mjcsd.studies.quadrotor.run import build_flight, fly, fly_built
        from mjcsd.tasks.quadrotor import FlightConfig

        config = FlightConfig(trajectory="lemniscate", loss_of_effectiveness=0.2)
        fly(FlightConfig(duration_s=0.1), 0)  # loads the compiled kernels
        for label, flight in (("compiled loop (fly)", lambda seed: fly(config, seed)),
                              ("Python path (fly_built: this plant + CascadedINDI + run_episode)",
                               lambda seed: fly_built(build_flight(config), seed))):
            factors = []
            for seed in range(args.flights):
                cpu = time.process_time()
                record = flight(seed)
                factors.append(record.time[-1] / (time.process_time() - cpu))
            print(f"\nclosed-loop flight, {label}, 20 s lemniscate, LOE 20 % on rotor 3: "
                  f"{statistics.median(factors):.1f}x real time per CPU second (median of {args.flights})")

    print("\naccuracy vs the rotor-local model, 3 s of white-noise commands (max abs error)")
    print(f"{'physics rate':>12s} {'position [m]':>13s} {'attitude [rad]':>15s} {'rates [rad/s]':>14s}")
    for rate in (250.0, 500.0, 1000.0):
        position, attitude, body_rates = accuracy(rate)
        print(f"{rate:10.0f} Hz {position:13.2e} {attitude:15.2e} {body_rates:14.2e}")


if __name__ == "__main__":
    main()
