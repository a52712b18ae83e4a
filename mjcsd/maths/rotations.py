"""Rotations and frame flips, written once for the plants and the controllers (no MuJoCo import).

Conventions: quaternions are (w, x, y, z) with w the scalar part; a rotation matrix R maps body
coordinates to inertial ones; Euler angles are ZYX (roll, pitch, yaw) [rad], R = Rz(yaw)
Ry(pitch) Rx(roll).  The paper's frames are inertial north-east-down (NED) and body
forward-right-down (FRD); MuJoCo's are world x north, y west, z up and body x forward, y left,
z up.  Both pairs differ by the half turn about x, S = diag(1, -1, -1): a NED/FRD vector is S times
the MuJoCo one, R_ned_frd = S R_world_body S, and the quaternion S q S has y and z negated.

The functions work on Python floats (the plant and the controller call them once per step, where
numpy's per-call cost on 3- and 4-vectors exceeds the arithmetic).  The compiled flight loop
(`mjcsd.flight`) carries numba ports of the same operations in the same order; the tests compare
them to the bit, so the operations here are not to be reordered.  `quaternion_from_rotation` is
written once: the compiled INDI kernel compiles this function itself (`numba.njit` of it, in
`mjcsd.control.indi_kernel`), so this file is in the digests of the cached kernels that call it
(`mjcsd.control.indi_kernel`, "Caching").
"""

from __future__ import annotations

import math

import numpy as np

# S = diag(1, -1, -1): MuJoCo (z-up) <-> NED / FRD, for positions, velocities, forces and rates.
FLIP = np.array([1.0, -1.0, -1.0])


def flip_frame(vectors, name: str = "points") -> np.ndarray:
    """S v for vectors of shape (..., 3): MuJoCo world <-> NED (or body FLU <-> FRD); S is its
    own inverse.  Returns a new float array; `name` is used in the error message."""
    array = np.asarray(vectors, dtype=float)
    if array.ndim == 0 or array.shape[-1] != 3:
        raise ValueError(f"{name} must have a last axis of length 3, got shape {array.shape}")
    return array * FLIP


def flipped_quaternion(w: float, x: float, y: float, z: float) -> tuple[float, float, float, float]:
    """S q S, normalised: the body FRD -> NED quaternion of a MuJoCo body -> world quaternion
    (a free joint's qpos[3:7])."""
    y, z = -y, -z
    norm = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
    return w * norm, x * norm, y * norm, z * norm


def euler_from_quaternion(w: float, x: float, y: float, z: float) -> list[float]:
    """ZYX Euler angles [roll, pitch, yaw] [rad] of a unit quaternion."""
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return [roll, pitch, yaw]


def rotation_from_quaternion(w: float, x: float, y: float, z: float) -> np.ndarray:
    """The 3x3 rotation matrix of a unit quaternion."""
    return np.array([
        1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y),
        2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x),
        2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y),
    ]).reshape(3, 3)


def quaternion_from_rotation(m) -> tuple[float, float, float, float]:
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method: the largest of the
    four diagonal combinations under the square root), with w >= 0.  `m` is the matrix row-major
    as nine numbers, m[3 i + j] = R[i, j]: a flat list (fastest in Python) or a float64 array.

    Written once for Python and compiled code: the INDI kernel's `_quaternion_of_rotation` is this
    function compiled by numba (numpy-free, plain arithmetic, so the two agree to the bit)."""
    m00, m01, m02 = m[0], m[1], m[2]
    m10, m11, m12 = m[3], m[4], m[5]
    m20, m21, m22 = m[6], m[7], m[8]
    trace = m00 + m11 + m22
    if trace > 0.0:
        s = 2.0 * math.sqrt(1.0 + trace)
        w, x, y, z = 0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s
    elif m00 > m11 and m00 > m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        w, x, y, z = (m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s
    elif m11 > m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        w, x, y, z = (m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        w, x, y, z = (m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    return w, x, y, z


def euler_from_rotation(rotation: np.ndarray) -> np.ndarray:
    """ZYX Euler angles (roll, pitch, yaw) [rad] of a body -> inertial rotation matrix."""
    roll = math.atan2(rotation[2, 1], rotation[2, 2])
    pitch = -math.asin(min(1.0, max(-1.0, rotation[2, 0])))
    yaw = math.atan2(rotation[1, 0], rotation[0, 0])
    return np.array([roll, pitch, yaw])


def rotation_from_euler(euler) -> np.ndarray:
    """Body -> inertial rotation matrix of ZYX Euler angles (roll, pitch, yaw) [rad]."""
    roll, pitch, yaw = euler
    return np.array(rotation_entries(float(roll), float(pitch), float(yaw))).reshape(3, 3)


def rotation_entries(roll: float, pitch: float, yaw: float) -> list[float]:
    """`rotation_from_euler` row by row, as a list of nine Python floats."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return [  # the ZYX product Rz(yaw) Ry(pitch) Rx(roll)
        cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr,
        sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr,
        -sp, cp * sr, cp * cr,
    ]
