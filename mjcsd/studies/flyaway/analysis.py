"""The flyaway study's table, verdicts and report.

`cell_table(runs)`: one row per variant x task x LOE: run counts, loss of control and flyaways
with Wilson 95 % intervals, the largest climb, the damaged rotor's median AC1 (500 Hz, the
blackbox's speed, D 6 / W 48, over the flights that kept control), the accelerometer's clipping
and z bias, the estimate's error, and, where flyaways happened, the AC1 lead time.

The lead time: per variant and task, the alarm threshold is calibrated on that variant's healthy
flights (0 % LOE) as the lowest of `AC1_THRESHOLDS` above every healthy flight's largest AC1 (so
no healthy flight of it would have alarmed); a flyaway's lead time is its flyaway time minus the
first crossing of that threshold (negative: the alarm came after).

The findings (`findings`), each decided by `mjcsd.report.verdicts` and returned as data:
- per variant and task, "frequent flyaways at 21.5 %, none at 14.6 %, none healthy" (the paper's
  Section IV): `rate_above` 0 % at the highest LOE and `rate_against` 0 % at the others;
- per variant and task, the paper's AC1 ordering on the damaged craft, 21.5 % above 14.6 % and
  above 0 % (`groups_differ`, one-sided), beside whether 14.6 % and 0 % differ (two-sided; the
  paper reads them as about equal).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

from mjcsd.report import finite_median, format_number, markdown_table
from mjcsd.report.stats import wilson_interval
from mjcsd.report.verdicts import Verdict, all_hold, groups_differ, rate_above, rate_against, undecided
from mjcsd.studies.flyaway.config import AC1_THRESHOLDS, FLYAWAY_CLIMB_M, SWITCHED, VARIANTS
from mjcsd.studies.flyaway.run import threshold_column
from mjcsd.studies.quadrotor.analysis import flight_outcomes
from mjcsd.systems.accelerometer import STANDARD_GRAVITY

CELL_KEYS = ("variant", "task", "loe_pct")


def calibrated_threshold(healthy: pd.DataFrame) -> float:
    """The lowest of `AC1_THRESHOLDS` above every healthy flight's largest AC1 (NaN: none is)."""
    peak = healthy["ac1_max_damaged"].to_numpy(float)
    peak = peak[np.isfinite(peak)]
    if not len(peak):
        return math.nan
    above = [t for t in AC1_THRESHOLDS if t > peak.max()]
    return float(above[0]) if above else math.nan


def lead_times(group: pd.DataFrame, threshold: float) -> np.ndarray:
    """Flyaway time minus the first crossing of `threshold` for the group's flyaways (NaN where
    the AC1 never crossed it)."""
    flew = group[np.isfinite(group["flyaway_time_s"].to_numpy(float))]
    if flew.empty or not math.isfinite(threshold):
        return np.full(len(flew), np.nan)
    return (flew["flyaway_time_s"] - flew[threshold_column(threshold)]).to_numpy(float)


def cell_table(runs: pd.DataFrame) -> pd.DataFrame:
    """One row per cell (module docstring); runs whose code raised are counted in ``n_errors``."""
    errors = runs[runs["outcome"] == "error"]
    runs = runs[runs["outcome"] != "error"]
    thresholds = {key: calibrated_threshold(group[group["loe_pct"] == 0])
                  for key, group in runs.groupby(["variant", "task"], sort=False)}
    rows = []
    for values, group in runs.groupby(list(CELL_KEYS), sort=False):
        row: dict[str, Any] = dict(zip(CELL_KEYS, values))
        diverged, _, tracked, counts = flight_outcomes(group)
        completed = counts["n_runs"] - counts["n_diverged"]
        flyaways = int(group.loc[~diverged, "flyaway"].astype(bool).sum())
        row.update(counts)
        row["loc_pct_low"], row["loc_pct_high"] = wilson_interval(counts["n_loc"], completed)
        row["n_flyaway"] = flyaways
        row["flyaway_pct"] = 100.0 * flyaways / completed if completed else math.nan
        row["flyaway_pct_low"], row["flyaway_pct_high"] = wilson_interval(flyaways, completed)
        rotor = int(group["rotor"].iloc[0])
        row["ac1_500hz_damaged"] = finite_median(group.loc[tracked, f"ac1_500hz_rotor{rotor}"])
        row["ac1_max_damaged"] = finite_median(group["ac1_max_damaged"])
        for column in ("max_climb_above_reference_m", "acc_clip_pct", "acc_z_bias_m_s2", "estimate_error_max_m",
                       "estimate_error_rms_m", "acc_vibration_xy_rms_g", "acc_vibration_z_rms_g",
                       "rms_position_error_m", "damaged_rotor_saturated_pct"):
            row[f"median_{column}"] = finite_median(group.loc[~diverged, column]) if column in group else math.nan
        row["largest_climb_m"] = float(np.nanmax(group["max_climb_above_reference_m"].to_numpy(float)))
        threshold = thresholds[(values[0], values[1])]
        leads = lead_times(group, threshold)
        row["alarm_threshold"] = threshold
        row["median_lead_s"] = finite_median(leads)
        row["n_flyaway_warned"] = int(np.sum(leads > 0))
        matching = errors
        for key, value in zip(CELL_KEYS, values):
            matching = matching[matching[key] == value] if key in matching else matching
        row["n_errors"] = len(matching)
        rows.append(row)
    return pd.DataFrame(rows)


def _cell(table: pd.DataFrame, variant: str, task: str, loe: float) -> pd.Series | None:
    rows = table[(table["variant"] == variant) & (table["task"] == task) & np.isclose(table["loe_pct"], loe)]
    return None if rows.empty else rows.iloc[0]


def reproduces_flyaways(table: pd.DataFrame, variant: str, task: str) -> Verdict:
    """"Frequent flyaways at the highest LOE, none at the lower ones, none healthy" (module docstring)."""
    losses = sorted(table.loc[(table["variant"] == variant) & (table["task"] == task), "loe_pct"].unique())
    if len(losses) < 2:
        return undecided("fewer than two LOE levels flown")
    parts = []
    for loe in losses:
        row = _cell(table, variant, task, loe)
        completed = int(row["n_runs"] - row["n_diverged"])
        what = f"flew away at {loe:g} %"
        if loe == losses[-1]:
            parts.append(rate_above(0.0, int(row["n_flyaway"]), completed, what))
        else:
            parts.append(rate_against(0.0, int(row["n_flyaway"]), completed, what))
    return all_hold(parts, "; ".join(f"{p.status}: {p.evidence}" for p in parts))


def ac1_ordering(runs: pd.DataFrame, variant: str, task: str) -> dict[str, Verdict]:
    """The paper's AC1 ordering on the damaged craft for one variant and task (module docstring)."""
    group = runs[(runs["variant"] == variant) & (runs["task"] == task) & (runs["outcome"] == "tracked")]
    losses = sorted(group["loe_pct"].unique())
    if len(losses) < 3:
        return {"ordering": undecided("fewer than three LOE levels kept control")}
    rotor = int(group["rotor"].iloc[0])

    def values(loe):
        return group.loc[np.isclose(group["loe_pct"], loe), f"ac1_500hz_rotor{rotor}"].to_numpy(float)

    low, middle, high = (values(loe) for loe in losses[:3])
    above_middle = groups_differ(high, middle, "greater")
    above_healthy = groups_differ(high, low, "greater")
    ordering = all_hold([above_middle, above_healthy],
                        f"{losses[2]:g} % above {losses[1]:g} %: {above_middle.status} ({above_middle.evidence}); "
                        f"above {losses[0]:g} %: {above_healthy.status} ({above_healthy.evidence})")
    return {"ordering": ordering, "middle_vs_healthy": groups_differ(middle, low)}


def findings(table: pd.DataFrame, runs: pd.DataFrame) -> list[dict[str, Any]]:
    """Per variant and task: the two findings of the module docstring, as data."""
    runs = runs[runs["outcome"] != "error"]
    out = []
    for (variant, task), _ in table.groupby(["variant", "task"], sort=False):
        ordering = ac1_ordering(runs, variant, task)
        out.append({"variant": variant, "task": task, "flyaways": reproduces_flyaways(table, variant, task),
                    "ac1_ordering": ordering["ordering"], "ac1_middle_vs_healthy": ordering.get("middle_vs_healthy")})
    return out


def worst_flight(runs: pd.DataFrame) -> pd.Series | None:
    """The flight with the largest climb above its reference (NaN-safe), or None."""
    runs = runs[runs["outcome"] != "error"]
    climbs = runs["max_climb_above_reference_m"].to_numpy(float)
    if not np.isfinite(climbs).any():
        return None
    return runs.iloc[int(np.nanargmax(climbs))]


def _answer_reproduction(found: list[dict[str, Any]], table: pd.DataFrame) -> list[str]:
    reproducing = [f for f in found if f["flyaways"].holds]
    lines = ["## Does any combination reproduce Section IV's flyaways?", ""]
    lines.append("The paper's real craft: frequent flyaways at 21.5 % LOE, none at 14.6 %, none healthy. "
                 "Per variant and task (the rule: at least one flyaway at the highest LOE, a 0 % rate inside the "
                 "Wilson interval at the others; `mjcsd.report.verdicts`):")
    lines.append("")
    lines.append("| variant | task | verdict | evidence |")
    lines.append("|---|---|---|---|")
    for f in found:
        lines.append(f"| {f['variant']} | {f['task']} | {f['flyaways'].status} | {f['flyaways'].evidence} |")
    lines.append("")
    total = int(table["n_flyaway"].sum())
    runs = int((table["n_runs"] - table["n_diverged"]).sum())
    if reproducing:
        names = ", ".join(f"{f['variant']} ({f['task']})" for f in reproducing)
        lines.append(f"**Yes:** {names}.  The ablation below says which path carries it.")
    else:
        lines.append(f"**No.**  {total} of {runs} flights flew away (more than {FLYAWAY_CLIMB_M:g} m above the "
                     "reference); no variant reproduces the pattern.")
    return lines + [""]


def _ablation(table: pd.DataFrame, runs: pd.DataFrame) -> list[str]:
    lines = ["## Which switch matters (each variant against the firmware's chain, at the highest LOE)", ""]
    top = table["loe_pct"].max()
    lines.append("| variant | switched | task | LOC | flyaways | largest climb [m] | median AC1 damaged | "
                 "AC1 vs firmware (Mann-Whitney) | acc clipped [%] | acc z bias [m/s^2] | estimate error [m] |")
    lines.append("|---|---|---|---|---|---|---|---|---|---|---|")
    runs = runs[runs["outcome"] == "tracked"]
    for _, row in table[np.isclose(table["loe_pct"], top)].iterrows():
        rotor_column = [c for c in runs.columns if c.startswith("ac1_500hz_rotor")]
        here = runs[(runs["variant"] == row["variant"]) & (runs["task"] == row["task"]) & np.isclose(runs["loe_pct"], top)]
        base = runs[(runs["variant"] == "firmware") & (runs["task"] == row["task"]) & np.isclose(runs["loe_pct"], top)]
        comparison = "-"
        if row["variant"] != "firmware" and not here.empty and not base.empty and rotor_column:
            rotor = int(here["rotor"].iloc[0])
            verdict = groups_differ(here[f"ac1_500hz_rotor{rotor}"], base[f"ac1_500hz_rotor{rotor}"])
            comparison = f"{verdict.status}: {verdict.evidence}"
        lines.append(f"| {row['variant']} | {SWITCHED.get(row['variant'], 'the firmware chain')} | {row['task']} | "
                     f"{int(row['n_loc'])}/{int(row['n_runs'] - row['n_diverged'])} | {int(row['n_flyaway'])} | "
                     f"{format_number(row['largest_climb_m'])} | {format_number(row['ac1_500hz_damaged'])} | "
                     f"{comparison} | {format_number(row['median_acc_clip_pct'])} | "
                     f"{format_number(row['median_acc_z_bias_m_s2'])} | {format_number(row['median_estimate_error_max_m'])} |")
    return lines + [""]


def _answer_ordering(found: list[dict[str, Any]]) -> list[str]:
    lines = ["## The paper's AC1 ordering on the damaged craft (0 % ~ 14.6 % < 21.5 %)", "",
             "| variant | task | 21.5 % above both | 14.6 % vs 0 % differ |", "|---|---|---|---|"]
    for f in found:
        middle = f["ac1_middle_vs_healthy"]
        lines.append(f"| {f['variant']} | {f['task']} | {f['ac1_ordering'].status}: {f['ac1_ordering'].evidence} | "
                     + (f"{middle.status}: {middle.evidence}" if middle is not None else "n/a") + " |")
    return lines + [""]


def _ac1_levels(table: pd.DataFrame) -> list[str]:
    """What the firmware's paths do to the healthy craft's AC1, against the earlier chain."""
    healthy = table[table["loe_pct"] == 0]
    if healthy.empty or "earlier chain" not in set(healthy["variant"]):
        return []
    lines = ["## What the firmware's paths do to AC1", "",
             "The damaged rotor's median AC1 (500 Hz blackbox `omega`, D 6 / W 48) on the healthy craft, per variant:", "",
             "| variant | " + " | ".join(dict.fromkeys(healthy["task"])) + " |",
             "|---|" + "---|" * len(dict.fromkeys(healthy["task"]))]
    for variant in dict.fromkeys(healthy["variant"]):
        rows = healthy[healthy["variant"] == variant]
        lines.append(f"| {variant} | " + " | ".join(format_number(float(rows.loc[rows['task'] == t, 'ac1_500hz_damaged'].iloc[0]))
                                               if (rows["task"] == t).any() else "n/a"
                                               for t in dict.fromkeys(healthy["task"])) + " |")
    lines.append("")
    lines.append("The shared real logs' `omega` reads 0.89-0.99 (`docs/twin.md`); a variant far below that whitens "
                 "the rotor speed more than the real craft's chain does, which says the twin's loop around that path "
                 "differs from the firmware's (see `docs/real-craft-chain.md`).")
    return lines + [""]


def _answer_lead(table: pd.DataFrame) -> list[str]:
    lines = ["## How early did AC1 warn?", ""]
    flew = table[table["n_flyaway"] > 0]
    if flew.empty:
        lines.append("No flight flew away, so there is no lead time to measure.  The thresholds calibrated on "
                     "each variant's healthy flights (the lowest of "
                     f"{', '.join(f'{t:g}' for t in AC1_THRESHOLDS)} above every healthy flight's largest AC1) "
                     "are in `table.csv` (``alarm_threshold``).")
        return lines + [""]
    lines.append("| variant | task | LOE % | flyaways | threshold | warned before | median lead [s] |")
    lines.append("|---|---|---|---|---|---|---|")
    for _, row in flew.iterrows():
        lines.append(f"| {row['variant']} | {row['task']} | {row['loe_pct']:g} | {int(row['n_flyaway'])} | "
                     f"{format_number(row['alarm_threshold'])} | {int(row['n_flyaway_warned'])} | "
                     f"{format_number(row['median_lead_s'])} |")
    return lines + [""]


def _negative_evidence(table: pd.DataFrame) -> list[str]:
    top = table["loe_pct"].max()
    firmware = table[(table["variant"] == "firmware") & np.isclose(table["loe_pct"], top)]
    lines = ["## The strongest evidence, and the next candidate", ""]
    if firmware.empty:
        return lines + ["The firmware variant was not flown.", ""]
    clip = float(firmware["median_acc_clip_pct"].max())
    bias = float(np.nanmax(np.abs(firmware["median_acc_z_bias_m_s2"].to_numpy(float))))
    error = float(firmware["median_estimate_error_rms_m"].max())
    climb = float(firmware["largest_climb_m"].max())
    xy = float(firmware["median_acc_vibration_xy_rms_g"].max())
    z = float(firmware["median_acc_vibration_z_rms_g"].max())
    lines.append(f"On the firmware's chain at {top:g} % LOE: the accelerometer clipped in {format_number(clip)} % of "
                 f"its logged readings (median), its z reading's mean differed from the true specific force by "
                 f"{format_number(bias)} m/s^2 at most (median per task), the position estimate's RMS distance from "
                 f"the truth was {format_number(error)} m at most (median per task, after the first second), and the "
                 f"largest climb above the reference was {format_number(climb)} m.  The accelerometer shook by "
                 f"{format_number(xy)} g RMS in the rotor plane and {format_number(z)} g along the thrust axis (medians, "
                 "largest task): the path from vibration to position through the accelerometer is in the chain, but "
                 "the twin's rigid airframe puts the cut blade's once-per-revolution loads in the rotor plane, where "
                 "INDI's thrust loop (z only) does not read them and nothing clips, and the estimate is pulled back "
                 "by motion capture.")
    lines.append("")
    bias, amplitude = _needed_amplitude_g()
    lines.append("Next candidate: vibration along the thrust axis at the IMU, which the real logs carry and the "
                 "rigid twin lacks (the healthy logs' 1P line on z; `docs/twin.md`).  A z bias b moves INDI's hover by "
                 f"b / (K_p K_v) (`tests/test_accelerometer_feedback.py`), so a {FLYAWAY_CLIMB_M:g} m climb needs "
                 f"b = {bias:.3g} m/s^2, and clipping at 16 g rectifies that much out of a z sine of "
                 f"{amplitude:.3g} g amplitude at the chip.  A flexible-frame stage identified from the logs' z spectra "
                 "is what would say whether a cut blade reaches that.")
    return lines + [""]


def clipped_sine_bias_g(amplitude_g: float, mean_g: float = 1.0, clip_g: float = 16.0, points: int = 20001) -> float:
    """The mean of a sine of `amplitude_g` about `mean_g` clipped to +-`clip_g`, minus `mean_g` [g]:
    the bias clipping rectifies a vibration into (negative: the reading is pulled down)."""
    theta = np.linspace(0.0, 2.0 * np.pi, points, endpoint=False)
    return float(np.mean(np.clip(mean_g + amplitude_g * np.sin(theta), -clip_g, clip_g)) - mean_g)


def amplitude_for_bias_g(bias_g: float, mean_g: float = 1.0, clip_g: float = 16.0) -> float:
    """The vibration amplitude [g] whose clipping gives a bias of -`bias_g` (bisection on
    `clipped_sine_bias_g`, which falls monotonically once the sine reaches the upper limit)."""
    low, high = clip_g - mean_g, 100.0 * clip_g
    for _ in range(80):
        middle = 0.5 * (low + high)
        if -clipped_sine_bias_g(middle, mean_g, clip_g) < bias_g:
            low = middle
        else:
            high = middle
    return 0.5 * (low + high)


def _needed_amplitude_g() -> tuple[float, float]:
    """The z bias [m/s^2] whose INDI-law hover shift b / (K_p K_v) is the flyaway climb, and the
    amplitude [g] of a z vibration that 16 g clipping rectifies into it (the default INDI gains)."""
    from mjcsd.control.indi import INDIConfig

    config = INDIConfig()
    bias = FLYAWAY_CLIMB_M * config.position_gain * config.velocity_gain
    return bias, amplitude_for_bias_g(bias / STANDARD_GRAVITY)


def report(table: pd.DataFrame, runs: pd.DataFrame, *, seeds: int, duration_s: float) -> str:
    found = findings(table, runs)
    columns = ["variant", "task", "loe_pct", "n_runs", "n_loc", "n_flyaway", "flyaway_pct_low", "flyaway_pct_high",
               "largest_climb_m", "ac1_500hz_damaged", "median_acc_clip_pct", "median_acc_z_bias_m_s2",
               "median_estimate_error_rms_m", "median_acc_vibration_z_rms_g", "alarm_threshold", "median_lead_s"]
    lines = ["# Why does a cut-blade craft fly away? The flyaway study", "",
             f"The real chain on TU Delft's 3-inch airframe, {seeds} flights of {duration_s:g} s per cell, a cut blade "
             "on rotor 3 with every damage term (none at 0 %), each path of the firmware from the vibration to the "
             "position switched one at a time (`mjcsd.studies.flyaway.config`).  Flyaway: more than "
             f"{FLYAWAY_CLIMB_M:g} m above the reference at some point.", ""]
    lines += _answer_reproduction(found, table)
    lines += _ablation(table, runs)
    lines += _answer_ordering(found)
    lines += _ac1_levels(table)
    lines += _answer_lead(table)
    lines += _negative_evidence(table)
    lines += ["## Every cell", "", markdown_table(table, [c for c in columns if c in table]), ""]
    known = [v for v in VARIANTS if v in set(table["variant"])]
    lines += ["Variants flown: " + ", ".join(known) + ".", ""]
    return "\n".join(lines)
