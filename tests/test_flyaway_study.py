"""The flyaway study (`mjcsd.studies.flyaway`): its grid, its findings' rules on constructed runs, the
clipping arithmetic against its closed form, and one small study end to end from the command line."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mjcsd.studies.flyaway import analysis, config

ROOT = Path(__file__).resolve().parent.parent


def _clipped_mean_closed_form(amplitude, mean, clip):
    """The mean of clip(mean + A sin t, -clip, clip) over a period, integrated by hand."""
    value = mean
    if mean + amplitude > clip:
        t1 = math.asin((clip - mean) / amplitude)
        value -= (2 * amplitude * math.cos(t1) - (clip - mean) * (math.pi - 2 * t1)) / (2 * math.pi)
    if mean - amplitude < -clip:
        t1 = math.asin((clip + mean) / amplitude)
        value += (2 * amplitude * math.cos(t1) - (clip + mean) * (math.pi - 2 * t1)) / (2 * math.pi)
    return value


@pytest.mark.parametrize("amplitude", [10.0, 16.0, 24.0, 60.0])
def test_the_clipping_bias_equals_its_closed_form(amplitude):
    expected = _clipped_mean_closed_form(amplitude, 1.0, 16.0) - 1.0
    assert analysis.clipped_sine_bias_g(amplitude) == pytest.approx(expected, abs=1e-6)
    if expected < -1e-6:
        assert analysis.amplitude_for_bias_g(-expected) == pytest.approx(amplitude, rel=1e-4)


def test_every_variant_is_a_valid_real_chain_and_differs_from_the_firmware_in_its_switch():
    from mjcsd.studies.real_craft.run import signal_chain

    firmware = signal_chain(config.variant_condition("firmware", "hover", 0.215))
    assert (firmware.thrust_feedback, firmware.estimator.kind, firmware.esc_command_path) == ("accelerometer", "ekf", True)
    for name in config.VARIANTS:
        profile = signal_chain(config.variant_condition(name, "hover", 0.215))
        if name != "firmware":
            assert profile != firmware, name
    assert signal_chain(config.variant_condition("no clipping", "hover", 0.0)).accelerometer.range_g == 1000.0
    assert config.variant_condition("firmware", "hover", 0.0).damage == "none"
    assert config.variant_condition("firmware", "hover", 0.146).damage == "all"
    with pytest.raises(ValueError, match="unknown variant"):
        config.cells(["firmware", "gps"])


def _runs(flyaways_by_loe, variant="firmware", task="lemniscate_flight", n=10):
    rows = []
    for loe, count in flyaways_by_loe.items():
        for seed in range(n):
            flew = seed < count
            rows.append({"variant": variant, "task": task, "loe_pct": loe, "seed": seed, "rotor": 3,
                         "outcome": "loss_of_control" if flew else "tracked", "flyaway": flew,
                         "flyaway_time_s": 8.0 if flew else math.nan, "max_climb_above_reference_m": 3.0 if flew else 0.1,
                         "ac1_500hz_rotor3": 0.7 + 0.001 * loe + 0.001 * seed, "ac1_max_damaged": 0.86 if loe == 0 else 0.95,
                         **{analysis.threshold_column(t): (5.0 if (loe > 0 and t <= 0.95) else math.nan)
                            for t in config.AC1_THRESHOLDS},
                         **{c: 0.0 for c in ("acc_clip_pct", "acc_z_bias_m_s2", "estimate_error_max_m",
                                             "rms_position_error_m", "damaged_rotor_saturated_pct")}})
    return pd.DataFrame(rows)


def test_the_flyaway_finding_holds_only_for_the_papers_pattern():
    pattern = _runs({0.0: 0, 14.6: 0, 21.5: 4})
    table = analysis.cell_table(pattern)
    assert analysis.reproduces_flyaways(table, "firmware", "lemniscate_flight").holds is True
    for wrong in ({0.0: 0, 14.6: 0, 21.5: 0}, {0.0: 0, 14.6: 2, 21.5: 4}, {0.0: 1, 14.6: 0, 21.5: 4}):
        table = analysis.cell_table(_runs(wrong))
        assert analysis.reproduces_flyaways(table, "firmware", "lemniscate_flight").holds is False, wrong


def test_the_alarm_threshold_is_calibrated_on_healthy_flights_and_gives_the_lead_time():
    table = analysis.cell_table(_runs({0.0: 0, 14.6: 0, 21.5: 4}))
    top = table[table["loe_pct"] == 21.5].iloc[0]
    assert top["alarm_threshold"] == 0.88  # the lowest threshold above the healthy flights' 0.86
    assert top["median_lead_s"] == pytest.approx(3.0) and top["n_flyaway_warned"] == 4


def test_the_ac1_ordering_rule():
    runs = _runs({0.0: 0, 14.6: 0, 21.5: 0})
    found = analysis.ac1_ordering(runs, "firmware", "lemniscate_flight")
    assert found["ordering"].holds is True  # 21.5 % above both by construction (0.001 per LOE percent)
    flat = runs.assign(ac1_500hz_rotor3=0.7 + 0.001 * runs["seed"])
    assert analysis.ac1_ordering(flat, "firmware", "lemniscate_flight")["ordering"].holds is False


def test_a_small_study_from_the_command_line(tmp_path):
    out = tmp_path / "study"
    command = [sys.executable, str(ROOT / "experiments" / "quad_flyaway.py"), "--variants", "firmware,earlier chain",
               "--tasks", "hover", "--loe", "0,21.5", "--seeds", "2", "--duration", "2", "--jobs", "1",
               "--backend", "serial", "--no-video", "--quiet", "--out", str(out), "--publish", str(tmp_path / "docs")]
    result = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stderr[-2000:]
    table = pd.read_csv(out / "table.csv")
    assert len(table) == 4 and set(table["variant"]) == {"firmware", "earlier chain"}
    assert (table["n_runs"] == 2).all()
    report = (out / "report.md").read_text()
    assert "Does any combination reproduce" in report and "Which switch matters" in report
    findings = json.loads((out / "findings.json").read_text())
    assert {f["variant"] for f in findings} == {"firmware", "earlier chain"}
    assert (out / "rates.png").stat().st_size > 10_000 and (out / "mechanism.png").stat().st_size > 10_000
    assert "](rates.png)" in report and "](mechanism.png)" in report
    page = (tmp_path / "docs" / "flyaway.md").read_text()
    assert "> Generated by `python experiments/quad_flyaway.py" in page and "](flyaway/mechanism.png)" in page
    assert (tmp_path / "docs" / "flyaway" / "rates.png").exists()
    runs = pd.read_csv(out / "runs.csv")
    firmware = runs[runs["variant"] == "firmware"]
    assert np.all(np.isfinite(firmware["estimate_error_max_m"]))  # the estimator flew
    assert np.all(np.isnan(runs.loc[runs["variant"] == "earlier chain", "estimate_error_max_m"]))
    again = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=900)  # resumes: nothing to fly
    assert again.returncode == 0 and pd.read_csv(out / "table.csv").equals(table)


@pytest.mark.parametrize("argv, message", [(["--variants", "gps"], "unknown variant"),
                                           (["--variants", "firmware,firmware"], "named twice"),
                                           (["--tasks", "loop"], "loop"), (["--loe", "120"], ""),
                                           (["--publish", __file__], "--publish")])
def test_bad_input_is_one_line_and_exit_2(argv, message):
    result = subprocess.run([sys.executable, str(ROOT / "experiments" / "quad_flyaway.py"), *argv],
                            cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert result.returncode == 2
    assert message in result.stderr
    assert len([line for line in result.stderr.splitlines() if line.startswith("quad_flyaway.py: error")]) == 1
