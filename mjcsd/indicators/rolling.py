"""Batch indicators: trailing moving-average detrend, rolling AC1, variance and standard deviation.

Every function takes a 1-D signal or a ``(samples, channels)`` array (per channel), is causal (a
window's value is stamped at its last sample), returns NaN during warm-up, lets leading NaN
propagate and refuses a NaN after the first finite sample.  Numerics: see the package docstring.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from mjcsd.indicators._checks import (
    _as_channels,
    _check_estimator,
    _check_int,
    _finite_parts,
)


@dataclasses.dataclass(frozen=True)
class IndicatorSettings:
    """How the resilience indicator is computed on the plant's monitored signal.

    `detrend_window` is the paper's D and `window` its W, both in samples of the control loop.
    `channels` names the monitored signal's columns (e.g. ``("u_act",)`` or
    ``("omega1", "omega2", "omega3", "omega4")``).
    """

    detrend_window: int
    window: int
    channels: tuple[str, ...]
    estimator: str = "pearson"

    def __post_init__(self) -> None:
        if self.detrend_window < 1:
            raise ValueError(f"detrend_window must be >= 1, got {self.detrend_window}")
        if self.window < 3:
            raise ValueError(f"window must be >= 3, got {self.window}")
        if not self.channels:
            raise ValueError("at least one monitored channel is needed")

    def describe(self) -> dict[str, Any]:
        return {
            "detrend_window": self.detrend_window,
            "ac1_window": self.window,
            "ac1_estimator": self.estimator,
            "monitored": ",".join(self.channels),
        }


# Round-off target for a window's AC1 or relative variance; windows whose estimated error
# exceeds it are recomputed exactly (see _roundoff_factor).
_ROUNDOFF_TOLERANCE = 1e-11
_EPS = float(np.finfo(np.float64).eps)
# Detrending by explicit differences (x_t - x_{t-i}) is exact-ish under any offset and trend;
# beyond this window length the blocked running sums (absolute error ~ eps * row length *
# |x - row mean|) are used instead.
_DIRECT_DETREND_MAX = 64

class _Rows(NamedTuple):
    """Overlapping rows of a finite 1-D signal for blocked rolling sums (see ``_rows``)."""

    segments: np.ndarray  # (rows, block + span - 1) strided view of the (padded) signal
    block: int  # windows per row
    outputs: int  # number of complete windows, n - span + 1


def _rows(x: np.ndarray, span: int, block: int | None = None) -> _Rows:
    """Cut ``x`` into overlapping rows so that every window of ``span`` samples lies in one row.

    Row ``k`` holds samples ``k*block .. k*block + block + span - 2``; the window ending at
    sample ``k*block + o + span - 1`` is row ``k``'s columns ``o .. o+span-1``.  Each row is
    later centred on its own mean, which removes any offset, and cumulative sums run over one
    row only, so differences of prefix sums lose only ``~ eps * row_length`` relative to the
    window's own sums.
    """
    n = x.size
    outputs = n - span + 1
    block = min(max(4 * span, 256) if block is None else block, outputs)
    rows = -(-outputs // block)
    needed = rows * block + span - 1
    if needed > n:
        x = np.concatenate([x, np.full(needed - n, x[-1])])
    return _Rows(sliding_window_view(x, block + span - 1)[::block], block, outputs)


def _row_chunks(rows: _Rows):
    """Row ranges of ~32k samples, so that the temporaries of one chunk stay in cache."""
    count = rows.segments.shape[0]
    step = max(1, 32768 // rows.segments.shape[1])
    for first in range(0, count, step):
        yield first, min(count, first + step)


def _prefix_sums(values: np.ndarray) -> np.ndarray:
    """Cumulative sums along each row with a leading zero column."""
    prefix = np.empty((values.shape[0], values.shape[1] + 1))
    prefix[:, 0] = 0.0
    np.cumsum(values, axis=1, out=prefix[:, 1:])
    return prefix


def _window_sum(prefix: np.ndarray, start: int, length: int, block: int) -> np.ndarray:
    """Sums of ``length`` consecutive row entries starting at column ``o + start``, o < block."""
    return prefix[:, start + length : start + length + block] - prefix[:, start : start + block]


def _roundoff_factor(row_length: int) -> float:
    """Round-off of a window's centred sums, relative to their prefix-sum magnitude.

    A window's sums are differences of cumulative sums along its row, each carrying an error of
    up to ``~ eps * row_length * P`` where ``P`` is the cumulative sum of squares reached at the
    window's end; relative to the window's centred sum of squares ``C`` that is
    ``eps * row_length * P / C``.  It is an estimate, not a strict bound (the first-moment
    prefix adds terms of the same order); the tests measure the resulting error against
    extended precision on the hardest signals found (below 2e-12).  Windows where it exceeds
    ``_ROUNDOFF_TOLERANCE`` are recomputed exactly: nearly constant windows, or a steep trend
    under tiny noise; for a trend the ratio grows with the cube of the row length, so
    ``_robust`` first retries such windows with rows of about two windows.
    """
    return _EPS * row_length / _ROUNDOFF_TOLERANCE


def _accurate(prefix_at_end, centred_square_sum, factor: float):
    """True where ``prefix_at_end / centred * factor < 1`` (False for NaN, 0 or negative)."""
    return prefix_at_end * factor < centred_square_sum


def _robust(x, window, blocked, exact, out):
    """Run ``blocked(block)`` -> (values, accurate) over all windows; retry the inaccurate ones
    with short rows (one window per row offset), then recompute what is left exactly."""
    values, accurate = blocked(None)
    if not accurate.all():
        if np.count_nonzero(~accurate) > 0.01 * accurate.size and accurate.size > window:
            retry_values, retry_accurate = blocked(window)
            better = retry_accurate & ~accurate
            values[better] = retry_values[better]
            accurate |= retry_accurate
        redo = np.flatnonzero(~accurate)
        if redo.size:
            values[redo] = exact(redo + window - 1)
    out[: window - 1] = np.nan
    out[window - 1 :] = values
    return out


def _ac1_exact_windows(x: np.ndarray, window: int, estimator: str, ends: np.ndarray):
    """AC1 of the windows ending at ``ends``, each shifted by its first sample, then centred
    with two-pass means (the slow, exact path for windows the blocked sums cannot resolve)."""
    result = np.empty(ends.size)
    windows = sliding_window_view(x, window)
    chunk = max(1, 2**20 // window)
    for first in range(0, ends.size, chunk):
        selected = ends[first : first + chunk]
        samples = windows[selected - window + 1]
        # Shift by the first sample (exact for nearby values) before centring: the acf is
        # first-order sensitive to the error of a mean taken at a large offset.
        samples = samples - samples[:, :1]
        with np.errstate(divide="ignore", invalid="ignore"):
            if estimator == "pearson":
                lagged = samples[:, :-1] - samples[:, :-1].mean(axis=1, keepdims=True)
                current = samples[:, 1:] - samples[:, 1:].mean(axis=1, keepdims=True)
                value = (lagged * current).sum(axis=1) / np.sqrt(
                    (lagged * lagged).sum(axis=1) * (current * current).sum(axis=1)
                )
                constant = (np.ptp(samples[:, :-1], axis=1) == 0) | (
                    np.ptp(samples[:, 1:], axis=1) == 0
                )
            else:
                deviation = samples - samples.mean(axis=1, keepdims=True)
                value = (deviation[:, :-1] * deviation[:, 1:]).sum(axis=1) / (
                    deviation * deviation
                ).sum(axis=1)
                constant = np.ptp(samples, axis=1) == 0
        value[constant] = np.nan
        result[first : first + chunk] = value
    return result


def _ac1_finite(x: np.ndarray, window: int, estimator: str, out: np.ndarray) -> np.ndarray:
    """Rolling AC1 of a finite 1-D signal with ``len(x) >= window`` into ``out`` (same length);
    the first window-1 are NaN."""
    return _robust(
        x,
        window,
        lambda block: _ac1_blocked(x, window, estimator, block),
        lambda ends: _ac1_exact_windows(x, window, estimator, ends),
        out,
    )


def _ac1_blocked(x: np.ndarray, window: int, estimator: str, block: int | None):
    """AC1 of every window from blocked sums, and whether each is within the tolerance."""
    pairs = window - 1
    rows = _rows(x, window, block)
    block = rows.block
    values = np.empty((rows.segments.shape[0], block))
    accurate = np.empty((rows.segments.shape[0], block), dtype=bool)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for first, last in _row_chunks(rows):
            segments = rows.segments[first:last]
            centred = segments - segments.mean(axis=1, keepdims=True)
            prefix = _prefix_sums(centred)
            squares = _prefix_sums(centred * centred)
            products = _prefix_sums(centred[:, :-1] * centred[:, 1:])
            sum_products = _window_sum(products, 0, pairs, block)
            if estimator == "pearson":
                sum_lagged = _window_sum(prefix, 0, pairs, block)
                sum_current = _window_sum(prefix, 1, pairs, block)
                squares_lagged = _window_sum(squares, 0, pairs, block)
                squares_current = _window_sum(squares, 1, pairs, block)
                centred_lagged = squares_lagged - sum_lagged * sum_lagged * (1.0 / pairs)
                centred_current = squares_current - sum_current * sum_current * (1.0 / pairs)
                spread = centred_lagged * centred_current
                covariance = sum_products - sum_lagged * sum_current * (1.0 / pairs)
                np.divide(covariance, np.sqrt(spread), out=values[first:last])
                factor = _roundoff_factor(centred.shape[1])
                check = accurate[first:last]
                np.less(squares[:, pairs : pairs + block] * factor, centred_lagged, out=check)
                check &= squares[:, pairs + 1 : pairs + 1 + block] * factor < centred_current
            else:
                sum_window = _window_sum(prefix, 0, window, block)
                squares_window = _window_sum(squares, 0, window, block)
                mean = sum_window * (1.0 / window)
                centred_window = squares_window - sum_window * mean
                sum_pairs = _window_sum(prefix, 0, pairs, block) + _window_sum(
                    prefix, 1, pairs, block
                )
                numerator = sum_products - mean * (sum_pairs - pairs * mean)
                np.divide(numerator, centred_window, out=values[first:last])
                accurate[first:last] = _accurate(
                    squares[:, window : window + block],
                    centred_window,
                    _roundoff_factor(centred.shape[1]),
                )
    return values.ravel()[: rows.outputs], accurate.ravel()[: rows.outputs]


def _variance_finite(x: np.ndarray, window: int, ddof: int, out: np.ndarray) -> np.ndarray:
    """Rolling variance of a finite 1-D signal with ``len(x) >= window`` into ``out``."""

    def exact(ends):
        windows = sliding_window_view(x, window)
        result = np.empty(ends.size)
        chunk = max(1, 2**20 // window)
        for first in range(0, ends.size, chunk):
            selected = ends[first : first + chunk]
            samples = windows[selected - window + 1]
            result[first : first + chunk] = (samples - samples[:, :1]).var(axis=1, ddof=ddof)
        return result

    return _robust(x, window, lambda block: _variance_blocked(x, window, ddof, block), exact, out)


def _variance_blocked(x: np.ndarray, window: int, ddof: int, block: int | None):
    rows = _rows(x, window, block)
    block = rows.block
    values = np.empty((rows.segments.shape[0], block))
    accurate = np.empty((rows.segments.shape[0], block), dtype=bool)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for first, last in _row_chunks(rows):
            segments = rows.segments[first:last]
            centred = segments - segments.mean(axis=1, keepdims=True)
            sums = _window_sum(_prefix_sums(centred), 0, window, block)
            prefix_squares = _prefix_sums(centred * centred)
            squares = _window_sum(prefix_squares, 0, window, block)
            centred_squares = squares - sums * sums * (1.0 / window)
            np.divide(centred_squares, window - ddof, out=values[first:last])
            accurate[first:last] = _accurate(
                prefix_squares[:, window : window + block],
                centred_squares,
                _roundoff_factor(centred.shape[1]),
            )

    return values.ravel()[: rows.outputs], accurate.ravel()[: rows.outputs]


def _detrend_finite(x: np.ndarray, detrend_window: int, out: np.ndarray) -> np.ndarray:
    """Trailing moving-average detrend of a finite 1-D signal into ``out`` (same length)."""
    out[: detrend_window - 1] = np.nan
    if detrend_window == 1:
        out[:] = 0.0
        return out
    if detrend_window <= _DIRECT_DETREND_MAX:
        # x_t - mean(x_{t-D+1..t}) = sum_i (x_t - x_{t-i}) / D: differences of nearby samples
        # are (nearly) exact under any offset.
        current = x[detrend_window - 1 :]
        total = current - x[detrend_window - 2 : x.size - 1]
        for lag in range(2, detrend_window):
            total += current
            total -= x[detrend_window - 1 - lag : x.size - lag]
        np.multiply(total, 1.0 / detrend_window, out=out[detrend_window - 1 :])
        return out
    rows = _rows(x, detrend_window)
    block = rows.block
    values = np.empty((rows.segments.shape[0], block))
    for first, last in _row_chunks(rows):
        segments = rows.segments[first:last]
        centred = segments - segments.mean(axis=1, keepdims=True)
        sums = _window_sum(_prefix_sums(centred), 0, detrend_window, block)
        values[first:last] = centred[:, detrend_window - 1 : detrend_window - 1 + block] - sums * (
            1.0 / detrend_window
        )
    out[detrend_window - 1 :] = values.ravel()[: rows.outputs]
    return out


def _per_channel(x, window, name, what, compute):
    """Apply ``compute(finite_column, out_slice)`` per channel; the result has ``x``'s shape.

    Channels are computed into contiguous rows of a ``(channels, samples)`` buffer, returned
    transposed (a Fortran-ordered ``(samples, channels)`` array): no strided writes."""
    shape, one_d, parts = _finite_parts(x, window, name, what)
    out = np.empty(shape[::-1])
    for channel, start, column in parts:
        out[channel, :start] = np.nan
        compute(column, out[channel, start:])
    return out[0] if one_d else out.T


# ---------------------------------------------------------------------------------------------
# Batch API


def moving_average_detrend(x, detrend_window: int) -> np.ndarray:
    """Subtract the trailing moving average over ``detrend_window`` samples (the paper's ``D``).

    ``out[t] = x[t] - mean(x[t-D+1 .. t])`` (the current sample included), so the detrender is
    causal; the first ``D - 1`` outputs after the first finite sample are NaN.  ``D = 1``
    returns zeros.  ``x`` is 1-D or ``(samples, channels)``, treated per channel; leading NaN
    propagate, a NaN after the first finite sample raises ``ValueError``.
    """
    detrend_window = _check_int(detrend_window, "detrend window D", 1)
    return _per_channel(
        x,
        detrend_window,
        "x",
        "detrend window D =",
        lambda column, out: _detrend_finite(column, detrend_window, out),
    )


def rolling_ac1(x, window: int, estimator: str = "pearson") -> np.ndarray:
    """Lag-1 autocorrelation over a trailing window of ``window`` samples (the paper's ``W``).

    The value of the window ``x[t-W+1 .. t]`` is stamped at ``t``; the first ``W - 1`` outputs
    after the first finite sample are NaN, as are windows with no variation.  ``estimator``:
    ``"pearson"`` (default; the correlation of the ``W - 1`` lagged pairs, each with its own
    mean and deviation, as pandas' ``Series.autocorr`` and ewstools) or ``"acf"`` (one mean over
    all ``W`` samples and the sum of squares over all ``W`` as denominator, as R's ``acf``).
    ``x`` is 1-D or ``(samples, channels)``, per channel; leading NaN (e.g. detrending warm-up)
    propagate.  Raises ``ValueError`` for ``W < 3``, ``W`` longer than the signal, or a NaN
    after the first finite sample.
    """
    window = _check_int(window, "AC1 window W", 3)
    estimator = _check_estimator(estimator)
    return _per_channel(
        x,
        window,
        "x",
        "AC1 window W =",
        lambda column, out: _ac1_finite(column, window, estimator, out),
    )


def rolling_variance(x, window: int, ddof: int = 1) -> np.ndarray:
    """Variance over a trailing window of ``window`` samples, stamped at the window's last.

    ``ddof`` is the delta degrees of freedom: the sum of squared deviations from the window
    mean is divided by ``window - ddof``; the default 1 is the sample variance (as pandas'
    ``rolling(W).var()``), 0 the population variance.  Shapes, warm-up and errors as
    ``rolling_ac1``.
    """
    ddof = _check_int(ddof, "ddof", 0)
    window = _check_int(window, "variance window W", max(2, ddof + 1))
    return _per_channel(
        x,
        window,
        "x",
        "variance window W =",
        lambda column, out: _variance_finite(column, window, ddof, out),
    )


def rolling_std(x, window: int, ddof: int = 1) -> np.ndarray:
    """Standard deviation over a trailing window: ``sqrt(rolling_variance(x, window, ddof))``."""
    return np.sqrt(rolling_variance(x, window, ddof))


def resilience_indicator(
    x, detrend_window: int, window: int, estimator: str = "pearson"
) -> np.ndarray:
    """The paper's indicator of resilience: moving-average detrend over ``D``, then rolling AC1.

    Equivalent to ``rolling_ac1(moving_average_detrend(x, D), W, estimator)``; the first
    ``D + W - 2`` outputs after the first finite sample are NaN.  ``estimator`` as in
    ``rolling_ac1`` (default ``"pearson"``).
    """
    detrend_window = _check_int(detrend_window, "detrend window D", 1)
    window = _check_int(window, "AC1 window W", 3)
    estimator = _check_estimator(estimator)
    warm_up = detrend_window + window - 1
    shape, one_d, parts = _finite_parts(
        x, warm_up, "x", f"detrend window D + AC1 window W - 1 = {detrend_window} + {window} - 1 ="
    )
    out = np.empty(shape[::-1])
    for channel, start, column in parts:
        offset = start + detrend_window - 1
        out[channel, :offset] = np.nan
        detrended = _detrend_finite(column, detrend_window, np.empty(column.size))
        _ac1_finite(detrended[detrend_window - 1 :], window, estimator, out[channel, offset:])
    return out[0] if one_d else out.T


def median_ac1(ac1) -> float | np.ndarray:
    """Median of an AC1 series over its finite (valid) part: a float for 1-D input, one value
    per channel for ``(samples, channels)``.  Raises ``ValueError`` if a channel has no finite
    value."""
    channels, one_d = _as_channels(ac1, "ac1")
    medians = np.empty(channels.shape[1])
    for channel in range(channels.shape[1]):
        finite = channels[np.isfinite(channels[:, channel]), channel]
        if finite.size == 0:
            raise ValueError(f"ac1 channel {channel} has no finite values")
        medians[channel] = np.median(finite)
    return float(medians[0]) if one_d else medians
