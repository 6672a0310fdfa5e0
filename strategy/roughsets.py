"""Rough-set analysis of a decision table (Pawlak): approximations, dependency, core, reducts, rules.

Everything works on :class:`strategy.tables.DecisionTable` and attribute *names*. Rows that agree on
a set of attributes B form one indiscernibility class of IND(B). For a decision class X:

- lower approximation  B_*(X): union of IND(B)-classes wholly inside X (certainly X);
- upper approximation  B^*(X): union of IND(B)-classes that meet X (possibly X);
- boundary region: upper minus lower; non-empty exactly where the table is inconsistent on B.

The dependency degree gamma(B) = |POS_B(D)| / |U| with POS_B(D) the union of all lower approximations.
A reduct is a minimal B with gamma(B) = gamma(C) for the full condition set C; the core is the set of
attributes whose removal lowers gamma (equal to the intersection of all reducts). Minimal decision
rules come from value reduction: for each row, the smallest attribute-value conjunctions that still
imply its decision over the whole table.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from strategy.tables import ATTRIBUTE_LEVELS, DecisionTable


def _keys(table: DecisionTable, attributes: Sequence[str]) -> np.ndarray:
    """One integer per row that is equal exactly when the rows agree on ``attributes`` (mixed radix)."""
    key = np.zeros(len(table), dtype=np.int64)
    for name in attributes:
        key = key * ATTRIBUTE_LEVELS[name] + table.column(name)
    return key


def indiscernibility_classes(table: DecisionTable, attributes: Sequence[str]) -> tuple[tuple[int, ...], ...]:
    """Row indices grouped by IND(attributes), classes in order of their first row."""
    keys = _keys(table, attributes)
    groups: dict[int, list[int]] = {}
    for row, key in enumerate(keys.tolist()):
        groups.setdefault(key, []).append(row)
    return tuple(tuple(g) for g in groups.values())


def lower_approximation(table: DecisionTable, attributes: Sequence[str], decision: int) -> frozenset[int]:
    """Rows whose whole IND(attributes)-class has ``decision``."""
    dec = table.decisions
    return frozenset(r for cls in indiscernibility_classes(table, attributes)
                     if all(dec[i] == decision for i in cls) for r in cls)


def upper_approximation(table: DecisionTable, attributes: Sequence[str], decision: int) -> frozenset[int]:
    """Rows whose IND(attributes)-class contains at least one row with ``decision``."""
    dec = table.decisions
    return frozenset(r for cls in indiscernibility_classes(table, attributes)
                     if any(dec[i] == decision for i in cls) for r in cls)


@dataclass(frozen=True)
class BoundaryClass:
    """An indiscernibility class whose rows carry more than one decision."""

    samples: tuple[str, ...]
    values: dict[str, int]
    decisions: tuple[int, ...]
    """The distinct decisions the class carries, ascending."""


def boundary_region(table: DecisionTable, attributes: Sequence[str] | None = None) -> tuple[BoundaryClass, ...]:
    """The inconsistent classes of IND(attributes) (all condition attributes by default)."""
    attributes = tuple(table.attributes if attributes is None else attributes)
    out = []
    for cls in indiscernibility_classes(table, attributes):
        decisions = sorted({int(table.decisions[i]) for i in cls})
        if len(decisions) > 1:
            first = cls[0]
            values = {a: int(table.column(a)[first]) for a in attributes}
            out.append(BoundaryClass(tuple(table.samples[i] for i in cls), values, tuple(decisions)))
    return tuple(out)


def positive_region_size(table: DecisionTable, attributes: Sequence[str]) -> int:
    """|POS_B(D)|: rows whose IND(B)-class carries a single decision."""
    keys = _keys(table, attributes)
    pair = keys * 8 + table.decisions  # decisions are 1..6 < 8
    classes, class_of_row = np.unique(keys, return_inverse=True)
    pair_classes = np.unique(pair) // 8
    decisions_per_class = np.searchsorted(classes, pair_classes)
    n_decisions = np.bincount(decisions_per_class, minlength=len(classes))
    return int(np.count_nonzero(n_decisions[class_of_row] == 1))


def dependency(table: DecisionTable, attributes: Sequence[str]) -> float:
    """gamma(B, D) = |POS_B(D)| / |U| in [0, 1]; 1 means D depends wholly on B."""
    return positive_region_size(table, attributes) / len(table)


def core(table: DecisionTable) -> tuple[str, ...]:
    """Attributes whose removal lowers the dependency degree (indispensable ones)."""
    full = positive_region_size(table, table.attributes)
    return tuple(a for a in table.attributes
                 if positive_region_size(table, [b for b in table.attributes if b != a]) < full)


def reducts(table: DecisionTable) -> tuple[tuple[str, ...], ...]:
    """All reducts by exhaustive search over attribute subsets, smallest first (2^|C| subsets)."""
    full = positive_region_size(table, table.attributes)
    found: list[tuple[str, ...]] = []
    for size in range(0, len(table.attributes) + 1):
        for subset in itertools.combinations(table.attributes, size):
            if any(set(r) <= set(subset) for r in found):
                continue  # a superset of a reduct is not minimal
            if positive_region_size(table, subset) == full:
                found.append(subset)
    return tuple(found)


def quick_reduct(table: DecisionTable) -> tuple[str, ...]:
    """Greedy QuickReduct (Chouchoulas & Shen): add the attribute that raises gamma most until it is full.

    The result preserves gamma but need not be minimal; :func:`prune` removes what became redundant.
    """
    full = positive_region_size(table, table.attributes)
    chosen: list[str] = []
    current = positive_region_size(table, chosen)
    while current < full:
        best = max((a for a in table.attributes if a not in chosen),
                   key=lambda a: positive_region_size(table, [*chosen, a]))
        chosen.append(best)
        current = positive_region_size(table, chosen)
    return tuple(a for a in table.attributes if a in chosen)


def prune(table: DecisionTable, attributes: Sequence[str]) -> tuple[str, ...]:
    """Drop attributes (last first) whose removal keeps gamma; the result is a reduct if the input kept gamma."""
    full = positive_region_size(table, table.attributes)
    kept = list(attributes)
    for a in reversed(list(attributes)):
        trial = [b for b in kept if b != a]
        if positive_region_size(table, trial) == full:
            kept = trial
    return tuple(kept)


@dataclass(frozen=True)
class Rule:
    """A minimal decision rule: a conjunction of attribute values that implies one decision."""

    conditions: tuple[tuple[str, int], ...]
    decision: int
    support: tuple[str, ...]
    """Labels of the rows that match the conditions (all of them carry ``decision``)."""

    def matches(self, classes: dict[str, int]) -> bool:
        return all(classes.get(name) == value for name, value in self.conditions)

    def __str__(self) -> str:
        lhs = " & ".join(f"{n}={v}" for n, v in self.conditions) or "true"
        return f"{lhs} -> {self.decision}"

    def as_dict(self) -> dict:
        return {"conditions": dict(self.conditions), "decision": self.decision,
                "support": list(self.support), "text": str(self)}


def minimal_rules(table: DecisionTable, attributes: Sequence[str] | None = None) -> tuple[Rule, ...]:
    """Value reduction: every minimal consistent conjunction for every consistent row, deduplicated.

    A conjunction over a subset S of ``attributes`` taken from row x is consistent when every row of
    the table that agrees with x on S has x's decision; it is minimal when no proper subset of S is.
    Rows in the boundary region give no certain rule. Sorted by decision, then length, then values.
    """
    attributes = tuple(table.attributes if attributes is None else attributes)
    cols = {a: table.column(a) for a in attributes}
    decisions = table.decisions
    rules: dict[tuple, Rule] = {}
    for row in range(len(table)):
        minimal: list[tuple[str, ...]] = []
        for size in range(0, len(attributes) + 1):
            for subset in itertools.combinations(attributes, size):
                if any(set(m) <= set(subset) for m in minimal):
                    continue
                match = np.ones(len(table), dtype=bool)
                for a in subset:
                    match &= cols[a] == cols[a][row]
                if np.all(decisions[match] == decisions[row]):
                    minimal.append(subset)
                    conditions = tuple((a, int(cols[a][row])) for a in subset)
                    key = (conditions, int(decisions[row]))
                    if key not in rules:
                        support = tuple(table.samples[i] for i in np.flatnonzero(match))
                        rules[key] = Rule(conditions, int(decisions[row]), support)
    return tuple(sorted(rules.values(), key=lambda r: (r.decision, len(r.conditions), r.conditions)))


@dataclass(frozen=True)
class RoughSetReport:
    """What ``workcell strategy reduct`` reports about one table."""

    attributes: tuple[str, ...]
    dependency: float
    consistent: bool
    boundary: tuple[BoundaryClass, ...]
    core: tuple[str, ...]
    reducts: tuple[tuple[str, ...], ...]
    reduct: tuple[str, ...]
    """The reduct used downstream: the smallest, ties broken by canonical attribute order."""
    quick_reduct: tuple[str, ...]
    reduced: DecisionTable
    rules: tuple[Rule, ...]


def analyse(table: DecisionTable) -> RoughSetReport:
    """Full rough-set analysis: core, every reduct, the chosen reduct, the reduced table and its rules."""
    all_reducts = reducts(table)
    chosen = min(all_reducts, key=lambda r: (len(r), [table.attributes.index(a) for a in r]))
    boundary = boundary_region(table)
    reduced = table.restrict(chosen)
    return RoughSetReport(
        attributes=table.attributes,
        dependency=dependency(table, table.attributes),
        consistent=not boundary,
        boundary=boundary,
        core=core(table),
        reducts=all_reducts,
        reduct=chosen,
        quick_reduct=quick_reduct(table),
        reduced=reduced,
        rules=minimal_rules(reduced),
    )
