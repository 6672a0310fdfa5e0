"""Orchard geometry: trunks, branches, fruiting spurs and leaf clusters, and their pybullet bodies.

Geometry is drawn first as plain numbers (segments with radii, leaf ellipsoids) so that placement can
be checked exactly (fruit against wood, fruit against fruit) before any body exists; then each tree
becomes one static body of capsules (one collision shape per segment, batched in a compound shape)
and its leaves one or a few visual-only mesh bodies (or box compounds when leaves collide). Two
orchard kinds:

* ``fruiting_wall``: a row of tall-spindle apple trees along y; scaffold branches all round each
  trunk, bounded by the canopy depth (x) and half the tree spacing (y), shorter toward the top.
* ``round_canopy``: one citrus tree, trunk, scaffold limbs and secondary branches inside a spherical
  crown; fruit hang near the crown's surface, some inside the foliage shell.

Fruit hang from short spurs (thin branches) grown from the anchor above each fruit to the nearest
point of the tree's wood, so every stem is attached to something solid.
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pybullet as p

from workcell.core.rotations import matrix_from_quaternion, quaternions_z_to
from workcell.core.scenario import FruitingWallConfig, LeafConfig, RoundCanopyConfig
from workcell.world.meshes import FULL_DETAIL, MeshFiles, unit_icosphere, write_obj

SPUR_RADIUS_M = 0.006
MAX_SPUR_LENGTH_M = 0.45
LEAVES_PER_BODY = 100  # visual shapes per leaf body


@dataclass
class TreeGeometry:
    """One tree as numbers: wood segments (capsules) and leaf-cluster ellipsoids."""

    name: str
    base_m: np.ndarray
    height_m: float
    seg_a: list[np.ndarray] = field(default_factory=list)
    seg_b: list[np.ndarray] = field(default_factory=list)
    seg_r: list[float] = field(default_factory=list)
    structural: int = 0
    """Segments [0, structural) are trunk and scaffolds that spurs may grow from."""
    leaf_centres: list[np.ndarray] = field(default_factory=list)
    leaf_semi_axes: list[np.ndarray] = field(default_factory=list)
    leaf_orientations: list[tuple[float, float, float, float]] = field(default_factory=list)

    def add_leaf(self, centre: np.ndarray, semi_axes: np.ndarray, quat_xyzw: tuple[float, float, float, float]) -> None:
        self.leaf_centres.append(np.asarray(centre, float))
        self.leaf_semi_axes.append(np.asarray(semi_axes, float))
        self.leaf_orientations.append(quat_xyzw)

    def add_segment(self, a: np.ndarray, b: np.ndarray, radius_m: float) -> None:
        self.seg_a.append(np.asarray(a, float))
        self.seg_b.append(np.asarray(b, float))
        self.seg_r.append(float(radius_m))

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if not self.seg_a:
            return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0)
        return np.array(self.seg_a), np.array(self.seg_b), np.array(self.seg_r)


def segment_point_distance(a: np.ndarray, b: np.ndarray, point: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distances from ``point`` to segments ``a[i]-b[i]`` and the closest points on them (vectorised)."""
    ab = b - a
    denom = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-18)
    t = np.clip(np.einsum("ij,ij->i", point - a, ab) / denom, 0.0, 1.0)
    closest = a + t[:, None] * ab
    return np.linalg.norm(point - closest, axis=1), closest


def _droop_branch(tree: TreeGeometry, start: np.ndarray, direction: np.ndarray, length_m: float,
                  radius_m: float, droop_m: float) -> None:
    """A branch of two capsules, tapering, its tip lower by ``droop_m``."""
    mid = start + 0.5 * length_m * direction + (0.0, 0.0, -0.25 * droop_m)
    tip = start + length_m * direction + (0.0, 0.0, -droop_m)
    tree.add_segment(start, mid, radius_m)
    tree.add_segment(mid, tip, 0.65 * radius_m)


def fruiting_wall_trees(cfg: FruitingWallConfig, rng: np.random.Generator) -> list[TreeGeometry]:
    """Trunks and scaffold branches of a tall-spindle row along y at ``cfg.row_x_m``."""
    n_trees = max(1, int(math.floor(cfg.row_length_m / cfg.tree_spacing_m + 1e-9)))
    ys = (np.arange(n_trees) - 0.5 * (n_trees - 1)) * cfg.tree_spacing_m
    half_depth, half_gap = 0.5 * cfg.canopy_depth_m, 0.5 * cfg.tree_spacing_m
    trees = []
    for k, y in enumerate(ys):
        base = np.array([cfg.row_x_m + rng.uniform(-0.02, 0.02), y + rng.uniform(-0.03, 0.03), 0.0])
        tree = TreeGeometry(f"tree{k}", base, cfg.tree_height_m)
        top = base + (rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03), cfg.tree_height_m)
        mid = base + 0.5 * (top - base)
        tree.add_segment(base, mid, cfg.trunk_radius_m)
        tree.add_segment(mid, top, 0.6 * cfg.trunk_radius_m)
        z = cfg.lowest_branch_m + rng.uniform(0.0, 0.5 * cfg.branch_spacing_m)
        azimuth = rng.uniform(0.0, 2.0 * math.pi)
        while z < cfg.tree_height_m - 0.15:
            azimuth += math.radians(137.5) + rng.uniform(-0.4, 0.4)  # phyllotaxis-like spread
            d = np.array([math.cos(azimuth), math.sin(azimuth), 0.0])
            # Longest horizontal run that stays inside the canopy box, shorter toward the top (spindle).
            limit = min(half_depth / max(abs(d[0]), 1e-6), half_gap / max(abs(d[1]), 1e-6), 0.6)
            taper = 1.0 - 0.55 * max(0.0, (z - cfg.lowest_branch_m) / (cfg.tree_height_m - cfg.lowest_branch_m))
            length = limit * taper * rng.uniform(0.75, 0.97)
            frac = z / cfg.tree_height_m
            trunk_r = cfg.trunk_radius_m * (1.0 - 0.6 * frac)
            start = base + (top - base) * (z / cfg.tree_height_m) + trunk_r * 0.5 * d
            radius = cfg.branch_radius_m * (1.0 - 0.4 * frac)
            _droop_branch(tree, start, d, length, radius, droop_m=rng.uniform(0.02, 0.12) * length / 0.4)
            z += cfg.branch_spacing_m * rng.uniform(0.7, 1.3)
        tree.structural = len(tree.seg_a)
        trees.append(tree)
    return trees


def round_canopy_tree(cfg: RoundCanopyConfig, rng: np.random.Generator) -> TreeGeometry:
    """Trunk, scaffold limbs and secondary branches of one citrus tree with a spherical crown."""
    base = np.array([cfg.tree_x_m, 0.0, 0.0])
    centre = np.array([cfg.tree_x_m, 0.0, cfg.crown_centre_z_m])
    tree = TreeGeometry("tree0", base, cfg.crown_centre_z_m + cfg.crown_radius_m)
    fork = centre - (0.0, 0.0, 0.45 * cfg.crown_radius_m)
    tree.add_segment(base, fork, cfg.trunk_radius_m)
    limb_r = 3.0 * cfg.branch_radius_m
    n_limbs = 9
    for i in range(n_limbs):
        az = 2.0 * math.pi * (i + rng.uniform(-0.2, 0.2)) / n_limbs
        el = rng.uniform(0.15, 0.9)
        d = np.array([math.cos(az) * math.cos(el), math.sin(az) * math.cos(el), math.sin(el)])
        tip = centre + 0.55 * cfg.crown_radius_m * d
        tree.add_segment(fork, tip, limb_r)
        for _ in range(9):  # secondary branches out toward the shell, where the fruit hang
            az2 = az + rng.uniform(-0.7, 0.7)
            el2 = float(np.clip(el + rng.uniform(-0.9, 0.6), -0.8, 1.3))
            d2 = np.array([math.cos(az2) * math.cos(el2), math.sin(az2) * math.cos(el2), math.sin(el2)])
            end = centre + rng.uniform(0.84, 0.92) * cfg.crown_radius_m * d2
            tree.add_segment(tip, end, 1.5 * cfg.branch_radius_m)
    tree.structural = len(tree.seg_a)
    return tree


def grow_spur(tree: TreeGeometry, anchor_m: np.ndarray) -> tuple[np.ndarray, float] | None:
    """The nearest point on ``tree``'s structural wood to reach from ``anchor_m`` (spur start), or None."""
    a, b, r = tree.arrays()
    a, b, r = a[: tree.structural], b[: tree.structural], r[: tree.structural]
    dist, closest = segment_point_distance(a, b, anchor_m)
    # Prefer wood at or above the anchor: a fruit hangs, so its spur should not come up from below.
    above = closest[:, 2] >= anchor_m[2] - 0.03
    if not np.any(above):
        return None
    dist = np.where(above, dist, np.inf)
    i = int(np.argmin(dist))
    if dist[i] - r[i] > MAX_SPUR_LENGTH_M:
        return None
    return closest[i], float(dist[i])


def segments_cross_ellipsoids(a: np.ndarray, b: np.ndarray, centres: np.ndarray, semi_axes: np.ndarray,
                              quat_xyzw: np.ndarray) -> np.ndarray:
    """(N ellipsoids, M segments) booleans: does segment ``a[m]-b[m]`` pass through ellipsoid ``n``?

    Exact: both ends are mapped into the ellipsoid's frame and scaled onto the unit sphere, where the
    question is whether the segment comes closer than 1 to the origin.
    """
    rot = matrix_from_quaternion(quat_xyzw)  # body -> world; rows of rot^T map world -> body
    ua = np.einsum("nmk,nkj->nmj", a[None, :, :] - centres[:, None, :], rot) / semi_axes[:, None, :]
    ub = np.einsum("nmk,nkj->nmj", b[None, :, :] - centres[:, None, :], rot) / semi_axes[:, None, :]
    d = ub - ua
    t = np.clip(-np.einsum("nmk,nmk->nm", ua, d) / np.maximum(np.einsum("nmk,nmk->nm", d, d), 1e-18), 0.0, 1.0)
    closest = ua + t[..., None] * d
    return np.einsum("nmk,nmk->nm", closest, closest) < 1.0


# --- bodies --------------------------------------------------------------------------------------


MAX_COMPOUND_CHILDREN = 16
"""pybullet keeps only the first 16 children of a compound collision shape (the rest silently do not
collide), so a tree's capsules are split into compounds of at most 16, one per link of its body."""


def spatial_groups(points: np.ndarray, index: np.ndarray, size: int) -> list[np.ndarray]:
    """Split ``index`` into groups of at most ``size`` nearby ``points`` (median cuts along the widest axis)."""
    if len(index) <= size:
        return [index]
    pts = points[index]
    axis = int(np.argmax(pts.max(axis=0) - pts.min(axis=0)))
    order = index[np.argsort(pts[:, axis], kind="stable")]
    half = len(order) // 2
    return spatial_groups(points, order[:half], size) + spatial_groups(points, order[half:], size)


def create_wood_body(client: int, tree: TreeGeometry, colour_rgb: tuple[float, float, float]) -> int:
    """One static body per tree: every trunk, branch and spur segment is a capsule, in compounds of at
    most 16 (the base and fixed links of one multibody), so that every segment collides.

    The capsules are grouped by place (:func:`spatial_groups`), not in the order they were drawn: drawn
    order put every fruit's spur, all round the crown, into the last compounds, whose boxes then covered
    the whole tree, so every fruit and every robot link in the crown paired with them and Bullet tested
    each of their capsules. Grouped by place, the boxes are tight (about 20 % off the citrus step, at
    rest and with the hand in the crown). The capsules themselves are the same either way.

    The wood is drawn as visual meshes, one per compound (:func:`wood_mesh`: the same capsules, cut into
    short rings), not as pybullet capsules: TinyRenderer scans every triangle's bounding box, and a
    capsule's sides are long thin triangles whose boxes span a diagonal branch's whole extent on screen.
    Cut into rings of at most :data:`WOOD_RING_SPACING_M`, the citrus wood draws in ~40 ms, not ~250 ms.
    """
    a, b, r = tree.arrays()
    origin = tree.base_m
    mids = (0.5 * (a + b) - origin).tolist()
    lengths = np.linalg.norm(b - a, axis=1)
    quats = quaternions_z_to(b - a).tolist()
    chunks = [sorted(group.tolist()) for group in
              spatial_groups(0.5 * (a + b), np.arange(len(r)), MAX_COMPOUND_CHILDREN)]
    collisions = [
        p.createCollisionShapeArray(
            shapeTypes=[p.GEOM_CAPSULE] * len(idx), radii=[float(r[i]) for i in idx],
            lengths=[float(lengths[i]) for i in idx], collisionFramePositions=[mids[i] for i in idx],
            collisionFrameOrientations=[quats[i] for i in idx], physicsClientId=client)
        for idx in chunks]
    with tempfile.TemporaryDirectory(prefix="fruit_workcell_wood_") as folder:
        # One mesh per compound, on the same link: a link without a visual shape is drawn from its
        # collision shapes (pybullet's capsules, the slow kind). Unique file names: the EGL plugin caches
        # meshes by name. Both renderers read a file when its body is created, so the folder can go after.
        visuals = []
        for k, idx in enumerate(chunks):
            sel = np.asarray(idx)
            path = Path(folder) / f"{tree.name}_wood_{k}.obj"
            write_obj(path, *wood_mesh(a[sel] - origin, b[sel] - origin, r[sel]))
            visuals.append(p.createVisualShape(p.GEOM_MESH, fileName=str(path), rgbaColor=(*colour_rgb, 1.0),
                                               specularColor=(0.05, 0.05, 0.05), physicsClientId=client))
        extra = len(chunks) - 1
        body = p.createMultiBody(
            0.0, collisions[0], visuals[0], basePosition=tuple(origin),
            linkMasses=[0.0] * extra, linkCollisionShapeIndices=collisions[1:],
            linkVisualShapeIndices=visuals[1:], linkPositions=[(0.0, 0.0, 0.0)] * extra,
            linkOrientations=[(0.0, 0.0, 0.0, 1.0)] * extra,
            linkInertialFramePositions=[(0.0, 0.0, 0.0)] * extra,
            linkInertialFrameOrientations=[(0.0, 0.0, 0.0, 1.0)] * extra,
            linkParentIndices=[0] * extra, linkJointTypes=[p.JOINT_FIXED] * extra,
            linkJointAxis=[(0.0, 0.0, 1.0)] * extra, physicsClientId=client)
    for link in range(-1, extra):
        p.changeDynamics(body, link, lateralFriction=0.9, physicsClientId=client)
    return body


WOOD_RING_SPACING_M = 0.06
"""Longest cut along a wood segment's visual mesh (triangles no longer than this draw fast in TinyRenderer)."""
WOOD_SIDES = 10
"""Facets around a wood segment (a 10-gon's vertices lie on the capsule, its flats 5 % inside)."""


def wood_mesh(a: np.ndarray, b: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertices, unit normals and triangles drawing capsules ``a[i]``-``b[i]`` of radius ``r[i]``.

    Each capsule is an open cylinder cut every :data:`WOOD_RING_SPACING_M` plus an icosahedron at each
    end for the capsule's hemispherical caps (where segments meet it closes the joint; mostly hidden
    inside the wood, so 20 faces do: triangles are what TinyRenderer pays for).
    """
    ball_v, ball_f = unit_icosphere(0)
    theta = 2.0 * np.pi * np.arange(WOOD_SIDES) / WOOD_SIDES
    ring = np.stack([np.cos(theta), np.sin(theta)], axis=1)  # (S, 2)
    verts, norms, faces = [], [], []
    count = 0
    for aa, bb, rr in zip(a, b, r, strict=True):
        axis = bb - aa
        length = float(np.linalg.norm(axis))
        if length > 1e-9:
            z = axis / length
            helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
            x = np.cross(helper, z)
            x /= np.linalg.norm(x)
            y = np.cross(z, x)
            radial = ring[:, :1] * x + ring[:, 1:] * y  # (S, 3) unit normals
            n_cuts = max(1, math.ceil(length / WOOD_RING_SPACING_M))
            t = np.linspace(0.0, length, n_cuts + 1)
            v = (aa + t[:, None, None] * z + rr * radial[None]).reshape(-1, 3)
            verts.append(v)
            norms.append(np.tile(radial, (n_cuts + 1, 1)))
            k = np.arange(WOOD_SIDES)
            k1 = (k + 1) % WOOD_SIDES
            rows = np.arange(n_cuts)[:, None] * WOOD_SIDES
            quad_a, quad_b = rows + k, rows + k1  # this ring
            quad_c, quad_d = quad_a + WOOD_SIDES, quad_b + WOOD_SIDES  # the next ring
            tris = np.concatenate([np.stack([quad_a, quad_b, quad_d], -1), np.stack([quad_a, quad_d, quad_c], -1)])
            faces.append(tris.reshape(-1, 3) + count)
            count += len(v)
        for end in (aa, bb):
            verts.append(end + rr * ball_v)
            norms.append(ball_v)
            faces.append(ball_f + count)
            count += len(ball_v)
    return np.concatenate(verts), np.concatenate(norms), np.concatenate(faces)


def create_leaf_bodies(client: int, tree: TreeGeometry, cfg: LeafConfig, meshes: MeshFiles,
                       subdivisions: int = FULL_DETAIL.leaf_subdivisions) -> list[int]:
    """Leaf clusters as a few static bodies: one merged mesh each (visual), boxes when they collide.

    Each body's leaves are baked into ONE mesh file (:func:`leaf_mesh`), not a visual shape array:
    pybullet keeps only the first 16 shapes of an array, so 100 leaves a body drew 16 (a sixth of the
    foliage was on screen). ``meshes`` is kept for callers; the files live in a folder of their own.
    """
    if not tree.leaf_centres:
        return []
    bodies = []
    with tempfile.TemporaryDirectory(prefix="fruit_workcell_leaves_") as folder:
        for start in range(0, len(tree.leaf_centres), LEAVES_PER_BODY):
            idx = range(start, min(start + LEAVES_PER_BODY, len(tree.leaf_centres)))
            origin = tree.leaf_centres[idx[0]]
            path = Path(folder) / f"{tree.name}_leaves_{start}.obj"  # a unique name: EGL caches by name
            write_obj(path, *leaf_mesh(np.array([tree.leaf_centres[i] - origin for i in idx]),
                                       np.array([tree.leaf_semi_axes[i] for i in idx]),
                                       np.array([tree.leaf_orientations[i] for i in idx]), subdivisions))
            visual = p.createVisualShape(p.GEOM_MESH, fileName=str(path), rgbaColor=(*cfg.colour_rgb, 1.0),
                                         specularColor=(0.05, 0.05, 0.05), physicsClientId=client)
            collision = -1
            if cfg.collide:
                collision = p.createCollisionShapeArray(
                    shapeTypes=[p.GEOM_BOX] * len(idx),
                    halfExtents=[(tree.leaf_semi_axes[i] * 0.8).tolist() for i in idx],
                    collisionFramePositions=[(tree.leaf_centres[i] - origin).tolist() for i in idx],
                    collisionFrameOrientations=[tree.leaf_orientations[i] for i in idx], physicsClientId=client)
            body = p.createMultiBody(0.0, collision, visual, basePosition=tuple(origin), physicsClientId=client)
            bodies.append(body)
    return bodies


def leaf_mesh(centres: np.ndarray, semi_axes: np.ndarray, quats_xyzw: np.ndarray,
              subdivisions: int = FULL_DETAIL.leaf_subdivisions) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertices, unit normals and triangles of leaf-cluster ellipsoids (subdivided icospheres)."""
    unit, faces = unit_icosphere(subdivisions)
    rot = matrix_from_quaternion(quats_xyzw)  # (N, 3, 3)
    local = unit[None] * semi_axes[:, None, :]  # (N, V, 3)
    verts = np.einsum("nij,nvj->nvi", rot, local) + centres[:, None, :]
    normals = np.einsum("nij,nvj->nvi", rot, unit[None] / semi_axes[:, None, :])
    normals /= np.linalg.norm(normals, axis=2, keepdims=True)
    tris = faces[None] + (np.arange(len(centres)) * len(unit))[:, None, None]
    return verts.reshape(-1, 3), normals.reshape(-1, 3), tris.reshape(-1, 3)
