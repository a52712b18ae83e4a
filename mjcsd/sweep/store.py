"""The store: one folder per sweep, one checksummed JSON record per run, validated and healed when read.

Layout and behaviour are described in the package docstring (`mjcsd.sweep`) and in
docs/sweep-store.md: every record is checked (schema and checksum) when a sweep reads it, a damaged
file is moved to ``damaged/`` and its run redone, sessions are appended to ``sweep.json``, and one
advisory lock keeps a second writer out.
"""

from __future__ import annotations

import contextlib
import datetime as _datetime
import hashlib
import importlib.metadata
import io as _bytes_io
import json
import os
import platform
import socket
import sys
from pathlib import Path
from typing import Any, Iterator, Mapping, Sequence

from mjcsd.io import json_default, remove_abandoned_temp_files, write_json_atomic
from mjcsd.sweep.errors import StoreBusy, StoreConflict, StoreUnusable
from mjcsd.sweep.specs import RunSpec, _canonical_json
from mjcsd.sweep.table import _frame

SWEEP_FILE = "sweep.json"
RUNS_DIR = "runs"
TIMESERIES_DIR = "timeseries"
LOCK_FILE = ".lock"
RECORD_FORMAT = 2  # version of the per-run JSON layout (2: checksums of the record and its Parquet)
STATUSES = ("done", "error")
DAMAGED_DIR = "damaged"

def _remove_abandoned_temp_files(store: Path) -> int:
    """Delete the temp files a killed writer left in the store (`mjcsd.io.remove_abandoned_temp_files`);
    returns how many.

    Only the holder of the store's lock writes to it, so with the lock held every such file is
    a dead writer's half-written copy that nothing will ever read.
    """
    return sum(remove_abandoned_temp_files(folder, writers_gone=True)
               for folder in (store, store / RUNS_DIR, store / TIMESERIES_DIR) if folder.is_dir())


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
    if form == 1 and not isinstance(form, bool):
        # Format 1 (before checksums) cannot be told from an edited record, or from a format-2
        # record whose format was changed: its format must not switch the checksum off.
        return "format 1, written without a checksum, so it cannot be checked"
    if form != RECORD_FORMAT or isinstance(form, bool):
        return f"unknown record format {form!r}"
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
        if not isinstance(record.get("timeseries_sha256"), str):
            return "a time series without its checksum"
    return None


def _warn(text: str) -> None:
    """A one-line warning on stderr, shown even with progress off (damage is never silent)."""
    from tqdm import tqdm

    tqdm.write(f"warning: {text}", file=sys.stderr)


def _set_aside(store: Path, path: Path, reason: str, what: str) -> Path:
    """Move a damaged file of the store to ``store/damaged/`` (never deleted) and say so in one line."""
    target = _damaged_folder(store) / f"{path.name}.{_stamp()}"
    os.replace(path, target)
    _warn(f"{path.relative_to(store)} in {store} is damaged ({reason}); moved to "
          f"{target.relative_to(store)}, {what}")
    return target


def _stamp() -> str:
    return _datetime.datetime.now(_datetime.timezone.utc).strftime("%Y%m%dT%H%M%S.%fZ")


def _damaged_folder(store: Path) -> Path:
    """``store/damaged/``, made a folder: a file (or a dangling link) of that name is moved into it."""
    folder = store / DAMAGED_DIR
    if folder.is_dir():
        return folder
    if folder.exists() or folder.is_symlink():
        aside = store / f".{DAMAGED_DIR}.{_stamp()}.aside"
        os.replace(folder, aside)
        folder.mkdir()
        os.replace(aside, folder / f"{DAMAGED_DIR}.{_stamp()}")
        _warn(f"{DAMAGED_DIR} in {store} was not a folder; moved into the folder {DAMAGED_DIR}/")
    else:
        folder.mkdir()
    return folder


# What each entry of a store must be; anything else there (a folder where a file belongs, a file
# where a folder belongs, a link to nothing) is moved to damaged/ before the store is used.
_FILES = (LOCK_FILE, SWEEP_FILE)
_FOLDERS = (RUNS_DIR, TIMESERIES_DIR, DAMAGED_DIR)


def _heal_entry(store: Path, name: str) -> bool:
    """Move ``store/name`` to ``damaged/`` (one warning) if it is of the wrong kind; True if it was."""
    path = store / name
    if not (path.exists() or path.is_symlink()):
        return False
    want_folder = name in _FOLDERS
    if (path.is_dir() if want_folder else path.is_file()):
        return False
    if name == DAMAGED_DIR:
        _damaged_folder(store)
        return True
    found = "a folder" if path.is_dir() else "a link to nothing" if not path.exists() else "not a regular file"
    if want_folder:
        found = "a file" if path.is_file() else "a link to nothing" if not path.exists() else "not a folder"
    _set_aside(store, path, f"{found} where {'a folder' if want_folder else 'a file'} belongs",
               "a new one is made" if name != SWEEP_FILE else "a new one is started (the runs are unaffected)")
    return True


def heal_layout(store: Path, names: Sequence[str] = (*_FOLDERS, SWEEP_FILE)) -> int:
    """Move every entry of `store` named in `names` that is of the wrong kind to ``damaged/``; how many."""
    return sum(_heal_entry(store, name) for name in names)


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
    if parquet.exists() or parquet.is_symlink():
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
    try:  # no record to hold a checksum (`load_timeseries` of a run whose record is gone): a whole Parquet file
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
    _heal_entry(store, LOCK_FILE)
    try:
        handle = open(store / LOCK_FILE, "a+")
    except OSError as error:
        raise StoreUnusable(f"cannot open the lock file {store / LOCK_FILE}: {error.strerror or error}") from None
    with handle:
        try:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise StoreBusy(f"store {store} is in use by another sweep") from None
        try:
            yield True
        finally:
            fcntl.flock(handle.fileno(), fcntl.LOCK_UN)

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


def _read_description(store: Path, name: str, experiment: str | None) -> dict[str, Any]:
    """``sweep.json`` (a damaged one, or one of the wrong kind, set aside and started afresh), its owner checked.

    The description records the experiment that owns the store (``"experiment"``); a store
    owned by another `experiment` is refused with `StoreConflict` before anything in it is
    healed, read or written: two experiments in one store would mix their runs and overwrite
    each other's tables and figures.  A store without an owner takes `experiment`.
    """
    path = store / SWEEP_FILE
    heal_layout(store, (SWEEP_FILE,))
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
    owner = description.get("experiment")
    if experiment is not None and owner is not None and owner != experiment:
        raise StoreConflict(f"{store} holds the store of the experiment {owner!r}, not {experiment!r}: its runs, "
                            "tables and figures would be mixed with this one's or overwritten")
    if experiment is not None and owner is None:
        description["experiment"] = experiment
    return description


def store_owner(store: str | os.PathLike[str]) -> str | None:
    """The experiment that owns `store` as its ``sweep.json`` says; None where it says none (or there is
    none, or it cannot be read).  Only reads."""
    try:
        loaded = json.loads((Path(store) / SWEEP_FILE).read_bytes().decode("utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    owner = loaded.get("experiment") if isinstance(loaded, dict) else None
    return owner if isinstance(owner, str) else None


def _start_session(store: Path, description: dict[str, Any], session: dict[str, Any], *, locked: bool = True) -> None:
    """Append `session` to the store's description (`_read_description`) and write ``sweep.json``.

    Sessions still marked "running" were ended without closing (SIGKILL, power loss): with the
    store's lock held by this session (`locked`) none of them can be alive, so each is marked
    "stale"; without a lock (no `fcntl`), only those of this host whose process is gone.
    """
    for entry in description["sessions"]:
        if entry.get("status") == "running" and (locked or _process_gone(entry)):
            entry["status"] = "stale"
            entry["stale_note"] = (f"found still marked running at {_now()}: its process ended without "
                                   "closing the session (killed, or the machine went down)")
    description["sessions"].append(session)
    write_json_atomic(store / SWEEP_FILE, description)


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
