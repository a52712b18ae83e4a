"""The monitor and the safe mode on the real craft's chain (`fly_compiled(..., chain=IndiflightProfile())`).

The real chain's monitored signal is the blackbox's rotor speeds resampled to 500 Hz
(`record.monitored`); the loop streams the AC1 of that signal, sample for sample, and applies
the alarm rule there (`mjcsd.flight.kernel`, "One loop").  References: the batch indicator
`mjcsd.indicators.resilience_indicator` of the same record's `record.monitored`, the batch rule
`mjcsd.indicators.AlarmRule.first_alarm` on that batch AC1, the flight without the monitor (to the
bit), and the trajectories' analytic samples at the warped time (`test_safe_mode.analytic_warped`).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from mjcsd import indicators
from mjcsd.flight import fly_compiled
from mjcsd.flight.monitor import FlightMonitor, SafeMode
from mjcsd.systems.indiflight import IndiflightProfile
from mjcsd.tasks.quadrotor import FlightConfig

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_flight_monitor import AC1_TOLERANCE, naive_first_alarm, rule  # noqa: E402
from test_safe_mode import analytic_warped  # noqa: E402

PROFILE = IndiflightProfile()
D, W = PROFILE.ac1_detrend_window, PROFILE.ac1_window  # the record's own AC1 windows (6, 48 at 500 Hz)
EVERY = int(round(PROFILE.log_rate_hz / PROFILE.resample_rate_hz))  # log rows per monitored sample (2)
HOVER = FlightConfig(trajectory="hover", loss_of_effectiveness=0.5, duration_s=3.0)
RAMPED = FlightConfig(trajectory="lemniscate", loss_of_effectiveness=0.9, fault_start_s=1.0, fault_ramp_s=4.0,
                      duration_s=6.0)


def real(config, seed, **options):
    return fly_compiled(config, seed, chain=PROFILE, **options)


@pytest.fixture(scope="module")
def plain_flights():
    return {"hover": real(HOVER, 3), "ramped": real(RAMPED, 5)}


@pytest.mark.parametrize("name, config, seed", [("hover", HOVER, 3), ("ramped", RAMPED, 5)])
def test_the_monitor_changes_nothing_in_the_real_flight_and_streams_the_batch_ac1(name, config, seed,
                                                                                  plain_flights):
    plain = plain_flights[name]
    record = real(config, seed, monitor=FlightMonitor(rule(2.0), detrend_window=D, window=W))  # never alarms
    assert record.outcome == plain.outcome and record.failure_time_s == plain.failure_time_s
    for field, values in plain.log.items():
        assert np.array_equal(record.log[field], values, equal_nan=True), field
    assert np.array_equal(record.monitored, plain.monitored)
    assert np.array_equal(record.ac1, plain.ac1, equal_nan=True)
    assert len(record.monitored) == len(record.time[::EVERY]) > D + W
    batch = indicators.resilience_indicator(record.monitored, D, W)
    np.testing.assert_array_equal(batch, record.ac1)  # (the record's AC1 is this batch one)
    streamed = record.log["monitor_ac1"]
    assert streamed.shape == batch.shape
    assert np.array_equal(np.isnan(streamed), np.isnan(batch))
    assert np.isfinite(streamed).sum() > 0.9 * streamed.size
    np.testing.assert_allclose(streamed, batch, rtol=0.0, atol=AC1_TOLERANCE)
    np.testing.assert_allclose(record.log["monitor_value"], np.fmax.reduce(batch, axis=1), rtol=0.0,
                               atol=AC1_TOLERANCE)
    assert record.metadata["alarm_index"] is None and record.metadata["alarm_time_s"] is None
    extra = {"monitor", "safe_mode", "alarm_index", "alarm_time_s"}
    assert {k: v for k, v in record.metadata.items() if k not in extra} == plain.metadata


@pytest.mark.parametrize("detrend, window, estimator", [(3, 24, "acf"), (2, 3, "pearson")])
def test_other_windows_stream_the_batch_values_of_the_500_hz_signal(detrend, window, estimator):
    monitor = FlightMonitor(rule(2.0), detrend_window=detrend, window=window, estimator=estimator)
    record = real(HOVER, 4, monitor=monitor)
    batch = indicators.resilience_indicator(record.monitored, detrend, window, estimator=estimator)
    streamed = record.log["monitor_ac1"]
    assert np.array_equal(np.isnan(streamed), np.isnan(batch))
    np.testing.assert_allclose(streamed, batch, rtol=0.0, atol=AC1_TOLERANCE)


def test_the_real_alarm_sample_is_the_batch_rule_on_the_batch_ac1(plain_flights):
    plain = plain_flights["hover"]
    batch = indicators.resilience_indicator(plain.monitored, D, W)
    distinct = np.unique(batch[np.isfinite(batch)])
    # thresholds half-way between neighbouring values of the batch AC1 (round-off decides no sample)
    middle = [float(0.5 * (distinct[i] + distinct[i + 1])) for i in
              (int(q * (distinct.size - 2)) for q in (0.5, 0.95))]
    rules = [(1.0, 1, "max"), (-1.0, 1, "max")]
    rules += [(threshold, consecutive, channel) for threshold in middle for consecutive in (1, 20)
              for channel in ("max", "mean", 1)]
    outcomes = set()
    sample_times = plain.time[::EVERY]
    for threshold, consecutive, channel in rules:
        alarm_rule = rule(threshold, consecutive, channel)
        assert not np.any(np.abs(alarm_rule.selected(batch) - threshold) < 1e-9)
        record = real(HOVER, 3, monitor=FlightMonitor(alarm_rule, detrend_window=D, window=W))
        expected = alarm_rule.first_alarm(batch)
        assert expected == naive_first_alarm(batch, threshold, consecutive, channel)
        assert record.metadata["alarm_index"] == expected, (threshold, consecutive, channel)
        if expected is None:
            assert record.metadata["alarm_time_s"] is None
        else:
            assert record.metadata["alarm_time_s"] == sample_times[expected]
        np.testing.assert_allclose(record.log["monitor_value"], alarm_rule.selected(batch), atol=AC1_TOLERANCE)
        for field, values in plain.log.items():  # (without a safe mode the alarm changes nothing)
            assert np.array_equal(record.log[field], values, equal_nan=True), field
        outcomes.add("never" if expected is None else ("first" if expected == D + W - 2 else "later"))
    assert outcomes == {"never", "first", "later"}  # the cases the test is meant to cover all occur


def _mid_flight_rule(record):
    """A rule on one rotor whose first alarm falls after the first quarter of the flight and at
    least 1 s before its end: its threshold half-way between a later record value of the rotor's
    batch AC1 and the largest one before it (the first rotor that has one)."""
    batch = indicators.resilience_indicator(record.monitored, D, W)
    end = len(batch) - int(PROFILE.resample_rate_hz)
    for channel in range(4):
        ac1 = batch[:, channel]
        running = np.fmax.accumulate(ac1)
        records = [i for i in range(len(ac1) // 4, end) if ac1[i] > running[i - 1]]
        if records:
            index = records[0]
            alarm_rule = rule(0.5 * (running[index - 1] + ac1[index]), 1, channel)
            assert alarm_rule.first_alarm(batch) == index
            return alarm_rule, index
    raise AssertionError("no later record of the AC1 on any rotor: pick another seed")


@pytest.mark.parametrize("speed_fraction, transition", [(0.3, 0.5), (0.0, 0.4)])
def test_after_the_real_alarm_the_flight_follows_the_warped_reference(speed_fraction, transition, plain_flights):
    plain = plain_flights["ramped"]
    alarm_rule, index = _mid_flight_rule(plain)
    monitor = FlightMonitor(alarm_rule, detrend_window=D, window=W)
    monitored = real(RAMPED, 5, monitor=monitor)
    guarded = real(RAMPED, 5, monitor=monitor, safe_mode=SafeMode(speed_fraction, transition))
    assert monitored.metadata["alarm_index"] == guarded.metadata["alarm_index"] == index
    row = index * EVERY  # the log row of the alarm sample
    t_a = guarded.metadata["alarm_time_s"]
    assert t_a == guarded.time[row]
    assert guarded.metadata["safe_mode"] == {"speed_fraction": speed_fraction, "transition_s": transition}
    # identical up to and with the alarm row (the safe mode acts from the next controller step on)
    for name, values in monitored.log.items():
        last = index if name in ("monitor_ac1", "monitor_value") else row  # (those on the 500 Hz samples)
        assert np.array_equal(guarded.log[name][:last + 1], values[:last + 1], equal_nan=True), name
    assert np.array_equal(guarded.monitored[:index + 1], monitored.monitored[:index + 1])
    assert not np.array_equal(guarded.log["position_ned"][row + 2:], monitored.log["position_ned"][row + 2:])
    # after it, the reference is the trajectory's at tau(t), and it slows down
    trajectory = RAMPED.make_trajectory()
    expected = np.array([analytic_warped(trajectory, t_a, t, speed_fraction, transition)[0:3]
                         for t in guarded.time[row:]])
    np.testing.assert_allclose(guarded.log["reference_position_ned"][row:], expected, rtol=0.0, atol=1e-9)
    late = guarded.time > t_a + transition + 0.01
    step_guarded = np.linalg.norm(np.diff(guarded.log["reference_position_ned"][late], axis=0), axis=1)
    step_plain = np.linalg.norm(np.diff(monitored.log["reference_position_ned"][late], axis=0), axis=1)
    assert step_plain.mean() > 0.0
    np.testing.assert_allclose(step_guarded.sum() / step_plain.sum(), speed_fraction, atol=0.1)
    # the flight goes on tracking the slowed reference
    assert guarded.outcome == monitored.outcome == "tracked"

