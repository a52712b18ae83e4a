"""The resilience indicator inside an environment's step: streaming AC1, variance and an alarm.

`StepIndicators` pushes the plant's monitored row (the paper's signal: the quadrotor's four
measured rotor speeds, the cart-pole's actual force) once per control step into the package's
`mjcsd.indicators.AC1Monitor` (trailing moving-average detrending with D samples, then AC1 over
W detrended samples: the batch `resilience_indicator` at the newest sample, O(1) per step) and
into an `mjcsd.indicators.AlarmMonitor` watching the AC1 row.  Beside AC1 it keeps the variance
(ddof 1) of the same W detrended samples, the other classic critical-slowing-down indicator, as
running sums over a ring buffer, recomputed exactly every `period` samples so round-off never
builds up (O(1) amortised); a test checks it against `rolling_variance(moving_average_detrend(x))`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mjcsd.envs import kernels
from mjcsd.indicators import AC1Monitor, AlarmMonitor, AlarmRule, IndicatorSettings
from mjcsd.indicators.rolling import _EPS, _ROUNDOFF_TOLERANCE
from mjcsd.maths._jit import NUMBA_AVAILABLE

# The alarm rule of an env unless one is given: AC1 above 0.8 on any channel for 5 steps in a row.
# A plain, stated default for the demo and for agents that read the alarm as a feature; the
# package's calibration (`mjcsd.indicators.calibrate_alarm`) is how a study should pick one.
DEFAULT_ALARM = AlarmRule(threshold=0.8, consecutive=5, channel="max")


class _DetrendedVariance:
    """Variance (ddof 1) of the last W samples of x - mean(last D samples of x), per channel.

    Plain Python floats (a few channels: cheaper than numpy's per-call overhead).  The running
    sums are taken about a reference (the window's mean at the last refresh) and recomputed from
    the ring buffer every `period` samples; a window whose running value has lost too many
    digits to cancellation is computed from the buffer instead.
    """

    def __init__(self, detrend_window: int | None, window: int, channels: int) -> None:
        self.detrend_window = detrend_window or 1
        self.window = window
        self.channels = channels
        self.period = max(4 * window, 64)
        self.reset()

    def reset(self) -> None:
        n = self.channels
        self._raw = [[0.0] * n for _ in range(self.detrend_window)]
        self._raw_count = 0
        self._values = [[0.0] * n for _ in range(self.window)]
        self._count = 0
        self._reference = [0.0] * n
        self._sum = [0.0] * n
        self._squares = [0.0] * n
        self._since_refresh = 0
        self._nan = [math.nan] * n

    def _refresh(self) -> None:
        filled = self._values[:min(self._count, self.window)]
        columns = list(zip(*filled))
        self._reference = [sum(column) / len(column) for column in columns]
        self._sum = [sum(v - r for v in column) for column, r in zip(columns, self._reference)]
        self._squares = [sum((v - r) * (v - r) for v in column) for column, r in zip(columns, self._reference)]
        self._since_refresh = 0

    def _exact(self, channel: int) -> float:
        column = [row[channel] for row in self._values]
        mean = sum(column) / self.window
        return sum((v - mean) * (v - mean) for v in column) / (self.window - 1)

    def push(self, row: list[float]) -> list[float]:
        d = self.detrend_window
        self._raw[self._raw_count % d] = row
        self._raw_count += 1
        if self._raw_count < d:
            return self._nan
        if d > 1:
            means = [sum(column) / d for column in zip(*self._raw)]
            detrended = [v - m for v, m in zip(row, means)]
        else:
            detrended = list(row)
        slot = self._count % self.window
        old = self._values[slot]
        self._values[slot] = detrended
        self._count += 1
        self._since_refresh += 1
        if self._count <= self.window or self._since_refresh >= self.period:
            self._refresh()
        else:
            reference = self._reference
            for j in range(self.channels):
                new_value, old_value = detrended[j] - reference[j], old[j] - reference[j]
                self._sum[j] += new_value - old_value
                self._squares[j] += new_value * new_value - old_value * old_value
        if self._count < self.window:
            return self._nan
        n = self.window
        out = []
        for j in range(self.channels):
            total, squares = self._sum[j], self._squares[j]
            variance = (squares - total * total / n) / (n - 1)
            # Cancellation: the running form keeps ~eps * period of `squares`; below 1e-6 of it,
            # recompute.
            if squares == 0.0:  # every value is the reference: a constant window
                variance = 0.0
            elif not variance > 1e-6 * squares:
                variance = self._exact(j)
            out.append(variance)
        return out


class StepIndicators:
    """Streaming AC1 (and variance) per channel and an alarm rule's state, pushed once per step.

    `compiled` (None: where numba is there and the rule is one it covers, its channel an index or
    "max") pushes through `mjcsd.envs.kernels.indicator_push`, a numba port of the same
    arithmetic (`AC1Monitor`, `_DetrendedVariance`, `AlarmMonitor`), equal to the bit
    (tests/test_envs_kernels.py); False keeps the Python objects.
    """

    def __init__(self, settings: IndicatorSettings, rule: AlarmRule | None = DEFAULT_ALARM,
                 compiled: bool | None = None) -> None:
        if not isinstance(settings, IndicatorSettings):
            raise ValueError(f"indicator settings must be an IndicatorSettings, got {type(settings).__name__}")
        if rule is not None and not isinstance(rule, AlarmRule):
            raise ValueError(f"alarm must be an AlarmRule or None, got {type(rule).__name__}")
        self.settings = settings
        self.rule = rule
        self.channels = tuple(settings.channels)
        n = len(self.channels)
        supported = NUMBA_AVAILABLE and (rule is None or n == 1 or rule.channel == "max"
                                         or (isinstance(rule.channel, int) and not isinstance(rule.channel, bool)))
        if rule is not None:
            AlarmMonitor(rule, n)  # (checks the rule's channel against the channels)
        if compiled and not supported:
            raise ValueError("the compiled indicator needs numba and an alarm channel that is an index or 'max'")
        self.compiled = supported if compiled is None else bool(compiled)
        if self.compiled:
            self._layout = kernels.indicator_layout(n, settings.detrend_window or 1, settings.window)
            self._iv = np.zeros(self._layout["ints"], dtype=np.int64)
            self._fv = np.zeros(self._layout["floats"])
            self._ac1_slice = slice(self._layout["ac1"], self._layout["ac1"] + n)
            self._variance_slice = slice(self._layout["variance"], self._layout["variance"] + n)
            self._shown = np.zeros((2, n))  # AC1 and variance as info shows them (0.0 where undefined)
            self._valid = np.zeros((2, n), dtype=bool)
        else:
            self._ac1 = AC1Monitor(settings.detrend_window, settings.window, n, settings.estimator)
            self._variance = _DetrendedVariance(settings.detrend_window, settings.window, n)
            self._alarm = None if rule is None else AlarmMonitor(rule, n)
        # Samples until the first AC1 value: D - 1 to fill the detrending mean, then W.
        self.warmup = (settings.detrend_window or 1) - 1 + settings.window
        self.reset()

    def reset(self) -> None:
        self.alarm_time_s: float | None = None
        if self.compiled:
            self._reset_compiled()
            return
        self._ac1.reset()
        self._variance.reset()
        if self._alarm is not None:
            self._alarm.reset()
        self.samples = 0
        self._ac1_row = [math.nan] * len(self.channels)
        self._variance_row = [math.nan] * len(self.channels)

    def _reset_compiled(self) -> None:
        settings, rule, iv, fv = self.settings, self.rule, self._iv, self._fv
        iv[:] = 0
        fv[:] = 0.0
        detrend, window = settings.detrend_window or 1, settings.window
        iv[kernels.I_CHANNELS] = len(self.channels)
        iv[kernels.I_DETREND] = detrend
        iv[kernels.I_WINDOW] = window
        iv[kernels.I_PEARSON] = 1 if settings.estimator == "pearson" else 0
        iv[kernels.I_PERIOD] = max(detrend, window, 32)  # _ChannelMonitor's
        iv[kernels.I_VARIANCE_PERIOD] = max(4 * window, 64)  # _DetrendedVariance's
        iv[kernels.I_ALARM_INDEX] = -1
        fv[kernels.F_ROUNDOFF] = _EPS * (max(detrend, window, 32) + window) / _ROUNDOFF_TOLERANCE
        if rule is not None:
            iv[kernels.I_ALARM_ON] = 1
            iv[kernels.I_ALARM_CHANNEL] = -1 if isinstance(rule.channel, str) else int(rule.channel)
            iv[kernels.I_CONSECUTIVE] = rule.consecutive
            fv[kernels.F_THRESHOLD] = rule.threshold
        fv[self._ac1_slice] = math.nan
        fv[self._variance_slice] = math.nan
        self._shown[:] = 0.0
        self._valid[:] = False

    @property
    def samples(self) -> int:
        return int(self._iv[kernels.I_SAMPLES]) if self.compiled else self._samples

    @samples.setter
    def samples(self, value: int) -> None:
        self._samples = value

    @property
    def _ac1_row(self) -> list[float]:
        return self._fv[self._ac1_slice].tolist() if self.compiled else self._ac1_values

    @_ac1_row.setter
    def _ac1_row(self, values) -> None:
        self._ac1_values = values

    @property
    def _variance_row(self) -> list[float]:
        return self._fv[self._variance_slice].tolist() if self.compiled else self._variance_values

    @_variance_row.setter
    def _variance_row(self, values) -> None:
        self._variance_values = values

    @property
    def ac1(self) -> np.ndarray:
        """The latest AC1 per channel (NaN during the warm-up and in a window with no variation)."""
        return np.array(self._ac1_row)

    @property
    def variance(self) -> np.ndarray:
        """The latest variance of the detrended window per channel (NaN during the warm-up)."""
        return np.array(self._variance_row)

    def push(self, row, t: float) -> None:
        """One monitored row (finite: a non-finite row leaves the indicator as it was)."""
        if self.compiled:
            values = row if type(row) is np.ndarray and row.dtype == np.float64 and row.ndim == 1 else np.array(
                [float(v) for v in np.ravel(row)])
            if len(values) != len(self.channels):
                raise ValueError(f"the indicator monitors {len(self.channels)} channels, got a row of {len(values)}")
            if kernels.indicator_push(values, self._iv, self._fv, self._shown, self._valid) and self.alarm_time_s is None:
                self.alarm_time_s = float(t)
            return
        values = row.tolist() if type(row) is np.ndarray else [float(v) for v in np.ravel(row)]
        if len(values) != len(self.channels):
            raise ValueError(f"the indicator monitors {len(self.channels)} channels, got a row of {len(values)}")
        # (A finite sum has finite terms; only a non-finite one needs the terms checked.)
        if not math.isfinite(sum(values)) and not all(map(math.isfinite, values)):
            return
        if len(values) == 1:
            self._ac1_row = [self._ac1.push(values[0])]
        else:
            self._ac1_row = self._ac1.push(np.array(values)).tolist()
        self._variance_row = self._variance.push(values)
        self.samples += 1
        if self._alarm is not None and self._alarm.push(self._ac1_row) and self.alarm_time_s is None:
            self.alarm_time_s = float(t)

    def _alarm_state(self) -> tuple[bool, bool, int]:
        """(alarm latched, its condition now, onsets)."""
        if self.rule is None:
            return False, False, 0
        if self.compiled:
            iv = self._iv
            return bool(iv[kernels.I_ALARM_INDEX] >= 0), bool(iv[kernels.I_ACTIVE]), int(iv[kernels.I_ONSETS])
        alarm = self._alarm
        return alarm.alarm, alarm.active, alarm.onsets

    def info(self) -> dict[str, Any]:
        """``info["indicators"]``: channel names; AC1 and variance per channel with masks of where
        they are defined (``ac1_valid``, ``variance_valid``: False during the warm-up and, for AC1,
        in a window with no variation; the value there is 0.0, so that ``info`` holds no NaN);
        whether the window is full; the alarm (latched), its current condition, onsets, first time."""
        if self.compiled:
            iv = self._iv
            shown, valid = self._shown.copy(), self._valid.copy()  # (rows of one fresh copy each)
            return {
                "channels": self.channels,
                "ac1": shown[0],
                "ac1_valid": valid[0],
                "variance": shown[1],
                "variance_valid": valid[1],
                "window_full": int(iv[kernels.I_SAMPLES]) >= self.warmup,
                "alarm": self.rule is not None and bool(iv[kernels.I_ALARM_INDEX] >= 0),
                "alarm_active": self.rule is not None and bool(iv[kernels.I_ACTIVE]),
                "alarm_onsets": 0 if self.rule is None else int(iv[kernels.I_ONSETS]),
                "alarm_time_s": self.alarm_time_s,
            }
        alarm, active, onsets = self._alarm_state()
        ac1_valid = [math.isfinite(v) for v in self._ac1_row]
        variance_valid = [math.isfinite(v) for v in self._variance_row]
        ac1 = np.array([v if ok else 0.0 for v, ok in zip(self._ac1_row, ac1_valid)])
        ac1_valid = np.array(ac1_valid)
        variance = np.array([v if ok else 0.0 for v, ok in zip(self._variance_row, variance_valid)])
        variance_valid = np.array(variance_valid)
        return {
            "channels": self.channels,
            "ac1": ac1,
            "ac1_valid": ac1_valid,
            "variance": variance,
            "variance_valid": variance_valid,
            "window_full": self.samples >= self.warmup,
            "alarm": alarm,
            "alarm_active": active,
            "alarm_onsets": onsets,
            "alarm_time_s": self.alarm_time_s,
        }


def ac1_or_zero(values) -> list[float]:
    """AC1 with the warm-up's NaN as 0, for an observation (which must be finite)."""
    return [value if math.isfinite(value) else 0.0 for value in values]


def lead_time_s(alarm_time_s: float | None, failure_time_s: float | None) -> float:
    """Failure time minus alarm time [s]; NaN when either is missing."""
    if alarm_time_s is None or failure_time_s is None:
        return math.nan
    return float(failure_time_s) - float(alarm_time_s)
