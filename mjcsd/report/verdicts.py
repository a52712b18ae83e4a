"""The one set of rules that decide whether a finding "holds", each returning a `Verdict` (data).

Every study's report and the paper's conclusions matrix decide with these five rules, so one
statement checked on the same runs gets the same answer wherever it is printed:

- `rate_against` (a rate against the paper's number): holds when the paper's percentage lies in
  the Wilson 95 % interval of our count (`mjcsd.report.stats.wilson_interval`).  At the edges
  that is exact: a paper's 0 % holds only with no event in our runs, its 100 % only with every
  run.  The paper's own percentage is from `PAPER_RUNS` runs, a sample too: Fisher's exact p of
  our count against its count is given beside (not used).  n/a with no runs to count.
- `rate_above` (a rate above a floor, for a finding the paper gives no number for, such as
  "frequent"): holds when the Wilson 95 % interval lies above the floor (with a floor of 0: at
  least one event).
- `trend` (a rise): Spearman's rank correlation of y with x holds when rho > 0 with a one-sided
  p < `SIGNIFICANCE` (`stats.spearman_increasing`: exact below 9 pairs); fails otherwise (with
  few runs a real but small rise can fail: the p-value says so); n/a with fewer than three
  levels of x left.
- `groups_differ` (two groups compared): the Mann-Whitney U test of two samples
  (`stats.mann_whitney_p`; two-sided for "differs", ``"greater"`` for "the first is higher")
  holds when p < `SIGNIFICANCE`; n/a with fewer than two finite values a side.
- `warning_rate` (a false-alarm rate against a target): the exact Poisson interval of the count
  per hour (`stats.poisson_rate_interval`) holds when it lies at or below the target ("below
  target"), fails when it lies above ("above target"), and is n/a when it straddles the target
  ("consistent with target": these hours cannot tell).

`all_hold` joins several verdicts into one (fails if any fails, holds if all hold, else n/a).
A `Verdict` carries ``holds`` (True, False or None for n/a), the ``statistic`` measured, its
``interval`` or ``p_value``, the ``evidence`` (one line, for a reader) and ``details`` (the same
numbers, for machines).  numpy and the report layer's statistics only; no study.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from mjcsd.report.stats import (fisher_exact_p, mann_whitney_p, percent_in_wilson_interval, poisson_rate_interval,
                                spearman_increasing, wilson_interval)

__all__ = ["FAILS", "HOLDS", "NOT_APPLICABLE", "PAPER_RUNS", "SIGNIFICANCE", "STATUSES", "Verdict", "all_hold",
           "groups_differ", "rate_above", "rate_against", "trend", "undecided", "warning_rate"]

HOLDS, FAILS, NOT_APPLICABLE = "holds", "fails", "n/a"
STATUSES = (HOLDS, FAILS, NOT_APPLICABLE)
SIGNIFICANCE = 0.05  # level of the trend and group tests (one-sided for a trend and for "higher")
PAPER_RUNS = 100  # runs per condition in the paper (Sections III-A-3, III-A-4, III-B-4)
_STATUS = {True: HOLDS, False: FAILS, None: NOT_APPLICABLE}


@dataclasses.dataclass(frozen=True)
class Verdict:
    """One finding decided by one of the module's rules.

    `holds`: True, False, or None (n/a: the data cannot decide); `evidence`: the numbers behind
    it in one line; `statistic`: what was measured (a rate [%], Spearman's rho, a rate [1/h]; NaN
    where none); `interval`: its confidence interval (same units) where the rule has one;
    `p_value`: the test's where the rule is a test (NaN otherwise); `details`: the numbers by name.
    """

    holds: bool | None
    evidence: str
    statistic: float = math.nan
    interval: tuple[float, float] | None = None
    p_value: float = math.nan
    details: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.holds is not None and not isinstance(self.holds, (bool, np.bool_)):
            raise ValueError(f"holds must be True, False or None (n/a), got {self.holds!r}")
        if self.holds is not None:
            object.__setattr__(self, "holds", bool(self.holds))
        if not isinstance(self.evidence, str):
            raise ValueError(f"evidence must be text, got {type(self.evidence).__name__}")

    @property
    def status(self) -> str:
        """"holds", "fails" or "n/a"."""
        return _STATUS[self.holds]

    @property
    def numbers(self) -> str:
        """The evidence (the name the conclusions matrix prints it under)."""
        return self.evidence

    @property
    def cell(self) -> str:
        return f"{self.status}: {self.evidence}"


def undecided(evidence: str, **details: Any) -> Verdict:
    """n/a: the rows the finding needs were not run, or too few are left to decide."""
    return Verdict(None, evidence, details=details)


def rate_against(paper_pct: float, successes: int, trials: int, what: str) -> Verdict:
    """The Wilson rule (module docstring): `successes` of `trials` runs were `what` (e.g.
    "escaped"), against the paper's `paper_pct` [%]."""
    if trials == 0:
        return undecided(f"no runs to count ({what})")
    low, high = wilson_interval(successes, trials)
    inside = percent_in_wilson_interval(paper_pct, successes, trials)
    fisher = fisher_exact_p(successes, trials, int(round(paper_pct * PAPER_RUNS / 100)), PAPER_RUNS)
    pct = 100 * successes / trials
    evidence = (f"{successes}/{trials} {what} ({pct:.0f} %, 95 % CI {low:.0f}-{high:.0f} %; "
                f"paper {paper_pct:g} %)")
    return Verdict(bool(inside), evidence, pct, (low, high), details={
        "successes": successes, "trials": trials, "pct": pct, "ci_low": low, "ci_high": high,
        "paper_pct": paper_pct, "fisher_p": fisher})


def rate_above(floor_pct: float, successes: int, trials: int, what: str) -> Verdict:
    """A rate above a floor (a finding such as "frequent", which the paper gives no number for):
    holds when the whole Wilson 95 % interval of our count lies above `floor_pct` [%] (with a
    floor of 0: at least one event, since the interval's bottom is above 0 from the first);
    n/a with no runs to count."""
    if trials == 0:
        return undecided(f"no runs to count ({what})")
    low, high = wilson_interval(successes, trials)
    pct = 100 * successes / trials
    holds = low > floor_pct if floor_pct > 0 else successes > 0
    evidence = f"{successes}/{trials} {what} ({pct:.0f} %, 95 % CI {low:.0f}-{high:.0f} %; floor {floor_pct:g} %)"
    return Verdict(bool(holds), evidence, pct, (low, high), details={
        "successes": successes, "trials": trials, "pct": pct, "ci_low": low, "ci_high": high, "floor_pct": floor_pct})


def trend(x: Sequence[float], y: Sequence[float], *, what: str,
          levels: Sequence[tuple[str, float]] | None = None, left_out: Sequence[str] = ()) -> Verdict:
    """The rank-trend rule (module docstring): does `y` rise with `x`?

    `levels`: the (label, median of y) pairs the evidence shows, one per level of x (default:
    one per distinct x over the finite pairs, labelled ``f"{x:g}"``); `left_out`: why rows were
    dropped (shown); `what`: the driving parameter's name ("d", "LOE")."""
    if levels is None:
        xs, ys = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        finite = np.isfinite(xs) & np.isfinite(ys)
        levels = [(f"{level:g}", float(np.median(ys[finite & (xs == level)]))) for level in np.unique(xs[finite])]
    shown = ", ".join(f"{label}: {value:.3f}" for label, value in levels) or "none"
    dropped = f"; left out: {', '.join(left_out)}" if left_out else ""
    if len(levels) < 3:
        return undecided(f"fewer than 3 {what} levels left (medians {shown}{dropped})", levels=len(levels))
    found = spearman_increasing(x, y)
    rho, p = found["rho"], found["p_value"]
    holds = bool(math.isfinite(rho) and rho > 0 and p < SIGNIFICANCE)
    evidence = f"medians {shown}; Spearman rho {rho:.2f}, one-sided p {p:.2g}, n {found['n']}{dropped}"
    return Verdict(holds, evidence, rho, p_value=p, details={**found, "levels": len(levels)})


def groups_differ(first: Sequence[float], second: Sequence[float], alternative: str = "two-sided") -> Verdict:
    """The group rule (module docstring): do `first` and `second` differ (``"two-sided"``), or is
    `first` higher (``"greater"``) / lower (``"less"``)?  `statistic` is the difference of the
    finite medians (first - second)."""
    p = mann_whitney_p(first, second, alternative)
    a, b = np.asarray(first, float), np.asarray(second, float)
    a, b = a[np.isfinite(a)], b[np.isfinite(b)]
    difference = float(np.median(a) - np.median(b)) if len(a) and len(b) else math.nan
    details = {"n_first": int(len(a)), "n_second": int(len(b)), "alternative": alternative}
    if not math.isfinite(p):
        return Verdict(None, f"fewer than 2 finite values a side ({len(a)} and {len(b)})", difference,
                       details=details)
    return Verdict(bool(p < SIGNIFICANCE), f"median difference {difference:+.3f}, Mann-Whitney p {p:.2g} "
                   f"({alternative}; n {len(a)} and {len(b)})", difference, p_value=p, details=details)


BELOW_TARGET, ABOVE_TARGET, CONSISTENT_WITH_TARGET = "below target", "above target", "consistent with target"


def warning_rate(count: int, hours: float, target: float) -> Verdict:
    """The false-alarm rule (module docstring): `count` alarm onsets in `hours` flight-hours
    against `target` [1/h].  ``details["standing"]`` names where the interval lies ("below
    target", "above target", "consistent with target")."""
    if not (isinstance(target, (int, float, np.floating)) and math.isfinite(target) and target > 0):
        raise ValueError(f"target must be a positive finite rate per hour, got {target!r}")
    low, high = poisson_rate_interval(count, hours)
    if high <= target:
        standing, holds = BELOW_TARGET, True
    elif low > target:
        standing, holds = ABOVE_TARGET, False
    else:
        standing, holds = CONSISTENT_WITH_TARGET, None
    rate = count / float(hours)
    return Verdict(holds, f"{count} onsets in {hours:.3g} h: {rate:.3g} per hour (95 % interval {low:.3g}-"
                   f"{high:.3g}), {standing} {target:g}", rate, (low, high),
                   details={"count": int(count), "hours": float(hours), "target": float(target), "standing": standing})


def all_hold(verdicts: Iterable[Verdict], evidence: str, **details: Any) -> Verdict:
    """Several verdicts as one: fails if any fails, holds if every one holds (and there is one),
    else n/a."""
    verdicts = list(verdicts)
    found = [v.holds for v in verdicts]
    holds = False if False in found else (True if found and all(found) else None)
    return Verdict(holds, evidence, details={"parts": verdicts, **details})
