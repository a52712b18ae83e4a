"""The exact median of the finite AC1 values with bounded memory: the values are in a scratch
file, and bucket counts over it locate the middle ranks (`_file_median`, `_select`)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Iterator

import numpy as np

def _file_median(path: Path, count: int, low: float, high: float) -> float:
    """Exact median of the `count` float64 values in `path` (between `low` and `high`), reading it
    in chunks: bucket counts locate the middle ranks, then only their buckets are loaded."""
    if count == 0:
        return math.nan
    ranks = sorted({(count - 1) // 2, count // 2})
    values = [_select(path, rank, low, high) for rank in ranks]
    return float(sum(values) / len(values))


def _select(path: Path, rank: int, low: float, high: float, budget: int = 4_000_000) -> float:
    """The value of 0-based `rank` in sorted order of the file's values, all in [low, high].

    Each pass counts the values in 4096 buckets over [low, high]; the bucket holding the rank is
    loaded and partitioned once it holds at most `budget` values, else the range narrows to the
    smallest and largest value in that bucket (so a bucket of one repeated value ends the search).
    """
    below = 0  # values below the current range
    bins = 4096
    while True:
        if low == high:
            return low
        edges = np.linspace(low, high, bins + 1)
        counts = np.zeros(bins, dtype=np.int64)
        for block in _blocks(path):
            counts += np.histogram(block[(block >= low) & (block <= high)], bins=edges)[0]
        cumulative = np.cumsum(counts)
        target = rank - below
        index = int(np.searchsorted(cumulative, target, side="right"))
        before = int(cumulative[index - 1]) if index else 0
        lo, hi = float(edges[index]), float(edges[index + 1])

        def in_bucket(block: np.ndarray) -> np.ndarray:
            # np.histogram's buckets are half-open except the last, which holds its right edge
            upper = block <= hi if index == bins - 1 else block < hi
            return block[(block >= lo) & upper]

        if counts[index] <= budget:
            chosen = np.concatenate([in_bucket(block) for block in _blocks(path)] or [np.empty(0)])
            return float(np.partition(chosen, target - before)[target - before])
        below += before
        low, high = math.inf, -math.inf
        for block in _blocks(path):
            part = in_bucket(block)
            if part.size:
                low, high = min(low, float(part.min())), max(high, float(part.max()))


def _blocks(path: Path, rows: int = 1 << 20) -> Iterator[np.ndarray]:
    with open(path, "rb") as handle:
        while True:
            data = handle.read(rows * 8)
            if not data:
                return
            yield np.frombuffer(data, dtype=np.float64)
