"""The robot: lift + UR5e-class arm + three-finger hand, loaded from the committed URDF on one client.

``RobotSpec`` is data (files, names, keyframes); ``Robot`` wraps one loaded body: joints and links are
looked up by name, every pybullet call carries the explicit client, and the hand's finger joints are
handed to a :class:`workcell.robot.hand.Hand`.
"""

from __future__ import annotations

import logging
import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import NamedTuple

import numpy as np
import pybullet as p

import urdf
from planning.kinematic_tree import KinematicTree
from planning.pybullet_checker import kinematic_tree_of
from urdf.model import arm_base_from_flange_dh, base_link_from_arm_base
from workcell.core.rotations import matrix_from_quaternion, quaternion_about_z
from workcell.robot.hand import Hand

log = logging.getLogger(__name__)

ARM_JOINT_NAMES: tuple[str, ...] = (
    "lift_joint",
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)

# Keyframes (arm q: lift m, then six joint angles rad), found by a grid search for compact poses with
# 1 cm clearance between every pair the SRDF does not exclude. "rest": lift down, arm folded, the hand
# 0.46 m ahead of the mast at 0.79 m pointing forward. "ready": the hand horizontal, pointing forward
# (+x) at 1.69 m. In both the thumb (finger 3) is below the palm centre, so fruit rests on it.
_KEYFRAMES: dict[str, tuple[float, ...]] = {
    "rest": (0.0, 0.0, -0.31, -2.48, 2.48, math.pi / 2, math.pi / 2),
    "ready": (0.6, 0.0, -0.9, -1.4, 2.3, math.pi / 2, math.pi / 2),
}


class JointInfo(NamedTuple):
    """``pybullet.getJointInfo`` as a named record."""

    jointIndex: int
    jointName: bytes
    jointType: int
    qIndex: int
    uIndex: int
    flags: int
    jointDamping: float
    jointFriction: float
    jointLowerLimit: float
    jointUpperLimit: float
    jointMaxForce: float
    jointMaxVelocity: float
    linkName: bytes
    jointAxis: tuple[float, float, float]
    parentFramePos: tuple[float, float, float]
    parentFrameOrn: tuple[float, float, float, float]
    parentIndex: int


class Pose(NamedTuple):
    """A world-frame pose: position (m) and quaternion (x, y, z, w)."""

    position_m: np.ndarray
    quaternion_xyzw: np.ndarray


@dataclass(frozen=True)
class RobotSpec:
    """What a robot is, as data: its description files, the names code looks up, and keyframes."""

    urdf_path: Path
    """The URDF (resolved from the ``urdf`` package, never the working directory)."""
    srdf_path: Path
    """The SRDF beside it: the self-collision pairs to ignore."""
    arm_joint_names: tuple[str, ...] = ARM_JOINT_NAMES
    """The seven joints of the "arm q": the lift, then the UR5e joints base to wrist."""
    tcp_link: str = "tcp"
    """The grasp centre in front of the palm; its z axis is the approach direction."""
    flange_link: str = "flange"
    """UR tool0."""
    wrist_camera_link: str = "wrist_camera_optical"
    """Camera frame on the hand, OpenCV optical convention (z forward, x right, y down)."""
    keyframes: Mapping[str, tuple[float, ...]] = field(default_factory=lambda: MappingProxyType(_KEYFRAMES))
    """Named arm configurations; at least "rest" (hand tucked)."""

    @classmethod
    def default(cls) -> RobotSpec:
        return cls(urdf_path=urdf.urdf_path(), srdf_path=urdf.srdf_path())


def disabled_collision_pairs(srdf_path: str | Path) -> frozenset[frozenset[str]]:
    """The link-name pairs whose collisions the SRDF says to ignore."""
    root = ET.parse(srdf_path).getroot()
    return frozenset(
        frozenset((e.attrib["link1"], e.attrib["link2"])) for e in root.iter("disable_collisions")
    )


class Robot:
    """One loaded robot body (fixed base) on an explicit pybullet client."""

    def __init__(
        self,
        client: int,
        base_position_m: Sequence[float] = (0.0, 0.0, 0.0),
        base_yaw_rad: float = 0.0,
        spec: RobotSpec | None = None,
    ) -> None:
        self.client = client
        self._movable: list[int] | None = None
        self._arm_slots: list[int] = []
        self.spec = spec if spec is not None else RobotSpec.default()
        self.base_position_m = np.asarray(base_position_m, dtype=float)
        self.base_yaw_rad = float(base_yaw_rad)
        self.body_id = p.loadURDF(
            str(self.spec.urdf_path),
            basePosition=self.base_position_m.tolist(),
            baseOrientation=quaternion_about_z(self.base_yaw_rad),
            useFixedBase=True,
            flags=p.URDF_USE_INERTIA_FROM_FILE,
            physicsClientId=client,
        )
        self.joint_infos: tuple[JointInfo, ...] = tuple(
            JointInfo(*p.getJointInfo(self.body_id, j, physicsClientId=client))
            for j in range(p.getNumJoints(self.body_id, physicsClientId=client))
        )
        self.tree: KinematicTree = kinematic_tree_of(client, self.body_id)
        """The body's link tree (names, parents, joint types), shared with the hand and the planning checker."""
        self._joint_index = {name: j for j, name in self.tree.joint_names.items()}
        self._link_index = {name: link for link, name in self.tree.link_names.items() if link != -1}
        self._link_index[self.tree.link_names[-1]] = -1

        self.arm_joint_indices: tuple[int, ...] = tuple(self.joint_index(n) for n in self.spec.arm_joint_names)
        arm = [self.joint_infos[j] for j in self.arm_joint_indices]
        self.arm_lower = np.array([i.jointLowerLimit for i in arm])
        self.arm_upper = np.array([i.jointUpperLimit for i in arm])
        self.arm_velocity_limit = np.array([i.jointMaxVelocity for i in arm])
        self.arm_effort_limit = np.array([i.jointMaxForce for i in arm])
        self.hand = Hand(client, self.body_id, self._joint_index, self.tree)
        self.set_arm_q(self.spec.keyframes["rest"])
        self.command_arm_q(self.spec.keyframes["rest"])

    # --- names ------------------------------------------------------------------------------------------

    def joint_index(self, name: str) -> int:
        try:
            return self._joint_index[name]
        except KeyError:
            raise KeyError(f"robot has no joint {name!r}") from None

    def link_index(self, name: str) -> int:
        try:
            return self._link_index[name]
        except KeyError:
            raise KeyError(f"robot has no link {name!r}") from None

    @property
    def joint_index_by_name(self) -> Mapping[str, int]:
        return MappingProxyType(self._joint_index)

    def links_fixed_to_base(self) -> tuple[int, ...]:
        """Link indices rigidly attached to the fixed base (the base, -1, first): they never move."""
        return self.tree.links_fixed_to_base()

    # --- the arm ----------------------------------------------------------------------------------------

    def _check_q(self, q: Sequence[float]) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape != (len(self.arm_joint_indices),) or not np.all(np.isfinite(q)):
            raise ValueError(f"arm q must be {len(self.arm_joint_indices)} finite values, got {q!r}")
        return q

    def set_arm_q(self, q: Sequence[float]) -> None:
        """Teleport the arm (resetJointState, zero velocity): for planning and IK checks, not motion."""
        for j, value in zip(self.arm_joint_indices, self._check_q(q), strict=True):
            p.resetJointState(self.body_id, j, float(value), 0.0, physicsClientId=self.client)

    def arm_q(self) -> np.ndarray:
        states = p.getJointStates(self.body_id, self.arm_joint_indices, physicsClientId=self.client)
        return np.array([s[0] for s in states])

    def arm_qd(self) -> np.ndarray:
        states = p.getJointStates(self.body_id, self.arm_joint_indices, physicsClientId=self.client)
        return np.array([s[1] for s in states])

    def torque_reading(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The joint encoders and motor torques: (q, qd) of every movable joint (the model's order) and the
        arm joints' measured torques (N m; N for the lift), as a servo drive reports them from its current."""
        if self._movable is None:
            self._movable = [j for j in range(p.getNumJoints(self.body_id, physicsClientId=self.client))
                             if p.getJointInfo(self.body_id, j, physicsClientId=self.client)[2] != p.JOINT_FIXED]
            self._arm_slots = [self._movable.index(j) for j in self.arm_joint_indices]
        states = p.getJointStates(self.body_id, self._movable, physicsClientId=self.client)
        return (np.array([s[0] for s in states]), np.array([s[1] for s in states]),
                np.array([states[k][3] for k in self._arm_slots]))

    def model_torques(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """The arm joints' torques the robot's own model (its URDF: no payload) needs for that motion."""
        tau = p.calculateInverseDynamics(self.body_id, q.tolist(), qd.tolist(), qdd.tolist(), physicsClientId=self.client)
        return np.asarray(tau)[self._arm_slots]

    def command_arm_q(self, q: Sequence[float], max_velocity: float | Sequence[float] | None = None) -> None:
        """Position control toward ``q`` with the published torque limits (and velocity limits)."""
        q = np.clip(self._check_q(q), self.arm_lower, self.arm_upper)
        limit = self.arm_velocity_limit if max_velocity is None else np.minimum(
            self.arm_velocity_limit, np.broadcast_to(np.asarray(max_velocity, dtype=float), q.shape))
        for j, target, force, vmax in zip(self.arm_joint_indices, q, self.arm_effort_limit, limit, strict=True):
            p.setJointMotorControl2(
                self.body_id, j, p.POSITION_CONTROL, targetPosition=float(target), force=float(force),
                maxVelocity=float(vmax), physicsClientId=self.client,
            )

    # --- frames -----------------------------------------------------------------------------------------

    def link_pose(self, name: str) -> Pose:
        """World pose of a link frame (the URDF link frame, not its centre of mass)."""
        index = self.link_index(name)
        if index == -1:  # getBasePositionAndOrientation reports the inertial frame; the base is fixed
            pos = self.base_position_m
            orn = quaternion_about_z(self.base_yaw_rad)
        else:
            state = p.getLinkState(self.body_id, index, computeForwardKinematics=True, physicsClientId=self.client)
            pos, orn = state[4], state[5]
        return Pose(np.array(pos), np.array(orn))

    def tcp_pose(self) -> Pose:
        return self.link_pose(self.spec.tcp_link)

    def world_from_link(self, name: str) -> np.ndarray:
        pose = self.link_pose(name)
        out = np.eye(4)
        out[:3, :3] = matrix_from_quaternion(pose.quaternion_xyzw)
        out[:3, 3] = pose.position_m
        return out

    def world_from_base(self) -> np.ndarray:
        """The fixed base's link frame (``base_link``) in the world."""
        out = np.eye(4)
        c, s = math.cos(self.base_yaw_rad), math.sin(self.base_yaw_rad)
        out[:2, :2] = [[c, -s], [s, c]]
        out[:3, 3] = self.base_position_m
        return out

    @staticmethod
    def dh_fk(q: Sequence[float]) -> np.ndarray:
        """``base_link_from_flange`` from the published UR5e DH model (and the lift), for the FK check."""
        q = np.asarray(q, dtype=float)
        return base_link_from_arm_base(float(q[0])) @ arm_base_from_flange_dh(q[1:])
