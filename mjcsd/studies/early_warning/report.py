"""The early-warning study's report: the Markdown of its tables (`report`), the one-sentence answer
per system (`summary_lines`), whether the healthy data resolve the false-alarm target
(`resolution_lines`), and the scores' labels (`score_label`).  The numbers come from
`mjcsd.studies.early_warning.analysis`."""

from __future__ import annotations

from typing import Any, Mapping

import pandas as pd

from mjcsd.report import format_number, markdown_table
from mjcsd.report.stats import poisson_rate_interval
from mjcsd.studies.early_warning.analysis import K_SWEEP_COLUMNS
from mjcsd.studies.early_warning.config import RESOLVING_EVENTS

SCORE_LABELS = {
    "ac1_max": "AC1, max over channels", "ac1_ch1": "AC1, channel 1", "ac1_ch2": "AC1, channel 2",
    "ac1_ch3": "AC1, channel 3", "ac1_ch4": "AC1, channel 4",
    "variance_max": "variance (max)", "variance_damaged": "variance (damaged)",
    "std_max": "std (max)", "std_damaged": "std (damaged)",
    "skewness_max": "abs. skewness (max)", "skewness_damaged": "abs. skewness (damaged)",
    "kurtosis_max": "kurtosis (max)", "kurtosis_damaged": "kurtosis (damaged)",
    "lowfreq_max": "low-frequency power fraction (max)", "lowfreq_damaged": "low-frequency power fraction (damaged)",
    "tau_max": "Kendall tau of AC1 (max)", "tau_damaged": "Kendall tau of AC1 (damaged)",
    "saturation": "saturated fraction", "error": "tracking error",
}


def score_label(score: str, system: str) -> str:
    label = SCORE_LABELS.get(score, score)
    if system == "quadrotor":
        label = label.replace("channel 3", "rotor 3 (damaged)").replace("channel", "rotor")
        label = label.replace("tracking error", "position error")
    elif system == "cartpole":  # one channel, u_act: max over channels is that channel
        label = label.replace("AC1, max over channels", "AC1 of u").replace("AC1, channel 1", "AC1 of u")
        label = label.replace(" (max)", "").replace("tracking error", "pole angle (abs.)")
    return label


REPORT_COLUMNS = ("score", "threshold", "n_loss", "detected_pct", "useful_pct", "lead_median_s", "lead_q25_s",
                  "lead_q75_s", "lead_minus_saturation_median_s", "lead_minus_error_median_s",
                  "false_alarms_per_hour", "false_alarms_per_hour_low", "false_alarms_per_hour_high",
                  "healthy_alarm_pct", "alarm_kept_control_pct", "auc", "auc_useful", "auc_loss_vs_kept")
FALSE_ALARM_COLUMNS = ("score", "threshold", "n_healthy", "healthy_hours", "false_alarm_onsets",
                       "false_alarms_per_hour", "false_alarms_per_hour_low", "false_alarms_per_hour_high",
                       "false_alarm_verdict", "healthy_alarm_pct")


def false_alarm_text(row: Mapping[str, Any]) -> str:
    """"r false alarms per hour (95 % interval low-high; n onsets in H h of healthy runs)"."""
    return (f"{format_number(row['false_alarms_per_hour'])} false alarms per hour (95 % interval "
            f"{format_number(row['false_alarms_per_hour_low'])}-{format_number(row['false_alarms_per_hour_high'])}; "
            f"{int(row['false_alarm_onsets'])} onsets in {format_number(row['healthy_hours'])} h of healthy "
            f"evaluation runs)")


def resolution_lines(table: pd.DataFrame, calibration: pd.DataFrame | None, system: str, target: float) -> list[str]:
    """Whether the system's healthy data resolve the false-alarm target (calibration and evaluation)."""
    lines = []
    if calibration is not None and not calibration.empty:
        rows = calibration[(calibration["system"] == system) & (calibration["score"] == "ac1_max")]
        if not rows.empty:
            row = rows.iloc[0]
            text = (f"Calibration: {int(row['calibration_runs'])} healthy runs, "
                    f"{format_number(row['healthy_hours'])} h; "
                    f"the target of {format_number(target)} per hour allows {int(row['allowed_onsets'])} onsets "
                    f"there.")
            if not bool(row["target_resolved"]):
                text += (f" **These data cannot resolve the target**: fewer than {RESOLVING_EVENTS:g} / target = "
                         f"{format_number(RESOLVING_EVENTS / target)} h, so the thresholds sit at the top of the "
                         f"healthy runs' excursions and the rate they give on new runs is not pinned to the target.")
            lines.append(text)
    pooled = table[(table["system"] == system) & (table["task"] == "all") & (table["fault"] == "all")]
    if not pooled.empty:
        row = pooled.iloc[0]
        bound = poisson_rate_interval(0, row["healthy_hours"])[1]
        text = (f"Evaluation: {int(row['n_healthy'])} healthy runs, {format_number(row['healthy_hours'])} h; "
                f"zero onsets there would bound the rate at {format_number(bound)} per hour (95 %).")
        if not bool(row["healthy_resolves_target"]):
            text += (f" **These data cannot resolve the target** (fewer than "
                     f"{format_number(RESOLVING_EVENTS / target)} h): read the intervals, not the rates.")
        lines.append(text)
    return lines


def summary_lines(table: pd.DataFrame, calibration: pd.DataFrame | None = None) -> list[str]:
    """One sentence per system with the numbers of the answer: the channel-max AC1's detection,
    lead, false alarms and AUCs beside the best baseline's and the controller's own error."""
    lines = []
    for system in table["system"].unique() if not table.empty else []:
        pooled = table[(table["system"] == system) & (table["task"] == "all") & (table["fault"] == "all")]
        if pooled.empty or "ac1_max" not in set(pooled["score"]):
            continue
        by_score = pooled.set_index("score")

        def describe(score: str) -> str:
            row = by_score.loc[score]
            return (f"{score_label(score, system)}: {format_number(row['detected_pct'])} % of {int(row['n_loss'])} "
                    f"losses warned ({format_number(row['useful_pct'])} % with the useful lead), median lead "
                    f"{format_number(row['lead_median_s'])} s (IQR {format_number(row['lead_q25_s'])}-"
                    f"{format_number(row['lead_q75_s'])}), {false_alarm_text(row)}, AUC {format_number(row['auc'])} "
                    f"(loss against survived "
                    f"damage {format_number(row['auc_loss_vs_kept'])})")

        others = pooled[~pooled["score"].str.startswith("ac1_")].sort_values(["auc", "useful_pct"], ascending=False)
        text = f"- **{system}** - " + describe("ac1_max")
        if not others.empty:
            text += "; best other score by AUC, " + describe(str(others.iloc[0]["score"]))
        if "error" in by_score.index and (others.empty or others.iloc[0]["score"] != "error"):
            text += "; " + describe("error")
        if calibration is not None and not calibration.empty:
            rows = calibration[(calibration["system"] == system) & (calibration["score"] == "ac1_max")]
            if not rows.empty:
                row = rows.iloc[0]
                text += (f". Thresholds from {int(row['calibration_runs'])} healthy runs, "
                         f"{format_number(row['healthy_hours'])} h (resolution "
                         f"{format_number(row['resolution_per_hour'])} per hour)")
        lines.append(text + ".")
    return lines


def report(table: pd.DataFrame, safe: pd.DataFrame, *, settings: Mapping[str, Any],
           calibration: pd.DataFrame | None = None, k_table: pd.DataFrame | None = None,
           target: float | None = None) -> str:
    """The study's Markdown: the settings, the answer in numbers, per system the false alarms on
    healthy runs with their exact intervals and whether the data resolve the target (`target`
    [1/h]), the pooled skill of every score, the per-task rows of the paper's indicator, the
    sweep over k (`k_table`, `k_sweep`), and the safe-mode comparison."""
    lines = ["# Early-warning skill of AC1", ""]
    lines.append("Settings: " + "; ".join(f"{name} {value}" for name, value in settings.items()) + ".")
    lines.append("")
    lines.append("Detection: the alarm first sounds at or after the fault's start and at or before the loss of "
                 "control; lead = t_loss - t_alarm; useful: lead >= the minimum lead. False alarms per hour: alarm "
                 "onsets on healthy evaluation runs (seeds disjoint from the calibration runs that set the "
                 "threshold). AUC: flight-level ROC of each run's largest k-run minimum of the score (loss runs "
                 "before the loss, or before the loss minus the minimum lead for auc_useful, against healthy runs).")
    if table.empty:
        lines += ["", "No faulty runs were evaluated."]
    else:
        lines += ["", "## The answer in numbers", "", *summary_lines(table, calibration)]
    for system in table["system"].unique() if not table.empty else []:
        rows = table[(table["system"] == system) & (table["task"] == "all") & (table["fault"] == "all")].copy()
        if system == "cartpole":
            rows = rows[rows["score"] != "ac1_ch1"]  # the one channel: the same as ac1_max
        rows = rows.sort_values("auc", ascending=False)
        rows["score"] = [score_label(s, system) for s in rows["score"]]
        lines += ["", f"## {system}: false alarms on healthy evaluation runs (exact Poisson 95 % intervals)", ""]
        if target is not None:
            lines += [*resolution_lines(table, calibration, system, target), ""]
        lines += [markdown_table(rows, list(FALSE_ALARM_COLUMNS))]
        lines += ["", f"## {system}: every faulty run, each score at its calibrated threshold", "",
                  markdown_table(rows, list(REPORT_COLUMNS))]
        watched = ["ac1_max", "ac1_ch3"] if system == "quadrotor" else ["ac1_max"]
        ac1 = table[(table["system"] == system) & (table["score"].isin(watched))
                    & (table["task"] != "all")].copy()
        if not ac1.empty:
            ac1["score"] = [score_label(s, system) for s in ac1["score"]]
            lines += ["", f"### {system}: the paper's indicator per task, fault and level", "",
                      markdown_table(ac1, ["task", "fault", "fault_level", *REPORT_COLUMNS])]
    if k_table is not None and not k_table.empty:
        lines += ["", "## The alarm's k: detection, lead and false alarms at each k", "",
                  "Each k (samples in a row above the threshold) has its own threshold, calibrated on the same "
                  "healthy runs for the same target; the in-loop monitor of the safe-mode runs keeps the main k. "
                  "Rows pool the tasks and fault levels of each fault."]
        for system in k_table["system"].unique():
            for fault in k_table[k_table["system"] == system]["fault"].unique():
                rows = k_table[(k_table["system"] == system) & (k_table["task"] == "all")
                               & (k_table["fault"] == fault)].copy()
                if rows.empty:
                    continue
                rows = rows.sort_values(["score", "consecutive"])
                rows["score"] = [score_label(s, system) for s in rows["score"]]
                lines += ["", f"### {system}, fault {fault}", "", markdown_table(rows, list(K_SWEEP_COLUMNS))]
    if not safe.empty:
        lines += ["", "## Safe mode: loss of control with and without it (ramping fault, in-loop monitor)", "",
                  markdown_table(safe, ["system", "task", "fault", "fault_level", "safe_mode", "action", "n_runs",
                                        "n_loss", "loss_pct", "loss_pct_low", "loss_pct_high", "alarm_pct",
                                        "alarm_after_fault_median_s", "alarm_mismatch_offline"])]
    return "\n".join(lines) + "\n"
