"""workcell.core.rotations against pybullet's own maths and the conventions the workcell relies on."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation

from workcell.core.rotations import (
    matrix_from_quaternion,
    quaternion_about_z,
    quaternion_from_matrix,
    quaternions_z_to,
)


def test_quaternion_about_z_is_pybullets_bit_for_bit():
    """The robot's base and the fruit's yaw go to the physics: not a last bit may move."""
    for yaw in np.random.default_rng(0).uniform(-2 * math.pi, 2 * math.pi, 2000).tolist() + [0.0, math.pi, -math.pi]:
        assert quaternion_about_z(yaw) == tuple(p.getQuaternionFromEuler((0.0, 0.0, yaw))), yaw


def test_matrix_from_quaternion_is_batched_and_matches_pybullet():
    q = Rotation.random(50, random_state=1).as_quat()
    batch = matrix_from_quaternion(q)
    assert batch.shape == (50, 3, 3)
    for quat, rot in zip(q, batch, strict=True):
        np.testing.assert_allclose(rot, np.reshape(p.getMatrixFromQuaternion(quat.tolist()), (3, 3)), atol=1e-14)
        np.testing.assert_array_equal(matrix_from_quaternion(quat), rot)


def test_quaternion_from_matrix_round_trip_and_sign():
    """The sign is Shepperd's: w > 0 when the trace is positive, else the largest diagonal's component."""
    rots = Rotation.random(500, random_state=2).as_matrix()
    q = quaternion_from_matrix(rots)
    np.testing.assert_allclose(matrix_from_quaternion(q), rots, atol=1e-14)
    for m, quat in zip(rots, q, strict=True):
        d = np.diag(m)
        k = 3 if d.sum() > 0 else (0 if d[0] > d[1] and d[0] > d[2] else (1 if d[1] > d[2] else 2))
        assert quat[k] > 0


def test_quaternions_z_to_turn_z_onto_the_direction():
    rng = np.random.default_rng(3)
    d = np.vstack([rng.normal(size=(200, 3)), [[0, 0, 2.0], [0, 0, -0.5]]])
    q = quaternions_z_to(d)
    z = matrix_from_quaternion(q)[:, :, 2]
    np.testing.assert_allclose(z, d / np.linalg.norm(d, axis=1, keepdims=True), atol=1e-14)
    assert tuple(q[-2]) == (0.0, 0.0, 0.0, 1.0) and tuple(q[-1]) == (1.0, 0.0, 0.0, 0.0)
