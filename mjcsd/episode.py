"""One closed-loop run: plant + controller + task + resilience monitor -> an `EpisodeRecord`.

This is the only simulation loop in mjcsd; the cart-pole and the quadrotor both run through it.
A plant owns its physics, faults and sensing (including the measurement noise, drawn from the
generator handed to `reset`); a controller turns an observation and a reference into a command;
a task says what is asked (the reference) and when the system has failed.  The loop never raises
for a failed system: it stops and records the outcome.  Numerical divergence (NaN, a MuJoCo
warning, a controller whose solver blew up) is its own outcome, `"diverged"`, never counted as a
physical failure.

The resilience indicator (the paper's Section II: trailing moving-average detrending, then
rolling lag-1 autocorrelation) is computed on the plant's monitored signal after the run, with
`mjcsd.indicators`; it is causal, so the value at each step is what a monitor running inside the
loop would have reported at that step.
"""

from __future__ import annotations

import dataclasses
import math
import time as _time
from typing import Any, Mapping, Protocol, runtime_checkable

import numpy as np

from mjcsd import indicators
# Re-exported: the settings live with the indicators (plants import them from there without
# importing this runner); `from mjcsd.episode import IndicatorSettings` keeps working.
from mjcsd.indicators import IndicatorSettings  # noqa: F401

DIVERGED = "diverged"


class NumericalDivergence(ArithmeticError):
    """Raised by a plant or controller when its numerics fail (not a physical failure)."""


@runtime_checkable
class Plant(Protocol):
    """A simulated system stepped at the controller's rate."""

    control_dt: float  # [s] one call of `step`

    def reset(self, rng: np.random.Generator, **options: Any) -> None: ...

    def observe(self) -> Any: ...

    def step(self, command: Any) -> None: ...

    def log_row(self) -> Mapping[str, Any]: ...

    def monitored(self) -> np.ndarray: ...

    def numerics_ok(self) -> bool: ...


@runtime_checkable
class Controller(Protocol):
    def reset(self) -> None: ...

    def act(self, observation: Any, reference: Any, t: float) -> Any: ...


@runtime_checkable
class Task(Protocol):
    """What is asked of the closed loop, and when it has failed."""

    nominal_outcome: str  # the outcome of a run that did not fail, e.g. "stable" or "tracked"

    def reference(self, t: float) -> Any: ...

    def failure(self, plant: Plant, t: float) -> str | None: ...


@runtime_checkable
class EpisodeMonitor(Protocol):
    """A monitor that runs inside the loop (`run_episode(monitor=...)`, e.g.
    `mjcsd.monitoring.EpisodeAlarm`).

    `push(row, t)` takes the plant's monitored row after each control step (the row the record's
    batch indicator is computed from) and the time t [s] at the end of that step, and returns True
    from its first alarm on (latched); `alarm_time_s` is that alarm's t, None before.  An optional
    ``on_alarm(controller, task, plant, t)`` runs once, right after the first alarm, before the
    next control step: the safe mode's action.
    """

    alarm_time_s: float | None

    def reset(self) -> None: ...

    def push(self, row: np.ndarray, t: float) -> bool: ...


@dataclasses.dataclass
class EpisodeRecord:
    """Everything one run produced.

    `time[k]` is the time at the end of control step k; `log[name][k]` is the plant's log row
    after that step; `monitored[k]` the monitored signal then and `ac1[k]` the indicator's value
    stamped at that sample (NaN during warm-up).  (The compiled loop's real-craft chain logs at
    1 kHz and monitors at 500 Hz: there `time` and `log` are the log's, `monitored` and `ac1`
    on their own grid, `metadata["monitored_rate_hz"]`.)  `failure_time_s` is the time of the failure
    (escape, loss of control, divergence) or None for a run that did not fail.
    """

    outcome: str
    nominal_outcome: str
    failure_time_s: float | None
    failure_reason: str | None
    time: np.ndarray
    log: dict[str, np.ndarray]
    monitored: np.ndarray
    ac1: np.ndarray
    indicator: IndicatorSettings
    seed: int
    duration_s: float
    wall_time_s: float
    metadata: dict[str, Any] = dataclasses.field(default_factory=dict)

    @property
    def failed(self) -> bool:
        return self.outcome != self.nominal_outcome

    @property
    def diverged(self) -> bool:
        return self.outcome == DIVERGED

    def median_ac1(self) -> dict[str, float]:
        """Median AC1 over the valid (finite) part of the run, per monitored channel."""
        # A run that failed before one window filled has no indicator: NaN, not an error.
        return {
            name: float(indicators.median_ac1(column)) if np.isfinite(column).any() else math.nan
            for name, column in zip(self.indicator.channels, self.ac1.T)
        }

    def summary(self) -> dict[str, Any]:
        """A flat, JSON-serialisable description of the run (no time series)."""
        out: dict[str, Any] = {
            "outcome": self.outcome,
            "failure_time_s": self.failure_time_s,
            "failure_reason": self.failure_reason,
            "seed": self.seed,
            "duration_s": self.duration_s,
            "simulated_s": float(self.time[-1]) if len(self.time) else 0.0,
            "wall_time_s": self.wall_time_s,
        }
        out.update(self.indicator.describe())
        for name, value in self.median_ac1().items():
            out[f"median_ac1_{name}"] = value
        out.update(self.metadata)
        return out

    def frame(self):
        """The time series as a pandas DataFrame: vectors become columns ``name_0 .. name_k``.

        The monitored signal and its AC1 are columns when they are sampled at the log's times;
        a record whose monitored signal has its own rate (the real-craft chain of
        `mjcsd.flight`: a 1 kHz log, the monitored rotor speeds resampled to 500 Hz) leaves them
        out (read `monitored` and `ac1`).
        """
        import pandas as pd

        columns: dict[str, np.ndarray] = {"time": self.time}
        for name, values in self.log.items():
            _add_columns(columns, name, values)
        if len(self.monitored) == len(self.time):
            for j, name in enumerate(self.indicator.channels):
                columns[f"monitored_{name}"] = self.monitored[:, j]
                columns[f"ac1_{name}"] = self.ac1[:, j]
        return pd.DataFrame(columns)


def _add_columns(columns: dict[str, np.ndarray], name: str, values: np.ndarray) -> None:
    if values.ndim == 1:
        columns[name] = values
    else:
        # An explicit width: reshape(0, -1) is ambiguous for a record with no rows.
        flat = values.reshape(values.shape[0], int(np.prod(values.shape[1:])))
        for j in range(flat.shape[1]):
            columns[f"{name}_{j}"] = flat[:, j]


def run_episode(
    plant: Plant,
    controller: Controller,
    task: Task,
    *,
    duration_s: float,
    seed: int,
    indicator: IndicatorSettings,
    hold_steps: int = 1,
    reset_options: Mapping[str, Any] | None = None,
    metadata: Mapping[str, Any] | None = None,
    stop_on_failure: bool = True,
    monitor: EpisodeMonitor | None = None,
) -> EpisodeRecord:
    """Run one closed-loop episode and return its record.

    The controller is asked for a new command every `hold_steps` control steps and its command
    is held in between (the cart-pole's NMPC updates every second 100 Hz step).  `seed` fixes
    the run exactly: the plant draws all its noise from the generator made from it.

    `stop_on_failure` False keeps simulating after the task's first failure to the end of
    `duration_s` (the task's failure check still runs every step, its later verdicts ignored):
    the record's outcome, `failure_time_s` and `failure_reason` are those of the first failure,
    exactly as with the default stop, and everything before it is the same run.  A numerical
    divergence still ends the run; after a failure it leaves the outcome as it was and is noted
    in ``metadata["diverged_after_failure_s"]`` / ``["divergence_after_failure"]``.  The
    metadata of such a run carries ``continued_after_failure`` = True.

    `monitor` (an `EpisodeMonitor`, default None) is reset with the plant and pushed every
    control step; the record's metadata gains ``alarm_time_s`` (None: no alarm).  With
    monitor=None the record is what it was without the option.

    The steps: the arguments checked (`_control_steps`), the plant, controller and monitor reset
    (`_reset_monitor`), the loop (`_closed_loop`, the one closed loop of the package, so every
    plant runs the same one), and the record (`_record`).
    """
    n_steps = _control_steps(plant, duration_s, hold_steps, seed, stop_on_failure)
    started = _time.perf_counter()
    rng = np.random.default_rng(int(seed))
    plant.reset(rng, **dict(reset_options or {}))
    controller.reset()
    push_monitor, on_alarm = _reset_monitor(monitor)
    rows, monitored, ending, extra = _closed_loop(plant, controller, task, n_steps, hold_steps, stop_on_failure,
                                                  push_monitor, on_alarm)
    return _record(plant, task, indicator, rows, monitored, ending, extra, seed=seed, duration_s=duration_s,
                   started=started, metadata=metadata, monitor=monitor)


def _control_steps(plant: Plant, duration_s: float, hold_steps: int, seed: int, stop_on_failure: bool) -> int:
    """The episode's number of control steps, after refusing arguments that cannot give a run."""
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise ValueError(f"duration_s must be positive, got {duration_s!r}")
    if hold_steps < 1:
        raise ValueError(f"hold_steps must be >= 1, got {hold_steps}")
    if int(seed) < 0:
        raise ValueError(f"seed must be non-negative, got {seed}")
    if not isinstance(stop_on_failure, (bool, np.bool_)):
        raise ValueError(f"stop_on_failure must be True or False, got {stop_on_failure!r}")
    n_steps = int(round(duration_s / plant.control_dt))
    if n_steps < 1:
        raise ValueError(f"duration_s={duration_s} is shorter than one control step")
    return n_steps


def _reset_monitor(monitor: EpisodeMonitor | None):
    """The monitor checked and reset: its ``push`` and ``on_alarm`` (None and None without one)."""
    if monitor is None:
        return None, None
    if not (callable(getattr(monitor, "reset", None)) and callable(getattr(monitor, "push", None))):
        raise ValueError(f"monitor needs reset(), push(row, t) and alarm_time_s, got {type(monitor).__name__}")
    monitor.reset()
    if not hasattr(monitor, "alarm_time_s"):
        raise ValueError(f"monitor needs reset(), push(row, t) and alarm_time_s, got {type(monitor).__name__}")
    return monitor.push, getattr(monitor, "on_alarm", None)


def _closed_loop(plant: Plant, controller: Controller, task: Task, n_steps: int, hold_steps: int,
                 stop_on_failure: bool, push_monitor, on_alarm):
    """The loop: the plant's log rows and monitored rows, the (outcome, failure time, reason) and
    the metadata the run adds (what happened after a failure when it went on)."""
    rows: list[Mapping[str, Any]] = []
    monitored: list[np.ndarray] = []
    alarmed = False
    outcome, failure_time, reason = task.nominal_outcome, None, None
    extra: dict[str, Any] = {} if stop_on_failure else {"continued_after_failure": True}
    command = None
    # The loop runs thousands of times for a few tens of microseconds of work each: the bound
    # methods and the step are looked up once, here.
    dt = plant.control_dt
    act, observe, reference, step = controller.act, plant.observe, task.reference, plant.step
    numerics_ok, log_row, plant_monitored, check_failure = (
        plant.numerics_ok, plant.log_row, plant.monitored, task.failure)
    for k in range(n_steps):
        t = k * dt
        t_next = (k + 1) * dt
        try:
            if k % hold_steps == 0:
                command = act(observe(), reference(t), t)
                if not _all_finite(command):
                    raise NumericalDivergence(f"controller returned a non-finite command at t={t:.3f} s")
            step(command)
        except (NumericalDivergence, FloatingPointError) as error:
            divergence = str(error) or type(error).__name__
        else:
            divergence = None if numerics_ok() else "plant numerics failed (NaN or simulator warning)"
        if divergence is not None:
            if failure_time is None:
                outcome, failure_time, reason = DIVERGED, t_next, divergence
            else:  # after a failure the run went on (stop_on_failure False): the outcome stands
                extra.update(diverged_after_failure_s=t_next, divergence_after_failure=divergence)
            break
        rows.append(log_row())
        monitored.append(signal_row := _as_signal_row(plant_monitored()))
        if push_monitor is not None and push_monitor(signal_row, t_next) and not alarmed:
            alarmed = True
            if on_alarm is not None:
                on_alarm(controller, task, plant, t_next)
        failure = check_failure(plant, t_next)
        if failure is not None and failure_time is None:
            outcome, failure_time, reason = failure, t_next, failure
            if stop_on_failure:
                break
    return rows, monitored, (outcome, failure_time, reason), extra


def _record(plant: Plant, task: Task, indicator: IndicatorSettings, rows: list[Mapping[str, Any]],
            monitored: list[np.ndarray], ending: tuple, extra: dict[str, Any], *, seed: int, duration_s: float,
            started: float, metadata: Mapping[str, Any] | None, monitor: EpisodeMonitor | None) -> EpisodeRecord:
    """The record of the loop's rows: the log's columns, the monitored signal and its AC1, the
    caller's metadata with the monitor's alarm time and what the loop added (`extra`)."""
    outcome, failure_time, reason = ending
    n = len(rows)
    time = plant.control_dt * np.arange(1, n + 1)
    log = {name: np.asarray([row[name] for row in rows]) for name in (rows[0] if rows else {})}
    signal = np.vstack(monitored) if monitored else np.empty((0, len(indicator.channels)))
    if signal.shape[1] != len(indicator.channels):
        raise ValueError(
            f"plant monitors {signal.shape[1]} channels but the indicator names {len(indicator.channels)}")
    ac1 = _indicator(signal, indicator)
    return EpisodeRecord(
        outcome=outcome,
        nominal_outcome=task.nominal_outcome,
        failure_time_s=failure_time,
        failure_reason=reason,
        time=time,
        log=log,
        monitored=signal,
        ac1=ac1,
        indicator=indicator,
        seed=int(seed),
        duration_s=float(duration_s),
        wall_time_s=_time.perf_counter() - started,
        metadata={**_metadata(metadata, monitor), **extra},
    )


def _metadata(metadata: Mapping[str, Any] | None, monitor: EpisodeMonitor | None) -> dict[str, Any]:
    """The record's metadata: the caller's, and with a monitor its ``alarm_time_s``."""
    out = dict(metadata or {})
    if monitor is not None:
        out["alarm_time_s"] = monitor.alarm_time_s
    return out


def _all_finite(command: Any) -> bool:
    """``np.all(np.isfinite(command))``, cheaper for the float and small float array a controller returns.

    A sum of floats is finite only if every term is, so a finite sum settles it; anything else
    (a NaN or inf, an overflowing sum, another type) gets numpy's answer.
    """
    if type(command) is float:
        return math.isfinite(command)
    if type(command) is np.ndarray and command.dtype == np.float64 and command.ndim == 1:
        if math.isfinite(sum(command.tolist())):
            return True
    return bool(np.all(np.isfinite(command)))


def _as_signal_row(value: Any) -> np.ndarray:
    """``np.atleast_1d(np.asarray(value, dtype=float))``: a 1-D float array is returned as it is,
    as those two calls would, without their cost (about a microsecond a step)."""
    if type(value) is np.ndarray and value.ndim == 1 and value.dtype == np.float64:
        return value
    return np.atleast_1d(np.asarray(value, dtype=float))


def _indicator(signal: np.ndarray, settings: IndicatorSettings) -> np.ndarray:
    """AC1 of the monitored signal; all-NaN where the run is too short for one window."""
    needed = settings.detrend_window - 1 + settings.window
    if signal.shape[0] < needed:
        return np.full(signal.shape, np.nan)
    return indicators.resilience_indicator(
        signal, settings.detrend_window, settings.window, estimator=settings.estimator)
