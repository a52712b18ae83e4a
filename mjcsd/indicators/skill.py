"""Skill of an early warning: the ROC curve of a score, and detection / lead time / false alarms
of an alarm over many runs.

Conventions match ``AlarmRule`` (strictly above the threshold alarms), so a ROC point at
threshold ``t`` counts the runs that ``AlarmRule(t, ...)`` flags when each run's score is its
``alarm_score``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np


def _scores(values, name: str) -> np.ndarray:
    array = np.asarray(values)
    if array.dtype == object or not (
        np.issubdtype(array.dtype, np.integer)
        or np.issubdtype(array.dtype, np.floating)
        or np.issubdtype(array.dtype, np.bool_)
    ):
        raise ValueError(f"{name} must be real numbers, got dtype {array.dtype}")
    array = np.asarray(array, dtype=np.float64).reshape(-1) if array.ndim <= 1 else None
    if array is None:
        raise ValueError(f"{name} must be 1-D (one score per run)")
    if array.size == 0:
        raise ValueError(f"{name} is empty: at least one run is needed")
    if np.isnan(array).any():
        bad = int(np.argmax(np.isnan(array)))
        raise ValueError(f"{name} has a NaN score at index {bad}")
    return array


class RocCurve(NamedTuple):
    """Outcome of ``roc_curve``: points ordered by decreasing threshold, from (0, 0) to (1, 1)."""

    false_positive_rate: np.ndarray
    true_positive_rate: np.ndarray
    thresholds: np.ndarray  # point j flags the runs whose score is > thresholds[j]
    auc: float


def roc_curve(scores_positive, scores_negative) -> RocCurve:
    """ROC curve of a score that should be higher on positive runs (e.g. faulty flights) than on
    negative ones (healthy flights), as the alarm threshold moves.

    A run is flagged at threshold ``t`` when its score is strictly above ``t`` (as
    ``AlarmRule``).  The thresholds are the distinct scores in decreasing order, then ``-inf``:
    the first point (the highest score) flags nothing, ``(0, 0)``; the last flags every run,
    ``(1, 1)``.  ``false_positive_rate[j] = #{negative > t_j} / n_negative`` and
    ``true_positive_rate[j] = #{positive > t_j} / n_positive``.  ``-inf`` scores (a run whose
    statistic never became finite) are allowed and only flagged at the last point; NaN is not.

    ``auc`` is the area under the curve by the trapezoid rule, which for this step curve equals
    the Mann-Whitney statistic ``U / (n_positive n_negative)``: the probability that a positive
    run scores above a negative one, ties counted 1/2 (Hanley & McNeil 1982, Radiology 143:29).
    It is computed from that definition (ranks), not from the trapezoids.
    """
    positive = np.sort(_scores(scores_positive, "scores_positive"))
    negative = np.sort(_scores(scores_negative, "scores_negative"))
    distinct = np.unique(np.concatenate([positive, negative]))[::-1]
    thresholds = np.concatenate([distinct, [-np.inf]])
    true_positive = positive.size - np.searchsorted(positive, thresholds, side="right")
    false_positive = negative.size - np.searchsorted(negative, thresholds, side="right")
    true_positive[-1], false_positive[-1] = positive.size, negative.size
    below = np.searchsorted(negative, positive, side="left")
    tied = np.searchsorted(negative, positive, side="right") - below
    u_statistic = float(below.sum()) + 0.5 * float(tied.sum())
    return RocCurve(
        false_positive / negative.size,
        true_positive / positive.size,
        thresholds,
        u_statistic / (positive.size * negative.size),
    )


class WarningSkill(NamedTuple):
    """Outcome of ``warning_skill`` (times in seconds, rates per hour)."""

    n_runs: int
    n_faulty: int  # runs with a fault onset
    n_lost: int  # faulty runs that lost control
    n_detected: int  # lost runs with an alarm in [fault onset, loss)
    detection_rate: float  # n_detected / n_lost (NaN when no run was lost)
    lead_times_s: np.ndarray  # loss - alarm of the detected runs, in run order
    n_early: int  # faulty runs whose (first) alarm came before the fault onset
    n_late: int  # lost runs whose alarm came at or after the loss
    n_missed: int  # lost runs without any alarm
    n_alarm_without_loss: int  # faulty runs not lost, alarmed at or after the onset
    n_healthy: int  # runs without a fault
    healthy_exposure_h: float  # time at risk of a false alarm on healthy runs [h]
    n_false_alarms: int  # healthy runs with an alarm
    false_alarms_per_hour: float  # n_false_alarms / healthy_exposure_h (NaN without exposure)


def _times(values, name: str, count: int | None) -> np.ndarray:
    try:
        array = np.array(
            [math.nan if v is None else float(v) for v in np.asarray(values, dtype=object).reshape(-1)]
        )
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be times in seconds (None or NaN for 'none')") from None
    if count is not None and array.size != count:
        raise ValueError(f"{name} has {array.size} entries, expected one per run ({count})")
    if np.isinf(array).any():
        raise ValueError(f"{name} has an infinite time")
    return array


def warning_skill(alarm_times_s, loss_times_s, fault_onsets_s, durations_s) -> WarningSkill:
    """Early-warning skill of a latched alarm over many runs, from per-run times [s].

    One entry per run in each argument (None or NaN for "none"): ``alarm_times_s`` the time of
    the run's first alarm, ``loss_times_s`` the time control was lost, ``fault_onsets_s`` the
    time the fault began (None: a healthy run), ``durations_s`` the simulated duration.
    Definitions:

    - *detection rate*: among the faulty runs that lost control, the fraction whose alarm lies
      in ``[fault onset, loss)``; an alarm before the onset is a false alarm (``n_early``), one
      at or after the loss is too late (``n_late``), no alarm is a miss (``n_missed``);
    - *lead time*: ``loss - alarm`` of each detected run, seconds (> 0);
    - *false alarms per hour*: on healthy runs, the number of runs with an alarm divided by the
      time at risk, each run counting from its start to the first of its alarm, its loss (a
      healthy run may still be lost) and its end; an alarm after a healthy run's loss is not
      counted.  For a latched alarm this is the maximum-
      likelihood rate of a constant-rate (Poisson) alarm process observed until the first
      alarm; it is comparable with the onsets per hour that ``calibrate_alarm`` targets on the
      same healthy data when alarms are rare.

    Faulty runs that were not lost but alarmed after the onset are counted apart
    (``n_alarm_without_loss``): a warning of degradation that did not end in a loss is neither
    a hit nor a false alarm.
    """
    durations = _times(durations_s, "durations_s", None)
    count = durations.size
    if count == 0:
        raise ValueError("durations_s is empty: at least one run is needed")
    if not (np.isfinite(durations) & (durations > 0)).all():
        raise ValueError("durations_s must be positive and finite for every run")
    alarm = _times(alarm_times_s, "alarm_times_s", count)
    loss = _times(loss_times_s, "loss_times_s", count)
    onset = _times(fault_onsets_s, "fault_onsets_s", count)
    for name, values in (("alarm_times_s", alarm), ("loss_times_s", loss), ("fault_onsets_s", onset)):
        known = values[np.isfinite(values)]
        if (known < 0).any() or (known > durations[np.isfinite(values)]).any():
            raise ValueError(f"{name} must lie in [0, duration] of its run")
    faulty = np.isfinite(onset)
    lost = faulty & np.isfinite(loss)
    alarmed = np.isfinite(alarm)
    with np.errstate(invalid="ignore"):
        early = faulty & alarmed & (alarm < onset)
        in_time = lost & alarmed & (alarm >= onset) & (alarm < loss)
        late = lost & alarmed & (alarm >= loss)
    missed = lost & ~alarmed
    after_onset = faulty & ~lost & alarmed & ~early
    healthy = ~faulty
    ends = np.fmin(np.fmin(np.where(alarmed, alarm, np.inf), np.where(np.isfinite(loss), loss, np.inf)),
                   durations)
    exposure_h = float(ends[healthy].sum()) / 3600.0
    with np.errstate(invalid="ignore"):
        before_loss = ~np.isfinite(loss) | (alarm <= loss)
    false_alarms = int(np.count_nonzero(healthy & alarmed & before_loss))
    n_lost = int(np.count_nonzero(lost))
    n_detected = int(np.count_nonzero(in_time))
    return WarningSkill(
        n_runs=count,
        n_faulty=int(np.count_nonzero(faulty)),
        n_lost=n_lost,
        n_detected=n_detected,
        detection_rate=n_detected / n_lost if n_lost else math.nan,
        lead_times_s=(loss - alarm)[in_time],
        n_early=int(np.count_nonzero(early)),
        n_late=int(np.count_nonzero(late)),
        n_missed=int(np.count_nonzero(missed)),
        n_alarm_without_loss=int(np.count_nonzero(after_onset)),
        n_healthy=int(np.count_nonzero(healthy)),
        healthy_exposure_h=exposure_h,
        n_false_alarms=false_alarms,
        false_alarms_per_hour=false_alarms / exposure_h if exposure_h > 0 else math.nan,
    )
