"""The streaming IndicatorMonitor equals the batch rolling indicators (1e-9) on random, offset,
nearly constant and gapped signals, and refuses bad samples without changing its state."""

from __future__ import annotations

import numpy as np
import pytest

from mjcsd import indicators as ind

WINDOW = 16

KINDS = {
    "ac1": ({}, lambda x: ind.rolling_ac1(x, WINDOW)),
    "variance": ({}, lambda x: ind.rolling_variance(x, WINDOW)),
    "std": ({"ddof": 0}, lambda x: ind.rolling_std(x, WINDOW, ddof=0)),
    "skewness": ({}, lambda x: ind.rolling_skewness(x, WINDOW)),
    "kurtosis": ({"bias": False}, lambda x: ind.rolling_kurtosis(x, WINDOW, bias=False)),
    "low_frequency_fraction": ({"cutoff_fraction": 0.3},
                               lambda x: ind.rolling_low_frequency_fraction(x, WINDOW, 0.3)),
    "kendall_tau": ({}, lambda x: ind.rolling_kendall_tau(x, WINDOW)),
}


def _signals(rng):
    n = 400
    random = rng.normal(size=(n, 3)) * [1.0, 0.01, 5.0] + [0.0, 1100.0, -3.0]
    nearly_constant = 1100.0 + 1e-9 * rng.standard_normal((n, 2))
    steps = np.repeat(rng.integers(0, 3, (n // 40, 2)), 40, axis=0).astype(float)  # constant runs
    steps[::7] += 0.5
    gapped = rng.normal(size=(n, 2))
    gapped[:9, 0] = np.nan  # channel 0 starts later (a detrend warm-up)
    return {"random": random, "nearly constant": nearly_constant, "steps": steps, "late start": gapped}


def _stream(monitor, x):
    return np.array([monitor.push(row) for row in x])


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_the_monitor_equals_the_batch_indicator(kind):
    options, batch = KINDS[kind]
    rng = np.random.default_rng(len(kind))
    for name, x in _signals(rng).items():
        monitor = ind.IndicatorMonitor(kind, WINDOW, channels=x.shape[1], **options)
        streamed, expected = _stream(monitor, x), batch(x)
        np.testing.assert_array_equal(np.isnan(streamed), np.isnan(expected), err_msg=name)
        scale = np.nanmax(np.abs(expected)) if np.isfinite(expected).any() else 1.0
        np.testing.assert_allclose(streamed, expected, rtol=1e-9, atol=1e-9 * scale, err_msg=name)
        # One channel, plain numbers, after a reset: the same values.
        monitor = ind.IndicatorMonitor(kind, WINDOW, **options)
        column = x[:, -1]
        np.testing.assert_allclose([monitor.push(float(v)) for v in column], batch(column),
                                   rtol=1e-9, atol=1e-9 * scale, err_msg=name)
        monitor.reset()
        np.testing.assert_allclose([monitor.push(float(v)) for v in column], batch(column),
                                   rtol=1e-9, atol=1e-9 * scale, err_msg=name)


def test_the_kendall_monitor_takes_gaps_anywhere_as_the_batch_function():
    rng = np.random.default_rng(0)
    x = rng.integers(0, 4, (600, 2)).astype(float)
    x[rng.random((600, 2)) < 0.04] = np.nan
    x[100 : 100 + WINDOW, 0] = 2.0
    monitor = ind.IndicatorMonitor("kendall_tau", WINDOW, channels=2)
    streamed, expected = _stream(monitor, x), ind.rolling_kendall_tau(x, WINDOW)
    np.testing.assert_array_equal(np.isnan(streamed), np.isnan(expected))
    np.testing.assert_array_equal(streamed[np.isfinite(streamed)], expected[np.isfinite(expected)])


@pytest.mark.parametrize("kind", ["variance", "skewness", "low_frequency_fraction", "ac1"])
def test_a_gap_after_the_start_is_refused_and_leaves_the_state_alone(kind):
    options, batch = KINDS[kind]
    rng = np.random.default_rng(1)
    x = rng.normal(size=(100, 2))
    monitor = ind.IndicatorMonitor(kind, WINDOW, channels=2, **options)
    for row in x[:50]:
        monitor.push(row)
    with pytest.raises(ValueError, match="channel 1 is not finite") as error:
        monitor.push([0.3, np.nan])
    assert "\n" not in str(error.value)
    rest = _stream(monitor, x[50:])
    np.testing.assert_allclose(rest, batch(x)[50:], rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize(
    "call, fragment",
    [
        (lambda: ind.IndicatorMonitor("hurst", 10), "indicator must be one of"),
        (lambda: ind.IndicatorMonitor("skewness", 2), "skewness window W must be >= 3"),
        (lambda: ind.IndicatorMonitor("kurtosis", 3), "kurtosis window W must be >= 4"),
        (lambda: ind.IndicatorMonitor("variance", 1), "variance window W must be >= 2"),
        (lambda: ind.IndicatorMonitor("low_frequency_fraction", 10), "needs cutoff_fraction"),
        (lambda: ind.IndicatorMonitor("low_frequency_fraction", 10, cutoff_fraction=1.5), r"\(0, 1\)"),
        (lambda: ind.IndicatorMonitor("skewness", 10, bias="no"), "bias must be True or False"),
        (lambda: ind.IndicatorMonitor("ac1", 10, estimator="spearman"), "estimator must be one of"),
        (lambda: ind.IndicatorMonitor("kendall_tau", 10, channels=0), "channels must be >= 1"),
        (lambda: ind.IndicatorMonitor("variance", 10, channels=2).push([1.0]), "expects 2 channel values"),
        (lambda: ind.IndicatorMonitor("variance", 10).push("x"), "expects 1 channel values"),
    ],
)
def test_bad_monitors_and_rows_are_refused_in_one_line(call, fragment):
    with pytest.raises(ValueError, match=fragment) as error:
        call()
    assert "\n" not in str(error.value)


@pytest.mark.parametrize("estimator", ["pearson", "acf"])
def test_ac1_monitor_stays_on_the_batch_value_after_a_spike_leaves_its_window(estimator):
    # A burst 1e8 times the noise passes through the window: once it has left, the running sums
    # still carry its round-off, which the monitor's exactness check must scale with (not with
    # the now small window).  The reference is a naive per-window computation.
    detrend, window = 4, 64
    worst = 0.0
    for seed in range(5):
        rng = np.random.default_rng(seed)
        x = 1e-3 * rng.standard_normal(1200)
        x[300:305] += 1e5
        detrended = np.full(len(x), np.nan)
        for i in range(detrend - 1, len(x)):
            detrended[i] = x[i] - np.mean(x[i - detrend + 1:i + 1])
        reference = np.full(len(x), np.nan)
        for i in range(detrend + window - 2, len(x)):
            w = detrended[i - window + 1:i + 1]
            if estimator == "pearson":
                reference[i] = np.corrcoef(w[:-1], w[1:])[0, 1]
            else:
                c = w - w.mean()
                reference[i] = np.dot(c[:-1], c[1:]) / np.dot(c, c)
        monitor = ind.AC1Monitor(detrend, window, estimator=estimator)
        streamed = np.array([monitor.push(float(v)) for v in x])
        assert np.array_equal(np.isfinite(streamed), np.isfinite(reference))
        worst = max(worst, float(np.nanmax(np.abs(streamed - reference))))
    assert worst < 1e-8
