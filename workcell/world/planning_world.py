"""The planning world: a second DIRECT pybullet client holding only what collision checking needs.

Why. A collision check in the simulated world pays for Bullet's pass over *everything* in it (fruit
hanging on stems against the trees, ~0.15 ms a check), and contacts there are penetrations only, so a
"margin" has no effect. This world holds static copies of the obstacles and nothing else moves in it
but the planning twin of the robot, so a check only costs the twin's own pairs, and the obstacles can
be *inflated* by ``clearance_m``: a state that is valid here keeps every robot point at least
``clearance_m`` from the real wood, fruit, ground and bins, which makes a coarser motion step safe
(no robot point moves more than ``2 * clearance_m`` between checked states, see
:meth:`planning.pybullet_checker.CollisionChecker.plan_options`).

What is copied (world frame, from the scene's numbers, never from the bodies' shape data, which
``getCollisionShapeData`` truncates at 16 children of a compound):

- the wood: every trunk/branch/spur segment (``tree.geometry.arrays()``) as a capsule, radius +
  clearance, in compound bodies of at most :data:`MAX_COMPOUND_CHILDREN` nearby capsules (Bullet keeps
  only 16 children of a compound; fewer bodies make each check cheaper: pybullet's pass touches every
  body);
- leaf clusters, when the scenario makes them collide: the same boxes as the scene (0.8 of the
  ellipsoid's semi-axes) + clearance;
- the ground plane, raised by the clearance; ground bins as boxes (their outer AABB) + clearance;
- every fruit still on its stem as a sphere (bounding radius + clearance) at its *current* position
  (:meth:`PlanningWorld.refresh`: fruit sway and get picked). Fruit off their stems (held, in a bin,
  dropped) are parked far below the ground; the held one is the checker's attached sphere.

Rack bins are robot links and come with the twin. The simulated world is never touched.

One world per episode; checkers on it are used one at a time (they share the twin). Build it with
:meth:`PlanningWorld.from_scene`, pass it as ``CollisionChecker(..., world=world)``, close it at the end.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Mapping
from typing import Any

import numpy as np
import pybullet as p

from planning.checker_model import GROUP_OBSTACLE, MASK_OBSTACLE
from planning.pybullet_checker import base_link_frame, load_twin
from workcell.core.rotations import quaternions_z_to
from workcell.world.orchard import LEAVES_PER_BODY, MAX_COMPOUND_CHILDREN, spatial_groups

log = logging.getLogger(__name__)

DEFAULT_CLEARANCE_M = 0.01
"""Obstacle inflation: planned states keep robot points this far from obstacles (the 1 cm margin)."""

BULLET_CONTACT_BREAKING_THRESHOLD_M = 0.02
"""Bullet's default contact breaking threshold (``gContactBreakingThreshold``): what the simulation runs at."""

DEFAULT_DISTANCE_RANGE_M = BULLET_CONTACT_BREAKING_THRESHOLD_M
"""The contact breaking threshold while checks run: Bullet pads every bounding box by it and reports pairs
closer than it. The checker counts penetrations only (the clearance is in the inflated geometry), so a
larger range only costs (more broadphase pairs, more near points, the same verdicts) and 0 loses
penetrations. The simulation's own value is both safe and cheap, and leaves the process global alone."""

PARKED_FRUIT_M = (0.0, 0.0, -50.0)
"""Where a fruit sphere waits while its fruit is off the stem: far below the (raised) ground."""

LEAF_BOX_FRACTION = 0.8
"""Colliding leaf clusters are boxes of this fraction of their semi-axes (as ``orchard.create_leaf_bodies``)."""


class PlanningWorld:
    """Static, inflated copies of a scene's obstacles and a planning twin, on their own DIRECT client.

    ``sim_body_of`` maps every body of this world (its ids) to the simulated body it copies, so a
    checker can keep speaking in the simulated world's body ids (obstacles, allowed, target).
    """

    keep_out_links: frozenset[str] = frozenset()
    """Twin links that also meet this world's keep-out bodies (none in a copy of the truth)."""
    leaves_keep_out_links: frozenset[str] = frozenset()
    """Twin links that also meet this world's leaf keep-out bodies (none in a copy of the truth)."""

    def __init__(self, client: int, robot: Any, twin_id: int, clearance_m: float, sim_body_of: Mapping[int, int],
                 fruit_spheres: Mapping[int, tuple[int, Any]]) -> None:
        self.client = client
        self.robot = robot
        self.twin_id = twin_id
        self.clearance_m = float(clearance_m)
        self.sim_body_of = dict(sim_body_of)
        self._fruit_spheres = dict(fruit_spheres)  # world sphere id -> (sim body id, Fruit)
        self.refreshes = 0
        self.distance_range_m = DEFAULT_DISTANCE_RANGE_M
        self._active_depth = 0

    @contextlib.contextmanager
    def active(self):
        """While checks run: Bullet's (process-global) contact breaking threshold at this world's distance
        range, so checks read clearances; back to the simulation's default afterwards, so that contacts
        in the simulated world (the hand on a fruit) are never computed with the planning range."""
        self._active_depth += 1
        if self._active_depth == 1:
            p.setPhysicsEngineParameter(contactBreakingThreshold=self.distance_range_m, physicsClientId=self.client)
        try:
            yield self
        finally:
            self._active_depth -= 1
            if self._active_depth == 0:
                p.setPhysicsEngineParameter(contactBreakingThreshold=BULLET_CONTACT_BREAKING_THRESHOLD_M,
                                            physicsClientId=self.client)

    # --- building -------------------------------------------------------------------------------------

    @classmethod
    def from_scene(cls, scene: Any, clearance_m: float = DEFAULT_CLEARANCE_M,
                   distance_range_m: float = DEFAULT_DISTANCE_RANGE_M, *, merge_fixed_links: bool = True) -> PlanningWorld:
        """Copy ``scene``'s obstacles (inflated by ``clearance_m``) and its robot into a new DIRECT client.

        ``merge_fixed_links``: the twin with its fixed links merged (:func:`planning.pybullet_checker.load_twin`,
        the fast default); False loads the URDF's 29 links as they are (the same verdicts, for comparison)."""
        if not (np.isfinite(clearance_m) and clearance_m >= 0.0):
            raise ValueError(f"clearance_m must be a finite number >= 0, got {clearance_m!r}")
        client = p.connect(p.DIRECT)
        try:
            # set before any body exists: static bodies' bounding boxes are padded by it once, at creation
            p.setPhysicsEngineParameter(contactBreakingThreshold=distance_range_m, physicsClientId=client)
            sim_body_of: dict[int, int] = {}
            robot = scene.robot
            pos, orn = base_link_frame(scene.client, robot.body_id)
            twin = load_twin(client, robot.spec.urdf_path, pos, orn, merge_fixed_links=merge_fixed_links)

            sim_body_of[cls._ground(client, clearance_m)] = scene.ground_id
            for tree in scene.trees:
                if tree.geometry is None:
                    raise ValueError(f"tree {tree.name} has no geometry to copy")
                for body in cls._wood(client, tree.geometry, clearance_m):
                    sim_body_of[body] = tree.wood_body_id
                if tree.leaves_collide:
                    for body, index in cls._leaves(client, tree.geometry, clearance_m):
                        sim_body_of[body] = tree.leaf_body_ids[index // LEAVES_PER_BODY]
            for body, b in cls._ground_bins(client, scene.bins, clearance_m):
                sim_body_of[body] = b.body_id
            spheres = {}
            for fruit in scene.fruits:
                shape = p.createCollisionShape(p.GEOM_SPHERE, radius=fruit.traits.bounding_radius_m + clearance_m,
                                               physicsClientId=client)
                body = cls._static(client, shape, PARKED_FRUIT_M)
                sim_body_of[body] = fruit.body_id
                spheres[body] = (fruit.body_id, fruit)
        except Exception:
            p.disconnect(physicsClientId=client)
            raise
        finally:
            # Bullet's contact breaking threshold is one global of the process, not of a client: put the
            # simulation's default back, and raise it again only while checks run (``active()``)
            p.setPhysicsEngineParameter(contactBreakingThreshold=BULLET_CONTACT_BREAKING_THRESHOLD_M,
                                        physicsClientId=client)
        world = cls(client, robot, twin, clearance_m, sim_body_of, spheres)
        world.distance_range_m = float(distance_range_m)
        world.refresh()
        log.debug("planning world: %d obstacle bodies, clearance %.3f m", len(sim_body_of), clearance_m)
        return world

    @staticmethod
    def _static(client: int, shape: int, position_m, orientation_xyzw=(0.0, 0.0, 0.0, 1.0)) -> int:
        body = p.createMultiBody(0.0, shape, -1, basePosition=[float(v) for v in position_m],
                                 baseOrientation=orientation_xyzw, physicsClientId=client)
        p.setCollisionFilterGroupMask(body, -1, GROUP_OBSTACLE, MASK_OBSTACLE, physicsClientId=client)
        return body

    @classmethod
    def _ground(cls, client: int, clearance_m: float) -> int:
        """The ground plane, raised by the clearance."""
        plane = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=client)
        return cls._static(client, plane, (0.0, 0.0, clearance_m))

    @classmethod
    def _ground_bins(cls, client: int, bins, clearance_m: float) -> list[tuple[int, Any]]:
        """The ground bins of ``bins`` as boxes (their outer AABB) + clearance: (body, bin). Rack bins are
        links of the robot, and of the twin."""
        from workcell.world.bins import Bin

        out = []
        for b in bins:
            if isinstance(b, Bin):
                lo, hi = np.asarray(b.aabb.min_m), np.asarray(b.aabb.max_m)
                box = p.createCollisionShape(p.GEOM_BOX, halfExtents=((hi - lo) / 2 + clearance_m).tolist(),
                                             physicsClientId=client)
                out.append((cls._static(client, box, tuple((hi + lo) / 2)), b))
        return out

    @classmethod
    def _wood(cls, client: int, tree: Any, clearance_m: float) -> list[int]:
        """The wood segments as capsules, grouped by place into compounds of <= 16 (tight bounding boxes)."""
        a, b, r = tree.arrays()
        mids = 0.5 * (a + b)
        lengths = np.maximum(np.linalg.norm(b - a, axis=1), 1e-6)
        quats = np.tile([0.0, 0.0, 0.0, 1.0], (len(r), 1))  # a point-like segment keeps the identity
        long = lengths > 1e-6
        quats[long] = quaternions_z_to((b - a)[long])
        bodies = []
        for group in spatial_groups(mids, np.arange(len(r)), MAX_COMPOUND_CHILDREN):
            origin = mids[group].mean(axis=0)
            shape = p.createCollisionShapeArray(
                shapeTypes=[p.GEOM_CAPSULE] * len(group), radii=(r[group] + clearance_m).tolist(),
                lengths=lengths[group].tolist(), collisionFramePositions=(mids[group] - origin).tolist(),
                collisionFrameOrientations=quats[group].tolist(),
                physicsClientId=client)
            bodies.append(cls._static(client, shape, origin))
        return bodies

    @classmethod
    def _leaves(cls, client: int, tree: Any, clearance_m: float) -> list[tuple[int, int]]:
        """Colliding leaf clusters as the scene's boxes (0.8 of the semi-axes), inflated: (body, leaf index)."""
        out = []
        for i, (centre, semi, quat) in enumerate(zip(tree.leaf_centres, tree.leaf_semi_axes, tree.leaf_orientations,
                                                     strict=True)):
            half = np.asarray(semi) * LEAF_BOX_FRACTION + clearance_m
            shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half.tolist(), physicsClientId=client)
            out.append((cls._static(client, shape, centre, tuple(quat)), i))
        return out

    # --- keeping it current ---------------------------------------------------------------------------

    def refresh(self) -> None:
        """Move every fruit sphere to its fruit's current position; park the fruit that are off their stems."""
        for body, (_, fruit) in self._fruit_spheres.items():
            position = fruit.position_m() if fruit.attached else PARKED_FRUIT_M
            p.resetBasePositionAndOrientation(body, [float(v) for v in position], (0, 0, 0, 1),
                                              physicsClientId=self.client)
        self.refreshes += 1

    def body_count(self) -> int:
        return p.getNumBodies(physicsClientId=self.client)

    # --- lifetime -------------------------------------------------------------------------------------

    def close(self) -> None:
        """Disconnect the planning client (the simulated world is not affected)."""
        if self.client is not None and p.isConnected(physicsClientId=self.client):
            p.disconnect(physicsClientId=self.client)
        self.client = None

    def __enter__(self) -> PlanningWorld:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

