"""Tests of the alarm rule, its streaming monitor and the threshold calibration
(mjcsd.indicators.alarm) against naive per-row loops and analytic rates."""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest
from scipy import stats

from mjcsd import indicators as ind


def _naive_selected(values, channel):
    values = np.asarray(values, dtype=float)
    if values.ndim == 1:
        return np.where(np.isfinite(values), values, np.nan)
    if isinstance(channel, int):
        return values[:, channel]
    out = np.full(values.shape[0], np.nan)
    for i, row in enumerate(values):
        finite = row[np.isfinite(row)]
        if finite.size:
            out[i] = finite.max() if channel == "max" else math.fsum(finite) / finite.size
    return out


def _naive_condition(values, threshold, k, channel):
    selected = _naive_selected(values, channel)
    return np.array([
        i >= k - 1 and all(math.isfinite(v) and v > threshold for v in selected[i - k + 1 : i + 1])
        for i in range(selected.size)
    ])


def _random_values(rng, n, channels, nan_fraction=0.1):
    values = rng.normal(0.5, 0.2, size=(n, channels))
    values[rng.random((n, channels)) < nan_fraction] = np.nan
    values[: rng.integers(0, 10)] = np.nan  # a warm-up
    return values


@pytest.mark.parametrize("channel", [0, 2, "max", "mean"])
@pytest.mark.parametrize("k", [1, 2, 5])
def test_first_alarm_and_onsets_match_a_per_row_loop(channel, k):
    rng = np.random.default_rng(k * 10 + (channel if isinstance(channel, int) else 7))
    for _ in range(20):
        values = _random_values(rng, 200, 3)
        threshold = float(rng.uniform(0.3, 0.8))
        rule = ind.AlarmRule(threshold, k, channel)
        expected = _naive_condition(values, threshold, k, channel)
        np.testing.assert_array_equal(rule.condition(values), expected)
        assert rule.first_alarm(values) == (int(np.argmax(expected)) if expected.any() else None)
        rising = [i for i in range(expected.size) if expected[i] and (i == 0 or not expected[i - 1])]
        np.testing.assert_array_equal(rule.alarm_onsets(values), rising)


def test_selected_is_nanmax_or_nanmean_and_nan_where_every_channel_is_nan():
    rng = np.random.default_rng(1)
    values = _random_values(rng, 300, 4, nan_fraction=0.4)
    values[5] = np.nan
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        np.testing.assert_array_equal(ind.AlarmRule(0.0).selected(values), np.nanmax(values, axis=1))
        np.testing.assert_allclose(ind.AlarmRule(0.0, channel="mean").selected(values),
                                   np.nanmean(values, axis=1), rtol=1e-15, atol=0)
    assert np.isnan(ind.AlarmRule(0.0).selected(values)[5])
    np.testing.assert_array_equal(ind.AlarmRule(0.0, channel=3).selected(values), values[:, 3])
    one = values[:, 0]
    for channel in (0, "max", "mean"):
        np.testing.assert_array_equal(ind.AlarmRule(0.0, channel=channel).selected(one), one)


def test_infinite_values_never_count_as_above_the_threshold():
    values = np.array([np.inf, 2.0, np.inf, 2.0, 2.0])
    rule = ind.AlarmRule(1.0, consecutive=2)
    assert rule.first_alarm(values) == 4
    np.testing.assert_array_equal(rule.alarm_onsets(values), [4])


def test_a_series_above_the_threshold_throughout_alarms_at_row_k_minus_1_once():
    for k in (1, 3, 10):
        rule = ind.AlarmRule(0.5, k)
        assert rule.first_alarm(np.ones(20)) == k - 1
        np.testing.assert_array_equal(rule.alarm_onsets(np.ones(20)), [k - 1])
        assert k == 1 or rule.first_alarm(np.ones(k - 1)) is None
        assert rule.first_alarm(np.full(20, 0.5)) is None  # strictly above


@pytest.mark.parametrize("channel", [1, "max", "mean"])
@pytest.mark.parametrize("k", [1, 4])
def test_the_streaming_monitor_equals_the_batch_rule(channel, k):
    rng = np.random.default_rng(3 + k)
    for _ in range(10):
        values = _random_values(rng, 300, 3)
        rule = ind.AlarmRule(float(rng.uniform(0.3, 0.7)), k, channel)
        monitor = ind.AlarmMonitor(rule)
        condition = rule.condition(values)
        first = rule.first_alarm(values)
        for i, row in enumerate(values):
            latched = monitor.push(row if i % 2 else list(row))
            assert latched == (first is not None and i >= first)
            assert monitor.active == condition[i]
        assert monitor.alarm_index == first
        assert monitor.onsets == rule.alarm_onsets(values).size
        monitor.reset()
        assert monitor.alarm_index is None and monitor.onsets == 0 and not monitor.alarm


def test_the_one_channel_monitor_takes_plain_numbers():
    rng = np.random.default_rng(5)
    values = _random_values(rng, 500, 1)[:, 0]
    rule = ind.AlarmRule(0.6, 3)
    monitor = ind.AlarmMonitor(rule, channels=1)
    for value in values:
        monitor.push(float(value))
    assert monitor.alarm_index == rule.first_alarm(values)
    with pytest.raises(ValueError, match="expects 1 values per row"):
        monitor.push([0.1, 0.2])


def test_alarm_score_is_the_threshold_below_which_the_rule_alarms():
    rng = np.random.default_rng(7)
    for k in (1, 2, 6):
        for channel in (0, "max", "mean"):
            values = _random_values(rng, 100, 2)
            score = ind.alarm_score(values, consecutive=k, channel=channel)
            assert ind.AlarmRule(score, k, channel).first_alarm(values) is None
            assert ind.AlarmRule(np.nextafter(score, -np.inf), k, channel).first_alarm(values) is not None
    assert ind.alarm_score(np.full(10, np.nan)) == -math.inf


@pytest.mark.parametrize(
    "arguments, fragment",
    [
        ((math.nan,), "threshold must be finite"),
        ((math.inf,), "threshold must be finite"),
        (("0.5",), "threshold must be a real number"),
        ((True,), "threshold must be a real number"),
        ((0.5, 0), "consecutive samples k must be >= 1"),
        ((0.5, 2.0), "consecutive samples k must be an integer"),
        ((0.5, True), "consecutive samples k must be an integer"),
        ((0.5, 1, -1), "channel must be >= 0"),
        ((0.5, 1, "min"), "channel must be a column index"),
        ((0.5, 1, 1.0), "channel must be an integer"),
    ],
)
def test_bad_rules_are_refused_in_one_line(arguments, fragment):
    with pytest.raises(ValueError, match=fragment) as error:
        ind.AlarmRule(*arguments)
    assert "\n" not in str(error.value)


def test_the_rule_is_frozen_and_names_its_settings():
    rule = ind.AlarmRule(np.float32(0.5), np.int64(3), 2)
    assert type(rule.threshold) is float and type(rule.consecutive) is int
    with pytest.raises(dataclasses.FrozenInstanceError):
        rule.threshold = 0.7
    assert rule.describe() == {"alarm_threshold": 0.5, "alarm_consecutive": 3, "alarm_channel": 2}


def test_bad_values_are_refused():
    with pytest.raises(ValueError, match="channel 3 does not exist"):
        ind.AlarmRule(0.5, channel=3).first_alarm(np.zeros((10, 3)))
    with pytest.raises(ValueError, match="must be numeric"):
        ind.AlarmRule(0.5).first_alarm(["a", "b"])
    with pytest.raises(ValueError, match="empty"):
        ind.AlarmRule(0.5).first_alarm([])
    with pytest.raises(ValueError, match="must be an AlarmRule"):
        ind.AlarmMonitor(0.5)
    with pytest.raises(ValueError, match="channel 2 does not exist"):
        ind.AlarmMonitor(ind.AlarmRule(0.5, channel=2), channels=2)


# ---------------------------------------------------------------------------------------------
# Calibration


def _onsets(series_list, threshold, k, channel):
    rule = ind.AlarmRule(threshold, k, channel)
    return sum(rule.alarm_onsets(series).size for series in series_list)


def _check_calibration(series_list, fs, target, k, channel):
    """The calibrated threshold against a brute-force scan of every candidate threshold."""
    calibration = ind.calibrate_alarm(series_list, sample_rate_hz=fs, false_alarms_per_hour=target,
                                      consecutive=k, channel=channel)
    hours = sum(np.asarray(s).shape[0] for s in series_list) / fs / 3600
    allowed = math.floor(target * hours * (1 + 1e-12))
    # N(t) changes only at the run minima; checking every one of them (and t) covers all t.
    candidates = np.unique(np.concatenate([
        _run_minima(s, k, channel) for s in series_list]))
    candidates = candidates[np.isfinite(candidates)]
    t = calibration.threshold
    assert _onsets(series_list, t, k, channel) == calibration.onsets <= allowed
    assert all(_onsets(series_list, c, k, channel) <= allowed for c in candidates[candidates >= t])
    lower = candidates[candidates < t]
    if lower.size:  # minimal: just below t the target is missed
        assert _onsets(series_list, np.nextafter(t, -np.inf), k, channel) > allowed
    else:
        assert t == candidates[0]
    assert calibration.allowed_onsets == allowed
    assert calibration.healthy_hours == pytest.approx(hours)
    assert ind.calibrate_threshold(series_list, sample_rate_hz=fs, false_alarms_per_hour=target,
                                   consecutive=k, channel=channel) == t
    return calibration


def _run_minima(series, k, channel):
    selected = _naive_selected(series, channel)
    return np.array([min(selected[i - k + 1 : i + 1]) if i >= k - 1 else np.nan
                     for i in range(selected.size)])


@pytest.mark.parametrize("k", [1, 3])
@pytest.mark.parametrize("channel", [0, "max"])
def test_the_calibrated_threshold_is_the_smallest_that_meets_the_target(k, channel):
    rng = np.random.default_rng(11 * k)
    for target in (0.5, 20.0, 200.0, 5000.0):
        series = [_random_values(rng, int(rng.integers(50, 400)), 2) for _ in range(4)]
        _check_calibration(series, 10.0, target, k, channel)


def test_calibration_handles_a_rate_that_is_not_monotone_in_the_threshold():
    # Above 0.4 one excursion, above 0.6 two (the dip splits it), above 1 none.
    series = [np.array([np.nan, 1.0, 1.0, 0.5, 1.0, 1.0, np.nan])]
    fs = 7.0 / 3600.0  # the series lasts one hour
    assert _check_calibration(series, fs, 1.0, 1, "max").threshold == 1.0
    assert _check_calibration(series, fs, 2.0, 1, "max").threshold == 0.5


def test_short_healthy_data_give_the_highest_statistic_and_say_so():
    rng = np.random.default_rng(2)
    series = [rng.normal(size=1000), rng.normal(size=500)]
    calibration = ind.calibrate_alarm(series, sample_rate_hz=100.0, false_alarms_per_hour=1.0,
                                      consecutive=2)
    # 15 s of data: one alarm per hour allows none in the data.
    assert calibration.allowed_onsets == 0 and calibration.onsets == 0
    assert calibration.threshold == max(ind.alarm_score(s, consecutive=2) for s in series)
    assert calibration.resolution_per_hour == pytest.approx(3600 / 15)


def test_calibrated_rate_of_white_noise_matches_the_analytic_onset_rate():
    # For i.i.d. samples and k = 1 an onset is a sample above t after one below: rate per
    # sample p (1 - p) with p = P(x > t).
    rng = np.random.default_rng(4)
    fs, target = 100.0, 3600.0  # 0.01 onsets per sample
    series = [rng.normal(size=50_000) for _ in range(4)]
    threshold = ind.calibrate_threshold(series, sample_rate_hz=fs, false_alarms_per_hour=target)
    p = stats.norm.sf(threshold)
    assert p * (1 - p) * fs * 3600 == pytest.approx(target, rel=0.08)


def test_a_target_every_threshold_meets_returns_the_lowest_statistic():
    series = [np.array([0.2, 0.3, 0.1, 0.4])]
    assert ind.calibrate_threshold(series, sample_rate_hz=1.0, false_alarms_per_hour=3600.0 * 4) == 0.1


@pytest.mark.parametrize(
    "keywords, fragment",
    [
        (dict(false_alarms_per_hour=0.0), "target false-alarm rate must be positive"),
        (dict(false_alarms_per_hour=-1.0), "target false-alarm rate must be positive"),
        (dict(false_alarms_per_hour=math.nan), "target false-alarm rate must be positive"),
        (dict(sample_rate_hz=0.0), "sample rate must be positive"),
        (dict(consecutive=0), "consecutive samples k must be >= 1"),
        (dict(channel="median"), "channel must be a column index"),
    ],
)
def test_bad_calibrations_are_refused_in_one_line(keywords, fragment):
    arguments = dict(sample_rate_hz=100.0, false_alarms_per_hour=1.0) | keywords
    with pytest.raises(ValueError, match=fragment) as error:
        ind.calibrate_threshold([np.zeros(10)], **arguments)
    assert "\n" not in str(error.value)


def test_bad_healthy_series_are_refused():
    arguments = dict(sample_rate_hz=100.0, false_alarms_per_hour=1.0)
    with pytest.raises(ValueError, match="healthy_series is empty"):
        ind.calibrate_threshold([], **arguments)
    with pytest.raises(ValueError, match="must be a list"):
        ind.calibrate_threshold(np.zeros(10), **arguments)
    with pytest.raises(ValueError, match="no finite values"):
        ind.calibrate_threshold([np.full(10, np.nan)], **arguments)
    with pytest.raises(ValueError, match="healthy series 1 must be numeric"):
        ind.calibrate_threshold([np.zeros(3), ["x"]], **arguments)


@pytest.mark.parametrize("k", [1, 2, 5])
def test_run_minimum_and_rising_edges_match_per_row_loops(k):
    """The two pieces the rule and the early-warning study's one-pass margin share."""
    rng = np.random.default_rng(k)
    series = rng.normal(size=120)
    series[rng.integers(0, 120, 8)] = np.nan
    series[rng.integers(0, 120, 2)] = np.inf
    expected = [min(series[i - k + 1 : i + 1]) if i >= k - 1 and np.isfinite(series[i - k + 1 : i + 1]).all()
                else np.nan for i in range(series.size)]
    np.testing.assert_array_equal(ind.run_minimum(series, k), expected)
    condition = rng.random(50) < 0.4
    rising = [i for i in range(condition.size) if condition[i] and (i == 0 or not condition[i - 1])]
    np.testing.assert_array_equal(ind.rising_edges(condition), rising)
    assert ind.rising_edges(np.zeros(0, dtype=bool)).size == 0
    with pytest.raises(ValueError):
        ind.run_minimum(np.ones((3, 2)), k)
    with pytest.raises(ValueError):
        ind.run_minimum(series, 0)
