"""The resilience monitor inside the loop: streaming AC1 + an alarm rule, for `run_episode`.

`EpisodeAlarm` is what an engineer would fly: at every control step it pushes the plant's
monitored row (the cart-pole's u_act, the quadrotor's rotor speeds) into an
`mjcsd.indicators.AC1Monitor` (the paper's Section II: trailing moving-average detrending over D
samples, then lag-1 autocorrelation over W; O(1) per sample and equal to the batch
`indicators.resilience_indicator` to round-off), feeds that AC1 row to the alarm rule
(`indicators.AlarmRule`: the watched series, one channel or the maximum over channels, above the
threshold for k consecutive samples; latched) and, at the first alarm, runs its optional action
once (`on_alarm(controller, task, plant, t)`: a safe mode such as
`mjcsd.control.cartpole_safe_mode.SwitchNMPCConfig`).

Because both the AC1 and the rule are causal, the alarm time equals the batch rule applied to the
record's own AC1 after the run (`AlarmRule.first_alarm(record.ac1)`), which the tests check; what
the streaming monitor adds is that the action can happen *during* the run.

Imports only `mjcsd.indicators` (and numpy): the episode runner, the studies and the plants may all
import it.
"""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np

from mjcsd import indicators
from mjcsd.indicators import IndicatorSettings

# on_alarm(controller, task, plant, t): the signature of `run_episode`'s monitor action.
AlarmAction = Callable[[Any, Any, Any, float], None]


class EpisodeAlarm:
    """An `mjcsd.episode.EpisodeMonitor`: AC1 of each monitored channel, an alarm rule, an action.

    rule: an `indicators.AlarmRule` (threshold, k consecutive samples, watched channel).
    indicator: the `IndicatorSettings` of the plant's monitored signal (D, W, channel names,
        estimator), e.g. `mjcsd.systems.cartpole.CARTPOLE_INDICATOR`; the same settings as the
        record's batch AC1, so the two agree.
    action: None, or a callable ``action(controller, task, plant, t)`` run once at the first
        alarm (t [s] is the alarm time).
    keep_trace: keep the streaming AC1 rows (`ac1`, shape (steps, channels)) for checks and plots.

    After a run: `alarm_time_s` [s] and `alarm_index` (the control step, 0-based, of the record's
    row at which the rule first held) or None; `action_time_s` when the action ran.
    """

    def __init__(self, rule: Any, indicator: IndicatorSettings, *, action: AlarmAction | None = None,
                 keep_trace: bool = True) -> None:
        if not isinstance(indicator, IndicatorSettings):
            raise ValueError(f"indicator must be IndicatorSettings, got {type(indicator).__name__}")
        if action is not None and not callable(action):
            raise ValueError(f"action must be callable(controller, task, plant, t) or None, got {action!r}")
        self.rule = rule
        self.indicator = indicator
        self.action = action
        self.keep_trace = bool(keep_trace)
        self._channels = len(indicator.channels)
        self._ac1 = indicators.AC1Monitor(indicator.detrend_window, indicator.window,
                                          channels=self._channels, estimator=indicator.estimator)
        self._alarm = indicators.AlarmMonitor(rule, channels=self._channels)  # validates the rule
        self.reset()

    def reset(self) -> None:
        """Start over (`run_episode` calls this with the plant's reset)."""
        self._ac1.reset()
        self._alarm.reset()
        self._trace: list[Any] = []
        self.alarm_time_s: float | None = None
        self.alarm_index: int | None = None
        self.action_time_s: float | None = None

    def push(self, row: np.ndarray, t: float) -> bool:
        """The monitored row after one control step ending at `t` [s] -> whether the alarm is on."""
        # one channel: the AC1 monitor and the rule both take (and return) plain floats
        values = self._ac1.push(float(row[0]) if self._channels == 1 else row)
        if self.keep_trace:
            self._trace.append(values)
        alarmed = self._alarm.push(values)
        if alarmed and self.alarm_index is None:
            self.alarm_index = self._alarm.alarm_index
            self.alarm_time_s = float(t)
        return alarmed

    @property
    def onsets(self) -> int:
        """How many times the rule's condition started to hold this run (rising edges; on a
        healthy run, its false alarms)."""
        return self._alarm.onsets

    def on_alarm(self, controller: Any, task: Any, plant: Any, t: float) -> None:
        """Run the action (if any) once; `run_episode` calls this at the first alarm."""
        if self.action is not None and self.action_time_s is None:
            self.action(controller, task, plant, t)
            self.action_time_s = float(t)

    @property
    def ac1(self) -> np.ndarray:
        """The streaming AC1 of the last run, one row per control step (needs keep_trace)."""
        if not self.keep_trace:
            raise ValueError("this EpisodeAlarm was made with keep_trace=False")
        if not self._trace:
            return np.empty((0, self._channels))
        return np.asarray(self._trace, dtype=float).reshape(len(self._trace), self._channels)

    def describe(self) -> dict[str, Any]:
        """The rule and the action as flat fields for recording beside results."""
        out: dict[str, Any] = {**self.rule.describe(),
                               "alarm_action": "none" if self.action is None else _name(self.action)}
        describe = getattr(self.action, "describe", None)
        if callable(describe):
            out.update(describe())
        return out


class FirstOfAlarms:
    """Several `EpisodeAlarm`s watching the same run; the first to alarm decides the action.

    An `mjcsd.episode.EpisodeMonitor`.  Each member keeps its own rule (e.g. a short spike above
    a high threshold, and a sustained rise above a lower one) and its own action; the run's alarm
    is the earliest member's (`alarm_time_s`, `fired`: its index), and only that member's action
    runs (members that alarm later at most record their own time).  Ties go to the first listed.
    On healthy runs the false alarms of the members add up: calibrate each for its share.
    """

    def __init__(self, *alarms: EpisodeAlarm) -> None:
        if not alarms or not all(isinstance(alarm, EpisodeAlarm) for alarm in alarms):
            raise ValueError("FirstOfAlarms needs one or more EpisodeAlarm monitors")
        self.alarms = alarms
        self.reset()

    def reset(self) -> None:
        for alarm in self.alarms:
            alarm.reset()
        self.alarm_time_s: float | None = None
        self.fired: int | None = None

    def push(self, row: np.ndarray, t: float) -> bool:
        for index, alarm in enumerate(self.alarms):
            if alarm.push(row, t) and self.fired is None:
                self.fired, self.alarm_time_s = index, float(t)
        return self.fired is not None

    def on_alarm(self, controller: Any, task: Any, plant: Any, t: float) -> None:
        if self.fired is not None:
            self.alarms[self.fired].on_alarm(controller, task, plant, t)

    def describe(self) -> dict[str, Any]:
        return {f"alarm{i}_{key}": value for i, alarm in enumerate(self.alarms) for key, value in alarm.describe().items()}


def _name(action: Any) -> str:
    name = getattr(action, "name", None)
    if isinstance(name, str):
        return name
    return getattr(action, "__name__", type(action).__name__)


def lead_time_s(alarm_time_s: float | None, failure_time_s: float | None) -> float:
    """Failure time minus alarm time [s]; NaN unless both happened and the alarm came first (or with it)."""
    if alarm_time_s is None or failure_time_s is None or alarm_time_s > failure_time_s:
        return math.nan
    return float(failure_time_s - alarm_time_s)
