"""Trend of an indicator: Kendall's tau against time, with a surrogate-data p-value."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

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
