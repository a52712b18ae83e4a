"""Figures of the quadrotor studies: one flight (path vs reference, rotor speeds with their AC1)
and the LOE sweep (the paper's figures 5 and 6, and loss of control against the rotor limit).

Each function takes plain arrays or tables and returns a `matplotlib.figure.Figure` built
without pyplot (no global state, no display needed: the Agg canvas renders it); callers save it
with `mjcsd.io.write_figure_atomic`.  Positions are NED [m]; the plots show north, east and
altitude (= -down) so that up is up.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure

ROTOR_COLOURS = ("tab:blue", "tab:orange", "tab:red", "tab:green")


def _rotor_label(index: int, damaged_rotor: int | None) -> str:
    return f"rotor {index}" + (" (damaged)" if index == damaged_rotor else "")


def flight_path_figure(time: np.ndarray, position_ned: np.ndarray, reference_ned: np.ndarray, *,
                       title: str = "", loss_of_control_time_s: float | None = None) -> Figure:
    """Top view (east vs north) and altitude against time, flown path against the reference."""
    figure = Figure(figsize=(10, 4.2), layout="constrained")
    top, altitude = figure.subplots(1, 2, gridspec_kw={"width_ratios": [1, 1.4]})
    top.plot(reference_ned[:, 1], reference_ned[:, 0], "k--", lw=1, label="reference")
    top.plot(position_ned[:, 1], position_ned[:, 0], color="tab:blue", lw=1.2, label="flown")
    if len(position_ned):
        top.plot(position_ned[0, 1], position_ned[0, 0], "o", color="tab:blue", ms=4)
        top.plot(position_ned[-1, 1], position_ned[-1, 0], "x", color="tab:red", ms=6)
    top.set_xlabel("east [m]")
    top.set_ylabel("north [m]")
    top.set_aspect("equal", adjustable="datalim")
    top.legend(loc="best", fontsize=8)
    top.set_title("top view")
    altitude.plot(time, -reference_ned[:, 2], "k--", lw=1, label="reference")
    altitude.plot(time, -position_ned[:, 2], color="tab:blue", lw=1.2, label="flown")
    if loss_of_control_time_s is not None:
        altitude.axvline(loss_of_control_time_s, color="tab:red", lw=1, label="loss of control")
    altitude.set_xlabel("time [s]")
    altitude.set_ylabel("altitude [m]")
    altitude.legend(loc="best", fontsize=8)
    altitude.set_title("altitude")
    if title:
        figure.suptitle(title)
    return figure


def rotor_speeds_figure(time: np.ndarray, rotor_speeds: np.ndarray, ac1: np.ndarray, *,
                        damaged_rotor: int | None = None, omega_limits: tuple[float, float] | None = None,
                        indicator_label: str = "AC1", title: str = "") -> Figure:
    """Measured rotor speeds [rad/s] (top) and their rolling AC1 (bottom), per rotor."""
    figure = Figure(figsize=(10, 6), layout="constrained")
    speeds_axis, ac1_axis = figure.subplots(2, 1, sharex=True)
    for j in range(rotor_speeds.shape[1]):
        label = _rotor_label(j + 1, damaged_rotor)
        width = 1.4 if j + 1 == damaged_rotor else 0.8
        speeds_axis.plot(time, rotor_speeds[:, j], color=ROTOR_COLOURS[j % 4], lw=width, label=label)
        ac1_axis.plot(time, ac1[:, j], color=ROTOR_COLOURS[j % 4], lw=width, label=label)
    if omega_limits is not None:
        for limit in omega_limits:
            speeds_axis.axhline(limit, color="grey", ls=":", lw=1)
    speeds_axis.set_ylabel("rotor speed [rad/s]")
    speeds_axis.legend(loc="best", fontsize=8, ncol=2)
    ac1_axis.set_ylabel(indicator_label)
    ac1_axis.set_xlabel("time [s]")
    ac1_axis.set_ylim(-1.05, 1.05)
    ac1_axis.axhline(0.0, color="grey", lw=0.5)
    if title:
        figure.suptitle(title)
    return figure


def spiral_trajectories_figure(panels: Sequence[Mapping], *, title: str = "") -> Figure:
    """The paper's figure 5: flown spirals, one 3-D panel per LOE.

    Each panel is a mapping with ``label`` (e.g. "LOE 20 %"), ``counts`` (e.g. "N = 100 of 100,
    LOC 0 %"), ``reference`` ((n, 3) NED) and ``paths`` (a list of (n_i, 3) NED arrays, the
    flights kept for plotting; a path ends where its flight lost control or diverged).
    """
    # No constrained layout: it cannot place 3-D axes beneath a title without overlap.
    figure = Figure(figsize=(3.4 * max(len(panels), 1), 4.6))
    figure.subplots_adjust(left=0.01, right=0.97, bottom=0.04, top=0.80, wspace=0.12)
    for k, panel in enumerate(panels):
        axis = figure.add_subplot(1, max(len(panels), 1), k + 1, projection="3d")
        reference = np.asarray(panel["reference"])
        for path in panel["paths"]:
            path = np.asarray(path)
            if len(path):
                axis.plot(path[:, 1], path[:, 0], -path[:, 2], lw=0.7, alpha=0.8)
        if len(reference):  # drawn last, so that it shows where flights follow it closely
            axis.plot(reference[:, 1], reference[:, 0], -reference[:, 2], "k:", lw=0.8)
        points = [np.asarray(p) for p in [reference, *panel["paths"]] if len(p)]
        if points:
            stacked = np.vstack(points)
            spans = np.ptp(stacked, axis=0)[[1, 0, 2]]  # east, north, altitude, as plotted
            axis.set_box_aspect(np.maximum(spans, 0.25 * spans.max() + 1e-9))
        axis.set_xlabel("east [m]", fontsize=7)
        axis.set_ylabel("north [m]", fontsize=7)
        axis.set_zlabel("altitude [m]", fontsize=7)
        axis.tick_params(labelsize=6)
        axis.set_title(f"{panel['label']}\n{panel['counts']}", fontsize=8)
    if title:
        figure.suptitle(title, y=0.98)
    return figure


def hover_ac1_figure(loe_pct: Sequence[float], median_ac1_per_rotor: Sequence[np.ndarray], *,
                     damaged_rotor: int | None = None, title: str = "") -> Figure:
    """The paper's figure 6: distribution over runs of each run's median AC1, per LOE and rotor.

    `median_ac1_per_rotor[k]` is an (n_runs, 4) array for the LOE `loe_pct[k]`.
    """
    figure = Figure(figsize=(10, 4.2), layout="constrained")
    axis = figure.subplots()
    n_rotors = 4
    width = 0.8 / n_rotors
    for j in range(n_rotors):
        positions = np.arange(len(loe_pct)) + (j - (n_rotors - 1) / 2) * width
        data = [np.asarray(values)[:, j][np.isfinite(np.asarray(values)[:, j])]
                for values in median_ac1_per_rotor]
        boxes = axis.boxplot(data, positions=positions, widths=width * 0.9, patch_artist=True,
                             showfliers=False, manage_ticks=False)
        for box in boxes["boxes"]:
            box.set_facecolor(ROTOR_COLOURS[j])
            box.set_alpha(0.6)
        axis.plot([], [], color=ROTOR_COLOURS[j], lw=6, alpha=0.6, label=_rotor_label(j + 1, damaged_rotor))
    axis.set_xticks(np.arange(len(loe_pct)), [f"{value:g} %" for value in loe_pct])
    axis.set_xlabel("loss of effectiveness of the damaged rotor")
    axis.set_ylabel("median AC1 of the rotor speed per flight")
    axis.legend(loc="best", fontsize=8)
    if title:
        figure.suptitle(title)
    return figure


def loss_of_control_vs_rotor_limit_figure(table, *, hover_rotor_speed: float | None = None,
                                          title: str = "") -> Figure:
    """Loss-of-control rate [%] against the top rotor speed, one panel per trajectory, a line
    per LOE.  `table` has columns ``trajectory, loe_pct, omega_max, loc_pct``.  With
    `hover_rotor_speed` [rad/s] a top axis shows the thrust-to-weight ratio (omega_max / it)^2."""
    trajectories = list(dict.fromkeys(table["trajectory"]))
    figure = Figure(figsize=(4.2 * max(len(trajectories), 1), 3.8), layout="constrained")
    axes = np.atleast_1d(figure.subplots(1, max(len(trajectories), 1), sharey=True))
    for axis, name in zip(axes, trajectories):
        rows = table[table["trajectory"] == name]
        for loe_pct, group in rows.groupby("loe_pct"):
            group = group.sort_values("omega_max")
            axis.plot(group["omega_max"], group["loc_pct"], "o-", ms=3, label=f"LOE {loe_pct:g} %")
        axis.set_title(name)
        axis.set_xlabel("top rotor speed omega_max [rad/s]")
        if hover_rotor_speed:
            top = axis.secondary_xaxis("top", functions=(
                lambda w: (np.asarray(w) / hover_rotor_speed) ** 2,
                lambda r: hover_rotor_speed * np.sqrt(np.maximum(np.asarray(r), 0.0))))
            top.set_xlabel("thrust-to-weight ratio", fontsize=8)
        axis.set_ylim(-3, 103)
        axis.grid(alpha=0.3)
    axes[0].set_ylabel("loss of control [% of runs]")
    axes[-1].legend(loc="best", fontsize=8)
    if title:
        figure.suptitle(title)
    return figure
