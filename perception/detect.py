"""Find fruit blobs in an RGB-D frame with OpenCV: colour, depth edges, morphology, watershed.

Pipeline, per frame:

1. pixels whose chromaticity is near a species colour (``perception.colour``) and whose depth is valid;
2. cut along depth discontinuities, so a fruit in front of another separates from it;
3. morphological opening removes speckle (thin stems, single pixels on leaf edges);
4. connected components; each one is split by a distance-transform + watershed when it holds several
   round cores (touching fruit at the same depth);
5. blobs too small for the nearest plausible fruit at their depth, or elongated like a branch, go.

Only pixels are used: no segmentation mask, no body ids, no simulator truth.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import cv2
import numpy as np

from perception.colour import species_labels
from perception.types import Detection, Frame, SpeciesPrior

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class DetectorSettings:
    """Tuning of :func:`detect`; the defaults suit 640x480 frames of fruit 0.3-2 m away."""

    colour_tolerance: float = 0.09
    """Chromaticity distance at which a pixel stops matching a species colour."""
    max_range_m: float = 2.5
    """Ignore anything farther than this."""
    depth_edge_m: float = 0.012
    """A jump in depth larger than this between neighbouring pixels separates two surfaces..."""
    depth_edge_rel: float = 0.02
    """... or larger than this fraction of the depth, whichever is larger."""
    min_area_fraction: float = 0.04
    """Reject blobs smaller than this share of the smallest fruit's projected disc at the blob's depth."""
    min_pixels: int = 12
    """Reject blobs with fewer pixels than this whatever their depth."""
    core_fraction: float = 0.45
    """A watershed seed needs a distance-transform peak of this share of the smallest fruit's radius."""
    max_elongation: float = 3.5
    """Reject blobs whose bounding ellipse is more elongated than this (branches, stems)."""


def detect(frame: Frame, priors: tuple[SpeciesPrior, ...] | list[SpeciesPrior],
           settings: DetectorSettings | None = None) -> list[Detection]:
    """Fruit blobs in ``frame``, largest first. Never raises on a degenerate frame; it returns [] instead."""
    settings = settings or DetectorSettings()
    priors = tuple(priors)
    if not priors:
        return []
    depth = frame.depth_m
    valid = np.isfinite(depth) & (depth > 0) & (depth < settings.max_range_m)
    if not valid.any():
        return []
    labels, score = species_labels(frame.rgb, priors, settings.colour_tolerance)
    fruit = (labels >= 0) & valid & ~_depth_edges(depth, settings)
    if not fruit.any():
        return []
    focal = float(frame.intrinsic_cv[0, 0])
    r_min_m = min(pr.diameter_min_m for pr in priors) / 2.0

    detections: list[Detection] = []
    for s, prior in enumerate(priors):
        mask = (fruit & (labels == s)).astype(np.uint8)
        if not mask.any():
            continue
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3)))
        n, comp, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=4)
        for k in range(1, n):
            x, y, w, h, area = (int(v) for v in stats[k])
            if area < settings.min_pixels:
                continue
            sub = comp[y:y + h, x:x + w] == k
            z_med = float(np.median(depth[y:y + h, x:x + w][sub]))
            r_px = focal * r_min_m / z_med  # the smallest plausible fruit's radius in pixels here
            if area < settings.min_area_fraction * np.pi * r_px**2:
                continue
            for part in _split(sub, r_px, settings):
                blob = _to_detection(part, x, y, frame, prior, score, r_px, settings)
                if blob is not None:
                    detections.append(blob)
    detections.sort(key=lambda d: -d.area_px)
    return detections


def _depth_edges(depth: np.ndarray, settings: DetectorSettings) -> np.ndarray:
    """Pixels on the far side of a depth jump to a 4-neighbour (so the nearer surface keeps its rim)."""
    z = np.where(np.isfinite(depth), depth, 1e6).astype(np.float32)
    edge = np.zeros(z.shape, dtype=bool)
    limit = np.maximum(settings.depth_edge_m, settings.depth_edge_rel * z)
    for axis in (0, 1):
        for shift in (1, -1):
            neighbour = np.roll(z, shift, axis=axis)
            edge |= (z - neighbour) > limit  # this pixel lies behind its neighbour
    edge[0, :] = edge[-1, :] = False
    edge[:, 0] = edge[:, -1] = False
    # A fruit's own rim is never behind its neighbour, so only the occluded surface loses pixels.
    return edge


def _split(sub: np.ndarray, r_px: float, settings: DetectorSettings) -> list[np.ndarray]:
    """Split one connected blob into round parts by distance transform + watershed."""
    sub8 = sub.astype(np.uint8)
    dist = cv2.distanceTransform(np.pad(sub8, 1), cv2.DIST_L2, 5)[1:-1, 1:-1]
    peak_min = settings.core_fraction * r_px
    if dist.max() < peak_min:
        return [sub]
    k = max(3, int(round(0.8 * r_px)) | 1)
    local_max = (dist >= cv2.dilate(dist, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)))) & (dist >= peak_min)
    # Merge plateau pixels and near peaks: seeds are the components of the thresholded peak map.
    seeds = cv2.dilate(local_max.astype(np.uint8), cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3)))
    n_seeds, markers = cv2.connectedComponents(seeds)
    if n_seeds <= 2:  # background label + one core
        return [sub]
    markers = markers.astype(np.int32)
    markers[(sub8 == 0)] = n_seeds  # background gets its own label
    relief = cv2.cvtColor(255 - cv2.normalize(dist, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8),
                          cv2.COLOR_GRAY2BGR)
    cv2.watershed(relief, markers)
    parts = [(markers == m) & sub for m in range(1, n_seeds)]
    return [q for q in parts if q.any()]


def _to_detection(part: np.ndarray, x0: int, y0: int, frame: Frame, prior: SpeciesPrior, score: np.ndarray,
                  r_px: float, settings: DetectorSettings) -> Detection | None:
    part8 = part.view(np.uint8) if part.dtype == bool else part.astype(np.uint8)
    m = cv2.moments(part8, binaryImage=True)
    area = int(m["m00"])
    if area < max(settings.min_pixels, settings.min_area_fraction * np.pi * r_px**2):
        return None
    if area >= 5:  # the blob's second moments: the eigenvalues of its pixel covariance
        half_trace, diff = 0.5 * (m["mu20"] + m["mu02"]), 0.5 * (m["mu20"] - m["mu02"])
        spread = np.hypot(diff, m["mu11"])
        ev_small, ev_large = half_trace - spread, half_trace + spread
        if ev_small <= 1e-9 * area or np.sqrt(ev_large / ev_small) > settings.max_elongation:
            return None
    px, py, pw, ph = cv2.boundingRect(part8)
    bx, by, bw, bh = int(x0 + px), int(y0 + py), int(pw), int(ph)
    mask = np.ascontiguousarray(part[py:py + ph, px:px + pw])
    h, w = frame.height_px, frame.width_px
    cut = bx == 0 or by == 0 or bx + bw >= w or by + bh >= h
    return Detection(
        species=prior.name,
        mask=mask,
        bbox_px=(bx, by, bw, bh),
        colour_score=float(score[by:by + bh, bx:bx + bw][mask].mean()),
        cut_by_border=bool(cut),
    )
