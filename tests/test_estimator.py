"""The flight controller's position estimate (`mjcsd.systems.estimator`) and the ESC command path
(`mjcsd.systems.esc`), alone and in the real chain's compiled loop.

References: the numpy-matrix filter of `tests/estimator_reference.py`; the Kalman filter's own
properties (a constant accelerometer bias is observable through position and is learnt); the
airframe's ESC curve (`QuadrotorParameters.steady_rotor_speed` / `motor_command`) and DShot's
integer steps; the public logs of the real craft (their ``pos`` against a replay of their own
inputs), where they are present.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from estimator_reference import ReferenceEstimator
from mjcsd.parameters.airframes import PAPER, TUDELFT_3INCH
from mjcsd.systems import esc, estimator
from mjcsd.systems.indiflight import CINERAT_2024_ESTIMATOR, EstimatorConfig, IndiflightProfile

G = estimator.STANDARD_GRAVITY


def _random_rotation(rng):
    q = rng.standard_normal(4)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _packed(config=EstimatorConfig(kind="ekf"), indi_rate=2000.0, position_rate=500.0):
    return estimator.pack_estimator(config, indi_rate, position_rate, 2048.0)


def test_the_kernels_equal_the_numpy_reference_on_random_sequences():
    rng = np.random.default_rng(4)
    config = EstimatorConfig(kind="ekf", process_noise_bias=0.01, position_noise=(0.002, 0.003, 0.004))
    est = _packed(config)
    p0, v0 = rng.standard_normal(3), rng.standard_normal(3)
    estimator.estimator_start(est, p0, v0)
    ref = ReferenceEstimator(p0, v0, dt=est[estimator.E_DT], q_acc=config.process_noise_acc,
                             q_bias=config.process_noise_bias, r=config.position_noise, gravity=G,
                             counts_per_g=2048.0, p0=config.initial_variance)
    for step in range(400):
        counts = rng.normal(0.0, 3000.0, 3)
        rotation = _random_rotation(rng)
        estimator.estimator_predict(est, counts, rotation.ravel(), 0)
        ref.predict(counts, rotation)
        if step % 7 == 0:
            z = rng.standard_normal(3)
            est[estimator.E_Z:estimator.E_Z + 3] = z
            est[estimator.E_NEW] = 1.0
            estimator.estimator_update(est)
            ref.update(z)
    np.testing.assert_allclose(est[estimator.E_X:estimator.E_X + 9], ref.x, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(est[estimator.E_P:estimator.E_P + 81].reshape(9, 9), ref.P, rtol=1e-9, atol=1e-12)


def test_an_exact_accelerometer_at_rest_keeps_the_estimate_and_a_constant_bias_is_learnt():
    """Level and at rest the accelerometer reads -g on z (FRD; +2048 counts FLU): the estimate
    stays put.  With a constant bias b on the reading the position updates make the bias state
    converge to b (it is observable through the position), and the position error decays."""
    est = _packed()
    estimator.estimator_start(est, np.zeros(3), np.zeros(3))
    level = np.eye(3).ravel()
    rest = np.array([0.0, 0.0, 2048.0])
    for k in range(2000):
        estimator.estimator_step(est, k * 4, np.zeros(3), np.zeros(3), rest, level, 0)
    assert np.max(np.abs(est[estimator.E_X:estimator.E_X + 6])) < 1e-12
    bias = np.array([0.3, -0.2, 0.5])  # [m/s^2] on the FRD reading
    biased = rest + np.array([bias[0], -bias[1], -bias[2]]) / G * 2048.0
    for k in range(2000, 2000 + 60 * 500):
        estimator.estimator_step(est, k * 4, np.zeros(3), np.zeros(3), biased, level, 0)
    np.testing.assert_allclose(est[estimator.E_X + 6:estimator.E_X + 9], bias, atol=0.01)
    assert np.max(np.abs(est[estimator.E_X:estimator.E_X + 3])) < 0.01


def test_messages_arrive_at_the_motion_capture_rate_with_their_delay():
    config = EstimatorConfig(kind="ekf", mocap_rate_hz=25.0, mocap_delay_s=0.005)
    est = _packed(config)
    estimator.estimator_start(est, np.zeros(3), np.zeros(3))
    seen = []
    for k in range(400):
        estimator.estimator_record(est, k, np.array([k, 0.0, 0.0]), np.zeros(3))
        if est[estimator.E_NEW]:
            seen.append((k, est[estimator.E_Z]))
            est[estimator.E_NEW] = 0.0
    assert [k for k, _ in seen] == [0, 80, 160, 240, 320]  # 2 kHz / 25 Hz
    assert [z for k, z in seen[1:]] == [k - 10 for k, _ in seen[1:]]  # 5 ms = 10 INDI steps old


@pytest.mark.parametrize("bad", [dict(kind="gps"), dict(mocap_rate_hz=0.0), dict(position_noise=(0.1, 0.1)),
                                 dict(position_noise=(0.1, -1.0, 0.1)), dict(mocap_delay_s=-0.01)])
def test_bad_estimator_settings_are_refused(bad):
    with pytest.raises(ValueError, match="estimator"):
        EstimatorConfig(**{"kind": "ekf", **bad})


def test_a_motion_capture_rate_that_does_not_divide_the_indi_rate_is_refused():
    with pytest.raises(ValueError, match="mocap_rate_hz"):
        IndiflightProfile(estimator=EstimatorConfig(kind="ekf", mocap_rate_hz=30.0))


# ---- the ESC command path

def test_the_esc_path_sends_the_airframes_motor_command_as_a_dshot_value_and_returns_its_speed():
    params = esc.pack_esc(True, TUDELFT_3INCH)
    low = 48 + 0.055 * 1999
    assert params[esc.C_LOW] == pytest.approx(157.945) and params[esc.C_HIGH] == 2047
    rng = np.random.default_rng(1)
    commands = rng.uniform(300.0, 4300.0, (200, 4))
    for row in commands:
        raw = row.copy()
        esc.esc_command(params, raw)
        d = np.clip(TUDELFT_3INCH.motor_command(row), 0.0, 1.0)
        dshot = np.rint(low + d * (2047 - low))
        np.testing.assert_array_equal(params[esc.C_DSHOT:esc.C_DSHOT + 4], dshot)
        np.testing.assert_allclose(raw, TUDELFT_3INCH.steady_rotor_speed((dshot - low) / (2047 - low)), rtol=1e-12)
    # one DShot step at hover is about 1.8 rad/s; the idle floor and the top speed bound the output
    hover = TUDELFT_3INCH.hover_rotor_speed()
    raw = np.array([hover, 0.0, 1e4, hover + 0.5])
    esc.esc_command(params, raw)
    assert abs(raw[0] - hover) < 1.0
    # the range's bottom is DShot 158 (157.945 rounded): idle plus one rounding
    assert raw[1] == pytest.approx(TUDELFT_3INCH.steady_rotor_speed((158 - low) / (2047 - low)), rel=1e-12)
    assert 0 < raw[1] - TUDELFT_3INCH.idle_rotor_speed < 20
    assert raw[2] == pytest.approx(TUDELFT_3INCH.max_rotor_speed)
    step = TUDELFT_3INCH.steady_rotor_speed((params[esc.C_DSHOT] + 1 - low) / (2047 - low)) - raw[0]
    assert 1.5 < step < 2.2


def test_the_esc_path_off_changes_nothing_and_needs_an_esc_model_when_on():
    raw = np.array([1000.0, 1100.0, 1200.0, 1300.0])
    esc.esc_command(esc.pack_esc(False), raw)
    assert raw.tolist() == [1000.0, 1100.0, 1200.0, 1300.0]
    with pytest.raises(ValueError, match="ESC command path needs"):
        esc.pack_esc(True, PAPER)
    with pytest.raises(ValueError, match="esc_command_path"):
        IndiflightProfile(esc_command_path=1)


# ---- in the real chain's compiled loop

def _fly(profile, trajectory="hover", duration_s=6.0, seed=2):
    from mjcsd.flight import fly_compiled
    from mjcsd.tasks.quadrotor import FlightConfig

    return fly_compiled(FlightConfig(trajectory=trajectory, duration_s=duration_s), seed, chain=profile,
                        parameters=TUDELFT_3INCH)


def test_the_estimator_in_the_loop_flies_its_estimate_and_logs_it():
    record = _fly(IndiflightProfile(estimator=EstimatorConfig(kind="ekf")))
    assert record.outcome == "tracked"
    true = record.log["position_ned"]
    estimate = record.log["estimate_position"]
    error = np.sqrt(np.mean((estimate - true) ** 2, axis=0))
    assert np.all(error < 0.02) and np.all(error > 1e-5)  # an estimate, not the truth
    assert np.sqrt(np.mean(record.log["position_error_m"] ** 2)) < 0.05
    assert record.metadata["controller"]["estimator"]["kind"] == "ekf"


def test_a_biased_accelerometer_moves_the_craft_by_what_the_estimate_believes():
    """A zero-g offset on the chip's z reading: the estimate is corrected by motion capture, so
    the craft holds its height; the bias state takes up the offset (in m/s^2, FRD: the chip's
    FLU offset b g on z is -b g on FRD z)."""
    from mjcsd.systems.indiflight import Accelerometer

    offset = 0.05  # [g]
    profile = IndiflightProfile(estimator=EstimatorConfig(kind="ekf"), accelerometer=Accelerometer(offset_g=(0, 0, offset)))
    record = _fly(profile, duration_s=20.0)
    assert record.outcome == "tracked"
    bias = record.log["estimate_acc_bias"][-1]
    assert bias[2] == pytest.approx(-offset * G, rel=0.1)
    assert record.log["position_error_m"][-1] < 0.01  # holds its reference at the end
    dip = np.max(np.abs(record.log["position_ned"][:, 2] - record.log["position_ned"][0, 2]))
    assert 0.005 < dip < 0.2  # while the bias is being learnt the craft moves, by centimetres


def test_the_esc_path_in_the_loop_logs_dshot_values_at_the_hover_command():
    record = _fly(IndiflightProfile(esc_command_path=True))
    assert record.outcome == "tracked"
    dshot = record.log["esc_dshot"][len(record.time) // 2:]
    low = 48 + 0.055 * 1999
    expected = low + TUDELFT_3INCH.motor_command(TUDELFT_3INCH.hover_rotor_speed()) * (2047 - low)
    assert np.all(dshot == np.rint(dshot))
    assert abs(np.median(dshot) - expected) < 15
    assert np.median(record.log["rotor_speeds"]) == pytest.approx(TUDELFT_3INCH.hover_rotor_speed(), rel=0.01)


def test_without_the_new_stages_the_log_columns_are_zero():
    record = _fly(IndiflightProfile(), duration_s=1.0)
    assert not record.log["esc_dshot"].any() and not record.log["estimate_position"].any()


# ---- the real logs: which estimator did the craft fly?

def _real_logs():
    import os

    folder = Path(os.environ.get("MJCSD_REAL_LOGS", Path(__file__).resolve().parent.parent.parent / "shared" / "real-logs"))
    logs = sorted(folder.glob("LOG002*.BFL"))
    if not logs:
        pytest.skip(f"the public real logs are not at {folder} (set MJCSD_REAL_LOGS)")
    return logs


def test_the_replayed_estimator_with_the_firmware_default_fits_the_iros_logs_better_than_the_cinerat_diff():
    """On each IROS 2024 log, the estimator replayed on the log's own accelerometer, attitude and
    motion capture reproduces the logged ``pos`` closer on every axis with the firmware's default
    measurement variance (0.001 m^2) than with the September 2024 CLI diff's (0.5 / 4 m^2)."""
    from mjcsd.identification.estimator_replay import replay
    from mjcsd.logs import read_log

    for path in _real_logs():
        log = read_log(path)[0]
        default = replay(log, EstimatorConfig(kind="ekf"))
        cinerat = replay(log, CINERAT_2024_ESTIMATOR)
        assert default.messages > 100
        assert np.all(default.rms_m() < cinerat.rms_m()), path.name
        assert np.all(default.rms_m() < 0.2), path.name
