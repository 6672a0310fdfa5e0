"""Frame in, measured fruit out: detection, measurement, species by colour and size, rejection.

This is what an episode calls after :func:`perception.capture.capture`. A blob that does not fit a
round fruit of a plausible size is dropped here (a branch stub, a leaf that caught the fruit's colour);
a blob that fits but is doubtful (cut by the border, few points) is kept with its flags.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field

import numpy as np

from perception.colour import chromaticity
from perception.detect import DetectorSettings, detect
from perception.free_space import FrameCloud, block_by_neighbours
from perception.measure import MeasurementError, MeasureSettings, measure_all
from perception.types import Detection, Frame, Measurement, SpeciesPrior

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Percept:
    """One fruit as perception sees it: the pixels it came from and what was measured."""

    detection: Detection
    measurement: Measurement


@dataclass(frozen=True)
class PerceptionSettings:
    detector: DetectorSettings = field(default_factory=DetectorSettings)
    measure: MeasureSettings = field(default_factory=MeasureSettings)
    reject_size_factor: float = 0.45
    """Drop blobs whose diameter lies further than this fraction outside every species' range."""


def perceive_frame(frame: Frame, priors: tuple[SpeciesPrior, ...] | list[SpeciesPrior],
                   settings: PerceptionSettings | None = None) -> list[Percept]:
    """Every fruit found in ``frame``, nearest first. Never raises on a degenerate frame."""
    settings = settings or PerceptionSettings()
    priors = tuple(priors)
    out: list[Percept] = []
    detections = detect(frame, priors, settings.detector)
    if not detections:
        return []
    cloud = FrameCloud(frame, settings.measure.free_space)
    for det, m in zip(detections, measure_all(detections, frame, priors, settings.measure, cloud), strict=True):
        q = _accept(det, m, frame, priors, settings)
        if q is not None:
            out.append(q)
    out = _merge_split_blobs(out, frame, priors, settings, cloud)
    out = _neighbours_are_solid(out, settings)
    cam = frame.world_from_camera[:3, 3]
    out.sort(key=lambda p: float(np.linalg.norm(np.asarray(p.measurement.centre_world_m) - cam)))
    return out


def same_fruit(a: Measurement, b: Measurement) -> bool:
    """Two measurements are one fruit: their centres lie within half the smaller diameter.

    Distinct fruit cannot be closer than about one diameter (their surfaces would intersect), while two
    looks at one fruit (two cameras, or two blobs of it either side of a leaf) agree to millimetres.
    """
    gap = float(np.linalg.norm(np.subtract(a.centre_world_m, b.centre_world_m)))
    return gap < 0.5 * min(a.diameter_m, b.diameter_m)


def view_quality(q: Percept) -> float:
    """How much a percept is worth trusting, to choose between two views of one fruit.

    The confidence already rewards visibility and a tight fit; a fruit cut by the image border may be
    larger than it looks, so such a view loses to any whole one.
    """
    m = q.measurement
    return float(m.confidence) * (0.25 if "cut_by_border" in m.flags else 1.0)


def sees_past(frame: Frame, centre_world_m, radius_m: float, margin_m: float = 0.02) -> bool | None:
    """Whether ``frame`` looks through the place a fruit of ``radius_m`` at ``centre_world_m`` would fill.

    True: the depth at the centre's pixel (median of a patch half the fruit's apparent radius across) lies
    beyond the fruit's back by more than ``margin_m``, so it is not there any more. False: something is
    at or in front of it (the fruit, or a leaf hiding it). None: the place is outside the view or behind
    the camera, so the frame cannot tell.
    """
    camera_from_world = np.linalg.inv(frame.world_from_camera)
    p = camera_from_world[:3, :3] @ np.asarray(centre_world_m, dtype=float) + camera_from_world[:3, 3]
    if p[2] <= radius_m:
        return None
    k = frame.intrinsic_cv
    u, v = k[0, 0] * p[0] / p[2] + k[0, 2], k[1, 1] * p[1] / p[2] + k[1, 2]
    half = max(1, int(0.5 * radius_m * k[0, 0] / p[2]))
    h, w = frame.depth_m.shape
    col, row = int(round(u)), int(round(v))
    if not (half <= col < w - half and half <= row < h - half):
        return None
    depth = float(np.median(frame.depth_m[row - half:row + half + 1, col - half:col + half + 1]))
    return bool(depth > p[2] + radius_m + margin_m)


def _accept(det: Detection, m: Measurement | MeasurementError, frame: Frame, priors: tuple[SpeciesPrior, ...],
            settings: PerceptionSettings) -> Percept | None:
    """Keep a measured blob if it is a plausible fruit, with its species settled by colour and size."""
    if isinstance(m, MeasurementError):
        log.debug("dropped a blob at %s: %s", det.bbox_px, m)
        return None
    if not m.rotative:
        log.debug("dropped a blob at %s: not round (rms %.4f m)", det.bbox_px, m.fit_rms_m)
        return None
    if "flat" in m.flags:
        log.debug("dropped a blob at %s: flat, not a fruit's curved surface", det.bbox_px)
        return None
    chosen = _species_by_size(det, m, frame, priors, settings)
    if chosen is None:
        log.debug("dropped a blob at %s: diameter %.4f m fits no species", det.bbox_px, m.diameter_m)
        return None
    if chosen.name != m.species:
        det = dataclasses.replace(det, species=chosen.name)
        flags = tuple(f for f in m.flags if f != "size_outside_prior")
        m = dataclasses.replace(m, species=chosen.name, weight_kg=m.volume_m3 * chosen.density_kg_m3, flags=flags)
    return Percept(det, m)


def _merge_split_blobs(percepts: list[Percept], frame: Frame, priors: tuple[SpeciesPrior, ...],
                       settings: PerceptionSettings, cloud: FrameCloud) -> list[Percept]:
    """One fruit split into several blobs (by a leaf, a stem or the watershed) becomes one percept.

    Blobs whose fitted fruit coincide (:func:`same_fruit`) are joined pixel-wise and measured again
    from all their pixels; if the joined blob does not measure, the best of the parts stays.
    """
    groups: list[list[Percept]] = []
    for q in sorted(percepts, key=lambda q: -q.detection.area_px):
        home = next((g for g in groups if g[0].measurement.species == q.measurement.species
                     and same_fruit(g[0].measurement, q.measurement)), None)
        if home is None:
            groups.append([q])
        else:
            home.append(q)
    out = [g[0] for g in groups if len(g) == 1]
    split = [g for g in groups if len(g) > 1]
    if split:
        joined = [join_detections([q.detection for q in g]) for g in split]
        measured = measure_all(joined, frame, priors, settings.measure, cloud)
        for group, det, m in zip(split, joined, measured, strict=True):
            q = _accept(det, m, frame, priors, settings)
            out.append(q if q is not None else max(group, key=view_quality))
    return out


def _neighbours_are_solid(percepts: list[Percept], settings: PerceptionSettings) -> list[Percept]:
    """Free space with every other fruit of the frame as a solid ball (its hidden side blocks the hand too)."""
    if len(percepts) < 2:
        return percepts
    balls = [(np.asarray(q.measurement.centre_world_m), 0.5 * max(q.measurement.dims_m)) for q in percepts]
    out = []
    for i, q in enumerate(percepts):
        m = q.measurement
        directions = block_by_neighbours(m.free_directions, balls[i][0], 0.5 * m.diameter_m,
                                         balls[:i] + balls[i + 1:], settings.measure.free_space)
        if directions != m.free_directions:
            m = dataclasses.replace(m, free_directions=directions, free_space=any(c.free for c in directions))
            q = Percept(q.detection, m)
        out.append(q)
    return out


def join_detections(parts: list[Detection]) -> Detection:
    """The union of several blobs of one species as one detection (bounding box, mask, mean score)."""
    x0 = min(d.bbox_px[0] for d in parts)
    y0 = min(d.bbox_px[1] for d in parts)
    x1 = max(d.bbox_px[0] + d.bbox_px[2] for d in parts)
    y1 = max(d.bbox_px[1] + d.bbox_px[3] for d in parts)
    mask = np.zeros((y1 - y0, x1 - x0), dtype=bool)
    for d in parts:
        x, y, w, h = d.bbox_px
        mask[y - y0:y - y0 + h, x - x0:x - x0 + w] |= d.mask
    area = sum(d.area_px for d in parts)
    score = sum(d.colour_score * d.area_px for d in parts) / max(area, 1)
    return Detection(species=parts[0].species, mask=mask, bbox_px=(x0, y0, x1 - x0, y1 - y0),
                     colour_score=float(score), cut_by_border=any(d.cut_by_border for d in parts))


def _species_by_size(det: Detection, m: Measurement, frame: Frame, priors: tuple[SpeciesPrior, ...],
                     settings: PerceptionSettings) -> SpeciesPrior | None:
    """Among species whose colour matches the blob, the one whose size range best explains the diameter."""
    x, y, w, h = det.bbox_px
    mean_rgb = frame.rgb[y:y + h, x:x + w][det.mask].astype(np.float32).mean(axis=0)
    mean_chroma, _ = chromaticity(mean_rgb)
    tol = settings.detector.colour_tolerance
    candidates = []
    for prior in priors:
        ref, _ = chromaticity(np.asarray(prior.colour_rgb, dtype=np.float32))
        colour_dist = float(np.linalg.norm(mean_chroma - ref))
        if colour_dist > tol and prior.name != det.species:
            continue
        lo, hi = prior.diameter_min_m, prior.diameter_max_m
        outside = max(0.0, lo - m.diameter_m, m.diameter_m - hi) / max(hi - lo, 1e-3)
        size_excess = max(0.0, lo - m.diameter_m, m.diameter_m - hi) / hi
        if size_excess > settings.reject_size_factor:
            continue
        candidates.append((outside, colour_dist, prior))
    if not candidates:
        return None
    candidates.sort(key=lambda c: (c[0], c[1]))
    return candidates[0][2]
