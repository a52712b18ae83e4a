"""The growing fault: `FlightConfig.fault_ramp_s` (the LOE ramps linearly from 0 at
`fault_start_s` to `loss_of_effectiveness` at `fault_start_s + fault_ramp_s`)."""

from __future__ import annotations

import math

import pytest

from mjcsd.tasks.quadrotor import FlightConfig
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


# ---------------------------------------------------------------------------------------------
# The plant and the compiled loop


import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from mjcsd.flight import fly_compiled, kernel  # noqa: E402
from mjcsd.parameters.quadrotor import QuadrotorParameters  # noqa: E402
from mjcsd.studies.quadrotor.run import build_flight, fly_built  # noqa: E402
from mjcsd.systems.quadrotor import BladeImbalance, _rotor_gear, ramped_effectiveness  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_flight_kernel import assert_same_flight  # noqa: E402


def expected_effectiveness(effectiveness: float, start: float, ramp: float, t: float) -> float:
    """The ramp as the issue states it: LOE(t) = LOE * clip((t - start) / ramp, 0, 1)."""
    return 1.0 - (1.0 - effectiveness) * min(max((t - start) / ramp, 0.0), 1.0)


def test_ramped_effectiveness_is_the_linear_ramp_and_the_kernel_its_bits():
    times = np.linspace(-1.0, 8.0, 1001)
    for effectiveness in (0.1, 0.5, 0.8, 1.0):
        python = np.array([ramped_effectiveness(effectiveness, 2.0, 3.0, t) for t in times])
        compiled = np.array([kernel.ramped_effectiveness(effectiveness, 2.0, 3.0, t) for t in times])
        expected = np.array([expected_effectiveness(effectiveness, 2.0, 3.0, t) for t in times])
        np.testing.assert_allclose(python, expected, rtol=0.0, atol=1e-15)
        assert np.array_equal(python, compiled)
        assert python[times <= 2.0].tolist() == [1.0] * int(np.sum(times <= 2.0))
        assert set(python[times >= 5.0].tolist()) == {effectiveness}  # the whole fault, exactly
    assert ramped_effectiveness(0.3, 2.0, 0.0, 1.0) == 0.3  # ramp 0: the step (the caller switches it on)


def test_the_kernels_gears_are_rotor_gear_of_lambda_t():
    parameters = QuadrotorParameters()
    config = FlightConfig(loss_of_effectiveness=0.85, damaged_rotor=2, fault_start_s=1.0, fault_ramp_s=4.0)
    settings = np.zeros(kernel.N_SETTINGS)
    settings[kernel.S_FAULT_START] = config.fault_start_s
    from mjcsd.flight.loop import _fault_settings

    _fault_settings(settings, config, parameters)
    lambdas = config.effectiveness_per_rotor()
    fault = np.array([_rotor_gear(parameters, i, lambdas[i]) for i in range(4)])
    gear_now = np.empty((4, 6))
    for clock in np.linspace(0.0, 6.0, 97):
        kernel.ramp_gears(settings, clock, fault, gear_now)
        lam = expected_effectiveness(config.effectiveness, 1.0, 4.0, clock)
        expected = np.array([_rotor_gear(parameters, i, lam if i == 1 else 1.0) for i in range(4)])
        np.testing.assert_allclose(gear_now, expected, rtol=1e-15, atol=0.0)
        # and to the bit the plant's own gears of its lambda(t)
        exact = np.array([_rotor_gear(parameters, i, ramped_effectiveness(lambdas[i], 1.0, 4.0, clock))
                          for i in range(4)])
        assert np.array_equal(gear_now, exact)


def test_the_plant_follows_the_ramp_step_by_step():
    config = FlightConfig(trajectory="hover", loss_of_effectiveness=0.6, fault_start_s=0.1, fault_ramp_s=0.2,
                          duration_s=1.0)
    plant = build_flight(config).plant
    plant.reset(np.random.default_rng(0), position=(0.0, 0.0, -2.0))
    hover = np.full(4, plant.parameters.hover_rotor_speed())
    for k in range(100):
        t = k * plant.control_dt
        plant.step(hover)
        # the gear set at the period's start is lambda there (the clock then is the running sum)
        lam = plant.active_loss_of_effectiveness[2]
        assert lam == pytest.approx(expected_effectiveness(0.4, 0.1, 0.2, t) if t >= 0.1 - 1e-9 else 1.0, abs=1e-12)
        thrust_gear = plant.model.actuator_gear[plant._thrust_ids[2], 2]
        assert thrust_gear == lam * plant.parameters.thrust_coefficient


@pytest.mark.parametrize("options", [
    dict(trajectory="lemniscate", loss_of_effectiveness=0.9, fault_start_s=0.5, fault_ramp_s=1.0, duration_s=2.0),
    dict(trajectory="hover", loss_of_effectiveness=0.8, fault_start_s=0.0, fault_ramp_s=1.2, duration_s=1.5,
         esc_telemetry=False),
    # a ramp that ends after the flight, and the blade imbalance at 4 kHz with it
    dict(trajectory="spiral", loss_of_effectiveness=0.5, fault_start_s=0.2, fault_ramp_s=5.0, duration_s=0.6,
         vibration=BladeImbalance(rotor=3)),
], ids=["lemniscate", "hover-from-0", "spiral-imbalance"])
def test_a_ramped_flight_equals_the_python_path(options):
    config = FlightConfig(**options)
    python = fly_built(build_flight(config), 1)
    compiled = fly_compiled(config, 1)
    assert_same_flight(python, compiled)
    np.testing.assert_array_equal(compiled.log["position_ned"], python.log["position_ned"])  # to the bit


def test_the_ramp_changes_the_flight_after_its_start_only():
    step = FlightConfig(trajectory="lemniscate", loss_of_effectiveness=0.9, fault_start_s=1.0, duration_s=2.0)
    ramp = FlightConfig(trajectory="lemniscate", loss_of_effectiveness=0.9, fault_start_s=1.0, fault_ramp_s=2.0,
                        duration_s=2.0)
    a, b = fly_compiled(step, 3), fly_compiled(ramp, 3)
    before = a.time <= 1.0 + 1e-9
    np.testing.assert_array_equal(a.log["rotor_speeds"][before], b.log["rotor_speeds"][before])
    assert not np.array_equal(a.log["rotor_speeds"][~before], b.log["rotor_speeds"][~before])
    # half-way down the ramp the damaged rotor runs slower than under the whole fault
    # (thrust lambda omega^2 kappa: less lost thrust needs less speed)
    late = a.time > 1.8
    assert np.mean(b.log["rotor_speeds"][late, 2]) < np.mean(a.log["rotor_speeds"][late, 2])


def test_the_real_chain_ramps_the_fault_too():
    from mjcsd.systems.indiflight import IndiflightProfile

    step = FlightConfig(trajectory="hover", loss_of_effectiveness=0.5, fault_start_s=0.3, duration_s=1.2)
    ramp = FlightConfig(trajectory="hover", loss_of_effectiveness=0.5, fault_start_s=0.3, fault_ramp_s=0.6,
                        duration_s=1.2)
    a, b = (fly_compiled(config, 0, chain=IndiflightProfile()) for config in (step, ramp))
    before = a.time <= 0.3
    np.testing.assert_array_equal(a.log["rotor_commands"][before], b.log["rotor_commands"][before])

    def extra(record, low, high):  # rotor 3's command over rotor 1's, in a time span [rad/s]
        span = (record.time > low) & (record.time <= high)
        return float(np.mean(record.log["rotor_commands"][span, 2] - record.log["rotor_commands"][span, 0]))

    # rotor 3 takes up its loss as the ramp goes on, and ends where the step's flight is
    assert extra(b, 0.4, 0.5) < extra(b, 0.6, 0.7) < extra(b, 0.8, 0.9) < extra(b, 1.0, 1.2)
    assert extra(b, 0.4, 0.5) < 0.5 * extra(a, 0.4, 0.5)
    assert extra(b, 1.0, 1.2) == pytest.approx(extra(a, 1.0, 1.2), rel=0.1)
