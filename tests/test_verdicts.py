"""The one set of rules for "holds" (mjcsd.report.verdicts), each against an independent
reading: the Wilson interval's edges, scipy's Mann-Whitney and Spearman, the Poisson tails."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats as scipy_stats

from mjcsd.report import stats, verdicts


def test_a_rate_holds_when_the_papers_percentage_is_inside_our_wilson_interval():
    # 12 of 20 escapes against the paper's 98 %: the interval is 39-78 %, so it fails
    # (the cart-pole conclusions' old ">= 50 %" rule called it holding).
    low, high = stats.wilson_interval(12, 20)
    assert 38 < low < 40 and 77 < high < 79
    verdict = verdicts.rate_against(98.0, 12, 20, "escaped")
    assert verdict.holds is False and verdict.status == "fails" and verdict.interval == (low, high)
    assert verdict.statistic == pytest.approx(60.0) and "12/20 escaped" in verdict.evidence
    assert verdicts.rate_against(98.0, 19, 20, "escaped").holds is True
    # At the edges the rule is exact: 0 % only with none, 100 % only with all.
    assert verdicts.rate_against(0.0, 0, 7, "lost").holds is True
    assert verdicts.rate_against(0.0, 1, 100, "lost").holds is False
    assert verdicts.rate_against(100.0, 19, 20, "lost").holds is False
    assert verdicts.rate_against(100.0, 5, 5, "lost").holds is True
    assert verdicts.rate_against(50.0, 0, 0, "lost").holds is None


def test_a_trend_holds_with_rho_above_zero_and_a_one_sided_p_below_five_percent():
    rising = verdicts.trend([1, 2, 3, 4], [0.1, 0.2, 0.3, 0.4], what="d")
    assert rising.holds is True and rising.p_value == pytest.approx(1 / 24)  # exact: 1 of 4! orders
    assert rising.statistic == pytest.approx(1.0) and rising.details["levels"] == 4
    three = verdicts.trend([1, 2, 3], [0.1, 0.2, 0.3], what="d")
    assert three.holds is False and three.p_value == pytest.approx(1 / 6)  # three in order is not evidence
    falling = verdicts.trend(np.repeat([1.0, 2, 3], 5), np.repeat([0.3, 0.2, 0.1], 5), what="d")
    assert falling.holds is False and falling.statistic < 0
    assert verdicts.trend([1, 1, 2, 2], [0.1, 0.2, 0.3, 0.4], what="d").holds is None  # two levels
    x = np.repeat([0.0, 20, 50, 80], 6)
    y = 0.01 * x + np.random.default_rng(1).normal(0, 0.3, x.size)
    verdict = verdicts.trend(x, y, what="LOE")
    reference = scipy_stats.spearmanr(x, y, alternative="greater")
    assert verdict.p_value == pytest.approx(reference.pvalue) and verdict.holds == (reference.pvalue < 0.05)


def test_two_groups_are_compared_by_scipys_mann_whitney():
    rng = np.random.default_rng(3)
    a, b = rng.normal(1.0, 1.0, 8), rng.normal(0.0, 1.0, 7)
    for alternative in ("two-sided", "greater", "less"):
        verdict = verdicts.groups_differ(a, b, alternative)
        reference = scipy_stats.mannwhitneyu(a, b, alternative=alternative).pvalue
        assert verdict.p_value == pytest.approx(reference) and verdict.holds == (reference < 0.05)
    apart = verdicts.groups_differ([5.0, 6, 7, 8, 9], [0.0, 1, 2, 3, 4], "greater")
    assert apart.holds is True and apart.p_value == pytest.approx(1 / 252)  # 1 of C(10, 5) splits
    assert apart.statistic == pytest.approx(5.0)
    assert verdicts.groups_differ([1.0, math.nan], [1.0, 2.0]).holds is None
    with pytest.raises(ValueError):
        verdicts.groups_differ([1.0, 2.0], [3.0, 4.0], "bigger")


def test_a_warning_rate_is_below_above_or_consistent_with_its_target():
    below = verdicts.warning_rate(0, 10.0, 1.0)
    assert below.holds is True and below.details["standing"] == "below target"
    assert below.interval == stats.poisson_rate_interval(0, 10.0)
    assert verdicts.warning_rate(30, 1.0, 1.0).details["standing"] == "above target"
    consistent = verdicts.warning_rate(1, 1.0, 1.0)
    assert consistent.holds is None and consistent.details["standing"] == "consistent with target"
    assert consistent.statistic == pytest.approx(1.0)
    for target in (0.0, -1.0, math.nan):
        with pytest.raises(ValueError):
            verdicts.warning_rate(1, 1.0, target)


def test_joined_verdicts_fail_if_one_fails_and_hold_only_if_all_hold():
    yes, no, unknown = (verdicts.Verdict(h, "") for h in (True, False, None))
    assert verdicts.all_hold([yes, yes], "").holds is True
    assert verdicts.all_hold([yes, no, unknown], "").holds is False
    assert verdicts.all_hold([yes, unknown], "").holds is None
    assert verdicts.all_hold([], "").holds is None


def test_a_verdict_is_frozen_data_and_refuses_a_status_that_is_not_one():
    verdict = verdicts.Verdict(True, "3/3")
    assert (verdict.status, verdict.numbers, verdict.cell) == ("holds", "3/3", "holds: 3/3")
    with pytest.raises(AttributeError):
        verdict.holds = False
    for bad in ("holds", 1, "maybe"):
        with pytest.raises(ValueError):
            verdicts.Verdict(bad, "")
    assert verdicts.Verdict(np.bool_(True), "").holds is True
