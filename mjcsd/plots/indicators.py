"""Figure of a logged signal and its resilience indicator, for ``mjcsd.indicators --plot``.

Two stacked panels sharing the time axis: the signals (top) and their rolling AC1 (bottom, with
each channel's median over the valid part as a dashed line and in the legend).  Matplotlib with
the Agg backend, so it draws on a headless machine; the PNG is written atomically.
"""

from __future__ import annotations

import os
import tempfile

import numpy as np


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

    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    handle, temporary = tempfile.mkstemp(
        dir=folder, prefix=f".{os.path.basename(path)}.", suffix=".tmp"
    )
    try:
        with os.fdopen(handle, "wb") as stream:
            figure.savefig(stream, format=os.path.splitext(path)[1].lstrip(".") or "png", dpi=dpi)
        os.chmod(temporary, 0o644)
        os.replace(temporary, path)
    except BaseException:
        if os.path.exists(temporary):
            os.remove(temporary)
        raise
    return path
