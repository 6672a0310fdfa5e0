"""The object space the fuzzy c-means discretizer is fitted on: everyday objects plus orchard fruit.

The paper clusters 251 everyday objects (pencils, bottles, golf balls, apples, coins, handles...).
Class boundaries are relative to that population, so the space must span what a hand meets: from
a 0.4 g pill to an 8 kg watermelon, coins and sheets to broom handles. Fitted on fruit alone, c-means
would split the orchard's own apples into "heavy", "medium" and "light"; fitted on everyday objects
alone, fruit would sit on a class boundary. So the space is:

- ``data/everyday_objects.csv``: 108 objects of published (standards, datasheets) or typical size
  and mass, each row with its source; "(unverified)" marks typical values not checked against one;
- ``data/fruit_population.csv``: fruit drawn from the shipped scenarios' distributions (apple,
  orange, lemon; ``scenarios/*.toml``) and the mandarin of FRUIT_FACTS, written by
  ``python -m strategy.object_space`` with a fixed seed so the shipped file is reproducible.

Each object is its approximating box (three extents, any order) with a mass and a volume. Volume is
the shape's own: ellipsoid pi/6 abc, cylinder pi/4 abc (a cylinder inscribed in its box), box abc.
"""

from __future__ import annotations

import csv
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parent / "data"
EVERYDAY_CSV = DATA / "everyday_objects.csv"
FRUIT_CSV = DATA / "fruit_population.csv"
FRUIT_SEED = 20240501
FRUIT_PER_SPECIES = 25
_SHAPE_FILL = {"ellipsoid": np.pi / 6.0, "cylinder": np.pi / 4.0, "box": 1.0}


@dataclass(frozen=True)
class ObjectSpace:
    """N objects: names, box extents (N, 3) in metres, masses (N,) in kg, volumes (N,) in m^3."""

    names: tuple[str, ...]
    dims_m: np.ndarray
    mass_kg: np.ndarray
    volume_m3: np.ndarray
    is_fruit: np.ndarray


def _read(path: Path) -> list[dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


def load(everyday: Path = EVERYDAY_CSV, fruit: Path = FRUIT_CSV) -> ObjectSpace:
    """The shipped object space (everyday objects first, then fruit)."""
    names, dims, mass, volume, is_fruit = [], [], [], [], []
    for path, fruit_flag in ((everyday, False), (fruit, True)):
        for row in _read(path):
            d = (float(row["length_m"]), float(row["width_m"]), float(row["height_m"]))
            names.append(row["name"])
            dims.append(d)
            mass.append(float(row["mass_kg"]))
            volume.append(_SHAPE_FILL[row["shape"]] * d[0] * d[1] * d[2])
            is_fruit.append(fruit_flag)
    return ObjectSpace(tuple(names), np.asarray(dims), np.asarray(mass), np.asarray(volume),
                       np.asarray(is_fruit))


def _truncated_normal(rng: np.random.Generator, mean: float, std: float, low: float, high: float) -> float:
    while True:
        x = rng.normal(mean, std)
        if low <= x <= high:
            return float(x)


@dataclass(frozen=True)
class FruitModel:
    """A species as the scenarios describe it: equatorial diameter, polar/equatorial and minor/major ratios."""

    name: str
    diameter_m: tuple[float, float, float, float]  # mean, std, min, max
    aspect: tuple[float, float]  # polar / equatorial diameter, uniform
    equatorial: tuple[float, float]  # minor / major equatorial diameter, uniform
    density_kg_m3: tuple[float, float, float, float] | None
    linear_mass: tuple[float, float, float] | None = None  # intercept_kg, slope_kg_per_m, noise_kg


FRUIT_MODELS: tuple[FruitModel, ...] = (
    # scenarios/apple.toml
    FruitModel("apple", (0.073, 0.008, 0.0587, 0.0925), (0.88, 1.0), (0.95, 1.0), (840.0, 30.0, 700.0, 880.0)),
    # scenarios/citrus.toml (orange mass: Mendez et al. 2019 regression)
    FruitModel("orange", (0.070, 0.007, 0.056, 0.088), (0.90, 0.98), (0.92, 1.0), None, (-0.2128, 5.344, 0.008)),
    FruitModel("lemon", (0.056, 0.003, 0.051, 0.061), (1.2, 1.4), (0.95, 1.0), (950.0, 40.0, 850.0, 1050.0)),
    # FRUIT_FACTS: mandarins >= 45 mm (to 70 mm), specific gravity 0.97, sphericity 0.93-0.97 (oblate)
    FruitModel("mandarin", (0.058, 0.006, 0.045, 0.070), (0.80, 0.92), (0.95, 1.0), (970.0, 20.0, 920.0, 1020.0)),
)


def draw_fruit(rng: np.random.Generator, per_species: int = FRUIT_PER_SPECIES) -> list[dict[str, object]]:
    """Fruit rows (name, shape, extents, mass) drawn from :data:`FRUIT_MODELS`."""
    rows: list[dict[str, object]] = []
    for model in FRUIT_MODELS:
        for i in range(per_species):
            d = _truncated_normal(rng, *model.diameter_m)
            d_minor = d * rng.uniform(*model.equatorial)
            polar = d * rng.uniform(*model.aspect)
            volume = np.pi / 6.0 * d * d_minor * polar
            if model.linear_mass is not None:
                intercept, slope, noise = model.linear_mass
                mass = max(intercept + slope * d + rng.normal(0.0, noise), 0.02)
            else:
                mass = _truncated_normal(rng, *model.density_kg_m3) * volume
            rows.append({"name": f"{model.name} {i + 1}", "shape": "ellipsoid", "length_m": round(d, 5),
                         "width_m": round(d_minor, 5), "height_m": round(polar, 5), "mass_kg": round(mass, 5),
                         "rotative": 1, "source": f"drawn from the {model.name} distribution (seed {FRUIT_SEED})"})
    return rows


def write_fruit_csv(path: Path = FRUIT_CSV, seed: int = FRUIT_SEED) -> None:
    rows = draw_fruit(np.random.default_rng(seed))
    with path.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


if __name__ == "__main__":
    write_fruit_csv(Path(sys.argv[1]) if len(sys.argv) > 1 else FRUIT_CSV)
