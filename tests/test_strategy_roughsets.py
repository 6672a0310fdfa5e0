"""Rough sets on the paper's Table 1, and exhaustive vs greedy reducts on random consistent tables."""

from __future__ import annotations

import itertools

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from strategy import roughsets
from strategy.tables import DecisionTable, compare_rows, load_table, shipped_table_path

TABLE1 = load_table(shipped_table_path("table1_decision_scheme"))
TABLE2 = load_table(shipped_table_path("table2_reduced_scheme"))


def test_table1_reduct_is_a1_a2_a3_a5_and_a4_alone_is_dispensable():
    report = roughsets.analyse(TABLE1)
    assert report.consistent and report.dependency == 1.0
    assert report.reducts == (("a1", "a2", "a3", "a5"),)
    assert report.core == ("a1", "a2", "a3", "a5")
    assert report.quick_reduct == ("a1", "a2", "a3", "a5")
    assert roughsets.dependency(TABLE1, ["a1", "a2", "a3", "a5"]) == 1.0
    for a in ("a1", "a2", "a3", "a5"):
        assert roughsets.dependency(TABLE1, [b for b in TABLE1.attributes if b != a]) < 1.0


def test_reduced_table_matches_table2_except_the_16_32_33_merge():
    reduced = roughsets.analyse(TABLE1).reduced
    assert len(reduced) == 29 and len(TABLE2) == 28
    diffs = [c for c in compare_rows(reduced, TABLE2) if not c.same]
    assert [c.reference_samples for c in diffs] == [("16", "32", "33")]
    ours = {s: v for s, v, _ in diffs[0].ours}
    assert ours[("16", "33")]["a5"] == 0 and ours[("32",)]["a5"] == 1  # Table 1's values; the paper says a5=1


def test_minimal_rules_are_consistent_minimal_and_cover_every_row():
    reduced = roughsets.analyse(TABLE1).reduced
    rules = roughsets.minimal_rules(reduced)
    covered = set()
    for rule in rules:
        rows = [i for i in range(len(reduced)) if rule.matches(dict(zip(reduced.attributes, reduced.values[i].tolist(), strict=True)))]
        assert rows and all(reduced.decisions[i] == rule.decision for i in rows), str(rule)
        assert {reduced.samples[i] for i in rows} == set(rule.support)
        covered.update(rows)
        for k in range(len(rule.conditions)):  # dropping any condition breaks consistency
            shorter = roughsets.Rule(rule.conditions[:k] + rule.conditions[k + 1:], rule.decision, ())
            hits = [i for i in range(len(reduced))
                    if shorter.matches(dict(zip(reduced.attributes, reduced.values[i].tolist(), strict=True)))]
            assert any(reduced.decisions[i] != rule.decision for i in hits), str(rule)
    assert covered == set(range(len(reduced)))
    texts = {str(r) for r in rules}
    assert "a1=1 & a2=0 -> 1" in texts and "a1=0 & a2=2 -> 4" in texts


def test_inconsistent_table_reports_its_boundary_region():
    t = DecisionTable(("1", "2", "3"), ("a1", "a2"), np.array([[0, 1], [0, 1], [2, 2]]), np.array([3, 4, 1]))
    report = roughsets.analyse(t)
    assert not report.consistent
    assert report.dependency == 1 / 3
    assert [(b.samples, b.decisions) for b in report.boundary] == [(("1", "2"), (3, 4))]
    assert roughsets.lower_approximation(t, t.attributes, 3) == frozenset()
    assert roughsets.upper_approximation(t, t.attributes, 3) == frozenset({0, 1})


def _discernibility_core(table: DecisionTable) -> set[str]:
    """Brute-force core of a consistent table: singleton entries of the discernibility matrix."""
    core = set()
    for i, j in itertools.combinations(range(len(table)), 2):
        if table.decisions[i] != table.decisions[j]:
            differ = [a for k, a in enumerate(table.attributes) if table.values[i, k] != table.values[j, k]]
            if len(differ) == 1:
                core.add(differ[0])
    return core


@st.composite
def consistent_tables(draw):
    k = draw(st.integers(2, 5))
    attrs = ("a1", "a2", "a3", "a4", "a5")[:k]
    levels = [3, 3, 3, 2, 2][:k]
    n = draw(st.integers(2, 12))
    rows = draw(st.lists(st.tuples(*[st.integers(0, lv - 1) for lv in levels]), min_size=n, max_size=n))
    decide = {}
    decisions = []
    for row in rows:  # same attributes -> same decision: consistent by construction
        decisions.append(decide.setdefault(row, draw(st.integers(1, 6))))
    return DecisionTable(tuple(str(i + 1) for i in range(n)), attrs, np.array(rows), np.array(decisions))


@settings(max_examples=200, deadline=None)
@given(consistent_tables())
def test_exhaustive_and_greedy_reducts_agree(table):
    full = roughsets.dependency(table, table.attributes)
    assert full == 1.0
    exhaustive = roughsets.reducts(table)
    assert exhaustive
    for r in exhaustive:  # each preserves gamma and is minimal
        assert roughsets.dependency(table, r) == full
        assert all(roughsets.dependency(table, [b for b in r if b != a]) < full for a in r)
    greedy = roughsets.quick_reduct(table)
    assert roughsets.dependency(table, greedy) == full
    assert any(set(r) <= set(greedy) for r in exhaustive)
    assert roughsets.prune(table, greedy) in exhaustive
    assert len(greedy) >= min(len(r) for r in exhaustive)
    core = set(roughsets.core(table))
    assert core == set.intersection(*(set(r) for r in exhaustive))
    assert core == _discernibility_core(table)
