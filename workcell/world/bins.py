"""Grading bins: one open-top box per grade of the scenario's rule.

A grade's bin is either a slot of the robot's grading rack (``RackBin``: links ``bin_1`` .. ``bin_4`` of
the robot, riding the lift carriage, so a fruit is dropped at the height it was picked) or a static
box on a pedestal beside the platform (``Bin``).

A bin knows its inner volume and reports which fruit lie inside it (centre within the walls, above
the floor, below the rim plus a fruit's height), so an episode can check where a released fruit
landed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pybullet as p

from workcell.core.scenario import GradeConfig
from workcell.world.fruit import Fruit

WALL_THICKNESS_M = 0.012


@dataclass(frozen=True)
class AABB:
    """Axis-aligned box (world)."""

    min_m: tuple[float, float, float]
    max_m: tuple[float, float, float]

    def contains(self, point_m: Sequence[float]) -> bool:
        return all(lo <= v <= hi for lo, v, hi in zip(self.min_m, point_m, self.max_m, strict=True))


class Bin:
    """A grading bin: its grade, where it is, and which fruit are in it."""

    def __init__(self, grade: GradeConfig, body_id: int, fruits: Sequence[Fruit]) -> None:
        self.grade = grade.label
        self.min_diameter_m = grade.min_diameter_m
        self.max_diameter_m = grade.max_diameter_m
        self.body_id = body_id
        self._fruits = fruits
        x, y, z = grade.bin_position_m
        sx, sy, sz = grade.bin_size_m
        self.position_m = np.array(grade.bin_position_m, dtype=float)
        """Centre of the floor (world): drop fruit above it."""
        self.aabb = AABB((x - sx / 2, y - sy / 2, 0.0), (x + sx / 2, y + sy / 2, z + sz))
        """Outer box including the pedestal (an obstacle for the planner)."""
        t = WALL_THICKNESS_M
        self.inner = AABB((x - sx / 2 + t, y - sy / 2 + t, z), (x + sx / 2 - t, y + sy / 2 - t, z + sz + 0.05))
        """Inside of the bin: a fruit whose centre lies here has landed in it."""
        self.rim_height_m = z + sz

    def drop_point_m(self, clearance_m: float = 0.15) -> np.ndarray:
        """A point above the bin's centre, ``clearance_m`` over the rim, to release a fruit from."""
        return np.array([self.position_m[0], self.position_m[1], self.rim_height_m + clearance_m])

    def contents(self) -> list[str]:
        """Ids of the fruit whose centres are inside the bin now."""
        return [f.id for f in self._fruits if self.inner.contains(f.position_m())]

    def to_json(self) -> dict:
        return {
            "grade": self.grade,
            "min_diameter_m": self.min_diameter_m,
            "max_diameter_m": self.max_diameter_m,
            "position_m": self.position_m,
            "aabb_min_m": self.aabb.min_m,
            "aabb_max_m": self.aabb.max_m,
            "body_id": self.body_id,
        }


def create_bin_body(client: int, grade: GradeConfig, colour_rgb: tuple[float, float, float]) -> int:
    """One static compound body: pedestal, floor and four walls."""
    x, y, z = grade.bin_position_m
    sx, sy, sz = grade.bin_size_m
    t = WALL_THICKNESS_M
    boxes = [  # (centre relative to the floor centre, half extents)
        ((0.0, 0.0, -t / 2), (sx / 2, sy / 2, t / 2)),  # floor
        ((sx / 2 - t / 2, 0.0, sz / 2), (t / 2, sy / 2, sz / 2)),
        ((-sx / 2 + t / 2, 0.0, sz / 2), (t / 2, sy / 2, sz / 2)),
        ((0.0, sy / 2 - t / 2, sz / 2), (sx / 2 - t, t / 2, sz / 2)),
        ((0.0, -sy / 2 + t / 2, sz / 2), (sx / 2 - t, t / 2, sz / 2)),
    ]
    if z - t > 1e-3:  # a pedestal from the ground to under the floor
        boxes.append(((0.0, 0.0, -t - (z - t) / 2), (0.35 * sx, 0.35 * sy, (z - t) / 2)))
    centres = [b[0] for b in boxes]
    halves = [b[1] for b in boxes]
    n = len(boxes)
    collision = p.createCollisionShapeArray(
        shapeTypes=[p.GEOM_BOX] * n, halfExtents=halves, collisionFramePositions=centres, physicsClientId=client)
    visual = p.createVisualShapeArray(
        shapeTypes=[p.GEOM_BOX] * n, halfExtents=halves, visualFramePositions=centres, physicsClientId=client)
    body = p.createMultiBody(0.0, collision, visual, basePosition=(x, y, z), physicsClientId=client)
    p.changeVisualShape(body, -1, rgbaColor=(*colour_rgb, 1.0), physicsClientId=client)
    p.changeDynamics(body, -1, lateralFriction=0.8, restitution=0.05, physicsClientId=client)
    return body


class RackBin:
    """A bin of the robot's grading rack: a link of the robot body, so it moves with the lift.

    Same interface as :class:`Bin`; its position and inner box are read from the link's pose. A rack
    bin is small (19 cm), so, as on harvesting platforms whose arms drop into hoppers, a belt under it
    carries its fruit to the platform's bulk bin of that grade: :meth:`convey` takes the fruit resting
    in it out of the simulated world and counts them as delivered (they stay in :meth:`contents`).
    """

    def __init__(self, grade: GradeConfig, robot, fruits: Sequence[Fruit]) -> None:
        from urdf.model import BIN_INNER_SIZE_M

        self.grade = grade.label
        self.min_diameter_m = grade.min_diameter_m
        self.max_diameter_m = grade.max_diameter_m
        self.rack_slot = grade.rack_slot
        self.link_name = f"bin_{grade.rack_slot}"
        self.robot = robot
        self.body_id = robot.body_id
        self.link_index = robot.link_index(self.link_name)
        self._fruits = fruits
        self.inner_size_m = np.asarray(BIN_INNER_SIZE_M, dtype=float)
        self.delivered: list[str] = []
        """Fruit the belt carried to the bulk bin, in order."""

    @property
    def position_m(self) -> np.ndarray:
        """Centre of the floor (world), now."""
        return self.robot.link_pose(self.link_name).position_m

    @property
    def rim_height_m(self) -> float:
        return float(self.position_m[2] + self.inner_size_m[2])

    @property
    def inner(self) -> AABB:
        """Inside of the bin now (the rack stays level: the carriage only translates)."""
        x, y, z = self.position_m
        ix, iy, h = self.inner_size_m
        return AABB((x - ix / 2, y - iy / 2, z), (x + ix / 2, y + iy / 2, z + h + 0.05))

    def drop_point_m(self, clearance_m: float = 0.15) -> np.ndarray:
        x, y, _ = self.position_m
        return np.array([x, y, self.rim_height_m + clearance_m])

    def contents(self) -> list[str]:
        """Fruit delivered from this bin, then those in it now."""
        inner = self.inner
        return self.delivered + [f.id for f in self._fruits if not f.stowed and inner.contains(f.position_m())]

    def convey(self, at_rest_m_s: float = 0.05) -> list[str]:
        """Carry the fruit resting in the bin (slower than ``at_rest_m_s``) to the bulk bin; their ids."""
        inner = self.inner
        moved = [f for f in self._fruits if not f.stowed and not f.attached and inner.contains(f.position_m())
                 and float(np.linalg.norm(f.velocity_m_s())) < at_rest_m_s]
        for f in moved:
            f.stow()
            self.delivered.append(f.id)
        return [f.id for f in moved]

    def to_json(self) -> dict:
        return {
            "grade": self.grade,
            "min_diameter_m": self.min_diameter_m,
            "max_diameter_m": self.max_diameter_m,
            "mount": "lift_carriage",
            "conveyor": "to the bulk bin of its grade",
            "rack_slot": self.rack_slot,
            "link": self.link_name,
            "position_m": self.position_m,
            "inner_size_m": self.inner_size_m,
            "body_id": self.body_id,
        }
