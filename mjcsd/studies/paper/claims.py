"""The paper's claims, each checked on one combination of the open choices, and the matrix of them.

A `Claim` is one statement of the paper (its words, short; where it is; our rule) and a function
of a combination's `CombinationResult` (its table and runs, `mjcsd.studies.paper.factorial`) to
a `Verdict`: "holds", "fails" or "n/a" (the rows it needs were not run, or too few of them are
left to decide), with the numbers behind it.  `claims_matrix` sets the claims (rows) against the
combinations (columns); `combinations_where_all_hold` names the columns where every claim holds
(n/a is not "holds"); `matrix_markdown` writes it for a reader.  Cart-pole and quadrotor have
separate matrices: their factors differ.

The rules (stated once; each claim's ``rule`` repeats its own):

- A rate (Table I's escape column; Section III-B-4's loss of control): the claim holds when the
  paper's percentage lies in the Wilson 95 % interval of our count (`mjcsd.report.stats`).  At
  the edges that is exact: a paper's 0 % holds only if none of our runs escaped (lost control),
  a paper's 100 % only if all did.  The paper's own percentage is from 100 runs, a sample too:
  Fisher's exact p of our count against its count is given beside each verdict (not used).
  Escape % is over all of a row's runs (as Table I), loss of control over the runs that did not
  diverge (the paper's N).
- A trend ("AC1 rises with d", "as M falls", "with LOE"): Spearman's rank correlation of the
  per-run median AC1 with the driving parameter, over the runs that kept the pole up (the
  quadrotor: kept control), holds when rho > 0 with a one-sided p < 0.05; fails otherwise (with
  few seeds a real but small rise can fail: the p-value says so); n/a with fewer than three
  levels left.  Cart-pole rows where more than half of the runs escaped are left out (their
  survivors' AC1 is a selected few, and the paper reports AC1 only for rows that stayed up).
  The paper's medians rise at every step (Table I), but at reduced seeds steps of 0.01 between
  medians are decided by noise, so the rank test over every run is the rule.
- The Section III-A-3 MAE statement and the noise-free baseline reuse the checks of
  `mjcsd.studies.cartpole.analysis.conclusions` (their criteria are given there).

The hover AC1 claim reads the signal the combination names (``ac1_signal``): the damaged rotor's
median AC1, the largest of the four rotors' medians, or the median of the four (``pooled``); the
paper's figure 6 does not say which.  Its numbers name the LOEs at which the damaged rotor sits
at its top speed for a tenth of the flight or more: there its measured speed is constant most of
the time, the windows that stay finite straddle its entries to and exits from the limit, and its
AC1 (near 1 with exact speeds) reads the saturation, not a slower recovery.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from mjcsd.report.stats import fisher_exact_p, percent_in_wilson_interval, spearman_increasing, wilson_interval
from mjcsd.studies.cartpole.config import (
    DESTABILIZE,
    DESTABILIZE_CART_MASS,
    MASS,
    MASS_AMPLIFIER,
    PAPER_TABLE_I,
    PaperRow,
    table_i_conditions,
)
from mjcsd.studies.paper.factorial import CombinationResult

__all__ = [
    "CARTPOLE_CLAIMS", "FAILS", "HOLDS", "NOT_APPLICABLE", "QUADROTOR_CLAIMS", "SIGNIFICANCE",
    "Claim", "Verdict", "claims_for", "claims_long", "claims_matrix", "closest_combinations",
    "combinations_where_all_hold", "evaluate", "matrix_markdown",
]

HOLDS, FAILS, NOT_APPLICABLE = "holds", "fails", "n/a"
STATUSES = (HOLDS, FAILS, NOT_APPLICABLE)
SIGNIFICANCE = 0.05  # one-sided level of the trend tests
PAPER_RUNS = 100  # runs per condition in the paper (Sections III-A-3, III-A-4, III-B-4)
MOSTLY_ESCAPED_PCT = 50.0  # cart-pole rows above this escape % are left out of the AC1 trends
_SYMBOL = {HOLDS: "✓", FAILS: "✗", NOT_APPLICABLE: "–"}


@dataclasses.dataclass(frozen=True)
class Verdict:
    """A claim under one combination: `status` (holds / fails / n/a), the `numbers` behind it (one
    line), and `details` (the same numbers, for machines)."""

    status: str
    numbers: str
    details: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ValueError(f"status must be one of {STATUSES}, got {self.status!r}")

    @property
    def cell(self) -> str:
        return f"{self.status}: {self.numbers}"


@dataclasses.dataclass(frozen=True)
class Claim:
    """One statement of the paper: `id` (short, unique), the `system` it is about, the `paper`'s
    words (short), `where` it is, our `rule`, and `check` (a combination's result -> `Verdict`)."""

    id: str
    system: str
    paper: str
    where: str
    rule: str
    check: Callable[[CombinationResult], Verdict] = dataclasses.field(repr=False, compare=False)

    def evaluate(self, result: CombinationResult) -> Verdict:
        if not isinstance(result, CombinationResult):
            raise ValueError(f"a claim is checked on a CombinationResult, got {type(result).__name__}")
        if result.system != self.system:
            raise ValueError(f"claim {self.id!r} is about the {self.system}, not the {result.system}")
        return self.check(result)


def _pct(value: float) -> str:
    return "n/a" if not math.isfinite(value) else f"{value:.0f}"


def _rate_verdict(paper_pct: float, successes: int, trials: int, what: str) -> Verdict:
    """The Wilson rule for one rate (module docstring)."""
    if trials == 0:
        return Verdict(NOT_APPLICABLE, f"no runs to count ({what})")
    low, high = wilson_interval(successes, trials)
    inside = percent_in_wilson_interval(paper_pct, successes, trials)
    fisher = fisher_exact_p(successes, trials, int(round(paper_pct * PAPER_RUNS / 100)), PAPER_RUNS)
    numbers = (f"{successes}/{trials} {what} ({100 * successes / trials:.0f} %, 95 % CI {low:.0f}-{high:.0f} %; "
               f"paper {paper_pct:g} %)")
    return Verdict(HOLDS if inside else FAILS, numbers,
                   {"successes": successes, "trials": trials, "pct": 100 * successes / trials, "ci_low": low,
                    "ci_high": high, "paper_pct": paper_pct, "fisher_p": fisher})


def _trend_verdict(x: Sequence[float], y: Sequence[float], levels: Sequence[tuple[str, float]],
                   left_out: Sequence[str], what: str) -> Verdict:
    """The rank-trend rule (module docstring); `levels` the (label, median) shown, `left_out` why rows were dropped."""
    shown = ", ".join(f"{label}: {value:.3f}" for label, value in levels) or "none"
    dropped = f"; left out: {', '.join(left_out)}" if left_out else ""
    if len(levels) < 3:
        return Verdict(NOT_APPLICABLE, f"fewer than 3 {what} levels left (medians {shown}{dropped})",
                       {"levels": len(levels)})
    trend = spearman_increasing(x, y)
    rho, p = trend["rho"], trend["p_value"]
    holds = math.isfinite(rho) and rho > 0 and p < SIGNIFICANCE
    numbers = f"medians {shown}; Spearman rho {rho:.2f}, one-sided p {p:.2g}, n {trend['n']}{dropped}"
    return Verdict(HOLDS if holds else FAILS, numbers, {**trend, "levels": len(levels)})


# ---------------------------------------------------------------------------------------------
# Cart-pole (Section III-A, Table I)


def _table_row(table, name: str):
    rows = table[table["condition"] == name]
    return None if rows.empty else rows.iloc[0]


def _escape_check(name: str, paper: PaperRow) -> Callable[[CombinationResult], Verdict]:
    def check(result: CombinationResult) -> Verdict:
        row = _table_row(result.table, name)
        if row is None or not int(row["n_runs"]):
            return Verdict(NOT_APPLICABLE, f"{name} not run")
        n = int(row["n_runs"])
        escaped = int(round(float(row["escaped_pct"]) * n / 100))
        return _rate_verdict(paper.escaped_pct, escaped, n, "escaped")

    return check


def _section(experiment: str) -> str:
    return {DESTABILIZE: "Section III-A-3", MASS: "Section III-A-4"}[experiment]


def _escape_claims() -> list[Claim]:
    claims = []
    for condition in table_i_conditions():
        paper = condition.paper_row()
        if paper is None:
            continue
        tau = "no actuator" if paper.actuator_tau_ms is None else f"tau {paper.actuator_tau_ms:g} ms"
        claims.append(Claim(
            id=f"escape {condition.name}", system="cartpole",
            paper=f"{paper.escaped_pct:g} % of the runs escape" + (
                f" (after {paper.mean_escape_time_s:g} s on average)" if paper.mean_escape_time_s else ""),
            where=f"Table I, {_section(paper.experiment)} row M {paper.cart_mass:g} kg, d {paper.destabilizing_amplifier:g}, "
                  f"{tau}",
            rule="the paper's escape % lies in the Wilson 95 % interval of our escapes / runs",
            check=_escape_check(condition.name, paper)))
    return claims


def _cartpole_trend_check(names: Sequence[tuple[str, float]], what: str) -> Callable[[CombinationResult], Verdict]:
    """AC1 of the stable runs against x over the conditions `names` ((name, x) pairs)."""
    from mjcsd.systems.cartpole import STABLE

    def check(result: CombinationResult) -> Verdict:
        column = f"median_ac1_{result.combination.estimator}"
        xs, ys, levels, left_out = [], [], [], []
        for name, x in names:
            row = _table_row(result.table, name)
            if row is None or not int(row["n_runs"]):
                left_out.append(f"{name} not run")
                continue
            if float(row["escaped_pct"]) > MOSTLY_ESCAPED_PCT:
                left_out.append(f"{name} ({float(row['escaped_pct']):.0f} % escaped)")
                continue
            runs = result.runs[(result.runs["condition"] == name) & (result.runs["outcome"] == STABLE)]
            values = np.asarray(runs[column].to_numpy(), dtype=float) if column in runs else np.empty(0)
            values = values[np.isfinite(values)]
            if not len(values):
                left_out.append(f"{name} (no AC1)")
                continue
            xs += [x] * len(values)
            ys += list(values)
            levels.append((name, float(np.median(values))))
        return _trend_verdict(xs, ys, levels, left_out, what)

    return check


def _d_rows() -> list[tuple[str, float]]:
    """The III-A-3 conditions Table I reports AC1 for (d <= 2.5; d = 3 escaped), with d."""
    return [(c.name, c.destabilizing_amplifier) for c in table_i_conditions()
            if c.experiment == DESTABILIZE and c.noise and c.destabilizing_amplifier <= 2.5
            and math.isclose(c.cart_mass, DESTABILIZE_CART_MASS)]


def _mass_rows() -> list[tuple[str, float]]:
    """The III-A-4 conditions with the actuator Table I reports AC1 for (M >= 0.2 kg), with -M."""
    return [(c.name, -c.cart_mass) for c in table_i_conditions()
            if c.experiment == MASS and c.noise and c.actuator and c.cart_mass >= 0.2
            and math.isclose(c.destabilizing_amplifier, MASS_AMPLIFIER)]


def _reused_check(conclusion_id: str) -> Callable[[CombinationResult], Verdict]:
    """A check of `mjcsd.studies.cartpole.analysis.conclusions`, as a `Verdict`."""
    def check(result: CombinationResult) -> Verdict:
        from mjcsd.studies.cartpole.analysis import conclusions

        entry = next(e for e in conclusions(result.table) if e["id"] == conclusion_id)
        status = {True: HOLDS, False: FAILS, None: NOT_APPLICABLE}[entry["holds"]]
        return Verdict(status, entry["evidence"], {"statement": entry["statement"]})

    return check


def _cartpole_claims() -> tuple[Claim, ...]:
    d_names = ", ".join(f"{d:g}" for _, d in _d_rows())
    m_names = ", ".join(f"{-m:g}" for _, m in _mass_rows())
    return tuple(_escape_claims() + [
        Claim("AC1 rises with d", "cartpole",
              "the degradation in stability as d grows is apparent early through AC1 "
              "(0.73, 0.74, 0.79, 0.83 for d = 0.5, 1, 2, 2.5)",
              "Section III-A-3, Table I, fig. 2",
              f"Spearman rho > 0, one-sided p < {SIGNIFICANCE:g}, of the runs' median AC1 against d over the "
              f"d = {d_names} rows with at most {MOSTLY_ESCAPED_PCT:g} % escaped",
              _cartpole_trend_check(_d_rows(), "d")),
        Claim("AC1 rises as M falls", "cartpole",
              "the decline in resilience as the cart mass decreases is evident through AC1 "
              "(0.70, 0.71, 0.75, 0.79 for M = 3, 2, 1, 0.2 kg)",
              "Section III-A-4, Table I, fig. 4",
              f"Spearman rho > 0, one-sided p < {SIGNIFICANCE:g}, of the runs' median AC1 against -M over the "
              f"M = {m_names} kg rows with at most {MOSTLY_ESCAPED_PCT:g} % escaped",
              _cartpole_trend_check(_mass_rows(), "M")),
        Claim("MAE hides the approach", "cartpole",
              "the approach towards instability (d < 2.5) is not immediately evident from the error statistics",
              "Section III-A-3, Table I (MAE in theta: 2.90e-3 at d = 0.5, 2.81e-3 at d = 2)",
              "MAE in theta changes by less than 50 % from d = 0.5 to d = 2 "
              "(mjcsd.studies.cartpole.analysis.conclusions, 'mae_flat')",
              _reused_check("mae_flat")),
        Claim("noise-free M = 0.1 holds", "cartpole",
              "without noise the M = 0.1 kg cart maintains stability, also from states outside the upright",
              "Section III-A-4, fig. 3 (right-most plots)",
              "no noise-free run escapes, from every initial state tried "
              "(mjcsd.studies.cartpole.analysis.conclusions, 'noise_free_light_cart_holds')",
              _reused_check("noise_free_light_cart_holds")),
    ])


# ---------------------------------------------------------------------------------------------
# Quadrotor (Section III-B-4)


def _loc_count(row) -> tuple[int, int]:
    """(runs that lost control, runs that did not diverge) of a `loe_table` row."""
    return int(row["n_loc"]), int(row["n_runs"]) - int(row["n_diverged"])


def _loe_rows(table, trajectory: str, lam: float | None = None):
    rows = table[table["trajectory"] == trajectory]
    if lam is not None:
        rows = rows[np.isclose(rows["lambda"].astype(float), lam)]
    return rows.sort_values("lambda", ascending=False)


def _loc_check(trajectory: str, lam: float, paper_pct: float) -> Callable[[CombinationResult], Verdict]:
    def check(result: CombinationResult) -> Verdict:
        rows = _loe_rows(result.table, trajectory, lam)
        if rows.empty:
            return Verdict(NOT_APPLICABLE, f"{trajectory} at {100 * (1 - lam):g} % LOE not run")
        lost, flown = _loc_count(rows.iloc[0])
        return _rate_verdict(paper_pct, lost, flown, "lost control")

    return check


def _hover_holds(result: CombinationResult) -> Verdict:
    rows = _loe_rows(result.table, "hover")
    if rows.empty:
        return Verdict(NOT_APPLICABLE, "hover not run")
    verdicts = []
    for _, row in rows.iterrows():
        lost, flown = _loc_count(row)
        verdicts.append((float(row["loe_pct"]), _rate_verdict(0.0, lost, flown, "lost control"), lost, flown))
    counts = ", ".join(f"{loe:g} %: {lost}/{flown}" for loe, _, lost, flown in verdicts)
    statuses = [verdict.status for _, verdict, _, _ in verdicts]
    status = FAILS if FAILS in statuses else (HOLDS if all(s == HOLDS for s in statuses) else NOT_APPLICABLE)
    return Verdict(status, f"lost control at LOE {counts}",
                   {"per_loe": {loe: verdict.details for loe, verdict, _, _ in verdicts}})


def _hover_signal(runs, signal: str) -> np.ndarray:
    """Each run's hover AC1 as `signal` reads it (module docstring)."""
    per_rotor = np.column_stack([runs[f"median_ac1_rotor{j}"].to_numpy(dtype=float) for j in (1, 2, 3, 4)])
    if signal == "damaged":
        rotors = runs["rotor"].to_numpy(dtype=int)
        return per_rotor[np.arange(len(runs)), rotors - 1]
    finite = np.isfinite(per_rotor).any(axis=1)
    out = np.full(len(runs), math.nan)
    if finite.any():
        reduce = np.nanmax if signal == "max" else np.nanmedian
        out[finite] = reduce(per_rotor[finite], axis=1)
    return out


def _hover_ac1_rises(result: CombinationResult) -> Verdict:
    from mjcsd.studies.quadrotor.config import TRACKED

    signal = result.combination.ac1_signal
    runs = result.runs[(result.runs["trajectory"] == "hover") & (result.runs["outcome"] == TRACKED)]
    if runs.empty:
        return Verdict(NOT_APPLICABLE, "no hover run kept control")
    values = _hover_signal(runs, signal)
    loe = 100.0 * (1.0 - runs["lambda"].to_numpy(dtype=float))
    levels = []
    for level in sorted(set(np.round(loe, 6))):
        at = values[np.isclose(loe, level) & np.isfinite(values)]
        if len(at):
            levels.append((f"{level:g} %", float(np.median(at))))
    verdict = _trend_verdict(loe, values, levels, [], "LOE")
    numbers = f"{signal} rotor AC1, " + verdict.numbers
    saturated = _hover_saturation(result.table)
    if saturated:
        numbers += ("; the damaged rotor sits at its top speed for " + ", ".join(
            f"{pct:.0f} % of the flight at {loe_pct:g} % LOE" for loe_pct, pct in saturated)
            + " (a pinned rotor's AC1 reads its entries to and exits from the limit)")
    return dataclasses.replace(verdict, numbers=numbers,
                               details={**verdict.details, "signal": signal, "saturated": saturated})


SATURATION_NOTE_PCT = 10.0  # the hover AC1 verdict names LOEs where the damaged rotor is pinned this long


def _hover_saturation(table) -> list[tuple[float, float]]:
    """(LOE %, median % of the flight the damaged rotor is at its limit) of the hover rows where that
    is at least `SATURATION_NOTE_PCT` (`loe_table`'s ``median_damaged_rotor_saturated_pct``)."""
    column = "median_damaged_rotor_saturated_pct"
    rows = _loe_rows(table, "hover")
    if column not in rows:
        return []
    return [(float(row["loe_pct"]), float(row[column])) for _, row in rows.iterrows()
            if math.isfinite(float(row[column])) and float(row[column]) >= SATURATION_NOTE_PCT]


def _quadrotor_claims() -> tuple[Claim, ...]:
    rate_rule = "the paper's LOC % lies in the Wilson 95 % interval of our losses of control / runs not diverged"
    return (
        Claim("hover holds at every LOE", "quadrotor",
              "at the hovering condition the quadrotor maintains stability across all LOE severity levels",
              "Section III-B-4", "at every LOE, " + rate_rule + " (paper 0 %: no loss of control)", _hover_holds),
        Claim("lemniscate LOC at 80 % LOE", "quadrotor",
              "at an 80 % LOE severity the quadrotor loses control in all of the lemniscate tracking tasks",
              "Section III-B-4", rate_rule + " (paper 100 %)", _loc_check("lemniscate", 0.2, 100.0)),
        Claim("lemniscate LOC at 90 % LOE", "quadrotor",
              "at a 90 % LOE severity the quadrotor loses control in all of the lemniscate tracking tasks",
              "Section III-B-4", rate_rule + " (paper 100 %)", _loc_check("lemniscate", 0.1, 100.0)),
        Claim("spiral LOC at 90 % LOE", "quadrotor",
              "at a 90 % LOE severity the quadrotor loses control in all of the spiral tracking tasks",
              "Section III-B-4, fig. 5", rate_rule + " (paper 100 %)", _loc_check("spiral", 0.1, 100.0)),
        Claim("hover AC1 rises with LOE", "quadrotor",
              "proximity to instability is already apparent at hover through an increase in AC1 alongside LOE",
              "Section III-B-4, fig. 6",
              f"Spearman rho > 0, one-sided p < {SIGNIFICANCE:g}, of the tracked hover runs' AC1 (the "
              "combination's signal: damaged rotor, max or median over rotors) against LOE",
              _hover_ac1_rises),
    )


CARTPOLE_CLAIMS = _cartpole_claims()
QUADROTOR_CLAIMS = _quadrotor_claims()
_BY_SYSTEM = {"cartpole": CARTPOLE_CLAIMS, "quadrotor": QUADROTOR_CLAIMS}


def claims_for(system: str) -> tuple[Claim, ...]:
    if system not in _BY_SYSTEM:
        raise ValueError(f"unknown system {system!r}; choose one of {tuple(_BY_SYSTEM)}")
    return _BY_SYSTEM[system]


# ---------------------------------------------------------------------------------------------
# The matrix


def _system_of(results: Mapping[str, CombinationResult]) -> str:
    if not isinstance(results, Mapping) or not results:
        raise ValueError("need a non-empty mapping of combination labels to CombinationResults")
    for label, result in results.items():
        if not isinstance(result, CombinationResult):
            raise ValueError(f"combination {label!r}: expected a CombinationResult, got {type(result).__name__}")
    systems = sorted({result.system for result in results.values()})
    if len(systems) != 1:
        raise ValueError(f"one matrix per system; got combinations of {', '.join(systems)}")
    return systems[0]


def evaluate(results: Mapping[str, CombinationResult]) -> dict[str, dict[str, Verdict]]:
    """``{combination label: {claim id: Verdict}}`` for one system's combinations."""
    claims = claims_for(_system_of(results))
    return {label: {claim.id: claim.evaluate(result) for claim in claims} for label, result in results.items()}


def claims_matrix(results: Mapping[str, CombinationResult], verdicts=None):
    """Claims (rows, by id) against combinations (columns, by label); cells ``"<status>: <numbers>"``.

    One system's combinations (`mjcsd.studies.paper.factorial`'s ``results``); the frame's
    ``attrs["system"]`` names it.  `verdicts`: ``evaluate(results)`` when the caller has it already.
    """
    import pandas as pd

    verdicts = evaluate(results) if verdicts is None else verdicts
    system = _system_of(results)
    ids = [claim.id for claim in claims_for(system)]
    matrix = pd.DataFrame({label: [by_id[i].cell for i in ids] for label, by_id in verdicts.items()}, index=ids)
    matrix.index.name = "claim"
    matrix.attrs["system"] = system
    return matrix


def claims_long(results: Mapping[str, CombinationResult], verdicts=None):
    """The matrix in long form, one row per claim x combination: the claim's words and rule, the
    status, the numbers (for a CSV).  `verdicts` as `claims_matrix`'s."""
    import pandas as pd

    verdicts = evaluate(results) if verdicts is None else verdicts
    claims = claims_for(_system_of(results))
    rows = [{"claim": claim.id, "combination": label, "status": by_id[claim.id].status,
             "numbers": by_id[claim.id].numbers, "paper": claim.paper, "where": claim.where, "rule": claim.rule}
            for label, by_id in verdicts.items() for claim in claims]
    return pd.DataFrame(rows)


def _status(cell: str) -> str:
    status = str(cell).split(":", 1)[0]
    if status not in STATUSES:
        raise ValueError(f"not a claims-matrix cell: {cell!r}")
    return status


def _as_matrix(matrix_or_results):
    if isinstance(matrix_or_results, Mapping):
        return claims_matrix(matrix_or_results)
    if not hasattr(matrix_or_results, "columns") or not hasattr(matrix_or_results, "index"):
        raise ValueError("need a claims_matrix DataFrame or a mapping of CombinationResults")
    return matrix_or_results


def combinations_where_all_hold(matrix_or_results) -> list[str]:
    """The combinations (in column order) under which every claim holds; n/a does not count as holding."""
    matrix = _as_matrix(matrix_or_results)
    return [label for label in matrix.columns if all(_status(c) == HOLDS for c in matrix[label])]


def closest_combinations(matrix_or_results, count: int | None = None) -> list[dict[str, Any]]:
    """The combinations ranked by claims held (most first), then fewest failing, then column order:
    each ``{"combination", "holds", "fails", "n/a", "broken"}`` (``broken``: the ids that do not hold)."""
    if count is not None and (isinstance(count, bool) or not isinstance(count, int) or count < 1):
        raise ValueError(f"count must be a positive whole number or None, got {count!r}")
    matrix = _as_matrix(matrix_or_results)
    ranked = []
    for position, label in enumerate(matrix.columns):
        statuses = [_status(c) for c in matrix[label]]
        ranked.append({"combination": label, "holds": statuses.count(HOLDS), "fails": statuses.count(FAILS),
                       "n/a": statuses.count(NOT_APPLICABLE),
                       "broken": [i for i, s in zip(matrix.index, statuses) if s != HOLDS], "_order": position})
    ranked.sort(key=lambda entry: (-entry["holds"], entry["fails"], entry["_order"]))
    for entry in ranked:
        del entry["_order"]
    return ranked if count is None else ranked[:count]


_TITLES = {"cartpole": "Cart-pole (Section III-A, Table I)", "quadrotor": "Quadrotor (Section III-B-4)"}


def matrix_markdown(matrix_or_results, *, notes: Sequence[str] = (), closest: int = 3,
                    max_rows: int | None = 40) -> str:
    """One system's matrix for a reader: which combinations make every claim hold (or that none does,
    and which claims the closest break, with the numbers), the claims, then the matrix itself with
    combinations as rows sorted by claims held (`max_rows` of them; None: all)."""
    if isinstance(closest, bool) or not isinstance(closest, int) or closest < 1:
        raise ValueError(f"closest must be a positive whole number, got {closest!r}")
    if max_rows is not None and (isinstance(max_rows, bool) or not isinstance(max_rows, int) or max_rows < 1):
        raise ValueError(f"max_rows must be a positive whole number or None, got {max_rows!r}")
    matrix = _as_matrix(matrix_or_results)
    system = matrix.attrs.get("system") or _system_from_ids(matrix.index)
    claims = {claim.id: claim for claim in claims_for(system)}
    ids = list(matrix.index)
    number = {claim_id: k + 1 for k, claim_id in enumerate(ids)}
    ranked = closest_combinations(matrix)
    every = combinations_where_all_hold(matrix)
    lines = [f"## {_TITLES[system]}: which of the paper's claims hold under which combination", ""]
    lines.append(f"{len(ids)} claims against {len(matrix.columns)} combinations of the open choices.")
    lines += list(notes)
    lines.append("")
    if every:
        lines.append(f"**Every claim holds under {len(every)} of the {len(matrix.columns)} combinations:** "
                     + ", ".join(f"`{label}`" for label in every) + ".")
    else:
        best = ranked[0]
        lines.append(f"**No combination makes every claim hold.** The closest, `{best['combination']}`, holds "
                     f"{best['holds']} of {len(ids)}; it breaks: "
                     + "; ".join(f"*{i}* ({matrix.loc[i, best['combination']]})" for i in best["broken"]) + ".")
    lines += ["", "### The claims", "", "| # | claim | the paper | where | holds when |", "|---|---|---|---|---|"]
    for claim_id in ids:
        claim = claims[claim_id]
        lines.append(f"| {number[claim_id]} | {claim.id} | {claim.paper} | {claim.where} | {claim.rule} |")
    shown = ranked if max_rows is None else ranked[:max_rows]
    lines += ["", f"### The matrix ({_SYMBOL[HOLDS]} holds, {_SYMBOL[FAILS]} fails, {_SYMBOL[NOT_APPLICABLE]} n/a; "
              "combinations sorted by claims held" + (f", the first {len(shown)} of {len(ranked)}"
                                                       if len(shown) < len(ranked) else "") + ")", "",
              "| combination | held | " + " | ".join(str(number[i]) for i in ids) + " |",
              "|---|---|" + "---|" * len(ids)]
    for entry in shown:
        cells = [_SYMBOL[_status(matrix.loc[i, entry["combination"]])] for i in ids]
        lines.append(f"| {entry['combination']} | {entry['holds']}/{len(ids)} | " + " | ".join(cells) + " |")
    top = [entry["combination"] for entry in ranked[:closest]]
    lines += ["", f"### The closest {len(top)}, claim by claim", "",
              "| claim | " + " | ".join(f"`{label}`" for label in top) + " |", "|---|" + "---|" * len(top)]
    for claim_id in ids:
        lines.append(f"| {claim_id} | " + " | ".join(str(matrix.loc[claim_id, label]) for label in top) + " |")
    return "\n".join(lines) + "\n"


def _system_from_ids(ids) -> str:
    for system, claims in _BY_SYSTEM.items():
        if set(ids) <= {claim.id for claim in claims}:
            return system
    raise ValueError("the matrix's rows are not one system's claims")
