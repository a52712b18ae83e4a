"""Figures of the early-warning study (`mjcsd.studies.early_warning`): ROC curves of every score,
the lead-time histogram of the paper's indicator, and AC1 traces with the threshold, the alarm
and the loss of control marked.

Built without pyplot (no global state, no display needed); callers save the figures with
`mjcsd.io.write_figure_atomic`.
"""

from __future__ import annotations

from typing import Any, Callable, Mapping, Sequence

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

# The scores drawn on the ROC figure, with their styles; the rest of the table's scores are in table.csv.
ROC_STYLES = {
    "ac1_max": ("tab:red", "-", 2.2), "ac1_ch3": ("tab:orange", "-", 1.8), "ac1_ch1": ("tab:orange", "-", 1.8),
    "variance_max": ("tab:blue", "--", 1.3), "kurtosis_max": ("tab:purple", "--", 1.3),
    "skewness_max": ("tab:pink", "--", 1.3), "lowfreq_max": ("tab:brown", "--", 1.3),
    "tau_max": ("tab:olive", "-.", 1.3), "saturation": ("tab:gray", ":", 1.8), "error": ("k", ":", 1.8),
}


def roc_figure(curves: Mapping[str, Mapping[str, tuple[np.ndarray, np.ndarray, float]]],
               score_label: Callable[[str, str], str]) -> Figure:
    """One panel per system: ROC curves (false-positive rate of healthy runs against the share of
    loss runs warned before the loss) of the styled scores, AUC in the legend; `score_label(score,
    system)` names a score in the legend (the study's words; plots import no study)."""
    systems = [system for system, by_score in curves.items() if by_score]
    if not systems:
        raise ValueError("no ROC curves to plot")
    figure = Figure(figsize=(5.2 * len(systems), 4.8), layout="constrained")
    axes = np.atleast_1d(figure.subplots(1, len(systems), squeeze=False)[0])
    for axis, system in zip(axes, systems):
        by_score = curves[system]
        axis.plot([0, 1], [0, 1], color="0.8", lw=1, zorder=0)
        for score, (colour, style, width) in ROC_STYLES.items():
            # the quadrotor's damaged rotor is channel 3; a one-channel system's channel is its max
            if score not in by_score or score == ("ac1_ch1" if system == "quadrotor" else "ac1_ch3"):
                continue
            if system != "quadrotor" and score == "ac1_ch1":
                continue
            fpr, tpr, auc = by_score[score]
            axis.step(fpr, tpr, where="post", color=colour, ls=style, lw=width,
                      label=f"{score_label(score, system)} (AUC {auc:.2f})")
        axis.set(xlim=(-0.01, 1.01), ylim=(-0.01, 1.01), xlabel="false-positive rate (healthy runs that alarm)",
                 ylabel="true-positive rate (loss runs warned)", title=f"{system}: ROC as the threshold moves")
        axis.legend(fontsize=7, loc="lower right")
        axis.grid(alpha=0.3)
    return figure


def lead_time_figure(leads: pd.DataFrame, *, score: str, min_lead_s: float) -> Figure:
    """Histogram of the lead times [s] of the detected loss runs, stacked per task, with the
    useful-lead line; the undetected runs are counted in the title."""
    figure = Figure(figsize=(6.4, 3.8), layout="constrained")
    axis = figure.subplots()
    detected = leads[leads["lead_s"].notna()]
    if detected.empty:
        axis.text(0.5, 0.5, "no loss of control was warned", ha="center", va="center", transform=axis.transAxes)
    else:
        tasks = list(dict.fromkeys(detected["task"]))
        top = float(detected["lead_s"].astype(float).max())
        bins = np.linspace(0.0, max(top, min_lead_s) * 1.02 + 1e-9, 25)
        axis.hist([detected.loc[detected["task"] == task, "lead_s"].astype(float) for task in tasks], bins=bins,
                  stacked=True, label=tasks)
        axis.legend(fontsize=8)
    axis.axvline(min_lead_s, color="k", ls="--", lw=1)
    axis.set(xlabel="lead time before loss of control [s]", ylabel="loss runs",
             title=f"{score}: {len(detected)} of {len(leads)} loss runs warned (dashed: useful lead)")
    axis.title.set_fontsize(9)
    return figure


def traces_figure(examples: Sequence[Mapping[str, Any]]) -> Figure:
    """One panel per example run: the score series against time, the threshold, the fault's
    start, the alarm (triangle and line) and the loss (red line); lambda on the right axis."""
    if not examples:
        raise ValueError("no traces to plot")
    figure = Figure(figsize=(8.0, 2.6 * len(examples) + 0.3), layout="constrained")
    axes = np.atleast_1d(figure.subplots(len(examples), 1, squeeze=False)[:, 0])
    for axis, example in zip(axes, examples):
        time = np.asarray(example["time"], dtype=float)
        for (label, series), colour in zip(example["series"].items(), ("tab:red", "tab:orange", "tab:blue")):
            axis.plot(time, series, color=colour, lw=0.8, label=label)
        threshold = example.get("threshold")
        if threshold is not None and np.isfinite(threshold):
            axis.axhline(threshold, color="k", ls="--", lw=1, label=f"threshold {threshold:.3f}")
        if example.get("fault_start_s") is not None:
            axis.axvline(example["fault_start_s"], color="tab:green", lw=1, label="fault starts")
        if example.get("alarm_time_s") is not None:
            axis.axvline(example["alarm_time_s"], color="tab:purple", lw=1.5,
                         label=f"alarm at {example['alarm_time_s']:.2f} s")
        if example.get("loss_time_s") is not None:
            axis.axvline(example["loss_time_s"], color="red", lw=2,
                         label=f"loss of control at {example['loss_time_s']:.2f} s")
        axis.set(ylabel="score", title=example["title"], xlim=(0, max(float(time[-1]) if len(time) else 1.0, 1e-3)))
        axis.title.set_fontsize(9)
        axis.legend(fontsize=6, loc="lower left", ncol=3)
        if example.get("effectiveness") is not None:
            twin = axis.twinx()
            level = np.asarray(example["effectiveness"], dtype=float)
            twin.plot(time, level, color="tab:green", lw=1, alpha=0.6)
            label = example.get("level_label", "lambda")
            top = float(np.nanmax(level)) if np.isfinite(level).any() else 1.0
            twin.set(ylabel=label, ylim=(0, 1.05) if label == "lambda" else (0, 1.05 * max(top, 1e-9)))
    axes[-1].set_xlabel("time [s]")
    return figure
