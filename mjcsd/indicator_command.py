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

Length: over 600 lines because reading a log of any length in chunks, its gaps, the exact bounded-
memory median and the atomic outputs share the chunk bookkeeping; docs/indicator-command.md
describes it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from mjcsd import indicators as ind
from mjcsd.io import check_output_file

CHUNK_ROWS = 1 << 18  # rows per computed chunk (at least; more for long windows)
CSV_BLOCK_BYTES = 1 << 20  # pyarrow's CSV reader block: it reads ~35 blocks ahead, so this bounds its memory
MAX_WINDOW = 1_000_000  # samples of D or W: a chunk holds a few windows, ~8 MB per column each
MAX_UPSAMPLING = 10.0  # --resample at most this multiple of the log's rate (more adds no information)
MAX_REPORTED_GAPS = 10_000  # gap lengths listed per column in the JSON sidecar
PLOT_POINTS = 200_000  # rows kept (evenly strided) for the figure
TIME_COLUMNS = ("time", "t", "timestamp")
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
UNIFORM_TOLERANCE = 0.01  # sampling steps may jitter by this fraction before a log counts as non-uniform
GAP_POLICIES = ("error", "break", "interpolate")
PARQUET_SUFFIXES = (".parquet", ".pq")


class Refused(Exception):
    """Bad input: the command (`mjcsd.cli.indicators`) ends with ``<prog>: error: <message>`` and exit code 2."""


# --- options -----------------------------------------------------------------------------------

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


# --- reading -----------------------------------------------------------------------------------

def _is_parquet(path: str) -> bool:
    if path.lower().endswith(PARQUET_SUFFIXES):
        return True
    with contextlib.suppress(OSError):
        with open(path, "rb") as handle:
            return handle.read(4) == b"PAR1"
    return False


class _Log:
    """A CSV or Parquet log: its column names and a chunk iterator of float64 columns."""

    def __init__(self, path: str):
        self.path = path
        self.parquet = _is_parquet(path)
        self.notes: list[str] = []
        if self.parquet:
            import pyarrow.parquet as pq

            try:
                self._file = pq.ParquetFile(path)
            except Exception as error:  # noqa: BLE001 - pyarrow raises several types for a bad file
                raise Refused(f"{path}: not a readable Parquet file ({_first_line(error)})") from None
            schema = self._file.schema_arrow
            self.raw_names = list(schema.names)
            self._types = {name: schema.field(index).type for index, name in enumerate(schema.names)}
            self.rows_hint = self._file.metadata.num_rows
        else:
            self._open_csv_schema()
        self.names = [str(name).strip() for name in self.raw_names]
        # One check for both formats (a Parquet schema may repeat a name too): the names are looked
        # up by name from here on, so a repeated one (also one that differs only in surrounding
        # spaces) would pick one of its columns silently, or fail deep inside.
        repeated = sorted({name for name in self.names if self.names.count(name) > 1})
        if repeated:
            listed = ", ".join(repr(name) for name in repeated[:5]) + (", ..." if len(repeated) > 5 else "")
            raise Refused(f"{path}: repeated column names in the header ({listed}; names are compared without "
                          "surrounding spaces): rename them")
        self._raw = dict(zip(self.names, self.raw_names))

    def _open_csv_schema(self) -> None:
        import pyarrow as pa
        import pyarrow.csv as pacsv

        try:
            reader = pacsv.open_csv(self.path, read_options=pacsv.ReadOptions(block_size=CSV_BLOCK_BYTES))
            try:
                self._first = reader.read_next_batch()
            except StopIteration:
                self._first = None
            self.raw_names = list(reader.schema.names)  # decoded here: a header that is not UTF-8 fails here
        except UnicodeDecodeError as error:
            raise Refused(f"{self.path}: not a UTF-8 CSV ({_first_line(error)}); save it as UTF-8") from None
        except (pa.ArrowInvalid, OSError) as error:
            raise Refused(f"{self.path}: not a readable CSV ({_first_line(error)})") from None
        self._types = {name: reader.schema.field(index).type for index, name in enumerate(self.raw_names)}
        self.rows_hint = None

    def is_numeric(self, name: str) -> bool:
        import pyarrow as pa

        kind = self._types[self._raw[name]]
        return pa.types.is_integer(kind) or pa.types.is_floating(kind) or pa.types.is_null(kind) \
            or pa.types.is_decimal(kind)

    def text_column_problem(self, name: str) -> str | None:
        """For a text column of a CSV: None if no cell of its first block is a number (a text
        column), else where the first text cell among numbers is."""
        if self.parquet or self._first is None:
            return None
        import pandas as pd

        values = self._first.column(self._raw[name]).to_pandas()
        numbers = pd.to_numeric(values, errors="coerce")
        if numbers.notna().sum() == 0:
            return None
        bad = numbers.isna() & values.notna()
        row = int(np.argmax(bad.to_numpy()))
        return f"column {name!r} row {row + 1}: value is not a number ({values.iloc[row]!r})"

    def chunks(self, columns: list[str], rows: int) -> Iterator[dict[str, np.ndarray]]:
        """Chunks of at least `rows` rows (the last may be shorter): {name: float64 array}."""
        pending: list[dict[str, np.ndarray]] = []
        count = 0
        for batch in self._batches(columns):
            pending.append(batch)
            count += len(next(iter(batch.values())))
            if count >= rows:
                yield _concatenate(pending)
                pending, count = [], 0
        if pending:
            yield _concatenate(pending)

    def _batches(self, columns: list[str]) -> Iterator[dict[str, np.ndarray]]:
        import pyarrow as pa

        raw = [self._raw[name] for name in columns]
        if self.parquet:
            for name in columns:
                if not self.is_numeric(name):
                    what = "time column" if name == getattr(self, "time_column", None) else "column"
                    raise Refused(f"{what} {name!r} of {self.path} is not numeric ({self._types[self._raw[name]]})")
            rows = 0
            batches = self._file.iter_batches(batch_size=CHUNK_ROWS, columns=raw)
            while True:
                try:
                    batch = next(batches)
                except StopIteration:
                    return
                except Exception as error:  # noqa: BLE001 - a damaged row group: pyarrow raises several types
                    raise Refused(f"{self.path}: unreadable after row {rows} ({_first_line(error)})") from None
                rows += batch.num_rows
                yield {name: _floats(batch.column(index)) for index, name in enumerate(columns)}
        import pyarrow.csv as pacsv

        convert = pacsv.ConvertOptions(include_columns=raw, column_types={name: pa.float64() for name in raw})
        rows = 0
        reader = None
        while True:
            try:
                if reader is None:  # opening reads (and converts) the first block already
                    reader = pacsv.open_csv(self.path, read_options=pacsv.ReadOptions(block_size=CSV_BLOCK_BYTES),
                                            convert_options=convert)
                batch = reader.read_next_batch()
            except StopIteration:
                return
            except (pa.ArrowInvalid, OSError) as error:
                try:
                    where = self._locate_bad_cell(columns, rows)
                except (pa.ArrowInvalid, OSError):  # not a bad number but a bad row (wrong number of fields)
                    where = None
                raise Refused(where or f"{self.path}: unreadable after data row {rows} ({_first_line(error)})") from None
            rows += batch.num_rows
            yield {name: _floats(batch.column(index)) for index, name in enumerate(columns)}

    def _locate_bad_cell(self, columns: list[str], start: int) -> str | None:
        """The first cell at or after data row `start` that is not a number (the error path only)."""
        import pandas as pd
        import pyarrow as pa
        import pyarrow.csv as pacsv

        raw = [self._raw[name] for name in columns]
        convert = pacsv.ConvertOptions(include_columns=raw, column_types={name: pa.string() for name in raw},
                                       strings_can_be_null=True)
        reader = pacsv.open_csv(self.path, read_options=pacsv.ReadOptions(block_size=CSV_BLOCK_BYTES),
                                convert_options=convert)
        offset = 0
        for batch in reader:
            for index, name in enumerate(columns):
                values = batch.column(index).to_pandas()
                bad = pd.to_numeric(values, errors="coerce").isna() & values.notna()
                if bad.any():
                    row = int(np.argmax(bad.to_numpy()))
                    what = "time column" if name == getattr(self, "time_column", None) else "column"
                    return f"{what} {name!r} row {offset + row + 1}: value is not a number ({values.iloc[row]!r})"
            offset += batch.num_rows
        return None


def _floats(column) -> np.ndarray:
    import pyarrow as pa
    import pyarrow.compute as pc

    if not pa.types.is_float64(column.type):
        column = pc.cast(column, pa.float64())
    return np.asarray(column.to_numpy(zero_copy_only=False), dtype=np.float64)


def _concatenate(parts: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    if len(parts) == 1:
        return parts[0]
    return {name: np.concatenate([part[name] for part in parts]) for name in parts[0]}


def _first_line(error: BaseException) -> str:
    text = str(error).strip().splitlines()
    return text[0] if text else type(error).__name__


class _FlightLogTable:
    """A blackbox or ULog flight log (`mjcsd.logs`) in `_Log`'s place: its fields in SI units,
    ``time`` in seconds, in chunks."""

    parquet = False
    _first = None
    rows_hint = None

    def __init__(self, options: IndicatorOptions):
        from mjcsd import logs

        self.path = options.signals
        try:
            file_logs = logs.read_log(options.signals)
            if options.log_index is None and len(file_logs) > 1:
                raise Refused(f"{options.signals} holds {len(file_logs)} logs: pass --log-index 0 to "
                              f"{len(file_logs) - 1}")
            self.log = logs.pick_log(file_logs, options.log_index or 0)
        except logs.LogError as error:
            raise Refused(str(error)) from None
        if options.time_unit != "s":
            raise Refused(f"a flight log's time is in seconds; drop --time-unit {options.time_unit}")
        self.input_format = self.log.kind
        self.names = ["time"] + [name for name in self.log.fields if name != "time"]
        self.raw_names = self.names
        self._raw = dict(zip(self.names, self.names))
        self.notes = [] if self.log.damage.clean else [f"{options.signals}: {self.log.damage.summary()}"]

    def is_numeric(self, name: str) -> bool:
        return True

    def text_column_problem(self, name: str) -> str | None:
        return None

    def chunks(self, columns: list[str], rows: int) -> Iterator[dict[str, np.ndarray]]:
        values = {name: self.log.time_s if name == "time" else self.log.column(name) for name in columns}
        for start in range(0, len(self.log), max(rows, 1)):
            yield {name: column[start:start + rows] for name, column in values.items()}


def _is_flight_log(path: str) -> bool:
    from mjcsd import logs

    if path.lower().endswith(logs.BLACKBOX_SUFFIXES[:2] + logs.ULOG_SUFFIXES):
        return True
    with contextlib.suppress(OSError):
        with open(path, "rb") as handle:
            head = handle.read(1 << 16)
        return head.startswith(logs.ULOG_MAGIC) or b"H Product:Blackbox flight data recorder" in head
    return False


def _open_log(options: IndicatorOptions):
    if _is_flight_log(options.signals):
        return _FlightLogTable(options)
    if options.log_index is not None:
        raise Refused("--log-index is for flight logs (.BFL/.BBL/.TXT blackbox, .ulg); "
                      f"{options.signals} is a table")
    return _Log(options.signals)


def _choose_columns(log: _Log, options: IndicatorOptions) -> tuple[str | None, list[str]]:
    time_column = options.time_column
    if time_column is not None and time_column not in log.names:
        raise Refused(f"time column {time_column!r} is not in {options.signals}")
    if time_column is None:
        lowered = {name.lower(): name for name in log.names}
        time_column = next((lowered[c] for c in TIME_COLUMNS if c in lowered), None)
    log.time_column = time_column
    if options.columns:
        missing = [name for name in options.columns if name not in log.names]
        if missing:
            raise Refused(f"column(s) {', '.join(missing)} not in {options.signals} (it has: {', '.join(log.names)})")
        if time_column in options.columns:
            raise Refused(f"--columns: {time_column!r} is the time column (its AC1 says nothing); name the "
                          "signals, or pass --time-column for another time column")
        for name in options.columns:
            if not log.is_numeric(name):
                problem = log.text_column_problem(name)
                if problem is None and not log.parquet and log._first is not None:
                    values = log._first.column(log._raw[name]).to_pandas()
                    problem = f"column {name!r} row 1: value is not a finite number ({values.iloc[0]!r})"
                raise Refused(problem or f"column {name!r} is not numeric")
        return time_column, list(options.columns)
    columns = []
    for name in log.names:
        if name == time_column:
            continue
        if log.is_numeric(name):
            columns.append(name)
            continue
        problem = log.text_column_problem(name)
        if problem:  # numbers with a text cell: a damaged log, never a column silently dropped
            raise Refused(problem)
        log.notes.append(f"column {name!r} is not numeric, left out")
    if not columns:
        raise Refused(f"{options.signals} has no numeric signal column")
    return time_column, columns


# --- gaps and the indicator, chunk by chunk ------------------------------------------------------

class _Gaps:
    """Gap bookkeeping of one column across chunks (runs of NaN)."""

    def __init__(self) -> None:
        self.count = 0
        self.missing = 0
        self.longest = 0
        self.lengths: list[int] = []
        self.filled = 0
        self.filled_rows = 0
        self.open_run = 0  # length of a gap still open at the end of the rows seen

    def close_run(self, length: int, filled: bool) -> None:
        self.count += 1
        self.missing += length
        self.longest = max(self.longest, length)
        if len(self.lengths) < MAX_REPORTED_GAPS:
            self.lengths.append(length)
        if filled:
            self.filled += 1
            self.filled_rows += length

    def report(self, policy: str) -> dict[str, Any]:
        out = {"gaps": self.count, "missing_rows": self.missing, "longest_gap_rows": self.longest,
               "gap_lengths_rows": self.lengths}
        if self.count > len(self.lengths):
            out["gap_lengths_truncated_to"] = MAX_REPORTED_GAPS
        if policy == "interpolate":
            out["interpolated_gaps"], out["interpolated_rows"] = self.filled, self.filled_rows
        return out


def _runs(missing: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Starts and ends (exclusive) of the runs of True in a boolean array."""
    if not missing.any():
        empty = np.empty(0, dtype=np.int64)
        return empty, empty
    padded = np.concatenate(([False], missing, [False])).astype(np.int8)
    change = np.flatnonzero(np.diff(padded))
    return change[0::2], change[1::2]


class _Column:
    """The indicator of one column over consecutive chunks: the carried samples and the gaps."""

    def __init__(self, name: str, detrend_window: int, window: int, estimator: str, policy: str,
                 max_gap: int | None):
        self.name = name
        self.detrend_window, self.window, self.estimator = detrend_window, window, estimator
        self.policy, self.max_gap = policy, max_gap
        self.carry = np.empty(0)
        self.span = detrend_window + window - 2  # samples of history an output needs
        self.gaps = _Gaps()
        self.last_finite: float | None = None  # the value before the rows to come (for interpolation)

    def crossing_start(self, values: np.ndarray, usable: int) -> int | None:
        """Start of a gap short enough to fill that `usable` would cut in two (else None)."""
        if usable <= 0 or usable >= len(values) or np.isfinite(values[usable - 1]) or np.isfinite(values[usable]):
            return None
        start = usable - 1
        while start > 0 and not np.isfinite(values[start - 1]):
            start -= 1
        end = usable
        while end < len(values) and not np.isfinite(values[end]):
            end += 1
        length = end - start + (self.gaps.open_run if start == 0 else 0)
        return start if length <= self.max_gap else None

    def fill(self, values: np.ndarray, usable: int, final: bool, first_row: int) -> np.ndarray:
        """Apply the gap policy to rows ``[0, usable)`` of a block; the rows after it come again
        with the next block.  `final`: the block ends the log.  `first_row` (0-based) is the block's
        first row, for messages.  Returns the rows ``[0, usable)``, filled where the policy fills."""
        part = values[:usable]
        finite = np.isfinite(part)
        if finite.all():
            if usable and self.gaps.open_run:
                self.gaps.close_run(self.gaps.open_run, False)
                self.gaps.open_run = 0
            if usable:
                self.last_finite = float(part[-1])
            return part
        infinite = np.isinf(part)
        if infinite.any():
            row = int(np.argmax(infinite))
            raise Refused(f"column {self.name!r} row {first_row + row + 1}: value is not a finite number "
                          f"({part[row]!r})")
        if self.policy == "error":
            row = int(np.argmax(~finite))
            raise Refused(f"column {self.name!r} row {first_row + row + 1}: value is missing (NaN); "
                          "pass --gaps break or --gaps interpolate for a log with dropouts")
        if finite[0] and self.gaps.open_run:
            self.gaps.close_run(self.gaps.open_run, False)
            self.gaps.open_run = 0
        part = part.copy()
        starts, ends = _runs(~np.isfinite(values))
        for start, end in zip(starts.tolist(), ends.tolist()):
            if start >= usable:
                break
            continued = start == 0 and self.gaps.open_run > 0
            length = end - start + (self.gaps.open_run if start == 0 else 0)
            if end > usable or (end == len(values) and not final):
                self.gaps.open_run = usable - start + (self.gaps.open_run if start == 0 else 0)
                continue  # goes on past the rows handled now: counted when it ends
            left = (self.last_finite if start == 0 else float(values[start - 1])) if not continued else None
            closed = end < len(values)
            filled = (self.policy == "interpolate" and closed and left is not None and length <= self.max_gap)
            if filled:
                right = float(values[end])
                steps = np.arange(1, end - start + 1) / (end - start + 1)
                part[start:end] = left + (right - left) * steps
            self.gaps.close_run(length, filled)
            if start == 0:
                self.gaps.open_run = 0
        if usable and np.isfinite(part[-1]):
            self.last_finite = float(part[-1])
        return part

    def indicators(self, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """AC1 and variance of `values` (NaN where missing), continuing from the carried samples.

        With gaps, the whole block is computed at once with each missing sample replaced by the
        last value before it (any finite value would do: no output that is kept sees it), and
        every output whose D - 1 + W - 1 samples of history hold a missing one is set to NaN: the
        same as computing each stretch between gaps on its own, with its own warm-up.
        """
        x = np.concatenate((self.carry, values)) if len(self.carry) else values
        missing = ~np.isfinite(x)
        skip = len(x) - len(values)
        if len(x) < self.span + 1 or missing.all():
            ac1 = variance = np.full(len(x), np.nan)
        else:
            filled = x
            if missing.any():
                index = np.where(missing, 0, np.arange(len(x)))
                np.maximum.accumulate(index, out=index)
                filled = x[index]
                filled[: int(np.argmax(~missing))] = x[~missing][0]  # leading gap: the first value
            detrended = ind.moving_average_detrend(filled, self.detrend_window)  # once, for both
            ac1 = ind.rolling_ac1(detrended, self.window, self.estimator)
            variance = ind.rolling_variance(detrended, self.window)
            if missing.any():
                counts = np.concatenate(([0], np.cumsum(missing)))
                ends = np.arange(1, len(x) + 1)
                touched = counts[ends] - counts[np.maximum(ends - self.span - 1, 0)] > 0
                ac1[touched] = np.nan
                variance[touched] = np.nan
        tail_start = int(np.flatnonzero(missing)[-1]) + 1 if missing.any() else 0
        tail = x[tail_start:]
        self.carry = tail[len(tail) - self.span:].copy() if len(tail) > self.span else tail.copy()
        return ac1[skip:], variance[skip:]


# --- exact median with bounded memory ----------------------------------------------------------

def _file_median(path: Path, count: int, low: float, high: float) -> float:
    """Exact median of the `count` float64 values in `path` (between `low` and `high`), reading it
    in chunks: bucket counts locate the middle ranks, then only their buckets are loaded."""
    if count == 0:
        return math.nan
    ranks = sorted({(count - 1) // 2, count // 2})
    values = [_select(path, rank, low, high) for rank in ranks]
    return float(sum(values) / len(values))


def _select(path: Path, rank: int, low: float, high: float, budget: int = 4_000_000) -> float:
    """The value of 0-based `rank` in sorted order of the file's values, all in [low, high].

    Each pass counts the values in 4096 buckets over [low, high]; the bucket holding the rank is
    loaded and partitioned once it holds at most `budget` values, else the range narrows to the
    smallest and largest value in that bucket (so a bucket of one repeated value ends the search).
    """
    below = 0  # values below the current range
    bins = 4096
    while True:
        if low == high:
            return low
        edges = np.linspace(low, high, bins + 1)
        counts = np.zeros(bins, dtype=np.int64)
        for block in _blocks(path):
            counts += np.histogram(block[(block >= low) & (block <= high)], bins=edges)[0]
        cumulative = np.cumsum(counts)
        target = rank - below
        index = int(np.searchsorted(cumulative, target, side="right"))
        before = int(cumulative[index - 1]) if index else 0
        lo, hi = float(edges[index]), float(edges[index + 1])

        def in_bucket(block: np.ndarray) -> np.ndarray:
            # np.histogram's buckets are half-open except the last, which holds its right edge
            upper = block <= hi if index == bins - 1 else block < hi
            return block[(block >= lo) & upper]

        if counts[index] <= budget:
            chosen = np.concatenate([in_bucket(block) for block in _blocks(path)] or [np.empty(0)])
            return float(np.partition(chosen, target - before)[target - before])
        below += before
        low, high = math.inf, -math.inf
        for block in _blocks(path):
            part = in_bucket(block)
            if part.size:
                low, high = min(low, float(part.min())), max(high, float(part.max()))


def _blocks(path: Path, rows: int = 1 << 20) -> Iterator[np.ndarray]:
    with open(path, "rb") as handle:
        while True:
            data = handle.read(rows * 8)
            if not data:
                return
            yield np.frombuffer(data, dtype=np.float64)


# --- the command -------------------------------------------------------------------------------

class _Stride:
    """Every k-th row for the figure, k doubling so that at most ~2 `PLOT_POINTS` rows are kept."""

    def __init__(self) -> None:
        self.step, self.seen, self.parts = 1, 0, []
        self.kept = 0

    def add(self, table: dict[str, np.ndarray]) -> None:
        n = len(next(iter(table.values())))
        first = (-self.seen) % self.step
        picked = {name: values[first::self.step].copy() for name, values in table.items()}
        self.parts.append(picked)
        self.kept += len(next(iter(picked.values())))
        self.seen += n
        if self.kept > 2 * PLOT_POINTS:
            merged = _concatenate(self.parts)
            self.parts = [{name: values[::2] for name, values in merged.items()}]
            self.kept = len(next(iter(self.parts[0].values())))
            self.step *= 2

    def table(self) -> dict[str, np.ndarray]:
        return _concatenate(self.parts)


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


def _scratch_folder(output: Path, stack: contextlib.ExitStack) -> Path:
    """A scratch folder in the nearest existing folder of the output (one file system, so the final
    renames are atomic; missing folders are created only once everything is computed), removed
    when `stack` closes."""
    existing = output.parent.absolute()
    while not existing.exists():
        existing = existing.parent
    scratch = Path(tempfile.mkdtemp(dir=existing, prefix=".mjcsd-indicators."))
    stack.callback(shutil.rmtree, scratch, True)
    return scratch


def _put_in_place(moves: tuple[tuple[Path | None, Path | None], ...]) -> None:
    """Every computed file renamed onto its target (the targets' folders created first)."""
    for _, target in moves:
        if target is not None:
            target.parent.mkdir(parents=True, exist_ok=True)
    for temp, target in moves:
        if temp is not None:
            os.chmod(temp, 0o644)
            os.replace(temp, target)


def run(options: IndicatorOptions) -> dict[str, Any]:
    """Compute and write everything `options` asks for; returns the settings written to the sidecar.

    One pass over the log (`_Pass`), from the options' checks through the chunks to the atomic
    outputs: nothing is written where the outputs go until everything is computed."""
    output, plot_path = _check_options(options)
    log = _open_log(options)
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


def _write_rows(writer, path: Path, columns: dict[str, np.ndarray], parquet: bool):
    import pyarrow as pa

    table = pa.table(columns)
    if writer is None:
        if parquet:
            import pyarrow.parquet as pq

            writer = pq.ParquetWriter(path, table.schema)
        else:
            import pyarrow.csv as pacsv

            try:
                options = pacsv.WriteOptions(quoting_style="none")
                writer = pacsv.CSVWriter(path, table.schema, write_options=options)
                writer.write_table(table.slice(0, 0))
            except pa.ArrowInvalid:  # a column name that needs quotes
                writer = pacsv.CSVWriter(path, table.schema)
    writer.write_table(table)
    return writer
