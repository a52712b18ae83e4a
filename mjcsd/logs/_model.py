"""The column model every log reader returns: `FlightLog` (one log's rows, its header, its units)
and `Damage` (what a reader skipped), plus `LogError`, the one-line refusal of input that is not
a readable log.

A `FlightLog` is a table: one row per good main frame (blackbox I/P frames; for a ULog, one per
sample of its time-base topic), columns named as the log names them.  `raw(name)` is the value as
logged (integers for a blackbox log), `column(name)` the same in SI units where the log defines a
scale (`unit(name)` says which; ``"raw"`` where none is known, and then `column` is the raw value
as float64).  Columns whose frames come less often than the rows (blackbox S and G frames) hold
the latest value at or before each row; rows before the first such frame have none (`defined`).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import numpy as np


class LogError(ValueError):
    """A file that is not a readable log, or a request it cannot answer (one line, for the user)."""


@dataclasses.dataclass(frozen=True)
class Damage:
    """What a reader skipped, counted.  All zero (and `ended` True) for an undamaged blackbox log.

    corrupt: frames that ran past the data's end, were too long, held an impossible integer or
        were not followed by the start of another frame (the reader resumed one byte after each).
    unknown_bytes: bytes skipped between frames that start no frame this log defines.
    intra_jumps: I frames whose loop iteration or time went back or jumped too far.
    inter_jumps: P frames that jumped too far from the frame before.
    unanchored: P frames skipped because no good I frame precedes them since the last damage
        (their values are deltas from frames that were lost).
    gps_unanchored: G frames skipped because no GPS home or main frame preceded them.
    ended: the log's end marker was found (False: the recording stops without one, as when
        power is cut or the file is truncated; not itself damage).
    dropouts, dropout_ms: a ULog's logged dropouts (messages its logger could not write) and
        their total length [ms].
    """

    corrupt: int = 0
    unknown_bytes: int = 0
    intra_jumps: int = 0
    inter_jumps: int = 0
    unanchored: int = 0
    gps_unanchored: int = 0
    ended: bool = True
    dropouts: int = 0
    dropout_ms: int = 0

    @property
    def skipped_frames(self) -> int:
        """Frames read but not reported (corrupt, jumped or unanchored)."""
        return self.corrupt + self.intra_jumps + self.inter_jumps + self.unanchored + self.gps_unanchored

    @property
    def clean(self) -> bool:
        """Nothing skipped (the end marker may still be missing)."""
        return self.skipped_frames == 0 and self.unknown_bytes == 0 and self.dropouts == 0

    def summary(self) -> str:
        """One line for a user."""
        if self.clean:
            return "no damage" + ("" if self.ended else " (the log has no end marker)")
        parts = [f"{value} {name.replace('_', ' ')}" for name, value in dataclasses.asdict(self).items()
                 if name not in ("ended", "dropout_ms") and value]
        return "skipped: " + ", ".join(parts) + ("" if self.ended else "; the log has no end marker")


class FlightLog:
    """One log of a file: header, field names, time in seconds, values raw and in SI units.

    Built by the readers (`mjcsd.logs.read_log`); not meant to be constructed by hand.
    """

    def __init__(self, *, source: str, index: int, kind: str, header: dict[str, Any], fields: tuple[str, ...],
                 time_s: np.ndarray, values: dict[str, np.ndarray], defined: dict[str, np.ndarray],
                 scales: dict[str, tuple[Callable[[np.ndarray], np.ndarray], str]], damage: Damage,
                 events: tuple[dict[str, Any], ...] = (), extra: dict[str, np.ndarray] | None = None):
        self.source = source
        self.index = index  # 0-based position of this log in its file
        self.kind = kind  # "blackbox" or "ulog"
        self.header = header
        self.fields = fields
        self._time_s = np.asarray(time_s, np.float64)
        self._time_s.setflags(write=False)
        self._values = values
        self._defined = defined
        self._scales = scales
        self.damage = damage
        self.events = events
        self._extra = extra or {}
        for array in values.values():
            array.setflags(write=False)

    def __repr__(self) -> str:
        return (f"FlightLog({self.source!r}, index={self.index}, {len(self)} rows, {len(self.fields)} fields, "
                f"{self.damage.summary()})")

    def __len__(self) -> int:
        return len(self._time_s)

    @property
    def time_s(self) -> np.ndarray:
        """Each row's time [s] (the recorder's clock: microseconds since its boot, over 1e6)."""
        return self._time_s

    @property
    def frame_offsets(self) -> np.ndarray | None:
        """Blackbox: where each row's frame starts, in bytes from the end of the log's header."""
        return self._extra.get("offset")

    @property
    def frame_kinds(self) -> np.ndarray | None:
        """Blackbox: each row's frame kind, 0 for an I frame, 1 for a P frame."""
        return self._extra.get("frame_kind")

    def _check(self, name: str) -> None:
        if name not in self._values:
            close = [field for field in self.fields if field.split("[")[0] == name.split("[")[0]][:8]
            hint = f" (fields named like it: {', '.join(close)})" if close else ""
            raise LogError(f"the log has no field {name!r}{hint}")

    def raw(self, name: str) -> np.ndarray:
        """The field as logged: int64 for a blackbox log (0 where `defined` is False), read-only."""
        self._check(name)
        return self._values[name]

    def defined(self, name: str) -> np.ndarray:
        """Rows where the field has a value (False before a slow field's first frame)."""
        self._check(name)
        mask = self._defined.get(name)
        return np.ones(len(self), bool) if mask is None else mask

    def unit(self, name: str) -> str:
        """The unit of `column(name)`: an SI unit, ``"1"`` for a fraction, or ``"raw"``."""
        self._check(name)
        return self._scales[name][1] if name in self._scales else "raw"

    def column(self, name: str) -> np.ndarray:
        """The field as float64 in the unit `unit(name)` names; NaN where not `defined`."""
        self._check(name)
        raw = self._values[name]
        if name in self._scales:
            values = np.asarray(self._scales[name][0](raw), np.float64)
        else:
            values = raw.astype(np.float64)
        mask = self._defined.get(name)
        if mask is not None and not mask.all():
            values = np.where(mask, values, np.nan)
        return values

    def to_frame(self, fields=None, *, si: bool = True):
        """A pandas DataFrame: ``time_s`` and the fields (all by default), SI (NaN where not
        `defined`) or raw (missing, as pandas' nullable integers, where not `defined`)."""
        import pandas as pd

        names = list(self.fields if fields is None else fields)
        for name in names:
            self._check(name)
        data = {"time_s": self._time_s}
        for name in names:
            if si:
                data[name] = self.column(name)
                continue
            raw, mask = self.raw(name), self._defined.get(name)
            if mask is not None and not mask.all():  # rows before a slow field's first frame: missing, not 0
                dtype = "Float64" if raw.dtype.kind == "f" else "Int64"
                raw = pd.array(raw, dtype=dtype)
                raw[~mask] = pd.NA
            data[name] = raw
        return pd.DataFrame(data)
