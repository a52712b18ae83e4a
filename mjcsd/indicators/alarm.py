"""Alarm rule on an indicator series, its streaming form, and threshold calibration on healthy data.

An indicator (AC1, variance, ...) becomes a warning through a rule: the watched series -- one
channel, or the maximum or mean over channels -- above a threshold for ``k`` consecutive samples.
The rule is defined once here (``AlarmRule``) so that every implementation (the streaming
``AlarmMonitor``, a compiled in-flight monitor, a study evaluating logged runs) raises the alarm on
the same sample.

Definitions (``s`` the selected series, ``t`` the threshold, ``k`` the consecutive count):

- the *condition* holds at row ``i`` when ``s[i-k+1], ..., s[i]`` are all finite and ``> t``
  (strictly); it cannot hold before row ``k - 1``;
- the *first alarm* is the first row where the condition holds (a latched monitor stays in alarm
  from there on);
- the *alarm onsets* are the rows where the condition holds and did not hold on the row before
  (rising edges): a monitor that re-arms when the condition lapses raises one alarm per onset;
  this is what a false-alarm rate counts.

Equivalently, with ``m[i] = min(s[i-k+1..i])`` (NaN if any member is not finite), the condition
is ``m[i] > t``, so a series alarms at threshold ``t`` exactly when ``t < max_i m[i]``
(``alarm_score``): that maximum is the series' score for a ROC curve.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from mjcsd.indicators._checks import _as_channels, _check_int, _check_positive

CHANNEL_REDUCTIONS = ("max", "mean")


def _check_consecutive(consecutive) -> int:
    return _check_int(consecutive, "consecutive samples k", 1)


def _check_channel(channel) -> int | str:
    if isinstance(channel, str):
        if channel not in CHANNEL_REDUCTIONS:
            raise ValueError(
                f"channel must be a column index >= 0 or one of {CHANNEL_REDUCTIONS}, got {channel!r}"
            )
        return channel
    return _check_int(channel, "channel", 0)


def _check_threshold(threshold) -> float:
    if isinstance(threshold, bool) or not isinstance(threshold, (int, float, np.integer, np.floating)):
        raise ValueError(f"alarm threshold must be a real number, got {threshold!r}")
    value = float(threshold)
    if not math.isfinite(value):
        raise ValueError(f"alarm threshold must be finite, got {threshold!r}")
    return value


def _select(channels: np.ndarray, channel: int | str) -> np.ndarray:
    """The watched series of a ``(rows, channels)`` array (see ``AlarmRule.selected``)."""
    if isinstance(channel, int):
        if channel >= channels.shape[1]:
            raise ValueError(
                f"alarm channel {channel} does not exist (the values have {channels.shape[1]} channels)"
            )
        return channels[:, channel].copy()
    finite = np.isfinite(channels)
    if channels.shape[1] == 1:
        return np.where(finite[:, 0], channels[:, 0], np.nan)
    count = finite.sum(axis=1)
    with np.errstate(invalid="ignore"):
        if channel == "max":
            reduced = np.where(finite, channels, -np.inf).max(axis=1)
        else:
            reduced = np.where(finite, channels, 0.0).sum(axis=1) / count
    reduced[count == 0] = np.nan
    return reduced


def run_minimum(series, consecutive: int) -> np.ndarray:
    """``m[i] = min(series[i-k+1..i])`` of a 1-D series, NaN where a member is not finite or
    ``i < k - 1`` (``k = consecutive``): the rule "k samples in a row above t" holds at ``i``
    exactly when ``m[i] > t``, so one pass gives the condition at every threshold."""
    selected = np.asarray(series, dtype=float)
    if selected.ndim != 1:
        raise ValueError(f"series must be 1-D, got shape {selected.shape}")
    return _run_minimum(selected, _check_consecutive(consecutive))


def _run_minimum(selected: np.ndarray, consecutive: int) -> np.ndarray:
    """`run_minimum` without the checks (the callers here have checked)."""
    values = np.where(np.isfinite(selected), selected, np.nan)
    if consecutive == 1:
        return values
    out = np.full(values.size, np.nan)
    if values.size >= consecutive:
        out[consecutive - 1 :] = sliding_window_view(values, consecutive).min(axis=1)
    return out


def rising_edges(condition) -> np.ndarray:
    """Rows (int64, increasing) where a boolean series starts to hold (the first row counts when
    it holds): the alarm onsets of a condition, what a false-alarm rate counts."""
    condition = np.asarray(condition, dtype=bool)
    if condition.ndim != 1:
        raise ValueError(f"condition must be 1-D, got shape {condition.shape}")
    rising = condition.copy()
    rising[1:] &= ~condition[:-1]
    return np.flatnonzero(rising)


@dataclasses.dataclass(frozen=True)
class AlarmRule:
    """Alarm when the watched indicator stays above ``threshold`` for ``consecutive`` samples.

    ``threshold``: a finite number in the indicator's units (e.g. AC1, dimensionless).
    ``consecutive``: ``k >= 1`` samples in a row, each finite and strictly above the threshold.
    ``channel``: which series is watched for ``(samples, channels)`` values -- a column index
    (e.g. the damaged rotor's, when known), ``"max"`` (the largest finite value of the row: an
    alarm on any channel) or ``"mean"`` (the mean of the row's finite values); NaN where no
    channel of the row is finite.  For 1-D values every choice watches the values themselves
    (a column index must then be 0).  The definitions are in the module docstring.
    """

    threshold: float
    consecutive: int = 1
    channel: int | str = "max"

    def __post_init__(self) -> None:
        object.__setattr__(self, "threshold", _check_threshold(self.threshold))
        object.__setattr__(self, "consecutive", _check_consecutive(self.consecutive))
        object.__setattr__(self, "channel", _check_channel(self.channel))

    def describe(self) -> dict[str, float | int | str]:
        return {
            "alarm_threshold": self.threshold,
            "alarm_consecutive": self.consecutive,
            "alarm_channel": self.channel,
        }

    def selected(self, values) -> np.ndarray:
        """The series the rule watches, shape ``(samples,)``, from 1-D or ``(samples, channels)``
        values (NaN allowed anywhere: warm-up, constant windows)."""
        channels, _ = _as_channels(values, "alarm values")
        return _select(channels, self.channel)

    def condition(self, values) -> np.ndarray:
        """Boolean ``(samples,)``: the last ``k`` selected values are all finite and above the
        threshold."""
        with np.errstate(invalid="ignore"):
            return _run_minimum(self.selected(values), self.consecutive) > self.threshold

    def first_alarm(self, values) -> int | None:
        """Row of the first alarm (the first row where the condition holds), or None."""
        condition = self.condition(values)
        return int(np.argmax(condition)) if condition.any() else None

    def alarm_onsets(self, values) -> np.ndarray:
        """Rows (int64, increasing) where the condition starts to hold (rising edges)."""
        return rising_edges(self.condition(values))


def alarm_score(values, *, consecutive: int = 1, channel: int | str = "max") -> float:
    """The largest threshold at which ``AlarmRule(threshold, consecutive, channel)`` alarms on
    ``values`` is just below this score: the rule alarms exactly when ``threshold < score``.

    ``score = max_i min(s[i-k+1..i])`` over the rows whose ``k`` selected values are all finite;
    ``-inf`` when there is no such row (the series can never alarm).  Use it as a run's score for
    ``roc_curve``: the ROC point at threshold ``t`` then counts the runs that the rule with
    threshold ``t`` flags.
    """
    rule = AlarmRule(0.0, consecutive, channel)
    minimum = _run_minimum(rule.selected(values), rule.consecutive)
    finite = minimum[np.isfinite(minimum)]
    return float(finite.max()) if finite.size else -math.inf


class AlarmMonitor:
    """Streaming ``AlarmRule``: push one row of indicator values per sample.

    ``push(row)`` returns True from the first alarm on (latched) -- the row index is then
    ``alarm_index`` (counted from 0 since the last ``reset()``), equal to
    ``rule.first_alarm(rows)``.  ``active`` is the unlatched condition of the latest row and
    ``onsets`` the number of rising edges so far (``len(rule.alarm_onsets(rows))``).  A row is a
    number (one channel) or a sequence of ``channels`` values (``channels=None``: fixed by the
    first row); NaN is accepted (warm-up).
    """

    def __init__(self, rule: AlarmRule, channels: int | None = None):
        if not isinstance(rule, AlarmRule):
            raise ValueError(f"rule must be an AlarmRule, got {type(rule).__name__}")
        self.rule = rule
        self.channels = None if channels is None else _check_int(channels, "channels", 1)
        if isinstance(rule.channel, int) and self.channels is not None and rule.channel >= self.channels:
            raise ValueError(f"alarm channel {rule.channel} does not exist ({self.channels} channels)")
        self._threshold = rule.threshold
        self._consecutive = rule.consecutive
        self.reset()

    def reset(self) -> None:
        self.rows = 0
        self.run = 0  # consecutive finite selected values above the threshold, up to this row
        self.active = False
        self.onsets = 0
        self.alarm_index: int | None = None

    @property
    def alarm(self) -> bool:
        return self.alarm_index is not None

    def _selected(self, row) -> float:
        if isinstance(row, (float, int, np.floating, np.integer)) and not isinstance(row, bool):
            values = [float(row)]
        elif isinstance(row, np.ndarray):
            values = row.reshape(-1).tolist()
        else:
            try:
                values = [float(v) for v in row]
            except (TypeError, ValueError):
                raise ValueError(f"alarm monitor rows must be numbers, got {row!r}") from None
        width = len(values)
        if self.channels is None:
            if isinstance(self.rule.channel, int) and self.rule.channel >= width:
                raise ValueError(f"alarm channel {self.rule.channel} does not exist ({width} channels)")
            self.channels = width
        elif width != self.channels:
            raise ValueError(f"alarm monitor expects {self.channels} values per row, got {width}")
        channel = self.rule.channel
        if width == 1 or isinstance(channel, int):
            value = float(values[0 if width == 1 else channel])
            return value if math.isfinite(value) else math.nan
        if channel == "max":
            finite = [v for v in values if math.isfinite(v)]
            return max(finite) if finite else math.nan
        return float(_select(np.array([values], dtype=np.float64), channel)[0])

    def push(self, row) -> bool:
        selected = self._selected(row)
        if selected > self._threshold and math.isfinite(selected):
            self.run += 1
        else:
            self.run = 0
        active = self.run >= self._consecutive
        if active and not self.active:
            self.onsets += 1
            if self.alarm_index is None:
                self.alarm_index = self.rows
        self.active = active
        self.rows += 1
        return self.alarm_index is not None


class ThresholdCalibration(NamedTuple):
    """Outcome of ``calibrate_alarm`` (rates per hour of healthy data)."""

    threshold: float  # the calibrated threshold (units of the indicator)
    healthy_hours: float  # total duration of the healthy series [h]
    allowed_onsets: int  # floor(target rate * healthy hours): onsets the target permits
    onsets: int  # onsets in the healthy series at the threshold (<= allowed_onsets)
    rate_per_hour: float  # onsets / healthy_hours at the threshold
    resolution_per_hour: float  # 1 / healthy_hours: the smallest non-zero rate the data resolve
    target_per_hour: float  # the requested false-alarm rate
    consecutive: int
    channel: int | str


def calibrate_alarm(
    healthy_series,
    *,
    sample_rate_hz: float,
    false_alarms_per_hour: float,
    consecutive: int = 1,
    channel: int | str = "max",
) -> ThresholdCalibration:
    """Calibrate an alarm threshold on healthy runs for a target false-alarm rate.

    ``healthy_series`` is a list of indicator series (each 1-D or ``(samples, channels)``, NaN in
    warm-up allowed), one per healthy run, sampled at ``sample_rate_hz`` [Hz]; their total
    length gives the healthy duration ``H = sum(len) / Fs / 3600`` hours (warm-up rows included:
    the rate is per hour of operation, as flown).  For a threshold ``t``, ``N(t)`` counts the
    alarm onsets of ``AlarmRule(t, consecutive, channel)`` over all runs (each run separately; a
    re-arming monitor), and the rule's false-alarm rate is ``N(t) / H``.  The returned threshold
    is the smallest ``t`` such that ``N(s) / H <= false_alarms_per_hour`` for every ``s >= t``
    (``N`` is not monotone in general: raising the threshold can split one excursion into two).

    Resolution: only whole onsets are observed, so the target permits
    ``allowed = floor(target * H)`` onsets.  When ``target * H < 1`` (short healthy data, or a
    strict target) no onset is allowed and the threshold is the highest value the rule's
    statistic reached, ``max alarm_score`` over the runs: the data show no false alarm there,
    but they cannot tell a rate below ``1 / H`` per hour from zero (the rule of three gives a
    95 % upper bound of about ``3 / H``); ``resolution_per_hour`` reports ``1 / H``.  When even
    the lowest threshold meets the target, the lowest finite value of the statistic is returned
    (lower thresholds would meet it too).  ``N(t)`` changes only at the run minima ``m`` of the
    module docstring, so the search is exact, O(n log n).
    """
    rule = AlarmRule(0.0, consecutive, channel)
    sample_rate_hz = _check_positive(sample_rate_hz, "sample rate")
    target = _check_positive(false_alarms_per_hour, "target false-alarm rate")
    if isinstance(healthy_series, np.ndarray) or not isinstance(healthy_series, (list, tuple)):
        raise ValueError("healthy_series must be a list of indicator series (one per healthy run)")
    if not healthy_series:
        raise ValueError("healthy_series is empty: at least one healthy run is needed")
    starts, ends, samples, lowest = _onset_intervals(healthy_series, rule)
    if not math.isfinite(lowest):
        raise ValueError("the healthy series have no finite values of the alarm statistic")
    hours = samples / sample_rate_hz / 3600.0
    allowed = math.floor(target * hours * (1.0 + 1e-12))
    breakpoints, counts = _onset_counts(np.concatenate(starts), np.concatenate(ends))
    # counts[j] is N(t) for t in [breakpoints[j], breakpoints[j+1]); N = 0 above the last.
    violating = np.flatnonzero(counts > allowed)
    if violating.size:
        threshold = float(breakpoints[violating[-1] + 1])
    else:
        threshold = lowest
    onsets = int(counts[np.searchsorted(breakpoints, threshold, side="right") - 1]) if counts.size else 0
    return ThresholdCalibration(
        threshold=threshold,
        healthy_hours=hours,
        allowed_onsets=allowed,
        onsets=onsets,
        rate_per_hour=onsets / hours,
        resolution_per_hour=1.0 / hours,
        target_per_hour=target,
        consecutive=rule.consecutive,
        channel=rule.channel,
    )


def _onset_intervals(healthy_series, rule: AlarmRule):
    """Per run, the thresholds at which each row is an alarm onset (one half-open interval
    [start, end) per row that can be one); with the runs' total samples and the lowest finite
    value of the rule's statistic (inf when there is none)."""
    starts, ends, samples, lowest = [], [], 0, math.inf
    for run, series in enumerate(healthy_series):
        channels, _ = _as_channels(series, f"healthy series {run}")
        samples += channels.shape[0]
        minimum = _run_minimum(_select(channels, rule.channel), rule.consecutive)
        finite = np.isfinite(minimum)
        if finite.any():
            lowest = min(lowest, float(minimum[finite].min()))
        # Row i is an onset at threshold t exactly when m[i-1] <= t < m[i] (a non-finite m is
        # "never above"): one half-open interval of thresholds per row.
        previous = np.concatenate([[-np.inf], minimum[:-1]])
        previous[~np.isfinite(previous)] = -np.inf
        keep = finite & (minimum > previous)
        starts.append(previous[keep])
        ends.append(minimum[keep])
    return starts, ends, samples, lowest


def _onset_counts(starts: np.ndarray, ends: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """N(t), the onsets at threshold t, on the segments between breakpoints: +1 at each
    interval's start, -1 at its end; returns the breakpoints and N on each segment."""
    points = np.concatenate([starts, ends])
    steps = np.concatenate([np.ones(starts.size, np.int64), -np.ones(ends.size, np.int64)])
    order = np.argsort(points, kind="stable")
    points, steps = points[order], steps[order]
    breakpoints, first = np.unique(points, return_index=True)
    counts = np.cumsum(np.add.reduceat(steps, first)) if points.size else np.zeros(0, np.int64)
    return breakpoints, counts


def calibrate_threshold(
    healthy_series,
    *,
    sample_rate_hz: float,
    false_alarms_per_hour: float,
    consecutive: int = 1,
    channel: int | str = "max",
) -> float:
    """The threshold of ``calibrate_alarm`` (see there for the definition and its resolution)."""
    return calibrate_alarm(
        healthy_series,
        sample_rate_hz=sample_rate_hz,
        false_alarms_per_hour=false_alarms_per_hour,
        consecutive=consecutive,
        channel=channel,
    ).threshold
