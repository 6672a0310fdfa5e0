"""Colour similarity that survives shading: compare chromaticity, not raw RGB.

Diffuse shading scales a surface's red, green and blue together, so the chromaticity r/(r+g+b),
g/(r+g+b) of a fruit stays put from its lit side to its shaded side, while a brown branch (the same hue
as an orange, but with more blue) and green leaves sit elsewhere. Pixels too dark to have a reliable
chromaticity, or too grey (specular highlights, bark), match nothing.
"""

from __future__ import annotations

import functools

import numpy as np

from perception.types import SpeciesPrior

MIN_BRIGHTNESS = 18.0
"""Sum of the three 8-bit channels below which a pixel is too dark to classify."""


def chromaticity(rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(..., 2) chromaticity (r, g) of 8-bit or 0..1 RGB, and the channel sum."""
    x = rgb.astype(np.float32)
    total = x.sum(axis=-1)
    safe = np.maximum(total, 1e-6)
    return np.stack([x[..., 0] / safe, x[..., 1] / safe], axis=-1), total


def colour_distance(rgb: np.ndarray, colour_rgb) -> np.ndarray:
    """(...) chromaticity distance of each pixel of ``rgb`` from ``colour_rgb`` (0..1 channels)."""
    chroma, _ = chromaticity(rgb)
    ref, _ = chromaticity(np.asarray(colour_rgb, dtype=np.float32))
    return np.linalg.norm(chroma - ref, axis=-1)


_BITS = 5
"""Bits kept per channel for the lookup table (32,768 colours; chromaticity resolution ~1/100)."""


def species_lut(priors: tuple[SpeciesPrior, ...], tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    """Label and score for every quantised colour, so labelling a frame is one table lookup per pixel."""
    levels = np.arange(1 << _BITS, dtype=np.float32) * (256 >> _BITS) + (128 >> _BITS)
    r, g, b = np.meshgrid(levels, levels, levels, indexing="ij")
    labels, score = _classify(np.stack([r, g, b], axis=-1).reshape(-1, 3), priors, tolerance)
    return labels, score


def _classify(rgb: np.ndarray, priors: tuple[SpeciesPrior, ...], tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    chroma, total = chromaticity(rgb)
    labels = np.full(chroma.shape[:-1], -1, dtype=np.int16)
    best = np.full(chroma.shape[:-1], np.inf, dtype=np.float32)
    for i, prior in enumerate(priors):
        ref, _ = chromaticity(np.asarray(prior.colour_rgb, dtype=np.float32))
        dist = np.linalg.norm(chroma - ref, axis=-1)
        closer = dist < best
        best[closer] = dist[closer]
        labels[closer] = i
    ok = (best < tolerance) & (total > MIN_BRIGHTNESS)
    labels[~ok] = -1
    score = np.clip(1.0 - best / tolerance, 0.0, 1.0).astype(np.float32)
    score[~ok] = 0.0
    return labels, score


def species_labels(rgb: np.ndarray, priors: tuple[SpeciesPrior, ...], tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    """Per pixel: the index of the nearest species colour within ``tolerance`` (-1 for none) and its score.

    ``score`` is 1 at the prior's chromaticity and falls linearly to 0 at ``tolerance``.
    """
    lut_labels, lut_score = _cached_lut(tuple(priors), float(tolerance))
    shift = 8 - _BITS
    q = rgb >> shift
    index = (q[..., 0].astype(np.int32) << (2 * _BITS)) | (q[..., 1].astype(np.int32) << _BITS) | q[..., 2]
    return lut_labels[index], lut_score[index]


@functools.lru_cache(maxsize=8)
def _cached_lut(priors: tuple[SpeciesPrior, ...], tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    return species_lut(priors, tolerance)
