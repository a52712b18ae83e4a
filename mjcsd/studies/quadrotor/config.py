"""The quadrotor LOE study's conditions: the paper's constants, `FlightConfig` (one flight's
conditions, plant options included) and its codec to and from the sweep's `RunSpec` parameters.

MuJoCo-free, and free of pandas and matplotlib.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Mapping, Sequence

from mjcsd.sweep import RunSpec, from_spec_params, grid, spec_params
# The task's names, re-exported for the study's callers (written out: each name lives in
# mjcsd.tasks.quadrotor).
from mjcsd.tasks.quadrotor import (AC1_WINDOW, ATTITUDE_LIMIT_DEG, DAMAGED_ROTOR, DEFAULT_DURATION_S,  # noqa: F401
                                   DETREND_WINDOW, LOSS_OF_CONTROL, POSITION_ERROR_LIMIT_M, ROTOR_CHANNELS,
                                   ROTOR_INDICATOR, TRACKED, FlightConfig)

# The hover AC1 claim's reading of the four rotors (the paper's figure 6 does not say which): the
# damaged rotor's median AC1, the largest rotor's, or the four rotors' median.
AC1_SIGNALS = ("damaged", "max", "pooled")

# Section III-B-4 ("Instabilities from system faults"): the lambda grid (LOE 0, 20, 50, 80, 90 %)
# and the number of noisy flights per condition.  The task itself (loss-of-control limits,
# outcomes, the rotor indicator, `FlightConfig`) is `mjcsd.tasks.quadrotor`'s.
EFFECTIVENESS_GRID = (1.0, 0.8, 0.5, 0.2, 0.1)
SEEDS_PER_CONDITION = 100


def rotor_speed_reading(esc_telemetry: Any) -> str:
    """`FlightConfig.esc_telemetry` in words, for the reports (anything but a bool: not recorded)."""
    if isinstance(esc_telemetry, str) or esc_telemetry not in (True, False):  # None, or NaN from a table
        return "rotor-speed measurement not recorded"
    return ("rotor speeds through the DShot ESC telemetry model (not the paper's setting)" if esc_telemetry
            else "rotor speeds measured exactly (the paper's Section III-B-2)")


def _flight_params(config: FlightConfig) -> dict[str, Any]:
    """A condition's JSON-ready parameters: the `FlightConfig` fields (`mjcsd.sweep.spec_params`),
    with lambda (the grid's value) in place of the LOE; the defaults of the options added later
    are left out, so stores made before them still resume.

    ``esc_telemetry`` keeps the encoding it had before its default became False: it is left
    out when True (the old default) and written when False, and `_config_from_params` reads
    its absence as True.  So a store's keys mean what they meant when it was made (a flight
    with telemetry never resumes as an exact one, nor the reverse), and old stores of either
    setting still resume.
    """
    params = spec_params(config, omit_defaults=("fault_ramp_s", *_PLANT_OPTIONS))
    if config.esc_telemetry == _TELEMETRY_WHEN_OMITTED:
        del params["esc_telemetry"]
    params["effectiveness"] = round(config.effectiveness, 12)
    del params["loss_of_effectiveness"]
    return params


_PLANT_OPTIONS = ("vibration", "gyro_filter", "physics_rate_hz")
_TELEMETRY_WHEN_OMITTED = True  # what a store's parameters without "esc_telemetry" meant (the old default)


def _config_from_params(params: Mapping[str, Any]) -> FlightConfig:
    """`_flight_params` read back (`mjcsd.sweep.from_spec_params`)."""
    effectiveness = params["effectiveness"]
    if not (0.0 < effectiveness <= 1.0):
        raise ValueError(f"effectiveness (lambda) must be in (0, 1], got {effectiveness!r}")
    fields = {name: value for name, value in params.items() if name != "effectiveness"}
    fields.setdefault("esc_telemetry", _TELEMETRY_WHEN_OMITTED)
    return dataclasses.replace(from_spec_params(FlightConfig, fields), loss_of_effectiveness=1.0 - effectiveness)


def _condition_name(config: FlightConfig) -> str:
    name = f"{config.trajectory}_lambda{config.effectiveness:.3g}"
    if config.omega_max is not None:
        name += f"_omegamax{config.omega_max:g}"
    if not config.esc_telemetry:
        name += "_exact"
    return name


def loe_specs(trajectories: Sequence[str], effectiveness_values: Sequence[float], seeds: Sequence[int], *,
              base: FlightConfig = FlightConfig(),
              omega_max_values: Sequence[float | None] = (None,)) -> list[RunSpec]:
    """One `RunSpec` per trajectory x lambda (x top rotor speed) x seed, condition-major.

    `base` gives every other setting (rotor, duration, fault start, allocation, ...).  The
    flight's settings sit under the parameter ``flight`` (columns ``flight.<name>`` of the
    sweep's table), apart from the summary's columns.
    """
    conditions = []
    for name in trajectories:
        for effectiveness in effectiveness_values:
            for omega_max in omega_max_values:
                config = dataclasses.replace(
                    base, trajectory=name, loss_of_effectiveness=1.0 - effectiveness,
                    omega_max=base.omega_max if omega_max is None else omega_max)
                params = _flight_params(config)
                params["effectiveness"] = effectiveness
                conditions.append((_condition_name(config), {"flight": params}))
    return grid(conditions, list(seeds))


# What the sweep keeps of a flight's time series (figure 5 and later looks).
TIMESERIES_COLUMNS = ("position_ned", "reference_position_ned", "euler", "rotor_speeds_measured")



# [rad/s]: T/W 1.85 .. 5.5 around the default 2200 (3.97); the yaw-balanced capacity with one
# rotor at lambda, T/W (1 + 3 lambda) / 4, meets the trajectories' peak demand (~1.14) between
# them for lambda = 0.5 .. 0.1 (`RotorLimits.thrust_capacity`).
OMEGA_MAX_STUDY_DEFAULT = (1500.0, 1700.0, 1850.0, 2000.0, 2200.0, 2600.0)
OMEGA_MAX_STUDY_LAMBDAS = (0.5, 0.2, 0.1)


def _video_parameters(config: FlightConfig) -> dict[str, Any]:
    parameters: dict[str, Any] = {"loe": config.loss_of_effectiveness, "rotor": config.damaged_rotor}
    if config.fault_start_s:
        parameters["faultstart"] = config.fault_start_s
    if config.omega_max is not None:
        parameters["omegamax"] = config.omega_max
    if config.allocation is not None:
        parameters["alloc"] = config.allocation
    if config.trajectory == "lemniscate" and config.speed_reading != "peak":
        parameters["speed"] = config.speed_reading
    if config.esc_telemetry:
        parameters["esc"] = 1
    return parameters
