"""The one config <-> RunSpec codec (`mjcsd.sweep.spec_params` / `from_spec_params`): a round trip
through JSON gives the same dataclass back, for every study's conditions."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from mjcsd.sweep import from_spec_params, spec_params


@dataclasses.dataclass(frozen=True)
class Inner:
    mass: float = 1.0
    name: str = "a"


@dataclasses.dataclass(frozen=True)
class Outer:
    gain: float = 0.5
    inner: Inner | None = None
    other: Inner = Inner()
    flag: bool = True


def _through_json(params):
    return json.loads(json.dumps(params))


def test_round_trip_of_random_nested_dataclasses():
    rng = np.random.default_rng(11)
    for _ in range(100):
        inner = None if rng.random() < 0.3 else Inner(float(rng.normal()), str(rng.integers(100)))
        outer = Outer(gain=float(rng.normal()), inner=inner, other=Inner(float(rng.random())), flag=bool(rng.random() < 0.5))
        params = _through_json(spec_params(outer))
        assert from_spec_params(Outer, params) == outer
        omitted = _through_json(spec_params(outer, omit_defaults=("inner", "flag")))
        assert ("inner" in omitted) == (inner is not None) and ("flag" in omitted) == (not outer.flag)
        assert from_spec_params(Outer, omitted) == outer


def test_bad_use_is_refused():
    with pytest.raises(ValueError, match="dataclass instance"):
        spec_params(Outer)
    with pytest.raises(ValueError, match="no field 'speed'"):
        spec_params(Outer(), omit_defaults=("speed",))
    with pytest.raises(ValueError, match="no field 'speed'"):
        from_spec_params(Outer, {"speed": 1.0})


def test_every_study_condition_round_trips():
    from mjcsd.studies.quadrotor.config import FlightConfig, _config_from_params, _flight_params
    from mjcsd.studies.real_craft.config import RealCraftCondition, condition_from_spec, condition_params, study_specs
    from mjcsd.studies.vibration.config import VibrationCondition, vibration_specs
    from mjcsd.studies.vibration.config import condition_from_spec as vibration_condition
    from mjcsd.systems.quadrotor import BladeImbalance, GyroFilter

    for config in (FlightConfig(), FlightConfig(trajectory="spiral", loss_of_effectiveness=0.5, esc_telemetry=False),
                   FlightConfig(vibration=BladeImbalance(rotor=1), gyro_filter=GyroFilter(90.0), physics_rate_hz=2000.0)):
        assert _config_from_params(_through_json(_flight_params(config))) == config
    for spec in vibration_specs(["hover"], [0.0, 0.2], [0.0, 1.0], [False, True], [0, 1],
                                base=VibrationCondition(duration_s=1.0)):
        assert _through_json(spec_params(vibration_condition(spec))) == spec.params["vibration_flight"]
    for spec in study_specs([RealCraftCondition(), RealCraftCondition(task="lemniscate_flight"),
                             RealCraftCondition(airframe="tudelft-3inch")], [0, 1]):
        assert _through_json(condition_params(condition_from_spec(spec))) == spec.params["real_craft_flight"]
