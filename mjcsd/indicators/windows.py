"""The paper's rules for the detrend window ``D`` and the AC1 window ``W`` (Section II), and the
AR(1) fallback for ``D`` when no clear cut-off frequency exists."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from mjcsd.indicators._checks import _check_int, _check_positive, _finite_series
from mjcsd.indicators.rolling import _detrend_finite

class IndicatorWindows(NamedTuple):
    """Detrending window ``D`` and AC1 window ``W``, both in samples."""

    detrend_window: int
    window: int


def indicator_windows(
    sampling_rate_hz: float, cutoff_hz: float, *, window_factor: int = 8
) -> IndicatorWindows:
    """The paper's rules (Section II, eq. 2 and item 3): ``D <= Fs / (4 Fm)``, ``W >= 8 D``.

    Returns the largest ``D`` allowed by the sampling rate ``Fs`` [Hz] and the cut-off ``Fm``
    [Hz] (a ratio within 1e-9 of an integer counts as that integer, so ``100 / (4 * 6.25)``
    gives 4), and ``W = window_factor * D`` (``window_factor >= 8``; 8 is the paper's choice,
    larger ``W`` favours persistent over short excursions).  Raises ``ValueError`` when ``Fm``
    is above ``Fs / 4`` (no ``D >= 1`` satisfies the rule).
    """
    sampling_rate_hz = _check_positive(sampling_rate_hz, "sampling rate Fs")
    cutoff_hz = _check_positive(cutoff_hz, "cut-off Fm")
    window_factor = _check_int(window_factor, "window factor (W / D)", 8)
    ratio = sampling_rate_hz / (4.0 * cutoff_hz)
    detrend_window = math.floor(ratio * (1.0 + 1e-9))
    if detrend_window < 1:
        raise ValueError(
            f"cut-off Fm = {cutoff_hz} Hz is above Fs / 4 = {sampling_rate_hz / 4} Hz: "
            "no detrend window D >= 1 satisfies D <= Fs / (4 Fm)"
        )
    return IndicatorWindows(detrend_window, window_factor * detrend_window)


def detrend_cutoff_hz(sampling_rate_hz: float, detrend_window: int) -> float:
    """The cut-off ``Fm = Fs / (4 D)`` [Hz] that a detrend window of ``D`` samples stands for."""
    sampling_rate_hz = _check_positive(sampling_rate_hz, "sampling rate Fs")
    detrend_window = _check_int(detrend_window, "detrend window D", 1)
    return sampling_rate_hz / (4.0 * detrend_window)


def chi2_survival(statistic: float, dof: int) -> float:
    """``P(X >= statistic)`` for a chi-squared variable with integer ``dof`` (closed forms)."""
    dof = _check_int(dof, "degrees of freedom", 1)
    try:
        statistic = float(statistic)
    except (TypeError, ValueError):
        raise ValueError(f"chi-squared statistic must be a number, got {statistic!r}") from None
    if math.isnan(statistic):
        raise ValueError("chi-squared statistic is NaN")
    if statistic <= 0:
        return 1.0
    half = 0.5 * statistic
    if dof % 2 == 0:
        term = math.exp(-half)
        total = term
        for i in range(1, dof // 2):
            term *= half / i
            total += term
        return min(1.0, total)
    total = math.erfc(math.sqrt(half))
    term = math.exp(-half) * math.sqrt(half) / (0.5 * math.sqrt(math.pi))  # i = 1: 1/Gamma(3/2)
    for i in range(1, (dof + 1) // 2):
        total += term
        term *= half / (i + 0.5)
    return min(1.0, total)


def fit_ar1(x) -> tuple[float, np.ndarray]:
    """Least-squares AR(1) fit of the demeaned 1-D series: ``z[t] = phi z[t-1] + e[t]``.

    Returns ``phi`` and the residuals ``e`` (length ``n - 1``).
    """
    series = _finite_series(x, "x", minimum=3)
    centred = series - series.mean()
    denominator = float(np.dot(centred[:-1], centred[:-1]))
    if denominator == 0.0:
        raise ValueError("x is constant: no AR(1) fit")
    phi = float(np.dot(centred[:-1], centred[1:])) / denominator
    return phi, centred[1:] - phi * centred[:-1]


def ljung_box(residuals, lags: int = 10, fitted_parameters: int = 0) -> tuple[float, float]:
    """Ljung-Box statistic ``Q = n (n + 2) sum_k r_k^2 / (n - k)``, ``k = 1..lags``, and its
    p-value against chi-squared with ``lags - fitted_parameters`` degrees of freedom."""
    series = _finite_series(residuals, "residuals", minimum=2)
    lags = _check_int(lags, "Ljung-Box lags", 1)
    fitted_parameters = _check_int(fitted_parameters, "Ljung-Box fitted parameters", 0)
    n = series.size
    if lags >= n:
        raise ValueError(f"Ljung-Box lags {lags} must be shorter than the series ({n} samples)")
    if lags - fitted_parameters < 1:
        raise ValueError(
            f"Ljung-Box lags {lags} must exceed the fitted parameters ({fitted_parameters})"
        )
    centred = series - series.mean()
    variance = float(np.dot(centred, centred))
    if variance == 0.0:
        raise ValueError("residuals are constant: no Ljung-Box test")
    autocorrelations = np.array(
        [np.dot(centred[k:], centred[:-k]) / variance for k in range(1, lags + 1)]
    )
    statistic = float(n * (n + 2) * np.sum(autocorrelations**2 / (n - np.arange(1, lags + 1))))
    return statistic, chi2_survival(statistic, lags - fitted_parameters)


class AR1Detrend(NamedTuple):
    """Outcome of ``ar1_detrend_window``."""

    detrend_window: int
    ar1_coefficient: float  # phi of the AR(1) fitted to the detrended signal
    ljung_box_statistic: float  # Q of the residuals
    p_value: float  # Ljung-Box p-value of the residuals (above the significance level)


def ar1_detrend_window(
    x,
    *,
    max_detrend_window: int | None = None,
    lags: int = 10,
    significance: float = 0.05,
) -> AR1Detrend:
    """The paper's fallback when no clear ``Fm`` exists (Section II, item 2): the smallest ``D``
    for which the detrended signal is a valid lag-1 autoregressive process.

    For ``D = 2, 3, ...`` the 1-D signal ``x`` is detrended (``moving_average_detrend``), an
    AR(1) is fitted by least squares (``fit_ar1``), and its residuals are tested for whiteness
    with Ljung-Box over ``lags`` lags (one fitted parameter); the first ``D`` whose p-value
    exceeds ``significance`` is returned.  ``max_detrend_window`` defaults to
    ``min(len(x) // 10, 500)``.  Raises ``ValueError`` when no ``D`` up to it passes.
    (``D = 1`` is skipped: it detrends every signal to zeros.)
    """
    series = _finite_series(x, "x", minimum=20)
    significance = _check_positive(significance, "significance")
    if significance >= 1:
        raise ValueError(f"significance must be below 1, got {significance}")
    if max_detrend_window is None:
        max_detrend_window = max(2, min(series.size // 10, 500))
    max_detrend_window = _check_int(max_detrend_window, "max detrend window", 2)
    lags = _check_int(lags, "Ljung-Box lags", 1)
    if series.size - max_detrend_window + 1 < 5 * lags:
        raise ValueError(
            f"max detrend window {max_detrend_window} leaves fewer than 5 * lags = {5 * lags} "
            f"detrended samples of {series.size}"
        )
    for detrend_window in range(2, max_detrend_window + 1):
        detrended = _detrend_finite(series, detrend_window, np.empty(series.size))
        detrended = detrended[detrend_window - 1 :]
        phi, residuals = fit_ar1(detrended)
        statistic, p_value = ljung_box(residuals, lags, fitted_parameters=1)
        if p_value > significance:
            return AR1Detrend(detrend_window, phi, statistic, p_value)
    raise ValueError(
        f"no detrend window D in 2..{max_detrend_window} makes x a valid AR(1) process "
        f"(Ljung-Box at {lags} lags, significance {significance})"
    )
