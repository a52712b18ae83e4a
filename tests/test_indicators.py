"""Tests of mjcsd.indicators against analytic results and independent per-window formulas."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from mjcsd import indicators as ind


def ar1(rng, n, rho, sigma=1.0, channels=None):
    shape = (n,) if channels is None else (n, channels)
    noise = sigma * rng.standard_normal(shape)
    x = np.empty(shape)
    x[0] = noise[0] / np.sqrt(1 - rho**2)
    for t in range(1, n):
        x[t] = rho * x[t - 1] + noise[t]
    return x


def naive_ac1(x, window, estimator="pearson", ends=None):
    """Per-window reference: numpy.corrcoef of the lagged pairs, or R's acf formula."""
    ends = range(window - 1, x.size) if ends is None else ends
    out = {}
    for t in ends:
        w = x[t - window + 1 : t + 1]
        if estimator == "pearson":
            out[t] = np.corrcoef(w[:-1], w[1:])[0, 1]
        else:
            # Shift by the first sample before taking the mean: at an offset of 1100 the mean's
            # own round-off would enter the acf numerator at first order (~1e-9 relative).
            d = w - w[0]
            d = d - d.mean()
            out[t] = np.dot(d[:-1], d[1:]) / np.dot(d, d)
    return out


def naive_detrend(x, d):
    out = np.full(x.size, np.nan)
    for t in range(d - 1, x.size):
        out[t] = x[t] - x[t - d + 1 : t + 1].mean()
    return out


# --- detrending ----------------------------------------------------------------------------


@pytest.mark.parametrize("detrend_window", [1, 2, 3, 6, 17, 40])
def test_detrend_matches_trailing_mean(detrend_window):
    rng = np.random.default_rng(1)
    x = 5.0 + rng.standard_normal(700)
    out = ind.moving_average_detrend(x, detrend_window)
    expected = naive_detrend(x, detrend_window)
    assert np.isnan(out[: detrend_window - 1]).all()
    np.testing.assert_allclose(
        out[detrend_window - 1 :], expected[detrend_window - 1 :], atol=1e-12
    )


def test_detrend_is_causal():
    rng = np.random.default_rng(2)
    x = rng.standard_normal(300)
    y = x.copy()
    y[200:] += 100.0  # the future changes; the past outputs must not
    a = ind.moving_average_detrend(x, 5)
    b = ind.moving_average_detrend(y, 5)
    np.testing.assert_array_equal(a[:200], b[:200])


# --- AC1 conventions -----------------------------------------------------------------------


@pytest.mark.parametrize("estimator", ind.ESTIMATORS)
@pytest.mark.parametrize("window", [3, 4, 24, 48, 300])
def test_rolling_ac1_matches_naive(estimator, window):
    rng = np.random.default_rng(3)
    x = ar1(rng, 1500, 0.6)
    out = ind.rolling_ac1(x, window, estimator)
    assert np.isnan(out[: window - 1]).all()
    reference = naive_ac1(x, window, estimator)
    ends = np.array(list(reference))
    np.testing.assert_allclose(out[ends], [reference[t] for t in ends], rtol=0, atol=1e-12)


def test_pearson_is_pandas_autocorr():
    rng = np.random.default_rng(4)
    x = ar1(rng, 400, 0.3)
    out = ind.rolling_ac1(x, 32, "pearson")
    for t in (31, 100, 399):
        assert out[t] == pytest.approx(pd.Series(x[t - 31 : t + 1]).autocorr(1), abs=1e-12)


def test_acf_is_r_acf_formula():
    # R: acf(x, lag.max=1)$acf[2] = sum((x[-n]-m)(x[-1]-m)) / sum((x-m)^2), one mean m.
    x = np.array([1.0, 3.0, 2.0, 5.0, 4.0, 6.0])
    m = x.mean()
    expected = np.sum((x[:-1] - m) * (x[1:] - m)) / np.sum((x - m) ** 2)
    assert ind.rolling_ac1(x, 6, "acf")[-1] == pytest.approx(expected, abs=1e-15)
    assert ind.rolling_ac1(x, 6, "pearson")[-1] == pytest.approx(
        np.corrcoef(x[:-1], x[1:])[0, 1], abs=1e-15
    )


def test_ar1_recovers_rho():
    rng = np.random.default_rng(5)
    rho, window = 0.7, 200
    x = ar1(rng, 40_000, rho)
    for estimator in ind.ESTIMATORS:
        median = ind.median_ac1(ind.rolling_ac1(x, window, estimator))
        # sampling error of a 200-sample AC1 is ~ sqrt((1-rho^2)/W) = 0.05; its bias ~ -(1+3rho)/W
        assert abs(median - rho) < 0.03, (estimator, median)


def test_white_noise_after_detrending():
    # After MA(D) detrending white noise has lag-1 autocorrelation exactly -1/(D(D-1)).
    rng = np.random.default_rng(6)
    for detrend_window in (3, 4, 6):
        x = rng.standard_normal(200_000)
        out = ind.resilience_indicator(x, detrend_window, 400)
        expected = -1.0 / (detrend_window * (detrend_window - 1))
        assert abs(ind.median_ac1(out) - expected) < 0.01


# --- numerics ------------------------------------------------------------------------------


@pytest.mark.parametrize("estimator", ind.ESTIMATORS)
def test_large_offset_small_noise(estimator):
    # Rotor speeds: ~1100 rad/s +- 0.01 over 10^6 samples; compare sampled windows.
    rng = np.random.default_rng(7)
    n, window = 1_000_000, 24
    x = 1100.0 + 0.01 * rng.standard_normal(n)
    out = ind.rolling_ac1(x, window, estimator)
    ends = np.concatenate(
        [np.arange(window - 1, window + 200), rng.integers(window, n, 800), [n - 1]]
    )
    reference = naive_ac1(x, window, estimator, ends)
    assert max(abs(out[t] - reference[t]) for t in ends) < 1e-9


def test_large_offset_resilience_indicator():
    rng = np.random.default_rng(8)
    n, d, w = 1_000_000, 3, 24
    x = 1100.0 + 0.01 * ar1(rng, n, 0.5)
    out = ind.resilience_indicator(x, d, w)
    ends = rng.integers(d + w, n, 600)
    worst = 0.0
    for t in ends:
        segment = x[t - d - w + 2 : t + 1]
        detrended = naive_detrend(segment, d)[d - 1 :]
        worst = max(worst, abs(out[t] - np.corrcoef(detrended[:-1], detrended[1:])[0, 1]))
    assert worst < 1e-9


def test_steep_trend_tiny_noise_is_recomputed_exactly():
    rng = np.random.default_rng(9)
    x = np.linspace(0.0, 5000.0, 20_000) + 1e-4 * rng.standard_normal(20_000)
    for estimator in ind.ESTIMATORS:
        out = ind.rolling_ac1(x, 24, estimator)
        ends = rng.integers(23, x.size, 300)
        reference = naive_ac1(x, 24, estimator, ends)
        assert max(abs(out[t] - reference[t]) for t in ends) < 1e-9


def longdouble_ac1(x, window, estimator):
    """Every window's AC1 in extended precision (an independent, slow reference)."""
    w = np.lib.stride_tricks.sliding_window_view(x.astype(np.longdouble), window)
    if estimator == "pearson":
        a = w[:, :-1] - w[:, :-1].mean(axis=1, keepdims=True)
        b = w[:, 1:] - w[:, 1:].mean(axis=1, keepdims=True)
        value = (a * b).sum(axis=1) / np.sqrt((a * a).sum(axis=1) * (b * b).sum(axis=1))
    else:
        d = w - w.mean(axis=1, keepdims=True)
        value = (d[:, :-1] * d[:, 1:]).sum(axis=1) / (d * d).sum(axis=1)
    return value.astype(float)


@pytest.mark.skipif(np.finfo(np.longdouble).eps > 1e-18, reason="needs 80-bit long double")
@pytest.mark.parametrize("estimator", ind.ESTIMATORS)
@pytest.mark.parametrize("window", [3, 4, 24, 100])
@pytest.mark.parametrize("signal", ["offset", "trend"])
def test_hard_windows_against_extended_precision(estimator, window, signal):
    # Short windows of a large offset (nearly constant windows) and steep trends under tiny
    # noise are where one-pass sums cancel; the result must still be accurate everywhere.
    rng = np.random.default_rng(14)
    n = 30_000
    t = np.arange(n)
    x = 1100.0 + 1e-4 * rng.standard_normal(n)
    if signal == "trend":
        x += 0.1 * t + 5.0 * np.sin(t / 300.0)
    out = ind.rolling_ac1(x, window, estimator)
    reference = longdouble_ac1(x, window, estimator)
    assert np.max(np.abs(out[window - 1 :] - reference)) < 1e-9


def test_constant_window_is_nan():
    x = np.r_[np.ones(30), np.arange(30.0)]
    out = ind.rolling_ac1(x, 10)
    assert np.isnan(out[9:30]).all()
    assert np.isfinite(out[40:]).all()


# --- variance --------------------------------------------------------------------------------


@pytest.mark.parametrize("ddof", [0, 1])
def test_rolling_variance_matches_numpy(ddof):
    rng = np.random.default_rng(10)
    x = 1100 + 0.01 * rng.standard_normal(3000)
    out = ind.rolling_variance(x, 48, ddof=ddof)
    windows = np.lib.stride_tricks.sliding_window_view(x, 48)
    expected = windows.var(axis=1, ddof=ddof)
    assert np.isnan(out[:47]).all()
    np.testing.assert_allclose(out[47:], expected, rtol=1e-9)
    np.testing.assert_allclose(ind.rolling_std(x, 48, ddof=ddof)[47:], np.sqrt(expected), rtol=1e-9)


# --- shapes, warm-up, summary ----------------------------------------------------------------


def test_multichannel_is_per_channel():
    rng = np.random.default_rng(11)
    x = ar1(rng, 2000, 0.4, channels=4) + np.array([1000.0, 1100.0, 1200.0, 0.0])
    out = ind.resilience_indicator(x, 3, 24, "acf")
    assert out.shape == x.shape
    for channel in range(4):
        np.testing.assert_array_equal(
            out[:, channel], ind.resilience_indicator(x[:, channel], 3, 24, "acf")
        )
    medians = ind.median_ac1(out)
    assert medians.shape == (4,)


def test_leading_nan_propagates():
    rng = np.random.default_rng(12)
    x = rng.standard_normal(500)
    padded = np.r_[np.full(7, np.nan), x]
    out = ind.rolling_ac1(padded, 24)
    assert np.isnan(out[: 7 + 23]).all()
    np.testing.assert_allclose(out[7:], ind.rolling_ac1(x, 24), atol=1e-13)
    chained = ind.rolling_ac1(ind.moving_average_detrend(x, 3), 24)
    np.testing.assert_allclose(
        chained, ind.resilience_indicator(x, 3, 24), atol=1e-13, equal_nan=True
    )
    assert np.isnan(chained[: 2 + 23]).all() and np.isfinite(chained[25:]).all()


def test_median_ac1_ignores_warm_up():
    assert ind.median_ac1(np.array([np.nan, np.nan, 0.1, 0.5, 0.3])) == pytest.approx(0.3)


# --- bad input -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda x: ind.moving_average_detrend(x, 0), "detrend window D must be >= 1"),
        (lambda x: ind.rolling_ac1(x, 2), "AC1 window W must be >= 3"),
        (lambda x: ind.rolling_ac1(x, 101), "longer than the signal"),
        (lambda x: ind.resilience_indicator(x, 50, 60), "longer than the signal"),
        (lambda x: ind.rolling_ac1(x, 24, "spearman"), "estimator must be one of"),
        (lambda x: ind.rolling_ac1(x, 24.0), "must be an integer"),
        (lambda x: ind.rolling_variance(x, 1), "variance window W must be >= 2"),
        (
            lambda x: ind.rolling_ac1(np.r_[x[:50], np.nan, x[51:]], 24),
            "non-finite value (nan) at sample 50",
        ),
        (lambda x: ind.rolling_ac1(np.r_[x[:50], np.inf, x[51:]], 24), "non-finite value (inf)"),
        (lambda x: ind.rolling_ac1(np.full(100, np.nan), 24), "no finite samples"),
        (lambda x: ind.rolling_ac1(np.r_[np.inf, x], 24), "non-finite value (inf) at sample 0"),
        (
            lambda x: ind.rolling_ac1(np.c_[x, np.r_[np.full(90, np.nan), x[:10]]], 24),
            "longer than the finite part of channel 1 (10 samples)",
        ),
        (lambda x: ind.rolling_ac1(np.array(["a"] * 100), 24), "must be numeric"),
        (lambda x: ind.rolling_ac1(x.reshape(10, 5, 2), 3), "must be 1-D or (samples, channels)"),
        (lambda x: ind.rolling_ac1(np.array([]), 3), "is empty"),
        (lambda x: ind.median_ac1(np.full(5, np.nan)), "no finite values"),
    ],
)
def test_bad_input_raises_one_line_value_error(call, message):
    x = np.random.default_rng(13).standard_normal(100)
    with pytest.raises(ValueError) as error:
        call(x)
    assert message in str(error.value)
    assert "\n" not in str(error.value)


# --- streaming monitor -----------------------------------------------------------------------


@pytest.mark.parametrize("estimator", ind.ESTIMATORS)
@pytest.mark.parametrize("detrend_window", [None, 1, 3, 6, 40])
def test_monitor_equals_batch(estimator, detrend_window):
    rng = np.random.default_rng(20)
    x = 1100.0 + 0.01 * ar1(rng, 3000, 0.5)
    monitor = ind.AC1Monitor(detrend_window, 24, estimator=estimator)
    streamed = np.array([monitor.push(v) for v in x])
    if detrend_window is None:
        batch = ind.rolling_ac1(x, 24, estimator)
    else:
        batch = ind.resilience_indicator(x, detrend_window, 24, estimator)
    assert isinstance(streamed[0], float)
    np.testing.assert_array_equal(np.isnan(streamed), np.isnan(batch))
    if detrend_window != 1:  # D = 1 detrends to zeros: AC1 is NaN throughout
        np.testing.assert_allclose(streamed, batch, rtol=0, atol=1e-11, equal_nan=True)


@pytest.mark.skipif(np.finfo(np.longdouble).eps > 1e-18, reason="needs 80-bit long double")
@pytest.mark.parametrize("estimator", ind.ESTIMATORS)
@pytest.mark.parametrize("window", [3, 4, 24])
@pytest.mark.parametrize("signal", ["offset", "trend"])
def test_monitor_hard_windows_against_extended_precision(estimator, window, signal):
    rng = np.random.default_rng(15)
    n = 20_000
    t = np.arange(n)
    x = 1100.0 + 1e-4 * rng.standard_normal(n)
    if signal == "trend":
        x += 0.1 * t + 5.0 * np.sin(t / 300.0)
    monitor = ind.AC1Monitor(None, window, estimator=estimator)
    streamed = np.array([monitor.push(v) for v in x.tolist()])
    reference = longdouble_ac1(x, window, estimator)
    assert np.max(np.abs(streamed[window - 1 :] - reference)) < 1e-9


def test_monitor_accepts_numpy_scalars_and_ints():
    rng = np.random.default_rng(16)
    x = rng.integers(0, 100, 200)
    a, b = ind.AC1Monitor(3, 24), ind.AC1Monitor(3, 24)
    from_ints = [a.push(int(v)) for v in x]
    from_numpy = [b.push(v) for v in x.astype(np.float32)]
    np.testing.assert_allclose(from_ints, from_numpy, equal_nan=True)
    np.testing.assert_allclose(
        from_ints, ind.resilience_indicator(x, 3, 24), atol=1e-12, equal_nan=True
    )


def test_monitor_multichannel_and_reset():
    rng = np.random.default_rng(21)
    x = ar1(rng, 800, 0.6, channels=4) + np.array([900.0, 1000.0, 1100.0, 1200.0])
    monitor = ind.AC1Monitor(3, 24, channels=4, estimator="acf")
    first = np.array([monitor.push(row) for row in x])
    assert first.shape == x.shape
    np.testing.assert_allclose(
        first, ind.resilience_indicator(x, 3, 24, "acf"), atol=1e-11, equal_nan=True
    )
    monitor.reset()
    again = np.array([monitor.push(row) for row in x])
    np.testing.assert_allclose(again, first, atol=1e-13, equal_nan=True)


def test_monitor_stays_accurate_over_a_million_pushes():
    # A drifting, oscillating rotor speed with tiny noise: running sums without refresh would
    # drift; compare the last stretch with the naive per-window formula.
    rng = np.random.default_rng(22)
    n, d, w = 1_000_000, 3, 24
    t = np.arange(n) / 500.0
    x = 1100.0 + 50.0 * np.sin(0.3 * t) + 0.001 * t + 0.01 * rng.standard_normal(n)
    monitor = ind.AC1Monitor(d, w)
    push = monitor.push
    values = x.tolist()
    streamed = [push(v) for v in values]
    worst = 0.0
    for end in list(range(n - 300, n)) + list(rng.integers(d + w, n, 300)):
        segment = x[end - d - w + 2 : end + 1]
        detrended = naive_detrend(segment, d)[d - 1 :]
        worst = max(worst, abs(streamed[end] - np.corrcoef(detrended[:-1], detrended[1:])[0, 1]))
    assert worst < 1e-9


def test_monitor_rejects_bad_samples():
    monitor = ind.AC1Monitor(3, 24, channels=2)
    with pytest.raises(ValueError, match="expects 2 channel values"):
        monitor.push([1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="not finite"):
        monitor.push([1.0, np.nan])
    single = ind.AC1Monitor(3, 24)
    with pytest.raises(ValueError, match="not finite"):
        single.push(np.inf)
    with pytest.raises(ValueError, match="AC1 window W must be >= 3"):
        ind.AC1Monitor(3, 2)
    with pytest.raises(ValueError, match="detrend window D must be >= 1"):
        ind.AC1Monitor(0, 24)


# --- the paper's parameter rules ------------------------------------------------------------


@pytest.mark.parametrize(
    "sampling_rate, cutoff, expected",
    [
        (100.0, 6.25, (4, 32)),  # cart-pole, Section III-A-2
        (250.0, 20.0, (3, 24)),  # quadrotor simulation, Section III-B-3
        (500.0, 20.0, (6, 48)),  # flights, Section IV-A
    ],
)
def test_indicator_windows_reproduce_the_papers_choices(sampling_rate, cutoff, expected):
    assert tuple(ind.indicator_windows(sampling_rate, cutoff)) == expected


def test_indicator_windows_rounding_and_errors():
    # 0.3 / (4 * 0.025) is 2.9999999999999996 in floating point: still D = 3.
    assert 0.3 / (4 * 0.025) < 3
    assert ind.indicator_windows(0.3, 0.025).detrend_window == 3
    assert ind.indicator_windows(500, 20, window_factor=16) == (6, 96)
    assert ind.detrend_cutoff_hz(100, 4) == pytest.approx(6.25)
    with pytest.raises(ValueError, match="above Fs / 4"):
        ind.indicator_windows(100, 30)
    with pytest.raises(ValueError, match="must be >= 8"):
        ind.indicator_windows(100, 6.25, window_factor=4)
    with pytest.raises(ValueError, match="positive"):
        ind.indicator_windows(-1, 6.25)


def test_chi2_survival_against_scipy():
    stats = pytest.importorskip("scipy.stats")
    for dof in (1, 2, 3, 8, 9, 29):
        for value in (0.01, 0.5, 3.0, 12.0, 40.0):
            assert ind.chi2_survival(value, dof) == pytest.approx(
                stats.chi2.sf(value, dof), rel=1e-9, abs=1e-300
            )


def test_ljung_box_against_formula_and_scipy_chi2():
    stats = pytest.importorskip("scipy.stats")
    rng = np.random.default_rng(23)
    e = rng.standard_normal(500)
    n, h = e.size, 7
    c = e - e.mean()
    r = [np.sum(c[k:] * c[:-k]) / np.sum(c * c) for k in range(1, h + 1)]
    q = n * (n + 2) * sum(rk**2 / (n - k) for k, rk in enumerate(r, start=1))
    statistic, p_value = ind.ljung_box(e, h, fitted_parameters=1)
    assert statistic == pytest.approx(q, rel=1e-12)
    assert p_value == pytest.approx(stats.chi2.sf(q, h - 1), rel=1e-9)


def test_ar1_detrend_window_is_the_smallest_passing():
    # AR(1) noise plus a slow drift and a slow oscillation: small D leave the drift's trace.
    rng = np.random.default_rng(24)
    n = 6000
    t = np.arange(n)
    x = ar1(rng, n, 0.3) + 0.002 * t + 5.0 * np.sin(2 * np.pi * t / 400)
    result = ind.ar1_detrend_window(x, lags=10)
    d = result.detrend_window
    for smaller in range(2, d):
        detrended = ind.moving_average_detrend(x, smaller)[smaller - 1 :]
        assert ind.ljung_box(ind.fit_ar1(detrended)[1], 10, 1)[1] <= 0.05
    detrended = ind.moving_average_detrend(x, d)[d - 1 :]
    phi, residuals = ind.fit_ar1(detrended)
    assert phi == pytest.approx(result.ar1_coefficient)
    assert result.p_value > 0.05
    with pytest.raises(ValueError, match="no detrend window"):
        ind.ar1_detrend_window(
            np.sin(np.arange(400) / 3.0) + 1e-3 * rng.standard_normal(400), max_detrend_window=3
        )


# --- Kendall trend ---------------------------------------------------------------------------


def test_kendall_tau_against_scipy():
    stats = pytest.importorskip("scipy.stats")
    rng = np.random.default_rng(25)
    for n in (3, 10, 257, 1000):
        y = rng.standard_normal(n)
        tied = np.round(2 * y)
        for series in (y, tied):
            expected = stats.kendalltau(np.arange(n), series).statistic
            assert ind.kendall_tau(series) == pytest.approx(expected, abs=1e-12)
    assert ind.kendall_tau(np.r_[np.nan, np.nan, 1.0, 2.0, 3.0]) == pytest.approx(1.0)


@pytest.mark.parametrize("method", ["phase", "ar1"])
def test_surrogate_p_value_is_not_falsely_significant(method):
    # Trendless AR(1) signals: the naive Kendall test on the overlapping-window AC1 rejects
    # far too often; the surrogate test rejects at about its nominal 5 %.
    stats = pytest.importorskip("scipy.stats")
    rng = np.random.default_rng(26)
    replicates, naive_rejections, p_values = 40, 0, []
    for _ in range(replicates):
        indicator = ind.rolling_ac1(ar1(rng, 1200, 0.5), 100)
        finite = indicator[np.isfinite(indicator)]
        naive_rejections += stats.kendalltau(np.arange(finite.size), finite).pvalue < 0.05
        p_values.append(
            ind.kendall_trend(indicator, rng=rng, n_surrogates=99, method=method).p_value
        )
    p_values = np.array(p_values)
    assert naive_rejections / replicates > 0.4
    assert np.mean(p_values < 0.05) <= 0.15
    if method == "phase":  # keeps the indicator's autocorrelation exactly: roughly uniform p
        assert 0.3 < np.mean(p_values) < 0.7
    # (an AR(1) only approximates the windows' triangular autocorrelation; measured here it is
    # conservative: no false rejections, mean p about 0.67)


def test_surrogate_test_detects_a_real_trend():
    rng = np.random.default_rng(27)
    n = 3000
    rho = np.linspace(0.1, 0.9, n)
    x = np.zeros(n)
    for t in range(1, n):
        x[t] = rho[t] * x[t - 1] + rng.standard_normal()
    indicator = ind.resilience_indicator(x, 3, 100)
    result = ind.kendall_trend(indicator, rng=rng, n_surrogates=199, alternative="increasing")
    assert result.tau > 0.3
    assert result.p_value < 0.05
    again = ind.kendall_trend(indicator, rng=np.random.default_rng(5), n_surrogates=199)
    assert again == ind.kendall_trend(indicator, rng=np.random.default_rng(5), n_surrogates=199)


def test_kendall_trend_bad_input():
    with pytest.raises(ValueError, match="Generator"):
        ind.kendall_trend(np.arange(10.0), rng=1)
    with pytest.raises(ValueError, match="constant"):
        ind.kendall_trend(np.ones(10), rng=np.random.default_rng(0))
    with pytest.raises(ValueError, match="method must be"):
        ind.kendall_trend(np.arange(10.0), rng=np.random.default_rng(0), method="shuffle")


def test_module_imports_nothing_but_numpy():
    import subprocess
    import sys

    code = (
        "import sys, mjcsd.indicators; "
        "print(sorted(m for m in ('pandas', 'matplotlib', 'mujoco', 'scipy') if m in sys.modules))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]"


@pytest.mark.parametrize("call, fragment", [
    (lambda: ind.ljung_box(np.random.default_rng(0).standard_normal(100), 5, fitted_parameters=-3),
     "fitted parameters"),
    (lambda: ind.ljung_box(np.random.default_rng(0).standard_normal(100), 5, fitted_parameters="a"),
     "fitted parameters"),
    (lambda: ind.ar1_detrend_window(np.random.default_rng(0).standard_normal(200), lags="a"), "lags"),
    (lambda: ind.ar1_detrend_window(np.random.default_rng(0).standard_normal(200), lags=0), "lags"),
    (lambda: ind.chi2_survival("a", 3), "statistic"),
    (lambda: ind.chi2_survival(float("nan"), 3), "statistic"),
])
def test_the_ar1_fallback_helpers_refuse_nonsense_in_one_line(call, fragment):
    with pytest.raises(ValueError, match=fragment) as error:
        call()
    assert "\n" not in str(error.value)
