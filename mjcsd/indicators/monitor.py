"""Streaming indicators for a control loop: push one sample, get the current value."""

from __future__ import annotations

import math

import numpy as np

from mjcsd.indicators._checks import _as_channels, _check_estimator, _check_int
from mjcsd.indicators.baselines import (
    _check_bias,
    _check_cutoff_fraction,
    _kurtosis_windows,
    _low_frequency_windows,
    _skewness_windows,
)
from mjcsd.indicators.rolling import _EPS, _ROUNDOFF_TOLERANCE
from mjcsd.indicators.trend import _kendall_first, _kendall_tau_b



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
        "peak",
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
        self.peak = 0.0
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
            self.peak = self.squares
            oldest = self.value_index  # ring order: oldest at value_index
            ordered = values[oldest:] + values[:oldest]
            self.products = math.fsum(a * b for a, b in zip(ordered[:-1], ordered[1:]))

    def push(self, sample: float) -> float:
        # One function: as three methods (detrend, window, AC1) a push took 10 % longer, 1.60 -> 1.78 us (D 6, W 48).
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
        # The running sums carry the round-off of the largest values they have held since the
        # last refresh, not only of the current window's (a spike that has left the window
        # leaves its error behind): the round-off checks below scale with that peak.
        if self.squares > self.peak:
            self.peak = self.squares
        self.since_refresh += 1
        if self.since_refresh >= self.period:
            self.refresh()
            y = self.values[index - 1]
        first = self.values[index]
        total = self.total
        squares = self.squares
        peak = self.peak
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
            bound = peak * factor
            if not (bound < centred_lagged and bound < centred_current):
                return self.exact()
            return (self.products - lagged * current / pairs) / math.sqrt(
                centred_lagged * centred_current
            )
        mean = total / window
        spread = squares - total * mean
        if not peak * factor < spread:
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


# ---------------------------------------------------------------------------------------------
# Streaming versions of the other rolling indicators

MONITORED_INDICATORS = (
    "ac1",
    "variance",
    "std",
    "skewness",
    "kurtosis",
    "low_frequency_fraction",
    "kendall_tau",
)


class IndicatorMonitor:
    """Streaming form of a rolling indicator: push one row, get the indicator of the newest window.

    ``indicator`` names the batch function it equals (to round-off, ~1e-12 relative; the
    Kendall counts exactly): ``"ac1"`` (``rolling_ac1``, via ``AC1Monitor`` without detrending,
    O(1) per sample), ``"variance"`` / ``"std"`` (``rolling_variance`` / ``rolling_std``, with
    ``ddof``), ``"skewness"`` / ``"kurtosis"`` (with ``bias``), ``"low_frequency_fraction"``
    (with ``cutoff_fraction``), ``"kendall_tau"`` (``rolling_kendall_tau``, O(W) per sample).
    The moment and spectral monitors keep the last ``window`` samples in a ring buffer and apply
    the batch functions' own per-window code to it: O(W) (O(W log W)) per sample, meant as the
    reference a compiled loop is checked against, and for logged signals.

    ``push(row)``: a number (one channel) or ``channels`` values; returns a float for one
    channel, else an array ``(channels,)``; NaN during the warm-up.  Raw-signal indicators
    accept NaN before a channel's first finite sample (its warm-up, as the batch functions) and
    raise ``ValueError`` for a non-finite value after it (the state is left as it was);
    ``"kendall_tau"`` accepts NaN anywhere (a window containing one is NaN, as in batch).
    ``reset()`` starts over.
    """

    def __init__(
        self,
        indicator: str,
        window: int,
        channels: int = 1,
        *,
        ddof: int = 1,
        bias: bool = True,
        cutoff_fraction: float | None = None,
        estimator: str = "pearson",
    ):
        if indicator not in MONITORED_INDICATORS:
            raise ValueError(f"indicator must be one of {MONITORED_INDICATORS}, got {indicator!r}")
        self.indicator = indicator
        self.channels = _check_int(channels, "channels", 1)
        self._ac1 = None
        self._statistic = None
        if indicator == "ac1":
            self.window = _check_int(window, "AC1 window W", 3)
            self._ac1 = AC1Monitor(None, self.window, self.channels, _check_estimator(estimator))
        elif indicator in ("variance", "std"):
            ddof = _check_int(ddof, "ddof", 0)
            self.window = _check_int(window, "variance window W", max(2, ddof + 1))
            root = indicator == "std"

            def statistic(samples):
                deviations = samples - samples[:, :1]
                deviations = deviations - deviations.mean(axis=1, keepdims=True)
                variance = (deviations * deviations).sum(axis=1) / (samples.shape[1] - ddof)
                return np.sqrt(variance) if root else variance

            self._statistic = statistic
        elif indicator == "skewness":
            self.window = _check_int(window, "skewness window W", 3)
            bias = _check_bias(bias)
            self._statistic = lambda samples: _skewness_windows(samples, bias)
        elif indicator == "kurtosis":
            self.window = _check_int(window, "kurtosis window W", 4)
            bias = _check_bias(bias)
            self._statistic = lambda samples: _kurtosis_windows(samples, bias)
        elif indicator == "low_frequency_fraction":
            self.window = _check_int(window, "spectral window W", 4)
            if cutoff_fraction is None:
                raise ValueError("the low_frequency_fraction monitor needs cutoff_fraction")
            low_bins = _check_cutoff_fraction(cutoff_fraction, self.window)
            self._statistic = lambda samples: _low_frequency_windows(samples, low_bins)
        else:
            self.window = _check_int(window, "Kendall window W", 3)
        self.reset()

    def reset(self) -> None:
        if self._ac1 is not None:
            self._ac1.reset()
            self._started = np.zeros(self.channels, dtype=bool)
        self._buffer = np.full((self.channels, self.window), np.nan)
        self._position = 0  # column of the buffer the next row goes to (the oldest sample)
        self._count = np.zeros(self.channels, dtype=np.int64)  # samples since the channel's start
        self._score = [0] * self.channels  # Kendall: concordant - discordant of the window
        self._tied = [0] * self.channels  # Kendall: tied pairs of the window

    def _row(self, row) -> np.ndarray:
        expected = f"monitor expects {self.channels} channel values per sample"
        try:
            values = np.asarray(row, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise ValueError(f"{expected}, got {row!r}") from None
        if values.size != self.channels:
            raise ValueError(f"{expected}, got {values.size}")
        return values

    def push(self, row):
        values = self._row(row)
        if self.indicator == "kendall_tau":
            out = self._push_kendall(values)
        else:
            finite = np.isfinite(values)
            started = self._count > 0 if self._ac1 is None else self._started
            bad = started & ~finite
            if bad.any():
                channel = int(np.argmax(bad))
                raise ValueError(
                    f"monitor sample of channel {channel} is not finite ({values[channel]}) after "
                    "its first finite sample"
                )
            if self._ac1 is not None:
                out = self._push_ac1(values, finite)
            else:
                out = self._push_window(values, finite)
        return float(out[0]) if self.channels == 1 else out

    def _push_ac1(self, values: np.ndarray, finite: np.ndarray) -> np.ndarray:
        self._started |= finite
        out = np.full(self.channels, np.nan)
        for channel in np.flatnonzero(finite):
            out[channel] = self._ac1._pushes[channel](float(values[channel]))
        return out

    def _push_window(self, values: np.ndarray, finite: np.ndarray) -> np.ndarray:
        self._buffer[:, self._position] = values
        self._position = (self._position + 1) % self.window
        self._count += finite
        out = np.full(self.channels, np.nan)
        ready = self._count >= self.window
        if ready.any():
            ordered = np.concatenate(
                [self._buffer[ready, self._position :], self._buffer[ready, : self._position]], axis=1
            )
            with np.errstate(divide="ignore", invalid="ignore"):
                out[ready] = self._statistic(ordered)
        return out

    def _push_kendall(self, values: np.ndarray) -> np.ndarray:
        window = self.window
        out = np.full(self.channels, np.nan)
        position = self._position
        for channel in range(self.channels):
            value = float(values[channel])
            buffer = self._buffer[channel]
            if not math.isfinite(value):
                self._count[channel] = 0
                buffer[position] = np.nan
                continue
            count = int(self._count[channel]) + 1
            self._count[channel] = count
            if count > window:
                oldest = buffer[position]
                # Pairs of the leaving value with the other W - 1 (sign(old - old) = 0 adds none),
                # pairs of the entering value with them (its pair with the leaving one removed).
                leaving = np.sign(buffer - oldest)
                entering = np.sign(value - buffer)
                self._score[channel] += int(entering.sum() - np.sign(value - oldest) - leaving.sum())
                self._tied[channel] += (
                    int(np.count_nonzero(entering == 0)) - (value == oldest)
                ) - (int(np.count_nonzero(leaving == 0)) - 1)
                buffer[position] = value
            else:
                buffer[position] = value
                if count < window:
                    continue
                ordered = np.concatenate([buffer[position + 1 :], buffer[: position + 1]])
                self._score[channel], self._tied[channel] = _kendall_first(ordered)
            out[channel] = _kendall_tau_b(self._score[channel], self._tied[channel], window)
        self._position = (position + 1) % window
        return out
