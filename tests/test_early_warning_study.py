"""A tiny early-warning study end to end (short runs, two seeds): every output is written, the
in-loop alarms equal the offline rule, and a rerun resumes from the store."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mjcsd.cli import early_warning

# 8 s lemniscate flights with rotor 3 stepping to lambda 0.1 at 0.5 s (they lose control at ~6.8 s);
# 5 s cart-pole episodes with d drifting 1 -> 10 from 0.5 s over 2 s (the pole escapes at ~2.7 s).
TINY = ["--systems", "quadrotor,cartpole", "--tasks", "lemniscate", "--faults", "step", "--floors", "0.1",
        "--step-window", "0.5,0.5", "--duration", "8", "--safe-tasks", "lemniscate", "--seeds", "2",
        "--calibration-seeds", "2", "--healthy-seeds", "2", "--k-values", "1,5,25", "--cartpole-d", "10",
        "--cartpole-mass", "none", "--cartpole-drift", "0.5,2",
        "--cartpole-duration", "5", "--backend", "serial", "--quiet", "--no-video", "--min-lead", "0.2"]
OUTPUTS = ("table.csv", "thresholds.csv", "k_sweep.csv", "k_thresholds.csv", "safe_mode.csv", "lead_times.csv",
           "runs.csv", "settings.json", "report.md", "roc.png", "lead_times.png", "ac1_traces.png")


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("early_warning") / "out"
    table = early_warning.main([*TINY, "--out", str(out)])
    return out, table


def test_a_tiny_study_writes_every_output(tiny):
    out, table = tiny
    for name in OUTPUTS:
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    assert (out / "runs").is_dir()
    assert set(table["system"]) == {"quadrotor", "cartpole"}
    pooled = table[(table["task"] == "all") & (table["fault"] == "all")]
    assert {"ac1_max", "variance_max", "kurtosis_max", "lowfreq_max", "tau_max", "error"} <= set(pooled["score"])
    assert "saturation" in set(pooled[pooled["system"] == "quadrotor"]["score"])
    assert "saturation" not in set(pooled[pooled["system"] == "cartpole"]["score"])
    assert (pooled["n_loss"] == 2).all()  # every faulty run of the tiny grid loses control
    report = (out / "report.md").read_text()
    assert "Safe mode" in report and "calibration" in report
    assert "cannot resolve the target" in report  # 2 runs of seconds each: far below 3 h
    k_table = pd.read_csv(out / "k_sweep.csv")
    assert sorted(set(k_table["consecutive"])) == [1, 5, 25]
    main = pooled.set_index("score")
    at_five = k_table[(k_table["consecutive"] == 5) & (k_table["task"] == "all")
                      & (k_table["fault"] == "all")].set_index("score")
    for score in at_five.index:  # the sweep at the main k is the main table
        for column in ("threshold", "detected_pct", "false_alarms_per_hour", "lead_median_s"):
            np.testing.assert_allclose(at_five.loc[score, column], main.loc[score, column], equal_nan=True)
    settings = json.loads((out / "settings.json").read_text())
    assert settings["quadrotor airframe limit omega_max [rad/s]"] == "1950"


def test_calibration_and_evaluation_runs_use_disjoint_seeds(tiny):
    out, _ = tiny
    runs = pd.read_csv(out / "runs.csv")
    calibration = set(runs.loc[runs["role"] == "calibration", "seed"])
    evaluation = set(runs.loc[runs["role"] == "evaluation", "seed"])
    assert calibration == {0, 1} and evaluation == {2, 3}


def test_in_loop_alarms_equal_the_offline_rule_and_thresholds_are_the_calibrated_ones(tiny):
    out, _ = tiny
    safe = pd.read_csv(out / "safe_mode.csv")
    assert (safe["alarm_mismatch_offline"] == 0).all()
    runs = pd.read_csv(out / "runs.csv")
    thresholds = pd.read_csv(out / "thresholds.csv")
    monitored = runs[runs["monitored"].astype(bool)]
    for system in ("quadrotor", "cartpole"):
        expected = thresholds[(thresholds["system"] == system) & (thresholds["score"] == "ac1_max")]["threshold"]
        used = monitored[monitored["system"] == system]["threshold"].unique()
        np.testing.assert_allclose(used, [float(expected.iloc[0])])


def test_a_rerun_resumes_and_a_lost_run_is_redone(tiny, capsys):
    out, table = tiny
    before = (out / "table.csv").read_bytes()
    records = sorted((out / "runs" / "runs").glob("*.json"))
    assert records
    stamps = {path: path.stat().st_mtime_ns for path in records}
    early_warning.main([*TINY, "--out", str(out)])
    assert {path: path.stat().st_mtime_ns for path in records} == stamps  # nothing flown again
    assert (out / "table.csv").read_bytes() == before
    records[0].unlink()
    early_warning.main([*TINY, "--out", str(out)])
    assert records[0].is_file()
    assert (out / "table.csv").read_bytes() == before  # the same run, the same numbers


def test_a_changed_setting_under_the_same_out_is_refused_in_one_line(tiny, capsys):
    out, _ = tiny
    changed = [item if item != "0.5,0.5" else "0.6,0.6" for item in TINY]
    with pytest.raises(SystemExit) as exit_info:
        early_warning.main([*changed, "--out", str(out)])
    assert exit_info.value.code == 2
    assert "--out" in capsys.readouterr().err.strip().splitlines()[-1]


def test_a_video_shows_the_alarm(tmp_path, monkeypatch):
    from mjcsd import render

    if not render.render_available():
        pytest.skip("no GL backend for rendering")
    monkeypatch.setattr(render, "renders_dir", lambda: tmp_path / "renders")
    argv = [item for item in TINY if item != "--no-video"]
    argv = [*argv, "--systems", "quadrotor", "--fps", "5", "--size", "160x120", "--out", str(tmp_path / "out")]
    early_warning.main(argv)
    videos = sorted((tmp_path / "renders").glob("early_warning_lemniscate*.mp4"))
    assert len(videos) == 2 and all(path.stat().st_size > 0 for path in videos)
    assert Path(videos[0]).suffix == ".mp4"
