"""One flight of the vibration study and what a sweep worker runs (`run_vibration_spec`):
no pandas, no matplotlib.

`fly_condition` flies a condition through the compiled loop (`mjcsd.flight.fly_compiled`, the
blade imbalance, the gyro filter and the 4 kHz physics in one numba kernel); `fly_vibration`
flies it through the Python path (plant, INDI class, task and `run_episode`), the reference the
compiled loop is checked against (tests/test_flight_kernel.py, tests/test_vibration_study.py)
and the fallback where numba is missing."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mjcsd.episode import EpisodeRecord
from mjcsd.studies.quadrotor.run import Flight, QuadrotorTask, build_flight, flight_summary, fly_built
from mjcsd.studies.vibration.config import (FLIGHT_LEMNISCATE_AMPLITUDE_M, FLIGHT_LEMNISCATE_SPEED_M_S, condition_from_spec,
                                            VIBRATION_BAND_HZ, VibrationCondition)
from mjcsd.sweep import RunSpec
from mjcsd.parameters.quadrotor import CONTROL_RATE_HZ
from mjcsd.trajectories import LemniscateOfGerono

def build_vibration_flight(condition: VibrationCondition) -> Flight:
    """`build_flight` for the condition's `FlightConfig` (which carries the blade imbalance, the
    gyro filter and the physics rate), with, for "lemniscate_flight", the Section IV task."""
    flight = build_flight(condition.flight_config())
    if condition.trajectory == "lemniscate_flight":
        flight.task = QuadrotorTask(_section_iv_lemniscate(flight.config.speed_reading))
    return flight


def fly_vibration(condition: VibrationCondition, seed: int) -> tuple[EpisodeRecord, Flight]:
    """Fly one flight of the study through the Python path; its record's metadata carries the
    vibration conditions."""
    flight = build_vibration_flight(condition)
    record = fly_built(flight, seed)
    _add_condition(record, condition, flight.task.trajectory)
    return record, flight


def fly_condition(condition: VibrationCondition, seed: int) -> EpisodeRecord:
    """`fly_vibration`'s record, flown by the compiled loop (equal to it: tests/test_flight_kernel.py
    and tests/test_vibration_study.py); by the Python path where numba is missing."""
    from mjcsd.flight import compiled_loop_unavailable, fly_compiled

    if compiled_loop_unavailable():
        return fly_vibration(condition, seed)[0]
    config = condition.flight_config()  # carries the imbalance, the gyro filter and the physics rate
    trajectory = _section_iv_lemniscate(config.speed_reading) if condition.trajectory == "lemniscate_flight" else None
    record = fly_compiled(config, seed, trajectory=trajectory)
    _add_condition(record, condition, trajectory)
    return record


def _section_iv_lemniscate(speed_reading: str) -> LemniscateOfGerono:
    return LemniscateOfGerono(amplitude_m=FLIGHT_LEMNISCATE_AMPLITUDE_M, speed_m_s=FLIGHT_LEMNISCATE_SPEED_M_S,
                              speed_reading=speed_reading)


def _add_condition(record: EpisodeRecord, condition: VibrationCondition, trajectory) -> None:
    record.metadata.update(condition.describe())
    if condition.trajectory == "lemniscate_flight":
        record.metadata["trajectory"] = condition.trajectory
        record.metadata["reference"] = trajectory.describe()


def band_rms(signal: np.ndarray, sample_rate_hz: float, low_hz: float) -> float:
    """RMS [signal units] of the part of `signal` (samples, channels) above `low_hz`, summed over
    channels: by Parseval, from the one-sided periodogram of the mean-removed signal."""
    values = np.asarray(signal, dtype=float)
    values = values.reshape(len(values), -1)
    n = len(values)
    if n < 4 or not np.all(np.isfinite(values)):
        return math.nan
    spectrum = np.fft.rfft(values - values.mean(axis=0), axis=0)
    frequencies = np.fft.rfftfreq(n, d=1.0 / sample_rate_hz)
    weights = np.full(len(frequencies), 2.0)
    weights[0] = 1.0
    if n % 2 == 0:
        weights[-1] = 1.0  # the Nyquist bin appears once
    band = frequencies > low_hz
    power = np.sum(weights[band, None] * np.abs(spectrum[band]) ** 2) / n**2
    return float(math.sqrt(power))


def vibration_summary(record: EpisodeRecord) -> dict[str, Any]:
    """`flight_summary` plus the spread of each rotor's measured speed (``rotor_speed_std_rotorN``
    [rad/s]), its RMS above `VIBRATION_BAND_HZ` (``rotor_speed_rms_above_band_rotorN`` [rad/s]) and
    the true body rates' RMS there (``body_rate_rms_above_band`` [rad/s]): sampled at the control
    rate, that band is where the rotor line has aliased."""
    summary = flight_summary(record)
    summary.pop("reference", None)
    speeds = record.monitored
    for j in range(speeds.shape[1]):
        column = speeds[:, j]
        column = column[np.isfinite(column)]
        summary[f"rotor_speed_std_rotor{j + 1}"] = float(np.std(column)) if len(column) > 1 else math.nan
    for j in range(speeds.shape[1]):
        finite = speeds[np.all(np.isfinite(speeds), axis=1)]
        summary[f"rotor_speed_rms_above_band_rotor{j + 1}"] = band_rms(finite[:, j], CONTROL_RATE_HZ, VIBRATION_BAND_HZ)
    summary["body_rate_rms_above_band"] = band_rms(record.log["body_rates"], CONTROL_RATE_HZ, VIBRATION_BAND_HZ)
    summary["vibration_band_hz"] = VIBRATION_BAND_HZ
    return summary


def run_vibration_spec(spec: RunSpec) -> dict[str, Any]:
    """Fly one sweep run (module level, so process pools and Dask can pickle it)."""
    return vibration_summary(fly_condition(condition_from_spec(spec), spec.seed))
