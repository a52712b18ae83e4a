"""The safe mode of the compiled flight loop (`mjcsd.flight.monitor.SafeMode`): the reference on a
warped time after the monitor's alarm.

References: the warp's rate integrated numerically (scipy.integrate.quad), the trajectories'
analytic samples (`mjcsd.trajectories`, `Trajectory.sample`) at the warped time with the chain
rule written out, finite differences of the analytic warped position, and the flight without
the safe mode (to the bit up to the alarm).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate

from mjcsd import indicators
from mjcsd.flight import fly_compiled
from mjcsd.flight.monitor import FlightMonitor, SafeMode, time_warp, warped_reference
from mjcsd.tasks.quadrotor import FlightConfig
from mjcsd.trajectories import AscendingSpiral, Hover, LemniscateOfGerono, sample_table

DT = 1.0 / 250.0

import sys  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_flight_monitor import rule  # noqa: E402


def warped_rate(speed_fraction: float, transition: float, elapsed: float) -> float:
    """tau'(t) as the safe mode states it: 1 falling linearly to f over T, then f."""
    if transition > 0.0 and elapsed < transition:
        return 1.0 - (1.0 - speed_fraction) * elapsed / transition
    return speed_fraction


@pytest.mark.parametrize("speed_fraction, transition", [(0.3, 0.5), (0.0, 1.0), (0.5, 0.0), (0.0, 0.0), (0.9, 2.0)])
def test_the_warp_is_the_integral_of_its_rate(speed_fraction, transition):
    for elapsed in np.linspace(0.0, 3.0, 31):
        sigma, rate, rate_dot = time_warp(speed_fraction, transition, elapsed)
        integral, _ = integrate.quad(lambda s: warped_rate(speed_fraction, transition, s), 0.0, elapsed,
                                     points=[transition] if 0 < transition < elapsed else None)
        assert sigma == pytest.approx(integral, abs=1e-12)
        assert rate == pytest.approx(warped_rate(speed_fraction, transition, elapsed), abs=1e-15)
        expected_dot = -(1.0 - speed_fraction) / transition if 0.0 <= elapsed < transition else 0.0
        assert rate_dot == pytest.approx(expected_dot, abs=1e-15)
        assert sigma <= elapsed + 1e-15  # tau <= t: the reference table covers it
    assert time_warp(speed_fraction, transition, 0.0)[0:2] == (0.0, 1.0 if transition > 0 else speed_fraction)
    if speed_fraction == 0.0:  # stops on the path, half the transition after the alarm
        assert time_warp(0.0, transition, transition + 5.0)[0] == pytest.approx(transition / 2.0, abs=1e-15)


def analytic_warped(trajectory, alarm_time: float, t: float, speed_fraction: float, transition: float):
    """The trajectory's analytic sample at tau(t), chained: (14,) as the reference table's rows."""
    sigma, rate, rate_dot = time_warp(speed_fraction, transition, t - alarm_time)
    sample = trajectory.sample(alarm_time + sigma)
    return np.concatenate([
        sample.position, sample.velocity * rate, sample.acceleration * rate ** 2 + sample.velocity * rate_dot,
        sample.jerk * rate ** 3 + 3.0 * sample.acceleration * rate * rate_dot,
        [sample.yaw, sample.yaw_rate * rate]])


def _kernel_references(table, alarm_row, rows, speed_fraction, transition):
    out = np.empty((len(rows), 14))
    for i, row in enumerate(rows):
        warped_reference(table, DT, alarm_row, row, speed_fraction, transition, out[i])
    return out


TRAJECTORIES = [LemniscateOfGerono(), LemniscateOfGerono(speed_reading="mean"), AscendingSpiral(), Hover()]


@pytest.mark.parametrize("trajectory", TRAJECTORIES, ids=["lemniscate", "lemniscate-mean", "spiral", "hover"])
@pytest.mark.parametrize("speed_fraction, transition", [(0.4, 0.5), (0.0, 1.0), (0.6, 0.0)])
def test_the_warped_reference_is_the_analytic_trajectory_at_the_warped_time(trajectory, speed_fraction, transition):
    steps = 2000  # 8 s
    table = sample_table(trajectory, DT * np.arange(steps + 1))
    table.flags.writeable = False  # as the loop hands it over
    alarm_row = 437  # in the start's phase ramp (0..3 s), where the derivatives change fastest
    rows = np.arange(alarm_row, steps + 1)
    kernel = _kernel_references(table, alarm_row, rows, speed_fraction, transition)
    analytic = np.array([analytic_warped(trajectory, alarm_row * DT, row * DT, speed_fraction, transition)
                         for row in rows])
    # The interpolation's error bounds (module docstring): cubic Hermite dt^4 / 384 max |f''''| for
    # position, velocity, acceleration (f'''' the 4th, 5th, 6th derivative), linear dt^2 / 8 max |f''|
    # for the jerk (f'' the 5th derivative); the derivatives estimated from a fine analytic table.
    fine = sample_table(trajectory, np.arange(0.0, 8.0, 1e-3))
    snap = np.gradient(fine[:, 9:12], 1e-3, axis=0)
    d5 = np.gradient(snap, 1e-3, axis=0)
    d6 = np.gradient(d5, 1e-3, axis=0)
    peak = [float(np.abs(d).max()) for d in (snap, d5, d6)]
    bounds = {"position": DT ** 4 / 384 * peak[0], "velocity": DT ** 4 / 384 * peak[1],
              "acceleration": DT ** 4 / 384 * peak[2], "jerk": DT ** 2 / 8 * peak[1]}
    columns = {"position": slice(0, 3), "velocity": slice(3, 6), "acceleration": slice(6, 9), "jerk": slice(9, 12)}
    for name, columns_of in columns.items():
        error = np.abs(kernel[:, columns_of] - analytic[:, columns_of]).max()
        # x2 for the estimate of the derivatives, + 1e-12 of round-off (the hover's bound is 0)
        assert error <= 2.0 * bounds[name] + 1e-12, (name, error, bounds[name])
    np.testing.assert_allclose(kernel[:, 12:14], analytic[:, 12:14], rtol=0.0, atol=1e-12)
    np.testing.assert_array_equal(kernel[0, 0:3], table[alarm_row, 0:3])  # the reference does not jump
    if transition > 0:  # nor does its velocity (the rate starts at 1)
        np.testing.assert_array_equal(kernel[0, 3:6], table[alarm_row, 3:6])


@pytest.mark.parametrize("speed_fraction, transition", [(0.4, 0.5), (0.0, 1.0)])
def test_the_chain_rule_matches_finite_differences_of_the_warped_position(speed_fraction, transition):
    trajectory = LemniscateOfGerono()
    steps = 1500
    table = sample_table(trajectory, DT * np.arange(steps + 1))
    alarm_row = 600
    rows = np.arange(alarm_row + 2, steps - 1)
    kernel = _kernel_references(table, alarm_row, rows, speed_fraction, transition)
    h = 1e-3
    t_a = alarm_row * DT

    def position(t):
        sigma = time_warp(speed_fraction, transition, t - t_a)[0]
        return trajectory.sample(t_a + sigma).position

    kinks = (t_a, t_a + transition)
    for i, row in enumerate(rows):
        t = row * DT
        if min(abs(t - kink) for kink in kinks) < 3 * h:
            continue  # tau'' jumps there: the differences straddle it
        p = [position(t + j * h) for j in (-2, -1, 0, 1, 2)]
        velocity = (p[3] - p[1]) / (2 * h)
        acceleration = (p[3] - 2 * p[2] + p[1]) / h ** 2
        jerk = (p[4] - 2 * p[3] + 2 * p[1] - p[0]) / (2 * h ** 3)
        np.testing.assert_allclose(kernel[i, 3:6], velocity, rtol=0.0, atol=1e-5)
        np.testing.assert_allclose(kernel[i, 6:9], acceleration, rtol=0.0, atol=1e-4)
        np.testing.assert_allclose(kernel[i, 9:12], jerk, rtol=0.0, atol=2e-2)


# Through the ESC telemetry model: with exact speeds the saturated rotor 3 reads a constant (AC1 NaN),
# and the rule below wants a rotor-3 AC1 that keeps setting records mid-flight.
RAMPED = FlightConfig(trajectory="lemniscate", loss_of_effectiveness=0.9, fault_start_s=1.0, fault_ramp_s=4.0,
                      duration_s=6.0, esc_telemetry=True)


def _mid_flight_rule(record):
    """A rule on the damaged rotor whose first alarm falls after the first quarter of the flight
    and at least 1 s before its end: its threshold half-way between a later record value of the
    batch AC1 and the largest one before it."""
    ac1 = indicators.resilience_indicator(record.monitored, 3, 24)[:, 2]
    running = np.fmax.accumulate(ac1)
    records = [i for i in range(len(ac1) // 4, len(ac1) - 250) if ac1[i] > running[i - 1]]
    assert records, "no later record of the AC1: pick another seed"
    index = records[0]
    alarm_rule = rule(0.5 * (running[index - 1] + ac1[index]), 1, 2)
    assert alarm_rule.first_alarm(ac1[:, None].repeat(4, axis=1)) == index
    return alarm_rule, index


def test_without_an_alarm_the_safe_mode_changes_nothing():
    plain = fly_compiled(RAMPED, 5)
    guarded = fly_compiled(RAMPED, 5, monitor=FlightMonitor(rule(2.0)), safe_mode=SafeMode(0.0, 0.5))
    assert guarded.metadata["alarm_index"] is None
    assert guarded.metadata["safe_mode"] == {"speed_fraction": 0.0, "transition_s": 0.5}
    for name, values in plain.log.items():
        assert np.array_equal(guarded.log[name], values, equal_nan=True), name
    assert guarded.outcome == plain.outcome


@pytest.mark.parametrize("speed_fraction, transition", [(0.3, 0.5), (0.0, 0.4), (0.5, 0.0)])
def test_after_the_alarm_the_flight_follows_the_warped_reference(speed_fraction, transition):
    plain = fly_compiled(RAMPED, 5)
    alarm_rule, index = _mid_flight_rule(plain)
    monitored = fly_compiled(RAMPED, 5, monitor=FlightMonitor(alarm_rule))
    guarded = fly_compiled(RAMPED, 5, monitor=FlightMonitor(alarm_rule),
                           safe_mode=SafeMode(speed_fraction, transition))
    assert monitored.metadata["alarm_index"] == guarded.metadata["alarm_index"] == index
    t_a = guarded.metadata["alarm_time_s"]
    assert t_a == guarded.time[index]
    # identical up to and with the alarm row (the safe mode acts from the next controller step on)
    for name, values in monitored.log.items():
        assert np.array_equal(guarded.log[name][:index + 1], values[:index + 1], equal_nan=True), name
    assert not np.array_equal(guarded.log["position_ned"][index + 2:], monitored.log["position_ned"][index + 2:])
    # after it, the reference the task checks is the trajectory's at tau(t)
    trajectory = RAMPED.make_trajectory()
    expected = np.array([analytic_warped(trajectory, t_a, t, speed_fraction, transition)[0:3]
                         for t in guarded.time[index:]])
    np.testing.assert_allclose(guarded.log["reference_position_ned"][index:], expected, rtol=0.0, atol=1e-9)
    if speed_fraction == 0.0:  # it stops on the path, transition / 2 after the alarm, and stays
        stopped = guarded.time >= t_a + transition
        stop = trajectory.sample(t_a + transition / 2).position
        np.testing.assert_allclose(guarded.log["reference_position_ned"][stopped], np.tile(stop, (stopped.sum(), 1)),
                                   rtol=0.0, atol=1e-9)


def test_the_safe_mode_is_checked():
    for bad in (dict(speed_fraction=1.0), dict(speed_fraction=-0.1), dict(speed_fraction=math.nan),
                dict(speed_fraction=0.5, transition_s=-1.0), dict(speed_fraction=0.5, transition_s=math.inf),
                dict(speed_fraction=True)):
        with pytest.raises(ValueError):
            SafeMode(**bad)
