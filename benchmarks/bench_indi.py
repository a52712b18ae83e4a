"""Benchmark: microseconds per INDI control step, Python `CascadedINDI.act` against the compiled kernel.

Measurements are recorded first from a closed-loop lemniscate flight on the paper's rotor-local
model (tests/rotor_local_model.py, with the paper's sensor noise), then replayed through fresh
controllers so only the controller is timed.  Four paths, in one run on the same inputs:
`CascadedINDI.act` (the Python reference), `CompiledINDI.act` (the drop-in wrapper: packs the
measurement and reference, calls the kernel), `indi_step` called from Python on vectors packed
beforehand, and `indi_step` inside a compiled loop over the whole recording (what a compiled
flight loop pays per step).  The per-call paths print the median and 90th percentile of single
calls; the compiled loop the median over repeats of (loop time / calls).  Ratios are Python's
median over each path's.  Cases: both allocations at nominal parameters, and both with rotor 3
at 10 % thrust and a low rotor limit, where the allocation saturates on most calls.  The first
call's compile (or cache load) time is printed once.  The commands of all paths are checked to
be equal to the Python class' (largest relative difference printed).  On a shared machine the
figures are pessimistic.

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

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import rotor_local_model as plant  # noqa: E402

from mjcsd import cli  # noqa: E402
from mjcsd.control import indi_kernel  # noqa: E402
from mjcsd.control.indi import CascadedINDI, INDIConfig  # noqa: E402
from mjcsd.parameters.quadrotor import (QuadrotorMeasurement, QuadrotorParameters,  # noqa: E402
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


def time_calls(controller_class, config: INDIConfig, limits: RotorLimits, measurements, references,
               repeats: int):
    """Microseconds of each `act` call, and the commands of the last repeat."""
    per_call = []
    for _ in range(repeats):
        controller = controller_class(QuadrotorParameters(), limits, config)
        commands = []
        for measurement, reference in zip(measurements, references):
            started = time.perf_counter()
            command = controller.act(measurement, reference, measurement.time)
            per_call.append(time.perf_counter() - started)
            commands.append(command)
    return 1e6 * np.asarray(per_call), np.array(commands)


def packed(measurements, references):
    """The recording as the kernel's (calls, 22) measurement and (calls, 14) reference vectors."""
    k = indi_kernel
    m = np.empty((len(measurements), k.MEASUREMENT_SIZE))
    r = np.empty((len(references), k.REFERENCE_SIZE))
    for row, measurement in zip(m, measurements):
        row[k.M_POSITION:k.M_POSITION + 3] = measurement.position
        row[k.M_VELOCITY:k.M_VELOCITY + 3] = measurement.velocity
        row[k.M_ROTATION:k.M_ROTATION + 9] = measurement.rotation.ravel()
        row[k.M_BODY_RATES:k.M_BODY_RATES + 3] = measurement.body_rates
        row[k.M_ROTOR_SPEEDS:k.M_ROTOR_SPEEDS + 4] = measurement.rotor_speeds
    for row, reference in zip(r, references):
        row[k.R_POSITION:k.R_POSITION + 3] = reference.position
        row[k.R_VELOCITY:k.R_VELOCITY + 3] = reference.velocity
        row[k.R_ACCELERATION:k.R_ACCELERATION + 3] = reference.acceleration
        row[k.R_JERK:k.R_JERK + 3] = reference.jerk
        row[k.R_YAW], row[k.R_YAW_RATE] = reference.yaw, reference.yaw_rate
    return m, r


def time_kernel_from_python(params, measurements, references, repeats: int):
    """Microseconds of each `indi_step` call made from Python on pre-packed vectors."""
    per_call, command = [], np.empty(4)
    step = indi_kernel.indi_step
    for _ in range(repeats):
        state = indi_kernel.new_indi_state(params)
        for measurement, reference in zip(measurements, references):
            started = time.perf_counter()
            step(params, state, measurement, reference, command)
            per_call.append(time.perf_counter() - started)
    return 1e6 * np.asarray(per_call)


# Not cached: numba's cache of a function is not invalidated when a function it calls (here
# `indi_step`, in another file) changes, so a cached loop could time an old kernel.
@numba.njit
def kernel_loop(params, state, measurements, references, commands):
    """`indi_step` over a whole recording inside compiled code; the number of failed steps."""
    failed = 0
    for k in range(measurements.shape[0]):
        failed += indi_step_in_loop(params, state, measurements[k], references[k], commands[k]) != 0
    return failed


indi_step_in_loop = indi_kernel.indi_step


def time_kernel_loop(params, measurements, references, repeats: int):
    """Median over repeats of microseconds per step of `kernel_loop`, and its commands."""
    commands = np.empty((measurements.shape[0], 4))
    per_step = []
    for _ in range(max(repeats, 5)):
        state = indi_kernel.new_indi_state(params)
        started = time.perf_counter()
        failed = kernel_loop(params, state, measurements, references, commands)
        per_step.append((time.perf_counter() - started) / measurements.shape[0])
        assert failed == 0
    return 1e6 * float(np.median(per_step)), commands


def largest_relative_difference(a, b) -> float:
    return float(np.max(np.abs(a - b) / np.abs(b)))


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--calls", type=cli.int_in(1, 10**8, why="controller calls per timing"), default=1500, metavar="N",
                        help="control steps recorded per case (default: 1500 = 6 s)")
    parser.add_argument("--repeats", type=cli.int_in(1, cli.MAX_REPEATS, why="repeats of a measurement"), default=3, metavar="K")
    args = parser.parse_args(argv)
    print(f"python {platform.python_version()}, numpy {np.__version__}, numba {numba.__version__}, "
          f"{platform.machine()}, {platform.processor() or 'unknown cpu'}; "
          f"{args.calls} calls x {args.repeats} repeats per case")
    params = indi_kernel.pack_indi(QuadrotorParameters(), RotorLimits())
    one_step = (params, indi_kernel.new_indi_state(params), np.ones(indi_kernel.MEASUREMENT_SIZE),
                np.zeros(indi_kernel.REFERENCE_SIZE), np.empty(4))
    started = time.perf_counter()
    indi_kernel.indi_step(*one_step)
    print(f"first indi_step call (compile, or load from numba's cache): {time.perf_counter() - started:.2f} s")
    started = time.perf_counter()
    kernel_loop(params, one_step[1], one_step[2][None], one_step[3][None], np.empty((1, 4)))
    print(f"first call of the benchmark's compiled loop (compile): {time.perf_counter() - started:.2f} s")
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
        python_us, python_commands = time_calls(CascadedINDI, config, limits, measurements, references,
                                                args.repeats)
        wrapper_us, wrapper_commands = time_calls(indi_kernel.CompiledINDI, config, limits, measurements,
                                                  references, args.repeats)
        params = indi_kernel.pack_indi(QuadrotorParameters(), limits, config)
        packed_measurements, packed_references = packed(measurements, references)
        kernel_us = time_kernel_from_python(params, packed_measurements, packed_references, args.repeats)
        loop_us, loop_commands = time_kernel_loop(params, packed_measurements, packed_references,
                                                  args.repeats)
        reference_median = float(np.median(python_us))
        print(f"{label}")
        for name, micros in (("CascadedINDI.act (Python)", python_us),
                             ("CompiledINDI.act", wrapper_us),
                             ("indi_step called from Python", kernel_us)):
            median = float(np.median(micros))
            print(f"  {name:34s} median {median:7.2f} us   p90 {np.percentile(micros, 90):7.2f} us"
                  f"   Python / this {reference_median / median:6.1f}x")
        print(f"  {'indi_step in a compiled loop':34s} median {loop_us:7.2f} us"
              f"                 Python / this {reference_median / loop_us:6.1f}x")
        print(f"  largest relative difference from the Python commands: CompiledINDI "
              f"{largest_relative_difference(wrapper_commands, python_commands):.1e}, compiled loop "
              f"{largest_relative_difference(loop_commands, python_commands):.1e}")


if __name__ == "__main__":
    main()
