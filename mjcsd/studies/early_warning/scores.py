"""The causal score series the study compares: AC1 and the baselines an engineer already has.

Every score is a causal function of the logged signals, its value at sample i computed from
samples 0..i only, so it is what a streaming monitor in the loop would have reported at that
sample (the indicators' batch functions equal their streaming monitors: tests/test_indicators*).
The alarm rule then watches one score series.

- ``ac1``: the paper's indicator (moving-average detrend over D, rolling lag-1 autocorrelation
  over W, Pearson estimator), per monitored channel.
- ``variance``, ``std``, ``skewness`` (absolute: the sign a growing fault gives is not known
  beforehand, so a one-sided alarm watches |skewness|), ``kurtosis`` (excess), ``lowfreq``
  (power below `LOW_FREQUENCY_CUTOFF` of the Nyquist frequency over the total, of each window's
  periodogram: a spectral reddening measure): the classic critical-slowing-down statistics, on
  the same detrended signal and the same window W as AC1, so that only the statistic differs.
- ``tau``: the Kendall-tau trend of the AC1 series over its last `TREND_WINDOW_S` (the
  ewstools-style trend test of an indicator, made causal).
- ``saturation``: the fraction of the last `SATURATION_WINDOW_S` in which any actuator was
  commanded at its limit (the quadrotor's rotor commands at omega_max or omega_min; the
  cart-pole's force at its bound).
- ``error``: the tracking error the controller already knows (the quadrotor's position error
  [m]; the cart-pole's |pole angle| [rad]).

Multichannel statistics are reduced two ways: ``max`` over the channels (the rotor is not known)
and ``damaged`` (the damaged rotor's channel, when known).  numpy only (a sweep worker runs this).
"""

from __future__ import annotations

import numpy as np

from mjcsd import indicators

LOW_FREQUENCY_CUTOFF = 0.25  # of the Nyquist frequency: "low" is the bottom quarter of the band
TREND_WINDOW_S = 2.0  # [s] of AC1 values the Kendall tau runs over
SATURATION_WINDOW_S = 1.0  # [s]
STATISTICS = ("variance", "skewness", "kurtosis", "lowfreq")


def window_statistic(detrended: np.ndarray, window: int, name: str) -> np.ndarray:
    """One of `STATISTICS` over a trailing window of the detrended signal, per channel."""
    if name == "variance":
        return indicators.rolling_variance(detrended, window)
    if name == "skewness":
        return np.abs(indicators.rolling_skewness(detrended, window))
    if name == "kurtosis":
        return indicators.rolling_kurtosis(detrended, window)
    if name == "lowfreq":
        return indicators.rolling_low_frequency_fraction(detrended, window, LOW_FREQUENCY_CUTOFF)
    raise ValueError(f"unknown statistic {name!r}; choose one of {', '.join(STATISTICS)}")


def channel_max(values: np.ndarray) -> np.ndarray:
    """nanmax over channels, NaN where every channel is NaN (warm-up)."""
    values = np.asarray(values, dtype=float)
    if values.ndim == 1:
        return values.copy()
    out = np.full(values.shape[0], np.nan)
    finite = np.isfinite(values).any(axis=1)
    out[finite] = np.nanmax(values[finite], axis=1)
    return out


def trend_series(ac1: np.ndarray, window: int) -> np.ndarray:
    """The causal Kendall tau of the last `window` finite values of an AC1 series (1-D)."""
    ac1 = np.asarray(ac1, dtype=float)
    finite = np.isfinite(ac1)
    if finite.sum() < max(window, 3):
        return np.full(ac1.shape, np.nan)
    return indicators.rolling_kendall_tau(ac1, window)


def saturation_fraction(commands: np.ndarray, low: float, high: float, window: int) -> np.ndarray:
    """Fraction of the last `window` samples (fewer at the start) in which any column of
    `commands` sat at `low` or `high` (the plants clip commands to their limits, so "at the
    limit" is a comparison to within 1e-12 relative)."""
    commands = np.asarray(commands, dtype=float).reshape(len(commands), -1)
    at_limit = np.any((commands >= high * (1 - 1e-12)) | (commands <= low * (1 + 1e-12)), axis=1)
    counts = np.cumsum(at_limit.astype(float))
    shifted = np.concatenate([np.zeros(window), counts])[: len(counts)]
    lengths = np.minimum(np.arange(1, len(counts) + 1), window)
    return (counts - shifted) / lengths


def score_columns(monitored: np.ndarray, ac1: np.ndarray, *, detrend_window: int, window: int, rate_hz: float,
                  damaged: int | None, saturation: np.ndarray, error: np.ndarray) -> dict[str, np.ndarray]:
    """Every stored score series of one run (module docstring), as float arrays of its length.

    `monitored` (n, c) and `ac1` (n, c): the monitored signal and its AC1; `damaged` the damaged
    channel's index (None: the ``damaged`` reductions are left out); `saturation` and `error`
    already computed (n,).  Columns: ``ac1_<j>`` (1-based channels), ``<statistic>_max`` and
    ``<statistic>_damaged``, ``tau_max`` (trend of the channel-max AC1), ``tau_damaged``,
    ``saturation``, ``error``.
    """
    monitored = np.asarray(monitored, dtype=float).reshape(len(monitored), -1)
    ac1 = np.asarray(ac1, dtype=float).reshape(len(ac1), -1)
    n = len(monitored)
    columns: dict[str, np.ndarray] = {f"ac1_{j + 1}": ac1[:, j] for j in range(ac1.shape[1])}
    if n >= detrend_window - 1 + window:
        detrended = indicators.moving_average_detrend(monitored, detrend_window)
        for name in STATISTICS:
            values = np.asarray(window_statistic(detrended, window, name), dtype=float).reshape(n, -1)
            columns[f"{name}_max"] = channel_max(values)
            if damaged is not None:
                columns[f"{name}_damaged"] = values[:, damaged]
    else:
        for name in STATISTICS:
            columns[f"{name}_max"] = np.full(n, np.nan)
            if damaged is not None:
                columns[f"{name}_damaged"] = np.full(n, np.nan)
    trend_window = max(3, int(round(TREND_WINDOW_S * rate_hz)))
    columns["tau_max"] = trend_series(channel_max(ac1), trend_window)
    if damaged is not None:
        columns["tau_damaged"] = trend_series(ac1[:, damaged], trend_window)
    columns["saturation"] = np.asarray(saturation, dtype=float)
    columns["error"] = np.asarray(error, dtype=float)
    return columns


def derived_scores(columns, channels: int, damaged: int | None) -> dict[str, np.ndarray]:
    """The scores the analysis compares, from a run's stored columns (`score_columns`, read back):
    ``ac1_max``, ``ac1_ch<j>`` per channel, and per statistic its ``_max`` and ``_damaged``
    reductions, ``std`` = sqrt(variance) beside variance (the same ranking, so the same ROC: a
    check), ``tau_max`` / ``tau_damaged``, ``saturation`` and ``error``."""
    ac1 = np.column_stack([np.asarray(columns[f"ac1_{j + 1}"], dtype=float) for j in range(channels)])
    out: dict[str, np.ndarray] = {"ac1_max": channel_max(ac1)}
    for j in range(channels):
        out[f"ac1_ch{j + 1}"] = ac1[:, j]
    reductions = ("max",) if damaged is None else ("max", "damaged")
    for name in STATISTICS:
        for reduction in reductions:
            out[f"{name}_{reduction}"] = np.asarray(columns[f"{name}_{reduction}"], dtype=float)
            if name == "variance":
                with np.errstate(invalid="ignore"):
                    out[f"std_{reduction}"] = np.sqrt(out[f"variance_{reduction}"])
    for reduction in reductions:
        out[f"tau_{reduction}"] = np.asarray(columns[f"tau_{reduction}"], dtype=float)
    saturation = np.asarray(columns["saturation"], dtype=float)
    if np.isfinite(saturation).any():  # the cart-pole has no actuator bound: no saturation score
        out["saturation"] = saturation
    out["error"] = np.asarray(columns["error"], dtype=float)
    return out
