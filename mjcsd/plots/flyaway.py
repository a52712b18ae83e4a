"""Figures of the flyaway study (`mjcsd.studies.flyaway`): flyaway and loss-of-control rates per chain
variant, and the chain of events of one flight in time series.  Built without pyplot; callers save
them with `mjcsd.io.write_figure_atomic`."""

from __future__ import annotations

import numpy as np
import pandas as pd
from matplotlib.figure import Figure


def rates_figure(table: pd.DataFrame, *, title: str = "") -> Figure:
    """Rows: tasks.  Per variant, the flyaway rate (with its Wilson 95 % interval) and the damaged
    rotor's median AC1 at each LOE."""
    tasks = list(dict.fromkeys(table["task"]))
    variants = list(dict.fromkeys(table["variant"]))
    losses = sorted(table["loe_pct"].unique())
    if not tasks or not variants:
        raise ValueError("the table has no cells to plot")
    figure = Figure(figsize=(11.0, 3.2 * len(tasks) + 0.7), layout="constrained")
    axes = np.atleast_2d(figure.subplots(len(tasks), 2, squeeze=False))
    width = 0.8 / max(len(losses), 1)
    x = np.arange(len(variants))
    for i, task in enumerate(tasks):
        rate_axis, ac1_axis = axes[i]
        for j, loe in enumerate(losses):
            rows = [table[(table["task"] == task) & (table["variant"] == v) & np.isclose(table["loe_pct"], loe)]
                    for v in variants]
            pct = np.array([r["flyaway_pct"].iloc[0] if not r.empty else np.nan for r in rows], float)
            low = np.array([r["flyaway_pct_low"].iloc[0] if not r.empty else np.nan for r in rows], float)
            high = np.array([r["flyaway_pct_high"].iloc[0] if not r.empty else np.nan for r in rows], float)
            ac1 = np.array([r["ac1_500hz_damaged"].iloc[0] if not r.empty else np.nan for r in rows], float)
            offset = (j - (len(losses) - 1) / 2) * width
            rate_axis.bar(x + offset, pct, width, label=f"LOE {loe:g} %")
            rate_axis.errorbar(x + offset, pct, yerr=[pct - low, high - pct], fmt="none", ecolor="k", lw=0.8)
            ac1_axis.plot(x + offset, ac1, marker="o", ls="none", label=f"LOE {loe:g} %")  # categories: no lines
        for axis in (rate_axis, ac1_axis):
            axis.set_xticks(x, variants, rotation=30, ha="right", fontsize=8)
            axis.grid(alpha=0.3)
        rate_axis.set_ylabel(f"{task}\nflyaways [%] (Wilson 95 %)")
        rate_axis.set_ylim(0, 100)
        ac1_axis.set_ylabel("median AC1, damaged rotor (500 Hz)")
        if i == 0:
            rate_axis.legend(fontsize=8)
            ac1_axis.legend(fontsize=8)
    if title:
        figure.suptitle(title)
    return figure


def mechanism_figure(series: pd.DataFrame, *, threshold: float = float("nan"), flyaway_time_s: float = float("nan"),
                     title: str = "") -> Figure:
    """The chain of events of one flight, top to bottom: the climb above the reference, the
    estimate's z error, the accelerometer's z reading against the true specific force (and the
    estimator's bias), the damaged rotor's speed and command, its AC1 with the alarm threshold."""
    time = series["time_s"].to_numpy(float)
    figure = Figure(figsize=(9.0, 10.0), layout="constrained")
    axes = figure.subplots(5, 1, sharex=True)
    axes[0].plot(time, series["climb_m"], color="k")
    axes[0].set_ylabel("climb above\nreference [m]")
    axes[1].plot(time, series["estimate_error_z_m"], color="tab:blue")
    axes[1].set_ylabel("true - estimate\nz (NED) [m]")
    axes[2].plot(time, series["specific_force_z_m_s2"], color="k", lw=0.5, label="true specific force z")
    axes[2].plot(time, series["acc_z_m_s2"], color="tab:orange", lw=0.5, alpha=0.7,
                 label="accelerometer z (after RPM stage)")
    axes[2].plot(time, -series["bias_state_z_m_s2"] + series["specific_force_z_m_s2"].median(), color="tab:green",
                 label="estimator's bias (FLU, about the median)")
    axes[2].set_ylabel("z, FLU [m/s^2]")
    axes[2].legend(fontsize=7, loc="upper right")
    axes[3].plot(time, series["damaged_rotor_command_rad_s"], color="tab:gray", lw=0.5, label="command")
    axes[3].plot(time, series["damaged_rotor_speed_rad_s"], color="tab:red", lw=0.7, label="speed")
    axes[3].set_ylabel("damaged rotor\n[rad/s]")
    axes[3].legend(fontsize=7, loc="upper right")
    ac1 = series["ac1_damaged_500hz"].to_numpy(float)
    n = int(np.count_nonzero(np.isfinite(ac1))) or len(ac1)
    ac1_time = np.arange(1, len(ac1) + 1) / 500.0
    axes[4].plot(ac1_time[:n], ac1[:n], color="tab:purple")
    if np.isfinite(threshold):
        axes[4].axhline(threshold, color="k", ls="--", lw=0.8, label=f"alarm threshold {threshold:g}")
        axes[4].legend(fontsize=7)
    axes[4].set_ylabel("AC1 damaged\nrotor (500 Hz)")
    axes[4].set_xlabel("time [s]")
    if np.isfinite(flyaway_time_s):
        for axis in axes:
            axis.axvline(flyaway_time_s, color="r", lw=0.8)
    for axis in axes:
        axis.grid(alpha=0.3)
    if title:
        figure.suptitle(title)
    return figure
