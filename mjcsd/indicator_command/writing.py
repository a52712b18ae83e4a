"""The outputs: the table's rows appended chunk by chunk (`_write_rows`), the rows kept for the
figure (`_Stride`), and the scratch folder whose files are renamed onto the outputs only once
everything is computed (`_scratch_folder`, `_put_in_place`)."""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from mjcsd.indicator_command.reading import _concatenate

PLOT_POINTS = 200_000  # rows kept (evenly strided) for the figure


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
