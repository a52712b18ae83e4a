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

Numerics: rolling sums are formed per block of a few hundred samples on the signal minus that
block's mean, so a large offset (rotor speeds near 1100 rad/s with 0.01 rad/s of noise) costs no
accuracy; any window whose estimated round-off exceeds ``1e-11`` (e.g. a steep trend under tiny
noise) is recomputed exactly from its centred samples.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

ESTIMATORS = ("pearson", "acf")

# Round-off target for a window's AC1 or relative variance; windows whose estimated error
# exceeds it are recomputed exactly (see _flag_inaccurate).
_ROUNDOFF_TOLERANCE = 1e-11
_EPS = float(np.finfo(np.float64).eps)
# Detrending by explicit differences (x_t - x_{t-i}) is exact-ish under any offset; beyond this
# window length the blocked running sums are cheaper.
_DIRECT_DETREND_MAX = 16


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
    if not finite[start:].all():
        bad = start + int(np.argmin(finite[start:]))
        raise ValueError(
            f"{name} channel {channel} has a non-finite value ({column[bad]}) at sample {bad}, "
            "after its first finite sample (only leading NaN warm-up is allowed)"
        )
    return start


def _finite_parts(x, window: int, name: str, what: str):
    """Yield ``(channel, start, finite_column)`` and check the window fits each channel."""
    channels, one_d = _as_channels(x, name)
    parts = []
    for channel in range(channels.shape[1]):
        column = channels[:, channel]
        start = _finite_start(column, channel, name)
        length = column.size - start
        if window > length:
            where = "the signal" if start == 0 else f"the finite part of channel {channel}"
            raise ValueError(
                f"{what} {window} is longer than {where} ({length} samples)"
            )
        parts.append((channel, start, np.ascontiguousarray(column[start:])))
    return channels.shape, one_d, parts


# ---------------------------------------------------------------------------------------------
# Blocked rolling sums


class _Blocks(NamedTuple):
    """Rolling-sum machinery over a finite 1-D signal (see ``_blocked_sums``)."""

    centred: np.ndarray  # (blocks, block + span - 1): each row minus its own mean
    prefix: np.ndarray  # (blocks, block + span): cumulative sums of ``centred``, leading 0
    prefix_squares: np.ndarray  # same for ``centred ** 2``
    block: int  # windows per row
    outputs: int  # number of complete windows, n - span + 1


def _blocked_sums(x: np.ndarray, span: int) -> _Blocks:
    """Cut ``x`` into overlapping rows so that every window of ``span`` samples lies in one row.

    Row ``k`` holds samples ``k*block .. k*block + block + span - 2`` minus the row's mean; the
    window ending at sample ``k*block + o + span - 1`` is row ``k``'s columns ``o .. o+span-1``.
    Centring per row removes any offset, and the cumulative sums run over one row only, so the
    differences of prefix sums lose only ``~ eps * row_length`` relative to the window's sums.
    """
    n = x.size
    outputs = n - span + 1
    block = min(max(4 * span, 256), outputs)
    rows = -(-outputs // block)
    needed = rows * block + span - 1
    if needed > n:
        x = np.concatenate([x, np.full(needed - n, x[-1])])
    segments = sliding_window_view(x, block + span - 1)[::block]
    centred = segments - segments.mean(axis=1, keepdims=True)
    prefix = np.zeros((rows, block + span))
    np.cumsum(centred, axis=1, out=prefix[:, 1:])
    prefix_squares = np.zeros((rows, block + span))
    np.cumsum(centred * centred, axis=1, out=prefix_squares[:, 1:])
    return _Blocks(centred, prefix, prefix_squares, block, outputs)


def _window_sum(prefix: np.ndarray, start: int, length: int, block: int) -> np.ndarray:
    """Sums of ``length`` consecutive row entries starting at column ``o + start``, o < block."""
    return prefix[:, start + length : start + length + block] - prefix[:, start : start + block]


def _flag_inaccurate(raw_square_sum, centred_square_sum, row_length: int, span: int):
    """Windows whose one-pass moments may carry more round-off than ``_ROUNDOFF_TOLERANCE``.

    The centred sum ``S_yy - S_y^2 / n`` cancels by the factor ``S_yy / centred``; the prefix
    differences carry at most ``~ eps * row_length^2 / span`` relative error before that.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        cancellation = raw_square_sum / centred_square_sum
        estimate = cancellation * (_EPS * row_length * row_length / span)
    return ~(estimate < _ROUNDOFF_TOLERANCE)  # also flags NaN, inf and negative variances


def _ac1_exact_windows(x: np.ndarray, window: int, estimator: str, ends: np.ndarray):
    """AC1 of the windows ending at ``ends``, each centred with two-pass means."""
    result = np.empty(ends.size)
    windows = sliding_window_view(x, window)
    chunk = max(1, 2**20 // window)
    for first in range(0, ends.size, chunk):
        selected = ends[first : first + chunk]
        samples = windows[selected - window + 1]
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


def _ac1_finite(x: np.ndarray, window: int, estimator: str) -> np.ndarray:
    """Rolling AC1 of a finite 1-D signal with ``len(x) >= window``; first window-1 are NaN."""
    pairs = window - 1
    blocks = _blocked_sums(x, window)
    centred, prefix, squares, block = (
        blocks.centred,
        blocks.prefix,
        blocks.prefix_squares,
        blocks.block,
    )
    products = np.zeros((centred.shape[0], centred.shape[1]))
    np.cumsum(centred[:, :-1] * centred[:, 1:], axis=1, out=products[:, 1:])
    sum_products = _window_sum(products, 0, pairs, block)
    with np.errstate(divide="ignore", invalid="ignore"):
        if estimator == "pearson":
            sum_lagged = _window_sum(prefix, 0, pairs, block)
            sum_current = _window_sum(prefix, 1, pairs, block)
            squares_lagged = _window_sum(squares, 0, pairs, block)
            squares_current = _window_sum(squares, 1, pairs, block)
            centred_lagged = squares_lagged - sum_lagged * sum_lagged / pairs
            centred_current = squares_current - sum_current * sum_current / pairs
            covariance = sum_products - sum_lagged * sum_current / pairs
            value = covariance / np.sqrt(centred_lagged * centred_current)
            inaccurate = _flag_inaccurate(
                squares_lagged, centred_lagged, centred.shape[1], pairs
            ) | _flag_inaccurate(squares_current, centred_current, centred.shape[1], pairs)
        else:
            sum_window = _window_sum(prefix, 0, window, block)
            squares_window = _window_sum(squares, 0, window, block)
            mean = sum_window / window
            centred_window = squares_window - sum_window * mean
            sum_pairs = _window_sum(prefix, 0, pairs, block) + _window_sum(prefix, 1, pairs, block)
            numerator = sum_products - mean * sum_pairs + pairs * mean * mean
            value = numerator / centred_window
            inaccurate = _flag_inaccurate(
                squares_window, centred_window, centred.shape[1], window
            )
    out = np.full(x.size, np.nan)
    out[window - 1 :] = value.ravel()[: blocks.outputs]
    redo = np.flatnonzero(inaccurate.ravel()[: blocks.outputs]) + window - 1
    if redo.size:
        out[redo] = _ac1_exact_windows(x, window, estimator, redo)
    return out


def _variance_finite(x: np.ndarray, window: int, ddof: int) -> np.ndarray:
    blocks = _blocked_sums(x, window)
    sums = _window_sum(blocks.prefix, 0, window, blocks.block)
    squares = _window_sum(blocks.prefix_squares, 0, window, blocks.block)
    centred = squares - sums * sums / window
    inaccurate = _flag_inaccurate(squares, centred, blocks.centred.shape[1], window)
    out = np.full(x.size, np.nan)
    out[window - 1 :] = (centred / (window - ddof)).ravel()[: blocks.outputs]
    redo = np.flatnonzero(inaccurate.ravel()[: blocks.outputs]) + window - 1
    if redo.size:
        windows = sliding_window_view(x, window)
        chunk = max(1, 2**20 // window)
        for first in range(0, redo.size, chunk):
            selected = redo[first : first + chunk]
            out[selected] = windows[selected - window + 1].var(axis=1, ddof=ddof)
    return out


def _detrend_finite(x: np.ndarray, detrend_window: int) -> np.ndarray:
    out = np.full(x.size, np.nan)
    if detrend_window == 1:
        out[:] = 0.0
        return out
    if detrend_window <= _DIRECT_DETREND_MAX:
        # x_t - mean(x_{t-D+1..t}) = sum_i (x_t - x_{t-i}) / D: differences of nearby samples
        # are (nearly) exact under any offset.
        current = x[detrend_window - 1 :]
        total = np.zeros(current.size)
        for lag in range(1, detrend_window):
            total += current - x[detrend_window - 1 - lag : x.size - lag]
        out[detrend_window - 1 :] = total / detrend_window
        return out
    blocks = _blocked_sums(x, detrend_window)
    sums = _window_sum(blocks.prefix, 0, detrend_window, blocks.block)
    last = blocks.centred[:, detrend_window - 1 : detrend_window - 1 + blocks.block]
    out[detrend_window - 1 :] = (last - sums / detrend_window).ravel()[: blocks.outputs]
    return out


def _per_channel(x, window, name, what, compute):
    shape, one_d, parts = _finite_parts(x, window, name, what)
    out = np.full(shape, np.nan)
    for channel, start, column in parts:
        out[start:, channel] = compute(column)
    return out[:, 0] if one_d else out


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
        lambda column: _detrend_finite(column, detrend_window),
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
        x, window, "x", "AC1 window W =", lambda column: _ac1_finite(column, window, estimator)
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
        x, window, "x", "variance window W =", lambda column: _variance_finite(column, window, ddof)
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
    out = np.full(shape, np.nan)
    for channel, start, column in parts:
        detrended = _detrend_finite(column, detrend_window)
        offset = start + detrend_window - 1
        out[offset:, channel] = _ac1_finite(detrended[detrend_window - 1 :], window, estimator)
    return out[:, 0] if one_d else out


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
