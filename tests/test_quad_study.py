"""Tests of the quadrotor study glue: the loss-of-control task, the flight config, summaries,
the sweep table and the paper comparison (mjcsd.studies.quadrotor)."""

from __future__ import annotations

import math
import types

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation

from mjcsd.episode import IndicatorSettings, run_episode
from mjcsd.cli import quadrotor as quadrotor_cli
from mjcsd.studies.quadrotor.analysis import hover_ac1_trend, loe_table, omega_max_comparison, paper_comparison
from mjcsd.studies.quadrotor.config import loe_specs
from mjcsd.studies.quadrotor.outputs import write_flight_outputs
from mjcsd.studies.quadrotor.run import build_flight, flight_summary, fly, fly_built, json_summary, run_flight_spec
from mjcsd.tasks.quadrotor import LOSS_OF_CONTROL, FlightConfig, QuadrotorTask
from mjcsd.systems.quadrotor import euler_from_rotation
from mjcsd.trajectories import make_trajectory

HOVER_POINT = np.array([0.0, 0.0, -2.0])


def _plant_at(position, euler=(0.0, 0.0, 0.0)):
    return types.SimpleNamespace(position_ned=np.asarray(position, float), euler=np.asarray(euler, float))


# --- the task's criteria (paper Section III-B-4) -------------------------------------------------

def test_position_error_limit_is_30_m_from_the_reference():
    task = QuadrotorTask(make_trajectory("hover"))
    assert task.failure(_plant_at(HOVER_POINT + [29.9, 0, 0]), 1.0) is None
    assert task.failure(_plant_at(HOVER_POINT + [0, 21.3, 21.3]), 1.0) == LOSS_OF_CONTROL  # 30.12 m
    assert task.last_criterion == "position_error"
    assert task.error_log[-1] == pytest.approx(math.hypot(21.3, 21.3))


def test_position_error_is_measured_against_the_moving_reference():
    lemniscate = make_trajectory("lemniscate")
    task = QuadrotorTask(lemniscate)
    t = 7.0
    reference = lemniscate.sample(t).position
    assert np.linalg.norm(reference - HOVER_POINT) > 1.0  # the reference has moved away
    assert task.failure(_plant_at(reference + [0, 0, 29.0]), t) is None
    assert task.failure(_plant_at(reference + [0, 0, 31.0]), t) == LOSS_OF_CONTROL


@pytest.mark.parametrize("euler, lost", [
    ((math.radians(89.0), 0.0, 0.0), False),
    ((math.radians(-90.5), 0.0, 0.0), True),
    ((0.0, math.radians(89.9), 0.0), False),
    ((0.0, math.radians(-91.0), 0.0), True),
    ((math.radians(179.0), 0.0, 2.0), True),  # upside down
])
def test_attitude_limit_is_90_degrees_of_roll_or_pitch(euler, lost):
    task = QuadrotorTask(make_trajectory("hover"))
    assert (task.failure(_plant_at(HOVER_POINT, euler), 0.5) is not None) == lost
    assert task.last_criterion == ("attitude" if lost else None)


def test_zyx_attitude_criterion_is_the_same_as_tilt_beyond_90_degrees():
    # The docstring's claim, checked on random attitudes from scipy: with ZYX angles,
    # |roll| > 90 or |pitch| > 90 deg  <=>  the body z axis points above the horizon.
    task = QuadrotorTask(make_trajectory("hover"))
    rotations = Rotation.random(2000, random_state=1).as_matrix()
    for rotation in rotations:
        euler = euler_from_rotation(rotation)
        lost = task.criterion(HOVER_POINT, euler, 0.0) == "attitude"
        assert lost == (rotation[2, 2] < 0.0)


class _DriftingPlant:
    """A stand-in plant that flies north at a constant speed from where it is reset."""

    control_dt = 0.004

    def __init__(self, speed, roll_rate=0.0):
        self.speed, self.roll_rate = speed, roll_rate

    def reset(self, rng, *, position, yaw):
        self.t, self.start = 0.0, np.asarray(position, float)

    def observe(self):
        return None

    def step(self, command):
        self.t += self.control_dt

    @property
    def position_ned(self):
        return self.start + [self.speed * self.t, 0.0, 0.0]

    @property
    def euler(self):
        return np.array([self.roll_rate * self.t, 0.0, 0.0])

    def log_row(self):
        return {"position_ned": self.position_ned}

    def monitored(self):
        return np.zeros(1)

    def numerics_ok(self):
        return True


class _NullController:
    def reset(self):
        pass

    def act(self, observation, reference, t):
        return np.zeros(4)


@pytest.mark.parametrize("speed, roll_rate, expected_time, criterion", [
    (10.0, 0.0, 3.0, "position_error"),  # 30 m away after 3 s
    (0.0, math.radians(45.0), 2.0, "attitude"),  # 90 deg of roll after 2 s
])
def test_loss_of_control_time(speed, roll_rate, expected_time, criterion):
    task = QuadrotorTask(make_trajectory("hover"))
    record = run_episode(_DriftingPlant(speed, roll_rate), _NullController(), task, duration_s=5.0, seed=0,
                         indicator=IndicatorSettings(3, 24, ("x",)),
                         reset_options={"position": HOVER_POINT, "yaw": 0.0})
    assert record.outcome == LOSS_OF_CONTROL
    assert task.last_criterion == criterion
    # The first step past the limit: within one control step after the analytic time.
    assert expected_time - 1e-9 <= record.failure_time_s <= expected_time + 0.004 + 1e-9
    assert len(task.error_log) == len(record.time)


# --- flight configuration -------------------------------------------------------------------------

def test_loe_02_is_lambda_08_on_the_damaged_rotor_only():
    config = FlightConfig(trajectory="lemniscate", loss_of_effectiveness=0.2)
    assert config.damaged_rotor == 3
    assert config.effectiveness_per_rotor() == pytest.approx((1.0, 1.0, 0.8, 1.0))
    assert FlightConfig.from_effectiveness(0.1, damaged_rotor=1).effectiveness_per_rotor() == \
        pytest.approx((0.1, 1.0, 1.0, 1.0))


@pytest.mark.parametrize("changes", [
    {"loss_of_effectiveness": 1.0}, {"loss_of_effectiveness": -0.1}, {"damaged_rotor": 5},
    {"damaged_rotor": 0}, {"trajectory": "circle"}, {"duration_s": -1.0}, {"fault_start_s": -0.5},
    {"omega_max": 0.0},
])
def test_bad_flight_configs_raise_value_error(changes):
    with pytest.raises(ValueError):
        FlightConfig(**changes)


# --- one short real flight ------------------------------------------------------------------------

@pytest.fixture(scope="module")
def short_flight():
    return fly(FlightConfig(trajectory="hover", loss_of_effectiveness=0.5, duration_s=0.6), seed=3)


def test_summary_holds_what_the_issue_asks(short_flight):
    summary = json_summary(short_flight)
    for key in ("outcome", "loc_time_s", "median_ac1", "rms_position_error_m", "loe", "rotor", "seed"):
        assert key in summary
    assert summary["outcome"] == "tracked" and summary["loc_time_s"] is None
    assert summary["loe"] == pytest.approx(0.5) and summary["rotor"] == 3 and summary["seed"] == 3
    assert set(summary["median_ac1"]) == {"rotor1", "rotor2", "rotor3", "rotor4"}
    assert all(-1.0 <= value <= 1.0 for value in summary["median_ac1"].values())
    assert summary["median_ac1_rotor3"] == summary["median_ac1"]["rotor3"]
    assert 0.0 <= summary["rms_position_error_m"] < 0.5
    assert (summary["detrend_window"], summary["ac1_window"]) == (3, 24)


def test_record_carries_the_reference_and_the_error(short_flight):
    log = short_flight.log
    n = len(short_flight.time)
    assert log["reference_position_ned"].shape == (n, 3)
    np.testing.assert_allclose(log["reference_position_ned"], np.tile(HOVER_POINT, (n, 1)))
    np.testing.assert_allclose(log["position_error_m"],
                               np.linalg.norm(log["position_ned"] - log["reference_position_ned"], axis=1))
    rms = math.sqrt(np.mean(log["position_error_m"] ** 2))
    assert flight_summary(short_flight)["rms_position_error_m"] == pytest.approx(rms)


def test_a_seed_fixes_a_flight():
    config = FlightConfig(trajectory="spiral", loss_of_effectiveness=0.2, duration_s=0.3)
    a, b, c = fly(config, 7), fly(config, 7), fly(config, 8)
    np.testing.assert_array_equal(a.log["position_ned"], b.log["position_ned"])
    np.testing.assert_array_equal(a.monitored, b.monitored)
    assert not np.array_equal(a.monitored, c.monitored)


# --- the sweep table and the comparison with the paper -------------------------------------------

def _runs(rows):
    base = {"rotor": 3, "omega_max": 2200.0, "allocation": "yaw-last", "duration_s": 20.0,
            "loc_time_s": None, "rms_position_error_m": 0.01, "max_yaw_rate_rad_s": 0.1,
            "damaged_rotor_saturated_fraction": 0.0, "median_ac1_rotor1": 0.5, "median_ac1_rotor2": 0.5,
            "median_ac1_rotor4": 0.5}
    return pd.DataFrame([{**base, **row} for row in rows])


def test_loe_table_counts_loss_of_control_over_the_runs_that_did_not_diverge():
    runs = _runs([
        {"trajectory": "lemniscate", "lambda": 0.2, "outcome": "tracked", "median_ac1_rotor3": 0.60},
        {"trajectory": "lemniscate", "lambda": 0.2, "outcome": "tracked", "median_ac1_rotor3": 0.70},
        {"trajectory": "lemniscate", "lambda": 0.2, "outcome": "loss_of_control", "median_ac1_rotor3": 0.95,
         "loc_time_s": 4.0},
        {"trajectory": "lemniscate", "lambda": 0.2, "outcome": "diverged", "median_ac1_rotor3": np.nan},
        {"trajectory": "lemniscate", "lambda": 0.2, "outcome": "error"},
    ])
    row = loe_table(runs).iloc[0]
    assert (row["n_runs"], row["n_diverged"], row["n_loc"], row["n_errors"]) == (4, 1, 1, 1)
    assert row["loc_pct"] == pytest.approx(100.0 / 3.0)
    assert row["loe_pct"] == pytest.approx(80.0)
    assert row["median_ac1"] == pytest.approx(0.65)  # tracked runs, damaged rotor
    assert row["median_ac1_with_loc"] == pytest.approx(0.70)
    assert row["mean_loc_time_s"] == pytest.approx(4.0)
    assert list(loe_table(runs).columns[:7]) == [
        "trajectory", "lambda", "loe_pct", "n_runs", "n_diverged", "loc_pct", "median_ac1"]


def test_paper_comparison_reports_agreement_and_disagreement():
    rng = np.random.default_rng(0)
    rows = []
    for lam in (1.0, 0.5, 0.1):
        for k in range(10):  # hover AC1 rises with LOE
            rows.append({"trajectory": "hover", "lambda": lam, "outcome": "tracked",
                         "median_ac1_rotor3": 0.5 + 0.3 * (1 - lam) + 0.01 * rng.standard_normal()})
        rows.append({"trajectory": "spiral", "lambda": lam, "outcome": "tracked", "median_ac1_rotor3": 0.5})
    runs = _runs(rows)
    table = loe_table(runs)
    trend = hover_ac1_trend(runs)
    assert trend["rho"] > 0.8 and trend["p_value"] < 1e-3 and trend["n"] == 30
    text = paper_comparison(table, runs)
    lines = {line.split(" | ")[0].strip("| "): line for line in text.splitlines() if line.startswith("| ")}
    assert lines["Hover holds at every LOE"].endswith("| yes |")
    assert lines["Hover AC1 rises with LOE"].endswith("| yes |")
    assert lines["The spiral loses control in every run at 90 % LOE"].endswith("| no |")
    assert lines["The lemniscate loses control in every run at 80 % LOE"].endswith("| not run |")


def test_sweep_specs_cover_the_grid_and_run_function_rebuilds_the_flight():
    specs = loe_specs(["hover", "spiral"], [1.0, 0.2], [0, 1], base=FlightConfig(duration_s=0.2))
    assert len(specs) == 8
    # Exact rotor speeds (the default) keep the "_exact" the condition names had before the default changed.
    assert {spec.condition for spec in specs} == {"hover_lambda1_exact", "hover_lambda0.2_exact",
                                                  "spiral_lambda1_exact", "spiral_lambda0.2_exact"}
    result = run_flight_spec(specs[-1])
    assert result.summary["trajectory"] == "spiral" and result.summary["lambda"] == 0.2
    assert result.summary["seed"] == 1 and result.summary["duration_s"] == 0.2
    assert {"position_ned_0", "reference_position_ned_2", "ac1_rotor3"} <= set(result.timeseries.columns)


@pytest.mark.slow
def test_a_saturated_weak_rotor_spins_the_craft_up_until_it_loses_control():
    # The mechanism: the weak rotor pinned at a low limit, yaw given up, tilt lost.
    config = FlightConfig(trajectory="lemniscate", loss_of_effectiveness=0.8, omega_max=1700.0)
    summary = flight_summary(fly(config, seed=0))
    assert summary["outcome"] == LOSS_OF_CONTROL and summary["loc_criterion"] == "attitude"
    assert 3.0 < summary["loc_time_s"] < 20.0
    assert summary["max_yaw_rate_rad_s"] > 10.0 and summary["damaged_rotor_saturated_fraction"] > 0.5


def test_exact_rotor_speeds_are_the_true_ones_and_esc_telemetry_is_not():
    exact = fly(FlightConfig(duration_s=0.2, esc_telemetry=False), seed=0)
    np.testing.assert_array_equal(exact.monitored, exact.log["rotor_speeds"])
    telemetry = fly(FlightConfig(duration_s=0.2, esc_telemetry=True), seed=0)
    difference = telemetry.monitored - telemetry.log["rotor_speeds"]
    assert 0.0 < np.abs(difference).max() < 20.0  # DShot quantisation and jitter, a few rad/s
    assert loe_specs(["hover"], [0.5], [0], base=FlightConfig(esc_telemetry=False))[0].condition == \
        "hover_lambda0.5_exact"


def test_omega_max_comparison_says_which_statements_hold_at_each_limit():
    rows = []
    for omega_max, (hover_loc, lemniscate_loc) in {1500.0: (100.0, 100.0), 2200.0: (0.0, 100.0),
                                                   2600.0: (0.0, 0.0)}.items():
        for lam in (0.2, 0.1):
            rows += [{"trajectory": "hover", "lambda": lam, "loe_pct": 100 * (1 - lam), "omega_max": omega_max,
                      "loc_pct": hover_loc if lam == 0.1 else 0.0},
                     {"trajectory": "lemniscate", "lambda": lam, "loe_pct": 100 * (1 - lam), "omega_max": omega_max,
                      "loc_pct": lemniscate_loc}]
    table = pd.DataFrame(rows).assign(n_runs=10, n_diverged=0, mean_loc_time_s=np.nan,
                                      median_max_yaw_rate_rad_s=0.0)
    lines = [line for line in omega_max_comparison(table).splitlines() if line.startswith("| ")]
    by_limit = {line.split(" | ")[0].strip("| "): line.strip("| ").split(" | ") for line in lines[1:]}
    # columns: omega_max, T/W, hover holds, lem 80, lem 90, spiral 90, all four
    assert by_limit["1500"][2:] == ["no", "yes", "yes", "not run", "no"]
    assert by_limit["2200"][2:] == ["yes", "yes", "yes", "not run", "not run"]
    assert by_limit["2600"][2:] == ["yes", "no", "no", "not run", "no"]
    assert float(by_limit["2200"][1]) == pytest.approx((2200.0 / 1104.1) ** 2, rel=1e-3)


def test_a_flight_that_diverges_at_once_is_its_own_outcome_and_still_summarised(tmp_path):
    flight = build_flight(FlightConfig(trajectory="spiral", duration_s=0.5))
    flight.plant.numerics_ok = lambda: False  # as after a NaN or a MuJoCo warning in the first step
    record = fly_built(flight, seed=0)
    assert record.outcome == "diverged" and record.failure_time_s == pytest.approx(0.004)
    summary = flight_summary(record)
    assert summary["loc_time_s"] is None and math.isnan(summary["rms_position_error_m"])
    paths = write_flight_outputs(record, tmp_path)
    assert all(path.exists() for path in paths.values())


@pytest.mark.render
@pytest.mark.slow
def test_sweep_video_seeds_render_the_first_seeds_of_each_condition(tmp_path, renders_folder):
    quadrotor_cli.sweep_main(["--seeds", "2", "--duration", "0.3", "--trajectories", "hover", "--lambdas", "1,0.5",
                              "--video-seeds", "1", "--size", "128x96", "--backend", "serial", "--quiet",
                              "--out", str(tmp_path / "out")])
    videos = sorted(path.name for path in renders_folder.glob("*.mp4"))
    assert videos == ["quad_loe_sweep_hover_loe0.5_rotor3_seed0.mp4", "quad_loe_sweep_hover_loe0_rotor3_seed0.mp4"]
