"""Where a log's thrust-axis vibration comes from: is it the body's angular vibration seen through a lever arm?

The shared real logs carry each rotor's once-per-revolution (1P) line on the accelerometer's z
axis, which a rigid twin with its IMU at the centre of mass cannot produce (`docs/twin.md`).  The
plainest rigid-body explanation is a lever arm: an IMU at r from the centre of mass reads
a + alpha x r + omega x (omega x r), so a roll or pitch vibration at 1P (alpha = j w Omega at the
line's frequency w) appears on z as alpha_x r_y - alpha_y r_x.  Then z at 1P is a linear function
of the roll and pitch rates at 1P: their multiple coherence with z is near 1, the transfer
functions are j w r_y and -j w r_x (a quarter turn of phase), and every rotor's line gives the
same r.

`one_p_coupling` measures that on a log: at each rotor's 1P line (its median telemetry speed; at
the log's rate the line lands at its alias), the two-input transfer function from the body's roll
and pitch rate (``gyroADC``, body FRD) to the accelerometer's z (``accUnfiltered`` or
``accADCafterRpm``) by Welch cross-spectra, its multiple coherence, and the lever arm it implies
(|H| / w).  Aliasing conjugates both sides alike, so the coherence and |H| survive it; the two
signals' own front-end filters (the gyro's 4-sample average, the accelerometer's anti-alias
filter) scale |H| by their gain ratio at the line, so the implied r is indicative only (the
consistency across rotors and the coherence are what test the hypothesis).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy import signal

from mjcsd.identification.logs import _vector
from mjcsd.logs._model import FlightLog

IN_FLIGHT_ROTOR_SPEED = 1800.0  # [rad/s] mean telemetry speed above which a sample counts (hover ~1950)
ACCELEROMETER_FIELDS = ("accUnfiltered", "accADCafterRpm")


@dataclasses.dataclass(frozen=True)
class LineCoupling:
    """One rotor's 1P line: `frequency_hz` (true), `alias_hz` (where the log's rate puts it),
    `coherence` (multiple coherence of z with roll and pitch rate there, 0-1), `lever_arm_m`
    (|H_x| / w, |H_y| / w: the r_y and r_x a lever arm would need) and the transfer functions'
    `phase_deg`, `z_rms_g` (the z accelerometer's RMS in the line's Welch bin)."""

    rotor: int
    frequency_hz: float
    alias_hz: float
    coherence: float
    lever_arm_m: tuple[float, float]
    phase_deg: tuple[float, float]
    z_rms_g: float


def one_p_coupling(log: FlightLog, *, segment_samples: int = 1024) -> list[LineCoupling]:
    """The coupling at each rotor's 1P line over the log's flight (module docstring)."""
    accelerometer = next((f for f in ACCELEROMETER_FIELDS if f"{f}[0]" in log.fields), None)
    if accelerometer is None or "gyroADC[0]" not in log.fields or "omegaUnfiltered[0]" not in log.fields:
        raise ValueError(f"{log.source}: the coupling needs gyroADC, omegaUnfiltered and accUnfiltered "
                         "(or accADCafterRpm)")
    return coupling_from_arrays(log.time_s, _vector(log, "gyroADC", 3), _vector(log, accelerometer, 3),
                                _vector(log, "omegaUnfiltered", 4), segment_samples=segment_samples,
                                source=log.source)


def coupling_from_arrays(time, gyro, acc, speeds, *, segment_samples: int = 1024,
                         source: str = "the signals") -> list[LineCoupling]:
    """`one_p_coupling` on plain arrays: `time` (n,) [s], `gyro` (n, 3) body rates (roll and pitch
    first), `acc` (n, 3) the accelerometer (z last; any unit: the RMS is reported as if m/s^2),
    `speeds` (n, 4) each rotor's measured speed [rad/s]."""
    time = np.asarray(time, float)
    gyro, acc, speeds = (np.asarray(v, float) for v in (gyro, acc, speeds))
    n = len(time)
    for name, values, columns in (("gyro", gyro, 2), ("acc", acc, 3), ("speeds", speeds, 4)):
        if time.ndim != 1 or values.ndim != 2 or values.shape[0] != n or values.shape[1] < columns:
            raise ValueError(f"{name} must have shape ({n}, >= {columns}) beside time ({n},), got {values.shape}")
    flying = np.flatnonzero(speeds.mean(axis=1) > IN_FLIGHT_ROTOR_SPEED)
    if len(flying) < 2 * segment_samples:
        raise ValueError(f"{source}: fewer than {2 * segment_samples} samples with the rotors above "
                         f"{IN_FLIGHT_ROTOR_SPEED:g} rad/s")
    span = slice(flying[0], flying[-1] + 1)
    time, gyro, acc, speeds = time[span], gyro[span], acc[span], speeds[span]
    rate = 1.0 / float(np.median(np.diff(time)))
    grid = np.arange(time[0], time[-1], 1.0 / rate)  # the logs' intervals jitter by ~10 %: onto a uniform grid
    roll, pitch = (np.interp(grid, time, gyro[:, i]) for i in (0, 1))
    z = np.interp(grid, time, acc[:, 2])
    # (the frame's sign flips of a forward-left-up log change phases by pi, not the coherence or |H|)
    kw = dict(fs=rate, nperseg=segment_samples)
    frequencies, p_xx = signal.welch(roll, **kw)
    _, p_yy = signal.welch(pitch, **kw)
    _, p_zz = signal.welch(z, **kw)
    _, p_xy = signal.csd(roll, pitch, **kw)
    _, p_xz = signal.csd(roll, z, **kw)
    _, p_yz = signal.csd(pitch, z, **kw)
    found = []
    for rotor in range(4):
        line = float(np.median(speeds[:, rotor])) / (2.0 * math.pi)
        alias = abs(((line + rate / 2.0) % rate) - rate / 2.0)
        k = int(np.argmin(np.abs(frequencies - alias)))
        inputs = np.array([[p_xx[k], p_xy[k]], [np.conj(p_xy[k]), p_yy[k]]])
        cross = np.array([p_xz[k], p_yz[k]])
        transfer = np.linalg.solve(inputs, cross)
        coherence = float(np.real(np.conj(cross) @ transfer) / p_zz[k])
        w = 2.0 * math.pi * line
        found.append(LineCoupling(
            rotor=rotor + 1, frequency_hz=line, alias_hz=float(frequencies[k]), coherence=coherence,
            lever_arm_m=(float(abs(transfer[0]) / w), float(abs(transfer[1]) / w)),
            phase_deg=(float(np.degrees(np.angle(transfer[0]))), float(np.degrees(np.angle(transfer[1])))),
            z_rms_g=float(math.sqrt(p_zz[k] * frequencies[1]) / 9.80665)))
    return found
