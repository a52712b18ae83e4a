"""Rotor-speed AC1 of the real logs from this reader's decode: equal to the same computation on
orangebox's decode, and reproducing the table of the logs' AC1 in docs/logs.md (measured earlier
on orangebox's decode of the same public logs, tudelft/indiflightSupport).

The table's computation: the whole log linearly resampled to 500 Hz (a grid from its first
sample); the flight = grid samples where the mean of omega[0..3] exceeds 800 rad/s, concatenated;
trailing moving-average detrending over D = 6 samples, then Pearson AC1 over W = 48, median over
the flight; the flight's length [s] and the median of omega[0..3] pooled over it."""

from __future__ import annotations

import numpy as np
import pytest

import _log_oracle as oracle
from mjcsd import indicators as ind
from mjcsd import logs

RATE_HZ, DETREND, WINDOW, FLYING_RAD_S = 500.0, 6, 48, 800.0

# log: flight s, median omega rad/s, AC1 of omega[0..3], AC1 of omegaUnfiltered[0..3] (docs/logs.md)
TABLE = {
    "LOG00472": (22.1, 1967, (0.907, 0.891, 0.921, 0.912), (0.189, 0.196, 0.179, 0.242)),
    "LOG00230": (14.1, 1940, (0.984, 0.985, 0.986, 0.986), (0.674, 0.646, 0.588, 0.534)),
    "LOG00231": (12.4, 1944, (0.985, 0.984, 0.985, 0.985), (0.770, 0.651, 0.769, 0.602)),
    "LOG00257": (9.9, 1966, (0.973, 0.962, 0.977, 0.975), (0.451, 0.366, 0.458, 0.458)),
    "LOG00259": (7.0, 1980, (0.977, 0.975, 0.980, 0.978), (0.532, 0.414, 0.535, 0.549)),
    "LOG00260": (10.4, 1981, (0.980, 0.977, 0.982, 0.979), (0.469, 0.414, 0.489, 0.496)),
    "LOG00262": (7.6, 1979, (0.981, 0.975, 0.982, 0.982), (0.503, 0.428, 0.517, 0.632)),
    "LOG00266": (11.8, 1958, (0.983, 0.981, 0.985, 0.985), (0.549, 0.446, 0.566, 0.591)),
    "LOG00269": (24.3, 1978, (0.981, 0.980, 0.984, 0.983), (0.500, 0.419, 0.510, 0.544)),
}


def flight_statistics(time_s, columns):
    """(flight s, median omega, AC1 of omega[0..3], AC1 of omegaUnfiltered[0..3]) from
    `columns` (name -> rad/s samples at `time_s`), as the table computes them."""
    grid = time_s[0] + np.arange(int(np.floor((time_s[-1] - time_s[0]) * RATE_HZ)) + 1) / RATE_HZ
    resampled = {name: np.interp(grid, time_s, values) for name, values in columns.items()}
    speeds = np.array([resampled[f"omega[{i}]"] for i in range(4)])
    flying = speeds.mean(axis=0) > FLYING_RAD_S

    def ac1(name):
        return float(ind.median_ac1(ind.rolling_ac1(ind.moving_average_detrend(resampled[name][flying], DETREND),
                                                    WINDOW)))

    return (flying.sum() / RATE_HZ, float(np.median(speeds[:, flying])),
            tuple(ac1(f"omega[{i}]") for i in range(4)), tuple(ac1(f"omegaUnfiltered[{i}]") for i in range(4)))


NAMES = [f"omega[{i}]" for i in range(4)] + [f"omegaUnfiltered[{i}]" for i in range(4)]


@pytest.mark.parametrize("path", oracle.real_logs() or [None], ids=lambda p: p.name if p else "absent")
def test_the_ac1_table_is_reproduced_from_this_decode(path):
    if path is None:
        oracle.require_real_logs()
    (log,) = logs.read_log(path)
    seconds, median, ac1_omega, ac1_raw = flight_statistics(log.time_s, {n: log.column(n) for n in NAMES})
    table = TABLE[path.stem]
    assert seconds == pytest.approx(table[0], abs=0.05)
    assert median == pytest.approx(table[1], abs=0.5)
    np.testing.assert_allclose(ac1_omega, table[2], atol=0.0005 + 1e-9)
    np.testing.assert_allclose(ac1_raw, table[3], atol=0.0005 + 1e-9)


def _ac1_on_orangebox(path):
    names, rows, _, _ = oracle.orangebox_decode(path)
    table = rows.astype(np.float64)
    time_s = table[:, names.index("time")] * 1e-6
    return flight_statistics(time_s, {n: table[:, names.index(n)] for n in NAMES})


def test_ac1_equals_the_same_computation_on_orangebox_decode():
    path = min(oracle.require_real_logs(), key=lambda p: p.stat().st_size)
    (log,) = logs.read_log(path)
    assert flight_statistics(log.time_s, {n: log.column(n) for n in NAMES}) == _ac1_on_orangebox(path)


@pytest.mark.slow
@pytest.mark.parametrize("path", oracle.real_logs() or [None], ids=lambda p: p.name if p else "absent")
def test_ac1_equals_orangebox_on_every_log(path):
    if path is None:
        oracle.require_real_logs()
    (log,) = logs.read_log(path)
    assert flight_statistics(log.time_s, {n: log.column(n) for n in NAMES}) == _ac1_on_orangebox(path)
