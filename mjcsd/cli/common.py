"""The flags every script shares, so that every script validates the same way.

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
import contextlib
import math
import os
import re
import signal
import sys
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Sequence, TypeVar

from mjcsd.io import (  # re-exported: scripts check and write their outputs with these
    check_out_dir,
    check_output_file,
    remove_abandoned_temp_files,
    write_csv_atomic,
    write_figure_atomic,
    write_json_atomic,
    write_parquet_atomic,
    write_text_atomic,
)
from mjcsd.sweep import BACKENDS, default_jobs  # re-exported: the sweep's backends, the cores available
from mjcsd.sweep import DASK_CONNECT_TIMEOUT_S, DASK_WAIT_WORKERS_S

__all__ = [
    "BACKENDS",
    "add_common_arguments",
    "add_rotor_speed_arguments",
    "check_out_dir",
    "check_output_file",
    "choice_list",
    "comma_list",
    "dask_address",
    "default_jobs",
    "exit_on_interrupt",
    "float_in",
    "float_list",
    "fraction_open",
    "int_in",
    "non_negative_float",
    "non_negative_int",
    "out_folder",
    "parse_arguments",
    "positive_float",
    "positive_int",
    "prepare_out_dir",
    "seeds_from_arguments",
    "size_wh",
    "sweep_errors",
    "sweep_options",
    "write_csv_atomic",
    "write_figure_atomic",
    "write_json_atomic",
    "write_parquet_atomic",
    "write_text_atomic",
]

T = TypeVar("T")


# Range checks of the common flags: what the code can actually do, not what a type allows.
# Seeds per condition: the sweep holds every run's spec (~1 KB) in memory and a store file per
# run; 10^5 seeds of 30 conditions are 3 million files already.
MAX_SEEDS = 100_000
# Seeds go to numpy's SeedSequence and into the result tables as int64: keep them in int64.
MAX_SEED = 2**63 - 1
# Simulated seconds per run: episodes log every step in memory (the quadrotor ~80 float64 values
# at 250 Hz, ~0.6 GB for an hour), and a run is one process's work.
MAX_DURATION_S = 3600.0
# Parallel runs: a process pool of more than a few workers per core only adds memory (each is a
# whole interpreter with MuJoCo, ~150 MB); a Dask cluster's size is its own.
MAX_JOBS_PER_CORE = 4
MAX_JOBS = 4096
# Dask: how long to wait for a scheduler to connect and to answer (the sweep's default, 10 s), and
# for a first worker to join (default 2 min); a day at most, so that a typing mistake cannot make
# an unattended sweep wait for ever.
MAX_DASK_WAIT_S = 86_400.0
# Benchmarks (benchmarks/*.py): repeats of one measurement (medians settle within tens; a typing
# mistake of 10^9 would run for days) and samples held in memory at once (10^9 float64: 8 GB).
MAX_REPEATS = 1000
MAX_SAMPLES = 10**9
# How many folder levels below --out the start of a command cleans of abandoned temp files
# (OUT/runs/timeseries of a cart-pole study, OUT/<variant>/runs of the variants).
TEMP_FILE_DEPTH = 3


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


def rotor_number(text: str) -> int:
    """A quadrotor rotor number, 1-4 (1 rear-right, 2 front-right, 3 rear-left, 4 front-left)."""
    value = non_negative_int(text)
    if value not in (1, 2, 3, 4):
        raise argparse.ArgumentTypeError(f"must be a rotor number 1-4, got {text!r}")
    return value


def loss_percent(text: str) -> float:
    """A loss of effectiveness in percent, [0, 100) (the paper's Section IV quotes percentages)."""
    value = non_negative_float(text)
    if value >= 100.0:
        raise argparse.ArgumentTypeError(f"LOE must be a percentage in [0, 100), got {text!r}")
    return value


def int_in(minimum: int, maximum: int, *, why: str = "") -> Callable[[str], int]:
    """A type function for an integer in [minimum, maximum]; `why` says where the bound comes from."""

    def parse(text: str) -> int:
        value = _integer(text)
        if not minimum <= value <= maximum:
            reason = f" ({why})" if why else ""
            raise argparse.ArgumentTypeError(f"must be an integer from {minimum} to {maximum}{reason}, got {text!r}")
        return value

    parse.__name__ = f"int_in({minimum}, {maximum})"
    return parse


def float_in(minimum: float, maximum: float, *, open_minimum: bool = False, why: str = "") -> Callable[[str], float]:
    """A type function for a finite number in [minimum, maximum] (or (minimum, maximum] with `open_minimum`)."""

    def parse(text: str) -> float:
        value = _finite_float(text)
        low_ok = value > minimum if open_minimum else value >= minimum
        if not (low_ok and value <= maximum):
            reason = f" ({why})" if why else ""
            interval = f"{'(' if open_minimum else '['}{minimum:g}, {maximum:g}]"
            raise argparse.ArgumentTypeError(f"must be a number in {interval}{reason}, got {text!r}")
        return value

    parse.__name__ = f"float_in({minimum:g}, {maximum:g})"
    return parse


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


def out_folder(text: str) -> Path:
    """The type of every ``--out``: a folder that is, or can be made, writable (`mjcsd.io.check_out_dir`).

    Refused, one line: an empty path, a name or path too long for a file system, a symbolic link
    to nothing (itself or a folder above it), a file, a path under a file, a folder that cannot
    be written.  Nothing is created.
    """
    try:
        return check_out_dir(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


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
    duration_minimum_s: float = 0.0,
    experiment: str | None = None,
) -> argparse.ArgumentParser:
    """Add the flags every study shares to `parser` and return it.

    sweep=True: ``--seeds N`` (seeds first..first+N-1), ``--first-seed K``, ``--jobs K``,
    ``--backend {process,dask,serial}``, ``--dask-address ADDR``.  sweep=False: ``--seed K``.
    Both: ``--duration S`` (omitted when `duration_default` is None), ``--out DIR`` (required
    when `out_default` is None), ``--quiet``.  ``--jobs`` defaults to every core this process
    may use (`default_jobs`).  `duration_minimum_s`: the shortest ``--duration`` accepted (a
    study's control step; default: any positive time).  `experiment` (sweeps): the name that owns
    the store in ``--out`` (`mjcsd.sweep.run_sweep`'s ``experiment``; default: the script's name),
    so that another experiment's ``--out`` is refused before anything in it is overwritten.
    """
    group = parser.add_argument_group("common options")
    if sweep:
        group.add_argument("--seeds", type=int_in(1, MAX_SEEDS, why="seeds per condition"), default=seeds_default,
                           metavar="N", help=f"number of seeded runs per condition, at most {MAX_SEEDS} "
                                             f"(default: {seeds_default})")
        group.add_argument("--first-seed", type=int_in(0, MAX_SEED, why="seeds are int64"), default=0, metavar="K",
                           help="first seed; the runs use seeds K .. K+N-1 (default: 0)")
        jobs = default_jobs() if jobs_default is None else jobs_default
        group.add_argument("--jobs", type=int_in(1, MAX_JOBS), default=jobs, metavar="K",
                           help=f"parallel runs (default: {jobs}, the cores available; the process backend takes "
                                f"at most {MAX_JOBS_PER_CORE} per core)")
        group.add_argument("--backend", choices=BACKENDS, default=None,
                           help="where the runs execute: a local process pool, a Dask cluster, or serially "
                                "in this process (default: dask when --dask-address is given, else process)")
        group.add_argument("--dask-address", type=dask_address, default=None, metavar="ADDR",
                           help="scheduler of a running Dask cluster, e.g. tcp://HOST:8786 "
                                "(default with --backend dask: a local cluster of --jobs workers)")
        wait_type = float_in(0.0, MAX_DASK_WAIT_S, open_minimum=True)
        group.add_argument("--dask-timeout", type=wait_type, default=DASK_CONNECT_TIMEOUT_S, metavar="S",
                           help="give up on a Dask scheduler that does not connect or answer within S seconds "
                                f"(not a scheduler, or hung) (default: {DASK_CONNECT_TIMEOUT_S:g})")
        group.add_argument("--dask-wait-workers", type=wait_type, default=DASK_WAIT_WORKERS_S, metavar="S",
                           help="give up when the Dask scheduler has had no worker for S seconds; the runs "
                                f"finished are kept (default: {DASK_WAIT_WORKERS_S:g})")
    else:
        group.add_argument("--seed", type=int_in(0, MAX_SEED, why="seeds are int64"), default=seed_default,
                           metavar="K",
                           help=f"seed of the run (default: {seed_default})")
    if duration_default is not None:
        duration_type = (float_in(duration_minimum_s, MAX_DURATION_S, why="at least one control step")
                         if duration_minimum_s > 0 else float_in(0.0, MAX_DURATION_S, open_minimum=True))
        group.add_argument("--duration", type=duration_type,
                           default=float(duration_default), metavar="S",
                           help=f"simulated time per run in s, at most {MAX_DURATION_S:g} (default: {duration_default:g})")
    if out_default is None:
        group.add_argument("--out", type=out_folder, required=True, metavar="DIR", help="output folder")
    else:  # a string default: argparse checks it with the type, as a given --out
        group.add_argument("--out", type=out_folder, default=str(out_default), metavar="DIR",
                           help=f"output folder (default: {out_default})")
    group.add_argument("--quiet", action="store_true", help="no progress bars or progress messages")
    parser.set_defaults(experiment=experiment or Path(parser.prog).stem)
    return parser


def parse_arguments(parser: argparse.ArgumentParser, argv: Sequence[str] | None = None) -> argparse.Namespace:
    """`parser.parse_args(argv)`, then the checks that involve several common flags.

    Refuses ``--backend dask`` where Dask is not installed (one line, exit 2: it is the extra
    ``mjcsd[dask]``), ``--dask-address`` with ``--backend`` other than dask, more process-backend jobs
    than `MAX_JOBS_PER_CORE` per core, seeds past `MAX_SEED`, and an ``--out`` that cannot
    be a folder (a file, a path under a file, a folder that cannot be written); resolves the
    default backend (dask when an address is given, else process).  ``--out`` is *not*
    created here: it is created by the first file written into it, so a run refused later
    leaves no empty folder behind.
    """
    args = parser.parse_args(argv)
    if hasattr(args, "backend"):
        if args.dask_address is not None and args.backend not in (None, "dask"):
            parser.error(f"--dask-address needs --backend dask, not --backend {args.backend}")
        if args.backend is None:
            args.backend = "dask" if args.dask_address is not None else "process"
        if args.backend == "process" and args.jobs > MAX_JOBS_PER_CORE * default_jobs():
            parser.error(f"--jobs {args.jobs} is more than {MAX_JOBS_PER_CORE} worker processes per core of the "
                         f"{default_jobs()} available; use --backend dask for a cluster")
        if args.backend == "dask":
            from mjcsd.sweep import DASK_MISSING, dask_available

            if not dask_available():
                _fail(parser, DASK_MISSING, 2)
        if args.backend == "dask" and args.dask_address is not None:
            from mjcsd.sweep import SweepBackendError, check_scheduler_reachable

            try:
                check_scheduler_reachable(args.dask_address, args.dask_timeout)
            except SweepBackendError as error:
                parser.error(f"--dask-address: {error}")
    if hasattr(args, "first_seed") and args.first_seed + args.seeds - 1 > MAX_SEED:
        parser.error(f"--first-seed {args.first_seed} with --seeds {args.seeds} goes past the largest seed {MAX_SEED}")
    if getattr(args, "out", None) is not None:
        try:
            args.out = check_out_dir(args.out)
        except ValueError as error:
            parser.error(f"argument --out: {error}")
        _refuse_another_experiments_out(parser, args)
        if args.out.is_dir():  # every check passed: the temp files of a killed earlier command go
            remove_abandoned_temp_files(args.out, depth=TEMP_FILE_DEPTH)
    return args


# Where the studies keep their store in --out: the quadrotor studies in OUT itself, the others in OUT/runs.
STORE_PLACES = (".", "runs")


def _refuse_another_experiments_out(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Exit 2 (one line) when --out holds the store of another experiment than this script's.

    The sweep refuses such a store itself (`mjcsd.sweep.run_sweep`'s ``experiment``), before it
    touches anything; asked here too, so that a script without a sweep (a single flight) never
    writes its files into another experiment's folder either, and nothing is cleaned there.
    """
    from mjcsd.sweep import store_owner

    mine = getattr(args, "experiment", None)
    for place in STORE_PLACES:
        owner = store_owner(args.out / place)
        if mine is not None and owner is not None and owner != mine:
            _fail(parser, f"argument --out: {args.out} holds the store of the experiment {owner!r}, not {mine!r}: "
                          "its runs, tables and figures would be mixed with this one's or overwritten; use another "
                          "--out", 2)


def add_rotor_speed_arguments(group) -> None:
    """``--esc-telemetry`` (rotor speeds through the plant's DShot ESC telemetry model) and
    ``--exact-rotor-speeds`` (the default, kept so the command lines of before still run),
    exclusive; both set ``args.esc_telemetry``."""
    speeds = group.add_mutually_exclusive_group()
    speeds.add_argument("--esc-telemetry", dest="esc_telemetry", action="store_const", const=True, default=False,
                        help="measure the rotor speeds through the plant's DShot ESC telemetry model (quantised "
                             "periods with jitter, the real craft's reading); default: exactly, as the paper's "
                             "simulation does (Section III-B-2 adds noise to attitude, velocity and rates only)")
    speeds.add_argument("--exact-rotor-speeds", dest="esc_telemetry", action="store_const", const=False,
                        help="measure the rotor speeds exactly: the default (kept for the command lines of before)")


def seeds_from_arguments(args: argparse.Namespace) -> list[int]:
    """The seeds a sweep's ``--seeds N --first-seed K`` ask for: K, K+1, .., K+N-1."""
    return list(range(args.first_seed, args.first_seed + args.seeds))


def sweep_options(args: argparse.Namespace) -> dict[str, Any]:
    """Keyword arguments for `mjcsd.sweep.run_sweep` from the common sweep flags."""
    return {
        "jobs": args.jobs,
        "backend": args.backend or ("dask" if args.dask_address else "process"),
        "dask_address": args.dask_address,
        "dask_timeout_s": getattr(args, "dask_timeout", None),
        "dask_wait_workers_s": getattr(args, "dask_wait_workers", None),
        "experiment": getattr(args, "experiment", None),
        "progress": not args.quiet,
    }


@contextlib.contextmanager
def sweep_errors(parser: argparse.ArgumentParser) -> Iterator[None]:
    """Turn the sweep's refusals into one line ``<prog>: error: ...`` on stderr and an exit code.

    A store holding other settings under the same condition names (`StoreConflict`) or in use
    by another sweep (`StoreBusy`), and a Dask scheduler that cannot be reached: exit 2 (an
    input to change); a scheduler lost during the sweep, a store that cannot be written
    (`StoreWriteError`, e.g. a full disk), or runs that raised (`RunsRaised`): exit 1.  Every finished run stays in
    the store.
    """
    from mjcsd.sweep import RunsRaised, StoreBusy, StoreConflict, StoreUnusable, StoreWriteError, SweepBackendError

    try:
        yield
    except (StoreWriteError, RunsRaised) as error:
        _fail(parser, str(error)[:2000], 1)
    except (StoreConflict, StoreUnusable) as error:
        _fail(parser, f"{error}; use another --out", 2)
    except StoreBusy as error:
        _fail(parser, f"{error}; wait for it or use another --out", 2)
    except SweepBackendError as error:
        _fail(parser, str(error), error.exit_code)


def _fail(parser: argparse.ArgumentParser, message: str, code: int) -> None:
    print(f"{parser.prog}: error: {' '.join(message.split())}", file=sys.stderr)
    raise SystemExit(code) from None


def exit_on_interrupt(main: Callable[..., T]) -> Callable[..., T]:
    """Decorate a script's ``main`` so that Ctrl-C ends it with one line and exit code 130.

    A sweep keeps every finished run in its store; the message says so.  The traceback of an
    interrupt is noise to the person who pressed Ctrl-C.  While ``main`` runs, Ctrl-C is Python's
    KeyboardInterrupt (the sweep's own handling stores what finishes); before (the script's
    imports, ``experiments/_interrupt.py``) and after, the handler found is kept.  A second
    Ctrl-C while the line is printed is ignored.  A process that ignores SIGINT keeps ignoring it.
    """

    def wrapped(*args: Any, **kwargs: Any) -> T:
        previous = _sigint_handler(signal.default_int_handler)
        try:
            return main(*args, **kwargs)
        except KeyboardInterrupt as interrupt:
            _sigint_handler(signal.SIG_IGN)
            detail = " ".join(str(interrupt).split())
            print(f"interrupted{': ' + detail if detail else ''}", file=sys.stderr)
            raise SystemExit(130) from None
        finally:
            if previous is not None:  # put back what was there, even over the SIG_IGN set just above
                signal.signal(signal.SIGINT, previous)

    wrapped.__name__ = getattr(main, "__name__", "main")
    wrapped.__doc__ = getattr(main, "__doc__", None)
    wrapped.__wrapped__ = main  # type: ignore[attr-defined]
    return wrapped


def _sigint_handler(handler: Any) -> Any:
    """Install `handler` for SIGINT and return the one it replaced; None (nothing changed) outside
    the main thread, and where SIGINT is ignored (a background job, a worker)."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        return None
    current = signal.getsignal(signal.SIGINT)
    if current is signal.SIG_IGN and handler is not signal.SIG_IGN:
        return None
    signal.signal(signal.SIGINT, handler)
    return current
