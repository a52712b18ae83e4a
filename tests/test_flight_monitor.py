"""The monitor in the compiled flight loop (`mjcsd.flight.monitor`, `fly_compiled(..., monitor=...)`).

References: the batch indicator `mjcsd.indicators.resilience_indicator` of the same record's
monitored signal (and a naive per-window numpy computation on synthetic signals), the batch
alarm rule `mjcsd.indicators.AlarmRule.first_alarm` on that batch AC1 and a plain loop over the
rule's words; the flight without the monitor (to the bit).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from mjcsd import indicators
from mjcsd.flight import fly_compiled
from mjcsd.flight import monitor as flight_monitor
from mjcsd.flight.monitor import FlightMonitor, SafeMode
from mjcsd.tasks.quadrotor import FlightConfig
from mjcsd.systems.indiflight import IndiflightProfile

AC1_TOLERANCE = 1e-9

HOVER = FlightConfig(trajectory="hover", loss_of_effectiveness=0.5, duration_s=4.0)
RAMPED = FlightConfig(trajectory="lemniscate", loss_of_effectiveness=0.9, fault_start_s=1.0, fault_ramp_s=4.0,
                      duration_s=6.0)
EXACT_SPEEDS = FlightConfig(trajectory="spiral", loss_of_effectiveness=0.8, fault_start_s=0.5, fault_ramp_s=2.0,
                            duration_s=3.0, esc_telemetry=False)


def rule(threshold: float, consecutive: int = 1, channel="max"):
    return indicators.AlarmRule(threshold=threshold, consecutive=consecutive, channel=channel)


def naive_first_alarm(values: np.ndarray, threshold: float, consecutive: int, channel) -> int | None:
    """The rule in its own words: the first row ending `consecutive` rows whose watched value (a
    channel's, or the largest or the mean finite one) is finite and above the threshold."""
    run = 0
    for i, row in enumerate(values):
        finite = row[np.isfinite(row)]
        if channel == "max":
            watched = float(finite.max()) if finite.size else math.nan
        elif channel == "mean":
            watched = float(finite.mean()) if finite.size else math.nan
        else:
            watched = float(row[channel])
        run = run + 1 if (math.isfinite(watched) and watched > threshold) else 0
        if run >= consecutive:
            return i
    return None


def naive_resilience_indicator(x: np.ndarray, detrend: int, window: int) -> np.ndarray:
    """Detrend by the trailing mean over `detrend` samples, then np.corrcoef of each window's
    lagged pairs (float64, each window on its own, no running sums)."""
    n, channels = x.shape
    out = np.full((n, channels), np.nan)
    for c in range(channels):
        column = x[:, c]
        detrended = np.full(n, np.nan)
        for t in range(detrend - 1, n):
            # x_t - mean(window) as the mean of x_t - x_i: no offset to cancel (1100 + 1e-7 noise)
            detrended[t] = np.mean(column[t] - column[t - detrend + 1:t + 1])
        for t in range(detrend + window - 2, n):
            w = detrended[t - window + 1:t + 1]
            a, b = w[:-1], w[1:]
            if np.ptp(a) == 0 or np.ptp(b) == 0:
                continue
            out[t, c] = np.corrcoef(a, b)[0, 1]
    return out


@pytest.fixture(scope="module")
def plain_flights():
    return {name: fly_compiled(config, 2) for name, config in
            (("hover", HOVER), ("ramped", RAMPED), ("exact", EXACT_SPEEDS))}


@pytest.mark.parametrize("name, config", [("hover", HOVER), ("ramped", RAMPED), ("exact", EXACT_SPEEDS)])
def test_the_monitor_changes_nothing_in_the_flight_and_its_ac1_is_the_batch_one(name, config, plain_flights):
    plain = plain_flights[name]
    record = fly_compiled(config, 2, monitor=FlightMonitor(rule(2.0)))  # never alarms (AC1 <= 1)
    assert record.outcome == plain.outcome and record.failure_time_s == plain.failure_time_s
    for field, values in plain.log.items():
        assert np.array_equal(record.log[field], values), field
    assert np.array_equal(record.monitored, plain.monitored)
    assert np.array_equal(record.ac1, plain.ac1, equal_nan=True)
    batch = indicators.resilience_indicator(record.monitored, 3, 24)
    streamed = record.log["monitor_ac1"]
    assert streamed.shape == batch.shape
    assert np.array_equal(np.isnan(streamed), np.isnan(batch))
    np.testing.assert_allclose(streamed, batch, rtol=0.0, atol=AC1_TOLERANCE)
    largest = np.fmax.reduce(batch, axis=1)  # the largest finite channel, NaN if none is
    np.testing.assert_allclose(record.log["monitor_value"], largest, rtol=0.0, atol=AC1_TOLERANCE)
    assert record.metadata["alarm_index"] is None and record.metadata["alarm_time_s"] is None
    assert record.metadata["monitor"] == {"threshold": 2.0, "consecutive": 1, "channel": "max", "detrend_window": 3,
                                          "window": 24, "estimator": "pearson"}
    assert record.metadata["safe_mode"] is None
    extra = {"monitor", "safe_mode", "alarm_index", "alarm_time_s"}
    assert {k: v for k, v in record.metadata.items() if k not in extra} == plain.metadata


@pytest.mark.parametrize("detrend, window, estimator", [(5, 40, "pearson"), (3, 24, "acf"), (2, 3, "pearson")])
def test_other_windows_and_the_acf_estimator_stream_the_batch_values(detrend, window, estimator):
    monitor = FlightMonitor(rule(2.0), detrend_window=detrend, window=window, estimator=estimator)
    record = fly_compiled(RAMPED, 4, monitor=monitor)
    batch = indicators.resilience_indicator(record.monitored, detrend, window, estimator=estimator)
    streamed = record.log["monitor_ac1"]
    assert np.array_equal(np.isnan(streamed), np.isnan(batch))
    np.testing.assert_allclose(streamed, batch, rtol=0.0, atol=AC1_TOLERANCE)


def _rules_for(batch: np.ndarray):
    """Rules that alarm never, at once and in between, on one channel and on the maximum."""
    # thresholds half-way between neighbouring values of the batch AC1 (never on one of them,
    # where round-off between the batch and the stream could decide the comparison)
    distinct = np.unique(batch[np.isfinite(batch)])
    middle = [float(0.5 * (distinct[i] + distinct[i + 1])) for i in
              (int(q * (distinct.size - 2)) for q in (0.5, 0.9, 0.99))]
    rules = [(1.0, 1, "max"), (-1.0, 1, "max"), (-1.0, 7, 2)]  # never (AC1 <= 1), immediately
    for threshold in middle:
        for consecutive in (1, 4, 25):
            for channel in ("max", "mean", 2, 0):
                rules.append((threshold, consecutive, channel))
    return rules


@pytest.mark.parametrize("config", [HOVER, RAMPED], ids=["hover", "ramped"])
def test_the_alarm_row_is_the_batch_rule_on_the_batch_ac1(config, plain_flights):
    batch = indicators.resilience_indicator(fly_compiled(config, 2).monitored, 3, 24)
    outcomes = set()
    for threshold, consecutive, channel in _rules_for(batch):
        alarm_rule = rule(threshold, consecutive, channel)
        watched = alarm_rule.selected(batch)
        assert not np.any(np.abs(watched - threshold) < 1e-9)  # the rule decides no row by round-off
        record = fly_compiled(config, 2, monitor=FlightMonitor(alarm_rule))
        expected = alarm_rule.first_alarm(batch)
        assert expected == naive_first_alarm(batch, threshold, consecutive, channel)
        assert record.metadata["alarm_index"] == expected, (threshold, consecutive, channel)
        if expected is None:
            assert record.metadata["alarm_time_s"] is None
        else:
            assert record.metadata["alarm_time_s"] == record.time[expected]
        np.testing.assert_allclose(record.log["monitor_value"], alarm_rule.selected(batch), atol=AC1_TOLERANCE)
        outcomes.add("never" if expected is None else ("first" if expected == 24 + 2 - 1 else "later"))
    assert outcomes == {"never", "first", "later"}  # the cases the test is meant to cover all occur


def test_an_alarm_at_the_loss_of_control_row_is_reported():
    # the flight that loses control (tests/regression_flights.py): a low threshold on the damaged
    # rotor alarms well before; the record's rows end at the loss, and the alarm lies in them
    config = FlightConfig(trajectory="spiral", loss_of_effectiveness=0.9, omega_max=1800.0, duration_s=8.0)
    record = fly_compiled(config, 1, monitor=FlightMonitor(rule(0.3, 3, 2)))
    assert record.outcome == "loss_of_control"
    batch = indicators.resilience_indicator(record.monitored, 3, 24)
    index = record.metadata["alarm_index"]
    assert index == rule(0.3, 3, 2).first_alarm(batch) and index is not None
    assert record.metadata["alarm_time_s"] < record.failure_time_s


def _stream(x: np.ndarray, detrend: int, window: int, estimator: str = "pearson") -> np.ndarray:
    """`monitor_push` over the rows of `x` (n, 4), as the loop calls it."""
    settings, flags = flight_monitor.alarm_arrays(
        FlightMonitor(rule(2.0), detrend_window=detrend, window=window, estimator=estimator), None)
    state = flight_monitor.new_monitor_state(flags)
    out = np.empty_like(x)
    ac1 = np.empty(4)
    for t in range(x.shape[0]):
        flight_monitor.monitor_push(np.ascontiguousarray(x[t]), *state, settings, flags, ac1)
        out[t] = ac1
    return out


def test_the_streaming_ac1_holds_on_hard_signals_and_long_runs():
    rng = np.random.default_rng(7)
    n = 6000
    t = np.arange(n)
    x = np.empty((n, 4))
    x[:, 0] = 1100.0 + 1e-7 * rng.standard_normal(n)  # a large offset under tiny noise
    x[:, 1] = 1100.0 + 0.05 * t + 1e-3 * rng.standard_normal(n)  # a steep trend
    x[:, 2] = np.where((t // 500) % 2 == 0, 1234.5, 1234.5 + 1e-2 * rng.standard_normal(n))  # constant spells
    ar = np.zeros(n)
    noise = rng.standard_normal(n)
    for i in range(1, n):
        ar[i] = 0.95 * ar[i - 1] + noise[i]
    x[:, 3] = 900.0 + np.round(ar * 8.0) / 8.0  # quantised AR(1) (ties, repeated values)
    for detrend, window in ((3, 24), (6, 48)):
        streamed = _stream(x, detrend, window)
        batch = indicators.resilience_indicator(x, detrend, window)
        assert np.array_equal(np.isnan(streamed), np.isnan(batch))
        np.testing.assert_allclose(streamed, batch, rtol=0.0, atol=AC1_TOLERANCE)
    naive = naive_resilience_indicator(x[:800], 3, 24)
    np.testing.assert_allclose(_stream(x[:800], 3, 24), naive, rtol=0.0, atol=AC1_TOLERANCE)
    assert np.isnan(_stream(x, 3, 24)[1030:1500, 2]).all()  # windows without variation (a constant spell)
    acf = _stream(x, 3, 24, "acf")
    np.testing.assert_allclose(acf, indicators.resilience_indicator(x, 3, 24, estimator="acf"), rtol=0.0,
                               atol=AC1_TOLERANCE)


def test_a_long_stream_does_not_drift():
    rng = np.random.default_rng(11)
    n = 200_000  # 800 s at 250 Hz
    x = 1500.0 + np.cumsum(rng.standard_normal((n, 4)), axis=0) * 0.1 + rng.standard_normal((n, 4))
    streamed = _stream(x, 3, 24)
    batch = indicators.resilience_indicator(x, 3, 24)
    error = np.nanmax(np.abs(streamed - batch))
    assert error < 1e-12


def test_the_rule_and_the_windows_are_checked():
    for bad in (dict(detrend_window=0), dict(window=2), dict(window=24.0), dict(estimator="kendall")):
        with pytest.raises(ValueError):
            FlightMonitor(rule(0.5), **bad)
    with pytest.raises(ValueError, match="channel"):
        FlightMonitor(rule(0.5, 1, 4))  # four rotors: 0..3
    with pytest.raises(ValueError, match="AlarmRule"):
        FlightMonitor(object())
    with pytest.raises(ValueError, match="needs a monitor"):
        fly_compiled(HOVER, 0, safe_mode=SafeMode(0.5))
    with pytest.raises(ValueError, match="FlightMonitor"):
        fly_compiled(HOVER, 0, monitor=rule(0.5))
    with pytest.raises(ValueError, match="SafeMode"):
        fly_compiled(HOVER, 0, monitor=FlightMonitor(rule(0.5)), safe_mode=0.5)
    # the real chain streams its 500 Hz signal as the profile's "decimate" resampling makes it
    averaged = dataclasses.replace(IndiflightProfile(), resampling="average")
    with pytest.raises(ValueError, match="decimate"):
        fly_compiled(HOVER, 0, chain=averaged, monitor=FlightMonitor(rule(0.5)))
