"""Benchmark: what the real chain's firmware paths cost a whole flight (CPU time, alternated runs).

One real-chain flight on TU Delft's 3-inch airframe (hover or the lemniscate, 10 s by default) is
flown with each variant of the chain in turn, round after round (each round starting at the next
variant), so that load drifts and the order hit every variant alike: the earlier chain (velocity thrust feedback, motion-capture samples, no ESC path),
each added path alone (INDI's accelerometer thrust feedback; the position estimator; the ESC
command path) and the firmware's chain with all three.  Printed: the median CPU seconds per flight
(`time.process_time`, this process only) and each variant's ratio to the earlier chain, from the
same rounds; and a bare `mj_step` loop over the same model for the same simulated time, for scale.
Compiles (or loads from the cache) before timing.

    python benchmarks/bench_real_chain_stages.py
    python benchmarks/bench_real_chain_stages.py --rounds 9 --duration 20 --trajectory lemniscate
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

import mujoco
import numpy as np

from mjcsd import cli

VARIANTS = {
    "earlier chain": {},
    "+ accelerometer thrust feedback": {"thrust_feedback": "accelerometer"},
    "+ position estimator": {"estimator": "ekf"},
    "+ ESC command path": {"esc_command_path": True},
    "firmware (all three)": {"thrust_feedback": "accelerometer", "estimator": "ekf", "esc_command_path": True},
}


def profile(options):
    from mjcsd.studies.real_craft.run import estimator_config
    from mjcsd.systems.indiflight import IndiflightProfile

    options = dict(options)
    if "estimator" in options:
        options["estimator"] = estimator_config(options["estimator"])
    return IndiflightProfile(**options)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=cli.int_in(1, 50), default=5, help="rounds of every variant (default 5)")
    parser.add_argument("--duration", type=cli.float_in(0.5, 120.0), default=10.0, metavar="S",
                        help="simulated seconds per flight (default 10)")
    parser.add_argument("--trajectory", choices=("hover", "lemniscate"), default="hover")
    args = parser.parse_args(argv)
    from mjcsd.flight import flight_model, fly_compiled
    from mjcsd.parameters.airframes import TUDELFT_3INCH
    from mjcsd.tasks.quadrotor import FlightConfig

    config = FlightConfig(trajectory=args.trajectory, duration_s=args.duration)
    profiles = {name: profile(options) for name, options in VARIANTS.items()}
    for chain in profiles.values():  # compile or load, untimed
        fly_compiled(FlightConfig(trajectory=args.trajectory, duration_s=0.01), 0, chain=chain, parameters=TUDELFT_3INCH)
    times = {name: [] for name in profiles}
    names = list(profiles)
    for round_ in range(args.rounds):
        # each round starts at the next variant, so that no variant always flies first
        for name in names[round_ % len(names):] + names[:round_ % len(names)]:
            chain = profiles[name]
            start = time.process_time()
            fly_compiled(config, round_, chain=chain, parameters=TUDELFT_3INCH)
            times[name].append(time.process_time() - start)
    model = flight_model(config, chain=profiles["earlier chain"], parameters=TUDELFT_3INCH)
    data = mujoco.MjData(model)
    steps = int(round(args.duration / model.opt.timestep))
    bare = []
    for _ in range(args.rounds):
        mujoco.mj_resetData(model, data)
        start = time.process_time()
        for _ in range(steps):
            mujoco.mj_step(model, data)
        bare.append(time.process_time() - start)
    print(f"machine: {platform.processor() or platform.machine()}, {platform.python_version()}; "
          f"{args.trajectory}, {args.duration:g} s flights, {args.rounds} rounds, CPU time medians")
    base = statistics.median(times["earlier chain"])
    print(f"{'variant':36s} {'CPU s / flight':>14s} {'x earlier':>10s} {'x real time':>12s}")
    for name, values in times.items():
        median = statistics.median(values)
        print(f"{name:36s} {median:14.3f} {median / base:10.3f} {args.duration / median:12.1f}")
    print(f"{'bare mj_step, same model':36s} {statistics.median(bare):14.3f} "
          f"{statistics.median(bare) / base:10.3f} {args.duration / statistics.median(bare):12.1f}")


if __name__ == "__main__":
    main()
