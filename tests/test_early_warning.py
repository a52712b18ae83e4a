"""The early-warning study's pieces: the run codec, the fault as flown, the score series, the
alarm-at-every-threshold reduction against `indicators.AlarmRule`, the skill definitions on
synthetic runs (an alarm exactly at the loss has lead time 0, ...), the safe-mode table, and the
video panel's alarm marker."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd
import pytest
import scipy.stats

from mjcsd import indicators
from mjcsd.report import stats, verdicts
from mjcsd.studies.early_warning import analysis, scores
from mjcsd.studies.early_warning.config import (CALIBRATION, EVALUATION, CartPoleWarningEpisode, MonitorSpec,
                                                QuadWarningFlight, cartpole_episode_from_spec, cartpole_specs,
                                                quad_flight_from_spec, quad_flights, quad_specs, safe_mode_flights,
                                                seed_sets, step_time)


# ---------------------------------------------------------------------------------------------
# Runs and their codec

def test_every_flight_and_episode_round_trips_through_its_spec():
    monitor = MonitorSpec(threshold=0.8123456789, consecutive=3, channel=2)
    flights = quad_flights(("hover", "spiral"), (0.2, 0.1), ("ramp", "step"))
    flights += safe_mode_flights(monitor, ("spiral",), (0.1,), speed_fraction=0.25, transition_s=0.7)
    specs = quad_specs(flights, [0, 1], [2, 3])
    assert len(specs) == len({spec.key for spec in specs})
    for spec in specs:
        flight = quad_flight_from_spec(spec)
        assert flight in flights and flight.name == spec.condition
    episodes = [CartPoleWarningEpisode(), CartPoleWarningEpisode(drift="cart_mass", final_value=0.3),
                CartPoleWarningEpisode(drift="destabilizing_amplifier", final_value=6.0, monitor=monitor,
                                       safe_action="firm")]
    for spec in cartpole_specs(episodes, [0], [5]):
        assert cartpole_episode_from_spec(spec) in episodes


def test_calibration_and_evaluation_seeds_are_disjoint_and_roles_get_their_own():
    calibration, evaluation = seed_sets(5, 7, first_seed=3)
    assert not set(calibration) & set(evaluation) and len(calibration) == 7 and len(evaluation) == 5
    specs = quad_specs(quad_flights(("lemniscate",), (0.1,), ("step",)), calibration, evaluation)
    for spec in specs:
        role = spec.params["early_warning_flight"]["role"]
        assert spec.seed in (calibration if role == CALIBRATION else evaluation)


def test_the_step_time_is_the_seeds_and_inside_its_window():
    times = [step_time(seed, (2.0, 12.0)) for seed in range(200)]
    assert times == [step_time(seed, (2.0, 12.0)) for seed in range(200)]
    assert min(times) >= 2.0 and max(times) <= 12.0 and len(set(times)) == 200
    assert scipy.stats.kstest((np.array(times) - 2.0) / 10.0, "uniform").pvalue > 1e-3
    assert step_time(4, (5.0, 5.0)) == 5.0


def test_the_fault_as_flown():
    ramp = QuadWarningFlight(fault="ramp", floor=0.2, ramp_start_s=2.0, ramp_s=4.0)
    t = np.array([0.0, 2.0, 3.0, 6.0, 9.0])
    np.testing.assert_allclose(ramp.effectiveness_at(t, 0), [1.0, 1.0, 0.8, 0.2, 0.2])
    config = ramp.flight_config(0)
    assert config.fault_start_s == 2.0 and config.fault_ramp_s == 4.0
    assert config.loss_of_effectiveness == pytest.approx(0.8) and config.omega_max == 1950.0
    assert not config.esc_telemetry
    step = QuadWarningFlight(fault="step", floor=0.1, step_window_s=(3.0, 9.0))
    start = step.fault_start_s(7)
    assert step.flight_config(7).fault_start_s == start and step.flight_config(7).fault_ramp_s == 0.0
    np.testing.assert_allclose(step.effectiveness_at(np.array([start - 1e-6, start]), 7), [1.0, 0.1])
    healthy = QuadWarningFlight()
    assert healthy.fault_start_s(0) is None and healthy.flight_config(0).loss_of_effectiveness == 0.0


@pytest.mark.parametrize("options, fragment", [
    ({"floor": 0.0, "fault": "ramp"}, "floor"), ({"floor": 1.2, "fault": "ramp"}, "floor"),
    ({"floor": math.nan, "fault": "ramp"}, "floor"), ({"fault": "none", "floor": 0.5}, "healthy"),
    ({"fault": "ramp", "floor": 0.5, "role": CALIBRATION}, "calibration"), ({"task": "circle"}, "task"),
    ({"ramp_s": -1.0}, "ramp_s"), ({"step_window_s": (5.0, 1.0)}, "step_window_s"),
    ({"safe_speed_fraction": 0.5}, "monitor"), ({"omega_max": 0.0}, "omega_max"),
])
def test_bad_flights_are_refused_in_one_line(options, fragment):
    with pytest.raises(ValueError, match=fragment) as info:
        QuadWarningFlight(**options)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("options, fragment", [
    ({"threshold": math.inf}, "threshold"), ({"threshold": math.nan}, "threshold"),
    ({"threshold": 0.5, "consecutive": 0}, "consecutive"), ({"threshold": 0.5, "channel": "min"}, "channel"),
])
def test_bad_monitors_are_refused(options, fragment):
    with pytest.raises(ValueError, match=fragment):
        MonitorSpec(**options)


# ---------------------------------------------------------------------------------------------
# Scores

def test_saturation_fraction_against_a_naive_window():
    rng = np.random.default_rng(0)
    commands = rng.choice([300.0, 1000.0, 1950.0], size=(400, 4), p=[0.05, 0.9, 0.05])
    got = scores.saturation_fraction(commands, 300.0, 1950.0, 50)
    at_limit = np.any((commands == 300.0) | (commands == 1950.0), axis=1)
    naive = [at_limit[max(0, i - 49):i + 1].mean() for i in range(400)]
    np.testing.assert_allclose(got, naive, atol=1e-12)


def test_score_columns_are_the_indicators_on_the_detrended_signal():
    rng = np.random.default_rng(1)
    signal = np.cumsum(rng.normal(size=(600, 4)), axis=0) * 0.1 + 1000.0
    ac1 = indicators.resilience_indicator(signal, 3, 24)
    columns = scores.score_columns(signal, ac1, detrend_window=3, window=24, rate_hz=250.0, damaged=2,
                                   saturation=np.zeros(600), error=np.ones(600))
    detrended = indicators.moving_average_detrend(signal, 3)
    variance = indicators.rolling_variance(detrended, 24)
    np.testing.assert_allclose(columns["variance_damaged"], variance[:, 2], equal_nan=True)
    finite = np.isfinite(variance).all(axis=1)
    np.testing.assert_allclose(columns["variance_max"][finite], variance[finite].max(axis=1))
    # |skewness| of one window against scipy
    skew_max = max(abs(scipy.stats.skew(detrended[200 - 23:201, j], bias=True)) for j in range(4))
    assert columns["skewness_max"][200] == pytest.approx(skew_max, rel=1e-9)
    assert columns["kurtosis_damaged"][200] == pytest.approx(
        scipy.stats.kurtosis(detrended[200 - 23:201, 2], fisher=True, bias=True), rel=1e-9)
    assert columns["lowfreq_max"][300] == pytest.approx(max(
        indicators.rolling_low_frequency_fraction(detrended[300 - 23:301, j], 24, scores.LOW_FREQUENCY_CUTOFF)[-1]
        for j in range(4)), rel=1e-12)
    # the trend of the damaged rotor's AC1 over the last 2 s (500 samples at 250 Hz)
    assert columns["tau_damaged"][599] == pytest.approx(
        scipy.stats.kendalltau(np.arange(500), ac1[100:600, 2]).statistic, rel=1e-9)
    derived = scores.derived_scores(columns, 4, 2)
    np.testing.assert_allclose(derived["std_damaged"] ** 2, derived["variance_damaged"], equal_nan=True)
    np.testing.assert_array_equal(derived["ac1_ch3"], ac1[:, 2])


def test_the_trend_score_is_kendalls_tau_of_the_last_window():
    rng = np.random.default_rng(2)
    ac1 = np.concatenate([np.full(10, np.nan), rng.normal(size=90)])
    tau = scores.trend_series(ac1, 30)
    assert tau[99] == pytest.approx(scipy.stats.kendalltau(np.arange(30), ac1[70:100]).statistic, rel=1e-12)
    assert np.isnan(tau[:38]).all()


# ---------------------------------------------------------------------------------------------
# The alarm at every threshold

@pytest.mark.parametrize("seed", range(5))
def test_margin_gives_the_rules_first_alarm_and_onsets_at_every_threshold(seed):
    rng = np.random.default_rng(seed)
    series = rng.normal(size=300).cumsum() * 0.1
    series[rng.integers(0, 300, 5)] = np.nan
    for k in (1, 2, 5):
        margin = analysis.alarm_margin(series, k)
        index, values = analysis.staircase(margin)
        for threshold in np.quantile(series[np.isfinite(series)], [0.1, 0.5, 0.9, 0.99]):
            rule = indicators.AlarmRule(float(threshold), k)
            assert analysis.first_record_above(index, values, threshold) == rule.first_alarm(series)
            assert analysis.onset_count(margin, threshold) == len(rule.alarm_onsets(series))
            start = 120
            after = rule.first_alarm(series[start - k + 1:])
            expected = None if after is None else after + start - k + 1
            s_index, s_values = analysis.staircase(margin, start)
            assert analysis.first_record_above(s_index, s_values, threshold) == expected
            assert analysis.largest_until(s_index, s_values, 200) == pytest.approx(np.max(margin[start:201]))


def _frame(time, ac1, *, error=None):
    n = len(time)
    columns = {"time": time, "effectiveness": np.ones(n), "ac1_1": ac1,
               "saturation": np.full(n, np.nan), "error": np.zeros(n) if error is None else error}
    for name in scores.STATISTICS:
        columns[f"{name}_max"] = np.zeros(n)
    columns["tau_max"] = np.zeros(n)
    return pd.DataFrame(columns)


def _trace(ac1, *, fault="drift_d", loss=None, start=None, role=EVALUATION, seed=0, task="balance", rate=100.0,
           consecutive=1):
    time = (np.arange(len(ac1)) + 1) / rate
    row = {"key": f"{fault}-{seed}-{role}", "system": "cartpole", "task": task, "fault": fault,
           "fault_level": 6.0 if fault != "none" else math.nan, "role": role, "seed": seed,
           "loc": loss is not None, "failure_time_s": None if loss is None else time[loss], "fault_start_s": start}
    return analysis.make_trace(row, _frame(time, np.asarray(ac1, dtype=float)), consecutive=consecutive,
                               channels=1, damaged=None, rate_hz=rate)


OPTIONS = analysis.SkillOptions(consecutive=1, false_alarms_per_hour=1.0, min_lead_s=0.5)


def test_an_alarm_exactly_at_the_loss_has_lead_time_zero():
    ac1 = np.full(300, 0.2)
    ac1[-1] = 0.9  # crosses at the loss sample itself
    trace = _trace(ac1, loss=299, start=0.5)
    healthy = [_trace(np.full(300, 0.2), fault="none", seed=1)]
    row = analysis.skill_row([trace], healthy, "ac1_max", 0.5, OPTIONS)
    assert row["detected_pct"] == 100.0 and row["lead_median_s"] == 0.0 and row["useful_pct"] == 0.0


def test_lead_time_is_loss_minus_alarm_and_moves_with_the_loss():
    base = np.full(400, 0.2)
    base[200:] = 0.9
    healthy = [_trace(np.full(400, 0.2), fault="none", seed=1)]
    for loss in (250, 300, 399):
        row = analysis.skill_row([_trace(base, loss=loss, start=0.5)], healthy, "ac1_max", 0.5, OPTIONS)
        assert row["lead_median_s"] == pytest.approx((loss - 200) / 100.0)
        assert row["useful_pct"] == (100.0 if (loss - 200) / 100.0 >= 0.5 else 0.0)


def test_an_alarm_before_the_fault_is_a_false_alarm_and_detection_waits_for_the_fault():
    ac1 = np.full(400, 0.2)
    ac1[50:60] = 0.9  # before the fault at 1 s (sample 99)
    ac1[300:] = 0.9
    trace = _trace(ac1, loss=399, start=1.0)
    healthy = [_trace(np.full(400, 0.2), fault="none", seed=1)]
    row = analysis.skill_row([trace], healthy, "ac1_max", 0.5, OPTIONS)
    assert row["pre_fault_alarm_pct"] == 100.0
    assert row["lead_median_s"] == pytest.approx(0.99)  # from the alarm at sample 300, not 50


def test_a_loss_run_that_never_alarms_is_missed_and_a_kept_run_that_alarms_is_counted_apart():
    missed = _trace(np.full(300, 0.2), loss=299, start=0.5, seed=3)
    kept = np.full(300, 0.2)
    kept[100:] = 0.9
    kept = _trace(kept, loss=None, start=0.5, seed=4)
    row = analysis.skill_row([missed, kept], [_trace(np.full(300, 0.2), fault="none", seed=1)], "ac1_max", 0.5,
                             OPTIONS)
    assert row["n_loss"] == 1 and row["detected_pct"] == 0.0 and math.isnan(row["lead_median_s"])
    assert row["alarm_kept_control_pct"] == 100.0 and row["loss_pct"] == 50.0


def test_false_alarms_per_hour_count_onsets_over_healthy_hours():
    ac1 = np.full(3600, 0.2)  # 36 s at 100 Hz
    ac1[[100, 101, 500, 2000]] = 0.9  # three onsets
    healthy = _trace(ac1, fault="none", seed=1)
    faulty = _trace(np.full(300, 0.2), loss=299, start=0.5)
    row = analysis.skill_row([faulty], [healthy], "ac1_max", 0.5, OPTIONS)
    assert row["false_alarms_per_hour"] == pytest.approx(3 / (36 / 3600))
    assert row["healthy_alarm_pct"] == 100.0


def test_the_calibrated_threshold_meets_the_target_on_its_own_runs():
    rng = np.random.default_rng(5)
    calibration = [_trace(rng.normal(size=36000) * 0.1, fault="none", seed=s, role=CALIBRATION, consecutive=3)
                   for s in range(3)]  # 0.3 h
    options = dataclasses.replace(OPTIONS, consecutive=3, false_alarms_per_hour=20.0)
    table = analysis.thresholds(calibration, ["ac1_max"], options)
    threshold = table[("cartpole", "all", "ac1_max")]
    onsets = sum(analysis.onset_count(t.margins["ac1_max"], threshold) for t in calibration)
    hours = sum(t.hours for t in calibration)
    assert onsets / hours <= 20.0
    lower = np.nextafter(np.float32(threshold), np.float32(-np.inf))
    assert sum(analysis.onset_count(t.margins["ac1_max"], float(lower)) for t in calibration) / hours > 20.0


@pytest.mark.parametrize("seed", range(3))
def test_auc_is_the_mann_whitney_probability(seed):
    rng = np.random.default_rng(seed)
    losses = [_trace(np.concatenate([np.full(100, 0.2), rng.normal(0.6, 0.2, 200)]), loss=299, start=0.5, seed=s)
              for s in range(12)]
    healthy = [_trace(rng.normal(0.4, 0.2, 300), fault="none", seed=100 + s) for s in range(15)]
    row = analysis.skill_row(losses, healthy, "ac1_max", 0.5, OPTIONS)
    positive = [float(np.max(t.stairs["ac1_max"][1])) for t in losses]
    negative = [float(np.max(t.margins["ac1_max"])) for t in healthy]
    u = scipy.stats.mannwhitneyu(positive, negative).statistic
    assert row["auc"] == pytest.approx(u / (len(positive) * len(negative)))


def test_the_skill_table_pools_tasks_and_faults():
    healthy_cal = [_trace(np.full(200, 0.3), fault="none", seed=s, role=CALIBRATION) for s in range(3)]
    healthy = [_trace(np.full(200, 0.3), fault="none", seed=10 + s) for s in range(3)]
    ac1 = np.full(300, 0.2)
    ac1[150:] = 0.95
    faulty = [_trace(ac1, loss=299, start=0.5, seed=20 + s) for s in range(2)]
    faulty += [_trace(ac1, fault="drift_M", loss=299, start=0.5, seed=30 + s) for s in range(2)]
    table = analysis.skill_table(healthy_cal + healthy + faulty, ["ac1_max", "error"], OPTIONS)
    pooled = table[(table["task"] == "all") & (table["fault"] == "all") & (table["score"] == "ac1_max")].iloc[0]
    assert pooled["n_loss"] == 4 and pooled["detected_pct"] == 100.0 and pooled["threshold"] == pytest.approx(0.3)
    assert set(table["fault"]) == {"drift_d", "drift_M", "all"}


def test_the_safe_mode_table_counts_losses_with_wilson_intervals():
    runs = pd.DataFrame({"system": "quadrotor", "task": "lemniscate", "fault": "ramp", "fault_level": 0.1,
                         "safe_mode": [False] * 4 + [True] * 4, "outcome": "tracked",
                         "loc": [True, True, True, False, False, False, False, False],
                         "alarm_time_s": [5.0, 5.1, None, 6.0, 5.0, 5.1, None, 6.0],
                         "fault_start_s": 2.0, "alarm_index": [1249, 1274, None, 1499] * 2,
                         "offline_alarm_index": [1249, 1274, None, 1499] * 2})
    table = analysis.safe_mode_table(runs)
    off, on = table.iloc[0], table.iloc[1]
    assert (off["n_loss"], on["n_loss"]) == (3, 0) and off["alarm_mismatch_offline"] == 0
    low, high = analysis.wilson_interval(3, 4)
    assert off["loss_pct_low"] == pytest.approx(low) and off["loss_pct_high"] == pytest.approx(high)
    assert on["loss_pct_low"] == 0.0 and off["alarm_pct"] == 75.0


# ---------------------------------------------------------------------------------------------
# The video panel shows the alarm

def _panel_record(alarm_time_s=None, threshold=None):
    from mjcsd.episode import EpisodeRecord, IndicatorSettings

    t = 0.01 * np.arange(1, 101)
    ac1 = np.tile(np.linspace(-0.2, 0.9, 100)[:, None], (1, 1))
    ac1[:20] = np.nan
    metadata = {} if alarm_time_s is None else {"alarm_time_s": alarm_time_s}
    if threshold is not None:
        metadata["alarm_threshold"] = threshold
    return EpisodeRecord("stable", "stable", None, None, t, {"qpos": np.zeros((100, 7))}, np.zeros((100, 1)), ac1,
                         IndicatorSettings(2, 8, ("u",)), 0, 1.0, 0.0, metadata)


def test_the_panel_marks_the_alarm_once_it_has_sounded():
    from mjcsd import render
    from mjcsd.render.panels import ALARM_COLOUR

    def amber(image):
        return int(np.sum(np.all(np.abs(image.astype(int) - np.asarray(ALARM_COLOUR)) <= 10, axis=-1)))

    silent = render.panel_frame(_panel_record(), 0.8, (320, 120))
    before = render.panel_frame(_panel_record(0.6, 0.7), 0.5, (320, 120))
    after = render.panel_frame(_panel_record(0.6, 0.7), 0.8, (320, 120))
    assert amber(silent) == 0
    assert 0 < amber(before) < amber(after)  # the threshold line, then the marker and the banner
    no_line = render.panel_frame(_panel_record(0.6), 0.5, (320, 120))
    assert amber(no_line) == 0


def test_a_sweep_worker_imports_no_pandas_and_no_matplotlib():
    import subprocess
    import sys

    code = ("import sys; from mjcsd.studies.early_warning.run import run_spec; "
            "print(sorted(m for m in ('pandas', 'matplotlib', 'argparse') if m in sys.modules))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert result.stdout.strip() == "[]", result.stdout


def test_the_paired_lead_against_the_controllers_own_error():
    healthy_cal = [_trace(np.full(400, 0.3), fault="none", seed=s, role=CALIBRATION) for s in range(2)]
    healthy = [_trace(np.full(400, 0.3), fault="none", seed=10 + s) for s in range(2)]
    faulty = []
    for seed, (ac1_at, error_at) in enumerate(((200, 250), (220, 250), (300, 250))):
        ac1 = np.full(400, 0.2)
        ac1[ac1_at:] = 0.9
        error = np.zeros(400)
        error[error_at:] = 1.0
        time = (np.arange(400) + 1) / 100.0
        row = {"key": f"f{seed}", "system": "cartpole", "task": "balance", "fault": "drift_d", "fault_level": 6.0,
               "role": EVALUATION, "seed": 20 + seed, "loc": True, "failure_time_s": time[399], "fault_start_s": 0.5}
        faulty.append(analysis.make_trace(row, _frame(time, ac1, error=error), consecutive=1, channels=1, damaged=None,
                                          rate_hz=100.0))
    table = analysis.skill_table(healthy_cal + healthy + faulty, ["ac1_max", "error"], OPTIONS)
    pooled = table[(table["task"] == "all") & (table["fault"] == "all")].set_index("score")
    assert pooled.loc["ac1_max", "lead_minus_error_median_s"] == pytest.approx(0.3)  # median of +0.5, +0.3, -0.5
    assert pooled.loc["error", "lead_minus_error_median_s"] == 0.0
    assert math.isnan(pooled.loc["ac1_max", "lead_minus_saturation_median_s"])


def test_the_default_healthy_data_resolve_the_default_target(tmp_path):
    """3 / target hours of healthy runs in each set (the rule of three), per system."""
    from mjcsd.studies.early_warning.study import EarlyWarningStudy

    study = EarlyWarningStudy(out=tmp_path / "o")
    target = study.skill.false_alarms_per_hour
    durations = {"quadrotor": study.quad_base.duration_s * len(study.quad_tasks),
                 "cartpole": study.cartpole_base.duration_s}
    for system, seconds_per_run in durations.items():
        for count in study.counts(system):
            assert count * seconds_per_run / 3600.0 * target >= 3.0


def test_the_study_has_the_protocols_shape(tmp_path):
    from mjcsd.studies.early_warning.study import EarlyWarningStudy
    from mjcsd.studies.protocol import Study

    study = EarlyWarningStudy(out=tmp_path / "o", seeds=2, calibration_seeds=3, healthy_seeds=2)
    assert isinstance(study, Study)
    specs = study.specs()
    assert len(specs) == len({spec.key for spec in specs})
    # quadrotor: 3 tasks x (3 calibration + 2 healthy + 2 faults x 2 floors x 2); cart-pole: 3 + 2 + 2 drifts x 2
    assert len(specs) == 3 * (3 + 2 + 8) + (3 + 2 + 4)
    # Per-system healthy counts: the cart-pole's 7 calibration and 5 healthy evaluation episodes
    per_system = EarlyWarningStudy(out=tmp_path / "o", seeds=2, calibration_seeds={"quadrotor": 3, "cartpole": 7},
                                   healthy_seeds={"quadrotor": 2, "cartpole": 5})
    cart = [s for s in per_system.specs() if "early_warning_episode" in s.params]
    roles = [(s.params["early_warning_episode"]["role"], s.params["early_warning_episode"]["drift"], s.seed)
             for s in cart]
    assert sorted(seed for role, _, seed in roles if role == CALIBRATION) == list(range(7))
    assert sorted(seed for role, drift, seed in roles if role == EVALUATION and drift == "none") == list(range(7, 12))
    assert sorted(seed for role, drift, seed in roles if drift == "cart_mass") == [7, 8]
    with pytest.raises(ValueError, match="name the system"):
        per_system.seed_sets()
    with pytest.raises(ValueError, match="cartpole"):
        EarlyWarningStudy(out=tmp_path / "o", calibration_seeds={"quadrotor": 3})
    with pytest.raises(ValueError, match="k_values"):
        EarlyWarningStudy(out=tmp_path / "o", k_values=(5, 5))
    with pytest.raises(ValueError, match="systems"):
        EarlyWarningStudy(out=tmp_path / "o", systems=("boat",))
    with pytest.raises(ValueError, match="safe_threshold"):
        EarlyWarningStudy(out=tmp_path / "o", safe_threshold=math.nan)


# ---------------------------------------------------------------------------------------------
# False-alarm rates with exact intervals, and the sweep over k

@pytest.mark.parametrize("count", [0, 1, 2, 3, 7, 28, 150])
@pytest.mark.parametrize("hours", [0.14, 1.0, 3.0])
def test_the_rate_interval_is_where_the_poisson_tails_are_two_and_a_half_percent(count, hours):
    low, high = stats.poisson_rate_interval(count, hours)
    assert low <= count / hours <= high
    # The exact (Garwood) bounds: P(X >= n | mu_low) = 0.025 and P(X <= n | mu_high) = 0.025,
    # written as tail sums of the Poisson pmf (not through chi2, as the code computes them).
    n = np.arange(0, count + 1)
    assert float(np.sum(scipy.stats.poisson.pmf(n, high * hours))) == pytest.approx(0.025, abs=1e-9)
    if count == 0:
        assert low == 0.0
    else:
        below = float(np.sum(scipy.stats.poisson.pmf(n[:-1], low * hours)))
        assert 1.0 - below == pytest.approx(0.025, abs=1e-9)
    # Zero events: the 97.5 % one-sided bound -ln(0.025) / H.
    assert stats.poisson_rate_interval(0, hours)[1] == pytest.approx(-math.log(0.025) / hours)


@pytest.mark.parametrize("args", [(-1, 1.0), (1.5, 1.0), (1, 0.0), (1, math.nan), (1, 1.0, 1.0)])
def test_bad_rate_intervals_are_refused(args):
    with pytest.raises(ValueError):
        stats.poisson_rate_interval(*args)


def test_a_skill_row_carries_the_false_alarm_interval_and_whether_the_data_resolve_the_target():
    ac1 = np.full(3600, 0.2)
    ac1[[100, 500, 2000]] = 0.9  # three onsets in 36 s
    row = analysis.skill_row([_trace(np.full(300, 0.2), loss=299, start=0.5)],
                             [_trace(ac1, fault="none", seed=1)], "ac1_max", 0.5, OPTIONS)
    low, high = stats.poisson_rate_interval(3, 0.01)
    assert row["false_alarm_onsets"] == 3 and row["healthy_hours"] == pytest.approx(0.01)
    assert (row["false_alarms_per_hour_low"], row["false_alarms_per_hour_high"]) == (low, high)
    assert row["false_alarm_verdict"] == "above target" and not row["healthy_resolves_target"]
    assert verdicts.warning_rate(0, 10.0, 1.0).details["standing"] == "below target"  # [0, 0.37] per hour
    assert verdicts.warning_rate(1, 1.0, 1.0).details["standing"] == "consistent with target"


def _k_runs(k_options):
    """Healthy runs with one-sample spikes to 0.9 (and noise at 0.2); a "sustained" fault whose
    score sits at 0.6 for 2 s before the loss; a "spike" fault whose only sign is one 0.95 sample."""
    rng = np.random.default_rng(11)
    runs = []
    for seed in range(6):
        healthy = 0.2 + 0.01 * rng.standard_normal(4000)
        healthy[rng.choice(4000, 3, replace=False)] = 0.9
        runs.append(("none", CALIBRATION, seed, healthy, None))
        runs.append(("none", EVALUATION, 100 + seed, healthy[::-1].copy(), None))
    for seed in range(4):
        sustained = 0.1 + 0.01 * rng.standard_normal(600)  # below the healthy level until the rise
        sustained[400:] = 0.6
        runs.append(("drift_M", EVALUATION, 200 + seed, sustained, 599))
        spike = 0.2 + 0.01 * rng.standard_normal(600)
        spike[450] = 0.95
        runs.append(("drift_d", EVALUATION, 300 + seed, spike, 599))
    return runs


def _k_traces(runs, k):
    out = []
    for fault, role, seed, values, loss in runs:
        out.append(_trace(values, fault=fault, role=role, seed=seed, loss=loss,
                          start=None if fault == "none" else 0.5, consecutive=k))
    return out


def test_the_k_sweep_sets_a_threshold_per_k_and_k_decides_which_fault_is_caught():
    runs = _k_runs(OPTIONS)
    options = dataclasses.replace(OPTIONS, false_alarms_per_hour=1.0)
    table, calibration = analysis.k_sweep(lambda k: _k_traces(runs, k), (1, 25), ["ac1_max"], options)
    # (the analysis keeps healthy k-run minima at float32, the store's precision)
    healthy = [values.astype(np.float32) for fault, role, _, values, _ in runs if role == CALIBRATION]
    for k in (1, 25):  # each k's threshold is indicators.calibrate_alarm's on the raw healthy series
        expected = indicators.calibrate_alarm(healthy, sample_rate_hz=100.0, false_alarms_per_hour=1.0,
                                              consecutive=k).threshold
        got = calibration[(calibration["consecutive"] == k) & (calibration["score"] == "ac1_max")]["threshold"]
        assert float(got.iloc[0]) == expected
    pooled = table[(table["task"] == "all") & (table["score"] == "ac1_max")].set_index(["consecutive", "fault"])
    # k = 1: the spikes of healthy runs push the threshold to 0.9: the sustained 0.6 is missed,
    # the 0.95 spike caught.  k = 25: spikes no longer count, the threshold falls to the noise,
    # the sustained rise is caught 2 s before the loss less k - 1 samples, the spike missed.
    assert pooled.loc[(1, "drift_M"), "detected_pct"] == 0.0 and pooled.loc[(1, "drift_d"), "detected_pct"] == 100.0
    assert pooled.loc[(25, "drift_M"), "detected_pct"] == 100.0 and pooled.loc[(25, "drift_d"), "detected_pct"] == 0.0
    assert pooled.loc[(25, "drift_M"), "lead_median_s"] == pytest.approx((599 - 424) / 100.0)
    assert (pooled["false_alarms_per_hour_high"] >= pooled["false_alarms_per_hour"]).all()
    assert set(calibration["consecutive"]) == {1, 25}


@pytest.mark.parametrize("options, fragment", [
    ({"consecutive": 0}, "consecutive"),
    ({"consecutive": 2.5}, "consecutive"),
    ({"false_alarms_per_hour": 0.0}, "false_alarms_per_hour"),
    ({"false_alarms_per_hour": float("nan")}, "false_alarms_per_hour"),
    ({"min_lead_s": -1.0}, "min_lead_s"),
    ({"min_lead_s": float("nan")}, "min_lead_s"),
    ({"calibration": "both"}, "calibration"),
])
def test_bad_skill_options_are_refused_in_one_line(options, fragment):
    with pytest.raises(ValueError, match=fragment) as error:
        analysis.SkillOptions(**options)
    assert "\n" not in str(error.value)
