"""Benchmark: microseconds per `CascadedINDI.act()` call (median and 90th percentile).

Measurements are recorded first from a closed-loop lemniscate flight on the paper's rotor-local
model (tests/rotor_local_model.py, with the paper's sensor noise), then replayed through a fresh
controller so only `act()` is timed.  Cases: both allocations at nominal parameters, and the
yaw-last allocation with rotor 3 at 10 % thrust and a low rotor limit, where the allocation
saturates on most calls.  The target is well under 100 us, so a 20 s flight (5000 calls) costs
under 0.5 s of controller time.  On a shared machine the figures are pessimistic.

    python benchmarks/bench_indi.py
    python benchmarks/bench_indi.py --calls 2000 --repeats 5
"""

from __future__ import annotations

import argparse
import math
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import rotor_local_model as plant  # noqa: E402

from mjcsd import cli  # noqa: E402
from mjcsd.control.indi import CascadedINDI, INDIConfig  # noqa: E402
from mjcsd.systems.quadrotor_parameters import (QuadrotorMeasurement, QuadrotorParameters,  # noqa: E402
                                                QuadrotorSensing, RotorLimits)
from mjcsd.trajectories import make_trajectory  # noqa: E402

DT = 1.0 / 250.0


def record(calls: int, limits: RotorLimits, loss_of_effectiveness, seed: int = 0):
    """Measurements and references of one closed-loop lemniscate flight."""
    parameters = QuadrotorParameters()
    sensing = QuadrotorSensing()
    trajectory = make_trajectory("lemniscate")
    controller = CascadedINDI(parameters, limits)
    rng = np.random.default_rng(seed)
    state = plant.hover_state(parameters, trajectory.sample(0.0).position)
    measurements, references = [], []
    for k in range(calls):
        t = k * DT
        q = state[plant.QUATERNION]
        euler = plant.quaternion_to_euler(q) + rng.normal(0.0, sensing.sigma_attitude, 3)
        rotation = plant.quaternion_to_rotation(plant.euler_to_quaternion(*euler))
        velocity = plant.quaternion_to_rotation(q) @ state[plant.VELOCITY_BODY]
        measurement = QuadrotorMeasurement(
            time=t, position=state[plant.POSITION].copy(),
            velocity=velocity + rng.normal(0.0, sensing.sigma_velocity, 3), rotation=rotation,
            euler=euler, body_rates=state[plant.BODY_RATES] + rng.normal(0.0, sensing.sigma_rate, 3),
            rotor_speeds=state[plant.ROTOR_SPEEDS].copy())
        reference = trajectory.sample(t)
        command = controller.act(measurement, reference, t)
        state = plant.rk4_step(state, command, DT, parameters, loss_of_effectiveness)
        measurements.append(measurement)
        references.append(reference)
    return measurements, references


def time_calls(config: INDIConfig, limits: RotorLimits, measurements, references, repeats: int):
    per_call = []
    for _ in range(repeats):
        controller = CascadedINDI(QuadrotorParameters(), limits, config)
        for measurement, reference in zip(measurements, references):
            started = time.perf_counter()
            controller.act(measurement, reference, measurement.time)
            per_call.append(time.perf_counter() - started)
    return 1e6 * np.asarray(per_call)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--calls", type=cli.positive_int, default=1500, metavar="N",
                        help="control steps recorded per case (default: 1500 = 6 s)")
    parser.add_argument("--repeats", type=cli.positive_int, default=3, metavar="K")
    args = parser.parse_args(argv)
    print(f"python {platform.python_version()}, numpy {np.__version__}, {platform.machine()}; "
          f"{args.calls} calls x {args.repeats} repeats per case")
    nominal_limits = RotorLimits()
    low_limits = RotorLimits(omega_min=200.0,
                             omega_max=QuadrotorParameters().hover_rotor_speed() * math.sqrt(2.5))
    cases = [
        ("yaw-last, nominal", INDIConfig(), nominal_limits, None),
        ("least-squares, nominal", INDIConfig(allocation="least-squares"), nominal_limits, None),
        ("yaw-last, rotor 3 at 10 %, T/W 2.5 (saturating)", INDIConfig(), low_limits,
         [1.0, 1.0, 0.1, 1.0]),
        ("least-squares, rotor 3 at 10 %, T/W 2.5 (saturating)",
         INDIConfig(allocation="least-squares"), low_limits, [1.0, 1.0, 0.1, 1.0]),
    ]
    for label, config, limits, loss in cases:
        measurements, references = record(args.calls, limits, loss)
        micros = time_calls(config, limits, measurements, references, args.repeats)
        print(f"{label:55s} median {np.median(micros):7.1f} us   p90 {np.percentile(micros, 90):7.1f} us"
              f"   -> {1e6 / (250 * np.median(micros)):.0f}x real time for the controller alone")


if __name__ == "__main__":
    main()
