"""Identification recovers known parameters from a synthetic flight, and the replay through MuJoCo.

The synthetic flight (tests/_synthetic_flight.py) is MuJoCo's rigid body under TU Delft's
airframe with a motor model and sensor noise the identification does not see: the checks below
can fail if the regressions, filters, delays, frames or signs are wrong.  Also: the layering
(identification imports no study and no command line) and the rotor-layout check.
"""

from __future__ import annotations

import ast
import math
from pathlib import Path

import numpy as np
import pytest

from _synthetic_flight import MOTOR, simulate, true_effectiveness
from mjcsd.identification import airframe as af
from mjcsd.identification.signals import FlightSignals, in_flight_mask, lowpass
from mjcsd.parameters.airframes import PAPER, TUDELFT_3INCH

PACKAGE = Path(__file__).resolve().parents[1] / "mjcsd" / "identification"


@pytest.fixture(scope="module")
def flight():
    return simulate(8.0, seed=1)


@pytest.fixture(scope="module")
def identified(flight):
    return af.identify(flight, TUDELFT_3INCH.mass, "the synthetic truth")


def test_thrust_coefficient_is_recovered_within_its_interval(identified):
    k = identified.thrust.thrust_coefficient
    lo, hi = k.interval(0.99)
    assert lo <= TUDELFT_3INCH.thrust_coefficient <= hi, (k, TUDELFT_3INCH.thrust_coefficient)
    assert abs(k.value / TUDELFT_3INCH.thrust_coefficient - 1) < 0.01
    assert abs(identified.thrust.gravity_balance / TUDELFT_3INCH.thrust_coefficient - 1) < 0.03
    assert abs(identified.thrust.with_intercept.value / TUDELFT_3INCH.thrust_coefficient - 1) < 0.02
    assert max(identified.thrust.axis_tilt_deg().values()) < 2.0


def test_motor_model_is_recovered(identified):
    for motor in identified.motors:
        assert abs(motor.tau_s.value - MOTOR["tau"]) < 0.03 * MOTOR["tau"], motor.tau_s
        assert abs(motor.tau_s.value - MOTOR["tau"]) < 5 * motor.tau_s.standard_error + 1e-4
        assert abs(motor.idle.value - MOTOR["w0"]) < 10.0
        assert abs(motor.top_speed.value - (MOTOR["w0"] + MOTOR["a"] + MOTOR["b"])) < 100.0
        assert abs(motor.nonlinearity.value - MOTOR["a"] / (MOTOR["a"] + MOTOR["b"])) < 0.03
        # The logged command is held over each 2 ms period: half a sample of effective delay.
        assert motor.delay_samples == pytest.approx(0.5, abs=0.25)


def test_control_effectiveness_is_recovered(identified):
    eff = identified.effectiveness
    truth = true_effectiveness()
    scale = np.abs(truth).mean(axis=1, keepdims=True)
    assert np.max(np.abs(eff.g1 - truth) / scale) < 0.03, (eff.g1, truth)
    # The MuJoCo airframe has no rotor inertia: G2 is zero; TU Delft's yaw G2 is 1e-3.
    assert np.max(np.abs(eff.g2)) < 2e-4, eff.g2
    assert all(f.r2 > 0.9 for f in eff.fits)
    check = af.frame_check(eff)
    assert check["matches_betaflight_order"], check
    assert check["yaw_torque_signs"] == ["-", "+", "+", "-"]  # TU Delft's spin directions
    expected_ratio = np.abs(truth[0]).mean() / np.abs(truth[1]).mean()
    assert check["roll_over_pitch_effectiveness"] == pytest.approx(expected_ratio, rel=0.03)


def test_frame_check_sees_swapped_rotors(identified):
    eff = identified.effectiveness
    swapped = af.EffectivenessEstimate(g1=eff.g1[:, [1, 0, 2, 3]], g1_se=eff.g1_se[:, [1, 0, 2, 3]], g2=eff.g2,
                                       g2_se=eff.g2_se, offset=eff.offset, offset_se=eff.offset_se,
                                       rotor_delay_samples=eff.rotor_delay_samples, fits=eff.fits)
    check = af.frame_check(swapped)
    assert not check["matches_betaflight_order"]
    assert check["positions"][:2] == ["front-right", "rear-right"]


def test_held_out_validation_on_another_flight(identified):
    other = simulate(5.0, seed=2, name="synthetic-2")
    result = af.validate(identified, other)
    assert result["sensor_aligned"]
    assert result["thrust"]["r2"] > 0.95
    assert all(m["r2"] > 0.99 for m in result["motors"].values())
    assert result["effectiveness"]["p"]["r2"] > 0.98 and result["effectiveness"]["q"]["r2"] > 0.98
    assert result["effectiveness"]["r"]["r2"] > 0.8


def test_a_wrong_mass_scales_k_and_nothing_else(flight, identified):
    heavier = af.identify_thrust(flight, 2 * TUDELFT_3INCH.mass, "twice")
    assert heavier.thrust_coefficient.value == pytest.approx(2 * identified.thrust.thrust_coefficient.value)
    assert heavier.k_over_m.value == pytest.approx(identified.thrust.k_over_m.value)


def test_replay_through_the_true_airframe_matches_and_the_paper_s_does_not(flight):
    from mjcsd.identification.replay import replay
    from mjcsd.systems.quadrotor import load_model

    short = flight.crop(flight.time_s < 4.0)
    true = replay(load_model(TUDELFT_3INCH, lag_actuators=False, damage_actuators=False), short, model_name="true")
    paper = replay(load_model(PAPER, lag_actuators=False, damage_actuators=False), short, model_name="paper")
    assert true.sensor_aligned
    for axis in "pq":
        assert true.angular_acceleration[axis]["r2"] > 0.99
        assert paper.angular_acceleration[axis]["nrmse"] > 5 * true.angular_acceleration[axis]["nrmse"]
    assert true.angular_acceleration["r"]["r2"] > 0.9
    assert true.specific_force["z"]["r2"] > 0.99
    assert true.thrust_axis["mean_predicted"] == pytest.approx(true.thrust_axis["mean_measured"], rel=0.01)
    # The paper's kappa is 3.3 times TU Delft's: it predicts 3.3 g of thrust per mass at their hover.
    ratio = paper.thrust_axis["mean_predicted"] / paper.thrust_axis["mean_measured"]
    assert ratio == pytest.approx(PAPER.thrust_coefficient / PAPER.mass * TUDELFT_3INCH.mass
                                  / TUDELFT_3INCH.thrust_coefficient, rel=0.02)


def test_a_rotated_sensor_is_detected_and_kept_out_of_g1(flight):
    # Turn the sensors 60 deg about body x, as the IMAV 2024 flight's IMU was (the first 5 s suffice).
    flight = flight.crop(flight.time_s < 5.0)
    c, s = math.cos(math.radians(60)), math.sin(math.radians(60))
    rotation = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    rotated = FlightSignals(name="rotated", sample_rate_hz=flight.sample_rate_hz, time_s=flight.time_s,
                            body_rates=flight.body_rates @ rotation.T, specific_force=flight.specific_force @ rotation.T,
                            motor_command=flight.motor_command, rotor_speed=flight.rotor_speed, attitude=flight.attitude)
    assert af.thrust_axis_tilt_deg(rotated) == pytest.approx(60.0, abs=1.0)
    thrust = af.identify_thrust(rotated, TUDELFT_3INCH.mass, "truth")
    assert thrust.thrust_coefficient.value == pytest.approx(TUDELFT_3INCH.thrust_coefficient, rel=0.01)
    with pytest.raises(ValueError, match="body-aligned"):
        af.identify(rotated, TUDELFT_3INCH.mass, "truth")
    both = af.identify([flight, rotated], TUDELFT_3INCH.mass, "truth")
    assert both.effectiveness_flights == ("synthetic",)


def test_the_airborne_mask_starts_at_the_free_fall_and_skips_the_landing(flight):
    mask = in_flight_mask(flight)
    index = np.nonzero(mask)[0]
    assert index[0] == 0  # the synthetic flight starts falling
    assert flight.time_s[-1] - flight.time_s[index[-1]] == pytest.approx(0.5, abs=0.01)


def test_lowpass_has_no_phase_lag():
    fs, f = 500.0, 3.0
    t = np.arange(2000) / fs
    x = np.sin(2 * np.pi * f * t)
    y = lowpass(x, fs, 20.0)
    middle = slice(500, 1500)
    assert np.max(np.abs(y[middle] - x[middle])) < 0.01


@pytest.mark.parametrize("change, message", [
    (dict(body_rates=np.zeros((10, 3))), "shape"),
    (dict(sample_rate_hz=0.0), "sample_rate_hz"),
    (dict(rotor_speed=np.full((4000, 4), np.nan)), "finite"),
])
def test_flight_signals_refuse_nonsense(flight, change, message):
    import dataclasses

    with pytest.raises(ValueError, match=message):
        dataclasses.replace(flight, **change)


def test_identification_refuses_nonsense(flight):
    with pytest.raises(ValueError, match="mass_kg"):
        af.identify_thrust(flight, -1.0, "nonsense")
    with pytest.raises(ValueError, match="FlightSignals"):
        af.identify([], 0.4, "x")
    grounded = dataclasses_replace_rotors(flight, 0.0)
    with pytest.raises(ValueError, match="in-flight|level"):
        af.identify(grounded, 0.4, "x")


def dataclasses_replace_rotors(flight, value):
    import dataclasses

    return dataclasses.replace(flight, rotor_speed=np.full_like(flight.rotor_speed, value),
                               specific_force=np.tile([0.0, 0.0, -9.81], (flight.n, 1)))


def test_identification_imports_no_study_and_no_command_line():
    for path in sorted(PACKAGE.glob("*.py")):
        tree = ast.parse(path.read_text())
        names = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names.update(alias.name for alias in node.names)
            elif isinstance(node, ast.ImportFrom):
                names.add(node.module)
        offending = sorted(n for n in names if n.startswith(("mjcsd.studies", "mjcsd.cli", "argparse")))
        assert not offending, f"{path.name} imports {offending}"
    regression = ast.parse((PACKAGE / "regression.py").read_text())
    imported = {alias.name for node in ast.walk(regression) if isinstance(node, ast.Import) for alias in node.names}
    imported |= {node.module for node in ast.walk(regression) if isinstance(node, ast.ImportFrom)}
    assert imported <= {"__future__", "dataclasses", "math", "numpy"}, imported
