"""The twin's statistics, computed the same way on a real blackbox log and on the twin's.

Everything here reads a `mjcsd.logs.FlightLog` (``.time_s``, ``.fields``, ``.column(name)`` in
SI units), so a real flight and the twin's written log (`mjcsd.flight.blackbox`) go through one
reader and one computation.

Segments (`segments`):
- ``flight``: the rows whose mean ``omega`` over the four rotors exceeds 800 rad/s (the
  definition the measured AC1 of the public logs uses);
- ``hold``: inside the flight, the longest stretch of at least `HOLD_MIN_S` seconds where the
  craft is within `HOLD_RADIUS_M` of its position setpoint (``extPos`` against ``posSp``):
  position hold without the throw, the learning excitation or the landing.

Statistics of a segment (`segment_statistics`), rotors 1..4 in the log's motor order:
- median ``omega`` [rad/s] and ``motor`` (fraction of the output range);
- AC1 (moving-average detrend D 6, window W 48, Pearson; the median over the segment) of
  ``omega`` and ``omegaUnfiltered``, after a linear resample onto a regular 500 Hz grid (the
  logs are written at ~500 Hz with irregular intervals);
- Welch power spectra (1 s segments) of ``gyroADCafterRpm`` (mean of the three axes' spectra)
  and of ``omegaUnfiltered`` (mean over the rotors, each mean-removed): the *rotor line*, the
  largest density within `LINE_HALF_WIDTH_HZ` of where the rotors' 1P line lands at 500 Hz
  (its alias), and the *noise floor*, the median density over 10-240 Hz;
- the accelerometer, where the log has one (``accUnfiltered``, else ``accADCafterRpm``: the
  reading before the 25 Hz low-pass; and ``accSmooth`` after it), in g: ``acc_rms_g``, the
  root of the summed per-axis variances (invariant to how the IMU is mounted: the IMAV 2024
  log's board is rotated, its 1 g lies on all three axes), ``acc_smooth_rms_g`` the same of
  ``accSmooth``, ``acc_mean_g`` the norm of the mean (1 g in a hold), the Welch spectrum (mean of
  the three axes' spectra, also mounting-invariant) with its rotor line, noise floor and their
  ratio, ``acc_line_fraction``, the share of the variance within `LINE_HALF_WIDTH_HZ` of the
  rotor line's alias, and ``acc_line_rms_g_axis0..2`` that line's RMS per sensor axis (a rotating
  imbalance on a rigid body shakes x and y only: z tells the structure's part);
- the rate-tracking error: RMS of ``gyroSp`` minus the gyro (``gyroADC``, which the logs hold in
  Betaflight's forward-left-up sensor frame while ``gyroSp`` is forward-right-down, so pitch and
  yaw are negated first), per axis [rad/s].
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mjcsd import indicators

FLIGHT_OMEGA_RAD_S = 800.0
HOLD_RADIUS_M = 0.3
HOLD_MIN_S = 2.0
RATE_HZ = 500.0
DETREND, WINDOW = 6, 48  # the paper's Section IV-A indicator at 500 Hz
LINE_HALF_WIDTH_HZ = 8.0
FLOOR_BAND_HZ = (10.0, 240.0)
_FLU_TO_FRD = np.array([1.0, -1.0, -1.0])
STANDARD_GRAVITY = 9.80665  # [m/s^2] per g (the log reader's unit of acc_1G)
ACC_RAW_FIELDS = ("accUnfiltered", "accADCafterRpm")  # the reading before the low-pass, whichever the log has


def accelerometer_field(log) -> str | None:
    """The log's accelerometer reading before the low-pass (`ACC_RAW_FIELDS`, first present), or None."""
    for name in ACC_RAW_FIELDS:
        if all(f"{name}[{i}]" in log.fields for i in range(3)):
            return name
    return None


def _columns(log, name: str, count: int) -> np.ndarray:
    return np.column_stack([log.column(f"{name}[{i}]") for i in range(count)])


def _longest_run(mask: np.ndarray) -> tuple[int, int]:
    """(start, stop) of the longest run of True in `mask` ((0, 0) if none)."""
    best, start = (0, 0), None
    for i, value in enumerate(np.append(mask, False)):
        if value and start is None:
            start = i
        elif not value and start is not None:
            if i - start > best[1] - best[0]:
                best = (start, i)
            start = None
    return best


def segments(log) -> dict[str, np.ndarray]:
    """Row masks of the segments (module docstring): "flight", and "hold" where the log has one."""
    omega = _columns(log, "omega", 4)
    flight = np.all(np.isfinite(omega), axis=1) & (omega.mean(axis=1) > FLIGHT_OMEGA_RAD_S)
    out = {"flight": flight}
    if all(f"{name}[{i}]" in log.fields for name in ("extPos", "posSp") for i in range(3)):
        error = np.linalg.norm(_columns(log, "extPos", 3) - _columns(log, "posSp", 3), axis=1)
        near = flight & (error < HOLD_RADIUS_M)
        start, stop = _longest_run(near)
        time = np.asarray(log.time_s)
        if stop > start and time[stop - 1] - time[start] >= HOLD_MIN_S:
            hold = np.zeros(len(flight), bool)
            hold[start:stop] = True
            out["hold"] = hold
    return out


def _regular(time: np.ndarray, values: np.ndarray) -> np.ndarray:
    """`values` (n, k) linearly interpolated onto t0 + j / RATE_HZ up to the last time."""
    grid = time[0] + np.arange(int(math.floor((time[-1] - time[0]) * RATE_HZ)) + 1) / RATE_HZ
    return np.column_stack([np.interp(grid, time, values[:, j]) for j in range(values.shape[1])])


def _welch(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean over columns of each column's mean-removed Welch density (1 s segments)."""
    from scipy import signal as scipy_signal

    spectra = []
    for column in values.T:
        f, p = scipy_signal.welch(column - column.mean(), fs=RATE_HZ, nperseg=min(len(column), int(RATE_HZ)))
        spectra.append(p)
    return f, np.mean(spectra, axis=0)


def _aliased(frequency_hz: float, rate_hz: float) -> float:
    return abs(frequency_hz - rate_hz * round(frequency_hz / rate_hz))


def line_and_floor(frequencies: np.ndarray, density: np.ndarray, line_hz: float) -> tuple[float, float]:
    """(largest density within LINE_HALF_WIDTH_HZ of `line_hz`, median density over FLOOR_BAND_HZ)."""
    near = np.abs(frequencies - line_hz) <= LINE_HALF_WIDTH_HZ
    band = (frequencies >= FLOOR_BAND_HZ[0]) & (frequencies <= FLOOR_BAND_HZ[1])
    line = float(density[near].max()) if near.any() else math.nan
    floor = float(np.median(density[band])) if band.any() else math.nan
    return line, floor


def segment_statistics(log, mask: np.ndarray) -> dict[str, Any]:
    """The statistics of the rows `mask` of `log` (module docstring); flat, JSON-ready."""
    time = np.asarray(log.time_s)[mask]
    out: dict[str, Any] = {"duration_s": float(time[-1] - time[0]) if len(time) else 0.0}
    omega = _columns(log, "omega", 4)[mask]
    raw = _columns(log, "omegaUnfiltered", 4)[mask]
    for i in range(4):
        out[f"median_omega_rotor{i + 1}"] = float(np.median(omega[:, i]))
    out["median_omega"] = float(np.median(omega))
    if all(f"motor[{i}]" in log.fields for i in range(4)):
        out["median_motor"] = float(np.median(_columns(log, "motor", 4)[mask]))
    for name, values in (("omega", omega), ("omega_unfiltered", raw)):
        regular = _regular(time, values)
        if len(regular) >= DETREND + WINDOW:
            ac1 = indicators.median_ac1(indicators.resilience_indicator(regular, DETREND, WINDOW))
        else:
            ac1 = [math.nan] * 4
        for i in range(4):
            out[f"ac1_{name}_rotor{i + 1}"] = float(ac1[i])
        out[f"ac1_{name}"] = float(np.median(ac1))
    rotor_hz = out["median_omega"] / (2.0 * math.pi)
    out["rotor_1p_hz"] = rotor_hz
    line_hz = _aliased(rotor_hz, RATE_HZ)
    out["rotor_1p_at_500hz"] = line_hz
    spectra = {}
    for name, values in (("gyro", _columns(log, "gyroADCafterRpm", 3)[mask]),
                         ("omega_unfiltered", raw)):
        frequencies, density = _welch(_regular(time, values))
        spectra[name] = (frequencies, density)
        line, floor = line_and_floor(frequencies, density, line_hz)
        out[f"{name}_line_psd"] = line
        out[f"{name}_floor_psd"] = floor
        out[f"{name}_line_to_floor_db"] = 10.0 * math.log10(line / floor) if line > 0 and floor > 0 else math.nan
    acc_name = accelerometer_field(log)
    if acc_name is not None:
        acc = _columns(log, acc_name, 3)[mask] / STANDARD_GRAVITY
        out["acc_field"] = acc_name
        out["acc_mean_g"] = float(np.linalg.norm(acc.mean(axis=0)))
        out["acc_rms_g"] = float(np.sqrt(np.sum(acc.var(axis=0))))
        if all(f"accSmooth[{i}]" in log.fields for i in range(3)):
            smooth = _columns(log, "accSmooth", 3)[mask] / STANDARD_GRAVITY
            out["acc_smooth_rms_g"] = float(np.sqrt(np.sum(smooth.var(axis=0))))
        frequencies, density = _welch(_regular(time, acc))
        spectra["acc"] = (frequencies, density)
        line, floor = line_and_floor(frequencies, density, line_hz)
        out["acc_line_psd"] = line
        out["acc_floor_psd"] = floor
        out["acc_line_to_floor_db"] = 10.0 * math.log10(line / floor) if line > 0 and floor > 0 else math.nan
        near = np.abs(frequencies - line_hz) <= LINE_HALF_WIDTH_HZ
        total = float(np.sum(density))
        out["acc_line_fraction"] = float(np.sum(density[near]) / total) if total > 0 else math.nan
        # the rotor line's RMS on each sensor axis (x, y in the rotor plane, z along the thrust)
        regular = _regular(time, acc)
        for axis in range(3):
            f_axis, p_axis = _welch(regular[:, axis:axis + 1])
            step = f_axis[1] - f_axis[0] if len(f_axis) > 1 else math.nan
            out[f"acc_line_rms_g_axis{axis}"] = float(math.sqrt(np.sum(p_axis[near]) * step))
    if all(f"gyroSp[{i}]" in log.fields for i in range(3)):
        error = _columns(log, "gyroSp", 3)[mask] - _columns(log, "gyroADC", 3)[mask] * _FLU_TO_FRD
        for i, axis in enumerate(("roll", "pitch", "yaw")):
            out[f"rate_error_rms_{axis}"] = float(np.sqrt(np.mean(error[:, i] ** 2)))
    out["_spectra"] = spectra
    return out
