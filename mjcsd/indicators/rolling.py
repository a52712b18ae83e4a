"""Indicators of resilience (paper Section II) for any sampled signal, using numpy only.

Critical slowing down is read from a controller's actuator signals in two causal steps: a
trailing moving-average detrend over ``D`` samples removes the nominal, low-frequency control
behaviour, then the lag-1 autocorrelation (AC1) over a trailing window of ``W`` samples tracks
how slowly the remaining high-frequency activity decays.  This module offers both steps as
batch functions on 1-D signals or ``(samples, channels)`` arrays (per channel), rolling
variance, a streaming monitor for use inside a control loop, the paper's rules for choosing
``D`` and ``W``, a surrogate-data Kendall trend test, and a command line for logged signals
(``python -m mjcsd.indicators --help``).  Everything is causal: a window's value is stamped at
its last sample; warm-up samples are NaN.  It imports nothing but numpy, so it can be used far
from this simulator.

Estimator conventions for AC1 (they differ by about 0.03 at the paper's window sizes, so every
output names the one used):

- ``"pearson"`` (default): the Pearson correlation of the ``W - 1`` lagged pairs
  ``(x[i-1], x[i])`` of the window, each member of the pair with its own mean and deviation.
  This is what pandas' ``Series.autocorr`` and ewstools compute.
- ``"acf"``: one mean over all ``W`` samples, the lag-1 sum of products over the ``W - 1``
  pairs divided by the sum of squares over all ``W`` samples, as R's ``acf``.

Numerics: rolling sums are formed per row of a few hundred samples on the signal minus that
row's mean, so a large offset (rotor speeds near 1100 rad/s with 0.01 rad/s of noise) costs no
accuracy; any window whose estimated round-off exceeds ``1e-11`` (nearly constant windows, a
steep trend under tiny noise) is retried with short rows and, if still needed, recomputed from
its own samples, shifted and centred.  Measured against extended precision the results stay
within about 1e-12, and within 1e-15 on noise-like (e.g. detrended) signals.

Length: over 600 lines because it is the whole indicator package in one numpy-only file that can be
copied next to any log: the batch estimators with their exact-window fallbacks, the streaming
monitor that must equal them, the window rules and the trend test.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

__all__ = [
    "AC1Monitor",
    "AR1Detrend",
    "ESTIMATORS",
    "IndicatorSettings",
    "IndicatorWindows",
    "KendallTrend",
    "ar1_detrend_window",
    "chi2_survival",
    "detrend_cutoff_hz",
    "fit_ar1",
    "indicator_windows",
    "kendall_tau",
    "kendall_trend",
    "ljung_box",
    "main",
    "median_ac1",
    "moving_average_detrend",
    "resilience_indicator",
    "rolling_ac1",
    "rolling_std",
    "rolling_variance",
]

ESTIMATORS = ("pearson", "acf")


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


# ---------------------------------------------------------------------------------------------
# Input checks


def _check_int(value, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")
    return int(value)


def _check_estimator(estimator: str) -> str:
    if estimator not in ESTIMATORS:
        raise ValueError(f"estimator must be one of {ESTIMATORS}, got {estimator!r}")
    return estimator


def _as_channels(x, name: str = "x") -> tuple[np.ndarray, bool]:
    """Return ``x`` as a float64 ``(samples, channels)`` array and whether it was 1-D."""
    array = np.asarray(x)
    if array.dtype == object or not (
        np.issubdtype(array.dtype, np.number) or np.issubdtype(array.dtype, np.bool_)
    ):
        raise ValueError(f"{name} must be numeric, got dtype {array.dtype}")
    if np.issubdtype(array.dtype, np.complexfloating):
        raise ValueError(f"{name} must be real, got dtype {array.dtype}")
    if array.ndim not in (1, 2):
        raise ValueError(f"{name} must be 1-D or (samples, channels), got shape {array.shape}")
    if array.shape[0] == 0 or (array.ndim == 2 and array.shape[1] == 0):
        raise ValueError(f"{name} is empty (shape {array.shape})")
    one_d = array.ndim == 1
    array = np.asarray(array, dtype=np.float64)
    return (array[:, None] if one_d else array), one_d


def _finite_start(column: np.ndarray, channel: int, name: str) -> int:
    """Index of the first finite sample; NaN may lead (warm-up) but never follow it."""
    finite = np.isfinite(column)
    if not finite.any():
        raise ValueError(f"{name} channel {channel} has no finite samples")
    start = int(np.argmax(finite))
    if start and not np.isnan(column[:start]).all():
        bad = int(np.argmax(~np.isnan(column[:start])))
        raise ValueError(
            f"{name} channel {channel} has a non-finite value ({column[bad]}) at sample {bad}"
        )
    if not finite[start:].all():
        bad = start + int(np.argmin(finite[start:]))
        raise ValueError(
            f"{name} channel {channel} has a non-finite value ({column[bad]}) at sample {bad}, "
            "after its first finite sample (only leading NaN warm-up is allowed)"
        )
    return start


def _finite_parts(x, window: int, name: str, what: str):
    """``(shape, one_d, [(channel, start, finite_column), ...])``, checking that ``window``
    fits the finite part of every channel."""
    channels, one_d = _as_channels(x, name)
    by_channel = np.ascontiguousarray(channels.T)  # one pass, then contiguous columns
    parts = []
    for channel in range(channels.shape[1]):
        column = by_channel[channel]
        start = _finite_start(column, channel, name)
        length = column.size - start
        if window > length:
            where = "the signal" if start == 0 else f"the finite part of channel {channel}"
            raise ValueError(f"{what} {window} is longer than {where} ({length} samples)")
        parts.append((channel, start, column[start:]))
    return channels.shape, one_d, parts


# ---------------------------------------------------------------------------------------------
# Blocked rolling sums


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


# ---------------------------------------------------------------------------------------------
# Streaming monitor


class _ChannelMonitor:
    """Detrend + AC1 state of one channel: two ring buffers and running sums.

    The running sums are formed on values minus a reference and are recomputed exactly from the
    ring buffers (with a fresh reference) every ``period`` samples, so round-off never
    accumulates over long runs and a large offset costs no accuracy; the work per sample is
    O(1) (amortised: O(D + W) every ``period >= max(D, W)`` samples).  Windows whose sums
    cancel too much (nearly constant windows) are computed from the buffer, O(W).
    """

    __slots__ = (
        "detrend_window",
        "window",
        "pearson",
        "period",
        "since_refresh",
        "raw",
        "raw_index",
        "raw_count",
        "raw_reference",
        "raw_sum",
        "values",
        "value_index",
        "value_count",
        "reference",
        "total",
        "squares",
        "products",
        "roundoff_factor",
    )

    def __init__(self, detrend_window: int | None, window: int, estimator: str):
        self.detrend_window = detrend_window
        self.window = window
        self.pearson = estimator == "pearson"
        self.period = max(detrend_window or 1, window, 32)
        # Running sums carry up to ~ eps * (period + window) of their magnitude; a window whose
        # cancellation would push that past the batch tolerance is recomputed exactly.
        self.roundoff_factor = _EPS * (self.period + window) / _ROUNDOFF_TOLERANCE
        self.reset()

    def reset(self) -> None:
        self.since_refresh = 0
        self.raw = [0.0] * (self.detrend_window or 1)
        self.raw_index = 0
        self.raw_count = 0
        self.raw_reference = 0.0
        self.raw_sum = 0.0
        self.values = [0.0] * self.window
        self.value_index = 0
        self.value_count = 0
        self.reference = 0.0
        self.total = 0.0
        self.squares = 0.0
        self.products = 0.0

    def refresh(self) -> None:
        """Recompute every running sum exactly from the buffers, re-referenced to recent data."""
        self.since_refresh = 0
        if self.detrend_window and self.raw_count == self.detrend_window:
            latest = self.raw[self.raw_index - 1]
            self.raw_sum = math.fsum(v - latest for v in self.raw)
            self.raw_reference = latest
        if self.value_count == self.window:
            window = self.window
            values = [v + self.reference for v in self.values]
            reference = math.fsum(values) / window
            values = [v - reference for v in values]
            self.values = values
            self.reference = reference
            self.total = math.fsum(values)
            self.squares = math.fsum(v * v for v in values)
            oldest = self.value_index  # ring order: oldest at value_index
            ordered = values[oldest:] + values[:oldest]
            self.products = math.fsum(a * b for a, b in zip(ordered[:-1], ordered[1:]))

    def push(self, sample: float) -> float:
        if not math.isfinite(sample):
            raise ValueError(f"monitor sample is not finite ({sample})")
        detrend_window = self.detrend_window
        if detrend_window is None:
            value = sample
        elif detrend_window == 1:
            value = 0.0
        else:
            raw = self.raw
            index = self.raw_index
            if self.raw_count < detrend_window:
                if self.raw_count == 0:
                    self.raw_reference = sample
                self.raw_sum += sample - self.raw_reference
                self.raw_count += 1
            else:
                self.raw_sum += sample - raw[index]
            raw[index] = sample
            self.raw_index = index + 1 if index + 1 < detrend_window else 0
            if self.raw_count < detrend_window:
                return math.nan
            value = (sample - self.raw_reference) - self.raw_sum / detrend_window

        window = self.window
        values = self.values
        index = self.value_index
        if self.value_count == 0:
            self.reference = value
        y = value - self.reference
        if self.value_count < window:
            if self.value_count:
                self.products += values[index - 1] * y
            self.total += y
            self.squares += y * y
            values[index] = y
            self.value_count += 1
            self.value_index = index = index + 1 if index + 1 < window else 0
            if self.value_count < window:
                return math.nan
        else:
            oldest = values[index]
            following = index + 1 if index + 1 < window else 0
            self.products += values[index - 1] * y - oldest * values[following]
            self.total += y - oldest
            self.squares += y * y - oldest * oldest
            values[index] = y
            self.value_index = index = following
        self.since_refresh += 1
        if self.since_refresh >= self.period:
            self.refresh()
            y = self.values[index - 1]
        first = self.values[index]
        total = self.total
        squares = self.squares
        pairs = window - 1
        factor = self.roundoff_factor
        if self.pearson:
            lagged = total - y
            current = total - first
            squares_lagged = squares - y * y
            squares_current = squares - first * first
            centred_lagged = squares_lagged - lagged * lagged / pairs
            centred_current = squares_current - current * current / pairs
            # Compare with the whole window's sum: the pairs' sums are differences of it.
            bound = squares * factor
            if not (bound < centred_lagged and bound < centred_current):
                return self.exact()
            return (self.products - lagged * current / pairs) / math.sqrt(
                centred_lagged * centred_current
            )
        mean = total / window
        spread = squares - total * mean
        if not squares * factor < spread:
            return self.exact()
        return (self.products - mean * (2.0 * total - y - first) + pairs * mean * mean) / spread

    def exact(self) -> float:
        """AC1 of the current window from its samples, shifted and centred (two passes): for
        the rare windows whose running sums cancel too much (nearly constant windows)."""
        index = self.value_index
        ordered = self.values[index:] + self.values[:index]
        start = ordered[0]
        shifted = [v - start for v in ordered]
        if self.pearson:
            lagged, current = shifted[:-1], shifted[1:]
            if min(lagged) == max(lagged) or min(current) == max(current):
                return math.nan
            mean_lagged = math.fsum(lagged) / len(lagged)
            mean_current = math.fsum(current) / len(current)
            lagged = [v - mean_lagged for v in lagged]
            current = [v - mean_current for v in current]
            return math.fsum(a * b for a, b in zip(lagged, current)) / math.sqrt(
                math.fsum(a * a for a in lagged) * math.fsum(b * b for b in current)
            )
        if min(shifted) == max(shifted):
            return math.nan
        mean = math.fsum(shifted) / len(shifted)
        deviation = [v - mean for v in shifted]
        return math.fsum(a * b for a, b in zip(deviation[:-1], deviation[1:])) / math.fsum(
            d * d for d in deviation
        )


class AC1Monitor:
    """Streaming resilience indicator for a control loop: push a sample, get the current AC1.

    Equivalent to ``resilience_indicator(x, detrend_window, window, estimator)`` evaluated at
    the newest sample (to round-off, ~1e-12), with O(1) work per sample.  ``detrend_window``
    is the paper's ``D`` (``None``: no detrending, i.e. plain ``rolling_ac1``), ``window`` its
    ``W``; ``estimator`` ``"pearson"`` (default) or ``"acf"`` as in ``rolling_ac1``.
    ``push(sample)`` takes a number (one channel) or one row of ``channels`` values and returns
    a float for a one-channel monitor, else an array of shape ``(channels,)``; NaN during the
    ``D + W - 2`` warm-up samples and for windows with no variation.  A non-finite sample
    raises ``ValueError`` (the state is left as it was before that channel's sample).
    ``reset()`` starts over.
    """

    def __init__(
        self,
        detrend_window: int | None,
        window: int,
        channels: int = 1,
        estimator: str = "pearson",
    ):
        if detrend_window is not None:
            detrend_window = _check_int(detrend_window, "detrend window D", 1)
        self.detrend_window = detrend_window
        self.window = _check_int(window, "AC1 window W", 3)
        self.channels = _check_int(channels, "channels", 1)
        self.estimator = _check_estimator(estimator)
        self._monitors = [
            _ChannelMonitor(detrend_window, self.window, estimator) for _ in range(self.channels)
        ]
        self._pushes = [monitor.push for monitor in self._monitors]
        self._single = self._pushes[0]

    def reset(self) -> None:
        for monitor in self._monitors:
            monitor.reset()

    def push(self, sample):
        if self.channels == 1:
            if type(sample) is not float:
                sample = _one_value(sample)
            return self._single(sample)
        expected = f"monitor expects {self.channels} channel values per sample"
        if isinstance(sample, np.ndarray):
            if sample.shape != (self.channels,):
                raise ValueError(f"{expected}, got shape {sample.shape}")
            if sample.dtype != np.float64:
                sample = _as_channels(sample, "monitor sample")[0][:, 0]
            values = sample.tolist()
        else:
            try:
                values = [float(v) for v in sample]
            except (TypeError, ValueError):
                raise ValueError(f"{expected}, got {sample!r}") from None
            if len(values) != self.channels:
                raise ValueError(f"{expected}, got {len(values)}")
        if not all(map(math.isfinite, values)):
            raise ValueError(f"monitor sample is not finite ({values})")
        return np.array([push(v) for push, v in zip(self._pushes, values)])


def _one_value(sample) -> float:
    if isinstance(sample, (int, float, np.integer, np.floating)) and not isinstance(sample, bool):
        return float(sample)
    values = np.asarray(sample, dtype=np.float64).ravel()
    if values.size != 1:
        raise ValueError(f"monitor expects 1 channel value per sample, got {values.size}")
    return float(values[0])


# ---------------------------------------------------------------------------------------------
# The paper's parameter rules (Section II)


class IndicatorWindows(NamedTuple):
    """Detrending window ``D`` and AC1 window ``W``, both in samples."""

    detrend_window: int
    window: int


def _check_positive(value, name: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not (math.isfinite(number) and number > 0):
        raise ValueError(f"{name} must be positive and finite, got {value!r}")
    return number


def indicator_windows(
    sampling_rate_hz: float, cutoff_hz: float, *, window_factor: int = 8
) -> IndicatorWindows:
    """The paper's rules (Section II, eq. 2 and item 3): ``D <= Fs / (4 Fm)``, ``W >= 8 D``.

    Returns the largest ``D`` allowed by the sampling rate ``Fs`` [Hz] and the cut-off ``Fm``
    [Hz] (a ratio within 1e-9 of an integer counts as that integer, so ``100 / (4 * 6.25)``
    gives 4), and ``W = window_factor * D`` (``window_factor >= 8``; 8 is the paper's choice,
    larger ``W`` favours persistent over short excursions).  Raises ``ValueError`` when ``Fm``
    is above ``Fs / 4`` (no ``D >= 1`` satisfies the rule).
    """
    sampling_rate_hz = _check_positive(sampling_rate_hz, "sampling rate Fs")
    cutoff_hz = _check_positive(cutoff_hz, "cut-off Fm")
    window_factor = _check_int(window_factor, "window factor (W / D)", 8)
    ratio = sampling_rate_hz / (4.0 * cutoff_hz)
    detrend_window = math.floor(ratio * (1.0 + 1e-9))
    if detrend_window < 1:
        raise ValueError(
            f"cut-off Fm = {cutoff_hz} Hz is above Fs / 4 = {sampling_rate_hz / 4} Hz: "
            "no detrend window D >= 1 satisfies D <= Fs / (4 Fm)"
        )
    return IndicatorWindows(detrend_window, window_factor * detrend_window)


def detrend_cutoff_hz(sampling_rate_hz: float, detrend_window: int) -> float:
    """The cut-off ``Fm = Fs / (4 D)`` [Hz] that a detrend window of ``D`` samples stands for."""
    sampling_rate_hz = _check_positive(sampling_rate_hz, "sampling rate Fs")
    detrend_window = _check_int(detrend_window, "detrend window D", 1)
    return sampling_rate_hz / (4.0 * detrend_window)


def chi2_survival(statistic: float, dof: int) -> float:
    """``P(X >= statistic)`` for a chi-squared variable with integer ``dof`` (closed forms)."""
    dof = _check_int(dof, "degrees of freedom", 1)
    if statistic <= 0:
        return 1.0
    half = 0.5 * statistic
    if dof % 2 == 0:
        term = math.exp(-half)
        total = term
        for i in range(1, dof // 2):
            term *= half / i
            total += term
        return min(1.0, total)
    total = math.erfc(math.sqrt(half))
    term = math.exp(-half) * math.sqrt(half) / (0.5 * math.sqrt(math.pi))  # i = 1: 1/Gamma(3/2)
    for i in range(1, (dof + 1) // 2):
        total += term
        term *= half / (i + 0.5)
    return min(1.0, total)


def fit_ar1(x) -> tuple[float, np.ndarray]:
    """Least-squares AR(1) fit of the demeaned 1-D series: ``z[t] = phi z[t-1] + e[t]``.

    Returns ``phi`` and the residuals ``e`` (length ``n - 1``).
    """
    series = _finite_series(x, "x", minimum=3)
    centred = series - series.mean()
    denominator = float(np.dot(centred[:-1], centred[:-1]))
    if denominator == 0.0:
        raise ValueError("x is constant: no AR(1) fit")
    phi = float(np.dot(centred[:-1], centred[1:])) / denominator
    return phi, centred[1:] - phi * centred[:-1]


def ljung_box(residuals, lags: int = 10, fitted_parameters: int = 0) -> tuple[float, float]:
    """Ljung-Box statistic ``Q = n (n + 2) sum_k r_k^2 / (n - k)``, ``k = 1..lags``, and its
    p-value against chi-squared with ``lags - fitted_parameters`` degrees of freedom."""
    series = _finite_series(residuals, "residuals", minimum=2)
    lags = _check_int(lags, "Ljung-Box lags", 1)
    n = series.size
    if lags >= n:
        raise ValueError(f"Ljung-Box lags {lags} must be shorter than the series ({n} samples)")
    if lags - fitted_parameters < 1:
        raise ValueError(
            f"Ljung-Box lags {lags} must exceed the fitted parameters ({fitted_parameters})"
        )
    centred = series - series.mean()
    variance = float(np.dot(centred, centred))
    if variance == 0.0:
        raise ValueError("residuals are constant: no Ljung-Box test")
    autocorrelations = np.array(
        [np.dot(centred[k:], centred[:-k]) / variance for k in range(1, lags + 1)]
    )
    statistic = float(n * (n + 2) * np.sum(autocorrelations**2 / (n - np.arange(1, lags + 1))))
    return statistic, chi2_survival(statistic, lags - fitted_parameters)


class AR1Detrend(NamedTuple):
    """Outcome of ``ar1_detrend_window``."""

    detrend_window: int
    ar1_coefficient: float  # phi of the AR(1) fitted to the detrended signal
    ljung_box_statistic: float  # Q of the residuals
    p_value: float  # Ljung-Box p-value of the residuals (above the significance level)


def ar1_detrend_window(
    x,
    *,
    max_detrend_window: int | None = None,
    lags: int = 10,
    significance: float = 0.05,
) -> AR1Detrend:
    """The paper's fallback when no clear ``Fm`` exists (Section II, item 2): the smallest ``D``
    for which the detrended signal is a valid lag-1 autoregressive process.

    For ``D = 2, 3, ...`` the 1-D signal ``x`` is detrended (``moving_average_detrend``), an
    AR(1) is fitted by least squares (``fit_ar1``), and its residuals are tested for whiteness
    with Ljung-Box over ``lags`` lags (one fitted parameter); the first ``D`` whose p-value
    exceeds ``significance`` is returned.  ``max_detrend_window`` defaults to
    ``min(len(x) // 10, 500)``.  Raises ``ValueError`` when no ``D`` up to it passes.
    (``D = 1`` is skipped: it detrends every signal to zeros.)
    """
    series = _finite_series(x, "x", minimum=20)
    significance = _check_positive(significance, "significance")
    if significance >= 1:
        raise ValueError(f"significance must be below 1, got {significance}")
    if max_detrend_window is None:
        max_detrend_window = max(2, min(series.size // 10, 500))
    max_detrend_window = _check_int(max_detrend_window, "max detrend window", 2)
    if series.size - max_detrend_window + 1 < 5 * lags:
        raise ValueError(
            f"max detrend window {max_detrend_window} leaves fewer than 5 * lags = {5 * lags} "
            f"detrended samples of {series.size}"
        )
    for detrend_window in range(2, max_detrend_window + 1):
        detrended = _detrend_finite(series, detrend_window, np.empty(series.size))
        detrended = detrended[detrend_window - 1 :]
        phi, residuals = fit_ar1(detrended)
        statistic, p_value = ljung_box(residuals, lags, fitted_parameters=1)
        if p_value > significance:
            return AR1Detrend(detrend_window, phi, statistic, p_value)
    raise ValueError(
        f"no detrend window D in 2..{max_detrend_window} makes x a valid AR(1) process "
        f"(Ljung-Box at {lags} lags, significance {significance})"
    )


def _finite_series(x, name: str, minimum: int) -> np.ndarray:
    channels, one_d = _as_channels(x, name)
    if not one_d:
        raise ValueError(f"{name} must be 1-D (one channel), got shape {channels.shape}")
    series = channels[:, 0]
    if not np.isfinite(series).all():
        bad = int(np.argmin(np.isfinite(series)))
        raise ValueError(f"{name} has a non-finite value ({series[bad]}) at sample {bad}")
    if series.size < minimum:
        raise ValueError(f"{name} needs at least {minimum} samples, got {series.size}")
    return series


# ---------------------------------------------------------------------------------------------
# Trend of an indicator: Kendall's tau with a surrogate-data p-value


class KendallTrend(NamedTuple):
    """Outcome of ``kendall_trend``."""

    tau: float  # Kendall's tau-b of the indicator against time
    p_value: float  # surrogate p-value, (1 + #{surrogates at least as extreme}) / (1 + N)
    n_surrogates: int
    method: str  # "phase" or "ar1"
    alternative: str  # "two-sided", "increasing" or "decreasing"


def _kendall_tau_rows(values: np.ndarray) -> np.ndarray:
    """Kendall's tau-b of each row of ``values`` against its index, O(n log^2 n) per row.

    Discordant pairs are the inversions of the row, counted by a bottom-up merge sort: at each
    level, for every element of a sorted right run, the elements of the sorted left run above
    it.  Ties (in the indicator; time has none) enter tau-b's denominator.
    """
    rows, n = values.shape
    order = np.argsort(values, axis=1, kind="stable")
    ordered = np.take_along_axis(values, order, axis=1)
    dense = np.zeros((rows, n), dtype=np.int64)
    np.cumsum(ordered[:, 1:] != ordered[:, :-1], axis=1, out=dense[:, 1:])
    ranks = np.empty_like(dense)
    np.put_along_axis(ranks, order, dense, axis=1)
    counts = np.bincount((dense + n * np.arange(rows)[:, None]).ravel(), minlength=rows * n)
    counts = counts.reshape(rows, n)
    tied_pairs = (counts * (counts - 1) // 2).sum(axis=1)

    size = 1 << max(1, (n - 1).bit_length())
    merged = np.empty((rows, size), dtype=np.int64)
    merged[:, :n] = ranks
    merged[:, n:] = n + np.arange(size - n)  # above every rank and increasing: no inversions
    discordant = np.zeros(rows, dtype=np.int64)
    run = 1
    while run < size:
        groups = size // (2 * run)
        grouped = merged.reshape(rows, groups, 2 * run)
        # Merge each (left run, right run) by a stable sort, ties keeping left first: a right
        # element at merged position p, the j-th of its run, has p - j left elements <= it,
        # so run - (p - j) above it; summed over the run, run^2 + run(run-1)/2 - sum(p).
        order = np.argsort(grouped, axis=2, kind="stable")
        right_positions = ((order >= run) * np.arange(2 * run)).sum(axis=(1, 2))
        discordant += groups * (run * run + run * (run - 1) // 2) - right_positions
        merged = np.take_along_axis(grouped, order, axis=2).reshape(rows, size)
        run *= 2
    pairs = n * (n - 1) // 2
    concordant_minus_discordant = pairs - tied_pairs - 2 * discordant
    with np.errstate(divide="ignore", invalid="ignore"):
        return concordant_minus_discordant / np.sqrt(pairs * (pairs - tied_pairs).astype(float))


def kendall_tau(indicator) -> float:
    """Kendall's tau-b of a 1-D indicator series against time, over its finite part (leading
    NaN warm-up is skipped; NaN after it raise ``ValueError``)."""
    series = _indicator_part(indicator)
    return float(_kendall_tau_rows(series[None, :])[0])


def _indicator_part(indicator) -> np.ndarray:
    channels, one_d = _as_channels(indicator, "indicator")
    if not one_d:
        raise ValueError(f"indicator must be 1-D (one channel), got shape {channels.shape}")
    column = channels[:, 0]
    start = _finite_start(column, 0, "indicator")
    series = column[start:]
    if series.size < 3:
        raise ValueError(f"indicator needs at least 3 finite values, got {series.size}")
    if np.ptp(series) == 0:
        raise ValueError("indicator is constant: Kendall's tau is undefined")
    return series


def _phase_surrogates(series: np.ndarray, count: int, rng: np.random.Generator) -> np.ndarray:
    n = series.size
    spectrum = np.fft.rfft(series - series.mean())
    phases = rng.uniform(0.0, 2.0 * np.pi, size=(count, spectrum.size))
    phases[:, 0] = 0.0
    if n % 2 == 0:  # the Nyquist bin of a real series is real: keep it, with a random sign
        phases[:, -1] = np.pi * rng.integers(0, 2, size=count)
    return np.fft.irfft(np.abs(spectrum) * np.exp(1j * phases), n=n, axis=1) + series.mean()


def _ar1_surrogates(series: np.ndarray, count: int, rng: np.random.Generator) -> np.ndarray:
    phi, residuals = fit_ar1(series)
    if not abs(phi) < 1.0:
        raise ValueError(
            f"indicator's AR(1) fit is not stationary (phi = {phi:.4f}); use method='phase'"
        )
    noise = rng.standard_normal((count, series.size)) * residuals.std()
    out = np.empty((count, series.size))
    out[:, 0] = noise[:, 0] / math.sqrt(1.0 - phi * phi)
    for t in range(1, series.size):
        out[:, t] = phi * out[:, t - 1] + noise[:, t]
    return out + series.mean()


def kendall_trend(
    indicator,
    *,
    rng: np.random.Generator,
    n_surrogates: int = 999,
    method: str = "phase",
    alternative: str = "two-sided",
) -> KendallTrend:
    """Kendall's tau of an indicator against time, with a p-value valid for overlapping windows.

    Neighbouring values of a rolling indicator share most of their window, so the indicator is
    strongly autocorrelated and the naive Kendall p-value (which assumes independent values) is
    far too small.  The null distribution of tau is instead taken from ``n_surrogates``
    trendless surrogates *of the indicator series itself* (its finite part), which keep its
    autocorrelation: ``method="phase"`` (default) randomises its Fourier phases (keeping its
    power spectrum, hence its autocorrelation, exactly); ``method="ar1"`` draws AR(1) series
    with its lag-1 coefficient, mean and residual spread (an approximation of the windows'
    triangular autocorrelation that tests showed to be conservative).  Surrogates of the
    underlying signal would test a different null (a stationary signal) and need the indicator
    recomputed on each; testing the indicator series keeps the function usable on any
    indicator, whatever made it.  The same tau statistic is applied to
    data and surrogates.  ``alternative``: ``"two-sided"`` (``|tau|``), ``"increasing"`` (the
    critical-slowing-down direction) or ``"decreasing"``; ``p = (1 + #{surrogates at least as
    extreme}) / (1 + n_surrogates)``.  ``rng`` is a ``numpy.random.Generator``.
    """
    series = _indicator_part(indicator)
    n_surrogates = _check_int(n_surrogates, "n_surrogates", 1)
    if method not in ("phase", "ar1"):
        raise ValueError(f"method must be 'phase' or 'ar1', got {method!r}")
    if alternative not in ("two-sided", "increasing", "decreasing"):
        raise ValueError(
            f"alternative must be 'two-sided', 'increasing' or 'decreasing', got {alternative!r}"
        )
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    tau = float(_kendall_tau_rows(series[None, :])[0])
    make = _phase_surrogates if method == "phase" else _ar1_surrogates
    chunk = max(1, 2**22 // series.size)
    extreme = 0
    for first in range(0, n_surrogates, chunk):
        count = min(chunk, n_surrogates - first)
        taus = _kendall_tau_rows(make(series, count, rng))
        if alternative == "two-sided":
            extreme += int(np.sum(np.abs(taus) >= abs(tau) - 1e-12))
        elif alternative == "increasing":
            extreme += int(np.sum(taus >= tau - 1e-12))
        else:
            extreme += int(np.sum(taus <= tau + 1e-12))
    return KendallTrend(tau, (1 + extreme) / (1 + n_surrogates), n_surrogates, method, alternative)


# ---------------------------------------------------------------------------------------------
# Command line: indicators of a logged signal (chunked, any length): the flags in mjcsd.cli.indicators,
# the computation in mjcsd.indicator_command; imported only when called, so this module needs numpy only


def main(argv=None) -> int:
    """Command-line entry point (``mjcsd-indicators``, ``python -m mjcsd.indicators``)."""
    from mjcsd.cli.indicators import main as command_main

    return command_main(argv)


if __name__ == "__main__":
    import sys

    sys.exit(main())
