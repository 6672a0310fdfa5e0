"""``workcell strategy reduct|train|evaluate`` through the real CLI entry point."""

from __future__ import annotations

import json

import pytest

from strategy.a1_order import A1_ORDERS, DEFAULT_A1_ORDER
from strategy.tables import shipped_table_path
from workcell.cli import build_parser, main

TABLE1 = str(shipped_table_path("table1_decision_scheme"))
TABLE2 = str(shipped_table_path("table2_reduced_scheme"))


def test_reduct_json_has_reduct_core_rules_and_the_table2_comparison(tmp_path):
    out = tmp_path / "r.json"
    assert main(["strategy", "reduct", "--table", TABLE1, "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["reduct"] == ["a1", "a2", "a3", "a5"] and doc["core"] == ["a1", "a2", "a3", "a5"]
    assert doc["dispensable"] == ["a4"] and doc["consistent"] is True
    assert len(doc["rules"]) == 29 and all({"conditions", "decision", "support"} <= set(r) for r in doc["rules"])
    diffs = [c for c in doc["comparison_with_paper_table2"] if not c["same"]]
    assert [c["reference_samples"] for c in diffs] == [["16", "32", "33"]]


def test_evaluate_json_on_table2_layout_and_plot(tmp_path):
    out, png = tmp_path / "e.json", tmp_path / "fig8.png"
    assert main(["strategy", "evaluate", "--table", TABLE2, "--json", str(out), "--plot", str(png)]) == 0
    doc = json.loads(out.read_text())
    for net in ("bp", "rbf", "pnn"):
        r = doc[net]
        assert r["total"] == 28 and r["correct"] == sum(x["correct"] for x in r["rows"])
        assert r["accuracy"] == r["correct"] / 28 and len(r["predictions"]) == 28
    assert doc["pnn"]["correct"] == 28  # every Table 2 row is, or equals, a training pattern
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_evaluate_accepts_table1_layout(tmp_path):
    out = tmp_path / "e1.json"
    assert main(["strategy", "evaluate", "--table", TABLE1, "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["ignored_columns"] == ["a4"] and doc["pnn"]["total"] == 34


def test_train_writes_a_model_that_evaluate_reads(tmp_path):
    model = tmp_path / "m.json"
    assert main(["strategy", "train", "--table", TABLE2, "--model", str(model), "--seed", "7",
                 "--a1-order", "paper-text"]) == 0
    doc = json.loads(model.read_text())
    assert doc["format_version"] == 2 and doc["seed"] == 7
    assert doc["discretizer"]["a1_order"] == "paper-text"
    assert doc["discretizer"]["a1_classes"] == ["slender", "compact", "flat"]
    assert main(["strategy", "evaluate", "--table", TABLE2, "--model", str(model), "--json", "-"]) == 0


def test_cli_a1_orders_are_the_models():
    parser = build_parser()
    assert parser.parse_args(["strategy", "train"]).a1_order == DEFAULT_A1_ORDER
    assert parser.parse_args(["strategy", "train"]).seed == 0
    for order in A1_ORDERS:
        assert parser.parse_args(["strategy", "train", "--a1-order", order]).a1_order == order


@pytest.mark.parametrize("option", [["--seed", "-1"], ["--seed", "1.5"], ["--seed", "x"],
                                    ["--a1-order", "alphabetical"]])
def test_bad_train_options_exit_2_with_one_line(tmp_path, capsys, option):
    with pytest.raises(SystemExit) as info:
        main(["strategy", "train", "--model", str(tmp_path / "m.json"), *option])
    assert info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and option[0] in err[0] and not (tmp_path / "m.json").exists()


@pytest.mark.parametrize("content, words", [
    ("samples,a1,a2,a3,decision\n1,0,1,2,4\n", "a5: missing column"),  # the model's reduct needs a5
    ("samples,a1,a2,a3,a5,decision\n1,0,5,2,0,4\n", "line 2, a2: value 5 out of range 0..2"),
    ("", "the table is empty"),
])
def test_bad_tables_exit_2_with_one_line_and_write_nothing(tmp_path, capsys, content, words):
    table, out = tmp_path / "bad.csv", tmp_path / "out.json"
    table.write_text(content)
    assert main(["strategy", "evaluate", "--table", str(table), "--json", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(table) in err[0] and words in err[0]
    assert not out.exists()


def test_bad_model_and_inconsistent_training_table_exit_2(tmp_path, capsys):
    bad = tmp_path / "m.json"
    bad.write_text('{"format": "fruit-workcell/grasp-strategy-model", "format_version": 0}')
    assert main(["strategy", "evaluate", "--table", TABLE2, "--model", str(bad)]) == 2
    assert "format_version" in capsys.readouterr().err
    table = tmp_path / "inconsistent.csv"
    table.write_text("samples,a1,a2,a3,a5,decision\n1,0,1,2,0,4\n2,0,1,2,0,3\n")
    assert main(["strategy", "train", "--table", str(table), "--model", str(tmp_path / "x.json")]) == 2
    assert "boundary region" in capsys.readouterr().err and not (tmp_path / "x.json").exists()
    assert main(["strategy", "reduct", "--table", str(table), "--json", str(tmp_path / "r.json")]) == 0
    doc = json.loads((tmp_path / "r.json").read_text())
    assert doc["consistent"] is False and doc["boundary"][0]["decisions"] == [3, 4]
