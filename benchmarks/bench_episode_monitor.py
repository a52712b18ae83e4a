"""Cost per control step of the in-loop resilience monitor of `run_episode` (mjcsd.monitoring.EpisodeAlarm).

Two measurements, each the median of --repeats, in CPU time of this process (`time.process_time`:
less sensitive than wall time to the other processes of a shared machine):
1. the monitor alone: `EpisodeAlarm.push` over the u_act series of a recorded cart-pole run (one
   channel) and over a 4-channel series (the quadrotor's rotor speeds' shape), next to its parts
   (`indicators.AC1Monitor.push`, `indicators.AlarmMonitor.push`), in microseconds per step;
2. in the loop: a cart-pole episode under the NMPC with a drifting d, with and without the
   monitor, same seed; the difference per control step and the ratio of the episodes' times.
Run: ``.venv/bin/python benchmarks/bench_episode_monitor.py [--repeats R] [--duration S]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

import numpy as np

from mjcsd import cli, indicators
from mjcsd.control.nmpc import CartPoleNMPC
from mjcsd.episode import run_episode
from mjcsd.indicators import IndicatorSettings
from mjcsd.monitoring import EpisodeAlarm
from mjcsd.parameters.cartpole import CONTROL_HOLD_STEPS, CartPoleParameters, CartPoleSensing
from mjcsd.systems.cartpole import CARTPOLE_INDICATOR, CartPolePlant, CartPoleTask
from mjcsd.systems.cartpole_drift import ParameterDrift

DRIFT = ParameterDrift("destabilizing_amplifier", 4.0, start_s=0.0, duration_s=15.0)  # stays upright
RULE = indicators.AlarmRule(threshold=0.95, consecutive=5)


def episode(duration_s: float, monitor=None):
    plant = CartPolePlant(CartPoleParameters(), CartPoleSensing(), drift=DRIFT)
    return run_episode(plant, CartPoleNMPC(), CartPoleTask(), duration_s=duration_s, seed=1,
                       indicator=CARTPOLE_INDICATOR, hold_steps=CONTROL_HOLD_STEPS, monitor=monitor)


def median_us_per_push(push, rows, repeats: int, reset=None) -> float:
    times = []
    for _ in range(repeats):
        if reset is not None:
            reset()
        start = time.process_time()
        for t, row in enumerate(rows):
            push(row, t)
        times.append(time.process_time() - start)
    return 1e6 * statistics.median(times) / len(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=cli.int_in(1, cli.MAX_REPEATS, why="repeats of a measurement"), default=5, help="repeats per figure (default: 5)")
    parser.add_argument("--duration", type=cli.float_in(0.0, cli.MAX_DURATION_S, open_minimum=True), default=10.0,
                        help="simulated seconds per episode (default: 10)")
    args = parser.parse_args()
    print(f"python {platform.python_version()}, load average {os.getloadavg()[0]:.2f} (shared machine); "
          f"median of {args.repeats}\n")

    record = episode(args.duration)
    rows = list(record.monitored)  # the rows run_episode pushes: (1,) float64 arrays
    n = len(rows)
    print(f"monitor alone, {n} steps of a recorded run:")
    alarm = EpisodeAlarm(RULE, CARTPOLE_INDICATOR, keep_trace=False)
    traced = EpisodeAlarm(RULE, CARTPOLE_INDICATOR)
    ac1 = indicators.AC1Monitor(CARTPOLE_INDICATOR.detrend_window, CARTPOLE_INDICATOR.window)
    rule = indicators.AlarmMonitor(RULE)
    values = [float(v) for v in record.ac1[:, 0]]
    figures = {
        "EpisodeAlarm.push, 1 channel": median_us_per_push(alarm.push, rows, args.repeats, alarm.reset),
        "EpisodeAlarm.push, 1 channel, traced": median_us_per_push(traced.push, rows, args.repeats, traced.reset),
        "  AC1Monitor.push (float)": median_us_per_push(lambda row, t: ac1.push(float(row[0])), rows,
                                                        args.repeats, ac1.reset),
        "  AlarmMonitor.push (float)": median_us_per_push(lambda v, t: rule.push(v), values, args.repeats,
                                                          rule.reset),
    }
    four = IndicatorSettings(detrend_window=3, window=24, channels=("w1", "w2", "w3", "w4"))
    rows4 = list(np.random.default_rng(0).standard_normal((n, 4)))
    alarm4 = EpisodeAlarm(RULE, four, keep_trace=False)
    figures["EpisodeAlarm.push, 4 channels, max"] = median_us_per_push(alarm4.push, rows4, args.repeats, alarm4.reset)
    for label, us in figures.items():
        print(f"  {label:<40} {us:6.2f} us/step")

    plain, monitored = [], []
    for _ in range(args.repeats):  # interleaved, so that load changes hit both alike
        start = time.process_time()
        episode(args.duration)
        plain.append(time.process_time() - start)
        start = time.process_time()
        episode(args.duration, EpisodeAlarm(RULE, CARTPOLE_INDICATOR, keep_trace=False))
        monitored.append(time.process_time() - start)
    a, b = statistics.median(plain), statistics.median(monitored)
    print(f"\ncart-pole episode under the NMPC, {args.duration:g} s ({n} control steps):")
    print(f"  without monitor {1e3 * a:8.1f} ms   with monitor {1e3 * b:8.1f} ms   "
          f"ratio {b / a:.3f}   difference {1e6 * (b - a) / n:+.2f} us/step")


if __name__ == "__main__":
    main()
