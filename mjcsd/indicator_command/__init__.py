"""What the indicator command (``mjcsd-indicators``, ``python -m mjcsd.indicators``) computes:
resilience indicators of a logged signal, read, computed and written chunk by chunk.  `run`
takes an `IndicatorOptions`; the flags that fill it are in `mjcsd.cli.indicators`.

Logs of any length: the log is read in chunks of `CHUNK_ROWS` rows or more (pyarrow's
streaming CSV reader, or a Parquet file's row batches), each chunk's indicators are computed
with the batch functions of `mjcsd.indicators` and appended to the output, so memory does not
grow with the log.  The state carried from one chunk to the next is what the indicator's
window needs: each output row depends only on its own and the previous ``D - 1 + W - 1``
samples (trailing moving average over D, then a window of W detrended values), so the last
``D + W - 2`` samples of each column are prepended to the next chunk and their outputs
dropped; the output equals the whole-log computation to round-off.  The median AC1 is exact:
each column's finite AC1 values go to a temporary file beside the output and the median is
found by two passes of bucket selection over it (`_file_median`), never by loading them all.

Gaps (cells that are empty or NaN; `--gaps`): ``error`` (default) refuses the first one;
``break`` sets every window that contains a gap to NaN and restarts the indicator after it,
with its warm-up (as a rolling window over a series with missing values does in pandas, and so
in ewstools: ThomasMBury/ewstools, ``ewstools/core.py``, ``compute_auto`` is pandas' rolling
``autocorr``); ``interpolate`` fills gaps of at most ``--max-gap`` rows linearly between their
neighbours and treats longer ones (and those at the start or end of the log) as ``break``.
The JSON sidecar reports, per column, the number of gaps, the missing rows, the longest gap
and the gap lengths (the first `MAX_REPORTED_GAPS`).  With ``--resample`` the gaps are those
of the resampled series (a missing sample makes its neighbouring grid points missing).

Every output (the table, its JSON sidecar, the figure) is written to a temp file and renamed
only when everything has been computed, so a refused or failed run leaves nothing behind.

The package, one module per role (imports point down this list): `options` (`IndicatorOptions`,
their checks, `Refused`), `reading` (the log, chunk by chunk, and its columns), `columns` (one
column's indicator across chunks, with its gaps), `median` (the exact median), `writing` (the
table's rows, the figure's rows, the scratch folder and the renames); here, `run` and its pass
over the chunks (`_Pass`).  The chunk sizes `CHUNK_ROWS` and `CSV_BLOCK_BYTES` are read here when
`run` is called and handed to the reader.  docs/indicator-command.md describes the command.

Every name of the former single module is importable from here (the re-exports below).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from mjcsd import indicators as ind
from mjcsd.indicator_command.columns import MAX_REPORTED_GAPS, _Column, _Gaps, _runs
from mjcsd.indicator_command.median import _blocks, _file_median, _select
from mjcsd.indicator_command.options import (
    GAP_POLICIES,
    MAX_WINDOW,
    TIME_COLUMNS,
    TIME_UNITS,
    IndicatorOptions,
    Refused,
    _check_options,
    _check_path_for_writing,
    _settings_path,
    _windows,
)
from mjcsd.indicator_command.reading import (
    PARQUET_SUFFIXES,
    _choose_columns,
    _concatenate,
    _FlightLogTable,
    _is_flight_log,
    _is_parquet,
    _Log,
    _open_log,
)
from mjcsd.indicator_command.writing import PLOT_POINTS, _put_in_place, _scratch_folder, _Stride, _write_rows

# The public names; the private ones imported above stay importable from here as they were.
__all__ = [
    "CHUNK_ROWS",
    "CSV_BLOCK_BYTES",
    "GAP_POLICIES",
    "MAX_REPORTED_GAPS",
    "MAX_UPSAMPLING",
    "MAX_WINDOW",
    "PARQUET_SUFFIXES",
    "PLOT_POINTS",
    "TIME_COLUMNS",
    "TIME_UNITS",
    "UNIFORM_TOLERANCE",
    "IndicatorOptions",
    "Refused",
    "run",
]

CHUNK_ROWS = 1 << 18  # rows per computed chunk (at least; more for long windows)
CSV_BLOCK_BYTES = 1 << 20  # pyarrow's CSV reader block: it reads ~35 blocks ahead, so this bounds its memory
MAX_UPSAMPLING = 10.0  # --resample at most this multiple of the log's rate (more adds no information)
UNIFORM_TOLERANCE = 0.01  # sampling steps may jitter by this fraction before a log counts as non-uniform


class _Pass:
    """One pass over the log, chunk by chunk: the time column's checks and the rate (from the
    first chunk), the resampling, the gap policy (rows whose short gap the next chunk may close
    are held back) and each column's indicator, every chunk's rows appended to the table in
    `scratch`, each column's finite AC1 values to a scratch file for the exact median."""

    def __init__(self, options: IndicatorOptions, time_column: str | None, columns: list[str], scratch: Path,
                 parquet_out: bool, stack: contextlib.ExitStack):
        self.options, self.time_column, self.columns = options, time_column, columns
        self.unit = TIME_UNITS[options.time_unit]
        self.scratch, self.parquet_out = scratch, parquet_out
        self.table_temp = scratch / ("table" + (".parquet" if parquet_out else ".csv"))
        self.medians_files = {name: open(scratch / f"ac1_{index}.f64", "wb") for index, name in enumerate(columns)}
        for handle in self.medians_files.values():
            stack.callback(handle.close)
        self.finite_counts = dict.fromkeys(columns, 0)
        self.bounds = {name: [math.inf, -math.inf] for name in columns}
        self.writer = None
        self.plot = _Stride() if options.plot else None
        self.state: dict[str, Any] = {"rows_in": 0, "rows_out": 0, "fs": None, "step": None, "last_time": None,
                                      "t0": None, "next_k": 0, "previous": None}
        self.column_state: dict[str, _Column] = {}
        self.held: dict[str, np.ndarray] | None = None  # rows held back by the gap policy
        self.detrend_window = self.window = None
        self.fs = self.resampled_from = None

    def add(self, chunk: dict[str, np.ndarray], final: bool) -> None:
        """One chunk of the log (`final`: the last): its indicator rows go to the table."""
        options, columns, state = self.options, self.columns, self.state
        n = len(chunk[self.time_column or columns[0]])
        first_row = state["rows_in"]
        state["rows_in"] += n
        seconds = self._seconds(chunk, first_row, n)
        signals = {name: chunk[name] for name in columns}
        if self.fs is None:
            self._start()
        if options.resample is not None:
            seconds, signals = _resample(state, seconds, signals, options.resample, final)
        block = {"__time": seconds, **signals}
        if self.held is not None:
            block = _concatenate([self.held, block])
        size = len(block["__time"])
        usable = self._usable_rows(block, size, final)
        filled = {name: self.column_state[name].fill(block[name], usable, final and usable == size, state["rows_out"])
                  for name in columns}
        self.held = {name: values[usable:] for name, values in block.items()} if usable < size else None
        out_time = block["__time"][:usable]
        time_column = self.time_column
        out = {time_column or "time": out_time / self.unit if time_column else out_time}
        for name in columns:
            ac1, variance = self.column_state[name].indicators(filled[name])
            out[f"ac1_{name}"], out[f"var_{name}"] = ac1, variance
            self._keep_finite(name, ac1)
        state["rows_out"] += usable
        self.writer = _write_rows(self.writer, self.table_temp, out, self.parquet_out)
        if self.plot is not None:
            self.plot.add({"__time": out_time, **{f"s_{n}": filled[n] for n in columns},
                           **{f"a_{n}": out[f"ac1_{n}"] for n in columns}})

    def _seconds(self, chunk: dict[str, np.ndarray], first_row: int, n: int) -> np.ndarray:
        """The chunk's times in seconds: finite, increasing, uniform (unless resampled); the rate
        from the first chunk."""
        options, state, time_column, unit = self.options, self.state, self.time_column, self.unit
        if time_column is None:
            if options.fs is None:
                raise Refused("no time column found: pass --fs (or --time-column)")
            state["fs"] = options.fs
            return (first_row + np.arange(n)) / options.fs
        time = chunk[time_column]
        bad = ~np.isfinite(time)
        if bad.any():
            row = int(np.argmax(bad))
            raise Refused(f"time column {time_column!r} row {first_row + row + 1}: "
                          f"{time[row]!r} is not a finite number")
        if state["last_time"] is not None:
            time_steps = np.diff(np.concatenate(([state["last_time"]], time)))
            offset = 1
        else:
            time_steps = np.diff(time)
            offset = 2
        if time_steps.size and not (time_steps > 0).all():
            row = int(np.argmax(~(time_steps > 0))) + offset + first_row
            raise Refused(f"time column {time_column!r} is not strictly increasing at row {row}")
        state["last_time"] = float(time[-1])
        seconds = time * unit
        if state["fs"] is None:
            if state["rows_in"] < 2:
                raise Refused("the log needs at least 2 rows")
            step = float(np.median(np.diff(seconds)))
            state["step"], state["fs"] = step, float(f"{1.0 / step:.9g}")
            if options.fs is not None and abs(options.fs - state["fs"]) > UNIFORM_TOLERANCE * options.fs:
                raise Refused(f"--fs {options.fs} Hz disagrees with time column {time_column!r} "
                              f"({state['fs']:.6g} Hz); check --time-unit")
        if options.resample is None:
            # time_steps holds the step from the previous chunk's last row too: a jump at
            # a chunk boundary is a jump like any other.
            all_steps = time_steps * unit
            spread = float(np.max(np.abs(all_steps - state["step"]))) / state["step"] if all_steps.size else 0.0
            if spread > UNIFORM_TOLERANCE:
                raise Refused(f"time column {time_column!r} is not uniformly sampled (steps vary by "
                              f"{100 * spread:.3g} % of {state['step']:.6g} s): pass --resample HZ")
        return seconds

    def _start(self) -> None:
        """At the first chunk: the rate the indicator sees (resampled or not), its windows, the columns."""
        options = self.options
        fs = options.fs if options.fs is not None else self.state["fs"]
        if options.resample is not None:
            if options.resample > MAX_UPSAMPLING * fs:
                raise Refused(f"--resample {options.resample:g} Hz is more than {MAX_UPSAMPLING:g} times the "
                              f"log's {fs:g} Hz (upsampling adds no information)")
            self.resampled_from, fs = fs, options.resample
        self.fs = fs
        self.detrend_window, self.window = _windows(options, fs)
        self.column_state = {name: _Column(name, self.detrend_window, self.window, options.estimator, options.gaps,
                                           options.max_gap)
                             for name in self.columns}

    def _usable_rows(self, block: dict[str, np.ndarray], size: int, final: bool) -> int:
        """How many of the block's rows to compute now: with ``interpolate``, not the last
        ``max_gap + 1`` of a chunk that is not the last, nor a short gap they would cut in two."""
        usable = size
        if self.options.gaps == "interpolate" and not final:
            usable = max(0, size - (self.options.max_gap + 1))
            moved = True
            while moved:
                moved = False
                for name in self.columns:
                    start = self.column_state[name].crossing_start(block[name], usable)
                    if start is not None:
                        usable, moved = start, True
        return usable

    def _keep_finite(self, name: str, ac1: np.ndarray) -> None:
        finite = ac1[np.isfinite(ac1)]
        if finite.size:
            self.medians_files[name].write(finite.astype(np.float64).tobytes())
            self.finite_counts[name] += finite.size
            self.bounds[name][0] = min(self.bounds[name][0], float(finite.min()))
            self.bounds[name][1] = max(self.bounds[name][1], float(finite.max()))

    def finish(self) -> dict[str, float]:
        """After the last chunk: the table closed, the windows checked against the rows, and each
        column's exact median AC1."""
        if self.writer is not None:
            self.writer.close()
        need = self.detrend_window + self.window - 1
        if self.state["rows_out"] < need:
            raise Refused(f"the indicator's window, D + W - 1 = {need} samples, is longer than the signal "
                          f"({self.state['rows_out']} rows)")
        for handle in self.medians_files.values():
            handle.close()
        medians = {}
        for index, name in enumerate(self.columns):
            if self.finite_counts[name] == 0:
                raise Refused(f"column {name!r} has no valid AC1: every window is constant after detrending"
                              + (" or shorter than D + W - 1 between gaps" if self.column_state[name].gaps.count else ""))
            medians[name] = _file_median(self.scratch / f"ac1_{index}.f64", self.finite_counts[name],
                                         *self.bounds[name])
        return medians

    def settings(self, log, medians: dict[str, float]) -> dict[str, Any]:
        """The JSON sidecar: what was read, how it was computed, and the medians."""
        options, time_column, columns, fs = self.options, self.time_column, self.columns, self.fs
        return {
            "source": os.path.abspath(options.signals),
            "input_format": getattr(log, "input_format", "parquet" if log.parquet else "csv"),
            "output_format": "parquet" if self.parquet_out else "csv",
            "columns": columns,
            "ac1_estimator": options.estimator,
            "detrend_window": self.detrend_window,
            "ac1_window": self.window,
            "variance_ddof": 1,
            "variance_of": "detrended signal",
            "sampling_rate_hz": fs,
            "detrend_cutoff_hz": ind.detrend_cutoff_hz(fs, self.detrend_window),
            "resampled_from_hz": self.resampled_from,
            "resampling": None if self.resampled_from is None else "linear interpolation onto a uniform grid",
            "time_column": time_column if time_column is not None else "time",
            "time_unit": options.time_unit if time_column is not None else "s",
            "rows_in": self.state["rows_in"],
            "rows_out": self.state["rows_out"],
            "gap_policy": options.gaps,
            "max_gap_rows": options.max_gap,
            "gaps": {name: self.column_state[name].gaps.report(options.gaps) for name in columns},
            "notes": log.notes,
            "median_ac1": medians,
        }

    def figure(self) -> Path | None:
        """The figure of the kept rows (signals and AC1) in `scratch`, or None when none was asked."""
        if self.plot is None:
            return None
        from mjcsd.plots.indicators import figure_format, plot_signals_and_ac1

        columns, kept = self.columns, self.plot.table()
        plot_temp = self.scratch / f"figure.{figure_format(self.options.plot)}"
        plot_signals_and_ac1(kept["__time"], {n: kept[f"s_{n}"] for n in columns},
                             {n: kept[f"a_{n}"] for n in columns}, path=plot_temp,
                             title=f"AC1 ({self.options.estimator}), D = {self.detrend_window}, W = {self.window}, "
                                   f"Fs = {self.fs:g} Hz")
        return plot_temp


def run(options: IndicatorOptions) -> dict[str, Any]:
    """Compute and write everything `options` asks for; returns the settings written to the sidecar.

    One pass over the log (`_Pass`), from the options' checks through the chunks to the atomic
    outputs: nothing is written where the outputs go until everything is computed."""
    output, plot_path = _check_options(options)
    log = _open_log(options, CSV_BLOCK_BYTES, CHUNK_ROWS)  # read here, when run is called
    time_column, columns = _choose_columns(log, options)
    read_columns = ([time_column] if time_column else []) + columns
    parquet_out = output.suffix.lower() in PARQUET_SUFFIXES
    settings_path = Path(_settings_path(str(output)))

    with contextlib.ExitStack() as stack:
        scratch = _scratch_folder(output, stack)
        one_pass = _Pass(options, time_column, columns, scratch, parquet_out, stack)
        chunk_rows = CHUNK_ROWS
        if options.detrend_window and options.window:
            chunk_rows = max(CHUNK_ROWS, 4 * (options.detrend_window + options.window))
        chunks = log.chunks(read_columns, chunk_rows)
        upcoming = next(chunks, None)
        if upcoming is None:
            raise Refused(f"{options.signals} has no data rows")
        while upcoming is not None:
            chunk = upcoming
            upcoming = next(chunks, None)
            one_pass.add(chunk, final=upcoming is None)
        settings = one_pass.settings(log, one_pass.finish())
        settings_temp = scratch / "settings.json"
        settings_temp.write_text(json.dumps(settings, indent=2) + "\n")
        plot_temp = one_pass.figure()
        # everything is computed: put the files in place
        _put_in_place(((one_pass.table_temp, output), (settings_temp, settings_path), (plot_temp, plot_path)))
    return settings


def _resample(state: dict[str, Any], seconds: np.ndarray, signals: dict[str, np.ndarray], rate: float,
              final: bool) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """This chunk's points of the uniform grid t0 + k / rate, interpolated linearly (the previous
    chunk's last sample joins the two, so the result equals one interpolation over the whole log)."""
    if state["t0"] is None:
        state["t0"] = float(seconds[0])
    t0 = state["t0"]
    previous = state["previous"]
    if previous is not None:
        seconds_all = np.concatenate(([previous[0]], seconds))
        signals_all = {name: np.concatenate(([previous[1][name]], values)) for name, values in signals.items()}
    else:
        seconds_all, signals_all = seconds, signals
    span = (seconds_all[-1] - t0) * rate
    last_k = int(math.floor(span * (1 + 1e-12))) if final else int(math.floor(span))
    if not final and t0 + last_k / rate > seconds_all[-1]:
        last_k -= 1
    grid = t0 + np.arange(state["next_k"], last_k + 1) / rate
    state["next_k"] = last_k + 1
    state["previous"] = (float(seconds[-1]), {name: float(values[-1]) for name, values in signals.items()})
    return grid, {name: np.interp(grid, seconds_all, values) for name, values in signals_all.items()}
