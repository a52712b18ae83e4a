"""The indicator command's options (`IndicatorOptions`, the flags of ``mjcsd-indicators`` typed),
their checks and the windows they give, and `Refused`, how every bad input ends."""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path

from mjcsd import indicators as ind
from mjcsd.io import check_output_file

MAX_WINDOW = 1_000_000  # samples of D or W: a chunk holds a few windows, ~8 MB per column each
TIME_COLUMNS = ("time", "t", "timestamp")
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
GAP_POLICIES = ("error", "break", "interpolate")


class Refused(Exception):
    """Bad input: the command (`mjcsd.cli.indicators`) ends with ``<prog>: error: <message>`` and exit code 2."""


@dataclasses.dataclass(frozen=True)
class IndicatorOptions:
    """What to compute: the flags of ``mjcsd-indicators`` (`mjcsd.cli.indicators`), typed.

    `detrend_window` (D) or `cutoff` (Fm, the paper's rule D = floor(Fs / (4 Fm)), W = 8 D) is
    needed; `max_gap` exactly when `gaps` is ``"interpolate"``.  `run` checks the rest.
    """

    signals: str
    output: str
    columns: list[str] | None = None
    fs: float | None = None
    time_column: str | None = None
    time_unit: str = "s"
    detrend_window: int | None = None
    cutoff: float | None = None
    window: int | None = None
    estimator: str = "pearson"
    resample: float | None = None
    gaps: str = "error"
    max_gap: int | None = None
    plot: str | None = None
    log_index: int | None = None  # which log of a blackbox file holding several (0-based)


def _check_path_for_writing(path: str, flag: str) -> Path:
    try:
        return check_output_file(path)
    except ValueError as error:
        raise Refused(f"{flag}: {error}") from None


def _check_options(options: IndicatorOptions) -> tuple[Path, Path | None]:
    """Refuse bad options; returns the output and plot paths as checked (``~`` expanded)."""
    if options.resample is not None and not (math.isfinite(options.resample) and options.resample > 0):
        raise Refused(f"--resample must be positive, got {options.resample}")
    if options.max_gap is not None and options.gaps != "interpolate":
        raise Refused("--max-gap needs --gaps interpolate")
    if options.gaps == "interpolate" and options.max_gap is None:
        raise Refused("--gaps interpolate needs --max-gap ROWS, the longest gap to fill")
    if options.detrend_window is None and options.cutoff is None:
        raise Refused("pass --detrend-window D (or --cutoff Fm to apply the paper's rule)")
    source = Path(options.signals)
    if source.is_dir():
        raise Refused(f"{options.signals} is a folder, not a log file")
    if not source.exists():
        raise Refused(f"{options.signals}: no such file")
    output = _check_path_for_writing(options.output, "--output")
    if output.exists() and output.resolve() == source.resolve():
        raise Refused("--output would overwrite the input log")
    plot = None
    if options.plot:
        from mjcsd.plots.indicators import figure_format, supported_figure_formats

        if figure_format(options.plot) not in supported_figure_formats():
            raise Refused(f"--plot: cannot draw a {figure_format(options.plot)!r} file; use one of "
                          f"{', '.join(sorted(supported_figure_formats()))}")
        plot = _check_path_for_writing(options.plot, "--plot")
        if plot.resolve() == output.resolve() or plot.resolve() == source.resolve():
            raise Refused("--plot must be a file of its own, not the input or the output")
    return output, plot


def _settings_path(output: str) -> str:
    path = os.path.splitext(output)[0] + ".json"
    return output + ".json" if os.path.abspath(path) == os.path.abspath(output) else path


def _windows(options: IndicatorOptions, fs: float) -> tuple[int, int]:
    detrend_window, window = options.detrend_window, options.window
    if detrend_window is None:
        try:
            detrend_window, rule_window = ind.indicator_windows(fs, options.cutoff)
        except ValueError as error:
            raise Refused(str(error)) from None
        window = rule_window if window is None else window
        if detrend_window > MAX_WINDOW or window > MAX_WINDOW:
            raise Refused(f"--cutoff {options.cutoff:g} Hz gives windows longer than {MAX_WINDOW} samples")
    elif window is None:
        window = 8 * detrend_window
        if window > MAX_WINDOW:
            raise Refused(f"W = 8 D = {window} is more than {MAX_WINDOW} samples; pass --window")
    return detrend_window, window
