"""Throughput of mjcsd.indicators beside pandas, measured in the same run.

Prints samples/s (median of several repeats) of the batch rolling AC1 and of the full
resilience indicator (detrend + AC1) on 10^6 samples x 1 and x 4 channels (W = 24, D = 3, the
paper's quadrotor-simulation choice), pandas' ``rolling(W - 1).corr(shifted)`` (the same
Pearson convention) on the same data, and the streaming monitor's microseconds per update.
Then the other indicators (skewness, kurtosis beside pandas' rolling skew/kurt with their
error against the exact per-window value, the low-frequency power fraction, the rolling Kendall
tau), the IndicatorMonitor and AlarmMonitor per update, the threshold calibration on the same
samples and the ROC curve of 10^5 scores.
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

from mjcsd import cli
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
    parser.add_argument("--samples", type=cli.int_in(1, cli.MAX_SAMPLES, why="samples held in memory"), default=1_000_000)
    parser.add_argument("--repeats", type=cli.int_in(1, cli.MAX_REPEATS, why="repeats of a measurement"), default=7)
    parser.add_argument("--pushes", type=cli.int_in(1, cli.MAX_SAMPLES, why="samples held in memory"), default=200_000)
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

    print()
    baselines(one, four, window, repeats, rate, args.pushes)


def per_update(make, data, repeats):
    """Median CPU and wall microseconds per ``push`` of a fresh ``make()`` over ``data``."""
    cpu, wall = [], []
    for _ in range(max(3, repeats // 2)):
        push = make().push
        start_cpu, start_wall = time.process_time(), time.perf_counter()
        for sample in data:
            push(sample)
        cpu.append((time.process_time() - start_cpu) / len(data))
        wall.append((time.perf_counter() - start_wall) / len(data))
    return f"{1e6 * statistics.median(cpu):6.2f} us CPU per update ({1e6 * statistics.median(wall):6.2f} us wall)"


def baselines(one, four, window, repeats, rate, pushes):
    from mjcsd.indicators.baselines import _kurtosis_windows, _skewness_windows

    series = pd.Series(one)
    for name, ours, theirs, exact_windows in (
        ("skewness", indicators.rolling_skewness, lambda w: series.rolling(w).skew(), _skewness_windows),
        ("kurtosis", indicators.rolling_kurtosis, lambda w: series.rolling(w).kurt(), _kurtosis_windows),
    ):
        seconds = median_seconds(lambda ours=ours: ours(one, window), repeats)
        print(f"rolling_{name:<20} x1 channel : {rate(seconds)}")
        seconds = median_seconds(lambda ours=ours: ours(four, window), repeats)
        print(f"rolling_{name:<20} x4 channels: {rate(seconds, 4)}")
        seconds = median_seconds(lambda ours=ours: ours(one, 10 * window), repeats)
        print(f"rolling_{name:<12} W = {10 * window:<4} x1 channel : {rate(seconds)}")
        seconds = median_seconds(lambda theirs=theirs: theirs(window), repeats)
        print(f"pandas rolling(W).{name[:4]:<11}     x1 channel : {rate(seconds)}")
        head = one[:20_000]
        windows = np.lib.stride_tricks.sliding_window_view(head, window)
        exact = exact_windows(windows, False)  # two passes on each window minus its first sample
        ours_error = np.nanmax(np.abs(ours(head, window, bias=False)[window - 1 :] - exact))
        pandas_error = np.nanmax(np.abs(theirs(window).to_numpy()[window - 1 : 20_000] - exact))
        print(f"  bias=False, first 2e4 windows: max |ours - exact| {ours_error:.1e}; "
              f"max |pandas - exact| {pandas_error:.1e}")
    seconds = median_seconds(lambda: indicators.rolling_low_frequency_fraction(one, window, 0.25), repeats)
    print(f"rolling_low_frequency_fraction x1 channel : {rate(seconds)}")
    ac1 = indicators.resilience_indicator(one, 3, window)
    seconds = median_seconds(lambda: indicators.rolling_kendall_tau(ac1, 8 * window), repeats)
    print(f"rolling_kendall_tau W = {8 * window:<5} x1 channel : {rate(seconds)}")

    print()
    data = one[: pushes // 10].tolist()
    for kind, options in (("skewness", {}), ("kurtosis", {}), ("low_frequency_fraction", {"cutoff_fraction": 0.25}),
                          ("kendall_tau", {})):
        line = per_update(lambda kind=kind, options=options: indicators.IndicatorMonitor(kind, window, **options),
                          data, repeats)
        print(f"IndicatorMonitor({kind!r}).push, 1 channel : {line}")
    rows = list(ac1[: pushes // 10].reshape(-1, 1).repeat(4, axis=1))
    rule = indicators.AlarmRule(0.5, 3, "max")
    print(f"AlarmMonitor(k = 3, max of 4).push          : {per_update(lambda: indicators.AlarmMonitor(rule), rows, repeats)}")
    scalar_rule = indicators.AlarmRule(0.5, 3, 0)
    scalars = ac1[: pushes // 10].tolist()
    print(f"AlarmMonitor(k = 3, 1 channel).push         : "
          f"{per_update(lambda: indicators.AlarmMonitor(scalar_rule), scalars, repeats)}")

    print()
    ac1_four = indicators.resilience_indicator(four, 3, window)
    healthy = list(np.array_split(ac1_four, 20))
    seconds = median_seconds(lambda: indicators.calibrate_threshold(
        healthy, sample_rate_hz=500.0, false_alarms_per_hour=1.0, consecutive=3), repeats)
    print(f"calibrate_threshold, {len(ac1_four)} rows x 4 channels in 20 runs: {1e3 * seconds[0]:7.1f} ms CPU")
    rng = np.random.default_rng(1)
    positive, negative = rng.normal(0.5, 1, 50_000), rng.normal(0, 1, 50_000)
    seconds = median_seconds(lambda: indicators.roc_curve(positive, negative), repeats)
    print(f"roc_curve, 5e4 + 5e4 scores                 : {1e3 * seconds[0]:7.1f} ms CPU")


if __name__ == "__main__":
    main()
