"""The signals identification needs from one flight, as plain arrays in SI units and the paper's frames.

`FlightSignals` holds one flight on a uniform time grid: body rates (FRD, rad/s), the
accelerometer as a specific force (FRD, m/s^2: what an ideal accelerometer reads, -g on z when
level and at rest), motor commands normalised to the ESC's input range (0 = the bottom of the
header's ``motorOutput`` range, 1 = its top), measured rotor speeds (rad/s), the attitude
(quaternion w, x, y, z, body FRD -> NED) and, where the log has them, the flight controller's own
in-flight estimates of each motor (a, b, w0, tau; see `mjcsd.identification.airframe`) and of
G1 / G2, and the motion-capture position.  It is
built from any reader's columns (`from_arrays`) or from a blackbox log (`mjcsd.identification.logs`),
so the identification never depends on a reader's internals.

Filtering: every regression here filters both of its sides with the same zero-phase Butterworth
low-pass (`lowpass`: scipy's ``sosfiltfilt``, order 2 run forwards and backwards, so amplitude
response |H|^2 and no phase lag), and differentiates with second-order central differences
(`derivative`).  Zero phase matters: a causal filter delays a signal by its group delay, and the
same filter on both sides of a regression only cancels that delay if both sides pass through it
in the same state; offline, zero phase removes the question.  The default cut-off, 20 Hz, is
below the rotor lines (1P at hover ~316 Hz aliases at 500 Hz logging, and its aliases land far
above 20 Hz for every hover speed in the logs) and above the rotor's bandwidth (1 / (2 pi 25 ms)
= 6.4 Hz), so it keeps the dynamics the parameters describe and drops the vibration.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = ["DEFAULT_CUTOFF_HZ", "FlightSignals", "derivative", "in_flight_mask", "lowpass"]

DEFAULT_CUTOFF_HZ = 20.0  # [Hz] the identification low-pass (see the module docstring)
FILTER_ORDER = 2  # Butterworth order of each pass (sosfiltfilt runs it twice)
# A rotor counts as flying above this speed [rad/s]: the logs' idle is ~450-530 rad/s
# (the bench test: 449.7) and hover ~1940-2010, so 800 sits between them (as the logs' README does).
IN_FLIGHT_ROTOR_SPEED = 800.0
# Unsupported flight: a craft on the ground or in a hand reads at least ~g (9.81 m/s^2); falling
# after a throw or a catapult launch with idling rotors it reads 3.5-5 m/s^2 in the logs (idle
# thrust ~0.7 m/s^2, plus drag and the IMU's offset from the centre of mass while tumbling), and
# one rotor pulsed alone in the learning phase's excitation gives 5-15.  6 m/s^2 separates
# "not held" from "held"; the rotor-speed test covers the rest.
FREE_FALL_SPECIFIC_FORCE = 6.0  # [m/s^2]
GAP_CLOSE_S = 0.5  # [s] airborne gaps shorter than this are bridged (the excitation's pulses)
LAUNCH_SEARCH_S = 2.0  # [s] the release is looked for this long after the airborne stretch starts


def lowpass(values, sample_rate_hz: float, cutoff_hz: float = DEFAULT_CUTOFF_HZ) -> np.ndarray:
    """Zero-phase Butterworth low-pass of `values` along axis 0 (order 2, run both ways)."""
    from scipy.signal import butter, sosfiltfilt

    x = np.asarray(values, dtype=float)
    if not (math.isfinite(sample_rate_hz) and sample_rate_hz > 0):
        raise ValueError(f"sample_rate_hz must be positive, got {sample_rate_hz!r}")
    if not (math.isfinite(cutoff_hz) and 0 < cutoff_hz < sample_rate_hz / 2):
        raise ValueError(f"cutoff_hz must be in (0, {sample_rate_hz / 2:g}) Hz, got {cutoff_hz!r}")
    sos = butter(FILTER_ORDER, cutoff_hz, btype="lowpass", fs=sample_rate_hz, output="sos")
    return sosfiltfilt(sos, x, axis=0)


def derivative(values, sample_rate_hz: float) -> np.ndarray:
    """Time derivative along axis 0: central differences inside, one-sided at the ends."""
    x = np.asarray(values, dtype=float)
    if x.shape[0] < 3:
        raise ValueError("need at least 3 samples to differentiate")
    return np.gradient(x, 1.0 / sample_rate_hz, axis=0)


def _array(value, shape_tail: tuple[int, ...], name: str, n: int | None) -> np.ndarray:
    array = np.ascontiguousarray(value, dtype=float)
    if array.ndim != 1 + len(shape_tail) or array.shape[1:] != shape_tail or (n is not None and array.shape[0] != n):
        raise ValueError(f"{name} must have shape ({n if n is not None else 'n'}, {', '.join(map(str, shape_tail))}), "
                         f"got {array.shape}")
    return array


@dataclasses.dataclass(frozen=True)
class FlightSignals:
    """One flight on a uniform grid (see the module docstring for frames and units)."""

    name: str
    sample_rate_hz: float  # [Hz] of the uniform grid
    time_s: np.ndarray  # (n,) [s]
    body_rates: np.ndarray  # (n, 3) p, q, r, body FRD [rad/s]
    specific_force: np.ndarray  # (n, 3) body FRD [m/s^2], -g on z when level at rest
    motor_command: np.ndarray  # (n, 4) ESC input in [0, 1]
    rotor_speed: np.ndarray  # (n, 4) measured rotor speeds [rad/s] (raw ESC telemetry)
    attitude: np.ndarray  # (n, 4) w, x, y, z, body FRD -> NED
    rotor_speed_filtered: np.ndarray | None = None  # (n, 4) the firmware's filtered rotor speeds [rad/s]
    motor_estimates: np.ndarray | None = None  # (n, 4, 4) per rotor: a, b, w0 [rad/s], tau [s]
    effectiveness_estimates: np.ndarray | None = None  # (n, 3, 8) the firmware's G1 (4) and G2 (4) rows p, q, r
    position: np.ndarray | None = None  # (n, 3) NED [m] from motion capture, where logged
    rotor_speed_field: str = "omegaUnfiltered"  # the log field behind rotor_speed
    gyro_field: str = "gyroADC"  # the log field behind body_rates
    sensor_frame: str = "FRD"  # the frame the log wrote its gyro and accelerometer in (converted to FRD here)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.sample_rate_hz) and self.sample_rate_hz > 0):
            raise ValueError(f"sample_rate_hz must be positive, got {self.sample_rate_hz!r}")
        time = np.ascontiguousarray(self.time_s, dtype=float)
        if time.ndim != 1 or time.size < 16:
            raise ValueError(f"time_s must be 1-d with at least 16 samples, got shape {time.shape}")
        n = time.size
        object.__setattr__(self, "time_s", time)
        for name, tail in (("body_rates", (3,)), ("specific_force", (3,)), ("motor_command", (4,)),
                           ("rotor_speed", (4,)), ("attitude", (4,))):
            object.__setattr__(self, name, _array(getattr(self, name), tail, name, n))
        if self.rotor_speed_filtered is not None:
            object.__setattr__(self, "rotor_speed_filtered",
                               _array(self.rotor_speed_filtered, (4,), "rotor_speed_filtered", n))
        if self.motor_estimates is not None:
            object.__setattr__(self, "motor_estimates", _array(self.motor_estimates, (4, 4), "motor_estimates", n))
        if self.effectiveness_estimates is not None:
            object.__setattr__(self, "effectiveness_estimates",
                               _array(self.effectiveness_estimates, (3, 8), "effectiveness_estimates", n))
        if self.position is not None:
            object.__setattr__(self, "position", _array(self.position, (3,), "position", n))
        for name in ("body_rates", "specific_force", "motor_command", "rotor_speed", "attitude"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise ValueError(f"{name} must be finite")

    @property
    def n(self) -> int:
        return self.time_s.size

    @classmethod
    def from_arrays(cls, name: str, time_s, *, resample: bool = True, **signals) -> "FlightSignals":
        """Signals sampled at the (possibly jittered) times `time_s`, linearly interpolated onto a
        uniform grid at the median sampling interval when `resample` (the logs' 500 Hz has
        ~0.1 % jitter); the quaternion is renormalised after interpolation."""
        time = np.asarray(time_s, dtype=float)
        if time.ndim != 1 or time.size < 16 or not np.all(np.isfinite(time)):
            raise ValueError("time_s must be a finite 1-d array of at least 16 samples")
        if np.any(np.diff(time) <= 0):
            raise ValueError("time_s must increase strictly")
        dt = float(np.median(np.diff(time)))
        if not resample:
            return cls(name=name, sample_rate_hz=1.0 / dt, time_s=time, **signals)
        grid = time[0] + dt * np.arange(int(math.floor((time[-1] - time[0]) / dt)) + 1)
        out = {}
        for key, value in signals.items():
            if value is None or isinstance(value, str):
                out[key] = value
                continue
            array = np.asarray(value, dtype=float)
            flat = array.reshape(array.shape[0], -1)
            interpolated = np.column_stack([np.interp(grid, time, flat[:, j]) for j in range(flat.shape[1])])
            out[key] = interpolated.reshape((grid.size,) + array.shape[1:])
        if "attitude" in out:
            q = out["attitude"]
            out["attitude"] = q / np.linalg.norm(q, axis=1, keepdims=True)
        return cls(name=name, sample_rate_hz=1.0 / dt, time_s=grid, **out)

    def crop(self, mask) -> "FlightSignals":
        """The samples where boolean `mask` is true, as one contiguous block (first to last true)."""
        mask = np.asarray(mask, bool)
        if mask.shape != (self.n,) or not mask.any():
            raise ValueError("mask must be a boolean array over the samples with at least one true")
        index = np.nonzero(mask)[0]
        span = slice(index[0], index[-1] + 1)
        changes = {}
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, np.ndarray):
                changes[field.name] = value[span]
        return dataclasses.replace(self, **changes)


def in_flight_mask(signals: FlightSignals, *, margin_s: float = 0.5) -> np.ndarray:
    """Samples of the flight: the longest stretch in which the craft is airborne, less the landing.

    Airborne: the mean rotor speed above `IN_FLIGHT_ROTOR_SPEED`, or unsupported (the low-passed
    specific force below `FREE_FALL_SPECIFIC_FORCE`: thrown by hand, or falling after a catapult
    launch), with gaps shorter than `GAP_CLOSE_S` bridged (the logs' in-flight excitation pulses
    one rotor at a time while the others idle, which drops the mean speed below the threshold
    between pulses).  The stretch starts at its first unsupported sample within
    `LAUNCH_SEARCH_S` of its start (a hand or a launcher holds the craft before that), else
    `margin_s` after its start; it ends `margin_s` before its end (touch-down, ground effect).
    The mean speed, not every rotor: single rotors idle in flight.
    """
    fs = signals.sample_rate_hz
    force = np.linalg.norm(lowpass(signals.specific_force, fs, min(DEFAULT_CUTOFF_HZ, 0.4 * fs)), axis=1)
    unsupported = force < FREE_FALL_SPECIFIC_FORCE
    airborne = (signals.rotor_speed.mean(axis=1) > IN_FLIGHT_ROTOR_SPEED) | unsupported
    mask = np.zeros(signals.n, bool)
    if not airborne.any():
        return mask
    gap = int(round(GAP_CLOSE_S * fs))
    edges = np.diff(np.concatenate([[0], airborne.astype(int), [0]]))
    starts, stops = list(np.nonzero(edges == 1)[0]), list(np.nonzero(edges == -1)[0])
    merged = [[starts[0], stops[0]]]
    for a, b in zip(starts[1:], stops[1:]):
        if a - merged[-1][1] <= gap:
            merged[-1][1] = b
        else:
            merged.append([a, b])
    start, stop = max(merged, key=lambda span: span[1] - span[0])
    margin = int(round(margin_s * fs))
    search = min(stop, start + int(round(LAUNCH_SEARCH_S * fs)))
    released = np.nonzero(unsupported[start:search])[0]
    start = start + int(released[0]) if released.size else start + margin
    stop = stop - margin
    if stop > start:
        mask[start:stop] = True
    return mask
