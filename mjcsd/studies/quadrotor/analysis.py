"""The LOE sweep's tables and Markdown: one row per condition (`loe_table`), the paper's
statements beside this simulator's (`paper_comparison`, `omega_max_comparison`)."""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np
import pandas as pd

from mjcsd.episode import DIVERGED
from mjcsd.report import finite_median, format_number, markdown_table
from mjcsd.studies.quadrotor.config import (AC1_WINDOW, DETREND_WINDOW, LOSS_OF_CONTROL, ROTOR_INDICATOR,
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
    hover run's median AC1 of `rotor` (default: the damaged one); runs are independent, so its
    p-value holds."""
    hover = runs[(runs["trajectory"] == "hover") & (runs["outcome"] == TRACKED)]
    if hover.empty:
        return {"rho": math.nan, "p_value": math.nan, "n": 0}
    rotor = int(hover["rotor"].iloc[0]) if rotor is None else rotor
    ac1 = hover[f"median_ac1_rotor{rotor}"].to_numpy(float)
    loe = 1.0 - hover["lambda"].to_numpy(float)
    finite = np.isfinite(ac1)
    if finite.sum() < 3 or len(np.unique(loe[finite])) < 2 or len(np.unique(ac1[finite])) < 2:
        return {"rho": math.nan, "p_value": math.nan, "n": int(finite.sum())}
    from scipy import stats  # here, not at the top: it alone doubles the scripts' start-up time

    result = stats.spearmanr(loe[finite], ac1[finite])
    return {"rho": float(result.statistic), "p_value": float(result.pvalue), "n": int(finite.sum())}


def _fmt(value, digits: int = 3) -> str:
    return format_number(value, digits, whole_from=1000)


def _loc_at(table: pd.DataFrame, trajectory: str, lam: float) -> float | None:
    rows = table[(table["trajectory"] == trajectory) & np.isclose(table["lambda"], lam)]
    return None if rows.empty else float(rows["loc_pct"].iloc[0])


def paper_comparison(table: pd.DataFrame, runs: pd.DataFrame) -> str:
    """A Markdown report: the paper's statements (Section III-B-4) beside what this sweep got."""
    def verdict(ok: bool | None) -> str:
        return "not run" if ok is None else ("yes" if ok else "no")

    lines = ["# Quadrotor LOE sweep against the paper (Section III-B-4)", ""]
    hover = table[table["trajectory"] == "hover"].sort_values("lambda", ascending=False)
    hover_ok = None if hover.empty else bool((hover["loc_pct"] == 0).all())
    hover_text = ", ".join(f"{r.loe_pct:g} %: {_fmt(r.loc_pct)} %" for r in hover.itertuples()) or "not run"
    rows = [("Hover holds at every LOE", "LOC 0 % at every LOE", f"LOC {hover_text}", verdict(hover_ok))]
    for statement, trajectory, lam in (
            ("The lemniscate loses control in every run at 80 % LOE", "lemniscate", 0.2),
            ("The lemniscate loses control in every run at 90 % LOE", "lemniscate", 0.1),
            ("The spiral loses control in every run at 90 % LOE", "spiral", 0.1)):
        loc = _loc_at(table, trajectory, lam)
        rows.append((statement, "LOC 100 %", f"LOC {_fmt(loc)} %" if loc is not None else "not run",
                     verdict(None if loc is None else loc == 100.0)))
    trend = hover_ac1_trend(runs)
    medians = ", ".join(f"{r.loe_pct:g} %: {_fmt(r.median_ac1)}" for r in hover.itertuples()) or "not run"
    rising = None if not math.isfinite(trend["rho"]) else bool(trend["rho"] > 0 and trend["p_value"] < 0.05)
    rows.append(("Hover AC1 rises with LOE", "rising (figure 6)",
                 f"median AC1 of the damaged rotor {medians}; Spearman rho {_fmt(trend['rho'])} "
                 f"(p = {_fmt(trend['p_value'], 2)}, n = {trend['n']})", verdict(rising)))
    lines += ["| paper's statement | paper | this simulator | agrees |", "|---|---|---|---|"]
    lines += [f"| {a} | {b} | {c} | {d} |" for a, b, c, d in rows]
    if not hover.empty:
        per_rotor = []
        for j in (1, 2, 3, 4):
            rotor_trend = hover_ac1_trend(runs, rotor=j)
            medians = ", ".join(f"{_fmt(r[f'median_ac1_rotor{j}'])}" for _, r in hover.iterrows())
            per_rotor.append(f"rotor {j}: {medians} (rho {_fmt(rotor_trend['rho'])}, "
                             f"p = {_fmt(rotor_trend['p_value'], 2)})")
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


def omega_max_comparison(study_table: pd.DataFrame) -> str:
    """A Markdown table: for each top rotor speed, which of the paper's loss-of-control
    statements hold (over the lambdas the study flew; "not run" where it flew no such case)."""
    def holds(rows: pd.DataFrame, trajectory: str, lam: float | None, value: float) -> str:
        rows = rows[rows["trajectory"] == trajectory]
        if lam is not None:
            rows = rows[np.isclose(rows["lambda"], lam)]
        if rows.empty:
            return "not run"
        return "yes" if bool((rows["loc_pct"] == value).all()) else "no"

    lines = ["# Loss of control against the top rotor speed", "",
             "Does each statement of the paper (Section III-B-4) hold at this rotor limit?  "
             "(hover: over every LOE the study flew.)", "",
             "| omega_max [rad/s] | T/W | hover holds | lemniscate LOC 100 % at 80 % LOE | "
             "lemniscate LOC 100 % at 90 % LOE | spiral LOC 100 % at 90 % LOE | all four |",
             "|---|---|---|---|---|---|---|"]
    hover_speed = QuadrotorParameters().hover_rotor_speed()
    for omega_max, rows in study_table.groupby("omega_max"):
        verdicts = [holds(rows, "hover", None, 0.0), holds(rows, "lemniscate", 0.2, 100.0),
                    holds(rows, "lemniscate", 0.1, 100.0), holds(rows, "spiral", 0.1, 100.0)]
        every = "yes" if all(v == "yes" for v in verdicts) else ("no" if "no" in verdicts else "not run")
        lines.append(f"| {omega_max:g} | {(omega_max / hover_speed) ** 2:.2f} | " + " | ".join(verdicts)
                     + f" | {every} |")
    columns = ["trajectory", "lambda", "loe_pct", "omega_max", "n_runs", "n_diverged", "loc_pct",
               "mean_loc_time_s", "median_max_yaw_rate_rad_s"]
    readings = {rotor_speed_reading(v) for v in study_table.get("esc_telemetry", pd.Series([None]))}
    lines += ["", "Measurement: " + "; ".join(sorted(readings)) + "."]
    return "\n".join(lines + ["", "## All conditions", "", markdown_table(study_table, columns), ""])
