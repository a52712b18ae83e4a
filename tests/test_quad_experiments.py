"""End-to-end tests of the quadrotor scripts (experiments/quad_*.py): short flights into a temp
folder, their files and keys, and one-line errors with exit code 2 on bad input."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from mjcsd.cli import quadrotor as quadrotor_cli

ROOT = Path(__file__).resolve().parents[1]
SUMMARY_KEYS = {"outcome", "loc_time_s", "median_ac1", "rms_position_error_m", "loe", "rotor", "seed"}


def _script(name: str, *args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    environment = {**os.environ, "MPLBACKEND": "Agg"}
    return subprocess.run([sys.executable, str(ROOT / "experiments" / name), *args], cwd=ROOT, env=environment,
                          capture_output=True, text=True, timeout=timeout)


def _check_flight_folder(folder: Path, *, loe: float, rotor: int, seed: int) -> dict:
    summary = json.loads((folder / "summary.json").read_text())
    assert SUMMARY_KEYS <= set(summary)
    assert summary["loe"] == pytest.approx(loe) and summary["rotor"] == rotor and summary["seed"] == seed
    assert set(summary["median_ac1"]) == {"rotor1", "rotor2", "rotor3", "rotor4"}
    frame = pd.read_csv(folder / "timeseries.csv")
    assert {"time", "position_ned_0", "reference_position_ned_0", "position_error_m", "ac1_rotor3"} <= set(frame)
    assert len(frame) == round(summary["simulated_s"] * 250)
    for figure in ("trajectory.png", "rotor_speeds.png"):
        assert (folder / figure).stat().st_size > 1000
    return summary


def test_main_job_script_end_to_end(tmp_path):
    result = _script("quad_lemniscate.py", "--loe", "0.2", "--duration", "1", "--no-video", "--out", str(tmp_path))
    assert result.returncode == 0, result.stderr
    assert "lemniscate, LOE 20 % on rotor 3, seed 0: tracked" in result.stdout
    assert "median AC1" in result.stdout and "position error" in result.stdout
    summary = _check_flight_folder(tmp_path, loe=0.2, rotor=3, seed=0)
    assert summary["lambda"] == pytest.approx(0.8)


@pytest.mark.parametrize("trajectory, flags", [
    ("hover", ["--loe", "0.5", "--rotor", "1", "--seed", "4"]),
    ("spiral", ["--loe", "0.1", "--climb-rate", "1.0", "--fault-start", "0.5", "--seed", "2"]),
])
def test_other_single_flight_scripts(tmp_path, capsys, trajectory, flags):
    summary = quadrotor_cli.single_flight_main(trajectory, [*flags, "--duration", "1", "--no-video", "--out", str(tmp_path)])
    assert "median AC1" in capsys.readouterr().out
    loe, rotor, seed = float(flags[1]), int(dict(zip(flags[::2], flags[1::2])).get("--rotor", 3)), int(flags[-1])
    stored = _check_flight_folder(tmp_path, loe=loe, rotor=rotor, seed=seed)
    assert stored["outcome"] == summary["outcome"]
    if trajectory == "spiral":
        assert stored["climb_rate_m_s"] == 1.0 and stored["fault_start_s"] == 0.5


def test_sweep_script_subset_end_to_end(tmp_path, capsys):
    result = _script("quad_loe_sweep.py", "--seeds", "1", "--duration", "0.5", "--trajectories", "hover,spiral",
                     "--lambdas", "1.0,0.5", "--jobs", "1", "--backend", "serial", "--quiet", "--out", str(tmp_path))
    assert result.returncode == 0, result.stderr
    table = pd.read_csv(tmp_path / "table.csv")
    assert list(table.columns[:7]) == ["trajectory", "lambda", "loe_pct", "n_runs", "n_diverged", "loc_pct",
                                       "median_ac1"]
    assert {f"median_ac1_rotor{j}" for j in (1, 2, 3, 4)} <= set(table.columns)
    assert len(table) == 4 and set(table["n_runs"]) == {1}
    assert sorted(table["loe_pct"].unique()) == [0.0, 50.0]
    assert "Hover holds at every LOE" in (tmp_path / "comparison.md").read_text()
    for figure in ("fig5_spiral_trajectories.png", "fig6_hover_ac1.png"):
        assert (tmp_path / figure).stat().st_size > 1000
    assert len(list((tmp_path / "runs").glob("*.json"))) == 4
    # Resuming the same sweep flies nothing again and gives the same table.
    again = quadrotor_cli.sweep_main(["--seeds", "1", "--duration", "0.5", "--trajectories", "hover,spiral", "--lambdas",
                                      "1.0,0.5", "--jobs", "1", "--backend", "serial", "--out", str(tmp_path)])
    assert "4 already in" in capsys.readouterr().err
    pd.testing.assert_frame_equal(again.reset_index(drop=True), table, check_dtype=False)


@pytest.mark.parametrize("flags, message", [
    (["--loe", "1.0"], "--loe"),
    (["--loe", "-0.1"], "--loe"),
    (["--rotor", "5"], "--rotor"),
    (["--rotor", "0"], "--rotor"),
    (["--duration", "-1"], "--duration"),
    (["--duration", "0"], "--duration"),
])
def test_single_flight_bad_input_exits_2_with_one_line(tmp_path, capsys, flags, message):
    with pytest.raises(SystemExit) as stop:
        quadrotor_cli.single_flight_main("lemniscate", [*flags, "--no-video", "--out", str(tmp_path)])
    assert stop.value.code == 2
    error = capsys.readouterr().err.strip().splitlines()[-1]
    assert "error:" in error and message in error


@pytest.mark.parametrize("flags, message", [
    (["--trajectories", "circle"], "--trajectories"),
    (["--lambdas", "1.0,0"], "--lambdas"),
    (["--lambdas", "1.5"], "--lambdas"),
    (["--duration", "-2"], "--duration"),
    (["--rotor", "7"], "--rotor"),
])
def test_sweep_bad_input_exits_2_with_one_line(tmp_path, capsys, flags, message):
    with pytest.raises(SystemExit) as stop:
        quadrotor_cli.sweep_main([*flags, "--out", str(tmp_path)])
    assert stop.value.code == 2
    assert message in capsys.readouterr().err.strip().splitlines()[-1]


def test_bad_input_through_the_script_is_one_line_without_traceback(tmp_path):
    result = _script("quad_hover.py", "--loe", "1.0", "--out", str(tmp_path))
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert result.stderr.strip().splitlines()[-1].startswith("quad_hover.py: error: argument --loe")


def test_omega_max_study_writes_its_table_and_figure(tmp_path, capsys):
    quadrotor_cli.sweep_main(["--seeds", "1", "--duration", "0.3", "--trajectories", "hover", "--lambdas", "1.0",
                              "--omega-max-study", "1500,2600", "--omega-max-lambdas", "0.5", "--backend", "serial",
                              "--quiet", "--out", str(tmp_path)])
    table = pd.read_csv(tmp_path / "omega_max_table.csv")
    assert sorted(table["omega_max"]) == [1500.0, 2600.0] and set(table["lambda"]) == {0.5}
    assert (tmp_path / "fig_loc_vs_omega_max.png").stat().st_size > 1000
    assert "omega_max [rad/s]" in (tmp_path / "omega_max_comparison.md").read_text()
    assert "omega max figure" in capsys.readouterr().out


@pytest.mark.render
def test_single_flight_renders_a_video_by_default(tmp_path, capsys, gl_available):
    video = tmp_path / "flight.mp4"
    quadrotor_cli.single_flight_main("hover", ["--loe", "0.5", "--duration", "0.5", "--video", str(video), "--size", "160x120",
                                               "--quiet", "--out", str(tmp_path)])
    assert video.stat().st_size > 1000
    assert f"video: {video}" in capsys.readouterr().out
