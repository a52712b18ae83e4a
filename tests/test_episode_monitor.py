"""The resilience monitor inside run_episode (mjcsd.monitoring.EpisodeAlarm, the monitor hook) and
the cart-pole's on-alarm actions (mjcsd.control.cartpole_safe_mode).

References: the record's batch AC1 (`indicators.resilience_indicator`) for the streaming AC1, the
batch `AlarmRule.first_alarm` of that AC1 for the alarm time, a fresh NMPC built with the new
config / model for the mid-run switches, and runs without a monitor for "the monitor changes
nothing it is not asked to"."""

import math

import numpy as np
import pytest

from mjcsd import indicators
from mjcsd.control.cartpole_safe_mode import (
    FIRM_WEIGHTS,
    GENTLE_WEIGHTS,
    DriftTrackingNMPC,
    SwitchNMPCConfig,
    SwitchNMPCModel,
    find_nmpc,
)
from mjcsd.control.nmpc import CartPoleNMPC, NMPCConfig
from mjcsd.episode import run_episode
from mjcsd.indicators import IndicatorSettings
from mjcsd.monitoring import EpisodeAlarm, FirstOfAlarms, lead_time_s
from mjcsd.parameters.cartpole import CONTROL_HOLD_STEPS, CartPoleParameters, CartPoleSensing
from mjcsd.systems.cartpole import CARTPOLE_INDICATOR, CartPolePlant, CartPoleTask
from mjcsd.systems.cartpole_drift import ParameterDrift

D_DRIFT = ParameterDrift("destabilizing_amplifier", 6.0, start_s=0.0, duration_s=15.0)


class _Never:
    nominal_outcome = "stable"

    def reference(self, t):
        return None

    def failure(self, plant, t):
        return None


class _ReddeningPlant:
    """Three channels, each white noise through two first-order lags in series whose pole a grows
    during the run (from 0.05 to 0.95, at a different pace per channel): AC1 of each, after the
    moving-average detrending, rises from about -0.2 to about 0.85, channel by channel."""

    control_dt = 0.01
    rates = np.array([0.2, 0.9, 0.45])  # growth of a per second, per channel

    def reset(self, rng, **options):
        self._rng, self._y, self._z, self._k = rng, np.zeros(3), np.zeros(3), 0

    def observe(self):
        return self._z.copy()

    def step(self, command):
        a = np.minimum(0.05 + self.rates * self._k * self.control_dt, 0.95)
        self._y = a * self._y + self._rng.standard_normal(3)
        self._z = a * self._z + self._y
        self._k += 1

    def log_row(self):
        return {"z": self._z.copy()}

    def monitored(self):
        return self._z.copy()

    def numerics_ok(self):
        return True


class _Zero:
    def reset(self):
        pass

    def act(self, observation, reference, t):
        return 0.0


THREE = IndicatorSettings(detrend_window=3, window=24, channels=("a", "b", "c"))


def _cartpole(monitor=None, *, drift=D_DRIFT, seed=2, duration_s=16.0, controller=None):
    plant = CartPolePlant(CartPoleParameters(), CartPoleSensing(), drift=drift)
    return run_episode(plant, controller or CartPoleNMPC(), CartPoleTask(), duration_s=duration_s, seed=seed,
                       indicator=CARTPOLE_INDICATOR, hold_steps=CONTROL_HOLD_STEPS, monitor=monitor)


def _alarm_time(rule, record):
    row = rule.first_alarm(record.ac1)
    return None if row is None else float(record.time[row])


@pytest.fixture(scope="module")
def drifted_run():
    monitor = EpisodeAlarm(indicators.AlarmRule(threshold=0.95, consecutive=5), CARTPOLE_INDICATOR)
    return monitor, _cartpole(monitor)


def test_the_streaming_ac1_equals_the_records_batch_ac1(drifted_run):
    monitor, record = drifted_run
    assert record.outcome == "escaped"  # d 1 -> 6 over 15 s: the run crosses the edge
    assert monitor.ac1.shape == record.ac1.shape
    assert np.array_equal(np.isnan(monitor.ac1), np.isnan(record.ac1))
    np.testing.assert_allclose(monitor.ac1, record.ac1, rtol=0, atol=1e-9)


def test_the_alarm_time_is_the_batch_rule_on_the_records_ac1(drifted_run):
    monitor, record = drifted_run
    expected = _alarm_time(monitor.rule, record)
    assert expected is not None and expected < record.failure_time_s
    assert record.metadata["alarm_time_s"] == monitor.alarm_time_s == expected
    assert record.time[monitor.alarm_index] == expected
    assert lead_time_s(monitor.alarm_time_s, record.failure_time_s) == pytest.approx(record.failure_time_s - expected)


@pytest.mark.parametrize("threshold, consecutive, channel", [
    (0.3, 1, "max"), (0.6, 20, "max"), (0.6, 20, 0), (0.6, 20, 1), (0.6, 20, 2), (0.7, 40, 2), (0.99, 3, "max"),
])
def test_multichannel_alarm_times_equal_the_batch_rule(threshold, consecutive, channel):
    rule = indicators.AlarmRule(threshold=threshold, consecutive=consecutive, channel=channel)
    monitor = EpisodeAlarm(rule, THREE)
    record = run_episode(_ReddeningPlant(), _Zero(), _Never(), duration_s=4.0, seed=9, indicator=THREE,
                         monitor=monitor)
    np.testing.assert_allclose(monitor.ac1, record.ac1, rtol=0, atol=1e-9)
    assert record.metadata["alarm_time_s"] == _alarm_time(rule, record)


def test_watching_the_maximum_alarms_no_later_than_watching_any_one_channel():
    times = {}
    for channel in ("max", 0, 1, 2):
        monitor = EpisodeAlarm(indicators.AlarmRule(threshold=0.6, consecutive=20, channel=channel), THREE)
        run_episode(_ReddeningPlant(), _Zero(), _Never(), duration_s=4.0, seed=9, indicator=THREE, monitor=monitor)
        times[channel] = monitor.alarm_time_s
    assert None not in times.values() and len(set(times.values())) >= 3  # the channels differ
    assert times["max"] <= min(times[c] for c in (0, 1, 2))


def test_the_first_of_several_alarms_decides_and_only_its_action_runs():
    spies = [_Spy(), _Spy(), _Spy()]
    rules = [indicators.AlarmRule(0.6, 20, channel=0), indicators.AlarmRule(0.6, 20, channel=1),
             indicators.AlarmRule(0.99, 3)]
    monitor = FirstOfAlarms(*[EpisodeAlarm(rule, THREE, action=spy) for rule, spy in zip(rules, spies)])
    record = run_episode(_ReddeningPlant(), _Zero(), _Never(), duration_s=4.0, seed=9, indicator=THREE,
                         monitor=monitor)
    batch = [_alarm_time(rule, record) for rule in rules]
    assert batch[2] is None and batch[1] < batch[0]  # channel 1 reddens fastest
    assert record.metadata["alarm_time_s"] == monitor.alarm_time_s == batch[1] and monitor.fired == 1
    assert [len(spy.calls) for spy in spies] == [0, 1, 0]
    assert [alarm.alarm_time_s for alarm in monitor.alarms] == batch  # the others still watch


def test_a_run_with_no_alarm_records_none():
    monitor = EpisodeAlarm(indicators.AlarmRule(threshold=0.999, consecutive=50), CARTPOLE_INDICATOR)
    record = _cartpole(monitor, drift=None, duration_s=4.0)
    assert record.outcome == "stable"
    assert record.metadata["alarm_time_s"] is None and monitor.alarm_index is None
    assert _alarm_time(monitor.rule, record) is None


def test_a_monitor_without_an_action_changes_nothing_but_the_alarm_metadata(drifted_run):
    _, monitored = drifted_run
    plain = _cartpole(None)
    assert "alarm_time_s" not in plain.metadata
    assert set(monitored.metadata) - set(plain.metadata) == {"alarm_time_s"}
    assert (plain.outcome, plain.failure_time_s) == (monitored.outcome, monitored.failure_time_s)
    for name in plain.log:
        assert np.array_equal(plain.log[name], monitored.log[name]), name
    assert np.array_equal(plain.ac1, monitored.ac1, equal_nan=True)


class _Spy:
    """Records every call of the action and every control time after it."""

    def __init__(self):
        self.calls = []

    def __call__(self, controller, task, plant, t):
        self.calls.append((controller, task, plant, t, getattr(plant, "theta", None)))


def test_the_action_runs_once_at_the_alarm_with_the_loops_objects():
    spy = _Spy()
    monitor = EpisodeAlarm(indicators.AlarmRule(threshold=0.8, consecutive=3, channel=0), CARTPOLE_INDICATOR,
                           action=spy)
    plant = CartPolePlant(CartPoleParameters(), CartPoleSensing(), drift=D_DRIFT)
    controller, task = CartPoleNMPC(), CartPoleTask()
    record = run_episode(plant, controller, task, duration_s=6.0, seed=4, indicator=CARTPOLE_INDICATOR,
                         hold_steps=CONTROL_HOLD_STEPS, monitor=monitor)
    assert record.metadata["alarm_time_s"] is not None
    assert len(spy.calls) == 1
    got_controller, got_task, got_plant, t, theta = spy.calls[0]
    assert (got_controller, got_task, got_plant) == (controller, task, plant)
    assert t == record.metadata["alarm_time_s"] == monitor.action_time_s
    # it ran right after the alarm's step: the pole angle it saw is that step's logged one
    assert theta == record.log["z_true"][monitor.alarm_index, 2]


def test_switching_the_config_on_alarm_changes_the_run_from_the_next_solve_on():
    rule = indicators.AlarmRule(threshold=0.95, consecutive=5)
    switched = EpisodeAlarm(rule, CARTPOLE_INDICATOR, action=SwitchNMPCConfig(FIRM_WEIGHTS))
    record = _cartpole(switched, duration_s=16.0)
    plain = _cartpole(None, duration_s=16.0)
    k = switched.alarm_index
    assert k is not None
    # identical up to and including the alarm's step; the NMPC's next solve is at the next even step
    assert np.array_equal(record.log["u_cmd"][:k + 1], plain.log["u_cmd"][:k + 1])
    first_new = k + 1 + (k + 1) % CONTROL_HOLD_STEPS
    assert not np.array_equal(record.log["u_cmd"][first_new:first_new + 20], plain.log["u_cmd"][first_new:first_new + 20])


class _Wrapper:
    def __init__(self, controller):
        self.controller = controller


@pytest.mark.parametrize("config", [GENTLE_WEIGHTS, FIRM_WEIGHTS], ids=["gentle", "firm"])
def test_a_mid_run_config_switch_solves_as_a_controller_built_with_that_config(config):
    nmpc = CartPoleNMPC()
    z = np.array([0.05, -0.1, 0.08, 0.3])
    nmpc.act(z, None, 0.0)
    previous, guess = nmpc.previous_command, nmpc.shifted_guess()
    SwitchNMPCConfig(config)(_Wrapper(nmpc), None, None, 1.0)
    assert nmpc.config == config and nmpc.previous_command == previous
    fresh = CartPoleNMPC(CartPoleParameters(), config).solve(z, previous, None, guess)
    assert np.array_equal(nmpc.solve(z, previous, None, guess).moves, fresh.moves)


def test_a_mid_run_model_switch_solves_as_a_controller_built_with_that_model():
    nmpc = CartPoleNMPC()
    z = np.array([0.0, 0.2, -0.05, 0.1])
    model = CartPoleParameters(cart_mass=0.5, destabilizing_amplifier=2.0)
    SwitchNMPCModel(model)(nmpc, None, None, 0.0)
    assert nmpc.parameters == model
    assert np.array_equal(nmpc.solve(z, 0.3).moves, CartPoleNMPC(model).solve(z, 0.3).moves)


def test_the_drift_tracking_nmpc_predicts_with_the_drifted_value_at_each_sample():
    drift = ParameterDrift("cart_mass", 0.5, start_s=1.0, duration_s=2.0)
    tracking = DriftTrackingNMPC(CartPoleNMPC(), drift)
    z = np.array([0.0, 0.0, 0.02, 0.0])
    for t in (0.0, 1.0, 1.5, 2.9, 3.0, 5.0):
        tracking.act(z, None, t)
        expected = float(np.interp(t, [1.0, 3.0], [2.0, 0.5]))
        assert tracking.controller.parameters.cart_mass == pytest.approx(expected, rel=1e-14)
    tracking.reset()
    assert tracking.controller.parameters == CartPoleParameters()


def test_lead_time_is_nan_without_both_events_or_for_a_late_alarm():
    assert lead_time_s(3.0, 5.5) == 2.5
    assert lead_time_s(5.5, 5.5) == 0.0
    assert math.isnan(lead_time_s(None, 5.0))
    assert math.isnan(lead_time_s(2.0, None))
    assert math.isnan(lead_time_s(6.0, 5.0))


class _NoPush:
    alarm_time_s = None

    def reset(self):
        pass


def test_bad_monitors_and_actions_raise_one_line_value_errors():
    rule = indicators.AlarmRule(threshold=0.9)
    cases = [
        (lambda: EpisodeAlarm(rule, ("u_act",)), "indicator must be IndicatorSettings"),
        (lambda: EpisodeAlarm(rule, CARTPOLE_INDICATOR, action=3), "action must be callable"),
        (lambda: _cartpole(_NoPush(), duration_s=0.1), "monitor needs reset"),
        (lambda: SwitchNMPCConfig({"effort_weight": 1.0}), "config must be NMPCConfig"),
        (lambda: FirstOfAlarms(), "needs one or more EpisodeAlarm"),
        (lambda: FirstOfAlarms(_NoPush()), "needs one or more EpisodeAlarm"),
        (lambda: SwitchNMPCModel(None), "parameters must be CartPoleParameters"),
        (lambda: find_nmpc(_Zero()), "needs a CartPoleNMPC controller, got _Zero"),
        (lambda: CartPoleNMPC().use_config(NMPCConfig(prediction_horizon=30)), "changes prediction_horizon"),
        (lambda: DriftTrackingNMPC(_Zero(), D_DRIFT), "controller must be CartPoleNMPC"),
        (lambda: DriftTrackingNMPC(CartPoleNMPC(), "cart_mass"), "drift must be ParameterDrift"),
    ]
    for make, message in cases:
        with pytest.raises(ValueError, match=message) as error:
            make()
        assert "\n" not in str(error.value)
