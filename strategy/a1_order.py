"""What the a1 (shape) class numbers mean, and the evidence for each reading of the paper's Table 1.

The fuzzy c-means discretizer finds three shape clusters: slender (rods: small b/a), flat (discs:
small c/b) and compact (round or cubic: both ratios near 1; the paper's text calls it "medium"). Which
cluster gets which number is a model option, stored in the model file:

- ``"table"`` (default): 0 compact, 1 flat, 2 slender. The numbering Table 1 itself implies: its
  coin/pill grasp (configuration 5) has a1 = 1 in every row, its golf-ball and apple grasps (3, 4)
  mostly a1 = 0, its door-handle pull (6) mostly a1 = 2.
- ``"paper-text"``: 0 slender, 1 medium, 2 flat, as the paper's text states it. With this reading no
  compact object (an apple, a golf ball) is ever given configuration 3 or 4 by Table 1.

:func:`evidence` counts, for every way of numbering the three shapes, how many Table 1 rows give the
shape of the paper's named example for their configuration (docs/strategy.md reports the figures).
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from typing import NamedTuple

import numpy as np

from strategy.tables import DecisionTable

SHAPES = ("compact", "flat", "slender")
A1_ORDERS: dict[str, tuple[str, str, str]] = {
    "table": ("compact", "flat", "slender"),
    "paper-text": ("slender", "compact", "flat"),
}
"""a1 class number -> shape cluster, per reading. "compact" is the paper text's "medium"."""
DEFAULT_A1_ORDER = "table"

EXAMPLE_SHAPES: dict[int, tuple[str, str]] = {
    1: ("pencil", "slender"),
    2: ("beer bottle", "slender"),
    3: ("golf ball", "compact"),
    4: ("apple", "compact"),
    5: ("pill or coin", "flat"),
    6: ("door handle", "slender"),
}
"""The paper's named example of each configuration (its section on Figure 5) and that example's shape."""
LEAD_EXAMPLES: tuple[int, ...] = (3, 4, 5, 6)
"""The configurations whose examples the lead's decision cites (golf ball, apple, coin, door handle)."""


def class_names(a1_order: str) -> tuple[str, str, str]:
    """The shape cluster of a1 = 0, 1, 2 under ``a1_order``; ``ValueError`` for an unknown reading."""
    try:
        return A1_ORDERS[a1_order]
    except KeyError:
        raise ValueError(f"unknown a1 order {a1_order!r}; expected one of {', '.join(A1_ORDERS)}") from None


class ReadingScore(NamedTuple):
    """How many rows of a table one numbering of the shapes makes agree with the named examples."""

    order: tuple[str, str, str]
    consistent_rows: int
    rows: int


def a1_values_per_decision(table: DecisionTable) -> dict[int, dict[int, int]]:
    """Per decision, how many rows have a1 = 0, 1, 2."""
    a1 = table.column("a1")
    return {int(d): {v: int(np.sum((table.decisions == d) & (a1 == v))) for v in range(3)}
            for d in np.unique(table.decisions)}


def score(table: DecisionTable, order: tuple[str, str, str],
          configurations: tuple[int, ...] = tuple(EXAMPLE_SHAPES)) -> ReadingScore:
    """Rows deciding one of ``configurations`` whose a1, read with ``order``, is its example's shape."""
    counts = a1_values_per_decision(table)
    consistent = rows = 0
    for d in configurations:
        per_value: Mapping[int, int] = counts.get(d, {})
        rows += sum(per_value.values())
        consistent += per_value.get(order.index(EXAMPLE_SHAPES[d][1]), 0)
    return ReadingScore(order, consistent, rows)


def evidence(table: DecisionTable, configurations: tuple[int, ...] = tuple(EXAMPLE_SHAPES)) -> tuple[ReadingScore, ...]:
    """Every numbering of the three shapes, best first (ties in a fixed order)."""
    scores = [score(table, order, configurations) for order in itertools.permutations(SHAPES)]
    return tuple(sorted(scores, key=lambda s: -s.consistent_rows))
