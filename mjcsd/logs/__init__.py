"""Flight-log readers: Betaflight / Cleanflight / Indiflight blackbox logs (``.BFL``, ``.BBL``,
``.TXT``) and PX4 ULog (``.ulg``), into one column model.

API (stable; other parts of mjcsd build on it):

- ``read_log(path) -> list[FlightLog]``: every log in the file, in order (a blackbox file holds
  one per arming; a ULog file one).  Raises `LogError` (a ValueError, one line) for a file that
  is not a log, an empty file, or a header it cannot read.  Damage inside a log is not an
  error: the damaged frames are skipped and counted in ``.damage``.
- ``FlightLog``: ``.header`` (dict of typed header values), ``.fields`` (tuple of names as the
  log writes them, e.g. ``omega[0]``, ``gyroADC[1]``), ``.time_s`` (float64 [s], one per row),
  ``.raw(name)`` (the logged values: int64 for a blackbox log), ``.column(name)`` (float64 in SI
  units where the header defines a scale, ``.unit(name)`` names it: gyro fields rad/s, accelero-
  meter fields m/s^2, ``motor[i]`` the fraction of the header's motor output range, Indiflight's
  ``omega``/``omegaUnfiltered`` rad/s; ``"raw"`` where no scale is known), ``.defined(name)``
  (rows that hold a value: slow fields have none before their first frame), ``.to_frame()``
  (pandas DataFrame with ``time_s``), ``.damage`` (`Damage`: counts of skipped frames and bytes,
  and whether the end marker was found), ``.events`` (blackbox events as dicts), ``.index``,
  ``.source``, ``.kind`` (``"blackbox"`` / ``"ulog"``).
- ``select_log(path, index) -> FlightLog``: one log of a file (0-based), with a one-line
  `LogError` when the index is out of range; ``pick_log(read_log(path), index)`` the same for
  logs already read.

The blackbox format, its units and how damage is handled: ``docs/logs.md``.  The decoder is
compiled with numba (``mjcsd.logs._blackbox_kernel``); without numba it runs as plain Python.
This package imports numpy and numba only (pyulog when a ULog is read, pandas in ``to_frame``).
"""

from __future__ import annotations

import os

from mjcsd.logs._model import Damage, FlightLog, LogError

__all__ = ["Damage", "FlightLog", "LogError", "read_log", "select_log", "pick_log", "BLACKBOX_SUFFIXES", "ULOG_SUFFIXES"]

BLACKBOX_SUFFIXES = (".bfl", ".bbl", ".txt")
ULOG_SUFFIXES = (".ulg",)
ULOG_MAGIC = b"ULog\x01\x12\x35"


def read_log(path: str | os.PathLike[str]) -> list[FlightLog]:
    """Every log in the file at `path` (blackbox or ULog, told apart by their contents)."""
    path = os.fspath(path)
    try:
        with open(path, "rb") as handle:
            data = handle.read()
    except IsADirectoryError:
        raise LogError(f"{path}: is a folder, not a log file") from None
    except OSError as error:
        raise LogError(f"{path}: cannot be read ({error.strerror or error})") from None
    if not data:
        raise LogError(f"{path}: the file is empty")
    if data.startswith(ULOG_MAGIC):
        from mjcsd.logs import ulog

        return [ulog.read_ulog(path)]
    from mjcsd.logs import blackbox

    if blackbox.looks_like_blackbox(data):
        return blackbox.read_blackbox(path, data=data)
    raise LogError(f"{path}: not a flight log (neither a blackbox log nor a ULog)")


def select_log(path: str | os.PathLike[str], index: int = 0) -> FlightLog:
    """Log number `index` (0-based) of the file at `path`."""
    return pick_log(read_log(path), index)


def pick_log(file_logs: list[FlightLog], index: int) -> FlightLog:
    """Log number `index` (0-based) of a file's logs (as `read_log` returns them)."""
    count = len(file_logs)
    if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < count:
        where = file_logs[0].source if file_logs else "the file"
        raise LogError(f"{where}: log index {index!r} is out of range: the file holds {count} "
                       f"log{'s' if count != 1 else ''} (index 0 to {count - 1})")
    return file_logs[index]
