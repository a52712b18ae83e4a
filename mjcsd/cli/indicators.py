"""The command line of ``mjcsd-indicators`` (``python -m mjcsd.indicators``): its flags, their
types and `main`; the computation is `mjcsd.indicator_command.run`, which takes the parsed
flags as an `IndicatorOptions`.

Bad input ends with ``<prog>: error: <message>`` and exit code 2 (a flag's type, or a
`Refused` from `run`); Ctrl-C with exit code 130 and nothing written.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys

from mjcsd import indicator_command as command
from mjcsd import indicators as ind
from mjcsd.cli.common import _finite_float as _number  # "must be a number" / "must be a finite number"
from mjcsd.cli.common import _integer  # "must be an integer"
from mjcsd.cli.common import non_negative_int  # "must be a non-negative integer"
from mjcsd.indicator_command import (
    GAP_POLICIES,
    MAX_WINDOW,
    TIME_COLUMNS,
    TIME_UNITS,
    IndicatorOptions,
    Refused,
)


def _prog() -> str:
    name = os.path.basename(sys.argv[0] or "")
    return "mjcsd-indicators" if name.startswith("mjcsd-indicators") else "python -m mjcsd.indicators"


# --- flag types (their own messages, which the tests pin; the common ones where they agree) ---

def _positive(text: str) -> float:
    value = _number(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {text!r}")
    return value


def _samples(minimum: int, what: str):
    def parse(text: str) -> int:
        value = _integer(text)
        if value < minimum:
            raise argparse.ArgumentTypeError(f"{what} must be >= {minimum}, got {text!r}")
        if value > MAX_WINDOW:
            raise argparse.ArgumentTypeError(f"{what} must be at most {MAX_WINDOW} samples, got {text!r}")
        return value

    return parse


def _column_list(text: str) -> list[str]:
    names = [name.strip() for name in str(text).split(",")]
    if not any(names):
        raise argparse.ArgumentTypeError(f"must name at least one column, got {text!r}")
    if "" in names:
        raise argparse.ArgumentTypeError(f"has an empty name in {text!r}")
    repeated = sorted({name for name in names if names.count(name) > 1})
    if repeated:
        raise argparse.ArgumentTypeError(f"names {', '.join(repeated)} twice")
    return names


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=_prog(),
        description=(
            "Resilience indicators of a logged signal (the paper's Section II): trailing "
            "moving-average detrending over D samples, then rolling lag-1 autocorrelation "
            "(AC1) and variance over W samples, per column, causal, NaN during warm-up. "
            "Writes the input rows' time plus ac1_<column> and var_<column> (variance of the "
            "detrended signal, ddof 1) per column (CSV, or Parquet for an OUT ending in .parquet), "
            "and OUT.json beside it with the settings and the gaps found; prints the median AC1 "
            "per column.  Reads CSV or Parquet, in chunks: logs of any length."
        ),
    )
    parser.add_argument("signals", metavar="SIGNALS",
                        help="log with a header row: CSV, or Parquet (.parquet); or a flight log: a Betaflight/"
                             "Indiflight blackbox log (.BFL/.BBL/.TXT) or a PX4 ULog (.ulg), read in SI units "
                             "with its time in seconds (mjcsd-log --list names its fields)")
    parser.add_argument("--columns", type=_column_list,
                        help="comma-separated signal columns (default: every numeric column but the time)")
    parser.add_argument("--fs", type=_positive, help="sampling rate Fs [Hz]; may be omitted when a time column gives it")
    parser.add_argument("--time-column",
                        help=f"name of the time column (default: the first of {', '.join(TIME_COLUMNS)})")
    parser.add_argument("--time-unit", choices=tuple(TIME_UNITS), default="s",
                        help="unit of the time column (default: s)")
    parser.add_argument("--detrend-window", type=_samples(1, "detrend window D"),
                        help="D, samples of the trailing moving average (default: from --cutoff)")
    parser.add_argument("--cutoff", type=_positive,
                        help="Fm [Hz]: choose D = floor(Fs / (4 Fm)) and W = 8 D (the paper's rules)")
    parser.add_argument("--window", type=_samples(3, "AC1 window W"), help="W, samples of the AC1 window (default: 8 D)")
    parser.add_argument("--estimator", choices=ind.ESTIMATORS, default="pearson",
                        help="AC1 convention: pearson (W-1 lagged pairs, each with its own mean, as pandas "
                             "autocorr and ewstools; default) or acf (one window mean, as R's acf)")
    parser.add_argument("--resample", type=float, metavar="HZ",
                        help="first resample to a constant HZ (at most 10x the log's rate) by linear "
                             "interpolation onto a uniform grid starting at the first sample (the paper turns "
                             "1000 Hz logs into 500 Hz)")
    parser.add_argument("--gaps", choices=GAP_POLICIES, default="error",
                        help="empty or NaN cells: refuse them (error, default), NaN for every window holding one "
                             "and a fresh start after it (break), or fill gaps of at most --max-gap rows "
                             "linearly (interpolate; longer ones break)")
    parser.add_argument("--max-gap", type=_samples(1, "--max-gap"), metavar="ROWS",
                        help="longest gap --gaps interpolate fills, in rows")
    parser.add_argument("--output", required=True, metavar="OUT.csv",
                        help="output table: CSV, or Parquet when it ends in .parquet")
    parser.add_argument("--plot", metavar="FILE.png", help="also draw the signals and their AC1")
    parser.add_argument("--log-index", type=non_negative_int, metavar="N",
                        help="which log of a blackbox file holding several (0 = the first; needed then)")
    return parser


def options_from_arguments(args: argparse.Namespace) -> IndicatorOptions:
    """The parsed flags as the typed options `run` takes."""
    return IndicatorOptions(**{field.name: getattr(args, field.name) for field in dataclasses.fields(IndicatorOptions)})


def main(argv=None) -> int:
    """Command-line entry point (``mjcsd-indicators``, ``python -m mjcsd.indicators``)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        settings = command.run(options_from_arguments(args))
    except Refused as refusal:
        parser.error(" ".join(str(refusal).split()))
    except KeyboardInterrupt:
        print("interrupted: nothing was written", file=sys.stderr)
        raise SystemExit(130) from None
    columns, medians = settings["columns"], settings["median_ac1"]
    print(f"median AC1 ({args.estimator} estimator, D = {settings['detrend_window']}, W = {settings['ac1_window']}, "
          f"Fs = {settings['sampling_rate_hz']:g} Hz) over the valid part:")
    width = max(len(name) for name in columns)
    for name in columns:
        print(f"  {name:<{width}}  {medians[name]:+.4f}")
    for note in settings["notes"]:
        print(f"note: {note}")
    gapped = {name: report for name, report in settings["gaps"].items() if report["gaps"]}
    for name, report in gapped.items():
        print(f"gaps in {name}: {report['gaps']} ({report['missing_rows']} rows, longest {report['longest_gap_rows']})")
    print(f"wrote {args.output}")
    return 0
