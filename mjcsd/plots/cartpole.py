"""The cart-pole figures of the paper's Section III-A (figures 1-4), from kept run time series.

`state_evolution_figure` draws theta, x and the cart force (actual u_act, commanded u_cmd) per
condition, one column each (the paper's figures 1 and 3); `ac1_figure` draws the AC1 traces of
u_act per condition above the distribution, over the runs that did not escape, of the per-run
median AC1 (figures 2 and 4).  Traces are dicts of equal-length arrays with the keys ``time``,
``x``, ``theta``, ``u_cmd``, ``u_act``, ``ac1_pearson``, ``ac1_acf`` (as
`mjcsd.studies.cartpole.run.run_metrics` keeps them).  Figures are built without pyplot, so no
display or global state is involved.
"""

from __future__ import annotations

import math
from typing import Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure

_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple")


def state_evolution_figure(traces: Mapping[str, Sequence[Mapping[str, np.ndarray]]], *,
                           title: str = "State and input evolution") -> Figure:
    """theta [rad], x [m] and force [N] against time, one column per condition (in dict order)."""
    names = list(traces)
    if not names:
        raise ValueError("no conditions to plot")
    figure = Figure(figsize=(2.6 * len(names) + 0.8, 7.0), layout="constrained")
    axes = figure.subplots(3, len(names), squeeze=False, sharex="col", sharey="row")
    for column, name in enumerate(names):
        top, middle, bottom = axes[:, column]
        top.set_title(name, fontsize=9)
        for index, trace in enumerate(traces[name]):
            colour = _COLOURS[index % len(_COLOURS)]
            time = trace["time"]
            top.plot(time, trace["theta"], color=colour, lw=0.8)
            middle.plot(time, trace["x"], color=colour, lw=0.8)
            bottom.plot(time, trace["u_act"], color=colour, lw=0.8, label="u_act" if index == 0 else None)
            bottom.plot(time, trace["u_cmd"], color=colour, lw=0.4, ls=":", label="u_cmd" if index == 0 else None)
            if len(time) and abs(trace["theta"][-1]) >= math.pi / 2:
                top.plot(time[-1], trace["theta"][-1], "x", color="k", ms=6)
        if not traces[name]:
            top.text(0.5, 0.5, "no runs", transform=top.transAxes, ha="center", va="center")
        bottom.set_xlabel("t (s)")
    axes[0, 0].set_ylabel("theta (rad)")
    axes[1, 0].set_ylabel("x (m)")
    axes[2, 0].set_ylabel("force (N)")
    for axis in axes[0]:
        axis.axhline(math.pi / 2, color="grey", lw=0.5, ls="--")
        axis.axhline(-math.pi / 2, color="grey", lw=0.5, ls="--")
    if any(traces[n] for n in names):
        axes[2, 0].legend(fontsize=7, loc="upper right")
    figure.suptitle(title)
    return figure


def ac1_figure(traces: Mapping[str, Sequence[Mapping[str, np.ndarray]]],
               run_medians: Mapping[str, np.ndarray], *, estimator: str = "pearson",
               title: str = "AC1 of u_act") -> Figure:
    """AC1 traces per condition (top) and per-run median AC1 per condition (bottom, box plots)."""
    names = list(traces)
    if not names:
        raise ValueError("no conditions to plot")
    key = f"ac1_{estimator}"
    figure = Figure(figsize=(2.6 * len(names) + 0.8, 6.5), layout="constrained")
    grid = figure.add_gridspec(2, len(names), height_ratios=(1.0, 1.1))
    first = None
    for column, name in enumerate(names):
        axis = figure.add_subplot(grid[0, column], sharey=first)
        first = first or axis
        axis.set_title(name, fontsize=9)
        for index, trace in enumerate(traces[name]):
            axis.plot(trace["time"], trace[key], color=_COLOURS[index % len(_COLOURS)], lw=0.7)
        axis.set_ylim(-1.05, 1.05)
        axis.set_xlabel("t (s)")
        if column == 0:
            axis.set_ylabel(f"AC1 ({estimator})")
    box = figure.add_subplot(grid[1, :])
    data = [np.asarray(run_medians.get(name, []), dtype=float) for name in names]
    data = [values[np.isfinite(values)] for values in data]
    positions = np.arange(1, len(names) + 1)
    shown = [i for i, values in enumerate(data) if len(values)]
    if shown:
        box.boxplot([data[i] for i in shown], positions=positions[shown], widths=0.5, showfliers=True)
    for i, values in enumerate(data):
        if not len(values):
            box.text(positions[i], 0.5, "all escaped", ha="center", va="center", fontsize=8, rotation=90,
                     transform=box.get_xaxis_transform())
    box.set_xticks(positions, names, fontsize=8, rotation=20)
    box.set_xlim(0.5, len(names) + 0.5)
    box.set_ylabel("median AC1 per run")
    box.set_title("per-run median AC1 over the runs that did not escape", fontsize=9)
    figure.suptitle(title)
    return figure
