"""Figures of the blade-vibration study (`mjcsd.studies.vibration`): median AC1 against the
blade-imbalance scale, one line per loss of effectiveness, with and without the gyro filter.

Built without pyplot (no global state, no display needed); callers save the figure with
`mjcsd.io.write_figure_atomic`.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

FILTER_STYLES = {False: ("-", "o", "gyro filter off"), True: ("--", "s", "gyro filter on")}


def ac1_against_imbalance_figure(table, *, damaged_rotor: int, healthy_rotor: int, title: str = "") -> Figure:
    """One row of panels per trajectory, two columns (the damaged rotor, a healthy one): the
    median AC1 of each condition (column ``median_ac1_rotorN`` of the study's table) against
    ``imbalance_scale``; colour is the LOE (``loe_pct``), solid lines without the gyro filter,
    dashed with it (column ``gyro_filter``)."""
    for rotor in (damaged_rotor, healthy_rotor):
        if f"median_ac1_rotor{rotor}" not in table:
            raise ValueError(f"the table has no column median_ac1_rotor{rotor}")
    trajectories = list(dict.fromkeys(table["trajectory"]))
    if not trajectories:
        raise ValueError("the table has no conditions to plot")
    losses = sorted({float(v) for v in table["loe_pct"]})
    colours = {loss: colour for loss, colour in zip(losses, _colours(len(losses)))}
    figure = Figure(figsize=(10, 3.4 * len(trajectories) + 0.6), layout="constrained")
    axes = np.atleast_2d(figure.subplots(len(trajectories), 2, sharey=True, squeeze=False))
    for row, trajectory in enumerate(trajectories):
        subset = table[table["trajectory"] == trajectory]
        for column, rotor in enumerate((damaged_rotor, healthy_rotor)):
            ax = axes[row, column]
            for (filtered, loss), group in subset.groupby(["gyro_filter", "loe_pct"], sort=True):
                style, marker, name = FILTER_STYLES[bool(filtered)]
                group = group.sort_values("imbalance_scale")
                ax.plot(group["imbalance_scale"], group[f"median_ac1_rotor{rotor}"], linestyle=style, marker=marker,
                        color=colours[float(loss)], label=f"LOE {loss:g} %, {name}")
            kind = "damaged" if rotor == damaged_rotor else "healthy"
            ax.set_title(f"{trajectory}: rotor {rotor} ({kind})", fontsize=10)
            ax.set_xlabel("imbalance scale (x default m_u r_u)")
            ax.grid(True, alpha=0.3)
            if column == 0:
                ax.set_ylabel("median AC1 (runs that kept control)")
    axes[0, 1].legend(fontsize=7, loc="best")
    if title:
        figure.suptitle(title, fontsize=11)
    return figure


def _colours(count: int):
    from matplotlib import colormaps

    cmap = colormaps["viridis"]
    return [cmap(0.1 + 0.75 * k / max(count - 1, 1)) for k in range(count)]
