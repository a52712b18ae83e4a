"""Reading a log chunk by chunk: a CSV or Parquet table (`_Log`, pyarrow's streaming readers) or a
blackbox / ULog flight log (`_FlightLogTable`), and the choice of its time and signal columns.

The sizes of the reads (the CSV reader's block, a Parquet file's row batches) are the caller's:
`mjcsd.indicator_command.run` passes its `CSV_BLOCK_BYTES` and `CHUNK_ROWS`."""

from __future__ import annotations

import contextlib
from typing import Iterator

import numpy as np

from mjcsd.indicator_command.options import TIME_COLUMNS, IndicatorOptions, Refused

PARQUET_SUFFIXES = (".parquet", ".pq")


def _is_parquet(path: str) -> bool:
    if path.lower().endswith(PARQUET_SUFFIXES):
        return True
    with contextlib.suppress(OSError):
        with open(path, "rb") as handle:
            return handle.read(4) == b"PAR1"
    return False


class _Log:
    """A CSV or Parquet log: its column names and a chunk iterator of float64 columns, read in
    CSV blocks of `block_bytes` or Parquet row batches of `batch_rows`."""

    def __init__(self, path: str, block_bytes: int, batch_rows: int):
        self.path = path
        self.block_bytes, self.batch_rows = block_bytes, batch_rows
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
            reader = pacsv.open_csv(self.path, read_options=pacsv.ReadOptions(block_size=self.block_bytes))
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
            batches = self._file.iter_batches(batch_size=self.batch_rows, columns=raw)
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
                    reader = pacsv.open_csv(self.path, read_options=pacsv.ReadOptions(block_size=self.block_bytes),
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
        reader = pacsv.open_csv(self.path, read_options=pacsv.ReadOptions(block_size=self.block_bytes),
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


def _open_log(options: IndicatorOptions, block_bytes: int, batch_rows: int):
    if _is_flight_log(options.signals):
        return _FlightLogTable(options)
    if options.log_index is not None:
        raise Refused("--log-index is for flight logs (.BFL/.BBL/.TXT blackbox, .ulg); "
                      f"{options.signals} is a table")
    return _Log(options.signals, block_bytes, batch_rows)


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
