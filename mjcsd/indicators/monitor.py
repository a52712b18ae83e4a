"""Streaming indicators for a control loop: push one sample, get the current value."""

from __future__ import annotations

import math

import numpy as np

from mjcsd.indicators._checks import _as_channels, _check_estimator, _check_int
from mjcsd.indicators.rolling import _EPS, _ROUNDOFF_TOLERANCE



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
