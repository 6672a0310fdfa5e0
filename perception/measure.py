"""Measure one detected fruit: centre, size, box, volume, weight, rotative surface, free space.

The fruit's pixels are back-projected to 3-D with the metric depth and a sphere (or, for elongated
species, a spheroid) is fitted to that surface. The fit places the centre a radius behind the visible
cap, which pixel-centroid methods get wrong by up to a radius. Everything leaves in the world frame.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from perception.camera import back_project, transform
from perception.errors import PerceptionError
from perception.fit import fit_ellipsoids, fit_spheres
from perception.free_space import FrameCloud, FreeSpaceSettings
from perception.types import Detection, Frame, Measurement, SpeciesPrior

log = logging.getLogger(__name__)


class MeasurementError(PerceptionError):
    """A blob whose pixels do not fix a fruit-like shape (too few points, a flat patch, ...)."""


@dataclass(frozen=True)
class MeasureSettings:
    min_points: int = 20
    """Fewer surface points than this cannot fix a sphere reliably."""
    rotative_rms_fraction: float = 0.04
    """a4 holds when the fit's RMS residual is below this share of the radius (bodies of revolution)."""
    min_curvature_evidence: float = 5.0
    """A fruit's surface is curved: the best plane must leave at least this many times the shape fit's
    RMS residual. Flat-faced things of a fruit's colour (a box-shaped finger, a label) fit an ellipsoid
    only 2-4x better than a plane; fruit caps, even 15 % visible, 9x and more (the rendered shipped scenes)."""
    size_margin: float = 0.25
    """A diameter beyond the species' range by more than this fraction is flagged size_outside_prior."""
    stem_width_px: int = 3
    """Rows at the top of a blob no wider than this (or a fifth of the blob) are its stem, not its skin
    (a stem is nearly a lemon's colour); they are left out of the shape fit."""
    hanging_fit: bool = True
    """Fruit hang on their stems: the fitted ellipsoid's polar axis stays vertical and only turns about
    it (see :func:`perception.fit.fit_ellipsoids`). False fits a freely turned ellipsoid."""
    equatorial_ratio_min: float | None = 0.85
    """Fitted equatorial axes more out of round than this are penalised (shipped fruit are 0.92-1.0; the
    line of sight's semi-axis is otherwise barely fixed by a visible cap). None: no such prior."""
    fit_max_points: int = 160
    """The shape fit uses an even subsample of at most this many surface points per fruit. Enough for a
    fruit 0.4-1.2 m away (a few hundred pixels); up close (0.2 m, thousands of pixels) the close look uses
    more (the wrist camera takes 1,500: docs/perception.md gives what they buy, at ~10x the fit's cost)."""
    free_space: FreeSpaceSettings = field(default_factory=FreeSpaceSettings)


def measure(detection: Detection, frame: Frame, priors: tuple[SpeciesPrior, ...] | list[SpeciesPrior],
            settings: MeasureSettings | None = None) -> Measurement:
    """Measure ``detection``; raises :class:`MeasurementError` when the pixels do not fix a fruit."""
    result = measure_all([detection], frame, priors, settings)[0]
    if isinstance(result, MeasurementError):
        raise result
    return result


def measure_all(detections: list[Detection], frame: Frame, priors: tuple[SpeciesPrior, ...] | list[SpeciesPrior],
                settings: MeasureSettings | None = None,
                cloud: FrameCloud | None = None) -> list[Measurement | MeasurementError]:
    """Measure every detection of one frame (the shape fits run batched); a MeasurementError in place
    of each blob whose pixels do not fix a fruit. ``cloud``: the frame's points, when already built."""
    settings = settings or MeasureSettings()
    out: list[Measurement | MeasurementError | None] = [None] * len(detections)
    points, keep = [], []
    for i, det in enumerate(detections):
        if not any(p.name == det.species for p in priors):
            out[i] = MeasurementError(f"no prior for species {det.species!r}")
            continue
        rows, cols = _skin_pixels(det, settings.stem_width_px)
        if len(rows) < settings.min_points:
            out[i] = MeasurementError(f"only {len(rows)} surface points")
            continue
        points.append(back_project(frame.depth_m, frame.intrinsic_cv, rows, cols))
        keep.append(i)
    spheres = fit_spheres(points)
    up_cam = frame.world_from_camera[:3, :3].T @ np.array([0.0, 0.0, 1.0])
    hanging = _hanging_frame(up_cam)
    fit_index = []
    for k, (i, sphere) in enumerate(zip(keep, spheres, strict=True)):
        if sphere is None:
            out[i] = MeasurementError("points do not fix a sphere")
        elif sphere.centre[2] <= 0 or sphere.radius_m > 0.5:
            out[i] = MeasurementError("fitted sphere is implausible (behind the camera or huge)")
        else:
            fit_index.append(k)
    aspects = {p.name: p.aspect_ratio for p in priors}
    ellipsoids = fit_ellipsoids(
        [points[k] for k in fit_index], [spheres[k] for k in fit_index],
        np.repeat(hanging[None], len(fit_index), axis=0),
        np.array([[spheres[k].radius_m, spheres[k].radius_m,
                   spheres[k].radius_m * aspects[detections[keep[k]].species]] for k in fit_index]).reshape(-1, 3),
        max_points=settings.fit_max_points, hanging=settings.hanging_fit,
        equatorial_ratio_min=settings.equatorial_ratio_min)
    if cloud is None and fit_index:
        cloud = FrameCloud(frame, settings.free_space)
    for k, ell in zip(fit_index, ellipsoids, strict=True):
        i = keep[k]
        out[i] = _finish(detections[i], frame, priors, settings, points[k], spheres[k], ell, up_cam, cloud)
    return out  # type: ignore[return-value]


def _finish(detection: Detection, frame: Frame, priors, settings: MeasureSettings, pts_cam: np.ndarray,
            sphere, ell, up_cam: np.ndarray, cloud: FrameCloud) -> Measurement:
    """Everything after the shape fit: size, box, volume, weight, visibility, free space, confidence."""
    prior = next(p for p in priors if p.name == detection.species)
    flags: list[str] = []
    if ell is None or not (ell.semi_axes_m.max() < 0.3 and ell.semi_axes_m.min() > 0.2 * ell.semi_axes_m.max()):
        # A patch too small or flat to fix three axes: fall back to the sphere, and say so.
        flags.append("sphere_fallback")
        centre_cam, axes, polar_index, rms = sphere.centre, np.full(3, sphere.radius_m), 2, sphere.rms_m
        rotation = np.eye(3)
    else:
        centre_cam, axes, rotation, rms = ell.centre, ell.semi_axes_m, ell.rotation, ell.rms_m
        # Fruit hang from their stems: the polar (stem) axis is the fitted axis nearest the vertical.
        polar_index = int(np.argmax(np.abs(ell.rotation.T @ up_cam)))
    equatorial_m = float(np.delete(axes, polar_index).max())
    diameter_m = 2.0 * equatorial_m
    dims = tuple(sorted((2.0 * float(x) for x in axes), reverse=True))
    volume_m3 = 4.0 / 3.0 * np.pi * float(np.prod(axes))
    centre_world = transform(frame.world_from_camera, centre_cam[None])[0]
    visible = _visible_fraction(detection.area_px, frame, centre_cam, rotation, axes)

    if detection.cut_by_border:
        flags.append("cut_by_border")
    if len(pts_cam) < 4 * settings.min_points:
        flags.append("few_points")
    lo = prior.diameter_min_m * (1.0 - settings.size_margin)
    hi = prior.diameter_max_m * (1.0 + settings.size_margin)
    if not lo <= diameter_m <= hi:
        flags.append("size_outside_prior")
    rotative = bool(rms <= settings.rotative_rms_fraction * equatorial_m)
    if not rotative:
        flags.append("poor_fit")
    if _plane_rms_m(pts_cam) < settings.min_curvature_evidence * rms:
        flags.append("flat")

    clearances = cloud.free_space(detection, centre_world, equatorial_m, outer_radius_m=float(np.max(axes)))
    weight_kg = volume_m3 * prior.density_kg_m3
    confidence = float(
        np.clip(visible, 0.0, 1.0) ** 0.5
        * detection.colour_score ** 0.25
        * float(np.exp(-rms / max(0.02 * equatorial_m, 1e-6)))
        * sphere.inlier_fraction
        * (0.5 if "size_outside_prior" in flags else 1.0)
    )
    return Measurement(
        species=prior.name,
        centre_world_m=tuple(float(v) for v in centre_world),
        diameter_m=float(diameter_m),
        dims_m=tuple(float(v) for v in dims),
        volume_m3=float(volume_m3),
        weight_kg=float(weight_kg),
        rotative=rotative,
        free_space=any(c.free for c in clearances),
        free_directions=clearances,
        confidence=confidence,
        visible_fraction=float(visible),
        fit_rms_m=float(rms),
        flags=tuple(flags),
    )


def _skin_pixels(detection: Detection, stem_width_px: int) -> tuple[np.ndarray, np.ndarray]:
    """The blob's pixels without the stem rising from its top: leading rows (from the top of the image,
    which the platform and wrist cameras hold level) that are no wider than ``stem_width_px`` or a fifth
    of the blob's widest row. A fruit's own apex rows are wider: a 15 px disc is 11 px wide one row down."""
    widths = detection.mask.sum(axis=1)
    narrow = widths <= max(stem_width_px, 0.2 * float(widths.max(initial=0)))
    first = int(np.argmin(narrow)) if not narrow.all() else 0
    rows, cols = np.nonzero(detection.mask[first:])
    return rows + first + detection.bbox_px[1], cols + detection.bbox_px[0]


def _plane_rms_m(points: np.ndarray) -> float:
    """RMS distance of ``points`` (N, 3) from their best-fitting plane (the smallest principal spread)."""
    centred = points - points.mean(axis=0)
    return float(np.sqrt(max(np.linalg.eigvalsh(centred.T @ centred / len(points))[0], 0.0)))


def _hanging_frame(up_cam: np.ndarray) -> np.ndarray:
    """A rotation whose third column is the world vertical (the starting guess of the stem axis)."""
    z = up_cam / np.linalg.norm(up_cam)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)


def _visible_fraction(area_px: int, frame: Frame, centre_cam: np.ndarray, rotation: np.ndarray,
                      semi_axes_m: np.ndarray) -> float:
    """Visible pixels over the area of the fitted shape's outline, unoccluded and uncropped.

    The outline of an ellipsoid seen by a pinhole camera is an ellipse: the image conic of the dual
    quadric ``Q* = T diag(a^2, 1) T^T`` is ``C* = K [I|0] Q* [I|0]^T K^T``, and an ellipse ``x^T C x = 0``
    with ``C = [[M, b], [b^T, f]]`` has area ``pi (-det C) / det(M)^(3/2)``: a few 3x3 operations instead
    of a ray test per pixel of the window.
    """
    k = frame.intrinsic_cv
    axes = np.asarray(semi_axes_m, dtype=float)
    if centre_cam[2] <= float(np.max(axes)):
        return 0.0
    t = np.eye(4)
    t[:3, :3] = rotation
    t[:3, 3] = centre_cam
    q_dual = t @ np.diag([axes[0] ** 2, axes[1] ** 2, axes[2] ** 2, -1.0]) @ t.T
    c_dual = k @ q_dual[:3, :3] @ k.T
    try:
        conic = np.linalg.inv(c_dual)
    except np.linalg.LinAlgError:
        return 0.0
    det_m = float(np.linalg.det(conic[:2, :2]))
    if det_m <= 0.0:  # not an ellipse (the shape reaches the camera plane)
        return 0.0
    area_px2 = float(np.pi * -np.linalg.det(conic) / det_m**1.5)
    if not np.isfinite(area_px2) or area_px2 <= 0.0:
        return 0.0
    return float(min(1.0, area_px / area_px2))
