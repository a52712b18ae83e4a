"""The vibration study's table (one row per condition) and its Markdown summary."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

from mjcsd.report import finite_median, format_number, markdown_table
from mjcsd.studies.quadrotor.analysis import flight_outcomes
from mjcsd.studies.quadrotor.config import AC1_WINDOW, DETREND_WINDOW, ROTOR_INDICATOR, rotor_speed_reading
from mjcsd.studies.vibration.config import VIBRATION_BAND_HZ, diagonal_rotor
from mjcsd.systems.quadrotor import BladeImbalance
from mjcsd.parameters.quadrotor import CONTROL_RATE_HZ

CONDITION_KEYS = ("study_trajectory", "gyro_filter", "loe_pct", "imbalance_scale")


def vibration_table(runs: pd.DataFrame) -> pd.DataFrame:
    """One row per condition: counts, loss of control, median AC1 per rotor, tracking, yaw rate,
    rotor-speed spread and aliased body-rate RMS (medians over the runs that kept control, yaw
    rate over those that did not diverge); runs whose code raised are counted in ``n_errors``."""
    rows = []
    errors = runs[runs["outcome"] == "error"]
    runs = runs[runs["outcome"] != "error"]
    for values, group in runs.groupby(list(CONDITION_KEYS), sort=False):
        row: dict[str, Any] = dict(zip(CONDITION_KEYS, values))
        row["trajectory"] = row.pop("study_trajectory")
        rotor = int(group["rotor"].iloc[0])
        diverged, lost, tracked, counts = flight_outcomes(group)
        row.update(counts)
        row["median_ac1_damaged"] = finite_median(group.loc[tracked, f"median_ac1_rotor{rotor}"])
        per_run = group.loc[tracked, f"median_ac1_rotor{rotor}"].to_numpy(float)
        per_run = per_run[np.isfinite(per_run)]
        row["min_ac1_damaged"] = float(per_run.min()) if len(per_run) else math.nan
        row["max_ac1_damaged"] = float(per_run.max()) if len(per_run) else math.nan
        for j in (1, 2, 3, 4):
            row[f"median_ac1_rotor{j}"] = finite_median(group.loc[tracked, f"median_ac1_rotor{j}"])
        row["median_rms_position_error_m"] = finite_median(group.loc[tracked, "rms_position_error_m"])
        row["median_max_yaw_rate_rad_s"] = finite_median(group.loc[~diverged, "max_yaw_rate_rad_s"])
        row["median_rotor_speed_std_damaged"] = finite_median(group.loc[tracked, f"rotor_speed_std_rotor{rotor}"])
        row["median_rotor_speed_rms_above_band_damaged"] = finite_median(
            group.loc[tracked, f"rotor_speed_rms_above_band_rotor{rotor}"])
        row["median_body_rate_rms_above_band"] = finite_median(group.loc[tracked, "body_rate_rms_above_band"])
        row["mean_loc_time_s"] = float(group.loc[lost, "loc_time_s"].mean()) if lost.any() else math.nan
        matching = errors
        for key, value in zip(CONDITION_KEYS, values):
            if key in matching:
                matching = matching[matching[key] == value]
        row["n_errors"] = len(matching)
        for name in ("rotor", "imbalance_kg_m", "imbalance_force_at_hover_n", "aliased_frequency_at_hover_hz",
                     "aliased_line_ac1_at_hover", "gyro_cutoff_hz", "physics_rate_hz", "duration_s"):
            row[name] = group[name].iloc[0]
        row["esc_telemetry"] = group["esc_telemetry"].iloc[0] if "esc_telemetry" in group else None
        rows.append(row)
    lead = ["trajectory", "gyro_filter", "loe_pct", "imbalance_scale", "n_runs", "n_diverged", "loc_pct",
            "median_ac1_damaged"]
    table = pd.DataFrame(rows)
    return table[lead + [c for c in table.columns if c not in lead]]


def _baseline(rows: pd.DataFrame) -> pd.Series | None:
    zero = rows[rows["imbalance_scale"] == 0]
    return None if zero.empty else zero.iloc[0]


def _answers_per_condition(table: pd.DataFrame) -> tuple[list[str], dict[tuple[str, bool], list[float]], list[bool]]:
    """One line per trajectory and filter setting: the damaged rotor's median AC1 and the LOC rate
    per LOE without vibration and at each imbalance scale; with the AC1 changes and, per shaken
    condition, whether its per-run AC1s lie apart from the unshaken ones."""
    answers: list[str] = []
    deltas: dict[tuple[str, bool], list[float]] = {}
    separations: list[bool] = []
    for (trajectory, filtered), rows in table.groupby(["trajectory", "gyro_filter"], sort=False):
        label = f"**{trajectory}, gyro filter {'on' if filtered else 'off'}**"
        parts = []
        for loe, by_loe in rows.groupby("loe_pct", sort=True):
            base = _baseline(by_loe)
            if base is None:
                parts.append(f"LOE {loe:g} %: no scale-0 baseline flown")
                continue
            shaken = by_loe[by_loe["imbalance_scale"] > 0].sort_values("imbalance_scale")
            changes = []
            for _, row in shaken.iterrows():
                delta = row["median_ac1_damaged"] - base["median_ac1_damaged"]
                deltas.setdefault((trajectory, bool(filtered)), []).append(delta)
                # Per-run ranges apart: every shaken run on one side of every unshaken one.
                separated = (row["max_ac1_damaged"] < base["min_ac1_damaged"]
                             or row["min_ac1_damaged"] > base["max_ac1_damaged"])
                separations.append(bool(separated))
                changes.append(f"x{row['imbalance_scale']:g}: {format_number(row['median_ac1_damaged'])} "
                               f"({'+' if delta >= 0 else ''}{format_number(delta, 2)}), LOC {format_number(row['loc_pct'])} %")
            parts.append(f"LOE {loe:g} %: AC1 {format_number(base['median_ac1_damaged'])} and LOC {format_number(base['loc_pct'])} % "
                         f"without vibration; " + "; ".join(changes))
        answers.append(f"- {label}: " + ". ".join(parts) + ".")
    return answers, deltas, separations


def vibration_findings(table: pd.DataFrame, deltas=None, separations=None) -> list[dict[str, Any]]:
    """The study's answers as data, one dict each with its ``text`` (the report's sentence):

    - ``id`` "ac1_direction", per trajectory and filter setting: ``direction`` ("lowers", "raises"
      or "both raises and lowers": the sign of every change of the damaged rotor's median AC1
      from the same LOE without vibration), ``lower`` of ``count`` conditions, ``smallest`` and
      ``largest`` change;
    - ``id`` "separated": in how many shaken conditions the per-run AC1s lie apart from the
      unshaken ones (``separated`` of ``count``);
    - ``id`` "loss_of_control": the conditions whose LOC % vibration changed (``changed``).
    `deltas`, `separations`: `_answers_per_condition`'s, when the caller has them."""
    if deltas is None or separations is None:
        _, deltas, separations = _answers_per_condition(table)
    out: list[dict[str, Any]] = []
    for (trajectory, filtered), values in deltas.items():
        finite = [v for v in values if math.isfinite(v)]
        if not finite:
            continue
        direction = ("lowers" if all(v < 0 for v in finite) else "raises" if all(v > 0 for v in finite)
                     else "both raises and lowers")
        lower = sum(v < 0 for v in finite)
        out.append({"id": "ac1_direction", "trajectory": trajectory, "gyro_filter": bool(filtered),
                    "direction": direction, "lower": lower, "count": len(finite), "smallest": min(finite),
                    "largest": max(finite),
                    "text": f"{trajectory}, filter {'on' if filtered else 'off'}: vibration {direction} the damaged "
                            f"rotor's median AC1 ({lower} of {len(finite)} conditions lower; change "
                            f"{format_number(min(finite), 2)} .. {format_number(max(finite), 2)} over the "
                            "LOE x imbalance grid)."})
    if separations:
        out.append({"id": "separated", "separated": sum(separations), "count": len(separations),
                    "text": f"In {sum(separations)} of {len(separations)} shaken conditions the per-run median AC1s "
                            "(columns `min_ac1_damaged`, `max_ac1_damaged`) do not overlap those of the same LOE "
                            "without vibration: every shaken run lies on one side of every unshaken one."})
    changed = []
    for (trajectory, filtered, loe), rows in table.groupby(["trajectory", "gyro_filter", "loe_pct"], sort=False):
        base = _baseline(rows)
        if base is not None and (rows["loc_pct"] != base["loc_pct"]).any():
            changed.append(f"{trajectory} filter {'on' if filtered else 'off'} LOE {loe:g} %")
    out.append({"id": "loss_of_control", "changed": changed,
                "text": "Loss of control at the same LOE: " + (
                    "changed by vibration in " + ", ".join(changed) if changed
                    else "unchanged by vibration in every condition flown") + "."})
    return out


def vibration_report(table: pd.DataFrame) -> str:
    """A Markdown summary: per trajectory and filter setting, how vibration moves the damaged
    rotor's median AC1 and the loss-of-control rate at the same LOE; then the full table."""
    if table.empty:
        return "# Blade-vibration study\n\nNo runs.\n"
    rotor = int(table["rotor"].iloc[0])
    healthy = diagonal_rotor(rotor)
    first = table.iloc[0]
    lines = ["# Blade-vibration study", "",
             (f"Damaged rotor {rotor} (LOE and blade imbalance); healthy reference rotor {healthy} (diagonally "
             f"opposite).  Imbalance scale 1 = m_u r_u {BladeImbalance().imbalance:.2g} kg m (the plant's default: "
             f"20 mg at 35 mm).  Physics at {first['physics_rate_hz']:g} Hz for every flight, control and AC1 at "
             f"{CONTROL_RATE_HZ:g} Hz (D = {DETREND_WINDOW}, W = {AC1_WINDOW}, {ROTOR_INDICATOR.estimator}), "
             f"{first['duration_s']:g} s flights, {rotor_speed_reading(first.get('esc_telemetry'))}.  "
             "Median AC1 is over the runs that kept control; LOC % over those that did not diverge."), ""]
    answers = ["## Answers", ""]
    per_condition, deltas, separations = _answers_per_condition(table)
    answers += per_condition
    answers.append("")
    answers += [f"- {finding['text']}" for finding in vibration_findings(table, deltas, separations)]
    aliased = table["aliased_frequency_at_hover_hz"].astype(float)
    line_ac1 = table["aliased_line_ac1_at_hover"].astype(float)
    answers += ["", ("Why vibration moves AC1: the imbalance force turns at the damaged rotor's frequency "
                "(~176 Hz at hover, higher as LOE makes that rotor spin faster), above the 125 Hz Nyquist rate of "
                f"the 250 Hz loop, so the body rates the controller samples carry it aliased to a line at "
                f"{aliased.min():.0f}-{aliased.max():.0f} Hz (column `aliased_frequency_at_hover_hz`).  INDI feeds "
                "the measured rates back into the rotor commands, so the monitored rotor speeds gain that line "
                "(`median_rotor_speed_rms_above_band_damaged`).  A "
                "sinusoid sampled at f_s has lag-1 autocorrelation cos(2 pi f_a / f_s) whatever its amplitude "
                f"(here {line_ac1.min():.2f} to {line_ac1.max():.2f}, `aliased_line_ac1_at_hover`), and the D = 3 "
                "detrend keeps it, so the indicator becomes a variance-weighted blend of the closed loop's AC1 and "
                "a number set by the rotor speed and the loop rate, not by resilience: more imbalance, more weight "
                "on the line.  This is a finding about indicator design (AC1 on point-sampled signals of a "
                "vibrating craft reads the aliasing), not about stability.  A gyro low-pass before the sample "
                "attenuates the line (a 100 Hz second-order Butterworth passes ~31 % at 176 Hz) and so restores "
                f"part of the AC1.  `median_body_rate_rms_above_band` is the true body-rate RMS above "
                f"{VIBRATION_BAND_HZ:g} Hz (where the line lands)."), ""]
    columns = ["trajectory", "gyro_filter", "loe_pct", "imbalance_scale", "n_runs", "n_diverged", "loc_pct",
               "median_ac1_damaged", "min_ac1_damaged", "max_ac1_damaged", f"median_ac1_rotor{healthy}",
               "median_rms_position_error_m",
               "median_max_yaw_rate_rad_s", "median_rotor_speed_std_damaged", "median_rotor_speed_rms_above_band_damaged",
               "median_body_rate_rms_above_band"]
    lines += answers + ["## All conditions", "", markdown_table(table, columns), ""]
    return "\n".join(lines)
