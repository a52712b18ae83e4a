"""`run_sweep`: one session on a store, from its lock to its result table.

The steps, each a function below: check the arguments (`_checked_arguments`), open the session
(`_open_session`: heal and read the store, refuse a conflicting one, plan what to run), run what is
left on the chosen backend, storing each run the moment it finishes (`_Recorder`), close the session
(completed, interrupted or failed) and build the table (`_result_table`).

What a sweep does when runs fail: a run that raises is stored with status "error" (its exception
and traceback in its JSON) and appears as a row with ``outcome == "error"`` and the message in
column ``error``; the sweep goes on.  A worker process that dies (a segfault, the out-of-memory
killer) breaks the pool: the runs then in flight are rerun one at a time in a fresh worker, and
the one that kills it again is stored as an error.  Ctrl-C stops submitting, keeps what has
finished, waits for the runs in flight (process backend; a second Ctrl-C abandons them; Dask
cancels them at once) and raises `SweepInterrupted`.

Why workers are spawned by default (`run_sweep`'s ``start_method``): fork is unsafe once this
process has threads (a tqdm monitor, a Dask client, BLAS pools) or a GL context: with a live
MuJoCo EGL renderer in the parent, a fork pool whose runs render hung here (no run finished in
90 s; spawn did all four in 6 s).  Workers get ``OMP_NUM_THREADS=1`` etc.
(`WORKER_THREAD_VARIABLES`) unless those are set already (with "forkserver", only if a sweep
started the fork server).
"""

from __future__ import annotations

import multiprocessing
import os
import pickle
import socket
import sys
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from mjcsd.io import write_bytes_atomic, write_json_atomic
from mjcsd.sweep.dask_backend import _run_dask
from mjcsd.sweep.errors import StoreUnusable, StoreWriteError, SweepInterrupted
from mjcsd.sweep.process import Keep, _run_processes, _run_serial, default_jobs
from mjcsd.sweep.specs import RunSpec
from mjcsd.sweep.store import (_FOLDERS, RUNS_DIR, TIMESERIES_DIR, _check_consistent, _end_session, _finished, _now,
                               _read_description, _read_records, _record, _remove_abandoned_temp_files, _start_session,
                               _store_lock, _versions, heal_layout)
from mjcsd.sweep.table import _frame

BACKENDS = ("process", "dask", "serial")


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
    experiment: str | None = None,
    dask_timeout_s: float | None = None,
    dask_wait_workers_s: float | None = None,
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
    start_method: how the process backend starts workers: "spawn" (default; fresh interpreters,
        see the module's docstring for why), "forkserver" or "fork".
    A run that raises is a row with ``outcome == "error"``; Ctrl-C raises `SweepInterrupted`
    (the module's docstring says what happens to the runs).

    The returned DataFrame has columns key, condition, seed, one per parameter (nested
    parameters flattened with dots), outcome (from the summary, or "error"), error (the one-line
    message, only where some run failed) and one per summary field; a summary field that
    repeats a spec column with another value is kept as ``result_<name>``.  ``frame.attrs``
    ``["sweep"]`` holds the counts: requested, skipped, ran, errors, store.

    experiment: the experiment that owns the store (e.g. the script's name), recorded in
        ``sweep.json``; a store owned by another experiment is refused (`StoreConflict`) before
        anything in it is read, healed or written.  A store without an owner (older, or written
        with None) takes this one.
    dask_timeout_s: how long the Dask backend waits for a scheduler to connect and, during the
        sweep, to answer (default `DASK_CONNECT_TIMEOUT_S`); a scheduler that does not answer in
        time ends the sweep (`SweepBackendError`).
    dask_wait_workers_s: how long a Dask scheduler may have no worker at all before the sweep
        gives up (`SweepBackendError`, default `DASK_WAIT_WORKERS_S`); it says that it waits.
    """
    specs = list(specs)
    jobs = _checked_arguments(run_fn, specs, jobs=jobs, backend=backend, dask_address=dask_address,
                              dask_client=dask_client, start_method=start_method, experiment=experiment,
                              dask_timeout_s=dask_timeout_s, dask_wait_workers_s=dask_wait_workers_s)
    keep = _keep_predicate(keep_timeseries)
    store = _store_folder(store)
    name = name or store.resolve().name
    say = _Messages(progress)

    def run_backend(todo: Sequence[RunSpec], finish: Callable[[RunSpec, Mapping[str, Any]], None]) -> None:
        if backend == "serial":
            _run_serial(run_fn, todo, keep, finish)
        elif backend == "process":
            _run_processes(run_fn, todo, keep, finish, jobs, start_method, say)
        else:
            _run_dask(run_fn, todo, keep, finish, jobs, dask_address, dask_client, say,
                      timeout_s=dask_timeout_s, wait_workers_s=dask_wait_workers_s)

    with _store_lock(store) as locked:
        session = _open_session(store, specs, keep, name=name, experiment=experiment, backend=backend, jobs=jobs,
                                retry_errors=retry_errors, locked=locked, say=say)
        _run_session(session, _Recorder(store, specs, session, _progress_bar(len(session.todo), name, progress)),
                     run_backend)
    return _result_table(specs, session, name, say)


def _run_session(session: "_Session", recorder: "_Recorder", run_backend: Callable[..., None]) -> None:
    """Run what is left, each run stored as it finishes, and close the session: completed, or
    interrupted (`SweepInterrupted`, saying how many are stored), or failed (re-raised)."""
    try:
        if session.todo:
            run_backend(session.todo, recorder.finish)
    except KeyboardInterrupt:
        recorder.bar.close()
        session.end("interrupted")
        stored, requested = recorder.stored(), len(session.specs)
        message = f"{stored} of {requested} runs are stored in {session.store}; run the same sweep again to resume"
        raise SweepInterrupted(message, stored=stored, requested=requested, store=session.store) from None
    except BaseException:
        recorder.bar.close()
        session.end("failed")
        raise
    recorder.bar.close()
    session.end("completed")


def _checked_arguments(run_fn: Callable[[RunSpec], Any], specs: Sequence[RunSpec], *, jobs: int | None,
                       backend: str, dask_address: str | None, dask_client: Any, start_method: str,
                       experiment: str | None, dask_timeout_s: float | None, dask_wait_workers_s: float | None) -> int:
    """Refuse what `run_sweep` cannot do (one-line `ValueError`s); return the number of jobs."""
    for label, value in (("dask_timeout_s", dask_timeout_s), ("dask_wait_workers_s", dask_wait_workers_s)):
        if value is not None and not (isinstance(value, (int, float)) and not isinstance(value, bool)
                                      and 0 < value < float("inf")):
            raise ValueError(f"{label} must be a positive number of seconds, got {value!r}")
    if experiment is not None and (not isinstance(experiment, str) or not experiment.strip()):
        raise ValueError(f"experiment must be a non-empty string, got {experiment!r}")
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
    return jobs


def _store_folder(store: str | os.PathLike[str]) -> Path:
    """The store's folder, created; `StoreUnusable` (one line) where it cannot be one."""
    folder = Path(store)
    if (folder.exists() or folder.is_symlink()) and not folder.is_dir():
        kind = "a link to nothing" if not folder.exists() else "not a folder"
        raise StoreUnusable(f"the store {folder} is {kind}")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise StoreUnusable(f"cannot make the store {folder}: {error.strerror or error}") from None
    return folder


def _keep_predicate(keep_timeseries: bool | Callable[[RunSpec], bool]) -> Keep:
    if callable(keep_timeseries):
        return lambda spec: bool(keep_timeseries(spec))
    return lambda spec: bool(keep_timeseries)


class _Session:
    """One session on a store: the records read, the runs to do, and its entry in ``sweep.json``."""

    def __init__(self, store: Path, specs: Sequence[RunSpec], records: dict[str, dict[str, Any]],
                 todo: list[RunSpec], entry: dict[str, Any], description: dict[str, Any]):
        self.store, self.specs, self.records, self.todo = store, specs, records, todo
        self.entry, self.description = entry, description
        self.skipped = len(specs) - len(todo)

    def end(self, status: str) -> None:
        _end_session(self.store, self.description, self.entry, status)


def _open_session(store: Path, specs: Sequence[RunSpec], keep: Keep, *, name: str, experiment: str | None,
                  backend: str, jobs: int, retry_errors: bool, locked: bool, say: Callable[[str], None]) -> _Session:
    """With the store's lock held: refuse another experiment's store, heal and read the store, refuse a
    conflicting one, plan the runs, and append this session to ``sweep.json``."""
    description = _read_description(store, name, experiment)
    heal_layout(store, _FOLDERS)
    abandoned = _remove_abandoned_temp_files(store) if locked else 0
    records = _read_records(store, heal=True)
    _check_consistent(specs, records, store)
    todo = [spec for spec in specs if not _finished(records.get(spec.key), store, keep(spec), retry_errors)]
    skipped = len(specs) - len(todo)
    entry = {"started_at": _now(), "finished_at": None, "status": "running", "host": socket.gethostname(),
             "pid": os.getpid(), "removed_temp_files": abandoned, "backend": backend, "jobs": jobs,
             "requested": len(specs), "skipped": skipped, "ran": 0, "errors": 0,
             "kept_timeseries": sum(map(keep, todo)), "versions": _versions()}
    _start_session(store, description, entry, locked=locked)
    say(f"sweep {name}: {len(specs)} runs, {skipped} already in {store} (skipped), {len(todo)} to run"
        + (f" on {backend} with {jobs} jobs" if todo else ""))
    (store / RUNS_DIR).mkdir(exist_ok=True)
    if any(map(keep, todo)):
        (store / TIMESERIES_DIR).mkdir(exist_ok=True)
    return _Session(store, specs, records, todo, entry, description)


class _Recorder:
    """Stores each run the moment it finishes (its time series, then its record) and counts it."""

    def __init__(self, store: Path, specs: Sequence[RunSpec], session: _Session, bar: Any):
        self.store, self.specs, self.session, self.bar = store, specs, session, bar

    def stored(self) -> int:
        return sum(1 for spec in self.specs if spec.key in self.session.records)

    def finish(self, spec: RunSpec, payload: Mapping[str, Any]) -> None:
        timeseries_file = None
        if payload.get("timeseries") is not None:
            timeseries_file = f"{TIMESERIES_DIR}/{spec.key}.parquet"
        record = _record(spec, payload, timeseries_file)
        try:
            if timeseries_file is not None:
                write_bytes_atomic(self.store / timeseries_file, payload["timeseries"])  # before its record
            write_json_atomic(self.store / RUNS_DIR / f"{spec.key}.json", record)
        except OSError as error:  # a full disk, a quota, a store on a file system that went away
            raise StoreWriteError(f"cannot write run {spec.key} to {self.store}: {error.strerror or error}; "
                                  f"the {self.stored()} runs stored before it are kept: run the same sweep again "
                                  "once there is room") from None
        record["spec"] = spec
        self.session.records[spec.key] = record
        entry = self.session.entry
        entry["ran"] += 1
        if payload["status"] == "error":
            entry["errors"] += 1
            self.bar.set_postfix(errors=entry["errors"], refresh=False)
        self.bar.update(1)


def _result_table(specs: Sequence[RunSpec], session: _Session, name: str, say: Callable[[str], None]):
    """The table of every requested run, in `specs` order, with the session's counts; the errors said."""
    records = session.records
    frame = _frame([records[spec.key] for spec in specs])
    errors = [records[spec.key] for spec in specs if records[spec.key]["status"] == "error"]
    if session.todo or errors:
        say(f"sweep {name}: ran {session.entry['ran']}, {session.entry['errors']} new errors; "
            f"{len(errors)} of {len(specs)} runs are errors")
        for record in errors[:10]:
            spec = record["spec"]
            say(f"  error in {spec.condition} seed {spec.seed}: {record['error']['message']}")
        if len(errors) > 10:
            say(f"  ... and {len(errors) - 10} more (column 'error' of the result)")
    frame.attrs["sweep"] = {"store": str(session.store), "requested": len(specs), "skipped": session.skipped,
                            "ran": session.entry["ran"], "errors": len(errors)}
    return frame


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
