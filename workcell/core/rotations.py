"""Rotations for the workcell, on ``scipy.spatial.transform.Rotation``: the one place they are computed.

Conventions are pybullet's: quaternions are (x, y, z, w), matrices rotate column vectors (``R @ v``,
body to world). Every function takes one rotation or a batch (leading dimensions), so a tree's leaves or a
scene's segments turn in one numpy call. pybullet is not used as a maths library here: its client-bound
``getMatrixFromQuaternion`` and friends do one rotation a call.

Bits. Rotations feed the physics (the wood's capsules, the fruit's yaw, the robot's base, IK targets), and
physics is chaotic: a last-bit change in a pose moves an episode's contact forces and times (not, on the
two episodes checked, any fruit's outcome). :func:`quaternion_about_z` is pybullet's
``getQuaternionFromEuler((0, 0, yaw))`` bit for bit (scipy, then normalised as Bullet normalises); the
matrix and quaternion conversions are within ~1e-15 of the code they replaced but not bit for bit
(scipy normalises its input and uses other, equally exact, formulas). The checks are recorded in the
commit that introduced this module.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

_Z = np.array([0.0, 0.0, 1.0])


def matrix_from_quaternion(quaternion_xyzw: Sequence[float] | np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of quaternions (..., 4), x y z w (normalised first)."""
    q = np.asarray(quaternion_xyzw, dtype=float)
    return Rotation.from_quat(q.reshape(-1, 4)).as_matrix().reshape(*q.shape[:-1], 3, 3)


def quaternion_from_matrix(matrix: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4), x y z w, of rotation matrices (..., 3, 3).

    The sign is the one Shepperd's method gives (the code this replaces): w > 0 when the trace is positive,
    else the component of the largest diagonal element positive. A quaternion and its negative are the
    same rotation, but the sign reaches IK targets and JSON documents, so it is kept as it was.
    """
    m = np.asarray(matrix, dtype=float)
    flat = m.reshape(-1, 3, 3)
    q = Rotation.from_matrix(flat).as_quat()
    diag = np.einsum("nii->ni", flat)
    trace = diag.sum(axis=1)
    largest = np.where((diag[:, 0] > diag[:, 1]) & (diag[:, 0] > diag[:, 2]), 0,
                       np.where(diag[:, 1] > diag[:, 2], 1, 2))
    positive = np.where(trace > 0, 3, largest)
    q *= np.where(q[np.arange(len(q)), positive] < 0, -1.0, 1.0)[:, None]
    return q.reshape(*m.shape[:-2], 4)


def quaternion_about_z(angle_rad: float) -> tuple[float, float, float, float]:
    """The quaternion (x, y, z, w) of a turn by ``angle_rad`` about z: pybullet's
    ``getQuaternionFromEuler((0, 0, angle_rad))`` bit for bit (Bullet normalises what it computes)."""
    half = 0.5 * float(angle_rad)
    s, c = math.sin(half), math.cos(half)
    norm = math.sqrt(s * s + c * c)  # Bullet's arithmetic (a BLAS norm or scipy's rounds 1 ulp apart)
    return (0.0, 0.0, s / norm, c / norm)


def quaternions_z_to(directions: np.ndarray) -> np.ndarray:
    """Quaternions (..., 4), x y z w, of the shortest turn of +z onto each of ``directions`` (..., 3)
    (capsules lie along their local z). Straight down: the half turn about x."""
    d = np.asarray(directions, dtype=float)
    flat = d.reshape(-1, 3)
    unit = flat / np.linalg.norm(flat, axis=1, keepdims=True)
    axis = np.cross(_Z, unit)
    s = np.linalg.norm(axis, axis=1)
    angle = np.arctan2(s, unit[:, 2])
    along = s < 1e-9
    axis[along] = (1.0, 0.0, 0.0)  # along z: no turn, or the half turn about x
    angle[along] = np.where(unit[along, 2] > 0, 0.0, np.pi)
    rotvec = axis / np.where(along, 1.0, s)[:, None] * angle[:, None]
    q = Rotation.from_rotvec(rotvec).as_quat()
    q[along & (unit[:, 2] <= 0)] = (1.0, 0.0, 0.0, 0.0)  # exactly, not cos(pi / 2) ~ 6e-17
    return q.reshape(*d.shape[:-1], 4)
