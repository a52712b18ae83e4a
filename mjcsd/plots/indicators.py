"""Figure of a logged signal and its resilience indicator, for ``mjcsd.indicators --plot``.

Two stacked panels sharing the time axis: the signals (top) and their rolling AC1 (bottom, with
each channel's median over the valid part as a dashed line and in the legend).  Matplotlib with
the Agg backend, so it draws on a headless machine; the PNG is written atomically.
"""

from __future__ import annotations

import os

import numpy as np

from mjcsd.io import write_figure_atomic


def figure_format(path) -> str:
    """The image format a path asks for: its suffix, PNG where it has none."""
    return os.path.splitext(str(path))[1].lstrip(".").lower() or "png"


def supported_figure_formats() -> set[str]:
    """The formats matplotlib's Agg canvas writes (png, pdf, svg, ...)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    return set(FigureCanvasAgg.get_supported_filetypes())


def plot_signals_and_ac1(time, signals, ac1, *, path, title="", dpi=120):
    """Draw ``signals`` and ``ac1`` (dicts name -> array, same length as ``time`` [s]) to ``path``.

    ``title`` should name the estimator and windows.  Returns ``path``.
    """
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    time = np.asarray(time, dtype=float)
    figure = Figure(figsize=(9, 5.5), layout="constrained")
    top, bottom = figure.subplots(2, 1, sharex=True)
    for index, (name, values) in enumerate(signals.items()):
        colour = f"C{index % 10}"
        top.plot(time, values, color=colour, lw=0.8, label=name)
        indicator = np.asarray(ac1[name], dtype=float)
        finite = indicator[np.isfinite(indicator)]
        label = name
        if finite.size:
            median = float(np.median(finite))
            bottom.axhline(median, color=colour, lw=0.8, ls="--")
            label = f"{name} (median {median:+.3f})"
        bottom.plot(time, indicator, color=colour, lw=0.9, label=label)
    top.set_ylabel("signal")
    top.legend(loc="upper right", fontsize=8, ncol=min(4, len(signals)))
    bottom.legend(loc="lower right", fontsize=8, ncol=min(2, len(signals)))
    bottom.set_ylabel("AC1")
    bottom.set_xlabel("time [s]")
    bottom.set_ylim(-1.05, 1.05)
    bottom.axhline(0.0, color="0.6", lw=0.5)
    for axes in (top, bottom):
        axes.grid(True, lw=0.3, alpha=0.6)
    if title:
        figure.suptitle(title, fontsize=10)

    write_figure_atomic(path, figure, dpi=dpi, format=figure_format(path))
    return path
