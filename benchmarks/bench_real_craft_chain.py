"""Benchmark: cost per physics step of the real craft's gyro chain (`gyro_chain_step`) and telemetry.

A 1 s 8 kHz recording of body rates (a 176 Hz propeller line, a slow manoeuvre and noise) is fed
through `mjcsd.systems.sensing.gyro_chain_step` inside one compiled loop (what the compiled flight
loop pays: one call every physics step, the filter iteration every 4th), with the RPM
notches following four slowly varying motor frequencies; `telemetry_step` runs once per filter
iteration (2 kHz) in a second loop.  Printed: nanoseconds per physics step (median over repeats
of loop time / steps) for the full profile, the profile with a soft mount, and without notches
or low-pass (averaging only), the telemetry per call, and the share of one 8 kHz physics step's
real-time budget (125 us) the chain takes.  Also the per-call cost from Python, for scale.
The first call's compile (or cache load) time is printed once.  Ratios are within this run.

    python benchmarks/bench_real_craft_chain.py
    python benchmarks/bench_real_craft_chain.py --seconds 2 --repeats 9
"""

from __future__ import annotations

import argparse
import dataclasses
import platform
import time

import numba
import numpy as np

from mjcsd import cli
from mjcsd.systems import sensing
from mjcsd.systems.indiflight import IndiflightProfile, SoftMount

PHYSICS_HZ = 8000.0


@numba.njit(cache=True)
def _run_chain(params, state, rates, motor_hz, out):
    ticks = 0
    for j in range(rates.shape[0]):
        ticks += sensing.gyro_chain_step(params, state, rates[j], motor_hz[j], out)
    return ticks


@numba.njit(cache=True)
def _run_telemetry(params, state, speeds, normals, uniforms, omega, motor_hz):
    lost = 0
    for j in range(speeds.shape[0]):
        lost += sensing.telemetry_step(params, state, speeds[j], normals[j], uniforms[j], omega, motor_hz)
    return lost


def inputs(seconds: float, seed: int = 0):
    rng = np.random.default_rng(seed)
    n = int(round(seconds * PHYSICS_HZ))
    t = np.arange(n) / PHYSICS_HZ
    rates = (0.5 * np.cos(2 * np.pi * 176.0 * t)[:, None] + 1.0 * np.sin(2 * np.pi * 3.0 * t)[:, None]
             + 0.05 * rng.standard_normal((n, 3)))
    motor_hz = 176.0 + 10.0 * np.sin(2 * np.pi * 0.5 * t)[:, None] + np.arange(4)[None, :]
    return np.ascontiguousarray(rates), np.ascontiguousarray(motor_hz)


def time_chain(profile, rates, motor_hz, repeats: int) -> float:
    params = sensing.pack_gyro_chain(profile, PHYSICS_HZ)
    out = np.zeros(sensing.GYRO_OUT_SIZE)
    samples = []
    for _ in range(repeats):
        state = sensing.new_gyro_chain_state(params)
        start = time.perf_counter()
        _run_chain(params, state, rates, motor_hz, out)
        samples.append((time.perf_counter() - start) / rates.shape[0])
    return float(np.median(samples))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=cli.float_in(0.0, cli.MAX_DURATION_S, open_minimum=True), default=1.0, help="simulated seconds per repeat")
    parser.add_argument("--repeats", type=cli.int_in(1, cli.MAX_REPEATS, why="repeats of a measurement"), default=7)
    args = parser.parse_args(argv)

    rates, motor_hz = inputs(args.seconds)
    profile = IndiflightProfile()
    start = time.perf_counter()
    params = sensing.pack_gyro_chain(profile, PHYSICS_HZ)
    _run_chain(params, sensing.new_gyro_chain_state(params), rates[:8], motor_hz[:8], np.zeros(9))
    tparams = sensing.pack_telemetry(profile)
    _run_telemetry(tparams, sensing.new_telemetry_state(tparams), np.full((2, 4), 1104.0), np.zeros((2, 4)),
                   np.ones((2, 4)), np.zeros(8), np.zeros(4))
    print(f"compile or cache load: {time.perf_counter() - start:.2f} s")
    print(f"machine: {platform.machine()}, {platform.processor() or platform.platform()}; numba {numba.__version__}")

    cases = {
        "indiflight-3inch (12 notches/axis, PT1)": profile,
        "  + soft mount 200 Hz / 0.1": dataclasses.replace(profile, soft_mount=SoftMount(200.0, 0.1)),
        "  averaging only (no notches, no LPF)": dataclasses.replace(profile, rpm_filter_harmonics=0, gyro_lpf1_hz=0),
    }
    results = {name: time_chain(p, rates, motor_hz, args.repeats) for name, p in cases.items()}
    full = results[next(iter(cases))]
    print(f"gyro_chain_step, compiled loop, per 8 kHz physics step ({rates.shape[0]} steps x {args.repeats}):")
    for name, seconds in results.items():
        print(f"  {name:45s} {seconds * 1e9:8.1f} ns   ({seconds / full:.2f} x full; "
              f"{100 * seconds * PHYSICS_HZ:.2f} % of real time)")

    n = rates.shape[0] // 4
    rng = np.random.default_rng(1)
    speeds = 1104.0 + rng.normal(0, 5, (n, 4))
    normals, uniforms = rng.standard_normal((n, 4)), rng.random((n, 4))
    samples = []
    for _ in range(args.repeats):
        state = sensing.new_telemetry_state(tparams)
        start = time.perf_counter()
        _run_telemetry(tparams, state, speeds, normals, uniforms, np.zeros(8), np.zeros(4))
        samples.append((time.perf_counter() - start) / n)
    telemetry = float(np.median(samples))
    print(f"telemetry_step, compiled loop, per 2 kHz frame (4 motors): {telemetry * 1e9:8.1f} ns "
          f"(= {telemetry / 4 * 1e9:.1f} ns per physics step at 8 kHz)")

    out = np.zeros(9)
    state = sensing.new_gyro_chain_state(params)
    calls = min(rates.shape[0], 20000)
    per_call = []
    for j in range(calls):
        start = time.perf_counter()
        sensing.gyro_chain_step(params, state, rates[j], motor_hz[j], out)
        per_call.append(time.perf_counter() - start)
    python_call = float(np.median(per_call))
    print(f"gyro_chain_step called from Python (dispatch overhead included): {python_call * 1e9:8.1f} ns "
          f"median per call ({python_call / full:.0f} x the compiled loop)")
    return 0


if __name__ == "__main__":
    raise SystemExit(cli.exit_on_interrupt(main)())
