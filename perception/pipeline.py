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
from perception.measure import MeasurementError, MeasureSettings, measure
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
    for det in detect(frame, priors, settings.detector):
        try:
            m = measure(det, frame, priors, settings.measure)
        except MeasurementError as exc:
            log.debug("dropped a blob at %s: %s", det.bbox_px, exc)
            continue
        if not m.rotative:
            log.debug("dropped a blob at %s: not round (rms %.4f m)", det.bbox_px, m.fit_rms_m)
            continue
        chosen = _species_by_size(det, m, frame, priors, settings)
        if chosen is None:
            log.debug("dropped a blob at %s: diameter %.4f m fits no species", det.bbox_px, m.diameter_m)
            continue
        if chosen.name != m.species:
            det = dataclasses.replace(det, species=chosen.name)
            flags = tuple(f for f in m.flags if f != "size_outside_prior")
            m = dataclasses.replace(m, species=chosen.name, weight_kg=m.volume_m3 * chosen.density_kg_m3,
                                    flags=flags)
        out.append(Percept(det, m))
    cam = frame.world_from_camera[:3, 3]
    out.sort(key=lambda p: float(np.linalg.norm(np.asarray(p.measurement.centre_world_m) - cam)))
    return out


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
