"""One quadrotor flight: the task (the paper's loss-of-control criteria), building and flying a
`FlightConfig`, its summary, and `run_flight_spec`, what a sweep worker runs.

Free of pandas (imported only where a run's time series is made) and of matplotlib.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Mapping

import numpy as np

from mjcsd.control.indi import CascadedINDI
from mjcsd.episode import EpisodeRecord, run_episode
from mjcsd.studies.quadrotor.config import TIMESERIES_COLUMNS, _config_from_params
from mjcsd.sweep import RunResult, RunSpec
from mjcsd.systems.quadrotor import QuadrotorPlant
from mjcsd.parameters.quadrotor import QuadrotorParameters, QuadrotorSensing
# The task, re-exported for the study's callers (each name lives in mjcsd.tasks.quadrotor).
from mjcsd.tasks.quadrotor import (LOSS_OF_CONTROL, ROTOR_CHANNELS, ROTOR_INDICATOR, FlightConfig,  # noqa: F401
                                   QuadrotorTask, position_error)

@dataclasses.dataclass
class Flight:
    """The pieces of one flight, built but not flown."""

    config: FlightConfig
    plant: QuadrotorPlant
    controller: CascadedINDI
    task: QuadrotorTask


def build_flight(config: FlightConfig, parameters: QuadrotorParameters | None = None) -> Flight:
    """The plant (with its fault), the INDI controller and the task for one flight.

    The controller is built with the nominal (healthy) parameters: INDI is not told of the
    fault, which it meets through its sensor-based increments (Section III-B-1).
    """
    parameters = parameters or QuadrotorParameters()
    limits = config.rotor_limits(parameters)
    telemetry = {} if config.esc_telemetry else {"rotor_speed_noise": None}
    plant = QuadrotorPlant(
        parameters,
        sensing=QuadrotorSensing(),
        rotor_limits=limits,
        loss_of_effectiveness=config.effectiveness_per_rotor(),
        fault_start_s=config.fault_start_s,
        fault_ramp_s=config.fault_ramp_s,
        vibration=config.vibration,
        gyro_filter=config.gyro_filter,
        physics_rate_hz=config.physics_rate_hz,
        **telemetry,
    )
    controller = CascadedINDI(parameters, limits, config.indi_config(), plant.control_dt)
    return Flight(config, plant, controller, QuadrotorTask(config.make_trajectory()))


def fly(config: FlightConfig, seed: int, parameters: QuadrotorParameters | None = None) -> EpisodeRecord:
    """Fly one flight and return its record, with the reference and the tracking error added.

    `record.log` gains ``reference_position_ned`` (n, 3) [m] and ``position_error_m`` (n,) at
    the record's times, and `record.metadata` the flight's conditions (`FlightConfig.describe`)
    and which loss-of-control limit fired (``loc_criterion``).

    Flown by the compiled loop (`mjcsd.flight.fly_compiled`: physics, sensing, INDI and logging
    in one numba kernel), which gives the record of the Python path
    ``fly_built(build_flight(config, parameters), seed)`` (tests/test_flight_kernel.py); where
    numba is missing, by that Python path.
    """
    from mjcsd.flight import compiled_loop_unavailable, fly_compiled

    if compiled_loop_unavailable():
        return fly_built(build_flight(config, parameters), seed)
    return fly_compiled(config, seed, parameters=parameters)


def fly_built(flight: Flight, seed: int) -> EpisodeRecord:
    """`fly` for a flight already built (its plant's `model` is then at hand for rendering)."""
    config = flight.config
    flight.task.clear_log()
    start = flight.task.reference(0.0)
    record = run_episode(
        flight.plant, flight.controller, flight.task,
        duration_s=config.duration_s, seed=seed, indicator=ROTOR_INDICATOR,
        reset_options={"position": np.asarray(start.position, dtype=float), "yaw": float(start.yaw)},
        metadata=config.describe(),
    )
    n = len(record.time)
    if n == 0:  # diverged in its first step: give every logged quantity its shape, with no rows
        record.log = {name: np.empty((0, *np.shape(value))) for name, value in flight.plant.log_row().items()}
    # `failure` ran once after every logged step, so its log lines up with the record's rows.
    record.log["reference_position_ned"] = np.asarray(flight.task.reference_log[:n], dtype=float).reshape(n, 3)
    record.log["position_error_m"] = np.asarray(flight.task.error_log[:n], dtype=float)
    record.metadata["loc_criterion"] = flight.task.last_criterion if record.outcome == LOSS_OF_CONTROL else None
    record.metadata["controller"] = flight.controller.describe()
    return record


def flight_summary(record: EpisodeRecord) -> dict[str, Any]:
    """A flat, JSON-ready summary of one flight.

    Keys include ``outcome``, ``loc_time_s`` (time of the loss of control, else None),
    ``median_ac1_rotor1..4``, ``rms_position_error_m`` and ``max_position_error_m`` (over the
    logged flight, up to its end or its failure), ``loe``, ``lambda``, ``rotor``, ``seed``,
    ``max_yaw_rate_rad_s`` and ``real_time_factor`` (simulated / wall-clock time).
    """
    summary = record.summary()
    summary.pop("controller", None)
    error = record.log.get("position_error_m", np.empty(0))
    summary["loc_time_s"] = record.failure_time_s if record.outcome == LOSS_OF_CONTROL else None
    summary["rms_position_error_m"] = float(np.sqrt(np.mean(error**2))) if len(error) else math.nan
    summary["max_position_error_m"] = float(np.max(error)) if len(error) else math.nan
    rates = record.log.get("body_rates")
    summary["max_yaw_rate_rad_s"] = float(np.max(np.abs(rates[:, 2]))) if rates is not None and len(rates) else math.nan
    euler = record.log.get("euler")
    if euler is not None and len(euler):
        # Tilt of the body z axis from the vertical: cos(tilt) = cos(roll) cos(pitch).
        cos_tilt = np.clip(np.cos(euler[:, 0]) * np.cos(euler[:, 1]), -1.0, 1.0)
        summary["max_tilt_deg"] = float(np.degrees(np.arccos(np.min(cos_tilt))))
    commands = record.log.get("rotor_commands")
    if commands is not None and len(commands):
        # The plant clips commands to the limit, so "at the limit" is an exact comparison.
        at_limit = commands[:, int(summary["rotor"]) - 1] >= summary["omega_max"]
        summary["damaged_rotor_saturated_fraction"] = float(np.mean(at_limit))
    summary["real_time_factor"] = (summary["simulated_s"] / record.wall_time_s
                                   if record.wall_time_s > 0 else math.nan)
    return summary


def json_summary(record: EpisodeRecord) -> dict[str, Any]:
    """`flight_summary` plus ``median_ac1`` as a per-rotor mapping and the controller's settings."""
    summary = flight_summary(record)
    summary["median_ac1"] = record.median_ac1()
    summary["controller"] = record.metadata.get("controller")
    return summary


def _json_safe(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Mapping):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, np.generic):
        return _json_safe(value.item())
    return value


def run_flight_spec(spec: RunSpec) -> RunResult:
    """Fly one sweep run (module level, so process pools and Dask can pickle it)."""
    params = spec.params["flight"]
    record = fly(_config_from_params(params), spec.seed)
    summary = flight_summary(record)
    summary["lambda"] = params["effectiveness"]  # the grid's value (1 - LOE can differ in the last bit)
    columns: dict[str, np.ndarray] = {"time": record.time}
    for name in TIMESERIES_COLUMNS:
        for j in range(record.log[name].shape[1]):
            columns[f"{name}_{j}"] = record.log[name][:, j]
    for j, channel in enumerate(ROTOR_CHANNELS):
        columns[f"ac1_{channel}"] = record.ac1[:, j]
    import pandas as pd  # here: a worker that keeps no time series never needs it

    return RunResult(summary, pd.DataFrame(columns))
