"""Bad decision tables give one clear error naming the file, the field and the problem."""

from __future__ import annotations

import pytest

from strategy.errors import TableError
from strategy.tables import load_table, parse_table, shipped_table_path

GOOD = "samples,a1,a2,a3,a5,decision\n1,0,1,2,0,4\n2,1,0,1,1,1\n"


def test_both_paper_layouts_load():
    t1 = load_table(shipped_table_path("table1_decision_scheme"))
    t2 = load_table(shipped_table_path("table2_reduced_scheme"))
    assert t1.attributes == ("a1", "a2", "a3", "a4", "a5") and len(t1) == 34
    assert t2.attributes == ("a1", "a2", "a3", "a5") and len(t2) == 28 and t2.samples[14] == "16;32;33"
    assert parse_table(GOOD).decisions.tolist() == [4, 1]


@pytest.mark.parametrize("text, field, words", [
    ("", None, "empty"),
    ("samples,a1,a2,a3,a5,decision\n", None, "no rows"),
    ("samples,a1,a2,a3,a5\n1,0,1,2,0\n", "decision", "missing column"),
    ("a1,a2,a3,a5,decision\n0,1,2,0,4\n", "samples", "missing column"),
    ("samples,decision\n1,4\n", "a1..a5", "no condition attribute"),
    ("samples,a1,a2,a3,a6,decision\n1,0,1,2,0,4\n", "a6", "unknown column"),
    ("samples,a1,a1,decision\n1,0,1,4\n", "a1", "twice"),
    ("samples,a1,a2,a3,a5,decision\n1,0,3,2,0,4\n", "line 2, a2", "out of range 0..2"),
    ("samples,a1,a2,a3,a5,decision\n1,0,1,2,2,4\n", "line 2, a5", "out of range 0..1"),
    ("samples,a1,a2,a3,a5,decision\n1,0,1,-1,0,4\n", "line 2, a3", "out of range"),
    ("samples,a1,a2,a3,a5,decision\n1,0,1,2,0,7\n", "line 2, decision", "not a configuration"),
    ("samples,a1,a2,a3,a5,decision\n1,0,x,2,0,4\n", "line 2, a2", "not a whole number"),
    ("samples,a1,a2,a3,a5,decision\n1,0,nan,2,0,4\n", "line 2, a2", "not a whole number"),
    ("samples,a1,a2,a3,a5,decision\n1,0,1,2,0\n", "line 2", "expected 6 fields"),
    ("samples,a1,a2,a3,a5,decision\n1,0,1,2,0,4\n1,0,1,2,0,4\n", "line 3, samples", "appears twice"),
])
def test_bad_tables_are_refused_with_file_field_and_problem(text, field, words):
    with pytest.raises(TableError) as info:
        parse_table(text, "bad.csv")
    assert info.value.source == "bad.csv" and info.value.field == field
    assert words in info.value.problem
    assert "\n" not in str(info.value)


def test_missing_file_is_a_table_error(tmp_path):
    with pytest.raises(TableError, match="no such file"):
        load_table(tmp_path / "nope.csv")
