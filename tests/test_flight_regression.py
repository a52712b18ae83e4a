"""Same seed, same flight: regression values for the quadrotor closed loop, and the fast paths
of the loop checked against the straightforward numpy formulations they replace.

The REGRESSION VALUES below were recorded from flights of the code as it was *before* the
speed-ups of the flight loop (plant step, INDI controller, trajectory, episode loop were moved
onto Python floats), on x86-64 with numpy 2.4 and MuJoCo 4.0.  They are not physics: they pin the
behaviour, so that a change meant only to make the loop faster cannot change a flight unnoticed.
A flight is causal, so each short flight here is the first part of the 20 s flight it was cut
from.  Every number must agree to 1e-9 relative (on the recording platform they agree to the
bit); a change that is meant to change behaviour re-records them and says so.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mjcsd import indicators
from mjcsd.control.indi import _Biquad, butterworth_lowpass
from mjcsd.episode import _all_finite, _as_signal_row
from mjcsd.studies.quadrotor import FlightConfig, fly
from mjcsd.studies.vibration import VibrationCondition, fly_vibration
from mjcsd.trajectories import AscendingSpiral, LemniscateOfGerono

RTOL = 1e-9

# (FlightConfig options, seed, duration [s]) -> outcome, failure time [s] and numbers of the record.
FLIGHTS = [
    (dict(trajectory="hover"), 0, 2.0, "tracked", None, {
        "rows": 500,
        "final_position": [-0.002741374400781276, 0.0009072137037617282, -1.9992379770021413],
        "final_rotor_commands": [1127.214698061199, 1082.9487157885699, 1075.6493600216077, 1123.1101236367192],
        "sum_rotor_speeds_measured": 2207077.487653313, "sum_body_rates": -0.28513505470469724,
        "sum_position_error": 0.9515558382035063, "median_ac1_rotor3": 0.6004573290835361}),
    (dict(trajectory="lemniscate", loss_of_effectiveness=0.2), 1, 2.0, "tracked", None, {
        "rows": 500,
        "final_position": [1.9326413534937241, 1.7844686332620576, -1.9937293702770702],
        "final_rotor_commands": [1136.3025073089389, 1076.5447161654054, 1206.8364115792585, 1141.864758829296],
        "sum_rotor_speeds_measured": 2291392.584227488, "sum_body_rates": -50.823656754119256,
        "sum_position_error": 6.422491586718924, "median_ac1_rotor3": 0.5965062202328524}),
    # Loses control: the limit pins the weak rotor, the craft spins up and tumbles.
    (dict(trajectory="spiral", loss_of_effectiveness=0.9, omega_max=1800.0), 1, 8.0, "loss_of_control", 7.26, {
        "rows": 1815,
        "final_position": [3.8252730308471268, 1.3550910989249045, -4.642630445583508],
        "final_rotor_commands": [1674.968645218854, 300.0000000000008, 1800.0, 1698.3739703196247],
        "sum_rotor_speeds_measured": 9848642.316462822, "sum_body_rates": 21268.316175062173,
        "sum_position_error": 495.8118158645211, "median_ac1_rotor3": -0.15874318671798582}),
    (dict(trajectory="lemniscate", loss_of_effectiveness=0.5, esc_telemetry=False), 0, 2.0, "tracked", None, {
        "rows": 500,
        "final_position": [1.9291480550426754, 1.785424916393157, -1.9876795303335157],
        "final_rotor_commands": [1228.0598669611009, 974.4730358642254, 1401.3069857691878, 1221.831495110172],
        "sum_rotor_speeds_measured": 2424461.3321636366, "sum_body_rates": -52.13885886756732,
        "sum_position_error": 17.30958818281264, "median_ac1_rotor3": 0.620449797175961}),
    (dict(trajectory="spiral", loss_of_effectiveness=0.8, allocation="least-squares"), 0, 2.0, "tracked", None, {
        "rows": 500,
        "final_position": [2.0281975689127316, 0.7789852661735872, -2.247859638212396],
        "final_rotor_commands": [1434.637152118688, 787.686573669645, 1788.8116640588596, 1426.3522189824216],
        "sum_rotor_speeds_measured": 2674441.6858989354, "sum_body_rates": 99.27335464505475,
        "sum_position_error": 45.90038068105022, "median_ac1_rotor3": 0.30178294755987617}),
    # The fault strikes mid-flight, at 5 s.
    (dict(trajectory="lemniscate", loss_of_effectiveness=0.9, fault_start_s=5.0), 0, 6.0, "tracked", None, {
        "rows": 1500,
        "final_position": [-0.3301431154421997, -0.037897872911878835, -1.8900061256810126],
        "final_rotor_commands": [1461.009176793721, 593.7807067212527, 1947.1093771935994, 1450.1071119514365],
        "sum_rotor_speeds_measured": 7075311.041698048, "sum_body_rates": 47.31006843178894,
        "sum_position_error": 68.20514078158813, "median_ac1_rotor3": 0.5758284780916986}),
]

# Blade imbalance at 4 kHz physics, with and without the gyro filter (VibrationCondition options).
VIBRATION_FLIGHTS = [
    (dict(trajectory="hover", loss_of_effectiveness=0.2, imbalance_scale=1.0, gyro_filter=True), 0, 0.4, {
        "rows": 100,
        "final_position": [-0.005959312632573979, -0.006804296155649336, -1.9907256327618883],
        "final_rotor_commands": [1115.64586792385, 1115.6158610361283, 1232.3858324372948, 1100.0255264494692],
        "sum_rotor_speeds_measured": 452869.04380236723, "sum_body_rates": -0.4533918490657691,
        "sum_position_error": 0.607130343428292, "median_ac1_rotor3": 0.507868344591513}),
    (dict(trajectory="lemniscate", loss_of_effectiveness=0.5, imbalance_scale=2.0, gyro_filter=False), 1, 0.4, {
        "rows": 100,
        "final_position": [-0.008081522680214375, -0.008855467185954615, -1.9456057149792727],
        "final_rotor_commands": [1491.5056930687892, 641.8815332042649, 1172.5229541565611, 1486.569512970657],
        "sum_rotor_speeds_measured": 467828.51112497225, "sum_body_rates": 2.784062001413627,
        "sum_position_error": 2.5032219665334674, "median_ac1_rotor3": 0.7483527592903105}),
]


def _numbers(record) -> dict:
    """The regression numbers of a flight record (see the tables above)."""
    log = record.log
    ac1 = record.ac1[:, 2]
    return {
        "rows": len(record.time),
        "final_position": log["position_ned"][-1].tolist(),
        "final_rotor_commands": log["rotor_commands"][-1].tolist(),
        "sum_rotor_speeds_measured": float(log["rotor_speeds_measured"].sum()),
        "sum_body_rates": float(log["body_rates"].sum()),
        "sum_position_error": float(log["position_error_m"].sum()),
        "median_ac1_rotor3": float(indicators.median_ac1(ac1)) if np.isfinite(ac1).any() else None,
    }


def _assert_numbers(got: dict, expected: dict) -> None:
    assert got["rows"] == expected["rows"]
    for key in expected:
        if key != "rows":
            assert got[key] == pytest.approx(expected[key], rel=RTOL, abs=0.0), key


@pytest.mark.parametrize("options, seed, duration, outcome, failure_time, expected", FLIGHTS,
                         ids=[f"{o['trajectory']}-{s}-{i}" for i, (o, s, *_) in enumerate(FLIGHTS)])
def test_flight_matches_its_regression_values(options, seed, duration, outcome, failure_time, expected):
    record = fly(FlightConfig(duration_s=duration, **options), seed)
    assert record.outcome == outcome
    if failure_time is None:
        assert record.failure_time_s is None
    else:
        assert record.failure_time_s == pytest.approx(failure_time, abs=1e-9)
    _assert_numbers(_numbers(record), expected)


@pytest.mark.parametrize("options, seed, duration, expected", VIBRATION_FLIGHTS, ids=["filtered", "unfiltered"])
def test_vibration_flight_matches_its_regression_values(options, seed, duration, expected):
    record, _ = fly_vibration(VibrationCondition(duration_s=duration, **options), seed)
    assert record.outcome == "tracked"
    _assert_numbers(_numbers(record), expected)


# --- fast paths against the straightforward formulations --------------------------------------

def _numpy_biquad(b, a, inputs):
    """The filter bank as it was: transposed direct form II on numpy vectors."""
    x0 = inputs[0]
    s2 = (b[2] - a[2]) * x0
    s1 = (b[1] - a[1]) * x0 + s2
    outputs = []
    for x in inputs:
        y = b[0] * x + s1
        s1 = b[1] * x - a[1] * y + s2
        s2 = b[2] * x - a[2] * y
        outputs.append(y)
    return np.array(outputs)


def test_float_biquad_is_the_numpy_biquad_to_the_bit():
    b, a = butterworth_lowpass(20.0, 250.0)
    inputs = np.random.default_rng(3).normal(1000.0, 50.0, (300, 7))
    bank = _Biquad(b, a, channels=7)
    bank.settle(inputs[0].tolist())
    outputs = np.array([bank(x.tolist()) for x in inputs])
    np.testing.assert_array_equal(outputs, _numpy_biquad(b, a, inputs))


def _plain_compose(start, curve, rate, acc, jerk):
    """The chain rule as `_compose` first wrote it: the 4 x 4 product, then the start added."""
    chain = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, rate, 0.0, 0.0], [0.0, acc, rate * rate, 0.0],
                      [0.0, jerk, 3.0 * rate * acc, rate**3]])
    out = chain @ np.array(curve)
    out[0] += start
    return out


@pytest.mark.parametrize("trajectory", [
    LemniscateOfGerono(), LemniscateOfGerono(speed_reading="mean"), LemniscateOfGerono(speed_reading="constant"),
    AscendingSpiral(), AscendingSpiral(start=(1.5, -2.0, -3.0))],
    ids=["lemniscate-peak", "lemniscate-mean", "lemniscate-constant", "spiral", "spiral-elsewhere"])
def test_trajectory_samples_are_the_plain_chain_rule_product_to_the_bit(trajectory, monkeypatch):
    """`_compose` adds the start before its matrix product: the same numbers, signs of zero included."""
    from mjcsd import trajectories

    calls = []
    compose = trajectories._compose

    def both(start, curve, rate, acc, jerk, yaw):
        calls.append((_plain_compose(start, curve, rate, acc, jerk), compose(start, curve, rate, acc, jerk, yaw)))
        return calls[-1][1]

    monkeypatch.setattr(trajectories, "_compose", both)
    for t in np.linspace(0.0, 12.0, 301).tolist():
        trajectory.sample(t)
    assert len(calls) == 301
    for plain, sample in calls:
        got = np.array([sample.position, sample.velocity, sample.acceleration, sample.jerk])
        np.testing.assert_array_equal(got, plain)
        np.testing.assert_array_equal(np.signbit(got), np.signbit(plain))


@pytest.mark.parametrize("command", [
    np.array([1.0, 2.0, 3.0, 4.0]), np.array([1.0, np.nan]), np.array([1.0, np.inf]), np.array([1e308, 1e308]),
    1.0, math.inf, math.nan, np.float64(2.0), np.array(3.0), [1.0, 2.0], np.array([[1.0, np.nan]]), np.array([1, 2]),
    np.array([1.0, 2.0], dtype=np.float32)])
def test_all_finite_agrees_with_numpy(command):
    assert _all_finite(command) == bool(np.all(np.isfinite(command)))


@pytest.mark.parametrize("value", [np.array([1.0, 2.0]), np.array(3.0), 4.0, [5.0, 6.0], np.array([1, 2]),
                                   np.array([[1.0, 2.0]]), np.array([1.0], dtype=np.float32)])
def test_signal_row_is_atleast_1d_of_asarray(value):
    expected = np.atleast_1d(np.asarray(value, dtype=float))
    got = _as_signal_row(value)
    assert got.dtype == expected.dtype and got.shape == expected.shape
    np.testing.assert_array_equal(got, expected)
    assert (got is value) == (expected is value)  # the same object back exactly when numpy gives it back
