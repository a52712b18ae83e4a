"""The shared closed-loop loop: outcomes, holding, divergence, determinism and the AC1 record.

The plant here is a scalar discrete-time linear system x+ = a x + u + w, closed by a
proportional controller; with the command held every step the closed loop is an AR(1) process
with coefficient a - k, which gives the loop's indicator an analytic value to hit.
"""

from __future__ import annotations

import numpy as np
import pytest

from mjcsd import episode
from mjcsd.episode import IndicatorSettings, run_episode


class ScalarPlant:
    control_dt = 0.01

    def __init__(self, a: float = 1.02, noise: float = 0.1, nan_at: int | None = None):
        self.a, self.noise, self.nan_at = a, noise, nan_at

    def reset(self, rng, x0: float = 0.0):
        self.rng, self.x, self.steps, self.commands = rng, float(x0), 0, []

    def observe(self):
        return self.x

    def step(self, command):
        self.commands.append(float(command))
        self.x = self.a * self.x + float(command) + self.noise * self.rng.standard_normal()
        self.steps += 1
        if self.nan_at is not None and self.steps >= self.nan_at:
            self.x = float("nan")

    def log_row(self):
        return {"x": self.x, "pair": np.array([self.x, -self.x])}

    def monitored(self):
        return np.array([self.x])

    def numerics_ok(self):
        return bool(np.isfinite(self.x))


class Proportional:
    def __init__(self, gain: float):
        self.gain, self.calls = gain, 0

    def reset(self):
        self.calls = 0

    def act(self, observation, reference, t):
        self.calls += 1
        return -self.gain * (observation - reference)


class Regulate:
    nominal_outcome = "stable"

    def __init__(self, limit: float = np.inf):
        self.limit = limit

    def reference(self, t):
        return 0.0

    def failure(self, plant, t):
        return "escaped" if abs(plant.x) > self.limit else None


def test_closed_loop_ar1_indicator_matches_analytic_coefficient():
    record = run_episode(ScalarPlant(a=1.02), Proportional(0.52), Regulate(), duration_s=200.0,
                         seed=3, indicator=IndicatorSettings(2, 200, ("x",)))
    x = record.log["x"]
    rho = np.corrcoef(x[:-1], x[1:])[0, 1]
    assert rho == pytest.approx(0.5, abs=0.03)  # closed loop x+ = (a - k) x + w, a - k = 0.5
    assert record.outcome == "stable" and not record.failed
    assert record.failure_time_s is None
    assert np.isnan(record.ac1[:200]).all() and np.isfinite(record.ac1[201:]).all()


def test_record_shapes_time_stamps_and_frame():
    record = run_episode(ScalarPlant(), Proportional(0.5), Regulate(), duration_s=1.0, seed=0,
                         indicator=IndicatorSettings(2, 10, ("x",)), metadata={"label": "demo"})
    assert record.time.shape == (100,)
    assert record.time[0] == pytest.approx(0.01) and record.time[-1] == pytest.approx(1.0)
    assert record.log["pair"].shape == (100, 2)
    assert record.monitored.shape == record.ac1.shape == (100, 1)
    frame = record.frame()
    assert {"time", "x", "pair_0", "pair_1", "monitored_x", "ac1_x"} <= set(frame.columns)
    summary = record.summary()
    assert summary["label"] == "demo" and summary["ac1_window"] == 10
    assert summary["ac1_estimator"] == "pearson"
    assert np.isfinite(summary["median_ac1_x"])


def test_same_seed_same_numbers_different_seed_different():
    def run(seed):
        return run_episode(ScalarPlant(), Proportional(0.5), Regulate(), duration_s=2.0,
                           seed=seed, indicator=IndicatorSettings(2, 20, ("x",)))

    a, b, c = run(11), run(11), run(12)
    np.testing.assert_array_equal(a.log["x"], b.log["x"])
    np.testing.assert_array_equal(a.ac1, b.ac1)
    assert not np.array_equal(a.log["x"], c.log["x"])


def test_hold_steps_holds_the_command():
    plant, controller = ScalarPlant(), Proportional(0.5)
    run_episode(plant, controller, Regulate(), duration_s=1.0, seed=0, hold_steps=2,
                indicator=IndicatorSettings(2, 10, ("x",)))
    assert controller.calls == 50
    commands = np.asarray(plant.commands)
    np.testing.assert_array_equal(commands[0::2], commands[1::2])


def test_failure_stops_the_run_with_its_time():
    record = run_episode(ScalarPlant(a=1.3, noise=0.1), Proportional(0.0), Regulate(limit=5.0),
                         duration_s=10.0, seed=1, indicator=IndicatorSettings(2, 10, ("x",)),
                         reset_options={"x0": 0.5})
    assert record.outcome == "escaped" and record.failed
    assert abs(record.log["x"][-1]) > 5.0 and np.all(np.abs(record.log["x"][:-1]) <= 5.0)
    assert record.failure_time_s == pytest.approx(record.time[-1])
    assert record.failure_time_s < 10.0


def test_numerical_divergence_is_its_own_outcome():
    record = run_episode(ScalarPlant(nan_at=30), Proportional(0.5), Regulate(), duration_s=1.0,
                         seed=0, indicator=IndicatorSettings(2, 10, ("x",)))
    assert record.outcome == episode.DIVERGED and record.diverged
    assert record.failure_time_s == pytest.approx(0.30)
    assert len(record.time) == 29  # the diverged step is not logged


class ExplodingController(Proportional):
    def act(self, observation, reference, t):
        if t >= 0.5:
            raise episode.NumericalDivergence("solver blew up")
        return super().act(observation, reference, t)


def test_controller_divergence_is_recorded_not_raised():
    record = run_episode(ScalarPlant(), ExplodingController(0.5), Regulate(), duration_s=1.0,
                         seed=0, indicator=IndicatorSettings(2, 10, ("x",)))
    assert record.outcome == "diverged" and record.failure_reason == "solver blew up"


def test_short_run_gives_nan_indicator_not_an_error():
    record = run_episode(ScalarPlant(), Proportional(0.5), Regulate(), duration_s=0.05, seed=0,
                         indicator=IndicatorSettings(4, 32, ("x",)))
    assert np.isnan(record.ac1).all()
    assert np.isnan(record.median_ac1()["x"])


@pytest.mark.parametrize("kwargs, message", [
    ({"duration_s": 0.0}, "duration_s"),
    ({"duration_s": -1.0}, "duration_s"),
    ({"duration_s": float("nan")}, "duration_s"),
    ({"hold_steps": 0}, "hold_steps"),
    ({"seed": -1}, "seed"),
])
def test_bad_arguments_are_rejected(kwargs, message):
    arguments = {"duration_s": 1.0, "seed": 0, "indicator": IndicatorSettings(2, 10, ("x",))}
    arguments.update(kwargs)
    with pytest.raises(ValueError, match=message):
        run_episode(ScalarPlant(), Proportional(0.5), Regulate(), **arguments)


def test_indicator_settings_validate():
    with pytest.raises(ValueError):
        IndicatorSettings(0, 10, ("x",))
    with pytest.raises(ValueError):
        IndicatorSettings(2, 2, ("x",))
    with pytest.raises(ValueError):
        IndicatorSettings(2, 10, ())


def test_frame_of_a_run_that_failed_in_its_first_step():
    record = run_episode(ScalarPlant(nan_at=1), Proportional(0.5), Regulate(), duration_s=1.0,
                         seed=0, indicator=IndicatorSettings(2, 10, ("x",)))
    assert record.outcome == "diverged" and len(record.time) == 0
    record.log["pair"] = np.empty((0, 2))
    frame = record.frame()
    assert len(frame) == 0 and {"pair_0", "pair_1", "ac1_x"} <= set(frame.columns)
