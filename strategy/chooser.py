"""The grasp chooser the robot calls: continuous attributes -> classes -> reduct -> PNN -> ranked configurations.

This is the paper's on-line section. ``GraspChooser.load()`` reads the shipped default model;
``choose`` ranks all six configurations by the PNN's class scores (log space, so even a far class has a
finite, ordered score) and says why: the minimal rough-set rule that matches the object, or, when none
does, the nearest training patterns. The episode loop tries the configurations in this order.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from strategy import model_io
from strategy.model import StrategyModel
from strategy.tables import CONFIGURATIONS


@dataclass(frozen=True)
class ObjectAttributes:
    """What perception measures about one fruit (or object), in SI units."""

    dims_m: tuple[float, float, float]
    """The three extents of the approximating box, any order."""
    weight_kg: float
    volume_m3: float
    rotative: bool
    """a4: has a surface of revolution."""
    free_space: bool
    """a5: enough free space around it for the fingers."""

    def __post_init__(self) -> None:
        if len(self.dims_m) != 3:
            raise ValueError(f"dims_m needs three extents, got {len(self.dims_m)}")
        for name, value in (("dims_m", min(self.dims_m)), ("dims_m", max(self.dims_m)),
                            ("weight_kg", self.weight_kg), ("volume_m3", self.volume_m3)):
            if not (isinstance(value, int | float | np.floating) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be finite and > 0, got {value!r}")


class Ranking(NamedTuple):
    configurations: tuple[int, ...]
    """All six configurations, best first."""
    posteriors: tuple[float, ...]
    """The PNN's posterior of each configuration above (0 for a configuration the table never uses)."""
    classes: dict[str, int]
    """The discrete attributes a1..a5."""
    reason: str


class GraspChooser:
    """Ranks grasp configurations for measured objects with a trained :class:`StrategyModel`."""

    def __init__(self, model: StrategyModel) -> None:
        self.model = model
        d = model.discretizer
        # plain floats: for three centres Python arithmetic beats numpy's per-call overhead
        self._shape_c = [tuple(c) for c in d.shape_centres.tolist()]
        self._weight_c = d.weight_centres[:, 0].tolist()
        self._volume_c = d.volume_centres[:, 0].tolist()
        self._reduct = model.reduct
        self._configs = list(model.pnn.classes)
        self._missing = tuple(c for c in CONFIGURATIONS if c not in model.pnn.classes)

    @classmethod
    def load(cls, path: str | os.PathLike | None = None) -> GraspChooser:
        """The shipped default model, or the model file at ``path``."""
        return cls(model_io.load(model_io.DEFAULT_MODEL if path is None else path))

    def discretize(self, attrs: ObjectAttributes) -> dict[str, int]:
        """a1..a3 by nearest fuzzy c-means centre, a4/a5 from the booleans."""
        a, b, c = sorted(attrs.dims_m, reverse=True)
        ba, cb = b / a, c / b
        shape = [(ba - u) ** 2 + (cb - v) ** 2 for u, v in self._shape_c]
        weight = [abs(w - math.log10(attrs.weight_kg)) for w in self._weight_c]
        volume = [abs(w - math.log10(attrs.volume_m3)) for w in self._volume_c]
        return {
            "a1": shape.index(min(shape)),
            "a2": weight.index(min(weight)),
            "a3": volume.index(min(volume)),
            "a4": int(bool(attrs.rotative)),
            "a5": int(bool(attrs.free_space)),
        }

    def choose_classes(self, classes: dict[str, int], explain: bool = True) -> Ranking:
        """Rank the configurations for already-discrete attributes."""
        x = np.array([classes[a] for a in self._reduct], dtype=np.float64)
        scores = self.model.pnn.log_scores(x).tolist()
        order = sorted(range(len(scores)), key=lambda i: -scores[i])  # stable: ties -> lower configuration
        top = scores[order[0]]
        weights = [math.exp(scores[i] - top) for i in order]
        total = sum(weights)
        configurations = tuple(self._configs[i] for i in order) + self._missing
        probs = tuple(w / total for w in weights) + (0.0,) * len(self._missing)
        reason = self.explain(classes) if explain else ""
        return Ranking(configurations, probs, dict(classes), reason)

    def choose(self, attrs: ObjectAttributes, explain: bool = True) -> Ranking:
        """Continuous attributes -> ranked configurations with posteriors, classes and reason."""
        return self.choose_classes(self.discretize(attrs), explain)

    def explain(self, classes: dict[str, int], nearest: int = 3) -> str:
        """The matching minimal rules, else the nearest training patterns."""
        matching = [r for r in self.model.rules if r.matches(classes)]
        if matching:
            return "; ".join(f"rule {r} (samples {', '.join(r.support)})" for r in matching)
        t = self.model.table
        x = np.array([classes[a] for a in t.attributes])
        dist = np.sqrt(((t.values - x) ** 2).sum(axis=1))
        idx = np.argsort(dist, kind="stable")[:nearest]
        parts = [f"sample {t.samples[i]} ({', '.join(f'{a}={v}' for a, v in zip(t.attributes, t.values[i], strict=True))})"
                 f" -> {int(t.decisions[i])} at distance {dist[i]:.2f}" for i in idx]
        return "no rule matches; nearest patterns: " + "; ".join(parts)
