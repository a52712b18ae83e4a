"""Throughput of mjcsd.indicators beside pandas, measured in the same run.

Prints samples/s (median of several repeats) of the batch rolling AC1 and of the full
resilience indicator (detrend + AC1) on 10^6 samples x 1 and x 4 channels (W = 24, D = 3, the
paper's quadrotor-simulation choice), pandas' ``rolling(W - 1).corr(shifted)`` (the same
Pearson convention) on the same data, and the streaming monitor's microseconds per update.
The signal is a rotor speed: 1100 rad/s with 0.01 rad/s of noise.  Run:
``.venv/bin/python benchmarks/bench_indicators.py [--samples N] [--repeats R]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

import numpy as np
import pandas as pd

from mjcsd import indicators


def median_seconds(function, repeats):
    """Median CPU seconds of this process (robust to a shared, loaded machine) and wall seconds."""
    cpu, wall = [], []
    for _ in range(repeats):
        start_cpu, start_wall = time.process_time(), time.perf_counter()
        function()
        cpu.append(time.process_time() - start_cpu)
        wall.append(time.perf_counter() - start_wall)
    return statistics.median(cpu), statistics.median(wall)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1_000_000)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--pushes", type=int, default=200_000)
    args = parser.parse_args()
    n, repeats, window, detrend_window = args.samples, args.repeats, 24, 3
    rng = np.random.default_rng(0)
    one = 1100.0 + 0.01 * rng.standard_normal(n)
    four = 1100.0 + 0.01 * rng.standard_normal((n, 4))

    print(
        f"python {platform.python_version()}, numpy {np.__version__}, pandas {pd.__version__}, "
        f"{os.cpu_count()} cpus, load average {os.getloadavg()[0]:.2f} (shared machine)"
    )
    print(
        f"{n} samples, W = {window}, D = {detrend_window}, median of {repeats} runs, one core "
        "(numpy and pandas run single-threaded here)\n"
    )

    def rate(seconds, channels=1):
        cpu, wall = seconds
        return (
            f"{n * channels / cpu / 1e6:6.1f} M samples/s per CPU second "
            f"({1e3 * cpu:6.1f} ms CPU, {1e3 * wall:6.1f} ms wall)"
        )

    for estimator in indicators.ESTIMATORS:
        seconds = median_seconds(
            lambda estimator=estimator: indicators.rolling_ac1(one, window, estimator), repeats
        )
        print(f"rolling_ac1 {estimator:<7}          x1 channel : {rate(seconds)}")
    seconds = median_seconds(lambda: indicators.rolling_ac1(four, window), repeats)
    print(f"rolling_ac1 pearson          x4 channels: {rate(seconds, 4)}")
    seconds = median_seconds(
        lambda: indicators.resilience_indicator(one, detrend_window, window), repeats
    )
    print(f"resilience_indicator pearson x1 channel : {rate(seconds)}")
    seconds = median_seconds(
        lambda: indicators.resilience_indicator(four, detrend_window, window), repeats
    )
    print(f"resilience_indicator pearson x4 channels: {rate(seconds, 4)}")

    series = pd.Series(one)
    frame = pd.DataFrame(four)
    seconds = median_seconds(lambda: series.rolling(window - 1).corr(series.shift(1)), repeats)
    print(f"pandas rolling(W-1).corr(shift) x1      : {rate(seconds)}")
    seconds = median_seconds(lambda: frame.rolling(window - 1).corr(frame.shift(1)), repeats)
    print(f"pandas rolling(W-1).corr(shift) x4      : {rate(seconds, 4)}")
    ours = indicators.rolling_ac1(one, window)
    theirs = series.rolling(window - 1).corr(series.shift(1)).to_numpy()
    exact = indicators.rolling._ac1_exact_windows(one, window, "pearson", np.arange(window - 1, 20_000))
    ours_error = np.max(np.abs(ours[window - 1 : 20_000] - exact))
    pandas_error = np.nanmax(np.abs(theirs[window - 1 : 20_000] - exact))
    print(
        f"  max |ours - exact| (first 2e4 windows) {ours_error:.1e}; "
        f"max |pandas - exact| {pandas_error:.1e}"
    )

    print()
    values = one[: args.pushes].tolist()
    for channels, data in ((1, values), (4, list(four[: args.pushes // 4]))):
        cpu, wall = [], []
        for _ in range(max(3, repeats // 2)):
            monitor = indicators.AC1Monitor(detrend_window, window, channels=channels)
            push = monitor.push
            start_cpu, start_wall = time.process_time(), time.perf_counter()
            for sample in data:
                push(sample)
            cpu.append((time.process_time() - start_cpu) / len(data))
            wall.append((time.perf_counter() - start_wall) / len(data))
        print(
            f"AC1Monitor.push, {channels} channel{'s' if channels > 1 else ' '}: "
            f"{1e6 * statistics.median(cpu):5.2f} us CPU per update "
            f"({1e6 * statistics.median(wall):5.2f} us wall)"
        )


if __name__ == "__main__":
    main()
