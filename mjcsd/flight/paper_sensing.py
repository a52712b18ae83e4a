"""Kernels of the paper chain's sensing: the attitude conversions (and, re-exported from
`mjcsd.maths.dshot`, the ESC rotor-speed telemetry's encoding).

Plain loops on float64 arrays, compiled by numba (`mjcsd.flight._jit.njit`; plain Python without
it).  The attitude helpers are the plant's float formulas (`mjcsd.systems.quadrotor`), operation for operation, so that the compiled
loop's measurement equals the plant's to the bit.
"""

from __future__ import annotations

import math

from mjcsd.flight._jit import njit
# The ESC telemetry encoding lives with the number formats (`mjcsd.maths.dshot`); re-exported for
# the flight kernels.
from mjcsd.maths.dshot import esc_reported_speeds, reported_speeds  # noqa: F401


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
