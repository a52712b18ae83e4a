"""Small statistics the reports decide with: binomial confidence intervals and tests.

MuJoCo-free and free of pandas and matplotlib; scipy is imported inside the functions that need
it (it alone doubles a script's start-up time).

- `wilson_interval`: the Wilson score interval of a binomial proportion, in percent (Wilson,
  "Probable inference, the law of succession, and statistical inference", JASA 22, 1927;
  the form of Agresti & Coull, "Approximate is better than 'exact' for interval estimation of
  binomial proportions", The American Statistician 52, 1998, eq. 2).
- `percent_in_wilson_interval`: whether a reference percentage lies inside that interval, the
  rule the conclusions matrix uses to compare an escape or loss-of-control rate with the
  paper's (`mjcsd.studies.paper.claims`).
- `fisher_exact_p`: the two-sided p-value of Fisher's exact test on two binomial counts (ours
  against a reference's), reported beside that rule because the reference's own percentage is a
  sample too.
- `spearman_increasing`: Spearman's rank correlation of y with x and its one-sided p-value for
  an increasing trend (exact for few pairs), the rule for the paper's "AC1 rises with ..." claims.
- `mann_whitney_p`: the Mann-Whitney U test's p-value of two samples (two groups compared).
- `poisson_rate_interval`: the exact (Garwood) interval of a Poisson rate, for a false-alarm rate
  per flight-hour against its target.

The rules that turn these numbers into "holds" / "fails" are `mjcsd.report.verdicts`.
"""

from __future__ import annotations

import itertools
import math
from typing import Any, Sequence

import numpy as np

__all__ = ["EXACT_SPEARMAN_BELOW", "Z_95", "fisher_exact_p", "mann_whitney_p", "percent_in_wilson_interval",
           "poisson_rate_interval", "spearman_increasing", "wilson_interval"]

Z_95 = 1.959963984540054  # the standard normal's 97.5 % quantile: a two-sided 95 % interval


def _check_counts(successes: int, trials: int) -> tuple[int, int]:
    for name, value in (("successes", successes), ("trials", trials)):
        if isinstance(value, bool) or not float(value).is_integer():
            raise ValueError(f"{name} must be a whole number, got {value!r}")
    successes, trials = int(successes), int(trials)
    if trials < 0 or not 0 <= successes <= trials:
        raise ValueError(f"need 0 <= successes <= trials, got {successes} of {trials}")
    return successes, trials


def wilson_interval(successes: int, trials: int, z: float = Z_95) -> tuple[float, float]:
    """Wilson score interval (95 % by default) of a binomial proportion, in percent; NaNs for 0 trials.

    With p = successes / trials and n = trials, the interval is
    (p + z^2 / 2n +- z sqrt(p (1 - p) / n + z^2 / 4n^2)) / (1 + z^2 / n), clipped to [0, 1]
    against round-off; its lower end is exactly 0 for 0 successes and its upper end exactly 100
    for n of n.
    """
    successes, trials = _check_counts(successes, trials)
    if not (math.isfinite(z) and z > 0):
        raise ValueError(f"z must be a positive finite number, got {z!r}")
    if trials == 0:
        return math.nan, math.nan
    p = successes / trials
    centre = (p + z * z / (2 * trials)) / (1 + z * z / trials)
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / (1 + z * z / trials)
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == trials else min(1.0, centre + half)
    return 100.0 * low, 100.0 * high


def percent_in_wilson_interval(reference_pct: float, successes: int, trials: int,
                               z: float = Z_95) -> bool | None:
    """Whether `reference_pct` [%] lies in the Wilson interval of successes / trials (None: 0 trials).

    The ends count as inside, so a reference of 0 % is inside exactly when there are 0
    successes and one of 100 % exactly when every trial succeeded.
    """
    if not (math.isfinite(reference_pct) and 0.0 <= reference_pct <= 100.0):
        raise ValueError(f"reference_pct must be a percentage in [0, 100], got {reference_pct!r}")
    low, high = wilson_interval(successes, trials, z)
    if math.isnan(low):
        return None
    return low - 1e-9 <= reference_pct <= high + 1e-9


def fisher_exact_p(successes: int, trials: int, reference_successes: int, reference_trials: int) -> float:
    """Two-sided p-value of Fisher's exact test of equal rates (scipy.stats.fisher_exact); NaN if a
    sample is empty."""
    successes, trials = _check_counts(successes, trials)
    reference_successes, reference_trials = _check_counts(reference_successes, reference_trials)
    if trials == 0 or reference_trials == 0:
        return math.nan
    from scipy import stats

    table = [[successes, trials - successes], [reference_successes, reference_trials - reference_successes]]
    return float(stats.fisher_exact(table, alternative="two-sided").pvalue)


EXACT_SPEARMAN_BELOW = 9  # fewer pairs: the p-value is exact, over all n! pairings


def spearman_increasing(x: Sequence[float], y: Sequence[float]) -> dict[str, Any]:
    """Spearman's rho of `y` against `x` and its one-sided p-value for rho > 0, over the pairs where
    both are finite.

    Below `EXACT_SPEARMAN_BELOW` pairs the p-value is exact: the share of all n! pairings of the
    values whose rho is at least the observed one (ties take average ranks), since the t
    approximation scipy uses gives p = 0 for a perfect rank order of any length (three points
    in order have p = 1/6, not 0).  From there on it is `scipy.stats.spearmanr`'s
    (``alternative="greater"``).  Returns ``{"rho", "p_value", "n"}``; rho and p are NaN with
    fewer than 3 pairs or when x or y is constant over them (no rank order to test).
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError(f"x and y must be 1-D of one length, got shapes {x.shape} and {y.shape}")
    finite = np.isfinite(x) & np.isfinite(y)
    x, y = x[finite], y[finite]
    n = int(len(x))
    if n < 3 or len(np.unique(x)) < 2 or len(np.unique(y)) < 2:
        return {"rho": math.nan, "p_value": math.nan, "n": n}
    from scipy import stats

    if n >= EXACT_SPEARMAN_BELOW:
        result = stats.spearmanr(x, y, alternative="greater")
        return {"rho": float(result.statistic), "p_value": float(result.pvalue), "n": n}
    rank_x, rank_y = stats.rankdata(x), stats.rankdata(y)
    rho = _pearson(rank_x, rank_y[None, :])[0]
    pairings = rank_y[np.array(list(itertools.permutations(range(n))))]
    p_value = float(np.mean(_pearson(rank_x, pairings) >= rho - 1e-12))
    return {"rho": float(rho), "p_value": p_value, "n": n}


def _pearson(a: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Pearson's r of the vector `a` with each row of `rows`."""
    a = a - a.mean()
    rows = rows - rows.mean(axis=1, keepdims=True)
    return rows @ a / np.sqrt((rows * rows).sum(axis=1) * (a @ a))


MANN_WHITNEY_ALTERNATIVES = ("two-sided", "greater", "less")


def mann_whitney_p(first: Sequence[float], second: Sequence[float], alternative: str = "two-sided") -> float:
    """The Mann-Whitney U test's p-value of `first` against `second` over their finite values
    (`scipy.stats.mannwhitneyu`; ``alternative="greater"``: `first` tends to be larger); NaN when
    either has fewer than 2 finite values."""
    if alternative not in MANN_WHITNEY_ALTERNATIVES:
        raise ValueError(f"alternative must be one of {MANN_WHITNEY_ALTERNATIVES}, got {alternative!r}")
    first, second = np.asarray(first, float), np.asarray(second, float)
    first, second = first[np.isfinite(first)], second[np.isfinite(second)]
    if len(first) < 2 or len(second) < 2:
        return math.nan
    from scipy import stats  # here: scipy.stats alone costs a second of start-up

    return float(stats.mannwhitneyu(first, second, alternative=alternative).pvalue)


def poisson_rate_interval(count: int, hours: float, confidence: float = 0.95) -> tuple[float, float]:
    """Exact (Garwood) two-sided interval [1/h] of a Poisson rate from `count` events in `hours`.

    With a = 1 - confidence: lower = chi2.ppf(a/2, 2 n) / 2 / H (0 for n = 0), upper =
    chi2.ppf(1 - a/2, 2 n + 2) / 2 / H.  These are the means at which the Poisson tail sums
    P(X >= n) and P(X <= n) equal a/2 (Garwood 1936, Biometrika 28: 437-442; the chi-square
    form is the identity between the Poisson and gamma distributions).  Zero events in H hours
    give [0, 3.69 / H] at 95 %."""
    if isinstance(count, bool) or int(count) != count or count < 0:
        raise ValueError(f"count must be an integer >= 0, got {count!r}")
    if not (isinstance(hours, (int, float, np.floating)) and math.isfinite(hours) and hours > 0):
        raise ValueError(f"hours must be a positive finite number, got {hours!r}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    from scipy.stats import chi2

    alpha = 1.0 - confidence
    n = int(count)
    low = 0.0 if n == 0 else float(chi2.ppf(alpha / 2.0, 2 * n)) / 2.0
    high = float(chi2.ppf(1.0 - alpha / 2.0, 2 * n + 2)) / 2.0
    return low / float(hours), high / float(hours)
