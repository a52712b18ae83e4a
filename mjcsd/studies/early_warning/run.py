"""Fly one run of the early-warning study and reduce it to its summary and its score series.

`fly_quad` flies a `QuadWarningFlight` through the compiled loop (`mjcsd.flight.fly_compiled`),
with the in-loop monitor and safe mode where the run has them; `quad_scores` computes every score
series of the flight from its log (`mjcsd.studies.early_warning.scores`); `run_quad_spec` is the
picklable sweep entry.  The stored time series (float32, one row per control step) is what the
analysis reads: thresholds, alarms, lead times and ROC curves all come from it, so that the
threshold can move without flying again.

Imports no pandas at module level and no matplotlib (tests/test_worker_imports.py).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mjcsd.episode import EpisodeRecord
from mjcsd.studies.early_warning import scores
from mjcsd.studies.early_warning.config import (CARTPOLE_DETREND, CARTPOLE_RATE_HZ, CARTPOLE_WINDOW, QUAD_DETREND,
                                                QUAD_RATE_HZ, QUAD_WINDOW, SPEC_KEY_CARTPOLE, SPEC_KEY_QUAD,
                                                CartPoleWarningEpisode, MonitorSpec, QuadWarningFlight,
                                                cartpole_episode_from_spec, quad_flight_from_spec)
from mjcsd.studies.quadrotor.config import LOSS_OF_CONTROL
from mjcsd.sweep import RunResult, RunSpec
from mjcsd.parameters.quadrotor import RotorLimits


def alarm_rule(monitor: MonitorSpec):
    from mjcsd import indicators

    return indicators.AlarmRule(threshold=float(monitor.threshold), consecutive=int(monitor.consecutive),
                                channel=monitor.channel)


def fly_quad(flight: QuadWarningFlight, seed: int) -> EpisodeRecord:
    """Fly one flight; the record's metadata carries the run's conditions (`describe`), the
    fault's start and, for a monitored flight, the in-loop alarm (``alarm_time_s``, ``alarm_index``)."""
    from mjcsd.flight import fly_compiled

    options: dict[str, Any] = {}
    if flight.monitor is not None:
        from mjcsd.flight.monitor import FlightMonitor, SafeMode

        options["monitor"] = FlightMonitor(rule=alarm_rule(flight.monitor),
                                           detrend_window=flight.monitor.detrend_window, window=flight.monitor.window)
        if flight.safe_speed_fraction is not None:
            options["safe_mode"] = SafeMode(speed_fraction=float(flight.safe_speed_fraction),
                                            transition_s=float(flight.safe_transition_s))
    record = fly_compiled(flight.flight_config(seed), seed, **options)
    record.metadata.update(flight.describe())
    record.metadata["fault_start_s"] = flight.fault_start_s(seed)
    if flight.monitor is not None:  # the video panel draws it (mjcsd.render)
        record.metadata["alarm_threshold"] = float(flight.monitor.threshold)
    return record


def quad_scores(record: EpisodeRecord, flight: QuadWarningFlight) -> dict[str, np.ndarray]:
    """Every score series of the flight (`scores.score_columns`) plus ``time`` and the damaged
    rotor's lambda as flown (``effectiveness``)."""
    n = len(record.time)
    commands = record.log["rotor_commands"]  # the compiled loop always logs them
    limits = RotorLimits()
    saturation = scores.saturation_fraction(commands, limits.omega_min, float(flight.omega_max),
                                            max(1, int(round(scores.SATURATION_WINDOW_S * QUAD_RATE_HZ))))
    error = np.asarray(record.log.get("position_error_m", np.full(n, np.nan)), dtype=float)
    columns = scores.score_columns(record.monitored, record.ac1, detrend_window=QUAD_DETREND, window=QUAD_WINDOW,
                                   rate_hz=QUAD_RATE_HZ, damaged=flight.damaged_rotor - 1,
                                   saturation=saturation, error=error)
    return {"time": np.asarray(record.time, dtype=float),
            "effectiveness": flight.effectiveness_at(record.time, record.seed), **columns}


def quad_summary(record: EpisodeRecord, flight: QuadWarningFlight) -> dict[str, Any]:
    """The run's flat summary: outcome, loss time, fault start, the in-loop alarm and, for a
    monitored flight, the alarm the same rule gives offline on the record's batch AC1 (equal by
    the kernel's contract; the analysis counts any difference)."""
    from mjcsd.studies.quadrotor.run import flight_summary

    summary = flight_summary(record)
    for name in ("reference", "controller"):
        summary.pop(name, None)
    summary["loc"] = record.outcome == LOSS_OF_CONTROL
    summary["loc_time_s"] = record.failure_time_s if summary["loc"] else None
    summary["alarm_time_s"] = record.metadata.get("alarm_time_s")
    summary["alarm_index"] = record.metadata.get("alarm_index")
    if flight.monitor is not None:
        index = alarm_rule(flight.monitor).first_alarm(record.ac1) if len(record.time) else None
        summary["offline_alarm_index"] = None if index is None else int(index)
        summary["threshold"] = float(flight.monitor.threshold)
        summary["consecutive"] = int(flight.monitor.consecutive)
        summary["monitor_channel"] = str(flight.monitor.channel)
    return summary


def _frame(columns: dict[str, np.ndarray]):
    import pandas as pd  # here: a worker that keeps no time series never needs it

    return pd.DataFrame({name: (values if name == "time" else np.asarray(values, dtype=np.float32))
                         for name, values in columns.items()})


def run_quad_spec(spec: RunSpec) -> RunResult:
    """Fly one sweep run (module level, so process pools and Dask can pickle it)."""
    flight = quad_flight_from_spec(spec)
    record = fly_quad(flight, spec.seed)
    summary = quad_summary(record, flight)
    if flight.monitor is not None:  # the safe-mode comparison needs outcomes and alarms only
        return RunResult(summary=summary)
    return RunResult(summary=summary, timeseries=_frame(quad_scores(record, flight)))



# ---------------------------------------------------------------------------------------------
# Cart-pole

def _cartpole_action(name: str | None):
    if name is None:
        return None
    from mjcsd.control.cartpole_safe_mode import FIRM_WEIGHTS, GENTLE_WEIGHTS, SwitchNMPCConfig

    return SwitchNMPCConfig({"firm": FIRM_WEIGHTS, "gentle": GENTLE_WEIGHTS}[name], name=name)


def run_cartpole(episode: CartPoleWarningEpisode, seed: int) -> EpisodeRecord:
    """One episode under the NMPC (nominal model) with the episode's drift, and, where it has one,
    the in-loop monitor (`mjcsd.monitoring.EpisodeAlarm`) with its action."""
    from mjcsd.control.nmpc import CartPoleNMPC
    from mjcsd.episode import run_episode
    from mjcsd.parameters.cartpole import CONTROL_HOLD_STEPS, CartPoleParameters, CartPoleSensing
    from mjcsd.systems.cartpole import CARTPOLE_INDICATOR, CartPolePlant, CartPoleTask

    monitor = None
    if episode.monitor is not None:
        from mjcsd.monitoring import EpisodeAlarm

        monitor = EpisodeAlarm(alarm_rule(episode.monitor), CARTPOLE_INDICATOR,
                               action=_cartpole_action(episode.safe_action), keep_trace=False)
    plant = CartPolePlant(CartPoleParameters(), CartPoleSensing(), drift=episode.parameter_drift())
    record = run_episode(plant, CartPoleNMPC(), CartPoleTask(), duration_s=episode.duration_s, seed=seed,
                         indicator=CARTPOLE_INDICATOR, hold_steps=CONTROL_HOLD_STEPS, monitor=monitor)
    record.metadata.update(episode.describe())
    record.metadata["fault_start_s"] = episode.fault_start_s()
    if monitor is not None:
        record.metadata["alarm_index"] = monitor.alarm_index
        record.metadata["alarm_threshold"] = float(episode.monitor.threshold)
    return record


def cartpole_scores(record: EpisodeRecord, episode: CartPoleWarningEpisode) -> dict[str, np.ndarray]:
    """Every score series of the episode (`scores.score_columns`, one channel: u_act; the error
    is |theta| [rad]; no saturation: the paper's NMPC has no force bound), ``time`` and the
    drifting parameter's value (``effectiveness`` column: the fault as it happened)."""
    n = len(record.time)
    theta = np.abs(record.log["z_true"][:, 2]) if n else np.empty(0)
    columns = scores.score_columns(record.monitored, record.ac1, detrend_window=CARTPOLE_DETREND,
                                   window=CARTPOLE_WINDOW, rate_hz=CARTPOLE_RATE_HZ, damaged=None,
                                   saturation=np.full(n, np.nan), error=theta)
    drift = record.log.get("drift_value")
    level = np.asarray(drift, dtype=float) if drift is not None else np.full(n, np.nan)
    return {"time": np.asarray(record.time, dtype=float), "effectiveness": level, **columns}


def cartpole_summary(record: EpisodeRecord, episode: CartPoleWarningEpisode) -> dict[str, Any]:
    from mjcsd.systems.cartpole import ESCAPED

    summary = record.summary()
    summary["loc"] = record.outcome == ESCAPED
    summary["loc_time_s"] = record.failure_time_s if summary["loc"] else None
    summary["alarm_time_s"] = record.metadata.get("alarm_time_s")
    summary["alarm_index"] = record.metadata.get("alarm_index")
    summary["rotor"] = None
    if episode.monitor is not None:
        index = alarm_rule(episode.monitor).first_alarm(record.ac1) if len(record.time) else None
        summary["offline_alarm_index"] = None if index is None else int(index)
        summary["threshold"] = float(episode.monitor.threshold)
        summary["consecutive"] = int(episode.monitor.consecutive)
        summary["monitor_channel"] = str(episode.monitor.channel)
    return summary


def run_cartpole_spec(spec: RunSpec) -> RunResult:
    episode = cartpole_episode_from_spec(spec)
    record = run_cartpole(episode, spec.seed)
    summary = cartpole_summary(record, episode)
    if episode.monitor is not None:
        return RunResult(summary=summary)
    return RunResult(summary=summary, timeseries=_frame(cartpole_scores(record, episode)))


def run_spec(spec: RunSpec) -> RunResult:
    """The study's sweep entry: a quadrotor flight or a cart-pole episode, by the spec's parameters."""
    if SPEC_KEY_QUAD in spec.params:
        return run_quad_spec(spec)
    if SPEC_KEY_CARTPOLE in spec.params:
        return run_cartpole_spec(spec)
    raise ValueError(f"spec {spec.condition!r} is not a run of the early-warning study")
