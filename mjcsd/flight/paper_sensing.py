"""Kernels of the paper chain's sensing: ESC rotor-speed telemetry and the attitude conversions.

Plain loops on float64 arrays, compiled by numba (`mjcsd.flight._jit.njit`; plain Python without
it).  `esc_reported_speeds` is *the* implementation of
`mjcsd.parameters.quadrotor.EscTelemetry.reported_speeds` (the method calls it), so the
Python plant and the compiled flight loop cannot drift apart.  The attitude helpers are the
plant's float formulas (`mjcsd.systems.quadrotor`), operation for operation, so that the compiled
loop's measurement equals the plant's to the bit.
"""

from __future__ import annotations

import math

import numpy as np

from mjcsd.flight._jit import njit


@njit
def esc_reported_speeds(speeds, unit_noise, scale, jitter_us, quantise, out):
    """Rotor speeds [rad/s] as a bidirectional-DShot ESC reports them, written into `out`.

    `speeds` true speeds [rad/s]; `unit_noise` one standard-normal draw per speed (the period's
    timing jitter, times `jitter_us` [us]); `scale` = 2 pi 1e6 / pole pairs (speed [rad/s] times
    electrical period [us]); `quantise` (bool) applies the protocol's 9-bit mantissa / 3-bit
    exponent encoding of the period (Betaflight's: the smallest exponent, at most 7, with
    period <= 511 << exponent; the mantissa rounded half to even, at most 511).  A stopped rotor
    (speed <= 0) reports 0; NaN and inf are passed on.  See `EscTelemetry` for the model.
    """
    for i in range(speeds.shape[0]):
        speed = speeds[i]
        if not (0.0 < speed < math.inf):  # stopped (reports 0), or NaN / inf (passed on)
            out[i] = 0.0 if -math.inf < speed <= 0.0 else speed
            continue
        period = scale / speed + jitter_us * unit_noise[i]  # [us] per electrical turn
        if period < 1.0:
            period = 1.0
        if quantise:
            step = 1.0  # 1 << exponent
            largest = 511.0  # 511 << exponent
            while period > largest and step < 128.0:
                step += step
                largest += largest
            mantissa = round(period / step)  # half to even, as Python's round
            if mantissa > 511:
                mantissa = 511
            period = mantissa * step
        out[i] = scale / period


@njit
def ned_quaternion(qpos, out):
    """Unit quaternion (w, x, y, z) body FRD -> NED from MuJoCo's free-joint qpos (S q S: y, z flip)."""
    w, x, y, z = qpos[3], qpos[4], -qpos[5], -qpos[6]
    norm = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
    out[0] = w * norm
    out[1] = x * norm
    out[2] = y * norm
    out[3] = z * norm


@njit
def euler_from_quaternion(q, out):
    """ZYX Euler angles (roll, pitch, yaw) [rad] of a unit quaternion (w, x, y, z)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    out[0] = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    out[1] = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    out[2] = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


@njit
def rotation_from_euler(roll, pitch, yaw, out, offset):
    """Body -> inertial rotation Rz(yaw) Ry(pitch) Rx(roll), row-major into out[offset:offset + 9]."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    out[offset + 0] = cy * cp
    out[offset + 1] = cy * sp * sr - sy * cr
    out[offset + 2] = cy * sp * cr + sy * sr
    out[offset + 3] = sy * cp
    out[offset + 4] = sy * sp * sr + cy * cr
    out[offset + 5] = sy * sp * cr - cy * sr
    out[offset + 6] = -sp
    out[offset + 7] = cp * sr
    out[offset + 8] = cp * cr


def reported_speeds(speeds, unit_noise, pole_pairs: int, jitter_us: float, quantise: bool) -> np.ndarray:
    """`esc_reported_speeds` on array-likes; returns a new float64 array."""
    speeds = np.ascontiguousarray(speeds, dtype=np.float64).ravel()
    unit_noise = np.ascontiguousarray(unit_noise, dtype=np.float64).ravel()
    if unit_noise.shape != speeds.shape:
        raise ValueError(f"need one noise draw per speed, got {unit_noise.size} for {speeds.size}")
    out = np.empty_like(speeds)
    esc_reported_speeds(speeds, unit_noise, 2.0 * math.pi * 1e6 / pole_pairs, float(jitter_us), bool(quantise), out)
    return out
