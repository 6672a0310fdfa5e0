"""Fuzzy c-means discretization of the continuous attributes a1 (shape), a2 (weight), a3 (volume).

Each attribute gets three clusters fitted with scikit-fuzzy's ``cmeans`` (fuzzifier m = 2) on the
object space of :mod:`strategy.object_space`, on features chosen so that distances mean something:

- a1 shape: the Zingg (1935) ratios of the sorted box extents a >= b >= c: (b/a, c/b), both in (0, 1].
  Rods have a small b/a, discs a small c/b, spheres and cubes both near 1. The centres are named by
  shape: slender = the centre with the smallest b/a; flat = of the other two, the one with the smallest
  c/b; compact = the remaining one. Which shape gets which class number is the model's ``a1_order``
  (:mod:`strategy.a1_order`; default ``"table"``: 0 compact, 1 flat, 2 slender).
- a2 weight and a3 volume: log10 of kg and m^3. Everyday objects span four decades (a 0.4 g pill to an
  8 kg melon); on a linear scale two of three clusters would go to a handful of heavy objects. Centres
  sorted descending: 0 heavy / large, 1 medium, 2 light / small.

An object's class is its highest-membership cluster, which for c-means is the nearest centre. The
initial partition comes from the ``numpy.random.Generator`` passed in (never ``cmeans(seed=...)``,
which reseeds NumPy's global generator).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import skfuzzy

from strategy.a1_order import DEFAULT_A1_ORDER, class_names

FUZZIFIER = 2.0
N_CLASSES = 3


def shape_features(dims_m: np.ndarray) -> np.ndarray:
    """(..., 3) extents in any order -> (..., 2) Zingg ratios (b/a, c/b)."""
    d = np.sort(np.asarray(dims_m, dtype=np.float64), axis=-1)[..., ::-1]
    return np.stack([d[..., 1] / d[..., 0], d[..., 2] / d[..., 1]], axis=-1)


def log_feature(value: np.ndarray) -> np.ndarray:
    """(...,) positive quantity -> (..., 1) log10."""
    return np.log10(np.asarray(value, dtype=np.float64))[..., None]


def memberships(features: np.ndarray, centres: np.ndarray, m: float = FUZZIFIER) -> np.ndarray:
    """Fuzzy c-means memberships (..., C) of feature vectors (..., F) to centres (C, F)."""
    d = np.linalg.norm(features[..., None, :] - centres, axis=-1)
    d = np.maximum(d, 1e-12)
    inv = d ** (-2.0 / (m - 1.0))
    return inv / inv.sum(axis=-1, keepdims=True)


def fit_centres(features: np.ndarray, rng: np.random.Generator, m: float = FUZZIFIER) -> tuple[np.ndarray, float]:
    """Three c-means centres (3, F) of (N, F) features, and the fuzzy partition coefficient."""
    data = np.asarray(features, dtype=np.float64).T  # scikit-fuzzy wants (features, samples)
    init = rng.random((N_CLASSES, data.shape[1]))
    init /= init.sum(axis=0, keepdims=True)
    centres, _, _, _, _, _, fpc = skfuzzy.cmeans(data, N_CLASSES, m, error=1e-9, maxiter=2000, init=init)
    return np.asarray(centres), float(fpc)


def order_shape_centres(centres: np.ndarray, a1_order: str = DEFAULT_A1_ORDER) -> np.ndarray:
    """Reorder (3, 2) Zingg centres into a1 class order (see :mod:`strategy.a1_order`)."""
    slender = int(np.argmin(centres[:, 0]))
    rest = [i for i in range(3) if i != slender]
    flat = min(rest, key=lambda i: centres[i, 1])
    compact = next(i for i in rest if i != flat)
    index = {"slender": slender, "flat": flat, "compact": compact}
    return centres[[index[name] for name in class_names(a1_order)]]


def order_descending(centres: np.ndarray) -> np.ndarray:
    """Reorder (3, 1) centres from the largest value to the smallest (heavy..light, large..small)."""
    return centres[np.argsort(-centres[:, 0], kind="stable")]


@dataclass(frozen=True)
class Discretizer:
    """Fitted centres of a1, a2, a3 in class order, and the partition coefficients of the fits."""

    shape_centres: np.ndarray
    """(3, 2) Zingg centres of a1 = 0, 1, 2, in the order ``a1_order`` names them."""
    weight_centres: np.ndarray
    volume_centres: np.ndarray
    partition_coefficients: dict[str, float]
    a1_order: str = DEFAULT_A1_ORDER

    def __post_init__(self) -> None:
        class_names(self.a1_order)  # ValueError for an unknown reading
        for name, cols in (("shape_centres", 2), ("weight_centres", 1), ("volume_centres", 1)):
            c = np.ascontiguousarray(getattr(self, name), dtype=np.float64)
            if c.shape != (N_CLASSES, cols) or not np.all(np.isfinite(c)):
                raise ValueError(f"{name} must be finite, shape ({N_CLASSES}, {cols})")
            object.__setattr__(self, name, c)

    def memberships(self, dims_m: np.ndarray, weight_kg: np.ndarray, volume_m3: np.ndarray) -> dict[str, np.ndarray]:
        """Memberships of each of a1, a2, a3 in its three classes (class order)."""
        return {
            "a1": memberships(shape_features(dims_m), self.shape_centres),
            "a2": memberships(log_feature(weight_kg), self.weight_centres),
            "a3": memberships(log_feature(volume_m3), self.volume_centres),
        }

    def classes(self, dims_m: np.ndarray, weight_kg: np.ndarray, volume_m3: np.ndarray) -> dict[str, np.ndarray]:
        """Classes 0..2 of a1, a2, a3: the nearest centre (= highest membership)."""
        def nearest(features: np.ndarray, centres: np.ndarray) -> np.ndarray:
            return np.argmin(((features[..., None, :] - centres) ** 2).sum(axis=-1), axis=-1)

        return {
            "a1": nearest(shape_features(dims_m), self.shape_centres),
            "a2": nearest(log_feature(weight_kg), self.weight_centres),
            "a3": nearest(log_feature(volume_m3), self.volume_centres),
        }

    def to_dict(self) -> dict:
        return {"fuzzifier": FUZZIFIER,
                "a1_features": "Zingg ratios (b/a, c/b) of the sorted box extents a >= b >= c",
                "a1_order": self.a1_order,
                "a1_classes": list(class_names(self.a1_order)),
                "a1_centres": self.shape_centres.tolist(),
                "a2_features": "log10(mass_kg)",
                "a2_centres_heavy_medium_light": self.weight_centres.tolist(),
                "a3_features": "log10(volume_m3)",
                "a3_centres_large_medium_small": self.volume_centres.tolist(),
                "partition_coefficients": self.partition_coefficients}

    @classmethod
    def from_dict(cls, doc: dict) -> Discretizer:
        a1_order = str(doc["a1_order"])
        if list(doc["a1_classes"]) != list(class_names(a1_order)):
            raise ValueError(f"a1_classes {doc['a1_classes']} do not match a1_order {a1_order!r}")
        return cls(np.asarray(doc["a1_centres"], dtype=np.float64),
                   np.asarray(doc["a2_centres_heavy_medium_light"], dtype=np.float64),
                   np.asarray(doc["a3_centres_large_medium_small"], dtype=np.float64),
                   {str(k): float(v) for k, v in doc["partition_coefficients"].items()}, a1_order)


def fit(dims_m: np.ndarray, weight_kg: np.ndarray, volume_m3: np.ndarray, rng: np.random.Generator,
        a1_order: str = DEFAULT_A1_ORDER) -> Discretizer:
    """Fit the three attributes' centres on an object space (N objects); a1 numbered by ``a1_order``."""
    class_names(a1_order)
    shape, fpc1 = fit_centres(shape_features(dims_m), rng)
    weight, fpc2 = fit_centres(log_feature(weight_kg), rng)
    volume, fpc3 = fit_centres(log_feature(volume_m3), rng)
    return Discretizer(order_shape_centres(shape, a1_order), order_descending(weight), order_descending(volume),
                       {"a1": fpc1, "a2": fpc2, "a3": fpc3}, a1_order)
