"""Points inside the robot's own collision geometry, per link, from its URDF: where the robot's body is,
which no obstacle can be (the sensed world model marks that space free as the arm moves through it)."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np


def link_interior_points(urdf_path: str | Path, link_names: Iterable[str], inset_m: float,
                         pitch_m: float) -> dict[str, np.ndarray]:
    """Per link: (N, 3) points in the link's frame, on a ``pitch_m`` grid inside each box, cylinder and
    sphere of its collision geometry shrunk by ``inset_m`` (a primitive thinner than that gives none)."""
    import yourdfpy

    model = yourdfpy.URDF.load(str(urdf_path), load_meshes=False, load_collision_meshes=False,
                               build_scene_graph=False, build_collision_scene_graph=False)
    out: dict[str, np.ndarray] = {}
    for name in link_names:
        points = []
        for collision in model.link_map[name].collisions:
            local = _primitive_points(collision.geometry, inset_m, pitch_m)
            if len(local) == 0:
                continue
            origin = np.eye(4) if collision.origin is None else np.asarray(collision.origin, dtype=float)
            points.append(local @ origin[:3, :3].T + origin[:3, 3])
        out[name] = np.concatenate(points) if points else np.zeros((0, 3))
    return out


def _axis(half_m: float, pitch_m: float) -> np.ndarray:
    """Grid coordinates from -half_m on, every pitch_m up to half_m (the centre alone when thinner)."""
    return np.arange(-half_m, half_m + 1e-9, pitch_m) if half_m >= pitch_m else np.zeros(1)


def _primitive_points(geometry, inset_m: float, pitch_m: float) -> np.ndarray:
    if geometry.box is not None:
        half = 0.5 * np.asarray(geometry.box.size, dtype=float) - inset_m
        if np.any(half < 0.0):
            return np.zeros((0, 3))
        axes = [_axis(h, pitch_m) for h in half]
        return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    if geometry.cylinder is not None:
        radius = float(geometry.cylinder.radius) - inset_m
        half = 0.5 * float(geometry.cylinder.length) - inset_m
        if radius < 0.0 or half < 0.0:
            return np.zeros((0, 3))
        return _disc_stack(radius, _axis(half, pitch_m), pitch_m)
    if geometry.sphere is not None:
        radius = float(geometry.sphere.radius) - inset_m
        if radius < 0.0:
            return np.zeros((0, 3))
        grid = _axis(radius, pitch_m)
        pts = np.stack(np.meshgrid(grid, grid, grid, indexing="ij"), axis=-1).reshape(-1, 3)
        return pts[np.linalg.norm(pts, axis=1) <= radius + 1e-9]
    return np.zeros((0, 3))


def _disc_stack(radius: float, zs: np.ndarray, pitch_m: float) -> np.ndarray:
    grid = _axis(radius, pitch_m)
    xx, yy = np.meshgrid(grid, grid, indexing="ij")
    inside = np.hypot(xx, yy) <= radius + 1e-9
    disc = np.stack([xx[inside], yy[inside]], axis=-1)
    return np.concatenate([np.column_stack([disc, np.full(len(disc), z)]) for z in zs])
