"""TCP poses for a pick: pre-grasp, grasp and retreat along an approach direction, and the drop pose.

The TCP's z axis is the approach direction (out of the palm, into the fruit). The thumb (finger 3) sits
on the palm's -x side, so the TCP x axis is turned as close to world "up" as the approach allows: the
thumb comes under the fruit and carries its weight, and the two track fingers close from above.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from urdf.model import TCP_OFFSET_M
from workcell.core.rotations import matrix_from_quaternion, quaternion_from_matrix
from workcell.robot.configurations import object_position_in_palm_m

WORLD_UP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class TcpPose:
    """A desired TCP pose in the world: position (m) and quaternion (x, y, z, w)."""

    position_m: np.ndarray
    quaternion_xyzw: np.ndarray

    def rotation(self) -> np.ndarray:
        return matrix_from_quaternion(self.quaternion_xyzw)


def world_from_tcp_rotation(approach_world: np.ndarray, up_hint: np.ndarray = WORLD_UP) -> np.ndarray:
    """Rotation whose z is ``approach_world`` and whose x is as close to ``up_hint`` as possible."""
    z = np.asarray(approach_world, dtype=float)
    z = z / np.linalg.norm(z)
    x = up_hint - np.dot(up_hint, z) * z
    if np.linalg.norm(x) < 1e-6:  # approaching straight up or down: any x across the approach
        x = np.array([1.0, 0.0, 0.0]) - z[0] * z
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.column_stack([x, y, z])


@dataclass(frozen=True)
class ApproachPoses:
    """The poses of one pick along one approach direction."""

    name: str
    approach_world: np.ndarray
    """Unit vector along which the hand moves into the fruit (the TCP z axis)."""
    pre_grasp: TcpPose
    grasp: TcpPose


def approach_poses(name: str, centre_world_m: np.ndarray, from_direction_world: np.ndarray,
                   standoff_m: float, grasp_depth_m: float = 0.0, roll_rad: float = 0.0) -> ApproachPoses:
    """Poses for coming at a fruit centred at ``centre_world_m`` from ``from_direction_world``.

    ``from_direction_world`` points from the fruit toward where the hand comes from (perception's
    convention); the pre-grasp TCP stands ``standoff_m`` out along it; at the grasp the TCP is at the
    fruit centre pushed ``grasp_depth_m`` further in (so the palm meets the fruit). ``roll_rad`` turns
    the hand about the approach axis from its thumb-down default.
    """
    d = np.asarray(from_direction_world, dtype=float)
    d = d / np.linalg.norm(d)
    approach = -d
    c, s = np.cos(roll_rad), np.sin(roll_rad)
    rotation = world_from_tcp_rotation(approach) @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    quat = quaternion_from_matrix(rotation)
    centre = np.asarray(centre_world_m, dtype=float)
    pre = TcpPose(centre + d * standoff_m, quat)
    grasp = TcpPose(centre + approach * grasp_depth_m, quat)
    return ApproachPoses(name, approach, pre, grasp)


DROP_PITCH_RAD = np.radians(60.0)
"""How far the approach axis points down over a bin: steep enough that the opened hand's fruit rolls
off the thumb and out, shallow enough that the wrist barely turns from the level carry."""


def drop_pose(point_world_m: np.ndarray, outward_world: np.ndarray) -> TcpPose:
    """The hand over a bin: the approach axis pointing ``outward_world`` and pitched down by
    ``DROP_PITCH_RAD``, thumb below. Opening the fingers lets the fruit roll off the thumb and drop."""
    outward = np.asarray(outward_world, dtype=float).copy()
    outward[2] = 0.0
    outward /= np.linalg.norm(outward)
    axis = np.cos(DROP_PITCH_RAD) * outward - np.sin(DROP_PITCH_RAD) * WORLD_UP
    rotation = world_from_tcp_rotation(axis)
    return TcpPose(np.asarray(point_world_m, dtype=float), quaternion_from_matrix(rotation))


def grasp_pose(configuration: int, centre_world_m: np.ndarray, diameter_m: float,
               quaternion_xyzw: np.ndarray) -> TcpPose:
    """The TCP pose that puts a round fruit where the configuration grasps it (the grasp lab's placement)."""
    rotation = matrix_from_quaternion(quaternion_xyzw)
    fruit_in_palm = object_position_in_palm_m(configuration, "sphere", (diameter_m,))
    tcp_in_palm = np.array([0.0, 0.0, TCP_OFFSET_M])  # the TCP stands in front of the palm frame
    return TcpPose(np.asarray(centre_world_m) - rotation @ (fruit_in_palm - tcp_in_palm), np.asarray(quaternion_xyzw))
