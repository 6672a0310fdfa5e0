"""The pybullet side of planning: a collision checker and kinematics, via an invisible planning twin.

This is the only planning module that imports pybullet. OMPL gets :meth:`CollisionChecker.is_valid`;
IK gets :meth:`CollisionChecker.local_ik` and :meth:`CollisionChecker.tcp_pose`; the robot, its hand and
the checker get a body's link tree from :func:`kinematic_tree_of`.

Why a twin. The simulated robot is loaded without pybullet's self-collision flag (its fingers must
touch the palm, fruit, each other), and teleporting it for every speculative check would disturb
the episode. So the checker loads a second copy of the same URDF on the same client, with
self-collision on (direct parents excluded), its collisions with the real robot filtered out, and parks it
far above the scene. A check moves the twin onto the robot's base, sets its arm joints, runs one
``performCollisionDetection`` and reads the twin's contacts: self-contacts minus the SRDF's
disabled pairs (and pairs rigidly fixed to each other in the hand), and contacts with obstacles.
The real robot and every other body are never touched, so the world is left exactly as found;
the twin is parked again after each check (or at the end of a :meth:`session`), and removed by
:meth:`close`. Never step physics while a session is open.

A separate planning world (``world=``, built by ``workcell.world.planning_world.PlanningWorld``) is the fast
way: a second DIRECT client with static, inflated copies of the obstacles and the twin standing on the
robot's base for good. A check there skips the simulated world's fruit-on-stem pairs, and the inflation
is a real clearance (Bullet reports penetrations only, so ``margin_m`` in the simulated world does
nothing). Body ids stay the simulated ones in this class's interface; the world maps them.

The twin is loaded with its fixed links merged into their parents (:func:`load_twin`): 18 links instead
of the URDF's 29, which makes a check cheaper (pybullet's joint reset and collision pass scale with the
links). The interface keeps the URDF's names and the simulated robot's joint indices; the TCP is a fixed
offset on the link it was merged into, and the self-collision rules are carried over pair by pair
(:func:`planning.checker_model.ignored_self_pairs`). What the checker decides with what it reads (which
contacts count, the lever-arm maths, the options for :func:`planning.plan`) is in
:mod:`planning.checker_model`, which asks no simulator.
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import os
import sys
from collections.abc import Iterable, Iterator, Sequence
from typing import Any

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation

from planning.checker_model import (
    ATTACHED_PARK_OFFSET_M,
    GROUP_ATTACHED,
    GROUP_TWIN_BASE,
    GROUP_TWIN_KEEP_OUT,
    GROUP_TWIN_LEAVES,
    GROUP_TWIN_MOVING,
    MASK_ATTACHED,
    MASK_TWIN_BASE,
    MASK_TWIN_MOVING,
    PARK_OFFSET_M,
    CheckerBase,
    Contact,
    PlanningWorldLike,
    TargetAllowance,
    axis_lever_arms,
    chain_lever_arms,
    ignored_self_pairs,
)
from planning.kinematic_tree import KinematicTree

log = logging.getLogger(__name__)


TWIN_FLAGS = p.URDF_USE_SELF_COLLISION | p.URDF_USE_SELF_COLLISION_EXCLUDE_PARENT
"""How the twin is loaded: self-collision on, a link and its direct parent never checked."""


def load_twin(client: int, urdf_path: Any, base_position_m: Sequence[float], base_orientation_xyzw: Sequence[float],
              *, merge_fixed_links: bool = True) -> int:
    """Load the robot's URDF as a planning twin (fixed base, :data:`TWIN_FLAGS`) on ``client``, its base
    link frame (the URDF's, see :func:`base_link_frame`) at the given pose.

    ``merge_fixed_links`` (the default) folds every link on a fixed joint into its parent
    (``URDF_MERGE_FIXED_LINKS``: the rack bins and the arm base into the lift carriage, the flange, palm,
    TCP, wrist camera and thumb base into the last wrist link; 29 links become 18). The collision
    geometry is the same and a check costs less (docs/planning.md). pybullet reports the merge on the
    C-level standard output, which is sent to /dev/null while loading (standard output may carry a JSON
    document).
    """
    flags = TWIN_FLAGS | (p.URDF_MERGE_FIXED_LINKS if merge_fixed_links else 0)
    with _native_stdout_discarded():
        return p.loadURDF(str(urdf_path), basePosition=[float(v) for v in base_position_m],
                          baseOrientation=[float(v) for v in base_orientation_xyzw], useFixedBase=True, flags=flags,
                          physicsClientId=client)


@contextlib.contextmanager
def _native_stdout_discarded() -> Iterator[None]:
    """Descriptor 1 to /dev/null for the block, C's stdio flushed before it comes back (the merge report may
    still sit in its buffer). The workcell's redirections live in ``workcell.core.native``; planning may not
    import the workcell, and a package of its own for these lines would be a new boundary."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None).fflush(None)
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def base_link_frame(client: int, body: int) -> tuple[Sequence[float], Sequence[float]]:
    """The world pose (position, xyzw) of a body's base *link* frame, the URDF's; pybullet's base pose
    (``getBasePositionAndOrientation``) is the base's inertial frame, which differs when the base's
    inertial origin is not at its link origin (and moves when fixed links are merged into the base)."""
    com_pos, com_orn = p.getBasePositionAndOrientation(body, physicsClientId=client)
    local_pos, local_orn = p.getDynamicsInfo(body, -1, physicsClientId=client)[3:5]
    return p.multiplyTransforms(com_pos, com_orn, *p.invertTransform(local_pos, local_orn), physicsClientId=client)


def _link_frame(client: int, body: int, link: int, compute_kinematics: bool = True) -> tuple[Sequence[float], Sequence[float]]:
    """World pose of a link's URDF frame (-1: the base's, see :func:`base_link_frame`)."""
    if link == -1:
        return base_link_frame(client, body)
    return p.getLinkState(body, link, computeForwardKinematics=compute_kinematics, physicsClientId=client)[4:6]


def kinematic_tree_of(client: int, body: int) -> KinematicTree:
    """The kinematic tree of a loaded body (names, parents, joint types), read once from pybullet: the one
    reader of a body's parent map, for the robot, its hand and the planning checker."""
    infos = [p.getJointInfo(body, j, physicsClientId=client) for j in range(p.getNumJoints(body,
                                                                                         physicsClientId=client))]
    return KinematicTree.from_joint_infos(p.getBodyInfo(body, physicsClientId=client)[0], infos)


class CollisionChecker(CheckerBase):
    """``is_valid(q)`` for the robot's arm q against itself (minus SRDF pairs) and the obstacles.

    ``obstacle_body_ids``: bodies that count (None: every body but the robot). ``disabled_pairs``:
    link-name pairs to ignore (``workcell.robot.arm.disabled_collision_pairs(srdf)``). ``allowed_body_ids``:
    bodies whose contacts never count (e.g. the fruit held in the hand). ``margin_m``: a state is
    invalid when any counted pair is closer than this; in the simulated world Bullet reports
    penetrations only, so it has no effect there. ``world``: check in that planning world instead (its
    ``clearance_m`` is the margin, and ``margin_m`` may not exceed it); all ids stay simulated ids.
    ``obstacle_slack_m`` (planning world only): obstacle contacts count only when deeper than this into
    the inflated obstacles, so valid states keep ``clearance_m - obstacle_slack_m`` from the real ones (for
    short, slow moves beside wood, such as the detaching pull); the robot's own pairs keep no slack.
    """

    def __init__(
        self,
        client: int,
        robot: Any,
        obstacle_body_ids: Iterable[int] | None,
        disabled_pairs: Iterable[frozenset[str]] = (),
        allowed_body_ids: Iterable[int] = (),
        *,
        margin_m: float = 0.0,
        target: TargetAllowance | None = None,
        world: PlanningWorldLike | None = None,
        obstacle_slack_m: float = 0.0,
    ) -> None:
        if world is not None:
            world.refresh()  # before its bodies are named: a sensed world rebuilds them here
        robot_arm_joints, tcp_link, urdf_path, robot_tree = self._init_rules(
            client, robot, obstacle_body_ids, allowed_body_ids, margin_m, target, world, obstacle_slack_m)

        frame_pos, frame_orn = base_link_frame(client, self._robot_id)
        if world is None:
            self.twin_id = load_twin(client, urdf_path, (np.array(frame_pos) + PARK_OFFSET_M).tolist(), frame_orn)
        else:
            self.twin_id = world.twin_id
        client = self.client  # from here on: the twin's client
        # pybullet places a base by its inertial frame, which merging moves: the twin's base pose that puts
        # its URDF base frame on the robot's
        local = p.getDynamicsInfo(self.twin_id, -1, physicsClientId=client)[3:5]
        base_pos, base_orn = p.multiplyTransforms(frame_pos, frame_orn, *local, physicsClientId=client)
        self._base_pos = np.array(base_pos)
        self._base_orn = tuple(base_orn)
        if world is not None:  # the world's twin stands on the robot's base for good: nothing else moves there
            p.resetBasePositionAndOrientation(self.twin_id, base_pos, base_orn, physicsClientId=client)
        twin = kinematic_tree_of(client, self.twin_id)
        n = len(twin.joint_names)
        self._map_twin(twin, robot_tree, robot_arm_joints, tcp_link)
        self._tcp_offset = self._offset_on_twin_link(tcp_link)
        self._ignored_self = self._ignored_self_pairs(disabled_pairs, robot_tree, set(robot_arm_joints))

        # pairs that never count are not computed at all (the hand's links overlap all the time)
        for pair in self._ignored_self:
            a, b = tuple(pair)
            p.setCollisionFilterPair(self.twin_id, self.twin_id, a, b, 0, physicsClientId=client)
        # the twin never collides with the real robot, never shows in a picture, and holds still
        if world is None:
            for a in range(-1, n):
                p.changeVisualShape(self.twin_id, a, rgbaColor=(0, 0, 0, 0), physicsClientId=client)
                for b in range(-1, p.getNumJoints(self._robot_id, physicsClientId=self.sim_client)):
                    p.setCollisionFilterPair(self.twin_id, self._robot_id, a, b, 0, physicsClientId=client)
        # copy every non-arm joint (the hand's preshape) from the real robot, then freeze the twin
        movable = [j for j in range(n) if twin.joint_types[j] in (p.JOINT_REVOLUTE, p.JOINT_PRISMATIC)]
        self._arm_dof_slots = [movable.index(j) for j in self._arm_joints]  # positions in IK's output
        self._hand_joints = [j for j in movable if j not in set(self._arm_joints)]
        robot_of = {t: r for r, t in self._twin_joint_of.items()}
        self._robot_hand_joints = [robot_of[j] for j in self._hand_joints]
        """The same joints as :attr:`_hand_joints`, by the simulated robot's indices."""
        self.sync_hand()
        if world is None:  # the simulated world steps between checks; the planning world never does
            p.setJointMotorControlArray(self.twin_id, movable, p.VELOCITY_CONTROL,
                                        targetVelocities=[0.0] * len(movable), forces=[1e6] * len(movable),
                                        physicsClientId=client)
        if world is not None:
            keep_out = getattr(world, "keep_out_links", frozenset())
            leaves = getattr(world, "leaves_keep_out_links", frozenset())
            for link, name in self._link_names.items():
                fixed = self.rigid_root(link) == -1
                group = GROUP_TWIN_BASE if fixed else (GROUP_TWIN_MOVING | (GROUP_TWIN_KEEP_OUT if name in keep_out else 0)
                                                       | (GROUP_TWIN_LEAVES if name in leaves else 0))
                p.setCollisionFilterGroupMask(self.twin_id, link, group, MASK_TWIN_BASE if fixed else MASK_TWIN_MOVING,
                                              physicsClientId=client)
        self._attached_id: int | None = None
        self._lever_arms: np.ndarray | None = None
        self._spheres: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._revolute = [twin.joint_types[j] == p.JOINT_REVOLUTE for j in self._arm_joints]
        self._joint_axes_array = np.array([p.getJointInfo(self.twin_id, j, physicsClientId=client)[13]
                                           for j in self._arm_joints], dtype=float)  # child frames
        self._attached_radius_m = 0.0
        self._home_q = np.array([s[0] for s in p.getJointStates(self._robot_id, list(robot_arm_joints),
                                                                physicsClientId=self.sim_client)])

    # --- set-up helpers ---------------------------------------------------------------------------------

    def _ignored_self_pairs(self, disabled_pairs: Iterable[frozenset[str]], robot_tree: KinematicTree,
                            robot_arm_joints: set[int]) -> frozenset:
        """Twin link-index pairs whose contacts never count (:func:`planning.checker_model.ignored_self_pairs`)."""
        geometry = {link for link in robot_tree.link_names
                    if p.getCollisionShapeData(self._robot_id, link, physicsClientId=self.sim_client)}
        return ignored_self_pairs(disabled_pairs, robot_tree, robot_arm_joints, geometry, self._twin_link_of,
                                  self._link_names, self._twin_tree)

    def _offset_on_twin_link(self, link_name: str) -> tuple[tuple, tuple] | None:
        """The fixed pose of URDF link ``link_name`` in the frame of the twin link that carries it
        (None: the link is a twin link itself), read off the simulated robot."""
        carrier = self._link_names[self._twin_link_of[link_name]]
        if carrier == link_name:
            return None
        index = {name: link for link, name in self._robot_tree.link_names.items()}
        inv_pos, inv_orn = p.invertTransform(*_link_frame(self.sim_client, self._robot_id, index[carrier]))
        return p.multiplyTransforms(inv_pos, inv_orn, *_link_frame(self.sim_client, self._robot_id, index[link_name]))

    def _carried_pose(self, twin_link: int, offset: tuple[tuple, tuple] | None,
                      compute_kinematics: bool) -> tuple[Sequence[float], Sequence[float]]:
        """World pose of a URDF link the twin carries on ``twin_link`` at ``offset`` (None: the link itself)
        where the twin stands now."""
        pos, orn = _link_frame(self.client, self.twin_id, twin_link, compute_kinematics)
        if offset is None:
            return pos, orn
        return p.multiplyTransforms(pos, orn, *offset, physicsClientId=self.client)

    # --- keeping the twin like the robot ------------------------------------------------------------------

    def sync_hand(self) -> None:
        """Copy the real robot's current hand joint positions (preshape, closure) into the twin.

        Call it after the hand moved, so one checker can live across a pick (approach with the hand open,
        transport with it closed) instead of being rebuilt.
        """
        if not self._hand_joints:
            return
        states = p.getJointStates(self._robot_id, self._robot_hand_joints, physicsClientId=self.sim_client)
        p.resetJointStatesMultiDof(self.twin_id, self._hand_joints, [[s[0]] for s in states],
                                   physicsClientId=self.client)

    def set_hand_q(self, joint_q: dict[int, float]) -> None:
        """Put the twin's hand joints (robot joint index -> position) where the real hand is not yet:
        to check a motion with the shape the hand will have then (e.g. an approach after a preshape)."""
        hand = set(self._robot_hand_joints)
        joints = [j for j in joint_q if j in hand]
        if joints:
            p.resetJointStatesMultiDof(self.twin_id, [self._twin_joint_of[j] for j in joints],
                                       [[float(joint_q[j])] for j in joints], physicsClientId=self.client)

    def attach_sphere(self, radius_m: float, tcp_offset_m: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
        """Carry a sphere (the fruit held in the hand) at ``tcp_offset_m`` in the TCP frame in every check.

        Its contacts with obstacles count like the robot's; contacts with the hand and the robot do not.
        The real fruit body should be in ``allowed_body_ids``. Replaces a previously attached sphere.
        """
        if not (np.isfinite(radius_m) and radius_m > 0):
            raise ValueError(f"radius_m must be positive, got {radius_m!r}")
        self.detach()
        # Bullet skips static-static pairs, so the sphere has a (tiny) mass; a fixed constraint holds it at
        # its parking place while the simulation steps between checks.
        shape = p.createCollisionShape(p.GEOM_SPHERE, radius=float(radius_m), physicsClientId=self.client)
        park = (self._base_pos + ATTACHED_PARK_OFFSET_M).tolist()
        self._attached_id = p.createMultiBody(0.01, shape, basePosition=park, physicsClientId=self.client)
        self._attached_radius_m = float(radius_m)
        self._attached_offset = np.asarray(tcp_offset_m, dtype=float)
        if self.world is not None:  # meets the obstacles only
            p.setCollisionFilterGroupMask(self._attached_id, -1, GROUP_ATTACHED, MASK_ATTACHED,
                                          physicsClientId=self.client)
        else:  # in the simulated world: held still between checks, invisible, not the robot's
            p.createConstraint(self._attached_id, -1, -1, -1, p.JOINT_FIXED, (0, 0, 0), (0, 0, 0), park,
                               physicsClientId=self.client)
            p.changeVisualShape(self._attached_id, -1, rgbaColor=(0, 0, 0, 0), physicsClientId=self.client)
            for link in range(-1, p.getNumJoints(self._robot_id, physicsClientId=self.sim_client)):
                p.setCollisionFilterPair(self._attached_id, self._robot_id, -1, link, 0, physicsClientId=self.client)
        for link in self._hand_links:
            p.setCollisionFilterPair(self._attached_id, self.twin_id, -1, link, 0, physicsClientId=self.client)

    def detach(self) -> None:
        """Stop carrying the attached sphere (no-op when none)."""
        if self._attached_id is not None and p.isConnected(physicsClientId=self.client):
            p.removeBody(self._attached_id, physicsClientId=self.client)
        self._attached_id = None

    def _tcp(self, compute_kinematics: bool = False) -> tuple[Sequence[float], Sequence[float]]:
        """The twin's TCP pose in the world (position, xyzw) where it stands now: the pose of the link that
        carries the TCP, times the TCP's fixed offset on it. ``compute_kinematics``: run the forward
        kinematics first (needed after :meth:`set_twin_q` alone; a check's joint reset has run them)."""
        return self._carried_pose(self._tcp_link, self._tcp_offset, compute_kinematics)

    def _place_attached(self) -> None:
        pos, orn = self._tcp(compute_kinematics=True)
        world, _ = p.multiplyTransforms(pos, orn, self._attached_offset.tolist(), (0, 0, 0, 1),
                                        physicsClientId=self.client)
        p.resetBasePositionAndOrientation(self._attached_id, world, (0, 0, 0, 1), physicsClientId=self.client)

    # --- the twin's pose ---------------------------------------------------------------------------------

    def _place(self, active: bool) -> None:
        if self.world is not None:
            return  # alone in its world: the twin never needs to be parked
        self._twin_at = None
        pos = self._base_pos if active else self._base_pos + PARK_OFFSET_M
        p.resetBasePositionAndOrientation(self.twin_id, pos.tolist(), self._base_orn, physicsClientId=self.client)
        if self._attached_id is not None and not active:
            p.resetBasePositionAndOrientation(self._attached_id, (self._base_pos + ATTACHED_PARK_OFFSET_M).tolist(),
                                              (0, 0, 0, 1), physicsClientId=self.client)

    @contextlib.contextmanager
    def session(self) -> Iterator[CollisionChecker]:
        """Keep the twin in place for many checks (a planning call); park it afterwards. No physics inside.

        With a planning world, the world is made active for the session (its contact range set)."""
        if self._session_depth == 0:
            self._place(True)
        self._session_depth += 1
        active = self.world.active() if self.world is not None and hasattr(self.world, "active") \
            else contextlib.nullcontext()
        try:
            with active:
                yield self
        finally:
            self._session_depth -= 1
            if self._session_depth == 0:
                self._place(False)

    def set_twin_q(self, q: Sequence[float]) -> None:
        self._twin_at = None
        p.resetJointStatesMultiDof(self.twin_id, self._arm_joints, np.asarray(q, dtype=float).reshape(-1, 1).tolist(),
                                   physicsClientId=self.client)

    # --- the check ---------------------------------------------------------------------------------------

    def contacts(self, q: Sequence[float], margin_m: float | None = None) -> list[tuple[str, str | int]]:
        """The counted contacts at ``q`` as (twin link name, other link name or body id): for diagnostics."""
        margin = self.margin_m if margin_m is None else margin_m
        with self.session():
            self.set_twin_q(q)
            p.performCollisionDetection(physicsClientId=self.client)
            found = [Contact(raw) for raw in p.getContactPoints(bodyA=self.twin_id, physicsClientId=self.client)]
        out = []
        for c in found:
            if self._counted(c, margin):
                other = (self._link_names[c.link_b] if c.body_b == self.twin_id
                         else self._sim_body_of.get(c.body_b, c.body_b))
                out.append((self._link_names[c.link_a], other))
        return out

    def _check_placed(self, values: list[float], margin_m: float) -> bool:
        client = self.client
        p.resetJointStatesMultiDof(self.twin_id, self._arm_joints, [[v] for v in values], physicsClientId=client)
        self._twin_at = values  # the TCP of this state can be read later without placing the twin again
        if self._attached_id is not None:
            self._place_attached()
        p.performCollisionDetection(physicsClientId=client)
        for r in p.getContactPoints(bodyA=self.twin_id, physicsClientId=client):
            if r[8] < margin_m and self._counted(Contact(r), margin_m):
                return False
        if self._attached_id is not None:
            for r in p.getContactPoints(bodyA=self._attached_id, physicsClientId=client):
                if r[8] < margin_m and self._counted_attached(int(r[2]), r[8]):
                    return False
        return True

    # --- kinematics on the twin (no effect on the real robot) ----------------------------------------

    def tcp_pose(self, q: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
        """World TCP position (m) and quaternion (xyzw) at arm configuration ``q``."""
        with self.session():
            self.set_twin_q(q)
            pos, orn = self._tcp(compute_kinematics=True)
        return np.array(pos), np.array(orn)

    def link_pose(self, link_name: str, q: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
        """World pose (position m, xyzw) of the URDF link ``link_name`` at arm configuration ``q``, whether
        the twin carries it as a link of its own or merged into another."""
        offset = self._offset_on_twin_link(link_name)
        with self.session():
            self.set_twin_q(q)
            pos, orn = self._carried_pose(self._twin_link_of[link_name], offset, compute_kinematics=True)
        return np.array(pos), np.array(orn)

    def local_ik(self, target_position_m: np.ndarray, target_quat_xyzw: np.ndarray,
                 seed_q: np.ndarray) -> np.ndarray:
        """pybullet's damped-least-squares IK on the twin, started from ``seed_q`` (arm joints only move)."""
        with self.session():
            self.set_twin_q(seed_q)
            pos, orn = [float(v) for v in target_position_m], [float(v) for v in target_quat_xyzw]
            if self._tcp_offset is not None:  # IK for the link carrying the TCP: the target times the inverse offset
                pos, orn = p.multiplyTransforms(pos, orn, *p.invertTransform(*self._tcp_offset),
                                                physicsClientId=self.client)
            full = p.calculateInverseKinematics(
                self.twin_id, self._tcp_link, pos, orn, maxNumIterations=200, residualThreshold=1e-6,
                physicsClientId=self.client,
            )
        return np.clip(np.array([full[k] for k in self._arm_dof_slots]), self.lower, self.upper)

    def link_spheres(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per link with collision geometry: (link index, bounding-sphere centre in the link frame, radius)."""
        if self._spheres is None:
            links, centres, radii = [], [], []
            with self.session():
                self.set_twin_q(np.clip(np.zeros(self._dof), self.lower, self.upper))
                for link in self._link_names:
                    if link == -1 or self.rigid_root(link) == -1:
                        continue  # fixed to the base: never moves
                    lo, hi = p.getAABB(self.twin_id, link, physicsClientId=self.client)
                    if not np.all(np.isfinite(lo)) or np.allclose(lo, hi):
                        continue
                    state = p.getLinkState(self.twin_id, link, computeForwardKinematics=True,
                                           physicsClientId=self.client)
                    centre_world = (np.array(lo) + np.array(hi)) / 2
                    inv_pos, inv_orn = p.invertTransform(state[4], state[5], physicsClientId=self.client)
                    local = p.multiplyTransforms(inv_pos, inv_orn, centre_world.tolist(), (0, 0, 0, 1),
                                                 physicsClientId=self.client)[0]
                    links.append(link)
                    centres.append(local)
                    radii.append(float(np.linalg.norm(np.subtract(hi, lo)) / 2))  # the AABB's half-diagonal
            self._spheres = (np.array(links, dtype=int), np.array(centres, dtype=float), np.array(radii))
            self._downstream = [np.array([i for i, link in enumerate(links) if link in self._downstream_links[j]],
                                         dtype=int) for j in self._arm_joints]
        return self._spheres

    def lever_arms_at(self, q: Sequence[float]) -> np.ndarray:
        """Per arm joint, the farthest any moving robot point is from that joint's *axis* at configuration q.

        Tighter than :meth:`lever_arms_m` (a bound over all configurations, measured from the joint's
        origin): at q, joint ``j`` turning by ``dq`` moves no point farther than ``lever_arms_at(q)[j] *
        |dq|``. Points are bounded by each link's bounding sphere (its AABB's half-diagonal at the zero
        posture, which holds at every posture). Prismatic joints get 1. The motion validator of
        :func:`planning.plan` turns this into a provable travel bound over a motion (``lever_arms_at_m``).
        """
        links, centres, radii = self.link_spheres()
        values = np.asarray(q, dtype=float)
        with self.session():
            self.set_twin_q(values)
            states = p.getLinkStates(self.twin_id, self._arm_joints + links.tolist(), computeForwardKinematics=True,
                                     physicsClientId=self.client)
        pos = np.array([s[4] for s in states])
        quat = np.array([s[5] for s in states])
        joint_pos, link_pos = pos[: self._dof], pos[self._dof:]
        world_centres = link_pos + Rotation.from_quat(quat[self._dof:]).apply(centres)
        axes = Rotation.from_quat(quat[: self._dof]).apply(self._joint_axes_array)
        held_centre = None
        if self._attached_id is not None:  # the held fruit moves with the hand: its points count too
            tcp = self._tcp()
            held_centre = np.array(p.multiplyTransforms(tcp[0], tcp[1], self._attached_offset.tolist(), (0, 0, 0, 1),
                                                        physicsClientId=self.client)[0])
        return axis_lever_arms(joint_pos, axes, self._revolute, world_centres, radii, self._downstream,
                               held_centre, self._attached_radius_m)

    def _lever_arms_here(self) -> np.ndarray:
        self.set_twin_q(np.clip(np.zeros(self._dof), self.lower, self.upper))
        n = p.getNumJoints(self.twin_id, physicsClientId=self.client)
        states = [p.getLinkState(self.twin_id, j, computeForwardKinematics=True, physicsClientId=self.client)
                  for j in range(n)]
        origin = {j: np.array(states[j][4]) for j in range(n)}

        def reach_about(link: int, point: np.ndarray) -> float:
            """The farthest any collision shape of ``link`` reaches from ``point`` (bounding spheres)."""
            com_pos, com_orn = states[link][0], states[link][1]
            far = 0.0
            for shape in p.getCollisionShapeData(self.twin_id, link, physicsClientId=self.client):
                dims = np.asarray(shape[3], dtype=float)
                centre = np.array(p.multiplyTransforms(com_pos, com_orn, shape[5], shape[6],
                                                       physicsClientId=self.client)[0])
                if shape[2] == p.GEOM_BOX:
                    r = float(np.linalg.norm(dims / 2))
                elif shape[2] == p.GEOM_CYLINDER:  # dims: length, radius
                    r = float(np.hypot(dims[1], dims[0] / 2))
                elif shape[2] == p.GEOM_CAPSULE:
                    r = float(dims[0] / 2 + dims[1])
                elif shape[2] == p.GEOM_SPHERE:
                    r = float(dims[0])
                else:  # meshes: their extent is not in the shape data; take the link's AABB
                    lo, hi = p.getAABB(self.twin_id, link, physicsClientId=self.client)
                    centre, r = (np.array(lo) + np.array(hi)) / 2, float(np.linalg.norm(np.subtract(hi, lo)) / 2)
                far = max(far, float(np.linalg.norm(centre - point)) + r)
            return far

        prismatic = [p.getJointInfo(self.twin_id, joint, physicsClientId=self.client)[2] == p.JOINT_PRISMATIC
                     for joint in self._arm_joints]
        return chain_lever_arms(self._arm_joints, prismatic, self._twin_tree, origin, reach_about)

    # --- lifetime ----------------------------------------------------------------------------------------

    def close(self) -> None:
        """Remove the twin (and an attached sphere) from the world; a planning world keeps its shared twin."""
        self.detach()
        if self.world is None and self.twin_id is not None and p.isConnected(physicsClientId=self.client):
            p.removeBody(self.twin_id, physicsClientId=self.client)
        self.twin_id = None

    def __enter__(self) -> CollisionChecker:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
