"""Input checks shared by the indicator modules (one-line ``ValueError`` messages)."""

from __future__ import annotations

import math

import numpy as np

ESTIMATORS = ("pearson", "acf")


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


def _check_positive(value, name: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not (math.isfinite(number) and number > 0):
        raise ValueError(f"{name} must be positive and finite, got {value!r}")
    return number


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

