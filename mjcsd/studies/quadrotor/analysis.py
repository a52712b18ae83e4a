"""The LOE sweep's tables and Markdown: one row per condition (`loe_table`), the paper's
statements beside this simulator's (`paper_findings`, as data; `paper_comparison`,
`omega_max_findings` and `omega_max_comparison`), decided by `mjcsd.report.verdicts`."""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Sequence

import numpy as np
import pandas as pd

from mjcsd.episode import DIVERGED
from mjcsd.report import finite_median, format_number, markdown_table, verdicts
from mjcsd.report.stats import spearman_increasing
from mjcsd.report.verdicts import Verdict
from mjcsd.studies.quadrotor.config import (AC1_SIGNALS, AC1_WINDOW, DETREND_WINDOW, LOSS_OF_CONTROL, ROTOR_INDICATOR,
                                            TRACKED, rotor_speed_reading)
from mjcsd.parameters.quadrotor import QuadrotorParameters

def flight_outcomes(group: pd.DataFrame) -> tuple[pd.Series, pd.Series, pd.Series, dict[str, Any]]:
    """The runs of one condition by outcome: masks (diverged, lost control, tracked) and the counts
    every quadrotor table reports, ``n_runs``, ``n_diverged``, ``n_loc`` and ``loc_pct`` (the share of
    the runs that did not diverge, the paper's N, that lost control; NaN when every run diverged)."""
    diverged = group["outcome"] == DIVERGED
    lost = group["outcome"] == LOSS_OF_CONTROL
    tracked = group["outcome"] == TRACKED
    completed = int((~diverged).sum())
    counts = {"n_runs": len(group), "n_diverged": int(diverged.sum()), "n_loc": int(lost.sum()),
              "loc_pct": 100.0 * lost.sum() / completed if completed else math.nan}
    return diverged, lost, tracked, counts


def loe_table(runs: pd.DataFrame, keys: Sequence[str] = ("trajectory", "lambda")) -> pd.DataFrame:
    """One row per condition: counts, loss-of-control rate and median AC1 (module docstring).

    ``loc_pct`` is the share of the runs that did not diverge (the paper's N) that lost
    control; ``median_ac1`` is the damaged rotor's over the runs that kept control.  Runs whose
    code raised (sweep outcome "error") are counted in ``n_errors`` and left out of the rest.
    """
    rows = []
    errors = runs.groupby(list(keys), sort=False)["outcome"].apply(lambda o: int((o == "error").sum()))
    runs = runs[runs["outcome"] != "error"]
    for values, group in runs.groupby(list(keys), sort=False):
        values = values if isinstance(values, tuple) else (values,)
        row: dict[str, Any] = dict(zip(keys, values))
        lam = float(row.get("lambda", group["lambda"].iloc[0]))
        rotor = int(group["rotor"].iloc[0])
        diverged, lost, tracked, counts = flight_outcomes(group)
        row["loe_pct"] = round(100.0 * (1.0 - lam), 6)
        row.update(counts)
        row.update({
            "median_ac1": finite_median(group.loc[tracked, f"median_ac1_rotor{rotor}"]),
            "median_ac1_with_loc": finite_median(group.loc[~diverged, f"median_ac1_rotor{rotor}"]),
        })
        for j in (1, 2, 3, 4):
            row[f"median_ac1_rotor{j}"] = finite_median(group.loc[tracked, f"median_ac1_rotor{j}"])
        row["mean_loc_time_s"] = float(group.loc[lost, "loc_time_s"].mean()) if lost.any() else math.nan
        row["median_rms_position_error_m"] = finite_median(group.loc[tracked, "rms_position_error_m"])
        row["median_max_yaw_rate_rad_s"] = finite_median(group.loc[~diverged, "max_yaw_rate_rad_s"])
        if "damaged_rotor_saturated_fraction" in group:
            row["median_damaged_rotor_saturated_pct"] = 100.0 * finite_median(
                group.loc[~diverged, "damaged_rotor_saturated_fraction"])
        row["n_errors"] = int(errors.get(values if len(values) > 1 else values[0], 0))
        row.update({"rotor": rotor, "omega_max": group["omega_max"].iloc[0],
                    "allocation": group["allocation"].iloc[0], "duration_s": group["duration_s"].iloc[0],
                    "esc_telemetry": _telemetry(group)})
        rows.append(row)
    table = pd.DataFrame(rows)
    lead = ["trajectory", "lambda", "loe_pct", "n_runs", "n_diverged", "loc_pct", "median_ac1"]
    return table[lead + [c for c in table.columns if c not in lead]]


def _telemetry(group: pd.DataFrame) -> bool | None:
    """The runs' rotor-speed measurement: True through the ESC telemetry model, False exact
    (Section III-B-2), None where the runs do not say or disagree."""
    if "esc_telemetry" not in group:
        return None
    values = {bool(v) for v in group["esc_telemetry"] if v is not None and v == v}
    return values.pop() if len(values) == 1 else None


def hover_ac1_trend(runs: pd.DataFrame, rotor: int | None = None) -> dict[str, Any]:
    """Does hover AC1 rise with LOE?  Spearman's rank correlation between LOE and each tracked
    hover run's median AC1 of `rotor` (default: the damaged one) and its one-sided p-value for a
    rise (`mjcsd.report.stats.spearman_increasing`: exact below 9 runs); runs are independent, so
    its p-value holds.  ``{"rho", "p_value", "n"}``."""
    hover = runs[(runs["trajectory"] == "hover") & (runs["outcome"] == TRACKED)]
    if hover.empty:
        return {"rho": math.nan, "p_value": math.nan, "n": 0}
    rotor = int(hover["rotor"].iloc[0]) if rotor is None else rotor
    return spearman_increasing(1.0 - hover["lambda"].to_numpy(float), hover[f"median_ac1_rotor{rotor}"].to_numpy(float))


# ---------------------------------------------------------------------------------------------
# The paper's Section III-B-4 statements, decided by `mjcsd.report.verdicts`' rules

SATURATION_NOTE_PCT = 10.0  # the hover AC1 verdict names LOEs where the damaged rotor is pinned this long
LOC_STATEMENTS = (  # (id, the paper's words, trajectory, lambda, the paper's LOC %)
    ("lemniscate LOC at 80 % LOE", "The lemniscate loses control in every run at 80 % LOE", "lemniscate", 0.2, 100.0),
    ("lemniscate LOC at 90 % LOE", "The lemniscate loses control in every run at 90 % LOE", "lemniscate", 0.1, 100.0),
    ("spiral LOC at 90 % LOE", "The spiral loses control in every run at 90 % LOE", "spiral", 0.1, 100.0),
)


def _rows_of(table: pd.DataFrame, trajectory: str, lam: float | None = None) -> pd.DataFrame:
    rows = table[table["trajectory"] == trajectory]
    if lam is not None:
        rows = rows[np.isclose(rows["lambda"].astype(float), lam)]
    return rows.sort_values("lambda", ascending=False)


def loc_count(row) -> tuple[int, int]:
    """(runs that lost control, runs that did not diverge) of a `loe_table` row (``n_loc``, or
    from ``loc_pct`` for a table without it)."""
    flown = int(row["n_runs"]) - int(row["n_diverged"])
    if "n_loc" in row and row["n_loc"] == row["n_loc"]:
        return int(row["n_loc"]), flown
    pct = float(row["loc_pct"])
    return (int(round(pct * flown / 100.0)) if math.isfinite(pct) else 0), flown


def loc_verdict(table: pd.DataFrame, trajectory: str, lam: float, paper_pct: float) -> Verdict:
    """The paper's LOC % of `trajectory` at `lam` against ours (`verdicts.rate_against`)."""
    rows = _rows_of(table, trajectory, lam)
    if rows.empty:
        return verdicts.undecided(f"{trajectory} at {100 * (1 - lam):g} % LOE not run")
    lost, flown = loc_count(rows.iloc[0])
    return verdicts.rate_against(paper_pct, lost, flown, "lost control")


def hover_holds(table: pd.DataFrame) -> Verdict:
    """"At hover the quadrotor maintains stability across all LOE levels": the paper's 0 % LOC
    against ours at every LOE flown (`verdicts.rate_against`; all must hold)."""
    rows = _rows_of(table, "hover")
    if rows.empty:
        return verdicts.undecided("hover not run")
    found = []
    for _, row in rows.iterrows():
        lost, flown = loc_count(row)
        found.append((float(row["loe_pct"]), verdicts.rate_against(0.0, lost, flown, "lost control"), lost, flown))
    counts = ", ".join(f"{loe:g} %: {lost}/{flown}" for loe, _, lost, flown in found)
    verdict = verdicts.all_hold([v for _, v, _, _ in found], f"lost control at LOE {counts}")
    return dataclasses.replace(verdict, details={"per_loe": {loe: v.details for loe, v, _, _ in found}})


def hover_signal(runs: pd.DataFrame, signal: str) -> np.ndarray:
    """Each run's hover AC1 as `signal` reads it: the damaged rotor's median AC1, the largest of
    the four rotors' medians (``max``), or the median of the four (``pooled``)."""
    if signal not in AC1_SIGNALS:
        raise ValueError(f"signal must be one of {AC1_SIGNALS}, got {signal!r}")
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


def hover_saturation(table: pd.DataFrame) -> list[tuple[float, float]]:
    """(LOE %, median % of the flight the damaged rotor is at its limit) of the hover rows where that
    is at least `SATURATION_NOTE_PCT` (`loe_table`'s ``median_damaged_rotor_saturated_pct``)."""
    column = "median_damaged_rotor_saturated_pct"
    rows = _rows_of(table, "hover")
    if column not in rows:
        return []
    return [(float(row["loe_pct"]), float(row[column])) for _, row in rows.iterrows()
            if math.isfinite(float(row[column])) and float(row[column]) >= SATURATION_NOTE_PCT]


def hover_ac1_rises(table: pd.DataFrame, runs: pd.DataFrame, signal: str = "damaged") -> Verdict:
    """"Proximity to instability is apparent at hover through an increase in AC1 alongside LOE":
    `verdicts.trend` of the tracked hover runs' AC1 (as `signal` reads it) against LOE.  The
    evidence names the LOEs at which the damaged rotor sits at its top speed for a tenth of the
    flight or more: there its measured speed is constant most of the time, the windows that stay
    finite straddle its entries to and exits from the limit, and its AC1 reads the saturation."""
    hover = runs[(runs["trajectory"] == "hover") & (runs["outcome"] == TRACKED)]
    if hover.empty:
        return verdicts.undecided("no hover run kept control")
    values = hover_signal(hover, signal)
    loe = 100.0 * (1.0 - hover["lambda"].to_numpy(dtype=float))
    levels = []
    for level in sorted(set(np.round(loe, 6))):
        at = values[np.isclose(loe, level) & np.isfinite(values)]
        if len(at):
            levels.append((f"{level:g} %", float(np.median(at))))
    verdict = verdicts.trend(loe, values, what="LOE", levels=levels)
    evidence = f"{signal} rotor AC1, " + verdict.evidence
    saturated = hover_saturation(table)
    if saturated:
        evidence += ("; the damaged rotor sits at its top speed for " + ", ".join(
            f"{pct:.0f} % of the flight at {loe_pct:g} % LOE" for loe_pct, pct in saturated)
            + " (a pinned rotor's AC1 reads its entries to and exits from the limit)")
    return dataclasses.replace(verdict, evidence=evidence,
                               details={**verdict.details, "signal": signal, "saturated": saturated})


def paper_findings(table: pd.DataFrame, runs: pd.DataFrame | None = None, signal: str = "damaged") -> list[dict[str, Any]]:
    """The paper's Section III-B-4 statements on this sweep, as data: ``{"id", "statement",
    "paper", "verdict"}`` each (the hover AC1 trend only with `runs`)."""
    out = [{"id": "hover holds at every LOE", "statement": "Hover holds at every LOE",
            "paper": "LOC 0 % at every LOE", "verdict": hover_holds(table)}]
    out += [{"id": ident, "statement": words, "paper": f"LOC {pct:g} %", "verdict": loc_verdict(table, trajectory, lam, pct)}
            for ident, words, trajectory, lam, pct in LOC_STATEMENTS]
    if runs is not None:
        out.append({"id": "hover AC1 rises with LOE", "statement": "Hover AC1 rises with LOE",
                    "paper": "rising (figure 6)", "verdict": hover_ac1_rises(table, runs, signal)})
    return out


def _fmt(value, digits: int = 3) -> str:
    return format_number(value, digits, whole_from=1000)


def _agrees(verdict: Verdict) -> str:
    if verdict.holds is None:
        return "not run" if "not run" in verdict.evidence else "n/a"
    return "yes" if verdict.holds else "no"


def paper_comparison(table: pd.DataFrame, runs: pd.DataFrame) -> str:
    """A Markdown report: the paper's statements (Section III-B-4) beside what this sweep got,
    decided by `paper_findings` (the rules of `mjcsd.report.verdicts`)."""
    lines = ["# Quadrotor LOE sweep against the paper (Section III-B-4)", "",
             "A rate holds when the paper's LOC % lies in the Wilson 95 % interval of ours; a rise when "
             "Spearman's rho > 0 with a one-sided p < 0.05 (`mjcsd.report.verdicts`).", ""]
    hover = table[table["trajectory"] == "hover"].sort_values("lambda", ascending=False)
    lines += ["| paper's statement | paper | this simulator | agrees |", "|---|---|---|---|"]
    lines += [f"| {f['statement']} | {f['paper']} | {f['verdict'].evidence} | {_agrees(f['verdict'])} |"
              for f in paper_findings(table, runs)]
    if not hover.empty:
        per_rotor = []
        for j in (1, 2, 3, 4):
            rotor_trend = hover_ac1_trend(runs, rotor=j)
            medians = ", ".join(f"{_fmt(r[f'median_ac1_rotor{j}'])}" for _, r in hover.iterrows())
            per_rotor.append(f"rotor {j}: {medians} (rho {_fmt(rotor_trend['rho'])}, "
                             f"one-sided p = {_fmt(rotor_trend['p_value'], 2)})")
        lines += ["", "Hover median AC1 per rotor, LOE " + ", ".join(f"{v:g}" for v in hover["loe_pct"])
                  + " %: " + "; ".join(per_rotor) + "."]
    first = table.iloc[0] if len(table) else None
    if first is not None:
        lines += ["", f"Conditions: damaged rotor {first['rotor']}, top rotor speed {first['omega_max']:g} rad/s, "
                      f"allocation {first['allocation']}, {first['duration_s']:g} s flights, "
                      f"{rotor_speed_reading(first.get('esc_telemetry'))}, "
                      f"D = {DETREND_WINDOW}, W = {AC1_WINDOW} ({ROTOR_INDICATOR.estimator} AC1). "
                      "LOC % is over the runs that did not diverge; median AC1 over the runs that kept control."]
    columns = ["trajectory", "lambda", "loe_pct", "n_runs", "n_diverged", "loc_pct", "median_ac1",
               "mean_loc_time_s", "median_max_yaw_rate_rad_s"]
    if "median_damaged_rotor_saturated_pct" in table:
        columns.append("median_damaged_rotor_saturated_pct")
    lines += ["", "## All conditions", "", markdown_table(table, columns), ""]
    return "\n".join(lines)


def omega_max_findings(study_table: pd.DataFrame) -> list[dict[str, Any]]:
    """Per top rotor speed, the paper's four loss-of-control statements (`paper_findings`) over
    the lambdas the study flew, as data: ``{"omega_max", "thrust_to_weight", "findings",
    "all_four"}`` (``all_four`` a `Verdict` joining the four)."""
    hover_speed = QuadrotorParameters().hover_rotor_speed()
    out = []
    for omega_max, rows in study_table.groupby("omega_max"):
        findings = paper_findings(rows)
        out.append({"omega_max": float(omega_max), "thrust_to_weight": (float(omega_max) / hover_speed) ** 2,
                    "findings": findings,
                    "all_four": verdicts.all_hold([f["verdict"] for f in findings], f"{omega_max:g} rad/s")})
    return out


def omega_max_comparison(study_table: pd.DataFrame) -> str:
    """A Markdown table: for each top rotor speed, which of the paper's loss-of-control
    statements hold (`omega_max_findings`: over the lambdas the study flew; "not run" where it
    flew no such case)."""
    def cell(verdict: Verdict) -> str:
        return {True: "yes", False: "no", None: "not run"}[verdict.holds]

    lines = ["# Loss of control against the top rotor speed", "",
             "Does each statement of the paper (Section III-B-4) hold at this rotor limit?  "
             "(hover: over every LOE the study flew; a statement holds when the paper's LOC % lies in the "
             "Wilson 95 % interval of ours.)", "",
             "| omega_max [rad/s] | T/W | hover holds | lemniscate LOC 100 % at 80 % LOE | "
             "lemniscate LOC 100 % at 90 % LOE | spiral LOC 100 % at 90 % LOE | all four |",
             "|---|---|---|---|---|---|---|"]
    for entry in omega_max_findings(study_table):
        lines.append(f"| {entry['omega_max']:g} | {entry['thrust_to_weight']:.2f} | "
                     + " | ".join(cell(f["verdict"]) for f in entry["findings"]) + f" | {cell(entry['all_four'])} |")
    columns = ["trajectory", "lambda", "loe_pct", "omega_max", "n_runs", "n_diverged", "loc_pct",
               "mean_loc_time_s", "median_max_yaw_rate_rad_s"]
    readings = {rotor_speed_reading(v) for v in study_table.get("esc_telemetry", pd.Series([None]))}
    lines += ["", "Measurement: " + "; ".join(sorted(readings)) + "."]
    return "\n".join(lines + ["", "## All conditions", "", markdown_table(study_table, columns), ""])
