"""The early-warning study's numbers: thresholds from healthy runs, alarms, detection, lead times,
false alarms per hour, ROC curves, and the safe-mode comparison (their Markdown is
`mjcsd.studies.early_warning.report`).

Definitions (docs/early-warning.md gives them with the reasons):

- **Alarm rule.** A score series s (one of `scores.derived_scores`) alarms at sample i when
  s[i-k+1 .. i] are all finite and above the threshold h (`mjcsd.indicators.AlarmRule` with
  ``consecutive=k``).  Equivalently, the k-run minimum m[i] = min(s[i-k+1 .. i]) (-inf where
  any of them is NaN or i < k-1, `alarm_margin`) exceeds h, so one pass gives the alarm at every
  threshold.
- **Threshold.** The smallest h at and above which the alarm onsets (rising edges) per hour of
  the *calibration* runs' healthy flights stay at or below the target rate
  (`mjcsd.indicators.calibrate_threshold`), one per score and system (pooled over tasks:
  one monitor for the vehicle) or per task.  Calibration runs use seeds disjoint from every
  evaluated run's.
- **Detection.** A faulty run that loses control is *detected* when the alarm first sounds at
  or after the fault's start and at or before the loss (the flight stops at the loss); its
  **lead time** is t_loss - t_alarm (0 for an alarm at the loss sample).  "Useful" detections
  leave at least `min_lead_s`.  An alarm before the fault's start is a false alarm of that run
  (counted in ``pre_fault_alarm_pct``), and the detection clock starts again at the fault.
- **False alarms per flight-hour**: alarm onsets on the *evaluation* healthy runs of the task,
  divided by their flown hours; ``healthy_alarm_pct`` is the share of those runs with any alarm.
- **Loss against survived damage** (``auc_loss_vs_kept``): the same AUC with the faulty runs that
  kept control as the negatives: does the score tell the damage that will be lost from the damage
  that is survived, or only that there is damage?
- **Against what the controller knows** (``lead_minus_saturation_median_s``,
  ``lead_minus_error_median_s``): the median over the loss runs that both warn of of the score's
  lead minus the saturated-fraction's (or the tracking error's) lead, each at its own calibrated
  threshold: > 0 means the score warns earlier.
- **ROC.** Each run is one case: a loss-of-control run's score is the largest m over
  [fault start, t_loss - lead] (positive), a healthy evaluation run's the largest m over the
  whole flight (negative); an alarm at threshold h fires in a run exactly when its score
  exceeds h, so the ROC of these scores is the flight-level detection against false-alarm
  trade-off as h moves.  AUC = P(positive > negative) + P(tie) / 2 (Mann-Whitney).  Runs with
  no finite m in the window (a loss before the indicator warmed up) rank below every other.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import pandas as pd

from mjcsd import indicators
from mjcsd.report import finite_median
from mjcsd.report import verdicts
from mjcsd.report.stats import wilson_interval
from mjcsd.studies.early_warning import scores as score_module
from mjcsd.studies.early_warning.config import (DEFAULT_CONSECUTIVE, DEFAULT_FALSE_ALARMS_PER_HOUR, DEFAULT_MIN_LEAD_S,
                                                RESOLVING_EVENTS, check_consecutive, check_false_alarm_rate)

HOUR_S = 3600.0


# ---------------------------------------------------------------------------------------------
# The alarm at every threshold at once

def alarm_margin(series, consecutive: int) -> np.ndarray:
    """m[i] = min(series[i-k+1 .. i]) (`mjcsd.indicators.run_minimum`), with -inf where that is
    NaN (a member not finite, or i < k - 1), so that the running maxima of the staircase need no
    NaN handling.  The rule "k samples in a row above h" alarms at i exactly when m[i] > h."""
    minimum = indicators.run_minimum(series, consecutive)
    return np.where(np.isnan(minimum), -np.inf, minimum)


def staircase(margin: np.ndarray, start: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The records of m from `start` on: the indices where m exceeds every earlier m[start..],
    and those values.  The first alarm at or after `start` at threshold h is the first record
    above h; the largest m over [start, j] is the last record at or before j."""
    tail = np.asarray(margin, dtype=float)[start:]
    if tail.size == 0:
        return np.empty(0, dtype=np.int64), np.empty(0)
    running = np.maximum.accumulate(tail)
    new = np.empty(tail.size, dtype=bool)
    new[0] = np.isfinite(tail[0])
    new[1:] = running[1:] > running[:-1]
    index = np.flatnonzero(new)
    return index + start, tail[index]


def first_record_above(index: np.ndarray, values: np.ndarray, threshold: float) -> int | None:
    above = np.flatnonzero(values > threshold)
    return int(index[above[0]]) if above.size else None


def largest_until(index: np.ndarray, values: np.ndarray, end: int) -> float:
    """Largest m over [start, end] from the staircase (-inf if none)."""
    position = np.searchsorted(index, end, side="right")
    return float(values[position - 1]) if position else -math.inf


def onset_count(margin: np.ndarray, threshold: float) -> int:
    """Alarm onsets at `threshold`: the rising edges of m > h (`mjcsd.indicators.rising_edges`)."""
    return int(len(indicators.rising_edges(np.asarray(margin) > threshold)))


# ---------------------------------------------------------------------------------------------
# One run, reduced to what the analysis needs

@dataclasses.dataclass
class RunTrace:
    """One run's scores as the analysis needs them.

    Healthy runs keep every score's full k-run minimum (`margins`, for calibration and onset
    counts); faulty runs keep, per score, the staircase from the fault's start (`stairs`) and
    the largest m before it (`pre_fault`).  `times` are the run's sample times [s]."""

    key: str
    system: str
    task: str
    fault: str
    level: float
    role: str
    seed: int
    loc: bool
    loss_time_s: float | None
    fault_start_s: float | None
    fault_index: int
    times: np.ndarray
    rate_hz: float
    margins: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)
    stairs: dict[str, tuple[np.ndarray, np.ndarray]] = dataclasses.field(default_factory=dict)
    pre_fault: dict[str, float] = dataclasses.field(default_factory=dict)

    @property
    def healthy(self) -> bool:
        return self.fault == "none"

    @property
    def hours(self) -> float:
        return len(self.times) / self.rate_hz / HOUR_S

    def alarm_after_fault(self, score: str, threshold: float) -> int | None:
        index, values = self.stairs[score]
        return first_record_above(index, values, threshold)

    def score_before(self, score: str, lead_s: float) -> float:
        """Largest m over [fault start, t_loss - lead_s] (a loss run's ROC score)."""
        index, values = self.stairs[score]
        end_time = (self.loss_time_s if self.loss_time_s is not None else self.times[-1]) - lead_s
        end = int(np.searchsorted(self.times, end_time + 1e-9, side="right")) - 1
        if end < self.fault_index:
            return -math.inf
        return largest_until(index, values, end)


def make_trace(row: Mapping[str, Any], frame: pd.DataFrame | None, *, consecutive: int, channels: int,
               damaged: int | None, rate_hz: float, derived: Mapping[str, np.ndarray] | None = None,
               times: np.ndarray | None = None) -> RunTrace:
    """A run's `RunTrace` from its summary row and its stored score frame; or, with `derived`
    (some of `scores.derived_scores`) and `times`, from those (the k sweep reuses one read of
    the store for every k)."""
    if derived is None:
        times = frame["time"].to_numpy(float)
        derived = score_module.derived_scores(frame, channels, damaged)
    elif times is None:
        raise ValueError("make_trace with derived scores needs their times")
    start = row.get("fault_start_s")
    start = None if start is None or (isinstance(start, float) and math.isnan(start)) else float(start)
    loc = bool(row.get("loc", False))
    loss = row.get("failure_time_s") if loc else None
    fault_index = 0 if start is None else int(np.searchsorted(times, start - 1e-9, side="left"))
    trace = RunTrace(key=str(row["key"]), system=str(row["system"]), task=str(row["task"]), fault=str(row["fault"]),
                     level=float(row["fault_level"]), role=str(row["role"]), seed=int(row["seed"]), loc=loc,
                     loss_time_s=None if loss is None else float(loss), fault_start_s=start,
                     fault_index=fault_index, times=times, rate_hz=float(rate_hz))
    for name, series in derived.items():
        margin = alarm_margin(series, consecutive)
        if trace.healthy:
            trace.margins[name] = margin.astype(np.float32)
        else:
            trace.stairs[name] = staircase(margin, min(fault_index, len(margin)))
            trace.pre_fault[name] = float(np.max(margin[:fault_index])) if fault_index > 0 else -math.inf
    return trace


# ---------------------------------------------------------------------------------------------
# Thresholds and skill

def calibration(traces: Sequence[RunTrace], score: str, false_alarms_per_hour: float):
    """`indicators.calibrate_alarm` of the score on the healthy runs' k-run minima (its threshold,
    healthy hours, allowed onsets, resolution)."""
    series = [np.where(np.isfinite(t.margins[score]), t.margins[score], np.nan).astype(float) for t in traces]
    if not series:
        raise ValueError("no healthy calibration runs to set a threshold from")
    return indicators.calibrate_alarm(series, sample_rate_hz=traces[0].rate_hz,
                                      false_alarms_per_hour=false_alarms_per_hour, consecutive=1)


def roc(positive: Sequence[float], negative: Sequence[float]):
    """(fpr, tpr, thresholds, auc) of flight-level scores; -inf ranks below everything."""
    if not len(positive) or not len(negative):
        return None
    return indicators.roc_curve(np.asarray(positive, dtype=float), np.asarray(negative, dtype=float))


@dataclasses.dataclass(frozen=True)
class SkillOptions:
    """How skill is measured: k, the false-alarm target [1/h], the useful lead [s], and whether
    thresholds are set per system pooled over tasks ("pooled") or per task ("per_task")."""

    consecutive: int = DEFAULT_CONSECUTIVE
    false_alarms_per_hour: float = DEFAULT_FALSE_ALARMS_PER_HOUR
    min_lead_s: float = DEFAULT_MIN_LEAD_S
    calibration: str = "pooled"

    def __post_init__(self) -> None:
        object.__setattr__(self, "consecutive", check_consecutive(self.consecutive))
        object.__setattr__(self, "false_alarms_per_hour", check_false_alarm_rate(self.false_alarms_per_hour))
        if isinstance(self.min_lead_s, bool) or not (math.isfinite(float(self.min_lead_s)) and self.min_lead_s >= 0):
            raise ValueError(f"min_lead_s must be a finite number of seconds >= 0, got {self.min_lead_s!r}")
        if self.calibration not in ("pooled", "per_task"):
            raise ValueError(f"calibration must be 'pooled' or 'per_task', got {self.calibration!r}")


def calibration_frame(traces: Sequence[RunTrace], score_names: Sequence[str], options: SkillOptions) -> pd.DataFrame:
    """One row per (system, task or "all", score): the calibrated threshold, the calibration runs'
    healthy hours, the onsets the target allows there and the rate the data resolve (1 / hours)."""
    rows = []
    calibration_runs = [t for t in traces if t.role == "calibration"]
    for system in sorted({t.system for t in calibration_runs}):
        runs = [t for t in calibration_runs if t.system == system]
        groups = ({"all": runs} if options.calibration == "pooled"
                  else {task: [t for t in runs if t.task == task] for task in sorted({t.task for t in runs})})
        for task, group in groups.items():
            for score in score_names:
                if score not in group[0].margins:
                    continue
                result = calibration(group, score, options.false_alarms_per_hour)
                rows.append({"system": system, "task": task, "score": score, "consecutive": options.consecutive,
                             "threshold": float(result.threshold),
                             "calibration_runs": len(group), "healthy_hours": result.healthy_hours,
                             "allowed_onsets": result.allowed_onsets, "onsets": result.onsets,
                             "resolution_per_hour": result.resolution_per_hour,
                             "target_resolved": bool(result.healthy_hours * options.false_alarms_per_hour
                                                     >= RESOLVING_EVENTS * (1 - 1e-12))})
    return pd.DataFrame(rows, columns=CALIBRATION_COLUMNS)


CALIBRATION_COLUMNS = ["system", "task", "score", "consecutive", "threshold", "calibration_runs", "healthy_hours",
                       "allowed_onsets", "onsets", "resolution_per_hour", "target_resolved"]


def thresholds(traces: Sequence[RunTrace], score_names: Sequence[str], options: SkillOptions,
               frame: pd.DataFrame | None = None) -> dict[tuple[str, str, str], float]:
    """{(system, task or "all", score): threshold} from the calibration runs (`calibration_frame`)."""
    frame = calibration_frame(traces, score_names, options) if frame is None else frame
    return {(row.system, row.task, row.score): float(row.threshold) for row in frame.itertuples()}


def threshold_for(table: Mapping[tuple[str, str, str], float], system: str, task: str, score: str) -> float:
    return table.get((system, "all", score), table.get((system, task, score), math.nan))


def _percentile(values: Sequence[float], q: float) -> float:
    return float(np.percentile(values, q)) if len(values) else math.nan


def skill_row(faulty: Sequence[RunTrace], healthy: Sequence[RunTrace], score: str, threshold: float,
              options: SkillOptions) -> dict[str, Any]:
    """The skill of one score at one threshold over a group of faulty and healthy evaluation runs."""
    losses = [t for t in faulty if t.loc]
    leads, useful = [], 0
    for trace in losses:
        index = trace.alarm_after_fault(score, threshold)
        if index is not None:
            lead = max(0.0, float(trace.loss_time_s) - float(trace.times[index]))
            leads.append(lead)
            useful += lead >= options.min_lead_s - 1e-9
    kept = [t for t in faulty if not t.loc]
    kept_alarms = sum(t.alarm_after_fault(score, threshold) is not None for t in kept)
    pre_fault = sum(t.pre_fault[score] > threshold for t in faulty)
    onsets = sum(onset_count(t.margins[score], threshold) for t in healthy)
    hours = sum(t.hours for t in healthy)
    if hours > 0:
        found = verdicts.warning_rate(onsets, hours, options.false_alarms_per_hour)
        (rate_low, rate_high), verdict = found.interval, found.details["standing"]
    else:
        rate_low = rate_high = math.nan
        verdict = "no healthy runs"
    alarmed = sum(bool(np.any(t.margins[score] > threshold)) for t in healthy)
    low, high = wilson_interval(len(leads), len(losses))
    row: dict[str, Any] = {
        "threshold": threshold, "n_faulty": len(faulty), "n_loss": len(losses),
        "loss_pct": 100.0 * len(losses) / len(faulty) if faulty else math.nan,
        "detected_pct": 100.0 * len(leads) / len(losses) if losses else math.nan,
        "detected_pct_low": low, "detected_pct_high": high,
        "useful_pct": 100.0 * useful / len(losses) if losses else math.nan,
        "lead_median_s": finite_median(leads) if leads else math.nan,
        "lead_q25_s": _percentile(leads, 25), "lead_q75_s": _percentile(leads, 75),
        "alarm_kept_control_pct": 100.0 * kept_alarms / len(kept) if kept else math.nan,
        "pre_fault_alarm_pct": 100.0 * pre_fault / len(faulty) if faulty else math.nan,
        "n_healthy": len(healthy), "healthy_hours": hours,
        "false_alarm_onsets": onsets,
        "false_alarms_per_hour": onsets / hours if hours > 0 else math.nan,
        "false_alarms_per_hour_low": rate_low, "false_alarms_per_hour_high": rate_high,
        "false_alarm_verdict": verdict,
        "healthy_resolves_target": bool(hours * options.false_alarms_per_hour >= RESOLVING_EVENTS * (1 - 1e-12)),
        "healthy_alarm_pct": 100.0 * alarmed / len(healthy) if healthy else math.nan,
    }
    for name, lead in (("auc", 0.0), ("auc_useful", options.min_lead_s)):
        curve = roc([t.score_before(score, lead) for t in losses],
                    [float(np.max(t.margins[score])) if len(t.margins[score]) else -math.inf for t in healthy])
        row[name] = math.nan if curve is None else float(curve[3])
    # The harder question: does the score tell the damage that will be lost from the damage that
    # is survived?  Loss runs against the faulty runs of the group that kept control (each kept
    # run's largest m after its fault's start).
    curve = roc([t.score_before(score, 0.0) for t in losses], [t.score_before(score, 0.0) for t in kept])
    row["auc_loss_vs_kept"] = math.nan if curve is None else float(curve[3])
    return row


GROUP_KEYS = ("system", "task", "fault", "fault_level")


def _groups(traces: Sequence[RunTrace]):
    """(system, task, fault, level) groups of faulty evaluation runs, then their pooled rows:
    per system and fault over tasks and levels ("all"), and per system over everything."""
    faulty = [t for t in traces if not t.healthy and t.role == "evaluation"]
    keys = sorted({(t.system, t.task, t.fault, t.level) for t in faulty}, key=lambda k: (k[0], k[1], k[2], -k[3]))
    for key in keys:
        yield key, [t for t in faulty if (t.system, t.task, t.fault, t.level) == key]
    for system in sorted({t.system for t in faulty}):
        for fault in sorted({t.fault for t in faulty if t.system == system}):
            yield (system, "all", fault, math.nan), [t for t in faulty if t.system == system and t.fault == fault]
        yield (system, "all", "all", math.nan), [t for t in faulty if t.system == system]


def skill_table(traces: Sequence[RunTrace], score_names: Sequence[str], options: SkillOptions,
                threshold_table: Mapping[tuple[str, str, str], float] | None = None) -> pd.DataFrame:
    """One row per (system, task, fault, level) group and score (`skill_row`), pooled rows with
    task "all"; the healthy runs a row's false alarms come from are the evaluation healthy runs
    of its task (of every task for "all")."""
    threshold_table = thresholds(traces, score_names, options) if threshold_table is None else threshold_table
    healthy = [t for t in traces if t.healthy and t.role == "evaluation"]
    rows = []
    for (system, task, fault, level), group in _groups(traces):
        negatives = [t for t in healthy if t.system == system and (task == "all" or t.task == task)]
        leads: dict[str, dict[str, float]] = {}
        group_rows = []
        for score in score_names:
            if score not in group[0].stairs:
                continue
            threshold = threshold_for(threshold_table, system, task, score)
            if task == "all" and options.calibration == "per_task":
                threshold = math.nan  # one threshold per task: pooled rows are not one monitor
            if not math.isfinite(threshold):
                continue
            row = {"system": system, "task": task, "fault": fault, "fault_level": level, "score": score}
            row.update(skill_row(group, negatives, score, threshold, options))
            leads[score] = run_leads(group, score, threshold)
            group_rows.append(row)
        for row in group_rows:
            # Does the score warn earlier than what the controller already knows?  The median of the
            # paired differences of lead time over the loss runs both warn of (> 0: earlier).
            for reference in PAIRED_REFERENCES:
                paired = [leads[row["score"]][key] - leads[reference][key]
                          for key in leads[row["score"]] if key in leads.get(reference, {})]
                row[f"lead_minus_{reference}_median_s"] = finite_median(paired) if paired else math.nan
        rows += group_rows
    return pd.DataFrame(rows)


PAIRED_REFERENCES = ("saturation", "error")


def run_leads(faulty: Sequence[RunTrace], score: str, threshold: float) -> dict[str, float]:
    """{run key: lead time [s]} of the loss runs the score warns of at `threshold`."""
    out = {}
    for trace in faulty:
        if not trace.loc:
            continue
        index = trace.alarm_after_fault(score, threshold)
        if index is not None:
            out[trace.key] = max(0.0, float(trace.loss_time_s) - float(trace.times[index]))
    return out


# ---------------------------------------------------------------------------------------------
# The sweep over k

K_SWEEP_SCORES = ("ac1_max", "variance_max", "lowfreq_max", "saturation", "error")
K_SWEEP_COLUMNS = ("consecutive", "score", "threshold", "n_loss", "detected_pct", "useful_pct", "lead_median_s",
                   "lead_q25_s", "lead_q75_s", "false_alarm_onsets", "healthy_hours", "false_alarms_per_hour",
                   "false_alarms_per_hour_low", "false_alarms_per_hour_high", "alarm_kept_control_pct", "auc")


def k_sweep(traces_for_k: Callable[[int], Sequence[RunTrace]], k_values: Sequence[int], score_names: Sequence[str],
            options: SkillOptions) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The skill table at each k of `k_values` (the alarm: k samples in a row above the threshold),
    each k with its own thresholds calibrated on the same calibration runs for the same target.

    `traces_for_k(k)` gives every run's `RunTrace` built with k-run minima (`make_trace` with
    ``consecutive=k``).  Returns (the `skill_table` rows of every k with a ``consecutive``
    column, the `calibration_frame` rows of every k).  Offline analysis of stored score series:
    nothing is flown again."""
    tables, calibrations = [], []
    for k in k_values:
        k_options = dataclasses.replace(options, consecutive=int(k))
        traces = traces_for_k(int(k))
        frame = calibration_frame(traces, score_names, k_options)
        table = skill_table(traces, score_names, k_options, thresholds(traces, score_names, k_options, frame))
        table.insert(0, "consecutive", int(k))
        tables.append(table)
        calibrations.append(frame)
    return (pd.concat(tables, ignore_index=True) if tables else pd.DataFrame(),
            pd.concat(calibrations, ignore_index=True) if calibrations else pd.DataFrame(columns=CALIBRATION_COLUMNS))


def roc_curves(traces: Sequence[RunTrace], system: str, score_names: Sequence[str], lead_s: float = 0.0
               ) -> dict[str, tuple[np.ndarray, np.ndarray, float]]:
    """{score: (fpr, tpr, auc)} over every faulty evaluation run of `system` against its healthy ones."""
    losses = [t for t in traces if t.system == system and t.loc and not t.healthy and t.role == "evaluation"]
    healthy = [t for t in traces if t.system == system and t.healthy and t.role == "evaluation"]
    out = {}
    for score in score_names:
        if not losses or score not in losses[0].stairs:
            continue
        curve = roc([t.score_before(score, lead_s) for t in losses], [float(np.max(t.margins[score])) for t in healthy])
        if curve is not None:
            out[score] = (np.asarray(curve[0]), np.asarray(curve[1]), float(curve[3]))
    return out


def lead_times(traces: Sequence[RunTrace], system: str, score: str, threshold: float) -> pd.DataFrame:
    """Every detected loss run's lead time [s] for one score at one threshold (task, fault, level)."""
    rows = []
    for trace in traces:
        if trace.system != system or trace.healthy or not trace.loc or trace.role != "evaluation":
            continue
        index = trace.alarm_after_fault(score, threshold)
        rows.append({"task": trace.task, "fault": trace.fault, "fault_level": trace.level, "seed": trace.seed,
                     "key": trace.key, "loss_time_s": trace.loss_time_s,
                     "alarm_time_s": None if index is None else float(trace.times[index]),
                     "lead_s": None if index is None else max(0.0, trace.loss_time_s - float(trace.times[index]))})
    return pd.DataFrame(rows, columns=["task", "fault", "fault_level", "seed", "key", "loss_time_s",
                                       "alarm_time_s", "lead_s"])


# ---------------------------------------------------------------------------------------------
# Safe mode

def safe_mode_table(runs: pd.DataFrame) -> pd.DataFrame:
    """Loss of control with and without the safe mode, per system, task and level: counts,
    Wilson 95 % intervals, how many runs alarmed, and how many in-loop alarms differ from the
    same rule run offline on the record's batch AC1 (0 by the kernel's contract)."""
    if runs.empty:
        return pd.DataFrame()
    rows = []
    runs = runs[runs["outcome"] != "error"]
    keys = ["system", "task", "fault", "fault_level", "safe_mode"]
    for (system, task, fault, level, safe), group in runs.groupby(keys, sort=False, dropna=False):
        losses = int(group["loc"].astype(bool).sum())
        n = len(group)
        low, high = (round(bound, 9) for bound in wilson_interval(losses, n))  # no 1e-15 of round-off
        alarms = group["alarm_time_s"].notna()
        starts = group["fault_start_s"].astype(float)
        if "offline_alarm_index" in group:
            inloop = group["alarm_index"].fillna(-1).astype(int)
            offline = group["offline_alarm_index"].fillna(-1).astype(int)
            # With the safe mode on, the flight changes after the alarm: compare the alarm only.
            mismatched = int((inloop != offline).sum())
        else:
            mismatched = 0
        action = group["safe_action"].iloc[0] if "safe_action" in group and bool(safe) else None
        rows.append({"system": system, "task": task, "fault": fault, "fault_level": level, "safe_mode": bool(safe),
                     "action": action if isinstance(action, str) else ("slow reference" if bool(safe) else None),
                     "n_runs": n,
                     "n_loss": losses, "loss_pct": 100.0 * losses / n if n else math.nan,
                     "loss_pct_low": low, "loss_pct_high": high, "alarm_pct": 100.0 * alarms.mean(),
                     "alarm_after_fault_median_s": (finite_median((group.loc[alarms, "alarm_time_s"].astype(float)
                                                                   - starts[alarms]).tolist())
                                                    if alarms.any() else math.nan),
                     "alarm_mismatch_offline": mismatched})
    return pd.DataFrame(rows)
