"""Figures of the real-craft study (`mjcsd.studies.real_craft`): AC1 against LOE per signal chain,
and the damaged rotor's speed spectra with the rotor's lines marked where sampling puts them.

Built without pyplot (no global state, no display needed); callers save the figures with
`mjcsd.io.write_figure_atomic`.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

DAMAGE_STYLES = {"none": ("k", "o"), "mass": ("tab:blue", "s"), "aero": ("tab:orange", "^"),
                 "harmonics": ("tab:green", "v"), "ripple": ("tab:purple", "D"), "all": ("tab:red", "*")}
CHAIN_INDICATORS = {"paper": (250.0, "250 Hz, D 3, W 24"), "indiflight-3inch": (500.0, "500 Hz, D 6, W 48")}


def ac1_against_loe_figure(table, *, damaged_rotor: int, title: str = "") -> Figure:
    """Rows: tasks; columns: chains.  The damaged rotor's median AC1 (each chain's own indicator:
    the paper's 250 Hz one for its chain, the real flights' 500 Hz one for the real chain) against
    LOE, one line per damage variant; the variants share the 0 % point (no cut, no damage)."""
    tasks = list(dict.fromkeys(table["task"]))
    airframes = list(dict.fromkeys(table["airframe"].fillna("paper"))) if "airframe" in table else ["paper"]
    if "airframe" not in table:
        table = table.assign(airframe="paper")
    panels = [(airframe, chain) for airframe in airframes for chain in CHAIN_INDICATORS
              if not table[(table["airframe"] == airframe) & (table["chain"] == chain)].empty]
    if not tasks or not panels:
        raise ValueError("the table has no conditions to plot")
    figure = Figure(figsize=(5.0 * len(panels), 3.3 * len(tasks) + 0.6), layout="constrained")
    axes = np.atleast_2d(figure.subplots(len(tasks), len(panels), sharey=True, squeeze=False))
    for i, task in enumerate(tasks):
        for j, (airframe, chain) in enumerate(panels):
            axis = axes[i, j]
            rate, label = CHAIN_INDICATORS[chain]
            column = f"ac1_{rate:g}hz_rotor{damaged_rotor}"
            rows = table[(table["task"] == task) & (table["chain"] == chain) & (table["airframe"] == airframe)]
            baseline = rows[(rows["loe_pct"] == 0) & (rows["damage"] == "none")]
            for damage, (colour, marker) in DAMAGE_STYLES.items():
                line = rows[rows["damage"] == damage].sort_values("loe_pct")
                if damage != "none":
                    line = line[line["loe_pct"] > 0]
                    if line.empty:
                        continue
                    line = pd.concat([baseline, line])
                if line.empty:
                    continue
                axis.plot(line["loe_pct"], line[column], color=colour, marker=marker, label=damage)
            axis.set_title(f"{task}, {chain} chain ({label})" if len(airframes) == 1
                           else f"{task}: {airframe} airframe, {chain} ({label.split(',')[0]})", fontsize=9)
            axis.set_xlabel("LOE of the damaged rotor [%]")
            axis.grid(alpha=0.3)
            if j == 0:
                axis.set_ylabel(f"median AC1, rotor {damaged_rotor}")
    axes[0, -1].legend(fontsize=8, title="damage terms", title_fontsize=8)
    if title:
        figure.suptitle(title, fontsize=10)
    return figure


def spectra_figure(panels, *, title: str = "") -> Figure:
    """One panel per (label, curves, rate_hz); each curve is (name, frequencies, psd, lines) with
    `lines` the (harmonic, frequency) pairs where that flight's rotor 1P/2P/3P land at the sample
    rate (aliased when above its Nyquist rate).  Welch spectra of the damaged rotor's measured
    speed on a log scale; each curve's lines are dotted in its own colour, so a flight whose rotor
    trims at another speed shows its own lines."""
    panels = list(panels)
    if not panels:
        raise ValueError("no spectra to plot")
    figure = Figure(figsize=(10, 2.8 * len(panels) + 0.6), layout="constrained")
    axes = np.atleast_1d(figure.subplots(len(panels), 1, squeeze=False)[:, 0])
    for axis, (label, curves, rate) in zip(axes, panels):
        for name, frequencies, power, lines in curves:
            if not len(frequencies):
                continue
            (curve,) = axis.semilogy(frequencies, power, label=name, linewidth=0.9)
            for harmonic, frequency in lines:
                axis.axvline(frequency, color=curve.get_color(), linestyle=":", linewidth=0.8)
                axis.annotate(f"{harmonic}P", (frequency, 1.0), xycoords=("data", "axes fraction"),
                              ha="center", va="top", fontsize=7, color=curve.get_color())
        axis.set_xlim(0, rate / 2)
        axis.set_title(f"{label} (sampled at {rate:g} Hz)", fontsize=9)
        axis.set_ylabel("PSD [(rad/s)$^2$/Hz]")
        axis.grid(alpha=0.3)
        axis.legend(fontsize=7)
    axes[-1].set_xlabel("frequency [Hz]")
    if title:
        figure.suptitle(title, fontsize=10)
    return figure
