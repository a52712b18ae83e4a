"""Same seed, same flight: properties of short quadrotor flights by default, and (``-m slow``)
their numbers against a golden file; plus the fast paths of the loop against the straightforward
numpy formulations they replace.

The flights are listed in tests/regression_flights.py.  The default suite checks what holds
without any recorded number: the same seed gives the identical record and another seed another
one; rotor commands and speeds stay within the rotor limits; the outcome is the one the paper's
criteria give on the logged state (position error over 30 m or |roll| or |pitch| over 90 deg;
the flight that tumbles is caught at the first step that breaks a limit and ends there); AC1 is
NaN for its warm-up and in [-1, 1] after.  That the compiled loop flies these flights as the
Python path does is tests/test_flight_kernel.py (`test_regression_flights_equal_the_python_path`,
`test_vibration_flights_equal_the_python_path`).

The golden file, tests/golden/flight_regression.json, holds numbers recorded from flights of the
code as it was *before* the speed-ups of the flight loop, on x86-64 with numpy 2.4 and MuJoCo 4.0.
They are not physics: they pin the behaviour, so that a change meant only to make the loop
faster cannot change a flight unnoticed.  `test_flight_matches_the_golden_file` (marked slow:
``pytest -m slow tests/test_flight_regression.py``) requires agreement to 1e-9 relative.  A change
that is meant to change behaviour regenerates the file and says so:

    .venv/bin/python tests/regenerate_golden.py
"""

from __future__ import annotations

import functools
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from mjcsd.control.indi import _Biquad, butterworth_lowpass
from mjcsd.episode import _all_finite, _as_signal_row
from mjcsd.tasks.quadrotor import ATTITUDE_LIMIT_DEG, POSITION_ERROR_LIMIT_M, FlightConfig, position_error
from mjcsd.studies.vibration.config import VibrationCondition
from mjcsd.trajectories import AscendingSpiral, LemniscateOfGerono

sys.path.insert(0, str(Path(__file__).resolve().parent))
import regression_flights as flights  # noqa: E402

RTOL = 1e-9

# Every flight once: (kind, options, seed, duration [s], the outcome the case is built to show).
CASES = ([("flight", options, seed, duration, outcome) for options, seed, duration, outcome in flights.FLIGHTS]
         + [("vibration", options, seed, duration, "tracked")
            for options, seed, duration in flights.VIBRATION_FLIGHTS])
CASE_IDS = flights.FLIGHT_IDS + flights.VIBRATION_IDS


def _fly(kind: str, options: dict, seed: int, duration: float):
    fly = flights.fly_flight if kind == "flight" else flights.fly_vibration_flight
    return fly(options, seed, duration)


@functools.cache
def _record(index: int, seed: int):
    """The record of CASES[index] at `seed`, flown once per test session (tests must not change it)."""
    kind, options, _, duration, _ = CASES[index]
    return _fly(kind, options, seed, duration)


def _config(kind: str, options: dict, duration: float) -> FlightConfig:
    if kind == "flight":
        return FlightConfig(duration_s=duration, **options)
    return VibrationCondition(duration_s=duration, **options).flight_config()


def _assert_same_record(a, b) -> None:
    assert (a.outcome, a.failure_time_s, a.failure_reason) == (b.outcome, b.failure_time_s, b.failure_reason)
    assert list(a.log) == list(b.log)
    for name in a.log:
        np.testing.assert_array_equal(a.log[name], b.log[name], err_msg=name)
    np.testing.assert_array_equal(a.time, b.time)
    np.testing.assert_array_equal(a.ac1, b.ac1)
    np.testing.assert_array_equal(a.monitored, b.monitored)
    assert a.metadata == b.metadata


@pytest.mark.parametrize("index", range(len(CASES)), ids=CASE_IDS)
def test_the_same_seed_gives_the_identical_record(index):
    kind, options, seed, duration, _ = CASES[index]
    _assert_same_record(_record(index, seed), _fly(kind, options, seed, duration))


@pytest.mark.parametrize("index", range(len(CASES)), ids=CASE_IDS)
def test_another_seed_gives_another_record(index):
    seed = CASES[index][2]
    one, other = _record(index, seed), _record(index, seed + 1)
    for name in ("position_ned", "rotor_speeds_measured", "rotor_commands"):
        rows = min(len(one.log[name]), len(other.log[name]))
        assert not np.array_equal(one.log[name][:rows], other.log[name][:rows]), name


@pytest.mark.parametrize("index", range(len(CASES)), ids=CASE_IDS)
def test_rotor_commands_and_speeds_stay_within_the_rotor_limits(index):
    kind, options, seed, duration, _ = CASES[index]
    limits = _config(kind, options, duration).rotor_limits()
    record = _record(index, seed)
    slack = 1e-9 * limits.omega_max  # round-off of the first-order motor's closed form
    for name in ("rotor_commands", "rotor_speeds"):
        values = record.log[name]
        assert np.isfinite(values).all(), name
        assert values.min() >= limits.omega_min - slack, name
        assert values.max() <= limits.omega_max + slack, name


@pytest.mark.parametrize("index", range(len(CASES)), ids=CASE_IDS)
def test_the_outcome_is_the_papers_criteria_on_the_logged_state(index):
    """Loss of control at the first logged step past 30 m of position error or 90 deg of roll or pitch."""
    kind, options, seed, duration, outcome = CASES[index]
    record = _record(index, seed)
    log = record.log
    error = position_error(log["position_ned"], log["reference_position_ned"])
    np.testing.assert_allclose(log["position_error_m"], error, rtol=1e-12, atol=1e-12)
    attitude = np.abs(log["euler"][:, :2]).max(axis=1)
    broken = (~(error <= POSITION_ERROR_LIMIT_M)) | (attitude > math.radians(ATTITUDE_LIMIT_DEG))
    control_dt = record.metadata["controller"]["control_dt"]  # the record is logged every controller step
    rows = round(duration / control_dt)
    np.testing.assert_allclose(record.time, control_dt * np.arange(1, len(record.time) + 1), rtol=1e-12)
    assert record.outcome == outcome
    if outcome == "tracked":
        assert not broken.any()
        assert record.failure_time_s is None and len(record.time) == rows
        assert record.metadata.get("loc_criterion") is None
    else:  # caught at the first step that breaks a limit, and the record ends there
        assert broken[-1] and not broken[:-1].any()
        assert len(record.time) < rows
        assert record.failure_time_s == record.time[-1]
        criterion = "position_error" if not error[-1] <= POSITION_ERROR_LIMIT_M else "attitude"
        assert record.metadata["loc_criterion"] == criterion
        for name, values in log.items():
            assert np.isfinite(values).all(), name  # a loss of control, not a numerical divergence


@pytest.mark.parametrize("index", range(len(CASES)), ids=CASE_IDS)
def test_ac1_is_nan_for_its_warm_up_and_a_correlation_after(index):
    """After the warm-up, AC1 is in [-1, 1]; NaN only in a window where that rotor was commanded to
    a rotor limit (pinned at idle, its telemetry repeats one value: a window without variance)."""
    kind, options, seed, duration, outcome = CASES[index]
    limits = _config(kind, options, duration).rotor_limits()
    record = _record(index, seed)
    settings = record.indicator
    warm_up = settings.detrend_window - 1 + settings.window - 1
    assert np.isnan(record.ac1[:warm_up]).all()
    after = record.ac1[warm_up:]
    assert (np.abs(after[np.isfinite(after)]) <= 1.0 + 1e-12).all()
    for k, channel in zip(*np.nonzero(np.isnan(record.ac1))):
        if k >= warm_up:
            commands = record.log["rotor_commands"][k - warm_up:k + 1, channel]
            slack = 1e-9 * limits.omega_max
            at_limit = (commands <= limits.omega_min + slack) | (commands >= limits.omega_max - slack)
            assert at_limit.any(), (k, channel)
    if outcome == "tracked":
        assert np.isfinite(after).all()


def test_the_golden_file_lists_the_regression_flights():
    """Flights added or changed in regression_flights.py need the golden file regenerated."""
    listed = [{key: case[key] for key in ("kind", "id", "options", "seed", "duration_s")}
              for case in flights.load_golden()]
    assert listed == flights.golden_cases(), f"regenerate it: {flights.REGENERATE_COMMAND}"


@pytest.mark.slow
@pytest.mark.parametrize("case", flights.load_golden(), ids=lambda case: case["id"])
def test_flight_matches_the_golden_file(case):
    expected = case["numbers"]
    got = flights.numbers(flights.fly_case(case))
    assert list(got) == list(expected)
    assert got["outcome"] == expected["outcome"]
    assert got["rows"] == expected["rows"]
    if expected["failure_time_s"] is None:
        assert got["failure_time_s"] is None
    else:
        assert got["failure_time_s"] == pytest.approx(expected["failure_time_s"], abs=1e-9)
    for key in expected:
        if key not in ("outcome", "rows", "failure_time_s"):
            assert got[key] == pytest.approx(expected[key], rel=RTOL, abs=0.0), key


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
