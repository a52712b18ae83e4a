"""`mjcsd.maths.rotations` against scipy's rotations, and the plant and controller using it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mjcsd.maths import rotations

S = np.diag([1.0, -1.0, -1.0])


def _random_quaternions(count: int, seed: int) -> np.ndarray:
    q = np.random.default_rng(seed).normal(size=(count, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _scipy(q) -> Rotation:  # scipy's quaternions are scalar-last
    return Rotation.from_quat([q[1], q[2], q[3], q[0]])


def test_quaternion_to_matrix_and_euler_match_scipy():
    for q in _random_quaternions(200, 0):
        expected = _scipy(q).as_matrix()
        np.testing.assert_allclose(rotations.rotation_from_quaternion(*q), expected, atol=1e-14)
        yaw, pitch, roll = _scipy(q).as_euler("ZYX")
        np.testing.assert_allclose(rotations.euler_from_quaternion(*q), [roll, pitch, yaw], atol=1e-12)
        np.testing.assert_allclose(rotations.euler_from_rotation(expected), [roll, pitch, yaw], atol=1e-12)


def test_euler_to_matrix_matches_scipy_and_the_entries_are_its_rows():
    rng = np.random.default_rng(1)
    for roll, pitch, yaw in zip(rng.uniform(-math.pi, math.pi, 100), rng.uniform(-1.5, 1.5, 100),
                                rng.uniform(-math.pi, math.pi, 100)):
        expected = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()
        matrix = rotations.rotation_from_euler([roll, pitch, yaw])
        np.testing.assert_allclose(matrix, expected, atol=1e-14)
        assert rotations.rotation_entries(roll, pitch, yaw) == matrix.ravel().tolist()


def test_matrix_to_quaternion_recovers_the_quaternion_on_every_branch():
    # Half turns about each axis and random rotations: every branch of Shepperd's method.
    quaternions = list(_random_quaternions(200, 2)) + [np.array(v) for v in
                                                       ([0.0, 1, 0, 0], [0.0, 0, 1, 0], [0.0, 0, 0, 1])]
    for q in quaternions:
        q = q if q[0] >= 0 else -q
        w, x, y, z = rotations.quaternion_from_rotation(rotations.rotation_from_quaternion(*q).ravel().tolist())
        assert w >= 0.0
        np.testing.assert_allclose([w, x, y, z], q, atol=1e-12)


def test_the_frame_flip_is_s_on_vectors_and_s_q_s_on_quaternions():
    points = np.random.default_rng(3).normal(size=(5, 3))
    np.testing.assert_array_equal(rotations.flip_frame(points), points @ S)
    np.testing.assert_array_equal(rotations.flip_frame(rotations.flip_frame(points)), points)
    with pytest.raises(ValueError, match="last axis of length 3"):
        rotations.flip_frame([1.0, 2.0])
    for q in _random_quaternions(50, 4):
        flipped = rotations.flipped_quaternion(*(2.0 * q))  # normalised on the way
        np.testing.assert_allclose(rotations.rotation_from_quaternion(*flipped),
                                   S @ _scipy(q).as_matrix() @ S, atol=1e-14)


def test_plant_and_controller_use_the_one_implementation():
    from mjcsd.control import indi
    from mjcsd.systems import quadrotor

    assert indi.quaternion_from_rotation is rotations.quaternion_from_rotation
    assert quadrotor.euler_from_rotation is rotations.euler_from_rotation
    assert quadrotor.rotation_from_euler is rotations.rotation_from_euler
    assert quadrotor._FLIP is rotations.FLIP
    for name in ("_quaternion_of_rotation", "_ned_quaternion", "_euler_from_quaternion", "_rotation_entries"):
        assert not hasattr(indi, name) and not hasattr(quadrotor, name)


def test_the_compiled_shepperd_is_the_reference_compiled_and_agrees_to_the_bit():
    """`indi_kernel._quaternion_of_rotation` is the Python reference `rotations.quaternion_from_rotation`
    compiled by numba (one text).  Every branch of Shepperd's method (trace > 0 and each largest
    diagonal) gives the same bits, on a flat list (Python) and on a float64 array (compiled)."""
    from mjcsd.control import indi_kernel

    assert indi_kernel._quaternion_of_rotation.py_func is rotations.quaternion_from_rotation
    quaternions = list(_random_quaternions(400, 9))
    quaternions += [np.array([0.0, 1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0, 0.0]), np.array([0.0, 0.0, 0.0, 1.0]),
                    np.array([0.1, 0.9, 0.3, 0.2]), np.array([0.1, 0.2, 0.9, 0.3]), np.array([0.1, 0.3, 0.2, 0.9])]
    branches = set()
    for q in quaternions:
        matrix = rotations.rotation_from_quaternion(*(q / np.linalg.norm(q)))
        reference = rotations.quaternion_from_rotation(matrix.ravel().tolist())
        compiled = indi_kernel._quaternion_of_rotation(np.ascontiguousarray(matrix).ravel())
        assert tuple(compiled) == reference
        assert rotations.quaternion_from_rotation(matrix.ravel()) == reference  # (an array in Python too)
        diagonal = np.diag(matrix)
        branches.add("trace" if diagonal.sum() > 0 else int(np.argmax(diagonal)))
    assert branches == {"trace", 0, 1, 2}
