"""The paper's claims and the conclusions matrix (mjcsd.studies.paper.claims), and the statistics
they decide with (mjcsd.report.stats).

The claims are checked on runs made from the paper's own numbers (Table I's escape counts of 100
runs, its median AC1 and MAE; Section III-B-4's statements): every claim must hold there, and
each single change of one number must break exactly the claim about it.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats as scipy_stats

from mjcsd.report import stats
from mjcsd.studies.cartpole.analysis import summarize
from mjcsd.studies.cartpole.config import PAPER_TABLE_I, table_i_conditions
from mjcsd.studies.paper import claims, factorial
from mjcsd.studies.quadrotor import analysis as quadrotor_analysis
from mjcsd.studies.quadrotor.analysis import loe_table

Z = stats.Z_95


def _one_line_value_error(call, *args, **kwargs) -> str:
    with pytest.raises(ValueError) as error:
        call(*args, **kwargs)
    assert str(error.value) and "\n" not in str(error.value)
    return str(error.value)


# --- statistics ------------------------------------------------------------------------------------


@pytest.mark.parametrize("successes, trials", [(0, 1), (1, 1), (0, 10), (3, 10), (5, 10), (10, 10), (1, 100),
                                               (98, 100), (17, 23)])
def test_wilson_interval_equals_scipys(successes, trials):
    reference = scipy_stats.binomtest(successes, trials).proportion_ci(confidence_level=0.95, method="wilson")
    low, high = stats.wilson_interval(successes, trials)
    assert low == pytest.approx(100 * reference.low, abs=1e-9)
    assert high == pytest.approx(100 * reference.high, abs=1e-9)


@pytest.mark.parametrize("successes, trials", [(0, 5), (2, 7), (50, 100), (99, 100), (12, 12)])
def test_wilson_interval_equals_statsmodels(successes, trials):
    proportion = pytest.importorskip("statsmodels.stats.proportion")
    low, high = proportion.proportion_confint(successes, trials, alpha=0.05, method="wilson")
    assert stats.wilson_interval(successes, trials) == pytest.approx((100 * low, 100 * high), abs=1e-9)


def test_wilson_interval_closed_form_by_hand():
    # 1 of 4, z = 1.96: centre (0.25 + 3.8416/8) / (1 + 3.8416/4) = 0.37247, half-width
    # 1.96 sqrt(0.046875 + 0.060025) / 1.9604 = 0.32689 -> [4.56 %, 69.94 %].
    assert stats.wilson_interval(1, 4, z=1.96) == pytest.approx((4.558, 69.936), abs=2e-3)
    # 0 of n: [0, z^2 / (n + z^2)]; n of n: [n / (n + z^2), 1]; k = n/2: symmetric about 50 %.
    for n in (1, 3, 10, 100):
        assert stats.wilson_interval(0, n) == (0.0, pytest.approx(100 * Z**2 / (n + Z**2), rel=1e-12))
        assert stats.wilson_interval(n, n) == (pytest.approx(100 * n / (n + Z**2), rel=1e-12), 100.0)
    low, high = stats.wilson_interval(5, 10)
    assert low + high == pytest.approx(100.0, abs=1e-12)
    assert all(math.isnan(v) for v in stats.wilson_interval(0, 0))


@pytest.mark.parametrize("n", [1, 2, 5, 20, 100])
def test_the_wilson_rule_at_the_edges(n):
    """A paper's 0 % holds only with none of n, its 100 % only with n of n."""
    assert stats.percent_in_wilson_interval(0.0, 0, n) is True
    assert stats.percent_in_wilson_interval(0.0, 1, n) is False
    assert stats.percent_in_wilson_interval(100.0, n, n) is True
    assert stats.percent_in_wilson_interval(100.0, n - 1, n) is False
    assert stats.percent_in_wilson_interval(50.0, 0, 0) is None


def test_fisher_exact_p_by_hand():
    assert stats.fisher_exact_p(0, 5, 0, 100) == pytest.approx(1.0)
    # 5 of 5 against 0 of 100: the only table as extreme, P = 1 / C(105, 5).
    assert stats.fisher_exact_p(5, 5, 0, 100) == pytest.approx(1 / math.comb(105, 5), rel=1e-9)
    assert math.isnan(stats.fisher_exact_p(0, 0, 3, 10))


@pytest.mark.parametrize("n", [3, 4, 5, 7, 8])
def test_spearman_increasing_is_scipys_exact_permutation_test_for_few_pairs(n):
    rng = np.random.default_rng(n)
    for _ in range(3):
        x = rng.integers(0, 3, n).astype(float)
        x[:2] = [0.0, 1.0]  # not constant
        y = np.round(rng.normal(size=n) + 0.5 * x, 1)
        y[:2] = [0.0, 1.0]
        ours = stats.spearman_increasing(x, y)
        rank_x = scipy_stats.rankdata(x)

        def rho(v, axis=-1):  # Spearman's rho of x with each resample (Pearson's r of the ranks)
            rank_v = scipy_stats.rankdata(v, axis=axis)
            a, b = rank_x - rank_x.mean(), rank_v - rank_v.mean(axis=axis, keepdims=True)
            return (b @ a) / np.sqrt((b * b).sum(axis=axis) * (a @ a))

        assert rho(y) == pytest.approx(scipy_stats.spearmanr(x, y).statistic, abs=1e-12)
        reference = scipy_stats.permutation_test((y,), rho, permutation_type="pairings", vectorized=True,
                                                 alternative="greater", n_resamples=np.inf)
        assert ours["rho"] == pytest.approx(reference.statistic, abs=1e-12)
        assert ours["p_value"] == pytest.approx(reference.pvalue, abs=1e-12)


def test_spearman_increasing_uses_scipys_p_for_many_pairs_and_refuses_no_order():
    rng = np.random.default_rng(1)
    x, y = rng.normal(size=30), rng.normal(size=30)
    reference = scipy_stats.spearmanr(x, y, alternative="greater")
    assert stats.spearman_increasing(x, y) == {"rho": pytest.approx(reference.statistic),
                                               "p_value": pytest.approx(reference.pvalue), "n": 30}
    assert stats.spearman_increasing([1, 2, 3, 4], [1, 2, math.nan, 4])["n"] == 3
    assert math.isnan(stats.spearman_increasing([1, 1, 1, 1], [1, 2, 3, 4])["rho"])
    assert math.isnan(stats.spearman_increasing([1, 2], [1, 2])["p_value"])
    assert stats.spearman_increasing([1, 2, 3], [1, 2, 3])["p_value"] == pytest.approx(1 / 6)


@pytest.mark.parametrize("call, args", [
    (stats.wilson_interval, (3, 2)), (stats.wilson_interval, (-1, 2)), (stats.wilson_interval, (1.5, 3)),
    (stats.wilson_interval, (True, 3)), (stats.wilson_interval, (1, 3, 0.0)),
    (stats.percent_in_wilson_interval, (101.0, 1, 2)), (stats.percent_in_wilson_interval, (math.nan, 1, 2)),
    (stats.fisher_exact_p, (1, 2, 3, 2)), (stats.spearman_increasing, ([1, 2, 3], [1, 2])),
])
def test_statistics_refuse_bad_input_in_one_line(call, args):
    _one_line_value_error(call, *args)


# --- cart-pole: runs from the paper's Table I ------------------------------------------------------

PAPER_RUNS = 100
CONDITIONS = [c for c in table_i_conditions() if c.paper_row() is not None or not c.noise]


def _paper_cartpole_runs(change=None) -> pd.DataFrame:
    """Per condition of Table I, 100 runs with the paper's escape count, every run's median AC1 the
    row's median (both estimators) and MAE the row's; the noise-free rows once each, held.
    `change(name, rows)` may edit a condition's list of run dicts."""
    rows = []
    for condition in CONDITIONS:
        paper = condition.paper_row()
        n = PAPER_RUNS if condition.noise else 1
        escapes = 0 if paper is None else int(round(paper.escaped_pct * n / 100))
        runs = []
        for seed in range(n):
            escaped = seed < escapes
            ac1 = None if escaped or paper is None or paper.median_ac1 is None else paper.median_ac1
            runs.append({"condition": condition.name, "seed": seed, "outcome": "escaped" if escaped else "stable",
                         "escape_time_s": (paper.mean_escape_time_s if escaped else None),
                         "mae_theta_rad": paper.mae_theta_rad if paper else 1e-4,
                         "median_ac1_pearson": ac1, "median_ac1_acf": ac1, "command_ac1_end": 0.5})
        if change is not None:
            change(condition.name, runs)
        rows += runs
    return pd.DataFrame(rows)


def _cartpole_result(runs, combination=factorial.CartPoleCombination()):
    return factorial.CombinationResult(combination, summarize(runs, CONDITIONS, combination.estimator), runs)


def _statuses(result) -> dict[str, str]:
    return {claim.id: claim.evaluate(result).status for claim in claims.claims_for(result.system)}


def test_runs_made_of_the_paper_s_table_i_make_every_claim_hold():
    statuses = _statuses(_cartpole_result(_paper_cartpole_runs()))
    assert statuses == {claim.id: claims.HOLDS for claim in claims.CARTPOLE_CLAIMS}
    assert len([i for i in statuses if i.startswith("escape ")]) == len(PAPER_TABLE_I)


def _escape(name, count):
    def change(condition, runs):
        if condition == name:
            for k, run in enumerate(runs):
                if k < count:
                    run.update(outcome="escaped", escape_time_s=2.0, median_ac1_pearson=None, median_ac1_acf=None)
                else:
                    run.update(outcome="stable", escape_time_s=None,
                               median_ac1_pearson=run["median_ac1_pearson"] or 0.8,
                               median_ac1_acf=run["median_ac1_acf"] or 0.8)
    return change


def _ac1(values: dict[str, float]):
    def change(condition, runs):
        for run in runs:
            if condition in values and run["outcome"] == "stable":
                run.update(median_ac1_pearson=values[condition], median_ac1_acf=values[condition])
    return change


def _mae(name, factor):
    def change(condition, runs):
        if condition == name:
            for run in runs:
                run["mae_theta_rad"] *= factor
    return change


@pytest.mark.parametrize("change, broken", [
    (_escape("d=2", 99), "escape d=2"),  # the testbed's literal reading
    (_escape("d=0.5", 1), "escape d=0.5"),
    (_escape("d=3", 80), "escape d=3"),
    (_escape("M=0.1", 77), "escape M=0.1"),
    (_escape("M=0.1-no-actuator", 99), "escape M=0.1-no-actuator"),
    (_escape("M=0.2", 9), "escape M=0.2"),
    (_escape("M=3", 2), "escape M=3"),
    (_ac1({"d=0.5": 0.83, "d=1": 0.79, "d=2": 0.74, "d=2.5": 0.73}), "AC1 rises with d"),
    (_ac1({"M=3": 0.79, "M=2": 0.75, "M=1": 0.71, "M=0.2": 0.70}), "AC1 rises as M falls"),
    (_mae("d=2", 10.0), "MAE hides the approach"),
    (_escape("M=0.1-noise-free-theta0", 1), "noise-free M = 0.1 holds"),
])
def test_each_single_change_breaks_exactly_its_claim(change, broken):
    statuses = _statuses(_cartpole_result(_paper_cartpole_runs(change)))
    assert {i for i, s in statuses.items() if s != claims.HOLDS} == {broken}
    assert statuses[broken] == claims.FAILS


def test_a_row_mostly_escaped_leaves_the_ac1_trend_and_a_missing_row_makes_claims_not_applicable():
    result = _cartpole_result(_paper_cartpole_runs(_escape("d=2.5", 80)))
    verdict = next(c for c in claims.CARTPOLE_CLAIMS if c.id == "AC1 rises with d").evaluate(result)
    assert verdict.status == claims.HOLDS and "d=2.5 (80 % escaped)" in verdict.numbers
    runs = _paper_cartpole_runs()
    runs = runs[~runs["condition"].isin(["d=1", "d=2", "d=3"])]
    statuses = _statuses(_cartpole_result(runs))
    assert statuses["escape d=1"] == statuses["escape d=3"] == claims.NOT_APPLICABLE
    assert statuses["AC1 rises with d"] == claims.NOT_APPLICABLE  # two levels left
    assert statuses["MAE hides the approach"] == claims.NOT_APPLICABLE
    assert statuses["escape d=0.5"] == claims.HOLDS


def test_the_trend_claims_read_the_combinations_estimator():
    def acf_falls(condition, runs):
        values = {"d=0.5": 0.83, "d=1": 0.79, "d=2": 0.74, "d=2.5": 0.73}
        for run in runs:
            if condition in values and run["outcome"] == "stable":
                run["median_ac1_acf"] = values[condition]
    runs = _paper_cartpole_runs(acf_falls)
    assert _statuses(_cartpole_result(runs))["AC1 rises with d"] == claims.HOLDS
    acf = factorial.CartPoleCombination(estimator="acf")
    assert _statuses(_cartpole_result(runs, acf))["AC1 rises with d"] == claims.FAILS


def test_an_escape_verdict_gives_its_numbers():
    verdict = next(c for c in claims.CARTPOLE_CLAIMS if c.id == "escape d=3").evaluate(
        _cartpole_result(_paper_cartpole_runs()))
    low, high = stats.wilson_interval(98, 100)
    assert verdict.details["successes"] == 98 and verdict.details["trials"] == 100
    assert verdict.details["ci_low"] == low and verdict.details["ci_high"] == high
    assert verdict.details["fisher_p"] == pytest.approx(1.0)
    assert f"{low:.0f}-{high:.0f} %" in verdict.numbers and "paper 98 %" in verdict.numbers
    assert verdict.cell.startswith("holds: 98/100 escaped")


# --- quadrotor: runs from Section III-B-4's statements ---------------------------------------------

QUAD_SEEDS = 8
_PAPER_LOC = {("lemniscate", 0.2), ("lemniscate", 0.1), ("spiral", 0.1)}  # LOC in every run; else none


def _paper_flights(combination=factorial.QuadrotorCombination(), change=None, ac1=None) -> factorial.CombinationResult:
    """Flights of `combination`'s specs: loss of control exactly where the paper reports it, and
    every rotor's hover AC1 rising with LOE (0.6 + 0.1 LOE + noise), unless `ac1(loe, rotor, rng)`."""
    study = factorial.QuadrotorCombinationStudy(combination, QUAD_SEEDS)
    rng = np.random.default_rng(5)
    rows = []
    for spec in study.specs():
        flight = spec.params["flight"]
        lam, trajectory = flight["effectiveness"], flight["trajectory"]
        lost = (trajectory, lam) in _PAPER_LOC
        loe = 1.0 - lam
        values = {f"median_ac1_rotor{j}": (ac1(loe, j, rng) if ac1 else 0.6 + 0.1 * loe + 0.005 * rng.normal())
                  for j in (1, 2, 3, 4)}
        rows.append({"key": spec.key, "condition": spec.condition, "seed": spec.seed, "trajectory": trajectory,
                     "lambda": lam, "rotor": 3, "outcome": "loss_of_control" if lost else "tracked",
                     "loc_time_s": 8.0 if lost else None, **values, "rms_position_error_m": 0.02,
                     "max_yaw_rate_rad_s": 1.0, "omega_max": flight["omega_max"],
                     "allocation": flight["allocation"], "duration_s": flight["duration_s"]})
    runs = pd.DataFrame(rows)
    if change is not None:
        runs = change(runs)
    return study.result(runs)


@pytest.mark.parametrize("signal", factorial.AC1_SIGNALS)
def test_flights_as_the_paper_reports_them_make_every_claim_hold(signal):
    result = _paper_flights(factorial.QuadrotorCombination(ac1_signal=signal))
    assert _statuses(result) == {claim.id: claims.HOLDS for claim in claims.QUADROTOR_CLAIMS}


def _set_outcome(trajectory, lam, seed, outcome):
    def change(runs):
        at = (runs["trajectory"] == trajectory) & np.isclose(runs["lambda"], lam) & (runs["seed"] == seed)
        runs.loc[at, "outcome"] = outcome
        return runs
    return change


@pytest.mark.parametrize("change, broken", [
    (_set_outcome("lemniscate", 0.2, 0, "tracked"), "lemniscate LOC at 80 % LOE"),
    (_set_outcome("lemniscate", 0.1, 3, "tracked"), "lemniscate LOC at 90 % LOE"),
    (_set_outcome("spiral", 0.1, 7, "tracked"), "spiral LOC at 90 % LOE"),
    (_set_outcome("hover", 0.1, 2, "loss_of_control"), "hover holds at every LOE"),
])
def test_one_flight_changed_breaks_exactly_its_claim(change, broken):
    statuses = _statuses(_paper_flights(change=change))
    assert {i for i, s in statuses.items() if s != claims.HOLDS} == {broken}


def test_diverged_flights_are_not_counted_as_kept_control():
    statuses = _statuses(_paper_flights(change=_set_outcome("lemniscate", 0.2, 0, "diverged")))
    assert statuses["lemniscate LOC at 80 % LOE"] == claims.HOLDS  # 7 of the 7 that did not diverge


def test_the_hover_ac1_claim_reads_the_combinations_signal():
    """The README's finding: the damaged rotor's AC1 falls with LOE, the opposite rotor 2's rises."""
    def ac1(loe, rotor, rng):
        return 0.6 + {3: -0.3, 2: 0.1}.get(rotor, 0.0) * loe + 0.005 * rng.normal()

    verdicts = {}
    for signal in factorial.AC1_SIGNALS:
        result = _paper_flights(factorial.QuadrotorCombination(ac1_signal=signal), ac1=ac1)
        verdicts[signal] = next(c for c in claims.QUADROTOR_CLAIMS if c.id == "hover AC1 rises with LOE").evaluate(result)
    assert verdicts["damaged"].status == claims.FAILS and verdicts["damaged"].details["rho"] < 0
    assert verdicts["max"].status == claims.HOLDS
    assert verdicts["pooled"].details["signal"] == "pooled"


def test_the_hover_ac1_verdict_names_a_pinned_damaged_rotor():
    def pinned(runs):
        at = (runs["trajectory"] == "hover") & np.isclose(runs["lambda"], 0.1)
        return runs.assign(damaged_rotor_saturated_fraction=np.where(at, 0.97, 0.0))

    claim = next(c for c in claims.QUADROTOR_CLAIMS if c.id == "hover AC1 rises with LOE")
    verdict = claim.evaluate(_paper_flights(change=pinned))
    assert verdict.details["saturated"] == [(90.0, pytest.approx(97.0))]
    assert "top speed for 97 % of the flight at 90 % LOE" in verdict.numbers
    assert "top speed" not in claim.evaluate(_paper_flights()).numbers


def test_hover_signals_are_the_damaged_the_largest_and_the_median_rotor():
    runs = pd.DataFrame({"rotor": [3, 1], "median_ac1_rotor1": [0.1, 0.9], "median_ac1_rotor2": [0.4, 0.2],
                         "median_ac1_rotor3": [0.3, math.nan], "median_ac1_rotor4": [0.2, 0.5]})
    np.testing.assert_allclose(quadrotor_analysis.hover_signal(runs, "damaged"), [0.3, 0.9])
    np.testing.assert_allclose(quadrotor_analysis.hover_signal(runs, "max"), [0.4, 0.9])
    np.testing.assert_allclose(quadrotor_analysis.hover_signal(runs, "pooled"), [0.25, 0.5])


# --- the matrix --------------------------------------------------------------------------------------


def _matrix_inputs():
    good = _cartpole_result(_paper_cartpole_runs())
    literal = _cartpole_result(_paper_cartpole_runs(_escape("d=2", 99)),
                               factorial.CartPoleCombination(estimator="acf"))
    return {good.label: good, literal.label: literal}


def test_the_matrix_sets_claims_against_combinations():
    results = _matrix_inputs()
    matrix = claims.claims_matrix(results)
    assert list(matrix.index) == [c.id for c in claims.CARTPOLE_CLAIMS]
    assert list(matrix.columns) == list(results) and matrix.attrs["system"] == "cartpole"
    good, literal = results
    assert matrix.loc["escape d=2", literal].startswith("fails: 99/100 escaped")
    assert claims.combinations_where_all_hold(matrix) == [good] == claims.combinations_where_all_hold(results)
    ranked = claims.closest_combinations(matrix)
    assert [r["combination"] for r in ranked] == [good, literal]
    assert ranked[1]["broken"] == ["escape d=2"] and ranked[1]["fails"] == 1
    long = claims.claims_long(results)
    assert len(long) == 2 * len(claims.CARTPOLE_CLAIMS)
    assert set(long["status"]) == {claims.HOLDS, claims.FAILS}


def test_the_markdown_names_the_combinations_where_every_claim_holds_or_what_the_closest_breaks():
    results = _matrix_inputs()
    good, literal = results
    text = claims.matrix_markdown(claims.claims_matrix(results), notes=["100 runs per condition."])
    assert f"**Every claim holds under 1 of the 2 combinations:** `{good}`." in text
    assert "100 runs per condition." in text and "| 15/15 |" in text and "| 14/15 |" in text
    only_literal = claims.matrix_markdown({literal: results[literal]})
    assert "**No combination makes every claim hold.**" in only_literal
    assert "it breaks: *escape d=2* (fails: 99/100 escaped" in only_literal
    quad = claims.matrix_markdown({r.label: r for r in [_paper_flights()]})
    assert "Quadrotor (Section III-B-4)" in quad and "Every claim holds under 1 of the 1" in quad


def test_not_applicable_is_not_holding():
    runs = _paper_cartpole_runs()
    partial = _cartpole_result(runs[runs["condition"] != "M=2"])
    matrix = claims.claims_matrix({partial.label: partial})
    assert matrix.loc["escape M=2", partial.label].startswith("n/a")
    assert claims.combinations_where_all_hold(matrix) == []


def test_the_matrix_refuses_bad_input_in_one_line():
    results = _matrix_inputs()
    quad = _paper_flights()
    _one_line_value_error(claims.claims_matrix, {})
    _one_line_value_error(claims.claims_matrix, {**results, quad.label: quad})
    _one_line_value_error(claims.claims_matrix, {"x": "not a result"})
    _one_line_value_error(claims.claims_for, "bicycle")
    _one_line_value_error(claims.CARTPOLE_CLAIMS[0].evaluate, quad)
    _one_line_value_error(claims.CARTPOLE_CLAIMS[0].evaluate, "a table")
    _one_line_value_error(claims.closest_combinations, results, 0)
    _one_line_value_error(claims.matrix_markdown, results, closest=0)
    _one_line_value_error(claims.combinations_where_all_hold, [1, 2])
    _one_line_value_error(claims.Verdict, "maybe", "")
    matrix = claims.claims_matrix(results)
    _one_line_value_error(claims.combinations_where_all_hold, matrix.replace({r".*": "perhaps"}, regex=True))


@pytest.mark.parametrize("change", [None, lambda runs: runs.assign(outcome="tracked")])
def test_the_loe_comparison_and_the_claims_give_the_same_verdicts(change):
    """The LOE section prints `paper_comparison`'s "agrees" above the claims on the same runs:
    both are `quadrotor.analysis.paper_findings`, so they cannot disagree."""
    result = _paper_flights(change=change)
    claimed = _statuses(result)
    found = {f["id"]: f["verdict"].status for f in quadrotor_analysis.paper_findings(result.table, result.runs)}
    assert found == claimed
    text = quadrotor_analysis.paper_comparison(result.table, result.runs)
    agrees = [line.rsplit(" | ", 1)[1].strip(" |") for line in text.splitlines() if line.startswith("| ")][1:6]
    assert agrees == [{"holds": "yes", "fails": "no"}[status] for status in claimed.values()]
