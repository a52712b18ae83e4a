"""The real-craft study: its grid, its statistics against scipy, its table and report on synthetic
runs, its command line's refusals, and (slow marker aside) one short study end to end."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from mjcsd.studies.real_craft import analysis
from mjcsd.cli.real_craft import main
from mjcsd.studies.real_craft.config import (DAMAGE_VARIANTS, PAPER_CHAIN, REAL_CHAIN, RealCraftCondition,
                                             condition_from_spec,
                                             study_conditions, study_specs)


def test_grid_flies_only_none_at_zero_loe_and_every_variant_above():
    conditions = study_conditions()
    assert len(conditions) == 2 * 2 * (1 + 2 * len(DAMAGE_VARIANTS))
    assert all(c.damage == "none" for c in conditions if c.loss_of_effectiveness == 0)
    names = [c.name for c in conditions]
    assert len(set(names)) == len(names)
    specs = study_specs(conditions, [0, 1])
    assert len(specs) == 2 * len(conditions)
    assert RealCraftCondition(**specs[3].params["real_craft_flight"]) == conditions[1]


@pytest.mark.parametrize("changes, message", [
    ({"task": "loop"}, "unknown task"),
    ({"chain": "betaflight"}, "unknown chain"),
    ({"damage": "dent"}, "unknown damage"),
    ({"damage": "mass"}, "needs a loss of effectiveness"),
    ({"resampling": "spline"}, "unknown resampling"),
    ({"loss_of_effectiveness": 1.0}, "loss_of_effectiveness"),
    ({"damaged_rotor": 5}, "damaged_rotor"),
    ({"duration_s": -1.0}, "duration_s"),
])
def test_condition_refuses_nonsense(changes, message):
    with pytest.raises(ValueError, match=message):
        RealCraftCondition(**changes)


def test_paper_chain_reads_speeds_exactly_and_real_chain_through_telemetry():
    assert RealCraftCondition(chain=PAPER_CHAIN).flight_config().esc_telemetry is False
    assert RealCraftCondition(chain=REAL_CHAIN).flight_config().esc_telemetry is True
    lemniscate = RealCraftCondition(task="lemniscate_flight").trajectory().describe()
    assert lemniscate["amplitude_m"] == 2.0 and lemniscate["speed_m_s"] == 2.5


@pytest.mark.parametrize("successes, trials", [(0, 5), (1, 5), (3, 5), (5, 5), (17, 40), (0, 1)])
def test_wilson_interval_equals_scipy(successes, trials):
    interval = stats.binomtest(successes, trials).proportion_ci(confidence_level=0.95, method="wilson")
    low, high = analysis.wilson_interval(successes, trials)
    assert low == pytest.approx(100 * interval.low, abs=1e-9)
    assert high == pytest.approx(100 * interval.high, abs=1e-9)


def test_wilson_interval_refuses_impossible_counts():
    with pytest.raises(ValueError):
        analysis.wilson_interval(3, 2)
    assert all(math.isnan(v) for v in analysis.wilson_interval(0, 0))


def test_line_positions_fold_into_the_nyquist_band():
    for rate in (250.0, 500.0, 1000.0):
        for harmonic, frequency in analysis.line_positions(176.0, rate):
            assert 0.0 <= frequency <= rate / 2
            # A sampled cosine at the true frequency equals one at the folded frequency.
            n = np.arange(50)
            assert np.allclose(np.cos(2 * np.pi * harmonic * 176.0 * n / rate), np.cos(2 * np.pi * frequency * n / rate))


def _synthetic_runs() -> pd.DataFrame:
    """Five runs per condition with AC1 given per condition; lemniscate 21.5 % on the real chain
    with `all` damage loses control in four of five."""
    rows = []
    rng = np.random.default_rng(0)
    for condition in study_conditions():
        for seed in range(5):
            lost = (condition.task == "lemniscate_flight" and condition.chain == REAL_CHAIN
                    and condition.damage == "all" and condition.loss_of_effectiveness > 0.2 and seed < 4)
            level = 0.5 + condition.loss_of_effectiveness + (0.2 if condition.damage == "aero" else 0.0)
            row = {"key": f"{condition.name}-{seed}", "seed": seed, "rotor": 3,
                   "outcome": "loss_of_control" if lost else "tracked", "flyaway": lost and seed < 2,
                   "loc_time_s": 3.0 + seed if lost else None, "rms_position_error_m": 0.1,
                   "max_position_error_m": 40.0 if lost else 0.3, "real_time_factor": 30.0,
                   "any_rotor_saturated_pct": 0.0, "damaged_rotor_saturated_pct": 0.0,
                   "max_climb_above_reference_m": 3.0 if lost and seed < 2 else 0.1,
                   "damaged_rotor_frequency_hz": 176.0, "aliased_1p_at_250hz": 74.0, "aliased_1p_at_500hz": 176.0,
                   **condition.describe()}
            for rate in ("250", "500"):
                values = level + 0.01 * rng.standard_normal(4)
                for j in range(4):
                    row[f"ac1_{rate}hz_rotor{j + 1}"] = float(values[j])
                row[f"ac1_{rate}hz_max_rotor"] = float(values.max())
                row[f"rms_above_band_{rate}hz_damaged"] = 1.0
            rows.append(row)
    return pd.DataFrame(rows)


def test_condition_table_counts_and_intervals():
    runs = _synthetic_runs()
    table = analysis.condition_table(runs)
    assert len(table) == len(study_conditions())
    worst = table[(table["task"] == "lemniscate_flight") & (table["chain"] == REAL_CHAIN)
                  & (table["damage"] == "all") & np.isclose(table["loe_pct"], 21.5)].iloc[0]
    assert (worst["n_runs"], worst["n_loc"], worst["n_flyaway"], worst["loc_pct"]) == (5, 4, 2, 80.0)
    assert worst["loc_pct_low"] < 80.0 < worst["loc_pct_high"]
    # The median AC1 is over the runs that kept control only: the one tracked run's value.
    tracked = runs[(runs["key"] == "lemniscate_flight_loe21.5_indiflight-3inch_all-4")]
    assert worst["ac1_500hz_damaged"] == pytest.approx(float(tracked["ac1_500hz_rotor3"].iloc[0]))


def test_report_answers_the_three_questions_from_the_runs():
    runs = _synthetic_runs()
    text = analysis.report(analysis.condition_table(runs), runs, seeds=5, duration_s=20.0)
    for heading in ("## 1.", "## 2.", "## 3."):
        assert heading in text
    # The synthetic aero term raises AC1 by 0.2 in every damaged condition: found significant.
    assert "Raises AC1 significantly: `aero`" in text
    assert "`all` 4/5" in text  # the lemniscate losses at 21.5 %
    # AC1 rises with LOE at 14.6 % as much as at 21.5 % here: the "no difference at 14.6 %" half fails.
    assert "The finding holds for: no chain" in text


def test_worst_flights_put_losses_of_control_first():
    worst = analysis.worst_flights(_synthetic_runs(), 3)
    assert list(worst["outcome"]) == ["loss_of_control"] * 3
    assert list(worst["loc_time_s"]) == [3.0, 4.0, 5.0]


# Bad command-line input is in tests/test_bad_inputs.py, with every other script's.


def test_chain_options_reach_the_profile_and_the_store_key():
    from mjcsd.studies.real_craft.run import signal_chain

    plain = RealCraftCondition(chain=REAL_CHAIN)
    changed = RealCraftCondition(chain=REAL_CHAIN, chain_options={"rpm_filter_harmonics": 0, "soft_mount": [150, 0.1]})
    profile = signal_chain(changed)
    assert profile.rpm_filter_harmonics == 0 and profile.soft_mount.natural_hz == 150
    assert signal_chain(plain) == type(profile)()  # no options: the profile as published
    spec, other = study_specs([plain], [0])[0], study_specs([changed], [0])[0]
    assert spec.condition == other.condition and spec.params != other.params  # the store refuses the mix
    with pytest.raises(ValueError, match="twice"):
        RealCraftCondition(chain_options=(("rpm_filter_q", 1.0), ("rpm_filter_q", 2.0)))


@pytest.mark.parametrize("chain", [PAPER_CHAIN, REAL_CHAIN])
def test_a_cut_blade_with_every_term_off_flies_as_no_damage(chain):
    """With every damage term at zero the flight equals the undamaged one (same LOE, same physics)."""
    from mjcsd.flight import fly_compiled
    from mjcsd.studies.real_craft.run import PAPER_CHAIN_PHYSICS_RATE_HZ, signal_chain
    from mjcsd.systems.blade_damage import BladeDamage

    condition = RealCraftCondition(task="lemniscate_flight", loss_of_effectiveness=0.215, chain=chain, duration_s=1.0)
    silent = BladeDamage.from_loss_of_effectiveness(0.215, mass=False, aerodynamic=False, ripple=False)
    physics = PAPER_CHAIN_PHYSICS_RATE_HZ if chain == PAPER_CHAIN else None
    records = [fly_compiled(condition.flight_config(), 3, chain=signal_chain(condition), damage=damage,
                            trajectory=condition.trajectory(), physics_rate_hz=physics) for damage in (None, silent)]
    assert records[0].outcome == records[1].outcome
    np.testing.assert_allclose(records[1].log["position_ned"], records[0].log["position_ned"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(records[1].monitored, records[0].monitored, rtol=0, atol=1e-9)


def test_a_short_study_runs_end_to_end(tmp_path, capsys):
    """Two conditions on each chain, one short flight each: every output file, a report with the
    three answers, the rerun resumes (nothing flown twice)."""
    argv = ["--tasks", "hover", "--loe", "0,21.5", "--damage", "none,mass", "--seeds", "1", "--duration", "1",
            "--airframes", "paper",
            "--jobs", "1", "--backend", "serial", "--worst-videos", "0", "--quiet", "--out", str(tmp_path / "study")]
    table = main(argv)
    assert len(table) == 2 * 3 and set(table["chain"]) == {PAPER_CHAIN, REAL_CHAIN}
    for name in ("table.csv", "runs.csv", "report.md", "ac1_vs_loe.png", "spectra.png"):
        assert (tmp_path / "study" / name).stat().st_size > 0
    report = (tmp_path / "study" / "report.md").read_text()
    assert "## 1." in report and "## 2." in report and "## 3." in report
    real = table[table["chain"] == REAL_CHAIN]
    assert real["ac1_500hz_damaged"].notna().all() and table.loc[table["chain"] == PAPER_CHAIN, "ac1_500hz_damaged"].isna().all()
    runs_before = sorted(p.name for p in (tmp_path / "study" / "runs").iterdir())
    again = main(argv)
    assert sorted(p.name for p in (tmp_path / "study" / "runs").iterdir()) == runs_before
    pd.testing.assert_frame_equal(again.drop(columns=["median_real_time_factor"]),
                                  table.drop(columns=["median_real_time_factor"]))


def test_the_paper_airframe_keeps_its_store_keys_and_the_other_gets_its_own():
    """A paper-airframe condition's run parameters and key are those it had before the airframe
    factor existed (the field is left out at its default), so old stores resume."""
    import dataclasses as dc

    from mjcsd.sweep import grid

    condition = RealCraftCondition(task="lemniscate_flight", loss_of_effectiveness=0.146, chain=REAL_CHAIN,
                                   damage="all")
    before = {name: value for name, value in dc.asdict(condition).items() if name != "airframe"}
    [old] = grid([(condition.name, {"real_craft_flight": before})], [3])
    [spec] = study_specs([condition], [3])
    assert spec.key == old.key and "airframe" not in spec.params["real_craft_flight"]
    other = dc.replace(condition, airframe="tudelft-3inch")
    [other_spec] = study_specs([other], [3])
    assert other_spec.key != spec.key and other.name.endswith("_tudelft-3inch")
    assert condition_from_spec(other_spec) == other and condition_from_spec(spec) == condition
    with pytest.raises(ValueError, match="unknown airframe"):
        RealCraftCondition(airframe="x")


def test_the_study_flies_both_airframes_and_reports_what_changes(tmp_path):
    argv = ["--tasks", "hover", "--loe", "0,21.5", "--damage", "none", "--chains", REAL_CHAIN, "--seeds", "1",
            "--duration", "1", "--jobs", "1", "--backend", "serial", "--worst-videos", "0", "--quiet",
            "--out", str(tmp_path / "study")]
    table = main(argv)
    assert set(table["airframe"]) == {"paper", "tudelft-3inch"} and len(table) == 4
    speeds = table.set_index(["airframe", "loe_pct"])["median_rotor_speed_rad_s"]
    assert 1940 < speeds[("tudelft-3inch", 0.0)] < 2009 and 1090 < speeds[("paper", 0.0)] < 1120
    # The paper's reading of the LOE from the damaged rotor's hover speed: about 0 without a fault,
    # and positive but below the true 21.5 % with it (yaw balance holds the damaged rotor back).
    reading = table.set_index(["airframe", "loe_pct"])["loe_from_hover_speed_pct"]
    for name in ("paper", "tudelft-3inch"):
        assert abs(reading[(name, 0.0)]) < 1.0 and 0.0 < reading[(name, 21.5)] < 21.5
    report = (tmp_path / "study" / "report.md").read_text()
    assert "## What changes on the other airframe" in report and "# Airframe `tudelft-3inch`" in report
