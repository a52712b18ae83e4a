"""A flight's plant options (blade imbalance, gyro filter, physics rate) are fields of its
`FlightConfig`: the plant `build_flight` makes and the compiled loop read them, and the sweep's
parameters carry them through JSON and back."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mjcsd.studies.quadrotor.config import _config_from_params, _flight_params
from mjcsd.studies.quadrotor.run import build_flight
from mjcsd.tasks.quadrotor import FlightConfig
from mjcsd.systems.quadrotor import BladeImbalance, GyroFilter

OPTIONS = [
    {},
    {"vibration": BladeImbalance(rotor=2, imbalance_mass_kg=3e-5)},
    {"gyro_filter": GyroFilter(cutoff_hz=80.0)},
    {"physics_rate_hz": 1000.0},
    {"vibration": BladeImbalance(), "gyro_filter": GyroFilter(), "physics_rate_hz": 4000.0},
]


@pytest.mark.parametrize("options", OPTIONS)
def test_plant_is_built_with_the_config_options(options):
    config = FlightConfig(trajectory="hover", loss_of_effectiveness=0.2, duration_s=0.1, **options)
    plant = build_flight(config).plant
    assert plant.vibration == options.get("vibration")
    assert plant.gyro_filter == options.get("gyro_filter")
    default_rate = 4000.0 if options.get("vibration") or options.get("gyro_filter") else 250.0
    assert plant.physics_rate_hz == options.get("physics_rate_hz", default_rate)


@pytest.mark.parametrize("options", OPTIONS)
def test_sweep_parameters_round_trip_through_json(options):
    config = FlightConfig(trajectory="lemniscate", loss_of_effectiveness=0.5, **options)
    params = json.loads(json.dumps(_flight_params(config)))
    assert _config_from_params(params) == config
    for name in ("vibration", "gyro_filter", "physics_rate_hz"):  # defaults stay out: old stores resume
        assert (name in params) == (name in options)


def test_bad_options_are_refused():
    with pytest.raises(ValueError, match="vibration"):
        FlightConfig(vibration="strong")
    with pytest.raises(ValueError, match="gyro_filter"):
        FlightConfig(gyro_filter=100.0)
    with pytest.raises(ValueError, match="physics_rate_hz"):
        FlightConfig(physics_rate_hz=-1.0)


def test_compiled_loop_reads_the_config_options():
    pytest.importorskip("numba")
    from mjcsd.flight import fly_compiled

    imbalance = BladeImbalance(imbalance_mass_kg=4e-5)
    plain = FlightConfig(trajectory="hover", loss_of_effectiveness=0.2, duration_s=0.3)
    import dataclasses

    shaken = dataclasses.replace(plain, vibration=imbalance, gyro_filter=GyroFilter(), physics_rate_hz=2000.0)
    from_config = fly_compiled(shaken, 5)
    from_arguments = fly_compiled(plain, 5, chain=GyroFilter(), damage=imbalance, physics_rate_hz=2000.0)
    assert np.array_equal(from_config.time, from_arguments.time)
    assert np.array_equal(from_config.monitored, from_arguments.monitored, equal_nan=True)
    assert not np.array_equal(from_config.monitored, fly_compiled(plain, 5).monitored, equal_nan=True)
