"""Synthetic pybullet scenes of known geometry, for the perception benchmark and the perception tests.

Here, in the library, because ``benchmarks/perception_accuracy.py`` builds its canopy patches with them
and benchmarks never import the tests (docs/architecture.md).

Fruit are drawn as finely tessellated ellipsoids (an icosphere, four subdivisions, 5,120 faces) so that
the rendered surface is the true surface to a few micrometres; pybullet's own GEOM_SPHERE visual is a
coarse polyhedron that sits up to ~2 mm inside the nominal radius at apple size.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from functools import cache

import numpy as np
import pybullet as p

from workcell.world.meshes import unit_icosphere

_MESH_DIR: list[str] = []


@cache
def ellipsoid_obj(semi_axes_m: tuple[float, float, float], subdivisions: int = 4) -> str:
    """Write an ellipsoid OBJ once per size and process.

    One file per size because pybullet caches meshes by file name and then ignores a new ``meshScale``;
    a file at all because the EGL plugin only loads meshes from files, not from vertex lists.
    """
    unit, faces = unit_icosphere(subdivisions)
    axes = np.asarray(semi_axes_m, dtype=float)
    verts = unit * axes
    normals = unit / axes
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    lines = [f"v {x:.9f} {y:.9f} {z:.9f}" for x, y, z in verts]
    lines += [f"vn {x:.9f} {y:.9f} {z:.9f}" for x, y, z in normals]
    lines += [f"f {a + 1}//{a + 1} {b + 1}//{b + 1} {c + 1}//{c + 1}" for a, b, c in faces]
    if not _MESH_DIR:
        _MESH_DIR.append(tempfile.mkdtemp(prefix="perception_mesh_"))
    path = os.path.join(_MESH_DIR[0], "ellipsoid_" + "_".join(f"{a:.7f}" for a in axes) + f"_{subdivisions}.obj")
    with open(path, "w") as handle:
        handle.write("\n".join(lines) + "\n")
    return path


def ellipsoid_visual(client: int, semi_axes_m, rgba, subdivisions: int = 4) -> int:
    """A visual shape: an ellipsoid with the given semi-axes along the body's x, y, z."""
    axes = tuple(float(a) for a in semi_axes_m)
    return p.createVisualShape(p.GEOM_MESH, fileName=ellipsoid_obj(axes, subdivisions), rgbaColor=list(rgba),
                               physicsClientId=client)


@dataclass(frozen=True)
class PlacedFruit:
    body_id: int
    centre_m: np.ndarray
    semi_axes_m: np.ndarray
    species: str


def add_fruit(client: int, centre_m, diameter_m: float, rgba, species: str = "apple",
              aspect: float = 1.0, orientation_xyzw=(0.0, 0.0, 0.0, 1.0)) -> PlacedFruit:
    """A fruit of known size: equatorial diameter ``diameter_m``, polar axis (body z) ``aspect`` x that."""
    r = diameter_m / 2.0
    axes = np.array([r, r, r * aspect])
    vis = ellipsoid_visual(client, axes, rgba)
    col = p.createCollisionShape(p.GEOM_SPHERE, radius=float(np.mean(axes)), physicsClientId=client)
    body = p.createMultiBody(0.0, col, vis, basePosition=list(centre_m), baseOrientation=list(orientation_xyzw),
                             physicsClientId=client)
    return PlacedFruit(body, np.asarray(centre_m, dtype=float), axes, species)


def add_leaf(client: int, centre_m, size_m=(0.002, 0.06, 0.035), rgba=(0.2, 0.55, 0.15, 1.0),
             orientation_xyzw=(0.0, 0.0, 0.0, 1.0)) -> int:
    """A thin green box standing in for a leaf."""
    vis = p.createVisualShape(p.GEOM_BOX, halfExtents=[s / 2 for s in size_m], rgbaColor=list(rgba),
                              physicsClientId=client)
    return p.createMultiBody(0.0, -1, vis, basePosition=list(centre_m), baseOrientation=list(orientation_xyzw),
                             physicsClientId=client)


def add_branch(client: int, centre_m, length_m: float, radius_m: float = 0.012,
               rgba=(0.42, 0.27, 0.14, 1.0), orientation_xyzw=(0.0, 0.0, 0.0, 1.0)) -> int:
    """A brown cylinder standing in for a branch."""
    vis = p.createVisualShape(p.GEOM_CYLINDER, radius=radius_m, length=length_m, rgbaColor=list(rgba),
                              physicsClientId=client)
    col = p.createCollisionShape(p.GEOM_CYLINDER, radius=radius_m, height=length_m, physicsClientId=client)
    return p.createMultiBody(0.0, col, vis, basePosition=list(centre_m), baseOrientation=list(orientation_xyzw),
                             physicsClientId=client)
