"""Trend of an indicator: Kendall's tau against time, with a surrogate-data p-value."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from mjcsd.indicators._checks import _as_channels, _check_int, _finite_start
from mjcsd.indicators.windows import fit_ar1

class KendallTrend(NamedTuple):
    """Outcome of ``kendall_trend``."""

    tau: float  # Kendall's tau-b of the indicator against time
    p_value: float  # surrogate p-value, (1 + #{surrogates at least as extreme}) / (1 + N)
    n_surrogates: int
    method: str  # "phase" or "ar1"
    alternative: str  # "two-sided", "increasing" or "decreasing"


def _kendall_tau_rows(values: np.ndarray) -> np.ndarray:
    """Kendall's tau-b of each row of ``values`` against its index, O(n log^2 n) per row.

    Discordant pairs are the inversions of the row, counted by a bottom-up merge sort: at each
    level, for every element of a sorted right run, the elements of the sorted left run above
    it.  Ties (in the indicator; time has none) enter tau-b's denominator.
    """
    rows, n = values.shape
    order = np.argsort(values, axis=1, kind="stable")
    ordered = np.take_along_axis(values, order, axis=1)
    dense = np.zeros((rows, n), dtype=np.int64)
    np.cumsum(ordered[:, 1:] != ordered[:, :-1], axis=1, out=dense[:, 1:])
    ranks = np.empty_like(dense)
    np.put_along_axis(ranks, order, dense, axis=1)
    counts = np.bincount((dense + n * np.arange(rows)[:, None]).ravel(), minlength=rows * n)
    counts = counts.reshape(rows, n)
    tied_pairs = (counts * (counts - 1) // 2).sum(axis=1)

    size = 1 << max(1, (n - 1).bit_length())
    merged = np.empty((rows, size), dtype=np.int64)
    merged[:, :n] = ranks
    merged[:, n:] = n + np.arange(size - n)  # above every rank and increasing: no inversions
    discordant = np.zeros(rows, dtype=np.int64)
    run = 1
    while run < size:
        groups = size // (2 * run)
        grouped = merged.reshape(rows, groups, 2 * run)
        # Merge each (left run, right run) by a stable sort, ties keeping left first: a right
        # element at merged position p, the j-th of its run, has p - j left elements <= it,
        # so run - (p - j) above it; summed over the run, run^2 + run(run-1)/2 - sum(p).
        order = np.argsort(grouped, axis=2, kind="stable")
        right_positions = ((order >= run) * np.arange(2 * run)).sum(axis=(1, 2))
        discordant += groups * (run * run + run * (run - 1) // 2) - right_positions
        merged = np.take_along_axis(grouped, order, axis=2).reshape(rows, size)
        run *= 2
    pairs = n * (n - 1) // 2
    concordant_minus_discordant = pairs - tied_pairs - 2 * discordant
    with np.errstate(divide="ignore", invalid="ignore"):
        return concordant_minus_discordant / np.sqrt(pairs * (pairs - tied_pairs).astype(float))


def kendall_tau(indicator) -> float:
    """Kendall's tau-b of a 1-D indicator series against time, over its finite part (leading
    NaN warm-up is skipped; NaN after it raise ``ValueError``)."""
    series = _indicator_part(indicator)
    return float(_kendall_tau_rows(series[None, :])[0])


def _indicator_part(indicator) -> np.ndarray:
    channels, one_d = _as_channels(indicator, "indicator")
    if not one_d:
        raise ValueError(f"indicator must be 1-D (one channel), got shape {channels.shape}")
    column = channels[:, 0]
    start = _finite_start(column, 0, "indicator")
    series = column[start:]
    if series.size < 3:
        raise ValueError(f"indicator needs at least 3 finite values, got {series.size}")
    if np.ptp(series) == 0:
        raise ValueError("indicator is constant: Kendall's tau is undefined")
    return series


def _phase_surrogates(series: np.ndarray, count: int, rng: np.random.Generator) -> np.ndarray:
    n = series.size
    spectrum = np.fft.rfft(series - series.mean())
    phases = rng.uniform(0.0, 2.0 * np.pi, size=(count, spectrum.size))
    phases[:, 0] = 0.0
    if n % 2 == 0:  # the Nyquist bin of a real series is real: keep it, with a random sign
        phases[:, -1] = np.pi * rng.integers(0, 2, size=count)
    return np.fft.irfft(np.abs(spectrum) * np.exp(1j * phases), n=n, axis=1) + series.mean()


def _ar1_surrogates(series: np.ndarray, count: int, rng: np.random.Generator) -> np.ndarray:
    phi, residuals = fit_ar1(series)
    if not abs(phi) < 1.0:
        raise ValueError(
            f"indicator's AR(1) fit is not stationary (phi = {phi:.4f}); use method='phase'"
        )
    noise = rng.standard_normal((count, series.size)) * residuals.std()
    out = np.empty((count, series.size))
    out[:, 0] = noise[:, 0] / math.sqrt(1.0 - phi * phi)
    for t in range(1, series.size):
        out[:, t] = phi * out[:, t - 1] + noise[:, t]
    return out + series.mean()


def kendall_trend(
    indicator,
    *,
    rng: np.random.Generator,
    n_surrogates: int = 999,
    method: str = "phase",
    alternative: str = "two-sided",
) -> KendallTrend:
    """Kendall's tau of an indicator against time, with a p-value valid for overlapping windows.

    Neighbouring values of a rolling indicator share most of their window, so the indicator is
    strongly autocorrelated and the naive Kendall p-value (which assumes independent values) is
    far too small.  The null distribution of tau is instead taken from ``n_surrogates``
    trendless surrogates *of the indicator series itself* (its finite part), which keep its
    autocorrelation: ``method="phase"`` (default) randomises its Fourier phases (keeping its
    power spectrum, hence its autocorrelation, exactly); ``method="ar1"`` draws AR(1) series
    with its lag-1 coefficient, mean and residual spread (an approximation of the windows'
    triangular autocorrelation that tests showed to be conservative).  Surrogates of the
    underlying signal would test a different null (a stationary signal) and need the indicator
    recomputed on each; testing the indicator series keeps the function usable on any
    indicator, whatever made it.  The same tau statistic is applied to
    data and surrogates.  ``alternative``: ``"two-sided"`` (``|tau|``), ``"increasing"`` (the
    critical-slowing-down direction) or ``"decreasing"``; ``p = (1 + #{surrogates at least as
    extreme}) / (1 + n_surrogates)``.  ``rng`` is a ``numpy.random.Generator``.
    """
    series = _indicator_part(indicator)
    n_surrogates = _check_int(n_surrogates, "n_surrogates", 1)
    if method not in ("phase", "ar1"):
        raise ValueError(f"method must be 'phase' or 'ar1', got {method!r}")
    if alternative not in ("two-sided", "increasing", "decreasing"):
        raise ValueError(
            f"alternative must be 'two-sided', 'increasing' or 'decreasing', got {alternative!r}"
        )
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    tau = float(_kendall_tau_rows(series[None, :])[0])
    make = _phase_surrogates if method == "phase" else _ar1_surrogates
    chunk = max(1, 2**22 // series.size)
    extreme = 0
    for first in range(0, n_surrogates, chunk):
        count = min(chunk, n_surrogates - first)
        taus = _kendall_tau_rows(make(series, count, rng))
        if alternative == "two-sided":
            extreme += int(np.sum(np.abs(taus) >= abs(tau) - 1e-12))
        elif alternative == "increasing":
            extreme += int(np.sum(taus >= tau - 1e-12))
        else:
            extreme += int(np.sum(taus <= tau + 1e-12))
    return KendallTrend(tau, (1 + extreme) / (1 + n_surrogates), n_surrogates, method, alternative)


# ---------------------------------------------------------------------------------------------
# Rolling trend: Kendall's tau of an indicator over a trailing window


def _kendall_first(values: np.ndarray) -> tuple[int, int]:
    """``(concordant - discordant, tied pairs)`` of a 1-D window against its index, O(W^2)."""
    signs = np.sign(values[None, :] - values[:, None])  # [i, j] = sign(v_j - v_i)
    upper = np.triu(np.ones(signs.shape, dtype=bool), 1)
    score = int(signs[upper].sum())
    tied = int(np.count_nonzero((signs == 0) & upper))
    return score, tied


def _kendall_steps(values: np.ndarray, window: int) -> tuple[np.ndarray, np.ndarray]:
    """Changes of ``(score, tied pairs)`` from the window ending at ``t - 1`` to the one ending at
    ``t``, for ``t = window .. len - 1``: the newest sample's pairs enter, the oldest's leave."""
    if values.size <= window:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    spans = sliding_window_view(values, window + 1)  # row: v[t-W], shared middle, v[t]
    score = np.empty(spans.shape[0], dtype=np.int64)
    tied = np.empty(spans.shape[0], dtype=np.int64)
    chunk = max(1, 2**20 // window)
    for first in range(0, spans.shape[0], chunk):
        rows = spans[first : first + chunk]
        middle = rows[:, 1:window]
        newest, oldest = rows[:, window : window + 1], rows[:, :1]
        entering = np.sign(newest - middle)
        leaving = np.sign(middle - oldest)
        score[first : first + rows.shape[0]] = (entering.sum(axis=1) - leaving.sum(axis=1)).astype(np.int64)
        tied[first : first + rows.shape[0]] = np.count_nonzero(entering == 0, axis=1) - np.count_nonzero(
            leaving == 0, axis=1
        )
    return score, tied


def _kendall_tau_b(score, tied, window: int):
    pairs = window * (window - 1) // 2
    with np.errstate(divide="ignore", invalid="ignore"):
        return score / np.sqrt(pairs * (pairs - np.asarray(tied, dtype=np.float64)))


def _rolling_kendall_column(column: np.ndarray, window: int, out: np.ndarray) -> None:
    out[:] = np.nan
    finite = np.isfinite(column)
    edges = np.flatnonzero(np.diff(np.concatenate([[False], finite, [False]]).astype(np.int8)))
    for start, stop in zip(edges[::2], edges[1::2]):
        if stop - start < window:
            continue
        values = column[start:stop]
        score, tied = _kendall_first(values[:window])
        step_score, step_tied = _kendall_steps(values, window)
        scores = np.concatenate([[score], score + np.cumsum(step_score)])
        ties = np.concatenate([[tied], tied + np.cumsum(step_tied)])
        out[start + window - 1 : stop] = _kendall_tau_b(scores, ties, window)


def rolling_kendall_tau(indicator, window: int) -> np.ndarray:
    """Kendall's tau-b of an indicator against time over a trailing window of ``window`` values.

    The value at ``t`` is the tau-b of ``indicator[t-W+1 .. t]`` against ``0 .. W-1``:
    ``(C - D) / sqrt(n0 (n0 - T))`` with ``n0 = W (W - 1) / 2`` pairs, ``C``/``D`` the pairs
    ordered the same/opposite way in value and time and ``T`` the pairs of equal values (time
    has none), as ``scipy.stats.kendalltau`` (variant ``"b"``); NaN when every value of the
    window is equal.  A rising indicator gives tau near +1 (1 exactly for a strictly increasing
    window).  Unlike the raw-signal indicators, NaN may appear anywhere in ``indicator`` (an AC1
    series is NaN where a window had no variation): every window that contains a non-finite
    value is NaN, so the output is NaN for ``W - 1`` values after each gap.  The counts are
    integers updated as the window slides (the pairs of the entering and the leaving value), so
    the result is exact up to the final division; O(n W) work.  ``W >= 3``; ``indicator`` 1-D or
    ``(samples, channels)``, per channel.  This is a descriptive rolling statistic: its
    significance needs the surrogate test of ``kendall_trend``, not the i.i.d. p-value.
    """
    window = _check_int(window, "Kendall window W", 3)
    channels, one_d = _as_channels(indicator, "indicator")
    if window > channels.shape[0]:
        raise ValueError(
            f"Kendall window W = {window} is longer than the indicator ({channels.shape[0]} samples)"
        )
    out = np.empty(channels.shape[::-1])
    by_channel = np.ascontiguousarray(channels.T)
    for channel in range(channels.shape[1]):
        _rolling_kendall_column(by_channel[channel], window, out[channel])
    return out[0] if one_d else out.T
