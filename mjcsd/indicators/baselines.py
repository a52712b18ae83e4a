"""The other classic critical-slowing-down indicators, as baselines beside AC1: rolling skewness,
kurtosis and the low-frequency power fraction (spectral reddening).

Same contract as ``rolling_ac1``: 1-D or ``(samples, channels)`` (per channel), causal (a window's
value is stamped at its last sample), NaN during warm-up, leading NaN propagate and a NaN after a
channel's first finite sample raises ``ValueError``.  (Rolling variance and standard deviation
are in ``rolling``, the rolling Kendall tau of an indicator in ``trend``.)
"""

from __future__ import annotations

import math

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from mjcsd.indicators._checks import _check_int
from mjcsd.indicators.rolling import (
    _EPS,
    _ROUNDOFF_TOLERANCE,
    _per_channel,
    _prefix_sums,
    _robust,
    _row_chunks,
    _rows,
    _window_sum,
)


# The per-window functions (`_skewness_windows`, ...) compute a statistic from each window's own
# samples, shifted by the window's first sample and centred on its own mean (two passes), so an
# offset or a trend costs no accuracy; the streaming monitor applies them to its ring buffer.
# Skewness and kurtosis use them only where the O(n) blocked power sums cannot resolve a window
# (`_shape_blocked`); the low-frequency fraction uses them for every window (one FFT each).

_CHUNK_VALUES = 2**20


def _check_bias(bias) -> bool:
    if not isinstance(bias, (bool, np.bool_)):
        raise ValueError(f"bias must be True or False, got {bias!r}")
    return bool(bias)


def _centred_windows(samples: np.ndarray):
    """``(deviations from each row's mean, m2, no_variation)`` of a ``(windows, W)`` array.

    ``no_variation`` marks rows whose variance is at the round-off level of their mean,
    ``m2 <= (eps * mean)^2`` (scipy.stats.skew's rule): such data carry no shape information."""
    shifted = samples - samples[:, :1]
    mean_shifted = shifted.mean(axis=1, keepdims=True)
    deviations = shifted - mean_shifted
    m2 = (deviations * deviations).mean(axis=1)
    mean = mean_shifted[:, 0] + samples[:, 0]
    return deviations, m2, m2 <= (_EPS * mean) ** 2


def _skewness_windows(samples: np.ndarray, bias: bool) -> np.ndarray:
    deviations, m2, flat = _centred_windows(samples)
    m3 = (deviations * deviations * deviations).mean(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        value = m3 / m2**1.5
    if not bias:
        n = samples.shape[1]
        value *= math.sqrt((n - 1.0) * n) / (n - 2.0)
    value[flat] = np.nan
    return value


def _kurtosis_windows(samples: np.ndarray, bias: bool) -> np.ndarray:
    deviations, m2, flat = _centred_windows(samples)
    squares = deviations * deviations
    m4 = (squares * squares).mean(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = m4 / (m2 * m2)
    if bias:
        value = ratio - 3.0
    else:
        n = samples.shape[1]
        value = ((n * n - 1.0) * ratio - 3.0 * (n - 1.0) ** 2) / ((n - 2.0) * (n - 3.0))
    value[flat] = np.nan
    return value


def _low_band_bins(window: int, cutoff_fraction: float) -> int:
    """Number ``K`` of periodogram bins ``k = 1..K`` with ``f_k = k / W <= cutoff / 2`` (cycles
    per sample); a product within 1e-9 of an integer counts as that integer."""
    return math.floor(cutoff_fraction * window / 2.0 * (1.0 + 1e-9))


def _low_frequency_windows(samples: np.ndarray, low_bins: int) -> np.ndarray:
    deviations, _, flat = _centred_windows(samples)
    power = np.abs(np.fft.rfft(deviations, axis=1)[:, 1:]) ** 2
    if samples.shape[1] % 2 == 0:
        power[:, -1] *= 0.5  # the one-sided periodogram doubles every bin but the Nyquist one
    with np.errstate(divide="ignore", invalid="ignore"):
        value = power[:, :low_bins].sum(axis=1) / power.sum(axis=1)
    value[flat] = np.nan
    return value


def _by_windows(x: np.ndarray, window: int, statistic, out: np.ndarray) -> np.ndarray:
    """``statistic((windows, W))`` of every trailing window of a finite 1-D signal into ``out``."""
    out[: window - 1] = np.nan
    windows = sliding_window_view(x, window)
    chunk = max(1, _CHUNK_VALUES // window)
    for first in range(0, windows.shape[0], chunk):
        block = windows[first : first + chunk]
        out[window - 1 + first : window - 1 + first + block.shape[0]] = statistic(block)
    return out


def _exact_windows(x: np.ndarray, window: int, statistic):
    """``ends -> statistic(windows ending at ends)``: the exact path of ``_robust``."""

    def exact(ends):
        windows = sliding_window_view(x, window)
        result = np.empty(ends.size)
        chunk = max(1, _CHUNK_VALUES // window)
        for first in range(0, ends.size, chunk):
            result[first : first + chunk] = statistic(windows[ends[first : first + chunk] - window + 1])
        return result

    return exact


def _shape_blocked(x: np.ndarray, window: int, kurtosis: bool, bias: bool, block: int | None):
    """Skewness (or excess kurtosis) of every window from blocked power sums, O(n), and whether
    each is within the tolerance.

    With ``y`` the row-centred samples and ``S_k`` a window's sum of ``y^k``, ``mu = S_1 / W``:
    ``M2 = S2 - mu S1``, ``M3 = S3 - 3 mu S2 + 2 mu^2 S1``,
    ``M4 = S4 - 4 mu S3 + 6 mu^2 S2 - 3 mu^3 S1`` (the window's centred sums).  Each ``S_k`` is a
    difference of prefix sums and carries up to ``~ eps * row_length * Q_k`` of error, ``Q_k``
    the prefix sum of ``|y|^k`` at the window's end; propagated to the statistic (to first
    order), a window whose error estimate exceeds ``_ROUNDOFF_TOLERANCE`` (times
    ``max(1, |value|)``) is recomputed from its own samples.
    """
    rows = _rows(x, window, block)
    block = rows.block
    values = np.empty((rows.segments.shape[0], block))
    accurate = np.empty((rows.segments.shape[0], block), dtype=bool)
    n = float(window)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for first, last in _row_chunks(rows):
            segments = rows.segments[first:last]
            row_mean = segments.mean(axis=1, keepdims=True)
            y = segments - row_mean
            y2 = y * y
            at_end = slice(window, window + block)
            sum1 = _window_sum(_prefix_sums(y), 0, window, block)
            prefix2 = _prefix_sums(y2)
            sum2 = _window_sum(prefix2, 0, window, block)
            absolute1 = _prefix_sums(np.abs(y))[:, at_end]
            absolute2 = prefix2[:, at_end]
            y3 = y2 * y
            prefix3 = _prefix_sums(y3)
            sum3 = _window_sum(prefix3, 0, window, block)
            absolute3 = _prefix_sums(np.abs(y3))[:, at_end]
            mu = sum1 * (1.0 / n)
            size = np.abs(mu)
            centred2 = sum2 - mu * sum1
            scale = _EPS * segments.shape[1]
            error2 = scale * (absolute2 + size * absolute1)
            if kurtosis:
                prefix4 = _prefix_sums(y2 * y2)
                sum4 = _window_sum(prefix4, 0, window, block)
                centred4 = sum4 - mu * (4.0 * sum3 - mu * (6.0 * sum2 - 3.0 * mu * sum1))
                error4 = scale * (
                    prefix4[:, at_end]
                    + size * (4.0 * absolute3 + size * (6.0 * absolute2 + 3.0 * size * absolute1))
                )
                ratio = n * centred4 / (centred2 * centred2)
                error = n * error4 / (centred2 * centred2) + 2.0 * ratio * error2 / centred2
                if bias:
                    value = ratio - 3.0
                else:
                    factor = (n * n - 1.0) / ((n - 2.0) * (n - 3.0))
                    value = factor * ratio - 3.0 * (n - 1.0) ** 2 / ((n - 2.0) * (n - 3.0))
                    error *= factor
            else:
                centred3 = sum3 - mu * (3.0 * sum2 - 2.0 * mu * sum1)
                error3 = scale * (absolute3 + size * (3.0 * absolute2 + 2.0 * size * absolute1))
                spread = centred2**1.5
                value = centred3 * math.sqrt(n) / spread
                error = error3 * math.sqrt(n) / spread + 1.5 * np.abs(value) * error2 / centred2
                if not bias:
                    factor = math.sqrt((n - 1.0) * n) / (n - 2.0)
                    value *= factor
                    error *= factor
            check = accurate[first:last]
            np.less(error, _ROUNDOFF_TOLERANCE * np.maximum(1.0, np.abs(value)), out=check)
            check &= centred2 > error2  # a variance lost in round-off: recompute
            flat = centred2 * (1.0 / n) <= (_EPS * (row_mean + mu)) ** 2
            value[flat] = np.nan
            values[first:last] = value
    return values.ravel()[: rows.outputs], accurate.ravel()[: rows.outputs]


def rolling_skewness(x, window: int, bias: bool = True) -> np.ndarray:
    """Skewness over a trailing window of ``window`` samples, stamped at the window's last.

    ``bias=True`` (default): the Fisher-Pearson coefficient ``g1 = m3 / m2^1.5`` with the
    window's central moments ``m_k = mean((x - mean)^k)``, as ``scipy.stats.skew(bias=True)``.
    ``bias=False``: the adjusted ``G1 = sqrt(W (W - 1)) / (W - 2) g1``, as
    ``scipy.stats.skew(bias=False)`` and pandas' ``rolling(W).skew()``, which is what ewstools
    computes (ewstools/core.py, ``TimeSeries.compute_skew``).  NaN where the window's variance is
    at the round-off level of its mean (``m2 <= (eps * mean)^2``, scipy's rule; constant windows
    included).  ``W >= 3``; shapes, warm-up and errors as ``rolling_ac1``.  O(n) work: blocked
    power sums, windows they cannot resolve to 1e-11 recomputed from their own samples.
    """
    window = _check_int(window, "skewness window W", 3)
    bias = _check_bias(bias)
    return _per_channel(
        x,
        window,
        "x",
        "skewness window W =",
        lambda column, out: _robust(
            column,
            window,
            lambda block: _shape_blocked(column, window, False, bias, block),
            _exact_windows(column, window, lambda samples: _skewness_windows(samples, bias)),
            out,
        ),
    )


def rolling_kurtosis(x, window: int, bias: bool = True) -> np.ndarray:
    """Excess (Fisher) kurtosis over a trailing window of ``window`` samples.

    ``bias=True`` (default): ``g2 = m4 / m2^2 - 3`` with the window's central moments, as
    ``scipy.stats.kurtosis(fisher=True, bias=True)`` (0 for a normal distribution).
    ``bias=False``: ``G2 = ((W^2 - 1) m4 / m2^2 - 3 (W - 1)^2) / ((W - 2)(W - 3))``, as
    ``scipy.stats.kurtosis(fisher=True, bias=False)`` and pandas' ``rolling(W).kurt()``, which
    is what ewstools computes (ewstools/core.py, ``TimeSeries.compute_kurt``).  NaN windows,
    shapes, warm-up and errors as ``rolling_skewness``; ``W >= 4``.
    """
    window = _check_int(window, "kurtosis window W", 4)
    bias = _check_bias(bias)
    return _per_channel(
        x,
        window,
        "x",
        "kurtosis window W =",
        lambda column, out: _robust(
            column,
            window,
            lambda block: _shape_blocked(column, window, True, bias, block),
            _exact_windows(column, window, lambda samples: _kurtosis_windows(samples, bias)),
            out,
        ),
    )


def _check_cutoff_fraction(cutoff_fraction, window: int) -> int:
    try:
        fraction = float(cutoff_fraction)
    except (TypeError, ValueError):
        raise ValueError(f"cutoff_fraction must be a number, got {cutoff_fraction!r}") from None
    if not (0.0 < fraction < 1.0):
        raise ValueError(
            f"cutoff_fraction must lie in (0, 1) (of the Nyquist frequency), got {cutoff_fraction!r}"
        )
    low_bins = _low_band_bins(window, fraction)
    if low_bins < 1:
        raise ValueError(
            f"cutoff_fraction {fraction} leaves no periodogram bin of a {window}-sample window below "
            f"the cut-off (the lowest is 2 / W = {2.0 / window:.4g} of Nyquist)"
        )
    if low_bins >= window // 2:
        raise ValueError(
            f"cutoff_fraction {fraction} puts every periodogram bin of a {window}-sample window "
            "below the cut-off: the fraction would be 1"
        )
    return low_bins


def rolling_low_frequency_fraction(x, window: int, cutoff_fraction: float) -> np.ndarray:
    """Spectral reddening: the fraction of a trailing window's power below a cut-off frequency.

    For the window ``x[t-W+1 .. t]`` minus its mean, the one-sided periodogram
    ``P_k = c_k |sum_j (x_j - mean) e^{-2 pi i j k / W}|^2`` at ``f_k = k / W`` cycles per
    sample, ``k = 1 .. floor(W / 2)`` (``c_k = 2``, except ``c = 1`` at the Nyquist bin of an
    even ``W``: ``scipy.signal.periodogram(window, detrend="constant")`` up to a constant
    factor), gives ``fraction = sum_{k <= K} P_k / sum_k P_k`` with the low band
    ``0 < f_k <= f_c``, ``f_c = cutoff_fraction * Nyquist``, i.e.
    ``K = floor(cutoff_fraction * W / 2)``.  The DC bin (zero after removing the mean) is in
    neither sum.  Critical slowing down shifts power to low frequencies, so the fraction
    rises; for white noise it is about ``K / floor(W / 2)`` for odd ``W`` and
    ``K / (W / 2 - 1 / 2)`` for even ``W`` (the ratio of the expected powers).
    ``cutoff_fraction`` in (0, 1) must leave at least one bin on each side.  NaN for
    windows without variation (as ``rolling_skewness``); ``W >= 4``; shapes, warm-up and errors
    as ``rolling_ac1``.  O(n W log W) work (one FFT per window).
    """
    window = _check_int(window, "spectral window W", 4)
    low_bins = _check_cutoff_fraction(cutoff_fraction, window)
    return _per_channel(
        x,
        window,
        "x",
        "spectral window W =",
        lambda column, out: _by_windows(
            column, window, lambda block: _low_frequency_windows(block, low_bins), out
        ),
    )
