"""The bidirectional-DShot ESC telemetry's number format: a rotor speed as the ESC reports it.

The ESC times one electrical revolution and sends the period in microseconds as a 9-bit mantissa
and a 3-bit exponent (period = mantissa << exponent); `esc_reported_speeds` applies that encoding
(and the timing jitter given as unit normal draws) to true speeds.  It is *the* implementation of
`mjcsd.parameters.quadrotor.EscTelemetry.reported_speeds` (the method calls it) and of the
compiled flight loops' telemetry, so the Python plant and the kernels cannot drift apart.  A plain
loop, compiled by numba where numba is present (`mjcsd.maths._jit`).
"""

from __future__ import annotations

import math

import numpy as np

from mjcsd.maths._jit import njit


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



def reported_speeds(speeds, unit_noise, pole_pairs: int, jitter_us: float, quantise: bool) -> np.ndarray:
    """`esc_reported_speeds` on array-likes; returns a new float64 array."""
    speeds = np.ascontiguousarray(speeds, dtype=np.float64).ravel()
    unit_noise = np.ascontiguousarray(unit_noise, dtype=np.float64).ravel()
    if unit_noise.shape != speeds.shape:
        raise ValueError(f"need one noise draw per speed, got {unit_noise.size} for {speeds.size}")
    out = np.empty_like(speeds)
    esc_reported_speeds(speeds, unit_noise, 2.0 * math.pi * 1e6 / pole_pairs, float(jitter_us), bool(quantise), out)
    return out
