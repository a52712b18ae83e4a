"""The quadrotor plant's measurement chain as stages (`mjcsd.systems.quadrotor_sensing`)."""

from __future__ import annotations

import numpy as np
import pytest

from mjcsd.parameters.quadrotor import EscTelemetry, QuadrotorSensing
from mjcsd.systems.quadrotor import QuadrotorPlant
from mjcsd.systems.quadrotor_sensing import (EscTelemetryStage, GyroFilter, GyroLowPassStage, MeasurementStage,
                                             WhiteNoiseStage, paper_chain)

COMMAND = np.array([1120.0, 1090.0, 1110.0, 1100.0])


def _fly(plant: QuadrotorPlant, seed: int, steps: int = 20) -> list:
    plant.reset(np.random.default_rng(seed))
    measurements = [plant.observe()]
    for _ in range(steps):
        plant.step(COMMAND)
        measurements.append(plant.observe())
    return measurements


def _values(measurement) -> np.ndarray:
    return np.concatenate([measurement.position, measurement.velocity, measurement.euler,
                           measurement.body_rates, measurement.rotor_speeds, measurement.rotation.ravel()])


def test_the_options_build_the_paper_chain_in_order():
    assert [type(s) for s in QuadrotorPlant().measurement] == [WhiteNoiseStage, EscTelemetryStage]
    plant = QuadrotorPlant(gyro_filter=GyroFilter(), rotor_speed_noise=None)
    assert [type(s) for s in plant.measurement] == [GyroLowPassStage, WhiteNoiseStage]
    assert plant.gyro_filter == GyroFilter() and plant.rotor_speed_noise is None
    assert plant.sensing == QuadrotorSensing() and plant.physics_rate_hz == 4000.0
    assert all(isinstance(stage, MeasurementStage) for stage in plant.measurement)


@pytest.mark.parametrize("gyro_filter", [None, GyroFilter(filter_velocity=True)])
def test_stages_given_to_the_plant_measure_what_the_options_do_to_the_bit(gyro_filter):
    rate = 250.0 if gyro_filter is None else 4000.0
    by_options = QuadrotorPlant(gyro_filter=gyro_filter, physics_rate_hz=rate)
    by_stages = QuadrotorPlant(measurement=paper_chain(QuadrotorSensing(), EscTelemetry(), gyro_filter, rate),
                               physics_rate_hz=rate)
    for a, b in zip(_fly(by_options, 7), _fly(by_stages, 7)):
        np.testing.assert_array_equal(_values(a), _values(b))
    assert by_options.log_row().keys() == by_stages.log_row().keys()


def test_without_stages_the_measurement_is_the_true_state():
    plant = QuadrotorPlant(measurement=())
    _fly(plant, 0, steps=5)
    m = plant.observe()
    np.testing.assert_array_equal(m.position, plant.position_ned)
    np.testing.assert_array_equal(m.velocity, plant.velocity_ned)
    np.testing.assert_array_equal(m.body_rates, plant.body_rates)
    np.testing.assert_array_equal(m.rotor_speeds, plant.rotor_speeds)
    np.testing.assert_allclose(m.euler, plant.euler, atol=0)
    np.testing.assert_allclose(m.rotation, plant.rotation, atol=1e-15)


class _RateBias:
    """A stage written outside the module: a constant rate bias plus two draws of its own."""

    noise_size = 2
    substep_sampling = False

    def __init__(self):
        self.noise = []

    def reset(self, qvel):
        pass

    def sample(self, qvel):
        pass

    def apply(self, reading, noise):
        self.noise.append(list(noise))
        reading[9] += 0.5

    def log_row(self):
        return {"bias_draws": np.array(self.noise[-1])}


def test_a_stage_of_ones_own_composes_and_gets_its_share_of_the_draws():
    bias = _RateBias()
    plant = QuadrotorPlant(measurement=(WhiteNoiseStage(QuadrotorSensing()), bias))
    reference = QuadrotorPlant(measurement=(WhiteNoiseStage(QuadrotorSensing()),))
    bias.noise.clear()  # (construction resets the plant once, with its own generator)
    biased, plain = _fly(plant, 3, steps=3), _fly(reference, 3, steps=0)
    # The first measurement's draws: 12 for the noise stage, then the bias stage's 2.
    draws = np.random.default_rng(3).standard_normal(14)
    assert bias.noise[0] == draws[12:14].tolist()
    np.testing.assert_array_equal(biased[0].body_rates - plain[0].body_rates, [0.5, 0.0, 0.0])
    assert "bias_draws" in plant.log_row()


def test_the_telemetry_stage_can_be_swapped_and_removed():
    plant = QuadrotorPlant()
    plant.rotor_speed_noise = None
    assert [type(s) for s in plant.measurement] == [WhiteNoiseStage]
    plant.rotor_speed_noise = EscTelemetry(quantise=False)
    assert plant.rotor_speed_noise == EscTelemetry(quantise=False)
    assert [type(s) for s in plant.measurement] == [WhiteNoiseStage, EscTelemetryStage]


def test_bad_chains_are_refused():
    with pytest.raises(ValueError, match="not both"):
        QuadrotorPlant(measurement=(), gyro_filter=GyroFilter())
    with pytest.raises(ValueError, match="sequence of measurement stages"):
        QuadrotorPlant(measurement=("noise",))
    with pytest.raises(ValueError, match="cannot sample"):
        QuadrotorPlant(measurement=(GyroLowPassStage(GyroFilter(), 1000.0),), physics_rate_hz=4000.0)
    with pytest.raises(ValueError, match="Nyquist"):
        GyroLowPassStage(GyroFilter(cutoff_hz=130.0), 250.0)
