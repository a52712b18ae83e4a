"""Tests of the other critical-slowing-down indicators (rolling skewness, kurtosis, low-frequency
power fraction, rolling Kendall tau) against scipy per window, pandas, and their properties."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import signal, stats

from mjcsd import indicators as ind


def _per_window(x, window, function):
    """``function(window samples)`` stamped at each window's last sample, NaN before."""
    out = np.full(x.size, np.nan)
    for end in range(window - 1, x.size):
        out[end] = function(x[end - window + 1 : end + 1])
    return out


def _by_rows(x, window, function):
    """``function(windows, axis=1)`` of all windows at once (scipy's vectorised form of the
    per-window call), stamped at each window's last sample."""
    out = np.full(x.size, np.nan)
    out[window - 1 :] = function(np.lib.stride_tricks.sliding_window_view(x, window))
    return out


def _skewed_signal(rng, n):
    return np.concatenate([rng.normal(size=n // 2), rng.exponential(size=n - n // 2)]) * 2.0 + 3.0


def _ar1(rng, n, phi, scale=1.0):
    noise = rng.standard_normal(n) * scale
    out = np.empty(n)
    out[0] = noise[0] / np.sqrt(1 - phi * phi)
    for t in range(1, n):
        out[t] = phi * out[t - 1] + noise[t]
    return out


# ---------------------------------------------------------------------------------------------
# Skewness and kurtosis


@pytest.mark.parametrize("window", [3, 4, 17, 60])
@pytest.mark.parametrize("bias", [True, False])
def test_skewness_and_kurtosis_equal_scipy_per_window(window, bias):
    rng = np.random.default_rng(window)
    x = _skewed_signal(rng, 400)
    skew = ind.rolling_skewness(x, window, bias=bias)
    np.testing.assert_allclose(
        skew, _per_window(x, window, lambda w: stats.skew(w, bias=bias)), rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(
        skew, _by_rows(x, window, lambda w: stats.skew(w, axis=1, bias=bias)), rtol=1e-9, atol=1e-11)
    if window >= 4:
        kurt = ind.rolling_kurtosis(x, window, bias=bias)
        np.testing.assert_allclose(
            kurt, _per_window(x, window, lambda w: stats.kurtosis(w, fisher=True, bias=bias)),
            rtol=1e-9, atol=1e-11)


def test_the_unbiased_forms_are_pandas_rolling_skew_and_kurt_as_ewstools_uses():
    rng = np.random.default_rng(3)
    x = _skewed_signal(rng, 2000)
    series = pd.Series(x)
    np.testing.assert_allclose(ind.rolling_skewness(x, 50, bias=False), series.rolling(50).skew(),
                               rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(ind.rolling_kurtosis(x, 50, bias=False), series.rolling(50).kurt(),
                               rtol=1e-9, atol=1e-12)


def test_moments_stay_exact_on_a_large_offset_and_nearly_constant_windows():
    # Rotor-speed-like data: 1100 rad/s with 1e-9 rad/s of noise.  The reference is scipy on
    # each window minus its first sample (an exact subtraction for such nearby values).
    rng = np.random.default_rng(4)
    x = 1100.0 + 1e-9 * rng.exponential(size=300)
    window = 25
    np.testing.assert_allclose(ind.rolling_skewness(x, window),
                               _per_window(x, window, lambda w: stats.skew(w - w[0])),
                               rtol=1e-7, atol=1e-8)
    np.testing.assert_allclose(ind.rolling_kurtosis(x, window),
                               _per_window(x, window, lambda w: stats.kurtosis(w - w[0])),
                               rtol=1e-7, atol=1e-8)


@pytest.mark.parametrize("case", ["trend", "steps", "spikes", "quantized"])
def test_moments_on_signals_hard_for_running_sums_equal_scipy(case):
    # Cases where sums of powers cancel badly (a steep trend under tiny noise, level steps, rare
    # huge spikes, coarse quantisation with exact ties): the blocked sums must fall back to the
    # window's own samples.  Reference: scipy on each window minus its first sample.
    rng = np.random.default_rng(5)
    n = 3000
    x = {
        "trend": 5e4 * np.arange(n) / n + 1e-6 * rng.standard_normal(n),
        "steps": np.repeat(rng.normal(size=n // 50) * 100, 50) + 1e-8 * rng.standard_normal(n),
        "spikes": np.where(rng.random(n) < 0.002, 1e6, 0.0) + rng.standard_normal(n),
        "quantized": np.round(rng.standard_normal(n), 1),
    }[case]
    for window in (5, 40, 700):
        for bias in (True, False):
            expected = _by_rows(x, window, lambda w: stats.skew(w - w[:, :1], axis=1, bias=bias))
            np.testing.assert_allclose(ind.rolling_skewness(x, window, bias), expected,
                                       rtol=1e-9, atol=1e-10)
            expected = _by_rows(x, window, lambda w: stats.kurtosis(w - w[:, :1], axis=1, bias=bias))
            np.testing.assert_allclose(ind.rolling_kurtosis(x, window, bias), expected,
                                       rtol=1e-9, atol=1e-10)


def test_constant_windows_give_nan_as_scipy():
    x = np.concatenate([np.full(30, 7.0), np.arange(30.0)])
    skew = ind.rolling_skewness(x, 10)
    kurt = ind.rolling_kurtosis(x, 10)
    assert np.isnan(skew[9:30]).all() and np.isnan(kurt[9:30]).all()
    assert np.isfinite(skew[30:]).all() and np.isfinite(kurt[30:]).all()
    np.testing.assert_allclose(skew[45], 0.0, atol=1e-12)  # a straight line is symmetric


def test_skewness_and_kurtosis_of_a_gaussian_ar1_are_near_zero():
    rng = np.random.default_rng(5)
    x = _ar1(rng, 100_000, 0.5)
    # 500 independent windows of 200 samples: the mean's spread is about 0.01 (skewness) and
    # 0.02 (kurtosis); the unbiased kurtosis is used (the biased one is low by ~6 / W).
    assert abs(np.nanmean(ind.rolling_skewness(x, 200))) < 0.04
    assert abs(np.nanmean(ind.rolling_kurtosis(x, 200, bias=False))) < 0.08
    # An exponential's skewness is 2.
    e = rng.exponential(size=20_000)
    assert np.nanmean(ind.rolling_skewness(e, 1000, bias=False)) == pytest.approx(2.0, abs=0.15)


def test_shape_statistics_are_invariant_to_shift_and_scale():
    rng = np.random.default_rng(6)
    x = _skewed_signal(rng, 300)
    for function in (ind.rolling_skewness, ind.rolling_kurtosis):
        np.testing.assert_allclose(function(3.7 * x - 11.0, 20), function(x, 20), rtol=1e-9)
    np.testing.assert_allclose(ind.rolling_skewness(-x, 20), -ind.rolling_skewness(x, 20), rtol=1e-9)
    np.testing.assert_allclose(ind.rolling_kurtosis(-x, 20), ind.rolling_kurtosis(x, 20), rtol=1e-9)


def test_channels_are_independent_and_keep_their_own_warm_up():
    rng = np.random.default_rng(7)
    x = _skewed_signal(rng, 200).reshape(100, 2)
    x[:5, 1] = np.nan
    for function in (ind.rolling_skewness, ind.rolling_kurtosis):
        both = function(x, 12)
        np.testing.assert_array_equal(both[:, 0], function(x[:, 0], 12))
        np.testing.assert_array_equal(both[:, 1], function(x[:, 1], 12))
        assert np.isnan(both[: 5 + 11, 1]).all() and np.isfinite(both[5 + 11 :, 1]).all()
    both = ind.rolling_low_frequency_fraction(x, 12, 0.4)
    np.testing.assert_array_equal(both[:, 1], ind.rolling_low_frequency_fraction(x[:, 1], 12, 0.4))


# ---------------------------------------------------------------------------------------------
# Low-frequency power fraction


def _scipy_fraction(w, cutoff_fraction):
    frequencies, power = signal.periodogram(w, detrend="constant")  # fs = 1: Nyquist 0.5
    low = (frequencies > 0) & (frequencies <= cutoff_fraction * 0.5)
    return power[low].sum() / power[frequencies > 0].sum()


@pytest.mark.parametrize("window, cutoff", [(4, 0.5), (9, 0.3), (24, 0.25), (25, 0.6), (64, 0.1)])
def test_low_frequency_fraction_equals_scipy_periodogram_per_window(window, cutoff):
    rng = np.random.default_rng(window)
    x = 50.0 + _ar1(rng, 400, 0.6)
    np.testing.assert_allclose(ind.rolling_low_frequency_fraction(x, window, cutoff),
                               _per_window(x, window, lambda w: _scipy_fraction(w, cutoff)),
                               rtol=1e-10, atol=1e-13)


def test_low_frequency_fraction_rises_with_the_autocorrelation():
    rng = np.random.default_rng(8)
    window, cutoff = 41, 0.25  # K = 5 of 20 bins
    means = [np.nanmean(ind.rolling_low_frequency_fraction(_ar1(rng, 40_000, phi), window, cutoff))
             for phi in (0.0, 0.5, 0.9)]
    assert means[0] == pytest.approx(5 / 20, abs=0.01)  # white noise: K / floor(W / 2)
    assert means[0] < means[1] < means[2]


def test_a_sinusoid_in_the_low_band_puts_all_its_power_there():
    window = 32
    t = np.arange(200)
    low = np.sin(2 * np.pi * 3 * t / window + 0.4)  # bin 3 of 16
    high = np.sin(2 * np.pi * 12 * t / window)  # bin 12
    np.testing.assert_allclose(ind.rolling_low_frequency_fraction(low, window, 0.25)[window - 1 :], 1.0,
                               atol=1e-12)
    np.testing.assert_allclose(ind.rolling_low_frequency_fraction(high, window, 0.25)[window - 1 :], 0.0,
                               atol=1e-12)
    affine = ind.rolling_low_frequency_fraction(-4 * (low + high) + 9, window, 0.25)
    np.testing.assert_allclose(affine, ind.rolling_low_frequency_fraction(low + high, window, 0.25),
                               rtol=1e-10)


# ---------------------------------------------------------------------------------------------
# Rolling Kendall tau


@pytest.mark.parametrize("window", [3, 8, 40])
def test_rolling_kendall_tau_equals_scipy_tau_b_per_window_with_ties_and_gaps(window):
    rng = np.random.default_rng(window)
    x = rng.integers(0, 6, 500).astype(float)  # many ties
    x[rng.random(500) < 0.02] = np.nan
    x[:10] = np.nan
    x[200 : 200 + window] = 2.0  # one window of equal values: tau-b undefined
    expected = _per_window(x, window, lambda w: stats.kendalltau(np.arange(window), w).statistic
                           if np.isfinite(w).all() else np.nan)
    got = ind.rolling_kendall_tau(x, window)
    np.testing.assert_array_equal(np.isnan(got), np.isnan(expected))
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-15)


def test_kendall_tau_of_monotone_series_and_invariances():
    x = np.cumsum(np.random.default_rng(1).uniform(0.1, 1.0, 100))
    np.testing.assert_array_equal(ind.rolling_kendall_tau(x, 10)[9:], 1.0)
    np.testing.assert_array_equal(ind.rolling_kendall_tau(-x, 10)[9:], -1.0)
    y = np.random.default_rng(2).normal(size=300)
    np.testing.assert_array_equal(ind.rolling_kendall_tau(np.exp(y) + 5, 25), ind.rolling_kendall_tau(y, 25))
    two = np.column_stack([y, -y])
    np.testing.assert_array_equal(ind.rolling_kendall_tau(two, 25)[:, 1], -ind.rolling_kendall_tau(y, 25))
    # The last value over the whole series is kendall_tau of that series.
    assert ind.rolling_kendall_tau(y, y.size)[-1] == pytest.approx(ind.kendall_tau(y), abs=1e-14)


def test_rolling_kendall_tau_of_a_rolling_ac1_with_its_warm_up():
    rng = np.random.default_rng(3)
    ac1 = ind.resilience_indicator(_ar1(rng, 2000, 0.3), 3, 24)
    tau = ind.rolling_kendall_tau(ac1, 200)
    assert np.isnan(tau[: 3 + 24 - 2 + 199]).all() and np.isfinite(tau[3 + 24 - 2 + 199 :]).all()


# ---------------------------------------------------------------------------------------------
# Bad input


@pytest.mark.parametrize(
    "call, fragment",
    [
        (lambda: ind.rolling_skewness(np.ones(10), 2), "skewness window W must be >= 3"),
        (lambda: ind.rolling_kurtosis(np.ones(10), 3), "kurtosis window W must be >= 4"),
        (lambda: ind.rolling_skewness(np.ones(10), 11), "skewness window W = 11 is longer than the signal"),
        (lambda: ind.rolling_skewness(np.ones(10), 5, bias=1), "bias must be True or False"),
        (lambda: ind.rolling_kurtosis(np.array([1, 2, np.nan, 4, 5, 6.0]), 4), "non-finite value"),
        (lambda: ind.rolling_skewness(np.ones((4, 3, 2)), 3), "must be 1-D or"),
        (lambda: ind.rolling_low_frequency_fraction(np.ones(40), 3, 0.5), "spectral window W must be >= 4"),
        (lambda: ind.rolling_low_frequency_fraction(np.ones(40), 20, 0.0), r"must lie in \(0, 1\)"),
        (lambda: ind.rolling_low_frequency_fraction(np.ones(40), 20, 1.0), r"must lie in \(0, 1\)"),
        (lambda: ind.rolling_low_frequency_fraction(np.ones(40), 20, "x"), "cutoff_fraction must be a number"),
        (lambda: ind.rolling_low_frequency_fraction(np.ones(40), 20, 0.05), "leaves no periodogram bin"),
        (lambda: ind.rolling_low_frequency_fraction(np.ones(40), 21, 0.96), "puts every periodogram bin"),
        (lambda: ind.rolling_kendall_tau(np.ones(10), 2), "Kendall window W must be >= 3"),
        (lambda: ind.rolling_kendall_tau(np.ones(10), 11), "longer than the indicator"),
        (lambda: ind.rolling_kendall_tau(["a", "b", "c"], 3), "must be numeric"),
    ],
)
def test_bad_input_is_refused_in_one_line(call, fragment):
    with pytest.raises(ValueError, match=fragment) as error:
        call()
    assert "\n" not in str(error.value)
