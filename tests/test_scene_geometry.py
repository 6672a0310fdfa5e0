"""Pure geometry of the orchard builder, cross-checked by brute force (no simulator)."""

from __future__ import annotations

import numpy as np
import pybullet as p

from workcell.core.rotations import matrix_from_quaternion as rotation_matrices
from workcell.world.orchard import (
    segment_point_distance,
    segments_cross_ellipsoids,
)


def test_rotation_matrices_match_pybullet():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(20, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    for quat, rot in zip(q, rotation_matrices(q), strict=True):
        np.testing.assert_allclose(rot, np.reshape(p.getMatrixFromQuaternion(quat.tolist()), (3, 3)), atol=1e-12)


def test_segment_ellipsoid_crossing_matches_dense_sampling():
    rng = np.random.default_rng(1)
    n, m = 30, 40
    centres = rng.uniform(-0.2, 0.2, size=(n, 3))
    semi = rng.uniform(0.02, 0.12, size=(n, 3))
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    a = rng.uniform(-0.5, 0.5, size=(m, 3))
    b = rng.uniform(-0.5, 0.5, size=(m, 3))
    fast = segments_cross_ellipsoids(a, b, centres, semi, q)
    rot = rotation_matrices(q)
    t = np.linspace(0.0, 1.0, 4001)
    for i in range(n):
        pts = a[:, None, :] + t[None, :, None] * (b - a)[:, None, :]  # (m, T, 3)
        local = (pts - centres[i]) @ rot[i] / semi[i]
        inside = np.any(np.einsum("mtk,mtk->mt", local, local) < 1.0, axis=1)
        # Dense sampling can only miss grazing crossings; it must never find one the exact test misses.
        assert np.all(fast[i] | ~inside)
        assert np.sum(fast[i] & ~inside) <= 1
    assert 0 < fast.sum() < fast.size  # the case mixes hits and misses


def test_segment_point_distance_matches_sampling():
    rng = np.random.default_rng(2)
    t = np.linspace(0.0, 1.0, 4001)
    a, b = rng.uniform(-1, 1, size=(2, 50, 3))
    for _ in range(20):
        point = rng.uniform(-1, 1, size=3)
        d, closest = segment_point_distance(a, b, point)
        along = np.min(np.linalg.norm(a[:, None] + t[None, :, None] * (b - a)[:, None] - point, axis=2), axis=1)
        assert np.all(d <= along + 1e-12) and np.all(along - d < 1e-3)
        np.testing.assert_allclose(np.linalg.norm(closest - point, axis=1), d, atol=1e-12)
