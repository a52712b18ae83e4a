"""Atomic result files: every writer puts a temp file beside the target, then `os.replace`s it.

A reader (or a resumed sweep) therefore sees either the old file or the complete new one, never
a half-written one, whatever happens to the writer (Ctrl-C, a crash, a full disk).  Temp files
are named ``.<name>.<random>.<pid>-<host>.tmp`` in the target's folder (a rename is only atomic
within one file system; `host` is 8 hex digits of a hash of the host name) and are removed when
the write fails.  Only a killed process (SIGKILL, power loss) can leave one behind, and nothing
in mjcsd reads ``*.tmp`` files; `remove_abandoned_temp_files` deletes those whose writer is
known to be gone (this host, its process no longer exists), whatever wrote them (a run record, a
table, a figure).  The parent folders are created; nothing else is ever deleted.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import socket
import tempfile
import time
from pathlib import Path
from typing import Any, Callable, Iterator

__all__ = [
    "atomic_path",
    "check_out_dir",
    "check_output_file",
    "json_default",
    "remove_abandoned_temp_files",
    "to_json_text",
    "write_bytes_atomic",
    "write_csv_atomic",
    "write_figure_atomic",
    "write_json_atomic",
    "write_parquet_atomic",
    "write_text_atomic",
]


def _current_umask() -> int:
    # os.umask can only be read by setting it; done once, at import, before any threads write.
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_FILE_MODE = 0o666 & ~_current_umask()  # what open() would have given; mkstemp gives 0o600

# The longest file name (one path component, in bytes) and path the common Linux and macOS file
# systems allow (NAME_MAX, PATH_MAX of <limits.h>); `check_out_dir` refuses longer ones up front,
# where a write would fail deep inside a library with ENAMETOOLONG.
NAME_MAX = 255
PATH_MAX = 4096
# The target's name in a temp file's is cut to this many characters, so that the temp name stays
# within NAME_MAX: 1 + 100 + 1 + 8 (mkstemp) + 1 + 10 (pid) + 1 + 8 (host) + 4 (.tmp) bytes at most
# for an ASCII name.
_TEMP_NAME_CHARS = 100
# A temp file of another host (a shared file system) cannot be asked whether its writer lives:
# it is taken as abandoned once unmodified this long (a writer writes a file in seconds).
FOREIGN_TEMP_AGE_S = 24 * 3600.0
# Entries `remove_abandoned_temp_files` looks at, at most (a store of 10^5 runs is listed in ~0.1 s).
TEMP_SCAN_ENTRIES = 1_000_000


def _host_tag(host: str | None = None) -> str:
    return hashlib.sha256((host or socket.gethostname()).encode("utf-8", "replace")).hexdigest()[:8]


_TEMP_FILE = re.compile(r"^\..+\.[A-Za-z0-9_]+(?:\.(?P<pid>\d+)-(?P<host>[0-9a-f]{8}))?\.tmp$")


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temp path beside `path`; on success it replaces `path`, on failure it is removed.

    The body writes the complete file to the yielded path (by name, e.g. with a library's
    ``to_csv``); its contents are flushed to disk before the rename.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    handle, temp_name = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name[:_TEMP_NAME_CHARS]}.",
                                         suffix=f".{os.getpid()}-{_host_tag()}.tmp")
    os.close(handle)
    temp = Path(temp_name)
    try:
        yield temp
        with open(temp, "rb+") as written:
            os.fsync(written.fileno())
        os.chmod(temp, _FILE_MODE)
        os.replace(temp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            temp.unlink()
        raise


def write_bytes_atomic(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write `data` to `path` atomically; return the path."""
    with atomic_path(path) as temp:
        temp.write_bytes(data)
    return Path(path)


def write_text_atomic(path: str | os.PathLike[str], text: str, *, encoding: str = "utf-8") -> Path:
    """Write `text` to `path` atomically; return the path."""
    return write_bytes_atomic(path, text.encode(encoding))


def json_default(value: Any) -> Any:
    """`json.dumps` fallback for the values numerical code produces (numpy scalars and arrays, paths).

    Anything else is refused with the standard `TypeError`, so a summary that cannot be stored
    faithfully fails loudly instead of being stored as its ``repr``.
    """
    if hasattr(value, "tolist") and callable(value.tolist):  # numpy arrays and scalars
        return value.tolist()
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if isinstance(value, (set, frozenset)):
        return sorted(value)
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def to_json_text(obj: Any, *, indent: int | None = 2, sort_keys: bool = False) -> str:
    """`obj` as JSON text, numpy values converted (see `json_default`).

    Non-finite floats are written as the ``NaN`` / ``Infinity`` literals Python and pandas read
    back (a median AC1 of a run that escaped is legitimately NaN); strict JSON readers reject them.
    """
    return json.dumps(obj, indent=indent, sort_keys=sort_keys, default=json_default, allow_nan=True)


def write_json_atomic(path: str | os.PathLike[str], obj: Any, *, indent: int | None = 2,
                      sort_keys: bool = False) -> Path:
    """Write `obj` as JSON (with a final newline) to `path` atomically; return the path."""
    return write_text_atomic(path, to_json_text(obj, indent=indent, sort_keys=sort_keys) + "\n")


def _write_with(path: str | os.PathLike[str], writer: Callable[[Path], Any]) -> Path:
    with atomic_path(path) as temp:
        writer(temp)
    return Path(path)


def write_csv_atomic(path: str | os.PathLike[str], frame: Any, *, index: bool = False, **to_csv_options: Any) -> Path:
    """Write a pandas DataFrame as CSV to `path` atomically (no index column unless asked)."""
    return _write_with(path, lambda temp: frame.to_csv(temp, index=index, **to_csv_options))


def write_parquet_atomic(path: str | os.PathLike[str], frame: Any, **to_parquet_options: Any) -> Path:
    """Write a pandas DataFrame as Parquet (pyarrow) to `path` atomically."""
    return _write_with(path, lambda temp: frame.to_parquet(temp, **to_parquet_options))


def write_figure_atomic(path: str | os.PathLike[str], figure: Any, **savefig_options: Any) -> Path:
    """Save a matplotlib figure to `path` atomically; the format follows the suffix unless given.

    The temp file's name ends in ``.tmp``, so the format is passed to `savefig` explicitly.
    """
    target = Path(path)
    options = dict(savefig_options)
    if "format" not in options:
        suffix = target.suffix.lstrip(".").lower()
        if not suffix:
            raise ValueError(f"cannot tell the figure format of {target} (no suffix); pass format=")
        options["format"] = suffix
    return _write_with(target, lambda temp: figure.savefig(temp, **options))


def check_out_dir(path: str | os.PathLike[str]) -> Path:
    """`path` (user-expanded) if it is, or can be made, a writable folder; nothing is created.

    Raises `ValueError` (one line) for an empty path, a name or path longer than the file
    system allows (`NAME_MAX`, `PATH_MAX`), a symbolic link (itself or a folder above it) to
    something that does not exist, a path that exists and is not a folder, a path under a
    file, and a path whose nearest existing folder cannot be written.
    """
    text = os.fspath(path)
    if isinstance(text, bytes):
        text = os.fsdecode(text)
    if not text.strip():
        raise ValueError("output path is empty (give a folder, e.g. results/run1)")
    if "\0" in text:
        raise ValueError(f"output path {text!r} contains a NUL character")
    folder = Path(text).expanduser()
    _check_length(folder)
    try:
        return _check_folder(folder)
    except OSError as error:  # e.g. a folder above it that cannot be searched
        raise ValueError(f"output path {folder}: {error.strerror or error}") from None


def _check_folder(folder: Path) -> Path:
    existing = folder
    while not existing.exists():
        if existing.is_symlink():
            where = "" if existing == folder else f" (a folder above {folder})"
            raise ValueError(f"output path {folder}: {existing}{where} is a symbolic link to "
                             f"{os.readlink(existing)}, which does not exist")
        if existing == existing.parent:
            break
        existing = existing.parent
    if existing == folder and not folder.is_dir():
        raise ValueError(f"output path {folder} exists and is not a folder")
    if not existing.is_dir():
        raise ValueError(f"output path {folder} is under {existing}, which is not a folder")
    if not _writable(existing):
        raise ValueError(f"output path {folder}: {existing} is not writable")
    return folder


def _check_length(path: Path) -> None:
    for part in path.parts:
        size = len(os.fsencode(part))
        if size > NAME_MAX:
            raise ValueError(f"output path {str(path)[:60]}...: the name {part[:40]}... is {size} bytes, longer "
                             f"than the {NAME_MAX} a file system allows")
    size = len(os.fsencode(str(path.absolute())))
    if size >= PATH_MAX:
        raise ValueError(f"output path {str(path)[:60]}... is {size} bytes long, longer than the {PATH_MAX - 1} "
                         "a file system allows")


def remove_abandoned_temp_files(folder: str | os.PathLike[str], *, depth: int = 0,
                                writers_gone: bool = False, budget: list[int] | None = None) -> int:
    """Delete the temp files of atomic writes whose writer is gone, in `folder` (and `depth` levels
    of folders below it); returns how many.

    A temp file (``.<name>.<random>.<pid>-<host>.tmp``) is abandoned when its host is this one
    and its process no longer exists, or, from another host, when it has not been modified for
    `FOREIGN_TEMP_AGE_S`; one without a writer's tag (written before the tag existed) by its age
    too.  `writers_gone`: the caller knows no writer can be alive in `folder` (a sweep holding its
    store's lock): every temp file goes.  A folder that cannot be listed is skipped, and at most
    `TEMP_SCAN_ENTRIES` entries are looked at (an ``--out`` of ``.`` or ``~`` stays quick).
    """
    budget = [TEMP_SCAN_ENTRIES] if budget is None else budget
    removed = 0
    here = _host_tag()
    now = time.time()
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return 0
    for entry in entries:
        budget[0] -= 1
        if budget[0] < 0:
            break
        try:
            if entry.is_dir(follow_symlinks=False):
                if depth > 0:
                    removed += remove_abandoned_temp_files(entry.path, depth=depth - 1, writers_gone=writers_gone,
                                                           budget=budget)
                continue
            match = _TEMP_FILE.match(entry.name)
            if match is None or not entry.is_file(follow_symlinks=False):
                continue
            if not writers_gone and not _writer_gone(match, here, now - entry.stat(follow_symlinks=False).st_mtime):
                continue
            os.unlink(entry.path)
            removed += 1
        except OSError:  # gone meanwhile (its writer renamed it), or not ours to delete
            continue
    return removed


def _writer_gone(match: re.Match, host: str, age_s: float) -> bool:
    if match.group("pid") is None or match.group("host") != host:
        return age_s > FOREIGN_TEMP_AGE_S
    pid = int(match.group("pid"))
    if pid == os.getpid():
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except OSError:  # alive, another user's
        return False
    return False


def _writable(folder: Path) -> bool:
    """Whether a file can be created in `folder`: tried with a temp file, removed at once
    (permission bits alone say nothing for root or on a read-only file system)."""
    if not os.access(folder, os.W_OK | os.X_OK):
        return False
    try:
        handle, name = tempfile.mkstemp(dir=folder, prefix=".mjcsd-write-test.", suffix=".tmp")
    except OSError:
        return False
    os.close(handle)
    os.unlink(name)
    return True


def check_output_file(path: str | os.PathLike[str]) -> Path:
    """`path` if a file can be written there (atomically, beside it); nothing is created.

    Raises `ValueError` for a folder, a path under a file, or a folder that cannot be written.
    """
    target = Path(path).expanduser()
    if target.is_dir():
        raise ValueError(f"{target} is a folder, not a file")
    if target.name in ("", ".", ".."):
        raise ValueError(f"{target} names no file")
    check_out_dir(target.parent if str(target.parent) else Path("."))
    return target
