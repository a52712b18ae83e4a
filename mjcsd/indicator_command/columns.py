"""The indicator of one column over consecutive chunks (`_Column`): the samples carried from one
chunk to the next, the gap policy and its bookkeeping (`_Gaps`)."""

from __future__ import annotations

from typing import Any

import numpy as np

from mjcsd import indicators as ind
from mjcsd.indicator_command.options import Refused

MAX_REPORTED_GAPS = 10_000  # gap lengths listed per column in the JSON sidecar


class _Gaps:
    """Gap bookkeeping of one column across chunks (runs of NaN)."""

    def __init__(self) -> None:
        self.count = 0
        self.missing = 0
        self.longest = 0
        self.lengths: list[int] = []
        self.filled = 0
        self.filled_rows = 0
        self.open_run = 0  # length of a gap still open at the end of the rows seen

    def close_run(self, length: int, filled: bool) -> None:
        self.count += 1
        self.missing += length
        self.longest = max(self.longest, length)
        if len(self.lengths) < MAX_REPORTED_GAPS:
            self.lengths.append(length)
        if filled:
            self.filled += 1
            self.filled_rows += length

    def report(self, policy: str) -> dict[str, Any]:
        out = {"gaps": self.count, "missing_rows": self.missing, "longest_gap_rows": self.longest,
               "gap_lengths_rows": self.lengths}
        if self.count > len(self.lengths):
            out["gap_lengths_truncated_to"] = MAX_REPORTED_GAPS
        if policy == "interpolate":
            out["interpolated_gaps"], out["interpolated_rows"] = self.filled, self.filled_rows
        return out


def _runs(missing: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Starts and ends (exclusive) of the runs of True in a boolean array."""
    if not missing.any():
        empty = np.empty(0, dtype=np.int64)
        return empty, empty
    padded = np.concatenate(([False], missing, [False])).astype(np.int8)
    change = np.flatnonzero(np.diff(padded))
    return change[0::2], change[1::2]


class _Column:
    """The indicator of one column over consecutive chunks: the carried samples and the gaps."""

    def __init__(self, name: str, detrend_window: int, window: int, estimator: str, policy: str,
                 max_gap: int | None):
        self.name = name
        self.detrend_window, self.window, self.estimator = detrend_window, window, estimator
        self.policy, self.max_gap = policy, max_gap
        self.carry = np.empty(0)
        self.span = detrend_window + window - 2  # samples of history an output needs
        self.gaps = _Gaps()
        self.last_finite: float | None = None  # the value before the rows to come (for interpolation)

    def crossing_start(self, values: np.ndarray, usable: int) -> int | None:
        """Start of a gap short enough to fill that `usable` would cut in two (else None)."""
        if usable <= 0 or usable >= len(values) or np.isfinite(values[usable - 1]) or np.isfinite(values[usable]):
            return None
        start = usable - 1
        while start > 0 and not np.isfinite(values[start - 1]):
            start -= 1
        end = usable
        while end < len(values) and not np.isfinite(values[end]):
            end += 1
        length = end - start + (self.gaps.open_run if start == 0 else 0)
        return start if length <= self.max_gap else None

    def fill(self, values: np.ndarray, usable: int, final: bool, first_row: int) -> np.ndarray:
        """Apply the gap policy to rows ``[0, usable)`` of a block; the rows after it come again
        with the next block.  `final`: the block ends the log.  `first_row` (0-based) is the block's
        first row, for messages.  Returns the rows ``[0, usable)``, filled where the policy fills."""
        part = values[:usable]
        finite = np.isfinite(part)
        if finite.all():
            if usable and self.gaps.open_run:
                self.gaps.close_run(self.gaps.open_run, False)
                self.gaps.open_run = 0
            if usable:
                self.last_finite = float(part[-1])
            return part
        infinite = np.isinf(part)
        if infinite.any():
            row = int(np.argmax(infinite))
            raise Refused(f"column {self.name!r} row {first_row + row + 1}: value is not a finite number "
                          f"({part[row]!r})")
        if self.policy == "error":
            row = int(np.argmax(~finite))
            raise Refused(f"column {self.name!r} row {first_row + row + 1}: value is missing (NaN); "
                          "pass --gaps break or --gaps interpolate for a log with dropouts")
        if finite[0] and self.gaps.open_run:
            self.gaps.close_run(self.gaps.open_run, False)
            self.gaps.open_run = 0
        part = part.copy()
        starts, ends = _runs(~np.isfinite(values))
        for start, end in zip(starts.tolist(), ends.tolist()):
            if start >= usable:
                break
            continued = start == 0 and self.gaps.open_run > 0
            length = end - start + (self.gaps.open_run if start == 0 else 0)
            if end > usable or (end == len(values) and not final):
                self.gaps.open_run = usable - start + (self.gaps.open_run if start == 0 else 0)
                continue  # goes on past the rows handled now: counted when it ends
            left = (self.last_finite if start == 0 else float(values[start - 1])) if not continued else None
            closed = end < len(values)
            filled = (self.policy == "interpolate" and closed and left is not None and length <= self.max_gap)
            if filled:
                right = float(values[end])
                steps = np.arange(1, end - start + 1) / (end - start + 1)
                part[start:end] = left + (right - left) * steps
            self.gaps.close_run(length, filled)
            if start == 0:
                self.gaps.open_run = 0
        if usable and np.isfinite(part[-1]):
            self.last_finite = float(part[-1])
        return part

    def indicators(self, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """AC1 and variance of `values` (NaN where missing), continuing from the carried samples.

        With gaps, the whole block is computed at once with each missing sample replaced by the
        last value before it (any finite value would do: no output that is kept sees it), and
        every output whose D - 1 + W - 1 samples of history hold a missing one is set to NaN: the
        same as computing each stretch between gaps on its own, with its own warm-up.
        """
        x = np.concatenate((self.carry, values)) if len(self.carry) else values
        missing = ~np.isfinite(x)
        skip = len(x) - len(values)
        if len(x) < self.span + 1 or missing.all():
            ac1 = variance = np.full(len(x), np.nan)
        else:
            filled = x
            if missing.any():
                index = np.where(missing, 0, np.arange(len(x)))
                np.maximum.accumulate(index, out=index)
                filled = x[index]
                filled[: int(np.argmax(~missing))] = x[~missing][0]  # leading gap: the first value
            detrended = ind.moving_average_detrend(filled, self.detrend_window)  # once, for both
            ac1 = ind.rolling_ac1(detrended, self.window, self.estimator)
            variance = ind.rolling_variance(detrended, self.window)
            if missing.any():
                counts = np.concatenate(([0], np.cumsum(missing)))
                ends = np.arange(1, len(x) + 1)
                touched = counts[ends] - counts[np.maximum(ends - self.span - 1, 0)] > 0
                ac1[touched] = np.nan
                variance[touched] = np.nan
        tail_start = int(np.flatnonzero(missing)[-1]) + 1 if missing.any() else 0
        tail = x[tail_start:]
        self.carry = tail[len(tail) - self.span:].copy() if len(tail) > self.span else tail.copy()
        return ac1[skip:], variance[skip:]
