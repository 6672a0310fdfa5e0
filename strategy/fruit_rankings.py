"""What a model chooses for the orchard's fruit: every shipped fruit through ``GraspChooser``, grouped.

Run ``python -m strategy.fruit_rankings [MODEL.json ...]`` (default: the shipped model) to print, per
species of ``data/fruit_population.csv`` (drawn from the shipped scenarios' distributions) and with
free space a5 = 0 and 1, the discrete classes the fruit get, how many fruit get them, and the
configuration ranking with the PNN posteriors. docs/strategy.md quotes this output.
"""

from __future__ import annotations

import sys
from collections import Counter
from typing import NamedTuple

import numpy as np

from strategy import object_space
from strategy.chooser import GraspChooser, ObjectAttributes


class SpeciesRanking(NamedTuple):
    species: str
    free_space: bool
    classes: tuple[int, ...]
    """(a1, a2, a3, a4, a5)."""
    count: int
    configurations: tuple[int, ...]
    posteriors: tuple[float, ...]


def fruit_attributes() -> list[tuple[str, ObjectAttributes, ObjectAttributes]]:
    """(species, attributes with no free space, with free space) of every shipped fruit."""
    space = object_space.load()
    out = []
    for name, dims, mass, volume, is_fruit in zip(space.names, space.dims_m, space.mass_kg, space.volume_m3,
                                                  space.is_fruit, strict=True):
        if not is_fruit:
            continue
        species = name.rsplit(" ", 1)[0]
        d = tuple(float(v) for v in dims)
        out.append((species, ObjectAttributes(d, float(mass), float(volume), True, False),
                    ObjectAttributes(d, float(mass), float(volume), True, True)))
    return out


def rankings(chooser: GraspChooser) -> tuple[SpeciesRanking, ...]:
    """Per species, free space and class vector: the count of fruit and the ranking they get."""
    groups: Counter = Counter()
    for species, closed, free in fruit_attributes():
        for attrs in (closed, free):
            c = chooser.discretize(attrs)
            groups[(species, attrs.free_space, tuple(c[a] for a in ("a1", "a2", "a3", "a4", "a5")))] += 1
    out = []
    for (species, free_space, classes), count in sorted(groups.items()):
        r = chooser.choose_classes(dict(zip(("a1", "a2", "a3", "a4", "a5"), classes, strict=True)), explain=False)
        out.append(SpeciesRanking(species, free_space, classes, count, r.configurations,
                                  tuple(float(np.round(p, 3)) for p in r.posteriors)))
    return tuple(out)


def main(argv: list[str]) -> int:
    for path in argv or [None]:
        chooser = GraspChooser.load(path)
        sys.stdout.write(f"model {path or 'shipped default'} (a1 order {chooser.model.a1_order!r})\n")
        sys.stdout.write("| species | a5 | (a1, a2, a3, a4, a5) | fruit | ranking (posterior) |\n|---|---|---|---|---|\n")
        for r in rankings(chooser):
            ranked = ", ".join(f"{c} ({p:.2f})" for c, p in zip(r.configurations, r.posteriors, strict=True))
            sys.stdout.write(f"| {r.species} | {int(r.free_space)} | {r.classes} | {r.count} | {ranked} |\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
