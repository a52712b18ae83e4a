"""Indicators of resilience (paper Section II) for any sampled signal, using numpy only.

Critical slowing down is read from a controller's actuator signals in two causal steps: a
trailing moving-average detrend over ``D`` samples removes the nominal, low-frequency control
behaviour, then the lag-1 autocorrelation (AC1) over a trailing window of ``W`` samples tracks
how slowly the remaining high-frequency activity decays.  This package offers both steps as
batch functions on 1-D signals or ``(samples, channels)`` arrays (per channel); the other
classic critical-slowing-down indicators as baselines (rolling variance, standard deviation,
skewness, kurtosis, the low-frequency power fraction, the rolling Kendall tau of an
indicator); streaming monitors for use inside a control loop (``AC1Monitor``,
``IndicatorMonitor``); the paper's rules for choosing ``D`` and ``W``; a surrogate-data Kendall
trend test; an alarm rule with its streaming form and a threshold calibrated on healthy data for
a target false-alarm rate; the ROC curve and early-warning skill of an alarm; and a command
line for logged signals (``python -m mjcsd.indicators --help``).  Everything is causal: a
window's value is stamped at its last sample; warm-up samples are NaN.  It imports nothing but
numpy, so it can be used far from this simulator.

Estimator conventions for AC1 (they differ by about 0.03 at the paper's window sizes, so every
output names the one used):

- ``"pearson"`` (default): the Pearson correlation of the ``W - 1`` lagged pairs
  ``(x[i-1], x[i])`` of the window, each member of the pair with its own mean and deviation.
  This is what pandas' ``Series.autocorr`` and ewstools compute.
- ``"acf"``: one mean over all ``W`` samples, the lag-1 sum of products over the ``W - 1``
  pairs divided by the sum of squares over all ``W`` samples, as R's ``acf``.

Numerics: rolling sums are formed per row of a few hundred samples on the signal minus that
row's mean, so a large offset (rotor speeds near 1100 rad/s with 0.01 rad/s of noise) costs no
accuracy; any window whose estimated round-off exceeds ``1e-11`` (nearly constant windows, a
steep trend under tiny noise) is retried with short rows and, if still needed, recomputed from
its own samples, shifted and centred.  Measured against extended precision the results stay
within about 1e-12, and within 1e-15 on noise-like (e.g. detrended) signals.

Layout: ``rolling`` (detrending, AC1, variance: batch estimators with their exact-window
fallbacks), ``baselines`` (skewness, kurtosis, low-frequency power fraction), ``monitor`` (the
streaming monitors that must equal them), ``windows`` (the paper's rules for ``D`` and ``W`` and the
AR(1) fallback), ``trend`` (Kendall's tau and its surrogate test), ``alarm`` (the alarm rule, its
streaming form and the threshold calibration on healthy data), ``skill`` (ROC curve and
early-warning skill).  The modules import each other and numpy only, so the folder can be copied
beside any log (keep it at ``mjcsd/indicators`` with an empty ``mjcsd/__init__.py``).
"""

from __future__ import annotations

from mjcsd.indicators._checks import ESTIMATORS
from mjcsd.indicators.alarm import (
    AlarmMonitor,
    AlarmRule,
    ThresholdCalibration,
    alarm_score,
    calibrate_alarm,
    calibrate_threshold,
    rising_edges,
    run_minimum,
)
from mjcsd.indicators.baselines import (
    rolling_kurtosis,
    rolling_low_frequency_fraction,
    rolling_skewness,
)
from mjcsd.indicators.monitor import AC1Monitor, IndicatorMonitor
from mjcsd.indicators.rolling import (
    IndicatorSettings,
    median_ac1,
    moving_average_detrend,
    resilience_indicator,
    rolling_ac1,
    rolling_std,
    rolling_variance,
)
from mjcsd.indicators.skill import RocCurve, WarningSkill, roc_curve, warning_skill
from mjcsd.indicators.trend import KendallTrend, kendall_tau, kendall_trend, rolling_kendall_tau
from mjcsd.indicators.windows import (
    AR1Detrend,
    IndicatorWindows,
    ar1_detrend_window,
    chi2_survival,
    detrend_cutoff_hz,
    fit_ar1,
    indicator_windows,
    ljung_box,
)

__all__ = [
    "AC1Monitor",
    "AR1Detrend",
    "AlarmMonitor",
    "AlarmRule",
    "ESTIMATORS",
    "IndicatorMonitor",
    "IndicatorSettings",
    "IndicatorWindows",
    "KendallTrend",
    "RocCurve",
    "ThresholdCalibration",
    "WarningSkill",
    "alarm_score",
    "ar1_detrend_window",
    "calibrate_alarm",
    "calibrate_threshold",
    "chi2_survival",
    "detrend_cutoff_hz",
    "fit_ar1",
    "indicator_windows",
    "kendall_tau",
    "kendall_trend",
    "ljung_box",
    "median_ac1",
    "moving_average_detrend",
    "resilience_indicator",
    "rising_edges",
    "roc_curve",
    "rolling_ac1",
    "rolling_kendall_tau",
    "rolling_kurtosis",
    "rolling_low_frequency_fraction",
    "rolling_skewness",
    "rolling_std",
    "rolling_variance",
    "run_minimum",
    "warning_skill",
]
