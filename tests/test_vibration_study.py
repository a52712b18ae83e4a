"""Tests of the blade-vibration study (`mjcsd.studies.vibration`, `experiments/quad_vibration.py`)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from mjcsd.indicators import median_ac1, resilience_indicator
from mjcsd.cli import vibration as vibration_cli
from mjcsd.parameters.quadrotor import QuadrotorParameters
from mjcsd.studies.vibration.analysis import vibration_table
from mjcsd.studies.vibration.config import aliased_frequency, diagonal_rotor
from mjcsd.studies.quadrotor.run import build_flight, fly_built
from mjcsd.tasks.quadrotor import FlightConfig
from mjcsd.studies.vibration.config import VibrationCondition
from mjcsd.studies.vibration.run import band_rms, build_vibration_flight, fly_vibration, vibration_summary
from mjcsd.systems.quadrotor import BladeImbalance, GyroFilter

SHORT = 0.5  # s: enough for the AC1 warm-up (25 samples) and a spectrum


def test_end_to_end_tiny_grid_writes_table_summary_and_figure(tmp_path):
    out = tmp_path / "study"
    table = vibration_cli.main(["--seeds", "1", "--duration", str(SHORT), "--loe", "0,20", "--imbalance-scale", "0,1",
                                "--trajectories", "hover", "--gyro-filter", "both", "--backend", "serial", "--quiet",
                                "--out", str(out)])
    for name in ("table.csv", "runs.csv", "summary.md", "ac1_vs_imbalance.png", "sweep.json"):
        assert (out / name).is_file(), name
    written = pd.read_csv(out / "table.csv")
    assert len(written) == len(table) == 2 * 2 * 2  # filter x LOE x scale
    for column in ("trajectory", "gyro_filter", "loe_pct", "imbalance_scale", "n_runs", "n_diverged", "loc_pct",
                   "median_ac1_rotor1", "median_ac1_rotor2", "median_ac1_rotor3", "median_ac1_rotor4",
                   "median_ac1_damaged", "median_rms_position_error_m", "median_max_yaw_rate_rad_s",
                   "median_rotor_speed_std_damaged", "imbalance_kg_m", "gyro_cutoff_hz"):
        assert column in written.columns, column
    assert set(written["loe_pct"]) == {0.0, 20.0}
    assert (written["n_runs"] == 1).all()
    assert np.allclose(written["median_ac1_damaged"], written["median_ac1_rotor3"], equal_nan=True)
    shaken = written[written["imbalance_scale"] == 1]
    assert np.allclose(shaken["imbalance_kg_m"], BladeImbalance().imbalance)
    assert (written.loc[written["imbalance_scale"] == 0, "imbalance_kg_m"] == 0).all()
    text = (out / "summary.md").read_text()
    assert "## Answers" in text and "Loss of control at the same LOE" in text
    runs = pd.read_csv(out / "runs.csv")
    assert {"imbalance_scale", "imbalance_mass_kg", "imbalance_radius_m", "gyro_filter", "vibration"} <= set(runs)


def test_resume_runs_nothing_new(tmp_path):
    argv = ["--seeds", "1", "--duration", "0.2", "--loe", "10", "--imbalance-scale", "1", "--trajectories", "hover",
            "--gyro-filter", "off", "--backend", "serial", "--quiet", "--out", str(tmp_path)]
    first = vibration_cli.main(argv)
    stored = sorted(p.stat().st_mtime_ns for p in (tmp_path / "runs").iterdir())
    second = vibration_cli.main(argv)
    assert sorted(p.stat().st_mtime_ns for p in (tmp_path / "runs").iterdir()) == stored
    pd.testing.assert_frame_equal(first, second)


def test_plant_has_the_asked_vibration_and_filter():
    shaken = build_vibration_flight(VibrationCondition(loss_of_effectiveness=0.2, imbalance_scale=2.0,
                                                       gyro_filter=True, damaged_rotor=2))
    assert shaken.plant.vibration == BladeImbalance(rotor=2, imbalance_mass_kg=2 * BladeImbalance().imbalance_mass_kg)
    assert shaken.plant.gyro_filter == GyroFilter()
    assert shaken.plant.physics_rate_hz == 4000.0
    assert np.allclose(shaken.plant.loss_of_effectiveness, (1.0, 0.8, 1.0, 1.0))
    quiet = build_vibration_flight(VibrationCondition(imbalance_scale=0.0, gyro_filter=False))
    assert quiet.plant.vibration is None and quiet.plant.gyro_filter is None
    assert quiet.plant.physics_rate_hz == 4000.0  # same step as the shaken flights


def test_vibration_shows_in_the_flown_body_rates_only_when_on():
    """The imbalance's line aliases above 50 Hz in the 250 Hz body-rate samples: its RMS there
    rises by an order of magnitude with the default imbalance, and is the closed loop's alone at 0."""
    levels = {}
    for scale in (0.0, 1.0):
        record, _ = fly_vibration(VibrationCondition(imbalance_scale=scale, duration_s=SHORT), seed=3)
        summary = vibration_summary(record)
        assert summary["vibration"] is (scale > 0)
        assert summary["imbalance_scale"] == scale
        levels[scale] = summary["body_rate_rms_above_band"]
    assert levels[1.0] > 10 * levels[0.0]


def test_scale_zero_at_the_plain_rate_is_the_quadrotor_studys_flight():
    """Mirroring `build_flight`: with no imbalance, no filter and its 250 Hz step, the rebuilt plant
    flies bit for bit as the quadrotor study's own."""
    condition = VibrationCondition(loss_of_effectiveness=0.2, imbalance_scale=0.0, physics_rate_hz=250.0,
                                   duration_s=SHORT)
    ours, _ = fly_vibration(condition, seed=5)
    theirs = fly_built(build_flight(FlightConfig(loss_of_effectiveness=0.2, duration_s=SHORT)), seed=5)
    for name in ("position_ned", "rotor_speeds_measured", "body_rates"):
        np.testing.assert_array_equal(ours.log[name], theirs.log[name])


def test_flight_lemniscate_is_section_iv_reference():
    flight = build_vibration_flight(VibrationCondition(trajectory="lemniscate_flight"))
    reference = flight.task.trajectory
    assert (reference.name, reference.amplitude_m, reference.speed_m_s) == ("lemniscate", 2.0, 2.5)
    assert flight.config.trajectory == "lemniscate"


def test_a_seed_fixes_the_flight():
    condition = VibrationCondition(loss_of_effectiveness=0.146, imbalance_scale=1.0, gyro_filter=True, duration_s=0.3)
    first, second, other = (fly_vibration(condition, seed)[0] for seed in (7, 7, 8))
    np.testing.assert_array_equal(first.log["rotor_speeds_measured"], second.log["rotor_speeds_measured"])
    np.testing.assert_array_equal(first.log["qpos"], second.log["qpos"])
    assert not np.array_equal(first.log["rotor_speeds_measured"], other.log["rotor_speeds_measured"])


def test_band_rms_against_parseval():
    rate, n = 250.0, 1000
    t = np.arange(n) / rate
    amplitude = 0.3
    signal = np.column_stack([amplitude * np.sin(2 * np.pi * 74.0 * t) + 2.0 * np.sin(2 * np.pi * 5.0 * t),
                              np.zeros(n)])
    assert band_rms(signal, rate, 50.0) == pytest.approx(amplitude / math.sqrt(2), rel=1e-9)
    assert band_rms(signal, rate, 1.0) == pytest.approx(math.sqrt(amplitude**2 + 4.0) / math.sqrt(2), rel=1e-9)


def test_aliased_line_sets_ac1_to_cos_of_its_frequency():
    """The report's explanation: a sinusoid sampled at f_s has lag-1 autocorrelation cos(2 pi f / f_s),
    and the D = 3 detrend keeps it; checked with the indicators module on the 176 Hz hover line."""
    frequency = QuadrotorParameters().hover_rotor_speed() / (2 * math.pi)
    aliased = aliased_frequency(frequency, 250.0)
    assert aliased == pytest.approx(250.0 - frequency)
    samples = np.sin(2 * np.pi * frequency * np.arange(2000) / 250.0 + 0.4)
    ac1 = median_ac1(resilience_indicator(samples, detrend_window=3, window=24))
    assert ac1 == pytest.approx(math.cos(2 * math.pi * aliased / 250.0), abs=0.02)
    assert VibrationCondition(loss_of_effectiveness=0.0).describe()["aliased_line_ac1_at_hover"] == pytest.approx(
        math.cos(2 * math.pi * aliased / 250.0))


def test_diagonal_rotor():
    assert [diagonal_rotor(r) for r in (1, 2, 3, 4)] == [4, 3, 2, 1]
    with pytest.raises(ValueError, match="rotor"):
        diagonal_rotor(0)


def test_condition_validation():
    for bad in ({"imbalance_scale": -1.0}, {"trajectory": "loop"}, {"loss_of_effectiveness": 1.0},
                {"gyro_filter": True, "gyro_cutoff_hz": 2500.0}):
        with pytest.raises(ValueError):
            VibrationCondition(**bad)


@pytest.mark.parametrize("flags", [
    ["--loe", "100"], ["--loe", "-5"], ["--loe", "ten"], ["--imbalance-scale", "-1"],
    ["--trajectories", "loop"], ["--gyro-filter", "maybe"], ["--rotor", "5"], ["--seeds", "0"],
    ["--duration", "0"], ["--gyro-cutoff", "2500", "--gyro-filter", "on"], ["--video-seeds", "-1"],
])
def test_bad_input_exits_2_with_one_line(flags, tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        vibration_cli.main(flags + ["--out", str(tmp_path), "--quiet"])
    assert stop.value.code == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert error and error[-1].startswith("usage:") is False and "error" in error[-1]
    assert not (tmp_path / "runs").exists()


@pytest.mark.render
@pytest.mark.slow
def test_video_seeds_render_the_first_seeds(tmp_path, renders_folder):
    vibration_cli.main(["--seeds", "2", "--duration", "0.3", "--loe", "20", "--imbalance-scale", "1", "--trajectories",
                        "hover", "--gyro-filter", "off", "--video-seeds", "1", "--size", "128x96", "--backend", "serial",
                        "--quiet", "--out", str(tmp_path / "out")])
    videos = list(renders_folder.glob("*.mp4"))
    assert len(videos) == 1 and "imbalance1" in videos[0].name and "seed0" in videos[0].name
    assert videos[0].stat().st_size > 1000


def test_table_counts_and_medians_over_the_right_runs():
    """loc_pct over the runs that did not diverge; AC1 medians over those that kept control."""
    base = {"study_trajectory": "hover", "gyro_filter": False, "loe_pct": 21.5, "imbalance_scale": 1.0, "rotor": 3,
            "imbalance_kg_m": 7e-7, "imbalance_force_at_hover_n": 1.1, "aliased_frequency_at_hover_hz": 52.0,
            "aliased_line_ac1_at_hover": 0.26, "gyro_cutoff_hz": None, "physics_rate_hz": 4000.0, "duration_s": 20.0,
            "rms_position_error_m": 0.1, "max_yaw_rate_rad_s": 1.0, "rotor_speed_std_rotor3": 5.0, "rotor_speed_rms_above_band_rotor3": 1.0,
            "body_rate_rms_above_band": 0.2, "loc_time_s": None}
    rows = []
    for outcome, ac1 in (("tracked", 0.2), ("tracked", 0.4), ("loss_of_control", 0.9), ("diverged", 0.0),
                         ("tracked", 0.3)):
        row = dict(base, outcome=outcome, **{f"median_ac1_rotor{j}": ac1 + (j == 2) for j in (1, 2, 3, 4)})
        if outcome == "loss_of_control":
            row["loc_time_s"] = 4.0
        rows.append(row)
    table = vibration_table(pd.DataFrame(rows))
    row = table.iloc[0]
    assert (row["n_runs"], row["n_diverged"], row["n_loc"]) == (5, 1, 1)
    assert row["loc_pct"] == pytest.approx(25.0)
    assert row["median_ac1_damaged"] == pytest.approx(0.3)
    assert (row["min_ac1_damaged"], row["max_ac1_damaged"]) == pytest.approx((0.2, 0.4))
    assert row["median_ac1_rotor2"] == pytest.approx(1.3)
    assert row["mean_loc_time_s"] == pytest.approx(4.0)
    assert row["trajectory"] == "hover"
