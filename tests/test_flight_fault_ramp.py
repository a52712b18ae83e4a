"""The growing fault: `FlightConfig.fault_ramp_s` (the LOE ramps linearly from 0 at
`fault_start_s` to `loss_of_effectiveness` at `fault_start_s + fault_ramp_s`)."""

from __future__ import annotations

import math

import pytest

from mjcsd.studies.quadrotor import FlightConfig
from mjcsd.studies.quadrotor.config import _config_from_params, _flight_params


@pytest.mark.parametrize("ramp", [-0.1, math.nan, math.inf])
def test_fault_ramp_refuses_bad_values(ramp):
    with pytest.raises(ValueError, match="fault_ramp_s"):
        FlightConfig(fault_ramp_s=ramp)


def test_fault_ramp_codec_round_trip_and_old_stores():
    ramped = FlightConfig(trajectory="lemniscate", loss_of_effectiveness=0.8, fault_start_s=2.0, fault_ramp_s=3.0)
    assert _config_from_params(_flight_params(ramped)) == ramped
    assert ramped.describe()["fault_ramp_s"] == 3.0
    # The default is left out of the parameters, so a store written before the field resumes.
    step = FlightConfig(trajectory="lemniscate", loss_of_effectiveness=0.8)
    assert "fault_ramp_s" not in _flight_params(step)
    assert _config_from_params(_flight_params(step)) == step
