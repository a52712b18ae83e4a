"""``mjcsd-log``: convert a flight log (blackbox ``.BFL/.BBL/.TXT`` or PX4 ``.ulg``) to a table.

Writes ``time_s`` and the chosen fields (``--fields``, the log's own names such as ``omega[0]``;
default: every field) to CSV, or Parquet for an output ending in ``.parquet``, in SI units where
the log defines a scale (``--raw``: as logged), one row per good frame; the file is written to a
temp file and renamed when complete.  ``--list`` prints the log's fields and units instead.
Bad input (not a log, an empty file, an unknown field, a log index out of range, an output it
cannot write) ends with one line on stderr and exit code 2, nothing written.  Damage inside a
log is not an error: the skipped frames are counted on stdout.
"""

from __future__ import annotations

import argparse
import os
import sys

from mjcsd import logs
from mjcsd.io import check_output_file, write_csv_atomic, write_parquet_atomic

OUTPUT_SUFFIXES = (".csv", ".parquet")


def _field_list(text: str) -> list[str]:
    names = [name.strip() for name in str(text).split(",")]
    if not any(names) or "" in names:
        raise argparse.ArgumentTypeError(f"must be comma-separated field names, got {text!r}")
    repeated = sorted({name for name in names if names.count(name) > 1})
    if repeated:
        raise argparse.ArgumentTypeError(f"names {', '.join(repeated)} twice")
    return names


def _index(text: str) -> int:
    try:
        value = int(str(text).strip(), 10)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mjcsd-log",
        description="Convert a flight log (Betaflight/Indiflight blackbox .BFL/.BBL/.TXT, PX4 .ulg) to CSV or "
                    "Parquet: time_s [s] and the chosen fields, in SI units where the log defines a scale.")
    parser.add_argument("log", metavar="LOG", help="the log file")
    parser.add_argument("--output", metavar="OUT.csv|OUT.parquet", help="the table to write")
    parser.add_argument("--fields", type=_field_list, help="comma-separated fields, as the log names them "
                                                           "(e.g. omega[0],gyroADC[1]; default: all)")
    parser.add_argument("--log-index", type=_index, default=0,
                        help="which log of a file holding several (0 = the first; default 0)")
    parser.add_argument("--raw", action="store_true", help="write the values as logged, not in SI units")
    parser.add_argument("--list", action="store_true", help="print the logs and fields of the file and exit")
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not args.list:
        if not args.output:
            parser.error("the following arguments are required: --output (or --list)")
        if os.path.splitext(args.output)[1].lower() not in OUTPUT_SUFFIXES:
            parser.error(f"argument --output: must end in .csv or .parquet, got {args.output!r}")
        try:
            check_output_file(args.output)
        except ValueError as error:
            parser.error(f"argument --output: {error}")
    try:
        all_logs = logs.read_log(args.log)
        if args.list:
            for log in all_logs:
                print(f"log {log.index}: {len(log)} rows, {log.time_s[-1] - log.time_s[0] if len(log) else 0:.1f} s, "
                      f"{log.damage.summary()}")
                for name in log.fields:
                    print(f"  {name}  [{log.unit(name)}]")
            return 0
        log = logs.pick_log(all_logs, args.log_index)
        frame = log.to_frame(args.fields, si=not args.raw)
    except logs.LogError as error:
        parser.error(" ".join(str(error).split()))
    except KeyboardInterrupt:
        print("interrupted: nothing was written", file=sys.stderr)
        raise SystemExit(130) from None
    if args.output.lower().endswith(".parquet"):
        write_parquet_atomic(args.output, frame, index=False)
    else:
        write_csv_atomic(args.output, frame)
    if not log.damage.clean:
        print(f"note: {args.log}: {log.damage.summary()}")
    print(f"wrote {args.output}: {len(frame)} rows, {frame.shape[1] - 1} fields")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
