"""Fly one cell of the flyaway study and reduce the flight to its summary and its mechanism series.

`run_spec` flies the real-craft condition of the spec (`mjcsd.studies.real_craft.run`: the same
flight, the same per-flight measures) and adds what the mechanism needs:

- ``flyaway_time_s``: the first logged time the craft is more than `FLYAWAY_CLIMB_M` above its
  reference (NaN: never);
- ``estimate_error_max_m`` and ``estimate_error_z_at_climb_m``: the largest distance of the
  controller's position estimate from the true position, and the estimate's z error (NED, true
  minus estimate) at the largest climb (NaN where the chain has no estimator);
- ``acc_bias_state_z_m_s2``: the estimator's accelerometer bias on z at the end;
  ``estimate_error_rms_m`` the estimate's RMS distance from the truth after the first
  `AC1_SETTLE_S` (the largest error is the start's, when the fault's thrust loss first moves the craft);
- ``acc_vibration_xy_rms_g``, ``acc_vibration_z_rms_g``: the accelerometer's ``accADCafterRpm``
  about its mean after the first `AC1_SETTLE_S`, in the rotor plane and along the thrust axis [g];
- ``ac1_max_damaged``: the largest streaming AC1 of the damaged rotor's 500 Hz blackbox speed
  after the first `AC1_SETTLE_S`; ``ac1_cross_<t>_s`` its first crossing of each threshold t of
  `AC1_THRESHOLDS` after that (NaN: none).  The record's AC1 is the batch indicator, equal to the
  streaming one sample for sample (`tests/test_indicators.py`), so a crossing time is what the
  real chain's in-flight monitor would have seen.

The time series kept (the first seed of each cell): the 1 kHz log's time, climb above the
reference, the estimate's z error, the accelerometer's z reading after its RPM stage and the true
specific force on z (m/s^2, FLU), the estimator's bias on z, the damaged rotor's speed and its
command, and the damaged rotor's AC1 on the 500 Hz grid (padded with NaN).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mjcsd.episode import EpisodeRecord
from mjcsd.studies.flyaway.config import AC1_SETTLE_S, AC1_THRESHOLDS, FLYAWAY_CLIMB_M, condition_of
from mjcsd.studies.real_craft.run import flown_summary
from mjcsd.systems.accelerometer import STANDARD_GRAVITY
from mjcsd.systems.indiflight import Accelerometer
from mjcsd.sweep import RunResult, RunSpec

COUNTS_PER_G = Accelerometer().counts_per_g  # the chip's acc_1G: every variant keeps it


def threshold_column(threshold: float) -> str:
    return f"ac1_cross_{threshold:g}_s"


def mechanism_measures(record: EpisodeRecord, rotor: int) -> dict[str, Any]:
    """The mechanism's per-flight numbers (module docstring); `rotor` the damaged rotor (1-4)."""
    out: dict[str, Any] = {}
    time = record.time
    position, reference = record.log["position_ned"], record.log["reference_position_ned"]
    climb = reference[:, 2] - position[:, 2]
    above = np.flatnonzero(climb > FLYAWAY_CLIMB_M)
    out["flyaway_time_s"] = float(time[above[0]]) if len(above) else math.nan
    estimate = record.log.get("estimate_position")
    estimating = estimate is not None and bool(np.any(estimate))  # (zeros: the chain has no estimator)
    if estimating:
        error = position - estimate
        out["estimate_error_max_m"] = float(np.max(np.linalg.norm(error, axis=1)))
        out["estimate_error_z_at_climb_m"] = float(error[int(np.argmax(climb)), 2])
        out["acc_bias_state_z_m_s2"] = float(record.log["estimate_acc_bias"][-1, 2])
    else:
        out["estimate_error_max_m"] = out["estimate_error_z_at_climb_m"] = out["acc_bias_state_z_m_s2"] = math.nan
    # The accelerometer's vibration after the settling second: RMS about its mean, in the rotor
    # plane (x and y together) and along the thrust axis, from the logged ``accADCafterRpm`` [g].
    acc = record.log.get("acc_after_rpm")
    late = record.time > AC1_SETTLE_S
    if acc is not None and np.any(acc) and late.sum() > 10:
        vibration = (acc[late] - acc[late].mean(axis=0)) / COUNTS_PER_G
        out["acc_vibration_xy_rms_g"] = float(np.sqrt(np.mean(vibration[:, 0] ** 2 + vibration[:, 1] ** 2)))
        out["acc_vibration_z_rms_g"] = float(np.sqrt(np.mean(vibration[:, 2] ** 2)))
        if estimating:
            out["estimate_error_rms_m"] = float(np.sqrt(np.mean(np.sum((position[late] - estimate[late]) ** 2, axis=1))))
        else:
            out["estimate_error_rms_m"] = math.nan
    else:
        out["acc_vibration_xy_rms_g"] = out["acc_vibration_z_rms_g"] = out["estimate_error_rms_m"] = math.nan
    ac1 = np.asarray(record.ac1, dtype=float)[:, rotor - 1] if record.ac1 is not None else np.empty(0)
    rate = float(record.metadata.get("monitored_rate_hz") or 500.0)
    sample_time = np.arange(1, len(ac1) + 1) / rate
    settled = (sample_time > AC1_SETTLE_S) & np.isfinite(ac1)
    out["ac1_max_damaged"] = float(np.max(ac1[settled])) if settled.any() else math.nan
    for threshold in AC1_THRESHOLDS:
        crossing = np.flatnonzero(settled & (ac1 >= threshold))
        out[threshold_column(threshold)] = float(sample_time[crossing[0]]) if len(crossing) else math.nan
    return out


def mechanism_series(record: EpisodeRecord, rotor: int):
    """The kept time series (module docstring)."""
    import pandas as pd  # here: a worker that keeps no series never imports it

    i = rotor - 1
    position, reference = record.log["position_ned"], record.log["reference_position_ned"]
    estimate = record.log.get("estimate_position")
    columns = {"time_s": record.time, "climb_m": reference[:, 2] - position[:, 2],
               "estimate_error_z_m": (position[:, 2] - estimate[:, 2]) if estimate is not None else np.nan,
               "acc_z_m_s2": record.log["acc_after_rpm"][:, 2] * (STANDARD_GRAVITY / COUNTS_PER_G),
               "specific_force_z_m_s2": record.log["specific_force"][:, 2],
               "bias_state_z_m_s2": record.log["estimate_acc_bias"][:, 2],
               "damaged_rotor_speed_rad_s": record.log["rotor_speeds"][:, i],
               "damaged_rotor_command_rad_s": record.log["rotor_commands"][:, i]}
    n = len(record.time)
    ac1 = np.full(n, np.nan)
    if record.ac1 is not None:
        values = np.asarray(record.ac1, dtype=float)[:, i]
        ac1[:min(n, len(values))] = values[:n]
    columns["ac1_damaged_500hz"] = ac1  # on the 500 Hz grid, first len(ac1) rows
    return pd.DataFrame(columns)


def run_spec(spec: RunSpec) -> RunResult:
    """Fly one run of the study (module level, so process pools can pickle it)."""
    condition = condition_of(spec)
    record, summary = flown_summary(condition, spec.seed)
    summary.update(mechanism_measures(record, condition.damaged_rotor))
    summary["variant"] = spec.params["variant"]
    return RunResult(summary=summary, timeseries=mechanism_series(record, condition.damaged_rotor))
