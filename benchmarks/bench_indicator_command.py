"""Wall time and peak memory of the indicator command (``python -m mjcsd.indicators``) on a long log.

Writes a CSV log of --rows rows (default 10 million: a time column and two signals, ~30 bytes a
row, like the 304 MB log of issue 11) into a scratch folder, then runs the command on it as a
child process, --repeats times per case, and prints the median wall time and the largest peak
resident memory (the child's ``ru_maxrss`` from ``wait4``).  Cases: CSV in and out; the same log
as Parquet in and out; the CSV with 1 % of its cells missing under ``--gaps break``.  Issue 11's
target on its machine: <= 20 s and <= 500 MB for the 10-million-row CSV.

    python benchmarks/bench_indicator_command.py --rows 10000000 --repeats 1
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from mjcsd import cli


def write_log(folder: Path, rows: int, seed: int = 0) -> tuple[Path, Path, Path]:
    """The CSV, the same log as Parquet, and a CSV with 1 % of the signal cells empty."""
    import pyarrow as pa
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    rng = np.random.default_rng(seed)
    csv_path, parquet_path, gapped_path = folder / "log.csv", folder / "log.parquet", folder / "gapped.csv"
    csv_writer = gapped_writer = parquet_writer = None
    block = 1_000_000
    for start in range(0, rows, block):
        n = min(block, rows - start)
        time_s = np.round((start + np.arange(n)) / 1000.0, 3)
        a = np.round(1100.0 + rng.standard_normal(n), 3)
        b = np.round(900.0 + rng.standard_normal(n), 3)
        table = pa.table({"time": time_s, "omega1": a, "omega2": b})
        missing = rng.random((n, 2)) < 0.01
        gapped = pa.table({"time": time_s, "omega1": pa.array(a, mask=missing[:, 0]),
                           "omega2": pa.array(b, mask=missing[:, 1])})
        if csv_writer is None:
            options = pacsv.WriteOptions(quoting_style="none")
            csv_writer = pacsv.CSVWriter(csv_path, table.schema, write_options=options)
            gapped_writer = pacsv.CSVWriter(gapped_path, gapped.schema, write_options=options)
            parquet_writer = pq.ParquetWriter(parquet_path, table.schema)
        csv_writer.write_table(table)
        gapped_writer.write_table(gapped)
        parquet_writer.write_table(table)
    for writer in (csv_writer, gapped_writer, parquet_writer):
        writer.close()
    return csv_path, parquet_path, gapped_path


def run_once(arguments: list[str]) -> tuple[float, float]:
    """(wall time [s], peak resident memory [MB]) of one run of the command."""
    started = time.perf_counter()
    child = subprocess.Popen([sys.executable, "-m", "mjcsd.indicators", *arguments], stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE)
    _, status, usage = os.wait4(child.pid, 0)
    wall = time.perf_counter() - started
    child.returncode = os.waitstatus_to_exitcode(status)
    if child.returncode:
        raise SystemExit(f"the command failed: {child.stderr.read().decode().strip().splitlines()[-1]}")
    return wall, usage.ru_maxrss / 1024.0  # ru_maxrss is in KiB on Linux


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=cli.int_in(1, cli.MAX_SAMPLES, why="samples held in memory"), default=10_000_000)
    parser.add_argument("--repeats", type=cli.int_in(1, cli.MAX_REPEATS, why="repeats of a measurement"), default=1)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench-indicators-") as scratch:
        folder = Path(scratch)
        started = time.perf_counter()
        csv_path, parquet_path, gapped_path = write_log(folder, args.rows)
        print(f"{args.rows} rows: CSV {csv_path.stat().st_size / 1e6:.0f} MB, Parquet "
              f"{parquet_path.stat().st_size / 1e6:.0f} MB (written in {time.perf_counter() - started:.1f} s)")
        cases = {
            "CSV in, CSV out": [str(csv_path), "--detrend-window", "6", "--output", str(folder / "out.csv")],
            "Parquet in, Parquet out": [str(parquet_path), "--detrend-window", "6",
                                        "--output", str(folder / "out.parquet")],
            "CSV with 1 % gaps, --gaps break": [str(gapped_path), "--detrend-window", "6", "--gaps", "break",
                                                "--output", str(folder / "gapped_out.csv")],
        }
        for label, arguments in cases.items():
            runs = [run_once(arguments) for _ in range(args.repeats)]
            wall = statistics.median(run[0] for run in runs)
            peak = max(run[1] for run in runs)
            print(f"{label:<34} median wall {wall:6.1f} s   peak memory {peak:6.0f} MB   ({args.repeats} runs)")


if __name__ == "__main__":
    main()
