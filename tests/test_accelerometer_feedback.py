"""INDI's thrust loop fed by the accelerometer (issue 19, item 2): `thrust_feedback="accelerometer"`.

- The option: the profile's and the controller's names agree; bad values are one-line errors (exit
  2 on the command line); it round-trips through the real-craft study's spec codec.
- The compiled INDI equals its Python reference with accelerometer feedback, over random sequences
  (filters carrying state); a measurement without the accelerometer is refused by both.
- The conversion INDI reads (``accADCafterRpm * acc_1G_rec * GRAVITYf``, FLU to FRD) and the
  reading at rest before the first step against plain formulas; the chip's offset against the
  accelerometer's Python reference.
- In flight, on TU Delft's airframe: a healthy hover holds position and hovers at the real craft's
  speed; a constant accelerometer bias b [m/s^2] along z moves the hover by the INDI law's
  b / (K_p K_v) (reading low: the craft settles above its reference; with velocity feedback the bias
  does nothing), and a bias past g - c_min (the smallest upward specific force the position loop
  may command) cannot be compensated at all: the craft climbs away.
- Clipping at 16 g rectifies a large vibration on z: the mean reading falls below the mean specific
  force by the analytic mean of a clipped sine (the +1 g of hover meets the upper rail first), the
  direction that, by the law above, makes the craft climb.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mjcsd.control import indi, indi_kernel
from mjcsd.control.indi import CascadedINDI, INDIConfig, NonFiniteMeasurement
from mjcsd.control.indi_kernel import CompiledINDI, indi_step, new_indi_state, pack_indi
from mjcsd.flight import fly_compiled
from mjcsd.parameters.airframes import TUDELFT_3INCH
from mjcsd.parameters.quadrotor import QuadrotorMeasurement, RotorLimits
from mjcsd.systems import accelerometer as acc_kernel
from mjcsd.systems import indiflight
from mjcsd.systems.indiflight import Accelerometer, IndiflightProfile
from mjcsd.tasks.quadrotor import FlightConfig
from mjcsd.trajectories import TrajectorySample, hover

sys.path.insert(0, str(Path(__file__).resolve().parent))
from accelerometer_reference import reference_accelerometer  # noqa: E402

G0 = 9.80665  # acc_1G's g (Betaflight's GRAVITYf)
LIMITS = RotorLimits.of_airframe(TUDELFT_3INCH)
RTOL = 1e-12


# ---- the option ------------------------------------------------------------------------------
def test_the_profile_and_the_controller_name_the_same_feedbacks():
    assert indiflight.THRUST_FEEDBACKS == indi.THRUST_FEEDBACKS == ("velocity", "accelerometer")
    assert IndiflightProfile().thrust_feedback == "velocity"  # the default: existing flights unchanged
    params = pack_indi(TUDELFT_3INCH, LIMITS)
    assert params[indi_kernel.P_SPECIFIC_FORCE_SOURCE] == indi_kernel.SOURCE_VELOCITY


@pytest.mark.parametrize("make", [
    lambda: IndiflightProfile(thrust_feedback="accel"),
    lambda: IndiflightProfile(thrust_feedback=None),
    lambda: CascadedINDI(TUDELFT_3INCH, LIMITS, thrust_feedback="Accelerometer"),
    lambda: CompiledINDI(TUDELFT_3INCH, LIMITS, thrust_feedback="gps"),
    lambda: pack_indi(TUDELFT_3INCH, LIMITS, thrust_feedback=1),
    lambda: pack_indi(TUDELFT_3INCH, LIMITS, INDIConfig(specific_force_source="rotor-model"),
                      thrust_feedback="accelerometer"),
    lambda: Accelerometer(offset_g=(0.0, 0.0)),
    lambda: Accelerometer(offset_g=(0.0, 0.0, math.nan)),
], ids=["profile", "profile-none", "python", "compiled", "pack", "with-rotor-model", "offset-length", "offset-nan"])
def test_bad_values_are_one_line_value_errors(make):
    with pytest.raises(ValueError) as error:
        make()
    assert "\n" not in str(error.value)


def test_the_command_line_refuses_a_bad_feedback_with_exit_2(capsys):
    from mjcsd.cli.real_craft import main

    with pytest.raises(SystemExit) as stop:
        main(["--thrust-feedback", "accel", "--out", "/nonexistent/never"])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and "--thrust-feedback" in err
    assert len(err.strip().splitlines()[-1]) > 0 and "Traceback" not in err


def test_the_option_round_trips_through_the_study_spec_codec():
    from mjcsd.cli.real_craft import _chain_options, parser
    from mjcsd.studies.real_craft.config import RealCraftCondition, condition_from_spec, study_specs
    from mjcsd.studies.real_craft.run import signal_chain

    args = parser().parse_args(["--thrust-feedback", "accelerometer"])
    options = _chain_options(args)
    assert options == (("thrust_feedback", "accelerometer"),)
    condition = RealCraftCondition(chain="indiflight-3inch", airframe="tudelft-3inch", chain_options=options)
    (spec,) = study_specs([condition], [7])
    back = condition_from_spec(spec)
    assert back == condition
    assert signal_chain(back).thrust_feedback == "accelerometer"
    assert "thrust_feedback=accelerometer" in back.describe()["chain_options"]
    assert _chain_options(parser().parse_args([])) == ()  # no flag: the profile's default


# ---- the compiled INDI and its Python reference -------------------------------------------------
def _random_inputs(rng, t, saturating):
    scale = 6.0 if saturating else 1.0
    rotation = (Rotation.random(random_state=rng.integers(2**31)).as_matrix() if rng.random() < 0.3
                else Rotation.from_rotvec(rng.normal(0.0, 0.3, 3)).as_matrix())
    omega = (rng.uniform(0.8 * LIMITS.omega_min, 1.1 * LIMITS.omega_max, 4) if saturating
             else rng.uniform(1700.0, 2300.0, 4))
    specific_force = np.array([0.0, 0.0, -G0]) + rng.normal(0.0, 3.0 * scale, 3)  # FRD: up is -z
    measurement = QuadrotorMeasurement(
        time=t, position=rng.normal(0.0, scale, 3), velocity=rng.normal(0.0, scale, 3), rotation=rotation,
        euler=np.zeros(3), body_rates=rng.normal(0.0, 2.0 * scale, 3), rotor_speeds=omega,
        specific_force=specific_force)
    reference = TrajectorySample(
        position=rng.normal(0.0, scale, 3), velocity=rng.normal(0.0, scale, 3),
        acceleration=rng.normal(0.0, 3.0 * scale, 3), jerk=rng.normal(0.0, 10.0 * scale, 3),
        yaw=float(rng.uniform(-4.0, 4.0)), yaw_rate=float(rng.normal(0.0, scale)))
    return measurement, reference


@pytest.mark.parametrize("allocation", ["yaw-last", "least-squares"])
def test_the_compiled_controller_equals_the_python_one_with_accelerometer_feedback(allocation):
    rng = np.random.default_rng(19)
    config = INDIConfig(allocation=allocation)
    python = CascadedINDI(TUDELFT_3INCH, LIMITS, config, 1.0 / 2000.0, thrust_feedback="accelerometer")
    compiled = CompiledINDI(TUDELFT_3INCH, LIMITS, config, 1.0 / 2000.0, thrust_feedback="accelerometer")
    velocity = CascadedINDI(TUDELFT_3INCH, LIMITS, config, 1.0 / 2000.0)
    assert compiled.describe()["thrust_feedback"] == "accelerometer" == python.describe()["thrust_feedback"]
    assert "thrust_feedback" not in velocity.describe()  # the default leaves the metadata as it was
    differs = 0
    for k in range(400):
        if k == 200:
            python.reset()
            compiled.reset()
        measurement, reference = _random_inputs(rng, k / 2000.0, saturating=k % 3 == 2)
        expected = python.act(measurement, reference, measurement.time)
        got = compiled.act(measurement, reference, measurement.time)
        np.testing.assert_allclose(got, expected, rtol=RTOL, atol=0)
        for key, value in python.last.items():
            np.testing.assert_allclose(compiled.last[key], value, rtol=RTOL, atol=0, err_msg=key)
        differs += not np.allclose(velocity.act(measurement, reference, measurement.time), expected)
    assert differs > 300  # the accelerometer, not the velocity, drives the thrust loop


def test_the_thrust_loop_reads_minus_the_filtered_body_z_of_the_accelerometer():
    """At the first call the filters settle at the reading: c_measured = -f_z exactly."""
    rng = np.random.default_rng(4)
    measurement, reference = _random_inputs(rng, 0.0, saturating=False)
    for controller in (CascadedINDI(TUDELFT_3INCH, LIMITS, thrust_feedback="accelerometer"),
                       CompiledINDI(TUDELFT_3INCH, LIMITS, thrust_feedback="accelerometer")):
        controller.act(measurement, reference, 0.0)
        assert controller.last["specific_force"] == pytest.approx(-measurement.specific_force[2], rel=1e-12)


def test_a_measurement_without_the_accelerometer_is_refused():
    rng = np.random.default_rng(5)
    measurement, reference = _random_inputs(rng, 0.0, saturating=False)
    bare = dataclasses.replace(measurement, specific_force=None)
    for controller in (CascadedINDI(TUDELFT_3INCH, LIMITS, thrust_feedback="accelerometer"),
                       CompiledINDI(TUDELFT_3INCH, LIMITS, thrust_feedback="accelerometer")):
        with pytest.raises(ValueError, match="specific_force"):
            controller.act(bare, reference, 0.0)
        with pytest.raises(NonFiniteMeasurement):
            controller.act(dataclasses.replace(measurement, specific_force=np.array([0.0, np.nan, -9.8])),
                           reference, 0.0)
    params = pack_indi(TUDELFT_3INCH, LIMITS, thrust_feedback="accelerometer")
    state = new_indi_state(params)
    command = np.empty(4)
    short = np.ones(indi_kernel.MEASUREMENT_SIZE)
    assert indi_step(params, state, short, np.zeros(indi_kernel.REFERENCE_SIZE), command) == indi_kernel.STATUS_BAD_LENGTH
    longer = np.ones(indi_kernel.MEASUREMENT_SIZE_WITH_ACCELEROMETER)
    velocity = pack_indi(TUDELFT_3INCH, LIMITS)
    assert indi_step(velocity, new_indi_state(velocity), longer, np.zeros(indi_kernel.REFERENCE_SIZE),
                     command) == indi_kernel.STATUS_BAD_LENGTH


# ---- the accelerometer's side ------------------------------------------------------------------
def test_indi_reads_accadcafterrpm_times_g_over_acc_1g_in_frd():
    params = acc_kernel.pack_accelerometer(IndiflightProfile(), 8000.0)
    out = np.array([0.0, 0.0, 0.0, 123.0, -4567.0, 2048.0, 0.0, 0.0, 0.0])
    measurement = np.zeros(25)
    acc_kernel.indi_specific_force(params, out, measurement, 22)
    assert measurement[22:].tolist() == [123.0 * (1.0 / 2048.0) * G0, 4567.0 * (1.0 / 2048.0) * G0,
                                         -(2048.0 * (1.0 / 2048.0) * G0)]


@pytest.mark.parametrize("offset", [(0.0, 0.0, 0.0), (0.01, -0.02, 0.3)])
def test_the_reading_at_rest_is_the_noiseless_reading_of_the_start(offset):
    profile = IndiflightProfile(accelerometer=Accelerometer(offset_g=offset))
    params = acc_kernel.pack_accelerometer(profile, 8000.0)
    force = np.array([0.3, -0.2, 9.81])
    out = np.full(9, np.nan)
    acc_kernel.rest_reading(params, force, out)
    counts = [float(math.floor((force[i] / G0 + offset[i]) * 2048.0 + 0.5)) for i in range(3)]
    assert out.tolist() == counts * 3
    # the kernel's own first reading of that force, without noise, is the same
    quiet = dataclasses.replace(profile, accelerometer=dataclasses.replace(profile.accelerometer, noise_density_g=0.0))
    _, rows = reference_accelerometer(quiet, 8000.0, force[None, :], np.zeros((1, 3)), np.zeros((1, 4)))
    assert rows[0].tolist() == out.tolist()


def test_the_offset_equals_the_python_reference_to_the_bit():
    profile = IndiflightProfile(accelerometer=Accelerometer(offset_g=(0.05, -0.1, -0.25)))
    rng = np.random.default_rng(8)
    n = 3000
    force = np.array([0.0, 0.0, G0]) + rng.normal(0.0, 20.0, (n, 3))
    noise = rng.standard_normal((n, 3))
    params = acc_kernel.pack_accelerometer(profile, 8000.0)
    state = acc_kernel.new_accelerometer_state(params)
    out, rows = np.zeros(9), []
    for i in range(n):
        if acc_kernel.accelerometer_step(params, state, force[i], noise[i], np.zeros(4), out):
            rows.append(out.copy())
    _, expected = reference_accelerometer(profile, 8000.0, force, noise, np.zeros((n, 4)))
    np.testing.assert_array_equal(np.array(rows), expected)


def _clipped_sine_mean(offset_g, amplitude_g, top_g, bottom_g, points=2_000_000):
    theta = (np.arange(points) + 0.5) * (2.0 * np.pi / points)
    return float(np.mean(np.clip(offset_g + amplitude_g * np.sin(theta), bottom_g, top_g)))


@pytest.mark.parametrize("amplitude_g", [10.0, 16.0, 24.0, 60.0])
def test_clipping_at_16_g_rectifies_a_large_z_vibration_into_a_low_mean(amplitude_g):
    """Hover's +1 g on z plus a sine of `amplitude_g` at 40 Hz (200 readings a period at 8 kHz): the
    mean reading is the analytic mean of the clipped sine, below 1 g once the upper rail is hit."""
    profile = IndiflightProfile(accelerometer=Accelerometer(anti_alias_hz=0.0, noise_density_g=0.0))
    periods, per = 40, 200
    phase = 2.0 * np.pi * (np.arange(periods * per) + 0.25) / per
    force = np.zeros((periods * per, 3))
    force[:, 2] = G0 * (1.0 + amplitude_g * np.sin(phase))
    params = acc_kernel.pack_accelerometer(profile, 8000.0)
    state = acc_kernel.new_accelerometer_state(params)
    out, z = np.zeros(9), []
    for row in force:
        acc_kernel.accelerometer_step(params, state, row, np.zeros(3), np.zeros(4), out)
        z.append(out[5])  # accADCafterRpm, what INDI reads
    mean_g = float(np.mean(z)) / 2048.0
    top, bottom = 32767.0 / 2048.0, -32768.0 / 2048.0
    # the discrete phases of the readings, clipped, against the continuous clipped sine
    expected = _clipped_sine_mean(1.0, amplitude_g, top, bottom)
    assert mean_g == pytest.approx(expected, abs=2.0 / 2048.0 + 0.001)
    if 1.0 + amplitude_g <= top:
        assert mean_g == pytest.approx(1.0, abs=1.0 / 2048.0)  # below the rails: no bias
    else:
        assert mean_g < 1.0 - 0.01  # the upper rail first: the reading is biased low
    if amplitude_g == 60.0:
        assert 0.1 < mean_g < 0.6  # a huge vibration takes most of the 1 g away


# ---- in flight, on TU Delft's airframe -----------------------------------------------------------
HOVER_S = 8.0


def _hover(thrust_feedback, offset_z_g=0.0, seed=1, duration_s=HOVER_S):
    profile = IndiflightProfile(thrust_feedback=thrust_feedback,
                                accelerometer=Accelerometer(offset_g=(0.0, 0.0, offset_z_g)))
    return fly_compiled(FlightConfig(trajectory="hover", duration_s=duration_s), seed, chain=profile,
                        parameters=TUDELFT_3INCH, trajectory=hover())


def _settled_height_above_reference(record):
    """Mean height above the reference [m] over the last 2 s (NED: above is -z)."""
    last = record.time > record.time[-1] - 2.0
    return float(np.mean(record.log["reference_position_ned"][last, 2] - record.log["position_ned"][last, 2]))


@pytest.fixture(scope="module")
def healthy():
    return _hover("accelerometer")


def test_a_healthy_twin_hover_holds_position_with_accelerometer_feedback(healthy):
    record = healthy
    assert record.outcome == "tracked"
    assert record.metadata["controller"]["thrust_feedback"] == "accelerometer"
    error = record.log["position_error_m"]
    assert float(np.max(error)) < 0.02 and float(np.sqrt(np.mean(error ** 2))) < 0.005
    omega = np.median(record.log["rotor_speeds"], axis=0)
    assert np.all((1946.0 <= omega) & (omega <= 1988.0)), omega  # the public logs' hover range
    from mjcsd.studies.real_craft.config import RealCraftCondition
    from mjcsd.studies.real_craft.run import accelerometer_measures

    measures = accelerometer_measures(record, RealCraftCondition(chain="indiflight-3inch", airframe="tudelft-3inch"))
    assert measures["acc_clip_pct"] == 0.0 and abs(measures["acc_z_bias_m_s2"]) < 0.01


@pytest.mark.parametrize("offset_z_g", [-0.1, 0.1])
def test_a_constant_accelerometer_bias_moves_the_hover_by_b_over_kp_kv(healthy, offset_z_g):
    """Steady state of the INDI law: thrust = m (c_model + c_desired - c_measured) and c_measured =
    c_true + b, so c_true = c_desired - b; the position loop's c_desired = g + K_v K_p (h_ref - h)
    then holds c_true = g at h - h_ref = -b / (K_p K_v).  The thrust (rotor speeds) stays the hover's."""
    config = INDIConfig()
    bias = offset_z_g * G0  # along the reading's z (up): + reads more upward specific force than there is
    record = _hover("accelerometer", offset_z_g)
    assert record.outcome == "tracked"
    shift = _settled_height_above_reference(record) - _settled_height_above_reference(healthy)
    assert shift == pytest.approx(-bias / (config.position_gain * config.velocity_gain), rel=0.03)
    np.testing.assert_allclose(np.median(record.log["rotor_speeds"][-1000:], axis=0),
                               np.median(healthy.log["rotor_speeds"][-1000:], axis=0), rtol=2e-3)
    # velocity feedback does not read the accelerometer: the bias changes nothing but the log
    plain, biased = _hover("velocity", 0.0, duration_s=1.0), _hover("velocity", offset_z_g, duration_s=1.0)
    np.testing.assert_array_equal(plain.log["position_ned"], biased.log["position_ned"])


def test_a_bias_past_g_minus_the_smallest_commanded_force_climbs_away_from_the_law(healthy):
    """Reading low by b > g - c_min (c_min = `min_vertical_specific_force`), no position error can
    bring the true specific force down to g: the commanded force sits at c_min and the craft climbs
    (measured: ~3 m/s, to ~10 m in 4 s) until it tilts to shed the excess thrust (25-60 deg, coning
    over the reference), far past the linear law's offset b / (K_p K_v).  Just below the threshold
    the law still holds."""
    config = INDIConfig()
    g = TUDELFT_3INCH.gravity
    gains = config.position_gain * config.velocity_gain
    below = _hover("accelerometer", -0.85)  # b = 8.34 m/s^2 < g - c_min = 8.81 m/s^2
    shift = _settled_height_above_reference(below) - _settled_height_above_reference(healthy)
    assert shift == pytest.approx(0.85 * G0 / gains, rel=0.03)
    offset_z_g = -0.95  # b = 9.32 m/s^2 > g - c_min
    assert -offset_z_g * G0 > g - config.min_vertical_specific_force
    record = _hover("accelerometer", offset_z_g, duration_s=5.0)
    climb = record.log["reference_position_ned"][:, 2] - record.log["position_ned"][:, 2]
    assert float(np.max(climb)) > max(2.0, 2.5 * (-offset_z_g * G0 / gains))  # the study's flyaway, and past the law
