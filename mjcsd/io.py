"""Atomic result files: every writer puts a temp file beside the target, then `os.replace`s it.

A reader (or a resumed sweep) therefore sees either the old file or the complete new one, never
a half-written one, whatever happens to the writer (Ctrl-C, a crash, a full disk).  Temp files
are named ``.<name>.<random>.tmp`` in the target's folder (a rename is only atomic within one
file system) and are removed when the write fails; only a killed process (SIGKILL, power loss)
can leave one behind, and nothing in mjcsd reads ``*.tmp`` files.  The parent folders are
created; nothing is ever deleted except the writer's own temp file.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from pathlib import Path
from typing import Any, Callable, Iterator

__all__ = [
    "atomic_path",
    "check_out_dir",
    "check_output_file",
    "json_default",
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


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temp path beside `path`; on success it replaces `path`, on failure it is removed.

    The body writes the complete file to the yielded path (by name, e.g. with a library's
    ``to_csv``); its contents are flushed to disk before the rename.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    handle, temp_name = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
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

    Raises `ValueError` when `path` is a file, lies under a file, or its nearest existing
    folder cannot be written.
    """
    folder = Path(path).expanduser()
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"output path {folder} exists and is not a folder")
    existing = folder
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        raise ValueError(f"output path {folder} is under {existing}, which is not a folder")
    if not _writable(existing):
        raise ValueError(f"output path {folder}: {existing} is not writable")
    return folder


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
