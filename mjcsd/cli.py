"""Shared command-line pieces for the experiment scripts, so that every script validates the same way.

Bad input on a command line ends with exit code 2 and a one-line message naming the problem
(argparse's ``parser.error``), never a traceback.  The type functions here raise
`argparse.ArgumentTypeError`, whose message argparse prints as
``<prog>: error: argument --seeds: must be a positive integer, got '0'``.
`add_common_arguments` adds the flags every study has (``--seeds``/``--seed``, ``--duration``,
``--jobs``, ``--out``, ``--quiet``; for sweeps also ``--first-seed``, ``--backend`` and
``--dask-address``); `parse_arguments` parses and checks the flags that depend on each other.
The atomic file writers of `mjcsd.io` are re-exported here, so a script needs one import.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence, TypeVar

from mjcsd.io import (  # re-exported: scripts write their outputs with these
    write_csv_atomic,
    write_figure_atomic,
    write_json_atomic,
    write_parquet_atomic,
    write_text_atomic,
)

__all__ = [
    "BACKENDS",
    "add_common_arguments",
    "choice_list",
    "comma_list",
    "dask_address",
    "default_jobs",
    "exit_on_interrupt",
    "float_list",
    "fraction_open",
    "non_negative_float",
    "non_negative_int",
    "parse_arguments",
    "positive_float",
    "positive_int",
    "prepare_out_dir",
    "seeds_from_arguments",
    "size_wh",
    "sweep_options",
    "write_csv_atomic",
    "write_figure_atomic",
    "write_json_atomic",
    "write_parquet_atomic",
    "write_text_atomic",
]

T = TypeVar("T")

BACKENDS = ("process", "dask", "serial")  # the `mjcsd.sweep.run_sweep` backends


def _integer(text: str) -> int:
    try:
        return int(str(text).strip(), 10)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None


def _finite_float(text: str) -> float:
    try:
        value = float(str(text).strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return value


def positive_int(text: str) -> int:
    """An integer >= 1 (a count of seeds, of jobs, a window in samples)."""
    value = _integer(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}")
    return value


def non_negative_int(text: str) -> int:
    """An integer >= 0 (a seed, an index)."""
    value = _integer(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, got {text!r}")
    return value


def positive_float(text: str) -> float:
    """A finite number > 0 (a duration in s, a rate in Hz)."""
    value = _finite_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return value


def non_negative_float(text: str) -> float:
    """A finite number >= 0 (a noise level, a mass of imbalance)."""
    value = _finite_float(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a non-negative number, got {text!r}")
    return value


def fraction_open(text: str) -> float:
    """A fraction in [0, 1): a loss of effectiveness (0 = healthy; 1, a rotor that gives nothing, is excluded).

    The paper's LOE fault scales a rotor's thrust coefficient by lambda in (0, 1] (its eq. for
    kappa_dmg); the loss of effectiveness 1 - lambda is therefore in [0, 1).
    """
    value = _finite_float(text)
    if not 0.0 <= value < 1.0:
        raise argparse.ArgumentTypeError(f"must be a fraction in [0, 1), got {text!r}")
    return value


_SIZE = re.compile(r"^\s*(\d+)\s*[xX]\s*(\d+)\s*$")


def size_wh(text: str) -> tuple[int, int]:
    """A frame size ``WIDTHxHEIGHT`` in pixels, e.g. ``640x480`` -> ``(640, 480)``; both >= 1."""
    match = _SIZE.match(str(text))
    if match is None:
        raise argparse.ArgumentTypeError(f"must be WIDTHxHEIGHT in pixels (e.g. 640x480), got {text!r}")
    width, height = int(match.group(1)), int(match.group(2))
    if width < 1 or height < 1:
        raise argparse.ArgumentTypeError(f"width and height must be positive, got {text!r}")
    return width, height


def comma_list(element: Callable[[str], T], *, allow_duplicates: bool = False) -> Callable[[str], list[T]]:
    """A type function for a comma-separated list whose items are each parsed by `element`.

    ``comma_list(fraction_open)("0,0.5,0.8")`` -> ``[0.0, 0.5, 0.8]``.  An empty list, an empty
    item (``"0.5,,0.8"``) and, unless `allow_duplicates`, a repeated value are refused: in a
    sweep they are always a typing mistake.
    """

    def parse(text: str) -> list[T]:
        items = [item.strip() for item in str(text).split(",")]
        if items == [""]:
            raise argparse.ArgumentTypeError("must be a comma-separated list with at least one item, got ''")
        values: list[T] = []
        for position, item in enumerate(items, start=1):
            if not item:
                raise argparse.ArgumentTypeError(f"item {position} of {text!r} is empty")
            try:
                value = element(item)
            except (argparse.ArgumentTypeError, ValueError, TypeError) as error:
                raise argparse.ArgumentTypeError(f"item {position} of {text!r}: {error}") from None
            if not allow_duplicates and value in values:
                raise argparse.ArgumentTypeError(f"item {position} of {text!r} repeats {item!r}")
            values.append(value)
        return values

    parse.__name__ = f"comma_list({getattr(element, '__name__', 'item')})"
    return parse


def choice_list(allowed: Iterable[str], *, allow_duplicates: bool = False) -> Callable[[str], list[str]]:
    """A type function for a comma-separated list of names from `allowed`, e.g. ``--conditions d0.5,d1.0``.

    The names keep the order given; the special value ``all`` gives every allowed name, in the
    order of `allowed`.
    """
    names = list(allowed)
    if not names:
        raise ValueError("choice_list needs at least one allowed name")

    def element(item: str) -> str:
        if item not in names:
            raise argparse.ArgumentTypeError(f"unknown name {item!r} (choose from {', '.join(names)})")
        return item

    parse_items = comma_list(element, allow_duplicates=allow_duplicates)

    def parse(text: str) -> list[str]:
        if str(text).strip() == "all" and "all" not in names:
            return list(names)
        return parse_items(text)

    parse.__name__ = "choice_list"
    return parse


float_list = comma_list(_finite_float)
float_list.__doc__ = "A comma-separated list of finite numbers, e.g. ``0.5,1.0,2.5``."
float_list.__name__ = "float_list"


def dask_address(text: str) -> str:
    """A Dask scheduler address such as ``tcp://10.0.0.5:8786`` (scheme, host and port)."""
    value = str(text).strip()
    if not re.fullmatch(r"[a-z][a-z0-9+.-]*://\S+", value) and not re.fullmatch(r"[^\s:/]+:\d+", value):
        raise argparse.ArgumentTypeError(f"must be a scheduler address like tcp://HOST:8786, got {text!r}")
    return value


def default_jobs() -> int:
    """The number of CPU cores this process may use (its affinity set where the OS has one)."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)


def prepare_out_dir(path: str | os.PathLike[str]) -> Path:
    """Create the output folder `path` (with its parents) and return it; nothing is ever deleted.

    Raises `ValueError` when `path` exists and is not a folder.
    """
    folder = Path(path).expanduser()
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"output path {folder} exists and is not a folder")
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def add_common_arguments(
    parser: argparse.ArgumentParser,
    *,
    sweep: bool,
    seeds_default: int = 100,
    seed_default: int = 0,
    duration_default: float | None = 10.0,
    out_default: str | os.PathLike[str] | None = None,
    jobs_default: int | None = None,
) -> argparse.ArgumentParser:
    """Add the flags every study shares to `parser` and return it.

    sweep=True: ``--seeds N`` (seeds first..first+N-1), ``--first-seed K``, ``--jobs K``,
    ``--backend {process,dask,serial}``, ``--dask-address ADDR``.  sweep=False: ``--seed K``.
    Both: ``--duration S`` (omitted when `duration_default` is None), ``--out DIR`` (required
    when `out_default` is None), ``--quiet``.  ``--jobs`` defaults to every core this process
    may use (`default_jobs`).
    """
    group = parser.add_argument_group("common options")
    if sweep:
        group.add_argument("--seeds", type=positive_int, default=seeds_default, metavar="N",
                           help=f"number of seeded runs per condition (default: {seeds_default})")
        group.add_argument("--first-seed", type=non_negative_int, default=0, metavar="K",
                           help="first seed; the runs use seeds K .. K+N-1 (default: 0)")
        jobs = default_jobs() if jobs_default is None else jobs_default
        group.add_argument("--jobs", type=positive_int, default=jobs, metavar="K",
                           help=f"parallel runs (default: {jobs}, the cores available)")
        group.add_argument("--backend", choices=BACKENDS, default=None,
                           help="where the runs execute: a local process pool, a Dask cluster, or serially "
                                "in this process (default: dask when --dask-address is given, else process)")
        group.add_argument("--dask-address", type=dask_address, default=None, metavar="ADDR",
                           help="scheduler of a running Dask cluster, e.g. tcp://HOST:8786 "
                                "(default with --backend dask: a local cluster of --jobs workers)")
    else:
        group.add_argument("--seed", type=non_negative_int, default=seed_default, metavar="K",
                           help=f"seed of the run (default: {seed_default})")
    if duration_default is not None:
        group.add_argument("--duration", type=positive_float, default=float(duration_default), metavar="S",
                           help=f"simulated time per run in s (default: {duration_default:g})")
    if out_default is None:
        group.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    else:
        group.add_argument("--out", type=Path, default=Path(out_default), metavar="DIR",
                           help=f"output folder (default: {out_default})")
    group.add_argument("--quiet", action="store_true", help="no progress bars or progress messages")
    return parser


def parse_arguments(parser: argparse.ArgumentParser, argv: Sequence[str] | None = None) -> argparse.Namespace:
    """`parser.parse_args(argv)`, then the checks that involve several common flags.

    Refuses ``--dask-address`` with ``--backend`` other than dask, and resolves the default
    backend (dask when an address is given, else process).  `--out` is created if it does not
    exist; an `--out` that is a file is refused.
    """
    args = parser.parse_args(argv)
    if hasattr(args, "backend"):
        if args.dask_address is not None and args.backend not in (None, "dask"):
            parser.error(f"--dask-address needs --backend dask, not --backend {args.backend}")
        if args.backend is None:
            args.backend = "dask" if args.dask_address is not None else "process"
    if getattr(args, "out", None) is not None:
        try:
            args.out = prepare_out_dir(args.out)
        except (ValueError, OSError) as error:
            parser.error(f"--out: {error}")
    return args


def seeds_from_arguments(args: argparse.Namespace) -> list[int]:
    """The seeds a sweep's ``--seeds N --first-seed K`` ask for: K, K+1, .., K+N-1."""
    return list(range(args.first_seed, args.first_seed + args.seeds))


def sweep_options(args: argparse.Namespace) -> dict[str, Any]:
    """Keyword arguments for `mjcsd.sweep.run_sweep` from the common sweep flags."""
    return {
        "jobs": args.jobs,
        "backend": args.backend or ("dask" if args.dask_address else "process"),
        "dask_address": args.dask_address,
        "progress": not args.quiet,
    }


def exit_on_interrupt(main: Callable[..., T]) -> Callable[..., T]:
    """Decorate a script's ``main`` so that Ctrl-C ends it with one line and exit code 130.

    A sweep keeps every finished run in its store; the message says so.  The traceback of an
    interrupt is noise to the person who pressed Ctrl-C.
    """

    def wrapped(*args: Any, **kwargs: Any) -> T:
        try:
            return main(*args, **kwargs)
        except KeyboardInterrupt as interrupt:
            detail = str(interrupt)
            print(f"interrupted{': ' + detail if detail else ''}", file=sys.stderr)
            raise SystemExit(130) from None

    wrapped.__name__ = getattr(main, "__name__", "main")
    wrapped.__doc__ = getattr(main, "__doc__", None)
    wrapped.__wrapped__ = main  # type: ignore[attr-defined]
    return wrapped
