"""The cart-pole experiment scripts and the Table I study code: outputs, columns, the table's
statistics on known runs, the conclusions check, resume, and bad input (exit code 2)."""

import importlib.util
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mjcsd.studies.cartpole import study as cartpole_study
from mjcsd.studies.cartpole.analysis import conclusions, conclusions_markdown, markdown_table, summarize
from mjcsd.studies.cartpole.config import (DESTABILIZE, TABLE_COLUMNS, StudyError, Variant, destabilize_conditions,
                                           mass_conditions, study_specs, table_i_conditions)
from mjcsd.studies.cartpole.run import _command_ac1_end, run_spec
from mjcsd.studies.cartpole.study import run_study

ROOT = Path(__file__).resolve().parents[1]


def _script(name):
    spec = importlib.util.spec_from_file_location(f"_script_{name}", ROOT / "experiments" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _check_outputs(out: Path, names):
    for file in ("table.csv", "table.md", "runs.csv", "state_evolution.png", "ac1.png"):
        assert (out / file).is_file() and (out / file).stat().st_size > 0, file
    table = pd.read_csv(out / "table.csv")
    assert list(table.columns[:len(TABLE_COLUMNS)]) == list(TABLE_COLUMNS)
    assert list(table["condition"]) == list(names)
    assert (out / "runs").is_dir()
    return table


def test_destabilize_end_to_end_on_a_process_pool(tmp_path, capsys):
    out = tmp_path / "destabilize"
    _script("cartpole_destabilize").main(["--seeds", "2", "--duration", "1", "--jobs", "2", "--quiet",
                                          "--conditions", "d=1,d=3", "--out", str(out)])
    table = _check_outputs(out, ["d=1", "d=3"])
    assert list(table["n_runs"]) == [2, 2]
    assert list(table["d"]) == [1.0, 3.0] and list(table["M"]) == [2.0, 2.0]
    np.testing.assert_allclose(table["actuator_tau"], 33.3)
    markdown = (out / "table.md").read_text()
    assert "0.74" in markdown and "4.42" in markdown  # the paper's values beside ours
    assert "| d=1 |" in capsys.readouterr().out


def test_mass_end_to_end_with_no_actuator_and_noise_free_rows(tmp_path):
    out = tmp_path / "mass"
    names = ["M=0.1-no-actuator", "M=2", "M=0.1-noise-free-x0"]
    _script("cartpole_mass").main(["--seeds", "2", "--duration", "0.5", "--backend", "serial", "--quiet",
                                   "--conditions", ",".join(names), "--out", str(out)])
    table = _check_outputs(out, names)
    assert math.isnan(table.loc[0, "actuator_tau"])
    assert list(table["n_runs"]) == [2, 2, 1]  # the noise-free baseline runs once
    runs = pd.read_csv(out / "runs.csv")
    assert set(runs.columns) >= {"condition", "seed", "outcome", "mae_theta_rad", "median_ac1_pearson",
                                 "median_ac1_acf", "n_solves"}
    assert "not reported" in (out / "table.md").read_text()  # the noise-free rows


@pytest.mark.slow
@pytest.mark.parametrize("name", ["cartpole_destabilize", "cartpole_mass"])
def test_full_default_grids_with_tiny_runs(tmp_path, name):
    out = tmp_path / name
    _script(name).main(["--seeds", "2", "--duration", "1", "--quiet", "--out", str(out)])
    conditions = destabilize_conditions() if name == "cartpole_destabilize" else mass_conditions()
    _check_outputs(out, [c.name for c in conditions])


@pytest.mark.slow
def test_variants_end_to_end(tmp_path):
    out = tmp_path / "variants"
    _script("cartpole_variants").main(["--seeds", "1", "--duration", "0.5", "--quiet", "--out", str(out),
                                       "--variants", "paper,estimator=acf"])
    for file in ("variants.md", "variants.csv", "tables.csv"):
        assert (out / file).is_file()
    tables = pd.read_csv(out / "tables.csv")
    assert set(tables["variant"]) == {"paper", "estimator=acf"}
    assert set(tables["ac1_estimator"]) == {"pearson", "acf"}
    # the acf variant reused the paper variant's runs
    assert not (out / "estimator=acf" / "runs").exists()


def test_study_resumes_from_its_store(tmp_path):
    conditions = [c for c in destabilize_conditions() if c.name == "d=1"]
    options = {"backend": "serial", "progress": False}
    _, first = run_study(conditions, [0, 1], out=tmp_path, duration_s=0.3, sweep_options=options,
                         figures=False)
    _, again = run_study(conditions, [0, 1], out=tmp_path, duration_s=0.3, sweep_options=options,
                         figures=False)
    assert first.attrs["sweep"]["ran"] == 2 and again.attrs["sweep"]["ran"] == 0
    pd.testing.assert_series_equal(first["median_ac1_pearson"], again["median_ac1_pearson"])


def test_one_run_is_fixed_by_its_seed():
    spec = study_specs(mass_conditions(masses=[1.0], masses_without_actuator=[],
                                       noise_free_baseline=False),
                       [3], duration_s=0.5, variant=Variant())[0]
    a, b = run_spec(spec), run_spec(spec)
    assert a["trace"]["u_act"] == b["trace"]["u_act"]
    assert a["median_ac1_pearson"] == b["median_ac1_pearson"] and a["mae_theta_rad"] == b["mae_theta_rad"]
    assert a["n_solves"] == 25 and len(a["solve_times_us"]) == 25


class _Record:
    def __init__(self, u_cmd):
        self.log = {"u_cmd": np.repeat(u_cmd, 2)}  # held for two 100 Hz steps


def test_chatter_is_a_command_flipping_sign_at_the_controller_rate():
    rng = np.random.default_rng(0)
    flipping = 20.0 * (-1.0) ** np.arange(500) + rng.normal(0, 1, 500)
    assert _command_ac1_end(_Record(flipping)) < -0.9
    smooth = np.sin(np.arange(500) * 2 * np.pi * 2 / 50) + rng.normal(0, 0.1, 500)  # 2 Hz
    assert _command_ac1_end(_Record(smooth)) > 0.5
    assert _command_ac1_end(_Record(np.zeros(500))) is None
    assert _command_ac1_end(_Record(flipping[:50])) is None  # shorter than the window


def _fake_results():
    rows = []
    for seed, (outcome, t, mae, ac1) in enumerate([("stable", None, 0.01, 0.7), ("stable", None, 0.03, 0.8),
                                                   ("escaped", 2.0, 0.5, 0.95), ("escaped", 4.0, 0.7, 0.97),
                                                   ("diverged", None, None, None)]):
        rows.append({"condition": "d=2", "seed": seed, "outcome": outcome, "escape_time_s": t,
                     "mae_theta_rad": mae, "median_ac1_pearson": ac1, "median_ac1_acf": ac1 and ac1 - 0.03,
                     "command_ac1_end": (-0.9, 0.3, -0.95, 0.1, None)[seed]})
    return pd.DataFrame(rows)


def test_table_statistics_follow_the_stated_rules():
    conditions = [c for c in destabilize_conditions() if c.name in ("d=2", "d=1.5")]
    table = summarize(_fake_results(), conditions)
    row = table.set_index("condition").loc["d=2"]
    assert row["n_runs"] == 5
    assert row["escaped_pct"] == pytest.approx(40.0)
    assert row["diverged_pct"] == pytest.approx(20.0)
    assert row["mean_escape_time_s"] == pytest.approx(3.0)
    assert row["mae_theta_rad"] == pytest.approx((0.01 + 0.03 + 0.5 + 0.7) / 4)  # diverged runs left out
    assert row["median_ac1"] == pytest.approx(0.75)  # only the runs that did not escape
    assert row["chattering_pct"] == pytest.approx(50.0)  # of the runs that did not escape
    assert summarize(_fake_results(), conditions, "acf").set_index("condition").loc["d=2", "median_ac1"] \
        == pytest.approx(0.72)
    empty = table.set_index("condition").loc["d=1.5"]
    assert empty["n_runs"] == 0 and math.isnan(empty["escaped_pct"])
    markdown = markdown_table(table, conditions)
    assert "| d=1.5 |" in markdown and "not reported" in markdown
    assert "0.79" in markdown  # the paper's AC1 at d = 2


def _synthetic_table(ac1_by_d, escaped_by_d, mass_escape=100.0):
    conditions = table_i_conditions()
    rows = []
    for c in conditions:
        paper = c.paper_row()
        if c.experiment == DESTABILIZE:
            escaped, ac1 = escaped_by_d[c.destabilizing_amplifier], ac1_by_d[c.destabilizing_amplifier]
        elif not c.noise:
            escaped, ac1 = 0.0, 0.9
        else:
            escaped = paper.escaped_pct if c.cart_mass > 0.1 else mass_escape
            ac1 = paper.median_ac1 if paper.median_ac1 is not None else math.nan
        rows.append({"condition": c.name, "M": c.cart_mass, "d": c.destabilizing_amplifier,
                     "actuator_tau": c.actuator_tau_ms, "n_runs": 10, "escaped_pct": escaped,
                     "mean_escape_time_s": math.nan, "mae_theta_rad": 3e-3, "median_ac1": ac1,
                     "experiment": c.experiment, "noise": c.noise, "diverged_pct": 0.0, "ac1_estimator": "pearson"})
    return pd.DataFrame(rows)


def test_conclusions_are_checked_on_the_table():
    ac1 = {0.5: 0.73, 1.0: 0.74, 1.5: 0.76, 2.0: 0.79, 2.5: 0.83, 3.0: math.nan}
    escaped = {0.5: 0, 1.0: 0, 1.5: 0, 2.0: 0, 2.5: 0, 3.0: 98}
    verdicts = {v["id"]: v["holds"] for v in conclusions(_synthetic_table(ac1, escaped))}
    assert all(verdicts.values()), verdicts  # the paper's own table passes every check
    worse = conclusions(_synthetic_table({**ac1, 2.0: 0.70}, {**escaped, 2.5: 100, 3.0: 0}, mass_escape=0))
    verdicts = {v["id"]: v["holds"] for v in worse}
    assert not verdicts["no_escape_below_d3"] and not verdicts["d3_escapes"]
    assert not verdicts["ac1_rises_with_d"] and not verdicts["light_cart_escapes"]
    assert verdicts["heavy_cart_holds"] and verdicts["ac1_rises_as_cart_lightens"]
    text = conclusions_markdown({"paper": worse, "other": worse})
    assert text.count("\n| III-A") == len(worse)


@pytest.mark.parametrize("script, argv, message", [
    ("cartpole_mass", ["--masses", "0"], "must be a number in [0.001, 10000]"),
    ("cartpole_mass", ["--masses", "1,-0.5"], "item 2"),
    ("cartpole_mass", ["--masses-without-actuator", "0"], "must be a number in"),
    ("cartpole_destabilize", ["--amplifiers", "0"], "must be a number in (0, 10000]"),
    ("cartpole_destabilize", ["--amplifiers", "-1"], "must be a number in (0"),
    ("cartpole_destabilize", ["--conditions", "d=7"], "unknown condition"),
    ("cartpole_mass", ["--conditions", "M=0.1,heavy"], "unknown condition"),
    ("cartpole_destabilize", ["--seeds", "0"], "integer from 1"),
    ("cartpole_mass", ["--duration", "0"], "argument --duration"),
    ("cartpole_destabilize", ["--duration", "-1"], "argument --duration"),
    ("cartpole_destabilize", ["--measurement-delay", "-1"], "integer from 0 to 1000"),
    ("cartpole_destabilize", ["--estimator", "spearman"], "invalid choice"),
    ("cartpole_variants", ["--variants", "paper,fast"], "unknown name"),
    ("cartpole_variants", ["--seeds", "-3"], "integer from 1"),
])
def test_bad_input_is_one_line_and_exit_code_2(tmp_path, capsys, script, argv, message):
    with pytest.raises(SystemExit) as exit_info:
        _script(script).main(argv + ["--out", str(tmp_path / "out")])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert message in err[-1] and "Traceback" not in "\n".join(err)


def _broken_run(spec):
    raise RuntimeError("solver library missing")


def test_runs_that_raise_stop_the_study_with_one_message(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(cartpole_study, "run_spec", _broken_run)  # the name `run_study` calls
    conditions = [c for c in destabilize_conditions() if c.name == "d=1"]
    with pytest.raises(StudyError, match="2 of 2 runs raised.*solver library missing"):
        run_study(conditions, [0, 1], out=tmp_path, duration_s=0.3,
                  sweep_options={"backend": "serial", "progress": False})
    with pytest.raises(SystemExit) as exit_info:
        _script("cartpole_destabilize").main(["--seeds", "1", "--duration", "0.3", "--backend", "serial",
                                              "--quiet", "--conditions", "d=1", "--out", str(tmp_path / "b")])
    assert "solver library missing" in str(exit_info.value.code) and exit_info.value.code != 0


@pytest.mark.render
@pytest.mark.slow
def test_video_seeds_render_replayed_episodes(tmp_path, renders_folder):
    _script("cartpole_destabilize").main(["--seeds", "1", "--duration", "0.3", "--backend", "serial", "--quiet",
                                          "--conditions", "d=3", "--video-seeds", "1", "--size", "128x96",
                                          "--out", str(tmp_path / "out")])
    videos = list(renders_folder.glob("*.mp4"))
    assert len(videos) == 1 and "d-3_seed0" in videos[0].name and videos[0].stat().st_size > 1000
