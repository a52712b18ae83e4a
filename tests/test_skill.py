"""Tests of the ROC curve and the early-warning skill (mjcsd.indicators.skill) against
scipy.stats.mannwhitneyu, naive counts and hand-worked cases."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from mjcsd import indicators as ind


@pytest.mark.parametrize("seed", range(6))
def test_auc_is_the_mann_whitney_u_over_n1_n2_with_ties(seed):
    rng = np.random.default_rng(seed)
    n1, n0 = int(rng.integers(1, 40)), int(rng.integers(1, 40))
    # Integer scores: many ties, within and across the classes.
    positive = rng.integers(0, 8, n1) + (seed % 3)
    negative = rng.integers(0, 8, n0)
    roc = ind.roc_curve(positive, negative)
    u = stats.mannwhitneyu(positive, negative, alternative="two-sided").statistic
    assert roc.auc == pytest.approx(u / (n1 * n0), abs=1e-14)
    # The trapezoids of the curve give the same area.
    area = float(np.sum(np.diff(roc.false_positive_rate)
                        * (roc.true_positive_rate[1:] + roc.true_positive_rate[:-1]) / 2))
    assert area == pytest.approx(roc.auc, abs=1e-14)


def test_each_point_counts_the_runs_strictly_above_its_threshold():
    rng = np.random.default_rng(9)
    positive = rng.normal(1.0, 1.0, 30).round(1)
    negative = rng.normal(0.0, 1.0, 50).round(1)
    roc = ind.roc_curve(positive, negative)
    assert np.all(np.diff(roc.thresholds) < 0) and roc.thresholds[-1] == -np.inf
    assert (roc.false_positive_rate[0], roc.true_positive_rate[0]) == (0.0, 0.0)
    assert (roc.false_positive_rate[-1], roc.true_positive_rate[-1]) == (1.0, 1.0)
    for t, fpr, tpr in zip(roc.thresholds, roc.false_positive_rate, roc.true_positive_rate):
        assert tpr == sum(p > t for p in positive) / positive.size
        assert fpr == sum(q > t for q in negative) / negative.size
    assert set(roc.thresholds[:-1]) == set(positive) | set(negative)


def test_the_roc_curve_is_invariant_under_an_increasing_transform_of_the_scores():
    rng = np.random.default_rng(3)
    positive, negative = rng.normal(0.5, 1, 40), rng.normal(0, 1, 60)
    a = ind.roc_curve(positive, negative)
    b = ind.roc_curve(np.exp(3 * positive) + 2, np.exp(3 * negative) + 2)
    np.testing.assert_array_equal(a.false_positive_rate, b.false_positive_rate)
    np.testing.assert_array_equal(a.true_positive_rate, b.true_positive_rate)
    assert a.auc == b.auc


def test_separated_reversed_and_identical_scores():
    assert ind.roc_curve([2, 3], [0, 1]).auc == 1.0
    assert ind.roc_curve([0, 1], [2, 3]).auc == 0.0
    assert ind.roc_curve([1, 1, 1], [1, 1]).auc == 0.5
    roc = ind.roc_curve([-np.inf, 2.0], [1.0])
    assert roc.auc == 0.5 and roc.true_positive_rate[-1] == 1.0


def test_scores_that_the_alarm_rule_gives_runs_place_each_rule_on_the_curve():
    rng = np.random.default_rng(12)
    faulty = [rng.normal(0.6, 0.2, 100) for _ in range(8)]
    healthy = [rng.normal(0.4, 0.2, 100) for _ in range(12)]
    score = lambda runs: [ind.alarm_score(r, consecutive=3) for r in runs]  # noqa: E731
    roc = ind.roc_curve(score(faulty), score(healthy))
    for t, fpr, tpr in zip(roc.thresholds[:-1], roc.false_positive_rate, roc.true_positive_rate):
        rule = ind.AlarmRule(t, 3)
        assert tpr == np.mean([rule.first_alarm(r) is not None for r in faulty])
        assert fpr == np.mean([rule.first_alarm(r) is not None for r in healthy])


@pytest.mark.parametrize(
    "positive, negative, fragment",
    [
        ([], [1.0], "scores_positive is empty"),
        ([1.0], [np.nan], "scores_negative has a NaN score at index 0"),
        ([[1.0, 2.0]], [1.0], "must be 1-D"),
        (["a"], [1.0], "must be real numbers"),
    ],
)
def test_bad_scores_are_refused(positive, negative, fragment):
    with pytest.raises(ValueError, match=fragment):
        ind.roc_curve(positive, negative)


# ---------------------------------------------------------------------------------------------
# Warning skill


def test_warning_skill_of_hand_worked_runs():
    nan = math.nan
    #            alarm  loss   onset  duration   what it is
    runs = [(12.0, 20.0, 10.0, 30.0),  # detected, lead 8 s
            (5.0, 20.0, 10.0, 30.0),   # alarm before the fault: early (a false alarm)
            (nan, 25.0, 10.0, 30.0),   # missed
            (25.0, 25.0, 10.0, 30.0),  # alarm at the loss: late
            (15.0, nan, 10.0, 30.0),   # alarmed, not lost
            (nan, nan, 10.0, 30.0),    # faulty, neither
            (nan, nan, None, 3600.0),  # healthy, no alarm: one hour at risk
            (1800.0, nan, None, 3600.0),  # healthy, alarm after half an hour
            (10.0, 5.0, None, 60.0),   # healthy, lost at 5 s before its alarm: not counted
            (11.0, 21.0, 1.0, 30.0)]   # detected, lead 10 s
    alarm, loss, onset, duration = zip(*runs)
    skill = ind.warning_skill(alarm, loss, onset, duration)
    assert (skill.n_runs, skill.n_faulty, skill.n_lost, skill.n_detected) == (10, 7, 5, 2)
    assert skill.detection_rate == 0.4  # the early alarm's run was lost too: not a detection
    np.testing.assert_array_equal(skill.lead_times_s, [8.0, 10.0])
    assert (skill.n_early, skill.n_late, skill.n_missed, skill.n_alarm_without_loss) == (1, 1, 1, 1)
    assert skill.n_healthy == 3 and skill.n_false_alarms == 1
    assert skill.healthy_exposure_h == pytest.approx((3600 + 1800 + 5) / 3600)
    assert skill.false_alarms_per_hour == pytest.approx(1 / ((3600 + 1800 + 5) / 3600))


def test_warning_skill_matches_a_per_run_loop():
    rng = np.random.default_rng(8)
    n = 300
    duration = rng.uniform(10, 60, n)
    onset = np.where(rng.random(n) < 0.6, rng.uniform(0, 1, n) * duration, np.nan)
    loss = np.where(rng.random(n) < 0.5, rng.uniform(0, 1, n) * duration, np.nan)
    alarm = np.where(rng.random(n) < 0.6, rng.uniform(0, 1, n) * duration, np.nan)
    skill = ind.warning_skill(alarm, loss, onset, duration)
    detected, leads, exposure, false = 0, [], 0.0, 0
    lost = 0
    for a, l, o, d in zip(alarm, loss, onset, duration):
        if math.isnan(o):
            exposure += min(x for x in (a, l, d) if not math.isnan(x))
            false += (not math.isnan(a)) and (math.isnan(l) or a <= l)
        elif not math.isnan(l):
            lost += 1
            if not math.isnan(a) and o <= a < l:
                detected += 1
                leads.append(l - a)
    assert skill.n_lost == lost and skill.n_detected == detected
    np.testing.assert_allclose(skill.lead_times_s, leads)
    assert skill.healthy_exposure_h == pytest.approx(exposure / 3600)
    assert skill.n_false_alarms == false


def test_no_lost_run_gives_an_undefined_detection_rate():
    skill = ind.warning_skill([None], [None], [1.0], [10.0])
    assert math.isnan(skill.detection_rate) and skill.lead_times_s.size == 0
    assert math.isnan(skill.false_alarms_per_hour)


@pytest.mark.parametrize(
    "arguments, fragment",
    [
        (([1.0], [None], [None], [0.0]), "durations_s must be positive"),
        (([1.0, 2.0], [None], [None], [10.0]), "alarm_times_s has 2 entries"),
        ((["x"], [None], [None], [10.0]), "alarm_times_s must be times"),
        (([20.0], [None], [None], [10.0]), r"alarm_times_s must lie in \[0, duration\]"),
        (([1.0], [-1.0], [None], [10.0]), r"loss_times_s must lie in \[0, duration\]"),
        (([1.0], [None], [np.inf], [10.0]), "fault_onsets_s has an infinite time"),
        (([], [], [], []), "durations_s is empty"),
    ],
)
def test_bad_run_times_are_refused(arguments, fragment):
    with pytest.raises(ValueError, match=fragment):
        ind.warning_skill(*arguments)
