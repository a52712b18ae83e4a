"""The paper's claims, each checked on one combination of the open choices, and the matrix of them.

A `Claim` is one statement of the paper (its words, short; where it is; our rule) and a function
of a combination's `CombinationResult` (its table and runs, `mjcsd.studies.paper.factorial`) to
a `Verdict`: "holds", "fails" or "n/a" (the rows it needs were not run, or too few of them are
left to decide), with the numbers behind it.  `claims_matrix` sets the claims (rows) against the
combinations (columns); `combinations_where_all_hold` names the columns where every claim holds
(n/a is not "holds"); `matrix_markdown` writes it for a reader.  Cart-pole and quadrotor have
separate matrices: their factors differ.

The rules are `mjcsd.report.verdicts`' (every study decides with them; each claim's ``rule``
repeats its own), read here as follows:

- A rate (Table I's escape column; Section III-B-4's loss of control): `verdicts.rate_against`,
  the paper's percentage in the Wilson 95 % interval of our count.  Escape % is over all of a
  row's runs (as Table I), loss of control over the runs that did not diverge (the paper's N).
- A trend ("AC1 rises with d", "as M falls", "with LOE"): `verdicts.trend` on the per-run
  median AC1 against the driving parameter, over the runs that kept the pole up (the
  quadrotor: kept control); n/a with fewer than three levels left.  The cart-pole trends are
  `mjcsd.studies.cartpole.analysis.conclusions`' own (`ac1_trend`: rows where more than half of
  the runs escaped are left out).  The paper's medians rise at every step (Table I), but at
  reduced seeds steps of 0.01 between medians are decided by noise, so the rank test over every
  run is the rule.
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
from typing import Any, Callable, Mapping, Sequence

from mjcsd.report import verdicts
from mjcsd.report.verdicts import FAILS, HOLDS, NOT_APPLICABLE, SIGNIFICANCE, STATUSES, Verdict
from mjcsd.studies.cartpole.analysis import MOSTLY_ESCAPED_PCT, d_trend_rows, mass_trend_rows
from mjcsd.studies.cartpole.config import DESTABILIZE, MASS, PaperRow, table_i_conditions
from mjcsd.studies.paper.factorial import CombinationResult

__all__ = [
    "CARTPOLE_CLAIMS", "FAILS", "HOLDS", "NOT_APPLICABLE", "QUADROTOR_CLAIMS", "SIGNIFICANCE",
    "Claim", "Verdict", "claims_for", "claims_long", "claims_matrix", "closest_combinations",
    "combinations_where_all_hold", "evaluate", "matrix_markdown",
]

_SYMBOL = {HOLDS: "✓", FAILS: "✗", NOT_APPLICABLE: "–"}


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


# ---------------------------------------------------------------------------------------------
# Cart-pole (Section III-A, Table I)


def _table_row(table, name: str):
    rows = table[table["condition"] == name]
    return None if rows.empty else rows.iloc[0]


def _escape_check(name: str, paper: PaperRow) -> Callable[[CombinationResult], Verdict]:
    def check(result: CombinationResult) -> Verdict:
        row = _table_row(result.table, name)
        if row is None or not int(row["n_runs"]):
            return verdicts.undecided(f"{name} not run")
        n = int(row["n_runs"])
        escaped = int(round(float(row["escaped_pct"]) * n / 100))
        return verdicts.rate_against(paper.escaped_pct, escaped, n, "escaped")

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


def _reused_check(conclusion_id: str) -> Callable[[CombinationResult], Verdict]:
    """A check of `mjcsd.studies.cartpole.analysis.conclusions`, as a `Verdict`."""
    def check(result: CombinationResult) -> Verdict:
        from mjcsd.studies.cartpole.analysis import conclusions

        entry = next(e for e in conclusions(result.table, result.runs) if e["id"] == conclusion_id)
        return dataclasses.replace(entry["verdict"], details={**entry["verdict"].details,
                                                              "statement": entry["statement"]})

    return check


def _cartpole_claims() -> tuple[Claim, ...]:
    d_names = ", ".join(f"{d:g}" for _, d in d_trend_rows())
    m_names = ", ".join(f"{-m:g}" for _, m in mass_trend_rows())
    return tuple(_escape_claims() + [
        Claim("AC1 rises with d", "cartpole",
              "the degradation in stability as d grows is apparent early through AC1 "
              "(0.73, 0.74, 0.79, 0.83 for d = 0.5, 1, 2, 2.5)",
              "Section III-A-3, Table I, fig. 2",
              f"Spearman rho > 0, one-sided p < {SIGNIFICANCE:g}, of the runs' median AC1 against d over the "
              f"d = {d_names} rows with at most {MOSTLY_ESCAPED_PCT:g} % escaped",
              _reused_check("ac1_rises_with_d")),
        Claim("AC1 rises as M falls", "cartpole",
              "the decline in resilience as the cart mass decreases is evident through AC1 "
              "(0.70, 0.71, 0.75, 0.79 for M = 3, 2, 1, 0.2 kg)",
              "Section III-A-4, Table I, fig. 4",
              f"Spearman rho > 0, one-sided p < {SIGNIFICANCE:g}, of the runs' median AC1 against -M over the "
              f"M = {m_names} kg rows with at most {MOSTLY_ESCAPED_PCT:g} % escaped",
              _reused_check("ac1_rises_as_cart_lightens")),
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


def _loc_check(trajectory: str, lam: float, paper_pct: float) -> Callable[[CombinationResult], Verdict]:
    def check(result: CombinationResult) -> Verdict:
        from mjcsd.studies.quadrotor.analysis import loc_verdict

        return loc_verdict(result.table, trajectory, lam, paper_pct)

    return check


def _hover_holds(result: CombinationResult) -> Verdict:
    from mjcsd.studies.quadrotor.analysis import hover_holds

    return hover_holds(result.table)


def _hover_ac1_rises(result: CombinationResult) -> Verdict:
    from mjcsd.studies.quadrotor.analysis import hover_ac1_rises

    return hover_ac1_rises(result.table, result.runs, result.combination.ac1_signal)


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
