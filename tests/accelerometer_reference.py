"""A plain-Python reference of the accelerometer kernel (`mjcsd.systems.accelerometer`), for the equality test.

Written from the firmware's description (`mjcsd.systems.indiflight.Accelerometer`), not from the
kernel: Python floats, one sample at a time, the filters as their textbook difference equations
(transposed direct form II for the mount and the anti-alias filter, direct form I for the notches,
two PT1 stages for the PT2), with the designs taken from the profile through `mjcsd.maths.filters`
(the one place the coefficient formulas live).  The same operations in the same order as IEEE
doubles give the same bits; the test says so.
"""

from __future__ import annotations

import math

import numpy as np

from mjcsd.maths import filters

G = 9.80665


def _notch(centre_hz, rate_hz, q):
    omega = 2.0 * math.pi * centre_hz / rate_hz
    sn, cs = math.sin(omega), math.cos(omega)
    alpha = sn / (2.0 * q)
    a0 = 1.0 + alpha
    return [1.0 / a0, -2.0 * cs / a0, 1.0 / a0, -2.0 * cs / a0, (1.0 - alpha) / a0]


def reference_accelerometer(profile, physics_rate_hz, specific_force, noise, motor_hz):
    """(n, 3) specific force [m/s^2], (n, 3) normals, (n, 4) motor Hz -> (read flags (n,), outputs (reads, 9))."""
    acc = profile.accelerometer
    divider = int(round(physics_rate_hz / acc.rate_hz))
    mount = None
    if profile.soft_mount is not None:
        mount = [float(v) for v in filters.soft_mount_resonance(profile.soft_mount.natural_hz,
                                                                profile.soft_mount.damping, physics_rate_hz)]
    aaf = [float(v) for v in filters.biquad_lowpass(acc.anti_alias_hz, physics_rate_hz)] if acc.anti_alias_hz else None
    sigma = acc.noise_density_g * math.sqrt(0.5 * physics_rate_hz)
    top, bottom = float(acc.max_count), float(acc.min_count)
    notch_on = acc.rpm_filter and profile.rpm_filter_harmonics > 0
    ceiling = min(profile.rpm_filter_max_hz, 0.48 * acc.rate_hz)
    k = float(filters.pt_lowpass(acc.lpf_hz, acc.rate_hz, 2)[0, 0]) if acc.lpf_hz else None

    def df2t(c, s, x):
        y = c[0] * x + s[0]
        s[0] = c[1] * x - c[3] * y + s[1]
        s[1] = c[2] * x - c[4] * y
        return y

    def settle(c, s, x):
        s[1] = (c[2] - c[4]) * x
        s[0] = (c[1] - c[3]) * x + s[1]

    mount_state = [[0.0, 0.0] for _ in range(3)]
    aaf_state = [[0.0, 0.0] for _ in range(3)]
    notch_state = [[[0.0] * 4 for _ in range(4)] for _ in range(3)]
    lpf_state = [[0.0, 0.0] for _ in range(3)]
    chip = [0.0, 0.0, 0.0]
    flags, outputs = [], []
    count = 0
    first_step, first_read = True, True
    for n in range(len(specific_force)):
        for axis in range(3):
            x = float(specific_force[n][axis]) / G
            if mount is not None:
                if first_step:
                    settle(mount, mount_state[axis], x)
                x = df2t(mount, mount_state[axis], x)
            if any(acc.offset_g):
                x = x + float(acc.offset_g[axis])
            if aaf is not None:
                if first_step:
                    settle(aaf, aaf_state[axis], x)
                x = df2t(aaf, aaf_state[axis], x + sigma * float(noise[n][axis]))
            else:
                x = x + sigma * float(noise[n][axis])
            chip[axis] = x
        first_step = False
        count += 1
        if count < divider:
            flags.append(0)
            continue
        count = 0
        flags.append(1)
        coefficients, weights = [], []
        if notch_on:
            for motor in range(4):
                centre = min(max(float(motor_hz[n][motor]), profile.rpm_filter_min_hz), ceiling)
                margin = centre - profile.rpm_filter_min_hz
                weights.append(margin / profile.rpm_filter_fade_range_hz
                               if margin < profile.rpm_filter_fade_range_hz else 1.0)
                coefficients.append(_notch(centre, acc.rate_hz, profile.rpm_filter_q))
        row = [0.0] * 9
        for axis in range(3):
            counts = float(math.floor(chip[axis] * acc.counts_per_g + 0.5))
            counts = min(max(counts, bottom), top)
            row[axis] = counts
            value = counts
            if notch_on:
                for motor in range(4):
                    c, s, w = coefficients[motor], notch_state[axis][motor], weights[motor]
                    if first_read:
                        s[:] = [value] * 4
                    y = c[0] * value + c[1] * s[0] + c[2] * s[1] - c[3] * s[2] - c[4] * s[3]
                    s[1], s[0], s[3], s[2] = s[0], value, s[2], y
                    value = w * y + (1.0 - w) * value
            row[3 + axis] = value
            whole = float(math.trunc(value))
            if k is not None:
                if first_read:
                    lpf_state[axis] = [whole, whole]
                lpf_state[axis][0] = lpf_state[axis][0] + k * (whole - lpf_state[axis][0])
                lpf_state[axis][1] = lpf_state[axis][1] + k * (lpf_state[axis][0] - lpf_state[axis][1])
                whole = lpf_state[axis][1]
            row[6 + axis] = whole
        first_read = False
        outputs.append(row)
    return np.array(flags), np.array(outputs).reshape(-1, 9)
