"""Random logs for the indicator command's fuzz test (`tests/test_commands.py`): CSV and Parquet files
of random header names, cell types, encodings, delimiters, line endings and sizes, and random flag
sets, all drawn from a seeded generator.  Run alone (``python tests/_indicator_fuzz.py N SEED``) it
prints every case that ends in anything but exit 0 or a one-line refusal (exit 2)."""

from __future__ import annotations

import contextlib
import io
import math
import sys
from pathlib import Path

import numpy as np

NAMES = ["time", "t", "Time", "timestamp", "x", "y", "gyro_x", " x", "x ", "", "ä", "a,b", 'q"uote', "1", "nan",
         "a" * 300, "new\nline", "tab\tname", "😀", "time"]
TEXT = ["abc", "", "NaN", "nan", "inf", "-inf", "1e400", "True", "0x10", "1,5", " 3 ", "\u00e9", "null", "1e-320"]
ENCODINGS = ["utf-8", "utf-8-sig", "latin-1", "utf-16", "cp1252"]
DELIMITERS = [",", ",", ",", ";", "\t", "|"]
ENDINGS = ["\n", "\n", "\r\n", "\r"]


def _cell(rng: np.random.Generator, kind: str, row: int, odd: float = 0.01) -> str:
    if kind == "time":
        return repr(row / 100.0) if rng.random() >= odd else repr(float(rng.uniform(0, 1)))
    if kind == "float":
        return repr(float(rng.standard_normal())) if rng.random() >= 2 * odd else str(rng.choice(TEXT))
    if kind == "int":
        return str(int(rng.integers(-10**6, 10**6)))
    if kind == "huge":
        return repr(float(rng.choice([1e308, -1e308, 5e-324, 0.0])))
    if kind == "text":
        return str(rng.choice(TEXT))
    return ""  # "empty"


def _layout(rng: np.random.Generator, sane: bool) -> tuple[list[str], list[str], int]:
    """Names, kinds and rows of a log: `sane`, a time column and float signals with at most one
    odd name (so that most runs get through to the computation); else anything."""
    if sane:
        names, kinds = ["time", "x", "y"][: int(rng.integers(2, 4))], ["time", "float", "float"]
        if rng.random() < 0.3:
            names[int(rng.integers(0, len(names)))] = str(rng.choice(NAMES))
        return names, kinds[: len(names)], int(rng.choice([40, 200, 1500]))
    columns = int(rng.integers(0, 6))
    names = [str(rng.choice(NAMES)) for _ in range(columns)]
    kinds = [str(rng.choice(["time", "float", "float", "int", "huge", "text", "empty"])) for _ in range(columns)]
    return names, kinds, int(rng.choice([0, 1, 2, 3, 10, 50, 400, 2000]))


def csv_bytes(rng: np.random.Generator, sane: bool = False) -> bytes:
    """A random CSV: header of random names, columns of random kinds, random encoding and layout."""
    names, kinds, rows = _layout(rng, sane)
    delimiter, ending = (",", "\n") if sane else (str(rng.choice(DELIMITERS)), str(rng.choice(ENDINGS)))
    lines = [delimiter.join(_quote(name, delimiter) for name in names)] if rng.random() > 0.05 else []
    odd = (0.0 if rng.random() < 0.7 else 1.0 / max(rows, 1)) if sane else 0.01  # sane: one odd cell at most
    for row in range(rows):
        cells = [_cell(rng, kind, row, odd) for kind in kinds]
        if cells and rng.random() < odd / 2:
            cells = cells[:-1]  # a short row
        lines.append(delimiter.join(cells))
    text = ending.join(lines) + (ending if rng.random() > 0.3 else "")
    encoding = "utf-8" if sane else str(rng.choice(ENCODINGS))
    data = text.encode(encoding, errors="replace")
    if not sane and rng.random() < 0.05:  # garbage: truncated, or random bytes
        data = data[: int(rng.integers(0, max(1, len(data))))] if rng.random() < 0.5 else bytes(
            rng.integers(0, 256, int(rng.integers(0, 400)), dtype=np.uint8))
    return data


def _quote(name: str, delimiter: str) -> str:
    if any(character in name for character in (delimiter, '"', "\n", "\r")):
        return '"' + name.replace('"', '""') + '"'
    return name


def parquet_bytes(rng: np.random.Generator, sane: bool = False) -> bytes:
    """A random Parquet file: random names (repeats allowed, as Parquet allows), types and row counts."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    if sane:
        layout_names, layout_kinds, rows = _layout(rng, True)
    else:
        rows = int(rng.choice([0, 1, 2, 10, 300, 3000]))
        layout_names = [str(rng.choice(NAMES)) for _ in range(int(rng.integers(1, 5)))]
        layout_kinds = [str(rng.choice(["time", "float", "float32", "int", "bool", "text", "null", "timestamp",
                                        "list", "dictionary", "decimal"])) for _ in layout_names]
    names, arrays = [], []
    for name, kind in zip(layout_names, layout_kinds):
        names.append(name)
        if kind == "time":
            array = pa.array(np.arange(rows) / 100.0)
        elif kind == "float":
            values = rng.standard_normal(rows)
            values[rng.random(rows) < 0.01] = np.nan
            array = pa.array(values)
        elif kind == "float32":
            array = pa.array(rng.standard_normal(rows).astype(np.float32))
        elif kind == "int":
            array = pa.array(rng.integers(-1000, 1000, rows))
        elif kind == "bool":
            array = pa.array(rng.random(rows) < 0.5)
        elif kind == "text":
            array = pa.array([str(rng.choice(TEXT)) for _ in range(rows)])
        elif kind == "null":
            array = pa.nulls(rows)
        elif kind == "timestamp":
            array = pa.array(np.arange(rows).astype("datetime64[ms]"))
        elif kind == "list":
            array = pa.array([[float(row)] for row in range(rows)])
        elif kind == "dictionary":
            array = pa.array([str(rng.choice(["a", "b"])) for _ in range(rows)]).dictionary_encode()
        else:
            import decimal

            array = pa.array([decimal.Decimal(row) / 100 for row in range(rows)], type=pa.decimal128(10, 2))
        arrays.append(array)
    table = pa.Table.from_arrays(arrays, names=names)
    buffer = io.BytesIO()
    pq.write_table(table, buffer)
    data = buffer.getvalue()
    if not sane and rng.random() < 0.05:
        data = data[: int(rng.integers(0, len(data)))]
    return data


def flags(rng: np.random.Generator, names: list[str], sane: bool = False) -> list[str]:
    """A random flag set: the sampling rate or a time column, windows or a cut-off, gaps, resampling."""
    argv: list[str] = []
    if rng.random() < (0.3 if sane else 0.6):
        argv += ["--fs", str(rng.choice(["100"] if sane else ["100", "1000", "0.5", "1e9"]))]
    if rng.random() < (0.2 if sane else 0.5):
        argv += ["--cutoff", str(rng.choice(["5", "20"] if sane else ["1", "5", "20", "1e-6"]))]
    else:
        argv += ["--detrend-window", str(rng.choice(["2", "4"] if sane else ["1", "2", "5", "50"]))]
        if rng.random() < 0.5:
            argv += ["--window", str(rng.choice(["3", "8", "20"] if sane else ["3", "8", "40", "5000"]))]
    if names and rng.random() < 0.3:
        picked = [name for name in names if name.strip() and "," not in name][:2]
        if picked:
            argv += ["--columns", ",".join(picked)]
    if names and rng.random() < 0.2:
        argv += ["--time-column", str(rng.choice(names)).strip() or "t"]
    if rng.random() < 0.3:
        argv += ["--gaps", str(rng.choice(["error", "break", "interpolate"]))]
        if argv[-1] == "interpolate" and rng.random() < 0.8:
            argv += ["--max-gap", "3"]
    if rng.random() < 0.15:
        argv += ["--resample", str(rng.choice(["50", "200"] if sane else ["50", "200", "2000"]))]
    if rng.random() < 0.1:
        argv += ["--estimator", "acf"]
    return argv


def case(rng: np.random.Generator, folder: Path) -> list[str]:
    """Write one random log into `folder` and return the command's arguments for it."""
    parquet, sane = rng.random() < 0.35, rng.random() < 0.5
    path = folder / ("log.parquet" if parquet else "log.csv")
    path.write_bytes(parquet_bytes(rng, sane) if parquet else csv_bytes(rng, sane))
    output = folder / ("out.parquet" if rng.random() < 0.2 else "out.csv")
    argv = [str(path), *flags(rng, NAMES[:6], sane), "--output", str(output)]
    if rng.random() < 0.1:
        argv += ["--plot", str(folder / "plot.png")]
    return argv


def run_case(argv: list[str]) -> tuple[int, str]:
    """Run the command in this process: (exit code, stderr).  Anything but SystemExit propagates."""
    from mjcsd.cli.indicators import main

    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            code = main(argv)
        except SystemExit as exit_:
            code = exit_.code if isinstance(exit_.code, int) else (0 if exit_.code is None else 1)
    return int(code or 0), err.getvalue()


if __name__ == "__main__":
    import tempfile
    import traceback

    count, seed = int(sys.argv[1]), int(sys.argv[2])
    rng = np.random.default_rng(seed)
    bad = 0
    for number in range(count):
        with tempfile.TemporaryDirectory() as folder:
            argv = case(rng, Path(folder))
            try:
                code, err = run_case(argv)
            except BaseException:  # noqa: BLE001 - the point: report it
                bad += 1
                print(f"case {number}: {argv[1:]}\n{traceback.format_exc()}")
                continue
            lines = err.strip().splitlines()
            if code not in (0, 2) or (code == 2 and not lines[-1:]) or "Traceback" in err:
                bad += 1
                print(f"case {number}: exit {code}: {argv[1:]}\n{err}")
    print(f"{bad} of {count} cases failed; {math.nan if not count else bad / count:.3f}")
