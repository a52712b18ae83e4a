"""The cart-pole studies' tables and Markdown: Table I from the runs (`summarize`), beside the
paper's (`markdown_table`), the kept time series per condition, and which of the paper's
Section III-A conclusions hold (`conclusions`, `conclusions_markdown`).
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np

from mjcsd import indicators
from mjcsd.episode import DIVERGED
from mjcsd.report import verdicts
from mjcsd.report.verdicts import Verdict
from mjcsd.studies.cartpole.config import (
    CHATTER_AC1,
    CHATTER_WINDOW_S,
    DESTABILIZE,
    DESTABILIZE_AMPLIFIERS,
    DESTABILIZE_CART_MASS,
    EXTRA_COLUMNS,
    MASS,
    MASS_AMPLIFIER,
    PAPER_TABLE_I,
    TABLE_COLUMNS,
    Condition,
    table_i_conditions,
)
from mjcsd.systems.cartpole import CARTPOLE_INDICATOR, ESCAPED, STABLE


def summarize(results, conditions: Sequence[Condition], estimator: str = "pearson"):
    """Table I from per-run results (a DataFrame with a ``condition`` column and `run_metrics`' keys).

    One row per condition in the order given; columns `TABLE_COLUMNS` then `EXTRA_COLUMNS`.
    ``actuator_tau`` is in ms (as the paper's table), NaN without an actuator.
    """
    import pandas as pd

    if estimator not in indicators.ESTIMATORS:
        raise ValueError(f"estimator must be one of {indicators.ESTIMATORS}, got {estimator!r}")
    rows = []
    for condition in conditions:
        runs = results[results["condition"] == condition.name]
        outcome = runs["outcome"] if len(runs) else pd.Series([], dtype=object)
        escaped = runs[outcome == ESCAPED]
        not_diverged = runs[outcome != DIVERGED]
        stable = runs[outcome == STABLE]
        n = len(runs)
        ac1 = pd.to_numeric(stable[f"median_ac1_{estimator}"], errors="coerce").dropna() if n else []
        rows.append({
            "condition": condition.name,
            "M": condition.cart_mass,
            "d": condition.destabilizing_amplifier,
            "actuator_tau": condition.actuator_tau_ms,
            "n_runs": n,
            "escaped_pct": 100.0 * len(escaped) / n if n else math.nan,
            "mean_escape_time_s": float(escaped["escape_time_s"].astype(float).mean()) if len(escaped) else math.nan,
            "mae_theta_rad": float(not_diverged["mae_theta_rad"].astype(float).mean()) if len(not_diverged) else math.nan,
            "mae_theta_episode_rad": _episode_mean(not_diverged, "mae_theta_episode_rad"),
            "median_ac1": float(np.median(ac1)) if len(ac1) else math.nan,
            "experiment": condition.experiment,
            "noise": condition.noise,
            "diverged_pct": 100.0 * float((outcome == DIVERGED).sum()) / n if n else math.nan,
            "chattering_pct": _chattering_pct(stable),
            "ac1_estimator": estimator,
            "continue_after_escape": _continued(runs),
            "mae_theta_episode_wrapped_rad": _episode_mean(not_diverged, "mae_theta_episode_wrapped_rad"),
            "diverged_after_escape_pct": (100.0 * float(_column(runs, "diverged_after_escape_s").notna().sum()) / n
                                          if n else math.nan),
        })
    return pd.DataFrame(rows, columns=list(TABLE_COLUMNS + EXTRA_COLUMNS))


def _column(runs, name: str):
    """`runs[name]` as floats (NaN where a run has none; all NaN for a store made before the column)."""
    import pandas as pd

    if name not in runs.columns:
        return pd.Series(math.nan, index=runs.index, dtype=float)
    return pd.to_numeric(runs[name], errors="coerce")


def _episode_mean(not_diverged, name: str) -> float:
    """The mean of a whole-episode MAE (`run_metrics`) over the runs that did not diverge, NaN
    unless every one of them reached the end of its episode (an average over the runs that did
    would leave out the escaped ones).  A stable run's whole-episode MAE is its MAE: filled in
    from ``mae_theta_rad`` for runs stored before the column existed."""
    if not len(not_diverged):
        return math.nan
    values = _column(not_diverged, name)
    stable = (not_diverged["outcome"] == STABLE).to_numpy()
    if name == "mae_theta_episode_rad":
        values = values.where(values.notna() | ~stable, _column(not_diverged, "mae_theta_rad"))
    return float(values.mean()) if values.notna().all() else math.nan


def _continued(runs) -> bool:
    """Did the condition's runs go on after an escape (spec parameter ``continue_after_escape``)?"""
    if "continue_after_escape" not in runs.columns or not len(runs):
        return False
    return bool((runs["continue_after_escape"] == True).all())  # noqa: E712 - NaN where absent


def _chattering_pct(stable) -> float:
    """Per cent of the runs that did not escape whose command chattered at the end (NaN: none)."""
    if not len(stable) or "command_ac1_end" not in stable.columns:
        return math.nan
    values = stable["command_ac1_end"].astype(float)
    return 100.0 * float((values < CHATTER_AC1).sum()) / len(stable)


def _fmt(value, style: str) -> str:
    """'pct': whole percent; 'f2': two decimals; 'e': scientific below 0.1, else three decimals."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    if style == "pct":
        return f"{value:.0f}"
    if style == "e":
        return f"{value:.2e}" if abs(value) < 0.1 else f"{value:.3f}"
    return f"{value:.2f}"


def table_notes(table) -> list[str]:
    """The prose under the table (one paragraph a line): how AC1 and MAE were read, and the rows
    that chattered, diverged, or went on after an escape; data for a report beside the table."""
    import pandas as pd

    estimator = table["ac1_estimator"].iloc[0] if len(table) else "pearson"
    continued = "continue_after_escape" in table and bool(len(table)) and bool(
        table["continue_after_escape"].astype(bool).all())
    lines = [
        f"AC1 of u_act with D = {CARTPOLE_INDICATOR.detrend_window}, W = {CARTPOLE_INDICATOR.window} "
        f"({estimator} estimator); median over the runs that did not escape.  MAE in theta is the mean "
        "|theta| of the runs that did not diverge, \"to the escape\" over each run up to its end or its "
        "escape (|theta| = 90 deg), \"over the episode\" over the whole episode, the fallen pole included, "
        "as the paper's escaped rows evidently were (the paper's one MAE column is shown beside both).  "
        + ("Runs went on after an escape to the end of the episode (--continue-after-escape); the pole swings "
           "freely (no contacts, unlimited hinge) and theta is not wrapped, so a pole that goes round adds 2 pi "
           "a turn." if continued else
           "Runs stopped at the escape, so \"over the episode\" is shown only for rows without escapes "
           "(run with --continue-after-escape for the rest)."),
    ]
    if continued:
        wrapped = [f"{r['condition']} {_fmt(r.get('mae_theta_episode_wrapped_rad', math.nan), style='e')}"
                   for _, r in table.iterrows() if r["escaped_pct"] > 0]
        if wrapped:
            lines.append("MAE over the episode with theta wrapped to [-pi, pi) (the angle from upright, at most pi): "
                         + ", ".join(wrapped) + ".")
        after = table[table.get("diverged_after_escape_pct", pd.Series(0.0, index=table.index)) > 0]
        if len(after):
            lines.append("Runs whose numerics failed after the escape (outcome stays escaped; no whole-episode "
                         "MAE, so the row shows none): " + ", ".join(
                             f"{r['condition']} {r['diverged_after_escape_pct']:.0f} %" for _, r in after.iterrows())
                         + ".")
    if (~table["noise"].astype(bool)).any():
        lines.append("Noise-free rows: once such a run has settled, u_act is at round-off level and its AC1 "
                     "says nothing about resilience; they show whether the pole is held at all.")
    chattering = table[table["chattering_pct"] > 0]
    if len(chattering):
        lines.append(f"Runs that stayed up but ended in a 25 Hz command chatter (lag-1 autocorrelation of the "
                     f"50 Hz command < {CHATTER_AC1:g} over the last {CHATTER_WINDOW_S:g} s; their AC1 of u_act is "
                     "near 0, and they count in the median): " + ", ".join(
                         f"{r['condition']} {r['chattering_pct']:.0f} %" for _, r in chattering.iterrows()) + ".")
    diverged = table[table["diverged_pct"] > 0]
    if len(diverged):
        lines.append("Diverged runs (numerics, counted apart): " + ", ".join(
            f"{r['condition']} {r['diverged_pct']:.0f} %" for _, r in diverged.iterrows()) + ".")
    return lines


def markdown_table(table, conditions: Sequence[Condition], *, title: str = "Table I",
                   notes: Sequence[str] = ()) -> str:
    """The table as Markdown, each of our numbers beside the paper's ("not reported" where it has none)."""

    by_name = {c.name: c for c in conditions}
    header = ("| condition | M (kg) | d | tau (ms) | runs | escaped % (ours / paper) | mean escape time s "
              "(ours / paper) | MAE theta rad to the escape (ours / paper) | MAE theta rad over the episode "
              "(ours / paper) | median AC1 (ours / paper) |")
    lines = [f"## {title}", "", header, "|" + "---|" * 10]
    for _, row in table.iterrows():
        paper = by_name[row["condition"]].paper_row() if row["condition"] in by_name else None

        def pair(ours, theirs, style):
            if paper is None:
                return f"{_fmt(ours, style=style)} / not reported"
            return f"{_fmt(ours, style=style)} / {_fmt(theirs, style=style)}"

        tau = row["actuator_tau"]
        lines.append(
            f"| {row['condition']} | {row['M']:g} | {row['d']:g} | {'none' if not math.isfinite(tau) else f'{tau:g}'}"
            f" | {row['n_runs']} | {pair(row['escaped_pct'], paper and paper.escaped_pct, 'pct')}"
            f" | {pair(row['mean_escape_time_s'], paper and paper.mean_escape_time_s, 'f2')}"
            f" | {pair(row['mae_theta_rad'], paper and paper.mae_theta_rad, 'e')}"
            f" | {pair(row.get('mae_theta_episode_rad', math.nan), paper and paper.mae_theta_rad, 'e')}"
            f" | {pair(row['median_ac1'], paper and paper.median_ac1, 'f2')} |")
    lines.append("")
    lines += table_notes(table) + [f"{note}" for note in notes]
    return "\n".join(lines) + "\n"


def traces_by_condition(results, conditions: Sequence[Condition]) -> dict[str, list[dict[str, np.ndarray]]]:
    """The kept time series per condition name, in seed order (arrays; NaN where JSON held null)."""
    columns = [c for c in results.columns if c.startswith("trace.")]
    traces: dict[str, list[dict[str, np.ndarray]]] = {}
    for condition in conditions:
        rows = results[results["condition"] == condition.name].sort_values("seed")
        kept = []
        for _, row in rows.iterrows():
            if not columns or not isinstance(row[columns[0]], list):
                continue
            kept.append({c[len("trace."):]: np.array([np.nan if v is None else v for v in row[c]], dtype=float)
                         for c in columns})
        traces[condition.name] = kept
    return traces


# ---------------------------------------------------------------------------------------------
# Which of the paper's conclusions hold under which choice


def _row(table, experiment: str, cart_mass: float, d: float, actuator: bool = True, noise: bool = True):
    tau = table["actuator_tau"].astype(float)
    match = table[(table["experiment"] == experiment) & np.isclose(table["M"].astype(float), cart_mass)
                  & np.isclose(table["d"].astype(float), d) & (tau.notna() == actuator)
                  & (table["noise"].astype(bool) == noise)]
    return None if match.empty else match.iloc[0]


MOSTLY_ESCAPED_PCT = 50.0  # rows above this escape % are left out of the AC1 trends


def d_trend_rows() -> list[tuple[str, float]]:
    """The III-A-3 conditions Table I reports AC1 for (d <= 2.5; d = 3 escaped), with d."""
    return [(c.name, c.destabilizing_amplifier) for c in table_i_conditions()
            if c.experiment == DESTABILIZE and c.noise and c.destabilizing_amplifier <= 2.5
            and math.isclose(c.cart_mass, DESTABILIZE_CART_MASS)]


def mass_trend_rows() -> list[tuple[str, float]]:
    """The III-A-4 conditions with the actuator Table I reports AC1 for (M >= 0.2 kg), with -M."""
    return [(c.name, -c.cart_mass) for c in table_i_conditions()
            if c.experiment == MASS and c.noise and c.actuator and c.cart_mass >= 0.2
            and math.isclose(c.destabilizing_amplifier, MASS_AMPLIFIER)]


def ac1_trend(table, runs, rows: Sequence[tuple[str, float]], what: str) -> Verdict:
    """Does AC1 rise along `rows` ((condition name, x) pairs)?  The trend rule of
    `mjcsd.report.verdicts` on each stable run's median AC1 (`runs`; the table's estimator)
    against x; without `runs`, on the rows' medians (one point a row).  Rows not run, rows with
    more than `MOSTLY_ESCAPED_PCT` % escaped (their survivors' AC1 is a selected few, and the
    paper reports AC1 only for rows that stayed up) and rows without AC1 are left out."""
    estimator = str(table["ac1_estimator"].iloc[0]) if "ac1_estimator" in table and len(table) else "pearson"
    column = f"median_ac1_{estimator}"
    xs, ys, levels, left_out = [], [], [], []
    for name, x in rows:
        match = table[table["condition"] == name]
        if match.empty or not int(match.iloc[0]["n_runs"]):
            left_out.append(f"{name} not run")
            continue
        row = match.iloc[0]
        if float(row["escaped_pct"]) > MOSTLY_ESCAPED_PCT:
            left_out.append(f"{name} ({float(row['escaped_pct']):.0f} % escaped)")
            continue
        if runs is None:
            values = np.array([float(row["median_ac1"])])
        else:
            stable = runs[(runs["condition"] == name) & (runs["outcome"] == STABLE)]
            values = np.asarray(stable[column].to_numpy(), dtype=float) if column in stable else np.empty(0)
        values = values[np.isfinite(values)]
        if not len(values):
            left_out.append(f"{name} (no AC1)")
            continue
        xs += [x] * len(values)
        ys += list(values)
        levels.append((name, float(np.median(values))))
    return verdicts.trend(xs, ys, what=what, levels=levels, left_out=left_out)


def _escape_rates(rows, what: str, paper_pct=None) -> Verdict:
    """The rate rule of `mjcsd.report.verdicts` on each of `rows` ((label, table row or None)):
    its escapes against the paper's % (`paper_pct`, else the row's Table I value); holds when
    every row holds."""
    rows = [(label, row) for label, row in rows if row is not None and int(row["n_runs"])]
    if not rows:
        return verdicts.undecided(f"no {what} rows run")
    found = []
    for label, row in rows:
        n = int(row["n_runs"])
        pct = paper_pct if paper_pct is not None else _paper_escaped_pct(row)
        found.append((label, verdicts.rate_against(pct, int(round(float(row["escaped_pct"]) * n / 100)), n, "escaped")))
    return verdicts.all_hold([v for _, v in found], "; ".join(f"{label}: {v.evidence}" for label, v in found))


def _paper_escaped_pct(row) -> float:
    for paper in PAPER_TABLE_I:
        if (paper.experiment == row["experiment"] and math.isclose(paper.cart_mass, float(row["M"]))
                and math.isclose(paper.destabilizing_amplifier, float(row["d"]))
                and (paper.actuator_tau_ms is None) == (not math.isfinite(float(row["actuator_tau"])))):
            return paper.escaped_pct
    raise ValueError(f"Table I has no row for {row['condition']!r}")


def conclusions(table, runs=None) -> list[dict[str, Any]]:
    """The paper's Section III-A conclusions, each checked on `table` (a `summarize` table of Table I)
    and its `runs` (for the AC1 trends over every run; without them, over the rows' medians).

    Each entry: ``id``, ``statement`` (with the paper's figures and our exact criterion),
    ``holds`` (True, False, or None where the rows needed were not run), ``evidence`` and
    ``verdict`` (the `mjcsd.report.verdicts.Verdict`).  Escape rates are decided by the rate rule
    (the paper's % in the Wilson 95 % interval of ours), the AC1 rises by the trend rule.
    """
    d_rows = [(f"d={d:g}", _row(table, DESTABILIZE, DESTABILIZE_CART_MASS, d)) for d in DESTABILIZE_AMPLIFIERS]
    out = []
    wilson = "the paper's escape % lies in the Wilson 95 % interval of ours"
    trend = "Spearman rho > 0, one-sided p < 0.05, of the stable runs' median AC1"

    def add(ident, statement, verdict: Verdict):
        out.append({"id": ident, "statement": statement, "holds": verdict.holds, "evidence": verdict.evidence,
                    "verdict": verdict})

    add("no_escape_below_d3", f"III-A-3: no run escapes for d <= 2.5 (paper: 0 %; {wilson}, so none of ours)",
        _escape_rates([r for r in d_rows if r[0] != "d=3"], "d <= 2.5", paper_pct=0.0))
    add("d3_escapes", f"III-A-3: at d = 3 most runs escape (paper: 98 %, after 4.42 s on average; {wilson})",
        _escape_rates([r for r in d_rows if r[0] == "d=3"], "d = 3"))
    add("ac1_rises_with_d", f"III-A-3: AC1 rises with d over the rows where most runs stayed up ({trend} against "
        "d; paper: 0.73, 0.74, 0.79, 0.83 for d = 0.5, 1, 2, 2.5)", ac1_trend(table, runs, d_trend_rows(), "d"))
    low, high = _row(table, DESTABILIZE, DESTABILIZE_CART_MASS, 0.5), _row(table, DESTABILIZE, DESTABILIZE_CART_MASS, 2.0)
    mae = ("III-A-3: MAE in theta hides the approach: it changes by < 50 % from d = 0.5 to 2 "
           "(paper: 2.90e-3 -> 2.81e-3)")
    if low is None or high is None or not (math.isfinite(low["mae_theta_rad"]) and math.isfinite(high["mae_theta_rad"])):
        add("mae_flat", mae, verdicts.undecided("d = 0.5 or d = 2 not run"))
    else:
        ratio = high["mae_theta_rad"] / low["mae_theta_rad"]
        add("mae_flat", mae, Verdict(bool(0.5 < ratio < 1.5),
                                     f"{low['mae_theta_rad']:.2e} -> {high['mae_theta_rad']:.2e} (x{ratio:.2f})",
                                     float(ratio)))
    add("light_cart_escapes", f"III-A-4: at M = 0.1 kg the runs escape, with and without the actuator (paper: "
        f"100 %, after 0.59 s and 0.77 s; {wilson}, so all of ours)",
        _escape_rates([("no actuator", _row(table, MASS, 0.1, MASS_AMPLIFIER, actuator=False)),
                       ("actuator", _row(table, MASS, 0.1, MASS_AMPLIFIER))], "M = 0.1"))
    add("heavy_cart_holds", f"III-A-4: no run escapes for M >= 1 kg (paper: 0 %; {wilson}, so none of ours)",
        _escape_rates([(f"M={m:g}", _row(table, MASS, m, MASS_AMPLIFIER)) for m in (1.0, 2.0, 3.0)], "M >= 1",
                      paper_pct=0.0))
    add("ac1_rises_as_cart_lightens", f"III-A-4: AC1 rises as M falls over the rows where most runs stayed up "
        f"({trend} against -M; paper: 0.70, 0.71, 0.75, 0.79 for M = 3, 2, 1, 0.2 kg)",
        ac1_trend(table, runs, mass_trend_rows(), "M"))
    add("noise_free_light_cart_holds", "III-A-4: without noise, M = 0.1 kg is stabilised from every initial "
        f"state tried (paper's figure 3, right; no noise-free run escapes: {wilson} at 0 %)",
        _escape_rates([(r["condition"], r) for _, r in table[~table["noise"].astype(bool)].iterrows()],
                      "noise-free", paper_pct=0.0))
    return out


def conclusions_markdown(results_by_variant: Mapping[str, list[dict[str, Any]]]) -> str:
    """One table: the paper's conclusions (rows) under each variant (columns)."""
    labels = list(results_by_variant)
    lines = ["## Which of the paper's Section III-A conclusions hold under which choice", "",
             "| conclusion | " + " | ".join(labels) + " |", "|---|" + "---|" * len(labels)]
    first = results_by_variant[labels[0]]
    for index, entry in enumerate(first):
        cells = []
        for label in labels:
            item = results_by_variant[label][index]
            verdict = {True: "**yes**", False: "no", None: "n/a"}[item["holds"]]
            cells.append(f"{verdict} ({item['evidence']})")
        lines.append(f"| {entry['statement']} | " + " | ".join(cells) + " |")
    lines += ["", "Variants: `paper` = shifted initial guess, no measurement delay, Q/P in the paper's state "
              "order, Pearson AC1; each other column changes the choices it names.  `estimator=acf` "
              "recomputes AC1 from the `paper` runs (no new simulations)."]
    return "\n".join(lines) + "\n"
