"""Many runs: a grid of conditions x seeds through one run function, on a process pool or a Dask cluster.

A *run* is a `RunSpec` (a readable condition name, that condition's parameters, a seed) handed
to a picklable run function, which returns a JSON-serialisable summary (a dict, a `RunResult`
with an optional time series, or an `EpisodeRecord`).  `run_sweep` stores every run in its
own file the moment it finishes, so an interrupted or crashed sweep loses only the runs in
flight, and a rerun on the same store skips what is already there (resume).  Results never
depend on the backend or the number of jobs: a run sees only its spec.

Store layout (one folder per sweep; every file written atomically, see `mjcsd.io`)::

    store/sweep.json               the sweep's name and one entry per session (versions, counts, times, pid)
    store/runs/<key>.json          one run: its spec, status ("done" or "error"), summary or error,
                                   the SHA-256 of its time series and a SHA-256 of the record itself
    store/timeseries/<key>.parquet its time series, when asked for (keep_timeseries)
    store/damaged/                 files found damaged, moved here (never deleted)

The store heals: every record is validated when a sweep reads it (its schema: a known format
and status, a summary for a done run, an error message for a failed one, its own key; and its
checksum), and so is each time series the sweep asks for (its checksum; `load_timeseries`
checks too).  A file that fails
(truncated, empty, garbled, binary, edited) is moved to ``damaged/`` with a one-line warning
and is treated as missing: that run alone is redone.  A damaged ``sweep.json`` is moved aside
and started afresh (it only describes sessions).  A session found still marked "running" by a
later sweep (which holds the store's lock, so no other can be alive) was killed: it is marked
"stale".  Records written before checksums (format 1) are read on their schema alone.

Within one store a condition name stands for one set of parameters: asking for a spec whose
condition and seed are stored with other parameters is an error, so results of two different
experiments are never mixed silently.  Put every setting that changes a run (duration, noise,
controller options) into the condition's parameters.

Length: over 600 lines because the store (records, checksums, healing), the specs and the backends
share one set of invariants; the store's behaviour is described in docs/sweep-store.md.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import dataclasses
import datetime as _datetime
import functools
import hashlib
import importlib.metadata
import importlib.util
import io as _bytes_io
import json
import multiprocessing
import operator
import os
import pickle
import platform
import re
import signal
import socket
import sys
import time
import traceback
from collections import deque
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence

from mjcsd.io import json_default, to_json_text, write_bytes_atomic, write_json_atomic

__all__ = [
    "BACKENDS",
    "RunResult",
    "RunSpec",
    "RunsRaised",
    "StoreBusy",
    "StoreConflict",
    "StoreWriteError",
    "check_scheduler_reachable",
    "SweepBackendError",
    "SweepInterrupted",
    "conditions_product",
    "from_spec_params",
    "default_jobs",
    "grid",
    "load_results",
    "load_timeseries",
    "raise_for_errors",
    "run_sweep",
    "spec_params",
]

BACKENDS = ("process", "dask", "serial")
SWEEP_FILE = "sweep.json"
RUNS_DIR = "runs"
TIMESERIES_DIR = "timeseries"
LOCK_FILE = ".lock"
RECORD_FORMAT = 2  # version of the per-run JSON layout (2: checksums of the record and its Parquet)
STATUSES = ("done", "error")
DAMAGED_DIR = "damaged"

# Thread pools of the numerical libraries a worker may load.  Each worker is one job; with
# these unset, 2 jobs on 2 cores would each start a 2-thread BLAS pool and oversubscribe.
WORKER_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                           "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")

_RESERVED_COLUMNS = ("key", "condition", "seed", "outcome", "error")
_KEY_SLUG = re.compile(r"[^A-Za-z0-9._=+-]+")


def default_jobs() -> int:
    """The number of CPU cores this process may use (its affinity set where the OS has one)."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C during `run_sweep`; every finished run is in the store.  `str()` says how many."""

    def __init__(self, message: str, *, stored: int, requested: int, store: Path):
        super().__init__(message)
        self.stored, self.requested, self.store = stored, requested, store


class StoreConflict(ValueError):
    """The store holds runs that contradict the requested specs (same condition and seed, other parameters)."""


class StoreBusy(RuntimeError):
    """Another sweep holds the store's lock (two writers would race on the same runs)."""


class StoreWriteError(RuntimeError):
    """A finished run could not be written to the store (a full disk, a quota); the runs stored before it are kept."""


class RunsRaised(RuntimeError):
    """Some runs of a sweep raised (a bug or a broken install, not an outcome); see `raise_for_errors`."""


def raise_for_errors(frame) -> None:
    """Raise `RunsRaised` (one line: how many, and the first) when a `run_sweep` table holds errors.

    A study calls this before its tables: a table over runs that raised would count them as
    missing.  The runs stay in the store as errors and are run again by the next sweep.
    """
    if "error" not in frame.columns or not frame["error"].notna().any():
        return
    failed = frame[frame["error"].notna()]
    raise RunsRaised(f"{len(failed)} of {len(frame)} runs raised (kept as errors in the store and run again "
                     f"next time); the first, {failed['key'].iloc[0]}: {failed['error'].iloc[0]}")


class SweepBackendError(RuntimeError):
    """Where the runs execute went away or cannot be reached (a Dask scheduler); every stored run is kept.

    `exit_code` is what a command line should end with: 2 for an address that cannot be
    reached (an input to fix), 1 for a scheduler lost during the sweep.
    """

    def __init__(self, message: str, *, exit_code: int = 1):
        super().__init__(message)
        self.exit_code = exit_code


def _canonical_json(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False,
                      default=json_default)


@dataclasses.dataclass(frozen=True, eq=False)
class RunSpec:
    """One run: a condition (a readable name and its parameters) and a seed.

    `params` must be JSON-serialisable with finite numbers; it is stored normalised as its JSON
    image (tuples become lists, numpy scalars Python numbers), so a spec read back from a store
    equals the one that was asked for.  Note that JSON keeps 1 and 1.0 apart: they give
    different keys.  Two specs are equal when condition, params and seed are.  Treat `params`
    as read-only: the key is computed once.
    """

    condition: str
    params: Mapping[str, Any]
    seed: int

    def __post_init__(self) -> None:
        if not isinstance(self.condition, str) or not self.condition.strip():
            raise ValueError(f"condition must be a non-empty string, got {self.condition!r}")
        if "\n" in self.condition:
            raise ValueError(f"condition must be one line, got {self.condition!r}")
        if isinstance(self.seed, bool):
            raise ValueError(f"seed must be an integer, got {self.seed!r}")
        try:
            seed = operator.index(self.seed)
        except TypeError:
            raise ValueError(f"seed must be an integer, got {self.seed!r}") from None
        if seed < 0:
            raise ValueError(f"seed must be non-negative, got {seed}")
        if not isinstance(self.params, Mapping):
            raise ValueError(f"params must be a mapping, got {type(self.params).__name__}")
        for name in self.params:
            if not isinstance(name, str):
                raise ValueError(f"parameter names must be strings, got {name!r}")
            if name in _RESERVED_COLUMNS:
                raise ValueError(f"parameter name {name!r} is reserved for the result table")
        try:
            params = json.loads(_canonical_json(dict(self.params)))
        except (TypeError, ValueError) as error:
            raise ValueError(f"params of condition {self.condition!r} are not JSON-serialisable "
                             f"with finite numbers: {error}") from None
        object.__setattr__(self, "seed", int(seed))
        object.__setattr__(self, "params", params)

    def to_json(self) -> dict[str, Any]:
        return {"condition": self.condition, "params": dict(self.params), "seed": self.seed}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> "RunSpec":
        return cls(condition=data["condition"], params=data["params"], seed=data["seed"])

    @functools.cached_property
    def canonical(self) -> str:
        """The spec as canonical JSON (sorted keys, no spaces): what the key hashes."""
        return _canonical_json(self.to_json())

    @functools.cached_property
    def key(self) -> str:
        """A stable, file-name-safe key: ``<condition slug>-s<seed>-<12 hex digits of SHA-256>``.

        The digest covers condition, params and seed (their canonical JSON), so it is the same
        in every process and on every machine, and differs whenever any of them differs.
        """
        slug = _KEY_SLUG.sub("_", self.condition).strip("._-")[:48] or "run"
        digest = hashlib.sha256(self.canonical.encode("ascii")).hexdigest()[:12]
        return f"{slug}-s{self.seed}-{digest}"

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, RunSpec):
            return NotImplemented
        return self.canonical == other.canonical

    def __hash__(self) -> int:
        return hash(self.canonical)


def spec_params(config: Any, *, omit_defaults: Iterable[str] = ()) -> dict[str, Any]:
    """The fields of the dataclass `config` as a run's parameters (the one codec of the studies).

    Nested dataclasses become dicts (`dataclasses.asdict`), in field order; the fields named in
    `omit_defaults` are left out while they hold their default, so a store made before such a
    field was added still resumes.  `from_spec_params` reads them back.
    """
    if not dataclasses.is_dataclass(config) or isinstance(config, type):
        raise ValueError(f"spec_params needs a dataclass instance, got {type(config).__name__}")
    params = dataclasses.asdict(config)
    defaults = {field.name: field.default for field in dataclasses.fields(config)}
    for name in omit_defaults:
        if name not in params:
            raise ValueError(f"{type(config).__name__} has no field {name!r}")
        if getattr(config, name) == defaults[name]:
            del params[name]
    return params


def from_spec_params(cls: type, params: Mapping[str, Any]) -> Any:
    """The dataclass `cls` from `spec_params`' parameters (absent fields take their defaults).

    A field whose declared type is a dataclass (or one of a union, e.g. ``Imbalance | None``)
    and whose value is a mapping is rebuilt from it.  Unknown names raise `ValueError`.
    """
    import typing

    names = {field.name for field in dataclasses.fields(cls)}
    unknown = sorted(set(params) - names)
    if unknown:
        raise ValueError(f"{cls.__name__} has no field {', '.join(map(repr, unknown))}")
    fields: dict[str, Any] = {}
    for name, value in params.items():
        if isinstance(value, Mapping):
            hint = typing.get_type_hints(cls)[name]
            kinds = typing.get_args(hint) or (hint,)
            nested = [kind for kind in kinds if dataclasses.is_dataclass(kind)]
            if len(nested) == 1:
                value = from_spec_params(nested[0], value)
        fields[name] = value
    return cls(**fields)


def grid(conditions: Mapping[str, Mapping[str, Any]] | Sequence[tuple[str, Mapping[str, Any]]],
         seeds: int | Iterable[int]) -> list[RunSpec]:
    """Every condition with every seed, condition-major: ``[c0 s0, c0 s1, .., c1 s0, ..]``.

    `conditions` maps a readable name to its parameters (or is a sequence of such pairs, for
    an order of your own); `seeds` is a count N (seeds 0 .. N-1) or the seeds themselves.
    """
    pairs = list(conditions.items()) if isinstance(conditions, Mapping) else list(conditions)
    if not pairs:
        raise ValueError("grid needs at least one condition")
    names = [name for name, _ in pairs]
    repeated = sorted({name for name in names if names.count(name) > 1})
    if repeated:
        raise ValueError(f"condition names must be unique, repeated: {', '.join(map(str, repeated))}")
    if isinstance(seeds, bool):
        raise ValueError(f"seeds must be a count or a sequence of seeds, got {seeds!r}")
    if isinstance(seeds, int):
        if seeds < 1:
            raise ValueError(f"the number of seeds must be positive, got {seeds}")
        seed_list = list(range(seeds))
    else:
        seed_list = list(seeds)
        if not seed_list:
            raise ValueError("grid needs at least one seed")
        if len(set(seed_list)) != len(seed_list):
            raise ValueError("seeds must be unique")
    return [RunSpec(name, params, seed) for name, params in pairs for seed in seed_list]


def conditions_product(axes: Mapping[str, Sequence[Any]], *, fixed: Mapping[str, Any] | None = None,
                       separator: str = "/") -> dict[str, dict[str, Any]]:
    """Every combination of the values of `axes`, named ``name=value`` joined by `separator`.

    ``conditions_product({"trajectory": ["hover", "lemniscate"], "loss_of_effectiveness": [0.0, 0.8]},
    fixed={"duration_s": 20.0})`` -> ``{"trajectory=hover/loss_of_effectiveness=0.0": {...}, ..}``:
    the first axis varies slowest; each condition's parameters are its axis values plus `fixed`
    (which must not repeat an axis).  Floats are named by their shortest exact form (``repr``),
    so two different values never share a name.
    """
    if not axes:
        raise ValueError("conditions_product needs at least one axis")
    fixed = dict(fixed or {})
    clash = sorted(set(fixed) & set(axes))
    if clash:
        raise ValueError(f"fixed parameters repeat the axes {', '.join(clash)}")
    combinations: list[tuple[list[str], dict[str, Any]]] = [([], {})]
    for axis, values in axes.items():
        values = list(values)
        if not values:
            raise ValueError(f"axis {axis!r} has no values")
        combinations = [(names + [f"{axis}={_value_name(value)}"], {**params, axis: value})
                        for names, params in combinations for value in values]
    conditions: dict[str, dict[str, Any]] = {}
    for names, params in combinations:
        name = separator.join(names)
        if name in conditions:
            raise ValueError(f"axis values repeat: condition {name!r} appears twice")
        conditions[name] = {**params, **fixed}
    return conditions


def _value_name(value: Any) -> str:
    if isinstance(value, float):
        return repr(value)
    if hasattr(value, "item") and callable(value.item):  # a numpy scalar
        return _value_name(value.item())
    return str(value)


@dataclasses.dataclass
class RunResult:
    """What a run function may return: a flat JSON-serialisable summary and, optionally, a time series.

    `timeseries` (a pandas DataFrame) is stored as Parquet only when the sweep asks for it
    (``keep_timeseries``); otherwise it is dropped in the worker, never shipped back.
    """

    summary: Mapping[str, Any]
    timeseries: Any = None


# --- what runs in a worker ----------------------------------------------------------------------

def _unpack(result: Any, keep_timeseries: bool) -> tuple[Mapping[str, Any], Any]:
    if isinstance(result, RunResult):
        return result.summary, (result.timeseries if keep_timeseries else None)
    if isinstance(result, Mapping):
        return result, None
    if callable(getattr(result, "summary", None)):  # an EpisodeRecord
        timeseries = result.frame() if keep_timeseries and callable(getattr(result, "frame", None)) else None
        return result.summary(), timeseries
    raise TypeError(f"the run function returned {type(result).__name__}; "
                    "expected a dict, a RunResult or an EpisodeRecord")


def _execute(run_fn: Callable[[RunSpec], Any], spec: RunSpec, keep_timeseries: bool) -> dict[str, Any]:
    """Run one spec; never raises for an error of the run (it is returned, with its traceback)."""
    started = time.perf_counter()
    payload: dict[str, Any] = {"status": "done", "summary": None, "error": None, "timeseries": None,
                               "worker": f"{socket.gethostname()}:{os.getpid()}"}
    try:
        summary, timeseries = _unpack(run_fn(spec), keep_timeseries)
        if not isinstance(summary, Mapping) or not all(isinstance(name, str) for name in summary):
            raise TypeError("the run's summary must be a mapping with string keys")
        # Normalised here, so a summary that cannot be stored is this run's error, found in the worker.
        payload["summary"] = json.loads(to_json_text(dict(summary), indent=None))
        if timeseries is not None:
            buffer = _bytes_io.BytesIO()
            timeseries.to_parquet(buffer)
            payload["timeseries"] = buffer.getvalue()
    except (Exception, SystemExit) as error:  # noqa: BLE001 - one bad run must not end the sweep
        payload.update(status="error", summary=None, timeseries=None, error={
            "type": type(error).__name__,
            "message": _one_line(error),
            "traceback": traceback.format_exc(),
        })
    payload["wall_time_s"] = time.perf_counter() - started
    return payload


def _one_line(error: BaseException) -> str:
    text = " ".join(str(error).split())
    return f"{type(error).__name__}: {text}" if text else type(error).__name__


def _worker_alive() -> int:
    return os.getpid()


@contextlib.contextmanager
def _sigint_ignored() -> Iterator[None]:
    """Ignore SIGINT in this process for the body (only in the main thread; elsewhere a no-op)."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _initialize_process_worker() -> None:
    # Ctrl-C reaches the whole process group; only the parent decides what it means.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _exit_with_parent()


# prctl(2) option: the signal the kernel sends this process when its parent dies.
_PR_SET_PDEATHSIG = 1


def _exit_with_parent() -> None:
    """Make this worker end when the sweep's process dies, however it dies.

    A parent that exits normally or on Ctrl-C shuts its pool down; one killed outright (SIGKILL,
    the OOM killer) cannot, and its idle workers would sleep forever on their call queue (seen
    after a ``kill -9`` of a long sweep).  On Linux the kernel can send a signal when the
    parent dies (prctl PR_SET_PDEATHSIG); SIGTERM ends a worker at once, as `_Pool.kill` does.
    The parent may already be gone by the time this runs: then the worker exits now.  Elsewhere
    this does nothing (the pool's own shutdown still applies).
    """
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
    except (OSError, AttributeError):  # no prctl in this libc: keep the pool's own shutdown
        return
    parent = multiprocessing.parent_process()
    if parent is not None and os.getppid() != parent.pid:
        os._exit(1)


@contextlib.contextmanager
def _one_thread_per_worker() -> Iterator[None]:
    """Set the BLAS/OpenMP thread variables to 1 (unless already set) while workers are started.

    Workers are new interpreters (spawn), which read these when numpy loads; the parent's own
    libraries are already loaded and are not affected.
    """
    added = [name for name in WORKER_THREAD_VARIABLES if name not in os.environ]
    for name in added:
        os.environ[name] = "1"
    try:
        yield
    finally:
        for name in added:
            os.environ.pop(name, None)


# --- the store -----------------------------------------------------------------------------------

def _remove_abandoned_temp_files(store: Path) -> int:
    """Delete the temp files a killed writer left (``.<name>.<random>.tmp``, `mjcsd.io`); returns how many.

    Only the holder of the store's lock writes to it, so with the lock held every such file is
    a dead writer's half-written copy that nothing will ever read.
    """
    removed = 0
    for folder in (store, store / RUNS_DIR, store / TIMESERIES_DIR):
        for path in folder.glob(".*.tmp") if folder.is_dir() else ():
            with contextlib.suppress(FileNotFoundError):
                path.unlink()
                removed += 1
    return removed


def _record_checksum(record: Mapping[str, Any]) -> str:
    """SHA-256 of a record's canonical JSON without its own ``checksum`` field.

    Floats are written by `repr` and read back exactly, so the digest of a record read back is
    the digest of the record written, whatever the file's indentation.
    """
    body = {name: value for name, value in record.items() if name != "checksum"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=True,
                      default=json_default)
    return hashlib.sha256(text.encode("ascii")).hexdigest()


def _record_problem(record: Any, stem: str) -> str | None:
    """What is wrong with a parsed run record (its schema and checksum), None if nothing."""
    if not isinstance(record, dict):
        return f"not a JSON object but {type(record).__name__}"
    form = record.get("format")
    if form not in (1, RECORD_FORMAT) or isinstance(form, bool):
        return f"unknown record format {form!r}"
    if form >= 2:  # format 1 (before checksums) is read on its schema alone
        if not isinstance(record.get("checksum"), str):
            return "no checksum"
        if record["checksum"] != _record_checksum(record):
            return "checksum mismatch: changed or damaged after it was written"
    if record.get("key") != stem:
        return f"key {record.get('key')!r} is not its file name"
    if not isinstance(record.get("spec"), dict):
        return "no spec"
    status = record.get("status")
    if status not in STATUSES:
        return f"unknown status {status!r}"
    if status == "done" and not isinstance(record.get("summary"), dict):
        return "status done without a summary"
    if status == "error" and not (isinstance(record.get("error"), dict)
                                  and isinstance(record["error"].get("message"), str)):
        return "status error without an error message"
    timeseries = record.get("timeseries")
    if timeseries is not None:
        if timeseries != f"{TIMESERIES_DIR}/{stem}.parquet":
            return f"time-series path {timeseries!r} is not this run's"
        if form >= 2 and not isinstance(record.get("timeseries_sha256"), str):
            return "a time series without its checksum"
    return None


def _warn(text: str) -> None:
    """A one-line warning on stderr, shown even with progress off (damage is never silent)."""
    from tqdm import tqdm

    tqdm.write(f"warning: {text}", file=sys.stderr)


def _set_aside(store: Path, path: Path, reason: str, what: str) -> Path:
    """Move a damaged file of the store to ``store/damaged/`` (never deleted) and say so in one line."""
    stamp = _datetime.datetime.now(_datetime.timezone.utc).strftime("%Y%m%dT%H%M%S.%fZ")
    target = store / DAMAGED_DIR / f"{path.name}.{stamp}"
    target.parent.mkdir(exist_ok=True)
    os.replace(path, target)
    _warn(f"{path.relative_to(store)} in {store} is damaged ({reason}); moved to "
          f"{target.relative_to(store)}, {what}")
    return target


def _read_record(path: Path) -> tuple[dict[str, Any] | None, str | None]:
    """(record with its spec parsed, None) or (None, what is wrong with the file)."""
    try:
        data = path.read_bytes()
    except OSError as error:
        return None, f"unreadable: {error.strerror or error}"
    if not data.strip():
        return None, "empty"
    try:
        record = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as error:
        return None, f"not JSON: {' '.join(str(error).split())[:120]}"
    problem = _record_problem(record, path.stem)
    if problem:
        return None, problem
    try:
        spec = RunSpec.from_json(record["spec"])
    except (ValueError, KeyError, TypeError) as error:
        return None, f"bad spec: {' '.join(str(error).split())[:120]}"
    if spec.key != path.stem:
        # An intact record (its checksum holds) under another key: a store written by another
        # key scheme, or files copied between stores.  Not damage; never rerun over it.
        raise StoreConflict(f"run record {path} holds the spec of key {spec.key}, not {path.stem}: "
                            "the store was edited or mixes key schemes; use another store")
    record["spec"] = spec
    return record, None


def _read_records(store: Path, *, heal: bool = False) -> dict[str, dict[str, Any]]:
    """Every valid run record of `store` by key.

    A record that fails its schema or checksum is left out with a one-line warning; with
    `heal` (the sweep, holding the store's lock) it is also moved to ``damaged/``, so that the
    run is redone.  Time series are checked where they are used (`_check_timeseries`, when a
    sweep asks for a run's series; `load_timeseries`), so that resuming a store of many large
    series does not read them all.
    """
    records: dict[str, dict[str, Any]] = {}
    runs = store / RUNS_DIR
    if not runs.is_dir():
        return records
    for path in sorted(runs.glob("*.json")):
        record, problem = _read_record(path)
        if record is None:
            if heal:
                _set_aside(store, path, problem, "the run will be redone")
            else:
                _warn(f"{path} is damaged ({problem}); left out (a sweep on this store redoes it)")
            continue
        records[path.stem] = record
    return records


def _check_timeseries(store: Path, record: dict[str, Any]) -> bool:
    """Whether the time series `record` points to is intact; a damaged one is moved to ``damaged/``
    (a missing one only said), and the record forgets it, so that the run is redone."""
    problem = _timeseries_problem(store, record)
    if problem is None:
        return True
    parquet = store / record["timeseries"]
    if parquet.is_file():
        _set_aside(store, parquet, problem, "its run will be redone")
    else:
        _warn(f"{parquet} is missing; its run will be redone")
    record["timeseries"] = None
    return False


def _timeseries_problem(store: Path, record: Mapping[str, Any]) -> str | None:
    path = store / record["timeseries"]
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return "missing"
    except OSError as error:
        return f"unreadable: {error.strerror or error}"
    expected = record.get("timeseries_sha256")
    if expected is not None:
        return None if hashlib.sha256(data).hexdigest() == expected else "checksum mismatch"
    try:  # a format-1 record: no checksum; at least the file must be a whole Parquet file
        import pyarrow.parquet as pq

        pq.read_metadata(_bytes_io.BytesIO(data))
    except Exception as error:  # noqa: BLE001 - pyarrow raises several types for a bad file
        return f"not a readable Parquet file: {' '.join(str(error).split())[:120]}"
    return None


def _record(spec: RunSpec, payload: Mapping[str, Any], timeseries_file: str | None) -> dict[str, Any]:
    timeseries = payload.get("timeseries") if timeseries_file else None
    record = {
        "format": RECORD_FORMAT,
        "key": spec.key,
        "spec": spec.to_json(),
        "status": payload["status"],
        "summary": payload["summary"],
        "error": payload["error"],
        "timeseries": timeseries_file,
        "timeseries_sha256": hashlib.sha256(timeseries).hexdigest() if timeseries is not None else None,
        "wall_time_s": payload.get("wall_time_s"),
        "worker": payload.get("worker"),
        "finished_at": _now(),
    }
    record["checksum"] = _record_checksum(record)
    return record


def _now() -> str:
    return _datetime.datetime.now(_datetime.timezone.utc).isoformat(timespec="seconds")


def _versions() -> dict[str, str]:
    versions = {"python": platform.python_version()}
    for package in ("mjcsd", "mujoco", "numpy", "pandas", "dm-control", "casadi"):
        try:
            versions[package] = importlib.metadata.version(package)
        except importlib.metadata.PackageNotFoundError:
            versions[package] = "not installed"
    return versions


@contextlib.contextmanager
def _store_lock(store: Path) -> Iterator[bool]:
    try:
        import fcntl
    except ImportError:  # no advisory locks on this platform; one writer is then the user's job
        yield False
        return
    with open(store / LOCK_FILE, "a+") as handle:
        try:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise StoreBusy(f"store {store} is in use by another sweep") from None
        try:
            yield True
        finally:
            fcntl.flock(handle.fileno(), fcntl.LOCK_UN)


# --- the sweep -----------------------------------------------------------------------------------

def run_sweep(
    run_fn: Callable[[RunSpec], Any],
    specs: Sequence[RunSpec],
    store: str | os.PathLike[str],
    *,
    jobs: int | None = None,
    backend: str = "process",
    dask_address: str | None = None,
    dask_client: Any = None,
    progress: bool = True,
    keep_timeseries: bool | Callable[[RunSpec], bool] = False,
    retry_errors: bool = True,
    name: str | None = None,
    start_method: str = "spawn",
):
    """Run every spec not yet in `store` and return one row per requested spec, in `specs` order.

    run_fn: called as ``run_fn(spec)``; returns a summary dict, a `RunResult` or an
        `EpisodeRecord`.  The process and Dask backends pickle it: use a module-level function
        (or a `functools.partial` of one).
    store: the sweep's folder (created).  Finished runs are skipped; runs stored as errors are
        run again unless ``retry_errors=False``; a stored run whose time series is asked for
        but missing is run again.
    keep_timeseries: store each run's time series (True), none (False), or those of the specs
        for which this predicate (called here, in the parent) is true, e.g. the first few seeds.
    jobs: parallel runs (default: every core available, `default_jobs`).
    backend: "process" (a local `ProcessPoolExecutor`), "dask" (the cluster at `dask_address`,
        the given `dask_client`, or a local cluster of `jobs` single-threaded worker processes),
        or "serial" (in this process, for debugging).
    start_method: how the process backend starts workers.  "spawn" (default): fresh
        interpreters; fork is unsafe once this process has threads (a tqdm monitor, a Dask
        client, BLAS pools) or a GL context: with a live MuJoCo EGL renderer in the parent, a
        fork pool whose runs render hung here (no run finished in 90 s; spawn did all four in
        6 s).  Workers get ``OMP_NUM_THREADS=1`` etc. (`WORKER_THREAD_VARIABLES`) unless those
        are set already (with "forkserver", only if a sweep started the fork server).

    A run that raises is stored with status "error" (its exception and traceback in its JSON)
    and appears as a row with ``outcome == "error"`` and the message in column ``error``; the
    sweep goes on.  A worker process that dies (a segfault, the out-of-memory killer) breaks
    the pool: the runs then in flight are rerun one at a time in a fresh worker, and the one
    that kills it again is stored as an error.  Ctrl-C stops submitting, keeps what has
    finished, waits for the runs in flight (process backend; a second Ctrl-C abandons them;
    Dask cancels them at once) and raises `SweepInterrupted`.

    The returned DataFrame has columns key, condition, seed, one per parameter (nested
    parameters flattened with dots), outcome (from the summary, or "error"), error (the one-line
    message, only where some run failed) and one per summary field; a summary field that
    repeats a spec column with another value is kept as ``result_<name>``.  ``frame.attrs``
    ``["sweep"]`` holds the counts: requested, skipped, ran, errors, store.
    """
    # Long on purpose: the sweep's one session from lock to summary (resume, validation, backend,
    # interrupt handling) reads as one sequence; each step is a helper below.
    specs = list(specs)
    for spec in specs:
        if not isinstance(spec, RunSpec):
            raise ValueError(f"specs must be RunSpec objects, got {type(spec).__name__}")
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if (dask_address is not None or dask_client is not None) and backend != "dask":
        raise ValueError(f"a Dask address or client needs backend='dask', not {backend!r}")
    if dask_address is not None and dask_client is not None:
        raise ValueError("give a Dask address or a Dask client, not both")
    jobs = default_jobs() if jobs is None else jobs
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs must be a positive integer, got {jobs!r}")
    if start_method not in multiprocessing.get_all_start_methods():
        raise ValueError(f"start_method must be one of {', '.join(multiprocessing.get_all_start_methods())}, "
                         f"got {start_method!r}")
    seen: set[str] = set()
    for spec in specs:
        if spec.key in seen:
            raise ValueError(f"condition {spec.condition!r} seed {spec.seed} is requested twice")
        seen.add(spec.key)
    if backend != "serial":
        try:
            pickle.dumps(run_fn)
        except Exception as error:  # noqa: BLE001 - any pickling failure means the same thing
            raise ValueError(f"the run function must be picklable for backend {backend!r} "
                             f"(a module-level function): {error}") from None

    if callable(keep_timeseries):
        keep: Keep = lambda spec: bool(keep_timeseries(spec))  # noqa: E731
    else:
        keep = lambda spec: bool(keep_timeseries)  # noqa: E731

    store = Path(store)
    store.mkdir(parents=True, exist_ok=True)
    name = name or store.resolve().name
    say = _Messages(progress)
    with _store_lock(store) as locked:
        abandoned = _remove_abandoned_temp_files(store) if locked else 0
        records = _read_records(store, heal=True)
        _check_consistent(specs, records, store)
        todo = [spec for spec in specs if not _finished(records.get(spec.key), store, keep(spec), retry_errors)]
        skipped = len(specs) - len(todo)
        session = {"started_at": _now(), "finished_at": None, "status": "running", "host": socket.gethostname(),
                   "pid": os.getpid(), "removed_temp_files": abandoned, "backend": backend, "jobs": jobs, "requested": len(specs), "skipped": skipped, "ran": 0,
                   "errors": 0, "kept_timeseries": sum(map(keep, todo)), "versions": _versions()}
        description = _start_session(store, name, session, locked=locked)
        say(f"sweep {name}: {len(specs)} runs, {skipped} already in {store} (skipped), {len(todo)} to run"
            + (f" on {backend} with {jobs} jobs" if todo else ""))

        (store / RUNS_DIR).mkdir(exist_ok=True)
        if any(map(keep, todo)):
            (store / TIMESERIES_DIR).mkdir(exist_ok=True)
        bar = _progress_bar(len(todo), name, progress)

        def finish(spec: RunSpec, payload: Mapping[str, Any]) -> None:
            timeseries_file = None
            if payload.get("timeseries") is not None:
                timeseries_file = f"{TIMESERIES_DIR}/{spec.key}.parquet"
            record = _record(spec, payload, timeseries_file)
            try:
                if timeseries_file is not None:
                    write_bytes_atomic(store / timeseries_file, payload["timeseries"])  # before its record
                write_json_atomic(store / RUNS_DIR / f"{spec.key}.json", record)
            except OSError as error:  # a full disk, a quota, a store on a file system that went away
                stored = sum(1 for other in specs if other.key in records)
                raise StoreWriteError(f"cannot write run {spec.key} to {store}: {error.strerror or error}; "
                                      f"the {stored} runs stored before it are kept: run the same sweep again "
                                      "once there is room") from None
            record["spec"] = spec
            records[spec.key] = record
            session["ran"] += 1
            if payload["status"] == "error":
                session["errors"] += 1
                bar.set_postfix(errors=session["errors"], refresh=False)
            bar.update(1)

        try:
            if todo:
                if backend == "serial":
                    _run_serial(run_fn, todo, keep, finish)
                elif backend == "process":
                    _run_processes(run_fn, todo, keep, finish, jobs, start_method, say)
                else:
                    _run_dask(run_fn, todo, keep, finish, jobs, dask_address, dask_client, say)
        except KeyboardInterrupt:
            bar.close()
            stored = sum(1 for spec in specs if spec.key in records)
            _end_session(store, description, session, "interrupted")
            message = (f"{stored} of {len(specs)} runs are stored in {store}; "
                       "run the same sweep again to resume")
            raise SweepInterrupted(message, stored=stored, requested=len(specs), store=store) from None
        except BaseException:
            bar.close()
            _end_session(store, description, session, "failed")
            raise
        bar.close()
        _end_session(store, description, session, "completed")

    frame = _frame([records[spec.key] for spec in specs])
    errors = [records[spec.key] for spec in specs if records[spec.key]["status"] == "error"]
    if todo or errors:
        say(f"sweep {name}: ran {session['ran']}, {session['errors']} new errors; "
            f"{len(errors)} of {len(specs)} runs are errors")
        for record in errors[:10]:
            spec = record["spec"]
            say(f"  error in {spec.condition} seed {spec.seed}: {record['error']['message']}")
        if len(errors) > 10:
            say(f"  ... and {len(errors) - 10} more (column 'error' of the result)")
    frame.attrs["sweep"] = {"store": str(store), "requested": len(specs), "skipped": skipped,
                            "ran": session["ran"], "errors": len(errors)}
    return frame


def _check_consistent(specs: Sequence[RunSpec], records: Mapping[str, Mapping[str, Any]], store: Path) -> None:
    by_condition_seed = {(record["spec"].condition, record["spec"].seed): record["spec"] for record in records.values()}
    for spec in specs:
        stored = records.get(spec.key)
        if stored is not None and stored["spec"] != spec:
            raise StoreConflict(f"store {store} holds key {spec.key} with spec {stored['spec'].canonical}, "
                                f"not the requested {spec.canonical}")
        other = by_condition_seed.get((spec.condition, spec.seed))
        if other is not None and other != spec:
            raise StoreConflict(
                f"store {store} already holds condition {spec.condition!r} seed {spec.seed} with parameters "
                f"{_canonical_json(other.params)}, not {_canonical_json(spec.params)}: "
                "a different experiment; use another store or another condition name")


def _finished(record: Mapping[str, Any] | None, store: Path, keep_timeseries: bool, retry_errors: bool) -> bool:
    if record is None:
        return False
    if record["status"] == "error":
        return not retry_errors
    if keep_timeseries:
        return bool(record.get("timeseries")) and _check_timeseries(store, record)
    return True


def _start_session(store: Path, name: str, session: dict[str, Any], *, locked: bool = True) -> dict[str, Any]:
    """Append `session` to ``sweep.json`` (a damaged one is set aside and started afresh).

    Sessions still marked "running" were ended without closing (SIGKILL, power loss): with the
    store's lock held by this session (`locked`) none of them can be alive, so each is marked
    "stale"; without a lock (no `fcntl`), only those of this host whose process is gone.
    """
    path = store / SWEEP_FILE
    description: dict[str, Any] = {"name": name, "sessions": []}
    if path.is_file():
        problem = None
        try:
            loaded = json.loads(path.read_bytes().decode("utf-8"))
        except (OSError, UnicodeDecodeError, ValueError) as error:
            problem = f"not JSON: {' '.join(str(error).split())[:120]}"
        else:
            if not (isinstance(loaded, dict) and isinstance(loaded.get("sessions"), list)
                    and all(isinstance(entry, dict) for entry in loaded["sessions"])):
                problem = "not a sweep description (no list of sessions)"
            else:
                description = loaded
        if problem:
            _set_aside(store, path, problem, "a new one is started (the runs are unaffected)")
    for entry in description["sessions"]:
        if entry.get("status") == "running" and (locked or _process_gone(entry)):
            entry["status"] = "stale"
            entry["stale_note"] = (f"found still marked running at {_now()}: its process ended without "
                                   "closing the session (killed, or the machine went down)")
    description["sessions"].append(session)
    write_json_atomic(path, description)
    return description


def _process_gone(session: Mapping[str, Any]) -> bool:
    """True when `session` ran on this host and its process no longer exists."""
    pid = session.get("pid")
    if session.get("host") != socket.gethostname() or not isinstance(pid, int) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except OSError:  # alive, owned by someone else
        return False
    return pid == os.getpid()  # this very process cannot be running another session of it


def _end_session(store: Path, description: dict[str, Any], session: dict[str, Any], status: str) -> None:
    session["status"], session["finished_at"] = status, _now()
    try:
        write_json_atomic(store / SWEEP_FILE, description)
    except OSError as error:  # e.g. the disk that stopped the sweep is still full: the runs matter, not this
        _warn(f"cannot update {store / SWEEP_FILE} ({error.strerror or error}); the next sweep marks "
              "this session stale")


class _Messages:
    def __init__(self, enabled: bool):
        self.enabled = enabled

    def __call__(self, text: str) -> None:
        if self.enabled:
            from tqdm import tqdm

            tqdm.write(text, file=sys.stderr)


def _progress_bar(total: int, name: str, enabled: bool):
    from tqdm import tqdm

    # smoothing=0: the rate (and so the ETA) is the average since the start, not a moving one;
    # a sweep mixes runs whose costs differ by 100x (a 10 s cart-pole episode, a 4 kHz flight),
    # and a moving average makes the ETA jump with whichever kind just finished.
    return tqdm(total=total, desc=name, unit="run", disable=not enabled or total == 0, file=sys.stderr,
                dynamic_ncols=True, smoothing=0)


# --- backends ------------------------------------------------------------------------------------

Finish = Callable[[RunSpec, Mapping[str, Any]], None]
Keep = Callable[[RunSpec], bool]


def _run_serial(run_fn: Callable[[RunSpec], Any], todo: Sequence[RunSpec], keep: Keep, finish: Finish) -> None:
    for spec in todo:
        finish(spec, _execute(run_fn, spec, keep(spec)))


def _failure_payload(message: str, error_type: str) -> dict[str, Any]:
    return {"status": "error", "summary": None, "timeseries": None, "worker": None, "wall_time_s": None,
            "error": {"type": error_type, "message": message, "traceback": None}}


class _Pool:
    """A `ProcessPoolExecutor` of spawned, Ctrl-C-immune workers that can be killed outright."""

    def __init__(self, workers: int, start_method: str):
        self.executor = concurrent.futures.ProcessPoolExecutor(
            max_workers=workers, mp_context=multiprocessing.get_context(start_method),
            initializer=_initialize_process_worker)

    def check_workers_start(self) -> None:
        """Raise if a worker dies before it runs anything (then every run would, for the same reason)."""
        try:
            with _sigint_ignored():
                future = self.executor.submit(_worker_alive)
            future.result()
        except concurrent.futures.process.BrokenProcessPool:
            self.kill()
            raise RuntimeError(
                "the sweep's worker processes die at start-up (their error is printed above); a script "
                "that starts a sweep must guard its entry point with `if __name__ == \"__main__\":`") from None

    def submit(self, run_fn, spec: RunSpec, keep_timeseries: bool) -> concurrent.futures.Future:
        # A submit may start a worker (spawn: fork + exec).  A worker that inherits SIGINT
        # ignored never installs Python's KeyboardInterrupt handler, so a Ctrl-C while it is
        # still importing cannot print its traceback; the parent ignores Ctrl-C only for the
        # few milliseconds of the start (a Ctrl-C exactly then is lost: press it again).
        with _sigint_ignored():
            return self.executor.submit(_execute, run_fn, spec, keep_timeseries)

    def close(self) -> None:
        self.executor.shutdown(wait=True, cancel_futures=True)

    def kill(self) -> None:
        # ProcessPoolExecutor has no public way to stop a running task; its workers are ours.
        processes = list((getattr(self.executor, "_processes", None) or {}).values())
        for process in processes:
            with contextlib.suppress(Exception):
                process.terminate()
        self.executor.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            with contextlib.suppress(Exception):
                process.join(timeout=5)


def _run_processes(run_fn, todo: Sequence[RunSpec], keep: Keep, finish: Finish, jobs: int,
                   start_method: str, say: Callable[[str], None]) -> None:
    pending = deque(todo)
    window = 2 * jobs  # enough queued work to keep every worker busy; the rest is not yet submitted
    with _one_thread_per_worker():
        pool = _Pool(jobs, start_method)
        in_flight: dict[concurrent.futures.Future, RunSpec] = {}
        try:
            pool.check_workers_start()
            while pending or in_flight:
                broken = False
                while pending and len(in_flight) < window:
                    try:
                        future = pool.submit(run_fn, pending[0], keep(pending[0]))
                    except concurrent.futures.process.BrokenProcessPool:
                        broken = True
                        break
                    in_flight[future] = pending.popleft()
                if not broken:
                    done, _ = concurrent.futures.wait(in_flight, return_when=concurrent.futures.FIRST_COMPLETED)
                    for future in done:
                        try:
                            payload = future.result()
                        except concurrent.futures.process.BrokenProcessPool:
                            broken = True  # the run stays in flight: a suspect
                            continue
                        except Exception as error:  # noqa: BLE001 - e.g. a result that would not unpickle
                            payload = _failure_payload(_one_line(error), type(error).__name__)
                        finish(in_flight.pop(future), payload)
                if broken:
                    pool.kill()
                    suspects = []
                    for future, spec in in_flight.items():
                        if future.done() and not future.cancelled() and future.exception() is None:
                            finish(spec, future.result())  # finished before the pool broke
                        else:
                            suspects.append(spec)
                    in_flight.clear()
                    say(f"a worker process died; rerunning the {len(suspects)} runs in flight one at a time")
                    _isolate(run_fn, suspects, keep, finish, start_method)
                    pool = _Pool(jobs, start_method)
        except KeyboardInterrupt:
            _drain(pool, in_flight, finish, say)
            raise
        except BaseException:
            pool.kill()
            raise
        pool.close()


def _drain(pool: _Pool, in_flight: dict[concurrent.futures.Future, RunSpec], finish: Finish,
           say: Callable[[str], None]) -> None:
    """After a Ctrl-C: drop what has not started, store what finishes; a second Ctrl-C kills the rest."""
    for future in list(in_flight):
        if future.cancel():
            del in_flight[future]
    if not in_flight:
        pool.kill()
        return
    say(f"stopping: waiting for the {len(in_flight)} runs in flight (Ctrl-C again to abandon them)")
    try:
        for future in concurrent.futures.as_completed(list(in_flight)):
            spec = in_flight.pop(future)
            with contextlib.suppress(Exception):
                finish(spec, future.result())
    except KeyboardInterrupt:
        pass
    pool.kill()


def _isolate(run_fn, suspects: Sequence[RunSpec], keep: Keep, finish: Finish, start_method: str) -> None:
    """Run each suspect of a pool crash alone, so that only the run that kills its worker is an error."""
    pool = _Pool(1, start_method)
    try:
        for spec in suspects:
            future = pool.submit(run_fn, spec, keep(spec))
            try:
                payload = future.result()
            except concurrent.futures.process.BrokenProcessPool:
                payload = _failure_payload("the worker process running this run died (a crash in native code, "
                                           "or killed, e.g. by the out-of-memory killer)", "WorkerDied")
                pool.kill()
                pool = _Pool(1, start_method)
            except Exception as error:  # noqa: BLE001
                payload = _failure_payload(_one_line(error), type(error).__name__)
            finish(spec, payload)
    except KeyboardInterrupt:
        pool.kill()
        raise
    pool.close()


DASK_CONNECT_TIMEOUT_S = 10.0  # to reach a scheduler, and to reconnect to one that went away
DASK_LOST_TIMEOUT_S = 45.0  # a client not connected for this long ends the sweep (Dask's own reconnect gives up sooner)
DASK_POLL_S = 1.0  # how often the sweep looks at its connection while it waits for runs


def _scheduler_host_port(address: str) -> tuple[str, int] | None:
    """(host, port) of a TCP scheduler address (``tcp://``, ``tls://`` or bare ``HOST:PORT``), else None."""
    match = re.fullmatch(r"(?:(tcp|tls)://)?\[?([^\s\[\]/]+?)\]?:(\d+)/?", address.strip())
    if match is None or ("://" in address and match.group(1) is None):
        return None
    return match.group(2), int(match.group(3))


def check_scheduler_reachable(address: str, timeout_s: float = DASK_CONNECT_TIMEOUT_S) -> None:
    """Refuse at once an address where nothing listens (Dask would retry for its whole timeout)."""
    host_port = _scheduler_host_port(address)
    if host_port is None:
        return  # another transport (inproc://, ucx://): left to Dask
    try:
        with socket.create_connection(host_port, timeout=timeout_s):
            pass
    except OSError as error:
        reason = error.strerror or type(error).__name__
        raise SweepBackendError(f"no Dask scheduler reachable at {address}: {reason}", exit_code=2) from None


DASK_MISSING = "backend 'dask' needs dask[distributed], which is not installed: pip install 'mjcsd[dask]'"


def dask_available() -> bool:
    """Whether dask and distributed are installed: looked up, not imported.

    Dask is an extra (``pip install 'mjcsd[dask]'``); the process and serial backends never
    import it, and only `_run_dask` does, when the dask backend runs.
    """
    return all(importlib.util.find_spec(name) is not None for name in ("dask", "distributed"))


def _connect_dask(address: str):
    from dask.distributed import Client

    check_scheduler_reachable(address)
    try:
        return Client(address, timeout=DASK_CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError) as error:
        raise SweepBackendError(f"cannot connect to the Dask scheduler at {address}: {_one_line(error)}",
                                exit_code=2) from None


def _run_dask(run_fn, todo: Sequence[RunSpec], keep: Keep, finish: Finish, jobs: int,
              address: str | None, client: Any, say: Callable[[str], None]) -> None:
    try:
        from dask.distributed import Client, LocalCluster, wait
    except ImportError:
        raise ValueError(DASK_MISSING) from None
    with contextlib.ExitStack() as stack:
        stack.enter_context(_one_thread_per_worker())
        if client is None:
            if address is not None:
                client = stack.enter_context(_connect_dask(address))
            else:
                cluster = stack.enter_context(LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True,
                                                           dashboard_address=None))
                client = stack.enter_context(Client(cluster))
        threads = sum(client.nthreads().values()) or jobs
        window = max(2 * threads, 2 * jobs)
        pending = deque(todo)
        in_flight: dict[Any, RunSpec] = {}
        disconnected_since: float | None = None

        def check_connection() -> None:
            nonlocal disconnected_since
            status = getattr(client, "status", "running")
            if status == "running":
                disconnected_since = None
                return
            now = time.monotonic()
            disconnected_since = disconnected_since or now
            if status in ("closed", "closing", "failed") or now - disconnected_since > DASK_LOST_TIMEOUT_S:
                raise SweepBackendError(
                    f"lost the Dask scheduler at {address or 'the given client'} (client {status}); every finished "
                    f"run is stored, {len(pending) + len(in_flight)} were not run: run the same sweep again to resume",
                    exit_code=1)

        try:
            while pending or in_flight:
                check_connection()
                while pending and len(in_flight) < window and disconnected_since is None:
                    spec = pending.popleft()
                    in_flight[client.submit(_execute, run_fn, spec, keep(spec), pure=False)] = spec
                try:
                    done, _ = wait(list(in_flight), timeout=DASK_POLL_S, return_when="FIRST_COMPLETED")
                except TimeoutError:
                    continue
                except concurrent.futures.CancelledError:  # Dask's wait raises when a future was cancelled
                    done = [future for future in in_flight if future.done()]
                for future in done:
                    spec = in_flight.pop(future)
                    if future.status == "cancelled":
                        # Cancelled by Dask, not by this sweep (a lost scheduler cancels every
                        # future): not a result of the run; submitted again once connected.
                        pending.appendleft(spec)
                        continue
                    try:
                        payload = future.result()
                    except Exception as error:  # noqa: BLE001 - a run that kills its workers (KilledWorker)
                        payload = _failure_payload(_one_line(error), type(error).__name__)
                    finish(spec, payload)
                if disconnected_since is None and any(f.status == "cancelled" for f in done):
                    time.sleep(0.1)  # give the client a moment to notice a lost connection
        except KeyboardInterrupt:
            with contextlib.suppress(Exception):
                client.cancel(list(in_flight))
            raise
        except SweepBackendError:
            with contextlib.suppress(Exception):
                client.cancel(list(in_flight))
            raise


# --- reading a store -----------------------------------------------------------------------------

def _flatten(prefix: str, value: Any, into: dict[str, Any]) -> None:
    if isinstance(value, Mapping) and value:
        for name, inner in value.items():
            _flatten(f"{prefix}.{name}" if prefix else str(name), inner, into)
    else:
        into[prefix] = value


def _same(a: Any, b: Any) -> bool:
    try:
        return bool(a == b)
    except Exception:  # noqa: BLE001 - e.g. arrays; treat as different
        return False


def _frame(records: Sequence[Mapping[str, Any]]):
    import pandas as pd

    rows = []
    any_error = any(record["status"] == "error" for record in records)
    for record in records:
        spec: RunSpec = record["spec"]
        row: dict[str, Any] = {"key": spec.key, "condition": spec.condition, "seed": spec.seed}
        _flatten("", dict(spec.params), row)
        if record["status"] == "error":
            row["outcome"] = "error"
        summary: dict[str, Any] = {}
        _flatten("", record.get("summary") or {}, summary)
        for name, value in summary.items():
            if name in row and not _same(row[name], value):
                row[f"result_{name}"] = value
            elif name not in row:
                row[name] = value
        if any_error:
            row["error"] = record["error"]["message"] if record["status"] == "error" else None
        rows.append(row)
    columns = ["key", "condition", "seed"]
    for row in rows:
        columns += [name for name in row if name not in columns]
    return pd.DataFrame(rows, columns=columns)


def load_results(store: str | os.PathLike[str], *, include_errors: bool = True):
    """Every run stored in `store` as a DataFrame (the columns of `run_sweep`'s), sorted by condition, seed.

    Raises `ValueError` for a folder that is not a sweep store.
    """
    store = Path(store)
    if not (store / RUNS_DIR).is_dir() and not (store / SWEEP_FILE).is_file():
        raise ValueError(f"{store} is not a sweep store (no {RUNS_DIR}/ and no {SWEEP_FILE})")
    records = sorted(_read_records(store).values(),
                     key=lambda record: (record["spec"].condition, record["spec"].seed, record["key"]))
    if not include_errors:
        records = [record for record in records if record["status"] != "error"]
    return _frame(records).reset_index(drop=True)


def load_timeseries(store: str | os.PathLike[str], key: str):
    """The stored time series (a DataFrame) of the run with `key`; `ValueError` if there is none.

    The file is checked against the checksum its run record holds: a damaged one is a
    `ValueError` (with a one-line warning), never a silently shorter series.
    """
    store = Path(store)
    path = store / TIMESERIES_DIR / f"{key}.parquet"
    if not path.is_file():
        raise ValueError(f"no time series stored for run {key} in {store}")
    record_path = store / RUNS_DIR / f"{key}.json"
    record, problem = _read_record(record_path) if record_path.is_file() else (None, None)
    if record is not None and record.get("timeseries"):
        problem = _timeseries_problem(store, record)
    elif record is None and problem is None:
        problem = _timeseries_problem(store, {"timeseries": f"{TIMESERIES_DIR}/{key}.parquet"})
    if problem:
        _warn(f"time series {path} is damaged ({problem}); a sweep on this store redoes its run")
        raise ValueError(f"the time series of run {key} in {store} is damaged ({problem})")
    import pandas as pd

    return pd.read_parquet(path)
