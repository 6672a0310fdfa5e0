"""The simulator-free half of the planning checker: constants, records, rules and the lever-arm maths.

:mod:`planning.pybullet_checker` builds the twin and reads pybullet; what it decides with what it reads
is here: the collision groups of a planning world, the target allowance, which contacts count
(:class:`CheckerBase`), the self pairs the rules ignore (:func:`ignored_self_pairs`), the lever arms
about the joint axes (:func:`axis_lever_arms`) and the options for :func:`planning.plan`.
No pybullet here (the architecture test holds it to ``planning/pybullet_checker.py``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from planning.kinematic_tree import KinematicTree

PARK_OFFSET_M = np.array([0.0, 0.0, 500.0])
"""Where the twin waits between checks, relative to the robot's base: far outside every camera."""

ATTACHED_PARK_OFFSET_M = PARK_OFFSET_M + np.array([0.0, 0.0, 10.0])
"""Where an attached sphere waits: clear of the parked twin."""

DEFAULT_MOTION_STEP_M = 0.01
"""Robot-point travel between checked states when planning (see :meth:`CollisionChecker.plan_options`)."""

MAX_MOTION_STEP_M = 0.02
"""The coarsest motion step a planning world's clearance may buy: the robot's own thinnest parts (16 mm
fingers, 8 mm rack-bin walls) are not inflated, so self-collision needs steps below their combined 24 mm."""


GROUP_OBSTACLE = 1 << 3
"""Collision filter groups in a planning world (explicit, so nothing depends on pybullet's defaults):
static obstacles meet only the twin's moving links and the carried sphere; links fixed to the base (which
cannot move, so their contacts with obstacles say nothing about q) meet only the moving links."""
GROUP_TWIN_MOVING = 1 << 4
GROUP_TWIN_BASE = 1 << 5
GROUP_ATTACHED = 1 << 6
GROUP_KEEP_OUT = 1 << 7
"""Obstacles for some of the twin's links only (the planning world's ``keep_out_links``, which also carry
GROUP_TWIN_KEEP_OUT): a sensed world's space no camera saw, which the hand may enter and the arm behind it
may not. pybullet pairs two bodies when either one's group is in the other's mask, so these masks meet
nothing but that second group."""
GROUP_TWIN_KEEP_OUT = 1 << 8
MASK_KEEP_OUT = GROUP_TWIN_KEEP_OUT
GROUP_LEAVES_KEEP_OUT = 1 << 9
"""The same for a second set of links (``leaves_keep_out_links``, carrying GROUP_TWIN_LEAVES): a sensed
world's leaves, which may hide the wood they grow on, kept from the arm's long links."""
GROUP_TWIN_LEAVES = 1 << 10
MASK_LEAVES_KEEP_OUT = GROUP_TWIN_LEAVES
KEEP_OUT_MASKS = {GROUP_KEEP_OUT: MASK_KEEP_OUT, GROUP_LEAVES_KEEP_OUT: MASK_LEAVES_KEEP_OUT}
"""The mask of each keep-out group's bodies."""
MASK_OBSTACLE = GROUP_TWIN_MOVING | GROUP_ATTACHED | 1  # 1: pybullet's default group (rays)
MASK_TWIN_MOVING = GROUP_OBSTACLE | GROUP_TWIN_MOVING | GROUP_TWIN_BASE
MASK_TWIN_BASE = GROUP_TWIN_MOVING
MASK_ATTACHED = GROUP_OBSTACLE


class PlanningWorldLike(Protocol):
    """What :class:`CollisionChecker` needs of a separate planning world (``workcell.world.planning_world``)."""

    client: int
    twin_id: int
    clearance_m: float
    sim_body_of: dict[int, int]
    keep_out_links: frozenset[str]
    """Twin links that also meet the world's GROUP_KEEP_OUT bodies (empty: none are)."""
    leaves_keep_out_links: frozenset[str]
    """Twin links that also meet the world's GROUP_LEAVES_KEEP_OUT bodies (empty: none are)."""

    def refresh(self) -> None: ...


@dataclass(frozen=True)
class TargetAllowance:
    """Contacts with ``body_id`` are allowed while the TCP is within ``radius_m`` of ``position_m``.

    This is how the target fruit is allowed in the last centimetres of the approach only.
    """

    body_id: int
    position_m: tuple[float, float, float]
    radius_m: float


class Contact:
    """One reported twin contact, as a named record (``pybullet.getContactPoints`` fields used here)."""

    __slots__ = ("body_b", "distance_m", "link_a", "link_b")

    def __init__(self, raw: Sequence[Any]) -> None:
        self.body_b = int(raw[2])
        self.link_a = int(raw[3])
        self.link_b = int(raw[4])
        self.distance_m = float(raw[8])


def robot_parts(robot: Any) -> tuple[int, int, Sequence[int], str, Any, KinematicTree]:
    """(client, body_id, arm joint indices, tcp link name, urdf path, kinematic tree) from a
    ``workcell.robot.arm.Robot``."""
    return (robot.client, robot.body_id, tuple(robot.arm_joint_indices), robot.spec.tcp_link, robot.spec.urdf_path,
            robot.tree)



def ignored_self_pairs(disabled_pairs: Iterable[frozenset[str]], robot_tree: KinematicTree,
                       robot_arm_joints: set[int], geometry: set[int], twin_link_of: dict[str, int],
                       twin_links: Iterable[int], twin_tree: KinematicTree) -> frozenset:
    """Twin link-index pairs whose contacts never count.

    The rules are the URDF's, link by link: a pair of URDF links is ignored when the SRDF disables it,
    when no arm joint lies between them (the hand's links, rigid to each other at any preshape), or when
    one is the other's parent. A twin link carries one or more URDF links (``twin_link_of``: URDF link
    name -> the twin link carrying it; ``geometry``: the URDF links with collision shapes), so a twin pair
    is ignored when every pair of URDF links with collision geometry it carries is ignored,
    and always when the two twin links are parent and child (pybullet excludes those itself). Such a
    pair can carry URDF pairs that were checked (the base against the rack bins, over the lift; the
    bins against the shoulder, over the pan): ``tests/test_planning_pybullet.py`` checks that those
    never touch over the joint between them.
    """
    disabled = {frozenset(pair) for pair in disabled_pairs}
    names = robot_tree.link_names

    def ignored_in_urdf(a: int, b: int) -> bool:
        return (frozenset((names[a], names[b])) in disabled
                or robot_tree.root(a, robot_arm_joints) == robot_tree.root(b, robot_arm_joints)
                or robot_tree.parents.get(a) == b or robot_tree.parents.get(b) == a)

    carried: dict[int, list[int]] = {}
    for link, name in names.items():
        if link in geometry:
            carried.setdefault(twin_link_of[name], []).append(link)
    ignored = set()
    links = list(twin_links)
    for i, a in enumerate(links):
        for b in links[i + 1:]:
            if (twin_tree.parents.get(a) == b or twin_tree.parents.get(b) == a
                    or all(ignored_in_urdf(x, y) for x in carried.get(a, ()) for y in carried.get(b, ()))):
                ignored.add(frozenset((a, b)))
    return frozenset(ignored)


def axis_lever_arms(joint_pos: np.ndarray, axes: np.ndarray, revolute: Sequence[bool], centres: np.ndarray,
                     radii: np.ndarray, downstream: Sequence[np.ndarray], held_centre: np.ndarray | None,
                     held_radius_m: float) -> np.ndarray:
    """Per arm joint, the farthest the spheres it moves reach from its axis (world frame, one configuration).

    ``joint_pos`` / ``axes``: each arm joint's origin and axis; ``centres`` / ``radii``: the moving links'
    bounding spheres, ``downstream[k]`` the rows joint ``k`` moves; ``held_centre``: a held sphere every
    joint moves (None: none). Prismatic joints get 1; no arm is below 1e-6.
    """
    dof = len(revolute)
    arms = np.ones(dof)
    for k in range(dof):
        if not revolute[k]:
            continue
        axis = axes[k]
        centres_k, radii_k = centres[downstream[k]], radii[downstream[k]]
        if held_centre is not None:
            centres_k = np.vstack([centres_k, held_centre])
            radii_k = np.append(radii_k, held_radius_m)
        rel = centres_k - joint_pos[k]
        along = rel @ axis
        dist = np.sqrt(np.maximum(np.einsum("ij,ij->i", rel, rel) - along * along, 0.0))
        arms[k] = float(np.max(dist + radii_k)) if len(dist) else 1e-6
    return np.maximum(arms, 1e-6)


def chain_lever_arms(arm_joints: Sequence[int], prismatic: Sequence[bool], tree: KinematicTree,
                     origin: dict[int, np.ndarray], reach_about: Callable[[int, np.ndarray], float]) -> np.ndarray:
    """Per arm joint, the hops along the arm joints' origins (``origin``: link index -> world position, every
    link of ``tree``) down to each link it moves, plus how far that link reaches from the last of them
    (``reach_about(link, point)``); maximised over the links. Prismatic joints get 1."""
    arm_set = set(arm_joints)
    arms = np.zeros(len(arm_joints))
    for k, joint in enumerate(arm_joints):
        if prismatic[k]:
            arms[k] = 1.0
            continue
        best = 0.0
        for link in range(len(origin)):
            path = tree.path_to_base(link)
            if joint not in path:
                continue  # not downstream of this joint
            chain = [joint, *reversed([at for at in path[:path.index(joint)] if at in arm_set])]
            length = sum(float(np.linalg.norm(origin[c1] - origin[c0])) for c0, c1 in zip(chain[:-1], chain[1:],
                                                                                           strict=True))
            best = max(best, length + reach_about(link, origin[chain[-1]]))
        arms[k] = best
    return arms


class CheckerBase:
    """The part of :class:`planning.pybullet_checker.CollisionChecker` that asks no simulator.

    Its checks (the arguments, the limits, which contacts count), the lever-arm bound over all
    configurations and what it hands :func:`planning.plan`. The twin's side comes from the subclass:
    ``session()``, ``_check_placed(values, margin_m)``, ``_tcp()``, ``tcp_pose(q)``, ``lever_arms_at(q)``,
    ``_lever_arms_here()`` and the twin's ids and maps (``twin_id``, ``_attached_id``, ``_twin_tree``,
    ``_arm_joints``, ``_ignored_self``, ``_lever_arms``).
    """

    def _init_rules(self, client: int, robot: Any, obstacle_body_ids: Iterable[int] | None,
                    allowed_body_ids: Iterable[int], margin_m: float, target: TargetAllowance | None,
                    world: PlanningWorldLike | None,
                    obstacle_slack_m: float) -> tuple[Sequence[int], str, Any, KinematicTree]:
        """Check the arguments and keep what the rules need; the robot's (arm joints, TCP link, URDF path,
        kinematic tree) for the twin."""
        rclient, self._robot_id, robot_arm_joints, tcp_link, urdf_path, robot_tree = robot_parts(robot)
        if rclient != client:
            raise ValueError("the robot lives on another pybullet client")
        if not margin_m >= 0.0:
            raise ValueError(f"margin_m must be >= 0, got {margin_m!r}")
        self.world = world
        self.sim_client = client
        """The simulated world's client (the real robot is read there, never written)."""
        self.client = client if world is None else world.client
        """The client the twin lives on: the simulated world's, or the planning world's."""
        self.clearance_m = 0.0 if world is None else float(world.clearance_m)
        """Guaranteed distance of valid states from the obstacles (the planning world's inflation)."""
        if world is not None and margin_m > self.clearance_m + 1e-12:
            raise ValueError(f"margin_m {margin_m} exceeds the planning world's clearance {self.clearance_m}: "
                             "build the world with a larger clearance_m")
        if not 0.0 <= obstacle_slack_m <= self.clearance_m:
            raise ValueError(f"obstacle_slack_m must be within [0, the planning world's clearance "
                             f"{self.clearance_m}], got {obstacle_slack_m!r}")
        self.obstacle_slack_m = float(obstacle_slack_m)
        # in a planning world the margin is in the geometry (inflated obstacles), contacts are penetrations
        self.margin_m = float(margin_m) if world is None else 0.0
        self._sim_body_of: dict[int, int] = {} if world is None else dict(world.sim_body_of)
        self._dof = len(robot_arm_joints)
        self.lower = np.array(robot.arm_lower, dtype=float)
        self.upper = np.array(robot.arm_upper, dtype=float)
        self._lower_list = (self.lower - 1e-9).tolist()
        self._upper_list = (self.upper + 1e-9).tolist()
        self._twin_at: list[float] | None = None
        self.obstacle_body_ids = None if obstacle_body_ids is None else frozenset(int(b) for b in obstacle_body_ids)
        self.allowed_body_ids = frozenset(int(b) for b in allowed_body_ids)
        self.target = target
        self.checks = 0
        self._session_depth = 0
        return robot_arm_joints, tcp_link, urdf_path, robot_tree

    def _map_twin(self, twin: KinematicTree, robot_tree: KinematicTree, robot_arm_joints: Sequence[int],
                  tcp_link: str) -> None:
        """Name the twin's links and joints by the URDF's and the simulated robot's (they differ once fixed
        links are merged), and keep which links move with which arm joint."""
        self._link_names = dict(twin.link_names)
        self._link_index = {name: idx for idx, name in self._link_names.items()}
        twin_joint = {name: j for j, name in twin.joint_names.items()}
        # the twin's joints by the simulated robot's indices (they differ once fixed links are merged)
        self._twin_joint_of = {j: twin_joint[name] for j, name in robot_tree.joint_names.items() if name in twin_joint}
        self._arm_joints = [self._twin_joint_of[j] for j in robot_arm_joints]
        # every URDF link -> the twin link that carries it: itself, or the one it was merged into
        self._twin_link_of = {name: self._link_index[robot_tree.carrier(link, set(self._link_index))]
                              for link, name in robot_tree.link_names.items()}
        self.merged_links = {self._link_names[t]: tuple(name for name, into in self._twin_link_of.items() if into == t)
                             for t in self._link_names}
        """Twin link name -> the URDF links it carries (itself first)."""
        self._tcp_link = self._twin_link_of[tcp_link]
        self._robot_tree = robot_tree
        self._twin_tree = twin
        self._hand_links = frozenset(link for link in self._link_names if self.rigid_root(link) == self._arm_joints[-1])
        spheres_links = [link for link in self._link_names if link != -1 and self.rigid_root(link) != -1]
        self._downstream_links = {j: [link for link in spheres_links if self._twin_tree.descends_from(link, j)]
                                  for j in self._arm_joints}

    @property
    def link_names(self) -> dict[int, str]:
        """The twin's link index -> name (fixed links merged into their parents: see ``merged_links``)."""
        return dict(self._link_names)

    @property
    def ignored_self_pairs(self) -> frozenset[frozenset[int]]:
        """Pairs of twin links never checked against each other (adjacent, or disabled by the SRDF)."""
        return frozenset(self._ignored_self)

    @property
    def twin_tree(self) -> KinematicTree:
        """The twin's kinematic tree."""
        return self._twin_tree

    @property
    def hand_joint_pairs(self) -> list[tuple[int, int]]:
        """(simulated robot's joint, twin's joint) of every hand joint the checker copies."""
        return list(zip(self._robot_hand_joints, self._hand_joints, strict=True))

    def rigid_root(self, link: int) -> int:
        """The nearest arm joint at or above ``link`` (-1: the base): links with the same root never move apart."""
        return self._twin_tree.root(link, set(self._arm_joints))

    # --- the check ---------------------------------------------------------------------------------------

    def _counted(self, c: Contact, margin_m: float) -> bool:
        if c.distance_m >= margin_m:
            return False
        if c.body_b == self.twin_id:
            return frozenset((c.link_a, c.link_b)) not in self._ignored_self
        if c.body_b == self._attached_id:
            return False  # the held fruit against the robot carrying it
        if c.distance_m >= -self.obstacle_slack_m:
            return False
        body = self._sim_body_of.get(c.body_b, c.body_b) if self.world is not None else c.body_b
        if (self.world is None and body == self._robot_id) or body in self.allowed_body_ids:
            return False
        if self.obstacle_body_ids is not None and body not in self.obstacle_body_ids:
            return False
        if self.target is not None and body == self.target.body_id:
            tcp = np.array(self._tcp()[0])
            return bool(np.linalg.norm(tcp - np.asarray(self.target.position_m)) > self.target.radius_m)
        return True

    def _counted_attached(self, body_b: int, distance_m: float) -> bool:
        if body_b == self.twin_id or distance_m >= -self.obstacle_slack_m:
            return False
        if self.world is not None:
            body_b = self._sim_body_of.get(body_b, body_b)
        elif body_b == self._robot_id:
            return False
        if body_b in self.allowed_body_ids:
            return False
        return self.obstacle_body_ids is None or body_b in self.obstacle_body_ids

    def is_valid(self, q: Sequence[float]) -> bool:
        """True when arm configuration ``q`` is within limits and free of counted contacts (with margin)."""
        return self._check(q, self.margin_m)

    def is_valid_exact(self, q: Sequence[float]) -> bool:
        """As :meth:`is_valid` without the safety margin (for re-checking a finished path).

        In a planning world the margin is the inflated geometry itself, so this is :meth:`is_valid`
        (conservative: a state valid here is at least ``clearance_m`` from the real obstacles).
        """
        return self._check(q, 0.0)

    def _check(self, q: Sequence[float], margin_m: float) -> bool:
        # The hot path of planning (~0.1-0.2 ms, thousands per plan): plain Python on 7 floats is faster
        # than numpy here. NaN fails both comparisons, so non-finite values are rejected too.
        values = q.tolist() if isinstance(q, np.ndarray) else [float(v) for v in q]
        if len(values) != self._dof or isinstance(values[0], list):
            return False
        for v, lo, hi in zip(values, self._lower_list, self._upper_list, strict=True):
            if not lo <= v <= hi:
                return False
        self.checks += 1
        if self.world is not None or self._session_depth > 0:  # the twin is in place (always, in a world)
            return self._check_placed(values, margin_m)
        with self.session():
            ok = self._check_placed(values, margin_m)
        self._twin_at = None  # parked again
        return ok

    # --- what planning is handed ----------------------------------------------------------------------

    def lever_arms_m(self) -> np.ndarray:
        """Per arm joint, an upper bound of the distance from its axis to any point of the links it moves.

        Between two arm joints the links are rigid, so the distance from one arm joint's origin to the next
        is a constant; a point of link ``l`` is at most (the sum of those constant hops from joint ``j``
        down to ``l``'s nearest arm joint) + (the radius of ``l``'s collision geometry about that joint)
        from joint ``j``, in every configuration. Maximised over the downstream links (the hand at its
        current shape). Prismatic joints get 1 (they move every downstream point by their own travel).
        """
        with self.session():
            return self._lever_arms_here()

    def tcp_position_m(self, q: Sequence[float]) -> np.ndarray:
        """World TCP position (m) at arm configuration ``q`` (for the fine path re-check).

        The re-check asks for the TCP of the state it has just checked: the twin still stands there (see
        :meth:`_check`), so only the forward kinematics of the TCP link is read.
        """
        q = np.asarray(q, dtype=float)
        if self._twin_at is not None and q.tolist() == self._twin_at:  # the twin still stands at q
            return np.array(self._tcp(compute_kinematics=True)[0])
        return self.tcp_pose(q)[0]

    def default_motion_step_m(self) -> float:
        """The motion step that is safe with this checker's geometry.

        Without clearance: 1 cm of robot-point travel, less than the thinnest wood (the 12 mm spurs), so
        no link steps across a branch (it may graze one between checked states). With a planning world's
        clearance ``c``: ``max(1 cm, 2 c)`` capped at :data:`MAX_MOTION_STEP_M`: every robot point between
        two checked states is within ``c`` of one of them, so it stays clear of the real obstacles.
        """
        return float(min(MAX_MOTION_STEP_M, max(DEFAULT_MOTION_STEP_M, 2.0 * self.clearance_m)))

    def plan_options(self, motion_step_m: float | None = None, window_rad: float | None = math.pi,
                     verify_tcp_step_m: float = 0.005, state_lever_arms: bool = False) -> dict[str, Any]:
        """Keyword arguments for :func:`planning.plan` that fit this checker.

        ``plan(start, goal, checker.is_valid, checker.lower, checker.upper, **checker.plan_options())``
        plans in the lever-arm metric, checks motions so no robot point moves more than ``motion_step_m``
        between checked states (default :meth:`default_motion_step_m`), and re-checks the result (without
        margin; in a planning world, against the inflated geometry) so the TCP moves at most
        ``verify_tcp_step_m`` between checked states. ``state_lever_arms`` adds :meth:`lever_arms_at` (the
        tighter, state-dependent travel bound): it saves checks but costs more CPU than they do (one
        forward-kinematics pass per tree state; docs/planning.md), so it is off.
        """
        if motion_step_m is None:
            motion_step_m = self.default_motion_step_m()
        if self._lever_arms is None:
            self._lever_arms = self.lever_arms_m()
        options = {"lever_arms_m": self._lever_arms, "motion_step_m": motion_step_m, "window_rad": window_rad,
                   "verify_is_valid": self.is_valid_exact, "tcp_position_m": self.tcp_position_m,
                   "verify_tcp_step_m": verify_tcp_step_m}
        if state_lever_arms:
            options["lever_arms_at_m"] = self.lever_arms_at
        return options
