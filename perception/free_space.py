"""Free space around a fruit (the paper's a5), as numbers, from the depth image only.

The open hand comes toward the fruit along one approach direction and needs a clear cylinder: radius
``hand_radius_m`` about the line through the fruit centre, from the fruit's equatorial plane (where the
fingers close) out to ``approach_length_m`` (fingers plus palm). Any seen surface point inside that
cylinder that is not the fruit itself blocks the direction. Approach directions all face the camera's
side of the canopy (straight in, and tilted 45 degrees up, down, left and right): the robot works
from the aisle, and that is also the side the camera sees, so no verdict rests on unseen space.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from perception.camera import back_project, transform
from perception.colour import chromaticity
from perception.types import ApproachClearance, Detection, Frame


@dataclass(frozen=True)
class FreeSpaceSettings:
    """The open hand's envelope and the approach directions to test."""

    hand_radius_m: float = 0.075
    """Radius of the open hand around its approach axis (fingers spread)."""
    approach_length_m: float = 0.18
    """How far from the fruit centre the hand must pass freely (finger length plus palm)."""
    tilt_deg: float = 45.0
    """Tilt of the four off-axis approach directions from the straight-in one."""
    ignore_leaves: bool = False
    """Treat leaf-coloured points as pushable foliage rather than as obstacles."""
    leaf_colour_rgb: tuple[float, float, float] = (0.16, 0.42, 0.12)
    """The foliage colour the robot knows (used when ``ignore_leaves``)."""
    leaf_tolerance: float = 0.09
    """Chromaticity distance within which a point counts as foliage."""


def approach_directions(centre_world: np.ndarray, camera_position_world: np.ndarray,
                        tilt_deg: float) -> list[tuple[str, np.ndarray]]:
    """Named unit vectors from the fruit toward where the hand comes from (world frame, z up)."""
    front = np.asarray(camera_position_world, dtype=float) - np.asarray(centre_world, dtype=float)
    front[2] = 0.0
    n = np.linalg.norm(front)
    front = front / n if n > 1e-9 else np.array([-1.0, 0.0, 0.0])
    up = np.array([0.0, 0.0, 1.0])
    left = np.cross(up, front)
    t = np.radians(tilt_deg)
    c, s = np.cos(t), np.sin(t)
    return [
        ("front", front),
        ("front_up", c * front + s * up),
        ("front_down", c * front - s * up),
        ("front_left", c * front + s * left),
        ("front_right", c * front - s * left),
    ]


def clearance_along(points_world: np.ndarray, centre_world: np.ndarray, radius_m: float,
                    direction: np.ndarray, settings: FreeSpaceSettings) -> float:
    """Free travel (m) from the fruit surface along ``direction`` before the hand's cylinder meets a point.

    ``points_world`` must not contain the fruit's own surface (see :func:`free_space`).
    """
    d = points_world - centre_world
    t = d @ direction
    radial2 = (d**2).sum(axis=1) - t**2
    blocking = (t >= 0.0) & (t <= settings.approach_length_m) & (radial2 <= settings.hand_radius_m**2)
    if not blocking.any():
        return settings.approach_length_m - radius_m
    return float(max(0.0, t[blocking].min() - radius_m))


def free_space(frame: Frame, own: Detection, centre_world: np.ndarray, radius_m: float,
               settings: FreeSpaceSettings | None = None,
               outer_radius_m: float | None = None) -> tuple[ApproachClearance, ...]:
    """Clearance of every approach direction for the fruit ``own``.

    The fruit's own surface never blocks: neither its detected pixels nor any point within its outer
    radius (rim pixels that missed the mask, its stem's base).
    """
    settings = settings or FreeSpaceSettings()
    centre_world = np.asarray(centre_world, dtype=float)
    points = _points_near(frame, own, centre_world, settings)
    own_ball_m = 1.05 * (outer_radius_m if outer_radius_m is not None else radius_m) + 0.004
    points = points[((points - centre_world) ** 2).sum(axis=1) > own_ball_m**2]
    cam_pos = frame.world_from_camera[:3, 3]
    out = []
    required = settings.approach_length_m - radius_m
    for name, direction in approach_directions(centre_world, cam_pos, settings.tilt_deg):
        clearance = clearance_along(points, centre_world, radius_m, direction, settings)
        out.append(ApproachClearance(name, tuple(float(v) for v in direction), clearance,
                                     bool(clearance >= required - 1e-9)))
    return tuple(out)


def _points_near(frame: Frame, own: Detection, centre_world: np.ndarray, settings: FreeSpaceSettings) -> np.ndarray:
    """World points of the pixels that can reach the hand's cylinders, minus the fruit's own (and foliage)."""
    reach_m = settings.approach_length_m + settings.hand_radius_m
    k = frame.intrinsic_cv
    camera_from_world = np.linalg.inv(frame.world_from_camera)
    c_cam = transform(camera_from_world, centre_world[None])[0]
    h, w = frame.depth_m.shape
    if c_cam[2] <= reach_m:  # the ball reaches the camera: look at the whole image
        x0, x1, y0, y1 = 0, w, 0, h
    else:
        half_u = k[0, 0] * reach_m / np.sqrt(c_cam[2] ** 2 - reach_m**2) + 2
        half_v = k[1, 1] * reach_m / np.sqrt(c_cam[2] ** 2 - reach_m**2) + 2
        u = k[0, 0] * c_cam[0] / c_cam[2] + k[0, 2]
        v = k[1, 1] * c_cam[1] / c_cam[2] + k[1, 2]
        x0, x1 = int(max(0, np.floor(u - half_u))), int(min(w, np.ceil(u + half_u) + 1))
        y0, y1 = int(max(0, np.floor(v - half_v))), int(min(h, np.ceil(v + half_v) + 1))
    if x0 >= x1 or y0 >= y1:
        return np.zeros((0, 3))
    # Every second pixel each way: the thinnest obstacle that matters (a 16 mm branch at 1.2 m) is still
    # several samples wide, and this quarter of the points is what keeps free space at ~1 ms a fruit.
    step = 2
    window = np.isfinite(frame.depth_m[y0:y1:step, x0:x1:step])
    bx, by, bw, bh = own.bbox_px
    own_full = np.zeros((y1 - y0, x1 - x0), dtype=bool)
    ox0, oy0, ox1, oy1 = max(bx, x0), max(by, y0), min(bx + bw, x1), min(by + bh, y1)
    if ox0 < ox1 and oy0 < oy1:
        own_full[oy0 - y0:oy1 - y0, ox0 - x0:ox1 - x0] = own.mask[oy0 - by:oy1 - by, ox0 - bx:ox1 - bx]
    window &= ~own_full[::step, ::step]
    if settings.ignore_leaves:
        chroma, _ = chromaticity(frame.rgb[y0:y1:step, x0:x1:step])
        leaf, _ = chromaticity(np.asarray(settings.leaf_colour_rgb, dtype=np.float32))
        window &= np.linalg.norm(chroma - leaf, axis=-1) > settings.leaf_tolerance
    rows, cols = np.nonzero(window)
    pts = back_project(frame.depth_m, k, rows * step + y0, cols * step + x0)
    pts = transform(frame.world_from_camera, pts)
    near = ((pts - centre_world) ** 2).sum(axis=1) <= reach_m**2
    return pts[near]
