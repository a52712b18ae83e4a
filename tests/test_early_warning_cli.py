"""The early-warning command line refuses bad input cleanly: exit code 2, one line naming the
problem on stderr, no traceback, and nothing left behind (no --out folder, no file, no video)."""

from __future__ import annotations

from pathlib import Path

import pytest

from mjcsd.cli import early_warning
from mjcsd.studies.early_warning import study as study_module

CASES = [
    (["--threshold", "nan"], "--threshold"),
    (["--threshold", "inf"], "--threshold"),
    (["--threshold", "-inf"], "--threshold"),
    (["--threshold", "high"], "--threshold"),
    (["--consecutive", "0"], "--consecutive"),
    (["--consecutive", "-3"], "--consecutive"),
    (["--consecutive", "2.5"], "--consecutive"),
    (["--floors", "0"], "--floors"),
    (["--floors", "-0.1"], "--floors"),
    (["--floors", "1.5"], "--floors"),
    (["--floors", "0.2,nan"], "--floors"),
    (["--floors", "0.2,0.2"], "--floors"),
    (["--false-alarms-per-hour", "0"], "--false-alarms-per-hour"),
    (["--false-alarms-per-hour", "-1"], "--false-alarms-per-hour"),
    (["--false-alarms-per-hour", "inf"], "--false-alarms-per-hour"),
    (["--ramp", "-1"], "--ramp"),
    (["--ramp-start", "nan"], "--ramp-start"),
    (["--ramp-start", "40"], "ramp_start_s"),
    (["--step-window", "5,2"], "--step-window"),
    (["--step-window", "5"], "--step-window"),
    (["--step-window", "2,45"], "step_window_s"),
    (["--omega-max", "0"], "--omega-max"),
    (["--safe-speed", "1"], "--safe-speed"),
    (["--safe-speed", "-0.1"], "--safe-speed"),
    (["--safe-transition", "-1"], "--safe-transition"),
    (["--safe-monitor", "variance_max"], "--safe-monitor"),
    (["--tasks", "hover", "--safe-tasks", "spiral"], "--safe-tasks"),
    (["--tasks", "circle"], "--tasks"),
    (["--systems", "boat"], "--systems"),
    (["--faults", "slow"], "--faults"),
    (["--min-lead", "-1"], "--min-lead"),
    (["--calibration-seeds", "0"], "--calibration-seeds"),
    (["--calibration-seeds", "boat=3"], "--calibration-seeds"),
    (["--calibration-seeds", "quadrotor=3"], "--calibration-seeds has no count for cartpole"),
    (["--calibration-seeds", "quadrotor=3,quadrotor=4"], "--calibration-seeds"),
    (["--healthy-seeds", "cartpole=0,quadrotor=2"], "--healthy-seeds"),
    (["--healthy-seeds", "-1"], "--healthy-seeds"),
    (["--k-values", "0,5"], "--k-values"),
    (["--k-values", "5,5"], "--k-values"),
    (["--k-values", "1.5"], "--k-values"),
    (["--seeds", "0"], "--seeds"),
    (["--cartpole-d", "0"], "--cartpole-d"),
    (["--cartpole-mass", "-2"], "--cartpole-mass"),
    (["--cartpole-d", "none", "--cartpole-mass", "none"], "cart-pole needs a drift"),
    (["--cartpole-drift", "30,5"], "--cartpole-drift"),
    (["--cartpole-action", "panic"], "--cartpole-action"),
    (["--duration", "0"], "--duration"),
    (["--jobs", "0"], "--jobs"),
]


def _tree(folder: Path) -> dict[str, bytes]:
    return {str(path.relative_to(folder)): path.read_bytes() for path in sorted(folder.rglob("*")) if path.is_file()}


def _accepted(*args, **kwargs):
    raise AssertionError("a bad input got past the checks")


@pytest.mark.parametrize("argv, fragment", CASES, ids=[" ".join(c[0]) for c in CASES])
def test_bad_input_is_refused_in_one_line_with_nothing_left_behind(argv, fragment, tmp_path, capsys, monkeypatch):
    from mjcsd import render

    renders = tmp_path / "renders"
    monkeypatch.setattr(render, "renders_dir", lambda: renders)
    monkeypatch.setattr(early_warning, "run_study", _accepted)
    monkeypatch.setattr(study_module, "run_sweep", _accepted)
    out = tmp_path / "out"
    before = _tree(tmp_path)
    with pytest.raises(SystemExit) as exit_info:
        early_warning.main([*argv, "--out", str(out), "--quiet"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err and fragment in err[-1] and "error" in err[-1], err
    assert "Traceback" not in "\n".join(err)
    assert not out.exists()
    assert _tree(tmp_path) == before
    assert not renders.exists()


def test_an_out_path_that_is_a_file_is_refused(tmp_path, capsys):
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    with pytest.raises(SystemExit) as exit_info:
        early_warning.main(["--out", str(a_file), "--quiet"])
    assert exit_info.value.code == 2
    assert "--out" in capsys.readouterr().err.strip().splitlines()[-1]
    assert a_file.read_text() == "x"


def test_the_flags_make_the_study_they_name(tmp_path):
    args = early_warning.parser().parse_args(
        ["--out", str(tmp_path / "o"), "--floors", "0.3", "--consecutive", "7", "--false-alarms-per-hour", "2",
         "--omega-max", "1900", "--esc-telemetry", "--safe-speed", "0", "--threshold", "0.8", "--systems",
         "quadrotor", "--tasks", "lemniscate", "--safe-tasks", "lemniscate", "--seeds", "3",
         "--calibration-seeds", "4", "--healthy-seeds", "quadrotor=3", "--first-seed", "10", "--calibration",
         "per_task", "--k-values", "100,1"])
    study = early_warning.study_from_arguments(args)
    assert study.floors == (0.3,) and study.skill.consecutive == 7 and study.skill.false_alarms_per_hour == 2
    assert study.skill.calibration == "per_task"
    assert study.quad_base.omega_max == 1900 and not study.quad_base.exact_rotor_speeds
    assert study.safe_speed_fraction == 0 and study.safe_threshold == 0.8
    calibration, evaluation = study.seed_sets()
    assert calibration == [10, 11, 12, 13] and evaluation == [14, 15, 16]
    seeds = {(spec.params["early_warning_flight"]["role"], spec.seed) for spec in study.specs()}
    assert {seed for role, seed in seeds if role == "calibration"} == set(calibration)
    assert {seed for role, seed in seeds if role == "evaluation"} == set(evaluation)
    assert study.k_values == (1, 100)
    monitor = study.safe_mode_monitor({})
    assert monitor.threshold == 0.8 and monitor.consecutive == 7 and monitor.channel == "max"
