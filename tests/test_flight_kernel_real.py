"""The compiled loop's real-craft chain (`mjcsd.flight.real_craft`): physics accuracy, record, chain.

- The 8 kHz physics it flies (MuJoCo's Euler with each rotor's thrust set every substep to the
  exact mean of omega(t)^2) against the independent rotor-local model (tests/rotor_local_model.py,
  RK4 at 16 kHz): the accuracy that justified choosing it over RK4 with the filter actuators.
- The record: a 1 kHz log, the blackbox's rotor speeds (the profile's choice, rounded), the
  monitored signal as `resample_log` of them at 500 Hz, AC1 with D = 6, W = 48 on it.
- The chain in the loop: the RPM notches, centred from the telemetry, take the damaged rotor's
  1P line out of the gyro (and do not without the RPM filter); same seed, same record.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from mjcsd import indicators
from mjcsd.flight import flight_model, fly_compiled
from mjcsd.flight.kernel import rotor_mean_square
from mjcsd.flight.loop import _base_model
from mjcsd.tasks.quadrotor import FlightConfig
from mjcsd.systems.indiflight import IndiflightProfile
from mjcsd.systems.quadrotor import (THRUST_ACTUATORS, THRUST_CROSS_ACTUATORS, THRUST_SQUARE_ACTUATORS,
                                     BladeImbalance)
from mjcsd.parameters.quadrotor import QuadrotorParameters
from mjcsd.systems.sensing import resample_log

sys.path.insert(0, str(Path(__file__).resolve().parent))
import rotor_local_model as reference  # noqa: E402

PARAMETERS = QuadrotorParameters()
HOVER = PARAMETERS.hover_rotor_speed()


def _fly_model(model, commands, control_dt, mean_square):
    """Step `model` under rotor commands held for `control_dt`, the way the loop sets the thrust."""
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_forward(model, data)
    substeps = int(round(control_dt / model.opt.timestep))
    h, tau = control_dt / substeps, PARAMETERS.motor_tau
    thrust = [model.actuator(name).id for name in THRUST_ACTUATORS]
    omega = np.full(4, HOVER)
    positions, quaternions = [], []
    for command in commands:
        offset = omega - command
        if mean_square:
            for j in range(substeps):
                data.ctrl[thrust] = [rotor_mean_square(c, d, j * h, h, tau) for c, d in zip(command, offset)]
                mujoco.mj_step(model, data)
        else:  # the paper chain's filter actuators
            cross = [model.actuator_actadr[model.actuator(n).id] for n in THRUST_CROSS_ACTUATORS]
            square = [model.actuator_actadr[model.actuator(n).id] for n in THRUST_SQUARE_ACTUATORS]
            data.ctrl[thrust] = command * command
            data.act[cross] = 2.0 * command * offset
            data.act[square] = offset * offset
            mujoco.mj_step(model, data, substeps)
        omega = command + offset * math.exp(-control_dt / tau)
        positions.append(data.qpos[0:3] * np.array([1.0, -1.0, -1.0]))
        quaternions.append(np.array([data.qpos[3], data.qpos[4], -data.qpos[5], -data.qpos[6]]))
    return np.array(positions), np.array(quaternions)


def test_the_8_khz_euler_physics_tracks_the_rotor_local_model():
    """Over 0.75 s of random commands held at 2 kHz (+-200 rad/s about hover): Euler at 8 kHz with
    substep-mean thrust stays within 0.1 mm and 0.1 mrad of the RK4 reference (measured here:
    4e-5 m, 5.7e-5 rad; the paper chain's 250 Hz RK4 is ~0.2 mm over 3 s), RK4 with the filter
    actuators within 1e-8 m (9e-12 m; it costs ~4x per step)."""
    control_dt, steps = 1.0 / 2000.0, 1500
    commands = HOVER + np.random.default_rng(11).uniform(-200.0, 200.0, (steps, 4))
    states = reference.simulate(PARAMETERS, reference.hover_state(PARAMETERS), commands, control_dt, steps,
                                substeps=8)[1:]
    errors = {}
    for label, model, mean_square in (
            ("euler", _base_model(PARAMETERS, 8000.0, (), False, "Euler"), True),
            ("rk4", _base_model(PARAMETERS, 8000.0, ()), False)):
        positions, quaternions = _fly_model(model, commands, control_dt, mean_square)
        position = np.abs(positions - states[:, reference.POSITION]).max()
        dots = np.clip(np.abs(np.sum(quaternions * states[:, reference.QUATERNION], axis=1)), 0.0, 1.0)
        errors[label] = (position, float(np.max(2.0 * np.arccos(dots))))
    assert errors["euler"][0] < 1e-4 and errors["euler"][1] < 1e-4, errors
    assert errors["rk4"][0] < 1e-8 and errors["rk4"][1] < 1e-6, errors


@pytest.fixture(scope="module")
def hover_record():
    return fly_compiled(FlightConfig(trajectory="hover", loss_of_effectiveness=0.2, duration_s=1.2), 4,
                        chain=IndiflightProfile())


def test_the_record_is_the_1_khz_log_and_the_500_hz_monitored_signal(hover_record):
    record, profile = hover_record, IndiflightProfile()
    assert record.outcome == "tracked"
    assert len(record.time) == 1200
    np.testing.assert_allclose(record.time, np.arange(1, 1201) / 1000.0, rtol=1e-12)
    for name, values in record.log.items():
        assert len(values) == 1200, name
    measured = record.log["rotor_speeds_measured"]
    np.testing.assert_array_equal(measured, np.rint(record.log["rotor_speeds_indi_filtered"]))
    np.testing.assert_array_equal(record.monitored, resample_log(measured, 1000.0, 500.0, "decimate"))
    assert record.indicator.detrend_window == profile.ac1_detrend_window == 6
    assert record.indicator.window == profile.ac1_window == 48
    np.testing.assert_array_equal(record.ac1, indicators.resilience_indicator(record.monitored, 6, 48))
    assert np.isfinite(record.ac1[-1]).all()
    assert record.metadata["log_rate_hz"] == 1000.0 and record.metadata["monitored_rate_hz"] == 500.0
    assert record.metadata["physics_rate_hz"] == 8000.0 and record.metadata["indi_rate_hz"] == 2000.0


def test_the_damaged_rotor_works_harder_and_the_gyro_chain_follows_the_body(hover_record):
    commands = hover_record.log["rotor_commands"][200:]
    assert commands[:, 2].mean() > 1.05 * np.delete(commands, 2, axis=1).mean()  # rotor 3 lost 20 %
    true, filtered = hover_record.log["body_rates"][200:], hover_record.log["gyro_filtered"][200:]
    assert np.abs(filtered - true).max() < 0.05  # rad/s: noise and the low-pass lag only, at hover
    telemetry, speeds = hover_record.log["rotor_speeds_telemetry"][200:], hover_record.log["rotor_speeds"][200:]
    assert np.abs(telemetry - speeds).max() < 0.02 * speeds.max()  # one frame late, quantised


def test_the_same_seed_gives_the_same_real_craft_record_and_another_seed_another():
    config = FlightConfig(trajectory="lemniscate", duration_s=0.3)
    first, second, other = (fly_compiled(config, seed, chain=IndiflightProfile()) for seed in (1, 1, 2))
    for name in first.log:
        np.testing.assert_array_equal(first.log[name], second.log[name])
    np.testing.assert_array_equal(first.monitored, second.monitored)
    assert not np.array_equal(first.log["position_ned"], other.log["position_ned"])


@pytest.mark.parametrize("method", ["average", "interpolate"])
def test_the_monitored_signal_uses_the_profile_resampling(method):
    record = fly_compiled(FlightConfig(duration_s=0.2), 0, chain=IndiflightProfile(resampling=method))
    np.testing.assert_array_equal(record.monitored,
                                  resample_log(record.log["rotor_speeds_measured"], 1000.0, 500.0, method))


def _line_amplitude(signal, rate_hz, frequency_hz):
    t = np.arange(len(signal)) / rate_hz
    basis = np.column_stack([np.cos(2 * np.pi * frequency_hz * t), np.sin(2 * np.pi * frequency_hz * t),
                             np.ones(len(t))])
    coefficients = np.linalg.lstsq(basis, signal, rcond=None)[0]
    return math.hypot(coefficients[0], coefficients[1])


@pytest.mark.parametrize("harmonics", [3, 0], ids=["rpm-filter", "no-rpm-filter"])
def test_the_rpm_notches_take_the_damaged_rotors_line_out_of_the_gyro(harmonics):
    """A blade imbalance on rotor 3 shakes the gyro at rotor 3's speed; the RPM notches (centred
    from its telemetry) remove that line between the averaged gyro and the gyro after the RPM
    filter, and without the RPM filter the two are the same signal."""
    profile = IndiflightProfile(rpm_filter_harmonics=harmonics)
    record = fly_compiled(FlightConfig(trajectory="hover", duration_s=0.8), 0, chain=profile,
                          damage=BladeImbalance(rotor=3, imbalance_mass_kg=40e-6))
    assert record.outcome == "tracked"
    keep = slice(300, None)
    frequency = float(np.median(record.log["rotor_speeds"][keep, 2])) / (2 * np.pi)
    before = _line_amplitude(record.log["gyro_averaged"][keep, 2], 1000.0, frequency)  # yaw shakes most
    after = _line_amplitude(record.log["gyro_after_rpm"][keep, 2], 1000.0, frequency)
    assert before > 0.05  # rad/s: the imbalance does shake the craft (measured 0.097)
    if harmonics:
        assert after < 0.05 * before  # measured 0.0001
    else:
        np.testing.assert_array_equal(record.log["gyro_after_rpm"], record.log["gyro_averaged"])


def test_the_real_chain_model_is_the_8_khz_euler_model_without_lag_actuators():
    model = flight_model(FlightConfig(), chain=IndiflightProfile())
    assert model.opt.timestep == pytest.approx(1.0 / 8000.0)
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    names = {model.actuator(i).name for i in range(model.nu)}
    assert names == set(THRUST_ACTUATORS)


def test_the_real_chain_rejects_physics_rates_that_do_not_fit():
    with pytest.raises(ValueError, match="physics_rate_hz"):
        fly_compiled(FlightConfig(duration_s=0.1), 0, chain=IndiflightProfile(), physics_rate_hz=3000.0)
    with pytest.raises(ValueError, match="shorter"):
        fly_compiled(FlightConfig(duration_s=0.0005), 0, chain=IndiflightProfile())


def test_an_output_limit_caps_the_commands():
    profile = dataclasses.replace(IndiflightProfile(), indi_output_limit=0.5)
    record = fly_compiled(FlightConfig(trajectory="lemniscate", loss_of_effectiveness=0.5, duration_s=0.5), 0,
                          chain=profile)
    assert record.log["rotor_commands"].max() <= 2200.0 * math.sqrt(0.5) + 1e-9


def test_lost_telemetry_frames_hold_the_last_value():
    """With most DShot frames lost the decoded telemetry changes far less often (held values)."""
    config = FlightConfig(trajectory="hover", duration_s=0.5)

    def changes(probability):
        profile = IndiflightProfile(telemetry_dropout_probability=probability)
        telemetry = fly_compiled(config, 3, chain=profile).log["rotor_speeds_telemetry"]
        return int(np.count_nonzero(np.diff(telemetry, axis=0)))

    assert changes(0.9) < 0.5 * changes(0.0)


def test_a_mid_flight_fault_on_the_real_chain_starts_at_its_time():
    config = FlightConfig(trajectory="hover", loss_of_effectiveness=0.5, fault_start_s=0.4, duration_s=0.8)
    record = fly_compiled(config, 0, chain=IndiflightProfile())
    commands, time = record.log["rotor_commands"], record.time
    before, after = commands[(time > 0.2) & (time < 0.4)], commands[time > 0.6]
    assert abs(before[:, 2].mean() - before[:, 0].mean()) < 20.0  # rad/s: healthy until 0.4 s
    assert after[:, 2].mean() > before[:, 2].mean() + 150.0  # rotor 3 then works for its lost half


def test_the_real_chain_record_makes_a_frame_of_its_log(hover_record):
    frame = hover_record.frame()
    assert len(frame) == len(hover_record.time)
    assert "rotor_speeds_measured_2" in frame and not any(name.startswith("monitored_") for name in frame)
