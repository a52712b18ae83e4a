"""One flight of the vibration study and what a sweep worker runs (`run_vibration_spec`):
no pandas, no matplotlib."""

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
        flight.task = QuadrotorTask(LemniscateOfGerono(
            amplitude_m=FLIGHT_LEMNISCATE_AMPLITUDE_M, speed_m_s=FLIGHT_LEMNISCATE_SPEED_M_S,
            speed_reading=flight.config.speed_reading))
    return flight


def fly_vibration(condition: VibrationCondition, seed: int) -> tuple[EpisodeRecord, Flight]:
    """Fly one flight of the study; its record's metadata carries the vibration conditions."""
    flight = build_vibration_flight(condition)
    record = fly_built(flight, seed)
    record.metadata.update(condition.describe())
    if condition.trajectory == "lemniscate_flight":
        record.metadata["trajectory"] = condition.trajectory
        record.metadata["reference"] = flight.task.trajectory.describe()
    return record, flight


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
    condition = condition_from_spec(spec)
    record, _ = fly_vibration(condition, spec.seed)
    return vibration_summary(record)
