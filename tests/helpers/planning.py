"""Synthetic worlds for planner tests: points and a planar arm among axis-aligned boxes (no simulator)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Box:
    lo: tuple[float, ...]
    hi: tuple[float, ...]

    def contains(self, p: np.ndarray) -> bool:
        return bool(np.all(p > np.asarray(self.lo)) and np.all(p < np.asarray(self.hi)))

    def inflated(self, margin: float) -> Box:
        return Box(tuple(v - margin for v in self.lo), tuple(v + margin for v in self.hi))


@dataclass(frozen=True)
class PointWorld:
    """A point robot in the unit square/cube; q is its position."""

    boxes: tuple[Box, ...]
    dim: int = 2

    @property
    def lower(self) -> np.ndarray:
        return np.zeros(self.dim)

    @property
    def upper(self) -> np.ndarray:
        return np.ones(self.dim)

    def is_valid(self, q: np.ndarray) -> bool:
        return not any(b.contains(np.asarray(q)) for b in self.boxes)

    def padded(self, margin: float) -> PointWorld:
        """The same world with every box grown by ``margin``: what a planner with a safety margin sees."""
        return PointWorld(tuple(b.inflated(margin) for b in self.boxes), self.dim)


def wall_with_gap(gap: bool = True, thickness: float = 0.1) -> PointWorld:
    """A wall at x = 0.5 across the square; with ``gap`` a 0.2-wide opening at the top."""
    top = 0.8 if gap else 1.01
    return PointWorld((Box((0.5 - thickness / 2, -0.01), (0.5 + thickness / 2, top)),))


def cube_with_slot() -> PointWorld:
    """3-D: a slab at x = 0.5 with one square hole near (y, z) = (0.8, 0.8)."""
    slab = [
        Box((0.45, -0.01, -0.01), (0.55, 0.7, 1.01)),
        Box((0.45, 0.7, -0.01), (0.55, 1.01, 0.7)),
        Box((0.45, 0.9, 0.7), (0.55, 1.01, 1.01)),
        Box((0.45, 0.7, 0.9), (0.55, 0.9, 1.01)),
    ]
    return PointWorld(tuple(slab), dim=3)


@dataclass(frozen=True)
class PlanarArm:
    """A planar serial arm with link lengths ``links_m`` based at the origin; obstacles are boxes in 2-D.

    Links are checked as sampled segments (every 5 mm), enough for boxes several cm wide.
    """

    links_m: tuple[float, ...]
    boxes: tuple[Box, ...]

    @property
    def dof(self) -> int:
        return len(self.links_m)

    @property
    def lower(self) -> np.ndarray:
        return np.full(self.dof, -np.pi)

    @property
    def upper(self) -> np.ndarray:
        return np.full(self.dof, np.pi)

    def joint_points(self, q: Sequence[float]) -> np.ndarray:
        angles = np.cumsum(q)
        steps = np.stack([np.cos(angles), np.sin(angles)], axis=1) * np.asarray(self.links_m)[:, None]
        return np.vstack([np.zeros(2), np.cumsum(steps, axis=0)])

    def tip(self, q: Sequence[float]) -> np.ndarray:
        return self.joint_points(q)[-1]

    def lever_arms_m(self) -> np.ndarray:
        """Distance bound from each joint to the tip: the sum of the link lengths after it."""
        return np.cumsum(np.asarray(self.links_m)[::-1])[::-1]

    def is_valid(self, q: Sequence[float]) -> bool:
        pts = self.joint_points(q)
        t = np.linspace(0.0, 1.0, 41)[:, None]  # <= 1 cm apart on these links
        samples = np.vstack([a + (b - a) * t for a, b in zip(pts[:-1], pts[1:], strict=True)])
        for box in self.boxes:
            inside = np.all((samples > np.asarray(box.lo)) & (samples < np.asarray(box.hi)), axis=1)
            if inside.any():
                return False
        return True


def arm_behind_pillar() -> PlanarArm:
    """A 3-link arm (0.4, 0.3, 0.2 m) that must fold past a pillar at 0.55-0.65 m to swing from below to above.

    Joint limits are [-pi, pi] (no wrap-around), so the only way is to fold the outer links inside the
    pillar's radius while the first link turns through zero.
    """
    pillar = Box((0.55, -0.05), (0.65, 0.05))
    return PlanarArm((0.4, 0.3, 0.2), (pillar,))
